"""The MAVLink 2 face of one simulated aircraft: a non-blocking UDP endpoint speaking like ArduPlane.

"udpin" semantics: the endpoint binds ``127.0.0.1:port`` and sends its telemetry to every remote
address that sent it a packet in the last :data:`REMOTE_TTL_S` wall seconds, plus any fixed
``--out`` addresses. At most :data:`MAX_REMOTES` remotes are served at once: a new one takes the
place of one that has gone quiet, never of one still talking; while all are active a newcomer is
ignored (one log line on stderr). Every received datagram is parsed by a parser of its own remote;
anything malformed is dropped without affecting the other aircraft.

Every frame carries the next sequence number (one counter per aircraft, as one ArduPilot channel).
"""
from __future__ import annotations

import math
import os
import socket
import sys
import time
from typing import TYPE_CHECKING, Callable

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from companion.geo import geodetic_from_enu, enu_from_geodetic  # noqa: E402

from .autopilot import MODES, MODE_NAMES, PARAM_SPECS, STREAM_PARAMS, ParamError  # noqa: E402

if TYPE_CHECKING:  # pragma: no cover
    from .server import Vehicle

REMOTE_TTL_S = 10.0
#: remotes served at once (each sent within REMOTE_TTL_S); beyond, newcomers are ignored, logged
MAX_REMOTES = 64
MAX_DATAGRAMS_PER_POLL = 64

M = mavlink
#: telemetry intervals with no stream parameter, seconds of sim time (None: only on request).
#: The others come from the ``MAV1_*`` stream-rate parameters (1 Hz by default, as ArduPlane 4.7).
DEFAULT_INTERVALS: dict[int, float | None] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 1.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: None,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: None,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: None,
}
#: what ArduPlane 4.7 reports as its version (4.7.0, FIRMWARE_VERSION_TYPE_DEV)
FLIGHT_SW_VERSION = 0x04070000
#: MAVFTP opcodes and NAK error codes used here
FTP_TERMINATE, FTP_RESET, FTP_LIST, FTP_OPEN_RO, FTP_ACK, FTP_NAK = 1, 2, 3, 4, 128, 129
FTP_ERR_FAIL, FTP_ERR_INVALID_SIZE, FTP_ERR_EOF, FTP_ERR_NOT_FOUND = 1, 3, 6, 10
#: the banner each new listener gets (longer than one STATUSTEXT: sent in MAVLink 2 chunks)
BANNER = "ArduPlane V4.7.0 imitation: orbit_trainer on JSBSim (sitl.jsbsim); not the real autopilot"

ORB_STATES = ("INITIAL_LOITER", "CRUISE", "COLLISION_AVOIDANCE", "FINAL_APPROACH", "ON_CIRCLE")


class _Parser:
    __slots__ = ("mav", "last_wall")

    def __init__(self) -> None:
        self.mav = mavlink.MAVLink(None)
        self.mav.robust_parsing = True
        self.last_wall = time.monotonic()


def _finite(*values: float) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def _clamp_int(v: float, lo: int, hi: int) -> int:
    if not math.isfinite(v):
        return 0
    return int(max(lo, min(hi, round(v))))


