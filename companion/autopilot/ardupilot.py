"""ArduPlane backend of the companion's autopilot interface (:mod:`.base`), on pymavlink.

The message-level part of ``orbit companion`` for ArduPlane: it finds and checks the autopilot
(its own HEARTBEAT: sysid, component 1, MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_ARDUPILOTMEGA; then
PARAM_VALUE of ROLL_LIMIT_DEG and AIRSPEED_MIN/MAX, aliases LIM_ROLL_CD and ARSPD_FBW_MIN/MAX, and
WP_LOITER_RAD), asks for the telemetry rates once the checks passed (restored on a refusal), turns
each accepted GLOBAL_POSITION_INT into an :class:`AutopilotState` through the hardened intake
(:mod:`.intake`: plausibility, clock, stalls; a mode change counts once a second heartbeat confirms
it), and sends what the loop decides: the bank for the law's turn rate (:class:`TurnEfficiency`)
as SET_ATTITUDE_TARGET, GUIDED_CHANGE_SPEED on change (:class:`SpeedGate`), GUIDED_CHANGE_ALTITUDE at
engagement, DO_REPOSITION for the fallback loiter, DO_SET_MODE GUIDED for ``--engage``. Commands
are resent without a COMMAND_ACK (:data:`ACK_TIMEOUT_S`, :data:`ACK_TRIES`).

Wall clock: only to detect silence (heartbeat, ACK, parameter and connect timeouts) and for our
1 Hz HEARTBEAT. Everything the law sees is on the autopilot's ``time_boot_ms``.
"""
from __future__ import annotations

import math
from typing import Callable

from ..geo import enu_from_geodetic, yaw_to_theta
from .base import AutopilotInfo, AutopilotState
from .intake import SPEED_SLACK_MPS, ModeFilter, TelemetryGate
from .ardupilot_commands import GUIDED, OVERRIDE_LAPSE_S, PARAMS_NEEDED, ArduPlaneCommands, _Pending
from .link import AutopilotLink, is_autopilot_heartbeat, mavlink
from .setpoints import SpeedGate, TurnEfficiency

MODE_NAMES = {0: "MANUAL", 1: "CIRCLE", 2: "STABILIZE", 3: "TRAINING", 4: "ACRO", 5: "FBWA", 6: "FBWB", 7: "CRUISE",
              8: "AUTOTUNE", 10: "AUTO", 11: "RTL", 12: "LOITER", 13: "TAKEOFF", 15: "GUIDED"}
PARAM_TIMEOUT_S = 10.0         # wall: all parameters must have arrived by then
HEARTBEAT_TIMEOUT_S = 3.0      # wall: autopilot heartbeat silence = link lost
MODE_CONFIRM_S = 0.5           # autopilot s: a new mode must persist over 2 consecutive heartbeats this far apart
REJECT_LOG_PERIOD_S = 1.0      # wall: each intake rejection reason is logged at most this often (all are counted)
#: ArduPlane holds the last attitude override 3 s (fixed, no GUID_TIMEOUT on Plane), then loiters the
#: guided point: the fallback circle is planned for where the aircraft will be then (3 s plus half a refresh)
FALLBACK_LOOKAHEAD_S = 3.5
#: engage only an aircraft in the air: armed, and EXTENDED_SYS_STATE says IN_AIR or, when the autopilot
#: does not send it, this high above home and this fast (fraction of v_min)
ENGAGE_MIN_REL_ALT_M = 10.0
ENGAGE_MIN_SPEED_FRACTION = 0.7
MAV_LANDED_STATE_IN_AIR = 2
LANDED_STATE_NAMES = {0: "UNDEFINED", 1: "ON_GROUND", 2: "IN_AIR", 3: "TAKEOFF", 4: "LANDING"}


