"""PX4 fixed-wing backend of :class:`companion.autopilot.base.Autopilot`, on MAVSDK 4.x (asyncio).

MAVSDK's asyncio runs in one background thread (:class:`_Loop`); the companion's loop calls the
synchronous, thread-safe facade :class:`PX4Autopilot`.

What is sent (measured on PX4 v1.15.4 SIH, see ../shared/px4/README.md): fixed-wing offboard follows
**position + velocity (+ acceleration)** setpoints as a path; velocity-only or acceleration-only are
not supported and never sent. Each tick (:func:`path_setpoint`):

- the point: the aircraft's own local NED position moved :data:`LOOKAHEAD_LOITER_RADII` loiter radii
  ahead along the tangent (the same line; a point next to the aircraft is turned into a loiter
  about it by PX4 whenever the height error is large), at the mission altitude (z; TECS holds it);
- the velocity: the path tangent ``V (cos chi, sin chi, 0)`` in NED, ``chi = pi/2 - theta_ref``,
  ``theta_ref`` a reference course integrated from the law's ``omega`` on the autopilot clock and
  kept within :data:`COURSE_REF_MAX_ERR_RAD` of the measured course (a course loop: NPFG turns
  onto the tangent), ``V`` the measured ground speed (PX4 ignores the magnitude);
- the acceleration: the curvature feed-forward ``V omega`` along the path's left normal (a left
  turn is ``omega > 0``), **mirrored** on the versions in :data:`LATERAL_ACCEL_MIRRORED_BEFORE`
  (1.15.x takes it with the wrong sign; fixed upstream in 04af7db228): PX4 computes the radius
  ``V^2 / a``, so the turn rate flown is ``omega`` at any ground speed.

Speed: PX4 offboard flies ``FW_AIRSPD_TRIM`` (MAV_CMD_DO_CHANGE_SPEED does not stick in
offboard), so the law's ``v`` is logged but not flown: ``AutopilotInfo.speed_commandable`` is False.

Engagement: the stream runs before and while in OFFBOARD (>= 10 Hz, PX4 needs > 2 Hz); OFFBOARD
(main mode 6) is requested only by ``request_guided`` (MAVSDK ``Offboard.start``, once, after the
stream started: :class:`~companion.autopilot.base.Engagement`). Fallback: PX4 leaves OFFBOARD
``COM_OF_LOSS_T`` after the last setpoint and does ``COM_OBL_RC_ACT`` (read at connect). MAVSDK's
Offboard plugin re-sends the last setpoint at 20 Hz on its own thread until the vehicle leaves
OFFBOARD; so that a *stalled* companion does not keep a stale setpoint alive, a watchdog in the
MAVSDK thread calls ``Offboard.stop()`` (MAVSDK then commands HOLD: PX4 AUTO.LOITER) when no fresh
command came for :data:`STALL_S`. A killed companion stops everything: PX4's own failsafe.

MAVSDK covers everything needed here (no pymavlink): telemetry, params, info, action, offboard,
and ``MavlinkDirect`` for the three things its plugins do not express: GLOBAL_POSITION_INT with
its ``time_boot_ms`` (the autopilot clock, position and velocity in one sample), the raw HEARTBEAT
(PX4 custom main/sub mode, so OFFBOARD is told from everything else, and the armed flag), and
sending STATUSTEXT / NAMED_VALUE_INT to the ground station (PX4 forwards them).
"""
from __future__ import annotations

import asyncio
import json
import math
import queue
import threading
import time
from typing import Callable

from mavsdk.asyncio.plugins.mavlink_direct import MavlinkMessage
from mavsdk.asyncio.plugins.offboard import AccelerationNed, PositionNedYaw, VelocityNedYaw

from ..geo import enu_from_geodetic
from .base import SEVERITY_INFO, AutopilotInfo, AutopilotRefused, AutopilotState
from .px4_mavsdk import COMPANION_COMPONENT_ID, LOOKAHEAD_LOITER_RADII, AsyncioThread, Px4MavsdkSide
from .px4_setpoints import CourseReference, mavsdk_uri, path_setpoint
from .setpoints import bank_for_course_rate

