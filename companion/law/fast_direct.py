"""Rule 11 of the ``fast`` strategy: the direct join (README "The `fast` strategy"). Pure.

A UAV on a loiter circle may leave it on any course, fly straight and make its final right turn
(radius ``R_l``) where that turn's circle touches the objective circle: the Dubins path's own shape
(straight, right turn), of which the paper's radial corridor is one line. It leaves where that way in is
shortest over the rest of its circle, shorter than its way by the radial corridor, predicted to meet a
free slot, and only while no visible peer off the circle could come within ``s + h`` of any point of it
(at the peer's fastest, for our slowest time to there), whatever that peer decides. On its line the
Decision Point is where the right circle through the pose is ``R_o + R_l + s + h`` from the centre and
the Final Cruise Point where it is ``R_o + R_l``: a refusal there (or a peer coming within reach before
it) loops on the right circle through the pose, of the radial Decision Point's family or farther out,
to that circle's Leave Point (the radial Decision Point for the family), and from there on the UAV is a
UAV of the paper's law at that Leave Point.
"""
from __future__ import annotations

import math

from .geometry import (TWO_PI, in_arc_behind, leave_point, left_leave_point, left_loiter_centre, right_loiter_centre,
                       wrap_2pi, wrap_pi)
from .params import LawParams
from .state import NAN, circle_angle
from .types import Mode

#: the direct join is taken only when it saves this much path (m) over the way in by the radial corridor
_DIRECT_SAVING_M = 1.0
#: leave points sampled over the rest of the circle (the leave is taken where the way in is shortest)
_DIRECT_SAMPLES = 36


def direct_way(x: float, y: float, th: float, r_l: float, r_o: float, k_dp: float) -> tuple[float, float, float, float, float] | None:
    """The straight from ``(x, y)`` on course ``th`` and the right turn of radius ``r_l`` onto the circle of
    ``r_o`` (counter-clockwise): ``(s_dp, s_f, psi, cx, cy)``: along the line, where the right circle's
    centre comes ``k_dp`` from the origin (the Decision Point; negative: behind us) and ``r_o + r_l``
    (the Final Cruise Point), the turn from there and that turn's centre. None when the line's right
    circle never comes ``r_o + r_l`` near the origin ahead (the line passes too far out, or leads away)."""
    c, s = math.cos(th), math.sin(th)
    qx, qy = x + r_l * s, y - r_l * c             # the right circle through the pose
    b = qx * c + qy * s
    q2 = qx * qx + qy * qy
    k_f = r_o + r_l
    disc = b * b - q2 + k_f * k_f
    if disc < 0.0:
        return None
    s_f = -b - math.sqrt(disc)
    if s_f < 0.0:
        return None
    disc_dp = b * b - q2 + k_dp * k_dp
    s_dp = -b - math.sqrt(disc_dp) if disc_dp >= 0.0 else s_f
    cx, cy = qx + s_f * c, qy + s_f * s
    # clockwise about the turn's centre, from the pose's side (-n) to the contact point's (-c / |c|)
    psi = wrap_2pi(math.atan2(c, -s) - math.atan2(-cy, -cx))
    return s_dp, s_f, psi, cx, cy


