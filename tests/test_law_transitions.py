"""Every transition of the FSM and its threshold, one UAV at a time with scripted peers."""
import math

import pytest

from companion.law.geometry import leave_point, right_loiter_centre, wrap_pi
from companion.law import CoordinationLaw
from companion.law.types import Mode, OwnState
from tests.helpers import fly, paper_params, peer


def modes(track):
    out = []
    for _, _, _, _, c in track:
        if not out or out[-1] != c.mode:
            out.append(c.mode)
    return out


@pytest.mark.parametrize("dt", [0.05, 0.5, 1.0])
def test_that_the_leave_point_fires_once_even_when_a_step_jumps_past_it(dt):
    p = paper_params()
    law = CoordinationLaw(1, p)
    x, y, th = 3000.0, 1600.0, math.radians(-20.0)
    track = fly(law, x, y, th, dt, 200.0, until=lambda c: c.mode is not Mode.INITIAL_LOITER)
    t, x1, y1, th1, c = track[-1]
    assert c.mode is Mode.CRUISE
    assert c.reason.startswith("leave point reached")
    # fired within one step of the exact Leave Point: heading within omega*dt + tol of the bearing
    err = wrap_pi(math.atan2(-y1, -x1) - th1)
    assert -0.02 <= err <= 0.1 * dt + 1e-9
    assert t < 2 * math.pi / 0.1            # within the first loop
    # and the anchor published while loitering was the Leave Point
    lp = leave_point(*right_loiter_centre(x, y, th, p.r_l_m), p.r_l_m)
    assert (track[0][4].anchor_x_m, track[0][4].anchor_y_m) == pytest.approx(lp)


def test_that_a_start_just_past_the_leave_point_loiters_a_full_loop_first():
    p = paper_params()
    x, y, th = 3000.0, 1600.0, math.radians(-20.0)
    cx, cy = right_loiter_centre(x, y, th, p.r_l_m)
    lx, ly = leave_point(cx, cy, p.r_l_m)
    # a point 0.2 rad past the Leave Point, clockwise, on the same loiter circle
    a = math.atan2(ly - cy, lx - cx) - 0.2
    sx, sy = cx + 100.0 * math.cos(a), cy + 100.0 * math.sin(a)
    sth = a - math.pi / 2
    track = fly(CoordinationLaw(1, p), sx, sy, sth, 0.1, 200.0, until=lambda c: c.mode is Mode.CRUISE)
    assert track[-1][4].mode is Mode.CRUISE
    assert track[-1][0] == pytest.approx(2 * math.pi / 0.1 - 2.0, abs=1.0)   # a loop minus 0.2 rad


def test_the_single_uav_path_cruise_fcp_and_arrival():
    p = paper_params()
    law = CoordinationLaw(1, p)
    track = fly(law, 3000.0, 1600.0, math.radians(-20.0), 0.05, 800.0, until=lambda c: c.mode is Mode.ON_CIRCLE)
    assert modes(track) == [Mode.INITIAL_LOITER, Mode.CRUISE, Mode.FINAL_APPROACH, Mode.ON_CIRCLE]
    fa = [r for r in track if r[4].mode is Mode.FINAL_APPROACH]
    # the decision at the DP (with its tolerance), the turn at the FCP
    d0 = math.hypot(fa[0][1], fa[0][2])
    assert p.d_dp_m <= d0 <= p.d_dp_m + p.coordination.dp_tolerance_m + 0.5   # + one step of lead
    turning = [r for r in fa if "final turn" in r[4].reason]
    d_turn = math.hypot(turning[0][1], turning[0][2])
    assert p.d_fcp_m - 0.5 <= d_turn <= p.d_fcp_m + p.coordination.fcp_tolerance_m + 0.25   # + half a step
    t, x, y, th, c = track[-1]
    assert math.hypot(x, y) == pytest.approx(1000.0, abs=0.5)
    assert wrap_pi(th - (math.atan2(y, x) + math.pi / 2)) == pytest.approx(0.0, abs=0.03)
    # arrival at the predicted alpha_arr
    phi = math.atan2(fa[0][2], fa[0][1])
    assert wrap_pi(math.atan2(y, x) - (phi + p.arrival_offset_rad)) == pytest.approx(0.0, abs=0.002)


