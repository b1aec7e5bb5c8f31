"""ArduPlane's parameter checks, telemetry rates and commands (with COMMAND_ACK and retries): a
mixin of :class:`companion.autopilot.ardupilot.ArduPlaneAutopilot`."""
from __future__ import annotations

import math
from typing import Callable

from ..geo import wrap_pi
from .base import AutopilotInfo, AutopilotState
from .link import mavlink
from .setpoints import ATTITUDE_TYPE_MASK, clamp_bank, roll_quaternion

GUIDED = 15
#: parameters read at start (required); the airspeed pair and the roll limit have pre-4.5 aliases
PARAMS_NEEDED = ("ROLL_LIMIT_DEG", "AIRSPEED_MIN", "AIRSPEED_MAX")
PARAM_ALIASES = {"AIRSPEED_MIN": "ARSPD_FBW_MIN", "AIRSPEED_MAX": "ARSPD_FBW_MAX", "ROLL_LIMIT_DEG": "LIM_ROLL_CD"}
PARAMS_OPTIONAL = ("WP_LOITER_RAD",)
ACK_TIMEOUT_S = 2.0            # wall: a command without an ACK is resent, at most ACK_TRIES times
ACK_TRIES = 3
OPTIONAL_PARAM_WAIT_S = 3.0    # wall: how long the optional parameters are waited for
CMD_NAMES = {mavlink.MAV_CMD_DO_SET_MODE: "DO_SET_MODE", mavlink.MAV_CMD_GUIDED_CHANGE_SPEED: "GUIDED_CHANGE_SPEED",
             mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE: "GUIDED_CHANGE_ALTITUDE",
             mavlink.MAV_CMD_DO_REPOSITION: "DO_REPOSITION", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: "SET_MESSAGE_INTERVAL"}
RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
                5: "IN_PROGRESS", 6: "CANCELLED"}
#: ArduPlane's fixed attitude-override timeout (no GUID_TIMEOUT on Plane), s of autopilot time
OVERRIDE_LAPSE_S = 3.0


class _Pending:
    __slots__ = ("label", "resend", "sent_wall", "tries", "on_result")

    def __init__(self, label: str, resend: Callable[[], bool], sent_wall: float,
                 on_result: Callable[[int], None] | None):
        self.label, self.resend, self.sent_wall, self.tries, self.on_result = label, resend, sent_wall, 1, on_result


