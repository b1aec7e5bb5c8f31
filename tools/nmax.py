#!/usr/bin/env python3
"""N_max: the largest N the kinematic simulator brings onto the circle from a ring of starts.

    python tools/nmax.py [--safety-distance-m 30] [--clearance-c 2] [--n-max 60] [--nominal-turn-fraction 1.0]
                         [--strategy paper|fast] [--perturbed K]

For each N, N UAVs start evenly on a ring (each heading straight in; the ring grows with N so
Assumption 1 holds) with the paper's parameters; the run counts when every UAV is on the circle
within t_max with no pair closer than the safety distance. Prints a line per N and N_max (the
largest N of an unbroken run of successes from N = 2).

``--perturbed K``: instead of the plain ring, K seeded perturbed rings per N
(:func:`sitl.generate.perturbed_ring_starts`: each UAV pushed out by up to half the ring radius, its
heading turned by up to 0.5 rad), N counting only when all K succeed. On the plain ring every UAV
reaches the circle at once, and the ``fast`` strategy lets them all commit in the same tick, so the
plain ring does not test its clearance rule; staggered arrivals do.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.law.params import LawParams  # noqa: E402
from companion.scenario import clearance_n_max  # noqa: E402
from sitl.generate import ring_params, ring_scenario  # noqa: E402
from sitl.kinematic import simulate  # noqa: E402



def trial(n: int, params: LawParams, t_max_s: float, seed: int | None = None) -> tuple[bool, str]:
    r = simulate(ring_scenario(n, params, seed, t_max_s), record=False)
    on = len({tr.uav_id for tr in r.transitions if tr.mode == "ON_CIRCLE"})
    ok = on == n and r.violation_steps == 0 and r.bound_violations == 0
    ring = "ring" if seed is None else f"perturbed ring seed {seed}"
    return ok, f"N={n:3d} {ring}: {on:3d} on circle by {r.t_end_s:6.0f} s, min separation {r.min_sep_m:7.1f} m"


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
    ap.add_argument("--perturbed", type=int, default=0, metavar="K",
                    help="K seeded perturbed rings per N instead of the plain ring (staggered arrivals)")
    a = ap.parse_args()
    coord = {"clearance_c": a.clearance_c, "strategy": a.strategy}
    if a.safety_distance_m is not None:
        coord["safety_distance_m"] = a.safety_distance_m
    if a.nominal_turn_fraction is not None:
        coord["nominal_turn_fraction"] = a.nominal_turn_fraction
    params = ring_params(coord)
    best = 1
    if a.perturbed < 0:
        ap.error("--perturbed: must be >= 0 (0 = the plain ring)")
    for n in range(2, a.n_max + 1):
        ok = True
        for seed in (range(a.perturbed) if a.perturbed else [None]):
            good, line = trial(n, params, a.t_max_s, seed)
            print(line + ("" if good else "   <- fails"), flush=True)
            ok = ok and good
        if not ok:
            break
        best = n
    print(f"N_max = {best} (c = {a.clearance_c:g}, safety distance {params.safety_distance_m:g} m, "
          f"strategy {a.strategy}, {f'{a.perturbed} perturbed rings per N' if a.perturbed else 'plain ring'}, "
          f"clearance capacity {clearance_n_max(params)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
