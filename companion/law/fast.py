"""The ``fast`` coordination strategy (issue 12): the paper's law, with its geometry and its safety
gates kept, made faster by eleven rules. Pure like :mod:`companion.law` (no I/O, no clock).

``CoordinationLaw(uav_id, params)`` returns a :class:`FastLaw` when ``coordination.strategy`` is
``fast``. The rules (README "The `fast` strategy" gives each and why it is safe):

1. **Speed.** Straight legs at ``v_max`` (or slower, rules 3-4); loiters and the final arc, still ground
   circles of radius ``R_l``, at ``v_arc = min(v_max, fast_arc_turn_fraction * omega_max * R_l)``, not below ``v_c``.
2. **The shorter start turn.** From a second after its start (the peers' messages are in) until it
   leaves, a UAV in its initial right loiter switches to the *left* circle through its pose once that
   reaches the radial line sooner, keeps the circle's margin, stays ``2 R_l + s`` (centre to centre)
   from both circles through every visible peer's pose and ``3 R_l + s`` from the path of every peer
   cruising in (from a peer inbound on its radial, ``2 R_l + s`` from the centres of its right turns,
   and ``R_l + s`` from its path while it cruises); its anchor is then that circle's Leave Point. A
   UAV that started facing the centre just past its Leave Point leaves from where it is then.
3. **Speed for a free slot.** In cruise the fastest speed in ``[v_min, v_max]`` at which the
   clearance rule, predicted at the Decision Point from the peers' slots (moving at ``omega_c``),
   will be free, with the guard free ahead at arrival; in a clearance loop at the DP, the fastest
   loop speed bringing it back as a free slot passes. The DP's clearance rule itself is unchanged.
4. **Follow, don't yield.** A peer flying in on a radial line within 0.6 rad of ours, nearer the
   centre by at least ``2 R_l + 2 s + hysteresis`` (widened for the angle between the lines), does
   not block: the UAV follows it no faster than it flies.
5. **Predicted passing.** A peer flying in does not block when, at the speeds both fly now, the two
   stay apart by ``s``, and so do the right loops either may still begin, until one is on the circle.
6. **Clear of a looping peer's circle.** A looping peer does not block when our whole path, and the
   right loop we may begin on it before our Decision Point, stay clear of its loiter circle by ``s``.
7. **Out of a loop by the other circle.** Looping for a blocked corridor, a UAV turns onto the other
   circle through its pose once the corridor from its Leave Point is free, the way is shorter and
   the circle passes rule 2's tests; it decides again there. At most once a quarter loop.
8. **Steer for a free slot.** Out of sight of every peer that takes corridor decisions, a cruise
   no speed serves flies a fixed offset from inbound (a spiral) that meets a free slot.
9. **Through behind a peer leaving the arrival point.** At the Decision Point, a peer on the circle
   in the clearance arc that will surely be ``pass_gap`` ahead of the arrival point when we reach it
   (it at its slowest, we at our fastest) does not refuse us.
10. **In ahead of a peer too far back to reach us.** At the Decision Point, a peer on the circle in
   the clearance arc farther from the arrival point than it flies at ``v_max`` while we fly the rest
   at our slowest (``final_speeds``: ``v_arc`` within a tolerance), plus ``s + h``, does not refuse us.
11. **The direct join.** From a loiter, straight on the shortest line and the final right turn where its
   circle touches the objective circle, once no visible peer off the circle can reach that way in
   (:mod:`companion.law.fast_direct`; ``coordination.fast_direct_join: false`` turns it off).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from .geometry import (TWO_PI, arc_discs, leave_point, left_leave_point, left_loiter_centre,
                       right_loiter_centre, wrap_2pi, wrap_pi)
from .fast_arrival import ArrivalRules, arc_speed_mps
from .fast_rules import _ARC_PARTS, _RADIAL_HEADING_RAD, FastPredictions
from .fast_direct import DirectJoin
from .fsm import _LEAVE_WINDOW_RAD, CoordinationLaw
from .state import NAN, Memory, visible
from .params import LawParams
from .types import Command, Mode, OwnState, PeerState

#: rule 2: the start turn switches to the left circle only when that saves this much path (m), and
#: its side is chosen this long after the start (s), once the peers' messages are in (they come at
#: 5 Hz); until then the UAV turns right, as the paper's
_TURN_SAVING_M, _TURN_DECISION_S = 1.0, 1.0
#: rule 4: a peer followed on the corridor has its radial line within this of ours (rad) and, while
#: it cruises, its course within this of inbound on its line (rad)
_FOLLOW_SPREAD_RAD, _FOLLOW_HEADING_RAD = 0.6, 0.3
TURN_OUT_REASON = "corridor free from the other circle: turning out of the loop"   # rule 7 (not a new transition)
#: rule 7 turns out at most once this many loops (s-turns by the Leave Point, not every few ticks),
#: and only while the centre is on the side it turns to by less than the angle (rad; pi: behind)
_TURN_OUT_EVERY_LOOPS, _TURN_OUT_LATEST_RAD = 0.25, math.pi - 0.05


@dataclass
class FastMemory(Memory):
    """The paper law's memory plus what the fast rules keep."""

    ccw: bool = False              # the loiter circle being flown turns left (counter-clockwise)
    turn_chosen: bool = False      # the start turn's side is decided (switched left, or left the loiter)
    facing: bool = False           # started facing the centre, just past the Leave Point (rule 2)
    t_start: float = NAN
    following: tuple[int, ...] = ()
    exit_turn: bool = False        # turning out of a corridor loop on the other circle (rule 7)
    t_turned_out: float = -math.inf  # when rule 7 last reached its Leave Point (no chatter: _TURN_OUT_EVERY_LOOPS)
    on_line: bool = False          # on rule 11's line: its course, start, DP and FCP along it, turn centre, arrival, turn
    tan_th: float = NAN
    tan_x0: float = NAN
    tan_y0: float = NAN
    tan_sdp: float = NAN
    tan_sf: float = NAN
    tan_cx: float = NAN
    tan_cy: float = NAN
    tan_alpha: float = NAN
    tan_psi: float = NAN


