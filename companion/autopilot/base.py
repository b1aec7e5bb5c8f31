"""What the companion needs from any autopilot: one small interface, the state it reports, and the
engagement rules every backend shares.

One loop (:class:`companion.loop.Companion`) drives either backend: :mod:`.ardupilot`
(ArduPlane, pymavlink) or :mod:`.px4` (PX4, MAVSDK), chosen from the autopilot's HEARTBEAT
(``autopilot`` field: MAV_AUTOPILOT_ARDUPILOTMEGA or MAV_AUTOPILOT_PX4) or forced with
``autopilot_type`` in the vehicle config. What the loop needs of an autopilot, and nothing else
(:class:`Autopilot`):

1. **Identify and check it**: the backend connects by itself while polled (``phase``:
   connecting, checking, ready, refused with ``refusal``) and reports ``("ready", AutopilotInfo)``
   (firmware, roll limit, airspeed range, how long it keeps the last setpoint, its fallback).
2. **Its state and clock**: :meth:`Autopilot.poll` returns ``("state", AutopilotState)`` per new
   autopilot time (position, ground velocity, course, heading, armed, in air, mode, *autopilot
   time*). The law, the peer bus and every periodic action run on ``state.t_s``; the wall clock
   only detects silence (:meth:`Autopilot.heartbeat_silent`, the loop's own stall check). Also
   ``("stale", why)`` (stalled telemetry) and ``("reboot", why)`` (its clock went back).
3. **Engage/disengage**: :class:`Engagement` (pure): engaged only while the autopilot is in its
   guided mode (GUIDED on ArduPlane, OFFBOARD on PX4), armed and in the air
   (:meth:`Autopilot.airborne_problem` says why not); the guided mode is requested at most once
   (``--engage``, :meth:`Autopilot.request_guided`, when :meth:`Autopilot.request_problem` is None),
   and never again once the operator has left it.
4. **Send the law's command**: :meth:`Autopilot.command` ``(state, v_mps, omega_radps, alt_m)``:
   ArduPlane: the bank for the turn rate (``setpoints.TurnEfficiency``) as SET_ATTITUDE_TARGET plus
   GUIDED_CHANGE_SPEED; PX4: a path point with its tangent velocity and the sign-corrected
   curvature. :meth:`Autopilot.engaged` / :meth:`Autopilot.disengaged` /
   :meth:`Autopilot.standby` (PX4's pre-OFFBOARD stream) frame it.
5. **Fallback**: going quiet is enough: the autopilot's own safe behaviour takes over after
   :attr:`AutopilotInfo.setpoint_timeout_s`. ArduPlane loiters its guided point, which the loop
   keeps on the law's circle (:meth:`Autopilot.set_fallback_loiter`, DO_REPOSITION, planned
   ``fallback_lookahead_s`` ahead); ``override_lapse_s`` is how long a tick gap may be before
   that fallback has flown the aircraft (the loop then re-joins through a fresh law). PX4 leaves
   OFFBOARD after COM_OF_LOSS_T and does COM_OBL_RC_ACT (both None: nothing to keep).
6. **Report to the ground station**: :meth:`Autopilot.status_text` (STATUSTEXT) and
   :meth:`Autopilot.report_state` (the law's state, NAMED_VALUE_INT ``ORB_ST``, -1 = not engaged).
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
    """A backend, polled by the companion's single-threaded loop. Nothing here raises on hostile input."""

    kind: str                          # "ardupilot" | "px4"
    guided_mode: str                   # the mode in which the companion commands: GUIDED / OFFBOARD
    phase: str                         # "connecting" | "checking" | "ready" | "refused"
    refusal: str | None
    switch_to: str | None              # the heartbeat is another autopilot's: the loop switches backend
    info: AutopilotInfo | None
    override_lapse_s: float | None
    fallback_lookahead_s: float | None
    rejected: dict[str, int]           # frames not taken, by reason
    batch_size: int                    # frames (or states) the last poll read

    def wait(self, timeout_s: float) -> None:
        """Block until something may have arrived, at most ``timeout_s`` (wall)."""

    def poll(self, now: float, stale: bool = False) -> list:
        """What arrived: ``(kind, payload)`` items; ``stale``: the loop stalled, take no position."""

    def timers(self, now: float) -> None:
        """Periodic work on the wall clock: our heartbeat, retries, connect and check timeouts."""

    def heartbeat_silent(self, now: float) -> bool:
        """No autopilot heartbeat for too long."""

    def tick_ready(self) -> bool:
        """The telemetry may drive ticks (ArduPlane: once the clock's rate is known)."""

    def airborne_problem(self, st: AutopilotState) -> str | None:
        """Why this aircraft must not be engaged now (None: armed and in the air)."""

    def request_problem(self, st: AutopilotState) -> str | None:
        """Why the guided mode may not be requested yet (PX4: the stream must run first)."""

    def request_guided(self, on_result) -> None:
        """Ask once for the guided mode; ``on_result(ok, why)`` when answered."""

    def engaged(self, alt_m: float) -> None:
        """A (fresh) engagement starts (ArduPlane: GUIDED_CHANGE_ALTITUDE)."""

    def disengaged(self, operator_left: bool) -> None:
        """Commanding ended; ``operator_left``: the pilot took the autopilot out of the guided mode."""

    def standby(self, st: AutopilotState, alt_m: float) -> None:
        """One tick while not engaged (PX4: the setpoint stream OFFBOARD needs; ArduPlane: nothing)."""

    def command(self, st: AutopilotState, v_mps: float, omega_radps: float, alt_m: float) -> float:
        """Fly the law's ``(v, omega)`` from ``st`` at ``alt_m`` above home; returns the bank (rad) logged."""

    def set_fallback_loiter(self, lat_deg: float, lon_deg: float, radius_m: float, ccw: bool, alt_m: float) -> None:
        """Where the autopilot should loiter if we go quiet (ArduPlane DO_REPOSITION; PX4: no-op)."""

    def status_text(self, text: str, severity: int = SEVERITY_INFO) -> None:
        """A STATUSTEXT for the ground station."""

    def report_state(self, law_mode: int, t_s: float) -> None:
        """The law's state for the ground station / SITL truth (NAMED_VALUE_INT ORB_ST; -1 = none)."""

    def release(self) -> None:
        """Refusing: undo what we changed on the autopilot (ArduPlane: the telemetry rates)."""

    def stats(self) -> dict:
        """Counters for the final ``stats`` decision."""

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
    #: engaged and this low above home, the companion stops commanding: an aircraft that low while
    #: the law flies it at the mission height is failing (a PX4 SIH plane starved under load flew on
    #: at 0.5 m for 13 minutes while its autopilot still said "in the air"); engaging needs twice this
    floor_rel_alt_m: float = 3.0
    engaged: bool = False
    requested: bool = False
    operator_left: bool = False
    reason: str = ""

    def update(self, s: AutopilotState, ready: bool = True) -> Action:
        airborne = s.armed and s.in_air
        if self.engaged:
            low = not s.rel_alt_m >= self.floor_rel_alt_m       # NaN counts as low
            if s.guided and airborne and not low:
                return Action.NONE
            self.engaged = False
            if not s.guided:
                self.operator_left = True
                self.reason = f"autopilot left the guided mode (now {s.mode}): never re-requested"
            elif low and airborne:
                self.reason = (f"{s.rel_alt_m:.1f} m above home while engaged (floor {self.floor_rel_alt_m:g} m): "
                               "stopped commanding, the aircraft is the autopilot's")
            else:
                self.reason = "disarmed" if not s.armed else "no longer in the air"
            return Action.DISENGAGE
        if s.guided and airborne and s.rel_alt_m >= 2.0 * self.floor_rel_alt_m:
            self.engaged = True
            self.reason = (f"{s.mode} requested (--engage) and granted" if self.requested
                           else f"operator selected {s.mode}")
            return Action.ENGAGE
        if s.guided:
            self.reason = "in the guided mode but " + ("not armed" if not s.armed else "not in the air" if not s.in_air
                                                      else f"only {s.rel_alt_m:.1f} m above home")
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