@pytest.mark.parametrize("strategy", ["paper", "fast"])
@pytest.mark.parametrize("off_rad", [-0.15, 0.0, 0.15])
def test_that_the_final_turn_ends_with_the_heading_on_the_tangent_however_it_began(strategy, off_rad):
    # a real airframe can reach the FCP off inbound (ArduPlane: 9 deg right after a steered cruise);
    # turning psi from there arrived 15 deg past the tangent and swung 14.4 m outside the circle
    p = paper_params(strategy=strategy)
    law = CoordinationLaw(1, p)
    law.update(OwnState(3000.0, 0.0, math.pi, 10.0), [], 0.0)
    m = law.m
    m.mode, m.line_phi, m.fa_turning = Mode.FINAL_APPROACH, 0.0, False
    m.slot_alpha0, m.slot_t0 = p.arrival_offset_rad, 20.0
    dt = 0.05
    track = fly(law, p.d_fcp_m + 0.2, 0.0, math.pi - off_rad, dt, 60.0, until=lambda c: c.mode is Mode.ON_CIRCLE, t0=1.0)
    t, x, y, th, c = track[-1]
    assert c.mode is Mode.ON_CIRCLE and any("final turn" in r[4].reason for r in track)
    err = wrap_pi(th - (math.atan2(y, x) + math.pi / 2))
    # on the tangent within the tolerance and one step's turn, whether the turn began right of inbound
    # (pre-turned), on it, or left of it
    assert -p.airframe.omega_max_radps * dt <= err <= p.coordination.loop_tolerance_rad, (off_rad, err)
    if off_rad == 0.0:     # begun on the line: on the circle too (off it, the on-circle tracking closes the rest)
        assert math.hypot(x, y) == pytest.approx(p.circle.radius_m, abs=0.5)


def test_that_on_the_circle_it_follows_its_virtual_leader_within_bounds():
    p = paper_params()
    law = CoordinationLaw(1, p)
    track = fly(law, 3000.0, 1600.0, math.radians(-20.0), 0.05, 1500.0)
    on = [r for r in track if r[4].mode is Mode.ON_CIRCLE]
    assert on and on[-1][0] - on[0][0] > 500
    for t, x, y, th, c in on:
        assert 8.0 <= c.v_mps <= 12.0 and abs(c.omega_radps) <= 0.1
        assert abs(wrap_pi(c.slot_rad - math.atan2(y, x))) < 0.01        # stays at its slot
        assert abs(math.hypot(x, y) - 1000.0) < 1.0
    # the slot moves at v_c / R_o
    (t0, *_, c0), (t1, *_, c1) = on[0], on[-1]
    assert wrap_pi(c1.slot_rad - c0.slot_rad - 0.01 * (t1 - t0)) == pytest.approx(0.0, abs=1e-9)


def test_that_the_on_circle_tracking_pulls_back_an_offset_aircraft():
    p = paper_params()
    law = CoordinationLaw(1, p)
    track = fly(law, 3000.0, 1600.0, math.radians(-20.0), 0.05, 700.0, until=lambda c: c.mode is Mode.ON_CIRCLE)
    t, x, y, th, c = track[-1]
    # push it 40 m outward and 3 deg behind its slot, as a gust would
    b = math.atan2(y, x) - math.radians(3.0)
    x, y = 1040.0 * math.cos(b), 1040.0 * math.sin(b)
    after = fly(law, x, y, b + math.pi / 2, 0.05, t + 400.0, t0=t)
    for _, _, _, _, c in after:
        assert 8.0 <= c.v_mps <= 12.0 and abs(c.omega_radps) <= 0.1 + 1e-12
    _, xe, ye, _, ce = after[-1]
    assert abs(math.hypot(xe, ye) - 1000.0) < 1.0
    assert abs(wrap_pi(ce.slot_rad - math.atan2(ye, xe))) < 0.002


