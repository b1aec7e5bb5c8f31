"""The per-UAV coordination law: the finite-state machine of the paper's Fig. 6.

``CoordinationLaw(uav_id, params).update(own, peers, t_s) -> Command``. Deterministic and free of
I/O: no clock (``t_s`` is an input), no simulator, no MAVLink. Its memory (the FSM state and the
anchors it learnt) lives in :class:`Memory`, which ``snapshot()`` / ``restore()`` copy, so a
recorded flight can be replayed decision by decision.

States and commands (``v_c`` cruise speed, ``w = omega_max``)::

    INITIAL_LOITER       v_c, -w_nom     (or, when it started too near the circle: fly radially out first)
    CRUISE               v_c, line-follow the radial line toward the centre (0 in the ideal case)
    COLLISION_AVOIDANCE  v_c, -w_nom     one full right loiter from where it began, then re-check
    FINAL_APPROACH       v_c, 0 (line-follow) until the FCP, then -w_nom through psi

Loiters and the final arc are ground circles of radius R_l = v_c / w_nom, flown closed-loop (feed-
forward -v/R_l plus a vector field on the radial error), w_nom = nominal_turn_fraction * omega_max:
the rate between w_nom and w = omega_max is authority kept to correct what the airframe really does.
    ON_CIRCLE            track the virtual leader alpha(t): speed from the phase error, turn rate from
                         a vector field about the circle plus feed-forward v/r

Transitions (each a threshold, never an equality; see ``Coordination`` for the tolerances):

    INITIAL_LOITER -> CRUISE | COLLISION_AVOIDANCE   at the Leave Point (free | corridor blocked)
    CRUISE -> COLLISION_AVOIDANCE                    corridor blocked (yielding rule)
    CRUISE -> FINAL_APPROACH | COLLISION_AVOIDANCE   at the Decision Point (clearance free | not)
    COLLISION_AVOIDANCE -> (same decision as CRUISE)  after each full loop
    FINAL_APPROACH -> ON_CIRCLE                      after turning psi from the FCP
"""
from __future__ import annotations

import copy
import math
from typing import Sequence

from .geometry import (TWO_PI, corridor_segment, dist_point_segment, in_arc_behind, leave_point,
                       right_loiter_centre, wrap_2pi, wrap_pi)
from .params import LawParams
from .types import Command, Mode, OwnState, PeerState
from .circle import CircleFlight
# Memory, priority_key, circle_angle, visible and REJOIN_HEADING_RAD are this module's API too
from .state import (_COLLISION_AVOIDANCE, _CRUISE, _FINAL_APPROACH, _INITIAL_LOITER, _ON_CIRCLE,  # noqa: F401
                    NAN, REJOIN_HEADING_RAD, Memory, circle_angle, priority_key, visible)

_PI, _HALF_PI = math.pi, math.pi / 2
_isfinite = math.isfinite

#: how far past the Leave Point the heading test still fires (rad); the test value grows
#: monotonically at about omega_max while loitering, so a step never jumps over this window
_LEAVE_WINDOW_RAD = 0.5


