"""The ``fast`` strategy's clearance rule at the Decision Point (companion/law/fast.py uses it): the
paper's arc, less two kinds of peer that the arc refuses although they cannot come within ``s + h``
of us (``h`` the hysteresis): rule 9, a peer on the circle that will surely be ahead of the arrival
point when we reach it; rule 10, a peer on the circle, or committed to a final approach that ends
behind ours, that is surely too far from the arrival point to reach us before we are on the circle.
A mixin of :class:`companion.law.fast.FastLaw`. Pure."""
from __future__ import annotations

import math

from .geometry import wrap_2pi
from .params import LawParams
from .types import Mode, PeerState


def arc_speed_mps(params: LawParams) -> float:
    """Rule 1: loiters and the final arc (radius ``R_l``) are flown at the speed that turns at
    ``fast_arc_turn_fraction`` of ``omega_max``, at most ``v_max``, never below ``v_c``."""
    a, k = params.airframe, params.coordination
    return max(a.v_c_mps, min(a.v_max_mps, k.fast_arc_turn_fraction * a.omega_max_radps * params.r_l_m))


def final_speeds(params: LawParams, v_arc_mps: float) -> tuple[float, float]:
    """Our ground speed on the final approach, commanded ``v_arc``: ``(slowest, fastest)``. The airframe
    flies it within ``coordination.fast_speed_tolerance_mps`` either way (tracking, the acceleration
    from a slower cruise), never below ``v_min``, and the design wind ``W`` adds or takes away up to
    ``W``. Rules 9 and 10 take our arrival time from these."""
    k = params.coordination
    tol = k.fast_speed_tolerance_mps
    w = k.design_wind_mps
    return max(params.airframe.v_min_mps, v_arc_mps - tol) - w, v_arc_mps + tol + w


def pass_gap(params: LawParams, v_arc_mps: float, d_dp_m: float) -> tuple[float | None, float]:
    """Rule 9's constants: ``(gap_m, arc_rad)``. ``gap_m`` is how far ahead of our arrival point an
    on-circle peer must surely be when we arrive for the Decision Point to let us through though it
    is in the clearance arc now: the larger of ``u* = R_l acos(1 - (s + h) / R_l)`` (the last ``u*``
    of our final arc is within ``s + h`` outward of the circle's tangent at the arrival point) and
    ``pi / 2 (s + h)`` (README rule 9); None when ``s + h > R_l (1 - cos psi)``. ``arc_rad``: that front,
    the peer at its slowest (``v_min`` less the wind), we at our fastest (:func:`final_speeds`)."""
    k = params.coordination
    sh = params.safety_distance_m + k.block_hysteresis_m
    r_l, w = params.r_l_m, k.design_wind_mps
    v_peer = params.airframe.v_min_mps - w
    if sh > r_l * (1.0 - math.cos(params.psi_rad)) or v_peer <= 0.0:
        return None, 0.0
    need = max(r_l * math.acos(1.0 - sh / r_l), 0.5 * math.pi * sh)
    path = d_dp_m - params.d_fcp_m + params.l_a_m
    return need, max(0.0, (v_peer * path / final_speeds(params, v_arc_mps)[1] - need) / params.circle.radius_m)


def approach_left_m(params: LawParams, x_m: float, y_m: float) -> float:
    """The final approach still to fly from ``(x_m, y_m)`` on its radial line: in to the FCP, then ``l_a``."""
    return max(0.0, math.hypot(x_m, y_m) - params.d_fcp_m) + params.l_a_m


def behind_reach(params: LawParams, path_m: float, v_us_mps: float) -> float | None:
    """Rule 10: how far (straight) from our arrival point a peer must be now for it surely not to come
    within ``s + h`` of us before we are there, ``path_m`` on: it at its fastest (``v_max`` plus the
    design wind), we at our slowest, ``v_us_mps`` (:func:`final_speeds`). None when that is not above 0."""
    k = params.coordination
    if v_us_mps <= 0.0:
        return None
    return (params.airframe.v_max_mps + k.design_wind_mps) * path_m / v_us_mps + params.safety_distance_m + k.block_hysteresis_m


def behind_arc(params: LawParams, d_dp_m: float, v_us_mps: float) -> float:
    """Rule 10 for rule 3's prediction: the polar angle behind the arrival point beyond which an
    on-circle peer is ``behind_reach`` away (chord) when we are at the Decision Point; ``inf``: none."""
    reach = behind_reach(params, d_dp_m - params.d_fcp_m + params.l_a_m, v_us_mps)
    r_o = params.circle.radius_m
    if reach is None or reach >= 2.0 * r_o:
        return math.inf
    return 2.0 * math.asin(reach / (2.0 * r_o))


