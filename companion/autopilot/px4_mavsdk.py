"""The MAVSDK thread's side of the PX4 backend: find and check PX4 (type, firmware, parameters,
version), and the telemetry watchers that turn its messages into :class:`AutopilotState` samples
(a mixin of :class:`companion.autopilot.px4.PX4Autopilot`; everything here runs in the asyncio
thread of :class:`AsyncioThread`)."""
from __future__ import annotations

import asyncio
import json
import math
import queue
import threading
import time

from mavsdk.asyncio import Autopilot as MavAutopilot
from mavsdk.asyncio import Configuration, Mavsdk
from mavsdk.asyncio.plugins.info import InfoAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.vehicle import Vehicle

from ..law.geometry import wrap_pi
from .base import AutopilotInfo, AutopilotRefused, AutopilotState
from .px4_setpoints import OBL_ACTIONS, is_offboard, lateral_accel_mirrored, px4_mode_name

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
PARAMS_FLOAT = ("FW_R_LIM", "FW_AIRSPD_MIN", "FW_AIRSPD_MAX", "FW_AIRSPD_TRIM", "COM_OF_LOSS_T", "NAV_LOITER_RAD",
                "FW_CLMBOUT_DIFF", "NAV_ACC_RAD")
PARAMS_INT = ("COM_OBL_RC_ACT", "COM_RCL_EXCEPT")
PARAMS_REQUIRED = ("FW_R_LIM", "COM_OF_LOSS_T", "FW_AIRSPD_TRIM")


class _Origin:
    __slots__ = ("lat_deg", "lon_deg", "alt_m")

    def __init__(self, lat_deg: float, lon_deg: float, alt_m: float):
        self.lat_deg, self.lon_deg, self.alt_m = lat_deg, lon_deg, alt_m


class AsyncioThread:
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




class Px4MavsdkSide:
    """Runs in the MAVSDK thread: connect, then the watchers feeding ``self._states``."""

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
                guided=mode is not None and is_offboard(mode), wall_s=self.clock(),
                heading_deg=None if hdg == 65535 else hdg / 100.0)
        try:
            self._states.put_nowait(st)
        except queue.Full:
            pass
        self._has_state.set()

    async def _watch_heartbeat(self) -> None:
        async for m in self._direct.subscribe_message("HEARTBEAT"):
            try:
                if m.system_id != self.sysid or m.component_id != 1:
                    continue
                f = json.loads(m.fields_json)
                with self._lock:
                    self._hb_wall = self.clock()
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

