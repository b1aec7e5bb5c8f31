"""The turn flown by a real airframe: an airframe that turns less than the coordinated rate for its
bank (ArduPilot's `plane` model: ~75 %) still flies the law's circles, because the law plans at a
nominal rate below omega_max and closes the loop on the ground circle, and the companion learns the
airframe's bank->turn efficiency. The plant: bank follows the command through a first-order lag and
turns the course at eta * g tan(bank) / v."""
import math

import pytest

from companion.law import CoordinationLaw
from companion.law.params import LawParams
from companion.autopilot.setpoints import G_MPS2, TurnEfficiency, clamp_bank
from companion.law.types import Mode, OwnState

AIRFRAME = {"v_c_mps": 20.0, "v_min_mps": 16.0, "v_max_mps": 24.0, "omega_max_radps": 0.1, "r_uav_m": 3.0}
CIRCLE = {"center_m": [0.0, 0.0], "radius_m": 1200.0}
ROLL_LIMIT = math.radians(45.0)


class Plant:
    def __init__(self, x, y, th, v, eta, roll_tau_s=0.4):
        self.x, self.y, self.th, self.v, self.eta, self.tau, self.roll = x, y, th, v, eta, roll_tau_s, 0.0

    def step(self, roll_cmd, dt):
        self.roll += (roll_cmd - self.roll) * (1.0 - math.exp(-dt / self.tau))
        w = -self.eta * G_MPS2 * math.tan(self.roll) / self.v
        self.th += w * dt
        self.x += self.v * math.cos(self.th) * dt
        self.y += self.v * math.sin(self.th) * dt


def fly(eta, learn=True, t_end=400.0, start=(3000.0, 800.0, math.radians(170.0)), coordination=None):
    p = LawParams.from_dicts(AIRFRAME, CIRCLE, coordination or {})
    law = CoordinationLaw(1, p)
    plant = Plant(*start, AIRFRAME["v_c_mps"], eta)
    turn = TurnEfficiency()
    rows, phi, t, dt, tick = [], 0.0, 0.0, 0.02, 0.1
    next_tick = 0.0
    while t < t_end:
        if t >= next_tick - 1e-9:
            next_tick += tick
            cmd = law.update(OwnState(plant.x, plant.y, plant.th, plant.v), [], t)
            if learn:
                turn.update(t, plant.th, plant.v)
            phi = clamp_bank(turn.bank(plant.v, cmd.omega_radps), ROLL_LIMIT)
            turn.commanded(phi)
            rows.append((t, plant.x, plant.y, cmd.mode, law.m.loiter_cx, law.m.loiter_cy))
        plant.step(phi, dt)
        t += dt
    return p, rows, turn


def loiter_radii(rows, mode):
    """Distance to the loiter centre over the loiter, after its first 10 s (roll-in)."""
    seg = [r for r in rows if r[3] is mode]
    t0 = seg[0][0]
    return [math.hypot(x - cx, y - cy) for t, x, y, _, cx, cy in seg if t > t0 + 10.0]


def test_that_the_efficiency_estimate_converges_to_what_the_airframe_turns():
    plant = Plant(0.0, 0.0, 0.0, 20.0, eta=0.75)
    turn = TurnEfficiency()
    t, rates = 0.0, []
    for _ in range(400):                         # 40 s at 10 Hz, a steady right turn at 0.08 rad/s
        turn.update(t, plant.th, plant.v)
        phi = turn.bank(plant.v, -0.08)
        turn.commanded(phi)
        th0 = plant.th
        for _ in range(5):
            plant.step(phi, 0.02)
        rates.append((plant.th - th0) / 0.1)
        t += 0.1
    assert turn.eta == pytest.approx(0.75, rel=0.03)
    assert sum(rates[-50:]) / 50 == pytest.approx(-0.08, rel=0.03)


def test_that_loiters_and_the_arrival_hold_on_an_airframe_turning_75_percent():
    p, rows, turn = fly(eta=0.75)
    assert turn.eta == pytest.approx(0.75, rel=0.05)
    r = loiter_radii(rows, Mode.INITIAL_LOITER)
    assert max(abs(x - p.r_l_m) for x in r) <= 0.10 * p.r_l_m
    arrival = next(row for row in rows if row[3] is Mode.ON_CIRCLE)
    assert abs(math.hypot(arrival[1], arrival[2]) - p.circle.radius_m) <= 0.1 * p.r_l_m
    on = [math.hypot(x, y) - p.circle.radius_m for t, x, y, m, *_ in rows if m is Mode.ON_CIRCLE and t > arrival[0] + 30]
    assert len(on) > 100 and math.sqrt(sum(e * e for e in on) / len(on)) <= 3.0


def test_that_without_the_learnt_efficiency_the_same_airframe_flies_loiters_too_big():
    # the check above can fail: flown open loop on the bank (eta assumed 1), the loiter is too big
    p, rows, _ = fly(eta=0.75, learn=False, t_end=120.0)
    r = loiter_radii(rows, Mode.INITIAL_LOITER)
    assert max(r) > 1.10 * p.r_l_m


def test_that_the_reserve_alone_holds_a_mildly_under_turning_airframe():
    # 10 % under-turn, nothing learnt: the authority between omega_nom and omega_max closes the loop
    p, rows, _ = fly(eta=0.9, learn=False, t_end=120.0)
    r = loiter_radii(rows, Mode.INITIAL_LOITER)
    assert max(abs(x - p.r_l_m) for x in r) <= 0.10 * p.r_l_m
