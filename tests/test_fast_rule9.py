"""Rule 9 of the ``fast`` strategy (companion/law/fast_arrival.py ``pass_gap``, ``clearance``): at the
Decision Point, a peer on the circle in the clearance arc that will surely be ``gap`` ahead of the
arrival point when we reach it does not refuse us. README "The `fast` strategy", rule 9, gives why
that keeps ``s``; the geometry test below flies that argument's worst cases."""
import math

import pytest

from companion.law import CoordinationLaw
from companion.law.fast_arrival import final_speeds, pass_gap
from companion.law.params import LawParams
from companion.law.types import Mode, OwnState, PeerState
from companion.scenario import UavStart
from sitl.bound import swarm_bound
from sitl.generate import make_scenario
from sitl.kinematic import simulate
from tests.helpers import PAPER_AIRFRAME, PAPER_CIRCLE


def _params(strategy="fast", airframe=PAPER_AIRFRAME, circle=PAPER_CIRCLE, **coordination):
    return LawParams.from_dicts(airframe, circle, {"clearance_c": 2.0, "strategy": strategy, **coordination})


def _campaign(v_c, omega_max, radius, c, s, wind=0.0):
    """A campaign case's airframe (v_min 0.8 v_c, v_max 1.2 v_c), strategy fast."""
    return LawParams.from_dicts(
        {"v_c_mps": v_c, "v_min_mps": 0.8 * v_c, "v_max_mps": 1.2 * v_c, "omega_max_radps": omega_max, "r_uav_m": 1.5},
        {"radius_m": radius}, {"clearance_c": c, "safety_distance_m": s, "strategy": "fast", "design_wind_mps": wind})


def _decision(p, behind_m):
    """Fly a UAV in on the radial line at angle 0 to its Decision Point, a peer held on the circle
    ``behind_m`` of arc behind its arrival point; the command that ends its cruise."""
    law = CoordinationLaw(2, p)
    r_o = p.circle.radius_m
    b = p.arrival_offset_rad - behind_m / r_o
    peer = PeerState(1, r_o * math.cos(b), r_o * math.sin(b), b + math.pi / 2, Mode.ON_CIRCLE, 0.0, 0.0,
                     float("nan"), p.airframe.v_c_mps)
    x, t = p.d_dp_m + 400.0, 0.0
    v = p.airframe.v_c_mps
    while t < 200.0:
        c = law.update(OwnState(x, 0.0, math.pi, v), [peer], t)
        if c.mode in (Mode.FINAL_APPROACH, Mode.COLLISION_AVOIDANCE):
            return c
        v = c.v_mps
        x -= v * 0.1
        t += 0.1
    raise AssertionError("never reached its Decision Point")


def test_a_peer_leaving_the_arrival_point_lets_fast_through_and_one_further_back_does_not():
    p = _params()
    law = CoordinationLaw(2, p)
    need, front_rad = pass_gap(p, law._v_arc, law._d_dp_m)
    front_m = front_rad * p.circle.radius_m
    arc_m = p.clearance_rad * p.circle.radius_m
    assert need is not None and 0.0 < front_m < arc_m
    for behind in (5.0, 0.5 * front_m, front_m - 5.0):
        c = _decision(p, behind)
        assert c.mode == Mode.FINAL_APPROACH and "rule 9: passing behind 1" in c.reason
        assert _decision(_params("paper"), behind).mode == Mode.COLLISION_AVOIDANCE
    back_m = min(law._back_rad * p.circle.radius_m, arc_m)      # rule 10 lets the arc's rear through
    assert back_m > front_m + 30.0
    for behind in (front_m + 15.0, 0.5 * (front_m + back_m), back_m - 15.0):
        c = _decision(p, behind)
        assert c.mode == Mode.COLLISION_AVOIDANCE and "clearance blocked by 1" in c.reason


def test_no_passage_where_the_whole_final_arc_is_within_s_of_the_tangent_or_the_wind_eats_v_min():
    p = _campaign(8.0, 0.3, 400.0, 2.0, 30.0)          # R_l 33 m: R_l (1 - cos psi) < s + hysteresis
    assert p.safety_distance_m + p.coordination.block_hysteresis_m > p.r_l_m * (1.0 - math.cos(p.psi_rad))
    assert pass_gap(p, p.airframe.v_c_mps, p.d_dp_m) == (None, 0.0)
    assert _decision(p, 1.0).mode == Mode.COLLISION_AVOIDANCE
    windy = _campaign(10.0, 0.1, 1000.0, 2.0, 5.0, wind=8.0)  # v_min - wind = 0
    assert pass_gap(windy, windy.airframe.v_c_mps, windy.d_dp_m)[0] is None


