"""On the objective circle: the virtual leader with its separation guard, the slot, and the rejoin
test of a fresh law. A mixin of :class:`companion.law.fsm.CoordinationLaw`, whose ``__init__`` sets the
constants used here (``_guard_m``, ``_reslot_rad``, ``_rejoin_radial_m``, ``_range2_m2``, ...). Pure."""
from __future__ import annotations

import math
from typing import Sequence

from .geometry import TWO_PI, in_arc_behind, wrap_pi
from .state import _ON_CIRCLE, NAN, REJOIN_HEADING_RAD, circle_angle, visible
from .types import Command, PeerState

_PI = math.pi
_HALF_PI = math.pi / 2
_hypot, _atan2, _atan, _isfinite = math.hypot, math.atan2, math.atan, math.isfinite   # once, not per tick


class CircleFlight:
    """The ON_CIRCLE part of the law (and the test that a fresh law may rejoin there directly)."""

    def _rejoin_clear(self, x: float, y: float, th: float, peers: Sequence[PeerState]) -> bool:
        """A pose on the circle, flying it counter-clockwise, with no peer on the circle (or committed
        to its final approach, at its slot) in the clearance arc behind it or within the guard ahead,
        and none within the guard of it at all."""
        r_o = self.p.circle.radius_m
        r = math.hypot(x, y)
        beta = math.atan2(y, x)
        if abs(r - r_o) > self._rejoin_radial_m or abs(wrap_pi(beta + math.pi / 2 - th)) > REJOIN_HEADING_RAD:
            return False
        ahead = self._guard_m / r_o
        for j in visible(x, y, peers, self.p.detection_range_m, self.uav_id):
            if math.hypot(j.x_m - x, j.y_m - y) < self._guard_m:
                return False
            bj = circle_angle(j)
            if bj is None:
                continue
            if in_arc_behind(bj, beta, self.p.clearance_rad) or in_arc_behind(beta, bj, ahead):
                return False
        return True

    def _final_step(self, x: float, y: float, th: float) -> tuple[bool, bool]:
        """FINAL_APPROACH: straight in to the FCP, then the final turn (its circle externally tangent
        to the objective circle) until the heading is the circle's counter-clockwise tangent where
        the UAV is (within ``loop_tolerance_rad``). Returns (the turn began, arrived: ON_CIRCLE).

        The end is the heading itself, not ``psi`` of turn counted from where the turn began: a real
        airframe can begin the turn a few degrees off inbound (ArduPlane began it 9 deg right of
        inbound after rule 8 steered, turned ``psi`` more, arrived 15 deg past the tangent pointing
        out, and swung 14.4 m outside the circle with s = 10 m). Ideally flown, both ends coincide."""
        m = self.m
        if not m.fa_turning:
            if math.hypot(x, y) - 0.5 * m.lead_m <= self.p.d_fcp_m + self.p.coordination.fcp_tolerance_m:
                m.fa_turning = True
                ph, r_l = m.line_phi, self.p.r_l_m
                m.loiter_cx = self.p.d_fcp_m * math.cos(ph) - r_l * math.sin(ph)
                m.loiter_cy = self.p.d_fcp_m * math.sin(ph) + r_l * math.cos(ph)
                m.reason = "final cruise point reached: final turn"
                return True, False
            return False, False
        # heading minus the tangent: pi/2 at the FCP, falling as the UAV turns right onto the circle
        if wrap_pi(th - math.atan2(y, x) - _HALF_PI) <= self.p.coordination.loop_tolerance_rad:
            m.mode = _ON_CIRCLE
            m.reason = "arrival point reached"
            return False, True
        return False, False

    def _gap_ahead_m(self, x: float, y: float, beta: float | None = None) -> float:
        """Arc length to the nearest visible peer ahead on the circle (inf: none); ``beta`` is
        ``atan2(y, x)``, given when the caller has it."""
        if beta is None:
            beta = _atan2(y, x)
        best = math.inf
        r2 = self._range2_m2
        on = _ON_CIRCLE
        own_id = self.uav_id
        atan2 = _atan2
        for j in self._peers:          # every tick on the circle: no intermediate list (see visible())
            if j.mode is not on or j.uav_id == own_id:
                continue
            jx, jy = j.x_m, j.y_m
            # wrap_2pi(angle - beta) for a difference in [-2 pi, 2 pi]: the same value wherever the
            # test below can pass. The angle test first: it rejects more, and cheaper, than the range.
            d = atan2(jy, jx) - beta
            if d < 0.0:
                d += TWO_PI
            if not (0.0 < d < _PI and d < best):
                continue
            dx, dy = jx - x, jy - y
            if dx * dx + dy * dy > r2:
                continue
            best = d
        return best * self._r_o

    def _even_phase(self, x: float, y: float, beta: float) -> float | None:
        """``spacing: even``: the phase error to the middle of the neighbours ahead and behind on the
        circle, ``(gap ahead - gap behind) / 2`` (rad), each gap counted at most ``_even_arc`` (the arc
        within which a peer on the circle is surely in detection range: a gap beyond it may hide an
        unseen peer). None (keep the slot) unless every peer in view is on the circle and one is."""
        on = _ON_CIRCLE
        r2 = self._range2_m2
        ahead = behind = TWO_PI
        for j in self._peers:
            if j.uav_id == self.uav_id:
                continue
            dx, dy = j.x_m - x, j.y_m - y
            if dx * dx + dy * dy > r2:
                continue
            if j.mode is not on:
                return None       # a UAV joining or leaving in view: everyone keeps its slot at omega_c
            d = (math.atan2(j.y_m, j.x_m) - beta) % TWO_PI
            if 0.0 < d < ahead:
                ahead = d
            if 0.0 < TWO_PI - d < behind:
                behind = TWO_PI - d
        if ahead == TWO_PI:
            return None
        cap = self._even_arc
        return 0.5 * (min(ahead, cap) - min(behind, cap))

    def _slot(self, t_s: float) -> float:
        m = self.m
        if not math.isfinite(m.slot_alpha0):
            return NAN
        return wrap_pi(m.slot_alpha0 + self.p.omega_circle_radps * (t_s - m.slot_t0))

    def _on_circle(self, x: float, y: float, th: float, t_s: float, transitioned: bool) -> Command:
        """ON_CIRCLE: virtual leader with phase (speed) and radial (vector field) feedback. Every tick
        of most of a flight: written out with the constants of __init__ (same operations, same order)."""
        m = self.m
        r = _hypot(x, y)
        beta = _atan2(y, x)
        gap = self._gap_ahead_m(x, y, beta)
        a0 = m.slot_alpha0
        slot = ((a0 + self._omega_c * (t_s - m.slot_t0) + _PI) % TWO_PI - _PI) if _isfinite(a0) else NAN
        e_phase = (slot - beta + _PI) % TWO_PI - _PI
        e_even = self._even_phase(x, y, beta) if self._even else None
        if e_even is not None:
            # even spacing: steer to the middle of the neighbours; the slot follows the UAV, so should a
            # joiner come into view, every UAV keeps the place it holds then, at omega_c
            m.slot_alpha0, m.slot_t0 = beta, t_s
            slot, e_phase = beta, e_even
        elif abs(e_phase) > self._reslot_rad and gap >= self._guard_m:
            # far from its slot (held back, pushed off, delayed): take the free slot where it is, not a chase
            m.slot_alpha0, m.slot_t0 = beta, t_s
            m.reason = "slot too far: took the free slot where it is"
            transitioned = True
            e_phase = 0.0
            slot = self._slot(t_s)
        v = self._v_c + self._k_phase_r_o * e_phase
        if gap < self._guard_m:
            # separation guard: never close on the UAV ahead below the safety distance, whatever the slot
            a = self.p.airframe
            s = self.p.safety_distance_m
            frac = max(0.0, (gap - s) / (self._guard_m - s))
            v = min(v, a.v_min_mps + (a.v_c_mps - a.v_min_mps) * frac)
        v_min, v_max = self._v_min, self._v_max
        v = v_min if v < v_min else (v_max if v > v_max else v)
        r_l = self._r_l
        desired = beta + _HALF_PI + _atan(self._k_radial * (r - self._r_o) / r_l)
        w = v / (r_l if r_l > r else r) + self._k_heading * ((desired - th + _PI) % TWO_PI - _PI)
        w_max = self._w
        w = -w_max if w < -w_max else (w_max if w > w_max else w)
        return Command(_ON_CIRCLE, v, w, m.reason, m.anchor_x, m.anchor_y, slot, transitioned)
