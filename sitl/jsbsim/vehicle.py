"""One simulated aircraft of the JSBSim SITL: its airframe model, the imitation autopilot, its
battery and the truth it reports; plus the wind and mode specs the server is built from."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from companion.geo import enu_from_geodetic, geodetic_from_enu, theta_to_yaw, wrap_pi, yaw_to_theta

from .autopilot import MODES, MODE_NAMES, Autopilot, NavState, PARAM_SPECS
from .mavlink_face import MavlinkFace
from .model import AirframeModel, TrueState


class SitlError(RuntimeError):
    """A start-up problem the user can fix (message: one line naming the field and the fix)."""


@dataclass(frozen=True)
class WindSpec:
    speed_mps: float = 0.0
    from_deg: float = 0.0       # where it blows FROM, degrees clockwise from North
    turbulence: float = 0.0     # Dryden severity 0..7
    seed: int = 1

    def ne_mps(self) -> tuple[float, float]:
        """Velocity of the air mass (where it blows TO), North and East components."""
        a = math.radians(self.from_deg)
        return -self.speed_mps * math.cos(a), -self.speed_mps * math.sin(a)


@dataclass(frozen=True)
class Truth:
    """An aircraft's true state, in the law's frame where it says so."""

    t_s: float
    uav_id: int
    sysid: int
    x_m: float              # East of the circle's centre
    y_m: float              # North of the circle's centre
    e_m: float              # East of the origin
    n_m: float              # North of the origin
    alt_rel_m: float        # above the origin / home
    theta_rad: float        # ground course, CCW from East
    v_mps: float            # ground speed
    omega_radps: float      # course rate, CCW positive
    airspeed_mps: float
    roll_rad: float
    yaw_rad: float          # heading, clockwise from North
    mode: str
    guided_overridden: bool
    companion_state: str
    healthy: bool


class Battery:
    """A 4S pack: current from throttle, voltage sagging with use."""

    def __init__(self, capacity_mah: float):
        self.capacity_mah = capacity_mah
        self.used_mah = 0.0
        self.current_a = 0.0

    def update(self, throttle: float, dt_s: float, capacity_mah: float) -> None:
        self.capacity_mah = capacity_mah
        self.current_a = 0.5 + 30.0 * max(0.0, throttle) ** 1.5
        self.used_mah += self.current_a * dt_s / 3.6

    @property
    def remaining_pct(self) -> float:
        if self.capacity_mah <= 0:
            return 100.0
        return max(0.0, 100.0 * (1.0 - self.used_mah / self.capacity_mah))

    @property
    def voltage_v(self) -> float:
        frac = self.remaining_pct / 100.0
        return 4 * (3.5 + 0.7 * frac) - 0.01 * self.current_a


class Vehicle:
    """One aircraft: JSBSim model + autopilot + MAVLink face."""

    def __init__(self, index: int, uav: Any, scenario: Any, sysid: int, params: Mapping[str, float],
                 mode: int, wind: WindSpec, physics_hz: float, loop_div: int, settle_s: float,
                 parked: bool = False):
        self.index = index
        self.uav_id = uav.id
        self.sysid = sysid
        self.origin = scenario.origin
        self.home_amsl_m = scenario.origin.alt_m
        self.center = scenario.params.circle.center_m
        alt_rel = uav.alt_m if uav.alt_m is not None else scenario.mission_alt_m
        lat, lon, alt = geodetic_from_enu(uav.x_m, uav.y_m, alt_rel, self.origin)
        p = {k: s.default for k, s in PARAM_SPECS.items()}
        p.update(params)
        v_c = scenario.params.airframe.v_c_mps
        v0 = v_c if p["AIRSPEED_MIN"] <= v_c <= p["AIRSPEED_MAX"] else p["AIRSPEED_CRUISE"]
        self.model = AirframeModel(lat, lon, alt, theta_to_yaw(uav.theta_rad), v0, wind.ne_mps(), wind.turbulence,
                                   wind.seed * 1000 + index, physics_hz=physics_hz, loop_div=loop_div)
        self.model.airspeed_cmd_mps = v0
        self.model.alt_cmd_m = alt
        #: on the ground, disarmed, not flying (``start="disarmed"``): the model is not stepped and
        #: the aircraft stays parked at its scenario position whatever the mode; arming only sets the flag
        self.parked = bool(parked)
        if settle_s > 0 and not self.parked:
            self.model.settle(settle_s)
        self.state: TrueState = self.model.state()
        if self.parked:
            glat, glon, _ = geodetic_from_enu(uav.x_m, uav.y_m, 0.0, self.origin)
            self.state = TrueState(0.0, glat, glon, self.home_amsl_m, 0.0, 0.0, 0.0, 0.0, 0.0,
                                   theta_to_yaw(uav.theta_rad), 0.0, 0.0, 0.0, 0.0, 0.0)
            alt = self.home_amsl_m
        self.t_s = 0.0
        self.companion_state = ""
        self.battery = Battery(p["BATT_CAPACITY"])
        self.ap = Autopilot(p, self.home_amsl_m, mode, self.nav(), v0, alt)
        self.ap.armed = not self.parked
        self.face: MavlinkFace | None = None
        self._course = self.state.course_rad
        self.omega_radps = 0.0
        self.truth = self._truth()

    def nav(self) -> NavState:
        s = self.state
        e, n, _ = enu_from_geodetic(s.lat_deg, s.lon_deg, s.alt_amsl_m, self.origin)
        return NavState(self.t_s, e, n, s.alt_amsl_m, s.ve_mps, s.vn_mps, s.airspeed_mps)

    def set_mode(self, mode: int) -> bool:
        return self.ap.set_mode(mode, self.nav())

    def tick(self, n_steps: int, dt_s: float) -> None:
        ap, m = self.ap, self.model
        if self.parked:
            ap.update(self.nav())
        elif m.healthy:
            ap.update(self.nav())
            m.bank_cmd_rad = ap.bank_cmd_rad
            m.airspeed_cmd_mps = ap.airspeed_cmd_mps
            m.alt_cmd_m = ap.alt_cmd_m
            m.climb_max_mps = ap.params["TECS_CLMB_MAX"]
            m.sink_max_mps = ap.params["TECS_SINK_MAX"]
            m.turn_efficiency = ap.params["SIM_TURN_EFF"]
            m.step(n_steps)
            if m.healthy:
                self.state = m.state()
        self.t_s += dt_s
        self.battery.update(self.state.throttle, dt_s, ap.params["BATT_CAPACITY"])
        c = self.state.course_rad
        raw = -wrap_pi(c - self._course) / dt_s       # course clockwise -> omega CCW
        self._course = c
        a = min(1.0, dt_s / 0.25)
        self.omega_radps += (raw - self.omega_radps) * a
        self.truth = self._truth()

    def _truth(self) -> Truth:
        s = self.state
        e, n, _ = enu_from_geodetic(s.lat_deg, s.lon_deg, s.alt_amsl_m, self.origin)
        return Truth(self.t_s, self.uav_id, self.sysid, e - self.center[0], n - self.center[1], e, n,
                     s.alt_amsl_m - self.home_amsl_m, yaw_to_theta(s.course_rad), s.groundspeed_mps,
                     self.omega_radps, s.airspeed_mps, s.roll_rad, s.yaw_rad, self.ap.mode_name,
                     self.ap.guided_overridden, self.companion_state, self.model.healthy)


def parse_mode(mode: str | int) -> int:
    if isinstance(mode, int):
        if mode not in MODE_NAMES:
            raise SitlError(f"--mode {mode}: unknown ArduPlane mode number (fix: use one of {sorted(MODE_NAMES)})")
        return mode
    key = str(mode).strip().upper()
    if key.isdigit():
        return parse_mode(int(key))
    if key not in MODES:
        raise SitlError(f"--mode {mode}: unknown mode (fix: use one of {', '.join(MODES)})")
    return MODES[key]
