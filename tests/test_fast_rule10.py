"""Rule 10 of the ``fast`` strategy (companion/law/fast_arrival.py ``behind_reach``, ``clearance``): at
the Decision Point, a peer on the circle in the clearance arc that is farther from the arrival point
than it can fly (at ``v_max``) while we fly the path still to go (at our slowest: ``v_arc`` less
``fast_speed_tolerance_mps``, never below ``v_min``, less the wind), plus ``s`` and the hysteresis,
does not refuse us. README "The `fast` strategy", rule 10, gives why that keeps ``s``;
the geometry test below flies that argument's worst cases."""
import math

import pytest

from companion.law import CoordinationLaw
from companion.law.fast_arrival import behind_arc, behind_reach
from companion.law.types import Mode, OwnState, PeerState
from tests.test_fast_rule9 import CASES, _decision, _params


def _path_m(p):
    """Our path from fast's Decision Point to the arrival point: the straight piece, then the final arc."""
    return CoordinationLaw(2, p)._d_dp_m - p.d_fcp_m + p.l_a_m


def _min_distance(p, v_us, v_peer, behind_m):
    """The ideal final approach from fast's Decision Point (line at angle 0) at ``v_us`` and a peer on the
    circle at ``v_peer`` that starts ``behind_m`` of arc behind the arrival point; their smallest
    distance until we arrive."""
    import numpy as np
    r_o = p.circle.radius_m
    path = _path_m(p)
    t = np.linspace(0.0, path / v_us, 4001)
    qx, qy = _fa_point(p, path - v_us * t)
    b = p.arrival_offset_rad - behind_m / r_o + v_peer * t / r_o
    return float(np.min(np.hypot(qx - r_o * np.cos(b), qy - r_o * np.sin(b))))


def _edge_m(p):
    """The arc behind the arrival point at which an on-circle peer is ``behind_reach`` away (chord)."""
    law = CoordinationLaw(2, p)
    return behind_arc(p, law._d_dp_m, law._v_final_lo) * p.circle.radius_m


@pytest.mark.parametrize("p", CASES, ids=lambda p: f"R_o{p.circle.radius_m:.0f}-R_l{p.r_l_m:.0f}-s{p.safety_distance_m:.0f}")
def test_the_reach_rule_10_wants_keeps_s_and_the_hysteresis_at_the_worst_speeds(p):
    """The nearest starts rule 10 lets through (chord ``behind_reach``), flown at the bounds of both
    speeds (ground speeds: the peer's within the airframe's bounds, ours within the speed tolerance of
    ``v_arc``, the design wind either way): never nearer than ``s + hysteresis`` before we are on the
    circle."""
    law = CoordinationLaw(2, p)
    w, a = p.coordination.design_wind_mps, p.airframe
    sh = p.safety_distance_m + p.coordination.block_hysteresis_m
    edge = _edge_m(p)
    if not math.isfinite(edge):
        return
    ours = (law._v_final_lo, law._v_arc, law._v_final_hi)
    theirs = (a.v_min_mps - w, a.v_c_mps, a.v_max_mps + w)
    worst = min(_min_distance(p, vu, vp, edge) for vu in ours for vp in theirs)
    assert worst >= sh - 1e-6


def test_a_peer_that_could_reach_the_arrival_point_with_us_comes_nearer_than_s():
    """The same flight, the peer as far back as it flies at ``v_max`` while we fly at our slowest
    (without rule 10's ``s + hysteresis``): it meets us at the arrival point, so the test above can
    fail. And from rule 10's edge, we flying slower than the speed tolerance allows (``v_min``, 1 m/s
    below it here): the peer comes nearer than ``s + h``, so the tolerance is what bounds the rule."""
    p = _params()
    a = p.airframe
    v_lo = CoordinationLaw(2, p)._v_final_lo
    assert v_lo == pytest.approx(a.v_min_mps + 1.0)
    sh = p.safety_distance_m + p.coordination.block_hysteresis_m
    behind = a.v_max_mps * _path_m(p) / v_lo
    assert _min_distance(p, v_lo, a.v_max_mps, behind) < p.safety_distance_m < sh
    assert _min_distance(p, v_lo, a.v_max_mps, _edge_m(p)) >= sh
    assert _min_distance(p, a.v_min_mps, a.v_max_mps, _edge_m(p)) < sh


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


def test_no_rear_passage_where_the_wind_reaches_our_slowest_or_the_reach_spans_the_circle():
    p = _params(design_wind_mps=8.0, fast_speed_tolerance_mps=4.0)   # v_arc 12, v_min 8: slowest 8 - 8
    law = CoordinationLaw(2, p)
    assert law._v_arc == 12.0 and law._v_final_lo == 0.0
    assert behind_reach(p, 100.0, law._v_final_lo) is None and law._back_rad == math.inf
    small = _params(clearance_c=3.0)
    v_lo = CoordinationLaw(2, small)._v_final_lo
    assert behind_reach(small, 1e5, v_lo) > 2.0 * small.circle.radius_m
    assert behind_arc(small, 1e5, v_lo) == math.inf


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


