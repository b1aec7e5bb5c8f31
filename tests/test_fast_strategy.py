"""The ``fast`` strategy (companion/fast.py): its rules on the three cases of issue 12, its parameters,
and its memory. Its safety over random swarms is tests/test_fast_properties.py."""
import dataclasses
import math
from pathlib import Path

import pytest

from companion.law.fast import FastLaw, left_leave_point, left_loiter_centre
from companion.law import CoordinationLaw
from companion.law.params import ConfigError, LawParams
from companion.peers.codec import decode_orbit, orbit_payload
from companion.scenario import UavStart, load_scenario
from companion.law.types import Mode, OwnState, PeerState
from sitl.bound import swarm_bound
from sitl.generate import make_scenario, satisfies_assumption1
from sitl.kinematic import simulate
from tests.helpers import PAPER_AIRFRAME, PAPER_CIRCLE

NAN = float("nan")
ROOT = Path(__file__).resolve().parent.parent


def _params(strategy, **coordination):
    return LawParams.from_dicts(PAPER_AIRFRAME, PAPER_CIRCLE, {"clearance_c": 2.0, "strategy": strategy, **coordination})


def _fly(starts, strategy, **coordination):
    p = _params(strategy, **coordination)
    assert satisfies_assumption1(starts, p)
    sc = make_scenario("case", p, starts, dt_s=0.1, t_max_s=4000.0, settle_s=0.0)
    res = simulate(sc, record=False)
    joins = {t.uav_id: t.t_s for t in res.transitions if t.mode == "ON_CIRCLE"}
    assert set(joins) == {u.id for u in starts}
    assert res.violation_steps == 0 and res.bound_violations == 0
    return res, max(joins.values()) / swarm_bound(sc).swarm_s


def _campaign_params(v_c, omega_max, radius, c, s):
    """A campaign case's law (sitl.campaign_spec.law_params: v_min 0.8 v_c, v_max 1.2 v_c), strategy fast."""
    return LawParams.from_dicts(
        {"v_c_mps": v_c, "v_min_mps": 0.8 * v_c, "v_max_mps": 1.2 * v_c, "omega_max_radps": omega_max, "r_uav_m": 1.5},
        {"radius_m": radius}, {"clearance_c": c, "safety_distance_m": s, "strategy": "fast"})


def _loops(res, cause=""):
    return [t for t in res.transitions if t.mode == "COLLISION_AVOIDANCE" and cause in t.reason]


def test_the_strategy_is_chosen_by_the_parameter_and_a_bad_one_is_one_line():
    assert type(CoordinationLaw(1, _params("paper"))) is CoordinationLaw
    assert type(CoordinationLaw(1, _params("fast"))) is FastLaw
    with pytest.raises(ConfigError) as e:
        _params("quick")
    assert "coordination.strategy" in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(ConfigError) as e:
        _params("fast", fast_arc_turn_fraction=1.5)
    assert "fast_arc_turn_fraction" in str(e.value)


def test_three_uavs_on_one_radial_line_follow_instead_of_yielding():
    """Issue 12, case 1: 500 m apart heading in. The paper's law makes the second and third loop;
    fast lets them follow and brings all three on at the bound."""
    line = [UavStart(k + 1, 2000.0 + 500.0 * k, 0.0, math.pi) for k in range(3)]
    paper, r_paper = _fly(line, "paper")
    fast, r_fast = _fly(line, "fast")
    assert len(_loops(paper, "corridor")) >= 2
    assert _loops(fast) == []
    assert r_fast < 1.15 < r_paper          # 1.09: the final arcs at v_c (fast_arc_turn_fraction 0.8)
    assert fast.min_sep_m > 2.0 * _params("fast").r_l_m


def test_the_start_turn_is_the_shorter_one():
    """Issue 12, case 2: heading 100 deg off the centre, the paper's law loiters right most of a
    circle; fast turns left (reason says so) and reaches the circle at the bound."""
    start = [UavStart(1, 3000.0, 0.0, math.radians(100.0))]
    paper, r_paper = _fly(start, "paper")
    fast, r_fast = _fly(start, "fast")
    assert any("left turn" in t.reason for t in fast.transitions)
    assert not any("left turn" in t.reason for t in paper.transitions)
    assert r_fast < 1.1 and r_paper > 1.4     # 1.06: the final arc at v_c (fast_arc_turn_fraction 0.8)


