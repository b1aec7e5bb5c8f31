"""``orbit demo [SCENARIO] [--speedup K] [--out DIR]``: the swarm flying end to end.

JSBSim SITL (in this process, one thread: :class:`sitl.jsbsim.server.SitlServer`) + the peer-radio
relay (a subprocess: ``python -m sitl.peer_radio``) + one companion per UAV (real OS processes:
``python -m companion.process --engage``), all on 127.0.0.1. Progress shows the UAVs per state
(the ORB_ST each companion reports, recorded by the SITL) and the minimum separation so far
(SITL truth). At the end: ``trajectory.csv`` (the SITL truth, in the flown - scaled - frame),
``summary.json``, plots and the table, as ``orbit simulate`` writes them.

**Scaling.** The paper's scenario (10 m/s, omega 0.1 rad/s, R_o 1000 m) is slower than the SITL
airframe can fly (AIRSPEED_MIN 12 m/s, stall near 10). It is flown scaled geometrically by ``k``:
every length and speed times ``k``, angular rates and times unchanged, so every angle, time,
turn rate and decision of the paper is the same and only metres change. ``k`` is chosen so that
the cruise speed becomes 20 m/s when ``v_min`` is below 14 m/s (paper: k = 2, 20 m/s,
R_o 2000 m, R_l 200 m, r_uav 3 m); ``--scale`` overrides.
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import fields
from pathlib import Path

import yaml

from sitl.ports import free_port_block, free_udp_port

from .geo import geodetic_from_enu
from .params import ConfigError, Coordination
from .scenario import Scenario, load_scenario, parse_scenario

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT = 0, 1, 2
#: sim seconds per wall second by default: measured on a 2-core machine with 10 UAVs (COMPANION.md)
DEFAULT_SPEEDUP = 8.0
#: scenarios whose v_min is below this are scaled so that v_c becomes TARGET_V_C
MIN_FLYABLE_MPS = 14.0
TARGET_V_C = 20.0
#: coordination keys that are lengths (scaled by k) and per-length gains (divided by k)
_LENGTH_KEYS = ("detection_range_m", "safety_distance_m", "dp_tolerance_m", "fcp_tolerance_m", "doc_tie_m",
                "block_hysteresis_m")
_PER_LENGTH_KEYS = ("line_gain_per_m",)
_SPEED_KEYS = ("design_wind_mps",)


def auto_scale(sc: Scenario) -> float:
    a = sc.params.airframe
    return 1.0 if a.v_min_mps >= MIN_FLYABLE_MPS else TARGET_V_C / a.v_c_mps


def coordination_dict(k: Coordination, scale: float = 1.0) -> dict:
    out = {}
    for f in fields(k):
        v = getattr(k, f.name)
        if v is None:
            continue
        if f.name in _LENGTH_KEYS or f.name in _SPEED_KEYS:
            v = v * scale
        elif f.name in _PER_LENGTH_KEYS:
            v = v / scale
        out[f.name] = v
    return out


def scale_scenario(sc: Scenario, k: float) -> Scenario:
    """Every length and speed times ``k``; angular rates and times unchanged."""
    if k == 1.0:
        return sc
    a, c = sc.params.airframe, sc.params.circle
    data = {
        "name": f"{sc.name}-x{k:g}",
        "circle": {"center_m": [c.center_m[0] * k, c.center_m[1] * k], "radius_m": c.radius_m * k},
        "airframe": {"v_c_mps": a.v_c_mps * k, "v_min_mps": a.v_min_mps * k, "v_max_mps": a.v_max_mps * k,
                     "omega_max_radps": a.omega_max_radps, "r_uav_m": a.r_uav_m * k},
        "coordination": coordination_dict(sc.params.coordination, k),
        "sim": {"dt_s": sc.sim.dt_s, "t_max_s": sc.sim.t_max_s, "sample_s": sc.sim.sample_s,
                "settle_s": sc.sim.settle_s},
        "origin": {"lat_deg": sc.origin.lat_deg, "lon_deg": sc.origin.lon_deg, "alt_m": sc.origin.alt_m},
        "wind": {"speed_mps": sc.wind.speed_mps, "from_deg": sc.wind.from_deg, "turbulence": sc.wind.turbulence,
                 "seed": sc.wind.seed},
        "mission": {"alt_m": sc.mission_alt_m},
        "uavs": [{"id": u.id, "x_m": u.x_m * k, "y_m": u.y_m * k, "theta_deg": math.degrees(u.theta_rad),
                  **({} if u.alt_m is None else {"alt_m": u.alt_m})} for u in sc.uavs],
    }
    return parse_scenario(data, data["name"])


#: an airframe needs turn authority above the planned rate: the demo never plans above this fraction
AIRFRAME_TURN_FRACTION = 0.8


def for_airframe(sc: Scenario) -> Scenario:
    """The scenario with loiters planned at no more than ``AIRFRAME_TURN_FRACTION`` of omega_max
    (a scenario written for the ideal kinematics, like the paper's, plans at omega_max)."""
    k = sc.params.coordination
    if k.nominal_turn_fraction <= AIRFRAME_TURN_FRACTION:
        return sc
    from dataclasses import replace
    return replace(sc, params=type(sc.params)(sc.params.airframe, sc.params.circle,
                                              replace(k, nominal_turn_fraction=AIRFRAME_TURN_FRACTION)))


def swarm_dict(sc: Scenario, autopilot_uris: dict[int, str], peers_uri: str, guidance: dict | None = None) -> dict:
    """A swarm file for the scenario: the circle's centre as lat/lon, the scenario's airframe and
    coordination, one vehicle per UAV with its autopilot URI."""
    a, c = sc.params.airframe, sc.params.circle
    lat, lon, _ = geodetic_from_enu(c.center_m[0], c.center_m[1], 0.0, sc.origin)
    return {
        "swarm": {"name": sc.name},
        "mission": {"circle_lat_deg": lat, "circle_lon_deg": lon, "radius_m": c.radius_m, "alt_m": sc.mission_alt_m},
        "airframe": {"v_c_mps": a.v_c_mps, "v_min_mps": a.v_min_mps, "v_max_mps": a.v_max_mps,
                     "omega_max_radps": a.omega_max_radps, "r_uav_m": a.r_uav_m},
        "coordination": coordination_dict(sc.params.coordination),
        "peers": {"uri": peers_uri, "timeout_s": 1.5, "rate_hz": 5.0},
        "guidance": dict(guidance or {"rate_hz": 10}),
        "vehicles": [{"id": u.id, "autopilot": autopilot_uris[u.id]} for u in sc.uavs],
    }




class Swarm:
    """SITL thread + relay process + one companion process per UAV; ``with Swarm(...) as s:``.

    ``companion_ids``: the UAVs that get a companion (default all); ``sitl_kwargs`` go to
    :class:`SitlServer` (params, params_by_id, wind, mode ...)."""

    def __init__(self, scenario: Scenario, out_dir: str | Path, speedup: float = DEFAULT_SPEEDUP,
                 companion_ids: list[int] | None = None, engage: bool = True, guidance: dict | None = None,
                 sitl_kwargs: dict | None = None, radio_args: list[str] | None = None,
                 autopilot_uri_of=None, sample_s: float = 0.5, backend=None):
        self.scenario = scenario
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        n = len(scenario.uavs)
        self.radio_port = free_udp_port()
        if backend is not None:
            # another SITL (sitl.ardupilot.swarm.ArduPlaneSwarm): same monitoring API, its own links
            self.base_port = None
            self.sitl = backend(scenario, self.out, speedup, sample_s)
            uris = dict(self.sitl.autopilot_uris)
        else:
            from sitl.jsbsim.server import SitlServer
            self.base_port = free_port_block(n)
            self.sitl = SitlServer(scenario, speedup=speedup, base_port=self.base_port, out_dir=self.out,
                                   sample_s=sample_s, **(sitl_kwargs or {}))
            uris = {u.id: f"udpout:127.0.0.1:{self.base_port + 10 * i}" for i, u in enumerate(scenario.uavs)}
        if autopilot_uri_of:
            uris.update({k: v for k, v in autopilot_uri_of(self).items()})
        self.autopilot_uris = uris
        self.swarm_file = self.out / "swarm.yaml"
        self.swarm_file.write_text(yaml.safe_dump(swarm_dict(scenario, uris, f"relay:127.0.0.1:{self.radio_port}",
                                                             guidance), sort_keys=False))
        self.companion_ids = [u.id for u in scenario.uavs] if companion_ids is None else list(companion_ids)
        self.engage = engage
        self.radio_args = list(radio_args or [])
        self.procs: dict[int, subprocess.Popen] = {}
        self.radio: subprocess.Popen | None = None
        self._logs: list = []

    def log_dir(self, uav_id: int) -> Path:
        return self.out / f"uav{uav_id}"

    def start(self) -> "Swarm":
        from sitl.ardupilot.launcher import die_with_parent
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        rlog = open(self.out / "radio.log", "w")
        self._logs.append(rlog)
        self.radio = subprocess.Popen([sys.executable, "-m", "sitl.peer_radio", "--port", str(self.radio_port),
                                       *self.radio_args], stdout=rlog, stderr=subprocess.STDOUT, env=env,
                                      preexec_fn=die_with_parent)
        self.sitl.build()                 # binds every endpoint: the companions' first packets queue there
        for uid in self.companion_ids:
            self.start_companion(uid)
        self.wait_companions_started()
        self.sitl.start()
        return self

    def wait_companions_started(self, timeout_s: float = 20.0) -> None:
        """Until every companion has opened its logs (imports done), so none misses the start."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if all((self.log_dir(u) / "decisions.jsonl").exists() or self.procs[u].poll() is not None
                   for u in self.companion_ids):
                return
            time.sleep(0.05)

    def start_companion(self, uid: int, extra: list[str] | None = None) -> subprocess.Popen:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        d = self.log_dir(uid)
        d.mkdir(parents=True, exist_ok=True)
        f = open(d / "stderr.log", "a")
        self._logs.append(f)
        module = getattr(self.sitl, "companion_module", "companion.process")   # PX4: companion.px4_companion
        cmd = [sys.executable, "-m", module, "--config", str(self.swarm_file), "--id", str(uid),
               "--autopilot", self.autopilot_uris[uid], "--log-dir", str(d), *(["--engage"] if self.engage else []),
               *(extra or [])]
        from sitl.ardupilot.launcher import die_with_parent    # no orphan companion if the demo is killed
        p = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env, preexec_fn=die_with_parent)
        self.procs[uid] = p
        return p

    def stop_companion(self, uid: int, timeout_s: float = 5.0) -> int | None:
        p = self.procs.get(uid)
        if p is None:
            return None
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(2)
        return p.returncode

    def stop(self) -> None:
        for uid in list(self.procs):
            p = self.procs[uid]
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for uid in list(self.procs):
            self.stop_companion(uid)
        try:
            self.sitl.stop()
        finally:
            if self.radio is not None and self.radio.poll() is None:
                self.radio.terminate()
                try:
                    self.radio.wait(5)
                except subprocess.TimeoutExpired:
                    self.radio.kill()
            for f in self._logs:
                f.close()

    def __enter__(self) -> "Swarm":
        try:
            return self.start()
        except BaseException:
            self.stop()
            raise

    def __exit__(self, *exc) -> None:
        self.stop()

    # ------------------------------------------------------------------ monitoring
    def states(self) -> dict[int, str]:
        return {v.uav_id: v.truth.companion_state for v in self.sitl.vehicles}

    def min_separation(self) -> tuple[float, tuple[int, int]]:
        tr = [v.truth for v in self.sitl.vehicles]
        best, pair = math.inf, (0, 0)
        for i in range(len(tr)):
            for j in range(i + 1, len(tr)):
                d = math.hypot(tr[i].x_m - tr[j].x_m, tr[i].y_m - tr[j].y_m)
                if d < best:
                    best, pair = d, (tr[i].uav_id, tr[j].uav_id)
        return best, pair

    def dead_companions(self) -> list[int]:
        return [uid for uid, p in self.procs.items() if p.poll() is not None]


def command_bound_violations(swarm: Swarm) -> tuple[int, int]:
    """(commands outside [v_min, v_max] x [-omega_max, omega_max], commands) over every companion's
    inputs.jsonl: what the law asked for, the quantity the paper bounds."""
    import json
    a = swarm.scenario.params.airframe
    bad = total = 0
    for uid in swarm.companion_ids:
        p = swarm.log_dir(uid) / "inputs.jsonl"
        if not p.exists():
            continue
        for line in p.read_text().splitlines():
            if '"cmd"' not in line:
                continue
            _, v, w = json.loads(line)["cmd"]
            total += 1
            if v < a.v_min_mps - 1e-6 or v > a.v_max_mps + 1e-6 or abs(w) > a.omega_max_radps + 1e-6:
                bad += 1
    return bad, total


def fly(swarm: Swarm, t_max_s: float, settle_s: float | None, progress=None, poll_s: float = 0.25) -> dict:
    """Run until every UAV is ON_CIRCLE for ``settle_s`` (sim), ``t_max_s`` (sim), or a companion dies.
    Returns {"t_end_s", "min_sep_m", "min_sep_pair", "min_sep_t_s", "wall_s", "dead"}."""
    sitl = swarm.sitl
    wall0 = time.monotonic()
    best = (math.inf, (0, 0), 0.0)
    t_all = None
    dead: list[int] = []
    while True:
        time.sleep(poll_s)
        t = sitl.t_s
        d, pair = swarm.min_separation()
        if d < best[0]:
            best = (d, pair, t)
        st = swarm.states()
        if all(s == "ON_CIRCLE" for s in st.values()):
            t_all = t if t_all is None else t_all
        else:
            t_all = None
        if progress:
            progress(t, st, best)
        dead = swarm.dead_companions()
        if dead or sitl.error is not None or (sitl._thread is not None and not sitl._thread.is_alive()):
            break
        if t >= t_max_s or (t_all is not None and settle_s is not None and t - t_all >= settle_s):
            break
    return {"t_end_s": sitl.t_s, "min_sep_m": best[0], "min_sep_pair": best[1], "min_sep_t_s": best[2],
            "wall_s": time.monotonic() - wall0, "dead": dead}


# ----------------------------------------------------------------------------- CLI

def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    from .argcheck import real
    p.add_argument("scenario", nargs="?", default=None, help="scenario YAML (default: the bundled paper scenario)")
    p.add_argument("--speedup", type=real(0, 100, lo_open=True, example=f"{DEFAULT_SPEEDUP:g}"), default=DEFAULT_SPEEDUP,
                   help=f"sim seconds per wall second (default {DEFAULT_SPEEDUP:g}: every companion keeps its "
                        "guidance rate on a 2-core machine with 10 UAVs)")
    p.add_argument("--out", default="out/demo", help="output directory (default out/demo)")
    p.add_argument("--scale", type=real(0, 100, lo_open=True, example="2"), default=None,
                   help="geometric scale k (lengths and speeds x k); default: automatic (paper: 2)")
    p.add_argument("--t-max-s", type=real(0, 1e6, lo_open=True, example="4000"), default=None, help="stop after this much sim time (default: the scenario's)")
    p.add_argument("--settle-s", type=real(0, 1e6, example="60"), default=60.0, help="stop this long after all are ON_CIRCLE (default 60)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--autopilot", choices=("imitation", "arduplane", "px4"), default="imitation",
                   help="imitation: the JSBSim stand-in (default); arduplane: real ArduPlane SITL (sitl/ardupilot); "
                        "px4: real PX4 SIH SITL through MAVSDK (sitl/px4; --speedup = PX4_SIM_SPEED_FACTOR, use 3)")
    p.add_argument("--px4", default=None, metavar="PATH", help="the px4-sitl launcher (default $ORBIT_PX4)")
    p.add_argument("--arduplane", default=None, metavar="PATH", help="ArduPlane SITL binary (default $ORBIT_ARDUPLANE)")
    p.add_argument("--fdm", choices=("jsbsim", "plane"), default="jsbsim",
                   help="with --autopilot arduplane: our JSBSim airframe (default) or ArduPilot's builtin plane")
    return p


#: what one core carries in the demo: companions x speedup (10 UAVs at 8x on 2 cores keep their rate)
DEMO_LOAD_PER_CORE = 40.0
#: companion processes per core before memory and scheduling, not the law, limit the demo
DEMO_UAVS_PER_CORE = 15


def check_machine(n_uavs: int, speedup: float) -> None:
    """Refuse a demo this machine can't fly at its guidance rate (one Python process per UAV)."""
    import os
    cores = os.cpu_count() or 1
    if n_uavs > DEMO_UAVS_PER_CORE * cores:
        raise ConfigError("uavs", f"{n_uavs} UAVs need {n_uavs} companion processes; this machine has {cores} cores "
                          f"(at most {DEMO_UAVS_PER_CORE * cores} here)",
                          "fly fewer UAVs in the demo, or use orbit simulate for large swarms")
    if n_uavs * speedup > DEMO_LOAD_PER_CORE * cores:
        ok = DEMO_LOAD_PER_CORE * cores / n_uavs
        raise ConfigError("--speedup", f"{n_uavs} UAVs at {speedup:g}x is more than {cores} cores keep at the guidance "
                          f"rate", f"use --speedup {max(0.5, math.floor(ok * 2) / 2):g} or less")


def run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from sitl.record import plot, read_trajectory, summarize, write_summary, write_trajectory
    from .cli import print_table

    if not (math.isfinite(args.speedup) and args.speedup > 0):
        raise ConfigError("--speedup", f"must be > 0, got {args.speedup:g}", f"use e.g. {DEFAULT_SPEEDUP:g}")
    sc0 = load_scenario(args.scenario)
    px4 = getattr(args, "autopilot", "imitation") == "px4"
    k = (1.0 if px4 else auto_scale(sc0)) if args.scale is None else args.scale   # PX4's SIH plane flies ~12 m/s
    if not (math.isfinite(k) and k > 0):
        raise ConfigError("--scale", f"must be > 0, got {k:g}", "leave it out for automatic scaling")
    sc = for_airframe(scale_scenario(sc0, k))
    a = sc.params.airframe
    lo, hi = (8.0, 14.0) if px4 else (12.0, 25.0)     # PX4 SIH plane: ~12 m/s, 13.7 at most
    if a.v_min_mps < lo or a.v_max_mps > hi:
        raise ConfigError("airframe", f"[v_min, v_max] = [{a.v_min_mps:g}, {a.v_max_mps:g}] m/s (after scale {k:g}) "
                          f"is outside the SITL airframe's {lo:g}..{hi:g} m/s",
                          f"use --scale so the speeds fit {lo:g}..{hi:g} m/s")
    from .argcheck import out_dir
    from .scenario import check_starts
    warnings = check_starts(sc0)
    check_machine(len(sc.uavs), args.speedup)
    backend = None
    if getattr(args, "autopilot", "imitation") == "arduplane":
        from sitl.ardupilot.swarm import backend_factory
        backend = backend_factory(args.arduplane, args.fdm)   # ConfigError for a missing/bad binary
    elif px4:
        from sitl.px4.backend import backend_factory as px4_backend
        backend = px4_backend(args.px4)
    out = out_dir(args.out, "--out")
    t_max = args.t_max_s or sc.sim.t_max_s
    console = Console(stderr=True, soft_wrap=True)   # no wrap at 80 columns when piped
    flown_on = "JSBSim" if backend is None else ("real PX4 SIH SITL" if px4 else f"real ArduPlane SITL ({args.fdm} physics)")
    console.print(f"[bold]orbit demo[/] {sc0.name}: {len(sc.uavs)} UAVs on {flown_on}, scale k={k:g} "
                  f"(v_c {a.v_c_mps:g} m/s, R_o {sc.params.circle.radius_m:g} m, R_l {sc.params.r_l_m:g} m at "
                  f"{sc.params.coordination.nominal_turn_fraction:g} omega_max), "
                  f"speedup {args.speedup:g}, out {out}/")
    for w in warnings:
        console.print(f"[yellow]warning[/]: {w}")
    from .progress import Progress
    prog = Progress("demo", t_max, disable=args.quiet, every_s=5.0)

    def progress(t, st, best):
        counts = {}
        for s_ in st.values():
            counts[s_ or "-"] = counts.get(s_ or "-", 0) + 1
        short = {"INITIAL_LOITER": "IL", "CRUISE": "CR", "COLLISION_AVOIDANCE": "CA", "FINAL_APPROACH": "FA",
                 "ON_CIRCLE": "ON"}
        txt = " ".join(f"{short.get(k_, k_)}:{n}" for k_, n in sorted(counts.items()))
        prog.update(t, f"{txt} sep {best[0]:.0f} m")

    if backend is not None:
        console.print(f"on {flown_on}: takeoff first, t = 0 at the handover")
    interrupted = False
    swarm = Swarm(sc, out, speedup=args.speedup, backend=backend)
    try:
        swarm.start()
        with prog:
            res = fly(swarm, t_max, args.settle_s, progress)
    except KeyboardInterrupt:
        interrupted = True
        res = None
    except RuntimeError as exc:    # the ArduPlane harness could not bring the swarm up
        if backend is None:
            raise
        sys.stderr.write(f"orbit demo: error: {exc}\n")
        return EXIT_FAIL
    finally:
        rtf = swarm.sitl.achieved_speedup
        swarm.stop()
    rows = read_trajectory(out / "truth.csv")
    sim_error = getattr(swarm.sitl, "error", None)
    if not rows:
        console.print("[red]no truth recorded[/]" + (f": {sim_error}" if sim_error else ""))
        return EXIT_FAIL
    if sim_error:
        console.print(f"[red]simulator error[/]: {sim_error}")
    write_trajectory(out / "trajectory.csv", rows)
    bad_cmds, n_cmds = command_bound_violations(swarm)
    # bounds are checked on the commands; the truth's course rate is a measurement of a real airframe
    # (roll overshoot at transitions, and the autopilot's own loiter before engagement)
    summary = summarize(rows, sc.params, bound_violations=bad_cmds)
    w_max = sc.params.airframe.omega_max_radps
    summary["run"]["commands"] = n_cmds
    summary["run"]["truth_course_rate_max_radps"] = round(max(abs(r[6]) for r in rows if r[7]), 4) \
        if any(r[7] for r in rows) else None
    summary["run"]["truth_samples_course_rate_over_1p1_omega_max"] = sum(
        1 for r in rows if r[7] and abs(r[6]) > 1.1 * w_max)
    summary["run"]["scenario"] = sc.name
    summary["run"]["source"] = ("jsbsim+companions" if backend is None else
                                "px4-sih+companions" if px4 else f"arduplane-{args.fdm}+companions")
    summary["run"]["scale_k"] = k
    summary["run"]["speedup_requested"] = args.speedup
    summary["run"]["speedup_achieved"] = round(rtf, 2)
    if sim_error:
        summary["run"]["simulator_error"] = sim_error
        summary["run"]["ok"] = False
    if res is not None:
        summary["run"]["wall_s"] = round(res["wall_s"], 1)
        summary["run"]["companions_died"] = res["dead"]
        if res["dead"]:
            summary["run"]["ok"] = False
    write_summary(out / "summary.json", summary)
    if not args.no_plots:
        plot(out, rows, sc.params, summary, sc.name)
    print_table(summary, out)
    if res is not None:
        console.print(f"wall {res['wall_s']:.0f} s, achieved speedup {rtf:.1f}x"
                      + (f", companions died: {res['dead']} (see {out}/uavN/stderr.log)" if res["dead"] else ""))
    if interrupted:
        return 130
    return EXIT_OK if summary["run"]["ok"] else EXIT_FAIL


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="orbit demo", description=__doc__.splitlines()[0])
    add_arguments(p)
    try:
        return run(p.parse_args(argv))
    except ConfigError as exc:
        sys.stderr.write(f"orbit demo: error: {exc}\n")
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
