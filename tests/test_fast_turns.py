"""The ``fast`` strategy's turns between loiter circles: rule 2's start turn asked until the UAV leaves
(not only at one second), and rule 7's turns out of a corridor loop, at most once a quarter loop."""
import math

from companion.law import CoordinationLaw
from companion.law.fast import left_loiter_centre
from companion.law.types import Mode, OwnState
from companion.scenario import UavStart
from sitl.generate import make_scenario
from sitl.kinematic import simulate
from tests.test_fast_strategy import _looping, _params


def _flown(strategy, start, **coordination):
    p = _params(strategy, **coordination)
    res = simulate(make_scenario("turns", p, [start], dt_s=0.1, t_max_s=2000.0, settle_s=0.0),
                   record=True, sample_s=0.1)
    assert res.violation_steps == 0 and res.bound_violations == 0
    return p, res


def _pose(res, t_s):
    """The recorded (x, y, theta) nearest ``t_s`` (rows: t, id, x, y, theta, ...)."""
    row = min(res.rows, key=lambda r: abs(r[0] - t_s))
    return row[2], row[3], row[4]


def test_a_left_circle_too_near_the_circle_at_the_start_is_taken_once_the_right_turn_carried_us_out():
    """1,200 m from the centre (R_o 1,000 m, R_l 125 m), the centre 0.9 rad to the left: the left circle
    through the start pose cuts the objective circle's margin, so rule 2 refuses it at one second and
    the paper's law loiters right 5.4 rad to its Leave Point. Asked again every tick, the left circle
    through the pose is clear once the right turn has carried the UAV out, and it leaves far sooner.
    Rule 11 off: it would leave at one second by the direct join (tests/test_fast_rule11.py)."""
    start = UavStart(1, 1200.0, 0.0, math.pi - 0.9)
    p, fast = _flown("fast", start, fast_direct_join=False)
    _, paper = _flown("paper", start)
    need = p.circle.radius_m + p.r_l_m + p.safety_distance_m + p.coordination.dp_tolerance_m
    # at one second the left circle is too near (the paper's margin): rule 2's first answer is no
    x, y, th = _pose(fast, 1.0)
    assert math.hypot(*left_loiter_centre(x, y, th, p.r_l_m)) < need
    left = [t for t in fast.transitions if "left turn" in t.reason]
    assert len(left) == 1 and left[0].t_s > 2.0
    # when it switches, the circle it takes keeps the margin
    x, y, th = _pose(fast, left[0].t_s)
    assert math.hypot(*left_loiter_centre(x, y, th, p.r_l_m)) >= need - 0.5
    leave_fast = next(t.t_s for t in fast.transitions if t.mode != "INITIAL_LOITER")
    leave_paper = next(t.t_s for t in paper.transitions if t.mode != "INITIAL_LOITER")
    assert leave_paper > 0.95 * (2.0 * math.pi - 0.9) * p.r_l_m / p.airframe.v_c_mps
    assert leave_fast < 0.85 * leave_paper       # 49.1 s against 67.5 s
    assert not any("left turn" in t.reason for t in paper.transitions)


def test_rule_7_turns_out_again_only_a_quarter_loop_after_its_last_leave_point():
    """After a turn out whose Leave Point was blocked again, the next turn out waits a quarter of a
    loop (2 pi R_l / v_arc): s-turns by the Leave Point, not a reversal every few ticks."""
    p = _params("fast")
    quarter = 0.25 * 2.0 * math.pi * p.r_l_m / CoordinationLaw(1, p)._v_arc
    for since, turns in ((0.9 * quarter, False), (1.1 * quarter, True)):
        law = CoordinationLaw(1, p)
        x, y, th = _looping(law, 1.0)
        law.m.t_turned_out = 100.0 - since
        law.m.last_t, law.m.last_theta = 99.9, th
        law.update(OwnState(x, y, th, 10.0), (), 100.0)
        assert law.m.mode is Mode.COLLISION_AVOIDANCE
        assert law.m.exit_turn is turns and law.m.ccw is turns, since


def _dp_looper(p, doc_m, polar_deg, turned_rad):
    """A peer in a right loop begun at ``doc_m`` from the centre on the radial line at ``polar_deg``,
    heading in (as a loop at a Decision Point is), ``turned_rad`` round it."""
    from companion.law.geometry import right_loiter_centre
    from companion.law.types import PeerState
    a, r_l = math.radians(polar_deg), p.r_l_m
    ax, ay = doc_m * math.cos(a), doc_m * math.sin(a)
    cx, cy = right_loiter_centre(ax, ay, a + math.pi, r_l)
    b = math.atan2(ay - cy, ax - cx) - turned_rad      # clockwise from the anchor
    return PeerState(2, cx + r_l * math.cos(b), cy + r_l * math.sin(b), a + math.pi - turned_rad,
                     Mode.COLLISION_AVOIDANCE, ax, ay, math.nan, 10.0)


