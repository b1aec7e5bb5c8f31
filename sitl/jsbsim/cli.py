"""``orbit sitl SCENARIO.yaml [...]``: JSBSim fixed-wing aircraft speaking MAVLink like ArduPlane.

``add_arguments(parser)`` and ``run(args) -> int`` are wired as the ``sitl`` subcommand; try it
alone with ``python -m sitl.jsbsim.cli``.
"""
from __future__ import annotations

import argparse
import math
import signal
import sys
import time


def _host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"{text!r} is not HOST:PORT (e.g. 127.0.0.1:14550)")
    return host, int(port)


def _param(text: str) -> tuple[int | None, str, float]:
    """``NAME=VALUE`` or ``ID:NAME=VALUE``."""
    left, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"{text!r}: write NAME=VALUE or ID:NAME=VALUE")
    uid: int | None = None
    if ":" in left:
        ids, _, left = left.partition(":")
        if not ids.strip().isdigit():
            raise argparse.ArgumentTypeError(f"{text!r}: the UAV id before ':' must be an integer")
        uid = int(ids)
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: VALUE must be a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r}: VALUE must be finite")
    return uid, left.strip().upper(), v


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from companion.argcheck import integer, real
    parser.add_argument("scenario", nargs="?", default=None,
                        help="scenario YAML (default: the bundled paper scenario)")
    parser.add_argument("--speedup", type=real(0, 1000, example="1"), default=1.0,
                        help="sim seconds per wall second (default 1; 0 = as fast as possible)")
    parser.add_argument("--wind-mps", type=real(0, 60, example="5"), default=None, help="steady wind speed, m/s (overrides the scenario)")
    parser.add_argument("--wind-from-deg", type=real(-360, 360, example="270"), default=None,
                        help="direction the wind blows FROM, degrees clockwise from North")
    parser.add_argument("--turbulence", type=real(0, 7, example="3"), default=None, help="Dryden turbulence severity 0..7")
    parser.add_argument("--seed", type=integer(0, 2 ** 31 - 1, example="1"), default=None, help="turbulence seed")
    parser.add_argument("--base-port", type=integer(1, 65535, example="5760"), default=5760,
                        help="UDP port of the first aircraft; aircraft i uses base+10*i (default 5760)")
    parser.add_argument("--push", "--out", dest="out", type=_host_port, action="append", default=[], metavar="HOST:PORT",
                        help="also push every aircraft's telemetry to HOST:PORT (repeatable)")
    parser.add_argument("--mode", default="LOITER", help="start mode (name or ArduPlane number; default LOITER)")
    parser.add_argument("--start", choices=("airborne", "disarmed"), default="airborne",
                        help="airborne: flying, armed, in --mode (default); disarmed: parked on the ground at the "
                             "scenario position, disarmed, in --mode (as a real ArduPlane after boot)")
    parser.add_argument("--turn-efficiency", type=float, default=None, metavar="F",
                        help="course rate / coordinated rate g tan(phi)/V the airframe achieves for a commanded "
                             "bank (parameter SIM_TURN_EFF, 0.2..1.5; default 1.0; ArduPilot's plane model ~0.75)")
    parser.add_argument("--param", type=_param, action="append", default=[], metavar="[ID:]NAME=VALUE",
                        help="set a parameter at start for every aircraft, or for UAV ID (repeatable)")
    parser.add_argument("--out-dir", default=None, help="write DIR/truth.csv")
    parser.add_argument("--sample-s", type=real(0, 1000, lo_open=True, example="0.5"), default=0.5, help="truth sample period, s of sim time")
    parser.add_argument("--duration-s", type=real(0, 1e7, lo_open=True, example="600"), default=None, help="stop after this much sim time")
    parser.add_argument("--physics-hz", type=real(50, 1000, example="120"), default=120.0,
                        help="JSBSim rate, 50..1000 Hz (default 120; lower diverges)")
    parser.add_argument("--processes", type=integer(1, 64, example="2"), default=1,
                        help="split the aircraft over P processes (contiguous blocks; ports unchanged; default 1)")
    parser.add_argument("--part", default=None, help=argparse.SUPPRESS)   # K/P: one child of --processes