def _fa_point(p, u_m):
    """A point of the ideal final approach on the radial line at angle 0 with ``u_m`` of it still to fly
    (the straight piece in to the FCP, then the right turn onto the circle), as arrays."""
    import numpy as np
    r_l, d_fcp, l_a = p.r_l_m, p.d_fcp_m, p.l_a_m
    u = np.asarray(u_m, dtype=float)
    flown = np.clip(l_a - u, 0.0, l_a)                   # along the arc
    a = -math.pi / 2 - flown / r_l
    x = np.where(u > l_a, d_fcp + (u - l_a), d_fcp + r_l * np.cos(a))
    y = np.where(u > l_a, 0.0, r_l + r_l * np.sin(a))
    return x, y


def _committed_min_distance(p, back_rad, u_j, v_us, v_j, v_on):
    """We fly in from fast's Decision Point (line at angle 0) at ``v_us``, then on the circle at ``v_on``;
    a committed peer on the final approach of the line at ``-back_rad``, ``u_j`` of it still to fly, at
    ``v_j``. The smallest distance until the peer is on the circle (the circle's guard keeps it after)."""
    import numpy as np
    r_o = p.circle.radius_m
    path = _path_m(p)
    t_us, t_j = path / v_us, u_j / v_j
    t = np.linspace(0.0, t_j, 6001)
    ox, oy = _fa_point(p, np.maximum(path - v_us * t, 0.0))
    on = t > t_us
    beta = p.arrival_offset_rad + v_on * (t - t_us) / r_o
    ox, oy = np.where(on, r_o * np.cos(beta), ox), np.where(on, r_o * np.sin(beta), oy)
    jx0, jy0 = _fa_point(p, u_j - v_j * t)
    c, s = math.cos(-back_rad), math.sin(-back_rad)
    jx, jy = c * jx0 - s * jy0, s * jx0 + c * jy0
    return float(np.min(np.hypot(ox - jx, oy - jy)))


@pytest.mark.parametrize("p", CASES, ids=lambda p: f"R_o{p.circle.radius_m:.0f}-R_l{p.r_l_m:.0f}-s{p.safety_distance_m:.0f}")
def test_the_committed_peers_rule_10_lets_through_keep_s_and_the_hysteresis_at_the_worst_speeds(p):
    """Committed peers that rule 10 lets us in ahead of, at the edge of its reach (their straight distance
    to our arrival point just ``behind_reach``), on radial lines from 0.5 rad ahead of ours to half a
    turn behind (those ``_joins_behind`` accepts), flown at the bounds of every speed (ours in, ours on
    the circle, theirs): never nearer than ``s + hysteresis`` until they are on the circle too. Either
    condition alone keeps these airframes clear (the reach, or the arrival point behind ours by
    ``s + h``); with a reach of ``0.3 L + s + h`` and no such arrival-point test, this fails."""
    import numpy as np
    law = CoordinationLaw(2, p)
    r_o, eps = p.circle.radius_m, p.arrival_offset_rad
    w, a = p.coordination.design_wind_mps, p.airframe
    sh = p.safety_distance_m + p.coordination.block_hysteresis_m
    far = behind_reach(p, _path_m(p), law._v_final_lo)
    if far is None:
        return
    ax, ay = r_o * math.cos(eps), r_o * math.sin(eps)
    u_max = law._d_dp_m + p.coordination.dp_tolerance_m - p.d_fcp_m + p.l_a_m
    us = np.linspace(0.0, u_max, 2001)
    ours = (law._v_final_lo, law._v_final_hi)
    theirs = (a.v_min_mps - w, a.v_c_mps, a.v_max_mps + w)
    ratio = (a.v_max_mps + w) / law._v_final_lo
    flown = 0
    for back in np.linspace(-0.5, math.pi, 281):          # its line this far behind ours (and so its arrival point)
        jx0, jy0 = _fa_point(p, us)
        c, s = math.cos(-back), math.sin(-back)
        d = np.hypot(c * jx0 - s * jy0 - ax, s * jx0 + c * jy0 - ay)
        ok = np.nonzero(d >= far)[0]
        if not len(ok):
            continue
        u_j = float(us[ok[0]])          # the nearest point of its approach rule 10 allows
        jx, jy = _fa_point(p, u_j)
        peer = PeerState(1, float(c * jx - s * jy), float(s * jx + c * jy), 0.0, Mode.FINAL_APPROACH, 0.0, 0.0, 0.0)
        law._xy = (law._d_dp_m, 0.0)
        if not law._joins_behind(eps, peer, ratio):
            continue
        flown += 1
        worst = min(_committed_min_distance(p, back, max(u_j, 1e-3), vu, vj, vo)
                    for vu in ours for vj in theirs for vo in ours)
        assert worst >= sh - 1e-6, (back, u_j, worst)
    assert flown or far > 2.0 * r_o + u_max