def test_rule_7_keeps_the_priority_of_its_loop_and_does_not_jump_a_peer_looping_nearer_the_circle():
    """Our corridor loop began 3,000 m out; the other circle's Leave Point is 2,787 m out. A peer loops
    2,900 m out on a line 6 deg away: the two corridors block each other, so the priority rule decides.
    Judged at the new Leave Point we would have the priority (the nearer DOC) and turn out, to come
    in beside a peer still looping there (at N = 38 this put two Decision-Point loops 104 m apart:
    3.4 m, s = 3 m). Our priority is the loop's anchor's, the one the peers see: the peer has it, and
    we stay in the loop. With the peer's loop begun farther out than ours, we have it, and turn out."""
    p = _params("fast")
    for peer_doc_m, turns in ((2900.0, False), (3050.0, True)):
        law = CoordinationLaw(1, p)
        x, y, th = _looping(law, 1.0)
        j = _dp_looper(p, peer_doc_m, 6.0, 2.0)
        law._peers = (j,)
        assert law._exit_turn(x, y, th) is turns, peer_doc_m
        if not turns:
            assert law.m.anchor_x == 3000.0 and not law.m.exit_turn
            # the jump: from the new Leave Point, judged at its own DOC, the corridor is free
            lp = CoordinationLaw(1, p)
            lx, ly, lth = _looping(lp, 1.0)
            lp._peers = ()
            assert lp._exit_turn(lx, ly, lth)
            assert math.hypot(lp.m.anchor_x, lp.m.anchor_y) < peer_doc_m < 3000.0
            assert lp._blocking(lp.m.anchor_x, lp.m.anchor_y, (j,), p.coordination.block_hysteresis_m)[0] == []
            assert lp._blocking(lp.m.anchor_x, lp.m.anchor_y, (j,), p.coordination.block_hysteresis_m,
                                (3000.0, 0.0))[0] == [2]


def test_a_ring_of_38_keeps_its_loops_at_the_decision_point_apart():
    """``tools/nmax.py --strategy fast --perturbed 3``'s ring of 38, seed 0 (the paper's airframe, R_o
    1 km, c = 2): rule 7 judged at the new Leave Point let UAV 32 jump UAV 34, looping at its Decision
    Point on a line 5.3 deg away, and loop at its own DP beside it, the two loops' centres 104 m apart
    (less than 2 R_l + s): 3.4 m, s = 3 m. No two loops flown at once come within s of each other now
    (sitl.loops: their centres at least 2 R_l + s apart; 0.41 of that before), and every pass keeps
    s and the hysteresis."""
    from sitl.generate import ring_params, ring_scenario
    from sitl.loops import NearestLoops
    p = ring_params({"clearance_c": 2.0, "strategy": "fast"})
    loops = NearestLoops(p)
    res = simulate(ring_scenario(38, p, seed=0), record=False, observe=loops)
    assert len({t.uav_id for t in res.transitions if t.mode == "ON_CIRCLE"}) == 38
    assert res.violation_steps == 0 and res.bound_violations == 0
    assert loops.fraction >= 1.0, loops.what
    assert res.min_sep_m >= p.safety_distance_m + p.coordination.block_hysteresis_m, res.min_sep_pair


def test_a_refusal_at_a_leave_point_inside_the_decision_point_loops_there_only_clear_of_a_peer_looping_at_its_own():
    """Rule 0 moves a clearance refusal at a Leave Point inside the Decision Point onto the right loop
    tangent to the radial line at the DP: a new circle. We reach a left circle's Leave Point 2 m
    inside the DP while a peer loops at its own DP on a line 125 m away; its anchor is farther out, so
    we hold the priority and go to the clearance check, which a UAV on the circle refuses. That DP
    loop would come within s of the peer's (centres 126 m apart, 2 R_l + s = 253 m): we go on round
    our left circle instead, checked clear when chosen (374 m). With no peer looping there, rule 0's
    loop is taken."""
    from companion.law.geometry import right_loiter_centre
    from companion.law.types import PeerState
    p = _params("fast")
    r_l, s, r_o, k = p.r_l_m, p.safety_distance_m, p.circle.radius_m, p.coordination
    d_dp = CoordinationLaw(1, p)._d_dp_m
    r_lp = math.sqrt((r_o + r_l + s + k.dp_tolerance_m + 1.0) ** 2 - r_l ** 2)
    assert r_lp < d_dp
    phi = -r_l / d_dp                      # our line, 125 m clockwise of the peer's at the DP
    lx, ly, th = r_lp * math.cos(phi), r_lp * math.sin(phi), phi + math.pi
    ours = left_loiter_centre(lx, ly, th, r_l)
    looper = _dp_looper(p, d_dp + 1.5, 0.0, 2.0)
    theirs = right_loiter_centre(looper.anchor_x_m, looper.anchor_y_m, math.pi, r_l)
    ca = phi + p.arrival_offset_rad - 0.5 * p.clearance_rad      # the middle of our clearance arc
    on = PeerState(3, r_o * math.cos(ca), r_o * math.sin(ca), ca + math.pi / 2, Mode.ON_CIRCLE,
                   r_o * math.cos(ca), r_o * math.sin(ca), ca, 10.0)
    for peers, keeps in (((looper, on), True), ((on,), False)):
        law = CoordinationLaw(1, p)
        m = law.m
        m.started, m.mode, m.ccw, m.turn_chosen, m.leave_armed = True, Mode.INITIAL_LOITER, True, True, True
        m.loiter_cx, m.loiter_cy = ours
        m.anchor_x, m.anchor_y = lx, ly
        m.t_start, m.last_t, m.last_theta = 0.0, 99.9, th - 0.01
        law.update(OwnState(lx, ly, th, 10.0), peers, 100.0)
        assert m.mode is Mode.COLLISION_AVOIDANCE and m.ca_cause == "clearance" and m.blockers == (3,), m.reason
        dp_loop = right_loiter_centre(d_dp * math.cos(phi), d_dp * math.sin(phi), th, r_l)
        assert math.hypot(dp_loop[0] - theirs[0], dp_loop[1] - theirs[1]) < 2 * r_l + s
        if keeps:
            assert m.ccw and (m.loiter_cx, m.loiter_cy) == ours
            assert math.hypot(ours[0] - theirs[0], ours[1] - theirs[1]) >= 2 * r_l + s + k.block_hysteresis_m
        else:
            assert not m.ccw and math.hypot(m.loiter_cx - dp_loop[0], m.loiter_cy - dp_loop[1]) < 1e-6