class ArrivalRules:
    """Rules 9 and 10 of the fast strategy (see companion/law/fast.py)."""

    def _init_arrival(self, params: LawParams) -> None:
        # rule 9: the gap an on-circle peer in the clearance arc must surely have ahead of us on arrival
        self._pass_need_m, self._pass_rad = pass_gap(params, self._v_arc, self._d_dp_m)
        # rules 9 and 10: our slowest and fastest ground speeds on the final approach
        self._v_final_lo, self._v_final_hi = final_speeds(params, self._v_arc)
        # rule 10: the clearance arc's part behind this angle holds no on-circle peer that can reach us
        self._back_rad = behind_arc(params, self._d_dp_m, self._v_final_lo)
        # rule 10 for a committed peer: its arrival point behind ours by at least this polar angle (a chord of s + h)
        k, r_o = params.coordination, params.circle.radius_m
        sh = params.safety_distance_m + k.block_hysteresis_m
        self._join_back_rad = 2.0 * math.asin(sh / (2.0 * r_o)) if sh < 2.0 * r_o else math.inf

    def _joins_behind(self, alpha_arr: float, j: PeerState, speed_ratio: float) -> bool:
        """Rule 10's second kind: ``j`` is committed to a final approach whose arrival point is behind
        ours by ``_join_back_rad`` at least, and we stay within half a turn ahead of all it still has
        to fly, for as long as it can take to fly it (``speed_ratio``: its fastest ground speed over
        our slowest). The whole of a final approach still to fly lies
        between the UAV's polar angle now and ``arrival_offset_rad`` (the polar angle from an FCP to
        its arrival point) more (README rule 10)."""
        if j.mode is not Mode.FINAL_APPROACH:
            return False
        p = self.p
        back = wrap_2pi(alpha_arr - math.atan2(j.y_m, j.x_m))
        if back - p.arrival_offset_rad < self._join_back_rad:
            return False
        return back + speed_ratio * approach_left_m(p, j.x_m, j.y_m) / p.circle.radius_m <= math.pi

    def clearance(self, alpha_arr: float, seen: list[PeerState]) -> tuple[list[int], str]:
        """The Decision Point's clearance rule, the paper's arc, less the peers on the circle that rule 9
        or rule 10 lets us past (README rules 9 and 10 give why that keeps ``s``), and a note naming them.
        Rule 9: at its slowest (``v_min`` less the design wind) and we at our fastest (:func:`final_speeds`,
        or our speed now if faster), it will be at least ``_pass_need_m`` ahead of the arrival point
        when we reach it. Rule 10: it is now farther (straight) from the arrival point than it can fly
        at its fastest while we fly the path still to go at our slowest (:func:`final_speeds`, or our
        speed now if slower, never below ``v_min`` less the wind), plus ``s + h``; on the circle, or
        committed to a final approach that ends behind ours (:meth:`_joins_behind`)."""
        out = self.occupying(alpha_arr, seen)
        if not out:
            return out, ""
        p = self.p
        x, y = self._xy
        path = approach_left_m(p, x, y)
        r_o = p.circle.radius_m
        on = [j for j in seen if j.uav_id in out and j.mode is Mode.ON_CIRCLE]
        through: list[int] = []
        before: list[int] = []
        need = self._pass_need_m
        w = p.coordination.design_wind_mps
        if need is not None:
            reach = (p.airframe.v_min_mps - w) * path / max(self._v_final_hi, self._own_v) - need
            through = sorted({j.uav_id for j in on if wrap_2pi(alpha_arr - math.atan2(j.y_m, j.x_m)) * r_o <= reach})
        v_us = max(p.airframe.v_min_mps - w, min(self._v_final_lo, self._own_v))
        far = behind_reach(p, path, v_us)
        if far is not None:
            ratio = (p.airframe.v_max_mps + w) / v_us
            ax, ay = r_o * math.cos(alpha_arr), r_o * math.sin(alpha_arr)
            before = sorted({j.uav_id for j in seen if j.uav_id in out and j.uav_id not in through
                             and (j.mode is Mode.ON_CIRCLE or self._joins_behind(alpha_arr, j, ratio))
                             and math.hypot(j.x_m - ax, j.y_m - ay) >= far})
        notes = [f"rule {k}: {what} {', '.join(map(str, ids))}"
                 for k, what, ids in ((9, "passing behind", through), (10, "ahead of", before)) if ids]
        let = set(through) | set(before)
        return [i for i in out if i not in let], f" ({'; '.join(notes)})" if notes else ""
