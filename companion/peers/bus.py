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

import hashlib
import math
import os
from dataclasses import dataclass
from typing import Callable, Iterable

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported: MAVLink 2 framing everywhere

from pymavlink.dialects.v20 import ardupilotmega as _mav  # noqa: E402

from companion.law.types import Mode, PeerState  # noqa: E402
from .codec import (CANDIDATE_CONFIRM, COMPONENT_ID, GlobalPosition, MAX_SEQ_STEP, MSG_ID_DEBUG_FLOAT_ARRAY,
                    MSG_ID_GLOBAL_POSITION_INT, ORBIT_FORMAT_VERSION, ORBIT_NAME, OrbitMessage, PeerBusError,
                    PeerEvent, PeerRecord, PeerStats, Published, RESTART_GAP, SEQ_MODULO, SIGNING_WINDOW_S,
                    _IFLAG_SIGNED, _SIGNATURE_LEN, _clamp_int, _time_usec, check_orbit_values,
                    decode_global_position, decode_orbit, orbit_payload, parse_datagram, signing_clock_now)
from .transports import Transport  # noqa: E402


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

