"""Properties of the ``fast`` strategy over random Assumption-1 swarms (hypothesis draws the seeds, the
sizes and, in the second test, the whole airframe, circle, clearance and safety distance, as a
campaign does): no pair ever closer than the safety distance, every UAV on the circle in finite time
(no deadlock), every command within the bounds. Coarse steps (0.25 s; the campaign's 0.02 rad of turn
in the second test): the thresholds and the predictions must hold when a step jumps past a point."""
import math

from hypothesis import HealthCheck, assume, example, given, settings, strategies as st

from companion.law.params import LawParams
from sitl.generate import make_scenario, random_starts, satisfies_assumption1
from sitl.kinematic import simulate
from tests.helpers import loiters_gap_m, paper_params


def _check(p, seed, n, dt_s, t_max_s=6000.0):
    starts = random_starts(n, p, seed)
    assert satisfies_assumption1(starts, p)
    assume(loiters_gap_m(starts, p) >= p.safety_distance_m)     # see tests/helpers.py
    res = simulate(make_scenario("random", p, starts, dt_s=dt_s, t_max_s=t_max_s), sample_s=dt_s)
    on = {tr.uav_id for tr in res.transitions if tr.mode == "ON_CIRCLE"}
    assert on == {u.id for u in starts}, f"not all on the circle by {res.t_end_s} s"
    assert res.min_sep_m >= p.safety_distance_m, (res.min_sep_m, res.min_sep_t_s, res.min_sep_pair)
    assert res.violation_steps == 0
    assert res.bound_violations == 0
    a = p.airframe
    for row in res.rows:
        assert a.v_min_mps - 1e-9 <= row[5] <= a.v_max_mps + 1e-9 and abs(row[6]) <= a.omega_max_radps + 1e-9
    return res


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), n=st.integers(2, 8), s=st.sampled_from([3.0, 30.0]),
       f=st.sampled_from([0.8, 1.0]))
def test_random_swarms_on_the_paper_airframe(seed, n, s, f):
    _check(paper_params(strategy="fast", safety_distance_m=s, nominal_turn_fraction=f), seed, n, 0.25)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), frac=st.floats(0.1, 0.6), r_o=st.floats(300.0, 2500.0),
       v_c=st.floats(8.0, 30.0), w=st.floats(0.06, 0.3), c=st.floats(1.5, 3.0), s=st.floats(3.0, 30.0))
# found by CI (2026-12-20): UAV 8 steered (rule 8), reached its DP 0.2 rad off inbound, and its
# clearance loop, tangent to that heading, cut 12 m inside the circle, 2.5 m from UAV 1 (s = 3 m)
@example(seed=29664, frac=0.5, r_o=2418.0, v_c=8.0, w=0.11657447273044097, c=2.66796875, s=3.0)
def test_random_swarms_with_random_airframes_and_circles(seed, frac, r_o, v_c, w, c, s):
    from hypothesis import assume
    from companion.scenario import clearance_n_max
    try:
        p = LawParams.from_dicts({"v_c_mps": v_c, "v_min_mps": 0.8 * v_c, "v_max_mps": 1.2 * v_c,
                                  "omega_max_radps": w, "r_uav_m": 1.5}, {"radius_m": r_o},
                                 {"clearance_c": c, "safety_distance_m": s, "strategy": "fast"})
    except ValueError:
        assume(False)
    n = min(10, int(math.floor(frac * clearance_n_max(p))))
    assume(n >= 2)
    loop_s = 2 * math.pi / w
    _check(p, seed, n, 0.02 / w, t_max_s=max(4000.0, 60.0 * loop_s))
