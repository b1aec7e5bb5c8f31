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

from mavsdk.asyncio import Autopilot as MavAutopilot
from mavsdk.asyncio import Configuration, Mavsdk
from mavsdk.asyncio.plugins.info import InfoAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync, MavlinkMessage
from mavsdk.asyncio.plugins.offboard import AccelerationNed, OffboardAsync, PositionNedYaw, VelocityNedYaw
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.vehicle import Vehicle

from ..geo import enu_from_geodetic
from ..geometry import wrap_pi
from .base import SEVERITY_INFO, AutopilotInfo, AutopilotRefused, AutopilotState
from .px4_setpoints import (OBL_ACTIONS, CourseReference, is_offboard, lateral_accel_mirrored, mavsdk_uri,
                            path_setpoint, px4_mode_name)

COMPANION_COMPONENT_ID = 191            # MAV_COMP_ID_ONBOARD_COMPUTER
#: no fresh command for this long (wall s) while MAVSDK streams in OFFBOARD: Offboard.stop() (HOLD)
STALL_S = 1.5
#: GLOBAL_POSITION_INT and LOCAL_POSITION_NED are asked at this rate (Hz of autopilot time): twice the
#: guidance rate, so every tick has a fresh sample; PX4's onboard link sends ~50 Hz by default, more
#: than a Python subscriber needs
TELEMETRY_RATE_HZ = 20.0
#: PX4 1.15's fixed-wing position controller turns a POSITION setpoint into a LOITER about it (right-hand,
#: NAV_LOITER_RAD) when the aircraft is within 2 x max(acceptance, loiter radius) of it and the height
#: error exceeds 2 x FW_CLMBOUT_DIFF ("achieve altitude via loiter"): the point is therefore placed this
#: many loiter radii ahead on the same line (the line, hence the path followed, is unchanged)
LOOKAHEAD_LOITER_RADII = 3.0
SETPOINT_LOG_PERIOD_S = 5.0
#: Offboard.start() attempts when MAVSDK itself reports NO_SETPOINT_SET (see request_guided)
START_ATTEMPTS = 3
#: LOCAL_POSITION_NED older than this (wall s) is not used for a setpoint
NED_MAX_AGE_S = 0.3
PARAMS_FLOAT = ("FW_R_LIM", "FW_AIRSPD_MIN", "FW_AIRSPD_MAX", "FW_AIRSPD_TRIM", "COM_OF_LOSS_T", "NAV_LOITER_RAD",
                "FW_CLMBOUT_DIFF", "NAV_ACC_RAD")
PARAMS_INT = ("COM_OBL_RC_ACT", "COM_RCL_EXCEPT")
PARAMS_REQUIRED = ("FW_R_LIM", "COM_OF_LOSS_T", "FW_AIRSPD_TRIM")


class _Origin:
    __slots__ = ("lat_deg", "lon_deg", "alt_m")

    def __init__(self, lat_deg: float, lon_deg: float, alt_m: float):
        self.lat_deg, self.lon_deg, self.alt_m = lat_deg, lon_deg, alt_m


class _Loop:
    """An asyncio event loop in a daemon thread; ``call(coro, timeout)`` from any thread."""

    def __init__(self):
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self._run, name="mavsdk-asyncio", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        asyncio.set_event_loop(self.loop)
        self.loop.run_forever()

    def submit(self, coro) -> "asyncio.Future":
        return asyncio.run_coroutine_threadsafe(coro, self.loop)

    def call(self, coro, timeout_s: float):
        return self.submit(coro).result(timeout_s)

    def stop(self) -> None:
        if self.loop.is_running():
            self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5.0)


