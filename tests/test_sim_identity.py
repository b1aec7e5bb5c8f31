"""The optimised kinematic simulator decides and flies exactly as the plain one did.

``tests/reference_kinematic.py`` is the simulator of main a331ccb, verbatim (every pair measured
every step, every sample recorded, every peer message built). Both fly the same law on the paper
scenario and on random swarms with other airframes, circles, clearances and steps: every
transition (time, UAV, state, reason), every recorded sample, the separation figures, the
violation and bound counts and the end must be identical, float for float.
"""
import json
from pathlib import Path

import pytest

from sitl.kinematic import simulate
from tests import reference_kinematic
from tests.sim_fingerprint import cases, fingerprint

CASES = list(cases())


@pytest.mark.parametrize("name,scenario", CASES, ids=[c[0] for c in CASES])
def test_optimised_simulator_matches_the_reference_bit_for_bit(name, scenario):
    fast = simulate(scenario)
    ref = reference_kinematic.simulate(scenario)
    assert [(t.t_s, t.uav_id, t.mode, t.reason) for t in fast.transitions] == \
           [(t.t_s, t.uav_id, t.mode, t.reason) for t in ref.transitions]
    assert fast.rows == ref.rows
    assert fast.separation == ref.separation
    assert (fast.min_sep_m, fast.min_sep_t_s, fast.min_sep_pair) == (ref.min_sep_m, ref.min_sep_t_s, ref.min_sep_pair)
    assert (fast.violation_steps, fast.bound_violations, fast.t_end_s, fast.steps) == \
           (ref.violation_steps, ref.bound_violations, ref.t_end_s, ref.steps)
    # without recording, the same decisions and figures
    bare = simulate(scenario, record=False)
    assert bare.rows == [] and bare.separation == []
    assert fingerprint(bare)["transitions"] == fingerprint(fast)["transitions"]
    assert (bare.min_sep_m, bare.min_sep_t_s, bare.violation_steps, bare.steps) == \
           (fast.min_sep_m, fast.min_sep_t_s, fast.violation_steps, fast.steps)


def test_a_big_swarm_takes_the_numpy_distances_as_the_reference_does():
    """Past 40 UAVs both measure pairs with numpy's hypot: the same figures there too."""
    from companion.law.params import LawParams
    from sitl.generate import make_scenario, random_starts
    p = LawParams.from_dicts({"v_c_mps": 10.0, "v_min_mps": 8.0, "v_max_mps": 12.0, "omega_max_radps": 0.1,
                              "r_uav_m": 1.5}, {"radius_m": 1000.0})
    sc = make_scenario("big", p, random_starts(45, p, seed=2, r_max_m=6000.0), dt_s=0.1, t_max_s=60.0)
    fast, ref = simulate(sc), reference_kinematic.simulate(sc)
    assert fast.rows == ref.rows and fast.separation == ref.separation
    assert (fast.min_sep_m, fast.min_sep_t_s, fast.min_sep_pair, fast.violation_steps) == \
           (ref.min_sep_m, ref.min_sep_t_s, ref.min_sep_pair, ref.violation_steps)


def test_a_pair_closer_than_the_safety_distance_is_counted_every_step():
    """The scheduled separation check must not skip steps below the safety distance: a swarm
    whose starts break Assumption 1 (two UAVs side by side, 6 m apart) counts the same steps."""
    from companion.law.params import LawParams
    from companion.scenario import UavStart
    from sitl.generate import make_scenario
    p = LawParams.from_dicts({"v_c_mps": 10.0, "v_min_mps": 8.0, "v_max_mps": 12.0, "omega_max_radps": 0.1,
                              "r_uav_m": 1.5}, {"radius_m": 1000.0}, {"safety_distance_m": 20.0})
    starts = [UavStart(1, 3000.0, 0.0, 3.0), UavStart(2, 3000.0, 6.0, 3.0), UavStart(3, -2500.0, 900.0, 0.2)]
    sc = make_scenario("close", p, starts, dt_s=0.1, t_max_s=300.0)
    fast, ref = simulate(sc), reference_kinematic.simulate(sc)
    assert ref.violation_steps > 0
    assert fast.violation_steps == ref.violation_steps and fast.min_sep_m == ref.min_sep_m


def test_the_recorded_reference_still_holds_for_the_law_it_was_recorded_on():
    """tests/data/sim_reference.json was recorded with the unoptimised simulator (first on main
    a331ccb's, before the optimisation, then re-recorded with tests/reference_kinematic.py when the
    law changed). While the law is unchanged the optimised simulator reproduces it; a deliberate
    change of the law's behaviour re-records it
    (python -m tests.sim_fingerprint --reference > tests/data/sim_reference.json)."""
    ref = json.loads((Path(__file__).parent / "data" / "sim_reference.json").read_text())
    from tests.sim_fingerprint import law_sha256
    if law_sha256() != ref.get("_law_sha256"):
        pytest.skip("companion/law/ changed since the reference was recorded (the comparison with "
                    "tests/reference_kinematic.py above still holds)")
    for name, scenario in CASES:
        assert fingerprint(simulate(scenario)) == ref[name], name
