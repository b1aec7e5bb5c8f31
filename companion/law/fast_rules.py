"""The ``fast`` strategy's predictions (companion/law/fast.py uses them): rule 5 (predicted passing),
rule 6 (clear of a looping peer's circle) and rule 3 (the speed that meets a free slot). A mixin of
:class:`companion.law.fast.FastLaw`: the methods read its parameters and memory. Pure."""
from __future__ import annotations

import math
from typing import Iterator

from .state import circle_angle, visible
from .geometry import TWO_PI, arc_discs, corridor_segment, dist_point_segment, in_arc_behind, wrap_2pi, wrap_pi
from .types import Mode, PeerState

#: speeds tried by the slot prediction, from the fastest down; rule 8: the largest heading offset from
#: inbound a cruise may steer (rad), tried in this many steps either way (README, rule 8: the sizing)
_SPEED_STEPS, _STEER_MAX_RAD, _STEER_STEPS = 16, 1.4, 4
#: rule 5 dates a final arc by this many pieces, each in the disc on its chord; rule 2 reads a cruising
#: peer as flying its radial line when its course is this near inbound (rad): its loops' centres then
#: lie within 2 R_l sin(half of it) of its radial's (the pad, ``_radial_pad_m``)
_ARC_PARTS, _RADIAL_HEADING_RAD = 4, 0.05
_STEER_OFFSETS = tuple(d for k in range(1, _STEER_STEPS + 1) for d in (k * _STEER_MAX_RAD / _STEER_STEPS,
                                                                        -k * _STEER_MAX_RAD / _STEER_STEPS))


