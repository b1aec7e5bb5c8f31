"""Many simulated aircraft in one process: stepped together, paced by the sim clock, truth to CSV.

``SitlServer(scenario, ...)`` builds one :class:`Vehicle` per scenario UAV (JSBSim model, autopilot,
MAVLink face on ``127.0.0.1:base_port + 10*i``), settles each one out of sight, and runs them at
one physics rate, either in a background thread (:meth:`SitlServer.start` / :meth:`stop`, or as a
context manager) or in the caller's thread (:meth:`SitlServer.run`).
"""
from __future__ import annotations

import csv
import math
import threading
import time
from pathlib import Path
from typing import Any, Iterable, Mapping


from .autopilot import MODE_NAMES, PARAM_ALIASES, check_param
from .mavlink_face import MavlinkFace
from .vehicle import SitlError, Truth, Vehicle, WindSpec, parse_mode  # noqa: F401


class SitlServer:
    """N JSBSim aircraft speaking MAVLink like ArduPlane; see the module docstring.

    ``params`` apply to every aircraft, ``params_by_id`` ({uav_id: {name: value}}) to one.
    ``speedup``: sim seconds per wall second (``0`` or ``inf``: as fast as possible).
    ``wind``: a :class:`WindSpec` or None for the scenario's wind block.
    """

    def __init__(self, scenario: Any, speedup: float = 1.0, base_port: int = 5760, wind: WindSpec | None = None,
                 params: Mapping[str, float] | None = None,
                 params_by_id: Mapping[int, Mapping[str, float]] | None = None,
                 mode: str | int = "LOITER", out_dir: str | Path | None = None, sample_s: float = 0.5,
                 outs: Iterable[tuple[str, int]] = (), duration_s: float | None = None,
                 physics_hz: float = 120.0, loop_div: int = 3, settle_s: float = 15.0, host: str = "127.0.0.1",
                 only_indices: Iterable[int] | None = None, truth_name: str = "truth.csv",
                 start: str = "airborne", turn_efficiency: float | None = None):
        self.scenario = scenario
        #: fly only these aircraft (scenario order, 0-based; ports stay base + 10 i): one part of a
        #: swarm split over processes (``orbit sitl --processes P``)
        self.only = None if only_indices is None else frozenset(only_indices)
        self.truth_name = truth_name
        if start not in ("airborne", "disarmed"):
            raise SitlError(f"--start {start}: unknown start state (fix: use airborne or disarmed)")
        #: "airborne": flying, armed, in ``mode`` (the default); "disarmed": parked on the ground at the
        #: scenario position, disarmed, in ``mode`` (as a real ArduPlane after boot)
        self.start_state = start
        self.speedup = float(speedup)
        if not (self.speedup >= 0):
            raise SitlError(f"--speedup {speedup}: must be >= 0 (fix: use 1 for real time, 0 for max speed)")
        self.base_port = int(base_port)
        if wind is None:
            w = scenario.wind
            wind = WindSpec(w.speed_mps, w.from_deg, w.turbulence, w.seed)
        if not (0 <= wind.turbulence <= 7) or not math.isfinite(wind.speed_mps) or wind.speed_mps < 0:
            raise SitlError("--turbulence/--wind-mps: wind speed must be >= 0 and turbulence 0..7 (fix: use 0..7)")
        self.wind = wind
        self.mode = parse_mode(mode)
        self.out_dir = Path(out_dir) if out_dir is not None else None
        if not sample_s > 0:
            raise SitlError(f"--sample-s {sample_s}: must be > 0 (fix: use 0.5)")
        self.sample_s = float(sample_s)
        self.outs = tuple(outs)
        self.duration_s = duration_s
        self.physics_hz = float(physics_hz)
        self.loop_div = int(loop_div)
        self.tick_dt = self.loop_div / self.physics_hz
        self.settle_s = settle_s
        self.host = host
        self._params_all = dict(params or {})
        if turn_efficiency is not None:
            self._params_all["SIM_TURN_EFF"] = turn_efficiency
        self._params_by_id = {int(k): dict(v) for k, v in (params_by_id or {}).items()}
        ids = {u.id for u in scenario.uavs}
        for uid in self._params_by_id:
            if uid not in ids:
                raise SitlError(f"--param {uid}:...: no UAV with id {uid} in the scenario (fix: use one of {sorted(ids)})")
        for d in [self._params_all, *self._params_by_id.values()]:
            for k, v in list(d.items()):
                try:
                    value = check_param(k, v)
                except ValueError as exc:
                    raise SitlError(str(exc)) from None
                del d[k]
                d[PARAM_ALIASES.get(k, k)] = value
        self.vehicles: list[Vehicle] = []
        self.t_s = 0.0
        self._ticks = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._built = False
        self._csv = None
        self._csv_file = None
        self._next_sample = 0.0
        self._last_flush = 0.0
        self._wall0 = 0.0
        self._wall_run = 0.0
        self.error: BaseException | None = None

    # ------------------------------------------------------------------ build
    def build(self) -> "SitlServer":
        """Bind every endpoint, build and settle every aircraft (idempotent)."""
        if self._built:
            return self
        socks: list[MavlinkFace] = []
        try:
            for i, uav in enumerate(self.scenario.uavs):
                if self.only is not None and i not in self.only:
                    continue
                p = dict(self._params_all)
                p.update(self._params_by_id.get(uav.id, {}))
                sysid = int(p.get("MAV_SYSID", uav.id))
                p["MAV_SYSID"] = sysid
                v = Vehicle(i, uav, self.scenario, sysid, p, self.mode, self.wind, self.physics_hz, self.loop_div,
                            self.settle_s, parked=self.start_state == "disarmed")
                port = self.base_port + 10 * i
                try:
                    v.face = MavlinkFace(v, port, self.outs, self.host)
                except OSError as exc:
                    raise SitlError(f"--base-port {self.base_port}: cannot bind {self.host}:{port} for UAV {uav.id} "
                                    f"({exc.strerror}) (fix: choose another --base-port)") from None
                socks.append(v.face)
                self.vehicles.append(v)
        except BaseException:
            for f in socks:
                f.close()
            self.vehicles.clear()
            raise
        if self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            self._csv_file = open(self.out_dir / self.truth_name, "w", newline="")
            self._csv = csv.writer(self._csv_file)
            self._csv.writerow(["t", "id", "x", "y", "theta", "v", "omega", "state"])
        self._built = True
        return self

    def endpoints(self) -> list[tuple[int, int, str, str]]:
        """(uav id, sysid, "host:port", start mode) per aircraft."""
        return [(v.uav_id, v.sysid, f"{self.host}:{v.face.port}", MODE_NAMES[self.mode]) for v in self.vehicles]

    def port_of(self, uav_id: int) -> int:
        return self.vehicle(uav_id).face.port

    def vehicle(self, uav_id: int) -> Vehicle:
        for v in self.vehicles:
            if v.uav_id == uav_id:
                return v
        raise KeyError(f"no UAV with id {uav_id}")

    def truth(self, uav_id: int) -> Truth:
        """The latest true state of UAV ``uav_id`` (thread-safe snapshot)."""
        return self.vehicle(uav_id).truth

    @property
    def sim_time_s(self) -> float:
        return self.t_s

    @property
    def achieved_speedup(self) -> float:
        wall = (time.monotonic() - self._wall0) if self._thread is not None and self._thread.is_alive() else self._wall_run
        return self.t_s / wall if wall > 0 else 0.0

    # ------------------------------------------------------------------ run
    def step(self) -> None:
        """One tick for every aircraft: read MAVLink, fly, send what is due, sample truth."""
        for v in self.vehicles:
            v.face.poll()
        self._ticks += 1
        self.t_s = self._ticks * self.tick_dt
        for v in self.vehicles:
            v.tick(self.loop_div, self.tick_dt)
            v.t_s = self.t_s
        for v in self.vehicles:
            v.face.send_due(v.t_s)
        self._sample()

    def _sample(self) -> None:
        if self._csv is not None and self.t_s + 1e-6 >= self._next_sample:
            for v in self.vehicles:
                tr = v.truth
                self._csv.writerow([f"{tr.t_s:.3f}", tr.uav_id, f"{tr.x_m:.3f}", f"{tr.y_m:.3f}", f"{tr.theta_rad:.5f}",
                                    f"{tr.v_mps:.3f}", f"{tr.omega_radps:.5f}", tr.companion_state])
            self._next_sample += self.sample_s
            now = time.monotonic()
            if now - self._last_flush >= 0.5:
                self._csv_file.flush()
                self._last_flush = now

    def run(self, duration_s: float | None = None) -> None:
        """Run in this thread until :meth:`request_stop` or ``duration_s`` of sim time (then clean up)."""
        self.build()
        dur = duration_s if duration_s is not None else self.duration_s
        paced = self.speedup > 0 and math.isfinite(self.speedup)
        self._wall0 = time.monotonic()
        t0 = self.t_s
        if self._ticks == 0:
            self._sample()          # the start pose, t = 0
        try:
            while not self._stop.is_set():
                if dur is not None and self.t_s >= dur - 1e-9:
                    break
                self.step()
                if paced:
                    ahead = self._wall0 + (self.t_s - t0) / self.speedup - time.monotonic()
                    if ahead > 0:
                        time.sleep(ahead)
        except BaseException as exc:  # noqa: BLE001 - reported by stop()
            self.error = exc
            raise
        finally:
            self._wall_run = time.monotonic() - self._wall0
            self._flush()

    def _flush(self) -> None:
        if self._csv_file is not None:
            try:
                self._csv_file.flush()
            except ValueError:
                pass

    def request_stop(self) -> None:
        self._stop.set()

    def start(self) -> "SitlServer":
        """Build, then run in a background thread."""
        self.build()
        self._stop.clear()
        self._thread = threading.Thread(target=self._thread_main, name="sitl-jsbsim", daemon=True)
        self._thread.start()
        return self

    def _thread_main(self) -> None:
        try:
            self.run()
        except BaseException:  # noqa: BLE001 - kept in self.error
            pass

    def stop(self) -> None:
        """Stop the sim, close the endpoints and the truth file."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
        for v in self.vehicles:
            if v.face is not None:
                v.face.close()
        if self._csv_file is not None:
            self._csv_file.close()
            self._csv_file = None
            self._csv = None

    def wait_until(self, t_s: float, timeout_s: float = 60.0) -> bool:
        """Block until sim time reaches ``t_s`` (True) or ``timeout_s`` wall seconds pass (False)."""
        end = time.monotonic() + timeout_s
        while self.t_s < t_s:
            if time.monotonic() > end or (self._thread is not None and not self._thread.is_alive()):
                return self.t_s >= t_s
            time.sleep(0.005)
        return True

    def __enter__(self) -> "SitlServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