class MavlinkFace:
    """One aircraft's UDP endpoint. Driven by the server: :meth:`poll` then :meth:`send_due`."""

    def __init__(self, vehicle: "Vehicle", port: int, outs: tuple[tuple[str, int], ...] = (),
                 host: str = "127.0.0.1", wall_epoch_s: float | None = None):
        self.v = vehicle
        self.port = port
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self.outs = tuple(outs)
        self.remotes: dict[tuple[str, int], _Parser] = {}
        self.tx = mavlink.MAVLink(None, srcSystem=vehicle.sysid, srcComponent=1)
        self.intervals = dict(DEFAULT_INTERVALS)
        #: messages whose rate was set by SET_MESSAGE_INTERVAL (the stream parameters no longer apply)
        self.overridden: set[int] = set()
        self.apply_stream_params()
        self.next_due: dict[int, float] = {k: 0.0 for k in self.intervals}
        self.rejected_remotes = 0
        self._last_reject_log = -1e9
        self._statustext_id = 0
        self._after_ack: list[int] = []
        self.wall_epoch_s = time.time() if wall_epoch_s is None else wall_epoch_s
        self.rx_packets = 0
        self.rx_bad = 0
        self.tx_packets = 0

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass

    def stream_default(self, mid: int) -> float | None:
        """The interval of ``mid`` from its stream parameter (or the fixed default), s; None: off."""
        for name, mids in STREAM_PARAMS.items():
            if mid in mids:
                hz = self.v.ap.params[name]
                return 1.0 / hz if hz > 0 else None
        return DEFAULT_INTERVALS.get(mid)

    def apply_stream_params(self) -> None:
        for mid in DEFAULT_INTERVALS:
            if mid not in self.overridden:
                self.intervals[mid] = self.stream_default(mid)

    # ------------------------------------------------------------------ transport
    def _targets(self) -> list[tuple[str, int]]:
        now = time.monotonic()
        stale = [a for a, p in self.remotes.items() if now - p.last_wall > REMOTE_TTL_S]
        for a in stale:
            del self.remotes[a]
        out = list(self.remotes)
        for a in self.outs:
            if a not in self.remotes:
                out.append(a)
        return out

    def _send(self, msg, to: tuple[str, int] | None = None) -> None:
        try:
            buf = msg.pack(self.tx)
        except Exception:  # noqa: BLE001 - a value out of range must not stop the sim
            return
        self.tx.seq = (self.tx.seq + 1) % 256        # pack() does not advance it (send() would)
        for addr in ([to] if to is not None else self._targets()):
            try:
                self.sock.sendto(buf, addr)
                self.tx_packets += 1
            except OSError:
                pass

    def poll(self) -> None:
        """Read and handle every pending datagram (bounded per call)."""
        for _ in range(MAX_DATAGRAMS_PER_POLL):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return  # e.g. ICMP port unreachable reported on a later recv
            parser = self.remotes.get(addr)
            now = time.monotonic()
            if parser is None:
                if len(self.remotes) >= MAX_REMOTES:
                    for a in [a for a, p in self.remotes.items() if now - p.last_wall > REMOTE_TTL_S]:
                        del self.remotes[a]
                if len(self.remotes) >= MAX_REMOTES:
                    self._reject(addr, now)
                    continue
                parser = self.remotes[addr] = _Parser()
                self._statustext(BANNER, M.MAV_SEVERITY_INFO, addr)
            parser.last_wall = now
            try:
                msgs = parser.mav.parse_buffer(data) or []
            except Exception:  # noqa: BLE001 - hostile bytes: reset this remote's parser
                self.rx_bad += 1
                self.remotes[addr] = _Parser()
                continue
            for msg in msgs:
                try:
                    if msg.get_type() == "BAD_DATA":
                        self.rx_bad += 1
                        continue
                    self.rx_packets += 1
                    self._handle(msg, addr)
                except Exception:  # noqa: BLE001 - one bad message never stops the aircraft
                    self.rx_bad += 1

    def _reject(self, addr, now: float) -> None:
        """A new remote while MAX_REMOTES are active: ignore it (a listener still talking is never dropped)."""
        self.rejected_remotes += 1
        if now - self._last_reject_log >= 10.0:
            self._last_reject_log = now
            print(f"orbit sitl: UAV sysid {self.v.sysid} port {self.port}: {MAX_REMOTES} listeners active in the "
                  f"last {REMOTE_TTL_S:g} s; ignoring new listener {addr[0]}:{addr[1]} ({self.rejected_remotes} "
                  "datagrams ignored so far)", file=sys.stderr, flush=True)

    def _statustext(self, text: str, severity: int, to=None) -> None:
        """STATUSTEXT; longer than 50 characters: MAVLink 2 chunks sharing one ``id`` (``chunk_seq`` 0, 1, ...)."""
        raw = text.encode("utf-8", errors="replace")
        if len(raw) <= 50:
            self._send(self.tx.statustext_encode(severity, raw, 0, 0), to)
            return
        self._statustext_id = self._statustext_id % 65535 + 1
        for k in range(0, len(raw), 50):
            self._send(self.tx.statustext_encode(severity, raw[k:k + 50], self._statustext_id, k // 50), to)
        if len(raw) % 50 == 0:       # a full last chunk: an empty one ends the text
            self._send(self.tx.statustext_encode(severity, b"", self._statustext_id, len(raw) // 50), to)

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

    # ------------------------------------------------------------------ handling
    def _for_me(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.v.sysid):
            return False
        return target_component is None or target_component in (0, 1)

    def _handle(self, msg, addr) -> None:
        t = msg.get_type()
        if t == "HEARTBEAT":
            return
        if t == "SET_ATTITUDE_TARGET":
            if not self._for_me(msg.target_system, msg.target_component):
                return
            inv = (msg.type_mask ^ 0xFF) & 0xFF
            att = inv & 0b10000111
            if (att & 0b10000001) or att == 0b10000000:
                q0, q1, q2, q3 = msg.q
                if not _finite(q0, q1, q2, q3):
                    return
                roll = math.atan2(2.0 * (q0 * q1 + q2 * q3), 1.0 - 2.0 * (q1 * q1 + q2 * q2))
                self.v.ap.force_roll(roll, self.v.t_s)
            return
        if t == "NAMED_VALUE_INT":
            if msg.get_srcSystem() == self.v.sysid:
                name = msg.name.decode(errors="replace") if isinstance(msg.name, bytes) else str(msg.name)
                if name.rstrip("\x00") == "ORB_ST":
                    if 0 <= msg.value < len(ORB_STATES):
                        self.v.companion_state = ORB_STATES[msg.value]
                    elif msg.value == -1:          # the companion disengaged
                        self.v.companion_state = ""
            return
        if t == "SET_MODE":
            if msg.target_system == self.v.sysid and msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                self.v.set_mode(msg.custom_mode)
            return
        if t == "COMMAND_LONG":
            if not self._for_me(msg.target_system, msg.target_component):
                return
            res = self._command(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                              msg.param6, msg.param7), None, addr, long=True)
            self._ack(msg, res, addr)
            self._flush_after_ack()
            return
        if t == "COMMAND_INT":
            if not self._for_me(msg.target_system, msg.target_component):
                return
            res = self._command(msg.command, (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z),
                                msg.frame, addr, long=False)
            self._ack(msg, res, addr)
            self._flush_after_ack()
            return
        if t == "PARAM_REQUEST_LIST":
            if self._for_me(msg.target_system):
                names = list(PARAM_SPECS)
                for i, name in enumerate(names):
                    self._param_value(name, i, addr)
            return
        if t == "PARAM_REQUEST_READ":
            if self._for_me(msg.target_system):
                names = list(PARAM_SPECS)
                pid = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else \
                    msg.param_id.decode(errors="replace").rstrip("\x00")
                if msg.param_index >= 0:
                    if msg.param_index < len(names):
                        self._param_value(names[msg.param_index], msg.param_index, addr)
                elif pid in PARAM_SPECS:
                    self._param_value(pid, 65535, addr)     # ArduPlane: index -1 when read by name
            return
        if t == "PARAM_SET":
            if self._for_me(msg.target_system):
                pid = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else \
                    msg.param_id.decode(errors="replace").rstrip("\x00")
                if pid not in PARAM_SPECS or not _finite(msg.param_value):
                    return
                try:
                    self.v.ap.set_param(pid, msg.param_value)
                except ParamError:
                    pass
                if pid in STREAM_PARAMS:
                    self.apply_stream_params()
                self._param_value(pid, list(PARAM_SPECS).index(pid), None)
            return
        if t in ("MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_COUNT",
                 "MISSION_CLEAR_ALL"):
            if self._for_me(msg.target_system, msg.target_component):
                self._mission(msg, addr)
            return
        if t == "TIMESYNC":
            if msg.tc1 == 0:       # a request: answer with our clock (ns of sim time), echoing ts1
                self._send(self.tx.timesync_encode(int(self.v.t_s * 1e9), msg.ts1), addr)
            return
        if t == "FILE_TRANSFER_PROTOCOL":
            if self._for_me(msg.target_system, msg.target_component):
                self._ftp(msg, addr)
            return
        # PING: ArduPlane 4.7 does not answer it (measured), nor does this SITL.
        # STATUSTEXT from a GCS / companion (chunked or not): ignored, as by ArduPlane.
        if t == "REQUEST_DATA_STREAM":
            return

    def _mission(self, msg, addr) -> None:
        """The mission protocol as ArduPlane with no mission: item 0 is home; fence and rally lists are empty.
        Uploads are refused (MAV_MISSION_UNSUPPORTED): this SITL flies no missions."""
        t = msg.get_type()
        mtype = getattr(msg, "mission_type", 0)
        src_s, src_c = msg.get_srcSystem(), msg.get_srcComponent()
        count = 1 if mtype == M.MAV_MISSION_TYPE_MISSION else 0
        if t == "MISSION_REQUEST_LIST":
            self._send(self.tx.mission_count_encode(src_s, src_c, count, mtype), addr)
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if msg.seq == 0 and count == 1:
                o = self.v.origin
                self._send(self.tx.mission_item_int_encode(
                    src_s, src_c, 0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
                    int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)), float(o.alt_m), mtype), addr)
            else:
                self._send(self.tx.mission_ack_encode(src_s, src_c, M.MAV_MISSION_INVALID_SEQUENCE, mtype), addr)
        elif t == "MISSION_COUNT":
            self._send(self.tx.mission_ack_encode(src_s, src_c, M.MAV_MISSION_UNSUPPORTED, mtype), addr)
        elif t == "MISSION_CLEAR_ALL":
            self._send(self.tx.mission_ack_encode(src_s, src_c, M.MAV_MISSION_ACCEPTED, mtype), addr)

    def _ftp(self, msg, addr) -> None:
        """MAVFTP with an empty file system: every request answered (so a ground station falls back to
        the plain parameter protocol at once): sessions reset/terminated ACK, directories empty (EOF),
        files not found; anything else NAK Fail."""
        pl = bytes(msg.payload)
        if len(pl) < 12:
            return
        seq = pl[0] | (pl[1] << 8)
        session, opcode, size = pl[2], pl[3], pl[4]
        if opcode in (FTP_TERMINATE, FTP_RESET):
            reply, data = FTP_ACK, b""
        elif opcode == FTP_LIST:
            reply, data = FTP_NAK, bytes([FTP_ERR_INVALID_SIZE if size == 0 else FTP_ERR_EOF])
        elif opcode == FTP_OPEN_RO:
            reply, data = FTP_NAK, bytes([FTP_ERR_INVALID_SIZE if size == 0 else FTP_ERR_NOT_FOUND])
        elif opcode in (FTP_ACK, FTP_NAK):
            return
        else:
            reply, data = FTP_NAK, bytes([FTP_ERR_FAIL])
        out = bytes([(seq + 1) & 0xFF, ((seq + 1) >> 8) & 0xFF, session, reply, len(data), opcode, 0, 0]) \
            + pl[8:12] + data
        self._send(self.tx.file_transfer_protocol_encode(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                          list(out.ljust(251, b"\0"))), addr)

    def _param_value(self, name: str, index: int, to) -> None:
        spec = PARAM_SPECS[name]
        self._send(self.tx.param_value_encode(name.encode(), float(self.v.ap.params[name]), spec.ptype,
                                              len(PARAM_SPECS), index), to)

    def _flush_after_ack(self) -> None:
        pending, self._after_ack = self._after_ack, []
        for mid in pending:
            self._send_message(mid, None)

    def _ack(self, msg, result: int, addr) -> None:
        self._send(self.tx.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()),
                   addr)

    def _command(self, cmd: int, p: tuple, frame: int | None, addr, long: bool) -> int:
        ACC, DEN, FAIL, UNS = (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_FAILED,
                               M.MAV_RESULT_UNSUPPORTED)
        ap = self.v.ap
        if cmd == M.MAV_CMD_DO_SET_MODE:
            if not _finite(p[0], p[1]):
                return DEN
            if int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED == 0:
                return DEN
            return ACC if self.v.set_mode(int(p[1])) else FAIL     # unknown mode: FAILED (ArduPlane 4.7)
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not _finite(p[0], p[1]):
                return DEN
            mid, us = int(p[0]), p[1]
            if mid not in self.intervals:
                return DEN
            if us == 0:
                self.overridden.discard(mid)
                self.intervals[mid] = self.stream_default(mid)
            elif us < 0:
                self.overridden.add(mid)
                self.intervals[mid] = None
            else:
                self.overridden.add(mid)
                self.intervals[mid] = max(us / 1e6, 0.001)
            self.next_due[mid] = self.v.t_s
            return ACC
        if cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            if not _finite(p[0]) or int(p[0]) not in self.intervals:
                return FAIL
            iv = self.intervals[int(p[0])]
            self._send(self.tx.message_interval_encode(int(p[0]), -1 if iv is None else int(iv * 1e6)), addr)
            return ACC
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            if not _finite(p[0]):
                return DEN
            mid = int(p[0])
            if mid == M.MAVLINK_MSG_ID_PARAM_VALUE:
                return ACC           # ArduPlane ACCEPTS it (what it then sends is not imitated)
            if mid not in self._makers():
                return FAIL          # unknown / unsupported id: FAILED
            self._after_ack.append(mid)   # as ArduPlane: the ACK first, the message on the next send
            return ACC
        if cmd == M.MAV_CMD_GET_HOME_POSITION:
            self._send_message(M.MAVLINK_MSG_ID_HOME_POSITION, None)
            return ACC
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, addr)
            return ACC
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if not _finite(p[0]):
                return DEN
            if p[0] == 1:
                ap.armed = True
                return ACC
            if self.v.parked:                   # on the ground: disarm accepted
                ap.armed = False
                return ACC
            return FAIL                         # disarming in the air is refused
        if cmd == M.MAV_CMD_NAV_LOITER_UNLIM:
            return ACC if self.v.set_mode(MODES["LOITER"]) else FAIL
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ACC if self.v.set_mode(MODES["RTL"]) else FAIL
        if cmd == M.MAV_CMD_GUIDED_CHANGE_SPEED:
            return ap.change_speed(p[0], p[1])
        if cmd == M.MAV_CMD_GUIDED_CHANGE_ALTITUDE:
            # COMMAND_LONG is taken as COMMAND_INT in GLOBAL_RELATIVE_ALT (as ArduPilot converts it)
            return ap.change_altitude(3 if long else frame, p[6])
        if cmd == M.MAV_CMD_DO_REPOSITION:
            if long:
                return UNS          # ArduPlane 4.7 takes DO_REPOSITION only as COMMAND_INT
            return self._reposition(p, frame)
        if cmd == M.MAV_CMD_DO_CHANGE_SPEED:
            if not (ap.is_guided or ap.mode == MODES["AUTO"]):
                return FAIL
            if not _finite(p[0], p[1]) or p[1] <= 0:
                return FAIL
            if int(p[0]) not in (0, 1):
                return FAIL
            ap.airspeed_cmd_mps = ap._clamp_speed(p[1])
            return ACC
        return UNS

    def _reposition(self, p: tuple, frame: int | None) -> int:
        ap = self.v.ap
        lat_e7, lon_e7, z = p[4], p[5], p[6]
        if not _finite(lat_e7, lon_e7, z) or not (-900000000 <= lat_e7 <= 900000000) \
                or not (-1800000000 <= lon_e7 <= 1800000000) or (lat_e7 == 0 and lon_e7 == 0):
            return M.MAV_RESULT_DENIED
        if frame in (3, 6):
            alt = self.v.home_amsl_m + z
        elif frame in (0, 5):
            alt = z
        else:
            return M.MAV_RESULT_DENIED
        ccw = _finite(p[3]) and p[3] != 0
        flags = int(p[1]) if _finite(p[1]) else 0
        e, n, _ = enu_from_geodetic(lat_e7 / 1e7, lon_e7 / 1e7, alt, self.v.origin)
        return ap.reposition(e, n, alt, p[2] if _finite(p[2]) else float("nan"), ccw,
                             bool(flags & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE), self.v.nav())


__all__ = ["MavlinkFace", "ORB_STATES", "DEFAULT_INTERVALS", "MODE_NAMES", "geodetic_from_enu"]
