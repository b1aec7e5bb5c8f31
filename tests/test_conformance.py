"""Conformance of the JSBSim SITL's MAVLink face with the real ArduPlane 4.7 SITL.

One client function, :func:`interrogate`, asks an autopilot the same questions over a real socket
with pymavlink (heartbeat, sequence numbers, parameters, every command the companion uses in and
out of GUIDED, bad arguments, mission / home / timesync / ping / MAVFTP / STATUSTEXT, SYS_STATUS
bits, EXTENDED_SYS_STATE, default and requested stream rates) and returns the answers as a flat
dict. The imitation is always interrogated (and its answers checked against what the real one was
measured to answer, :data:`EXPECTED`); with ``ORBIT_ARDUPLANE`` pointing at an ``arduplane`` SITL
binary the real one is launched (``--model plane``, parked on the ground, disarmed) and both answer
sets are compared key by key (:data:`RULES`: exact, or a tolerance for rates and positions).

Both are parked on the ground, disarmed, in MANUAL, with the same home and the same values of the
parameters compared (the imitation is started with ``start="disarmed"``). Never sent: NaN
arguments — measured, the real SITL aborts on a floating-point exception for
GUIDED_CHANGE_SPEED(NaN) and SET_MESSAGE_INTERVAL(NaN id).

Also here: the turn-efficiency setting (``SIM_TURN_EFF`` / ``orbit sitl --turn-efficiency``) does
what it says, and the listener set keeps every talking listener.
"""
from __future__ import annotations

import math
import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from companion.scenario import parse_scenario  # noqa: E402
from sitl.jsbsim import mavlink_face  # noqa: E402
from sitl.jsbsim.server import SitlServer  # noqa: E402
from sitl.ports import free_port_block  # noqa: E402

M = mavutil.mavlink
G = 9.80665
HOME = (47.397742, 8.545594, 488.0)
SYSID = 4
#: parameters both autopilots get, so their values compare exactly (ArduPilot's plane.parm values)
SAME_PARAMS = {"ROLL_LIMIT_DEG": 65, "AIRSPEED_MIN": 10, "AIRSPEED_MAX": 30, "AIRSPEED_CRUISE": 22,
               "WP_LOITER_RAD": 80}
SPEEDUP = 4.0
QUERIED = ("MAV_SYSID", "SYSID_THISMAV", "GUID_TIMEOUT", "ROLL_LIMIT_DEG", "AIRSPEED_MIN", "AIRSPEED_MAX",
           "AIRSPEED_CRUISE", "WP_LOITER_RAD", "MAV1_POSITION", "MAV1_EXTRA1", "SR1_POSITION")
RATED = ("HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "SYS_STATUS", "GPS_RAW_INT", "SYSTEM_TIME",
         "EXTENDED_SYS_STATE")
STATUS_BITS = {"AHRS": M.MAV_SYS_STATUS_AHRS, "PREARM": M.MAV_SYS_STATUS_PREARM_CHECK,
               "GEOFENCE": M.MAV_SYS_STATUS_GEOFENCE, "GYRO": M.MAV_SYS_STATUS_SENSOR_3D_GYRO,
               "ACCEL": M.MAV_SYS_STATUS_SENSOR_3D_ACCEL, "MAG": M.MAV_SYS_STATUS_SENSOR_3D_MAG,
               "BARO": M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE, "GPS": M.MAV_SYS_STATUS_SENSOR_GPS}
CAPS = {"MAVLINK2": M.MAV_PROTOCOL_CAPABILITY_MAVLINK2, "COMMAND_INT": M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
        "SET_ATTITUDE_TARGET": M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET,
        "MISSION_INT": M.MAV_PROTOCOL_CAPABILITY_MISSION_INT, "PARAM_FLOAT": M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT}
ACC, DEN, UNS, FAIL = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED, M.MAV_RESULT_FAILED


# ---------------------------------------------------------------------------------------------- the client


class _Link:
    """A pymavlink link that keeps every frame of the autopilot (so nothing is lost while waiting)."""

    def __init__(self, uri: str, sysid: int, alive=lambda: True):
        self.sysid = sysid
        self.alive = alive
        self.c = mavutil.mavlink_connection(uri, source_system=255, source_component=190)
        self.frames: list[tuple[float, object]] = []
        self._next_hb = 0.0

    def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            now = time.monotonic()
            if now >= self._next_hb:
                self.c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self._next_hb = now + 1.0
            if now >= end:
                return
            if not self.alive():
                raise RuntimeError("the autopilot process exited")
            m = self.c.recv_match(blocking=True, timeout=min(0.05, max(0.001, end - now)))
            while m is not None:
                if m.get_srcSystem() == self.sysid and m.get_type() != "BAD_DATA":
                    self.frames.append((time.monotonic(), m))
                m = self.c.recv_match(blocking=False)

    def wait(self, pred, timeout_s: float = 3.0, since: int | None = None):
        """The first frame (from index ``since``) satisfying ``pred``, or None after ``timeout_s`` wall s."""
        i = len(self.frames) if since is None else since
        end = time.monotonic() + timeout_s
        while True:
            while i < len(self.frames):
                m = self.frames[i][1]
                i += 1
                if pred(m):
                    return m
            if time.monotonic() >= end:
                return None
            self.pump(0.05)

    def of(self, mtype: str, since: int, cond=lambda m: True) -> list:
        return [m for _, m in self.frames[since:] if m.get_type() == mtype and cond(m)]

    def _ack(self, cmd: int, mark: int):
        ack = self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd, 5.0, mark)
        return None if ack is None else ack.result

    def command_long(self, cmd: int, *p: float):
        p = list(p) + [0.0] * (7 - len(p))
        mark = len(self.frames)
        self.c.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
        return self._ack(cmd, mark)

    def command_int(self, cmd: int, frame=0, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0):
        mark = len(self.frames)
        self.c.mav.command_int_send(self.sysid, 1, frame, cmd, 0, 0, p1, p2, p3, p4, x, y, z)
        return self._ack(cmd, mark)

    def heartbeat(self, cond=lambda m: True, timeout_s: float = 5.0, since: int | None = None):
        return self.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1 and cond(m),
                         timeout_s, since)

    def close(self) -> None:
        self.c.close()


