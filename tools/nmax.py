#!/usr/bin/env python3
"""N_max: the largest N the kinematic simulator brings onto the circle from a ring of starts.

    python tools/nmax.py [--safety-distance-m 30] [--clearance-c 2] [--n-max 60] [--nominal-turn-fraction 1.0]
                         [--strategy paper|fast]

For each N, N UAVs start evenly on a ring (each heading straight in; the ring grows with N so
Assumption 1 holds) with the paper's parameters; the run counts when every UAV is on the circle
within t_max with no pair closer than the safety distance. Prints a line per N and N_max (the
largest N of an unbroken run of successes from N = 2).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.law.params import LawParams  # noqa: E402
from sitl.generate import make_scenario, ring_starts  # noqa: E402
from sitl.kinematic import simulate  # noqa: E402

AIRFRAME = {"v_c_mps": 10.0, "v_min_mps": 8.0, "v_max_mps": 12.0, "omega_max_radps": 0.1, "r_uav_m": 1.5}


def trial(n: int, params: LawParams, t_max_s: float) -> tuple[bool, str]:
    sc = make_scenario(f"ring-{n}", params, ring_starts(n, params), dt_s=0.1, t_max_s=t_max_s, settle_s=0.0)
    r = simulate(sc)
    on = len({tr.uav_id for tr in r.transitions if tr.mode == "ON_CIRCLE"})
    ok = on == n and r.violation_steps == 0 and r.bound_violations == 0
    return ok, f"N={n:3d}: {on:3d} on circle by {r.t_end_s:6.0f} s, min separation {r.min_sep_m:7.1f} m"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--safety-distance-m", type=float, default=None)
    ap.add_argument("--clearance-c", type=float, default=2.0)
    ap.add_argument("--n-max", type=int, default=60)
    ap.add_argument("--t-max-s", type=float, default=8000.0)
    ap.add_argument("--nominal-turn-fraction", type=float, default=None,
                    help="loiters planned at this fraction of omega_max (default: the law's default, 0.8; "
                         "1.0 = the paper's ideal)")
    ap.add_argument("--strategy", choices=("paper", "fast"), default="paper", help="coordination strategy")
    a = ap.parse_args()
    coord = {"clearance_c": a.clearance_c, "strategy": a.strategy}
    if a.safety_distance_m is not None:
        coord["safety_distance_m"] = a.safety_distance_m
    if a.nominal_turn_fraction is not None:
        coord["nominal_turn_fraction"] = a.nominal_turn_fraction
    params = LawParams.from_dicts(AIRFRAME, {"radius_m": 1000.0}, coord)
    best = 1
    for n in range(2, a.n_max + 1):
        ok, line = trial(n, params, a.t_max_s)
        print(line + ("" if ok else "   <- fails"), flush=True)
        if not ok:
            break
        best = n
    print(f"N_max = {best} (c = {a.clearance_c:g}, safety distance {params.safety_distance_m:g} m, "
          f"strategy {a.strategy})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
