"""The autopilot link: one MAVLink 2 connection to one autopilot, wrapped small.

pymavlink's ``mavutil`` is used only as the transport (it opens ``udpin:``, ``udpout:``, ``tcp:``,
serial ``/dev/tty..,BAUD`` and so on); parsing is ours and sending is ours: we encode as
sysid = vehicle id, component 191 (MAV_COMP_ID_ONBOARD_COMPUTER). Every frame sent and received is
appended to a tlog (pymavlink-compatible: 8-byte big-endian wall-clock microseconds + the raw
frame) and flushed.

Parsing: over UDP **one fresh parser per datagram** (a stray or truncated datagram can never eat
the start of the next one, which may come from someone else); over a stream (TCP, serial) one
parser per link, reset on any exception.

Lock: the link passes nothing but the target autopilot's heartbeat (sysid ``target_sysid``,
component 1, an autopilot type) until the first one arrives; that heartbeat **locks** the link to
its sender's UDP address. From then on only frames from that address with that sysid and
component 1 are returned, and over UDP we send only to that address. Everything else is dropped
and counted by reason in :attr:`rejected` (``wrong_address``, ``other_system``, ``before_lock``,
``bad_data``).

Nothing received ever raises: :meth:`AutopilotLink.recv_all` returns the accepted messages.
"""
from __future__ import annotations

import os
import socket
import struct
import time
from dataclasses import dataclass
from typing import BinaryIO

os.environ["MAVLINK20"] = "1"  # before pymavlink: MAVLink 2 framing

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from ..law.params import ConfigError  # noqa: E402

COMPONENT_ID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
AUTOPILOT_COMPONENT = mavlink.MAV_COMP_ID_AUTOPILOT1  # 1
#: heartbeats of these types are never an autopilot's
NOT_AUTOPILOT_TYPES = frozenset({mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_TYPE_GIMBAL,
                                 mavlink.MAV_TYPE_ADSB, mavlink.MAV_TYPE_CAMERA, mavlink.MAV_TYPE_ANTENNA_TRACKER})
_MAX_READS = 500
_UDP_KINDS = ("udpin", "udpout", "udp")


@dataclass(frozen=True)
class AutopilotUri:
    kind: str           # udpin | udpout | udp | tcp | tcpin | serial
    device: str         # what mavutil gets
    baud: int = 115200


def parse_autopilot_uri(uri: str, field: str = "--autopilot") -> AutopilotUri:
    """``udpin:0.0.0.0:14550``, ``udpout:127.0.0.1:5760``, ``tcp:host:5760``, ``tcpin:0.0.0.0:5760``,
    ``/dev/ttyAMA0,921600`` (or ``/dev/ttyUSB0`` at 115200). Raises :class:`ConfigError`."""
    fix = "use udpin:0.0.0.0:14550, udpout:HOST:PORT, tcp:HOST:PORT or /dev/ttyXXX,BAUD"
    text = uri.strip()
    for kind in ("udpin", "udpout", "udp", "tcpin", "tcp"):
        if text.startswith(kind + ":"):
            host, sep, port = text[len(kind) + 1:].rpartition(":")
            if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
                raise ConfigError(field, f"{uri!r} is not {kind}:HOST:PORT", fix)
            return AutopilotUri(kind, text)
    if text.startswith("/dev/") or text.upper().startswith("COM"):
        dev, sep, baud = text.partition(",")
        if sep and not (baud.isdigit() and int(baud) > 0):
            raise ConfigError(field, f"{uri!r}: baud must be a positive integer", fix)
        return AutopilotUri("serial", dev, int(baud) if sep else 115200)
    raise ConfigError(field, f"{uri!r} is not a MAVLink connection string", fix)


def open_connection(spec: AutopilotUri, uri: str, own_sysid: int, field: str = "--autopilot"):
    """Open the transport; a device, host or address that can't be opened is a :class:`ConfigError`
    naming ``field`` (never a traceback)."""
    try:
        if spec.kind != "serial":  # an unknown host is refused now, not as silence later (udpout resolves lazily)
            host, _, port = spec.device.partition(":")[2].rpartition(":")
            socket.getaddrinfo(host, int(port), type=socket.SOCK_DGRAM)
        if spec.kind == "serial":
            return mavutil.mavlink_connection(spec.device, baud=spec.baud, source_system=own_sysid,
                                              source_component=COMPONENT_ID, autoreconnect=True)
        return mavutil.mavlink_connection(spec.device, source_system=own_sysid, source_component=COMPONENT_ID,
                                          retries=1)
    except ModuleNotFoundError as exc:  # pyserial is a dependency; a broken install says so
        raise ConfigError(field, f"{uri!r} needs the '{exc.name}' module", "pip install pyserial") from None
    except Exception as exc:  # noqa: BLE001 - OSError, serial.SerialException, socket.gaierror, ValueError
        if spec.kind == "serial":
            why = getattr(exc, "strerror", None) or str(exc).split(":")[0] or type(exc).__name__
            fix = "check the device exists (ls /dev/tty*), the baud, and that you are in group dialout"
        else:
            why = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
            fix = {"tcp": "start the autopilot (or mavlink-router) first, or check HOST:PORT",
                   "udpin": "listen on an address of this host, e.g. udpin:0.0.0.0:14550, on a free port",
                   "tcpin": "listen on an address of this host, on a free port"}.get(
                       spec.kind, "check the host name and port")
        raise ConfigError(field, f"cannot open {uri!r}: {' '.join(str(why).split())}", fix) from None


