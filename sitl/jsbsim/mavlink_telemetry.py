"""The imitation ArduPlane's telemetry: which message is due and how each is made."""
from __future__ import annotations

import math
import os
from typing import Callable

os.environ["MAVLINK20"] = "1"


from .mavlink_defs import (FLIGHT_SW_VERSION, M, _clamp_int)  # noqa: E402


class TelemetryMixin:
    """Methods of :class:`sitl.jsbsim.mavlink_face.MavlinkFace` (a mixin)."""

    # ------------------------------------------------------------------ telemetry
    def send_due(self, t_s: float) -> None:
        for mid, interval in self.intervals.items():
            if interval is None or interval <= 0:
                continue
            if t_s + 1e-9 >= self.next_due[mid]:
                self._send_message(mid)
                nd = self.next_due[mid] + interval
                self.next_due[mid] = nd if nd > t_s else t_s + interval

    def _send_message(self, mid: int, to: tuple[str, int] | None = None) -> bool:
        make = self._makers().get(mid)
        if make is None:
            return False
        self._send(make(), to)
        return True

    def _makers(self) -> dict[int, Callable]:
        return {
            M.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self._system_time,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self._gps_raw,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global_position,
            M.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            M.MAVLINK_MSG_ID_VFR_HUD: self._vfr_hud,
            M.MAVLINK_MSG_ID_HOME_POSITION: self._home,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._extended_sys_state,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._autopilot_version,
        }

    def _boot_ms(self) -> int:
        return int(self.v.t_s * 1000.0) & 0xFFFFFFFF

    def _heartbeat(self):
        # as ArduPlane 4.7 (measured): custom + manual-input + stabilize always, guided for the
        # navigating modes, armed when armed; STANDBY disarmed, ACTIVE armed
        mode = self.v.ap.mode
        base = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                | M.MAV_MODE_FLAG_STABILIZE_ENABLED)
        if mode in (1, 10, 11, 12, 13, 15):
            base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        armed = self.v.ap.armed
        if armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        return self.tx.heartbeat_encode(M.MAV_TYPE_FIXED_WING, M.MAV_AUTOPILOT_ARDUPILOTMEGA, base, mode,
                                        M.MAV_STATE_ACTIVE if armed else M.MAV_STATE_STANDBY)

    def _global_position(self):
        s = self.v.state
        rel = s.alt_amsl_m - self.v.home_amsl_m
        hdg = int(round(math.degrees(s.yaw_rad) % 360.0 * 100)) % 36000
        return self.tx.global_position_int_encode(
            self._boot_ms(), _clamp_int(s.lat_deg * 1e7, -900000000, 900000000),
            _clamp_int(s.lon_deg * 1e7, -1800000000, 1800000000),
            _clamp_int(s.alt_amsl_m * 1000, -2**31, 2**31 - 1), _clamp_int(rel * 1000, -2**31, 2**31 - 1),
            _clamp_int(s.vn_mps * 100, -32768, 32767), _clamp_int(s.ve_mps * 100, -32768, 32767),
            _clamp_int(s.vd_mps * 100, -32768, 32767), hdg)

    def _attitude(self):
        s = self.v.state
        return self.tx.attitude_encode(self._boot_ms(), s.roll_rad, s.pitch_rad, s.yaw_rad, s.p_radps, s.q_radps,
                                       s.r_radps)

    def _vfr_hud(self):
        s = self.v.state
        hdg = int(round(math.degrees(s.yaw_rad))) % 360
        return self.tx.vfr_hud_encode(s.airspeed_mps, s.groundspeed_mps, hdg, _clamp_int(s.throttle * 100, 0, 100),
                                      s.alt_amsl_m, -s.vd_mps)

    def _sys_status(self):
        b = self.v.battery
        sensors = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
                   | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
                   | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                   | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
                   | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
                   | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_SENSOR_BATTERY
                   | M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_PREARM_CHECK)
        present = enabled = sensors
        # the fence is reported, not simulated: present/enabled with FENCE_ENABLE, never breached
        # (ArduPlane: GEOFENCE health set when there is no breach, also with the fence off)
        if self.v.ap.params["FENCE_ENABLE"]:
            present |= M.MAV_SYS_STATUS_GEOFENCE
            enabled |= M.MAV_SYS_STATUS_GEOFENCE
        health = sensors | M.MAV_SYS_STATUS_GEOFENCE
        return self.tx.sys_status_encode(present, enabled, health, 200, _clamp_int(b.voltage_v * 1000, 0, 65535),
                                         _clamp_int(b.current_a * 100, -1, 32767), _clamp_int(b.remaining_pct, 0, 100),
                                         0, 0, 0, 0, 0, 0)

    def _system_time(self):
        return self.tx.system_time_encode(int((self.wall_epoch_s + self.v.t_s) * 1e6), self._boot_ms())

    def _gps_raw(self):
        s = self.v.state
        cog = int(round(math.degrees(s.course_rad) % 360.0 * 100)) % 36000
        return self.tx.gps_raw_int_encode(
            int(self.v.t_s * 1e6), 3, _clamp_int(s.lat_deg * 1e7, -900000000, 900000000),
            _clamp_int(s.lon_deg * 1e7, -1800000000, 1800000000), _clamp_int(s.alt_amsl_m * 1000, -2**31, 2**31 - 1),
            70, 120, _clamp_int(s.groundspeed_mps * 100, 0, 65534), cog, 12)

    def _home(self):
        o = self.v.origin
        nan = float("nan")           # ArduPlane sends no surface orientation: q is NaN
        return self.tx.home_position_encode(int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)),
                                            int(round(o.alt_m * 1000)), 0.0, 0.0, 0.0, [nan, nan, nan, nan],
                                            0.0, 0.0, 0.0, int(self.v.t_s * 1e6))

    def _extended_sys_state(self):
        landed = M.MAV_LANDED_STATE_ON_GROUND if self.v.parked else M.MAV_LANDED_STATE_IN_AIR
        return self.tx.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, landed)

    def _autopilot_version(self):
        caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT)
        return self.tx.autopilot_version_encode(caps, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
                                                self.v.sysid)