def test_a_uav_the_paper_refuses_at_the_decision_point_chooses_its_speed_instead():
    """Issue 12, case 3: one UAV already on the circle would sit in the clearance arc when the other
    reaches its Decision Point at v_c: the paper's law loops there, fast flies slower (within the
    bounds) and takes the slot behind it without a loop."""
    a0 = -1.448
    starts = [UavStart(1, 1000.0 * math.cos(a0), 1000.0 * math.sin(a0), a0 + math.pi / 2),
              UavStart(2, 2500.0, 0.0, math.pi)]
    paper, _ = _fly(starts, "paper")
    fast, _ = _fly(starts, "fast")
    assert len(_loops(paper, "clearance")) == 1
    assert _loops(fast) == []
    t_paper = max(t.t_s for t in paper.transitions if t.mode == "ON_CIRCLE")
    t_fast = max(t.t_s for t in fast.transitions if t.mode == "ON_CIRCLE")
    assert t_fast < t_paper - 30.0
    assert fast.min_sep_m > 10.0 * _params("fast").safety_distance_m


def test_a_left_turn_is_refused_next_to_a_peer():
    """Two UAVs side by side, both facing away from the centre: alone each would turn left, but the
    left circle of the inner one would come within 2 R_l + s of the outer one's circles. Rule 2 is
    asked again every tick: a left turn it takes later keeps that gap from both circles through the
    peer's pose then."""
    p = _params("fast")
    alone = [UavStart(1, 3000.0, 0.0, math.radians(100.0))]
    res, _ = _fly(alone, "fast")
    first = [t for t in res.transitions if t.uav_id == 1 and "left turn" in t.reason]
    assert first and first[0].t_s < 1.5
    # a peer 3 R_l to its left, same heading: Assumption 1 holds, but its right circle is R_l from
    # our left circle's centre
    th = math.radians(100.0)
    d = 3.0 * p.r_l_m
    pair = [UavStart(1, 3000.0, 0.0, th), UavStart(2, 3000.0 - d * math.sin(th), d * math.cos(th), th)]
    assert satisfies_assumption1(pair, p)
    res = simulate(make_scenario("pair", p, pair, dt_s=0.1, t_max_s=4000.0, settle_s=0.0), record=True, sample_s=0.1)
    assert {t.uav_id for t in res.transitions if t.mode == "ON_CIRCLE"} == {1, 2}
    assert res.violation_steps == 0 and res.bound_violations == 0
    left = [t for t in res.transitions if t.uav_id == 1 and "left turn" in t.reason]
    assert all(t.t_s > 1.5 for t in left)
    for t in left:
        rows = {r[1]: r for r in res.rows if abs(r[0] - t.t_s) < 0.05}
        me, j = rows[1], rows[2]
        cl = left_loiter_centre(me[2], me[3], me[4], p.r_l_m)
        for side in (1.0, -1.0):
            cj = (j[2] + side * p.r_l_m * math.sin(j[4]), j[3] - side * p.r_l_m * math.cos(j[4]))
            assert math.dist(cl, cj) >= CoordinationLaw(1, p)._circle_clear_m - 1.0


def test_left_loiter_geometry():
    r_l = 100.0
    cx, cy = left_loiter_centre(2000.0, 0.0, math.pi / 2, r_l)    # heading north: centre to the west
    assert (cx, cy) == pytest.approx((1900.0, 0.0))
    lx, ly = left_leave_point(cx, cy, r_l)
    assert math.hypot(lx - cx, ly - cy) == pytest.approx(r_l)
    # there, the counter-clockwise velocity points at the origin
    vx, vy = -(ly - cy), lx - cx
    assert (vx * -lx + vy * -ly) / (math.hypot(vx, vy) * math.hypot(lx, ly)) == pytest.approx(1.0)
    assert left_leave_point(50.0, 0.0, r_l) is None


def test_speeds_stay_in_the_bounds_and_loiters_use_the_arc_speed():
    p = _params("fast")
    law = CoordinationLaw(1, p)
    assert law._v_arc == pytest.approx(max(10.0, min(12.0, 0.8 * 0.1 * p.r_l_m)))
    c = law.update(OwnState(3000.0, 0.0, math.radians(100.0), 10.0), [], 0.0)
    assert c.mode is Mode.INITIAL_LOITER and 8.0 <= c.v_mps <= 12.0 and abs(c.omega_radps) <= 0.1


