"""From the law's ``(v, omega)`` to ArduPlane GUIDED setpoints: pure functions, SI units.

- Turn: the law's ``omega`` is the rate of the **ground course** (its ``theta`` is the course from
  GLOBAL_POSITION_INT vx/vy). A coordinated turn at bank ``phi`` turns the course at
  ``chi' = g tan(phi) cos(chi - psi) / V_g`` (Beard & McLain, Small Unmanned Aircraft, ch. 9; crab angle ``chi - psi``),
  so the bank is ``phi = atan(V_g omega / (g cos(chi - psi)))``, ground speed ``V_g``. Right bank
  is positive (aviation), and a right turn is ``omega < 0`` (math angle): hence the minus sign.
- It is streamed as SET_ATTITUDE_TARGET with :data:`ATTITUDE_TYPE_MASK` (198: ArduPlane takes only
  the roll of ``q``), ``q`` = roll-only quaternion.
"""
from __future__ import annotations

import math

G_MPS2 = 9.80665
#: ignore attitude-as-a-whole (128), throttle (64), pitch rate (4), yaw rate (2): roll of q only
ATTITUDE_TYPE_MASK = 198
#: the crab factor is not allowed below this (a > 60 deg crab is not a flight we can do)
_MIN_COS_CRAB = 0.5


def bank_for_course_rate(ground_speed_mps: float, omega_radps: float, crab_rad: float = 0.0) -> float:
    """Bank (rad, right wing down positive) that turns the ground course at ``omega_radps``
    (math-positive = left) at ``ground_speed_mps``; ``crab_rad`` = course minus heading."""
    c = max(math.cos(crab_rad), _MIN_COS_CRAB) if math.isfinite(crab_rad) else 1.0
    v = max(ground_speed_mps, 0.0) if math.isfinite(ground_speed_mps) else 0.0
    w = omega_radps if math.isfinite(omega_radps) else 0.0
    return -math.atan(v * w / (G_MPS2 * c))


def clamp_bank(phi_rad: float, limit_rad: float) -> float:
    if not math.isfinite(phi_rad):
        return 0.0
    return max(-limit_rad, min(limit_rad, phi_rad))