def _sim_span_s(link: _Link, since: int) -> float:
    stamps = [m.time_boot_ms for m in link.of("GLOBAL_POSITION_INT", since)]
    return (stamps[-1] - stamps[0]) / 1000.0 if len(stamps) >= 2 else 0.0


def _listen_sim(link: _Link, sim_s: float, wall_timeout_s: float = 40.0) -> int:
    """Pump until ``sim_s`` of the autopilot's time (GLOBAL_POSITION_INT stamps) passed; returns the start index."""
    mark = len(link.frames)
    end = time.monotonic() + wall_timeout_s
    while time.monotonic() < end and _sim_span_s(link, mark) < sim_s:
        link.pump(0.2)
    return mark


def _rate_hz(link: _Link, mtype: str, since: int) -> float:
    """Messages per second of the autopilot's time: from the message's own stamps where it has them."""
    msgs = link.of(mtype, since)
    stamps = [m.time_boot_ms for m in msgs if hasattr(m, "time_boot_ms")]
    if len(stamps) >= 3 and stamps[-1] > stamps[0]:
        return (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1000.0)
    span = _sim_span_s(link, since)
    return len(msgs) / span if span > 0 else float("nan")


def _ftp(link: _Link, seq: int, opcode: int, data: bytes = b"") -> tuple | None:
    payload = bytes([seq & 0xFF, seq >> 8, 0, opcode, len(data), 0, 0, 0, 0, 0, 0, 0]) + data
    mark = len(link.frames)
    link.c.mav.file_transfer_protocol_send(0, link.sysid, 1, list(payload.ljust(251, b"\0")))
    r = link.wait(lambda m: m.get_type() == "FILE_TRANSFER_PROTOCOL" and (m.payload[0] | m.payload[1] << 8) == seq + 1
                  and m.payload[5] == opcode, 3.0, mark)
    if r is None:
        return None
    return (r.payload[3], r.payload[12] if r.payload[3] == 129 else None)     # (ACK 128 / NAK 129, NAK error)


def _last(link: _Link, mtype: str):
    for _, m in reversed(link.frames):
        if m.get_type() == mtype:
            return m
    return None


def _in_air(link: _Link, sysid: int, a: dict, takeoff: bool, timeout_s: float = 120.0) -> None:
    """The questions in flight (keys ``air.*``); ``takeoff``: from parked (TAKEOFF to 60 m first)."""
    link.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 100000)
    link.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 200000)
    if takeoff:
        link.c.mav.param_set_send(sysid, 1, b"TKOFF_ALT", 60.0, M.MAV_PARAM_TYPE_REAL32)
        assert link.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 13) == ACC
        assert link.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACC
        end = time.monotonic() + timeout_s
        while (_last(link, "GLOBAL_POSITION_INT") is None or _last(link, "GLOBAL_POSITION_INT").relative_alt < 50000):
            assert time.monotonic() < end, "no climb to 50 m after take-off"
            link.pump(0.2)
    for t in ("ATTITUDE", "GLOBAL_POSITION_INT"):
        assert link.wait(lambda m, t=t: m.get_type() == t, 20.0, 0) is not None, f"no {t}"
    a["air.mode.GUIDED"] = link.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15)
    hb = link.heartbeat(lambda m: m.custom_mode == 15, since=len(link.frames))
    a["air.hb.flag.armed"] = None if hb is None else bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    a["air.hb.system_status"] = None if hb is None else hb.system_status
    mark = len(link.frames)
    link.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)
    ess = link.wait(lambda m: m.get_type() == "EXTENDED_SYS_STATE", 3.0, mark)
    a["air.ess.landed_state"] = None if ess is None else ess.landed_state
    a["air.disarm"] = link.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    a["air.in.GUIDED_CHANGE_SPEED"] = link.command_int(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 20.0)
    a["air.in.GUIDED_CHANGE_SPEED.above_max"] = link.command_int(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 40.0)
    rel = _last(link, "GLOBAL_POSITION_INT").relative_alt / 1000.0
    a["air.in.GUIDED_CHANGE_ALTITUDE"] = link.command_int(M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 6, z=round(rel))
    # a left bank of 40 deg streamed for 8 s, then nothing: held, then the fixed 3 s override lapses
    phi = math.radians(-40.0)
    q = [math.cos(phi / 2), math.sin(phi / 2), 0.0, 0.0]
    t0 = _last(link, "ATTITUDE").time_boot_ms
    while _last(link, "ATTITUDE").time_boot_ms - t0 < 8000:
        link.c.mav.set_attitude_target_send(0, sysid, 1, 198, q, 0, 0, 0, 0)
        link.pump(0.05)
    t_stop = _last(link, "ATTITUDE").time_boot_ms
    mark = len(link.frames)
    while _last(link, "ATTITUDE").time_boot_ms - t_stop < 7000:
        link.pump(0.2)
    held = [m.roll for m in link.of("ATTITUDE", 0) if t_stop - 3000 <= m.time_boot_ms <= t_stop]
    a["air.roll_held_deg"] = math.degrees(sum(held) / len(held)) if held else None
    after = [m for m in link.of("ATTITUDE", mark) if abs(m.roll - phi) > math.radians(4.0)]
    a["air.override_lapse_s"] = (after[0].time_boot_ms - t_stop) / 1000.0 if after else None
    a["air.fallback_max_bank_deg"] = max((abs(math.degrees(m.roll)) for m in link.of("ATTITUDE", mark)), default=None)