def field_ready_params(scenario) -> dict[str, float]:
    """What a field team sets before a sortie (tools/checklists/) and ``orbit preflight`` checks, so
    the SITL's aircraft start prepared: link-loss failsafe to RTL, a circle fence around the circle,
    every loiter and every start, and a ceiling above the mission altitude. The SITL's own defaults
    stay ArduPlane's (no failsafe, no fence); ``--param`` overrides any of these."""
    p = scenario.params
    cx, cy = p.circle.center_m
    far = max(math.hypot(u.x_m, u.y_m) for u in scenario.uavs)       # homes are near the origin or the starts
    reach = math.hypot(cx, cy) + p.circle.radius_m + p.safety_distance_m + 4 * p.r_l_m
    radius = min(10000.0, math.ceil((far + reach) / 50.0) * 50.0 + 100.0)
    alt = max([scenario.mission_alt_m] + [u.alt_m for u in scenario.uavs if u.alt_m is not None])
    return {"THR_FAILSAFE": 1, "FS_LONG_ACTN": 1, "FENCE_ENABLE": 1, "FENCE_TYPE": 7, "FENCE_ACTION": 1,
            "FENCE_RADIUS": radius, "FENCE_ALT_MAX": min(1000.0, max(100.0, alt + 50.0))}


def _err(text: str) -> int:
    print(f"orbit sitl: error: {text}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    from companion.law.params import ConfigError
    from companion.scenario import load_scenario

    from .server import SitlError, SitlServer, WindSpec

    from companion.argcheck import out_dir
    from companion.scenario import check_starts

    try:
        scenario = load_scenario(args.scenario)
        for w in check_starts(scenario):
            print(f"orbit sitl: warning: {w}", file=sys.stderr)
        if args.out_dir is not None and args.part is None:
            out_dir(args.out_dir, "--out-dir")
    except ConfigError as exc:
        return _err(str(exc))
    w = scenario.wind
    wind = WindSpec(w.speed_mps if args.wind_mps is None else args.wind_mps,
                    w.from_deg if args.wind_from_deg is None else args.wind_from_deg % 360.0,
                    w.turbulence if args.turbulence is None else args.turbulence,
                    w.seed if args.seed is None else args.seed)
    if not (math.isfinite(wind.speed_mps) and wind.speed_mps >= 0):
        return _err(f"--wind-mps {wind.speed_mps}: must be a finite speed >= 0 (fix: e.g. --wind-mps 5)")
    if not (0 <= wind.turbulence <= 7):
        return _err(f"--turbulence {wind.turbulence}: must be a Dryden severity 0..7 (fix: use 0 to 7)")
    if not 1 <= args.base_port <= 65535 - 10 * (len(scenario.uavs) - 1):
        return _err(f"--base-port {args.base_port}: out of range for {len(scenario.uavs)} aircraft (fix: e.g. 5760)")
    if not (math.isfinite(args.speedup) and args.speedup >= 0):
        return _err(f"--speedup {args.speedup}: must be >= 0 (fix: 1 for real time, 0 for max speed)")
    if args.duration_s is not None and not args.duration_s > 0:
        return _err(f"--duration-s {args.duration_s}: must be > 0 (fix: e.g. --duration-s 600)")
    if args.turn_efficiency is not None and not (math.isfinite(args.turn_efficiency)
                                                  and 0.2 <= args.turn_efficiency <= 1.5):
        return _err(f"--turn-efficiency {args.turn_efficiency}: must be 0.2..1.5 (fix: e.g. --turn-efficiency 0.75)")
    if not 1 <= args.processes <= max(1, len(scenario.uavs)):
        return _err(f"--processes {args.processes}: must be 1..{len(scenario.uavs)} (fix: e.g. --processes 2)")
    if args.processes > 1 and args.part is None:
        return _run_parts(args, len(scenario.uavs))
    only, truth_name = None, "truth.csv"
    if args.part is not None:
        k, n = (int(x) for x in args.part.split("/"))
        only = _block(len(scenario.uavs), k, n)
        truth_name = f"truth-part{k}.csv"
    p_all: dict[str, float] = field_ready_params(scenario)
    p_id: dict[int, dict[str, float]] = {}
    for uid, name, value in args.param:
        (p_all if uid is None else p_id.setdefault(uid, {}))[name] = value
    try:
        server = SitlServer(scenario, speedup=args.speedup, base_port=args.base_port, wind=wind, params=p_all,
                            params_by_id=p_id, mode=args.mode, out_dir=args.out_dir, sample_s=args.sample_s,
                            outs=args.out, duration_s=args.duration_s, physics_hz=args.physics_hz,
                            only_indices=only, truth_name=truth_name, start=args.start,
                            turn_efficiency=args.turn_efficiency)
        server.build()
    except (SitlError, ConfigError) as exc:
        return _err(str(exc))
    except OSError as exc:
        return _err(f"--out-dir {args.out_dir}: {exc.strerror} (fix: give a writable folder)")

    print(f"orbit sitl: {len(server.vehicles)} JSBSim aircraft (orbit_trainer), scenario {scenario.name}, "
          f"speedup {args.speedup:g}, wind {wind.speed_mps:g} m/s from {wind.from_deg:g} deg, turbulence {wind.turbulence:g}"
          + (", parked on the ground, disarmed" if args.start == "disarmed" else "")
          + (f", turn efficiency {args.turn_efficiency:g}" if args.turn_efficiency is not None else ""))
    print(f"{'UAV':>4} {'SYSID':>5}  {'ENDPOINT (udpin)':<22} {'MODE':<8}")
    for uid, sysid, ep, mode in server.endpoints():
        print(f"{uid:>4} {sysid:>5}  {ep:<22} {mode:<8}")
    print("connect e.g. with  mavutil.mavlink_connection('udpout:" + server.endpoints()[0][2] + "')   Ctrl-C stops")
    sys.stdout.flush()

    def _stop(signum, frame):  # noqa: ARG001
        server.request_stop()

    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    wall0 = time.monotonic()
    try:
        server.run()
    except KeyboardInterrupt:
        pass
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        server.stop()
    wall = time.monotonic() - wall0
    print(f"orbit sitl: stopped at t={server.t_s:.1f} s sim after {wall:.1f} s wall "
          f"(achieved {server.t_s / wall if wall > 0 else 0:.1f}x)")
    bad = [v.uav_id for v in server.vehicles if not v.model.healthy]
    if bad:
        print(f"orbit sitl: warning: the model of UAV(s) {bad} diverged (non-finite state)", file=sys.stderr)
    return 0


def _block(n: int, k: int, parts: int) -> range:
    """Aircraft indices of part k of ``parts`` (contiguous, sizes differing by at most one)."""
    lo = k * n // parts
    return range(lo, (k + 1) * n // parts)


def _run_parts(args: argparse.Namespace, n: int) -> int:
    """``--processes P``: one child process per block of aircraft, each paced by its own sim clock at
    the same speedup (like several ArduPilot SITL instances); their truth files merged at the end."""
    import csv
    import subprocess
    from pathlib import Path

    base = [sys.executable, "-m", "sitl.jsbsim.cli"]
    # rebuild the child's arguments from the parsed ones (the parent may have been called as `orbit sitl`)
    child = ([args.scenario] if args.scenario else []) + ["--speedup", str(args.speedup), "--base-port",
                                                          str(args.base_port), "--mode", str(args.mode),
                                                          "--sample-s", str(args.sample_s),
                                                          "--physics-hz", str(args.physics_hz),
                                                          "--start", args.start]
    for opt, val in (("--wind-mps", args.wind_mps), ("--wind-from-deg", args.wind_from_deg),
                     ("--turbulence", args.turbulence), ("--seed", args.seed), ("--out-dir", args.out_dir),
                     ("--duration-s", args.duration_s), ("--turn-efficiency", args.turn_efficiency)):
        if val is not None:
            child += [opt, str(val)]
    for host, port in args.out:
        child += ["--push", f"{host}:{port}"]
    for uid, name, value in args.param:
        child += ["--param", (f"{uid}:" if uid is not None else "") + f"{name}={value!r}"]
    procs = [subprocess.Popen(base + child + ["--part", f"{k}/{args.processes}"]) for k in range(args.processes)]

    def _stop(signum, frame):  # noqa: ARG001
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        codes = [p.wait() for p in procs]
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _stop(None, None)
    if args.out_dir is not None:
        out = Path(args.out_dir)
        rows = []
        for k in range(args.processes):
            f = out / f"truth-part{k}.csv"
            if f.is_file():
                with open(f, newline="") as fh:
                    r = csv.reader(fh)
                    next(r, None)
                    rows.extend(r)
        rows.sort(key=lambda r: (float(r[0]), int(r[1])))
        with open(out / "truth.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t", "id", "x", "y", "theta", "v", "omega", "state"])
            w.writerows(rows)
    return max(codes)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="orbit sitl", description=__doc__.splitlines()[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
