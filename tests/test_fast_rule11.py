"""Rule 11 of the ``fast`` strategy (companion/law/fast_direct.py): the direct join. From a loiter, on
the line whose way in (straight, then the final right turn where its circle touches the objective
circle) is shortest, once no peer off the circle can reach that way in. README "The `fast` strategy",
rule 11, gives why it keeps the paper's guarantees; these tests fly the pieces of that argument."""
import math

import pytest

from companion.law import CoordinationLaw
from companion.law.fast_direct import direct_way
from companion.law.types import Mode
from companion.scenario import UavStart
from sitl.generate import make_scenario
from sitl.kinematic import simulate
from tests.helpers import advance, fly, peer
from tests.test_fast_strategy import _params

#: 1,200 m out (R_o 1,000 m, R_l 125 m), the centre 0.9 rad to the left (tests/test_fast_turns.py)
START = UavStart(1, 1200.0, 0.0, math.pi - 0.9)
#: the centre 0.6 rad to the left: the direct way shorter than either circle's at one second
NEAR = UavStart(1, 1200.0, 0.0, math.pi - 0.6)


def _k_dp(p):
    return p.circle.radius_m + p.r_l_m + p.safety_distance_m + p.coordination.block_hysteresis_m


def test_the_direct_way_is_the_radial_corridor_on_a_radial_line_and_joins_with_no_turn_on_a_tangent():
    p = _params("fast")
    r_o, r_l, k_dp = p.circle.radius_m, p.r_l_m, _k_dp(p)
    law = CoordinationLaw(1, p)
    # inbound on the radial line at angle 0: the paper's corridor, fast's Decision Point
    s_dp, s_f, psi, cx, cy = direct_way(2.0 * r_o, 0.0, math.pi, r_l, r_o, k_dp)
    assert s_f == pytest.approx(2.0 * r_o - p.d_fcp_m)
    assert s_dp == pytest.approx(2.0 * r_o - law._d_dp_m)
    assert psi == pytest.approx(p.psi_rad)
    assert math.atan2(cy, cx) == pytest.approx(p.arrival_offset_rad)
    # on the counter-clockwise tangent at (0, -R_o), 600 m before it: no turn, the FCP the tangent point
    s_dp, s_f, psi, cx, cy = direct_way(-600.0, -r_o, 0.0, r_l, r_o, k_dp)
    assert psi == pytest.approx(0.0, abs=1e-6) and s_f == pytest.approx(600.0)
    assert s_dp == pytest.approx(600.0 - math.sqrt(k_dp ** 2 - (r_o + r_l) ** 2))
    assert (cx * r_o / math.hypot(cx, cy), cy * r_o / math.hypot(cx, cy)) == pytest.approx((0.0, -r_o), abs=1e-6)
    # a line passing outside the circle has none; one leading away has none
    assert direct_way(-600.0, -r_o - 1.0, 0.0, r_l, r_o, k_dp) is None
    assert direct_way(2.0 * r_o, 0.0, 0.0, r_l, r_o, k_dp) is None
    # every line between: s + h out before its Decision Point, outside the circle after it, the final
    # turn touching the circle at its end only
    x, y = 1500.0, -600.0
    lines = 0
    for i in range(64):
        th = math.pi * (0.5 + i / 63.0)
        way = direct_way(x, y, th, r_l, r_o, k_dp)
        if way is None:
            continue
        lines += 1
        s_dp, s_f, psi, cx, cy = way
        assert 0.0 <= s_dp <= s_f and 0.0 <= psi < math.pi       # (the law takes psi up to psi_rad + 0.05)
        c, s = math.cos(th), math.sin(th)
        for k in range(201):
            ell = s_f * k / 200.0
            r = math.hypot(x + ell * c, y + ell * s)
            assert r >= (r_o + p.safety_distance_m + p.coordination.block_hysteresis_m - 1e-6 if ell <= s_dp else r_o - 1e-6)
        assert math.hypot(x + s_f * c - cx, y + s_f * s - cy) == pytest.approx(r_l)
        assert math.hypot(cx, cy) == pytest.approx(r_o + r_l)
    assert lines > 20


def _flown(start, **coordination):
    p = _params("fast", **coordination)
    res = simulate(make_scenario("direct", p, [start], dt_s=0.1, t_max_s=2000.0, settle_s=20.0),
                   record=True, sample_s=0.1)
    assert res.violation_steps == 0 and res.bound_violations == 0
    return p, res


def test_a_lone_uav_leaves_its_loiter_by_the_direct_way_and_is_on_the_circle_sooner():
    p, on = _flown(START)
    _, off = _flown(START, fast_direct_join=False)
    first = on.transitions[1]
    assert first.mode == "CRUISE" and "direct join" in first.reason and first.t_s == pytest.approx(1.0, abs=0.2)
    assert not any("direct" in t.reason for t in off.transitions)
    t_on = next(t.t_s for t in on.transitions if t.mode == "ON_CIRCLE")
    t_off = next(t.t_s for t in off.transitions if t.mode == "ON_CIRCLE")
    assert t_on < 0.85 * t_off
    # never inside the circle, and on it after the final turn (kinematics: within a metre)
    r = [math.hypot(row[2], row[3]) for row in on.rows]
    assert min(r) >= p.circle.radius_m - 1.0
    after = [math.hypot(row[2], row[3]) for row in on.rows if row[0] >= t_on + 1.0]
    assert after and max(abs(v - p.circle.radius_m) for v in after) < 1.0