def roll_quaternion(phi_rad: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a pure roll ``phi_rad`` (pitch 0, yaw 0)."""
    return (math.cos(phi_rad / 2.0), math.sin(phi_rad / 2.0), 0.0, 0.0)


def roll_of_quaternion(q) -> float:
    q0, q1, q2, q3 = q
    return math.atan2(2.0 * (q0 * q1 + q2 * q3), 1.0 - 2.0 * (q1 * q1 + q2 * q2))


def required_bank_rad(v_max_mps: float, omega_max_radps: float, wind_margin_mps: float = 0.0) -> float:
    """Bank that makes ``omega_max`` at ground speed ``v_max + wind_margin``."""
    return math.atan((v_max_mps + wind_margin_mps) * omega_max_radps / G_MPS2)


def right_loiter_centre(x_m: float, y_m: float, theta_rad: float, radius_m: float) -> tuple[float, float]:
    """Centre of the clockwise circle of ``radius_m`` tangent to the pose (the law's loiter)."""
    return x_m + radius_m * math.sin(theta_rad), y_m - radius_m * math.cos(theta_rad)


def course_and_speed(vn_mps: float, ve_mps: float) -> tuple[float, float]:
    """Ground course (math angle, rad CCW from East) and ground speed from North/East velocity."""
    return math.atan2(vn_mps, ve_mps), math.hypot(vn_mps, ve_mps)


class SpeedGate:
    """When to send MAV_CMD_GUIDED_CHANGE_SPEED: on a change above ``deadband_mps``, never streamed.

    ``due(v, t)`` -> the speed to send now, or None. ``sent`` is the last speed handed out;
    :meth:`refused` forgets it after ``retry_s`` so a refused or unanswered command is retried.
    Speeds are rounded to 0.1 m/s."""

    def __init__(self, deadband_mps: float, retry_s: float = 2.0):
        self.deadband_mps = deadband_mps
        self.retry_s = retry_s
        self.sent: float | None = None
        self._blocked_until = -math.inf

    def due(self, v_mps: float, t_s: float) -> float | None:
        if not math.isfinite(v_mps) or t_s < self._blocked_until:
            return None
        v = round(v_mps, 1)
        if self.sent is None or abs(v - self.sent) > self.deadband_mps:
            self.sent = v
            return v
        return None

    def refused(self, t_s: float) -> None:
        self.sent = None
        self._blocked_until = t_s + self.retry_s

    def reset(self) -> None:
        self.sent = None
        self._blocked_until = -math.inf


class Periodic:
    """A period on the caller's clock; ``due(t)`` is True once per period (first call: True)."""

    def __init__(self, period_s: float):
        self.period_s = period_s
        self.next_s = -math.inf

    def due(self, t_s: float) -> bool:
        if t_s >= self.next_s or t_s < self.next_s - 2 * self.period_s:  # clock went back: restart
            self.next_s = t_s + self.period_s
            return True
        return False

    def reset(self) -> None:
        self.next_s = -math.inf


class TurnEfficiency:
    """Closes the loop on the turn the airframe really flies.

    ``eta`` estimates (achieved ground-course rate) / (coordinated rate of the bank commanded), the
    end-to-end efficiency of "bank -> turn" on this airframe (ArduPilot's ``plane`` model: ~0.75;
    the project's JSBSim airframe: ~0.97). The bank for a course rate is then computed for
    ``omega / eta``, so the law's turn rate is flown, whatever the roll tracking and the sideslip.

    The expected roll is the commanded bank through a first-order lag (``roll_tau_s``: the
    autopilot's roll response); ``eta`` is updated only in steady turns (expected roll above
    ``min_bank_rad``, command and expected roll within ``steady_rad``), low-passed with
    ``tau_s`` and kept in ``[lo, hi]``. Pure: time and measurements are inputs.
    """

    def __init__(self, tau_s: float = 4.0, roll_tau_s: float = 0.5, lo: float = 0.5, hi: float = 1.3,
                 min_bank_rad: float = math.radians(5.0), steady_rad: float = math.radians(3.0)):
        self.tau_s, self.roll_tau_s, self.lo, self.hi = tau_s, roll_tau_s, lo, hi
        self.min_bank_rad, self.steady_rad = min_bank_rad, steady_rad
        self.eta = 1.0
        self.samples = 0
        self._t: float | None = None
        self._course = 0.0
        self._roll_exp = 0.0
        self._roll_cmd = 0.0

    def update(self, t_s: float, course_rad: float, ground_speed_mps: float, crab_rad: float = 0.0) -> float:
        """One measurement: the ground course at ``t_s``. Returns the estimate."""
        if not (math.isfinite(t_s) and math.isfinite(course_rad) and math.isfinite(ground_speed_mps)):
            return self.eta
        if self._t is None or not 0.0 < t_s - self._t <= 1.0:
            self._t, self._course = t_s, course_rad   # first sample, or a gap: start afresh
            return self.eta
        dt = t_s - self._t
        rate = math.remainder(course_rad - self._course, 2.0 * math.pi) / dt
        roll_prev = self._roll_exp
        self._roll_exp += (self._roll_cmd - self._roll_exp) * (1.0 - math.exp(-dt / self.roll_tau_s))
        roll = 0.5 * (roll_prev + self._roll_exp)
        self._t, self._course = t_s, course_rad
        c = max(math.cos(crab_rad), _MIN_COS_CRAB) if math.isfinite(crab_rad) else 1.0
        if (abs(roll) >= self.min_bank_rad and abs(self._roll_cmd - self._roll_exp) <= self.steady_rad
                and ground_speed_mps > 1.0):
            ideal = -G_MPS2 * math.tan(roll) * c / ground_speed_mps
            ratio = min(self.hi, max(self.lo, rate / ideal))
            self.eta += (ratio - self.eta) * (1.0 - math.exp(-dt / self.tau_s))
            self.samples += 1
        return self.eta

    def commanded(self, roll_rad: float) -> None:
        """The bank actually sent (after clamping): the expected roll follows it."""
        if math.isfinite(roll_rad):
            self._roll_cmd = roll_rad

    def bank(self, ground_speed_mps: float, omega_radps: float, crab_rad: float = 0.0) -> float:
        """Bank that flies ``omega_radps`` on this airframe (see :func:`bank_for_course_rate`)."""
        return bank_for_course_rate(ground_speed_mps, omega_radps / self.eta, crab_rad)
