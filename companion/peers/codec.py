"""The peer bus's wire format: the ORBIT coordination message (DEBUG_FLOAT_ARRAY named "ORBIT",
laid out by :class:`Slot`) and GLOBAL_POSITION_INT, encoded and decoded with pymavlink, with the
plausibility limits every received value must pass, and MAVLink-2 signing's clock. Layout, rates
and reasons: companion/peers/PEERBUS.md."""
from __future__ import annotations

import enum
import math
import os
import time
from dataclasses import dataclass

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported: MAVLink 2 framing everywhere

from pymavlink.dialects.v20 import ardupilotmega as _mav  # noqa: E402

from companion.law.types import Mode, PeerState  # noqa: E402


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