def test_snapshot_and_restore_replay_the_fast_law_decision_for_decision():
    p = _params("fast")
    a = CoordinationLaw(1, p)
    x, y, th = 3000.0, 0.0, math.radians(100.0)
    for k in range(30):
        c = a.update(OwnState(x, y, th, c.v_mps if k else 10.0), [], 0.1 * k)
        x, y, th = x + c.v_mps * 0.1 * math.cos(th), y + c.v_mps * 0.1 * math.sin(th), th + c.omega_radps * 0.1
    snap = a.snapshot()
    b = CoordinationLaw(1, p)
    b.restore(snap)
    assert b.m.ccw == a.m.ccw and b.m.turn_chosen
    own = OwnState(x, y, th, c.v_mps)
    ca, cb = a.update(own, [], 3.0), b.update(own, [], 3.0)
    assert (ca.mode, ca.v_mps, ca.omega_radps, ca.reason, ca.anchor_x_m, ca.anchor_y_m) == \
           (cb.mode, cb.v_mps, cb.omega_radps, cb.reason, cb.anchor_x_m, cb.anchor_y_m)


def test_the_peer_speed_reaches_the_law_from_the_message():
    """No new field on the wire: the version-1 ORBIT message already carries V_MPS; the decoded
    PeerState now passes it on (fast's follow rule reads it)."""
    from pymavlink.dialects.v20 import ardupilotmega as mav
    data = orbit_payload(seq=3, mode=int(Mode.CRUISE), x_m=1500.0, y_m=20.0, theta_rad=3.1, anchor_x_m=1500.0,
                         anchor_y_m=20.0, slot_rad=float("nan"), v_mps=11.5)
    enc = mav.MAVLink(None, srcSystem=7, srcComponent=191)
    msg = mav.MAVLink(None).parse_buffer(enc.debug_float_array_encode(5, b"ORBIT", 1, data).pack(enc))[0]
    out = decode_orbit(msg)
    assert not isinstance(out, str)
    assert out.peer_state().v_mps == pytest.approx(11.5)


def _cruiser(uid, r_m, polar_rad, v_mps=12.0, heading_off_rad=0.0):
    """A peer cruising in on its radial line at polar angle ``polar_rad``, ``r_m`` from the centre."""
    x, y = r_m * math.cos(polar_rad), r_m * math.sin(polar_rad)
    return PeerState(uid, x, y, polar_rad + math.pi + heading_off_rad, Mode.CRUISE, x, y, float("nan"), v_mps)


def test_follow_a_uav_ahead_on_a_neighbouring_radial_line():
    """Rule 4 on radial lines apart: flying in, the distance between two UAVs is at least the
    difference of their distances to the centre, so one far enough nearer the centre is followed
    whatever side of our line it is on, within the spread, the gap widened for the loops' centres."""
    p = _params("fast")
    law = CoordinationLaw(1, p)
    ax, ay = 3000.0, 0.0
    need = law._follow_gap_m
    for polar in (0.0, 0.15, -0.15, 0.5):
        gap = need + 2.0 * p.r_l_m * math.sin(0.5 * abs(polar))
        assert law._followable(ax, ay, _cruiser(2, 3000.0 - gap - 1.0, polar))
        assert not law._followable(ax, ay, _cruiser(2, 3000.0 - gap + 1.0, polar))
    assert not law._followable(ax, ay, _cruiser(2, 3000.0 - 2.0 * need, 0.7))          # beyond the spread
    assert not law._followable(ax, ay, _cruiser(2, 3000.0 - 2.0 * need, 0.1, heading_off_rad=0.4))  # not flying in
    assert not law._followable(ax, ay, _cruiser(2, 3000.0 + 2.0 * need, 0.0))          # behind us


def test_predicted_passing_counts_the_loop_each_may_begin_on_its_right():
    """Rule 5: a UAV that may still loop occupies, beside its track, the right loop it would begin
    (a disc of R_l centred R_l to the right of its course), not a disc of 2 R_l all round. Two UAVs
    flying in abreast at one speed on converging radial lines, either side: the loops then need
    them 2 R_l + s + hysteresis apart up to their Decision Points (4 R_l + ... before). The final
    arcs, each in the disc on its chord (radius R_l sin(psi / 2)), need less: the loops decide."""
    p = _params("fast")
    law = CoordinationLaw(1, p)
    law._own_v = 12.0
    base = p.safety_distance_m + p.coordination.block_hysteresis_m
    r_l, l_a = p.r_l_m, p.l_a_m
    rho = r_l * math.sin(0.5 * p.psi_rad)
    # (the paper airframe, R_o 1 km: with discs of l_a about the FCPs, the arcs decided, at 2 l_a + base)
    assert 2.0 * rho + base < 2.0 * r_l + base < 2.0 * l_a + base < 4.0 * r_l + base

    def clear_at_dp(gap_m, side):
        half = math.asin(0.5 * gap_m / p.d_dp_m)          # the chord between the two lines at the DP
        return law._passes_clear(3000.0, 0.0, _cruiser(2, 3000.0, side * 2.0 * half))

    for side in (1.0, -1.0):
        assert clear_at_dp(2.0 * r_l + base + 10.0, side)
        assert not clear_at_dp(2.0 * r_l + base - 10.0, side)


