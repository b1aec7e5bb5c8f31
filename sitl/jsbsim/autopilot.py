"""ArduPlane-like flight modes, GUIDED logic and parameters, on top of :mod:`sitl.jsbsim.model`.

Pure logic over SI values in the origin's local East-North frame; no sockets here. The MAVLink
face (:mod:`sitl.jsbsim.mavlink_face`) turns messages into calls on :class:`Autopilot` and reads
its state back.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from companion.geo import wrap_pi

G = 9.80665

#: ArduPlane custom_mode numbers
MODES = {"MANUAL": 0, "CIRCLE": 1, "STABILIZE": 2, "TRAINING": 3, "ACRO": 4, "FBWA": 5, "FBWB": 6, "CRUISE": 7,
         "AUTOTUNE": 8, "AUTO": 10, "RTL": 11, "LOITER": 12, "TAKEOFF": 13, "GUIDED": 15}
MODE_NAMES = {v: k for k, v in MODES.items()}
#: modes that fly wings level holding height and cruise speed here (no RC in this SITL)
WINGS_LEVEL = {0, 2, 3, 4, 5, 6, 7, 8, 13}
#: modes that loiter about a point (AUTO has no mission here: it loiters where it was entered)
LOITERING = {1, 10, 11, 12}

MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_INT16 = 4
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True)
class ParamSpec:
    default: float
    ptype: int
    lo: float
    hi: float
    doc: str


#: the GUIDED attitude override lapses after this long without a new target (fixed in ArduPlane 4.7,
#: no parameter), then ArduPlane loiters the guided point
GUIDED_TIMEOUT_S = 3.0

#: the MAVLink stream-rate parameters (Hz, 0 = off) and the messages each one drives (ArduPlane 4.7
#: ``MAVn_*``; this SITL has one channel: ``MAV1_*``). HEARTBEAT is always 1 Hz.
STREAM_PARAMS: dict[str, tuple[int, ...]] = {
    "MAV1_EXT_STAT": (1, 24),      # SYS_STATUS, GPS_RAW_INT
    "MAV1_POSITION": (33,),        # GLOBAL_POSITION_INT
    "MAV1_EXTRA1": (30,),          # ATTITUDE
    "MAV1_EXTRA2": (74,),          # VFR_HUD
    "MAV1_EXTRA3": (2,),           # SYSTEM_TIME
}

#: old names accepted at start (``--param``), as ArduPilot converts them on upgrade; never served
PARAM_ALIASES = {"SYSID_THISMAV": "MAV_SYSID"}

#: ArduPlane 4.7 names, units and MAVLink types (as the real one reports them)
PARAM_SPECS: dict[str, ParamSpec] = {
    "MAV_SYSID": ParamSpec(1, MAV_PARAM_TYPE_INT16, 1, 255, "MAVLink system id (takes effect at restart)"),
    "ROLL_LIMIT_DEG": ParamSpec(45, MAV_PARAM_TYPE_REAL32, 0, 90, "max bank, deg"),
    "PTCH_LIM_MAX_DEG": ParamSpec(20, MAV_PARAM_TYPE_REAL32, 0, 90, "max pitch, deg"),
    "PTCH_LIM_MIN_DEG": ParamSpec(-25, MAV_PARAM_TYPE_REAL32, -90, 0, "min pitch, deg"),
    "AIRSPEED_MIN": ParamSpec(12, MAV_PARAM_TYPE_INT16, 5, 100, "min airspeed demand, m/s"),
    "AIRSPEED_MAX": ParamSpec(25, MAV_PARAM_TYPE_INT16, 5, 100, "max airspeed demand, m/s"),
    "AIRSPEED_CRUISE": ParamSpec(17, MAV_PARAM_TYPE_REAL32, 5, 100, "cruise airspeed, m/s"),
    "WP_LOITER_RAD": ParamSpec(60, MAV_PARAM_TYPE_INT16, -32767, 32767, "loiter radius m; negative = counter-clockwise"),
    "ALT_HOLD_RTL": ParamSpec(10000, MAV_PARAM_TYPE_INT32, -1, 1e7, "RTL altitude above home, cm; -1 = current"),
    "TECS_CLMB_MAX": ParamSpec(3.0, MAV_PARAM_TYPE_REAL32, 0.1, 20, "max climb rate, m/s"),
    "TECS_SINK_MAX": ParamSpec(3.0, MAV_PARAM_TYPE_REAL32, 0.1, 20, "max sink rate, m/s"),
    "THR_FAILSAFE": ParamSpec(1, MAV_PARAM_TYPE_INT8, 0, 2, "throttle failsafe enable"),
    "FS_SHORT_ACTN": ParamSpec(0, MAV_PARAM_TYPE_INT8, 0, 4, "short failsafe action"),
    "FS_LONG_ACTN": ParamSpec(0, MAV_PARAM_TYPE_INT8, 0, 4, "long failsafe action"),
    "FS_SHORT_TIMEOUT": ParamSpec(1.5, MAV_PARAM_TYPE_REAL32, 1, 100, "short failsafe timeout, s"),
    "FS_LONG_TIMEOUT": ParamSpec(5, MAV_PARAM_TYPE_REAL32, 1, 300, "long failsafe timeout, s"),
    "FS_GCS_ENABL": ParamSpec(0, MAV_PARAM_TYPE_INT8, 0, 2, "GCS failsafe enable (not simulated)"),
    "FENCE_ENABLE": ParamSpec(0, MAV_PARAM_TYPE_INT8, 0, 1, "fence enable (not simulated)"),
    "FENCE_TYPE": ParamSpec(7, MAV_PARAM_TYPE_INT8, 0, 15, "fence type bitmask"),
    "FENCE_ACTION": ParamSpec(1, MAV_PARAM_TYPE_INT8, 0, 7, "fence action"),
    "FENCE_RADIUS": ParamSpec(300, MAV_PARAM_TYPE_REAL32, 30, 10000, "fence radius, m"),
    "FENCE_ALT_MAX": ParamSpec(100, MAV_PARAM_TYPE_REAL32, 10, 1000, "fence max altitude, m"),
    "BATT_CAPACITY": ParamSpec(5000, MAV_PARAM_TYPE_INT32, 0, 1e6, "battery capacity, mAh"),
    **{name: ParamSpec(1, MAV_PARAM_TYPE_INT16, 0, 50, "stream rate, Hz (0 off)") for name in STREAM_PARAMS},
    "SIM_TURN_EFF": ParamSpec(1.0, MAV_PARAM_TYPE_REAL32, 0.2, 1.5,
                              "SITL only: course rate / coordinated rate the airframe achieves"),
}


class ParamError(ValueError):
    """A parameter name or value is wrong (message names it and the fix)."""


def check_param(name: str, value: float) -> float:
    name = PARAM_ALIASES.get(name, name)
    spec = PARAM_SPECS.get(name)
    if spec is None:
        raise ParamError(f"--param {name}: unknown parameter (fix: use one of {', '.join(sorted(PARAM_SPECS))})")
    v = float(value)
    if not math.isfinite(v) or not spec.lo <= v <= spec.hi:
        raise ParamError(f"--param {name}={value}: out of range (fix: use {spec.lo:g}..{spec.hi:g})")
    if spec.ptype != MAV_PARAM_TYPE_REAL32:
        v = float(round(v))
    return v


@dataclass
class LoiterTarget:
    e_m: float
    n_m: float
    alt_amsl_m: float
    radius_m: float
    ccw: bool


@dataclass
class NavState:
    """What the autopilot needs of the aircraft each tick (local ENU about the origin)."""

    t_s: float
    e_m: float
    n_m: float
    alt_amsl_m: float
    ve_mps: float
    vn_mps: float
    airspeed_mps: float


class Autopilot:
    """Modes, guided state and parameters of one aircraft; outputs bank / airspeed / altitude demands."""

    def __init__(self, params: dict[str, float], home_amsl_m: float, mode: int, start: NavState,
                 start_airspeed_mps: float, start_alt_amsl_m: float):
        self.params = {k: s.default for k, s in PARAM_SPECS.items()}
        self.params.update(params)
        self.home_e_m, self.home_n_m, self.home_amsl_m = 0.0, 0.0, home_amsl_m
        self.mode = mode
        self.forced_roll_rad = 0.0
        self.forced_roll_t_s = -1e9
        self.bank_cmd_rad = 0.0
        self.airspeed_cmd_mps = start_airspeed_mps
        self.alt_cmd_m = start_alt_amsl_m
        self.loiter = LoiterTarget(start.e_m, start.n_m, start_alt_amsl_m, self._wp_radius(), self._wp_ccw())
        self.guided_overridden = False
        #: the armed flag (HEARTBEAT base_mode); a parked aircraft starts disarmed
        self.armed = True
        self._enter(mode, start, keep_targets=True)

    # ---------------------------------------------------------------- parameters
    def _wp_radius(self) -> float:
        return max(abs(self.params["WP_LOITER_RAD"]), 1.0)

    def _wp_ccw(self) -> bool:
        return self.params["WP_LOITER_RAD"] < 0

    def set_param(self, name: str, value: float) -> float:
        v = check_param(name, value)
        self.params[name] = v
        if name == "WP_LOITER_RAD" and self.mode != MODES["GUIDED"]:
            self.loiter.radius_m, self.loiter.ccw = self._wp_radius(), self._wp_ccw()
        if name in ("AIRSPEED_MIN", "AIRSPEED_MAX"):
            self.airspeed_cmd_mps = self._clamp_speed(self.airspeed_cmd_mps)
        return v

    def _clamp_speed(self, v: float) -> float:
        return max(self.params["AIRSPEED_MIN"], min(self.params["AIRSPEED_MAX"], v))

    @property
    def roll_limit_rad(self) -> float:
        return math.radians(self.params["ROLL_LIMIT_DEG"])

    # ---------------------------------------------------------------- modes
    def set_mode(self, mode: int, nav: NavState) -> bool:
        """Enter ``mode`` (ArduPlane number); False if this SITL does not know it."""
        if mode not in MODE_NAMES:
            return False
        self._enter(mode, nav, keep_targets=False)
        return True

    def _enter(self, mode: int, nav: NavState, keep_targets: bool) -> None:
        self.mode = mode
        # any mode change clears overrides
        self.forced_roll_t_s = -1e9
        self.guided_overridden = False
        if not keep_targets:
            self.airspeed_cmd_mps = self._clamp_speed(self.params["AIRSPEED_CRUISE"])
            self.alt_cmd_m = nav.alt_amsl_m
        if mode == MODES["RTL"]:
            rtl = self.params["ALT_HOLD_RTL"]
            alt = self.alt_cmd_m if rtl < 0 else self.home_amsl_m + rtl / 100.0
            self.loiter = LoiterTarget(self.home_e_m, self.home_n_m, alt, self._wp_radius(), self._wp_ccw())
            self.alt_cmd_m = alt
        else:
            self.loiter = LoiterTarget(nav.e_m, nav.n_m, self.alt_cmd_m, self._wp_radius(), self._wp_ccw())

    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get(self.mode, str(self.mode))

    @property
    def is_guided(self) -> bool:
        return self.mode == MODES["GUIDED"]

    # ---------------------------------------------------------------- guided inputs
    def force_roll(self, roll_rad: float, t_s: float) -> bool:
        if not self.is_guided or not math.isfinite(roll_rad):
            return False
        lim = self.roll_limit_rad
        self.forced_roll_rad = max(-lim, min(lim, roll_rad))
        self.forced_roll_t_s = t_s
        return True

    def change_speed(self, speed_type: float, speed_mps: float) -> int:
        """MAV_RESULT of MAV_CMD_GUIDED_CHANGE_SPEED."""
        if not self.is_guided:
            return 4  # FAILED
        if not (math.isfinite(speed_type) and math.isfinite(speed_mps)):
            return 2  # DENIED
        if int(speed_type) != 0:
            return 2
        if not self.params["AIRSPEED_MIN"] <= speed_mps <= self.params["AIRSPEED_MAX"]:
            return 4  # FAILED, as ArduPlane 4.7 answers
        self.airspeed_cmd_mps = speed_mps
        return 0

    def change_altitude(self, frame: int, z: float) -> int:
        if not self.is_guided:
            return 4
        if not math.isfinite(z) or z in (0.0, -1.0):
            return 2
        if frame in (3, 6):        # GLOBAL_RELATIVE_ALT(_INT)
            alt = self.home_amsl_m + z
        elif frame in (0, 5):      # GLOBAL(_INT)
            alt = z
        else:
            return 2
        self.alt_cmd_m = alt
        self.loiter.alt_amsl_m = alt
        return 0

    def reposition(self, e_m: float, n_m: float, alt_amsl_m: float, radius_m: float, ccw: bool,
                   change_mode: bool, nav: NavState) -> int:
        if not (change_mode or self.is_guided):
            return 4
        if not self.is_guided:
            self._enter(MODES["GUIDED"], nav, keep_targets=False)
        radius = radius_m if (math.isfinite(radius_m) and radius_m > 0) else self.loiter.radius_m
        self.loiter = LoiterTarget(e_m, n_m, alt_amsl_m, radius, ccw)
        self.alt_cmd_m = alt_amsl_m
        return 0

    # ---------------------------------------------------------------- the tick
    def update(self, nav: NavState) -> None:
        """Compute bank / airspeed / altitude demands for this tick."""
        lim = self.roll_limit_rad
        if self.is_guided and nav.t_s - self.forced_roll_t_s <= GUIDED_TIMEOUT_S:
            self.guided_overridden = True
            self.bank_cmd_rad = self.forced_roll_rad
        elif self.mode in WINGS_LEVEL:
            self.guided_overridden = False
            self.bank_cmd_rad = 0.0
        else:
            self.guided_overridden = False
            self.bank_cmd_rad = max(-lim, min(lim, loiter_bank(nav, self.loiter)))
            if self.mode in LOITERING or self.is_guided:
                self.alt_cmd_m = self.loiter.alt_amsl_m


def loiter_bank(nav: NavState, tgt: LoiterTarget, k_radial: float = 2.0, k_course: float = 0.6) -> float:
    """Bank (rad, right positive) that flies a ground circle about ``tgt`` (a vector-field, L1-like loiter).

    The desired course is the circle's tangent turned towards the circle by ``atan(k d_err / R)``;
    a course-rate demand = feed-forward ``V/R`` + ``k_course`` x course error becomes a bank
    through ``tan(phi) = V omega / g``. Ground speed and course are used, so it holds in wind.
    """
    de, dn = nav.e_m - tgt.e_m, nav.n_m - tgt.n_m
    d = math.hypot(de, dn)
    r = tgt.radius_m
    vg = max(math.hypot(nav.ve_mps, nav.vn_mps), 1.0)
    s = 1.0 if tgt.ccw else -1.0                       # +1: counter-clockwise (math positive)
    bearing = math.atan2(dn, de)                       # from the centre, math angle
    chi_d = bearing + s * (math.pi / 2 + math.atan(k_radial * (d - r) / r))
    chi = math.atan2(nav.vn_mps, nav.ve_mps)
    err = wrap_pi(chi_d - chi)
    ff = s * vg / r * max(0.0, math.cos(err)) if d < 3.0 * r else 0.0
    omega = ff + k_course * err                        # math-positive = left turn
    return -math.atan(vg * omega / G)                  # right bank positive