class FastPredictions:
    """Rules 3, 5, 6 and 8 of the fast strategy, and rule 2's test of a circle (see companion/law/fast.py)."""

    # ------------------------------------------------------------------ rules 0, 2 and 7: a new circle

    def _other_circle_clear(self, cl: tuple[float, float], x: float, y: float, peers) -> bool:
        """Rule 2's tests of a loiter circle about ``cl`` through our pose (rules 0, 2, 7): centre at least
        ``R_o + R_l + s`` out; ``2 R_l + s`` (centre to centre, and the hysteresis) from both loiter circles
        through every visible peer's pose and ``3 R_l + s`` from the path of every peer cruising in; but
        from a peer inbound on its radial (committed, or cruising with its course within
        :data:`_RADIAL_HEADING_RAD` of inbound) ``2 R_l + s`` from the centres of the right turns along
        the rest of its path and, cruising, ``R_l + s`` from that path (its loops are right loops)."""
        p = self.p
        if math.hypot(*cl) < self._clear_centre_m + p.coordination.dp_tolerance_m:
            return False
        r_l, clear_m = p.r_l_m, self._circle_clear_m
        for j in visible(x, y, peers, p.detection_range_m, self.uav_id):
            if j.mode is Mode.ON_CIRCLE:
                continue
            if not (math.isfinite(j.x_m) and math.isfinite(j.y_m) and math.isfinite(j.theta_rad)):
                return False
            sj, cj = r_l * math.sin(j.theta_rad), r_l * math.cos(j.theta_rad)
            fa, d = j.mode is Mode.FINAL_APPROACH, math.hypot(j.x_m, j.y_m)
            if d > p.d_fcp_m and (fa or j.mode is Mode.CRUISE and abs(wrap_pi(
                    j.theta_rad - math.atan2(-j.y_m, -j.x_m))) <= _RADIAL_HEADING_RAD):
                k, nx, ny = p.d_fcp_m / d, -r_l * j.y_m / d, r_l * j.x_m / d    # R_l to the right of inbound
                pad = 0.0 if fa else self._radial_pad_m
                if dist_point_segment(cl[0], cl[1], j.x_m + nx, j.y_m + ny, j.x_m * k + nx, j.y_m * k + ny) < clear_m + pad \
                        or not fa and dist_point_segment(cl[0], cl[1], j.x_m, j.y_m, j.x_m * k, j.y_m * k) < clear_m - r_l + pad:
                    return False
            elif fa:                  # in its final turn: that turn's centre
                if math.hypot(j.x_m + sj - cl[0], j.y_m - cj - cl[1]) < clear_m:
                    return False
            elif any(math.hypot(cx - cl[0], cy - cl[1]) < clear_m
                     for cx, cy in ((j.x_m + sj, j.y_m - cj), (j.x_m - sj, j.y_m + cj))):
                return False
            elif j.mode is Mode.CRUISE and dist_point_segment(cl[0], cl[1], *corridor_segment(
                    j.x_m, j.y_m, p.d_fcp_m)) < 3.0 * r_l + p.safety_distance_m + self._hyst_m:
                return False          # off its path by s plus its loops' reach, either side
        return True

    # ------------------------------------------------------------------ rule 5: predicted passing

    def _arc_parts(self, x: float, y: float, th: float) -> tuple[list[tuple[float, float, float]], float] | None:
        """The rest of a final arc flown from the pose ``(x, y, th)``, the right turn about ``c = (x, y) +
        R_l (sin th, -cos th)`` to the arrival point ``c R_o / |c|``: the discs of its
        :data:`_ARC_PARTS` pieces (:func:`arc_discs`) and its length (m). None unless the pose is on a
        final arc: ``c`` is ``R_o + R_l`` out within 5 % of R_l, and the turn still to fly to the
        arrival point at most ``psi`` (and 0.05 rad)."""
        p = self.p
        r_l = p.r_l_m
        cx, cy = x + r_l * math.sin(th), y - r_l * math.cos(th)
        if abs(math.hypot(cx, cy) - p.circle.radius_m - r_l) > 0.05 * r_l:
            return None
        # clockwise about c from the pose to the arrival point (c's point nearest the centre)
        a0 = math.atan2(y - cy, x - cx)
        sweep = wrap_2pi(a0 - math.atan2(-cy, -cx))
        if sweep > p.psi_rad + 0.05:
            return None
        return arc_discs(cx, cy, r_l, a0, max(sweep, 1e-9), _ARC_PARTS), r_l * sweep

    def _track(self, x: float, y: float, v: float, committed: bool, turning: bool,
               th: float = math.nan) -> list[tuple]:
        """The nominal future of a UAV flying straight in along its radial line at ``v``, then its final
        arc (its :data:`_ARC_PARTS` pieces in turn, each in the disc on its chord), then on the circle
        (gone): pieces ``(t0_s, t1_s, x0, y0, vx, vy, radius_m, reach_m)``, ``reach_m`` being how far a
        loop it may begin there can take it (2 R_l before its Decision Point: :meth:`_shapes` places
        that loop on its right; 0 once ``committed`` to its final approach: that never loops).
        ``turning``: already in its final arc here, with heading ``th`` (off its arc's circle: a disc
        of l_a about it). The arc's last piece lasts until a whole arc's time (``l_a / v``)."""
        p = self.p
        v = max(v, p.airframe.v_min_mps)
        arc_s = p.l_a_m / v
        if turning:
            parts = self._arc_parts(x, y, th) if math.isfinite(th) else None
            if parts is None:
                return [(0.0, arc_s, x, y, 0.0, 0.0, p.l_a_m, 0.0)]
            h = parts[1] / (_ARC_PARTS * v)
            return [(k * h, (k + 1) * h if k < _ARC_PARTS - 1 else arc_s, cx, cy, 0.0, 0.0, rad, 0.0)
                    for k, (cx, cy, rad) in enumerate(parts[0])]
        d = math.hypot(x, y)
        t_f = max(0.0, d - p.d_fcp_m) / v
        ux, uy = -x / d, -y / d
        h = arc_s / _ARC_PARTS
        arc = [(t_f + k * h, t_f + (k + 1) * h, -ux * mx + uy * my, -uy * mx - ux * my, 0.0, 0.0, rad, 0.0)
               for k, (mx, my, rad) in enumerate(self._arc0_parts)]
        if committed:
            return [(0.0, t_f, x, y, ux * v, uy * v, 0.0, 0.0)] + arc
        t_dp = max(0.0, d - self._d_dp_m) / v
        return [(0.0, t_dp, x, y, ux * v, uy * v, 0.0, 2.0 * p.r_l_m),
                (t_dp, t_f, x + ux * v * t_dp, y + uy * v * t_dp, ux * v, uy * v, 0.0, 0.0)] + arc

    def _passes_clear(self, ax: float, ay: float, j: PeerState, margin_m: float = 0.0) -> bool:
        """Rule 5: j flies straight in (cruise or final approach) and, at the speeds both fly now, the
        two stay apart by s and the hysteresis, and so do the loops either may still begin (before
        its Decision Point each occupies the right loop it would begin: :meth:`_shapes`; none in a
        final approach), until one is on the circle. Then j does not block: the prediction is
        re-made every tick, and should a speed change or a loop break it, the paper's rule takes
        over while the two are still that far apart, so any loop then begun is clear of the other
        by s. Leaving a loop (not yet cruising), we are predicted at our loop speed and at v_max, the
        cruise we leave into; a UAV already yielding adds the hysteresis (``margin_m``)."""
        if j.mode is not Mode.CRUISE and j.mode is not Mode.FINAL_APPROACH:
            return False
        if not (math.isfinite(j.x_m) and math.isfinite(j.y_m) and math.isfinite(j.v_mps)):
            return False
        p = self.p
        d_j = math.hypot(j.x_m, j.y_m)
        if math.hypot(ax, ay) <= p.d_fcp_m or d_j <= 0.0:
            return False
        fa = j.mode is Mode.FINAL_APPROACH
        theirs = self._track(j.x_m, j.y_m, j.v_mps, fa, fa and d_j <= p.d_fcp_m + 1.0, j.theta_rad)
        their_shapes = [self._shapes(bvx, bvy, br, be) for (_, _, _, _, bvx, bvy, br, be) in theirs]
        if not self._apart_tracks(self._mine(ax, ay, self._own_v), theirs, their_shapes, margin_m):
            return False
        # deciding to leave a loop: the cruise it leaves into may be as fast as v_max
        return self.m.mode is Mode.CRUISE or self._own_v >= self._v_max or \
            self._apart_tracks(self._mine(ax, ay, self._v_max), theirs, their_shapes, margin_m)

    def _mine(self, ax: float, ay: float, v: float) -> list[tuple]:
        """Our track from ``(ax, ay)`` at ``v``; when rule 7 asks (``_ahead``: the circle we would fly
        to that Leave Point, and the time to it), that circle first, then the track from then."""
        track = self._track(ax, ay, v, False, False)
        if self._ahead is None:
            return track
        cx, cy, t_lp = self._ahead
        return [(0.0, t_lp, cx, cy, 0.0, 0.0, self.p.r_l_m, 0.0)] + \
            [(a0 + t_lp, a1 + t_lp, x0, y0, vx, vy, r, e) for (a0, a1, x0, y0, vx, vy, r, e) in track]

    def _apart_tracks(self, mine: list[tuple], theirs: list[tuple], their_shapes: list[list], margin_m: float) -> bool:
        """Do our track and j's (:meth:`_track`), and the loops either may begin, stay apart by s and
        the hysteresis?"""
        base = self.p.safety_distance_m + self._hyst_m + margin_m
        for (a0, a1, ax0, ay0, avx, avy, ar, ae) in mine:
            sa = self._shapes(avx, avy, ar, ae)
            for (b0, b1, bx0, by0, bvx, bvy, br, be), sb in zip(theirs, their_shapes):
                t0, t1 = max(a0, b0), min(a1, b1)
                if t1 < t0:
                    continue
                # relative position at t0, and its rate
                rx = (ax0 + avx * (t0 - a0)) - (bx0 + bvx * (t0 - b0))
                ry = (ay0 + avy * (t0 - a0)) - (by0 + bvy * (t0 - b0))
                dvx, dvy = avx - bvx, avy - bvy
                span = t1 - t0
                for (oax, oay, ra) in sa:
                    for (obx, oby, rb) in sb:
                        # each shape moves with its UAV at a fixed offset on the piece
                        if self._apart(rx + oax - obx, ry + oay - oby, dvx, dvy, span) - ra - rb < base:
                            return False
        return True

    def _shapes(self, vx: float, vy: float, radius_m: float, reach_m: float) -> list[tuple[float, float, float]]:
        """What a piece of a track may occupy, as discs about the UAV's position: ``(offset x, offset
        y, radius)``. The UAV itself (its piece's radius), and, where it may still begin a loop
        (``reach_m`` > 0), the right loop it would fly: a disc of radius R_l centred R_l to the
        right of its course."""
        out = [(0.0, 0.0, radius_m)]
        if reach_m > 0.0:      # (only straight pieces may loop: their speed is at least v_min)
            v = math.hypot(vx, vy)
            r_l = self.p.r_l_m
            out.append((vy / v * r_l, -vx / v * r_l, r_l))
        return out

    @staticmethod
    def _apart(rx: float, ry: float, dvx: float, dvy: float, span_s: float) -> float:
        """Smallest distance of ``(rx, ry) + (dvx, dvy) t`` over ``t`` in ``[0, span_s]``."""
        dv2 = dvx * dvx + dvy * dvy
        tc = 0.0 if dv2 <= 0.0 else min(max(-(rx * dvx + ry * dvy) / dv2, 0.0), span_s)
        return math.hypot(rx + dvx * tc, ry + dvy * tc)

    # ------------------------------------------------------------------ rule 6: clear of a loiter circle

    def _loiter_centres(self, j: PeerState) -> list[tuple[float, float]]:
        """The loiter circle a looping peer flies: of the two circles through its pose, the one its
        anchor (where the loop began, or its Leave Point) lies on; both when that does not decide."""
        r_l = self.p.r_l_m
        sj, cj = math.sin(j.theta_rad), math.cos(j.theta_rad)
        cands = [(j.x_m + r_l * sj, j.y_m - r_l * cj), (j.x_m - r_l * sj, j.y_m + r_l * cj)]
        on = [c for c in cands if abs(math.hypot(j.anchor_x_m - c[0], j.anchor_y_m - c[1]) - r_l) < 0.05 * r_l]
        return on if len(on) == 1 else cands

    def _clear_of_loiter(self, ax: float, ay: float, j: PeerState, margin_m: float = 0.0) -> bool:
        """Rule 6: j loops on a loiter circle (initial loiter or collision avoidance) and our whole
        path to the circle stays clear of that circle by s, and so does any loop we may begin (before
        our Decision Point a right loop: a disc of R_l centred R_l to the right of our path; none
        after; our final arc's pieces, each in the disc on its chord: :func:`arc_discs`). While j
        loops nothing of ours can come near it; when it leaves, it decides by the rules with us in
        view, as any UAV at its Leave Point."""
        if j.mode is not Mode.INITIAL_LOITER and j.mode is not Mode.COLLISION_AVOIDANCE:
            return False
        if not (math.isfinite(j.x_m) and math.isfinite(j.y_m) and math.isfinite(j.theta_rad)):
            return False
        if math.hypot(j.x_m - j.anchor_x_m, j.y_m - j.anchor_y_m) < 1.0:
            return False       # at its anchor (or flying out before its loiter): no circle to read
        p = self.p
        d = math.hypot(ax, ay)
        if d <= self._d_dp_m:
            return False
        r_l = p.r_l_m
        dp = (ax * self._d_dp_m / d, ay * self._d_dp_m / d)
        fcp = (ax * p.d_fcp_m / d, ay * p.d_fcp_m / d)
        c, sn = ax / d, ay / d      # our final arc: its pieces' discs, turned to our line
        arc = [(c * mx - sn * my, sn * mx + c * my, rad) for (mx, my, rad) in self._arc0_parts]
        base = r_l + p.safety_distance_m + self._hyst_m + margin_m
        # a loop we begin before our DP is a right loop: its circle's centre R_l to the right of our path
        rx, ry = -ay / d * r_l, ax / d * r_l
        for cx, cy in self._loiter_centres(j):
            if dist_point_segment(cx, cy, ax, ay, dp[0], dp[1]) < base:
                return False
            if dist_point_segment(cx, cy, ax + rx, ay + ry, dp[0] + rx, dp[1] + ry) < base + r_l:
                return False
            if dist_point_segment(cx, cy, dp[0], dp[1], fcp[0], fcp[1]) < base:
                return False
            for (mx, my, rad) in arc:
                if math.hypot(cx - mx, cy - my) < base + rad:
                    return False
        return True

    # ------------------------------------------------------------------ rule 3: speed for a free slot

    def _traffic(self) -> list[tuple[float, float, bool]]:
        """Where every peer in view counts on the circle: ``(angle now, from when, on the circle)``, the angle
        moving at omega_c; ``from when`` (s from now) is 0 for a peer on the circle or committed (its
        polar angle or slot), and for a peer cruising in, the time it reaches its own Decision Point
        (its slot as it would get it at its speed now). ``on the circle`` (rules 9 and 10 may pass it)
        for a committed peer too: by the time we reach our Decision Point it mostly is. The peers in
        detection range (the paper's limited detection), or out to ``fast_traffic_reach`` detection
        ranges where the radio carries that far: the speed is an optimisation, never a safety gate, and every other rule (the DP's
        clearance rule among them) sees only the detection range."""
        out = []
        p = self.p
        w_c = p.omega_circle_radps
        # rule 3 alone may read beyond the detection range (fast_traffic_reach > 1)
        heard = self._peers if self._traffic_r is None else visible(*self._xy, self._heard, self._traffic_r, self.uav_id)
        for j in heard:
            if j.uav_id == self.uav_id:
                continue
            b = circle_angle(j)
            if b is not None:       # a committed peer too: by our Decision Point it is mostly on the circle
                out.append((b, 0.0, True))
            elif j.mode is Mode.CRUISE and math.isfinite(j.v_mps) and j.v_mps > 0.0:
                d = math.hypot(j.x_m, j.y_m)
                t_arr = (max(0.0, d - p.d_fcp_m)) / j.v_mps + p.l_a_m / self._v_arc
                out.append((math.atan2(j.y_m, j.x_m) + p.arrival_offset_rad - w_c * t_arr,
                            max(0.0, d - self._d_dp_m) / j.v_mps, False))
        return out

    def _slot_free_after(self, traffic: list[tuple[float, float, bool]], t_go_s: float, alpha_arr: float,
                         t_fa_s: float) -> bool:
        """Will the clearance rule be free ``t_go_s`` from now (peers on the circle and committed slots
        moving at omega_c), and the guard ahead of the arrival point free ``t_fa_s`` later? A peer on
        the circle that rule 9 will let us pass behind (its arc less the prediction's pad) is free."""
        w_c = self.p.omega_circle_radps
        arc = self._predict_rad
        ahead = self._ahead_rad
        front = self._pass_rad - self._pad_rad
        back = self._back_rad + self._pad_rad           # rule 10: the arc's rear, from here to its end
        rear = self.p.clearance_rad - self._back_rad
        for b, t_from, on in traffic:
            if t_go_s < t_from:
                continue
            bj = b + w_c * t_go_s
            if on and (front > 0.0 and in_arc_behind(bj, alpha_arr, front)
                       or rear > 0.0 and in_arc_behind(bj, alpha_arr - back, rear)):
                continue
            if in_arc_behind(bj, alpha_arr + self._pad_rad, arc) or in_arc_behind(alpha_arr, bj + w_c * t_fa_s, ahead):
                return False
        return True

    def _speeds(self, hi: float, lo: float) -> Iterator[float]:
        """The speeds rule 3 tries, from ``hi`` down to ``lo``."""
        return (hi - (hi - lo) * i / (_SPEED_STEPS - 1) for i in range(_SPEED_STEPS))

    def _fastest_free(self, traffic: list[tuple[float, float, bool]], dist_m: float, hi: float, lo: float) -> float | None:
        """The fastest speed in [lo, hi] reaching the Decision Point (``dist_m`` away) as a free slot
        passes; None when none does."""
        alpha_arr = self.m.line_phi + self.p.arrival_offset_rad
        t_fa = (self._d_dp_m - self.p.d_fcp_m + self.p.l_a_m) / self._v_arc
        for cand in self._speeds(hi, lo):
            if self._slot_free_after(traffic, dist_m / cand, alpha_arr, t_fa):
                return cand
        return None

    def _surely_refused(self, traffic: list[tuple[float, float, bool]], dist_m: float, hi: float, lo: float) -> bool:
        """Will the Decision Point's clearance rule itself (its arc, not widened) refuse us ``dist_m``
        on at every speed in [lo, hi], for the peers already on the circle or committed?"""
        w_c = self.p.omega_circle_radps
        arc = self.p.clearance_rad
        alpha_arr = self.m.line_phi + self.p.arrival_offset_rad
        front, back = self._pass_rad, self._back_rad
        rear = arc - back
        slots = [(b, on) for b, t_from, on in traffic if t_from == 0.0]
        def refuses(bj: float, on: bool) -> bool:    # noqa: E306  (rules 9, 10: on the circle, the front and the rear pass)
            return in_arc_behind(bj, alpha_arr, arc) and not (on and (front > 0.0 and in_arc_behind(bj, alpha_arr, front)
                                                                      or rear > 0.0 and in_arc_behind(bj, alpha_arr - back, rear)))
        return all(any(refuses(b + w_c * dist_m / cand, on) for b, on in slots) for cand in self._speeds(hi, lo))

    def _cruise_plan(self, x: float, y: float) -> tuple[float, float]:
        """``(speed, heading offset from inbound)`` in cruise: rule 3's speed on our radial line (offset
        0); when no speed there meets a free slot, rule 8's plan."""
        d_go = math.hypot(x, y) - self._d_dp_m - self.p.coordination.dp_tolerance_m
        v = self._v_max
        delta = 0.0
        if d_go > 0.0 and math.isfinite(self.m.line_phi):
            traffic = self._traffic()
            free = self._fastest_free(traffic, d_go, self._v_max, self._v_min) if traffic else None
            if free is not None:
                v = free
            elif traffic and self._may_steer():
                plan = self._steer_plan(x, y, traffic)
                if plan is not None:
                    delta, v = plan
        if d_go < self.p.r_l_m:
            # the last R_l before the Decision Point at no more than the loop's speed: a refusal there
            # loops on the R_l ground circle whose inner edge is only s outside the objective circle,
            # and an airframe still at v_max turns wider than R_l even at omega_max (ArduPlane came in
            # at 23.5 m/s and cut 2.9 m inside R_o + s, 7.8 m from a UAV on the circle, s = 10 m)
            v = min(v, self._v_arc)
        return self._follow_cap(v), delta

    # ------------------------------------------------------------------ rule 8: steer for a free slot

    def _may_steer(self) -> bool:
        """Rule 8's gate: every peer in detection range is on the circle or committed to its final
        approach, so no peer that takes a corridor decision sees us (nor we it) while we steer."""
        for j in self._peers:
            if j.mode is not Mode.ON_CIRCLE and j.mode is not Mode.FINAL_APPROACH:
                return False
        return True

    def _steer_plan(self, x: float, y: float, traffic: list[tuple[float, float, bool]]) -> tuple[float, float] | None:
        """Rule 8: ``(heading offset rad, speed)`` reaching the Decision Point soonest as a free slot
        passes, flying at a fixed offset from inbound (a spiral: the polar angle moves by ``-tan(delta)
        ln(r0 / r1)`` from radius r0 to r1) until ``_r_steer_end_m``, then straight in; None when none
        does, or when we are already that near."""
        p = self.p
        r0 = math.hypot(x, y)
        r_end = self._r_steer_end_m
        if r0 <= r_end:
            return None
        r_dp = self._d_dp_m + p.coordination.dp_tolerance_m
        phi0 = math.atan2(y, x)
        log_r = math.log(r0 / r_end)
        t_fa = (self._d_dp_m - p.d_fcp_m + p.l_a_m) / self._v_arc
        best: tuple[float, float, float] | None = None
        for delta in _STEER_OFFSETS:
            alpha_arr = phi0 - math.tan(delta) * log_r + p.arrival_offset_rad
            spiral_m = (r0 - r_end) / math.cos(delta)
            for v in self._speeds(self._v_max, self._v_min):
                t = (spiral_m + r_end - r_dp) / v
                if best is not None and t >= best[0]:
                    break          # slower speeds only arrive later
                if self._slot_free_after(traffic, t, alpha_arr, t_fa):
                    best = (t, delta, v)
                    break
        return None if best is None else (best[1], best[2])

    def _steer_w(self, x: float, y: float, th: float, v: float, delta: float) -> float:
        """Rule 8's turn rate: hold the course ``delta`` off inbound (the spiral's own turn rate fed
        forward)."""
        phi = math.atan2(y, x)
        r = math.hypot(x, y)
        err = (phi + math.pi + delta - th + math.pi) % TWO_PI - math.pi
        return self._clamp_w(-v * math.sin(delta) / r + self._k_heading * err)

    def _loop_speed(self) -> float:
        """A clearance loop's speed: the fastest that brings us back to the Decision Point as a free
        slot passes. When the clearance rule will refuse us there at every speed, the loop is timed
        for a slot one or two loops on: a loop near half the circle's period would otherwise bring
        the UAVs on the circle into the arc at every pass (a resonance)."""
        m = self.m
        if m.ca_cause != "clearance" or not math.isfinite(m.line_phi):
            return self._v_arc
        traffic = self._traffic()
        if not traffic:
            return self._v_arc
        hi, lo = self._v_arc, self._v_min
        left = max(0.0, TWO_PI - m.turned) * self.p.r_l_m
        v = self._fastest_free(traffic, left, hi, lo)
        if v is None and self._surely_refused(traffic, left, hi, lo):
            loop_m = TWO_PI * self.p.r_l_m
            for more in (1, 2):
                v = self._fastest_free(traffic, left + more * loop_m, hi, lo)
                if v is not None:
                    break
        return hi if v is None else v

    def _follow_cap(self, v: float) -> float:
        if not self.m.following:
            return v
        for j in self._peers:
            if j.uav_id in self.m.following:
                vj = j.v_mps if math.isfinite(j.v_mps) else self._v_min
                if vj < v:
                    v = vj
        return max(self._v_min, v)

