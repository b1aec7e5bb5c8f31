"""Fingerprints of kinematic runs: what the law decided (every transition, its time and reason) and
where every UAV flew (every recorded sample), so an optimised simulator or law can be checked
bit for bit against a reference recorded before the optimisation.

    python -m tests.sim_fingerprint --reference > tests/data/sim_reference.json   # re-record (on purpose)
    python -m tests.sim_fingerprint --check      # today's runs against the recorded file, whatever law.py's hash

``--reference`` records with the unoptimised simulator (tests/reference_kinematic.py), the
default with ``sitl.kinematic``. The file also keeps the hash of the law (companion/law/) it was made with.
"""
from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

from companion.law.params import LawParams
from companion.scenario import load_scenario
from sitl.generate import make_scenario, random_starts
from sitl.kinematic import simulate



def law_sha256() -> str:
    """The hash of the whole pure law (every module of companion/law/, in name order)."""
    h = hashlib.sha256()
    for f in sorted((Path(__file__).parents[1] / "companion" / "law").glob("*.py")):
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()

def cases():
    """(name, scenario) pairs: the paper scenario and a few random swarms with other parameters."""
    yield "paper", load_scenario()
    specs = [
        (6, 1, {"v_c_mps": 10.0, "v_min_mps": 8.0, "v_max_mps": 12.0, "omega_max_radps": 0.1, "r_uav_m": 1.5},
         {"radius_m": 800.0}, {"clearance_c": 2.0}, 0.1),
        (8, 2, {"v_c_mps": 20.0, "v_min_mps": 15.0, "v_max_mps": 26.0, "omega_max_radps": 0.2, "r_uav_m": 1.5},
         {"radius_m": 1500.0}, {"clearance_c": 1.7, "safety_distance_m": 20.0}, 0.05),
        (4, 3, {"v_c_mps": 14.0, "v_min_mps": 11.0, "v_max_mps": 17.0, "omega_max_radps": 0.07, "r_uav_m": 1.0},
         {"radius_m": 600.0}, {"clearance_c": 2.5, "safety_distance_m": 8.0}, 0.2),
    ]
    for n, seed, af, circ, coord, dt in specs:
        p = LawParams.from_dicts(af, circ, coord)
        yield f"random-{n}-seed{seed}", make_scenario(f"r{n}", p, random_starts(n, p, seed=seed), dt_s=dt,
                                                      t_max_s=6000.0)


def fingerprint(res) -> dict:
    rows = hashlib.sha256(repr([tuple(r) for r in res.rows]).encode()).hexdigest()
    return {
        "transitions": [[repr(tr.t_s), tr.uav_id, tr.mode, tr.reason] for tr in res.transitions],
        "rows_sha256": rows,
        "n_rows": len(res.rows),
        "t_end_s": repr(res.t_end_s),
        "steps": res.steps,
        "min_sep": [repr(res.min_sep_m), repr(res.min_sep_t_s), list(res.min_sep_pair)],
        "violation_steps": res.violation_steps,
        "bound_violations": res.bound_violations,
    }


def check() -> int:
    """Fingerprints of today's simulator and law against tests/data/sim_reference.json, with and
    without recording, whether or not companion/law/fsm.py changed since it was recorded (a refactored
    law must still decide the same)."""
    ref = json.loads((Path(__file__).parent / "data" / "sim_reference.json").read_text())
    bad = 0
    for name, sc in cases():
        fp, bare = fingerprint(simulate(sc)), fingerprint(simulate(sc, record=False))
        same = fp == ref[name] and all(bare[k] == ref[name][k] for k in ("transitions", "t_end_s", "steps", "min_sep",
                                                                         "violation_steps", "bound_violations"))
        print(f"{name}: {'same' if same else 'DIFFERENT'}")
        bad += not same
    return 1 if bad else 0


def main() -> int:
    if "--check" in sys.argv[1:]:
        return check()
    sim = simulate
    if "--reference" in sys.argv[1:]:
        from tests.reference_kinematic import simulate as sim
    out = {name: fingerprint(sim(sc)) for name, sc in cases()}
    out["_law_sha256"] = law_sha256()
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