def _cruiser(p, x=2500.0, y=0.0):
    """A law already cruising inbound along the ray through (x, y)."""
    law = CoordinationLaw(1, p)
    th = math.atan2(-y, -x)
    law.update(OwnState(x, y, th, 10.0), [], 0.0)   # first tick: start
    law.m.mode = Mode.CRUISE
    law.m.line_phi = math.atan2(y, x)
    law.m.anchor_x, law.m.anchor_y = x, y
    return law, th


def test_that_a_blocked_corridor_starts_a_collision_avoidance_loop_and_it_resumes_after():
    p = paper_params()
    law, th = _cruiser(p)
    blocker = [peer(7, 1900.0, 300.0, Mode.COLLISION_AVOIDANCE, anchor=(1900.0, 300.0))]
    c = law.update(OwnState(2500.0, 0.0, th, 10.0), blocker, 1.0)
    assert c.mode is Mode.COLLISION_AVOIDANCE and "blocked by 7" in c.reason and c.omega_radps == -0.1
    assert (c.anchor_x_m, c.anchor_y_m) == (2500.0, 0.0)
    # fly the loop with the blocker gone: back to CRUISE after 2 pi (minus the tolerance) of turn
    track = fly(law, 2500.0, 0.0, th, 0.05, 100.0, t0=1.0, until=lambda c: c.mode is not Mode.COLLISION_AVOIDANCE)
    t_end, x, y, _, c = track[-1]
    assert c.mode is Mode.CRUISE and "loop 1 complete" in c.reason
    assert t_end - 1.0 == pytest.approx((2 * math.pi - 0.02) / 0.1, abs=0.1)
    assert math.hypot(x - 2500.0, y) < 3.0                   # back where it began


def test_that_a_still_blocked_corridor_repeats_the_loop():
    p = paper_params()
    law, th = _cruiser(p)
    blocker = [peer(7, 1900.0, 300.0, Mode.COLLISION_AVOIDANCE, anchor=(1900.0, 300.0))]
    track = fly(law, 2500.0, 0.0, th, 0.1, 200.0, peers=lambda t: blocker, t0=1.0)
    reasons = [r[4].reason for r in track if r[4].transitioned]
    assert any("loop 2 complete: corridor blocked by 7" in s for s in reasons)
    assert all(r[4].mode is Mode.COLLISION_AVOIDANCE for r in track)


def test_that_the_corridor_hysteresis_holds_a_yielding_uav_in_the_band():
    p = paper_params()
    thr = 4 * p.r_l_m + p.safety_distance_m
    # a loitering peer whose safety circle sits just outside the corridor: inside the hysteresis band
    jy = thr + p.coordination.block_hysteresis_m / 2
    j = [peer(7, 2000.0, jy, Mode.COLLISION_AVOIDANCE, anchor=(2000.0, jy))]
    fresh, th = _cruiser(p)
    assert fresh.update(OwnState(2500.0, 0.0, th, 10.0), j, 1.0).mode is Mode.CRUISE   # not blocked
    law, th = _cruiser(p)
    near = [peer(7, 2000.0, thr - 1.0, Mode.COLLISION_AVOIDANCE, anchor=(2000.0, thr - 1.0))]
    assert law.update(OwnState(2500.0, 0.0, th, 10.0), near, 1.0).mode is Mode.COLLISION_AVOIDANCE
    # the blocker jitters out into the band: still yielding at the end of the loop
    track = fly(law, 2500.0, 0.0, th, 0.1, 70.0, peers=lambda t: j, t0=1.0)
    assert all(r[4].mode is Mode.COLLISION_AVOIDANCE for r in track)