def interrogate_in_air(uri: str, sysid: int) -> dict:
    """The in-flight questions of an aircraft already flying (the imitation's default start)."""
    a: dict[str, object] = {}
    link = _Link(uri, sysid)
    try:
        assert link.heartbeat() is not None
        link.pump(1.0)
        _in_air(link, sysid, a, takeoff=False)
    finally:
        link.close()
    return a


def interrogate(uri: str, sysid: int, alive=lambda: True, ready_timeout_s: float = 90.0, fly: bool = False) -> dict:
    """Ask the autopilot at ``uri`` the conformance questions; a flat dict of its answers.
    ``fly``: then take off and ask the in-flight ones too (:func:`_in_air`)."""
    a: dict[str, object] = {}
    link = _Link(uri, sysid, alive)
    try:
        # ready: out of INITIALISING, pre-arm checks pass, a 3D fix, home known
        end = time.monotonic() + ready_timeout_s
        while time.monotonic() < end:
            link.pump(0.5)
            hb = [m for _, m in link.frames if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1]
            st = [m for _, m in link.frames if m.get_type() == "SYS_STATUS"]
            gps = [m for _, m in link.frames if m.get_type() == "GPS_RAW_INT"]
            if hb and hb[-1].custom_mode != 16 and st and st[-1].onboard_control_sensors_health & \
                    M.MAV_SYS_STATUS_PREARM_CHECK and gps and gps[-1].fix_type >= 3:
                break
        else:
            raise AssertionError(f"{uri}: not ready (pre-arm, GPS) after {ready_timeout_s} s")
        # ---- heartbeat, sequence numbers, default stream rates (nothing asked yet)
        mark = _listen_sim(link, 10.0)
        hb = link.of("HEARTBEAT", mark, lambda m: m.get_srcComponent() == 1)[-1]
        a["hb.type"], a["hb.autopilot"], a["hb.custom_mode"] = hb.type, hb.autopilot, hb.custom_mode
        a["hb.system_status"], a["hb.mavlink_version"] = hb.system_status, hb.mavlink_version
        for name, flag in (("armed", M.MAV_MODE_FLAG_SAFETY_ARMED), ("custom", M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                           ("manual_input", M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED),
                           ("stabilize", M.MAV_MODE_FLAG_STABILIZE_ENABLED), ("guided", M.MAV_MODE_FLAG_GUIDED_ENABLED)):
            a[f"hb.flag.{name}"] = bool(hb.base_mode & flag)
        seqs = [m.get_seq() for _, m in link.frames[mark:] if m.get_srcComponent() == 1]
        steps = [(b - x) % 256 for x, b in zip(seqs, seqs[1:])]
        a["seq.fraction_plus_one"] = sum(1 for s in steps if s == 1) / max(1, len(steps))
        a["seq.distinct"] = len(set(seqs))
        for t in RATED:
            a[f"rate.{t}"] = _rate_hz(link, t, mark)
        # ---- SYS_STATUS bits, EXTENDED_SYS_STATE
        st = link.of("SYS_STATUS", mark)[-1]
        for name, bit in STATUS_BITS.items():
            a[f"sys_status.{name}"] = (bool(st.onboard_control_sensors_present & bit),
                                       bool(st.onboard_control_sensors_enabled & bit),
                                       bool(st.onboard_control_sensors_health & bit))
        mark = len(link.frames)
        a["request.EXTENDED_SYS_STATE"] = link.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)
        ess = link.wait(lambda m: m.get_type() == "EXTENDED_SYS_STATE", 3.0, mark)
        a["ess.landed_state"] = None if ess is None else ess.landed_state
        a["ess.vtol_state"] = None if ess is None else ess.vtol_state
        # ---- parameters
        for name in QUERIED:
            mark = len(link.frames)
            link.c.mav.param_request_read_send(sysid, 1, name.encode(), -1)
            pv = link.wait(lambda m, n=name: m.get_type() == "PARAM_VALUE" and m.param_id == n, 1.5, mark)
            a[f"param.{name}"] = None if pv is None else (round(pv.param_value, 4), pv.param_type)
            if pv is not None:
                a["param.read_by_name_index"] = pv.param_index
        mark = len(link.frames)
        link.c.mav.param_request_list_send(sysid, 1)
        quiet_until = time.monotonic() + 3.0
        hard_end = time.monotonic() + 60.0    # ArduPlane re-sends a PARAM_VALUE whenever a value changes
        seen: set[int] = set()
        count = None
        while time.monotonic() < min(quiet_until, hard_end):
            if count is not None and seen >= set(range(count)):
                break
            n = len(link.frames)
            link.pump(0.2)
            for _, m in link.frames[n:]:
                if m.get_type() == "PARAM_VALUE":
                    seen.add(m.param_index)
                    count = m.param_count
                    quiet_until = time.monotonic() + 3.0
        a["params.count"] = count
        a["params.list_complete"] = count is not None and seen >= set(range(count))
        # ---- outside GUIDED (LOITER), parked
        a["mode.LOITER"] = link.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12)
        a["hb.LOITER.custom_mode"] = getattr(link.heartbeat(lambda m: m.custom_mode == 12), "custom_mode", None)
        lat, lon = int(round(HOME[0] * 1e7)) + 20000, int(round(HOME[1] * 1e7)) + 20000
        a["out.GUIDED_CHANGE_SPEED"] = link.command_int(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 20.0)
        a["out.GUIDED_CHANGE_ALTITUDE"] = link.command_int(M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 6, z=120.0)
        a["out.DO_REPOSITION"] = link.command_int(M.MAV_CMD_DO_REPOSITION, 6, -1, 0, 0, 0, lat, lon, 100.0)
        a["mode.unknown_99"] = link.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 99)
        a["mode.no_custom_flag"] = link.command_long(M.MAV_CMD_DO_SET_MODE, 0, 15)
        # ---- GUIDED (accepted while disarmed on the ground)
        a["mode.GUIDED"] = link.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15)
        hbg = link.heartbeat(lambda m: m.custom_mode == 15)
        a["hb.GUIDED.custom_mode"] = getattr(hbg, "custom_mode", None)
        a["hb.GUIDED.flag.guided"] = None if hbg is None else bool(hbg.base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED)
        a["hb.GUIDED.flag.armed"] = None if hbg is None else bool(hbg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        a["in.GUIDED_CHANGE_SPEED"] = link.command_int(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 20.0)
        a["in.GUIDED_CHANGE_SPEED.above_max"] = link.command_int(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 40.0)
        a["in.GUIDED_CHANGE_SPEED.below_min"] = link.command_int(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 5.0)
        a["in.GUIDED_CHANGE_SPEED.ground_speed"] = link.command_int(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 1, 20.0)
        a["in.GUIDED_CHANGE_SPEED.long"] = link.command_long(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 20.0)
        a["in.GUIDED_CHANGE_ALTITUDE"] = link.command_int(M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 6, z=120.0)
        a["in.GUIDED_CHANGE_ALTITUDE.frame3"] = link.command_int(M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 3, z=120.0)
        a["in.GUIDED_CHANGE_ALTITUDE.z0"] = link.command_int(M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 6, z=0.0)
        a["in.GUIDED_CHANGE_ALTITUDE.local_ned"] = link.command_int(M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 1, z=120.0)
        a["in.GUIDED_CHANGE_ALTITUDE.long"] = link.command_long(M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0, 0, 0, 0, 0, 120.0)
        a["in.DO_REPOSITION"] = link.command_int(M.MAV_CMD_DO_REPOSITION, 6, -1, 0, 0, 0, lat, lon, 100.0)
        a["in.DO_REPOSITION.radius_ccw"] = link.command_int(M.MAV_CMD_DO_REPOSITION, 6, -1, 0, 80.0, 1.0, lat, lon,
                                                            100.0)
        a["in.DO_REPOSITION.zero_latlon"] = link.command_int(M.MAV_CMD_DO_REPOSITION, 6, -1, 0, 0, 0, 0, 0, 100.0)
        a["in.DO_REPOSITION.long"] = link.command_long(M.MAV_CMD_DO_REPOSITION, -1, 0, 0, 0, HOME[0], HOME[1], 100.0)
        a["in.DO_CHANGE_SPEED"] = link.command_long(M.MAV_CMD_DO_CHANGE_SPEED, 0, 20.0, -1)
        mark = len(link.frames)
        link.c.mav.set_attitude_target_send(0, sysid, 1, 198, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0)
        link.pump(1.0)
        a["in.SET_ATTITUDE_TARGET.acked"] = bool(link.of("COMMAND_ACK", mark))
        # ---- other commands
        a["cmd.unknown_long"] = link.command_long(31999)
        a["cmd.unknown_int"] = link.command_int(31999)
        a["cmd.disarm_on_ground"] = link.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        a["cmd.REQUEST_AUTOPILOT_CAPABILITIES"] = link.command_long(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
        a["request.unknown_9999"] = link.command_long(M.MAV_CMD_REQUEST_MESSAGE, 9999)
        a["request.PARAM_VALUE"] = link.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_PARAM_VALUE)
        mark = len(link.frames)
        a["request.AUTOPILOT_VERSION"] = link.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        av = link.wait(lambda m: m.get_type() == "AUTOPILOT_VERSION", 3.0, mark)
        a["version.major_minor"] = None if av is None else (av.flight_sw_version >> 24, (av.flight_sw_version >> 16) & 0xFF)
        for name, bit in CAPS.items():
            a[f"version.cap.{name}"] = None if av is None else bool(av.capabilities & bit)
        for label, cmd, args in (("request.HOME_POSITION", M.MAV_CMD_REQUEST_MESSAGE, (M.MAVLINK_MSG_ID_HOME_POSITION,)),
                                 ("cmd.GET_HOME_POSITION", M.MAV_CMD_GET_HOME_POSITION, ())):
            mark = len(link.frames)
            a[label] = link.command_long(cmd, *args)
            home = link.wait(lambda m: m.get_type() == "HOME_POSITION", 3.0, mark)
            a[f"{label}.lat_deg"] = None if home is None else home.latitude / 1e7
            a[f"{label}.lon_deg"] = None if home is None else home.longitude / 1e7
            a[f"{label}.alt_m"] = None if home is None else home.altitude / 1000.0
        # ---- message intervals
        a["interval.set_unknown_9999"] = link.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 100000)
        a["interval.get_unknown_9999"] = link.command_long(M.MAV_CMD_GET_MESSAGE_INTERVAL, 9999)
        mark = len(link.frames)
        a["interval.get_ATTITUDE"] = link.command_long(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
        mi = link.wait(lambda m: m.get_type() == "MESSAGE_INTERVAL" and m.message_id == 30, 3.0, mark)
        a["interval.get_ATTITUDE.us"] = None if mi is None else mi.interval_us
        a["interval.set_ATTITUDE_10Hz"] = link.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 100000)
        link.pump(0.5)
        mark = _listen_sim(link, 5.0)
        a["rate.ATTITUDE.asked_10Hz"] = _rate_hz(link, "ATTITUDE", mark)
        a["interval.set_ATTITUDE_default"] = link.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 0)
        # ---- mission protocol: item 0 = home, nothing else
        mark = len(link.frames)
        link.c.mav.mission_request_list_send(sysid, 1, 0)
        mc = link.wait(lambda m: m.get_type() == "MISSION_COUNT" and m.mission_type == 0, 3.0, mark)
        a["mission.count"] = None if mc is None else mc.count
        mark = len(link.frames)
        link.c.mav.mission_request_int_send(sysid, 1, 0, 0)
        it = link.wait(lambda m: m.get_type() == "MISSION_ITEM_INT", 3.0, mark)
        a["mission.item0"] = None if it is None else (it.seq, it.frame, it.command, it.autocontinue)
        a["mission.item0.lat_deg"] = None if it is None else it.x / 1e7
        a["mission.item0.lon_deg"] = None if it is None else it.y / 1e7
        a["mission.item0.alt_m"] = None if it is None else it.z
        mark = len(link.frames)
        link.c.mav.mission_request_int_send(sysid, 1, 5, 0)
        ack = link.wait(lambda m: m.get_type() in ("MISSION_ACK", "MISSION_ITEM_INT"), 3.0, mark)
        a["mission.item5"] = None if ack is None else (ack.get_type(), getattr(ack, "type", None))
        link.c.mav.mission_ack_send(sysid, 1, 0, 0)
        for mtype, label in ((1, "fence"), (2, "rally")):
            mark = len(link.frames)
            link.c.mav.mission_request_list_send(sysid, 1, mtype)
            mc = link.wait(lambda m, t=mtype: m.get_type() == "MISSION_COUNT" and m.mission_type == t, 3.0, mark)
            a[f"mission.{label}.count"] = None if mc is None else mc.count
        # ---- TIMESYNC, PING
        mark = len(link.frames)
        link.c.mav.timesync_send(0, 123456789)
        ts = link.wait(lambda m: m.get_type() == "TIMESYNC" and m.ts1 == 123456789, 3.0, mark)
        a["timesync.answered"] = ts is not None
        gp = link.of("GLOBAL_POSITION_INT", 0)
        a["timesync.tc1_minus_boot_s"] = None if ts is None else ts.tc1 / 1e9 - gp[-1].time_boot_ms / 1000.0
        mark = len(link.frames)
        link.c.mav.ping_send(int(time.time() * 1e6), 7, 0, 0)
        link.pump(1.0)
        a["ping.answered"] = bool(link.of("PING", mark))
        # ---- MAVFTP
        a["ftp.terminate"] = _ftp(link, 10, 1)
        a["ftp.list_size0"] = _ftp(link, 12, 3)
        a["ftp.open_missing"] = _ftp(link, 14, 4, b"/no_such_file")
        a["ftp.unknown_opcode"] = _ftp(link, 16, 77)
        a["ftp.open_param_pck.answered"] = _ftp(link, 18, 4, b"@PARAM/param.pck") is not None
        _ftp(link, 20, 2)                        # reset sessions (closes what the real one opened)
        # ---- STATUSTEXT: a long text in MAVLink 2 chunks does not disturb it
        link.c.mav.statustext_send(M.MAV_SEVERITY_INFO, b"c" * 50, id=7, chunk_seq=0)
        link.c.mav.statustext_send(M.MAV_SEVERITY_INFO, b"end", id=7, chunk_seq=1)
        a["statustext.still_answering"] = link.heartbeat(timeout_s=5.0) is not None
        # ---- SET_MODE message (no ACK) back to MANUAL
        mark = len(link.frames)
        link.c.mav.set_mode_send(sysid, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0)
        a["set_mode_msg.custom_mode"] = getattr(link.heartbeat(lambda m: m.custom_mode == 0, since=mark),
                                                "custom_mode", None)
        a["set_mode_msg.acked"] = bool(link.of("COMMAND_ACK", mark))
        if fly:
            _in_air(link, sysid, a, takeoff=True)
    finally:
        link.close()
    return a


