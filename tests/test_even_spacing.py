"""``coordination.spacing: even``: once every peer in view is on the circle, each UAV steers to the
middle of its neighbours, so the swarm spreads evenly; with a joiner in view everyone keeps its slot.
Flown on the kinematic simulator from random Assumption-1 starts, both strategies."""
import math

import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from companion.law.params import ConfigError, LawParams
from sitl.generate import make_scenario, random_starts
from sitl.kinematic import simulate
from tests.helpers import loiters_gap_m, paper_params


def _final_gaps_deg(res, n: int) -> list[float]:
    t_end = res.rows[-1][0]
    last = {r[1]: r for r in res.rows if r[0] == t_end}
    assert len(last) == n
    ang = sorted(math.degrees(math.atan2(r[3], r[2])) % 360.0 for r in last.values())
    return [(ang[(k + 1) % n] - ang[k]) % 360.0 for k in range(n)]


def _fly(p, seed, n, settle_s, drawn=True):
    starts = random_starts(n, p, seed)
    if drawn:          # hypothesis drew it: a start whose loiters are closer than s is not claimed (helpers.py)
        assume(loiters_gap_m(starts, p) >= p.safety_distance_m)
    else:
        assert loiters_gap_m(starts, p) >= p.safety_distance_m
    res = simulate(make_scenario("even", p, starts, dt_s=0.25, t_max_s=8000.0, settle_s=settle_s), sample_s=5.0)
    assert {tr.uav_id for tr in res.transitions if tr.mode == "ON_CIRCLE"} == {u.id for u in starts}
    assert res.violation_steps == 0 and res.min_sep_m >= p.safety_distance_m
    assert res.bound_violations == 0
    return res


@pytest.mark.parametrize("strategy", ["paper", "fast"])
def test_even_spacing_spreads_a_swarm_that_slots_leave_bunched(strategy):
    n, seed = 5, 11
    # a detection range that covers the circle (2 R_o): every gap is seen
    slots = _fly(paper_params(strategy=strategy, detection_range_m=2100.0), seed, n, 1500.0, drawn=False)
    even = _fly(paper_params(strategy=strategy, spacing="even", detection_range_m=2100.0), seed, n, 1500.0,
                drawn=False)
    g_slots, g_even = _final_gaps_deg(slots, n), _final_gaps_deg(even, n)
    print(strategy, "gaps, slots:", [round(g) for g in g_slots], "even:", [round(g) for g in g_even])
    # the same arrivals (spacing acts only once all are on): bunched in their slots, spread when even
    assert max(g_slots) - min(g_slots) > 30.0
    assert max(g_even) - min(g_even) < 4.0
    assert all(g == pytest.approx(360.0 / n, abs=2.0) for g in g_even)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), n=st.integers(2, 9), strategy=st.sampled_from(["paper", "fast"]),
       s=st.sampled_from([3.0, 30.0]))
def test_even_spacing_keeps_separation_and_ends_within_its_view(seed, n, strategy, s):
    """Every gap ends within 3 deg of 360/N or, where the detection range does not cover the circle,
    at least the arc a peer is surely seen within (a longer gap may hide an unseen peer)."""
    p = paper_params(strategy=strategy, spacing="even", safety_distance_m=s)
    res = _fly(p, seed, n, 2500.0)
    view = math.degrees(2.0 * math.asin(min(1.0, p.detection_range_m / (2.0 * p.circle.radius_m))))
    for g in _final_gaps_deg(res, n):
        assert g == pytest.approx(360.0 / n, abs=3.0) or g >= view - 3.0, (g, view)


def test_spacing_is_validated_in_one_line():
    with pytest.raises(ConfigError) as e:
        LawParams.from_dicts({"v_c_mps": 10.0, "v_min_mps": 8.0, "v_max_mps": 12.0, "omega_max_radps": 0.1, "r_uav_m": 1.5},
                             {"radius_m": 1000.0}, {"spacing": "uniform"})
    assert e.value.field_path == "coordination.spacing" and "even" in str(e.value)


def test_a_joiner_in_view_makes_every_uav_keep_its_slot():
    from companion.law import CoordinationLaw
    from companion.law.types import Mode, OwnState, PeerState
    p = paper_params(spacing="even", detection_range_m=2100.0)
    r_o, v_c = p.circle.radius_m, p.airframe.v_c_mps

    def on_circle_law():
        law = CoordinationLaw(1, p)
        law.m.started, law.m.mode, law.m.slot_alpha0, law.m.slot_t0 = True, Mode.ON_CIRCLE, 0.0, 0.0
        return law

    def peer(uid, mode, ang):
        x, y = r_o * math.cos(ang), r_o * math.sin(ang)
        return PeerState(uid, x, y, ang + math.pi / 2, mode, x, y, float("nan"), v_c)

    me = OwnState(r_o, 0.0, math.pi / 2, v_c)
    ahead = peer(2, Mode.ON_CIRCLE, math.radians(40.0))        # 40 deg ahead, 320 behind: too close ahead
    v_even = on_circle_law().update(me, [ahead], 0.0).v_mps
    assert v_even < v_c - 1.0                                   # drops back towards the middle
    joiner = peer(3, Mode.CRUISE, math.radians(90.0))
    joiner.x_m, joiner.y_m = 0.0, 1.5 * r_o                    # flying in, 1.8 km away: in view
    v_slot = on_circle_law().update(me, [ahead, joiner], 0.0).v_mps
    assert v_slot == pytest.approx(v_c, abs=0.05)               # keeps its slot at omega_c
