#!/usr/bin/env python3
"""The nearest two loops flown at the same time: what the corridor rules' argument needs.

    python tools/loops.py --rings 20-44 --seeds 0-2 [--strategy fast|paper]
    python tools/loops.py --cases 0-9999 [--strategy fast|paper]

A loop (an initial loiter or a collision-avoidance loop) stays on a circle of radius ``R_l``; two
loops flown at once keep ``s`` from each other when their centres are at least ``2 R_l + s`` apart.
For every run this flies the kinematic simulator, reads each UAV's loiter circle from its law every
step, and prints the nearest two circles flown at once, as a fraction of ``2 R_l + s`` (below 1: the
two discs come within ``s``), when, and what each UAV was doing. Two initial circles are left out:
Assumption 1 spaces those only ``2 (R_l + r_uav)`` apart, and neither UAV has decided anything yet.

``--rings``: ``tools/nmax.py --perturbed``'s rings (the paper's airframe, R_o 1 km, c = 2), N in the
range, one per seed. ``--cases``: the README's 10,000-swarm campaign (seed 1, its spread), those cases.
Exit status 1 when some run has two loops within ``s``.
"""
from __future__ import annotations

import argparse
import sys
from multiprocessing import Pool
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl.loops import NearestLoops  # noqa: E402

#: the README's campaign: seed 1, the spec's default spread (campaign_spec.PARAM_DEFAULTS)
CAMPAIGN = {"runs": 10000, "seed": 1}
_CASES: dict[str, list] = {}


def _ring(job: tuple[int, int, str]) -> tuple[str, float, tuple, float]:
    from sitl.generate import ring_params, ring_scenario
    from sitl.kinematic import simulate
    n, seed, strategy = job
    p = ring_params({"clearance_c": 2.0, "strategy": strategy})
    watch = NearestLoops(p)
    r = simulate(ring_scenario(n, p, seed), record=False, observe=watch)
    return f"N={n:3d} seed {seed}", watch.fraction, watch.what, r.min_sep_m / p.safety_distance_m


def _case(job: tuple[int, str]) -> tuple[str, float, tuple, float]:
    from sitl.campaign import case_scenario
    from sitl.campaign_spec import make_cases, make_spec
    from sitl.kinematic import simulate
    i, strategy = job
    if strategy not in _CASES:      # once per worker process
        _CASES[strategy] = make_cases(make_spec({**CAMPAIGN, "strategy": strategy}))
    case = _CASES[strategy][i]
    sc, _, _ = case_scenario(case)
    watch = NearestLoops(sc.params)
    r = simulate(sc, record=False, observe=watch)
    return f"case {i:5d}", watch.fraction, watch.what, r.min_sep_m / sc.params.safety_distance_m


def _span(text: str, name: str) -> range:
    try:
        a, _, b = text.partition("-")
        lo, hi = int(a), int(b or a)
    except ValueError:
        raise ValueError(f"{name} {text!r}: give A-B, two whole numbers (or one)") from None
    if lo < 0 or hi < lo:
        raise ValueError(f"{name} {text!r}: give A-B with 0 <= A <= B")
    return range(lo, hi + 1)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rings", help="perturbed rings of N = A-B UAVs (with --seeds)")
    ap.add_argument("--seeds", default="0-2", help="the rings' seeds, A-B (default 0-2)")
    ap.add_argument("--cases", help="the 10,000-swarm campaign's cases A-B (0-9999)")
    ap.add_argument("--strategy", choices=("paper", "fast"), default="fast")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    if (a.rings is None) == (a.cases is None):
        ap.error("give --rings or --cases")
    try:
        if a.rings is not None:
            fn, jobs = _ring, [(n, s, a.strategy) for n in _span(a.rings, "--rings") for s in _span(a.seeds, "--seeds")]
            if jobs[0][0] < 2:
                raise ValueError(f"--rings {a.rings!r}: N from 2")
        else:
            cases = _span(a.cases, "--cases")
            if cases.stop > CAMPAIGN["runs"]:
                raise ValueError(f"--cases {a.cases!r}: the campaign has cases 0-{CAMPAIGN['runs'] - 1}")
            fn, jobs = _case, [(i, a.strategy) for i in cases]
    except ValueError as exc:
        ap.error(str(exc))
    within, fractions = 0, []
    with Pool(max(1, a.workers)) as pool:
        for label, f, what, sep in pool.imap_unordered(fn, jobs, chunksize=1 if fn is _ring else 20):
            fractions.append(f)
            if f < 1.0:
                within += 1
            if f < 1.0 or fn is _ring:
                print(f"{label}: nearest loops {f:.3f} of 2 R_l + s {what}, closest pass {sep:.2f} of s"
                      + ("  <-- within s" if f < 1.0 else ""), flush=True)
    fractions.sort()
    print(f"{len(jobs)} runs: {within} with two loops within s of each other; nearest "
          + ", ".join(f"{f:.3f}" for f in fractions[:5]))
    return 1 if within else 0


if __name__ == "__main__":
    sys.exit(main())