def is_autopilot_heartbeat(msg, sysid: int) -> bool:
    """The heartbeat of the autopilot we fly: its sysid, component 1, not a GCS/companion/gimbal."""
    return (msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == sysid
            and msg.get_srcComponent() == AUTOPILOT_COMPONENT and msg.type not in NOT_AUTOPILOT_TYPES
            and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID)


class TlogWriter:
    """Append-only tlog; every frame flushed (a crash loses nothing)."""

    def __init__(self, path: str | os.PathLike):
        self._f: BinaryIO | None = open(path, "ab")

    def write(self, frame: bytes, wall_s: float | None = None) -> None:
        if self._f is None:
            return
        usec = int((time.time() if wall_s is None else wall_s) * 1e6)
        self._f.write(struct.pack(">Q", usec) + bytes(frame))
        self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


class AutopilotLink:
    """One connection to the autopilot ``target_sysid`` (component 1), sending as ``own_sysid``/191."""

    def __init__(self, uri: str, own_sysid: int, target_sysid: int | None = None, tlog_path: str | None = None,
                 observe_all: bool = False):
        """``observe_all``: no lock, every valid frame passes (a read-only diagnostic, e.g. preflight,
        that must see an autopilot answering under another system id). Never for commanding."""
        spec = parse_autopilot_uri(uri)
        self.observe_all = observe_all
        self.uri = uri
        self.own_sysid = own_sysid
        self.target_sysid = own_sysid if target_sysid is None else target_sysid
        self._conn = open_connection(spec, uri, own_sysid)
        self._conn.first_byte = False  # never let a hostile first byte switch us to MAVLink 1
        self.kind = spec.kind
        self._datagrams = spec.kind in _UDP_KINDS
        self._parser = self._new_parser()
        self._enc = mavlink.MAVLink(None, srcSystem=own_sysid, srcComponent=COMPONENT_ID)
        self.tlog = TlogWriter(tlog_path) if tlog_path else None
        #: the locked autopilot's address (UDP: (host, port); streams: the string "stream"), None until locked
        self.locked_address: tuple | str | None = None
        #: observe_all on UDP: the address the target autopilot's heartbeat came from
        self.observed_address: tuple | None = None
        self.rejected: dict[str, int] = {}
        self.bad_frames = 0
        self.rx_frames = 0
        self.tx_frames = 0
        self._text_id = 0           # STATUSTEXT chunk id (MAVLink 2), 1..65535
        self.send_errors = 0

    @staticmethod
    def _new_parser():
        p = mavlink.MAVLink(None)
        p.robust_parsing = True
        return p

    @property
    def mav(self):
        """The encoder (``self.mav.xxx_encode(...)`` then :meth:`send`)."""
        return self._enc

    # ------------------------------------------------------------------ receive
    def wait(self, timeout_s: float) -> None:
        """Block until data may be readable or ``timeout_s`` passes."""
        try:
            self._conn.select(timeout_s)
        except Exception:  # noqa: BLE001 - a closed/odd fd: just sleep
            time.sleep(min(timeout_s, 0.05))

    def _count(self, reason: str, n: int = 1) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + n

    def _read(self) -> tuple[bytes, tuple | str | None]:
        """One read: (bytes, sender address); UDP reads one datagram and keeps its sender."""
        if self._datagrams:
            data, addr = self._conn.port.recvfrom(65535)
            return data, addr
        return self._conn.recv(65535), "stream"

    def _parse(self, data: bytes) -> list:
        if self._datagrams:   # a fresh parser per datagram: nothing carries over to the next one
            p = self._new_parser()
            try:
                return p.parse_buffer(data) or []
            except Exception:  # noqa: BLE001 - hostile bytes: drop this datagram
                self.bad_frames += 1
                self._count("bad_data")
                return []
        try:
            return self._parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - reset the parser, drop these bytes
            self._parser = self._new_parser()
            self.bad_frames += 1
            self._count("bad_data")
            return []

    def _accepts(self, m, addr) -> bool:
        """The lock: only the target autopilot's frames, from the address of its first heartbeat."""
        if self.observe_all:
            if isinstance(addr, tuple) and is_autopilot_heartbeat(m, self.target_sysid):
                self.observed_address = addr   # where an observer's requests go (UDP: no lock to send to)
            return True
        if self.locked_address is None:
            if not is_autopilot_heartbeat(m, self.target_sysid):
                self._count("before_lock")
                return False
            self.locked_address = addr
            return True
        if addr != self.locked_address:
            self._count("wrong_address")
            return False
        if m.get_srcSystem() != self.target_sysid or m.get_srcComponent() != AUTOPILOT_COMPONENT:
            self._count("other_system")   # e.g. a GCS routed through the autopilot: not an error
            return False
        return True

    def recv_all(self) -> list:
        """Every accepted message that has arrived (non-blocking); the rest is dropped and counted."""
        out = []
        for _ in range(_MAX_READS):
            try:
                data, addr = self._read()
            except (BlockingIOError, InterruptedError):
                break
            except Exception:  # noqa: BLE001 - e.g. ECONNREFUSED on UDP, a serial hiccup
                data, addr = b"", None
                if self._datagrams:
                    continue
            if not data:
                break
            now = time.time()
            for m in self._parse(bytes(data)):
                try:
                    if m.get_type() == "BAD_DATA":
                        self.bad_frames += 1
                        self._count("bad_data")
                        continue
                    if not self._accepts(m, addr):
                        continue
                except Exception:  # noqa: BLE001 - a malformed object from the parser
                    self._count("bad_data")
                    continue
                self.rx_frames += 1
                if self.tlog is not None:
                    try:
                        self.tlog.write(m.get_msgbuf(), now)
                    except Exception:  # noqa: BLE001
                        pass
                out.append(m)
        return out

    # ------------------------------------------------------------------ send
    def send(self, msg) -> bool:
        try:
            buf = msg.pack(self._enc)
        except Exception:  # noqa: BLE001 - a value out of range: a bug, but never a crash in flight
            self.send_errors += 1
            return False
        self._enc.seq = (self._enc.seq + 1) % 256
        try:
            if self._datagrams and isinstance(self.locked_address, tuple):
                self._conn.port.sendto(buf, self.locked_address)   # never to a spoofer that wrote to us
            elif self._datagrams and self.observe_all and self.observed_address is not None:
                self._conn.port.sendto(buf, self.observed_address)
            else:
                self._conn.write(buf)
        except Exception:  # noqa: BLE001
            self.send_errors += 1
            return False
        self.tx_frames += 1
        if self.tlog is not None:
            self.tlog.write(buf)
        return True

    # ------------------------------------------------------------------ messages we send
    def heartbeat(self) -> bool:
        return self.send(self._enc.heartbeat_encode(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID,
                                                    0, 0, mavlink.MAV_STATE_ACTIVE))

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> bool:
        """A STATUSTEXT; a text over 50 bytes goes as MAVLink 2 chunks (same ``id``, ``chunk_seq``
        0, 1, ...; the last chunk shorter than 50 bytes ends it, an empty one if need be)."""
        raw = text.encode("ascii", "replace")[:50 * 20]
        if len(raw) <= 50:
            return self.send(self._enc.statustext_encode(severity, raw))
        self._text_id = self._text_id % 0xFFFF + 1
        chunks = [raw[i:i + 50] for i in range(0, len(raw), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")
        ok = True
        for seq, chunk in enumerate(chunks):
            ok = self.send(self._enc.statustext_encode(severity, chunk, self._text_id, seq)) and ok
        return ok

    def named_value_int(self, name: str, value: int, time_boot_ms: int) -> bool:
        return self.send(self._enc.named_value_int_encode(time_boot_ms & 0xFFFFFFFF, name.encode()[:10], int(value)))

    def attitude_target(self, time_boot_ms: int, q: tuple[float, float, float, float], type_mask: int) -> bool:
        return self.send(self._enc.set_attitude_target_encode(time_boot_ms & 0xFFFFFFFF, self.target_sysid,
                                                              AUTOPILOT_COMPONENT, type_mask, list(q), 0.0, 0.0, 0.0,
                                                              0.0))

    def command_int(self, command: int, frame: int = 0, p1: float = 0, p2: float = 0, p3: float = 0, p4: float = 0,
                    x: int = 0, y: int = 0, z: float = 0) -> bool:
        return self.send(self._enc.command_int_encode(self.target_sysid, AUTOPILOT_COMPONENT, frame, command, 0, 0,
                                                      p1, p2, p3, p4, int(x), int(y), float(z)))

    def command_long(self, command: int, *params: float) -> bool:
        p = list(params) + [0.0] * (7 - len(params))
        return self.send(self._enc.command_long_encode(self.target_sysid, AUTOPILOT_COMPONENT, command, 0, *p))

    def param_request_read(self, name: str) -> bool:
        return self.send(self._enc.param_request_read_encode(self.target_sysid, AUTOPILOT_COMPONENT,
                                                             name.encode()[:16], -1))

    def close(self) -> None:
        try:
            self._conn.close()
        except Exception:  # noqa: BLE001
            pass
        if self.tlog is not None:
            self.tlog.close()
