"""PX4 SITL as a backend of :class:`sitl.swarm_harness.Swarm` (``orbit demo --autopilot px4``): the same
monitoring API as :class:`sitl.jsbsim.server.SitlServer` and ``sitl.ardupilot.swarm.ArduPlaneSwarm``
(``vehicles[i].uav_id``, ``vehicles[i].truth``, ``t_s``, ``error``, ``achieved_speedup``, ``build()``,
``start()``, ``stop()``, ``truth.csv`` in ``out_dir``), plus ``companion_module``: the companions are
``companion.process`` (``orbit companion``, which picks its PX4 backend from the heartbeat).
``build()`` starts one PX4 per UAV (sitl/px4/harness.py) and a thread
that takes them all off; each companion (``--engage``) asks for OFFBOARD once its own aircraft is out
of its takeoff; ``t_s`` is 0 until every aircraft has finished its takeoff, then the first PX4's own
time since (its GLOBAL_POSITION_INT ``time_boot_ms``: a PX4 slower than the speed factor on a loaded
machine slows the run, it does not shorten it), and the truth is recorded from then on."""
from __future__ import annotations

import csv
import math
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from companion.geo import enu_from_geodetic, geodetic_from_enu
from companion.law.params import ConfigError

from .harness import GcsLink, Px4Instance, Px4Missing, find_px4


@dataclass
class _Truth:
    uav_id: int
    x_m: float = math.nan
    y_m: float = math.nan
    theta_rad: float = 0.0
    v_mps: float = 0.0
    omega_radps: float = 0.0
    mode: str = "?"
    companion_state: str = ""


@dataclass
class _Vehicle:
    uav_id: int
    truth: _Truth


