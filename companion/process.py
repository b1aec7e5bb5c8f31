"""``orbit companion``: one UAV's companion process: autopilot link + peer bus + the law.

    orbit companion --config VEHICLE_OR_SWARM.yaml [--id N] --autopilot URI [--peers URI]
                    [--engage] [--log-dir DIR]

Phases (:class:`Phase`): CONNECTING (waiting for the autopilot's own heartbeat) -> CHECKING (type,
parameters, telemetry rates) -> STANDBY (ready, not in GUIDED) <-> ENGAGED (GUIDED: the law runs and
setpoints stream) ; ENGAGED -> HOLD (link silent: nothing is sent; back to ENGAGED when telemetry
returns, still in GUIDED, clock continuous). REFUSED ends the process with status 1.

Clocks: the law, the peer bus and every periodic command run on the autopilot's ``time_boot_ms``
(GLOBAL_POSITION_INT). The wall clock is used only to *detect silence* (link watchdog, ACK and
start-up timeouts) and for our own 1 Hz HEARTBEAT. Each guidance tick is caused by a new
GLOBAL_POSITION_INT, so when the telemetry stops, the setpoints stop with it.
See companion/COMPANION.md.
"""
from __future__ import annotations

import argparse
import enum
import math
import signal
import sys
import time
from dataclasses import asdict
from typing import Callable

from .geo import enu_from_geodetic, geodetic_from_enu, yaw_to_theta, wrap_pi
from .intake import SPEED_SLACK_MPS, ModeFilter, TelemetryGate
from .law import CoordinationLaw
from .link import AutopilotLink, is_autopilot_heartbeat, mavlink
from .logs import CompanionLogs, own_row, peer_rows
from .params import ConfigError
from .peerbus import PeerBus, PeerBusError, make_transport
from .setpoints import (ATTITUDE_TYPE_MASK, Periodic, SpeedGate, TurnEfficiency, clamp_bank, course_and_speed,
                        roll_quaternion)
from .types import Command, OwnState
from .vehicle import VehicleConfig, load_vehicle_config

GUIDED = 15
MODE_NAMES = {0: "MANUAL", 1: "CIRCLE", 2: "STABILIZE", 3: "TRAINING", 4: "ACRO", 5: "FBWA", 6: "FBWB", 7: "CRUISE",
              8: "AUTOTUNE", 10: "AUTO", 11: "RTL", 12: "LOITER", 13: "TAKEOFF", 15: "GUIDED"}
EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT = 0, 1, 2
#: parameters read at start: (name, required); the airspeed pair has a pre-4.5 alias
PARAMS_NEEDED = ("ROLL_LIMIT_DEG", "AIRSPEED_MIN", "AIRSPEED_MAX")
PARAM_ALIASES = {"AIRSPEED_MIN": "ARSPD_FBW_MIN", "AIRSPEED_MAX": "ARSPD_FBW_MAX", "ROLL_LIMIT_DEG": "LIM_ROLL_CD"}
PARAMS_OPTIONAL = ("WP_LOITER_RAD",)
ACK_TIMEOUT_S = 2.0            # wall: a command without an ACK is resent, at most ACK_TRIES times
ACK_TRIES = 3
PARAM_TIMEOUT_S = 10.0         # wall: all parameters must have arrived by then
OPTIONAL_PARAM_WAIT_S = 3.0    # wall: how long the optional parameters are waited for
HEARTBEAT_TIMEOUT_S = 3.0      # wall: autopilot heartbeat silence = link lost
MODE_CONFIRM_S = 0.5           # autopilot s: a new mode must persist over 2 consecutive heartbeats this far apart
REJECT_LOG_PERIOD_S = 1.0      # wall: each intake rejection reason is logged at most this often (all are counted)
#: ArduPlane holds the last attitude override 3 s (fixed, no GUID_TIMEOUT on Plane), then loiters the
#: guided point: the fallback circle is planned for where the aircraft will be then (3 s plus half a refresh)
FALLBACK_LOOKAHEAD_S = 3.5
#: autopilot time after the last setpoint when ArduPlane's own fallback has taken over
OVERRIDE_LAPSE_S = 3.0
#: the fallback circle is re-sent once its centre moved this fraction of R_l (at most once a second)
REPOSITION_MOVE_FRACTION = 0.1
#: engage only an aircraft in the air: armed, and EXTENDED_SYS_STATE says IN_AIR or, when the autopilot
#: does not send it, this high above home and this fast (fraction of v_min)
ENGAGE_MIN_REL_ALT_M = 10.0
ENGAGE_MIN_SPEED_FRACTION = 0.7
MAV_LANDED_STATE_IN_AIR = 2
LANDED_STATE_NAMES = {0: "UNDEFINED", 1: "ON_GROUND", 2: "IN_AIR", 3: "TAKEOFF", 4: "LANDING"}
CMD_NAMES = {mavlink.MAV_CMD_DO_SET_MODE: "DO_SET_MODE", mavlink.MAV_CMD_GUIDED_CHANGE_SPEED: "GUIDED_CHANGE_SPEED",
             mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE: "GUIDED_CHANGE_ALTITUDE",
             mavlink.MAV_CMD_DO_REPOSITION: "DO_REPOSITION", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: "SET_MESSAGE_INTERVAL"}
RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
                5: "IN_PROGRESS", 6: "CANCELLED"}


class Phase(enum.Enum):
    CONNECTING = "CONNECTING"
    CHECKING = "CHECKING"
    STANDBY = "STANDBY"
    ENGAGED = "ENGAGED"
    HOLD = "HOLD"
    REFUSED = "REFUSED"


class _Pending:
    __slots__ = ("label", "resend", "sent_wall", "tries", "on_result")

    def __init__(self, label: str, resend: Callable[[], bool], sent_wall: float,
                 on_result: Callable[[int], None] | None):
        self.label, self.resend, self.sent_wall, self.tries, self.on_result = label, resend, sent_wall, 1, on_result


def _percentile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


class Companion:
    """The companion of one vehicle. ``step()`` is one loop iteration; ``run()`` loops until stopped."""

    def __init__(self, cfg: VehicleConfig, autopilot_uri: str, peers_uri: str | None = None, engage: bool = False,
                 log_dir: str | None = None, connect_timeout_s: float = 60.0,
                 link_factory=AutopilotLink, clock: Callable[[], float] = time.monotonic):
        self.cfg = cfg
        self.vid = cfg.vehicle_id
        self.clock = clock
        self.logs = CompanionLogs(log_dir)
        self.link = link_factory(autopilot_uri, self.vid, self.vid, self.logs.tlog_path)
        uri = peers_uri or cfg.peers.uri
        try:
            transport = make_transport(uri)
        except (PeerBusError, OSError) as exc:   # OSError: unknown host, address not on this host
            self.link.close()
            raise ConfigError("--peers" if peers_uri else "peers.uri", getattr(exc, "strerror", None) or str(exc),
                              "use relay:HOST:PORT, udp-bcast:PORT or udp-mcast:GROUP:PORT") from None
        self.bus = PeerBus(self.vid, transport, cfg.peers.swarm_ids, cfg.peers.timeout_s, cfg.peers.signing_key,
                           orbit_rate_hz=cfg.peers.rate_hz, global_position_rate_hz=cfg.peers.rate_hz)
        self.want_engage = engage
        self.connect_timeout_s = connect_timeout_s
        self.phase = Phase.CONNECTING
        self.refusal: str | None = None
        self.exit_code = EXIT_OK
        self.stop_requested = False
        now = clock()
        self.t0_wall = now
        self.next_hb_wall = now
        self.last_ap_hb_wall: float | None = None
        self.last_tel_wall: float | None = None
        self.check_started_wall = 0.0
        self.next_param_wall = 0.0
        self.ap_mode: int | None = None
        self.ap_type: int | None = None
        self.params: dict[str, float] = {}
        self.roll_limit_rad = math.radians(cfg.guidance.max_bank_deg)
        self.turn = TurnEfficiency()    # bank -> turn of this airframe, learnt in flight, kept across engagements
        self.armed: bool | None = None
        self.landed_state: int | None = None   # EXTENDED_SYS_STATE, when the autopilot sends it
        self.engage_pending: str | None = None  # GUIDED seen (or --engage) before the aircraft could be engaged
        self.not_airborne_said: str | None = None
        self.fallback_sent: tuple[float, float, float, bool] | None = None
        self.fallback_sent_t = -math.inf
        self.pending: dict[int, _Pending] = {}
        self.engage_requested = False
        self.link_lost_logged = False
        # autopilot state
        self.t_ap: float | None = None          # latest GLOBAL_POSITION_INT time, s
        self.last_tick_t: float | None = None
        self.yaw_rad: float | None = None
        self.gpi = None
        self.gpi_wall = 0.0
        # law state
        self.law: CoordinationLaw | None = None
        self.last_cmd: Command | None = None
        self.published = False
        self.speed_gate = SpeedGate(cfg.guidance.speed_deadband_mps)
        self.reposition_timer = Periodic(cfg.guidance.reposition_period_s)
        self.state_timer = Periodic(1.0)
        self.engaged_at: float | None = None
        # measurements
        self.ticks = 0
        self.stale = 0
        self.latencies_s: list[float] = []
        self.tick_cpu_s: list[float] = []
        self.cpu0 = time.process_time()
        # hardened intake (companion/intake.py): plausibility, stalls, mode confirmation
        g = cfg.guidance
        self.gate = TelemetryGate(cfg.params.airframe.v_max_mps + g.wind_margin_mps + SPEED_SLACK_MPS,
                                  g.link_timeout_s)
        self.mode_filter = ModeFilter(MODE_CONFIRM_S)
        self.landed_filter = ModeFilter(MODE_CONFIRM_S, confirm_first=True)   # EXTENDED_SYS_STATE, as the mode
        self.rejected: dict[str, int] = {}
        self._reject_logged: dict[str, float] = {}
        self.last_step_wall: float | None = None
        self.drop_batch = False
        self.stalls = 0
        self.positions_accepted = 0
        self.rates_requested = False
        self.logs.decision(None, "start", None, f"companion {self.vid} on {autopilot_uri}, peers {uri}",
                           engage=engage)

    # ------------------------------------------------------------------ helpers
    def _mode_name(self) -> str | None:
        return None if self.last_cmd is None else self.last_cmd.mode.name

    def say(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT to the autopilot (the GCS sees it through the autopilot's routing)."""
        self.link.statustext(("ORB%d: " % self.vid) + text, severity)

    def refuse(self, why: str) -> None:
        if self.phase is Phase.REFUSED:
            return
        self._restore_rates()           # before REFUSED ends the loop: the streams get their defaults back
        self.phase = Phase.REFUSED
        self.refusal = why
        self.exit_code = EXIT_FAIL
        self.logs.decision(self.t_ap, "refused", self._mode_name(), why)
        self.say("refused: " + why, mavlink.MAV_SEVERITY_ERROR)
        sys.stderr.write(f"orbit companion {self.vid}: refused: {why}\n")
        sys.stderr.flush()

    def _command(self, cmd_id: int, send: Callable[[], bool], on_result: Callable[[int], None] | None = None) -> None:
        send()
        self.pending[cmd_id] = _Pending(CMD_NAMES.get(cmd_id, str(cmd_id)), send, self.clock(), on_result)

    # ------------------------------------------------------------------ loop
    def run(self, max_wall_s: float | None = None) -> int:
        end = None if max_wall_s is None else self.clock() + max_wall_s
        try:
            while not self.stop_requested and self.phase is not Phase.REFUSED:
                if end is not None and self.clock() > end:
                    break
                self.link.wait(0.02)
                self.step()
        finally:
            self.close()
        return self.exit_code

    def step(self) -> None:
        msgs = self.link.recv_all()
        now = self.clock()
        # the gap between two receives (a stall anywhere in the loop, also between a step's start and its receive)
        gap = None if self.last_step_wall is None else now - self.last_step_wall
        self.last_step_wall = now
        # we stalled (SIGSTOP, swap, a long GC): what queued meanwhile is stale, never commanded from
        self.drop_batch = gap is not None and gap > self.cfg.guidance.link_timeout_s
        if self.drop_batch:
            self._stalled(f"companion loop stalled {gap:.2f} s (> {self.cfg.guidance.link_timeout_s:g} s): "
                          f"{len(msgs)} queued frames dropped")
        try:
            for m in msgs:
                try:
                    self.handle(m, now)
                except Exception as exc:  # noqa: BLE001 - a message we could not handle never stops us
                    self.logs.decision(self.t_ap, "internal_error", self._mode_name(), f"{m.get_type()}: {exc!r}")
        finally:
            self.drop_batch = False
        self.timers(now)

    def _stalled(self, why: str) -> None:
        """A stall (ours or the telemetry's): stop commanding now; fresh telemetry resumes (link_restored)."""
        self.stalls += 1
        self.logs.decision(self.t_ap, "stall", self._mode_name(), why, phase=self.phase.value)
        if self.phase is Phase.ENGAGED:
            self.phase = Phase.HOLD
            self.say("stall: holding", mavlink.MAV_SEVERITY_WARNING)

    def _reject(self, reason: str, detail: str) -> None:
        """An autopilot frame not taken: counted always, logged at most once per second per reason."""
        n = self.rejected[reason] = self.rejected.get(reason, 0) + 1
        now = self.clock()
        last = self._reject_logged.get(reason)
        if last is None or now - last >= REJECT_LOG_PERIOD_S:
            self._reject_logged[reason] = now
            self.logs.decision(self.t_ap, "rejected", self._mode_name(), f"{reason}: {detail}", reason_code=reason,
                               count=n)

    def _ap_clock(self, now: float) -> float:
        """Our best estimate of the autopilot's clock now (s)."""
        t = self.gate.ap_time(now)
        return now if t is None else t

    def timers(self, now: float) -> None:
        if now >= self.next_hb_wall:
            self.link.heartbeat()
            self.next_hb_wall = now + 1.0
        if self.phase is Phase.CONNECTING and now - self.t0_wall > self.connect_timeout_s:
            self.refuse(f"no autopilot heartbeat (sysid {self.vid}, component 1) in {self.connect_timeout_s:g} s")
            return
        if self.phase is Phase.CHECKING:
            if now - self.check_started_wall > PARAM_TIMEOUT_S:
                missing = [p for p in PARAMS_NEEDED if self._param(p) is None]
                self.refuse("no PARAM_VALUE for " + ", ".join(missing))
                return
            if now >= self.next_param_wall:
                self._request_params()
                self._check_params()
        for cmd_id, p in list(self.pending.items()):
            if now - p.sent_wall > ACK_TIMEOUT_S:
                if p.tries >= ACK_TRIES:
                    del self.pending[cmd_id]
                    self.logs.decision(self.t_ap, "command_refused", self._mode_name(), f"{p.label}: no COMMAND_ACK")
                    self.say(f"{p.label}: no ACK", mavlink.MAV_SEVERITY_WARNING)
                    if p.on_result:
                        p.on_result(-1)
                else:
                    p.tries += 1
                    p.sent_wall = now
                    p.resend()
        # link watchdog (wall clock: detects silence only; commanding stops with the telemetry)
        silent_tel = self.last_tel_wall is None or now - self.last_tel_wall > self.cfg.guidance.link_timeout_s
        silent_hb = self.last_ap_hb_wall is None or now - self.last_ap_hb_wall > HEARTBEAT_TIMEOUT_S
        if self.phase is Phase.ENGAGED and (silent_tel or silent_hb):
            self.phase = Phase.HOLD
            why = "no telemetry" if silent_tel else "no heartbeat"
            self.logs.decision(self.t_ap, "link_lost", self._mode_name(),
                               f"{why} for > {self.cfg.guidance.link_timeout_s:g} s: not commanding "
                               "(the autopilot loiters after its override timeout)")
            self.say("link lost: holding", mavlink.MAV_SEVERITY_WARNING)
        elif self.phase is Phase.STANDBY and silent_hb and not self.link_lost_logged:
            self.link_lost_logged = True
            self.logs.decision(self.t_ap, "link_lost", None, "no autopilot heartbeat")

    # ------------------------------------------------------------------ messages
    def handle(self, m, now: float) -> None:
        if m.get_srcSystem() != self.vid or m.get_srcComponent() != 1:
            return  # not our autopilot (one link may see every system)
        t = m.get_type()
        if t == "HEARTBEAT":
            self._heartbeat(m, now)
        elif self.phase is Phase.CONNECTING or self.phase is Phase.REFUSED:
            return
        elif t == "GLOBAL_POSITION_INT":
            self._position(m, now)
        elif t == "ATTITUDE":
            if all(math.isfinite(v) for v in (m.roll, m.yaw)):
                self.yaw_rad = m.yaw
        elif t == "PARAM_VALUE":
            name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode(errors="replace")
            name = name.rstrip("\x00")
            if math.isfinite(m.param_value):
                self.params[name] = float(m.param_value)
            if self.phase is Phase.CHECKING:
                self._check_params()
        elif t == "COMMAND_ACK":
            self._ack(m)
        elif t == "EXTENDED_SYS_STATE":
            self._landed(m, now)

    def _landed(self, m, now: float) -> None:
        """A landed state counts once it persists, as a mode does (one forged frame neither blocks nor
        allows an engagement)."""
        state = m.landed_state if m.landed_state in LANDED_STATE_NAMES else None
        confirmed, dropped = self.landed_filter.update(self.landed_state, state, self._ap_clock(now))
        if dropped is not None:
            self._reject("landed_unconfirmed", f"landed state {LANDED_STATE_NAMES.get(dropped, dropped)} in one "
                                               "EXTENDED_SYS_STATE, not confirmed by the next: ignored")
        if confirmed:
            self.landed_state = state

    def _heartbeat(self, m, now: float) -> None:
        if not is_autopilot_heartbeat(m, self.vid):
            return
        self.last_ap_hb_wall = now
        self.link_lost_logged = False
        armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if self.phase is Phase.CONNECTING:
            self.armed = armed
            self.ap_type = m.type
            self.logs.decision(None, "autopilot_found", None,
                               f"sysid {self.vid} type {m.type} autopilot {m.autopilot} mode {m.custom_mode}")
            if m.type != mavlink.MAV_TYPE_FIXED_WING:
                name = mavlink.enums["MAV_TYPE"][m.type].name if m.type in mavlink.enums["MAV_TYPE"] else str(m.type)
                self.refuse(f"autopilot is {name}, not MAV_TYPE_FIXED_WING")
                return
            if m.autopilot != mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
                self.refuse(f"autopilot firmware {m.autopilot} is not ArduPilot (MAV_AUTOPILOT_ARDUPILOTMEGA)")
                return
            self.ap_mode = m.custom_mode
            self.phase = Phase.CHECKING
            self.check_started_wall = now
            self._request_params()      # rates only once the parameters passed (_check_params)
            return
        # a change of mode or arming counts once it persists (a single forged heartbeat changes nothing)
        state = (m.custom_mode, armed)
        confirmed, dropped = self.mode_filter.update((self.ap_mode, self.armed), state, self._ap_clock(now))
        if dropped is not None:
            self._reject("mode_unconfirmed", f"{MODE_NAMES.get(dropped[0], dropped[0])}"
                                             f"{'' if dropped[1] else ' disarmed'} in a heartbeat, not confirmed by "
                                             "the next: ignored")
        old = self.ap_mode
        if confirmed:
            self.ap_mode, self.armed = state
        if state != (self.ap_mode, self.armed):
            return   # not (yet) confirmed
        if self.phase in (Phase.ENGAGED, Phase.HOLD) and m.custom_mode != GUIDED:
            self.disengage(f"autopilot left GUIDED (now {MODE_NAMES.get(m.custom_mode, m.custom_mode)})")
        elif self.phase in (Phase.ENGAGED, Phase.HOLD) and not self.armed:
            self.disengage("autopilot disarmed")
        elif self.phase is Phase.STANDBY and m.custom_mode == GUIDED and not self.engage_requested:
            if old != GUIDED:
                self.not_airborne_said = None      # a new GUIDED selection: say again why we can't engage
            self._try_engage("operator selected GUIDED" if old != GUIDED else "autopilot in GUIDED")

    def _rates(self) -> tuple[tuple[int, float], ...]:
        g = self.cfg.guidance
        return ((mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, g.rate_hz), (mavlink.MAVLINK_MSG_ID_ATTITUDE, g.rate_hz),
                (mavlink.MAVLINK_MSG_ID_VFR_HUD, 2.0), (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 1.0),
                (mavlink.MAVLINK_MSG_ID_HEARTBEAT, g.heartbeat_rate_hz))

    def _request_rates(self) -> None:
        """SET_MESSAGE_INTERVAL, sent only once the parameter checks passed (see _restore_rates)."""
        if self.rates_requested:
            return
        self.rates_requested = True
        for msg_id, hz in self._rates():
            # acks of SET_MESSAGE_INTERVAL are matched by command id only: log them, don't track
            self.link.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)
        self.logs.decision(self.t_ap, "rates_set", None, ", ".join(f"msg {i} at {hz:g} Hz" for i, hz in self._rates()))

    def _restore_rates(self) -> None:
        """Refusing after the rates were changed: give each stream back its default (interval 0 =
        default rate, MAVLink SET_MESSAGE_INTERVAL param2; -1 would disable it)."""
        if not self.rates_requested:
            return
        self.rates_requested = False
        for msg_id, _ in self._rates():
            self.link.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 0)
        self.logs.decision(self.t_ap, "rates_restored", None, "SET_MESSAGE_INTERVAL 0 (default) for every stream")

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
            self.refuse(f"ROLL_LIMIT_DEG {roll_lim:g} < {need:.1f} deg needed (omega_max {a.omega_max_radps:g} rad/s "
                        f"at v_max {a.v_max_mps:g} + wind margin {g.wind_margin_mps:g} m/s)")
            return
        lo, hi = self._param("AIRSPEED_MIN"), self._param("AIRSPEED_MAX")
        if not (lo <= a.v_min_mps and a.v_max_mps <= hi):
            self.refuse(f"AIRSPEED_MIN..AIRSPEED_MAX = {lo:g}..{hi:g} m/s does not contain "
                        f"[v_min, v_max] = [{a.v_min_mps:g}, {a.v_max_mps:g}]")
            return
        self.roll_limit_rad = math.radians(min(roll_lim, g.max_bank_deg))
        wp = self.params.get("WP_LOITER_RAD")
        self._request_rates()           # the checks passed: now the telemetry rates (restored on a refusal)
        self.phase = Phase.STANDBY
        self.logs.decision(self.t_ap, "ready", None,
                           f"ROLL_LIMIT_DEG {roll_lim:g} (need {need:.1f}), airspeed {lo:g}..{hi:g}, "
                           f"WP_LOITER_RAD {'not reported' if wp is None else f'{wp:g}'}; "
                           f"bank cap {math.degrees(self.roll_limit_rad):.1f} deg")
        self.say("ready")
        if self.ap_mode == GUIDED:
            self._try_engage("autopilot in GUIDED")
        elif self.want_engage:
            self._try_engage("--engage")

    def airborne_problem(self) -> str | None:
        """Why this aircraft must not be engaged now (None: armed and in the air).

        ArduPlane accepts GUIDED, and then every guided command, while disarmed on the ground: the
        companion must not "fly" a parked aircraft."""
        if self.gpi is None:
            return "no position from the autopilot yet"
        if not self.armed:
            return "autopilot disarmed"
        if self.landed_state is not None and self.landed_state != 0:
            if self.landed_state != MAV_LANDED_STATE_IN_AIR:
                return f"autopilot reports {LANDED_STATE_NAMES[self.landed_state]}, not IN_AIR"
            return None
        rel_alt = self.gpi.relative_alt / 1000.0
        vg = math.hypot(self.gpi.vx, self.gpi.vy) / 100.0
        v_min = self.cfg.params.airframe.v_min_mps
        if rel_alt < ENGAGE_MIN_REL_ALT_M or vg < ENGAGE_MIN_SPEED_FRACTION * v_min:
            return (f"not flying: {rel_alt:.0f} m above home at {vg:.1f} m/s (need >= {ENGAGE_MIN_REL_ALT_M:g} m "
                    f"and >= {ENGAGE_MIN_SPEED_FRACTION * v_min:.1f} m/s)")
        return None

    def _try_engage(self, why: str) -> None:
        """Engage (or, with --engage, ask for GUIDED) only an armed aircraft in the air with a position;
        otherwise wait, say why once, and retry on every new position."""
        problem = self.airborne_problem()
        if problem is not None:
            self.engage_pending = why
            if self.not_airborne_said != problem and self.gpi is not None:
                self.not_airborne_said = problem
                self.logs.decision(self.t_ap, "engage_refused", None, f"{why}: not engaging: {problem}")
                self.say("not engaging: " + problem, mavlink.MAV_SEVERITY_WARNING)
            return
        self.engage_pending = None
        self.not_airborne_said = None
        if self.ap_mode == GUIDED:
            self.engage(why)
        elif why == "--engage" and self.want_engage:
            self.want_engage = False      # asked once: a pilot who leaves GUIDED is never overridden
            self._request_guided()

    def _request_guided(self) -> None:
        self.engage_requested = True
        self.logs.decision(self.t_ap, "engage_requested", None, "--engage: asking for GUIDED (DO_SET_MODE)")

        def result(r: int) -> None:
            self.engage_requested = False
            if r == 0:
                self.ap_mode = GUIDED
                if self.phase is Phase.STANDBY:
                    self._try_engage("GUIDED accepted (--engage)")
            else:
                self.logs.decision(self.t_ap, "engage_refused", None, f"DO_SET_MODE GUIDED: {RESULT_NAMES.get(r, r)}")

        self._command(mavlink.MAV_CMD_DO_SET_MODE,
                      lambda: self.link.command_long(mavlink.MAV_CMD_DO_SET_MODE,
                                                     mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED), result)

    def _ack(self, m) -> None:
        if m.target_system not in (0, self.vid):
            return
        cmd, res = m.command, m.result
        if res == mavlink.MAV_RESULT_IN_PROGRESS:
            return
        p = self.pending.pop(cmd, None)
        label = CMD_NAMES.get(cmd, str(cmd))
        if res != mavlink.MAV_RESULT_ACCEPTED:
            self.logs.decision(self.t_ap, "command_refused", self._mode_name(), f"{label}: {RESULT_NAMES.get(res, res)}")
            self.say(f"{label} {RESULT_NAMES.get(res, res)}", mavlink.MAV_SEVERITY_WARNING)
        elif p is not None:
            self.logs.decision(self.t_ap, "command_ack", self._mode_name(), f"{label}: ACCEPTED")
        if p is not None and p.on_result:
            p.on_result(res)

    # ------------------------------------------------------------------ engagement
    def engage(self, why: str) -> None:
        self.phase = Phase.ENGAGED
        self.law = CoordinationLaw(self.vid, self.cfg.params)   # every engagement starts the law afresh
        self.last_cmd = None
        self.published = False
        self.speed_gate.reset()
        self.reposition_timer.reset()
        self.fallback_sent, self.fallback_sent_t = None, -math.inf
        self.state_timer.reset()
        self.last_tick_t = None
        self.engaged_at = self.t_ap
        self.logs.decision(self.t_ap, "engaged", None, why)
        self.logs.engage(self.t_ap, self.vid, {"airframe": asdict(self.cfg.params.airframe),
                                               "circle": {"radius_m": self.cfg.params.circle.radius_m},
                                               "coordination": asdict(self.cfg.params.coordination)})
        self.say("engaged: " + why)
        alt = self.cfg.mission.alt_m
        self._command(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
                      lambda: self.link.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
                                                    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                                    p3=self.cfg.guidance.climb_rate_mps, z=alt))

    def disengage(self, why: str) -> None:
        self.phase = Phase.STANDBY
        mode = self._mode_name()
        self.law = None
        self.pending.pop(mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, None)
        self.pending.pop(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, None)
        self.pending.pop(mavlink.MAV_CMD_DO_REPOSITION, None)
        self.logs.decision(self.t_ap, "disengaged", mode, why)
        self.say("disengaged: " + why, mavlink.MAV_SEVERITY_WARNING)
        # ORB_ST -1: "not engaged" (ground stations and the SITL truth stop showing a law state)
        self.link.named_value_int("ORB_ST", -1, int((self.t_ap or 0.0) * 1000))

    # ------------------------------------------------------------------ telemetry -> tick
    def _position(self, m, now: float) -> None:
        t = m.time_boot_ms / 1000.0
        lat, lon = m.lat / 1e7, m.lon / 1e7
        if not (-90 <= lat <= 90 and -180 <= lon <= 180) or (m.lat == 0 and m.lon == 0):
            self.stale += 1
            self._reject("invalid_position", f"lat/lon {lat}, {lon}")
            return
        if self.drop_batch:
            self._reject("stale", "queued while the companion stalled")
            return
        x, y, _ = enu_from_geodetic(lat, lon, 0.0, self.cfg.origin)
        v = self.gate.judge(t, x, y, now)
        if v.action == "drop":
            if v.reason == "duplicate":
                self.stale += 1   # clock stopped (or a duplicate): no new state, no tick
                return
            self._reject(v.reason, v.detail)
            if v.reason == "stale" and self.phase is Phase.ENGAGED:
                self._stalled(f"stale telemetry: {v.detail}")
            return
        if v.action == "reboot":
            self.logs.decision(t, "clock_fault", self._mode_name(),
                               f"autopilot clock went back {self.t_ap:.3f} -> {t:.3f} s (reboot): {v.detail}")
            self.t_ap = t
            self.last_tick_t = None
            if self.phase in (Phase.ENGAGED, Phase.HOLD):
                self.disengage("autopilot clock went back")
            return
        if v.action == "resync":
            self.logs.decision(t, "telemetry_resync", self._mode_name(), f"{v.reason}: {v.detail}")
        self.positions_accepted += 1
        self.t_ap = t
        self.gpi, self.gpi_wall = m, now
        self.last_tel_wall = now
        if self.phase is Phase.HOLD:
            # The aircraft flew the autopilot's fallback meanwhile: no stale plan. A fresh law
            # re-enters through the join protocol from where the aircraft really is.
            self.logs.decision(t, "link_restored", self._mode_name(),
                               "telemetry back, still GUIDED: re-entering through the join protocol")
            self.say("link restored: re-joining")
            self.phase = Phase.STANDBY
            self.engage_pending = "link restored"
        if self.phase is Phase.STANDBY and self.engage_pending is not None:
            self._try_engage(self.engage_pending)
        if self.phase is not Phase.ENGAGED:
            return
        if not self.gate.ever_rated:
            return   # the autopilot clock's rate is not known yet (0.5 s of telemetry): no staleness check, no tick
        if self.last_tick_t is not None and t - self.last_tick_t < 0.9 / self.cfg.guidance.rate_hz:
            return
        if self.last_tick_t is not None and t - self.last_tick_t > OVERRIDE_LAPSE_S:
            # No setpoint for longer than the autopilot holds its override (a cut too short for the
            # wall-clock watchdog, e.g. in SITL faster than real time): its fallback flew the aircraft.
            self.logs.decision(t, "telemetry_gap", self._mode_name(),
                               f"{t - self.last_tick_t:.1f} s without a tick (> {OVERRIDE_LAPSE_S:g} s override): "
                               "re-joining through the join protocol")
            self.say("telemetry gap: re-joining", mavlink.MAV_SEVERITY_WARNING)
            self.engage("telemetry gap: re-joining")
        self.last_tick_t = t
        self.tick(m, t, now)

    def _late(self, rx_wall: float) -> bool:
        """Stalled since this telemetry was received (a stop in the middle of a batch or of a tick):
        its setpoint is not sent, and what is left of the batch is dropped as stale too."""
        late = self.clock() - rx_wall
        if late <= self.cfg.guidance.link_timeout_s:
            return False
        self.drop_batch = True
        self._stalled(f"companion stalled {late:.2f} s after receiving the telemetry of this tick (> "
                      f"{self.cfg.guidance.link_timeout_s:g} s): its setpoint not sent, the rest of the batch dropped")
        return True

    def tick(self, m, t: float, rx_wall: float) -> None:
        if self._late(rx_wall):
            return
        c0 = time.process_time()
        x, y, _ = enu_from_geodetic(m.lat / 1e7, m.lon / 1e7, 0.0, self.cfg.origin)
        vn, ve = m.vx / 100.0, m.vy / 100.0
        course, vg = course_and_speed(vn, ve)
        heading = yaw_to_theta(self.yaw_rad) if self.yaw_rad is not None else course
        if vg < 1.0:
            course = heading
        own = OwnState(x, y, course, vg)
        self.bus.poll(t)
        for ev in self.bus.drain_events():
            self.logs.decision(t, ev.kind, self._mode_name(), ev.detail, peer=ev.uav_id)
        peers = self.bus.peers(t)
        cmd = self.law.update(own, peers, t)
        crab = wrap_pi(course - heading)
        self.turn.update(t, course, vg, crab)
        phi = clamp_bank(self.turn.bank(vg, cmd.omega_radps, crab), self.roll_limit_rad)
        self.turn.commanded(phi)
        t_ms = m.time_boot_ms
        q = roll_quaternion(phi)
        if self._late(rx_wall):      # checked again just before the send: a stop inside the tick
            return
        self.link.attitude_target(t_ms, q, ATTITUDE_TYPE_MASK)
        self.latencies_s.append(self.clock() - rx_wall)
        changed = self.last_cmd is None or cmd.mode is not self.last_cmd.mode
        if cmd.transitioned or changed:
            self.logs.decision(t, "transition", cmd.mode.name, cmd.reason, own=own_row(own), peers=peer_rows(peers),
                               cmd=[cmd.v_mps, cmd.omega_radps])
            if changed:
                self.say(f"{cmd.mode.name}: {cmd.reason}")
        if changed or self.state_timer.due(t):
            self.link.named_value_int("ORB_ST", int(cmd.mode), t_ms)
        self.last_cmd = cmd
        v = self.speed_gate.due(cmd.v_mps, t)
        if v is not None:
            self._command(mavlink.MAV_CMD_GUIDED_CHANGE_SPEED,
                          lambda v=v: self.link.command_int(mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0, p1=0, p2=v, p3=0),
                          lambda r, t=t: None if r == 0 else self.speed_gate.refused(t))
        self._fallback(own, t)
        if math.isfinite(cmd.anchor_x_m) and math.isfinite(cmd.anchor_y_m):
            try:
                self.bus.publish(time_s=t, x_m=x, y_m=y, theta_rad=course, mode=cmd.mode, anchor_x_m=cmd.anchor_x_m,
                                 anchor_y_m=cmd.anchor_y_m, slot_rad=cmd.slot_rad, v_mps=min(vg, 200.0),
                                 lat_deg=m.lat / 1e7, lon_deg=m.lon / 1e7, alt_msl_m=m.alt / 1000.0,
                                 relative_alt_m=m.relative_alt / 1000.0, vn_mps=vn, ve_mps=ve, vd_mps=m.vz / 100.0,
                                 heading_deg=None if m.hdg == 65535 else m.hdg / 100.0, force=not self.published)
                self.published = True
            except PeerBusError as exc:
                self.logs.decision(t, "publish_failed", cmd.mode.name, str(exc))
        self.logs.tick(t, own, peers, cmd, phi)
        self.ticks += 1
        self.tick_cpu_s.append(time.process_time() - c0)
        if len(self.latencies_s) > 200_000:
            del self.latencies_s[:100_000], self.tick_cpu_s[:100_000]

    def _fallback(self, own: OwnState, t: float) -> None:
        """Keep the autopilot's own fallback loiter (DO_REPOSITION: centre, radius, direction) on the
        circle the law is flying (:meth:`CoordinationLaw.fallback_loiter`), so when the override
        lapses the aircraft goes on along its planned path instead of turning onto a stale point.
        Sent when the circle changes or its centre moved ``REPOSITION_MOVE_FRACTION * R_l`` (at most
        once a second), and refreshed every ``guidance.reposition_period_s``."""
        fb = self.law.fallback_loiter(own, FALLBACK_LOOKAHEAD_S)
        if not all(math.isfinite(v) for v in fb[:3]):
            return    # never send a non-finite command: the real ArduPlane SITL aborts on NaN arguments
        last = self.fallback_sent
        if last is not None and t - self.fallback_sent_t < 1.0:
            return
        moved = (last is None or last[2:] != fb[2:]
                 or math.hypot(fb[0] - last[0], fb[1] - last[1]) > REPOSITION_MOVE_FRACTION * self.cfg.params.r_l_m)
        if not moved and not self.reposition_timer.due(t):
            return
        if moved:
            self.reposition_timer.reset()
            self.reposition_timer.due(t)
        self.fallback_sent, self.fallback_sent_t = fb, t
        cx, cy, r, ccw = fb
        lat, lon, _ = geodetic_from_enu(cx, cy, 0.0, self.cfg.origin)
        alt = self.cfg.mission.alt_m
        self._command(mavlink.MAV_CMD_DO_REPOSITION,
                      lambda: self.link.command_int(mavlink.MAV_CMD_DO_REPOSITION, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                                    p1=-1, p2=0, p3=r, p4=1 if ccw else 0, x=round(lat * 1e7),
                                                    y=round(lon * 1e7), z=alt))

    # ------------------------------------------------------------------ end
    def stats(self) -> dict:
        cpu = time.process_time() - self.cpu0
        return {"ticks": self.ticks, "stale_positions": self.stale,
                "latency_p50_ms": None if not self.latencies_s else round(1e3 * _percentile(self.latencies_s, 0.5), 3),
                "latency_p99_ms": None if not self.latencies_s else round(1e3 * _percentile(self.latencies_s, 0.99), 3),
                "tick_cpu_p50_ms": None if not self.tick_cpu_s else round(1e3 * _percentile(self.tick_cpu_s, 0.5), 3),
                "process_cpu_s": round(cpu, 3),
                "process_cpu_per_tick_ms": round(1e3 * cpu / self.ticks, 3) if self.ticks else None,
                "rx_frames": self.link.rx_frames, "bad_frames": self.link.bad_frames, "tx_frames": self.link.tx_frames,
                "link_rejections": dict(getattr(self.link, "rejected", {})), "intake_rejections": dict(self.rejected),
                "stalls": self.stalls, "positions_accepted": self.positions_accepted,
                "peer_rejections": self.bus.rejections(), "peers_sent": self.bus.sent,
                "t_engaged_s": self.engaged_at, "t_last_s": self.t_ap}

    def close(self) -> None:
        self.logs.decision(self.t_ap, "stats", self._mode_name(), "", **self.stats())
        self.logs.decision(self.t_ap, "stop", self._mode_name(), self.refusal or "stopped", phase=self.phase.value)
        self.link.close()
        self.bus.close()
        self.logs.close()


