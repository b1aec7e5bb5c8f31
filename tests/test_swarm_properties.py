"""Properties over random swarms that satisfy Assumption 1 (hypothesis draws the seeds and sizes):
no pair ever closer than the safety distance, every UAV on the circle in finite time, every
command within the bounds. Steps of 0.25 s: the thresholds must hold when a step jumps past a point."""
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from sitl.generate import make_scenario, random_starts, satisfies_assumption1
from sitl.kinematic import simulate
from tests.helpers import loiters_gap_m, paper_params


def _check(p, seed, n):
    starts = random_starts(n, p, seed)
    assert satisfies_assumption1(starts, p)
    assume(loiters_gap_m(starts, p) >= p.safety_distance_m)
    res = simulate(make_scenario("random", p, starts, dt_s=0.25, t_max_s=6000.0))
    on = {tr.uav_id for tr in res.transitions if tr.mode == "ON_CIRCLE"}
    assert on == {u.id for u in starts}, f"not all on the circle by {res.t_end_s} s"
    assert res.min_sep_m >= p.safety_distance_m, (res.min_sep_m, res.min_sep_t_s, res.min_sep_pair)
    assert res.violation_steps == 0
    assert res.bound_violations == 0
    for row in res.rows:
        assert 8.0 <= row[5] <= 12.0 and abs(row[6]) <= 0.1


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), n=st.integers(2, 8))
def test_random_swarms_with_the_papers_margin(seed, n):
    _check(paper_params(), seed, n)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), n=st.integers(2, 8))
def test_random_swarms_with_a_30_m_safety_distance(seed, n):
    _check(paper_params(safety_distance_m=30.0), seed, n)
