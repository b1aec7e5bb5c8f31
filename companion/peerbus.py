"""The peer bus: how companions exchange their coordination state over MAVLink 2.

Every companion sends, under its vehicle's system id and component 191
(``MAV_COMP_ID_ONBOARD_COMPUTER``):

- ``GLOBAL_POSITION_INT`` of its own aircraft (standard, informational for peers; ground stations
  and ArduPilot's avoidance see it), and
- the coordination message ``DEBUG_FLOAT_ARRAY`` named ``"ORBIT"``, ``array_id`` = format version
  (:data:`ORBIT_FORMAT_VERSION`), ``time_usec`` = sender's clock, ``data`` laid out by
  :class:`Slot`. Positions are metres in the mission's circle-centred East-North frame.

The layout, rates and reasons are in ``companion/PEERBUS.md``.

:class:`PeerBus` is logic only: it encodes, decodes, validates and tracks peers; bytes move through a
transport (``send(bytes)``, ``recv_all() -> list[bytes]``, ``close()``) picked by URI with
:func:`make_transport`. Time is always passed in (``time_s`` / ``now_s``, the autopilot's clock);
the bus never reads the wall clock for ages or rates. (The one exception is MAVLink *signing*: the
spec's timestamp is 10 us units since 2015-01-01 UTC, so each signed frame is stamped from the
host's clock (strictly increasing, never behind it), and a received frame older than
``signing_window_s`` of our clock is a replay, which survives a restart; the clock can be injected.)
"""
from __future__ import annotations

import enum
import hashlib
import ipaddress
import math
import os
import socket
import struct
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable, Protocol
from urllib.parse import parse_qsl

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported: MAVLink 2 framing everywhere

from pymavlink.dialects.v20 import ardupilotmega as _mav  # noqa: E402

from companion.types import Mode, PeerState  # noqa: E402

# ----------------------------------------------------------------------------- wire constants

#: component id every companion sends under (MAV_COMP_ID_ONBOARD_COMPUTER)
COMPONENT_ID = 191
#: ``DEBUG_FLOAT_ARRAY.name`` of the coordination message
ORBIT_NAME = "ORBIT"
#: ``DEBUG_FLOAT_ARRAY.array_id``: the layout version of ``data``; decode refuses any other
ORBIT_FORMAT_VERSION = 1
#: the sequence number lives in a float32, exact for integers below 2**24; it wraps there
SEQ_MODULO = 1 << 24
#: |x|, |y|, |anchor| above this (metres from the circle centre) are refused
POSITION_LIMIT_M = 1.0e6
#: |theta|, |slot| above this (radians; angles may be unwrapped) are refused
ANGLE_LIMIT_RAD = 1.0e3
#: speed outside [0, this] (m/s) is refused
SPEED_LIMIT_MPS = 200.0
#: a forward sequence jump at least this large after a silence counts as a restart, not as losses
RESTART_GAP = 1 << 16
#: MAVLink signing: a frame stamped more than this behind our clock is refused as a replay (s); the
#: spec suggests 60 s for a new stream, we take less so a freshly restarted receiver refuses a 5 s
#: old replay; it must cover the radio latency plus the clock offset between companions
SIGNING_WINDOW_S = 3.0
_SIGNING_EPOCH_UNIX_S = 1420070400  # 2015-01-01T00:00:00Z
#: an unsigned peer's sequence number may jump forward at most this much and still be taken at once;
#: a bigger jump (or a step back) becomes the reference only after CANDIDATE_CONFIRM consecutive
#: frames continue it while the current stream has been silent for half the timeout
MAX_SEQ_STEP = 256
CANDIDATE_CONFIRM = 3
_IFLAG_SIGNED = 0x01
_SIGNATURE_LEN = 13

MSG_ID_DEBUG_FLOAT_ARRAY = _mav.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY  # 350
MSG_ID_GLOBAL_POSITION_INT = _mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT  # 33
_DATA_LEN = 58  # DEBUG_FLOAT_ARRAY.data is float[58]


class Slot(enum.IntEnum):
    """Index of each value in ``DEBUG_FLOAT_ARRAY.data`` (format version 1). All float32."""

    SEQ = 0          # sequence number, integer 0 .. 2**24-1, +1 per coordination message
    MODE = 1         # Mode as an integer 0..4
    X_M = 2          # East of the circle centre, m
    Y_M = 3          # North of the circle centre, m
    THETA_RAD = 4    # ground course, rad CCW from East
    ANCHOR_X_M = 5   # safety-circle centre / corridor start, East, m
    ANCHOR_Y_M = 6   # ... North, m
    SLOT_RAD = 7     # polar angle of its slot, rad; NaN = no slot (normally outside FINAL_APPROACH / ON_CIRCLE)
    V_MPS = 8        # airspeed command / ground speed, m/s


#: number of used values in ``data``; slots 9..57 are reserved: senders write 0, receivers ignore
ORBIT_FIELDS = len(Slot)


class PeerBusError(ValueError):
    """A caller error: bad constructor argument, bad value to publish, bad transport URI."""


# ----------------------------------------------------------------------------- decoded messages


