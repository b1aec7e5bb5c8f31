"""What the companion needs from any autopilot: one small interface, the state it reports, and the
engagement rules every backend shares.

The companion's loop (``companion.process.Companion`` for ArduPlane today, ``companion.px4_companion``
for PX4 until the two are unified) needs six things of an autopilot, and nothing else:

1. **Identify and check it** -> :meth:`Autopilot.connect` returns :class:`AutopilotInfo` (firmware,
   vehicle type, roll limit, airspeed range or what the autopilot has instead, how long it keeps
   the last setpoint before its own fallback) or raises :class:`AutopilotRefused`.
2. **Its state and clock** -> :meth:`Autopilot.next_state` returns the next :class:`AutopilotState`
   (position, ground velocity, course, heading, armed, in air, mode, *autopilot time*). The law,
   the peer bus and every periodic action run on ``state.t_s``; the wall clock only detects silence.
   One state per new autopilot time: when the telemetry stops, the ticks (and the setpoints) stop.
3. **Engage/disengage** -> :class:`Engagement` (pure): engaged only while the autopilot is in its
   guided mode (:attr:`AutopilotInfo.guided_mode`: GUIDED on ArduPlane, OFFBOARD on PX4), armed and
   in the air; the guided mode is requested at most once (``--engage``), and never again once the
   operator has left it. :meth:`Autopilot.request_guided` is that one request.
4. **Send the law's command** -> :meth:`Autopilot.command` ``(v_mps, omega_radps, alt_m)``: the
   backend turns the turn rate and speed into whatever its autopilot follows, at the mission
   altitude (relative to home).
5. **Fallback** -> :meth:`Autopilot.stop_commanding`: go quiet; the autopilot's own safe
   behaviour takes over after :attr:`AutopilotInfo.setpoint_timeout_s`
   (:attr:`AutopilotInfo.fallback` says what it does).
6. **Report to the ground station** -> :meth:`Autopilot.status_text` (STATUSTEXT) and
   :meth:`Autopilot.report_state` (the law's state, NAMED_VALUE_INT ``ORB_ST``, -1 = not engaged).

How today's ArduPlane path (``companion/process.py`` + ``companion/link.py`` on pymavlink) maps onto it
-----------------------------------------------------------------------------------------------
- ``connect``: CONNECTING/CHECKING phases: the autopilot's own HEARTBEAT (sysid, component 1,
  MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_ARDUPILOTMEGA), SET_MESSAGE_INTERVAL for GLOBAL_POSITION_INT,
  ATTITUDE and HEARTBEAT, then PARAM_VALUE of ROLL_LIMIT_DEG, AIRSPEED_MIN/MAX (aliases
  LIM_ROLL_CD, ARSPD_FBW_MIN/MAX) and WP_LOITER_RAD. ``guided_mode = "GUIDED"`` (custom_mode 15),
  ``speed_commandable = True``, ``setpoint_timeout_s = 3.0`` (the fixed attitude-override timeout).
- ``next_state``: one state per new GLOBAL_POSITION_INT (``time_boot_ms`` is ``t_s``), heading
  from ATTITUDE.yaw, armed from HEARTBEAT.base_mode, in air from EXTENDED_SYS_STATE (or height and
  speed when it is not sent), mode = HEARTBEAT.custom_mode.
- ``request_guided``: COMMAND_LONG DO_SET_MODE GUIDED, with ACK and retries.
- ``command``: the bank for the turn rate (``setpoints.TurnEfficiency`` + ``clamp_bank``) as
  SET_ATTITUDE_TARGET mask 198; GUIDED_CHANGE_SPEED on change (``SpeedGate``);
  GUIDED_CHANGE_ALTITUDE at engagement.
- ``fallback``: DO_REPOSITION kept on the loiter the law is flying (``law.fallback_loiter``), so
  when the override lapses after 3 s ArduPlane loiters on the planned circle. The backend then
  needs the law's fallback circle: :meth:`Autopilot.set_fallback_loiter` (a no-op on PX4).
- ``status_text``/``report_state``: ``AutopilotLink.statustext`` / ``named_value_int("ORB_ST")``.

The PX4 backend (``companion.autopilot.px4``) implements the same on MAVSDK.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

#: MAV_SEVERITY values used in status texts (MAVLink common)
SEVERITY_ERROR, SEVERITY_WARNING, SEVERITY_NOTICE, SEVERITY_INFO = 3, 4, 5, 6


class AutopilotRefused(Exception):
    """The autopilot is not one we may fly (wrong type, firmware, missing parameters, no answer)."""


@dataclass(frozen=True)
class AutopilotInfo:
    """What ``connect`` learnt. Speeds in m/s, angles in radians, times in seconds."""

    firmware: str                       # "ArduPlane 4.7", "PX4 1.15.4"
    autopilot: str                      # "ardupilot" | "px4"
    sysid: int
    guided_mode: str                    # the mode in which the companion commands: GUIDED / OFFBOARD
    roll_limit_rad: float               # ROLL_LIMIT_DEG / FW_R_LIM
    airspeed_min_mps: float | None      # AIRSPEED_MIN / FW_AIRSPD_MIN
    airspeed_max_mps: float | None      # AIRSPEED_MAX / FW_AIRSPD_MAX
    airspeed_trim_mps: float | None     # AIRSPEED_CRUISE / FW_AIRSPD_TRIM (what PX4 flies in offboard)
    speed_commandable: bool             # False on PX4 fixed-wing offboard: the law's v is not flown
    setpoint_timeout_s: float           # ArduPlane 3 s override timeout / PX4 COM_OF_LOSS_T
    fallback: str                       # what the autopilot does after the timeout, in words
    loiter_radius_m: float | None = None  # WP_LOITER_RAD / NAV_LOITER_RAD
    params: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class AutopilotState:
    """One sample of the autopilot's state, stamped with the autopilot's clock ``t_s``.

    ``course_rad`` and ``heading_rad`` are math angles (counter-clockwise from East, the law's
    convention); ``vn/ve/vd`` are NED m/s. ``rel_alt_m`` is above home. ``wall_s`` is when it was
    received (monotonic), for latency and silence only."""

    t_s: float
    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    rel_alt_m: float
    vn_mps: float
    ve_mps: float
    vd_mps: float
    heading_rad: float | None
    armed: bool
    in_air: bool
    mode: str                       # the autopilot's mode name ("OFFBOARD", "AUTO.LOITER", "GUIDED" ...)
    guided: bool                    # in the mode the companion commands in
    wall_s: float
    heading_deg: float | None = None    # the autopilot's own compass heading (GLOBAL_POSITION_INT.hdg), degrees

    @property
    def ground_speed_mps(self) -> float:
        return math.hypot(self.vn_mps, self.ve_mps)

    @property
    def course_rad(self) -> float:
        """Ground course, math angle; the heading when too slow for a course."""
        if self.ground_speed_mps < 1.0 and self.heading_rad is not None:
            return self.heading_rad
        return math.atan2(self.vn_mps, self.ve_mps)


@runtime_checkable
class Autopilot(Protocol):
    """A backend. Synchronous; thread-safe where it says so. Nothing here raises on hostile input."""

    info: AutopilotInfo | None

    def connect(self, timeout_s: float) -> AutopilotInfo:
        """Find and check the autopilot; raise :class:`AutopilotRefused` with the reason."""

    def next_state(self, timeout_s: float) -> AutopilotState | None:
        """The next state with a newer autopilot time, or None when none came within ``timeout_s``."""

    def request_guided(self) -> bool:
        """Ask once for the guided mode (the caller enforces "once": :class:`Engagement`)."""

    def command(self, state: AutopilotState, v_mps: float, omega_radps: float, alt_m: float) -> None:
        """Fly the law's ``(v, omega)`` from ``state`` at ``alt_m`` above home (one tick)."""

    def standby(self, state: AutopilotState, alt_m: float) -> None:
        """One tick while not engaged (PX4: the setpoint stream OFFBOARD needs before it is selected;
        ArduPlane: nothing)."""

    def set_fallback_loiter(self, centre_lat_deg: float, centre_lon_deg: float, radius_m: float, ccw: bool,
                            alt_m: float) -> None:
        """Where the autopilot should loiter if we go quiet (ArduPlane DO_REPOSITION; PX4: no-op)."""

    def stop_commanding(self, reason: str) -> None:
        """Go quiet: no more setpoints; the autopilot's fallback takes over after its timeout."""

    def status_text(self, text: str, severity: int = SEVERITY_INFO) -> None:
        """A STATUSTEXT for the ground station."""

    def report_state(self, law_mode: int, t_s: float) -> None:
        """The law's state for the ground station / SITL truth (NAMED_VALUE_INT ORB_ST; -1 = none)."""

    def close(self) -> None:
        """Stop everything; no mode change."""


