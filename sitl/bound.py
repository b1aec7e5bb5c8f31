"""A physical lower reference for the time to join the circle: Dubins-shortest paths.

Each UAV alone, flying at ``v_max`` and turning at most ``omega_max`` (turn radius
``rho = v_max / omega_max``), reaches the objective circle tangentially in the circulation direction
(counter-clockwise: at polar angle ``a`` the heading is ``a + pi/2``) no sooner than
``L / v_max``, ``L`` the shortest Dubins path from its start pose to any such pose. The swarm
cannot be on the circle before its slowest UAV: the swarm bound is the maximum over the UAVs.
(This is the bound of issue 12, at ``v_max``; a UAV that could fly a tighter turn at ``v_min``
might in a rare geometry beat it slightly, which the campaign would show as a ratio below 1.)

The shortest Dubins path between two poses is the best of the six words LSL, RSR, LSR, RSL, RLR,
LRL (Dubins 1957), each in closed form (Shkel & Lumelsky 2001). The arrival angle ``a`` is
minimised over a grid of :data:`GRID` angles, every word at once (numpy), then refined by golden
section about the best few grid points. Pure functions on floats and numpy; no I/O.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * math.pi
GRID = 720
WORDS = ("LSL", "RSR", "LSR", "RSL", "RLR", "LRL")


def _mod2pi(a):
    return np.mod(a, TWO_PI)


def dubins_words(x0: float, y0: float, th0: float, x1, y1, th1, rho: float) -> np.ndarray:
    """Lengths (m) of the six Dubins words from one pose to each goal pose (arrays broadcast).

    Shape ``(6, ...)`` in the order of :data:`WORDS`; ``inf`` where a word does not exist.
    """
    return dubins_segments(x0, y0, th0, x1, y1, th1, rho).sum(axis=1) * rho


def dubins_segments(x0: float, y0: float, th0: float, x1, y1, th1, rho: float) -> np.ndarray:
    """The three segment lengths of each word, in turn radii (arcs in rad): shape ``(6, 3, ...)``."""
    dx, dy = np.asarray(x1, float) - x0, np.asarray(y1, float) - y0
    d = np.hypot(dx, dy) / rho
    theta = np.arctan2(dy, dx)
    al = _mod2pi(th0 - theta)
    be = _mod2pi(np.asarray(th1, float) - theta)
    sa, ca, sb, cb = np.sin(al), np.cos(al), np.sin(be), np.cos(be)
    cab = np.cos(al - be)
    inf = np.full(np.shape(d), np.inf)
    out = np.empty((6, 3) + np.shape(d))
    with np.errstate(invalid="ignore"):
        # LSL
        p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb)
        tmp = np.arctan2(cb - ca, d + sa - sb)
        out[0] = _word(p2 >= 0, _mod2pi(tmp - al), np.sqrt(np.maximum(p2, 0)), _mod2pi(be - tmp), inf)
        # RSR
        p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa)
        tmp = np.arctan2(ca - cb, d - sa + sb)
        out[1] = _word(p2 >= 0, _mod2pi(al - tmp), np.sqrt(np.maximum(p2, 0)), _mod2pi(tmp - be), inf)
        # LSR
        p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb)
        p = np.sqrt(np.maximum(p2, 0))
        tmp = np.arctan2(-ca - cb, d + sa + sb) - np.arctan2(-2.0, p)
        out[2] = _word(p2 >= 0, _mod2pi(tmp - al), p, _mod2pi(tmp - be), inf)
        # RSL
        p2 = d * d - 2.0 + 2.0 * cab - 2.0 * d * (sa + sb)
        p = np.sqrt(np.maximum(p2, 0))
        tmp = np.arctan2(ca + cb, d - sa - sb) - np.arctan2(2.0, p)
        out[3] = _word(p2 >= 0, _mod2pi(al - tmp), p, _mod2pi(be - tmp), inf)
        # RLR
        c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0
        p = _mod2pi(TWO_PI - np.arccos(np.clip(c, -1, 1)))
        t = _mod2pi(al - np.arctan2(ca - cb, d - sa + sb) + p / 2.0)
        q = _mod2pi(al - be - t + p)
        out[4] = _word(np.abs(c) <= 1, t, p, q, inf)
        # LRL
        c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0
        p = _mod2pi(TWO_PI - np.arccos(np.clip(c, -1, 1)))
        t = _mod2pi(-al - np.arctan2(ca - cb, d + sa - sb) + p / 2.0)
        q = _mod2pi(be - al - t + p)
        out[5] = _word(np.abs(c) <= 1, t, p, q, inf)
    return out


def _word(ok, t, p, q, inf):
    return np.stack([np.where(ok, t, inf), np.where(ok, p, inf), np.where(ok, q, inf)])


def dubins_length(x0: float, y0: float, th0: float, x1: float, y1: float, th1: float, rho: float) -> float:
    """Length (m) of the shortest Dubins path between two poses, turn radius ``rho``."""
    return float(np.min(dubins_words(x0, y0, th0, x1, y1, th1, rho)))


def _to_circle(x: float, y: float, th: float, radius_m: float, rho: float, a):
    a = np.asarray(a, float)
    return np.min(dubins_words(x, y, th, radius_m * np.cos(a), radius_m * np.sin(a), a + math.pi / 2, rho), axis=0)


def shortest_to_circle(x_m: float, y_m: float, theta_rad: float, radius_m: float, rho_m: float,
                       grid: int = GRID, keep: int = 4, levels: int = 5, zoom: int = 48) -> tuple[float, float]:
    """(length m, arrival polar angle rad) of the shortest Dubins path from the pose onto the circle
    of ``radius_m`` about the origin, tangent to it counter-clockwise.

    A grid of ``grid`` arrival angles, then ``levels`` finer grids of ``zoom`` points about each of
    the ``keep`` best (each spanning two cells of the one before): the angle to about
    ``2 pi / grid / (zoom / 2) ** levels``.
    """
    a = np.linspace(-math.pi, math.pi, grid, endpoint=False)
    lengths = _to_circle(x_m, y_m, theta_rad, radius_m, rho_m, a)
    h = TWO_PI / grid
    centres = a[np.argsort(lengths)[:keep]]
    best = int(np.argmin(lengths))
    best_len, best_a = float(lengths[best]), float(a[best])
    u = np.linspace(-1.0, 1.0, zoom)
    for _ in range(levels):
        cand = (centres[:, None] + h * u[None, :]).ravel()
        vals = _to_circle(x_m, y_m, theta_rad, radius_m, rho_m, cand).reshape(len(centres), zoom)
        k = np.argmin(vals, axis=1)
        row = int(np.argmin(vals[np.arange(len(centres)), k]))
        if vals[row, k[row]] < best_len:
            best_len, best_a = float(vals[row, k[row]]), float(cand[row * zoom + k[row]])
        centres = cand.reshape(len(centres), zoom)[np.arange(len(centres)), k]
        h *= 2.0 / (zoom - 1)
    return best_len, math.atan2(math.sin(best_a), math.cos(best_a))


@dataclass(frozen=True)
class Bound:
    """The swarm's bound: per-UAV times (s) and their maximum."""

    per_uav_s: tuple[float, ...]
    swarm_s: float
    slowest_id: int


def time_to_circle_s(x_m: float, y_m: float, theta_rad: float, radius_m: float, v_max_mps: float,
                     omega_max_radps: float) -> float:
    """Shortest time (s) for one UAV alone to be on the circle, tangent counter-clockwise."""
    length, _ = shortest_to_circle(x_m, y_m, theta_rad, radius_m, v_max_mps / omega_max_radps)
    return length / v_max_mps


def swarm_bound(scenario) -> Bound:
    """The bound of a scenario (positions relative to its circle's centre)."""
    p = scenario.params
    cx, cy = p.circle.center_m
    a = p.airframe
    per = tuple(time_to_circle_s(u.x_m - cx, u.y_m - cy, u.theta_rad, p.circle.radius_m, a.v_max_mps,
                                 a.omega_max_radps) for u in scenario.uavs)
    k = int(np.argmax(per))
    return Bound(per, per[k], scenario.uavs[k].id)