@dataclass(frozen=True, slots=True)
class OrbitMessage:
    """A validated coordination message. ``sender_time_s`` is the sender's clock (not ours)."""

    uav_id: int
    seq: int
    sender_time_s: float
    mode: Mode
    x_m: float
    y_m: float
    theta_rad: float
    anchor_x_m: float
    anchor_y_m: float
    slot_rad: float
    v_mps: float

    def peer_state(self) -> PeerState:
        return PeerState(self.uav_id, self.x_m, self.y_m, self.theta_rad, self.mode,
                         self.anchor_x_m, self.anchor_y_m, self.slot_rad, self.v_mps)


@dataclass(frozen=True, slots=True)
class GlobalPosition:
    """A peer's GLOBAL_POSITION_INT, in SI units. ``heading_deg`` is None when unknown."""

    uav_id: int
    sender_time_s: float
    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    relative_alt_m: float
    vn_mps: float
    ve_mps: float
    vd_mps: float
    heading_deg: float | None


@dataclass(frozen=True, slots=True)
class PeerRecord:
    """Everything the bus knows of a live peer; ``age_s`` is measured on the receiver's clock."""

    state: PeerState
    v_mps: float
    seq: int
    sender_time_s: float
    received_at_s: float
    age_s: float
    global_position: GlobalPosition | None


@dataclass(frozen=True, slots=True)
class PeerStats:
    """Per-peer counters. ``lost`` is estimated from sequence gaps (including across silences)."""

    uav_id: int
    received: int
    lost: int
    duplicates: int
    out_of_order: int
    last_seq: int
    last_age_s: float
    alive: bool
    drops: int

    @property
    def loss_ratio(self) -> float:
        total = self.received + self.lost
        return self.lost / total if total else 0.0


@dataclass(frozen=True, slots=True)
class PeerEvent:
    """Something the companion should write to its decisions log.

    ``kind``: ``"peer_joined"`` (first valid message of a peer, or again after a drop),
    ``"peer_dropped"`` (silent longer than ``timeout_s``), ``"send_failed"`` (the transport
    raised; logged once until a send succeeds again), ``"peer_resequenced"`` (a sequence jump
    confirmed by consecutive frames while the old stream stayed silent).
    """

    kind: str
    uav_id: int
    now_s: float
    detail: str = ""


@dataclass(frozen=True, slots=True)
class Published:
    """What one :meth:`PeerBus.publish` call sent: the ORBIT seq (or None) and whether GPI went out."""

    orbit_seq: int | None
    global_position: bool


# ----------------------------------------------------------------------------- pure encode / decode


def _finite(name: str, value: float, limit: float) -> float:
    value = float(value)
    if not math.isfinite(value) or abs(value) > limit:
        raise PeerBusError(f"{name} must be finite with |{name}| <= {limit:g}, got {value!r}")
    return value


def check_orbit_values(*, mode: int, x_m: float, y_m: float, theta_rad: float, anchor_x_m: float,
                       anchor_y_m: float, slot_rad: float, v_mps: float) -> str | None:
    """Why these values may not go on the wire (one line), or None when they are valid.

    The same rule serves encode (refuse to send) and decode (ignore).
    """
    try:
        if isinstance(mode, bool) or float(mode) != int(mode):
            return f"mode {mode!r} is not an integer"
        Mode(int(mode))
        for name, val in (("x_m", x_m), ("y_m", y_m), ("anchor_x_m", anchor_x_m), ("anchor_y_m", anchor_y_m)):
            _finite(name, val, POSITION_LIMIT_M)
        _finite("theta_rad", theta_rad, ANGLE_LIMIT_RAD)
        if not math.isnan(slot_rad):  # NaN = "no slot" (the law checks isfinite before using it)
            _finite("slot_rad", slot_rad, ANGLE_LIMIT_RAD)
        v = float(v_mps)
        if not math.isfinite(v) or not 0.0 <= v <= SPEED_LIMIT_MPS:
            return f"v_mps must lie in [0, {SPEED_LIMIT_MPS:g}], got {v_mps!r}"
    except PeerBusError as exc:
        return str(exc)
    except (TypeError, ValueError, OverflowError) as exc:
        return f"bad value: {exc}"
    return None


def orbit_payload(*, seq: int, mode: int, x_m: float, y_m: float, theta_rad: float, anchor_x_m: float,
                  anchor_y_m: float, slot_rad: float, v_mps: float) -> list[float]:
    """The 58 floats of ``DEBUG_FLOAT_ARRAY.data`` (format version 1)."""
    data = [0.0] * _DATA_LEN
    data[Slot.SEQ] = float(int(seq) % SEQ_MODULO)
    data[Slot.MODE] = float(int(mode))
    data[Slot.X_M] = float(x_m)
    data[Slot.Y_M] = float(y_m)
    data[Slot.THETA_RAD] = float(theta_rad)
    data[Slot.ANCHOR_X_M] = float(anchor_x_m)
    data[Slot.ANCHOR_Y_M] = float(anchor_y_m)
    data[Slot.SLOT_RAD] = float(slot_rad)
    data[Slot.V_MPS] = float(v_mps)
    return data


def _time_usec(time_s: float) -> int:
    t = float(time_s)
    if not math.isfinite(t) or t < 0.0:
        raise PeerBusError(f"time_s must be finite and >= 0, got {time_s!r}")
    return min(int(round(t * 1e6)), (1 << 64) - 1)


