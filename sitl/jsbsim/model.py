"""One JSBSim airframe plus the Python inner loops that stand in for ArduPlane's.

The loops (run every ``loop_div`` physics steps):

- **roll hold:** commanded bank -> aileron, PD on bank error with roll-rate damping and a small
  integrator, gains scaled by dynamic pressure.
- **turn coordination:** rudder = yaw-rate error against the coordinated rate ``g sin(phi) / V``
  minus a sideslip term.
- **TECS-like speed and height:** height error -> climb-rate demand -> flight-path demand ->
  pitch demand (plus filtered alpha and an integrator) -> elevator (PD on pitch, rate damping);
  airspeed PI plus climb feed-forward -> throttle.

Start: :meth:`AirframeModel.settle` flies the aircraft wings level at the requested speed and
height for a few seconds of hidden sim time, then puts it back at the start pose keeping the
settled attitude, body rates, speed and engine state, so the MAVLink face opens on an aircraft
already in steady level flight.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from importlib import resources

os.environ.setdefault("JSBSIM_DEBUG", "0")
import jsbsim  # noqa: E402

from companion.geo import wrap_pi  # noqa: E402

FT = 0.3048
G = 9.80665
AIRCRAFT = "orbit_trainer"


def data_root() -> str:
    """The folder holding ``aircraft/ engine/ systems/`` for JSBSim (package data)."""
    return str(resources.files("sitl.jsbsim").joinpath("data"))


@dataclass
class TrueState:
    """The aircraft's true state (SI, NED velocities, yaw clockwise from North)."""

    t_s: float
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    vn_mps: float
    ve_mps: float
    vd_mps: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    p_radps: float
    q_radps: float
    r_radps: float
    airspeed_mps: float
    throttle: float

    @property
    def groundspeed_mps(self) -> float:
        return math.hypot(self.vn_mps, self.ve_mps)

    @property
    def course_rad(self) -> float:
        """Ground course, clockwise from North (wrapped to -pi..pi)."""
        return math.atan2(self.ve_mps, self.vn_mps)


@dataclass
class Gains:
    roll_kp: float = 1.4        # aileron per rad of bank error (at the reference speed)
    roll_kd: float = 0.12       # aileron per rad/s of roll rate
    roll_ki: float = 0.3
    yaw_kr: float = 0.3         # rudder per rad/s of yaw-rate error (damper)
    yaw_kbeta: float = 3.0      # rudder per rad of sideslip
    yaw_ki: float = 3.0         # rudder per rad*s of integrated sideslip
    pitch_kp: float = 2.0       # elevator per rad of pitch error
    pitch_kq: float = 0.25      # elevator per rad/s of pitch rate
    pitch_ki: float = 1.0
    h_k: float = 0.35           # climb demand per metre of height error (1/s)
    climb_ki: float = 0.15      # pitch per metre of integrated climb-rate error
    climb_max_mps: float = 3.0
    sink_max_mps: float = 3.0
    thr_kp: float = 0.10        # throttle per m/s of airspeed error
    thr_ki: float = 0.05
    thr_climb: float = 0.06     # throttle per m/s of climb demand
    thr_trim: float = 0.30
    v_ref_mps: float = 17.0


