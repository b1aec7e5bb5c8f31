"""``orbit demo [SCENARIO] [--speedup K] [--strategy paper|fast] [--out DIR]``: the swarm flying end to end.

JSBSim SITL (in this process, one thread: :class:`sitl.jsbsim.server.SitlServer`) + the peer-radio
relay (a subprocess: ``python -m sitl.peer_radio``) + one companion per UAV (real OS processes:
``python -m companion.process --engage``; :mod:`sitl.swarm_harness`), all on 127.0.0.1. Progress shows the UAVs per state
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
import sys

from companion.law.params import STRATEGIES, ConfigError
from companion.scenario import Scenario, load_scenario

from .scaling import (AIRFRAME_TURN_FRACTION, auto_scale, coordination_dict, for_airframe,  # noqa: F401
                      scale_scenario, swarm_dict)
from .swarm_harness import DEFAULT_SPEEDUP, Swarm, command_bound_violations, fly  # noqa: F401

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT = 0, 1, 2


# ----------------------------------------------------------------------------- CLI

def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    from companion.argcheck import real
    p.add_argument("scenario", nargs="?", default=None,
                   help="scenario YAML (default: the bundled paper scenario; with --autopilot px4 the bundled "
                        "3-UAV PX4 scenario, sitl/px4/scenarios/px4_3uav.yaml)")
    p.add_argument("--speedup", type=real(0, 100, lo_open=True, example=f"{DEFAULT_SPEEDUP:g}"), default=None,
                   help=f"sim seconds per wall second (default {DEFAULT_SPEEDUP:g}: every companion keeps its "
                        f"guidance rate on a 2-core machine with 10 UAVs; {PX4_DEFAULT_SPEEDUP:g} with --autopilot px4)")
    p.add_argument("--out", default="out/demo", help="output directory (default out/demo)")
    p.add_argument("--scale", type=real(0, 100, lo_open=True, example="2"), default=None,
                   help="geometric scale k (lengths and speeds x k); default: automatic (paper: 2)")
    p.add_argument("--t-max-s", type=real(0, 1e6, lo_open=True, example="4000"), default=None, help="stop after this much sim time (default: the scenario's)")
    p.add_argument("--settle-s", type=real(0, 1e6, example="60"), default=60.0, help="stop this long after all are ON_CIRCLE (default 60)")
    p.add_argument("--strategy", default=None, metavar="NAME",
                   help="coordination strategy, overriding the scenario's coordination.strategy: paper or fast")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--autopilot", choices=("imitation", "arduplane", "px4"), default="imitation",
                   help="imitation: the JSBSim stand-in (default); arduplane: real ArduPlane SITL (sitl/ardupilot); "
                        "px4: real PX4 SIH SITL through MAVSDK (sitl/px4; --speedup = PX4_SIM_SPEED_FACTOR, default 2)")
    p.add_argument("--px4", default=None, metavar="PATH", help="the px4-sitl launcher (default $ORBIT_PX4)")
    p.add_argument("--px4-logs", action="store_true",
                   help="keep each PX4's flight log as OUT/uavN/px4.ulg (100-350 MB each; orbit analyze OUT reads them)")
    p.add_argument("--arduplane", default=None, metavar="PATH", help="ArduPlane SITL binary (default $ORBIT_ARDUPLANE)")
    p.add_argument("--fdm", choices=("jsbsim", "plane"), default="jsbsim",
                   help="with --autopilot arduplane: our JSBSim airframe (default) or ArduPilot's builtin plane")
    return p


#: what one core carries in the demo: companions x speedup (10 UAVs at 8x on 2 cores keep their rate)
DEMO_LOAD_PER_CORE = 40.0
#: companion processes per core before memory and scheduling, not the law, limit the demo
DEMO_UAVS_PER_CORE = 15
#: PX4 SITL instances x speed factor per core: 3 PX4 at 2-3x flew on 2 cores; 10 at 2x did not arm in time
PX4_LOAD_PER_CORE = 4.5
PX4_DEFAULT_SPEEDUP = 2.0


def check_machine(n_uavs: int, speedup: float, px4: bool = False) -> None:
    """Refuse a demo this machine can't fly at its guidance rate (one Python process per UAV; with
    ``px4`` one PX4 SITL per UAV too, the heavier part)."""
    import os
    cores = os.cpu_count() or 1
    if px4 and n_uavs * speedup > PX4_LOAD_PER_CORE * cores:
        most = int(PX4_LOAD_PER_CORE * cores / speedup)
        raise ConfigError("--autopilot px4", f"{n_uavs} PX4 SITL at {speedup:g}x are more than {cores} cores run "
                          f"(about {PX4_LOAD_PER_CORE:g} instance x speed per core)",
                          f"fly at most {most} UAVs at {speedup:g}x, or --speedup "
                          f"{max(0.5, math.floor(PX4_LOAD_PER_CORE * cores / n_uavs * 2) / 2):g} or less")
    if n_uavs > DEMO_UAVS_PER_CORE * cores:
        raise ConfigError("uavs", f"{n_uavs} UAVs need {n_uavs} companion processes; this machine has {cores} cores "
                          f"(at most {DEMO_UAVS_PER_CORE * cores} here)",
                          "fly fewer UAVs in the demo, or use orbit simulate for large swarms")
    if n_uavs * speedup > DEMO_LOAD_PER_CORE * cores:
        ok = DEMO_LOAD_PER_CORE * cores / n_uavs
        raise ConfigError("--speedup", f"{n_uavs} UAVs at {speedup:g}x is more than {cores} cores keep at the guidance "
                          f"rate", f"use --speedup {max(0.5, math.floor(ok * 2) / 2):g} or less")


def with_strategy(sc: Scenario, strategy: str | None) -> Scenario:
    """The scenario with ``coordination.strategy`` replaced (``--strategy``; None keeps the file's)."""
    if strategy is None:
        return sc
    if strategy not in STRATEGIES:
        raise ConfigError("--strategy", f"unknown strategy {strategy!r}", "use one of: " + ", ".join(STRATEGIES))
    from dataclasses import replace
    p = sc.params
    return replace(sc, params=type(p)(p.airframe, p.circle, replace(p.coordination, strategy=strategy)))


def run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from companion.field.record import plot, print_table, read_trajectory, summarize, write_summary, write_trajectory

    px4 = getattr(args, "autopilot", "imitation") == "px4"
    if args.speedup is None:
        args.speedup = PX4_DEFAULT_SPEEDUP if px4 else DEFAULT_SPEEDUP
    if not (math.isfinite(args.speedup) and args.speedup > 0):
        raise ConfigError("--speedup", f"must be > 0, got {args.speedup:g}", f"use e.g. {DEFAULT_SPEEDUP:g}")
    if px4 and args.scenario is None:
        from .px4.demo import BUNDLED_SCENARIO
        args.scenario = str(BUNDLED_SCENARIO)
    sc0 = with_strategy(load_scenario(args.scenario), getattr(args, "strategy", None))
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
    from companion.argcheck import out_dir
    from companion.scenario import check_starts
    warnings = check_starts(sc0)
    check_machine(len(sc.uavs), args.speedup, px4)
    backend = None
    if getattr(args, "autopilot", "imitation") == "arduplane":
        from .ardupilot.swarm import backend_factory
        backend = backend_factory(args.arduplane, args.fdm)   # ConfigError for a missing/bad binary
    elif px4:
        from .px4.backend import backend_factory as px4_backend
        backend = px4_backend(args.px4, keep_logs=getattr(args, "px4_logs", False))
    out = out_dir(args.out, "--out")
    t_max = args.t_max_s or sc.sim.t_max_s
    console = Console(stderr=True, soft_wrap=True)   # no wrap at 80 columns when piped
    kc = sc.params.coordination
    strategy = kc.strategy + (f" (arcs at {kc.fast_arc_turn_fraction:g} omega_max)" if kc.strategy == "fast" else "")
    flown_on = "JSBSim" if backend is None else ("real PX4 SIH SITL" if px4 else f"real ArduPlane SITL ({args.fdm} physics)")
    console.print(f"[bold]orbit demo[/] {sc0.name}: {len(sc.uavs)} UAVs on {flown_on}, scale k={k:g} "
                  f"(v_c {a.v_c_mps:g} m/s, R_o {sc.params.circle.radius_m:g} m, R_l {sc.params.r_l_m:g} m at "
                  f"{sc.params.coordination.nominal_turn_fraction:g} omega_max), strategy {strategy}, "
                  f"speedup {args.speedup:g}, out {out}/")
    for w in warnings:
        console.print(f"[yellow]warning[/]: {w}")
    from companion.progress import Progress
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
    source = ("jsbsim+companions" if backend is None else
              "px4-sih+companions" if px4 else f"arduplane-{args.fdm}+companions")
    if not rows:        # (the takeoff failed): the summary still says why, for scripts and tests
        console.print("[red]no truth recorded[/]" + (f": {sim_error}" if sim_error else ""))
        write_summary(out / "summary.json", {"run": {
            "ok": False, "scenario": sc.name, "source": source, "strategy": sc.params.coordination.strategy,
            "simulator_error": str(sim_error) if sim_error else "no truth recorded"}})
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
    summary["run"]["source"] = source
    summary["run"]["scale_k"] = k
    summary["run"]["strategy"] = sc.params.coordination.strategy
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