# ---------------------------------------------------------------------------------------------- expectations

#: what the real ArduPlane 4.7 SITL answered (measured with /work/shared/ardupilot/arduplane, parked,
#: disarmed, MANUAL); the imitation must answer the same. Keys not listed are compared by RULES only.
EXPECTED = {
    "hb.type": M.MAV_TYPE_FIXED_WING, "hb.autopilot": M.MAV_AUTOPILOT_ARDUPILOTMEGA, "hb.custom_mode": 0,
    "hb.system_status": M.MAV_STATE_STANDBY, "hb.mavlink_version": 3, "hb.flag.armed": False, "hb.flag.custom": True,
    "hb.flag.manual_input": True, "hb.flag.stabilize": True, "hb.flag.guided": False,
    "param.MAV_SYSID": (SYSID, M.MAV_PARAM_TYPE_INT16), "param.SYSID_THISMAV": None, "param.GUID_TIMEOUT": None,
    "param.SR1_POSITION": None, "param.ROLL_LIMIT_DEG": (65.0, M.MAV_PARAM_TYPE_REAL32),
    "param.AIRSPEED_MIN": (10.0, M.MAV_PARAM_TYPE_INT16), "param.AIRSPEED_MAX": (30.0, M.MAV_PARAM_TYPE_INT16),
    "param.AIRSPEED_CRUISE": (22.0, M.MAV_PARAM_TYPE_REAL32), "param.WP_LOITER_RAD": (80.0, M.MAV_PARAM_TYPE_INT16),
    "param.MAV1_POSITION": (1.0, M.MAV_PARAM_TYPE_INT16), "param.read_by_name_index": 65535,
    "params.list_complete": True,
    "sys_status.AHRS": (True, True, True), "sys_status.PREARM": (True, True, True),
    "sys_status.GEOFENCE": (False, False, True), "sys_status.GPS": (True, True, True),
    "sys_status.GYRO": (True, True, True), "sys_status.ACCEL": (True, True, True),
    "request.EXTENDED_SYS_STATE": ACC, "ess.landed_state": M.MAV_LANDED_STATE_ON_GROUND,
    "ess.vtol_state": M.MAV_VTOL_STATE_UNDEFINED,
    "mode.LOITER": ACC, "hb.LOITER.custom_mode": 12, "out.GUIDED_CHANGE_SPEED": FAIL,
    "out.GUIDED_CHANGE_ALTITUDE": FAIL, "out.DO_REPOSITION": FAIL, "mode.unknown_99": FAIL,
    "mode.no_custom_flag": DEN, "mode.GUIDED": ACC, "hb.GUIDED.custom_mode": 15, "hb.GUIDED.flag.guided": True,
    "hb.GUIDED.flag.armed": False,
    "in.GUIDED_CHANGE_SPEED": ACC, "in.GUIDED_CHANGE_SPEED.above_max": FAIL, "in.GUIDED_CHANGE_SPEED.below_min": FAIL,
    "in.GUIDED_CHANGE_SPEED.ground_speed": DEN, "in.GUIDED_CHANGE_SPEED.long": ACC, "in.GUIDED_CHANGE_ALTITUDE": ACC,
    "in.GUIDED_CHANGE_ALTITUDE.frame3": ACC, "in.GUIDED_CHANGE_ALTITUDE.z0": DEN,
    "in.GUIDED_CHANGE_ALTITUDE.local_ned": DEN, "in.GUIDED_CHANGE_ALTITUDE.long": ACC, "in.DO_REPOSITION": ACC,
    "in.DO_REPOSITION.radius_ccw": ACC, "in.DO_REPOSITION.zero_latlon": DEN, "in.DO_REPOSITION.long": UNS,
    "in.DO_CHANGE_SPEED": ACC, "in.SET_ATTITUDE_TARGET.acked": False,
    "cmd.unknown_long": UNS, "cmd.unknown_int": UNS, "cmd.disarm_on_ground": ACC,
    "cmd.REQUEST_AUTOPILOT_CAPABILITIES": ACC, "request.unknown_9999": FAIL, "request.PARAM_VALUE": ACC,
    "request.AUTOPILOT_VERSION": ACC, "version.major_minor": (4, 7), **{f"version.cap.{c}": True for c in CAPS},
    "request.HOME_POSITION": ACC, "cmd.GET_HOME_POSITION": ACC,
    "interval.set_unknown_9999": DEN, "interval.get_unknown_9999": FAIL, "interval.get_ATTITUDE": ACC,
    "interval.get_ATTITUDE.us": 1000000, "interval.set_ATTITUDE_10Hz": ACC, "interval.set_ATTITUDE_default": ACC,
    "mission.count": 1, "mission.item0": (0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 1),
    "mission.item5": ("MISSION_ACK", M.MAV_MISSION_INVALID_SEQUENCE), "mission.fence.count": 0,
    "mission.rally.count": 0, "timesync.answered": True, "ping.answered": False,
    "ftp.terminate": (128, None), "ftp.list_size0": (129, 3), "ftp.open_missing": (129, 10),
    "ftp.unknown_opcode": (129, 1), "ftp.open_param_pck.answered": True, "statustext.still_answering": True,
    "set_mode_msg.custom_mode": 0, "set_mode_msg.acked": False,
    "air.mode.GUIDED": ACC, "air.hb.flag.armed": True, "air.hb.system_status": M.MAV_STATE_ACTIVE,
    "air.ess.landed_state": M.MAV_LANDED_STATE_IN_AIR, "air.disarm": FAIL, "air.in.GUIDED_CHANGE_SPEED": ACC,
    "air.in.GUIDED_CHANGE_SPEED.above_max": FAIL, "air.in.GUIDED_CHANGE_ALTITUDE": ACC,
}