class PX4Autopilot:
    """The PX4 backend. ``log(event, reason, **extra)`` receives the backend's decisions."""

    def __init__(self, uri: str, sysid: int, *, mirror_lateral_accel: bool | None = None,
                 log: Callable[..., None] | None = None, clock: Callable[[], float] = time.monotonic):
        self.uri = mavsdk_uri(uri)
        self.sysid = sysid
        self.mirror_override = mirror_lateral_accel
        self.mirrored = True
        self.log = log or (lambda *a, **k: None)
        self.clock = clock
        self.info: AutopilotInfo | None = None
        self._loop = _Loop()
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

    # ------------------------------------------------------------------ connect
    def connect(self, timeout_s: float = 60.0) -> AutopilotInfo:
        try:
            self.info = self._loop.call(self._connect(timeout_s), timeout_s + 30.0)
        except AutopilotRefused:
            raise
        except Exception as exc:  # noqa: BLE001 - any MAVSDK failure is a refusal with its reason
            raise AutopilotRefused(f"MAVSDK on {self.uri}: {exc!r}") from None
        return self.info

    async def _connect(self, timeout_s: float) -> AutopilotInfo:
        self._mavsdk = Mavsdk(Configuration.create_manual(self.sysid, COMPANION_COMPONENT_ID, True))
        await self._mavsdk.add_any_connection(self.uri)
        end = time.monotonic() + timeout_s
        system = None
        while system is None and time.monotonic() < end:
            s = await self._mavsdk.first_autopilot(min(2.0, max(0.1, end - time.monotonic())))
            if s is None:
                continue
            for cand in await self._mavsdk.get_systems():
                if await cand.get_system_id() == self.sysid and await cand.has_autopilot():
                    system = cand
                    break
            else:
                await asyncio.sleep(0.5)
        if system is None:
            raise AutopilotRefused(f"no autopilot with sysid {self.sysid} on {self.uri} in {timeout_s:g} s")
        ap, veh = await system.autopilot_type(), await system.vehicle_type()
        if ap != MavAutopilot.PX4:
            raise AutopilotRefused(f"autopilot firmware is {ap.name}, not PX4")
        if veh != Vehicle.FIXED_WING:
            raise AutopilotRefused(f"vehicle is {veh.name}, not a fixed-wing")
        self._system = system
        self._telemetry = TelemetryAsync(system)
        self._offboard = OffboardAsync(system)
        self._direct = MavlinkDirectAsync(system)
        for set_rate in (self._telemetry.set_rate_position, self._telemetry.set_rate_position_velocity_ned):
            try:
                await set_rate(TELEMETRY_RATE_HZ)
            except Exception:  # noqa: BLE001 - the default (faster) rate also works
                pass
        try:
            o = await asyncio.wait_for(self._telemetry.get_gps_global_origin(), 10.0)
            if all(math.isfinite(x) for x in (o.latitude_deg, o.longitude_deg, o.altitude_m)):
                self._origin = _Origin(o.latitude_deg, o.longitude_deg, o.altitude_m)
        except Exception:  # noqa: BLE001 - then LOCAL_POSITION_NED (checked fresh) gives the point
            self._origin = None
        param = ParamAsync(system)
        values: dict[str, float] = {}
        for name in PARAMS_FLOAT + PARAMS_INT:
            for _ in range(3 if name in PARAMS_REQUIRED else 1):
                try:
                    values[name] = float(await (param.get_param_float(name) if name in PARAMS_FLOAT
                                                else param.get_param_int(name)))
                    break
                except Exception:  # noqa: BLE001 - retried, then reported missing
                    await asyncio.sleep(0.3)
        missing = [n for n in PARAMS_REQUIRED if n not in values]
        if missing:
            raise AutopilotRefused("no value for PX4 parameter " + ", ".join(missing))
        version = (0, 0, 0)
        try:
            v = await InfoAsync(system).get_version()
            version = (v.flight_sw_major, v.flight_sw_minor, v.flight_sw_patch)
        except Exception:  # noqa: BLE001 - unknown version: assume the measured one (mirrored)
            version = (1, 15, 4)
        self.mirrored = lateral_accel_mirrored(version) if self.mirror_override is None else self.mirror_override
        self.lookahead_m = LOOKAHEAD_LOITER_RADII * max(abs(values.get("NAV_LOITER_RAD", 80.0)),
                                                        values.get("NAV_ACC_RAD", 10.0), 10.0)
        obl = int(values.get("COM_OBL_RC_ACT", 0))
        loss_t = values["COM_OF_LOSS_T"]
        watchers = [self._watch_position(), self._watch_heartbeat(), self._watch_in_air(), self._watchdog()]
        if self._origin is None:
            watchers.append(self._watch_ned())
        for coro in watchers:
            self._tasks.append(asyncio.ensure_future(coro))
        return AutopilotInfo(
            firmware="PX4 %d.%d.%d" % version, autopilot="px4", sysid=self.sysid, guided_mode="OFFBOARD",
            roll_limit_rad=math.radians(values["FW_R_LIM"]), airspeed_min_mps=values.get("FW_AIRSPD_MIN"),
            airspeed_max_mps=values.get("FW_AIRSPD_MAX"), airspeed_trim_mps=values["FW_AIRSPD_TRIM"],
            speed_commandable=False, setpoint_timeout_s=loss_t,
            fallback=(f"leaves OFFBOARD {loss_t:g} s after the last setpoint (COM_OF_LOSS_T), then "
                      f"COM_OBL_RC_ACT={obl} ({OBL_ACTIONS.get(obl, '?')}; without RC PX4 degrades it to Hold/Return)"),
            loiter_radius_m=values.get("NAV_LOITER_RAD"), params=values)

    # ------------------------------------------------------------------ telemetry (MAVSDK thread)
    async def _watch_position(self) -> None:
        async for m in self._direct.subscribe_message("GLOBAL_POSITION_INT"):
            try:
                self._on_position(m)
            except Exception:  # noqa: BLE001 - a malformed message never stops the stream
                continue

    def _on_position(self, m) -> None:
        if m.system_id != self.sysid or m.component_id != 1:
            return
        f = json.loads(m.fields_json)
        t_s = f["time_boot_ms"] / 1000.0
        lat, lon = f["lat"] / 1e7, f["lon"] / 1e7
        if not (-90 <= lat <= 90 and -180 <= lon <= 180) or (f["lat"] == 0 and f["lon"] == 0):
            return
        hdg = f.get("hdg", 65535)
        with self._lock:
            mode = self._custom_mode
            st = AutopilotState(
                t_s=t_s, lat_deg=lat, lon_deg=lon, alt_msl_m=f["alt"] / 1000.0, rel_alt_m=f["relative_alt"] / 1000.0,
                vn_mps=f["vx"] / 100.0, ve_mps=f["vy"] / 100.0, vd_mps=f["vz"] / 100.0,
                heading_rad=None if hdg == 65535 else wrap_pi(math.pi / 2 - math.radians(hdg / 100.0)),
                armed=self._armed, in_air=self._in_air, mode="?" if mode is None else px4_mode_name(mode),
                guided=mode is not None and is_offboard(mode), wall_s=self.clock())
        try:
            self._states.put_nowait(st)
        except queue.Full:
            pass

    async def _watch_heartbeat(self) -> None:
        async for m in self._direct.subscribe_message("HEARTBEAT"):
            try:
                if m.system_id != self.sysid or m.component_id != 1:
                    continue
                f = json.loads(m.fields_json)
                with self._lock:
                    self._custom_mode = int(f["custom_mode"])
                    self._armed = bool(int(f["base_mode"]) & 128)
                    if not is_offboard(self._custom_mode):
                        self._streaming_offboard = False
            except Exception:  # noqa: BLE001
                continue

    async def _watch_in_air(self) -> None:
        async for v in self._telemetry.subscribe_in_air():
            self._in_air = bool(v)

    async def _watch_ned(self) -> None:
        async for pv in self._telemetry.subscribe_position_velocity_ned():
            p = pv.position
            if all(math.isfinite(x) for x in (p.north_m, p.east_m, p.down_m)):
                self._ned = (p.north_m, p.east_m, p.down_m)
                self._ned_wall = self.clock()

    async def _watchdog(self) -> None:
        while True:
            await asyncio.sleep(0.1)
            if self._stop_pending_wall is not None and self._quiet:
                try:
                    active = await self._offboard.is_active()
                except Exception:  # noqa: BLE001
                    active = True
                if not active:
                    self.log("stream_stopped", f"MAVSDK's setpoint stream ended "
                                               f"{self.clock() - self._stop_pending_wall:.2f} s after stop_commanding")
                    self._stop_pending_wall = None
            with self._lock:
                live = self._streaming_offboard and self._custom_mode is not None and is_offboard(self._custom_mode)
                last = self._last_cmd_wall
            if live and last is not None and self.clock() - last > STALL_S:
                self._streaming_offboard = False
                self.stall_stops += 1
                self.log("stall_stop", f"no fresh command for {STALL_S:g} s in OFFBOARD: Offboard.stop() (HOLD) so "
                                       "MAVSDK does not keep re-sending a stale setpoint")
                try:
                    await self._offboard.stop()
                except Exception:  # noqa: BLE001
                    pass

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
        self.course_ref.reset()
        self._send_setpoint(state, state.course_rad, 0.0, alt_m)

    def command(self, state: AutopilotState, v_mps: float, omega_radps: float, alt_m: float) -> None:
        theta_ref = self.course_ref.update(state.t_s, state.course_rad, omega_radps)
        self._send_setpoint(state, theta_ref, omega_radps, alt_m)

    def request_guided(self) -> bool:
        """MAVSDK ``Offboard.start()``: sends the current setpoint and switches to OFFBOARD.

        Until the vehicle is in OFFBOARD, MAVSDK ends its re-sending at each of PX4's heartbeats and the
        next setpoint restarts it, so a ``start()`` that falls between the two is refused with
        NO_SETPOINT_SET although setpoints flow (seen on a loaded machine): the last setpoint is set
        again just before ``start()``, and that local refusal (not PX4's) is retried up to
        :data:`START_ATTEMPTS` times."""
        sp = self._last_setpoint

        async def _start():
            if sp is not None:
                await self._offboard.set_position_velocity_acceleration_ned(*sp)
            await self._offboard.start()

        for attempt in range(1, START_ATTEMPTS + 1):
            try:
                self._loop.call(_start(), 10.0)
                return True
            except Exception as exc:  # noqa: BLE001 - refused: reported, never retried by the caller
                if "NO_SETPOINT_SET" in str(exc) and sp is not None and attempt < START_ATTEMPTS:
                    self.log("engage_retry", f"Offboard.start(): {exc} (attempt {attempt}): setpoint set again")
                    continue
                self.log("engage_refused", f"Offboard.start(): {exc}")
                return False
        return False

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