class ArduPlaneCommands:
    """What the ArduPlane backend sends: parameter requests and checks, SET_MESSAGE_INTERVAL,
    COMMAND_LONG/INT with ACK tracking, SET_ATTITUDE_TARGET, STATUSTEXT, NAMED_VALUE_INT."""

    # ------------------------------------------------------------------ checks
    def _rates(self) -> tuple[tuple[int, float], ...]:
        g = self.cfg.guidance
        return ((mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, g.rate_hz), (mavlink.MAVLINK_MSG_ID_ATTITUDE, g.rate_hz),
                (mavlink.MAVLINK_MSG_ID_VFR_HUD, 2.0), (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 1.0),
                (mavlink.MAVLINK_MSG_ID_HEARTBEAT, g.heartbeat_rate_hz))

    def _request_rates(self) -> None:
        """SET_MESSAGE_INTERVAL, sent only once the parameter checks passed (see release)."""
        if self.rates_requested:
            return
        self.rates_requested = True
        for msg_id, hz in self._rates():
            # acks of SET_MESSAGE_INTERVAL are matched by command id only: log them, don't track
            self.link.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)
        self.log("rates_set", ", ".join(f"msg {i} at {hz:g} Hz" for i, hz in self._rates()))

    def release(self) -> None:
        """Refusing after the rates were changed: give each stream back its default (interval 0 =
        default rate, MAVLink SET_MESSAGE_INTERVAL param2; -1 would disable it)."""
        if not self.rates_requested:
            return
        self.rates_requested = False
        for msg_id, _ in self._rates():
            self.link.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 0)
        self.log("rates_restored", "SET_MESSAGE_INTERVAL 0 (default) for every stream")

    def _param(self, name: str) -> float | None:
        if name in self.params:
            return self.params[name]
        alias = PARAM_ALIASES.get(name)
        if alias and alias in self.params:
            v = self.params[alias]
            return v / 100.0 if alias.endswith("_CD") else v
        return None

    def _request_params(self) -> None:
        for name in PARAMS_NEEDED + PARAMS_OPTIONAL:
            if self._param(name) is None:
                self.link.param_request_read(name)
                if name in PARAM_ALIASES:
                    self.link.param_request_read(PARAM_ALIASES[name])
        self.next_param_wall = self.clock() + 1.0

    def _check_params(self) -> None:
        if any(self._param(p) is None for p in PARAMS_NEEDED):
            return
        if (any(self._param(p) is None for p in PARAMS_OPTIONAL)
                and self.clock() - self.check_started_wall < OPTIONAL_PARAM_WAIT_S):
            return     # the optional ones are asked for too: wait a little so "ready" reports them
        a, g = self.cfg.params.airframe, self.cfg.guidance
        roll_lim = self._param("ROLL_LIMIT_DEG")
        need = self.cfg.required_bank_deg()
        if roll_lim < need:
            self._refuse(f"ROLL_LIMIT_DEG {roll_lim:g} < {need:.1f} deg needed (omega_max {a.omega_max_radps:g} rad/s "
                         f"at v_max {a.v_max_mps:g} + wind margin {g.wind_margin_mps:g} m/s)")
            return
        lo, hi = self._param("AIRSPEED_MIN"), self._param("AIRSPEED_MAX")
        if not (lo <= a.v_min_mps and a.v_max_mps <= hi):
            self._refuse(f"AIRSPEED_MIN..AIRSPEED_MAX = {lo:g}..{hi:g} m/s does not contain "
                         f"[v_min, v_max] = [{a.v_min_mps:g}, {a.v_max_mps:g}]")
            return
        self.roll_limit_rad = math.radians(min(roll_lim, g.max_bank_deg))
        wp = self.params.get("WP_LOITER_RAD")
        self._request_rates()           # the checks passed: now the telemetry rates (restored on a refusal)
        self.phase = "ready"
        self.info = AutopilotInfo(
            firmware="ArduPlane", autopilot="ardupilot", sysid=self.vid, guided_mode="GUIDED",
            roll_limit_rad=math.radians(roll_lim), airspeed_min_mps=lo, airspeed_max_mps=hi,
            airspeed_trim_mps=self.params.get("AIRSPEED_CRUISE"), speed_commandable=True,
            setpoint_timeout_s=OVERRIDE_LAPSE_S, fallback="loiters the guided point (DO_REPOSITION) after its 3 s "
            "attitude-override timeout", loiter_radius_m=wp, params=dict(self.params))
        self.log("ready", f"ROLL_LIMIT_DEG {roll_lim:g} (need {need:.1f}), airspeed {lo:g}..{hi:g}, "
                          f"WP_LOITER_RAD {'not reported' if wp is None else f'{wp:g}'}; "
                          f"bank cap {math.degrees(self.roll_limit_rad):.1f} deg")
        self._out.append(("ready", self.info))

    # ------------------------------------------------------------------ commands
    def _command(self, cmd_id: int, send: Callable[[], bool], on_result: Callable[[int], None] | None = None) -> None:
        send()
        self.pending[cmd_id] = _Pending(CMD_NAMES.get(cmd_id, str(cmd_id)), send, self.clock(), on_result)

    def _ack(self, m) -> None:
        if m.target_system not in (0, self.vid):
            return
        cmd, res = m.command, m.result
        if res == mavlink.MAV_RESULT_IN_PROGRESS:
            return
        p = self.pending.pop(cmd, None)
        label = CMD_NAMES.get(cmd, str(cmd))
        if res != mavlink.MAV_RESULT_ACCEPTED:
            self.log("command_refused", f"{label}: {RESULT_NAMES.get(res, res)}")
            self.say(f"{label} {RESULT_NAMES.get(res, res)}", mavlink.MAV_SEVERITY_WARNING)
        elif p is not None:
            self.log("command_ack", f"{label}: ACCEPTED")
        if p is not None and p.on_result:
            p.on_result(res)

    def request_guided(self, on_result: Callable[[bool, str], None]) -> None:
        """DO_SET_MODE GUIDED (with ACK and retries); ``on_result(ok, why)`` when it is answered."""
        def result(r: int) -> None:
            if r == 0:
                self.ap_mode = GUIDED      # accepted: the next state is in GUIDED
            on_result(r == 0, f"DO_SET_MODE GUIDED: {RESULT_NAMES.get(r, 'no COMMAND_ACK' if r == -1 else r)}")

        self._command(mavlink.MAV_CMD_DO_SET_MODE,
                      lambda: self.link.command_long(mavlink.MAV_CMD_DO_SET_MODE,
                                                     mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED), result)

    def engaged(self, alt_m: float) -> None:
        """A (fresh) engagement: the speed is commanded anew, the altitude once."""
        self.speed_gate.reset()
        self._command(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
                      lambda: self.link.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
                                                    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                                    p3=self.cfg.guidance.climb_rate_mps, z=alt_m))

    def disengaged(self, operator_left: bool) -> None:  # noqa: ARG002 - nothing streams between ticks
        for cmd in (mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
                    mavlink.MAV_CMD_DO_REPOSITION):
            self.pending.pop(cmd, None)

    def standby(self, st: AutopilotState, alt_m: float) -> None:
        """Nothing: ArduPlane needs no stream before GUIDED."""

    def command(self, st: AutopilotState, v_mps: float, omega_radps: float, alt_m: float) -> float:  # noqa: ARG002
        """The bank for ``omega`` (this airframe's learnt turn efficiency, capped by the roll limit) as
        SET_ATTITUDE_TARGET; GUIDED_CHANGE_SPEED when ``v`` changed. Returns the bank (rad)."""
        course, vg = st.course_rad, st.ground_speed_mps
        heading = st.heading_rad if st.heading_rad is not None else course
        crab = wrap_pi(course - heading)
        t = st.t_s
        self.turn.update(t, course, vg, crab)
        phi = clamp_bank(self.turn.bank(vg, omega_radps, crab), self.roll_limit_rad)
        self.turn.commanded(phi)
        self.link.attitude_target(round(t * 1000), roll_quaternion(phi), ATTITUDE_TYPE_MASK)
        v = self.speed_gate.due(v_mps, t)
        if v is not None:
            self._command(mavlink.MAV_CMD_GUIDED_CHANGE_SPEED,
                          lambda v=v: self.link.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0, p1=0, p2=v, p3=0),
                          lambda r, t=t: None if r == 0 else self.speed_gate.refused(t))
        return phi

    def set_fallback_loiter(self, lat_deg: float, lon_deg: float, radius_m: float, ccw: bool, alt_m: float) -> None:
        """DO_REPOSITION: where ArduPlane loiters once the attitude override lapses."""
        self._command(mavlink.MAV_CMD_DO_REPOSITION,
                      lambda: self.link.command_int(mavlink.MAV_CMD_DO_REPOSITION, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                                    p1=-1, p2=0, p3=radius_m, p4=1 if ccw else 0,
                                                    x=round(lat_deg * 1e7), y=round(lon_deg * 1e7), z=alt_m))

    def status_text(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT to the autopilot (the GCS sees it through the autopilot's routing; long texts chunked)."""
        self.link.statustext(text, severity)

    def report_state(self, law_mode: int, t_s: float) -> None:
        self.link.named_value_int("ORB_ST", law_mode, round(t_s * 1000))

    def _retry_commands(self, now: float) -> None:
        """A command without its COMMAND_ACK is resent, at most ACK_TRIES times, then reported."""
        for cmd_id, p in list(self.pending.items()):
            if now - p.sent_wall > ACK_TIMEOUT_S:
                if p.tries >= ACK_TRIES:
                    del self.pending[cmd_id]
                    self.log("command_refused", f"{p.label}: no COMMAND_ACK")
                    self.say(f"{p.label}: no ACK", mavlink.MAV_SEVERITY_WARNING)
                    if p.on_result:
                        p.on_result(-1)
                else:
                    p.tries += 1
                    p.sent_wall = now
                    p.resend()