class AirframeModel:
    """A JSBSim aircraft with inner loops. Commands: bank, airspeed, altitude (AMSL)."""

    def __init__(self, lat_deg: float, lon_deg: float, alt_amsl_m: float, yaw_rad: float, airspeed_mps: float,
                 wind_ne_mps: tuple[float, float] = (0.0, 0.0), turbulence: float = 0.0, seed: int = 1,
                 physics_hz: float = 120.0, loop_div: int = 3, gains: Gains | None = None):
        self.g = gains or Gains()
        self.dt = 1.0 / physics_hz
        self.loop_div = max(1, int(loop_div))
        self.loop_dt = self.dt * self.loop_div
        f = jsbsim.FGFDMExec(data_root())
        f.set_debug_level(0)
        if not f.load_model(AIRCRAFT):
            raise RuntimeError(f"JSBSim could not load the {AIRCRAFT} model from {data_root()}")
        f.set_dt(self.dt)
        self.f = f
        self._wind = (turbulence, seed, wind_ne_mps)
        self._set_ic(lat_deg, lon_deg, alt_amsl_m, yaw_rad, airspeed_mps)
        f.run_ic()
        self._set_wind(*self._wind)   # run_ic() clears the wind: set it after
        f["propulsion/set-running"] = -1
        # commands
        self.bank_cmd_rad = 0.0
        self.airspeed_cmd_mps = airspeed_mps
        self.alt_cmd_m = alt_amsl_m
        #: course rate the airframe achieves / the coordinated rate of the commanded bank (SIM_TURN_EFF):
        #: the roll loop holds the bank phi with tan(phi) = F tan(phi_cmd), so g tan(phi) / V = F x the
        #: coordinated rate of the command (an under-turning airframe / roll loop, as ArduPilot's own
        #: ``plane`` model turns ~25 % less than commanded)
        self.turn_efficiency = 1.0
        self.climb_max_mps = self.g.climb_max_mps
        self.sink_max_mps = self.g.sink_max_mps
        # loop states
        self._roll_i = 0.0
        self._yaw_i = 0.0
        self._pitch_i = 0.0
        self._climb_i = 0.0
        self._thr_i = 0.0
        self._alpha_f = 0.03
        self._throttle = 0.0
        self._steps = 0
        self.t_s = 0.0          # sim time since boot (hidden settle excluded)
        self.healthy = True
        self._yaw_hold: float | None = None

    # ------------------------------------------------------------------ setup
    def _set_wind(self, turbulence: float, seed: int, wind_ne_mps: tuple[float, float]) -> None:
        f = self.f
        f["atmosphere/wind-north-fps"] = wind_ne_mps[0] / FT
        f["atmosphere/wind-east-fps"] = wind_ne_mps[1] / FT
        if turbulence > 0.0:
            f["atmosphere/randomseed"] = int(seed)
            f["atmosphere/turb-type"] = 3
            w20 = max(math.hypot(*wind_ne_mps), 5.0)
            f["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = w20 / FT
            f["atmosphere/turbulence/milspec/severity"] = float(turbulence)

    def _set_ic(self, lat_deg: float, lon_deg: float, alt_amsl_m: float, yaw_rad: float, airspeed_mps: float) -> None:
        f = self.f
        f["ic/lat-geod-deg"] = lat_deg
        f["ic/long-gc-deg"] = lon_deg
        f["ic/h-sl-ft"] = alt_amsl_m / FT
        f["ic/psi-true-deg"] = math.degrees(yaw_rad) % 360.0
        f["ic/vt-fps"] = airspeed_mps / FT
        f["ic/gamma-deg"] = 0.0

    def settle(self, seconds: float = 10.0) -> None:
        """Fly level for ``seconds`` of hidden sim time, then reset to the start pose, keeping the settled state."""
        f = self.f
        lat0, lon0 = f["ic/lat-geod-deg"], f["ic/long-gc-deg"]
        h0_ft, psi0_deg = f["ic/h-sl-ft"], f["ic/psi-true-deg"]
        self._yaw_hold = math.radians(psi0_deg)
        # settled in the mean wind only: the reset below restores the body velocities against the wind of
        # that instant, and a turbulent one (4 m/s at severity 3) left the aircraft near the stall, where
        # it diverged within 0.1 s (fault campaign, gust seed 12); the turbulence starts at the reset
        _, seed, wind_ne = self._wind
        self._set_wind(0.0, seed, wind_ne)
        f["atmosphere/turb-type"] = 0
        n = int(round(seconds / self.dt))
        self.step(n)
        self._yaw_hold = None
        state = {k: f[k] for k in ("attitude/phi-rad", "attitude/theta-rad", "velocities/u-fps", "velocities/v-fps",
                                     "velocities/w-fps", "velocities/p-rad_sec", "velocities/q-rad_sec",
                                     "velocities/r-rad_sec")}
        f["ic/lat-geod-deg"] = lat0
        f["ic/long-gc-deg"] = lon0
        f["ic/h-sl-ft"] = h0_ft
        f["ic/psi-true-deg"] = psi0_deg
        f["ic/phi-rad"] = state["attitude/phi-rad"]
        f["ic/theta-rad"] = state["attitude/theta-rad"]
        f["ic/u-fps"] = state["velocities/u-fps"]
        f["ic/v-fps"] = state["velocities/v-fps"]
        f["ic/w-fps"] = state["velocities/w-fps"]
        f["ic/p-rad_sec"] = state["velocities/p-rad_sec"]
        f["ic/q-rad_sec"] = state["velocities/q-rad_sec"]
        f["ic/r-rad_sec"] = state["velocities/r-rad_sec"]
        f.run_ic()
        self._set_wind(*self._wind)
        self._steps = 0
        self.t_s = 0.0
        self.healthy = self._finite()

    # ------------------------------------------------------------------ state
    def _finite(self) -> bool:
        f = self.f
        return all(math.isfinite(f[k]) for k in ("position/h-sl-meters", "velocities/vt-fps", "attitude/phi-rad"))

    def state(self) -> TrueState:
        f = self.f
        return TrueState(
            t_s=self.t_s,
            lat_deg=f["position/lat-geod-deg"], lon_deg=f["position/long-gc-deg"],
            alt_amsl_m=f["position/h-sl-meters"],
            vn_mps=f["velocities/v-north-fps"] * FT, ve_mps=f["velocities/v-east-fps"] * FT,
            vd_mps=f["velocities/v-down-fps"] * FT,
            roll_rad=f["attitude/phi-rad"], pitch_rad=f["attitude/theta-rad"], yaw_rad=wrap_pi(f["attitude/psi-rad"]),
            p_radps=f["velocities/p-rad_sec"], q_radps=f["velocities/q-rad_sec"], r_radps=f["velocities/r-rad_sec"],
            airspeed_mps=f["velocities/vt-fps"] * FT, throttle=self._throttle)

    # ------------------------------------------------------------------ loops
    def _loops(self) -> None:
        f = self.f
        g = self.g
        dt = self.loop_dt
        v = max(f["velocities/vt-fps"] * FT, 5.0)
        phi = f["attitude/phi-rad"]
        theta = f["attitude/theta-rad"]
        p = f["velocities/p-rad_sec"]
        q = f["velocities/q-rad_sec"]
        r = f["velocities/r-rad_sec"]
        beta = f["aero/beta-rad"]
        alpha = f["aero/alpha-rad"]
        h = f["position/h-sl-meters"]
        hdot = -f["velocities/v-down-fps"] * FT
        scale = (g.v_ref_mps / v) ** 2
        scale = 4.0 if scale > 4.0 else scale

        bank_c = self.bank_cmd_rad
        if self.turn_efficiency != 1.0:
            bank_c = math.atan(self.turn_efficiency * math.tan(max(-1.5, min(1.5, bank_c))))
        if self._yaw_hold is not None:  # start settle: hold the start heading
            err = wrap_pi(self._yaw_hold - f["attitude/psi-rad"])
            bank_c = max(-0.3, min(0.3, 1.0 * err))

        # roll hold
        e_phi = bank_c - phi
        if abs(e_phi) < 0.1:            # integrate near the target only: no wind-up overshoot on a big step
            self._roll_i = max(-0.2, min(0.2, self._roll_i + g.roll_ki * e_phi * dt))
        ail = scale * (g.roll_kp * e_phi - g.roll_kd * p) + self._roll_i
        # turn coordination: positive rudder yaws left
        r_c = G * math.sin(phi) * math.cos(theta) / v
        self._yaw_i = max(-0.3, min(0.3, self._yaw_i - g.yaw_ki * beta * dt))
        rud = scale * (g.yaw_kr * (r - r_c) - g.yaw_kbeta * beta) + self._yaw_i

        # height -> climb rate -> flight path -> pitch -> elevator
        hdot_c = g.h_k * (self.alt_cmd_m - h)
        hdot_c = max(-self.sink_max_mps, min(self.climb_max_mps, hdot_c))
        self._climb_i = max(-0.15, min(0.15, self._climb_i + g.climb_ki * (hdot_c - hdot) / v * dt * 10.0))
        gamma_c = math.asin(max(-0.5, min(0.5, hdot_c / v)))
        self._alpha_f += (alpha - self._alpha_f) * min(1.0, dt / 1.0)
        cphi = max(math.cos(phi), 0.5)
        theta_c = gamma_c + self._alpha_f * cphi + self._climb_i + 0.08 * (hdot_c - hdot) / v * 10.0
        theta_c = max(-0.35, min(0.40, theta_c))
        e_th = theta_c - theta
        # pitch-rate demand in a turn: q = g/V sin(phi) tan(phi)
        q_c = G / v * math.sin(phi) * math.tan(max(-1.2, min(1.2, phi)))
        self._pitch_i = max(-0.4, min(0.4, self._pitch_i + g.pitch_ki * e_th * dt * scale))
        elev = -(scale * (g.pitch_kp * e_th - g.pitch_kq * (q - q_c)) + self._pitch_i)

        # airspeed -> throttle (with climb feed-forward)
        e_v = self.airspeed_cmd_mps - v
        self._thr_i = max(-0.4, min(0.6, self._thr_i + g.thr_ki * e_v * dt))
        thr = g.thr_trim + g.thr_kp * e_v + self._thr_i + g.thr_climb * hdot_c
        thr = 0.0 if thr < 0.0 else (1.0 if thr > 1.0 else thr)
        # the first half second after boot: ramp the motor (tiny prop inertia)
        if self._steps < 60 and self._yaw_hold is not None:
            thr = min(thr, self._steps / 60.0)
        self._throttle = thr

        f["fcs/aileron-cmd-norm"] = max(-1.0, min(1.0, ail))
        f["fcs/rudder-cmd-norm"] = max(-1.0, min(1.0, rud))
        f["fcs/elevator-cmd-norm"] = max(-1.0, min(1.0, elev))
        f["fcs/throttle-cmd-norm"] = thr

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps (loops run every ``loop_div`` steps)."""
        f = self.f
        div = self.loop_div
        for _ in range(n):
            if self._steps % div == 0:
                self._loops()
            f.run()
            self._steps += 1
        self.t_s = self._steps * self.dt
        if not self._finite():
            self.healthy = False