def parse_datagram(data: bytes) -> list:
    """Every well-formed MAVLink message in one datagram (CRC checked); never raises.

    A fresh parser per datagram, so a truncated frame can never be completed by the next datagram
    (which may come from another sender).
    """
    if not isinstance(data, (bytes, bytearray, memoryview)) or len(data) == 0:
        return []
    parser = _mav.MAVLink(None)
    parser.robust_parsing = True
    out = []
    try:
        msgs = parser.parse_buffer(bytes(data)) or []
    except Exception:  # pymavlink raises assorted errors on hostile bytes; none may escape
        return []
    for m in msgs:
        try:
            if m.get_type() in ("BAD_DATA", "UNKNOWN") or m.get_msgId() < 0:
                continue
            if getattr(m, "_header", None) is None or getattr(m, "_msgbuf", None) is None:
                continue
            out.append(m)
        except Exception:
            continue
    return out


def decode_orbit(msg) -> OrbitMessage | str:
    """A validated :class:`OrbitMessage`, or a one-line reason why ``msg`` is not a valid one.

    Checks: message type, name, format version, every value finite and bounded, mode in range,
    sequence an integer in [0, 2**24). Never raises.
    """
    try:
        if msg.get_msgId() != MSG_ID_DEBUG_FLOAT_ARRAY:
            return "not DEBUG_FLOAT_ARRAY"
        if msg.name != ORBIT_NAME:
            return f"name {msg.name!r} is not {ORBIT_NAME!r}"
        if msg.array_id != ORBIT_FORMAT_VERSION:
            return f"unknown format version {msg.array_id}"
        d = list(msg.data)
        if len(d) < ORBIT_FIELDS:
            return "data too short"
        seq = d[Slot.SEQ]
        if not math.isfinite(seq) or seq != int(seq) or not 0 <= seq < SEQ_MODULO:
            return f"bad sequence number {seq!r}"
        mode = d[Slot.MODE]
        if not math.isfinite(mode):
            return "mode not finite"
        reason = check_orbit_values(mode=mode, x_m=d[Slot.X_M], y_m=d[Slot.Y_M], theta_rad=d[Slot.THETA_RAD],
                                    anchor_x_m=d[Slot.ANCHOR_X_M], anchor_y_m=d[Slot.ANCHOR_Y_M],
                                    slot_rad=d[Slot.SLOT_RAD], v_mps=d[Slot.V_MPS])
        if reason:
            return reason
        sysid = msg.get_srcSystem()
        return OrbitMessage(
            uav_id=int(sysid), seq=int(seq), sender_time_s=int(msg.time_usec) * 1e-6, mode=Mode(int(mode)),
            x_m=d[Slot.X_M], y_m=d[Slot.Y_M], theta_rad=d[Slot.THETA_RAD],
            anchor_x_m=d[Slot.ANCHOR_X_M], anchor_y_m=d[Slot.ANCHOR_Y_M],
            slot_rad=d[Slot.SLOT_RAD], v_mps=d[Slot.V_MPS])
    except Exception as exc:  # a malformed object from the parser: never let it escape
        return f"undecodable: {type(exc).__name__}"


def decode_global_position(msg) -> GlobalPosition | str:
    """A validated :class:`GlobalPosition` from GLOBAL_POSITION_INT, or a reason. Never raises."""
    try:
        if msg.get_msgId() != MSG_ID_GLOBAL_POSITION_INT:
            return "not GLOBAL_POSITION_INT"
        lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return f"lat/lon out of range ({lat}, {lon})"
        hdg = None if msg.hdg == 65535 or msg.hdg > 35999 else msg.hdg / 100.0
        return GlobalPosition(int(msg.get_srcSystem()), msg.time_boot_ms * 1e-3, lat, lon, msg.alt * 1e-3,
                              msg.relative_alt * 1e-3, msg.vx * 1e-2, msg.vy * 1e-2, msg.vz * 1e-2, hdg)
    except Exception as exc:
        return f"undecodable: {type(exc).__name__}"


def signing_clock_now() -> int:
    """The MAVLink signing clock: 10 us units since 2015-01-01T00:00:00Z, from the host's clock."""
    return int(max(time.time() - _SIGNING_EPOCH_UNIX_S, 0.0) * 100_000)


def _clamp_int(value: float, lo: int, hi: int) -> int:
    return max(lo, min(hi, int(round(value))))


# ----------------------------------------------------------------------------- transports


class Transport(Protocol):
    """Moves datagrams. ``recv_all`` never blocks; ``send`` may raise OSError (the bus catches it)."""

    def send(self, data: bytes) -> None: ...

    def recv_all(self) -> list[bytes]: ...

    def close(self) -> None: ...


_RECV_SIZE = 4096       # MAVLink 2 frames are <= 280 bytes; bigger datagrams are garbage anyway
_RECV_MAX_PER_CALL = 2000  # bounded work per poll even under a flood


def _drain(sock: socket.socket, accept: Callable[[tuple], bool] | None = None) -> list[bytes]:
    out: list[bytes] = []
    for _ in range(_RECV_MAX_PER_CALL):
        try:
            data, addr = sock.recvfrom(_RECV_SIZE)
        except (BlockingIOError, InterruptedError):
            break
        except OSError:  # e.g. ECONNREFUSED reported from an earlier send; keep draining
            continue
        if accept is None or accept(addr):
            out.append(data)
    return out