class ArduPlaneAutopilot(ArduPlaneCommands):
    """One ArduPlane, polled by the companion's loop (:class:`companion.loop.Companion`).

    ``poll(now, stale)`` reads what arrived and returns ``(kind, payload)`` items: ``("ready", info)``
    once the checks passed, ``("state", AutopilotState)`` per accepted position, ``("stale", why)``
    for stalled telemetry, ``("reboot", why)`` when the autopilot clock went back. ``phase`` is
    ``connecting``, ``checking``, ``ready`` or ``refused`` (then ``refusal`` says why);
    ``switch_to = "px4"`` when the heartbeat is PX4's and ``allow_px4`` (``autopilot_type: auto``)."""

    kind = "ardupilot"
    guided_mode = "GUIDED"
    switch_to: str | None = None
    override_lapse_s = OVERRIDE_LAPSE_S
    fallback_lookahead_s = FALLBACK_LOOKAHEAD_S

    def __init__(self, cfg, uri: str, *, log: Callable[..., None], say: Callable[..., None],
                 clock: Callable[[], float], tlog_path: str | None, connect_timeout_s: float,
                 link_factory=AutopilotLink, allow_px4: bool = False):
        self.cfg, self.vid, self.clock, self.log, self.say = cfg, cfg.vehicle_id, clock, log, say
        self.link = link_factory(uri, self.vid, self.vid, tlog_path)
        self.connect_timeout_s, self.allow_px4 = connect_timeout_s, allow_px4
        self.phase = "connecting"
        self.refusal: str | None = None
        self.info: AutopilotInfo | None = None
        now = clock()
        self.t0_wall = now
        self.next_hb_wall = now
        self.last_hb_wall: float | None = None
        self.check_started_wall = 0.0
        self.next_param_wall = 0.0
        self.ap_mode: int | None = None
        self.armed: bool | None = None
        self.landed_state: int | None = None
        self.yaw_rad: float | None = None
        self.params: dict[str, float] = {}
        self.roll_limit_rad = math.radians(cfg.guidance.max_bank_deg)
        self.turn = TurnEfficiency()    # bank -> turn of this airframe, learnt in flight, kept across engagements
        self.speed_gate = SpeedGate(cfg.guidance.speed_deadband_mps)
        self.pending: dict[int, _Pending] = {}
        self.rates_requested = False
        self.flying = False             # latched by the height/speed test when EXTENDED_SYS_STATE is not sent
        g = cfg.guidance
        self.gate = TelemetryGate(cfg.params.airframe.v_max_mps + g.wind_margin_mps + SPEED_SLACK_MPS,
                                  g.link_timeout_s)
        self.mode_filter = ModeFilter(MODE_CONFIRM_S)
        self.landed_filter = ModeFilter(MODE_CONFIRM_S, confirm_first=True)   # EXTENDED_SYS_STATE, as the mode
        self.rejected: dict[str, int] = {}
        self._reject_logged: dict[str, float] = {}
        self.t_ap: float | None = None
        self._out: list = []
        self.batch_size = 0
        self.stale_positions = 0

    # ------------------------------------------------------------------ loop side
    def wait(self, timeout_s: float) -> None:
        self.link.wait(timeout_s)

    def poll(self, now: float, stale: bool = False) -> list:
        """Handle every frame queued on the link; ``stale``: we stalled, no position is taken."""
        msgs = self.link.recv_all()
        self.batch_size = len(msgs)
        for m in msgs:
            try:
                self._handle(m, now, stale)
            except Exception as exc:  # noqa: BLE001 - a message we could not handle never stops us
                self.log("internal_error", f"{m.get_type()}: {exc!r}")
        out, self._out = self._out, []
        return out

    def timers(self, now: float) -> None:
        if now >= self.next_hb_wall:
            self.link.heartbeat()
            self.next_hb_wall = now + 1.0
        if self.phase == "connecting" and now - self.t0_wall > self.connect_timeout_s:
            self._refuse(f"no autopilot heartbeat (sysid {self.vid}, component 1) in {self.connect_timeout_s:g} s")
            return
        if self.phase == "checking":
            if now - self.check_started_wall > PARAM_TIMEOUT_S:
                self._refuse("no PARAM_VALUE for " + ", ".join(p for p in PARAMS_NEEDED if self._param(p) is None))
                return
            if now >= self.next_param_wall:
                self._request_params()
                self._check_params()
        self._retry_commands(now)

    def heartbeat_silent(self, now: float) -> bool:
        return self.last_hb_wall is None or now - self.last_hb_wall > HEARTBEAT_TIMEOUT_S

    def tick_ready(self) -> bool:
        """False until the autopilot clock's rate is known (0.5 s of telemetry): no staleness check yet."""
        return self.gate.ever_rated

    # ------------------------------------------------------------------ messages
    def _handle(self, m, now: float, stale: bool) -> None:
        if m.get_srcSystem() != self.vid or m.get_srcComponent() != 1:
            return  # not our autopilot (one link may see every system)
        t = m.get_type()
        if t == "HEARTBEAT":
            self._heartbeat(m, now)
        elif self.phase in ("connecting", "refused") or self.switch_to:
            return
        elif t == "GLOBAL_POSITION_INT":
            self._position(m, now, stale)
        elif t == "ATTITUDE":
            if all(math.isfinite(v) for v in (m.roll, m.yaw)):
                self.yaw_rad = m.yaw
        elif t == "PARAM_VALUE":
            name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode(errors="replace")
            name = name.rstrip("\x00")
            if math.isfinite(m.param_value):
                self.params[name] = float(m.param_value)
            if self.phase == "checking":
                self._check_params()
        elif t == "COMMAND_ACK":
            self._ack(m)
        elif t == "EXTENDED_SYS_STATE":
            self._landed(m, now)

    def _landed(self, m, now: float) -> None:
        """A landed state counts once it persists, as a mode does (one forged frame neither blocks nor
        allows an engagement)."""
        state = m.landed_state if m.landed_state in LANDED_STATE_NAMES else None
        t_ap = self.gate.ap_time(now)
        confirmed, dropped = self.landed_filter.update(self.landed_state, state, now if t_ap is None else t_ap)
        if dropped is not None:
            self._reject("landed_unconfirmed", f"landed state {LANDED_STATE_NAMES.get(dropped, dropped)} in one "
                                               "EXTENDED_SYS_STATE, not confirmed by the next: ignored")
        if confirmed:
            self.landed_state = state

    def _heartbeat(self, m, now: float) -> None:
        if not is_autopilot_heartbeat(m, self.vid) or self.phase == "refused" or self.switch_to:
            return
        self.last_hb_wall = now
        armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if self.phase == "connecting":
            self.armed = armed
            self.log("autopilot_found", f"sysid {self.vid} type {m.type} autopilot {m.autopilot} mode {m.custom_mode}")
            if m.type != mavlink.MAV_TYPE_FIXED_WING:
                name = mavlink.enums["MAV_TYPE"][m.type].name if m.type in mavlink.enums["MAV_TYPE"] else str(m.type)
                self._refuse(f"autopilot is {name}, not MAV_TYPE_FIXED_WING")
                return
            if m.autopilot == mavlink.MAV_AUTOPILOT_PX4 and self.allow_px4:
                self.switch_to = "px4"
                return
            if m.autopilot != mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
                self._refuse(f"autopilot firmware {m.autopilot} is not ArduPilot (MAV_AUTOPILOT_ARDUPILOTMEGA)")
                return
            self.ap_mode = m.custom_mode
            self.phase = "checking"
            self.check_started_wall = now
            self._request_params()      # rates only once the parameters passed (_check_params)
            return
        # a change of mode or arming counts once it persists (a single forged heartbeat changes nothing)
        state = (m.custom_mode, armed)
        t_ap = self.gate.ap_time(now)
        confirmed, dropped = self.mode_filter.update((self.ap_mode, self.armed), state, now if t_ap is None else t_ap)
        if dropped is not None:
            self._reject("mode_unconfirmed", f"{MODE_NAMES.get(dropped[0], dropped[0])}"
                                             f"{'' if dropped[1] else ' disarmed'} in a heartbeat, not confirmed by "
                                             "the next: ignored")
        if confirmed:
            self.ap_mode, self.armed = state
            if not self.armed:
                self.flying = False

    def _position(self, m, now: float, stale: bool) -> None:
        t = m.time_boot_ms / 1000.0
        lat, lon = m.lat / 1e7, m.lon / 1e7
        if not (-90 <= lat <= 90 and -180 <= lon <= 180) or (m.lat == 0 and m.lon == 0):
            self._reject("invalid_position", f"lat/lon {lat}, {lon}", stale=True)
            return
        if stale:
            self._reject("stale", "queued while the companion stalled")
            return
        x, y, _ = enu_from_geodetic(lat, lon, 0.0, self.cfg.origin)
        v = self.gate.judge(t, x, y, now)
        if v.action == "drop":
            if v.reason == "duplicate":
                self.stale_positions += 1      # clock stopped (or a duplicate): no new state, no tick
                return
            self._reject(v.reason, v.detail)
            if v.reason == "stale":
                self._out.append(("stale", f"stale telemetry: {v.detail}"))
            return
        if v.action == "reboot":
            self.log("clock_fault", f"autopilot clock went back {self.t_ap:.3f} -> {t:.3f} s (reboot): {v.detail}")
            self.t_ap = t
            self._out.append(("reboot", "autopilot clock went back"))
            return
        if v.action == "resync":
            self.log("telemetry_resync", f"{v.reason}: {v.detail}")
        self.t_ap = t
        self._out.append(("state", self._state(m, t, now)))

    def _state(self, m, t: float, now: float) -> AutopilotState:
        vn, ve = m.vx / 100.0, m.vy / 100.0
        problem = self._airborne_problem(bool(self.armed), m.relative_alt / 1000.0, math.hypot(vn, ve))
        if problem is None:
            self.flying = True
        return AutopilotState(
            t_s=t, lat_deg=m.lat / 1e7, lon_deg=m.lon / 1e7, alt_msl_m=m.alt / 1000.0, rel_alt_m=m.relative_alt / 1000.0,
            vn_mps=vn, ve_mps=ve, vd_mps=m.vz / 100.0,
            heading_rad=yaw_to_theta(self.yaw_rad) if self.yaw_rad is not None else None,
            armed=bool(self.armed), in_air=problem is None, mode=MODE_NAMES.get(self.ap_mode, str(self.ap_mode)),
            guided=self.ap_mode == GUIDED, wall_s=now, heading_deg=None if m.hdg == 65535 else m.hdg / 100.0)

    def airborne_problem(self, st: AutopilotState) -> str | None:
        """Why this aircraft must not be engaged now (None: armed and in the air).

        ArduPlane accepts GUIDED, and then every guided command, while disarmed on the ground: the
        companion must not "fly" a parked aircraft. Without EXTENDED_SYS_STATE, "in the air" is
        latched once the aircraft was high and fast enough (a headwind never disengages it)."""
        return self._airborne_problem(st.armed, st.rel_alt_m, st.ground_speed_mps)

    def _airborne_problem(self, armed: bool, rel_alt_m: float, vg_mps: float) -> str | None:
        if not armed:
            return "autopilot disarmed"
        if self.landed_state is not None and self.landed_state != 0:
            if self.landed_state != MAV_LANDED_STATE_IN_AIR:
                return f"autopilot reports {LANDED_STATE_NAMES[self.landed_state]}, not IN_AIR"
            return None
        if self.flying:
            return None
        v_min = self.cfg.params.airframe.v_min_mps
        if rel_alt_m < ENGAGE_MIN_REL_ALT_M or vg_mps < ENGAGE_MIN_SPEED_FRACTION * v_min:
            return (f"not flying: {rel_alt_m:.0f} m above home at {vg_mps:.1f} m/s (need >= "
                    f"{ENGAGE_MIN_REL_ALT_M:g} m and >= {ENGAGE_MIN_SPEED_FRACTION * v_min:.1f} m/s)")
        return None

    def request_problem(self, st: AutopilotState) -> str | None:
        return None       # GUIDED may be asked for as soon as the aircraft is in the air

    def _reject(self, reason: str, detail: str, stale: bool = False) -> None:
        """An autopilot frame not taken: counted always, logged at most once per second per reason."""
        if stale:
            self.stale_positions += 1
        n = self.rejected[reason] = self.rejected.get(reason, 0) + 1
        now = self.clock()
        last = self._reject_logged.get(reason)
        if last is None or now - last >= REJECT_LOG_PERIOD_S:
            self._reject_logged[reason] = now
            self.log("rejected", f"{reason}: {detail}", reason_code=reason, count=n)

    def _refuse(self, why: str) -> None:
        if self.phase != "refused":
            self.phase, self.refusal = "refused", why

    # ------------------------------------------------------------------ end
    def stats(self) -> dict:
        return {"rx_frames": self.link.rx_frames, "bad_frames": self.link.bad_frames, "tx_frames": self.link.tx_frames,
                "link_rejections": dict(getattr(self.link, "rejected", {})),
                "intake_rejections": {k: v for k, v in self.rejected.items() if not k.startswith("_")}}

    def close(self) -> None:
        self.link.close()
