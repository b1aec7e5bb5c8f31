"""The Dubins bound: each word reaches its goal, hand cases, and the arrival-angle search."""
import math
import random

import numpy as np
import pytest

from companion.law.params import LawParams
from sitl.bound import (WORDS, _to_circle, dubins_length, dubins_segments, shortest_to_circle, swarm_bound,
                        time_to_circle_s)
from sitl.generate import make_scenario, random_starts


def _fly(x, y, th, word, seg, rho):
    for c, s in zip(word, seg):
        if c == "S":
            x, y = x + rho * s * math.cos(th), y + rho * s * math.sin(th)
        else:
            k = 1.0 if c == "L" else -1.0
            th2 = th + k * s
            x += k * rho * (math.sin(th2) - math.sin(th))
            y -= k * rho * (math.cos(th2) - math.cos(th))
            th = th2
    return x, y, th


def test_every_word_that_exists_ends_on_the_goal_pose():
    rng = random.Random(3)
    seen = [0] * 6
    for _ in range(400):
        a = (rng.uniform(-500, 500), rng.uniform(-500, 500), rng.uniform(-4, 4))
        b = (rng.uniform(-500, 500), rng.uniform(-500, 500), rng.uniform(-4, 4))
        rho = rng.uniform(20, 200)
        seg = dubins_segments(*a, *b, rho)
        for k, w in enumerate(WORDS):
            if np.isfinite(seg[k]).all():
                seen[k] += 1
                x, y, th = _fly(*a, w, seg[k], rho)
                assert math.hypot(x - b[0], y - b[1]) < 1e-6
                assert abs(math.remainder(th - b[2], 2 * math.pi)) < 1e-9
                assert (seg[k] >= 0).all()
    assert all(n > 20 for n in seen)   # every word was exercised


def test_straight_ahead_and_a_reversal_between_poses():
    assert dubins_length(0, 0, 0.0, 500, 0, 0.0, 100.0) == pytest.approx(500.0)
    # turning back to the start point, heading reversed: a half circle each way is shortest (2 rho apart: pi rho)
    assert dubins_length(0, 0, 0.0, 0, 200.0, math.pi, 100.0) == pytest.approx(math.pi * 100.0)


@pytest.mark.parametrize("a", [0.0, 1.0, -2.5, 3.0])
def test_a_uav_on_the_circle_tangent_counter_clockwise_needs_no_time(a):
    r = 1000.0
    assert time_to_circle_s(r * math.cos(a), r * math.sin(a), a + math.pi / 2, r, 12.0, 0.1) == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("d", [20.0, 300.0, 700.0])
def test_a_uav_on_the_tangent_line_flying_to_the_tangent_point(d):
    """Straight on along the tangent takes d / v_max; the circle bends toward the UAV's left, so
    an S-turn onto an earlier point of the circle may be shorter, never shorter than the gap."""
    r, v, w = 1000.0, 12.0, 0.1
    t = time_to_circle_s(r, -d, math.pi / 2, r, v, w)
    assert t <= d / v + 1e-9
    assert t >= (math.hypot(r, d) - r) / v


def test_a_uav_on_a_radial_line_heading_inward_turns_right_onto_the_circle():
    """Straight in to where a right turn of radius rho meets the circle tangentially, then that
    turn: (d - sqrt(R^2 + 2 R rho)) + rho acos(rho / (R + rho)), the law's own final approach."""
    r, v, w = 1000.0, 12.0, 0.1
    rho = v / w
    for d in (1500.0, 3000.0, 8000.0):
        for phi in (0.0, 2.0, -1.0):
            exact = (d - math.sqrt(r * r + 2 * r * rho)) + rho * math.acos(rho / (r + rho))
            t = time_to_circle_s(d * math.cos(phi), d * math.sin(phi), phi + math.pi, r, v, w)
            assert t == pytest.approx(exact / v, rel=1e-9)


def test_a_uav_heading_outward_must_first_turn_round():
    r, v, w = 1000.0, 12.0, 0.1
    t = time_to_circle_s(3000.0, 0.0, 0.0, r, v, w)
    assert t > math.pi / 2 / w        # at least a quarter turn before it can head for the circle
    assert t > (3000.0 - r) / v


def test_the_search_finds_the_minimum_of_a_fine_brute_force():
    rng = random.Random(11)
    a = np.linspace(-math.pi, math.pi, 200000, endpoint=False)
    for _ in range(25):
        x, y, th = rng.uniform(-4000, 4000), rng.uniform(-4000, 4000), rng.uniform(-3, 3)
        r, rho = rng.uniform(300, 2500), rng.uniform(30, 500)
        brute = float(np.min(_to_circle(x, y, th, r, rho, a)))
        got, ang = shortest_to_circle(x, y, th, r, rho)
        # never worse than the brute force; better only within what its grid can miss at a sharp minimum
        assert brute - 2 * (r + rho) * (2 * math.pi / len(a)) <= got <= brute + 1e-6
        assert float(_to_circle(x, y, th, r, rho, ang)) == pytest.approx(got, abs=1e-6)


def test_the_swarm_bound_is_its_slowest_uav():
    p = LawParams.from_dicts({"v_c_mps": 10.0, "v_min_mps": 8.0, "v_max_mps": 12.0, "omega_max_radps": 0.1,
                              "r_uav_m": 1.5}, {"radius_m": 1000.0})
    sc = make_scenario("b", p, random_starts(5, p, seed=4))
    b = swarm_bound(sc)
    assert len(b.per_uav_s) == 5 and b.swarm_s == max(b.per_uav_s)
    assert b.slowest_id == sc.uavs[b.per_uav_s.index(b.swarm_s)].id
    assert all(t > 0 for t in b.per_uav_s)