def _law_at_start(p):
    """A law at NEAR just before its first second (rule 11 may decide from then on) and its pose then."""
    law = CoordinationLaw(1, p)
    t, x, y, th, c = fly(law, NEAR.x_m, NEAR.y_m, NEAR.theta_rad, 0.1, 0.95)[-1]
    return law, advance(x, y, th, c.v_mps, c.omega_radps, 0.1)


def test_a_peer_off_the_circle_within_reach_of_the_way_in_holds_the_direct_join_and_one_behind_does_not():
    p = _params("fast")
    law, (x, y, th) = _law_at_start(p)
    way = direct_way(x, y, th, p.r_l_m, p.circle.radius_m, _k_dp(p))
    assert way is not None
    s_f = way[1]
    # a cruising peer beside the line's end, 300 m right of it; and one 800 m behind us
    c, s = math.cos(th), math.sin(th)
    beside = peer(2, x + s_f * c + 300.0 * s, y + s_f * s - 300.0 * c)
    behind = peer(2, x - 800.0 * c, y - 800.0 * s, theta=th + math.pi)
    for j, goes in ((beside, False), (behind, True)):
        assert math.hypot(j.x_m - x, j.y_m - y) < p.detection_range_m      # in view: rule 11 reads it
        trial, _ = _law_at_start(p)
        out = fly(trial, x, y, th, 0.1, 1.35, peers=lambda t: [j], t0=1.0)
        took = any("direct join" in c.reason for *_, c in out)
        assert took is goes, j
    assert law.m.mode is Mode.INITIAL_LOITER


def test_a_refusal_at_the_direct_decision_point_loops_on_the_decision_points_family_to_the_radial_one():
    """Refused at the direct Decision Point, the UAV loops on the right circle through its pose, at least
    ``R_o + R_l + s + h`` from the centre, to that circle's Leave Point: fast's radial Decision Point when
    the circle is of its family. From there on it is a UAV refused at that DP."""
    p = _params("fast")
    law = CoordinationLaw(1, p)
    k_dp, r_o = _k_dp(p), p.circle.radius_m
    held = []

    def traffic(t):
        m = law.m
        if not held:
            if not m.on_line or m.mode is not Mode.CRUISE:
                return []
            along = (law._xy[0] - m.tan_x0) * math.cos(m.tan_th) + (law._xy[1] - m.tan_y0) * math.sin(m.tan_th)
            if along < m.tan_sdp - 60.0:
                return []
            b = m.tan_alpha - 0.5 * p.clearance_rad          # a UAV on the circle in the clearance arc
            held.append(peer(9, r_o * math.cos(b), r_o * math.sin(b), Mode.ON_CIRCLE, theta=b + math.pi / 2))
        return held

    out = fly(law, NEAR.x_m, NEAR.y_m, NEAR.theta_rad, 0.1, 100.0, peers=traffic,
              until=lambda c: c.reason.startswith("direct decision point"))
    c = out[-1][4]
    assert c.mode is Mode.COLLISION_AVOIDANCE and c.reason == "direct decision point: clearance blocked by 9"
    assert "direct join" in [s for s in out if s[4].transitioned][1][4].reason
    m = law.m
    assert m.exit_turn and not m.ccw and m.ca_cause == "clearance"
    centre = math.hypot(m.loiter_cx, m.loiter_cy)
    assert centre >= k_dp - 1e-6
    # its anchor is that circle's Leave Point, outside fast's Decision Point (on it for the family)
    assert math.hypot(m.anchor_x, m.anchor_y) == pytest.approx(math.sqrt(centre ** 2 - p.r_l_m ** 2))
    assert math.hypot(m.anchor_x, m.anchor_y) >= law._d_dp_m - 1e-6
    # on round it to the next decision (at that Leave Point, or rule 11 again from the circle), never
    # nearer the circle than s + h
    t0, x, y, th, _ = out[-1]
    rest = fly(law, x, y, th, 0.1, t0 + 300.0, peers=traffic, t0=t0 + 0.1,
               until=lambda c: c.transitioned)
    t1, x1, y1, th1, c1 = rest[-1]
    assert c1.transitioned and (c1.reason.startswith("decision point") or c1.reason.startswith("direct join")), c1.reason
    if not c1.reason.startswith("direct"):
        assert math.hypot(x1, y1) == pytest.approx(math.hypot(m.anchor_x, m.anchor_y), abs=3.0), (t1, c1.reason)
    assert min(math.hypot(x, y) for _, x, y, _, _ in rest) >= r_o + p.safety_distance_m + p.coordination.block_hysteresis_m - 0.5


def test_the_bundled_direct_join_scenario_flies_through_the_real_cli(tmp_path):
    """``orbit simulate configs/scenarios/fast_direct3.yaml``: UAV 1 joins directly and is on first;
    the three are on the circle, never below ``s``."""
    import json
    import subprocess
    import sys
    from pathlib import Path
    scenario = Path(__file__).resolve().parents[1] / "configs" / "scenarios" / "fast_direct3.yaml"
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "companion.cli", "simulate", str(scenario), "--no-plots", "--quiet",
                        "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    run = json.loads((out / "summary.json").read_text())["run"]
    assert run["converged"] and run["ok"] and run["samples_below_safety_distance"] == 0
    log = (out / "decisions.log").read_text().splitlines()
    mine = [line for line in log if " uav   1 " in line]
    assert any("direct join" in line for line in mine) and any("direct decision point: clearance free" in line for line in mine)
    firsts = [line for line in log if "ON_CIRCLE" in line]
    assert " uav   1 " in firsts[0], firsts
