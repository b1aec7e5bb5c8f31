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

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402


from companion.geo import geodetic_from_enu  # noqa: E402, F401  (re-exported)

from .autopilot import MODE_NAMES, PARAM_SPECS, STREAM_PARAMS, ParamError  # noqa: E402

from .mavlink_defs import (BANNER, DEFAULT_INTERVALS, M, MAX_DATAGRAMS_PER_POLL, MAX_REMOTES, ORB_STATES,
                          REMOTE_TTL_S, _Parser, _finite)  # noqa: E402
from .mavlink_commands import CommandsMixin  # noqa: E402
from .mavlink_telemetry import TelemetryMixin  # noqa: E402


class MavlinkFace(TelemetryMixin, CommandsMixin):
    """One aircraft's UDP endpoint. Driven by the server: :meth:`poll` then :meth:`send_due`."""

    def __init__(self, vehicle, port: int, outs: tuple[tuple[str, int], ...] = (),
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


__all__ = ["MavlinkFace", "ORB_STATES", "DEFAULT_INTERVALS", "MODE_NAMES", "geodetic_from_enu", "BANNER"]
