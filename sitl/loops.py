"""The nearest two loops flown at the same time, read from the laws while the kinematic simulator
flies them (``simulate(..., observe=NearestLoops(params))``; tools/loops.py runs it over rings and
campaign swarms).

A loop (an initial loiter or a collision-avoidance loop) stays on a circle of radius ``R_l``; two
loops flown at once keep ``s`` from each other when their centres are at least ``2 R_l + s`` apart,
which is what the corridor rules' argument needs of every pair. Two initial circles are left out:
Assumption 1 spaces those only ``2 (R_l + r_uav)`` apart, and neither UAV has decided anything yet.
"""
from __future__ import annotations

import math

from companion.law.params import LawParams
from companion.law.types import Mode

_LOOPING = (Mode.INITIAL_LOITER, Mode.COLLISION_AVOIDANCE)


class NearestLoops:
    """An ``observe`` for :func:`sitl.kinematic.simulate`: the nearest two loiter circles flown in the
    same step, as a fraction of ``2 R_l + s``. A UAV still on its first circle (its initial loiter,
    or a collision-avoidance loop that goes on round it from its Leave Point) counts as initial."""

    def __init__(self, params: LawParams):
        self.need_m = 2.0 * params.r_l_m + params.safety_distance_m
        self.fraction = math.inf
        self.what: tuple = ()
        self._first: dict[int, tuple[float, float]] = {}

    def __call__(self, t_s: float, laws: list) -> None:
        flying = []
        for law in laws:
            m = law.m
            if m.mode not in _LOOPING:
                continue
            c = (m.loiter_cx, m.loiter_cy)
            first = self._first.setdefault(law.uav_id, c)
            flying.append((law.uav_id, c, c == first, m.mode.name))
        for a in range(len(flying)):
            ia, ca, init_a, mode_a = flying[a]
            for b in range(a + 1, len(flying)):
                ib, cb, init_b, mode_b = flying[b]
                if init_a and init_b:
                    continue
                f = math.hypot(ca[0] - cb[0], ca[1] - cb[1]) / self.need_m
                if f < self.fraction:
                    self.fraction = f
                    self.what = (round(t_s, 1), ia, mode_a + (" (initial circle)" if init_a else ""),
                                 ib, mode_b + (" (initial circle)" if init_b else ""))