class DirectJoin:
    """Rule 11 (see the module docstring). Mixed into :class:`companion.law.fast.FastLaw`."""

    def _init_direct(self, params: LawParams) -> None:
        a, k = params.airframe, params.coordination
        r_o, r_l, s, h = params.circle.radius_m, params.r_l_m, params.safety_distance_m, k.block_hysteresis_m
        w = k.design_wind_mps
        self._dj_k_dp = r_o + r_l + s + h
        self._dj_slow = self._v_arc - w                  # our slowest ground speed on the way in (never below v_arc)
        self._dj_fast = a.v_max_mps + w                  # anyone's fastest
        self._dj_arc_m = k.clearance_c * params.l_a_m   # the clearance arc less s: what the traffic may fly
        # no peer out of sight (beyond the detection range) comes within s + h of us before we are on the
        # circle once committed: both at the fastest, for the time from the Decision Point at our slowest
        self._dj_reach_m = params.detection_range_m - s - h
        self._dj_margin_m = s + h
        self._dj_on = k.fast_direct_join

    def _way_in_m(self, x: float, y: float, th: float) -> float:
        """The way in by the radial corridor from a loiter (rule 11's yardstick, m): round the circle to its
        Leave Point (a loop: to its end), in to the FCP, the final arc; from the initial right loiter, by
        rule 2's left circle instead when that is shorter and clear (rule 2 would take it)."""
        m, p = self.m, self.p
        if m.mode is Mode.INITIAL_LOITER or m.exit_turn:
            arc_m, in_m = self._via_leave_point_m(th, (m.anchor_x, m.anchor_y), m.ccw)
        else:
            arc_m, in_m = p.r_l_m * max(0.0, TWO_PI - m.turned), math.hypot(m.anchor_x, m.anchor_y)
        best = arc_m + max(0.0, in_m - p.d_fcp_m) + p.l_a_m
        if m.mode is Mode.INITIAL_LOITER and not m.turn_chosen and not m.ccw:
            cl = left_loiter_centre(x, y, th, p.r_l_m)
            lp = left_leave_point(cl[0], cl[1], p.r_l_m)
            if lp is not None and self._other_circle_clear(cl, x, y, self._peers):
                arc_m, in_m = self._via_leave_point_m(th, lp, True)
                best = min(best, arc_m + max(0.0, in_m - p.d_fcp_m) + p.l_a_m)
        return best

    def _direct_option(self, x: float, y: float, th: float, arc_m: float) -> tuple[float, tuple] | None:
        """Leaving on course ``th`` at ``(x, y)``, ``arc_m`` of the circle from here: ``(path m, way)`` when
        that way in keeps the clearance rule's assumptions and is predicted free; else None."""
        p = self.p
        r_l = p.r_l_m
        way = direct_way(x, y, th, r_l, p.circle.radius_m, self._dj_k_dp)
        if way is None:
            return None
        s_dp, s_f, psi, cx, cy = way
        if psi > p.psi_rad + 0.05:
            return None                                  # (beyond the radial line's turn: not a join from outside)
        commit_m = s_f - max(0.0, s_dp) + r_l * psi
        t_commit = commit_m / self._dj_slow
        if self._dj_fast * t_commit > self._dj_arc_m or self._dj_fast * 2.0 * t_commit > self._dj_reach_m:
            return None
        for j in self._peers:
            if j.mode is not Mode.ON_CIRCLE and not self._out_of_reach(j, x, y, th, s_f, psi, cx, cy, arc_m):
                return None
        alpha = math.atan2(cy, cx)
        t_go = arc_m / self._v_arc + max(0.0, s_dp - r_l) / self._v_max + min(max(0.0, s_dp), r_l) / self._v_arc
        if not self._direct_free(alpha, t_go, commit_m / self._v_arc):
            return None
        return arc_m + s_f + r_l * psi, way

    def _out_of_reach(self, j, x: float, y: float, th: float, s_f: float, psi: float, cx: float, cy: float,
                      arc_m: float = 0.0) -> bool:
        """Can peer ``j`` not come within ``s + h`` of us on the way in from ``(x, y)`` on course ``th`` (``s_f``
        straight, then ``psi`` about ``(cx, cy)``), ``arc_m`` of our circle from now? Whatever it decides: at
        every point, sampled every quarter ``R_l``, it would need more than its fastest for our slowest time
        to there."""
        if not (math.isfinite(j.x_m) and math.isfinite(j.y_m)):
            return False
        r_l = self.p.r_l_m
        step = 0.25 * r_l
        margin = self._dj_margin_m + 0.5 * step
        rate = self._dj_fast / self._dj_slow
        c, s = math.cos(th), math.sin(th)
        n_s = int(s_f / step) + 1
        for i in range(n_s + 1):
            ell = min(s_f, i * step)
            if math.hypot(x + ell * c - j.x_m, y + ell * s - j.y_m) < rate * (arc_m + ell) + margin:
                return False
        a0 = math.atan2(c, -s)
        n_a = int(r_l * psi / step) + 1
        for i in range(1, n_a + 1):
            a = a0 - psi * i / n_a
            if math.hypot(cx + r_l * math.cos(a) - j.x_m, cy + r_l * math.sin(a) - j.y_m) < \
                    rate * (arc_m + s_f + r_l * psi * i / n_a) + margin:
                return False
        return True

    def _direct_free(self, alpha: float, t_go: float, t_fa: float) -> bool:
        """Will the clearance arc behind ``alpha`` (widened as rule 3's) be free of the visible UAVs on the
        circle (or committed: at their slots) ``t_go`` from now, and the guard ahead of it ``t_fa`` later?"""
        w_c = self.p.omega_circle_radps
        for j in self._peers:
            b = circle_angle(j)
            if b is None:
                continue
            b += w_c * t_go
            if in_arc_behind(b, alpha + self._pad_rad, self._predict_rad) or \
                    in_arc_behind(alpha, b + w_c * t_fa, self._ahead_rad):
                return False
        return True

    def _direct_leave(self, x: float, y: float, th: float, t_s: float) -> bool:
        """On the loiter circle in memory: leave here for the direct join? True if left (CRUISE on the
        line, or straight to FINAL_APPROACH when its Decision Point is behind us)."""
        m = self.m
        if not self._dj_on or not all(math.isfinite(j.x_m) and math.isfinite(j.y_m) for j in self._peers):
            return False
        now = self._direct_option(x, y, th, 0.0)
        if now is None:
            return False
        normal = self._way_in_m(x, y, th)
        if now[0] + _DIRECT_SAVING_M >= normal:
            return False
        # the rest of the circle: leave later where the way in is shorter?
        r_l = self.p.r_l_m
        sgn = 1.0 if m.ccw else -1.0
        step = TWO_PI / _DIRECT_SAMPLES
        for i in range(1, _DIRECT_SAMPLES):
            th_i = th + sgn * i * step
            u = th_i - sgn * 0.5 * math.pi           # from the circle's centre to the point
            later = self._direct_option(m.loiter_cx + r_l * math.cos(u), m.loiter_cy + r_l * math.sin(u), th_i, i * step * r_l)
            if later is not None and later[0] < now[0] - _DIRECT_SAVING_M:
                return False
        s_dp, s_f, psi, cx, cy = now[1]
        m.tan_th, m.tan_x0, m.tan_y0 = th, x, y
        m.tan_sdp, m.tan_sf, m.tan_cx, m.tan_cy = s_dp, s_f, cx, cy
        m.tan_alpha, m.tan_psi = math.atan2(cy, cx), psi
        if s_dp - m.lead_m <= self.p.coordination.dp_tolerance_m:
            # the Decision Point at or behind us (our circle is of its family, or nearer): decide here, on
            # the circle flown; refused, we go on round it
            if self.occupying(m.tan_alpha, self._peers):
                return False
            self._direct_begin(x, y)
            self._direct_commit(t_s, s_f + r_l * psi, "direct join from the circle: clearance free")
            return True
        self._direct_begin(x, y)
        m.mode = Mode.CRUISE
        m.reason = f"direct join: no peer off the circle can reach the way in, for {math.degrees(m.tan_alpha % TWO_PI):.1f} deg"
        return True

    def _direct_begin(self, x: float, y: float) -> None:
        m = self.m
        m.on_line = True
        m.exit_turn = False
        m.turn_chosen = True
        m.ccw = False
        m.turned = 0.0
        m.blockers = ()
        m.fa_turning = False
        m.anchor_x, m.anchor_y = x, y
        m.line_phi = math.atan2(y, x)

    def _direct_commit(self, t_s: float, left_m: float, why: str) -> None:
        m = self.m
        m.mode = Mode.FINAL_APPROACH
        m.slot_alpha0 = m.tan_alpha
        m.slot_t0 = t_s + max(0.0, left_m) / self._v_arc
        m.reason = f"{why}, arrival at {math.degrees(m.tan_alpha % TWO_PI):.1f} deg"

    def _direct_along(self, x: float, y: float) -> float:
        m = self.m
        return (x - m.tan_x0) * math.cos(m.tan_th) + (y - m.tan_y0) * math.sin(m.tan_th)

    def _direct_loop(self, x: float, y: float, cause: str, blockers: tuple[int, ...], reason: str) -> None:
        """Off the line onto the right circle through the pose (its centre ``R_o + R_l + s + h`` out or
        farther: before the Decision Point), round it to its Leave Point and decide there (rule 7's way)."""
        m, r_l = self.m, self.p.r_l_m
        m.on_line = False
        m.mode = Mode.COLLISION_AVOIDANCE
        m.ca_cause = cause
        m.blockers = blockers
        m.loiter_cx, m.loiter_cy = right_loiter_centre(x, y, m.tan_th, r_l)
        m.anchor_x, m.anchor_y = leave_point(m.loiter_cx, m.loiter_cy, r_l)
        m.exit_turn, m.ccw, m.turned, m.line_phi = True, False, 0.0, NAN
        m.reason = reason

    def _direct_step(self, x: float, y: float, th: float, t_s: float) -> bool:
        """On the line (CRUISE, then FINAL_APPROACH to the FCP): the Decision Point, the final turn. True
        on a transition."""
        m = self.m
        along = self._direct_along(x, y)
        m.anchor_x, m.anchor_y = x, y
        if m.mode is Mode.FINAL_APPROACH:
            if m.tan_sf - along - 0.5 * m.lead_m <= self.p.coordination.fcp_tolerance_m:
                m.on_line = False
                m.fa_turning = True
                m.loiter_cx, m.loiter_cy = m.tan_cx, m.tan_cy
                m.reason = "final cruise point reached: final turn"
                return True
            return False
        r_l, psi = self.p.r_l_m, m.tan_psi
        others = [j.uav_id for j in self._peers if j.mode is not Mode.ON_CIRCLE and not self._out_of_reach(
            j, x, y, m.tan_th, max(0.0, m.tan_sf - along), psi, m.tan_cx, m.tan_cy)]
        if m.tan_sdp - along - m.lead_m > self.p.coordination.dp_tolerance_m:
            if others:        # a peer not on the circle may reach our way in: off the line, the paper's way
                self._direct_loop(x, y, "corridor", tuple(others),
                                  f"direct join: {', '.join(map(str, others))} within reach: loop to the Leave Point")
                return True
            return False
        occupied = others or self.occupying(m.tan_alpha, self._peers)     # (the peers in view, this tick)
        if occupied:
            self._direct_loop(x, y, "clearance", tuple(occupied),
                              f"direct decision point: clearance blocked by {', '.join(map(str, occupied))}")
            return True
        self._direct_commit(t_s, m.tan_sf - along + r_l * psi, "direct decision point: clearance free")
        return True

    def _direct_speed(self, x: float, y: float) -> float:
        """Speed on the line before its Decision Point: the fastest in ``[v_arc, v_max]`` predicted to meet a
        free slot there (rule 3's way, for the visible UAVs on the circle or committed), else ``v_max``; the
        last ``R_l`` before it at no more than the loop's speed (rule 3's reason). Never below ``v_arc``:
        the reach test dates our way in at ``v_arc`` less the wind."""
        m, r_l = self.m, self.p.r_l_m
        left = m.tan_sdp - self._direct_along(x, y)
        t_fa = (m.tan_sf - m.tan_sdp + r_l * self.p.psi_rad) / self._v_arc
        v = self._v_max
        if left > 0.0 and self._peers:
            for cand in self._speeds(self._v_max, self._v_arc):
                if self._direct_free(m.tan_alpha, left / cand, t_fa):
                    v = cand
                    break
        return min(v, self._v_arc) if left < r_l else v

    def _direct_w(self, x: float, y: float, th: float) -> float:
        """Turn rate that holds the line (course ``tan_th`` through the leave point)."""
        m = self.m
        c, s = math.cos(m.tan_th), math.sin(m.tan_th)
        e = (x - m.tan_x0) * s - (y - m.tan_y0) * c     # > 0: right of the line
        desired = m.tan_th + math.atan(self._line_gain_per_m * e)
        return self._clamp_w(self._k_heading * wrap_pi(desired - th))
