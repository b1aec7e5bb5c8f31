"""The imitation ArduPlane's answers to missions, MAVFTP, parameters and commands (COMMAND_LONG/INT)."""
from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from companion.geo import enu_from_geodetic  # noqa: E402

from .autopilot import MODES, PARAM_SPECS  # noqa: E402

from .mavlink_defs import (FTP_ACK, FTP_ERR_EOF, FTP_ERR_FAIL, FTP_ERR_INVALID_SIZE, FTP_ERR_NOT_FOUND, FTP_LIST,
                          FTP_NAK, FTP_OPEN_RO, FTP_RESET, FTP_TERMINATE, M, _finite)  # noqa: E402


class CommandsMixin:
    """Methods of :class:`sitl.jsbsim.mavlink_face.MavlinkFace` (a mixin)."""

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
