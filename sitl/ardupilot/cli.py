"""``orbit sitl SCENARIO [--autopilot imitation|arduplane|px4] [--arduplane PATH] [--px4 PATH] [--fdm jsbsim|plane] ...``

The ``sitl`` subcommand: ``--autopilot imitation`` (default) is :mod:`sitl.jsbsim.cli` unchanged;
``--autopilot arduplane`` flies one real ArduPlane SITL per scenario UAV (:mod:`sitl.ardupilot.swarm`),
takes them off to a loiter at the mission altitude, prints each one's companion and GCS endpoints,
and runs until Ctrl-C, SIGTERM or ``--duration-s``; ``--autopilot px4`` does the same with one real
PX4 SIH SITL per UAV (:mod:`sitl.px4.cli`).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys

from sitl.jsbsim import cli as imitation


def add_arguments(parser: argparse.ArgumentParser) -> None:
    imitation.add_arguments(parser)
    parser.add_argument("--autopilot", choices=("imitation", "arduplane", "px4"), default="imitation",
                        help="imitation: JSBSim with Python stand-in loops (default); arduplane: real ArduPlane SITL; "
                             "px4: real PX4 SIH SITL (--speedup = PX4_SIM_SPEED_FACTOR)")
    parser.add_argument("--px4", default=None, metavar="PATH",
                        help="the px4-sitl launcher (default $ORBIT_PX4); with --autopilot px4")
    parser.add_argument("--arduplane", default=None, metavar="PATH",
                        help="ArduPlane SITL binary (default $ORBIT_ARDUPLANE); with --autopilot arduplane")
    parser.add_argument("--fdm", choices=("jsbsim", "plane"), default="jsbsim",
                        help="with --autopilot arduplane: our JSBSim airframe through ArduPilot's JSON interface "
                             "(default) or ArduPilot's builtin plane model")


def run(args: argparse.Namespace) -> int:
    if getattr(args, "autopilot", "imitation") == "px4":
        from sitl.px4.cli import run as run_px4
        return run_px4(args)
    if getattr(args, "autopilot", "imitation") != "arduplane":
        return imitation.run(args)
    from companion.law.params import ConfigError
    from companion.scenario import load_scenario

    from .launcher import resolve_binary
    from .swarm import ArduPlaneSwarm, HarnessError
    from ..procs import StopOnSignal, run_until_stopped

    binary = resolve_binary(args.arduplane)       # ConfigError -> one line, exit 2
    sc = load_scenario(args.scenario)
    w = sc.wind
    wind = dataclasses.replace(w, speed_mps=w.speed_mps if args.wind_mps is None else args.wind_mps,
                               from_deg=w.from_deg if args.wind_from_deg is None else args.wind_from_deg % 360.0,
                               turbulence=w.turbulence if args.turbulence is None else args.turbulence,
                               seed=w.seed if args.seed is None else args.seed)
    if not (math.isfinite(wind.speed_mps) and wind.speed_mps >= 0 and 0 <= wind.turbulence <= 7):
        raise ConfigError("--wind-mps/--turbulence", "wind must be >= 0 m/s and turbulence 0..7", "e.g. --wind-mps 5")
    sc = dataclasses.replace(sc, wind=wind)
    if not (math.isfinite(args.speedup) and args.speedup >= 0):
        raise ConfigError("--speedup", f"must be >= 0, got {args.speedup:g}", "1 for real time, 0 for max speed")
    params = {}
    for uid, name, value in args.param:
        if uid is not None:
            raise ConfigError("--param", f"{uid}:{name}: per-UAV parameters are not supported with --autopilot "
                                         "arduplane", "give NAME=VALUE for every aircraft")
        params[name] = value
    out = args.out_dir or "out/sitl-arduplane"
    swarm = ArduPlaneSwarm(sc, binary, out, fdm=args.fdm, speedup=args.speedup, sample_s=args.sample_s, params=params)

    with StopOnSignal() as stop:
        try:
            print(f"orbit sitl: {len(sc.uavs)} ArduPlane SITL ({binary}), physics {args.fdm}, scenario {sc.name}: "
                  f"taking off to {sc.mission_alt_m:g} m ...", flush=True)
            try:
                swarm.build()
            except HarnessError as exc:
                print(f"orbit sitl: error: {exc}", file=sys.stderr)
                return 1
            print(f"{'UAV':>4} {'SYSID':>5}  {'COMPANION --autopilot':<28} {'GCS (TCP)':<16} MODE")
            for v in swarm.vehicles:
                print(f"{v.uav_id:>4} {v.sysid:>5}  {swarm.autopilot_uris[v.uav_id]:<28} "
                      f"tcp:127.0.0.1:{v.proc.spec.mavlink_tcp_port:<6} LOITER")
            print(f"truth: {out}/truth.csv   Ctrl-C stops", flush=True)
            err = run_until_stopped(swarm, stop, args.duration_s)
            if err is not None:
                print(f"orbit sitl: error: {err}", file=sys.stderr)
                return 1
        finally:
            swarm.stop()
    print(f"orbit sitl: stopped at t={swarm.t_s:.1f} s sim (achieved {swarm.achieved_speedup:.1f}x)")
    return 0


def main(argv: list[str] | None = None) -> int:
    from companion.law.params import ConfigError
    parser = argparse.ArgumentParser(prog="orbit sitl", description=__doc__.splitlines()[0])
    add_arguments(parser)
    try:
        return run(parser.parse_args(argv))
    except ConfigError as exc:
        print(f"orbit sitl: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