SETPOINT_LOG_PERIOD_S = 5.0
#: Offboard.start() attempts when MAVSDK itself reports NO_SETPOINT_SET (see request_guided)
START_ATTEMPTS = 3
#: LOCAL_POSITION_NED older than this (wall s) is not used for a setpoint
NED_MAX_AGE_S = 0.3
#: setpoints streamed before OFFBOARD may be requested (PX4 wants a stream before the switch)
STREAM_BEFORE_REQUEST = 10


class PX4Autopilot(Px4MavsdkSide):
    """The PX4 backend. ``log(event, reason, **extra)`` receives the backend's decisions.

    Polled by the companion's loop like the ArduPlane backend: :meth:`start_connect` finds and
    checks PX4 in the MAVSDK thread; :meth:`poll` returns ``("ready", info)`` once that is done and
    ``("state", AutopilotState)`` for the newest position; ``phase`` is ``connecting``, ``ready`` or
    ``refused`` (``refusal`` says why). :meth:`connect` is the blocking form (tests, tools)."""

    kind = "px4"
    guided_mode = "OFFBOARD"
    switch_to = None
    #: PX4 leaves OFFBOARD by itself COM_OF_LOSS_T after the last setpoint; its mode says so
    override_lapse_s = None
    #: no guided fallback point to keep: COM_OBL_RC_ACT decides
    fallback_lookahead_s = None

    def __init__(self, uri: str, sysid: int, *, mirror_lateral_accel: bool | None = None,
                 log: Callable[..., None] | None = None, clock: Callable[[], float] = time.monotonic):
        self.uri = mavsdk_uri(uri)
        self.sysid = sysid
        self.mirror_override = mirror_lateral_accel
        self.mirrored = True
        self.log = log or (lambda *a, **k: None)
        self.clock = clock
        self.info: AutopilotInfo | None = None
        self._loop = AsyncioThread()
        self._states: "queue.Queue[AutopilotState]" = queue.Queue(maxsize=1000)
        self._lock = threading.Lock()
        self._custom_mode: int | None = None
        self._armed = False
        self._in_air = False
        self._ned: tuple[float, float, float] | None = None     # local position (n, e, d), m
        self._ned_wall = 0.0
        self._origin = None     # PX4's local frame origin (GPS_GLOBAL_ORIGIN): setpoints from the state's lat/lon
        self._last_t_s: float | None = None
        self._tasks: list = []
        self._quiet = False
        self._last_cmd_wall: float | None = None
        self._streaming_offboard = False
        self._stop_pending_wall: float | None = None
        self._last_setpoint: tuple | None = None    # stop_commanding at: watching MAVSDK's stream end
        self.course_ref = CourseReference()
        self.lookahead_m = LOOKAHEAD_LOITER_RADII * 80.0
        self._sp_logged_t = -math.inf
        self.setpoints_sent = 0
        self.send_errors = 0
        self.stall_stops = 0
        self._mavsdk = self._system = None
        self._offboard = self._telemetry = self._direct = None
        self.phase = "connecting"
        self.refusal: str | None = None
        self.rejected: dict[str, int] = {}
        self.batch_size = 0
        self.streamed = 0
        self._connecting = None
        self._hb_wall: float | None = None
        self._has_state = threading.Event()

    # ------------------------------------------------------------------ connect
    def start_connect(self, timeout_s: float) -> None:
        """Connect in the MAVSDK thread; :meth:`poll` reports the outcome."""
        self._connecting = self._loop.submit(self._connect(timeout_s))

    def _connected(self) -> list:
        fut = self._connecting
        if fut is None or not fut.done():
            return []
        self._connecting = None
        try:
            self.info = fut.result()
        except AutopilotRefused as exc:
            self.phase, self.refusal = "refused", str(exc)
            return []
        except Exception as exc:  # noqa: BLE001 - any MAVSDK failure is a refusal with its reason
            self.phase, self.refusal = "refused", f"MAVSDK on {self.uri}: {exc!r}"
            return []
        info = self.info
        self.phase = "ready"
        with self._lock:
            if self._hb_wall is None:
                self._hb_wall = self.clock()    # connect saw its heartbeat: silence is counted from now
        self.log("ready", f"{info.firmware}: {info.fallback}",
                 roll_limit_deg=round(math.degrees(info.roll_limit_rad), 1), airspeed_trim_mps=info.airspeed_trim_mps,
                 speed_commandable=info.speed_commandable, lateral_accel_mirrored=self.mirrored, params=info.params)
        obl = int(info.params.get("COM_OBL_RC_ACT", -1))
        if obl in (0, 1, 2):
            # measured on 1.15.4 SIH: a killed companion left the plane in POSCTL (straight on, no RC)
            why = (f"COM_OBL_RC_ACT={obl}: after offboard loss PX4 goes to a manual-class mode (without RC "
                   "the plane flies straight on); set 5 (Hold: loiter) or 3 (Return)")
            self.log("warning", why)
            self.status_text(f"ORB{self.sysid}: warning: " + why[:36], 4)
        return [("ready", info)]

    def connect(self, timeout_s: float = 60.0) -> AutopilotInfo:
        try:
            self.info = self._loop.call(self._connect(timeout_s), timeout_s + 30.0)
        except AutopilotRefused:
            raise
        except Exception as exc:  # noqa: BLE001 - any MAVSDK failure is a refusal with its reason
            raise AutopilotRefused(f"MAVSDK on {self.uri}: {exc!r}") from None
        return self.info

    # ------------------------------------------------------------------ the companion loop's side
    def wait(self, timeout_s: float) -> None:
        self._has_state.wait(timeout_s)

    def poll(self, now: float, stale: bool = False) -> list:  # noqa: ARG002
        """``("ready", info)`` once connected, then the newest state; ``stale``: we stalled, drop them."""
        out = self._connected() if self.phase == "connecting" else []
        self._has_state.clear()
        if stale:
            n = 0
            while True:
                try:
                    self._states.get_nowait()
                    n += 1
                except queue.Empty:
                    break
            self.batch_size = n
            if n:
                self.rejected["stale"] = self.rejected.get("stale", 0) + n
            return out
        st = self.next_state(0.0) if self.phase == "ready" else None
        if st is not None:
            out.append(("state", st))
        return out

    def timers(self, now: float) -> None:
        """Nothing: MAVSDK sends our HEARTBEAT and re-sends the offboard setpoint itself."""

    def heartbeat_silent(self, now: float) -> bool:
        with self._lock:
            hb = self._hb_wall
        return hb is None or now - hb > 3.0

    def tick_ready(self) -> bool:
        return True

    def airborne_problem(self, st: AutopilotState) -> str | None:
        if not st.armed:
            return "autopilot disarmed"
        if not st.in_air:
            return "PX4 reports landed, not in the air"
        return None

    def request_problem(self, st: AutopilotState) -> str | None:  # noqa: ARG002
        """PX4 switches to OFFBOARD only onto a running setpoint stream."""
        if self.streamed < STREAM_BEFORE_REQUEST:
            return f"streaming setpoints first ({self.streamed}/{STREAM_BEFORE_REQUEST})"
        return None

    def engaged(self, alt_m: float) -> None:
        """Nothing to send: the next command carries the altitude (z)."""

    def disengaged(self, operator_left: bool) -> None:
        if operator_left:
            self.stop_commanding("left OFFBOARD: setpoint stream stopped, OFFBOARD never re-requested")

    def release(self) -> None:
        """Nothing was changed on PX4 that needs restoring."""

    def stats(self) -> dict:
        return {"setpoints_sent": self.setpoints_sent, "send_errors": self.send_errors,
                "stall_stops": self.stall_stops, "intake_rejections": dict(self.rejected)}

    # ------------------------------------------------------------------ facade
    def next_state(self, timeout_s: float) -> AutopilotState | None:
        """The newest state with a newer autopilot time (older queued ones are skipped)."""
        end = self.clock() + timeout_s
        st = None
        while True:
            try:
                s = self._states.get(timeout=max(0.0, end - self.clock())) if st is None else self._states.get_nowait()
            except queue.Empty:
                break
            if self._last_t_s is None or s.t_s > self._last_t_s or s.t_s < self._last_t_s - 5.0:
                st = s if st is None or s.t_s > st.t_s else st
        if st is not None:
            self._last_t_s = st.t_s
        return st

    def local_ned(self, state: AutopilotState) -> tuple[float, float, float] | None:
        """The state's own position in PX4's local NED frame (from its lat/lon and PX4's origin: the
        same sample as the law's), or the latest LOCAL_POSITION_NED when fresh; None otherwise. A stale
        point would make PX4 circle it (position-setpoint behaviour), so it is never used."""
        if self._origin is not None:
            e, n, u = enu_from_geodetic(state.lat_deg, state.lon_deg, state.alt_msl_m, self._origin)
            return n, e, -u
        if self._ned is None or self.clock() - self._ned_wall > NED_MAX_AGE_S:
            return None
        return self._ned

    def _send_setpoint(self, state: AutopilotState, theta_ref: float, omega: float, alt_m: float) -> None:
        ned = self.local_ned(state) if not self._quiet else None
        if ned is None:
            return
        # z: the mission height above home, in the local frame: d_now shifted by the height error
        down = ned[2] + (state.rel_alt_m - alt_m)
        pos, vel, acc = path_setpoint(ned[0], ned[1], down, theta_ref, state.ground_speed_mps, omega, self.mirrored,
                                      self.lookahead_m)
        if state.t_s - self._sp_logged_t >= SETPOINT_LOG_PERIOD_S:
            self._sp_logged_t = state.t_s
            self.log("setpoint", "", ned=[round(x, 1) for x in ned], sp=[round(x, 1) for x in pos],
                     vel=[round(x, 2) for x in vel], acc=[round(x, 3) for x in acc], rel_alt_m=state.rel_alt_m,
                     ap_mode=state.mode)
        yaw = math.degrees(math.atan2(vel[1], vel[0]))
        sp = (PositionNedYaw(*pos, yaw), VelocityNedYaw(*vel, yaw), AccelerationNed(*acc))
        self._last_setpoint = sp
        fut = self._loop.submit(self._offboard.set_position_velocity_acceleration_ned(*sp))
        fut.add_done_callback(self._sent)
        with self._lock:
            self._last_cmd_wall = self.clock()
            if state.guided:
                self._streaming_offboard = True

    def _sent(self, fut) -> None:
        if fut.cancelled() or fut.exception() is not None:
            self.send_errors += 1
        else:
            self.setpoints_sent += 1

    def standby(self, state: AutopilotState, alt_m: float) -> None:
        """Straight on along the measured course at the mission altitude: the stream OFFBOARD needs."""
        if self._quiet:
            return
        self.course_ref.reset()
        self._send_setpoint(state, state.course_rad, 0.0, alt_m)
        self.streamed += 1

    def command(self, state: AutopilotState, v_mps: float, omega_radps: float, alt_m: float) -> float:
        """The path setpoint for ``omega`` (``v`` is not flown: FW_AIRSPD_TRIM). Returns the bank a
        coordinated turn at ``omega`` needs (logged only: PX4 chooses its own bank)."""
        theta_ref = self.course_ref.update(state.t_s, state.course_rad, omega_radps)
        self._send_setpoint(state, theta_ref, omega_radps, alt_m)
        return bank_for_course_rate(state.ground_speed_mps, omega_radps)

    def request_guided(self, on_result: Callable[[bool, str], None] | None = None) -> bool:
        """MAVSDK ``Offboard.start()``: sends the current setpoint and switches to OFFBOARD.

        Until the vehicle is in OFFBOARD, MAVSDK ends its re-sending at each of PX4's heartbeats and the
        next setpoint restarts it, so a ``start()`` that falls between the two is refused with
        NO_SETPOINT_SET although setpoints flow (seen on a loaded machine): the last setpoint is set
        again just before ``start()``, and that local refusal (not PX4's) is retried up to
        :data:`START_ATTEMPTS` times. ``on_result(ok, why)`` says how it ended."""
        sp = self._last_setpoint

        async def _start():
            if sp is not None:
                await self._offboard.set_position_velocity_acceleration_ned(*sp)
            await self._offboard.start()

        ok, why = False, "Offboard.start(): not attempted"
        for attempt in range(1, START_ATTEMPTS + 1):
            try:
                self._loop.call(_start(), 10.0)
                ok, why = True, "Offboard.start(): accepted"
                break
            except Exception as exc:  # noqa: BLE001 - refused: reported, never retried by the caller
                if "NO_SETPOINT_SET" in str(exc) and sp is not None and attempt < START_ATTEMPTS:
                    self.log("engage_retry", f"Offboard.start(): {exc} (attempt {attempt}): setpoint set again")
                    continue
                ok, why = False, f"Offboard.start(): {exc}"
                break
        if on_result is not None:
            on_result(ok, why)
        return ok

    def set_fallback_loiter(self, centre_lat_deg: float, centre_lon_deg: float, radius_m: float, ccw: bool,
                            alt_m: float) -> None:
        """No-op: PX4's offboard-loss action is chosen by COM_OBL_RC_ACT, not by a guided point."""

    def stop_commanding(self, reason: str) -> None:
        """No more setpoints from us; MAVSDK stops its re-sending once PX4 leaves OFFBOARD (its
        heartbeat), which PX4 does ``COM_OF_LOSS_T`` after the last setpoint reached it."""
        self._quiet = True
        self.course_ref.reset()
        self._stop_pending_wall = self.clock()
        self.log("stop_commanding", reason)

    def resume_commanding(self) -> None:
        self._quiet = False
        self._stop_pending_wall = None

    @property
    def quiet(self) -> bool:
        return self._quiet

    def _direct_send(self, name: str, fields: dict) -> None:
        if self._direct is None:
            return
        msg = MavlinkMessage(message_name=name, system_id=self.sysid, component_id=COMPANION_COMPONENT_ID,
                             target_system_id=0, target_component_id=0, fields_json=json.dumps(fields))
        fut = self._loop.submit(self._direct.send_message(msg))
        fut.add_done_callback(lambda f: None if f.cancelled() else f.exception())

    def status_text(self, text: str, severity: int = SEVERITY_INFO) -> None:
        raw = text.encode("ascii", "replace").decode()[:50]
        self._direct_send("STATUSTEXT", {"severity": int(severity), "text": raw, "id": 0, "chunk_seq": 0})

    def report_state(self, law_mode: int, t_s: float) -> None:
        self._direct_send("NAMED_VALUE_INT", {"time_boot_ms": int(t_s * 1000) & 0xFFFFFFFF, "name": "ORB_ST",
                                              "value": int(law_mode)})

    def close(self) -> None:
        """Stop the MAVSDK thread; no mode change (PX4's own failsafe applies if it was in OFFBOARD)."""
        self._quiet = True

        async def _shutdown():
            for t in self._tasks:
                t.cancel()
            await asyncio.sleep(0)
            # MAVSDK must be destroyed explicitly, systems and plugins with it (never by the GC)
            self._offboard = self._telemetry = self._direct = self._system = None
            if self._mavsdk is not None:
                self._mavsdk.destroy()
                self._mavsdk = None

        try:
            self._loop.call(_shutdown(), 5.0)
        except Exception:  # noqa: BLE001
            pass
        self._loop.stop()

