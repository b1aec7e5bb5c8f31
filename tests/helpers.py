"""Small builders shared by the law's tests."""
from companion.law.params import LawParams
from sitl.generate import PAPER_AIRFRAME, PAPER_CIRCLE  # noqa: F401  (the paper's numbers, one copy)


#: the paper's ideal kinematics: loiters planned at omega_max (the product's default keeps 20 % in reserve)
PAPER_COORDINATION = {"clearance_c": 2.0, "nominal_turn_fraction": 1.0}


def paper_params(**coordination) -> LawParams:
    return LawParams.from_dicts(PAPER_AIRFRAME, PAPER_CIRCLE, {**PAPER_COORDINATION, **coordination})

import math

from companion.law import CoordinationLaw
from companion.law.types import Mode, OwnState, PeerState


def advance(x, y, th, v, w, dt):
    """Exact unicycle step (eq. 1) for constant (v, omega)."""
    if abs(w) > 1e-12:
        th2 = th + w * dt
        return x + v / w * (math.sin(th2) - math.sin(th)), y - v / w * (math.cos(th2) - math.cos(th)), th2
    return x + v * dt * math.cos(th), y + v * dt * math.sin(th), th


def fly(law: CoordinationLaw, x, y, th, dt, t_end, peers=lambda t: [], until=None, t0=0.0):
    """Fly one law alone (peers scripted); returns the list of (t, x, y, th, command)."""
    out = []
    t = t0
    while t <= t_end:
        c = law.update(OwnState(x, y, th, 10.0), peers(t), t)
        out.append((t, x, y, th, c))
        if until is not None and until(c):
            break
        x, y, th = advance(x, y, th, c.v_mps, c.omega_radps, dt)
        t += dt
    return out


def peer(uid, x, y, mode=Mode.CRUISE, theta=None, anchor=None, slot=float("nan")):
    """A peer as its message would carry it; anchor defaults to its position."""
    th = math.atan2(-y, -x) if theta is None else theta
    ax, ay = (x, y) if anchor is None else anchor
    return PeerState(uid, x, y, th, mode, ax, ay, slot)


def wait_until(pred, timeout_s=5.0):
    """Real-time wait for UDP delivery (not a speed assertion: generous bound, early exit)."""
    import time
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.005)
    return pred()


def loiters_gap_m(starts, p) -> float:
    """The smallest distance between two initial loiter circles. The paper's Assumption 1 (squares of
    edge 2 (R_l + r_uav)) keeps them only 2 r_uav apart, so two UAVs loitering side by side may come
    within the safety distance before the law has decided anything (seed 457275, N = 4 at s = 30 m:
    circles 26 m apart, 29.4 m between the UAVs at t = 22.5 s); the separation claim is for starts
    whose loiters are at least s apart."""
    from companion.law.geometry import right_loiter_centre
    c = [right_loiter_centre(u.x_m, u.y_m, u.theta_rad, p.r_l_m) for u in starts]
    return min((math.dist(a, b) - 2.0 * p.r_l_m for i, a in enumerate(c) for b in c[i + 1:]), default=math.inf)