def test_a_final_arc_is_held_piece_by_piece_in_the_discs_on_their_chords_and_only_a_pose_on_such_an_arc_has_them():
    """Rules 5 and 6 place a final arc, FCP to arrival point (or the rest of it, from a pose on it), in
    the discs whose diameters are the chords of its equal pieces, each piece dated in turn: every point
    of the ideal arc lies in its piece's disc, the arrival point on the last one's edge, the discs
    smaller than the whole arc's. A pose whose right circle is not R_o + R_l out is on no final arc."""
    from companion.law.fast_rules import _ARC_PARTS
    p = _params("fast")
    law = CoordinationLaw(1, p)
    r_l, r_o, phi = p.r_l_m, p.circle.radius_m, 0.7
    fcp = (p.d_fcp_m * math.cos(phi), p.d_fcp_m * math.sin(phi))
    c = (fcp[0] - r_l * math.sin(phi), fcp[1] + r_l * math.cos(phi))      # the final turn's centre
    start = math.atan2(fcp[1] - c[1], fcp[0] - c[0])
    v = p.airframe.v_c_mps
    for k in range(0, 10):                 # from the FCP, and from poses along the arc
        a0 = start - k * p.psi_rad / 10.0
        x, y = c[0] + r_l * math.cos(a0), c[1] + r_l * math.sin(a0)
        th = a0 - math.pi / 2             # clockwise about c
        discs, length = law._arc_parts(x, y, th)
        assert len(discs) == _ARC_PARTS and length == pytest.approx(r_l * p.psi_rad * (1 - k / 10.0))
        sweep = a0 - (start - p.psi_rad)
        for i, (mx, my, rad) in enumerate(discs):
            piece = [a0 - sweep * (i + f / 20.0) / _ARC_PARTS for f in range(21)]
            far = max(math.hypot(c[0] + r_l * math.cos(a) - mx, c[1] + r_l * math.sin(a) - my) for a in piece)
            assert far <= rad + 1e-6 and rad < r_l * math.sin(0.5 * sweep) + 1e-9
        end = (c[0] + r_l * math.cos(start - p.psi_rad), c[1] + r_l * math.sin(start - p.psi_rad))
        assert math.hypot(*end) == pytest.approx(r_o, abs=1e-6)             # the arrival point
        mx, my, rad = discs[-1]
        assert math.hypot(end[0] - mx, end[1] - my) == pytest.approx(rad, abs=1e-6)
        # the track dates the pieces in turn at v; the last lasts a whole arc's time
        track = law._track(x, y, v, True, True, th)
        assert [c for t in track for c in t[2:4]] == pytest.approx([c for d in discs for c in d[:2]])
        assert track[0][0] == 0.0 and track[-1][1] == pytest.approx(p.l_a_m / v)
        if k == 0:
            # the whole arc as the rules take it for a radial line from beyond the FCP (turned from the line at 0)
            out = law._track(fcp[0] * 1.2, fcp[1] * 1.2, v, True, False)
            t_f = 0.2 * p.d_fcp_m / v
            assert [c for t in out[1:] for c in t[2:4]] == pytest.approx([c for d in discs for c in d[:2]])
            assert [t[0] for t in out[1:]] == pytest.approx([t_f + i * p.l_a_m / v / _ARC_PARTS for i in range(_ARC_PARTS)])
    # off any final arc: heading inbound 300 m outside the FCP, or on the FCP heading outbound
    assert law._arc_parts(fcp[0] * 1.3, fcp[1] * 1.3, phi + math.pi) is None
    assert law._arc_parts(fcp[0], fcp[1], phi) is None