def _min_distance(p, v_arc, need, v_us, v_peer, extra_m=0.0):
    """The ideal final approach from the Decision Point (line at angle 0) at ``v_us`` and a peer on the
    circle at ``v_peer`` that starts as far behind the arrival point as rule 9 allows (gap ``need`` at
    the worst speeds: we at our fastest, ``v_arc`` plus the speed tolerance and the wind), less
    ``extra_m``; their smallest distance until we arrive."""
    r_o, r_l, w = p.circle.radius_m, p.r_l_m, p.coordination.design_wind_mps
    d_dp = CoordinationLaw(2, p)._d_dp_m          # fast's Decision Point
    path = d_dp - p.d_fcp_m + p.l_a_m
    behind = (p.airframe.v_min_mps - w) * path / final_speeds(p, v_arc)[1] - need + extra_m
    alpha = p.arrival_offset_rad
    cx, cy = p.d_fcp_m, r_l                      # the final turn's centre (heading west at the FCP)
    a0 = -math.pi / 2                            # the FCP seen from it
    straight = d_dp - p.d_fcp_m
    t_end = path / v_us
    best = math.inf
    for i in range(4001):
        t = t_end * i / 4000
        u = v_us * t                             # path flown
        if u <= straight:
            qx, qy = d_dp - u, 0.0
        else:
            a = a0 - (u - straight) / r_l        # clockwise about the centre
            qx, qy = cx + r_l * math.cos(a), cy + r_l * math.sin(a)
        b = alpha - behind / r_o + v_peer * t / r_o
        best = min(best, math.hypot(qx - r_o * math.cos(b), qy - r_o * math.sin(b)))
    return best


CASES = [_params(), _campaign(26.84, 0.158, 806.7, 2.59, 10.28), _campaign(8.4, 0.074, 713.5, 1.64, 29.0),
         _campaign(30.0, 0.06, 2500.0, 3.0, 3.0), _campaign(15.0, 0.3, 300.0, 1.5, 3.0),
         _campaign(20.0, 0.12, 1200.0, 2.0, 8.0, wind=4.0)]


@pytest.mark.parametrize("p", CASES, ids=lambda p: f"R_o{p.circle.radius_m:.0f}-R_l{p.r_l_m:.0f}-s{p.safety_distance_m:.0f}")
def test_the_gap_rule_9_wants_keeps_s_and_the_hysteresis_at_the_worst_speeds(p):
    """The worst starts rule 9 lets through, flown at the bounds of both speeds (ground speeds: the
    airframe's bounds with the design wind either way; ours ``v_arc`` within the speed tolerance, and
    ``v_min``): never nearer than ``s + hysteresis``."""
    law = CoordinationLaw(2, p)
    v_arc, w = law._v_arc, p.coordination.design_wind_mps
    need, _ = pass_gap(p, v_arc, law._d_dp_m)
    sh = p.safety_distance_m + p.coordination.block_hysteresis_m
    a = p.airframe
    ours = (final_speeds(p, v_arc)[1], v_arc + w, a.v_min_mps - w, 0.5 * (v_arc + a.v_min_mps))
    theirs = (a.v_min_mps - w, a.v_c_mps, a.v_max_mps + w)
    if need is None:
        return
    worst = min(_min_distance(p, v_arc, need, vu, vp) for vu in ours for vp in theirs)
    assert worst >= sh - 1e-6


def test_a_start_further_back_than_rule_9_allows_comes_nearer_than_s():
    """The same flight, the peer starting so far back that the worst speeds leave a gap of only
    ``s`` on arrival: nearer than ``s + hysteresis``, so the test above can fail."""
    p = _params()
    law = CoordinationLaw(2, p)
    v_arc = law._v_arc
    sh = p.safety_distance_m + p.coordination.block_hysteresis_m
    need, _ = pass_gap(p, v_arc, law._d_dp_m)
    extra = need - p.safety_distance_m
    assert _min_distance(p, v_arc, need, final_speeds(p, v_arc)[1], p.airframe.v_min_mps, extra) < sh


def test_a_campaign_swarm_that_looped_joins_behind_the_peer_rule_9_lets_it_pass():
    """Campaign case 55 (3 UAVs): UAV 1 reached its Decision Point as UAV 3, on the circle, was just
    behind its arrival point. The paper's clearance arc refused it and it looped: 1.95 times the
    bound. Rule 9 let it through behind UAV 3; since rule 10 dates our arrival at ``v_arc`` (within
    the speed tolerance), UAV 1 goes in ahead of UAV 3 there instead. Either way it
    does not loop and all are on at about 1.15 times the bound."""
    p = _campaign(26.84055737346735, 0.15829953784152784, 806.7450546074939, 2.5944001481733863,
                  10.280638904303089)
    starts = [UavStart(1, -948.7756100549343, 1380.0692490791378, 1.9131337094531071),
              UavStart(2, -1769.3630518375235, -1612.449447680792, -1.020914383292507),
              UavStart(3, 905.8746987806195, 933.6601381386279, -1.2654525817354865)]
    sc = make_scenario("case-55", p, starts, dt_s=0.02 / p.airframe.omega_max_radps, t_max_s=4000.0, settle_s=60.0)
    res = simulate(sc, record=False)
    joins = {t.uav_id: t.t_s for t in res.transitions if t.mode == "ON_CIRCLE"}
    assert set(joins) == {1, 2, 3}
    assert res.violation_steps == 0 and res.bound_violations == 0
    assert res.min_sep_m >= p.safety_distance_m
    passes = [t for t in res.transitions if "rule 10: ahead of 3" in t.reason or "rule 9: passing behind 3" in t.reason]
    assert [t.uav_id for t in passes] == [1]
    assert not [t for t in res.transitions if t.mode == "COLLISION_AVOIDANCE" and t.uav_id == 1]
    assert max(joins.values()) / swarm_bound(sc).swarm_s < 1.3