class _SocketTransport:
    _sock: socket.socket
    _dest: tuple[str, int]

    def send(self, data: bytes) -> None:
        self._sock.sendto(bytes(data), self._dest)

    def recv_all(self) -> list[bytes]:
        return _drain(self._sock)

    def close(self) -> None:
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _reuse(sock: socket.socket) -> None:
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    if hasattr(socket, "SO_REUSEPORT"):
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)


class UdpBroadcastTransport(_SocketTransport):
    """Field transport: UDP broadcast to ``broadcast_addr:port``; binds ``("", port)`` with
    SO_REUSEADDR/SO_REUSEPORT so several companions on one host share the port (broadcast datagrams
    are delivered to every bound socket). A companion hears its own datagrams; the bus drops them."""

    def __init__(self, port: int, broadcast_addr: str = "255.255.255.255"):
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            _reuse(self._sock)
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
            self._sock.bind(("", port))
            self._sock.setblocking(False)
        except OSError:
            self._sock.close()
            raise
        self._dest = (broadcast_addr, port)


class UdpMulticastTransport(_SocketTransport):
    """Field transport: UDP multicast to ``group:port``, TTL 1 by default (one hop: the mesh),
    loopback on by default so companions on one host hear each other."""

    def __init__(self, group: str, port: int, ttl: int = 1, loopback: bool = True, iface: str | None = None):
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        try:
            _reuse(self._sock)
            self._sock.bind(("", port))
            local = socket.inet_aton(iface or "0.0.0.0")
            mreq = struct.pack("4s4s", socket.inet_aton(group), local)
            self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)
            self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, int(ttl))
            self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1 if loopback else 0)
            if iface:
                self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, local)
            self._sock.setblocking(False)
        except OSError:
            self._sock.close()
            raise
        self._dest = (group, port)


class RelayTransport(_SocketTransport):
    """Test / SITL transport: every datagram goes to the peer-radio relay at ``host:port``; only
    datagrams coming from the relay's address are received. Registers with the relay at once by
    sending an empty datagram (the relay learns our sysid from the MAVLink header of later packets)."""

    def __init__(self, host: str, port: int, bind_host: str | None = None):
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            relay_ip = socket.gethostbyname(host)
            if bind_host is None:
                bind_host = "127.0.0.1" if ipaddress.ip_address(relay_ip).is_loopback else "0.0.0.0"
            self._sock.bind((bind_host, 0))
            self._sock.setblocking(False)
            self._dest = (relay_ip, port)
            self._sock.sendto(b"", self._dest)
        except OSError:
            self._sock.close()
            raise

    @property
    def local_address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    def recv_all(self) -> list[bytes]:
        return _drain(self._sock, lambda addr: addr[0] == self._dest[0] and addr[1] == self._dest[1])


class MemoryHub:
    """An in-process loopback radio for unit tests: every transport hears every other one."""

    def __init__(self):
        self._queues: list[list[bytes]] = []

    def transport(self) -> "MemoryTransport":
        q: list[bytes] = []
        self._queues.append(q)
        return MemoryTransport(self, q)

    def _deliver(self, sender: list[bytes], data: bytes) -> None:
        for q in self._queues:
            if q is not sender:
                q.append(bytes(data))


class MemoryTransport:
    def __init__(self, hub: MemoryHub, queue: list[bytes]):
        self._hub, self._queue, self.closed = hub, queue, False

    def send(self, data: bytes) -> None:
        if self.closed:
            raise OSError("transport closed")
        self._hub._deliver(self._queue, data)

    def recv_all(self) -> list[bytes]:
        out, self._queue[:] = list(self._queue), []
        return out

    def close(self) -> None:
        self.closed = True


@dataclass(frozen=True)
class TransportSpec:
    """A parsed transport URI (no socket opened)."""

    kind: str  # "udp-bcast" | "udp-mcast" | "relay"
    host: str
    port: int
    options: dict = field(default_factory=dict)