def test_a_new_circle_keeps_2_r_l_plus_s_from_the_right_turns_of_a_peer_inbound_and_3_r_l_from_a_peer_off_its_line():
    """Rules 0, 2 and 7 test a circle they would take against the peers. A peer inbound on its radial
    loops, if ever, to its right (a committed one never): the circle needs 2 R_l + s (and the
    hysteresis) from the centres of the right turns along the rest of its path, so it keeps s from
    any loop there, and, from a cruising peer, R_l + s from its path, though it be nearer than the
    3 R_l + s all round that a peer off its radial line still gets (a pad of 2 R_l sin(0.025) for a
    cruising peer's course, up to 0.05 rad off inbound)."""
    from companion.law.fast_rules import _RADIAL_HEADING_RAD
    from companion.law.geometry import right_loiter_centre
    from companion.law.types import PeerState
    p = _params("fast")
    law = CoordinationLaw(1, p)
    r_l, need = p.r_l_m, law._circle_clear_m
    pad = 2.0 * r_l * math.sin(0.5 * _RADIAL_HEADING_RAD)
    reach = 3.0 * r_l + p.safety_distance_m + p.coordination.block_hysteresis_m
    d = p.d_fcp_m + 300.0                # inbound (west) on the radial at polar angle 0, 300 m before its FCP

    def clear(mode, th, cl):
        j = PeerState(2, d, 0.0, th, mode, d, 0.0, 0.1 if mode is Mode.FINAL_APPROACH else math.nan, 30.0)
        return law._other_circle_clear(cl, cl[0], cl[1] - r_l, (j,))

    # its right turns' centres run from (d, R_l) to (d_fcp, R_l): a circle centred below them (on its left)
    for mode, extra in ((Mode.FINAL_APPROACH, 0.0), (Mode.CRUISE, pad)):
        assert clear(mode, math.pi, (d - 150.0, r_l - need - extra - 1.0))
        assert not clear(mode, math.pi, (d - 150.0, r_l - need - extra + 1.0)), mode
        assert math.hypot(150.0, r_l - need - extra - 1.0) < reach
    # on its right, a cruising peer's loops reach: 2 R_l + s from those centres is 3 R_l + s from its path
    assert clear(Mode.CRUISE, math.pi, (d - 150.0, r_l + need + pad + 1.0))
    assert not clear(Mode.CRUISE, math.pi, (d - 150.0, r_l + need + pad - 1.0))
    # a cruising peer off its radial line gets 3 R_l + s all round (and 2 R_l + s from both circles through it)
    off = math.pi + 2.0 * _RADIAL_HEADING_RAD
    assert not clear(Mode.CRUISE, off, (d - 150.0, r_l - need - pad - 1.0))
    assert clear(Mode.CRUISE, off, (d - 150.0, -reach - 1.0))
    # in its final turn: the turn's own centre counts, and nothing else
    cf = right_loiter_centre(p.d_fcp_m, 0.0, math.pi, r_l)
    a = math.atan2(-cf[1], -cf[0]) + 0.5 * p.psi_rad       # half-way round the final arc, clockwise
    x, y = cf[0] + r_l * math.cos(a), cf[1] + r_l * math.sin(a)
    j = PeerState(2, x, y, a - 0.5 * math.pi, Mode.FINAL_APPROACH, x, y, 0.1, 30.0)
    u = math.hypot(*cf)
    for dd, ok in ((need + 1.0, True), (need - 1.0, False)):
        cl = (cf[0] * (1.0 + dd / u), cf[1] * (1.0 + dd / u))      # straight out from the turn's centre
        assert law._other_circle_clear(cl, cl[0], cl[1], (j,)) is ok, dd