# ----------------------------------------------------------------------------- CLI

def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    from .argcheck import integer, real
    p.add_argument("--config", required=True, help="vehicle YAML, or a swarm YAML with --id")
    p.add_argument("--id", type=integer(1, 250, example="1"), default=None, help="vehicle id (sysid) in a swarm file")
    p.add_argument("--autopilot", default=None,
                   help="autopilot connection: udpin:0.0.0.0:14550, udpout:HOST:PORT, tcp:HOST:PORT, /dev/ttyAMA0,921600 "
                        "(default: vehicle.autopilot of the config)")
    p.add_argument("--peers", default=None, help="peer bus URI (default: peers.uri of the config)")
    p.add_argument("--engage", action="store_true", help="ask the autopilot for GUIDED once ready")
    p.add_argument("--log-dir", default=None,
                   help="write decisions.jsonl, inputs.jsonl and autopilot.tlog here (default logs/uav<ID>)")
    p.add_argument("--connect-timeout-s", type=real(0, 86400, lo_open=True, example="60"), default=60.0,
                   help="give up when no autopilot heartbeat arrives within this (wall s; default 60)")
    return p


def run(args: argparse.Namespace) -> int:
    cfg = load_vehicle_config(args.config, args.id)
    uri = args.autopilot or cfg.autopilot_uri
    if uri is None:
        raise ConfigError("--autopilot", "no autopilot connection given", "add --autopilot or vehicle.autopilot")
    from .link import parse_autopilot_uri
    parse_autopilot_uri(uri)
    from .argcheck import out_dir
    log_dir = out_dir(args.log_dir if args.log_dir is not None else f"logs/uav{cfg.vehicle_id}", "--log-dir")  # always log
    comp = Companion(cfg, uri, args.peers, args.engage, log_dir, args.connect_timeout_s)
    from .status import attach
    attach(comp)   # live status and events on stdout (companion/status.py)

    def _stop(signum, frame):  # noqa: ARG001
        comp.stop_requested = True

    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return comp.run()
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="orbit companion", description=__doc__.splitlines()[0])
    add_arguments(p)
    args = p.parse_args(argv)
    try:
        return run(args)
    except ConfigError as exc:
        sys.stderr.write(f"orbit companion: error: {exc}\n")
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