def test_a_clearance_loop_at_the_decision_point_keeps_s_and_the_hysteresis_from_the_circle():
    """A fresh clearance loop at the DP is tangent to the radial line with its inner edge ``s +
    hysteresis`` outside the circle, wherever on the line the refusal came (at ``s`` only, a UAV on
    the circle passed 2.68 m from such a loop with ``s`` = 3 m: ``tools/nmax.py --strategy fast
    --perturbed 3``, N = 31, seed 1)."""
    for p in (_params(), CASES[1], CASES[3]):
        law = CoordinationLaw(2, p)
        r_o = p.circle.radius_m
        behind = 0.5 * (law._pass_rad + min(law._back_rad, p.clearance_rad)) * r_o   # refused: rules 9, 10 don't pass it
        b = p.arrival_offset_rad - behind / r_o
        peer = PeerState(1, r_o * math.cos(b), r_o * math.sin(b), b + math.pi / 2, Mode.ON_CIRCLE, 0.0, 0.0,
                         float("nan"), p.airframe.v_c_mps)
        for d in (law._d_dp_m + 1.0, law._d_dp_m - 2.0, p.d_dp_m):   # refused at the DP, a little inside it, at the paper's
            law = CoordinationLaw(2, p)
            law.update(OwnState(d + 300.0, 0.0, math.pi, p.airframe.v_c_mps), [], 0.0)
            law.m.mode, law.m.line_phi, law.m.turn_chosen = Mode.CRUISE, 0.0, True
            c = law.update(OwnState(d, 0.0, math.pi, p.airframe.v_c_mps), [peer], 0.1)
            assert c.mode == Mode.COLLISION_AVOIDANCE
            inner = math.hypot(law.m.loiter_cx, law.m.loiter_cy) - p.r_l_m
            assert inner >= r_o + p.safety_distance_m + p.coordination.block_hysteresis_m - 1e-6
            assert abs(law.m.loiter_cy - p.r_l_m) < 1e-6     # tangent to the line, on its right (heading west)


@pytest.mark.parametrize("mode", [Mode.INITIAL_LOITER, Mode.COLLISION_AVOIDANCE])
def test_a_refusal_at_a_left_circles_leave_point_inside_the_dp_loops_right_at_the_dp(mode):
    """A left circle taken by rule 2 (initial loiter) or rule 7 (out of a corridor loop) keeps only
    ``s`` and the DP tolerance from the circle, and its Leave Point may lie inside fast's Decision
    Point. Refused there, the UAV loops as at the DP: a right loop tangent to the radial line at the
    DP, ``s`` and the hysteresis outside the circle. It used to go on round the left circle (campaign
    case 7730: 1.18 ``s`` from a UAV on the circle, 1.29 ``s`` now)."""
    for p in (_params(), CASES[1], CASES[3]):
        r_o, r_l = p.circle.radius_m, p.r_l_m
        law = CoordinationLaw(2, p)
        behind = 0.5 * (law._pass_rad + min(law._back_rad, p.clearance_rad)) * r_o
        b = p.arrival_offset_rad - behind / r_o
        peer = PeerState(1, r_o * math.cos(b), r_o * math.sin(b), b + math.pi / 2, Mode.ON_CIRCLE, 0.0, 0.0,
                         float("nan"), p.airframe.v_c_mps)
        d = p.d_dp_m + 0.2       # the paper's DP, inside fast's: where the left circle's margin is s
        law.update(OwnState(d + 300.0, 0.0, math.pi, p.airframe.v_c_mps), [], 0.0)
        m = law.m
        m.mode, m.ca_cause, m.ccw, m.turn_chosen, m.leave_armed = mode, "corridor", True, True, True
        m.exit_turn = mode is Mode.COLLISION_AVOIDANCE
        m.loiter_cx, m.loiter_cy = d, -r_l          # the left circle through (d, 0) heading west
        m.anchor_x, m.anchor_y, m.line_phi, m.last_theta = d, 0.0, float("nan"), math.pi
        assert math.hypot(m.loiter_cx, m.loiter_cy) - r_l < r_o + p.safety_distance_m + p.coordination.block_hysteresis_m
        c = law.update(OwnState(d, 0.0, math.pi, p.airframe.v_c_mps), [peer], 30.0)
        assert c.mode == Mode.COLLISION_AVOIDANCE and "clearance blocked" in c.reason and m.ca_cause == "clearance"
        assert not m.ccw and m.line_phi == 0.0
        inner = math.hypot(m.loiter_cx, m.loiter_cy) - r_l
        assert inner >= r_o + p.safety_distance_m + p.coordination.block_hysteresis_m - 1e-6
        assert m.loiter_cy == pytest.approx(r_l)     # on the right of the line, heading west
