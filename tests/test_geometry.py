"""The geometry against the closed forms of ALGORITHM.md and the paper's numbers."""
import math

import pytest

from companion.law.geometry import (arrival_angle, assumption1_square, corridor_segment, dist_point_segment,
                                in_arc_behind, leave_point, right_loiter_centre, squares_overlap, wrap_pi)
from tests.helpers import paper_params


def test_that_the_derived_values_match_the_papers_numbers():
    p = paper_params()
    assert p.r_l_m == pytest.approx(100.0)
    assert p.d_fcp_m == pytest.approx(1095.4, abs=0.05)
    assert math.degrees(p.psi_rad) == pytest.approx(84.8, abs=0.05)
    assert p.l_a_m == pytest.approx(148.0, abs=0.05)
    assert math.degrees(p.arrival_offset_rad) == pytest.approx(5.2, abs=0.05)
    assert p.d_dp_m == pytest.approx(1098.5, abs=0.05)
    assert p.clearance_rad * 1000.0 == pytest.approx(299.0, abs=0.1)
    assert math.degrees(p.clearance_rad) == pytest.approx(17.1, abs=0.05)
    assert p.detection_range_m == pytest.approx(768.7, abs=0.05)
    assert p.safety_distance_m == pytest.approx(3.0)


def test_that_the_safety_distance_moves_the_decision_point_and_the_clearance():
    p = paper_params(safety_distance_m=30.0)
    assert p.d_dp_m == pytest.approx(math.sqrt(1130.0 ** 2 - 100.0 ** 2))
    assert p.clearance_rad == pytest.approx((2.0 * p.l_a_m + 30.0) / 1000.0)


def test_that_the_right_loiter_centre_is_on_the_right():
    cx, cy = right_loiter_centre(0.0, 0.0, 0.0, 100.0)   # heading East: right is South
    assert (cx, cy) == pytest.approx((0.0, -100.0))


@pytest.mark.parametrize("cx,cy", [(3000.0, 1600.0), (-500.0, 2500.0), (0.0, -150.0), (1200.0, -1300.0)])
def test_that_at_the_leave_point_a_clockwise_traveller_heads_at_the_centre(cx, cy):
    r = 100.0
    lx, ly = leave_point(cx, cy, r)
    assert math.hypot(lx - cx, ly - cy) == pytest.approx(r)
    a = math.atan2(ly - cy, lx - cx)
    vel = (math.sin(a), -math.cos(a))              # clockwise tangent
    to_c = (-lx / math.hypot(lx, ly), -ly / math.hypot(lx, ly))
    assert vel[0] * to_c[0] + vel[1] * to_c[1] == pytest.approx(1.0, abs=1e-9)


def test_that_there_is_no_leave_point_when_the_centre_is_inside_the_loiter_circle():
    assert leave_point(50.0, 0.0, 100.0) is None


def test_that_the_final_approach_arc_from_the_fcp_ends_tangent_on_the_circle_at_alpha_arr():
    p = paper_params()
    phi = math.radians(37.0)
    x, y = p.d_fcp_m * math.cos(phi), p.d_fcp_m * math.sin(phi)
    th = phi + math.pi
    cx, cy = right_loiter_centre(x, y, th, p.r_l_m)
    assert math.hypot(cx, cy) == pytest.approx(p.circle.radius_m + p.r_l_m)   # externally tangent
    # turn clockwise through psi about the centre
    a0 = math.atan2(y - cy, x - cx)
    a1 = a0 - p.psi_rad
    ax, ay = cx + p.r_l_m * math.cos(a1), cy + p.r_l_m * math.sin(a1)
    assert math.hypot(ax, ay) == pytest.approx(p.circle.radius_m, abs=1e-6)
    assert math.atan2(ay, ax) == pytest.approx(arrival_angle(phi, p.r_l_m, p.d_fcp_m), abs=1e-9)
    heading = th - p.psi_rad
    assert wrap_pi(heading - (math.atan2(ay, ax) + math.pi / 2)) == pytest.approx(0.0, abs=1e-9)  # CCW tangent


def test_that_a_loiter_begun_at_the_decision_point_keeps_the_safety_distance_from_the_circle():
    p = paper_params(safety_distance_m=30.0)
    phi = 1.0
    x, y = p.d_dp_m * math.cos(phi), p.d_dp_m * math.sin(phi)
    cx, cy = right_loiter_centre(x, y, phi + math.pi, p.r_l_m)
    assert math.hypot(cx, cy) - p.r_l_m - p.circle.radius_m == pytest.approx(30.0)


def test_segment_distance_and_corridor():
    assert dist_point_segment(0, 1, -1, 0, 1, 0) == pytest.approx(1.0)
    assert dist_point_segment(3, 4, 0, 0, 0, 0) == pytest.approx(5.0)
    assert dist_point_segment(2, 0, -1, 0, 1, 0) == pytest.approx(1.0)
    seg = corridor_segment(2000.0, 0.0, 1095.0)
    assert seg == pytest.approx((2000.0, 0.0, 1095.0, 0.0))
    assert corridor_segment(900.0, 0.0, 1095.0) == pytest.approx((900.0, 0.0, 900.0, 0.0))


def test_clearance_arc_is_behind_alpha_only():
    a = math.radians(10.0)
    arc = math.radians(17.1)
    assert in_arc_behind(math.radians(0.0), a, arc)
    assert in_arc_behind(a, a, arc)
    assert not in_arc_behind(math.radians(11.0), a, arc)
    assert not in_arc_behind(math.radians(-8.0), a, arc)
    assert in_arc_behind(math.radians(355.0), math.radians(5.0), arc)   # across zero


def test_squares_of_assumption_1():
    assert squares_overlap((0, 0), 0.0, (150, 0), 0.0, 100.0)
    assert not squares_overlap((0, 0), 0.0, (201, 0), 0.0, 100.0)
    assert squares_overlap((0, 0), math.pi / 4, (0, 240), math.pi / 4, 100.0)    # diamonds tip to tip
    centre, ang = assumption1_square(3000.0, 1600.0, math.radians(-20.0), 100.0)
    assert math.hypot(centre[0] - 3000.0, centre[1] - 1600.0) == pytest.approx(100.0)
