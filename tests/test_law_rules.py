"""The yielding rule in the three cases of the paper's Fig. 4, the equal-DOC tie, the total order
behind 'no chain deadlock', and the safe behaviour of a UAV that starts too near the circle."""
import math

from hypothesis import given, settings, strategies as st

from companion.law.fsm import CoordinationLaw, priority_key
from companion.scenario import parse_scenario
from companion.law.types import Mode
from sitl.kinematic import simulate
from tests.helpers import PAPER_AIRFRAME, PAPER_CIRCLE, fly, paper_params, peer


def _yields(p, i_id, i_xy, j_id, j_xy, j_mode=Mode.CRUISE):
    law = CoordinationLaw(i_id, p)
    return law.yielding_to(i_xy[0], i_xy[1], [peer(j_id, *j_xy, j_mode)])


def test_fig4a_one_sided_block_the_blocked_uav_yields_the_other_goes():
    p = paper_params()
    i, j = (2200.0, 0.0), (1500.0, 250.0)
    assert _yields(p, 1, i, 2, j) == [2]     # j's safety circle is on i's corridor: i yields
    assert _yields(p, 2, j, 1, i) == []      # i's is not on j's corridor: j goes on


def test_fig4b_mutual_block_equal_doc_the_greater_heading_goes_first():
    p = paper_params()
    b = math.radians(10.0)
    i, j = (2000.5, 0.0), (2000.5 * math.cos(b), 2000.5 * math.sin(b))
    # corridor headings: i points at 180 deg, j at 190 deg: j has priority
    assert _yields(p, 1, i, 2, j) == [2]
    assert _yields(p, 2, j, 1, i) == []


def test_fig4c_mutual_block_the_smaller_doc_goes_first():
    p = paper_params()
    b = math.radians(8.0)
    i, j = (1800.0, 0.0), (2000.0 * math.cos(b), 2000.0 * math.sin(b))
    assert _yields(p, 1, i, 2, j) == []      # i is nearer the centre: i goes
    assert _yields(p, 2, j, 1, i) == [1]     # j yields


def test_equal_doc_within_the_tie_tolerance_is_decided_by_heading_then_id():
    p = paper_params()
    b = math.radians(-10.0)
    i = (2000.8, 0.0)                                   # 0.6 m farther: same DOC bucket (1 m)
    j = (2000.2 * math.cos(b), 2000.2 * math.sin(b))    # heading 170 deg < 180 deg: i goes first
    assert _yields(p, 1, i, 2, j) == []
    assert _yields(p, 2, j, 1, i) == [1]
    # identical anchors: the smaller id goes first
    assert priority_key(2000.0, 0.0, 3, 1.0) < priority_key(2000.0, 0.0, 4, 1.0)


def test_that_uavs_on_the_circle_do_not_block_corridors():
    p = paper_params()
    assert _yields(p, 1, (1500.0, 0.0), 2, (1000.0, 100.0), Mode.ON_CIRCLE) == []


def _has_cycle(edges):
    state = {}

    def visit(u):
        state[u] = 1
        for v in edges.get(u, ()):
            if state.get(v) == 1 or (v not in state and visit(v)):
                return True
        state[u] = 2
        return False

    return any(u not in state and visit(u) for u in list(edges))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.floats(1200, 4000), st.floats(-math.pi, math.pi)), min_size=2, max_size=8))
def test_that_the_yield_graph_has_no_cycle_so_no_chain_deadlock(polar):
    """Whoever yields to whom, in any configuration, never closes a chain back on itself."""
    p = paper_params()
    pts = [(r * math.cos(a), r * math.sin(a)) for r, a in polar]
    peers = [peer(k + 1, x, y) for k, (x, y) in enumerate(pts)]
    edges = {}
    for k, (x, y) in enumerate(pts):
        law = CoordinationLaw(k + 1, p)
        seen = [q for q in peers if q.uav_id != k + 1
                and math.hypot(q.x_m - x, q.y_m - y) <= p.detection_range_m]
        edges[k + 1] = set(law.yielding_to(x, y, seen))
    assert not _has_cycle(edges), edges


def test_that_priority_keys_order_strictly():
    keys = [priority_key(2000.0, 0.0, 1, 1.0), priority_key(2000.0, 0.0, 2, 1.0),
            priority_key(1500.0, 10.0, 3, 1.0), priority_key(0.0, 2000.2, 4, 1.0)]
    for a in keys:
        for b in keys:
            if a is not b:
                assert (a < b) != (b < a)


def test_that_a_fan_of_mutually_blocking_uavs_with_equal_doc_all_reach_the_circle():
    # five UAVs on the same DOC, 9 deg apart: each blocks its neighbours (no chain deadlock)
    uavs = []
    for k in range(5):
        b = math.radians(20.0 + 9.0 * k)
        x, y = 2500.0 * math.cos(b), 2500.0 * math.sin(b)
        uavs.append({"id": k + 1, "x_m": x, "y_m": y, "theta_deg": math.degrees(b + math.pi)})
    sc = parse_scenario({"circle": PAPER_CIRCLE, "airframe": PAPER_AIRFRAME, "coordination": {"clearance_c": 2.0},
                         "sim": {"dt_s": 0.1, "t_max_s": 3000.0}, "uavs": uavs})
    res = simulate(sc)
    on = {tr.uav_id for tr in res.transitions if tr.mode == "ON_CIRCLE"}
    assert on == {1, 2, 3, 4, 5}
    assert res.violation_steps == 0 and res.bound_violations == 0
    assert any(tr.mode == "COLLISION_AVOIDANCE" for tr in res.transitions)   # the rule did act


def test_that_a_uav_starting_inside_the_circle_flies_out_then_begins():
    p = paper_params()
    law = CoordinationLaw(1, p)
    track = fly(law, 200.0, 100.0, math.radians(200.0), 0.1, 3000.0, until=lambda c: c.mode is Mode.ON_CIRCLE)
    first = track[0][4]
    assert first.mode is Mode.INITIAL_LOITER and "too near" in first.reason
    assert track[-1][4].mode is Mode.ON_CIRCLE
    # it began its loiter only where that loiter keeps the safety distance from the circle
    begun = next(r for r in track if "flown out" in r[4].reason)
    _, x, y, th, _ = begun
    cx, cy = x + 100.0 * math.sin(th), y - 100.0 * math.cos(th)
    assert math.hypot(cx, cy) >= 1000.0 + 100.0 + p.safety_distance_m
    for r in track:
        assert abs(r[4].omega_radps) <= 0.1 and 8.0 <= r[4].v_mps <= 12.0


def test_that_a_uav_whose_leave_point_would_be_inside_the_decision_point_flies_out_first():
    p = paper_params()
    law = CoordinationLaw(1, p)
    # just outside the circle, heading clockwise along it: its right loiter would cut the circle
    track = fly(law, 1050.0, 0.0, math.radians(-90.0), 0.1, 3000.0, until=lambda c: c.mode is Mode.ON_CIRCLE)
    assert "too near" in track[0][4].reason
    assert track[-1][4].mode is Mode.ON_CIRCLE
    assert min(math.hypot(r[1], r[2]) for r in track if r[4].mode is Mode.INITIAL_LOITER) >= 1000.0