def test_a_committed_peer_far_back_lets_fast_in_ahead_and_a_near_one_does_not():
    """At its Decision Point a UAV goes in ahead of a peer committed to a final approach far behind its
    own (rule 10; the paper's law refuses it); the same peer nearer the arrival point than rule 10's
    reach refuses it."""
    p = _params(clearance_c=3.0)
    law = CoordinationLaw(2, p)
    r_o, eps = p.circle.radius_m, p.arrival_offset_rad
    far = behind_reach(p, _path_m(p), law._v_final_lo)
    w_c = p.omega_circle_radps

    def committed(slot_back, u):
        """The peer ``u`` from its arrival point, its slot ``slot_back`` behind our arrival point."""
        slot = eps - slot_back                               # where it would be had it arrived
        phi = slot + w_c * u / law._v_arc - eps              # its radial line
        jx, jy = _fa_point(p, u)
        c, s = math.cos(phi), math.sin(phi)
        x, y = float(c * jx - s * jy), float(s * jx + c * jy)
        return PeerState(1, x, y, math.atan2(-y, -x), Mode.FINAL_APPROACH, x, y, slot, p.airframe.v_c_mps)

    def decide(strategy, peer):
        q = _params(strategy, clearance_c=3.0)
        me = CoordinationLaw(2, q)
        x, t, v = q.d_dp_m + 400.0, 0.0, q.airframe.v_c_mps
        while t < 200.0:
            c = me.update(OwnState(x, 0.0, math.pi, v), [peer], t)
            if c.mode in (Mode.FINAL_APPROACH, Mode.COLLISION_AVOIDANCE):
                return c
            v = c.v_mps
            x, t = x - v * 0.1, t + 0.1
        raise AssertionError("never reached its Decision Point")

    arc = p.clearance_rad
    # its slot in the arc's rear, its own approach still long: far from our arrival point
    u = p.d_dp_m - p.d_fcp_m + p.l_a_m
    peer = committed(0.95 * arc, u)
    assert math.hypot(peer.x_m - r_o * math.cos(eps), peer.y_m - r_o * math.sin(eps)) >= far
    c = decide("fast", peer)
    assert c.mode == Mode.FINAL_APPROACH and "rule 10: ahead of 1" in c.reason, c.reason
    assert decide("paper", peer).mode == Mode.COLLISION_AVOIDANCE
    # nearly arrived, its slot in the arc's middle: nearer than the reach, so the Decision Point's rule
    # (asked at the DP: flown in, this peer would first block our corridor) still refuses
    near = committed(0.3 * arc, 1.0)
    assert math.hypot(near.x_m - r_o * math.cos(eps), near.y_m - r_o * math.sin(eps)) < far
    law.update(OwnState(law._d_dp_m, 0.0, math.pi, p.airframe.v_c_mps), [], 0.0)
    law._xy = (law._d_dp_m, 0.0)
    assert law.clearance(eps, [near]) == ([1], "")
    assert law.clearance(eps, [peer]) == ([], " (rule 10: ahead of 1)")


def test_a_companion_dates_the_final_approach_from_what_its_autopilot_flies(tmp_path):
    """A real companion over UDP on 127.0.0.1 against the scripted ArduPlane, which flies the commanded
    speed: the law it engages dates rules 9 and 10 at ``v_arc`` within ``fast_speed_tolerance_mps``.
    Where the autopilot says it does not fly the law's speed (PX4 OFFBOARD; ``test_px4`` flies that on
    the real PX4), the law's parameters date it anywhere in ``v_min..v_max``."""
    from dataclasses import replace

    from sitl.scripted_autopilot import ScriptedAutopilot
    from tests.helpers import wait_until
    from tests.test_link_hardening import Running, swarm_dict

    with ScriptedAutopilot() as ap:
        swarm = swarm_dict(ap.uri)
        swarm["coordination"] = {**swarm["coordination"], "strategy": "fast"}
        run = Running(ap, tmp_path / "log", swarm)
        try:
            assert wait_until(lambda: run.comp.law is not None and run.comp.ticks >= 5, 10.0), "never engaged"
            law, info = run.comp.law, run.comp.ap.info
        finally:
            run.stop()
    p = run.comp.cfg.params
    a = p.airframe
    assert p.coordination.strategy == "fast" and info.speed_commandable
    assert law._v_final_lo == pytest.approx(max(a.v_min_mps, law._v_arc - 1.0))
    assert law._v_final_hi == pytest.approx(law._v_arc + 1.0)
    run.comp.handle("ready", replace(info, speed_commandable=False), 0.0)
    slow = CoordinationLaw(1, run.comp.law_params())
    assert slow._v_final_lo == a.v_min_mps and slow._v_final_hi >= a.v_max_mps