#: how the two answer sets are compared: "exact", ("rel", tol), ("abs", tol), ("min", x) (both >= x), None: reported
RULES: dict[str, object] = {k: "exact" for k in EXPECTED}
RULES.update({
    "seq.fraction_plus_one": ("min", 0.98), "seq.distinct": ("min", 50), "params.count": ("min", 20),
    **{f"rate.{t}": ("abs", 0.3) for t in RATED if t != "EXTENDED_SYS_STATE"},
    "rate.EXTENDED_SYS_STATE": ("abs", 0.05),
    "air.roll_held_deg": ("abs", 3.0), "air.override_lapse_s": ("abs", 0.6),
    "rate.ATTITUDE.asked_10Hz": ("rel", 0.2), "timesync.tc1_minus_boot_s": ("abs", 5.0),
    **{f"{p}.{f}": ("abs", 2e-5) for p in ("request.HOME_POSITION", "cmd.GET_HOME_POSITION", "mission.item0")
       for f in ("lat_deg", "lon_deg")},
    **{f"{p}.alt_m": ("abs", 1.0) for p in ("request.HOME_POSITION", "cmd.GET_HOME_POSITION", "mission.item0")},
})


def _agree(rule, x, y) -> bool:
    if rule == "exact":
        return x == y
    kind, tol = rule
    if x is None or y is None or (isinstance(x, float) and math.isnan(x)) or (isinstance(y, float) and math.isnan(y)):
        return False
    if kind == "min":
        return x >= tol and y >= tol
    if kind == "abs":
        return abs(x - y) <= tol
    return abs(x - y) <= tol * max(abs(x), abs(y))