class CoordinationLaw(CircleFlight):
    """One UAV's instance of the law. Create one per UAV; call :meth:`update` every guidance tick.

    ``coordination.strategy: fast`` makes the instance a :class:`companion.law.fast.FastLaw` (the hook:
    this class's decisions, the ``paper`` strategy, are untouched by it)."""

    def __new__(cls, uav_id: int, params: LawParams):
        if cls is CoordinationLaw and params.coordination.strategy == "fast":
            from .fast import FastLaw
            return super().__new__(FastLaw)
        return super().__new__(cls)

    def __init__(self, uav_id: int, params: LawParams):
        self.uav_id = uav_id
        self.p = params
        self.m = Memory()
        a, k = params.airframe, params.coordination
        self._v_c = a.v_c_mps
        self._w = a.omega_max_radps          # the bound: authority above the nominal rate corrects errors
        self._w_nom = params.omega_nom_radps  # the rate loiters and the final arc are planned at
        self._block_m = 4.0 * params.r_l_m + params.safety_distance_m
        self._hyst_m = k.block_hysteresis_m
        self._d_dp_m = params.d_dp_m          # the Decision Point's distance (fast's: a margin further out)
        self._own_v = self._v_c
        self._arc_v = self._v_c               # the final approach's speed (the fast strategy's is higher)
        self._peers: Sequence[PeerState] = ()
        r_o = params.circle.radius_m
        # On the circle: closer than this to the UAV ahead, the speed is capped (v_min at the safety
        # distance); a slot further than this from where the UAV really is gets replaced by a free one.
        self._guard_m = params.safety_distance_m + 0.5 * params.l_a_m
        self._reslot_rad = 0.5 * params.l_a_m / r_o
        # Rejoining the circle directly (a fresh law on an aircraft already circulating it, e.g. after a
        # link hold): within this of the circle, heading within REJOIN_HEADING_RAD of the tangent.
        self._rejoin_radial_m = 0.25 * params.r_l_m
        # Too near: the initial right loiter would come closer than the safety distance to the circle.
        self._clear_centre_m = params.circle.radius_m + params.r_l_m + params.safety_distance_m
        # Constants of the per-tick commands (the on-circle one is written out, see _on_circle).
        self._r_o = r_o
        self._r_l = params.r_l_m
        self._v_min, self._v_max = a.v_min_mps, a.v_max_mps
        self._omega_c = params.omega_circle_radps
        self._k_phase_r_o = k.k_phase_per_s * r_o
        self._k_radial = k.k_radial
        self._k_heading = k.k_heading_radps
        self._line_gain_per_m = k.line_gain_per_m
        self._range2_m2 = params.detection_range_m ** 2
        self._even = k.spacing == "even"
        self._even_arc = 2.0 * math.asin(min(1.0, params.detection_range_m / (2.0 * r_o)))

    # ------------------------------------------------------------------ memory

    def snapshot(self) -> Memory:
        return copy.copy(self.m)

    def restore(self, memory: Memory) -> None:
        self.m = copy.copy(memory)

    # ------------------------------------------------------------------ main entry

    def update(self, own: OwnState, peers: Sequence[PeerState], t_s: float) -> Command:
        """One tick: the state, ``(v, omega)`` within bounds, and what the peers must learn of us.

        ``own`` and ``peers`` are read during the call only: a caller may reuse the objects (the
        kinematic simulator overwrites its peer messages in place)."""
        m = self.m
        x, y, th = own.x_m, own.y_m, own.theta_rad
        isfinite = _isfinite
        if not isfinite(x + y + th + t_s):      # any of them NaN or infinite (or so large that the sum is)
            # Never raise in flight: hold the last state, command a gentle loiter.
            return self._out(self._v_c, -self._w_nom, False)
        v_own = own.v_mps
        self._peers = peers
        transitioned = False
        if not m.started:
            self._own_v = v_own if (isfinite(v_own) and v_own > 0.0) else self._v_c
            self._start(x, y, th, peers, t_s)
            transitioned = True
        last_theta = m.last_theta       # the turn since the last tick (dth below) is taken only where it counts
        m.last_theta = th
        # Lead: a step of the caller's rate flies this far, so a threshold that must not be
        # overshot (the Decision Point) fires when the *next* step would cross it.
        last_t = m.last_t
        m.lead_m = v_own * (t_s - last_t) if isfinite(last_t) and t_s > last_t else 0.0
        m.last_t = t_s

        mode = m.mode
        if mode is _ON_CIRCLE:      # the most frequent state first (it needs no own speed)
            return self._on_circle(x, y, th, t_s, transitioned)
        self._own_v = v_own if (isfinite(v_own) and v_own > 0.0) else self._v_c
        dth = abs(wrap_pi(th - last_theta)) if isfinite(last_theta) else 0.0
        if mode is _INITIAL_LOITER:
            if m.exiting:
                return self._fly_out(x, y, th, transitioned)
            e = wrap_pi(math.atan2(-y, -x) - th)   # bearing to the centre minus heading
            if not m.leave_armed:
                if e < -self.p.coordination.leave_tolerance_rad or e > _LEAVE_WINDOW_RAD:
                    m.leave_armed = True
            elif -self.p.coordination.leave_tolerance_rad <= e <= _LEAVE_WINDOW_RAD:
                self._decide(x, y, t_s, peers, "leave point reached")
                return self._command(x, y, th, t_s, True)
            return self._out(self._v_c, self._loiter(x, y, th, self._own_v), transitioned)

        if mode is _COLLISION_AVOIDANCE:
            m.turned += dth
            if m.turned >= TWO_PI - self.p.coordination.loop_tolerance_rad:
                m.ca_loops += 1
                m.turned -= TWO_PI   # a repeated loop continues the same circle: no drift
                self._decide(x, y, t_s, peers, f"loop {m.ca_loops} complete", at_loop_end=True)
                return self._command(x, y, th, t_s, True)
            return self._out(self._v_c, self._loiter(x, y, th, self._own_v), transitioned)

        if mode is _CRUISE:
            m.anchor_x, m.anchor_y = x, y
            before = m.mode
            self._decide(x, y, t_s, peers, None)
            return self._command(x, y, th, t_s, transitioned or m.mode is not before)

        if mode is _FINAL_APPROACH:
            m.anchor_x, m.anchor_y = x, y
            began, arrived = self._final_step(x, y, th)
            if arrived:
                return self._command(x, y, th, t_s, True)
            transitioned = transitioned or began
            return self._command(x, y, th, t_s, transitioned)

        return self._command(x, y, th, t_s, transitioned)  # ON_CIRCLE

    def fallback_loiter(self, own: OwnState, lookahead_s: float) -> tuple[float, float, float, bool]:
        """The loiter the autopilot should fly if the companion goes quiet: ``(cx_m, cy_m,
        radius_m, ccw)``. It is the circle the law is flying, so the autopilot's own fallback
        stays on the planned path: the loiter circle while loitering or in the final turn, the
        objective circle (counter-clockwise, radius R_o) once on it, and otherwise the right
        (clockwise) loiter circle of radius R_l tangent to the pose ``lookahead_s`` ahead on the
        current course (where the aircraft will be when the autopilot's override lapses).
        """
        m = self.m
        if m.mode is Mode.ON_CIRCLE:
            c = self.p.circle
            return c.center_m[0], c.center_m[1], c.radius_m, True
        looping = (m.mode is Mode.COLLISION_AVOIDANCE or (m.mode is Mode.INITIAL_LOITER and not m.exiting)
                   or (m.mode is Mode.FINAL_APPROACH and m.fa_turning))
        if looping and math.isfinite(m.loiter_cx) and math.isfinite(m.loiter_cy):
            return m.loiter_cx, m.loiter_cy, self.p.r_l_m, False
        v = own.v_mps if math.isfinite(own.v_mps) else self._v_c
        x = own.x_m + v * lookahead_s * math.cos(own.theta_rad)
        y = own.y_m + v * lookahead_s * math.sin(own.theta_rad)
        cx, cy = right_loiter_centre(x, y, own.theta_rad, self.p.r_l_m)
        return cx, cy, self.p.r_l_m, False

    # ------------------------------------------------------------------ transitions

    def _start(self, x: float, y: float, th: float, peers: Sequence[PeerState] = (), t_s: float = 0.0) -> None:
        m = self.m
        m.started = True
        if self._rejoin_clear(x, y, th, peers):
            # Already circulating the circle (re-entry after an interruption): take the slot where we
            # are, since the circle is free around it; the on-circle guard keeps the gap to the UAV ahead.
            m.mode = Mode.ON_CIRCLE
            m.anchor_x, m.anchor_y = x, y
            m.slot_alpha0, m.slot_t0 = math.atan2(y, x), t_s
            m.reason = "started on the circle, clear around: rejoined at its own slot"
            return
        cx, cy = right_loiter_centre(x, y, th, self.p.r_l_m)
        lp = leave_point(cx, cy, self.p.r_l_m)
        if lp is None or math.hypot(cx, cy) < self._clear_centre_m:
            m.exiting = True
            m.reason = "started too near the circle: flying out"
            m.anchor_x, m.anchor_y = x, y
            return
        self._begin_loiter(x, y, th, lp)

    def _begin_loiter(self, x: float, y: float, th: float, lp: tuple[float, float]) -> None:
        m = self.m
        m.exiting = False
        m.mode = Mode.INITIAL_LOITER
        m.anchor_x, m.anchor_y = lp
        m.loiter_cx, m.loiter_cy = right_loiter_centre(x, y, th, self.p.r_l_m)
        e = wrap_pi(math.atan2(-y, -x) - th)
        tol = self.p.coordination.leave_tolerance_rad
        # Armed at once unless we start just past the Leave Point (then wait for the next pass).
        m.leave_armed = not (tol < e <= _LEAVE_WINDOW_RAD)
        if m.reason.startswith("started too near"):
            m.reason = "flown out: initial loiter"
        else:
            m.reason = "initial loiter"

    def _fly_out(self, x: float, y: float, th: float, transitioned: bool) -> Command:
        """Turn the shortest way onto the outward radial and fly out until a loiter here is clear."""
        m = self.m
        r = math.hypot(x, y)
        out_heading = math.atan2(y, x) if r > 1e-6 else th
        err = wrap_pi(out_heading - th)
        cx, cy = right_loiter_centre(x, y, th, self.p.r_l_m)
        if abs(err) < 0.05 and math.hypot(cx, cy) >= self._clear_centre_m + self.p.coordination.dp_tolerance_m:
            lp = leave_point(cx, cy, self.p.r_l_m)
            if lp is not None:
                self._begin_loiter(x, y, th, lp)
                return self._out(self._v_c, self._loiter(x, y, th, self._own_v), True)
        m.anchor_x, m.anchor_y = x, y
        return self._out(self._v_c, self._clamp_w(self.p.coordination.k_heading_radps * 4.0 * err), transitioned)

    def _decide(self, x: float, y: float, t_s: float, peers: Sequence[PeerState], why: str | None,
                at_loop_end: bool = False) -> None:
        """The decision taken at the Leave Point, in CRUISE every tick, and after each loop."""
        m = self.m
        seen = visible(x, y, peers, self.p.detection_range_m, self.uav_id)
        # A UAV already yielding keeps yielding until the blocker is clear by the hysteresis margin.
        margin = self._hyst_m if (m.mode is _COLLISION_AVOIDANCE and m.ca_cause == "corridor") else 0.0
        if m.mode is _INITIAL_LOITER or at_loop_end:
            ax, ay = m.anchor_x, m.anchor_y
        else:
            ax, ay = x, y
        # a loop begun at the Decision Point ends there: decide again, whatever the drift
        at_dp = at_loop_end and m.ca_cause == "clearance"
        blockers = self.yielding_to(ax, ay, seen, margin)
        if blockers:
            self._enter_ca(x, y, "corridor", blockers,
                           f"{why + ': ' if why else ''}corridor blocked by {', '.join(map(str, blockers))}")
            return
        dist = math.hypot(x, y)
        if at_dp or dist - m.lead_m <= self._d_dp_m + self.p.coordination.dp_tolerance_m:
            phi = m.line_phi if math.isfinite(m.line_phi) else math.atan2(y, x)
            alpha_arr = phi + self.p.arrival_offset_rad
            occupied, note = self.clearance(alpha_arr, seen)
            if occupied:
                self._enter_ca(x, y, "clearance", occupied,
                               f"decision point: clearance blocked by {', '.join(map(str, occupied))}")
                return
            m.mode = _FINAL_APPROACH
            m.line_phi = phi
            m.fa_turning = False
            m.turned = 0.0
            m.blockers = ()
            remaining = max(0.0, dist - self.p.d_fcp_m) + self.p.l_a_m
            m.slot_t0 = t_s + remaining / self._arc_v
            m.slot_alpha0 = alpha_arr
            m.reason = f"decision point: clearance free{note}, arrival at {math.degrees(wrap_2pi(alpha_arr)):.1f} deg"
            return
        if m.mode is not _CRUISE:
            if not math.isfinite(m.line_phi):   # from the Leave Point; after a loop keep the line
                m.line_phi = math.atan2(y, x)
            m.mode = _CRUISE
            m.blockers = ()
            m.reason = (why + ": " if why else "") + "corridor free: cruise"

    def _enter_ca(self, x: float, y: float, cause: str, blockers: list[int], reason: str) -> None:
        m = self.m
        if m.mode is _INITIAL_LOITER:
            m.turned = 0.0          # the initial loiter circle goes on, from the Leave Point
        elif m.mode is not _COLLISION_AVOIDANCE:
            m.anchor_x, m.anchor_y = x, y
            m.turned = 0.0
            th = m.last_theta
            m.loiter_cx, m.loiter_cy = right_loiter_centre(x, y, th, self.p.r_l_m)
        m.mode = _COLLISION_AVOIDANCE
        m.ca_cause = cause
        m.blockers = tuple(blockers)
        m.reason = reason

    # ------------------------------------------------------------------ the rules

    def yielding_to(self, ax: float, ay: float, seen: Sequence[PeerState], margin_m: float = 0.0) -> list[int]:
        """Ids of the visible peers this UAV must yield to, its corridor starting at ``(ax, ay)``: j blocks
        us when its safety circle meets our corridor; we yield when the block is one-sided (our safety
        circle is not on j's corridor) or mutual and j has priority. Peers on the circle are the
        clearance rule's business, not this one's."""
        return self._scan(ax, ay, seen, margin_m)[0]

    def _scan(self, ax: float, ay: float, seen: Sequence[PeerState], margin_m: float,
              key_xy: tuple[float, float] | None = None) -> tuple[list[int], list[tuple[int, str]]]:
        """The blockers, and the peers let pass near our corridor (``(id, which)``); our priority at ``key_xy`` if given."""
        out, exempt = [], []      # type: list[int], list[tuple[int, str]]
        if not seen:
            return out, exempt       # (most cruise ticks: nobody in view)
        d_fcp = self.p.d_fcp_m
        thr = self._block_m + margin_m
        mine = corridor_segment(ax, ay, d_fcp)
        my_key = None
        for j in seen:
            if j.mode is _ON_CIRCLE:
                continue
            jx, jy = j.anchor_x_m, j.anchor_y_m
            if not (math.isfinite(jx) and math.isfinite(jy)) or dist_point_segment(jx, jy, *mine) >= thr:
                continue
            which = self._exempt(ax, ay, j, margin_m)
            if which:
                exempt.append((j.uav_id, which))
                continue
            if dist_point_segment(ax, ay, *corridor_segment(jx, jy, d_fcp)) < thr:    # on j's corridor too
                if my_key is None:
                    my_key = priority_key(*(key_xy or (ax, ay)), self.uav_id, self.p.coordination.doc_tie_m)
                if priority_key(jx, jy, j.uav_id, self.p.coordination.doc_tie_m) > my_key:
                    continue  # mutual block and we have priority: j yields
            out.append(j.uav_id)
        return out, exempt

    def _exempt(self, ax: float, ay: float, j: PeerState, margin_m: float) -> str:
        """Why a peer near our corridor does not block after all; "" when it does (always, in the paper)."""
        return ""

    def clearance(self, alpha_arr: float, seen: Sequence[PeerState]) -> tuple[list[int], str]:
        """The Decision Point's clearance rule: the peers that refuse us, and a note of any the
        paper's arc holds that it let through (the paper: :meth:`occupying`, no note)."""
        return self.occupying(alpha_arr, seen), ""

    def occupying(self, alpha_arr: float, seen: Sequence[PeerState]) -> list[int]:
        """Ids of the peers in the clearance arc ``[alpha_arr - (c l_a + s)/R_o, alpha_arr]``.

        A peer on the circle counts at its polar angle; one committed to its final approach
        counts at its slot (where it would be had it arrived: ALGORITHM.md's choice, refined).
        """
        out = []
        arc = self.p.clearance_rad
        for j in seen:
            beta = circle_angle(j)
            if beta is not None and in_arc_behind(beta, alpha_arr, arc):
                out.append(j.uav_id)
        return out

    # ------------------------------------------------------------------ commands

    def _clamp_w(self, w: float) -> float:
        return -self._w if w < -self._w else (self._w if w > self._w else w)

    def _out(self, v: float, w: float, transitioned: bool, t_s: float = NAN) -> Command:
        m = self.m
        return Command(m.mode, v, w, m.reason, m.anchor_x, m.anchor_y,
                       self._slot(t_s) if math.isfinite(t_s) else NAN, transitioned)

    def _line_follow(self, x: float, y: float, th: float, phi: float) -> float:
        """Turn rate that holds the radial line of angle ``phi``, flown toward the centre."""
        e = x * math.sin(phi) - y * math.cos(phi)   # cross-track, positive left of the inbound path
        desired = phi + _PI - math.atan(self._line_gain_per_m * e)
        w = self._k_heading * ((desired - th + _PI) % TWO_PI - _PI)     # (wrap_pi and _clamp_w written out)
        w_max = self._w
        return -w_max if w < -w_max else (w_max if w > w_max else w)

    def _loiter(self, x: float, y: float, th: float, v: float) -> float:
        """Turn rate that flies the clockwise ground circle of radius R_l about the loiter centre.

        Feed-forward ``-v/R_l`` (``v`` the ground speed: in wind it varies round the circle, and
        ``R_l`` is sized for the design wind) plus a vector field on the radial error, clamped to
        ``omega_max``. In the ideal case this is exactly ``-omega_nom``; the margin up to
        ``omega_max`` closes the loop on the circle really flown (an airframe that under-turns,
        a gust, a late start of the turn).
        """
        m = self.m
        r_l = self._r_l
        dx, dy = x - m.loiter_cx, y - m.loiter_cy
        r = math.hypot(dx, dy)
        if not math.isfinite(r) or r < 1e-6:
            return -self._w
        desired = math.atan2(dy, dx) - _HALF_PI - math.atan(self._k_radial * (r - r_l) / r_l)
        w = -v / r_l + self._k_heading * ((desired - th + _PI) % TWO_PI - _PI)   # (wrap_pi and _clamp_w written out)
        w_max = self._w
        return -w_max if w < -w_max else (w_max if w > w_max else w)

    def _command(self, x: float, y: float, th: float, t_s: float, transitioned: bool) -> Command:
        m = self.m
        v = self._own_v
        mode = m.mode
        if mode is _INITIAL_LOITER or mode is _COLLISION_AVOIDANCE:
            return self._out(self._v_c, self._loiter(x, y, th, v), transitioned)
        if mode is _CRUISE:
            return self._out(self._v_c, self._line_follow(x, y, th, m.line_phi), transitioned)
        if mode is _FINAL_APPROACH:
            w = self._loiter(x, y, th, v) if m.fa_turning else self._line_follow(x, y, th, m.line_phi)
            return self._out(self._v_c, w, transitioned, t_s)
        return self._on_circle(x, y, th, t_s, transitioned)