def test_a_looping_peer_beside_our_path_counts_against_the_right_loop_we_may_begin():
    """Rule 6: a loop we may begin before our Decision Point is a right loop, so a peer's loiter
    circle on our left needs only R_l + s + hysteresis from our path (its own radius, and s), one on
    our right 3 R_l + s + hysteresis, as the paper's 2 R_l all round asked of both sides."""
    from companion.law.geometry import leave_point
    p = _params("fast")
    law = CoordinationLaw(1, p)
    r_l = p.r_l_m
    base = r_l + p.safety_distance_m + p.coordination.block_hysteresis_m

    def looping_at(cx, cy):
        th = 0.3                                   # any pose on the clockwise circle about (cx, cy)
        x, y = cx - r_l * math.sin(th), cy + r_l * math.cos(th)
        lx, ly = leave_point(cx, cy, r_l)
        return PeerState(2, x, y, th, Mode.INITIAL_LOITER, lx, ly, float("nan"), 10.0)

    # we fly in from (3000, 0) along -x: our right is +y
    assert law._clear_of_loiter(3000.0, 0.0, looping_at(2800.0, -(base + 5.0)))
    assert not law._clear_of_loiter(3000.0, 0.0, looping_at(2800.0, -(base - 5.0)))
    assert not law._clear_of_loiter(3000.0, 0.0, looping_at(2800.0, base + 5.0))
    assert law._clear_of_loiter(3000.0, 0.0, looping_at(2800.0, base + 2.0 * r_l + 5.0))


def test_a_uav_facing_the_centre_just_past_its_leave_point_leaves_at_once():
    """Started 0.2 rad past its Leave Point (the centre 0.2 rad to its left): the paper's law waits a
    whole right loop for the next pass; fast leaves after its one second, its corridor starting
    where it is. With a peer loitering across that corridor it loops its initial circle from there,
    as from a Leave Point."""
    start = [UavStart(1, 3000.0, 0.0, math.pi - 0.2)]
    paper, r_paper = _fly(start, "paper")
    fast, r_fast = _fly(start, "fast")
    leave = [t for t in fast.transitions if t.mode == "CRUISE"]
    assert leave[0].t_s < 1.5 and "facing the centre" in leave[0].reason
    p = _params("fast")
    loop_s = 2.0 * math.pi * p.r_l_m / 10.0
    assert [t.t_s for t in paper.transitions if t.mode == "CRUISE"][0] > 0.8 * loop_s
    assert r_fast < 1.1 < r_paper
    # a peer in its initial loiter 4 R_l ahead on that corridor: blocked, loops on (no separation loss: _fly)
    pair = start + [UavStart(2, 3000.0 - 4.0 * p.r_l_m, 0.0, math.pi / 2)]
    res, _ = _fly(pair, "fast")
    first = [t for t in res.transitions if t.uav_id == 1 and t.mode != "INITIAL_LOITER"][0]
    assert first.mode == "COLLISION_AVOIDANCE" and "facing the centre" in first.reason


def test_a_uav_looping_for_a_blocked_corridor_turns_out_of_the_loop_once_it_is_free():
    """Rule 7: UAV 1 cruises in and is blocked by UAV 2 leaving its loiter across the corridor. The
    paper's law loops a whole circle; fast turns out of the loop on the left circle through its pose
    as soon as the corridor from that circle's Leave Point is free, and leaves from there."""
    starts = [UavStart(1, 3000.0, 0.0, math.pi), UavStart(2, 2800.0, -250.0, 3.0 * math.pi / 2.0)]
    loop_s = 2.0 * math.pi * _params("fast").r_l_m / 10.0
    fast, r_fast = _fly(starts, "fast")
    one = [t for t in fast.transitions if t.uav_id == 1 and t.t_s > 0.05]
    assert one[0].mode == "COLLISION_AVOIDANCE" and "blocked" in one[0].reason
    assert "turning out of the loop" in one[1].reason
    assert one[2].mode == "CRUISE" and "leave point" in one[2].reason
    assert one[2].t_s - one[0].t_s < 0.5 * loop_s
    paper, r_paper = _fly(starts, "paper")
    ca = [t for t in paper.transitions if t.uav_id == 1 and t.t_s > 0.05]
    assert ca[0].mode == "COLLISION_AVOIDANCE" and ca[1].t_s - ca[0].t_s > 0.95 * loop_s
    assert r_fast < r_paper - 0.3