def _port(text: str, uri: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise PeerBusError(f"transport {uri!r}: port {text!r} is not a number (e.g. udp-bcast:14600)") from None
    if not 1 <= port <= 65535:
        raise PeerBusError(f"transport {uri!r}: port {port} outside 1..65535")
    return port


def _ipv4(text: str, uri: str) -> ipaddress.IPv4Address:
    try:
        return ipaddress.IPv4Address(text)
    except ValueError:
        raise PeerBusError(f"transport {uri!r}: {text!r} is not an IPv4 address") from None


def parse_transport_uri(uri: str) -> TransportSpec:
    """Parse ``udp-bcast:PORT``, ``udp-bcast:ADDR:PORT``, ``udp-mcast:GROUP:PORT[?ttl=1&loop=1&iface=A]``
    or ``relay:HOST:PORT``. Raises :class:`PeerBusError` naming the problem."""
    if not isinstance(uri, str) or ":" not in uri:
        raise PeerBusError(f"transport {uri!r}: expected udp-bcast:PORT, udp-mcast:GROUP:PORT or relay:HOST:PORT")
    base, _, query = uri.partition("?")
    kind, _, rest = base.partition(":")
    parts = rest.split(":")
    options = dict(parse_qsl(query, keep_blank_values=True))
    if kind == "udp-bcast":
        if len(parts) == 1:
            host, port = "255.255.255.255", _port(parts[0], uri)
        elif len(parts) == 2:
            host, port = str(_ipv4(parts[0], uri)), _port(parts[1], uri)
        else:
            raise PeerBusError(f"transport {uri!r}: expected udp-bcast:PORT or udp-bcast:ADDR:PORT")
        if options:
            raise PeerBusError(f"transport {uri!r}: udp-bcast takes no options")
        return TransportSpec(kind, host, port, {})
    if kind == "udp-mcast":
        if len(parts) != 2:
            raise PeerBusError(f"transport {uri!r}: expected udp-mcast:GROUP:PORT")
        group = _ipv4(parts[0], uri)
        if not group.is_multicast:
            raise PeerBusError(f"transport {uri!r}: {group} is not a multicast group (224.0.0.0/4)")
        unknown = set(options) - {"ttl", "loop", "iface"}
        if unknown:
            raise PeerBusError(f"transport {uri!r}: unknown option(s) {sorted(unknown)}; use ttl, loop, iface")
        opts: dict = {"ttl": 1, "loopback": True, "iface": None}
        if "ttl" in options:
            try:
                opts["ttl"] = int(options["ttl"])
            except ValueError:
                raise PeerBusError(f"transport {uri!r}: ttl must be an integer") from None
            if not 1 <= opts["ttl"] <= 255:
                raise PeerBusError(f"transport {uri!r}: ttl outside 1..255")
        if "loop" in options:
            if options["loop"] not in ("0", "1"):
                raise PeerBusError(f"transport {uri!r}: loop must be 0 or 1")
            opts["loopback"] = options["loop"] == "1"
        if "iface" in options:
            opts["iface"] = str(_ipv4(options["iface"], uri))
        return TransportSpec(kind, str(group), _port(parts[1], uri), opts)
    if kind == "relay":
        if len(parts) != 2 or not parts[0]:
            raise PeerBusError(f"transport {uri!r}: expected relay:HOST:PORT (e.g. relay:127.0.0.1:14600)")
        if options:
            raise PeerBusError(f"transport {uri!r}: relay takes no options")
        return TransportSpec(kind, parts[0], _port(parts[1], uri), {})
    raise PeerBusError(f"transport {uri!r}: unknown kind {kind!r}; use udp-bcast, udp-mcast or relay")


def make_transport(uri: str) -> Transport:
    """Open the transport a URI names (see :func:`parse_transport_uri`)."""
    spec = parse_transport_uri(uri)
    if spec.kind == "udp-bcast":
        return UdpBroadcastTransport(spec.port, spec.host)
    if spec.kind == "udp-mcast":
        return UdpMulticastTransport(spec.host, spec.port, **spec.options)
    return RelayTransport(spec.host, spec.port)


# ----------------------------------------------------------------------------- the bus


@dataclass
class _Peer:
    uav_id: int
    last: OrbitMessage
    received_at_s: float
    alive: bool = True
    received: int = 1
    lost: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    drops: int = 0
    global_position: GlobalPosition | None = None
    candidate: OrbitMessage | None = None    # a sequence jump waiting to be confirmed
    candidate_n: int = 0


class _RateGate:
    """Sends at ``rate_hz`` on the caller's clock, tolerant of tick jitter; no bursts after a stall."""

    def __init__(self, rate_hz: float):
        self.period_s = 1.0 / rate_hz
        self.next_s: float | None = None

    def due(self, t: float) -> bool:
        p = self.period_s
        if self.next_s is None or t < self.next_s - 2.0 * p:  # first call, or our clock went back
            self.next_s = t + p
            return True
        if t + 0.1 * p >= self.next_s:
            self.next_s = max(self.next_s + p, t + 0.5 * p)
            return True
        return False


class PeerBus:
    """Exchanges coordination state with the peers' companions.

    - ``own_id``: our vehicle's MAVLink system id (1..255); messages carrying it are ignored.
    - ``transport``: anything with ``send / recv_all / close`` (see :func:`make_transport`).
    - ``swarm_ids``: when given, messages from any other sysid are ignored.
    - ``timeout_s``: a peer silent longer than this (receiver's clock) is dropped.
    - ``signing_key``: 32-byte shared swarm key; then every message we send is MAVLink-2 signed and
      only correctly signed, fresh (non-replayed) messages are accepted.
    - ``orbit_rate_hz`` / ``global_position_rate_hz``: send rates; :meth:`publish` may be called
      faster (every control tick) and sends only when due.
    - ``signing_clock``: a callable giving the signing clock (10 us units since 2015-01-01 UTC);
      default :func:`signing_clock_now`. ``signing_timestamp=N`` is a frozen clock at N (tests).
    - ``signing_window_s``: a signed frame stamped more than this behind our clock is a replay.
    """

    def __init__(self, own_id: int, transport: Transport, swarm_ids: Iterable[int] | None = None,
                 timeout_s: float = 1.5, signing_key: bytes | None = None, *,
                 orbit_rate_hz: float = 5.0, global_position_rate_hz: float = 5.0,
                 component_id: int = COMPONENT_ID, signing_link_id: int = 0,
                 signing_timestamp: int | None = None, signing_clock: Callable[[], int] | None = None,
                 signing_window_s: float = SIGNING_WINDOW_S):
        if isinstance(own_id, bool) or not isinstance(own_id, int) or not 1 <= own_id <= 255:
            raise PeerBusError(f"own_id must be a MAVLink system id 1..255, got {own_id!r}")
        if not (isinstance(timeout_s, (int, float)) and math.isfinite(timeout_s) and timeout_s > 0):
            raise PeerBusError(f"timeout_s must be > 0, got {timeout_s!r}")
        for name, rate in (("orbit_rate_hz", orbit_rate_hz), ("global_position_rate_hz", global_position_rate_hz)):
            if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
                raise PeerBusError(f"{name} must be > 0, got {rate!r}")
        if signing_key is not None and (not isinstance(signing_key, (bytes, bytearray)) or len(signing_key) != 32):
            raise PeerBusError("signing_key must be exactly 32 bytes (the shared swarm key)")
        self.own_id = own_id
        self.component_id = int(component_id)
        self.timeout_s = float(timeout_s)
        self.swarm_ids = None if swarm_ids is None else frozenset(int(i) for i in swarm_ids)
        self._transport = transport
        self._key = None if signing_key is None else bytes(signing_key)
        self._enc = _mav.MAVLink(None, srcSystem=own_id, srcComponent=self.component_id)
        if signing_clock is None:
            signing_clock = signing_clock_now if signing_timestamp is None else (lambda: int(signing_timestamp))
        self._signing_clock = signing_clock
        self._signing_window = int(float(signing_window_s) * 100_000)
        if self._key is not None:
            self._enc.signing.secret_key = self._key
            self._enc.signing.link_id = int(signing_link_id) & 0xFF
            self._enc.signing.timestamp = int(signing_clock())
            self._enc.signing.sign_outgoing = True
        self._streams: dict[tuple[int, int, int], int] = {}
        self._orbit_gate = _RateGate(float(orbit_rate_hz))
        self._gpi_gate = _RateGate(float(global_position_rate_hz))
        self._seq = 0
        self._peers: dict[int, _Peer] = {}
        self._pending_gpi: dict[int, GlobalPosition] = {}
        self._events: list[PeerEvent] = []
        self._rejected: dict[str, int] = {}
        self._sent = 0
        self._send_failed = False
        self._last_now_s: float | None = None

    # ------------------------------------------------------------------ sending

    def publish(self, *, time_s: float, x_m: float, y_m: float, theta_rad: float, mode: Mode | int,
                anchor_x_m: float, anchor_y_m: float, slot_rad: float, v_mps: float,
                lat_deg: float | None = None, lon_deg: float | None = None, alt_msl_m: float = 0.0,
                relative_alt_m: float = 0.0, vn_mps: float = 0.0, ve_mps: float = 0.0, vd_mps: float = 0.0,
                heading_deg: float | None = None, force: bool = False) -> Published:
        """Send what is due at ``time_s`` (our autopilot clock, s): the ORBIT message at
        ``orbit_rate_hz`` and, when ``lat_deg``/``lon_deg`` are given, GLOBAL_POSITION_INT at
        ``global_position_rate_hz``. ``force`` sends both now. Values the peers would refuse raise
        :class:`PeerBusError`; transport errors do not raise (counted, and a ``send_failed`` event)."""
        reason = check_orbit_values(mode=mode, x_m=x_m, y_m=y_m, theta_rad=theta_rad, anchor_x_m=anchor_x_m,
                                    anchor_y_m=anchor_y_m, slot_rad=slot_rad, v_mps=v_mps)
        if reason:
            raise PeerBusError(f"publish: {reason}")
        usec = _time_usec(time_s)
        has_gpi = lat_deg is not None and lon_deg is not None
        if has_gpi:
            for name, val in (("lat_deg", lat_deg), ("lon_deg", lon_deg), ("alt_msl_m", alt_msl_m),
                              ("relative_alt_m", relative_alt_m), ("vn_mps", vn_mps), ("ve_mps", ve_mps),
                              ("vd_mps", vd_mps)):
                if not math.isfinite(float(val)):
                    raise PeerBusError(f"publish: {name} must be finite, got {val!r}")
            if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
                raise PeerBusError(f"publish: lat/lon out of range ({lat_deg}, {lon_deg})")
        orbit_seq = None
        if force or self._orbit_gate.due(float(time_s)):
            seq = self._seq
            data = orbit_payload(seq=seq, mode=mode, x_m=x_m, y_m=y_m, theta_rad=theta_rad, anchor_x_m=anchor_x_m,
                                 anchor_y_m=anchor_y_m, slot_rad=slot_rad, v_mps=v_mps)
            msg = self._enc.debug_float_array_encode(usec, ORBIT_NAME.encode(), ORBIT_FORMAT_VERSION, data)
            if self._send(msg, float(time_s)):
                orbit_seq = seq
            self._seq = (seq + 1) % SEQ_MODULO  # a failed send is a loss the peers will count
        sent_gpi = False
        if has_gpi and (force or self._gpi_gate.due(float(time_s))):
            hdg = 65535 if heading_deg is None or not math.isfinite(heading_deg) else int(round(heading_deg * 100)) % 36000
            msg = self._enc.global_position_int_encode(
                (usec // 1000) & 0xFFFFFFFF,
                _clamp_int(lat_deg * 1e7, -900_000_000, 900_000_000),
                _clamp_int(lon_deg * 1e7, -1_800_000_000, 1_800_000_000),
                _clamp_int(alt_msl_m * 1e3, -(2**31), 2**31 - 1),
                _clamp_int(relative_alt_m * 1e3, -(2**31), 2**31 - 1),
                _clamp_int(vn_mps * 100, -32768, 32767), _clamp_int(ve_mps * 100, -32768, 32767),
                _clamp_int(vd_mps * 100, -32768, 32767), hdg)
            sent_gpi = self._send(msg, float(time_s))
        return Published(orbit_seq, sent_gpi)

    def _send(self, msg, time_s: float) -> bool:
        if self._key is not None:   # the spec: at least the current time, strictly increasing (pymavlink adds 1)
            self._enc.signing.timestamp = max(self._enc.signing.timestamp, int(self._signing_clock()))
        buf = msg.pack(self._enc)  # signs when a key is set (and advances the signing timestamp)
        self._enc.seq = (self._enc.seq + 1) % 256
        try:
            self._transport.send(buf)
        except OSError as exc:
            if not self._send_failed:
                self._events.append(PeerEvent("send_failed", self.own_id, time_s, str(exc)))
            self._send_failed = True
            self._count("send_failed")
            return False
        self._send_failed = False
        self._sent += 1
        return True

    # ------------------------------------------------------------------ receiving

    def poll(self, now_s: float) -> None:
        """Drain the transport, decode, validate and record; drop peers silent past the timeout.
        ``now_s`` is our clock (s); every accepted message is stamped with it. Never raises on
        received bytes."""
        now_s = self._clock(now_s)
        self._expire(now_s)  # first: a peer silent past the timeout rejoins (fresh stream) with this batch
        try:
            datagrams = self._transport.recv_all()
        except OSError:
            self._count("recv_failed")
            datagrams = []
        for data in datagrams:
            msgs = parse_datagram(data)
            if not msgs:
                self._count("garbage")
            for msg in msgs:
                try:
                    self._accept(msg, now_s)
                except Exception:  # defensive: a bug in validation must not kill the companion
                    self._count("internal_error")
        self._expire(now_s)

    def _clock(self, now_s: float) -> float:
        now_s = float(now_s)
        if not math.isfinite(now_s):
            raise PeerBusError(f"now_s must be finite, got {now_s!r}")
        if self._last_now_s is not None and now_s < self._last_now_s:
            # our clock went backwards (autopilot reboot): restart every peer's age from now
            for p in self._peers.values():
                p.received_at_s = min(p.received_at_s, now_s)
        self._last_now_s = now_s
        return now_s

    def _count(self, reason: str) -> None:
        self._rejected[reason] = self._rejected.get(reason, 0) + 1

    def _accept(self, msg, now_s: float) -> None:
        sysid = msg.get_srcSystem()
        if sysid == self.own_id:
            return self._count("own_sysid")
        if sysid == 0 or (self.swarm_ids is not None and sysid not in self.swarm_ids):
            return self._count("not_in_swarm")
        if self._key is not None:
            reason = self._check_signature(msg)
            if reason:
                return self._count(reason)
        if msg.get_srcComponent() != self.component_id:
            return self._count("wrong_component")
        msg_id = msg.get_msgId()
        if msg_id == MSG_ID_DEBUG_FLOAT_ARRAY:
            decoded = decode_orbit(msg)
            if isinstance(decoded, str):
                if msg.name != ORBIT_NAME:
                    return self._count("other_message")
                return self._count("bad_version" if decoded.startswith("unknown format") else "invalid")
            return self._take_orbit(decoded, now_s)
        if msg_id == MSG_ID_GLOBAL_POSITION_INT:
            gp = decode_global_position(msg)
            if isinstance(gp, str):
                return self._count("invalid")
            peer = self._peers.get(sysid)
            if peer is not None and peer.alive:
                peer.global_position = gp
            else:
                self._pending_gpi[sysid] = gp
            return None
        return self._count("other_message")

    def _check_signature(self, msg) -> str | None:
        """Our own check of a MAVLink 2 signature, in a safe order: the HMAC first, then the
        timestamp. (pymavlink 2.4.x records a stream's timestamp *before* comparing the HMAC, so a
        forged packet with a huge timestamp would lock a genuine peer out; hence not its check.)"""
        buf = bytes(msg._msgbuf)
        if not (msg._header.incompat_flags & _IFLAG_SIGNED) or len(buf) < _SIGNATURE_LEN + 12:
            return "unsigned"
        sig = hashlib.sha256(self._key + buf[:-6]).digest()[:6]
        if sig != buf[-6:]:
            return "bad_signature"
        link_id = buf[-13]
        ts = int.from_bytes(buf[-12:-6], "little")
        key = (link_id, msg.get_srcSystem(), msg.get_srcComponent())
        last = self._streams.get(key)
        if last is not None and ts <= last:
            return "replayed"
        if ts + self._signing_window < int(self._signing_clock()):   # old: a replay, even right after our restart
            return "replayed"
        self._streams[key] = ts
        return None

    def _take_orbit(self, m: OrbitMessage, now_s: float) -> None:
        peer = self._peers.get(m.uav_id)
        if peer is None:
            peer = self._peers[m.uav_id] = _Peer(m.uav_id, m, now_s)
            self._events.append(PeerEvent("peer_joined", m.uav_id, now_s, f"seq {m.seq}"))
        else:
            gap = (m.seq - peer.last.seq) % SEQ_MODULO
            if peer.alive:
                if gap == 0:
                    peer.duplicates += 1
                    return self._count("duplicate")
                if gap > MAX_SEQ_STEP:   # a step back or a big jump: not the reference until confirmed
                    if gap >= SEQ_MODULO // 2:
                        peer.out_of_order += 1
                        self._count("out_of_order")
                    else:
                        self._count("seq_jump")
                    if not self._candidate(peer, m, now_s - peer.received_at_s >= self.timeout_s / 2):
                        return None
                    self._events.append(PeerEvent("peer_resequenced", m.uav_id, now_s,
                                                  f"seq {peer.last.seq} -> {m.seq}: {CANDIDATE_CONFIRM} consecutive "
                                                  "frames, the old stream silent"))
                    gap = 1
                peer.candidate, peer.candidate_n = None, 0   # the current stream goes on: forget any jump
                peer.lost += gap - 1
                peer.received += 1
            else:  # back after a drop: continue counting losses unless it evidently restarted
                restarted = gap == 0 or gap >= RESTART_GAP
                if not restarted:
                    peer.lost += gap - 1
                peer.received += 1
                peer.alive = True
                self._events.append(PeerEvent("peer_joined", m.uav_id, now_s,
                                              f"seq {m.seq}" + (" (restarted)" if restarted else
                                                                f" after {gap - 1} lost")))
            peer.last, peer.received_at_s = m, now_s
        gp = self._pending_gpi.pop(m.uav_id, None)
        if gp is not None:
            peer.global_position = gp

    @staticmethod
    def _candidate(peer: _Peer, m: OrbitMessage, old_silent: bool) -> bool:
        """Track a sequence jump; True once CANDIDATE_CONFIRM consecutive frames continue it and the
        current stream has been silent for half the timeout (so replays and forgeries never roll back
        or take over a live stream; a restart is taken before the timeout would)."""
        c = peer.candidate
        if c is not None and 0 < (m.seq - c.seq) % SEQ_MODULO <= MAX_SEQ_STEP:
            peer.candidate_n += 1
        else:
            peer.candidate_n = 1
        peer.candidate = m
        return peer.candidate_n >= CANDIDATE_CONFIRM and old_silent

    def _expire(self, now_s: float) -> None:
        for p in self._peers.values():
            if p.alive and now_s - p.received_at_s > self.timeout_s:
                p.alive = False
                p.drops += 1
                self._events.append(PeerEvent("peer_dropped", p.uav_id, now_s,
                                              f"silent {now_s - p.received_at_s:.2f} s > {self.timeout_s:g} s"))

    # ------------------------------------------------------------------ queries

    def peers(self, now_s: float) -> list[PeerState]:
        """Peers heard within ``timeout_s`` of ``now_s``, sorted by id (their last state)."""
        return [r.state for r in self.peer_records(now_s)]

    def peer_records(self, now_s: float) -> list[PeerRecord]:
        """Like :meth:`peers`, with speed, sequence, sender time, receipt time, age and GPI."""
        now_s = self._clock(now_s)
        self._expire(now_s)
        return [PeerRecord(p.last.peer_state(), p.last.v_mps, p.last.seq, p.last.sender_time_s, p.received_at_s,
                           now_s - p.received_at_s, p.global_position)
                for _, p in sorted(self._peers.items()) if p.alive]

    def peers_within(self, own_xy: tuple[float, float], range_m: float, now_s: float) -> list[PeerState]:
        """Live peers whose last position lies within ``range_m`` of ``own_xy`` (circle frame, m)."""
        ox, oy = own_xy
        return [s for s in self.peers(now_s) if math.hypot(s.x_m - ox, s.y_m - oy) <= range_m]

    def drain_events(self) -> list[PeerEvent]:
        """Joins, drops and send failures since the last call, oldest first."""
        out, self._events = self._events, []
        return out

    def stats(self, now_s: float) -> dict[int, PeerStats]:
        """Counters of every peer ever heard (live or dropped), by id."""
        now_s = self._clock(now_s)
        self._expire(now_s)
        return {i: PeerStats(i, p.received, p.lost, p.duplicates, p.out_of_order, p.last.seq,
                             now_s - p.received_at_s, p.alive, p.drops)
                for i, p in sorted(self._peers.items())}

    def rejections(self) -> dict[str, int]:
        """Ignored messages by reason: garbage, own_sysid, not_in_swarm, unsigned, bad_signature,
        replayed, wrong_component, bad_version, invalid, duplicate, out_of_order, other_message, ..."""
        return dict(self._rejected)

    @property
    def sent(self) -> int:
        """Messages handed to the transport successfully."""
        return self._sent

    def close(self) -> None:
        self._transport.close()

    def __enter__(self) -> "PeerBus":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
