"""Real ArduPlane SITL swarm: real-time factor with N aircraft and their companions (not a test).

    ORBIT_ARDUPLANE=PATH python tools/bench_ardupilot.py [--n 3 10] [--fdm jsbsim plane] [--sim-s 60]

For each (N, physics): the paper scenario scaled as ``orbit demo`` flies it (x2: 20 m/s, R_o 2 km),
its first N UAVs, one ``arduplane`` + one companion per UAV + the relay, as fast as it goes
(``--speedup`` request, default 50: JSBSim physics paced by nothing but the lockstep; builtin
plane: ``arduplane --speedup 50``). Reports the wall time of the takeoff (boot to handover), the
achieved sim/wall factor over ``--sim-s`` of flight after the handover, and what the companions
did: loiter radius in INITIAL_LOITER (median v/|omega| of the truth) against R_l, the radius error
where each joined the circle (first ON_CIRCLE sample), and refused
commands (COMMAND_ACK != ACCEPTED) in their decision logs.
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl.demo import Swarm, auto_scale, for_airframe, scale_scenario  # noqa: E402
from companion.scenario import load_scenario, parse_scenario  # noqa: E402
from sitl.ardupilot.swarm import backend_factory  # noqa: E402


def first_n(sc, n):
    raw = dict(sc.raw)
    raw["uavs"] = [dict(u) for u in raw["uavs"][:n]]
    return parse_scenario(raw, sc.name)


def one(n: int, fdm: str, sim_s: float, speedup: float, binary: str | None) -> dict:
    sc0 = load_scenario(None)
    sc = for_airframe(scale_scenario(first_n(sc0, n), auto_scale(sc0)))    # as orbit demo flies it
    out = Path(tempfile.mkdtemp(prefix=f"bench_ap_{fdm}{n}_"))
    w0 = time.monotonic()
    swarm = Swarm(sc, out, speedup=speedup, backend=backend_factory(binary, fdm))
    try:
        swarm.start()
        w1 = time.monotonic()
        t_start = swarm.sitl.t_s
        while swarm.sitl.t_s - t_start < sim_s and swarm.sitl.error is None and not swarm.dead_companions():
            time.sleep(0.2)
        w2 = time.monotonic()
        t_end = swarm.sitl.t_s
        states = swarm.states()
    finally:
        swarm.stop()
    radii, refused, arrival = [], {}, {}
    r_o = sc.params.circle.radius_m
    for line in (out / "truth.csv").read_text().splitlines()[1:]:
        t, i, x, y, th, v, om, st = line.split(",")
        if st == "INITIAL_LOITER" and abs(float(om)) > 0.05:
            radii.append(float(v) / abs(float(om)))
        if st == "ON_CIRCLE" and i not in arrival:      # radius error where it joined the circle
            arrival[i] = round(math.hypot(float(x), float(y)) - r_o, 1)
    for uid in swarm.companion_ids:
        p = swarm.log_dir(uid) / "decisions.jsonl"
        for line in p.read_text().splitlines() if p.exists() else []:
            d = json.loads(line)
            if "refused" in str(d.get("event")) or "timeout" in str(d.get("event")):
                key = f"{d.get('event')}: {str(d.get('reason', ''))[:60]}"
                refused[key] = refused.get(key, 0) + 1
    return {"n": n, "fdm": fdm, "takeoff_wall_s": round(w1 - w0, 1), "sim_s": round(t_end - t_start, 1),
            "wall_s": round(w2 - w1, 1), "rtf": round((t_end - t_start) / (w2 - w1), 2) if w2 > w1 else None,
            "r_l_m": round(sc.params.r_l_m, 1),
            "loiter_radius_median_m": round(statistics.median(radii), 1) if radii else None,
            "arrival_radius_error_m": arrival, "states_at_end": states, "refused_acks": refused, "out": str(out)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[3, 10])
    ap.add_argument("--fdm", nargs="+", default=["jsbsim", "plane"], choices=["jsbsim", "plane"])
    ap.add_argument("--sim-s", type=float, default=60.0)
    ap.add_argument("--speedup", type=float, default=50.0)
    ap.add_argument("--arduplane", default=None)
    a = ap.parse_args()
    rows = []
    for fdm in a.fdm:
        for n in a.n:
            r = one(n, fdm, a.sim_s, a.speedup, a.arduplane)
            rows.append(r)
            print(json.dumps(r), flush=True)
    print(f"\n{'physics':<8} {'N':>3} {'takeoff wall s':>15} {'sim s':>7} {'wall s':>7} {'RTF':>6} "
          f"{'R_l':>6} {'loiter r':>9}")
    for r in rows:
        print(f"{r['fdm']:<8} {r['n']:>3} {r['takeoff_wall_s']:>15} {r['sim_s']:>7} {r['wall_s']:>7} {r['rtf']:>6} "
              f"{r['r_l_m']:>6} {str(r['loiter_radius_median_m']):>9}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
