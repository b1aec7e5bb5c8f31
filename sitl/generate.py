"""Scenario generators: random starts that satisfy the paper's Assumption 1, and rings of starts."""
from __future__ import annotations

import math
import random

from companion.law.geometry import assumption1_square, squares_overlap
from companion.law.params import LawParams
from companion.scenario import Scenario, SimSettings, UavStart


#: the paper's airframe and circle: the rings of ``tools/nmax.py`` and ``tools/loops.py`` and the campaign's N_max
PAPER_AIRFRAME = {"v_c_mps": 10.0, "v_min_mps": 8.0, "v_max_mps": 12.0, "omega_max_radps": 0.1, "r_uav_m": 1.5}
PAPER_CIRCLE = {"radius_m": 1000.0}


def ring_params(coordination: dict) -> LawParams:
    """The paper's airframe on its 1 km circle, with these coordination settings (``clearance_c``, ...)."""
    return LawParams.from_dicts(PAPER_AIRFRAME, PAPER_CIRCLE, coordination)


def satisfies_assumption1(starts: list[UavStart], params: LawParams) -> bool:
    """No two Assumption-1 squares (edge 2 (R_l + r_uav), about each initial loiter circle) overlap."""
    half = params.r_l_m + params.airframe.r_uav_m
    sq = [assumption1_square(u.x_m, u.y_m, u.theta_rad, params.r_l_m) for u in starts]
    for a in range(len(sq)):
        for b in range(a + 1, len(sq)):
            if squares_overlap(sq[a][0], sq[a][1], sq[b][0], sq[b][1], half):
                return False
    return True


def random_starts(n: int, params: LawParams, seed: int, r_min_m: float | None = None,
                  r_max_m: float | None = None, max_tries: int = 20000) -> list[UavStart]:
    """``n`` random poses whose initial loiter circles lie in the annulus and satisfy Assumption 1.

    The default inner radius keeps every initial loiter clear of the circle by the safety distance
    plus 50 m (a valid start: out of the circle, a Leave Point beyond the Decision Point).
    """
    rng = random.Random(seed)
    r_o, r_l = params.circle.radius_m, params.r_l_m
    lo = r_min_m if r_min_m is not None else r_o + r_l + params.safety_distance_m + 50.0
    hi = r_max_m if r_max_m is not None else max(lo + 1500.0, r_o * 3.5)
    starts: list[UavStart] = []
    tries = 0
    while len(starts) < n:
        tries += 1
        if tries > max_tries:
            raise ValueError(f"could not place {n} UAVs in the annulus {lo:.0f}-{hi:.0f} m")
        r = math.sqrt(rng.uniform(lo * lo, hi * hi))
        a = rng.uniform(-math.pi, math.pi)
        th = rng.uniform(-math.pi, math.pi)
        cx, cy = r * math.cos(a), r * math.sin(a)          # the loiter centre
        x, y = cx - r_l * math.sin(th), cy + r_l * math.cos(th)
        cand = UavStart(len(starts) + 1, x, y, th)
        if satisfies_assumption1(starts + [cand], params):
            starts.append(cand)
    return starts


def ring_starts(n: int, params: LawParams, radius_m: float | None = None) -> list[UavStart]:
    """``n`` UAVs evenly on a ring about the centre, each heading straight in (its loiter centre on
    the ring's right). The ring grows with ``n`` so Assumption 1 holds."""
    half = params.r_l_m + params.airframe.r_uav_m
    need = n * 2.0 * math.sqrt(2.0) * half * 1.05 / (2 * math.pi)
    r = max(radius_m or 3.0 * params.circle.radius_m, need, params.circle.radius_m + 3 * params.r_l_m)
    out = []
    for k in range(n):
        a = 2 * math.pi * k / n
        out.append(UavStart(k + 1, r * math.cos(a), r * math.sin(a), a + math.pi))
    return out


def perturbed_ring_starts(n: int, params: LawParams, seed: int, radial_frac: float = 0.5,
                          heading_rad: float = 0.5, max_tries: int = 2000) -> list[UavStart]:
    """:func:`ring_starts` with each UAV pushed out by up to ``radial_frac`` of the ring radius and its
    heading turned by up to ``heading_rad`` either way (seeded): the UAVs reach the circle at
    staggered times, so the clearance rule decides (on the plain ring they all arrive at once).
    Pushing out never brings two starts closer; a draw that breaks Assumption 1 is drawn again."""
    rng = random.Random(seed)
    base = ring_starts(n, params)
    out: list[UavStart] = []
    for u in base:
        for _ in range(max_tries):
            k = 1.0 + rng.uniform(0.0, radial_frac)
            cand = UavStart(u.id, u.x_m * k, u.y_m * k, u.theta_rad + rng.uniform(-heading_rad, heading_rad))
            if satisfies_assumption1(out + [cand], params):
                out.append(cand)
                break
        else:
            raise ValueError(f"could not perturb UAV {u.id} of a ring of {n} within Assumption 1")
    return out


def make_scenario(name: str, params: LawParams, starts: list[UavStart], dt_s: float = 0.05,
                  t_max_s: float = 4000.0, settle_s: float | None = 60.0) -> Scenario:
    return Scenario(name, params, tuple(starts), SimSettings(dt_s=dt_s, t_max_s=t_max_s, settle_s=settle_s))


def ring_scenario(n: int, params: LawParams, seed: int | None = None, t_max_s: float = 8000.0) -> Scenario:
    """The N_max ring of ``tools/nmax.py``: ``n`` starts on the plain ring, or on the perturbed ring of
    ``seed``; step 0.1 s, nothing flown after the last join."""
    starts = ring_starts(n, params) if seed is None else perturbed_ring_starts(n, params, seed)
    return make_scenario(f"ring-{n}", params, starts, dt_s=0.1, t_max_s=t_max_s, settle_s=0.0)
