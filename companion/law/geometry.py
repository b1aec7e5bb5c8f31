"""Plane geometry of the paper's strategy (ALGORITHM.md), in the circle-centred East-North frame.

Pure functions on floats (``math`` only: they run in every guidance tick). Angles in radians,
counter-clockwise from East; the objective circle is centred at the origin and circulated
counter-clockwise; UAVs join it with right (clockwise) turns.
"""
from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def wrap_pi(a: float) -> float:
    """Angle wrapped into [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


def wrap_2pi(a: float) -> float:
    """Angle wrapped into [0, 2 pi)."""
    return a % TWO_PI


def right_loiter_centre(x_m: float, y_m: float, theta_rad: float, r_l_m: float) -> tuple[float, float]:
    """Centre of the clockwise loiter circle through ``(x, y)`` with heading ``theta``."""
    return x_m + r_l_m * math.sin(theta_rad), y_m - r_l_m * math.cos(theta_rad)


def leave_point(cx_m: float, cy_m: float, r_l_m: float) -> tuple[float, float] | None:
    """Point of the clockwise loiter circle about ``(cx, cy)`` where the velocity points at the origin.

    The tangent from the origin to the loiter circle that a clockwise traveller follows inward.
    None when the origin is on or inside the loiter circle (no such tangent).
    """
    d = math.hypot(cx_m, cy_m)
    if d <= r_l_m:
        return None
    # Direction from the centre to the origin, rotated counter-clockwise by gamma = acos(R_l/d):
    # at that point the clockwise velocity (radius rotated by -90 deg) points along -p.
    gamma = math.acos(r_l_m / d)
    base = math.atan2(-cy_m, -cx_m)
    a = base + gamma
    return cx_m + r_l_m * math.cos(a), cy_m + r_l_m * math.sin(a)


def point_on_ray(phi_rad: float, dist_m: float) -> tuple[float, float]:
    """The point at ``dist`` from the origin on the radial line of polar angle ``phi``."""
    return dist_m * math.cos(phi_rad), dist_m * math.sin(phi_rad)


def arrival_angle(phi_rad: float, r_l_m: float, d_fcp_m: float) -> float:
    """``alpha_arr = phi + atan(R_l / d_fcp)``: where a Final Approach from the radial line ``phi`` ends."""
    return phi_rad + math.atan(r_l_m / d_fcp_m)


def dist_point_segment(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    """Euclidean distance from ``p`` to the segment ``a-b`` (a point when ``a == b``)."""
    dx, dy = bx - ax, by - ay
    den = dx * dx + dy * dy
    if den <= 0.0:
        return math.hypot(px - ax, py - ay)
    t = ((px - ax) * dx + (py - ay) * dy) / den
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    return math.hypot(px - ax - t * dx, py - ay - t * dy)


def corridor_segment(ax_m: float, ay_m: float, d_fcp_m: float) -> tuple[float, float, float, float]:
    """The cruise segment of a flight corridor: from its start (the anchor) to the FCP on the same ray.

    Past the FCP (``|anchor| <= d_fcp``) the segment degenerates to the anchor itself.
    """
    d = math.hypot(ax_m, ay_m)
    if d <= d_fcp_m or d == 0.0:
        return ax_m, ay_m, ax_m, ay_m
    k = d_fcp_m / d
    return ax_m, ay_m, ax_m * k, ay_m * k


def safety_circle_on_corridor(sx_m: float, sy_m: float, seg: tuple[float, float, float, float],
                              threshold_m: float) -> bool:
    """Does a safety circle centred at ``s`` (radius ``2 R_l``) meet a corridor (half-width ``2 R_l``)?

    True when ``dist(s, segment) < threshold``; the law passes ``4 R_l + safety distance``.
    """
    return dist_point_segment(sx_m, sy_m, *seg) < threshold_m


def in_arc_behind(beta_rad: float, alpha_rad: float, arc_rad: float) -> bool:
    """Is polar angle ``beta`` within ``[alpha - arc, alpha]`` (counter-clockwise sense)?"""
    return 0.0 <= wrap_2pi(alpha_rad - beta_rad) <= arc_rad


def _square_corners(cx: float, cy: float, half: float, angle: float) -> list[tuple[float, float]]:
    c, s = math.cos(angle), math.sin(angle)
    return [(cx + c * u - s * w, cy + s * u + c * w) for u, w in ((half, half), (-half, half), (-half, -half), (half, -half))]


def squares_overlap(c1: tuple[float, float], a1: float, c2: tuple[float, float], a2: float, half_m: float) -> bool:
    """Do two squares of half-edge ``half`` centred at ``c1``/``c2`` and rotated by ``a1``/``a2`` overlap?

    Separating-axis test on the four edge normals. Touching squares do not overlap.
    """
    p1 = _square_corners(c1[0], c1[1], half_m, a1)
    p2 = _square_corners(c2[0], c2[1], half_m, a2)
    for ang in (a1, a1 + math.pi / 2, a2, a2 + math.pi / 2):
        ux, uy = math.cos(ang), math.sin(ang)
        q1 = [x * ux + y * uy for x, y in p1]
        q2 = [x * ux + y * uy for x, y in p2]
        if max(q1) <= min(q2) or max(q2) <= min(q1):
            return False
    return True


def assumption1_square(x_m: float, y_m: float, theta_rad: float, r_l_m: float) -> tuple[tuple[float, float], float]:
    """The square of Assumption 1 for a start pose: centred on the initial right loiter circle,
    one edge parallel to the corridor (the radial line through the loiter circle's leave point)."""
    cx, cy = right_loiter_centre(x_m, y_m, theta_rad, r_l_m)
    lp = leave_point(cx, cy, r_l_m)
    ang = math.atan2(cy, cx) if lp is None else math.atan2(lp[1], lp[0])
    return (cx, cy), ang


def left_leave_point(cx_m: float, cy_m: float, r_l_m: float) -> tuple[float, float] | None:
    """Point of the counter-clockwise loiter circle about ``(cx, cy)`` where the velocity points at
    the origin (the mirror of :func:`leave_point`); None when the origin is on or
    inside the circle."""
    d = math.hypot(cx_m, cy_m)
    if d <= r_l_m:
        return None
    a = math.atan2(-cy_m, -cx_m) - math.acos(r_l_m / d)
    return cx_m + r_l_m * math.cos(a), cy_m + r_l_m * math.sin(a)


def left_loiter_centre(x_m: float, y_m: float, theta_rad: float, r_l_m: float) -> tuple[float, float]:
    """Centre of the counter-clockwise loiter circle through ``(x, y)`` with heading ``theta``."""
    return x_m - r_l_m * math.sin(theta_rad), y_m + r_l_m * math.cos(theta_rad)


def arc_discs(cx_m: float, cy_m: float, r_m: float, a0_rad: float, sweep_rad: float,
              parts: int) -> list[tuple[float, float, float]]:
    """The discs ``(x, y, radius)`` that hold ``parts`` equal pieces of the arc of radius ``r`` about
    ``c``, flown clockwise from polar angle ``a0`` (about ``c``) through ``sweep`` (less than half a
    turn): each piece lies in the disc on its chord as a diameter."""
    h = sweep_rad / parts
    rad = r_m * math.sin(0.5 * h)
    return [(cx_m + r_m * math.cos(a0_rad - (k + 0.5) * h) * math.cos(0.5 * h),
             cy_m + r_m * math.sin(a0_rad - (k + 0.5) * h) * math.cos(0.5 * h), rad) for k in range(parts)]