def test_that_at_the_decision_point_an_occupied_arc_makes_it_loiter_and_a_free_arc_lets_it_in():
    p = paper_params()
    x = p.d_dp_m + 1.0
    law, th = _cruiser(p, x, 0.0)
    alpha_arr = p.arrival_offset_rad
    b = alpha_arr - p.clearance_rad / 2
    on = [peer(3, 1000.0 * math.cos(b), 1000.0 * math.sin(b), Mode.ON_CIRCLE, theta=b + math.pi / 2)]
    c = law.update(OwnState(x, 0.0, th, 10.0), on, 5.0)
    assert c.mode is Mode.COLLISION_AVOIDANCE and "clearance blocked by 3" in c.reason
    # the same peer just ahead of alpha_arr: free
    b2 = alpha_arr + 0.01
    law2, _ = _cruiser(p, x, 0.0)
    ahead = [peer(3, 1000.0 * math.cos(b2), 1000.0 * math.sin(b2), Mode.ON_CIRCLE, theta=b2 + math.pi / 2)]
    c2 = law2.update(OwnState(x, 0.0, th, 10.0), ahead, 5.0)
    assert c2.mode is Mode.FINAL_APPROACH
    # just outside the arc behind: free too
    b3 = alpha_arr - p.clearance_rad - 0.005
    law3, _ = _cruiser(p, x, 0.0)
    behind = [peer(3, 1000.0 * math.cos(b3), 1000.0 * math.sin(b3), Mode.ON_CIRCLE, theta=b3 + math.pi / 2)]
    assert law3.update(OwnState(x, 0.0, th, 10.0), behind, 5.0).mode is Mode.FINAL_APPROACH


def test_that_a_peer_committed_to_its_final_approach_counts_at_its_slot():
    p = paper_params()
    x = p.d_dp_m + 1.0
    law, th = _cruiser(p, x, 0.0)
    slot = p.arrival_offset_rad - 0.1    # in the arc, though its body is elsewhere (on its approach)
    fa = [peer(4, 1100.0 * math.cos(-0.5), 1100.0 * math.sin(-0.5), Mode.FINAL_APPROACH, slot=slot)]
    assert law.update(OwnState(x, 0.0, th, 10.0), fa, 5.0).mode is Mode.COLLISION_AVOIDANCE


def test_that_the_decision_is_taken_one_step_before_the_point_plus_the_tolerance():
    p = paper_params()
    edge = p.d_dp_m + p.coordination.dp_tolerance_m
    law, th = _cruiser(p, edge + 1.0, 0.0)                    # ticks at 20 Hz, 10 m/s: 0.5 m a step
    c = law.update(OwnState(edge + 0.6, 0.0, th, 10.0), [], 0.05)
    assert c.mode is Mode.CRUISE                               # the next step would not cross
    c = law.update(OwnState(edge + 0.4, 0.0, th, 10.0), [], 0.10)
    assert c.mode is Mode.FINAL_APPROACH                       # the next step would: decide now


def test_that_a_peer_beyond_detection_range_is_not_seen():
    p = paper_params(detection_range_m=500.0)
    law, th = _cruiser(p)
    far = [peer(7, 1900.0, 300.0, Mode.COLLISION_AVOIDANCE, anchor=(1900.0, 300.0))]   # 671 m away
    assert law.update(OwnState(2500.0, 0.0, th, 10.0), far, 1.0).mode is Mode.CRUISE
    law2, _ = _cruiser(paper_params())                                                  # 768.7 m: seen
    assert law2.update(OwnState(2500.0, 0.0, th, 10.0), far, 1.0).mode is Mode.COLLISION_AVOIDANCE


def test_that_bad_inputs_never_raise_and_give_a_bounded_command():
    law = CoordinationLaw(1, paper_params())
    c = law.update(OwnState(float("nan"), 0.0, 0.0, 10.0), [], 0.0)
    assert abs(c.omega_radps) <= 0.1 and 8.0 <= c.v_mps <= 12.0
    bad_peer = [peer(2, float("inf"), 0.0, anchor=(float("nan"), 0.0))]
    c = law.update(OwnState(3000.0, 0.0, 0.0, 10.0), bad_peer, 0.0)
    assert abs(c.omega_radps) <= 0.1