class Px4Backend:
    companion_module = "companion.process"

    def __init__(self, scenario, launcher: Path, out_dir, speed_factor: float, sample_s: float = 0.5,
                 keep_logs: bool = False):
        ids = [u.id for u in scenario.uavs]
        if ids != list(range(1, len(ids) + 1)):
            raise ConfigError("uavs[].id", f"PX4 SITL instance i has sysid i+1: ids must be 1..{len(ids)}",
                              "number the UAVs 1, 2, 3 ...")
        self.sc, self.out_dir, self.k, self.sample_s = scenario, Path(out_dir), speed_factor, sample_s
        self.keep_logs = keep_logs      # each PX4's ULog to out_dir/uavN/px4.ulg at the end (orbit analyze reads it)
        self.work = Path(tempfile.mkdtemp(prefix="orbit-px4-"))
        self.instances = []
        for i, u in enumerate(scenario.uavs):
            lat, lon, _ = geodetic_from_enu(u.x_m, u.y_m, 0.0, scenario.origin)
            self.instances.append(Px4Instance(launcher, i, self.work / f"px4_{i}", lat, lon, speed_factor))
        self.autopilot_uris = {u.id: inst.companion_uri for u, inst in zip(scenario.uavs, self.instances)}
        self.vehicles = [_Vehicle(u.id, _Truth(u.id)) for u in scenario.uavs]
        self.gcs: list[GcsLink] = []
        self.error: str | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._t0_wall: float | None = None
        self._t0_boot_s = 0.0
        self._csv_file = None

    @property
    def t_s(self) -> float:
        if self._t0_wall is None:
            return 0.0
        return max(0.0, self.gcs[0].snapshot().t_boot_s - self._t0_boot_s)

    @property
    def achieved_speedup(self) -> float:
        """PX4 time over wall time since the handover (the speed factor asked until then)."""
        if self._t0_wall is None:
            return self.k
        wall = time.monotonic() - self._t0_wall
        return self.t_s / wall if wall > 1.0 else self.k

    def build(self) -> "Px4Backend":
        self._csv_file = open(self.out_dir / "truth.csv", "w", newline="")
        self._csv = csv.writer(self._csv_file)
        self._csv.writerow(["t", "id", "x", "y", "theta", "v", "omega", "state"])
        self._csv_file.flush()
        for inst in self.instances:
            inst.start()
            self.gcs.append(GcsLink(inst))
        self._thread = threading.Thread(target=self._run, daemon=True, name="px4-backend")
        self._thread.start()
        return self

    def start(self) -> "Px4Backend":
        return self

    def _run(self) -> None:
        try:
            errors: list[str] = []

            def one(g):
                try:
                    g.take_off(self.sc.mission_alt_m, 240.0, trim_mps=self.sc.params.airframe.v_c_mps)
                except Exception as exc:  # noqa: BLE001
                    errors.append(f"UAV {g.sysid}: {exc}")

            ths = [threading.Thread(target=one, args=(g,)) for g in self.gcs]
            for th in ths:
                th.start()
            for th in ths:
                th.join()
            if errors:
                raise RuntimeError("; ".join(errors))
            end = time.monotonic() + 240.0
            # done: out of AUTO.TAKEOFF and near the mission height (its companion may have engaged already)
            while not all(g.mode() not in ("AUTO.TAKEOFF", "?") and g.snapshot().rel_alt_m > 0.7 * self.sc.mission_alt_m
                          for g in self.gcs):
                if self._stop.is_set():
                    return          # stopped (a fault seen by _update, or the run's end): not a timeout
                if time.monotonic() > end:
                    raise RuntimeError("not every aircraft finished its takeoff in 240 s")
                self._update()
                time.sleep(0.2)
            self._t0_boot_s = self.gcs[0].snapshot().t_boot_s
            self._t0_wall = time.monotonic()
            w = self._csv
            next_t = 0.0
            while not self._stop.is_set():
                self._update()
                t = self.t_s
                if t >= next_t:
                    for v in self.vehicles:
                        tr = v.truth
                        if math.isfinite(tr.x_m):
                            w.writerow([f"{next_t:.3f}", tr.uav_id, f"{tr.x_m:.3f}", f"{tr.y_m:.3f}",
                                        f"{tr.theta_rad:.5f}", f"{tr.v_mps:.3f}", f"{tr.omega_radps:.5f}",
                                        tr.companion_state])
                    self._csv_file.flush()
                    next_t += self.sample_s
                time.sleep(0.02)
        except Exception as exc:  # noqa: BLE001 - reported through .error, as the other backends do
            if self.error is None:      # the first cause wins: a PX4 fault stops the run, then this thread
                self.error = str(exc)

    def _update(self) -> None:
        cx, cy = self.sc.params.circle.center_m
        now = time.monotonic()
        for v, g in zip(self.vehicles, self.gcs):
            s = g.snapshot()
            if s.fault is not None and self.error is None:
                self.error = s.fault        # the run is void: the swarm harness stops and reports it
            if not math.isfinite(s.lat_deg):
                continue
            x, y, _ = enu_from_geodetic(s.lat_deg, s.lon_deg, 0.0, self.sc.origin)
            th = math.atan2(s.vn_mps, s.ve_mps)
            tr = v.truth
            last = getattr(tr, "_last", None)
            if last is not None and s.t_boot_s > last[0]:
                tr.omega_radps = math.remainder(th - last[1], 2 * math.pi) / (s.t_boot_s - last[0])
            if last is None or s.t_boot_s - last[0] >= 0.2:
                tr._last = (s.t_boot_s, th)          # noqa: SLF001 - the course a moment ago
            tr.x_m, tr.y_m, tr.theta_rad, tr.v_mps = x - cx, y - cy, th, math.hypot(s.vn_mps, s.ve_mps)
            tr.mode = g.mode()
            tr.companion_state = s.orb_state     # the companion's last ORB_ST ("" after its -1: disengaged)
        del now

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(10.0)
        for g in self.gcs:
            g.close()
        for inst in self.instances:
            inst.stop()
        if self._csv_file is not None:
            self._csv_file.close()
            self._csv_file = None
        import shutil
        if self.keep_logs:
            for inst, v in zip(self.instances, self.vehicles):
                logs = sorted((inst.workdir / "rootfs" / "log").glob("*/*.ulg"))
                if logs:
                    dest = self.out_dir / f"uav{v.uav_id}"
                    dest.mkdir(parents=True, exist_ok=True)
                    shutil.move(str(logs[-1]), str(dest / "px4.ulg"))
        shutil.rmtree(self.work, ignore_errors=True)


def backend_factory(px4: str | None, keep_logs: bool = False):
    """For :class:`sitl.swarm_harness.Swarm`'s ``backend``: resolves the launcher now (ConfigError)."""
    try:
        launcher = find_px4(px4)
    except Px4Missing as exc:
        raise ConfigError("--px4", str(exc), "set ORBIT_PX4 or --px4 to the px4-sitl launcher") from None

    def make(scenario, out_dir, speedup, sample_s):
        return Px4Backend(scenario, launcher, out_dir, speedup, sample_s, keep_logs=keep_logs)
    return make