def _differences(a: dict, b: dict) -> list[str]:
    return [f"{k}: {a.get(k)!r} vs {b.get(k)!r}" for k, rule in RULES.items() if not _agree(rule, a.get(k), b.get(k))]


# ---------------------------------------------------------------------------------------------- the two SITLs


def _scenario(n: int = 1):
    data = {"name": "conformance", "origin": {"lat_deg": HOME[0], "lon_deg": HOME[1], "alt_m": HOME[2]},
            "circle": {"center_m": [0.0, 0.0], "radius_m": 300.0},
            "airframe": {"v_c_mps": 17.0, "v_min_mps": 13.0, "v_max_mps": 22.0, "omega_max_radps": 0.25,
                         "r_uav_m": 1.5},
            "uavs": [{"id": SYSID + i, "x_m": 300.0 * i, "y_m": 0.0, "theta_deg": 0.0} for i in range(n)]}
    return parse_scenario(data, "conformance")


@pytest.fixture(scope="module")
def imitation_answers():
    sc = _scenario()
    srv = SitlServer(sc, speedup=SPEEDUP, base_port=free_port_block(1), mode="MANUAL", start="disarmed",
                     params=SAME_PARAMS)
    with srv:
        a = interrogate(f"udpout:127.0.0.1:{srv.port_of(SYSID)}", SYSID, ready_timeout_s=60.0)
    srv = SitlServer(sc, speedup=SPEEDUP, base_port=free_port_block(1), mode="LOITER", params=SAME_PARAMS)
    with srv:
        a.update(interrogate_in_air(f"udpout:127.0.0.1:{srv.port_of(SYSID)}", SYSID))
    return a