class FastLaw(DirectJoin, ArrivalRules, FastPredictions, CoordinationLaw):
    """The ``fast`` strategy. Same interface, same memory snapshot/restore as the paper's law."""

    def __init__(self, uav_id: int, params: LawParams):
        super().__init__(uav_id, params)
        self.m = FastMemory()
        a, k = params.airframe, params.coordination
        self._v_max, self._v_min = a.v_max_mps, a.v_min_mps
        self._v_arc = arc_speed_mps(params)
        self._arc_v = self._v_arc             # the paper's decision (fsm._decide) dates the slot at this speed
        s = params.safety_distance_m
        # two right loiter circles begun this far apart on one line are disjoint by s (rule 4)
        self._follow_gap_m = 2.0 * params.r_l_m + 2.0 * s + k.block_hysteresis_m
        self._circle_clear_m = 2.0 * params.r_l_m + s + k.block_hysteresis_m
        self._radial_pad_m = 2.0 * params.r_l_m * math.sin(0.5 * _RADIAL_HEADING_RAD)   # rule 2, a peer inbound
        r_o = params.circle.radius_m
        self._ahead_rad = self._guard_m / r_o
        # prediction margin behind the arrival point: a quarter of the final arc, plus the safety distance
        pad = (0.25 * params.l_a_m + s) / r_o
        self._predict_rad, self._pad_rad = params.clearance_rad + 2.0 * pad, pad
        self._ahead: tuple[float, float, float] | None = None
        self._heard: Sequence[PeerState] = ()
        self._xy = (0.0, 0.0)
        # rules 5 and 6: the discs on the chords of the final arc's pieces (FCP to arrival point), line at angle 0
        self._arc0_parts = arc_discs(params.d_fcp_m, params.r_l_m, params.r_l_m, -0.5 * math.pi, params.psi_rad, _ARC_PARTS)
        self._traffic_r = None if k.fast_traffic_reach <= 1.0 else k.fast_traffic_reach * params.detection_range_m
        self._turn_out_s = _TURN_OUT_EVERY_LOOPS * TWO_PI * params.r_l_m / self._v_arc   # rule 7's least interval
        # the Decision Point where a loop begun keeps s and the hysteresis from the circle (the paper's: s;
        # a UAV on the circle passed 2.68 m from such a loop, s = 3 m: tools/nmax.py --perturbed 3, N = 31)
        self._d_dp_m = math.sqrt((r_o + params.r_l_m + s + k.block_hysteresis_m) ** 2 - params.r_l_m ** 2)
        # rule 8 steers no nearer the centre than this: a loop begun there stays s and the hysteresis
        # outside the Decision Point, inside which the peers committed to their final approach fly
        self._r_steer_end_m = self._d_dp_m + k.dp_tolerance_m + 2.0 * params.r_l_m + s + k.block_hysteresis_m
        self._init_arrival(params)             # rules 9 and 10
        self._init_direct(params)             # rule 11

    # ------------------------------------------------------------------ main entry

    def update(self, own: OwnState, peers: Sequence[PeerState], t_s: float) -> Command:
        m = self.m
        x, y, th = own.x_m, own.y_m, own.theta_rad
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th) and math.isfinite(t_s)):
            return self._out(self._v_c, -self._w_nom, False)
        self._own_v = own.v_mps if (math.isfinite(own.v_mps) and own.v_mps > 0.0) else self._v_c
        # the peers in detection range, for every rule (the paper's limited detection range); rule 3's
        # speed predictions too unless fast_traffic_reach lets them read farther
        self._peers = visible(x, y, peers, self.p.detection_range_m, self.uav_id)
        # what rule 3 reads, this tick only (the farther peers sorted out when it asks: _traffic)
        self._heard, self._xy = peers, (x, y)
        transitioned = False
        if not m.started:
            self._start(x, y, th, peers, t_s)
            m.t_start = t_s
            transitioned = True
        dth = abs(wrap_pi(th - m.last_theta)) if math.isfinite(m.last_theta) else 0.0
        m.last_theta = th
        m.lead_m = own.v_mps * (t_s - m.last_t) if math.isfinite(m.last_t) and t_s > m.last_t else 0.0
        m.last_t = t_s

        mode = m.mode
        if mode is Mode.INITIAL_LOITER:
            if m.exiting:
                return self._fly_out(x, y, th, transitioned)
            e = wrap_pi(math.atan2(-y, -x) - th)   # bearing to the centre minus heading
            tol = self.p.coordination.leave_tolerance_rad
            if m.facing and t_s - m.t_start >= _TURN_DECISION_S:
                # started just past the Leave Point, facing the centre: the paper waits a whole loop
                # for the next pass; we leave from here, as from a Leave Point, the corridor
                # starting where we are (the decision and its rules are the Leave Point's)
                m.facing = False
                if tol < e <= _LEAVE_WINDOW_RAD:
                    m.turn_chosen = True
                    m.anchor_x, m.anchor_y = x, y
                    self._decide(x, y, t_s, self._peers, "facing the centre at the start: leaving")
                    return self._command(x, y, th, t_s, True)
            if t_s - m.t_start >= _TURN_DECISION_S and self._direct_leave(x, y, th, t_s):
                return self._command(x, y, th, t_s, True)
            if not m.turn_chosen and t_s - m.t_start >= _TURN_DECISION_S:
                transitioned = self._choose_turn(x, y, th, peers) or transitioned
            if m.ccw:   # turning left, e falls
                hit = -_LEAVE_WINDOW_RAD <= e <= tol
                arm = e > tol or e < -_LEAVE_WINDOW_RAD
            else:       # turning right, e grows
                hit = -tol <= e <= _LEAVE_WINDOW_RAD
                arm = e < -tol or e > _LEAVE_WINDOW_RAD
            if not m.leave_armed:
                if arm:
                    m.leave_armed = True
            elif hit:
                m.turn_chosen = True
                self._decide(x, y, t_s, self._peers, "leave point reached")
                return self._command(x, y, th, t_s, True)
            return self._out(self._v_arc, self._loiter_dir(x, y, th, self._own_v), transitioned)

        if mode is Mode.COLLISION_AVOIDANCE:
            if self._direct_leave(x, y, th, t_s):
                return self._command(x, y, th, t_s, True)
            if m.exit_turn:       # rule 7: on the other circle out of the loop, to its Leave Point
                e = wrap_pi(math.atan2(-y, -x) - th)
                tol = self.p.coordination.leave_tolerance_rad
                if (-_LEAVE_WINDOW_RAD <= e <= tol) if m.ccw else (-tol <= e <= _LEAVE_WINDOW_RAD):
                    m.exit_turn = False
                    m.turned = 0.0
                    m.t_turned_out = t_s
                    self._decide(x, y, t_s, self._peers, "the other circle's leave point reached", at_loop_end=True)
                    return self._command(x, y, th, t_s, True)
                return self._command(x, y, th, t_s, transitioned)
            if m.ca_cause == "corridor" and t_s - m.t_turned_out >= self._turn_out_s and self._exit_turn(x, y, th):
                return self._command(x, y, th, t_s, True)
            m.turned += dth
            if m.turned >= TWO_PI - self.p.coordination.loop_tolerance_rad:
                m.ca_loops += 1
                m.turned -= TWO_PI
                self._decide(x, y, t_s, self._peers, f"loop {m.ca_loops} complete", at_loop_end=True)
                return self._command(x, y, th, t_s, True)
            return self._command(x, y, th, t_s, transitioned)

        if m.on_line:                  # rule 11: on the direct line, CRUISE then FINAL_APPROACH to its FCP
            return self._command(x, y, th, t_s, self._direct_step(x, y, th, t_s) or transitioned)
        if mode is Mode.CRUISE:
            m.anchor_x, m.anchor_y = x, y
            before = m.mode
            self._decide(x, y, t_s, self._peers, None)
            return self._command(x, y, th, t_s, transitioned or m.mode is not before)

        if mode is Mode.FINAL_APPROACH:
            m.anchor_x, m.anchor_y = x, y
            began, arrived = self._final_step(x, y, th)
            if arrived:
                return self._command(x, y, th, t_s, True)
            if began:
                m.ccw = False       # the final turn is a right turn
            return self._command(x, y, th, t_s, transitioned or began)

        return self._command(x, y, th, t_s, transitioned)  # ON_CIRCLE

    def fallback_loiter(self, own: OwnState, lookahead_s: float) -> tuple[float, float, float, bool]:
        out = super().fallback_loiter(own, lookahead_s)
        m = self.m
        if m.ccw and m.mode in (Mode.INITIAL_LOITER, Mode.COLLISION_AVOIDANCE) and not m.exiting \
                and math.isfinite(m.loiter_cx):
            return m.loiter_cx, m.loiter_cy, self.p.r_l_m, True
        return out

    # ------------------------------------------------------------------ rule 2: the start turn

    def _begin_loiter(self, x: float, y: float, th: float, lp: tuple[float, float]) -> None:
        super()._begin_loiter(x, y, th, lp)
        self.m.ccw = False
        self.m.turn_chosen = False
        e = wrap_pi(math.atan2(-y, -x) - th)
        self.m.facing = self.p.coordination.leave_tolerance_rad < e <= _LEAVE_WINDOW_RAD

    def _choose_turn(self, x: float, y: float, th: float, peers: Sequence[PeerState]) -> bool:
        """Rule 2: switch to the left loiter circle when it is shorter and clear. True if switched. Asked
        every tick until it switches or leaves: a circle at first too near may be clear later on."""
        m = self.m
        r_l = self.p.r_l_m
        # the right circle flown so far (its centre fixed since the start) and its Leave Point
        lp_r = leave_point(m.loiter_cx, m.loiter_cy, r_l)
        if lp_r is None:
            return False
        cl = left_loiter_centre(x, y, th, r_l)
        lp_l = left_leave_point(cl[0], cl[1], r_l)
        if lp_l is None:
            return False
        if not sum(self._via_leave_point_m(th, lp_l, True)) + _TURN_SAVING_M < sum(self._via_leave_point_m(th, lp_r, False)) \
                or not self._other_circle_clear(cl, x, y, peers):
            return False
        m.turn_chosen = True
        m.ccw = True
        m.loiter_cx, m.loiter_cy = cl
        m.anchor_x, m.anchor_y = lp_l
        e = wrap_pi(math.atan2(-y, -x) - th)
        tol = self.p.coordination.leave_tolerance_rad
        m.leave_armed = not (-_LEAVE_WINDOW_RAD <= e < -tol)
        m.reason = "initial loiter: left turn (shorter)"
        return True

    def _via_leave_point_m(self, th: float, lp: tuple[float, float], ccw: bool) -> tuple[float, float]:
        """The way to the centre by a loiter circle (``ccw``: turning left) from heading ``th``: the
        arc to its Leave Point ``lp``, then the straight line in, in metres (rules 2 and 7)."""
        to_c = math.atan2(-lp[1], -lp[0])
        return self.p.r_l_m * wrap_2pi(to_c - th if ccw else th - to_c), math.hypot(*lp)

    # ------------------------------------------------------------------ rule 7: out of a loop

    def _exit_turn(self, x: float, y: float, th: float) -> bool:
        """Rule 7: in a loop for a blocked corridor, once the corridor from the Leave Point of the
        other circle through our pose (the left one out of a right loop, the right one out of a left
        loop) is free, that circle is shorter than the rest of the loop and it is clear (rule 2's
        tests), turn out of the loop onto it and decide again at its Leave Point. True if switched.
        Our priority stays the loop anchor's, which the peers see (README, rule 7)."""
        m, r_l = self.m, self.p.r_l_m
        e = wrap_pi(math.atan2(-y, -x) - th)   # > 0: the centre on our left
        if not (self.p.coordination.leave_tolerance_rad < (-e if m.ccw else e) < _TURN_OUT_LATEST_RAD):
            return False           # the centre must be on the side we would turn to
        if m.ccw:
            c = right_loiter_centre(x, y, th, r_l)
            lp = leave_point(c[0], c[1], r_l)
        else:
            c = left_loiter_centre(x, y, th, r_l)
            lp = left_leave_point(c[0], c[1], r_l)
        if lp is None:
            return False
        arc_m, in_m = self._via_leave_point_m(th, lp, not m.ccw)
        cost_loop = r_l * max(0.0, TWO_PI - m.turned) + math.hypot(m.anchor_x, m.anchor_y)
        if not arc_m + in_m + _TURN_SAVING_M < cost_loop or not self._other_circle_clear(c, x, y, self._peers):
            return False
        self._ahead = (c[0], c[1], arc_m / self._v_arc)      # rule 5 from the Leave Point, once there
        blocked, _ = self._blocking(lp[0], lp[1], self._peers, self._hyst_m, (m.anchor_x, m.anchor_y))
        self._ahead = None
        if blocked:
            return False
        m.ccw = not m.ccw
        m.exit_turn = True
        m.loiter_cx, m.loiter_cy = c
        m.anchor_x, m.anchor_y = lp
        m.line_phi = NAN          # a new radial line, through the Leave Point
        m.reason = TURN_OUT_REASON
        return True

    # ------------------------------------------------------------------ decisions

    def _enter_ca(self, x: float, y: float, cause: str, blockers: list[int], reason: str) -> None:
        m = self.m
        fresh = m.mode not in (Mode.INITIAL_LOITER, Mode.COLLISION_AVOIDANCE)
        # rule 0: a refusal not already looping at the DP (from cruise, or at a Leave Point inside the
        # DP: rule 2's or 7's circle, a corridor loop's end, which keep only s) loops tangent to the radial
        # line (not the heading: a steered cruise cut 12 m inside, README 8), no nearer than the DP (s and
        # the hysteresis from the circle). At a Leave Point that is a new circle, maybe beside peers looping
        # at their DP: taken only clear of them by rule 2's tests, else we go on round ours (the paper's)
        new = cause == "clearance" and not (m.mode is Mode.COLLISION_AVOIDANCE and m.ca_cause == "clearance")
        if new:
            ph = m.line_phi = m.line_phi if math.isfinite(m.line_phi) else math.atan2(y, x)
            d = max(x * math.cos(ph) + y * math.sin(ph), self._d_dp_m)
            c = right_loiter_centre(d * math.cos(ph), d * math.sin(ph), ph + math.pi, self.p.r_l_m)
            new = fresh or self._other_circle_clear(c, x, y, self._peers)
        super()._enter_ca(x, y, cause, blockers, reason)
        if fresh or new:
            m.ccw = False     # a new collision-avoidance loop is a right loiter, as the paper's
        if new:
            m.loiter_cx, m.loiter_cy = c

    def yielding_to(self, ax: float, ay: float, seen: Sequence[PeerState], margin_m: float = 0.0) -> list[int]:
        """The paper's yielding rule (its exemptions: :meth:`_exempt`); the peers followed are kept."""
        out, self.m.following = self._blocking(ax, ay, seen, margin_m)
        return out

    def _blocking(self, ax: float, ay: float, seen: Sequence[PeerState], margin_m: float,
                  key_xy: tuple[float, float] | None = None) -> tuple[list[int], tuple[int, ...]]:
        """What the yielding rule says of a corridor from ``(ax, ay)``, the memory left alone: the
        peers we must yield to, and the peers we would follow (rule 4; none when blocked)."""
        out, exempt = self._scan(ax, ay, seen, margin_m, key_xy)
        return out, (tuple(i for i, which in exempt if which == "follow") if not out else ())

    def _exempt(self, ax: float, ay: float, j: PeerState, margin_m: float) -> str:
        """Rules 4-6: a peer followed on the corridor, one predicted to pass clear, or one looping on a
        circle our path keeps clear of does not block. A UAV already yielding (``margin_m``, the
        hysteresis) wants it of the exemptions too."""
        if self._followable(ax, ay, j, margin_m):
            return "follow"
        if self._passes_clear(ax, ay, j, margin_m):
            return "passes"
        return "clear of its circle" if self._clear_of_loiter(ax, ay, j, margin_m) else ""

    def _followable(self, ax: float, ay: float, j: PeerState, margin_m: float = 0.0) -> bool:
        """Rule 4: j flies straight in on its own radial line (cruise, heading within
        ``_FOLLOW_HEADING_RAD`` of inbound, or its final approach) nearer the centre than us by at
        least the follow gap, widened for the angle between the two radial lines, so that two
        loops begun now would be disjoint by ``s``. Both flying radially in, the distance between
        the two is at least the difference of their distances to the centre, which cannot shrink
        while we fly no faster than j."""
        if j.mode is not Mode.CRUISE and j.mode is not Mode.FINAL_APPROACH:
            return False
        d_me = math.hypot(ax, ay)
        d_j = math.hypot(j.x_m, j.y_m)
        if d_me <= 0.0 or d_j <= 0.0:
            return False
        spread = abs(wrap_pi(math.atan2(j.y_m, j.x_m) - math.atan2(ay, ax)))
        if spread > _FOLLOW_SPREAD_RAD:
            return False
        if j.mode is Mode.CRUISE and abs(wrap_pi(j.theta_rad - math.atan2(-j.y_m, -j.x_m))) > _FOLLOW_HEADING_RAD:
            return False
        # two right loops begun at anchors this far apart: their centres, R_l to the right of headings
        # ``spread`` apart, are at most 2 R_l sin(spread / 2) nearer than the anchors
        need = self._follow_gap_m + 2.0 * self.p.r_l_m * math.sin(0.5 * spread) + margin_m
        return d_me - d_j >= need and math.hypot(j.x_m - ax, j.y_m - ay) >= need

    # ------------------------------------------------------------------ commands

    def _loiter_dir(self, x: float, y: float, th: float, v: float) -> float:
        """The loiter turn rate about the memory's circle, clockwise or (``ccw``) counter-clockwise."""
        m = self.m
        if not m.ccw:
            return self._loiter(x, y, th, v)
        r_l = self.p.r_l_m
        dx, dy = x - m.loiter_cx, y - m.loiter_cy
        r = math.hypot(dx, dy)
        if not math.isfinite(r) or r < 1e-6:
            return self._w
        k = self.p.coordination
        desired = math.atan2(dy, dx) + math.pi / 2 + math.atan(k.k_radial * (r - r_l) / r_l)
        return self._clamp_w(v / r_l + k.k_heading_radps * wrap_pi(desired - th))

    def _command(self, x: float, y: float, th: float, t_s: float, transitioned: bool) -> Command:
        m = self.m
        mode = m.mode
        v = self._own_v
        if mode is Mode.INITIAL_LOITER:
            return self._out(self._v_arc, self._loiter_dir(x, y, th, v), transitioned)
        if mode is Mode.COLLISION_AVOIDANCE:
            return self._out(self._loop_speed(), self._loiter_dir(x, y, th, v), transitioned)
        if m.on_line:
            v_cmd = self._direct_speed(x, y) if mode is Mode.CRUISE else self._v_arc
            return self._out(v_cmd, self._direct_w(x, y, th), transitioned, t_s if mode is Mode.FINAL_APPROACH else NAN)
        if mode is Mode.CRUISE:
            v_cmd, delta = self._cruise_plan(x, y)
            if delta != 0.0:
                # rule 8: the corridor is the radial line through where we are (as the peers read it)
                m.line_phi = math.atan2(y, x)
                return self._out(v_cmd, self._steer_w(x, y, th, v, delta), transitioned)
            return self._out(v_cmd, self._line_follow(x, y, th, m.line_phi), transitioned)
        if mode is Mode.FINAL_APPROACH:
            w = self._loiter(x, y, th, v) if m.fa_turning else self._line_follow(x, y, th, m.line_phi)
            return self._out(self._v_arc, w, transitioned, t_s)
        return super()._command(x, y, th, t_s, transitioned)