def _looping(law, turned_rad):
    """``law`` in a right loop for a blocked corridor, begun at (3000, 0) heading in, ``turned_rad``
    round it; returns its pose."""
    from companion.law.geometry import right_loiter_centre
    r_l = law.p.r_l_m
    m = law.m
    m.started, m.mode, m.ca_cause, m.turned = True, Mode.COLLISION_AVOIDANCE, "corridor", turned_rad
    m.anchor_x, m.anchor_y, m.line_phi = 3000.0, 0.0, 0.0
    m.loiter_cx, m.loiter_cy = right_loiter_centre(3000.0, 0.0, math.pi, r_l)
    # clockwise round (cx, cy) from the anchor
    a0 = math.atan2(0.0 - m.loiter_cy, 3000.0 - m.loiter_cx) - turned_rad
    return m.loiter_cx + r_l * math.cos(a0), m.loiter_cy + r_l * math.sin(a0), math.pi - turned_rad


def test_rule_7_turns_out_only_onto_a_clear_shorter_circle_with_a_free_corridor():
    p = _params("fast")
    r_l = p.r_l_m
    law = CoordinationLaw(1, p)
    x, y, th = _looping(law, 1.0)
    law._peers = ()
    assert law._exit_turn(x, y, th)
    m = law.m
    assert m.ccw and m.exit_turn and math.isnan(m.line_phi)
    cl = left_loiter_centre(x, y, th, r_l)
    assert (m.loiter_cx, m.loiter_cy) == pytest.approx(cl)
    assert (m.anchor_x, m.anchor_y) == pytest.approx(left_leave_point(*cl, r_l))
    # too early (still heading in) or too late (the centre straight behind, less than 0.05 rad off): no
    for turned in (0.5 * p.coordination.leave_tolerance_rad, math.pi - 0.1):
        law = CoordinationLaw(1, p)
        x, y, th = _looping(law, turned)
        law._peers = ()
        assert not law._exit_turn(x, y, th)
    # a peer loitering beside the left circle: refused within 2 R_l + s + hysteresis, centre to centre
    gap = law._circle_clear_m
    for d, ok in ((gap + 5.0, True), (gap - 5.0, False)):
        law = CoordinationLaw(1, p)
        x, y, th = _looping(law, 1.0)
        cl = left_loiter_centre(x, y, th, r_l)
        u = (cl[0] - law.m.loiter_cx, cl[1] - law.m.loiter_cy)   # away from our right circle
        n = math.hypot(*u)
        jcx, jcy = cl[0] + d * u[0] / n, cl[1] + d * u[1] / n     # its circle: the left one through its pose
        law._peers = (PeerState(2, jcx, jcy - r_l, 0.0, Mode.INITIAL_LOITER, jcx + r_l, jcy, float("nan"), 10.0),)
        assert law._exit_turn(x, y, th) is ok, d
    # a peer looping across the corridor from the new Leave Point: stays in the loop
    law = CoordinationLaw(1, p)
    x, y, th = _looping(law, 1.0)
    lp = left_leave_point(*left_loiter_centre(x, y, th, r_l), r_l)
    bx, by = 0.7 * lp[0], 0.7 * lp[1] + 3.0 * r_l
    law._peers = (PeerState(2, bx, by, 0.0, Mode.INITIAL_LOITER, bx, by + r_l, float("nan"), 10.0),)
    assert law.yielding_to(lp[0], lp[1], law._peers) == [2]
    law.m.following = ()
    assert not law._exit_turn(x, y, th) and not law.m.ccw


def test_rule_3_reads_peers_beyond_the_detection_range_only_as_far_as_fast_traffic_reach():
    """A UAV on the circle, out of detection range, will sit in our clearance arc if we fly on at
    v_max: with ``fast_traffic_reach`` 3 rule 3 sees it and slows; at the default 1 (the paper's
    limited detection) and at a reach short of it, rule 3 does not see it."""

    def cruise_speed(reach, beta):
        p = _params("fast", fast_traffic_reach=reach)
        law = CoordinationLaw(1, p)
        own = OwnState(2000.0, 0.0, math.pi, p.airframe.v_max_mps)
        law.update(own, [], 0.0)
        law.m.mode, law.m.line_phi = Mode.CRUISE, 0.0
        r_o = p.circle.radius_m
        peer = PeerState(2, r_o * math.cos(beta), r_o * math.sin(beta), beta + math.pi / 2, Mode.ON_CIRCLE,
                         r_o * math.cos(beta), r_o * math.sin(beta), beta, p.airframe.v_c_mps)
        cmd = law.update(own, [peer], 0.05)
        assert law.m.mode is Mode.CRUISE
        return cmd.v_mps, math.hypot(2000.0 - peer.x_m, peer.y_m), p

    slowed = []
    for i in range(60):
        beta = -1.2 + 0.02 * i
        v3, d, p = cruise_speed(3.0, beta)
        v1, _, _ = cruise_speed(1.0, beta)
        assert d > p.detection_range_m
        assert v1 == pytest.approx(p.airframe.v_max_mps)    # out of range: rule 3 does not see it
        if d < 3.0 * p.detection_range_m and v3 < p.airframe.v_max_mps - 0.1:
            slowed.append((beta, d))
    assert slowed, "rule 3 never slowed for the far peer"
    beta, d = slowed[0]
    reach_short = 0.5 * (1.0 + d / p.detection_range_m)      # between the detection range and the peer
    assert reach_short * p.detection_range_m < d
    v, _, _ = cruise_speed(reach_short, beta)
    assert v == pytest.approx(p.airframe.v_max_mps)