def launch_arduplane(binary: str, workdir: Path, sysid: int, speedup: float):
    """Start the real ArduPlane SITL (``--model plane``) in ``workdir``; (process, SERIAL0 TCP port).
    The instance number comes from the launcher's lock-held block of free ones (below 250: arduplane
    keeps it in 8 bits, and -I 285 ran as 29, on ports the test did not wait on)."""
    from sitl.ardupilot.launcher import InstanceBlock
    try:
        block = InstanceBlock(1)
    except RuntimeError as exc:
        pytest.skip(str(exc))
    instance = block.base
    parm = Path(binary).with_name("plane.parm")
    defaults = workdir / "conformance.parm"
    text = parm.read_text() if parm.is_file() else ""
    defaults.write_text(text + "".join(f"\n{k} {v}" for k, v in SAME_PARAMS.items()) + "\n")
    cmd = [binary, "--model", "plane", "-I", str(instance), "--speedup", f"{speedup:g}", "--wipe",
           "--defaults", str(defaults), "--home", f"{HOME[0]},{HOME[1]},{HOME[2]:g},0", "--sysid", str(sysid)]
    log = open(workdir / "arduplane.log", "w")
    proc = subprocess.Popen(cmd, cwd=workdir, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    log.close()
    proc.instance_block = block          # held (lock files) while the process lives; stop_process frees it
    return proc, 5760 + 10 * instance


def stop_process(proc: subprocess.Popen, grace_s: float = 5.0) -> None:
    """SIGTERM its process group, SIGKILL after ``grace_s`` (the real SITL has been seen ignoring SIGTERM)."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(timeout=5)
    block = getattr(proc, "instance_block", None)
    if block is not None:
        block.release()


def _arduplane_binary() -> str:
    path = os.environ.get("ORBIT_ARDUPLANE")
    if not path:
        pytest.skip("ORBIT_ARDUPLANE is not set (path of an ArduPlane 4.7 SITL binary, e.g. arduplane)")
    if not (os.path.isfile(path) and os.access(path, os.X_OK)):
        pytest.skip(f"ORBIT_ARDUPLANE={path}: no executable there")
    return path


@pytest.fixture(scope="module")
def real_answers(tmp_path_factory):
    binary = _arduplane_binary()
    work = tmp_path_factory.mktemp("arduplane")
    proc, port = launch_arduplane(binary, work, SYSID, SPEEDUP)
    try:
        link_uri = f"tcp:127.0.0.1:{port}"
        end = time.monotonic() + 20
        while True:                    # SERIAL0 listens once the process is up
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                    pass
                break
            except OSError:
                if time.monotonic() > end or proc.poll() is not None:
                    raise AssertionError(f"arduplane did not open TCP {port}:\n{(work / 'arduplane.log').read_text()}")
                time.sleep(0.2)
        return interrogate(link_uri, SYSID, alive=lambda: proc.poll() is None, ready_timeout_s=90.0, fly=True)
    finally:
        stop_process(proc)
        assert proc.poll() is not None
        shutil.rmtree(work / "logs", ignore_errors=True)


# ---------------------------------------------------------------------------------------------- tests


def test_that_the_imitation_answers_what_arduplane_4_7_was_measured_to_answer(imitation_answers):
    a = imitation_answers
    wrong = [f"{k}: {a.get(k)!r}, ArduPlane 4.7: {v!r}" for k, v in EXPECTED.items() if a.get(k) != v]
    assert not wrong, "\n".join(wrong)
    assert a["seq.fraction_plus_one"] >= 0.98 and a["seq.distinct"] >= 50
    for t in RATED[:-1]:
        assert a[f"rate.{t}"] == pytest.approx(1.0, abs=0.3), t          # ~1 Hz unasked
    assert a["rate.EXTENDED_SYS_STATE"] == 0.0                            # only on request
    assert a["rate.ATTITUDE.asked_10Hz"] == pytest.approx(10.0, rel=0.2)
    assert abs(a["timesync.tc1_minus_boot_s"]) < 3.0
    for p in ("request.HOME_POSITION", "cmd.GET_HOME_POSITION", "mission.item0"):
        assert a[f"{p}.lat_deg"] == pytest.approx(HOME[0], abs=2e-6) and a[f"{p}.alt_m"] == pytest.approx(HOME[2], abs=0.5)
    assert a["air.roll_held_deg"] == pytest.approx(-40.0, abs=3.0)
    assert a["air.override_lapse_s"] == pytest.approx(3.0, abs=0.6)        # the fixed 3 s, not a parameter
    assert a["air.fallback_max_bank_deg"] <= 65.0 + 1.0                     # ROLL_LIMIT_DEG


def test_that_the_imitation_and_the_real_arduplane_answer_alike(imitation_answers, real_answers):
    diff = _differences(imitation_answers, real_answers)
    assert not diff, "imitation vs ArduPlane:\n" + "\n".join(diff)


def _coordinated_ratios(srv, uav_ids: list[int], phi: float) -> list[float]:
    """Stream a GUIDED roll of ``phi`` to each UAV; achieved course rate / (g tan(phi) / v) for each."""
    links = [mavutil.mavlink_connection(f"udpout:127.0.0.1:{srv.port_of(u)}", source_system=255,
                                        source_component=190) for u in uav_ids]
    try:
        for u, lk in zip(uav_ids, links):
            lk.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            lk.mav.command_long_send(u, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 15, 0, 0, 0, 0, 0)
        q = [math.cos(phi / 2), math.sin(phi / 2), 0.0, 0.0]
        t_settle, t_end = srv.t_s + 8.0, srv.t_s + 28.0
        pts: dict[int, list] = {u: [] for u in uav_ids}
        while srv.t_s < t_end:
            for u, lk in zip(uav_ids, links):
                lk.mav.set_attitude_target_send(0, u, 1, 198, q, 0, 0, 0, 0)
                if srv.t_s >= t_settle:
                    pts[u].append(srv.truth(u))
                while lk.recv_match(blocking=False) is not None:
                    pass
            time.sleep(0.02)
        out = []
        for u in uav_ids:
            # samples in a steady held turn: overridden, and not within 4 s after a lapse (a stalled sender)
            held, lapse_t = [], -1e9
            for p in pts[u]:
                if not p.guided_overridden:
                    lapse_t = p.t_s
                elif p.t_s - lapse_t > 4.0:
                    held.append(p)
            assert len(held) > 0.6 * len(pts[u]) > 0, (len(held), len(pts[u]))
            v = sum(p.v_mps for p in held) / len(held)
            omega = -sum(p.omega_radps for p in held) / len(held)        # right bank: clockwise
            out.append(omega / (G * math.tan(phi) / v))
        return out
    finally:
        for lk in links:
            lk.close()


def test_that_the_turn_efficiency_setting_scales_the_achieved_turn_rate():
    sc = _scenario(2)
    srv = SitlServer(sc, speedup=4.0, base_port=free_port_block(2), mode="LOITER", turn_efficiency=0.75,
                     params_by_id={SYSID + 1: {"SIM_TURN_EFF": 1.0}})
    with srv:
        assert srv.vehicle(SYSID).ap.params["SIM_TURN_EFF"] == 0.75
        r_under, r_full = _coordinated_ratios(srv, [SYSID, SYSID + 1], math.radians(30))
    assert r_under == pytest.approx(0.75, abs=0.04), (r_under, r_full)
    assert r_full == pytest.approx(1.0, abs=0.04), (r_under, r_full)
    assert r_under / r_full == pytest.approx(0.75, abs=0.02), (r_under, r_full)


def test_that_bad_turn_efficiency_and_start_values_exit_2(capsys):
    from sitl.jsbsim import cli
    assert cli.main(["--turn-efficiency", "0.1", "--duration-s", "1"]) == 2
    err = capsys.readouterr().err
    assert "--turn-efficiency" in err and err.count("\n") == 1
    with pytest.raises(SystemExit) as exc:
        cli.main(["--start", "sideways"])
    assert exc.value.code == 2


def test_that_talking_listeners_are_never_dropped_for_newcomers(capsys, monkeypatch):
    monkeypatch.setattr(mavlink_face, "MAX_REMOTES", 3)
    srv = SitlServer(_scenario(), speedup=10.0, base_port=free_port_block(1), start="disarmed", settle_s=0)
    with srv:
        port = srv.port_of(SYSID)
        links = [mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255) for _ in range(5)]
        try:
            def hello(ls):
                for lk in ls:
                    lk.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hello(links[:3])
            time.sleep(0.3)
            hello(links[3:])                    # two newcomers while three are talking
            got = [0] * 5
            end = time.monotonic() + 3.0
            while time.monotonic() < end:
                hello(links[:3])
                for i, lk in enumerate(links):
                    while (m := lk.recv_match(blocking=False)) is not None:
                        got[i] += m.get_type() == "HEARTBEAT"
                time.sleep(0.1)
            assert all(g > 0 for g in got[:3]), got         # the three talking listeners keep their telemetry
            assert got[3] == got[4] == 0, got               # the newcomers are ignored, not served
            assert srv.vehicle(SYSID).face.rejected_remotes >= 2
        finally:
            for lk in links:
                lk.close()
    err = capsys.readouterr().err
    assert "3 listeners active" in err and err.count("ignoring new listener") == 1


def test_that_long_status_texts_go_out_in_mavlink2_chunks():
    srv = SitlServer(_scenario(), speedup=10.0, base_port=free_port_block(1), start="disarmed", settle_s=0)
    with srv:
        link = _Link(f"udpout:127.0.0.1:{srv.port_of(SYSID)}", SYSID)
        try:
            link.pump(0.5)                     # a new listener gets the banner
            chunks = link.of("STATUSTEXT", 0)
        finally:
            link.close()
    assert len(chunks) >= 2 and len({c.id for c in chunks}) == 1 and chunks[0].id != 0
    assert [c.chunk_seq for c in chunks] == list(range(len(chunks)))
    text = "".join(c.text for c in chunks)
    assert text == mavlink_face.BANNER and len(text) > 50


def test_that_the_default_start_is_armed_in_the_air_and_refuses_to_disarm():
    srv = SitlServer(_scenario(), speedup=10.0, base_port=free_port_block(1))
    with srv:
        link = _Link(f"udpout:127.0.0.1:{srv.port_of(SYSID)}", SYSID)
        try:
            hb = link.heartbeat()
            assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == M.MAV_STATE_ACTIVE
            assert hb.custom_mode == 12
            mark = len(link.frames)
            assert link.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE) == ACC
            ess = link.wait(lambda m: m.get_type() == "EXTENDED_SYS_STATE", 3.0, mark)
            assert ess is not None and ess.landed_state == M.MAV_LANDED_STATE_IN_AIR
            assert link.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == FAIL
            assert link.heartbeat(since=len(link.frames)).base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        finally:
            link.close()
