"""``python -m sitl.px4.demo [SCENARIO] [--px4 PATH] [--speed-factor K] [--out DIR]``: the swarm on PX4.

One PX4 SITL (v1.15 SIH fixed-wing) per UAV (instance = index, sysid = index + 1, home at the UAV's
start position), the peer-radio relay (``python -m sitl.peer_radio``), and, once each aircraft has
taken off and holds (AUTO.LOITER), its companion (``python -m companion.px4_companion --engage``:
OFFBOARD requested once). Outputs as ``orbit demo``: ``trajectory.csv`` and ``summary.json``
(sitl/record.py; the truth is each PX4's GLOBAL_POSITION_INT on the harness's GCS link, the state
the ``ORB_ST`` its companion reports), plots, the table, and ``loiters`` in the summary: the radius
error of each collision-avoidance / initial loiter (circle fit to the flown path vs R_l).

The SIH plane flies ~12-13.7 m/s whatever is asked (PX4 offboard flies FW_AIRSPD_TRIM), so the
scenario's v_c should be ~12 m/s (bundled: sitl/px4/scenarios/px4_3uav.yaml). SIH has no start
heading: every aircraft takes off along SIH's initial heading; the scenario's theta is ignored.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

from companion.demo import for_airframe, swarm_dict
from companion.geo import enu_from_geodetic, geodetic_from_enu
from companion.params import ConfigError
from companion.scenario import Scenario, load_scenario
from sitl.ports import free_udp_port
from sitl.record import plot, summarize, write_summary, write_trajectory

from .harness import GcsLink, Px4Instance, Px4Missing, find_px4

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT = 0, 1, 2
BUNDLED_SCENARIO = Path(__file__).with_name("scenarios") / "px4_3uav.yaml"
DEFAULT_SPEED_FACTOR = 3.0


class Px4Swarm:
    """PX4 instances + relay + companions; ``with Px4Swarm(...) as s``. Times are PX4 (sim) seconds
    estimated as wall x speed factor (the instances' boot clocks differ)."""

    def __init__(self, scenario: Scenario, out_dir: str | Path, launcher: Path, speed_factor: float = 3.0,
                 engage: bool = True, sample_s: float = 0.5, companion_extra: list[str] | None = None):
        self.sc = scenario
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        self.k = speed_factor
        self.engage = engage
        self.sample_s = sample_s
        self.companion_extra = list(companion_extra or [])
        self.work = Path(tempfile.mkdtemp(prefix="orbit-px4-"))
        self.ids = [u.id for u in scenario.uavs]
        if self.ids != list(range(1, len(self.ids) + 1)):
            raise ConfigError("uavs[].id", f"PX4 SITL instance i has sysid i+1: ids must be 1..{len(self.ids)}",
                              "number the UAVs 1, 2, 3 ...")
        self.instances: dict[int, Px4Instance] = {}
        for i, u in enumerate(scenario.uavs):
            lat, lon, _ = geodetic_from_enu(u.x_m, u.y_m, 0.0, scenario.origin)
            self.instances[u.id] = Px4Instance(launcher, i, self.work / f"px4_{i}", lat, lon, speed_factor)
        self.gcs: dict[int, GcsLink] = {}
        self.radio_port = free_udp_port()
        uris = {uid: inst.companion_uri for uid, inst in self.instances.items()}
        self.swarm_file = self.out / "swarm.yaml"
        self.swarm_file.write_text(yaml.safe_dump(swarm_dict(scenario, uris, f"relay:127.0.0.1:{self.radio_port}",
                                                             {"rate_hz": 10}), sort_keys=False))
        self.procs: dict[int, subprocess.Popen] = {}
        self.radio: subprocess.Popen | None = None
        self.rows: list[tuple] = []
        self.events: list[tuple[float, int, str]] = []
        self._files: list = []
        self._stop = threading.Event()
        self._sampler: threading.Thread | None = None
        self.wall0 = time.monotonic()
        self._last_xy: dict[int, tuple[float, float, float]] = {}

    def t_s(self) -> float:
        return (time.monotonic() - self.wall0) * self.k

    def log_dir(self, uid: int) -> Path:
        return self.out / f"uav{uid}"

    # ------------------------------------------------------------------ start
    def start(self) -> "Px4Swarm":
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        f = open(self.out / "radio.log", "w")
        self._files.append(f)
        self.radio = subprocess.Popen([sys.executable, "-m", "sitl.peer_radio", "--port", str(self.radio_port)],
                                      stdout=f, stderr=subprocess.STDOUT, env=env)
        for uid, inst in self.instances.items():
            inst.start()
            self.gcs[uid] = GcsLink(inst)
        self.wall0 = time.monotonic()
        self._sampler = threading.Thread(target=self._sample, daemon=True)
        self._sampler.start()
        return self

    def take_off_all(self, timeout_s: float = 240.0) -> None:
        """Arm and take off every aircraft (in parallel), to the mission altitude."""
        errors: list[str] = []

        def one(uid):
            try:
                self.gcs[uid].take_off(self.sc.mission_alt_m, timeout_s)
            except Exception as exc:  # noqa: BLE001
                errors.append(f"UAV {uid}: {exc}")

        ths = [threading.Thread(target=one, args=(uid,)) for uid in self.ids]
        for th in ths:
            th.start()
        for th in ths:
            th.join()
        if errors:
            raise RuntimeError("; ".join(errors))

    def wait_holding(self, uid: int, timeout_s: float = 240.0) -> bool:
        """Until the aircraft has finished its takeoff and holds (AUTO.LOITER)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self.gcs[uid].mode() == "AUTO.LOITER" and self.gcs[uid].snapshot().rel_alt_m > 0.7 * self.sc.mission_alt_m:
                return True
            time.sleep(0.2)
        return False

    def start_companion(self, uid: int, engage: bool | None = None) -> subprocess.Popen:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        d = self.log_dir(uid)
        d.mkdir(parents=True, exist_ok=True)
        f = open(d / "stderr.log", "a")
        self._files.append(f)
        eng = self.engage if engage is None else engage
        cmd = [sys.executable, "-m", "companion.px4_companion", "--config", str(self.swarm_file), "--id", str(uid),
               "--autopilot", self.instances[uid].companion_uri, "--log-dir", str(d),
               *(["--engage"] if eng else []), *self.companion_extra]
        p = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env)
        self.procs[uid] = p
        self.events.append((self.t_s(), uid, "companion started"))
        return p

    def hand_over(self, timeout_s: float = 240.0) -> None:
        """Start each companion as soon as its aircraft holds after the takeoff."""
        pending = set(self.ids)
        end = time.monotonic() + timeout_s
        while pending and time.monotonic() < end:
            for uid in sorted(pending):
                if self.gcs[uid].mode() == "AUTO.LOITER" and \
                        self.gcs[uid].snapshot().rel_alt_m > 0.7 * self.sc.mission_alt_m:
                    self.start_companion(uid)
                    pending.discard(uid)
            time.sleep(0.2)
        if pending:
            raise RuntimeError(f"UAVs {sorted(pending)} did not finish their takeoff in {timeout_s:g} s")

    def stop_companion(self, uid: int, sig: int = signal.SIGTERM, timeout_s: float = 5.0) -> int | None:
        p = self.procs.get(uid)
        if p is None:
            return None
        if p.poll() is None:
            p.send_signal(sig)
            try:
                p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(3)
        return p.returncode

    # ------------------------------------------------------------------ truth
    def _sample(self) -> None:
        origin = self.sc.origin
        cx, cy = self.sc.params.circle.center_m
        while not self._stop.is_set():
            t = round(self.t_s(), 3)
            frame = []
            for uid in self.ids:
                tr = self.gcs[uid].snapshot()
                if not math.isfinite(tr.lat_deg):
                    continue
                x, y, _ = enu_from_geodetic(tr.lat_deg, tr.lon_deg, 0.0, origin)
                x, y = x - cx, y - cy
                th = math.atan2(tr.vn_mps, tr.ve_mps)
                v = math.hypot(tr.vn_mps, tr.ve_mps)
                last = self._last_xy.get(uid)
                om = 0.0
                if last is not None and t > last[0]:
                    om = math.remainder(th - last[1], 2 * math.pi) / (t - last[0])
                self._last_xy[uid] = (t, th, 0.0)
                frame.append((t, uid, x, y, th, v, om, tr.orb_state if self.engaged(uid) else ""))
            self.rows.extend(frame)
            self._stop.wait(self.sample_s / self.k)

    def engaged(self, uid: int) -> bool:
        return self.gcs[uid].mode() == "OFFBOARD"

    def states(self) -> dict[int, str]:
        return {uid: (self.gcs[uid].snapshot().orb_state if self.engaged(uid) else "") for uid in self.ids}

    def modes(self) -> dict[int, str]:
        return {uid: self.gcs[uid].mode() for uid in self.ids}

    def dead_companions(self) -> list[int]:
        return [uid for uid, p in self.procs.items() if p.poll() is not None]

    # ------------------------------------------------------------------ stop
    def stop(self) -> None:
        self._stop.set()
        for uid in list(self.procs):
            if self.procs[uid].poll() is None:
                self.procs[uid].send_signal(signal.SIGTERM)
        for uid in list(self.procs):
            self.stop_companion(uid)
        for g in self.gcs.values():
            g.close()
        for inst in self.instances.values():
            inst.stop()
        if self.radio is not None and self.radio.poll() is None:
            self.radio.terminate()
            try:
                self.radio.wait(5)
            except subprocess.TimeoutExpired:
                self.radio.kill()
        if self._sampler is not None:
            self._sampler.join(2.0)
        for f in self._files:
            f.close()
        import shutil
        shutil.rmtree(self.work, ignore_errors=True)

    def __enter__(self) -> "Px4Swarm":
        try:
            return self.start()
        except BaseException:
            self.stop()
            raise

    def __exit__(self, *exc) -> None:
        self.stop()


def fit_circle(pts: list[tuple[float, float]]) -> tuple[float, float, float, float] | None:
    """Least-squares circle (Kasa): (cx, cy, r, rms of the radial residual)."""
    n = len(pts)
    if n < 8:
        return None
    import numpy as np
    a = np.array([[2 * x, 2 * y, 1.0] for x, y in pts])
    b = np.array([x * x + y * y for x, y in pts])
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    cx, cy, c = sol
    r = math.sqrt(max(c + cx * cx + cy * cy, 0.0))
    res = [math.hypot(x - cx, y - cy) - r for x, y in pts]
    return cx, cy, r, math.sqrt(sum(e * e for e in res) / n)


def loiter_errors(rows, r_l_m: float, settle_s: float = 10.0, min_arc_s: float = 20.0) -> list[dict]:
    """Per loiter (a run of INITIAL_LOITER or COLLISION_AVOIDANCE of one UAV, its first
    ``settle_s`` dropped: the roll-in, and at least ``min_arc_s`` left: a short arc does not fix a
    radius): fitted radius minus R_l, and the rms about the fit."""
    out = []
    by: dict[int, list] = {}
    for r in rows:
        by.setdefault(r[1], []).append(r)
    for uid, rr in by.items():
        seg: list = []
        for r in rr + [None]:
            if r is not None and r[7] in ("INITIAL_LOITER", "COLLISION_AVOIDANCE") and (not seg or seg[-1][7] == r[7]):
                seg.append(r)
                continue
            if seg:
                pts = [(q[2], q[3]) for q in seg if q[0] - seg[0][0] >= settle_s]
                f = fit_circle(pts) if seg[-1][0] - seg[0][0] >= settle_s + min_arc_s else None
                if f is not None:
                    out.append({"id": uid, "state": seg[0][7], "t0_s": seg[0][0], "duration_s": round(seg[-1][0] - seg[0][0], 1),
                                "radius_fit_m": round(f[2], 2), "radius_error_m": round(f[2] - r_l_m, 2),
                                "rms_about_fit_m": round(f[3], 2)})
            seg = [r] if r is not None and r[7] in ("INITIAL_LOITER", "COLLISION_AVOIDANCE") else []
    return out


def fly(swarm: Px4Swarm, t_max_s: float, settle_s: float, progress=None) -> dict:
    best = (math.inf, (0, 0), 0.0)
    t_all = None
    while True:
        time.sleep(0.5)
        t = swarm.t_s()
        frame = {}
        for r in reversed(swarm.rows[-3 * len(swarm.ids):]):
            frame.setdefault(r[1], r)
        ids = sorted(frame)
        for i in range(len(ids)):
            for j in range(i + 1, len(ids)):
                a, b = frame[ids[i]], frame[ids[j]]
                d = math.hypot(a[2] - b[2], a[3] - b[3])
                if d < best[0]:
                    best = (d, (ids[i], ids[j]), t)
        st = swarm.states()
        if st and all(s == "ON_CIRCLE" for s in st.values()):
            t_all = t if t_all is None else t_all
        else:
            t_all = None
        if progress:
            progress(t, st, best)
        dead = swarm.dead_companions()
        if dead or any(not inst.alive() for inst in swarm.instances.values()):
            break
        if t >= t_max_s or (t_all is not None and t - t_all >= settle_s):
            break
    return {"t_end_s": swarm.t_s(), "min_sep_m": best[0], "min_sep_pair": best[1], "dead": swarm.dead_companions()}


def write_outputs(swarm: Px4Swarm, scenario: Scenario, plots: bool = True) -> dict:
    rows = sorted(swarm.rows, key=lambda r: (r[0], r[1]))
    write_trajectory(swarm.out / "trajectory.csv", rows)
    summary = summarize(rows, scenario.params, bound_violations=0)
    summary["run"]["source"] = "px4-sih+companions"
    summary["run"]["scenario"] = scenario.name
    summary["run"]["speed_factor"] = swarm.k
    summary["loiters"] = loiter_errors(rows, scenario.params.r_l_m)
    lo = [abs(x["radius_error_m"]) for x in summary["loiters"]]
    summary["run"]["loiter_radius_error_max_m"] = round(max(lo), 2) if lo else None
    summary["run"]["loiter_rms_about_fit_max_m"] = round(max((x["rms_about_fit_m"] for x in summary["loiters"]),
                                                             default=0.0), 2) if lo else None
    write_summary(swarm.out / "summary.json", summary)
    if plots:
        plot(swarm.out, rows, scenario.params, summary, scenario.name)
    return summary


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sitl.px4.demo", description=__doc__.splitlines()[0])
    p.add_argument("scenario", nargs="?", default=str(BUNDLED_SCENARIO), help="scenario YAML (default: px4_3uav)")
    p.add_argument("--px4", default=None, help="the px4-sitl launcher (default: $ORBIT_PX4)")
    p.add_argument("--speed-factor", type=float, default=DEFAULT_SPEED_FACTOR,
                   help=f"PX4_SIM_SPEED_FACTOR (default {DEFAULT_SPEED_FACTOR:g})")
    p.add_argument("--out", default="out/px4-demo", help="output directory")
    p.add_argument("--t-max-s", type=float, default=None, help="stop after this much sim time")
    p.add_argument("--settle-s", type=float, default=60.0, help="stop this long after all are ON_CIRCLE")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    try:
        launcher = find_px4(args.px4)
    except Px4Missing as exc:
        sys.stderr.write(f"px4 demo: error: {exc}\n")
        return EXIT_BAD_INPUT
    try:
        sc = for_airframe(load_scenario(args.scenario))
        if not (math.isfinite(args.speed_factor) and 0.5 <= args.speed_factor <= 10):
            raise ConfigError("--speed-factor", f"must be in [0.5, 10], got {args.speed_factor:g}", "use 1..4")
    except ConfigError as exc:
        sys.stderr.write(f"px4 demo: error: {exc}\n")
        return EXIT_BAD_INPUT
    t_max = args.t_max_s or sc.sim.t_max_s
    say = (lambda *_: None) if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    last = [0.0]

    def progress(t, st, best):
        if time.monotonic() - last[0] >= 3.0:
            last[0] = time.monotonic()
            say(f"t={t:6.0f} s  " + "  ".join(f"{u}:{s or m}" for (u, s), m in zip(st.items(), swarm.modes().values()))
                + f"  min sep {best[0]:.1f} m")

    swarm = Px4Swarm(sc, args.out, launcher, args.speed_factor)
    res = None
    try:
        swarm.start()
        say(f"{len(sc.uavs)} PX4 SITL started (speed factor {args.speed_factor:g}); arming and taking off")
        swarm.take_off_all()
        swarm.hand_over()
        say("all handed over to their companions")
        res = fly(swarm, t_max, args.settle_s, progress)
    except KeyboardInterrupt:
        pass
    except RuntimeError as exc:
        sys.stderr.write(f"px4 demo: {exc}\n")
    finally:
        swarm.stop()
    if not swarm.rows:
        return EXIT_FAIL
    summary = write_outputs(swarm, sc, not args.no_plots)
    if res is not None:
        summary["run"]["companions_died"] = res["dead"]
    run = summary["run"]
    print(json.dumps({k: run[k] for k in ("converged", "t_all_on_circle_s", "min_separation_m", "radius_error_rms_m",
                                          "radius_error_max_m", "loiter_radius_error_max_m", "ok")}))
    return EXIT_OK if run["ok"] and res is not None and not res["dead"] else EXIT_FAIL


if __name__ == "__main__":
    sys.exit(main())
