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


def _flown(strategy, start):
    p = _params(strategy)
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
    through the pose is clear once the right turn has carried the UAV out, and it leaves far sooner."""
    start = UavStart(1, 1200.0, 0.0, math.pi - 0.9)
    p, fast = _flown("fast", start)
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