def test_fast_traffic_reach_below_one_is_a_one_line_error():
    with pytest.raises(ConfigError) as e:
        _params("fast", fast_traffic_reach=0.5)
    assert "coordination.fast_traffic_reach" in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("bad", [-0.5, "fast", float("nan")])
def test_a_negative_or_non_numeric_speed_tolerance_is_a_one_line_error(bad):
    with pytest.raises(ConfigError) as e:
        _params("fast", fast_speed_tolerance_mps=bad)
    assert "coordination.fast_speed_tolerance_mps" in str(e.value) and "\n" not in str(e.value)


def test_a_clearance_loop_surely_refused_at_its_next_pass_is_timed_for_a_slot_further_on(monkeypatch):
    """Campaign case 8479 (3 UAVs, R_o / R_l = 2.1): a loop at the Decision Point takes about half the
    circle's period, and the two UAVs on the circle are about half a circle apart, so every pass
    brought one of them into UAV 2's clearance arc: five refusals and 811.8 s, 10.3 times the bound.
    When the clearance rule will refuse it at the next pass at every loop speed, the loop is timed
    for a slot one or two loops on. Rule 2 is asked here only at one second, as when the case was
    found: asked every tick, UAV 3 turns left at 14 s and UAV 2 then meets no refusal at all."""
    once = FastLaw._choose_turn

    def at_one_second(self, *args):
        switched = once(self, *args)
        self.m.turn_chosen = True
        return switched
    monkeypatch.setattr(FastLaw, "_choose_turn", at_one_second)
    p = _campaign_params(29.591843165568097, 0.07095689069290922, 1081.143349934782, 1.881612863770032,
                         17.920206980022968)
    starts = [UavStart(1, 2005.5716294222905, 3083.3419162934406, -1.9293522697520755),
              UavStart(2, 642.5514979522911, -3434.7961995060055, 2.324492046847136),
              UavStart(3, 257.4942255466028, -1301.8984623103236, -0.20897833615869654)]
    sc = make_scenario("case-8479", p, starts, dt_s=0.02 / p.airframe.omega_max_radps, t_max_s=4000.0, settle_s=0.0)
    res = simulate(sc, record=False)
    joins = {t.uav_id: t.t_s for t in res.transitions if t.mode == "ON_CIRCLE"}
    assert set(joins) == {1, 2, 3}
    assert res.violation_steps == 0 and res.bound_violations == 0
    refusals = [t for t in _loops(res, "clearance") if t.uav_id == 2]
    assert 1 <= len(refusals) <= 2
    assert joins[2] < 600.0
    assert joins[2] / swarm_bound(sc).swarm_s < 7.0


def _case_166():
    """Campaign case 166 (4 UAVs, R_o / R_l = 4.7): UAV 2's radial line met no free slot at any speed,
    and the clearance rule refused it at its Decision Point: 399.7 s, 2.1 times the bound, before rule 8."""
    p = _campaign_params(8.36899390443714, 0.0737022381690796, 713.4608341624705, 1.6379337027264171,
                         29.02400170639115)
    starts = [UavStart(1, -1232.7992999546666, 1415.5575806752622, -2.5707775597048887),
              UavStart(2, -1330.2325229445917, -1511.8684696005455, -1.7617669686540323),
              UavStart(3, -900.4135881948075, -292.1869584737445, -2.787448435820338),
              UavStart(4, -1860.8432584184002, 1293.0867394058923, 1.8519129047374685)]
    return p, starts


def _off_inbound(x, y, th):
    return abs(math.remainder(th - math.atan2(-y, -x), 2 * math.pi))