class Action(enum.Enum):
    NONE = "none"
    ENGAGE = "engage"
    DISENGAGE = "disengage"
    REQUEST = "request"        # ask the autopilot for its guided mode, once


@dataclass
class Engagement:
    """The engage/disengage rules, shared by every backend. Pure: feed it each state.

    - Engaged exactly while the autopilot is in its guided mode, armed and in the air.
    - With ``request_once`` (``--engage``), the guided mode is asked for once, when the aircraft is
      armed, in the air, out of its takeoff mode, ``min_rel_alt_m`` above home and ``ready`` (PX4:
      the setpoint stream has started).
    - Once the operator takes the autopilot out of the guided mode (we were engaged, or we had
      asked), the guided mode is never requested again. The operator may select it again himself.
    """

    request_once: bool = False
    #: the request also waits until the aircraft is out of any takeoff mode and ``min_rel_alt_m`` up
    #: (PX4: its takeoff ends in AUTO.LOITER; ArduPlane's TAKEOFF mode never ends by itself, so there
    #: "in the air" is enough)
    wait_climb_out: bool = True
    #: the request waits until the aircraft is this high above home and out of any takeoff mode
    min_rel_alt_m: float = 10.0
    engaged: bool = False
    requested: bool = False
    operator_left: bool = False
    reason: str = ""

    def update(self, s: AutopilotState, ready: bool = True) -> Action:
        airborne = s.armed and s.in_air
        if self.engaged:
            if s.guided and airborne:
                return Action.NONE
            self.engaged = False
            if not s.guided:
                self.operator_left = True
                self.reason = f"autopilot left the guided mode (now {s.mode}): never re-requested"
            else:
                self.reason = "disarmed" if not s.armed else "no longer in the air"
            return Action.DISENGAGE
        if s.guided and airborne:
            self.engaged = True
            self.reason = (f"{s.mode} requested (--engage) and granted" if self.requested
                           else f"operator selected {s.mode}")
            return Action.ENGAGE
        if s.guided:
            self.reason = "in the guided mode but " + ("not armed" if not s.armed else "not in the air")
            return Action.NONE
        if self.requested and not self.operator_left and not s.guided:
            # asked already; a refusal or an operator's choice is respected, never overridden
            return Action.NONE
        climbing_out = self.wait_climb_out and ("TAKEOFF" in s.mode.upper() or s.rel_alt_m < self.min_rel_alt_m)
        if self.request_once and not self.requested and not self.operator_left and airborne and ready \
                and not climbing_out:
            self.requested = True
            self.reason = "--engage: asking for the guided mode once"
            return Action.REQUEST
        return Action.NONE
