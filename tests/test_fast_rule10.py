"""Rule 10 of the ``fast`` strategy (companion/law/fast_arrival.py ``behind_reach``, ``clearance``): at
the Decision Point, a peer on the circle in the clearance arc that is farther from the arrival point
than it can fly (at ``v_max``) while we fly the path still to go (at ``v_min``), plus ``s`` and the
hysteresis, does not refuse us. README "The `fast` strategy", rule 10, gives why that keeps ``s``;
the geometry test below flies that argument's worst cases."""
import math

import pytest

from companion.law import CoordinationLaw
from companion.law.fast_arrival import behind_arc, behind_reach
from companion.law.types import Mode
from tests.test_fast_rule9 import CASES, _decision, _params


def _path_m(p):
    """Our path from fast's Decision Point to the arrival point: the straight piece, then the final arc."""
    return CoordinationLaw(2, p)._d_dp_m - p.d_fcp_m + p.l_a_m


def _min_distance(p, v_us, v_peer, behind_m):
    """The ideal final approach from fast's Decision Point (line at angle 0) at ``v_us`` and a peer on the
    circle at ``v_peer`` that starts ``behind_m`` of arc behind the arrival point; their smallest
    distance until we arrive."""
    r_o, r_l = p.circle.radius_m, p.r_l_m
    d_dp = CoordinationLaw(2, p)._d_dp_m
    straight = d_dp - p.d_fcp_m
    path = _path_m(p)
    alpha = p.arrival_offset_rad
    cx, cy = p.d_fcp_m, r_l                      # the final turn's centre (heading west at the FCP)
    t_end = path / v_us
    best = math.inf
    for i in range(4001):
        t = t_end * i / 4000
        u = v_us * t
        if u <= straight:
            qx, qy = d_dp - u, 0.0
        else:
            a = -math.pi / 2 - (u - straight) / r_l
            qx, qy = cx + r_l * math.cos(a), cy + r_l * math.sin(a)
        b = alpha - behind_m / r_o + v_peer * t / r_o
        best = min(best, math.hypot(qx - r_o * math.cos(b), qy - r_o * math.sin(b)))
    return best


def _edge_m(p):
    """The arc behind the arrival point at which an on-circle peer is ``behind_reach`` away (chord)."""
    return behind_arc(p, CoordinationLaw(2, p)._d_dp_m) * p.circle.radius_m


@pytest.mark.parametrize("p", CASES, ids=lambda p: f"R_o{p.circle.radius_m:.0f}-R_l{p.r_l_m:.0f}-s{p.safety_distance_m:.0f}")
def test_the_reach_rule_10_wants_keeps_s_and_the_hysteresis_at_the_worst_speeds(p):
    """The nearest starts rule 10 lets through (chord ``behind_reach``), flown at the bounds of both
    speeds (ground speeds: the airframe's bounds with the design wind either way): never nearer than
    ``s + hysteresis`` before we are on the circle."""
    law = CoordinationLaw(2, p)
    w, a = p.coordination.design_wind_mps, p.airframe
    sh = p.safety_distance_m + p.coordination.block_hysteresis_m
    edge = _edge_m(p)
    if not math.isfinite(edge):
        return
    ours = (a.v_min_mps - w, law._v_arc, law._v_arc + w)
    theirs = (a.v_min_mps - w, a.v_c_mps, a.v_max_mps + w)
    worst = min(_min_distance(p, vu, vp, edge) for vu in ours for vp in theirs)
    assert worst >= sh - 1e-6


def test_a_peer_that_could_reach_the_arrival_point_with_us_comes_nearer_than_s():
    """The same flight, the peer as far back as it flies at ``v_max`` while we fly at ``v_min``
    (without rule 10's ``s + hysteresis``): it meets us at the arrival point, so the test above can fail."""
    p = _params()
    a = p.airframe
    sh = p.safety_distance_m + p.coordination.block_hysteresis_m
    behind = a.v_max_mps * _path_m(p) / a.v_min_mps
    assert _min_distance(p, a.v_min_mps, a.v_max_mps, behind) < p.safety_distance_m < sh
    assert _min_distance(p, a.v_min_mps, a.v_max_mps, _edge_m(p)) >= sh


def test_the_rear_of_the_clearance_arc_lets_fast_in_ahead_and_the_middle_does_not():
    """At its Decision Point a UAV goes in ahead of a peer in the arc's rear (rule 10; the paper's
    law refuses it); a peer nearer the arrival point than rule 10's reach, beyond rule 9's front,
    still refuses."""
    p = _params(clearance_c=3.0)
    law = CoordinationLaw(2, p)
    r_o = p.circle.radius_m
    front_m, arc_m = law._pass_rad * r_o, p.clearance_rad * r_o
    edge = _edge_m(p)
    assert front_m < edge < arc_m - 30.0
    for behind in (edge + 15.0, 0.5 * (edge + arc_m), arc_m - 5.0):
        c = _decision(p, behind)
        assert c.mode == Mode.FINAL_APPROACH and "rule 10: ahead of 1" in c.reason
        assert _decision(_params("paper", clearance_c=3.0), behind).mode == Mode.COLLISION_AVOIDANCE
    for behind in (front_m + 15.0, edge - 15.0):
        c = _decision(p, behind)
        assert c.mode == Mode.COLLISION_AVOIDANCE and "clearance blocked by 1" in c.reason


def test_no_rear_passage_where_the_wind_reaches_v_min_or_the_reach_spans_the_circle():
    p = _params(design_wind_mps=8.0)                 # the paper's v_min: 8 m/s
    assert behind_reach(p, 100.0) is None and behind_arc(p, p.d_dp_m) == math.inf
    small = _params(clearance_c=3.0)
    assert behind_reach(small, 1e5) > 2.0 * small.circle.radius_m
    assert behind_arc(small, 1e5) == math.inf


def test_the_bundled_scenario_goes_in_ahead_of_the_peer_where_the_paper_loops():
    """configs/scenarios/fast2_ahead.yaml on the kinematic simulator: UAV 2 reaches its Decision Point
    with UAV 1 in the rear of its clearance arc. ``fast`` goes in ahead by rule 10, keeps ``s``, and is
    on without a loop; the paper's law refuses it there and loops."""
    from dataclasses import replace

    from companion.scenario import load_scenario
    from sitl.kinematic import simulate

    sc = load_scenario("configs/scenarios/fast2_ahead.yaml")
    assert sc.params.coordination.strategy == "fast"
    runs = {}
    for strategy in ("fast", "paper"):
        p = replace(sc.params, coordination=replace(sc.params.coordination, strategy=strategy))
        res = simulate(replace(sc, params=p), record=False)
        assert res.violation_steps == 0 and res.min_sep_m >= p.safety_distance_m
        joins = {t.uav_id: t.t_s for t in res.transitions if t.mode == "ON_CIRCLE"}
        assert set(joins) == {1, 2}
        runs[strategy] = (res, max(joins.values()))
    fast, paper = runs["fast"], runs["paper"]
    decided = [t.reason for t in fast[0].transitions if t.uav_id == 2 and t.reason.startswith("decision point")]
    assert len(decided) == 1 and "rule 10: ahead of 1" in decided[0], decided
    assert not [t for t in fast[0].transitions if t.mode == "COLLISION_AVOIDANCE"]
    assert any("clearance blocked by 1" in t.reason for t in paper[0].transitions if t.uav_id == 2)
    assert fast[1] < paper[1] - 30.0
