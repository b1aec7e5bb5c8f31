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


def pass_gap(params: LawParams, v_arc_mps: float, d_dp_m: float) -> tuple[float | None, float]:
    """Rule 9's constants: ``(gap_m, arc_rad)``. ``gap_m`` is how far ahead of our arrival point an
    on-circle peer must surely be when we arrive for the Decision Point to let us through though it
    is in the clearance arc now: the larger of ``u* = R_l acos(1 - (s + h) / R_l)`` (the last ``u*``
    of our final arc is within ``s + h`` outward of the circle's tangent at the arrival point) and
    ``pi / 2 (s + h)`` (README rule 9); None when ``s + h > R_l (1 - cos psi)``. ``arc_rad``: that front."""
    k = params.coordination
    sh = params.safety_distance_m + k.block_hysteresis_m
    r_l, w = params.r_l_m, k.design_wind_mps
    v_peer = params.airframe.v_min_mps - w
    if sh > r_l * (1.0 - math.cos(params.psi_rad)) or v_peer <= 0.0:
        return None, 0.0
    need = max(r_l * math.acos(1.0 - sh / r_l), 0.5 * math.pi * sh)
    path = d_dp_m - params.d_fcp_m + params.l_a_m
    return need, max(0.0, (v_peer * path / (v_arc_mps + w) - need) / params.circle.radius_m)


def approach_left_m(params: LawParams, x_m: float, y_m: float) -> float:
    """The final approach still to fly from ``(x_m, y_m)`` on its radial line: in to the FCP, then ``l_a``."""
    return max(0.0, math.hypot(x_m, y_m) - params.d_fcp_m) + params.l_a_m


def behind_reach(params: LawParams, path_m: float) -> float | None:
    """Rule 10: how far (straight) from our arrival point a peer must be now for it surely not to come
    within ``s + h`` of us before we are there, ``path_m`` on: it at its fastest (``v_max`` plus the
    design wind), we at our slowest (``v_min`` less it). None when the wind reaches ``v_min``."""
    k = params.coordination
    a = params.airframe
    v_us = a.v_min_mps - k.design_wind_mps
    if v_us <= 0.0:
        return None
    return (a.v_max_mps + k.design_wind_mps) * path_m / v_us + params.safety_distance_m + k.block_hysteresis_m


def behind_arc(params: LawParams, d_dp_m: float) -> float:
    """Rule 10 for rule 3's prediction: the polar angle behind the arrival point beyond which an
    on-circle peer is ``behind_reach`` away (chord) when we are at the Decision Point; ``inf``: none."""
    reach = behind_reach(params, d_dp_m - params.d_fcp_m + params.l_a_m)
    r_o = params.circle.radius_m
    if reach is None or reach >= 2.0 * r_o:
        return math.inf
    return 2.0 * math.asin(reach / (2.0 * r_o))


class ArrivalRules:
    """Rules 9 and 10 of the fast strategy (see companion/law/fast.py)."""

    def _init_arrival(self, params: LawParams) -> None:
        # rule 9: the gap an on-circle peer in the clearance arc must surely have ahead of us on arrival
        self._pass_need_m, self._pass_rad = pass_gap(params, self._v_arc, self._d_dp_m)
        # rule 10: the clearance arc's part behind this angle holds no on-circle peer that can reach us
        self._back_rad = behind_arc(params, self._d_dp_m)
        # rule 10 for a committed peer: its arrival point behind ours by at least this polar angle
        # (a chord of s + h), and the ratio of its fastest ground speed to our slowest
        k, a, r_o = params.coordination, params.airframe, params.circle.radius_m
        sh = params.safety_distance_m + k.block_hysteresis_m
        self._join_back_rad = 2.0 * math.asin(sh / (2.0 * r_o)) if sh < 2.0 * r_o else math.inf
        v_us = a.v_min_mps - k.design_wind_mps
        self._speed_ratio = (a.v_max_mps + k.design_wind_mps) / v_us if v_us > 0.0 else math.inf

    def _joins_behind(self, alpha_arr: float, j: PeerState) -> bool:
        """Rule 10's second kind: ``j`` is committed to a final approach whose arrival point is behind
        ours by ``_join_back_rad`` at least, and we stay within half a turn ahead of all it still has
        to fly, for as long as it can take to fly it. The whole of a final approach still to fly lies
        between the UAV's polar angle now and ``arrival_offset_rad`` (the polar angle from an FCP to
        its arrival point) more (README rule 10)."""
        if j.mode is not Mode.FINAL_APPROACH:
            return False
        p = self.p
        back = wrap_2pi(alpha_arr - math.atan2(j.y_m, j.x_m))
        if back - p.arrival_offset_rad < self._join_back_rad:
            return False
        return back + self._speed_ratio * approach_left_m(p, j.x_m, j.y_m) / p.circle.radius_m <= math.pi

    def clearance(self, alpha_arr: float, seen: list[PeerState]) -> tuple[list[int], str]:
        """The Decision Point's clearance rule, the paper's arc, less the peers on the circle that rule 9
        or rule 10 lets us past (README rules 9 and 10 give why that keeps ``s``), and a note naming them.
        Rule 9: at its slowest (``v_min`` less the design wind) and we at our fastest (``v_arc`` plus
        that wind, or our speed now), it will be at least ``_pass_need_m`` ahead of the arrival point
        when we reach it. Rule 10: it is now farther (straight) from the arrival point than it can fly
        at its fastest while we fly the path still to go at our slowest, plus ``s + h``; on the circle,
        or committed to a final approach that ends behind ours (:meth:`_joins_behind`)."""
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
        if need is not None:
            w = p.coordination.design_wind_mps
            reach = (p.airframe.v_min_mps - w) * path / max(self._v_arc + w, self._own_v) - need
            through = sorted({j.uav_id for j in on if wrap_2pi(alpha_arr - math.atan2(j.y_m, j.x_m)) * r_o <= reach})
        far = behind_reach(p, path)
        if far is not None:
            ax, ay = r_o * math.cos(alpha_arr), r_o * math.sin(alpha_arr)
            before = sorted({j.uav_id for j in seen if j.uav_id in out and j.uav_id not in through
                             and (j.mode is Mode.ON_CIRCLE or self._joins_behind(alpha_arr, j))
                             and math.hypot(j.x_m - ax, j.y_m - ay) >= far})
        notes = [f"rule {k}: {what} {', '.join(map(str, ids))}"
                 for k, what, ids in ((9, "passing behind", through), (10, "ahead of", before)) if ids]
        let = set(through) | set(before)
        return [i for i in out if i not in let], f" ({'; '.join(notes)})" if notes else ""