def test_a_cruise_with_no_free_slot_on_its_line_steers_for_one_only_where_no_deciding_peer_sees_it():
    """Rule 8: UAV 3 of ``configs/scenarios/sitl_fast3_steer.yaml`` (two UAVs start on the circle, the
    third where no speed on its line serves) flies its cruise off inbound (the corridor turning with
    it) to meet a free slot, and joins without a refusal; it steers only while every peer in
    detection range is on the circle or committed, and never nearer the centre than a loop's reach
    outside the Decision Point. (Campaign cases 166 and 147, this test's swarms before, no longer
    steer: rule 9 and fast's Decision Point, a margin further out, changed their timing.)"""
    sc = load_scenario(ROOT / "configs" / "scenarios" / "sitl_fast3_steer.yaml")
    p = LawParams(sc.params.airframe, sc.params.circle, dataclasses.replace(sc.params.coordination, strategy="fast"))
    sc = dataclasses.replace(sc, params=p)
    dt = sc.sim.dt_s
    res = simulate(sc, sample_s=dt)
    joins = {t.uav_id: t.t_s for t in res.transitions if t.mode == "ON_CIRCLE"}
    assert set(joins) == {1, 2, 3}
    assert res.violation_steps == 0 and res.bound_violations == 0
    assert not _loops(res)
    assert max(joins.values()) / swarm_bound(sc).swarm_s < 1.3
    by_t: dict[float, list] = {}
    for row in res.rows:
        by_t.setdefault(row[0], []).append(row)
    law = FastLaw(2, p)
    r_end = law._r_steer_end_m
    steered = 0
    for rows in by_t.values():
        for (t, i, x, y, th, v, w, mode) in rows:
            if mode != "CRUISE" or _off_inbound(x, y, th) < 0.6:
                continue
            steered += i == 3
            assert math.hypot(x, y) > r_end - 2.0 * v * dt
            # the peers' positions of this tick are within a step of what the law saw
            for (_, j, xj, yj, _, _, _, mj) in rows:
                if j != i and math.hypot(xj - x, yj - y) < p.detection_range_m - 2.0 * p.airframe.v_max_mps * dt:
                    assert mj in ("ON_CIRCLE", "FINAL_APPROACH"), (t, i, j, mj)
    assert steered > 0


def _cruising_law(p, r0_m):
    law = FastLaw(1, p)
    law.update(OwnState(r0_m, 0.0, math.pi, p.airframe.v_max_mps), [], 0.0)
    law.m.mode, law.m.line_phi, law.m.turn_chosen = Mode.CRUISE, 0.0, True
    return law


def test_rule_8_steers_only_when_no_speed_serves_and_no_peer_in_view_takes_corridor_decisions():
    """On its radial line (x axis, inbound) a UAV meets a peer on the circle placed so that no speed in
    [v_min, v_max] reaches the Decision Point as a free slot passes: it turns off inbound. With one
    more peer in view that is still looping out of the way, it holds its line, as rule 3 alone."""
    p, _ = _case_166()
    r_o = p.circle.radius_m
    r0 = FastLaw(1, p)._r_steer_end_m + 1.5 * p.r_l_m
    own = OwnState(r0, 0.0, math.pi, p.airframe.v_max_mps)
    found = None
    for k in range(720):
        b = -math.pi + 2 * math.pi * k / 720
        peer = PeerState(5, r_o * math.cos(b), r_o * math.sin(b), b + math.pi / 2, Mode.ON_CIRCLE, NAN, NAN, b,
                         p.airframe.v_c_mps)
        law = _cruising_law(p, r0)
        c = law.update(own, [peer], 0.1)
        if c.mode is Mode.CRUISE and abs(c.omega_radps) > 0.5 * p.airframe.omega_max_radps:
            found = peer, c
            break
    assert found is not None
    peer, c = found
    # the same, with a peer looping in view (its safety circle far off our corridor): no steering
    far = p.detection_range_m * 0.8
    looper = PeerState(6, r0, far, 0.0, Mode.INITIAL_LOITER, r0, far, NAN, p.airframe.v_c_mps)
    law = _cruising_law(p, r0)
    c2 = law.update(own, [peer, looper], 0.1)
    assert c2.mode is Mode.CRUISE
    assert abs(c2.omega_radps) < 1e-6
    # nor does it steer when a speed serves: no peer at all
    law = _cruising_law(p, r0)
    c3 = law.update(own, [], 0.1)
    assert abs(c3.omega_radps) < 1e-6 and c3.v_mps == p.airframe.v_max_mps
