"""The peer bus: message layout, validation, spoofing, peer tracking, rates, transport URIs.

Pure-logic tests run over an in-memory hub or a scripted transport; the few that use real UDP go
through a PeerRadio on 127.0.0.1 with OS-chosen ports (never broadcast or multicast).
"""
from __future__ import annotations

import math
import os
import random
import time

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from companion.peers import (COMPONENT_ID, ORBIT_FORMAT_VERSION, SEQ_MODULO, MemoryHub, Mode, PeerBus,
                               PeerBusError, Slot, make_transport, orbit_payload, parse_transport_uri)
from sitl.peer_radio import PeerRadio

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402
from tests.helpers import wait_until as wait_for

KEY = bytes(range(32))
NAN = float("nan")


# ----------------------------------------------------------------------------- fixtures


class ScriptedTransport:
    """Delivers the datagrams a test puts in ``inbox``; records what is sent."""

    def __init__(self):
        self.inbox: list[bytes] = []
        self.outbox: list[bytes] = []
        self.fail_send = False

    def send(self, data: bytes) -> None:
        if self.fail_send:
            raise OSError("network is unreachable")
        self.outbox.append(bytes(data))

    def recv_all(self) -> list[bytes]:
        out, self.inbox = self.inbox, []
        return out

    def close(self) -> None:
        pass


def state(**over):
    base = dict(x_m=100.0, y_m=-200.0, theta_rad=0.5, mode=Mode.CRUISE, anchor_x_m=90.0, anchor_y_m=-210.0,
                slot_rad=NAN, v_mps=20.0)
    base.update(over)
    return base


def orbit_frame(sysid=2, comp=COMPONENT_ID, seq=0, version=ORBIT_FORMAT_VERSION, name=b"ORBIT", time_usec=1000,
                key=None, timestamp=10_000_000_000, link_id=0, data=None, **fields):
    """A coordination message built directly with pymavlink (as an attacker or a foreign sender would)."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=comp)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing = key, True
        mav.signing.link_id, mav.signing.timestamp = link_id, timestamp
    if data is None:
        data = orbit_payload(seq=seq, **state(**fields))
    return mav.debug_float_array_encode(time_usec, name, version, data).pack(mav)


def receiver(**kw):
    t = ScriptedTransport()
    if "signing_key" in kw and "signing_clock" not in kw:
        kw.setdefault("signing_timestamp", 10_000_000_000)  # our signing clock, same epoch as orbit_frame's
    return PeerBus(1, t, **kw), t




# ----------------------------------------------------------------------------- exchange over the relay


def test_that_three_buses_over_a_real_relay_see_each_other_but_not_themselves():
    # Fixture
    with PeerRadio() as radio:
        buses = [PeerBus(i, make_transport(radio.uri), swarm_ids={1, 2, 3}) for i in (1, 2, 3)]
        try:
            # Test
            for i, bus in enumerate(buses):
                bus.publish(time_s=0.0, force=True, **state(x_m=10.0 * (i + 1)))

            def everyone_heard():
                for b in buses:
                    b.poll(0.1)
                return all(len(b.peers(0.1)) == 2 for b in buses)

            # Assert
            assert wait_for(everyone_heard)
            for i, bus in enumerate(buses, start=1):
                seen = {p.uav_id: p for p in bus.peers(0.1)}
                assert set(seen) == {1, 2, 3} - {i}
                for j, p in seen.items():
                    assert p.x_m == pytest.approx(10.0 * j)
        finally:
            for b in buses:
                b.close()


# ----------------------------------------------------------------------------- timeout and events


def test_that_a_peer_silent_longer_than_the_timeout_is_dropped_and_the_drop_is_reported():
    # Fixture
    hub = MemoryHub()
    a, b = PeerBus(2, hub.transport()), PeerBus(1, hub.transport(), timeout_s=1.5)
    a.publish(time_s=0.0, force=True, **state())
    # Test
    b.poll(10.0)
    # Assert
    assert [p.uav_id for p in b.peers(11.5)] == [2]       # age 1.5 s: still heard
    assert b.peers(11.51) == []                            # silent longer: dropped
    kinds = [(e.kind, e.uav_id) for e in b.drain_events()]
    assert kinds == [("peer_joined", 2), ("peer_dropped", 2)]
    assert b.drain_events() == []
    st_ = b.stats(12.0)[2]
    assert not st_.alive and st_.drops == 1 and st_.last_age_s == pytest.approx(2.0)


def test_that_a_dropped_peer_rejoins_and_the_messages_missed_while_silent_count_as_losses():
    # Fixture
    hub = MemoryHub()
    tx = hub.transport()
    a, b = PeerBus(2, tx), PeerBus(1, hub.transport(), timeout_s=1.5)
    a.publish(time_s=0.0, force=True, **state())
    b.poll(0.0)
    tx.closed = True                                      # radio fade: 10 messages go nowhere
    for k in range(10):
        a.publish(time_s=0.2 * (k + 1), force=True, **state())
    tx.closed = False
    b.poll(3.0)
    # Test
    a.publish(time_s=3.0, force=True, **state(x_m=5.0))
    b.poll(3.1)
    # Assert
    assert [p.x_m for p in b.peers(3.1)] == [5.0]
    assert b.stats(3.1)[2].lost == 10
    kinds = [e.kind for e in b.drain_events()]
    assert kinds == ["peer_joined", "peer_dropped", "peer_joined"]


def test_that_ages_are_stamped_with_the_receivers_clock_not_the_senders():
    # Fixture
    bus, t = receiver()
    t.inbox.append(orbit_frame(time_usec=9_000_000_000))  # sender's clock is far ahead of ours
    # Test
    bus.poll(5.0)
    rec = bus.peer_records(5.25)[0]
    # Assert
    assert rec.age_s == pytest.approx(0.25)
    assert rec.received_at_s == 5.0 and rec.sender_time_s == pytest.approx(9000.0)


# ----------------------------------------------------------------------------- hostile input


def _flip(frame: bytes, index: int) -> bytes:
    b = bytearray(frame)
    b[index] ^= 0x5A
    return bytes(b)


HOSTILE = {
    "empty": (b"", "garbage"),
    "random": (bytes(random.Random(7).getrandbits(8) for _ in range(300)), None),
    "truncated": (orbit_frame()[:-5], "garbage"),
    "header only": (orbit_frame()[:10], "garbage"),
    "wrong crc": (_flip(orbit_frame(), 20), "garbage"),
    "nan position": (orbit_frame(x_m=NAN), "invalid"),
    "inf heading": (orbit_frame(theta_rad=float("inf")), "invalid"),
    "huge position": (orbit_frame(y_m=3.0e7), "invalid"),
    "negative speed": (orbit_frame(v_mps=-1.0), "invalid"),
    "mode out of range": (orbit_frame(mode=7), "invalid"),
    "fractional seq": (orbit_frame(data=[0.5] + orbit_payload(seq=0, **state())[1:]), "invalid"),
    "inf slot": (orbit_frame(mode=Mode.ON_CIRCLE, slot_rad=float("-inf")), "invalid"),
    "huge slot": (orbit_frame(mode=Mode.ON_CIRCLE, slot_rad=5.0e3), "invalid"),
    "wrong version": (orbit_frame(version=2), "bad_version"),
    "other name": (orbit_frame(name=b"OTHER"), "other_message"),
    "wrong component": (orbit_frame(comp=1), "wrong_component"),
    "unknown sysid": (orbit_frame(sysid=77), "not_in_swarm"),
    "own sysid": (orbit_frame(sysid=1), "own_sysid"),
    "sysid zero": (orbit_frame(sysid=0), "not_in_swarm"),
    "mavlink1": (mavlink.MAVLink(None, 2, COMPONENT_ID).heartbeat_encode(1, 3, 0, 0, 4, 3).pack(
        mavlink.MAVLink(None, 2, COMPONENT_ID), force_mavlink1=True), "other_message"),
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_that_a_hostile_datagram_is_ignored_without_raising(name):
    # Fixture
    data, reason = HOSTILE[name]
    bus, t = receiver(swarm_ids={1, 2, 3})
    t.inbox.append(data)
    # Test
    bus.poll(0.0)
    # Assert
    assert bus.peers(0.0) == []
    if reason is not None:
        assert bus.rejections().get(reason) == 1, bus.rejections()
    # and a valid message after it is still accepted
    t.inbox.append(orbit_frame(seq=5))
    bus.poll(0.1)
    assert [p.uav_id for p in bus.peers(0.1)] == [2]


def test_that_a_valid_frame_after_garbage_in_the_same_datagram_is_still_read():
    bus, t = receiver()
    t.inbox.append(b"\x00\x01junk" + orbit_frame(seq=3))
    bus.poll(0.0)
    assert [p.uav_id for p in bus.peers(0.0)] == [2]


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=400))
def test_that_arbitrary_bytes_never_raise(data):
    bus, t = receiver()
    t.inbox.append(data)
    bus.poll(0.0)
    assert all(p.uav_id != 1 for p in bus.peers(0.0))


# ----------------------------------------------------------------------------- signing


def test_that_with_a_key_only_correctly_signed_messages_are_accepted():
    # Fixture
    bus, t = receiver(signing_key=KEY)
    t.inbox += [orbit_frame(sysid=2), orbit_frame(sysid=3, key=bytes(32)), _flip(orbit_frame(sysid=4, key=KEY), -1)]
    # Test
    bus.poll(0.0)
    # Assert
    assert bus.peers(0.0) == []
    r = bus.rejections()
    assert r["unsigned"] == 1 and r["bad_signature"] == 2  # wrong key; tampered signature
    t.inbox.append(orbit_frame(sysid=5, key=KEY))
    bus.poll(0.1)
    assert [p.uav_id for p in bus.peers(0.1)] == [5]


def test_that_a_replayed_signed_message_is_ignored():
    bus, t = receiver(signing_key=KEY)
    first = orbit_frame(seq=0, key=KEY, timestamp=10_000_000_000)
    second = orbit_frame(seq=1, key=KEY, timestamp=10_000_000_001, x_m=1.0)
    t.inbox += [first, second, first]
    bus.poll(0.0)
    assert bus.rejections()["replayed"] == 1
    assert bus.peers(0.0)[0].x_m == 1.0


def test_that_a_signed_frame_older_than_the_window_is_refused_as_a_replay_even_on_a_new_stream():
    bus, t = receiver(signing_key=KEY, signing_timestamp=10_000_000_000)
    t.inbox.append(orbit_frame(key=KEY, timestamp=10_000_000_000 - 500_000))          # 5 s old
    t.inbox.append(orbit_frame(sysid=3, key=KEY, timestamp=10_000_000_000 - 100_000))  # 1 s old: latency
    bus.poll(0.0)
    assert bus.rejections() == {"replayed": 1}
    assert [p.uav_id for p in bus.peers(0.0)] == [3]


class Clock:
    """An injectable signing clock (10 us units since 2015-01-01), advanced by the test."""

    def __init__(self, t: int = 30_000_000_000):
        self.t = t

    def __call__(self) -> int:
        return self.t

    def advance_s(self, s: float) -> None:
        self.t += int(s * 100_000)


def signing_timestamps(frames: list[bytes]) -> list[int]:
    return [int.from_bytes(f[-12:-6], "little") for f in frames]


def test_that_signing_timestamps_come_from_the_clock_strictly_increasing():
    # Fixture: a signed sender on an injected clock
    clock, t = Clock(), ScriptedTransport()
    bus = PeerBus(2, t, signing_key=KEY, signing_clock=clock)
    # Test: many frames within one clock tick, then 100 s later
    for k in range(5):
        bus.publish(time_s=k * 0.2, force=True, **state())
    clock.advance_s(100.0)
    bus.publish(time_s=2.0, force=True, **state())
    # Assert
    ts = signing_timestamps(t.outbox)
    assert all(b > a for a, b in zip(ts, ts[1:]))
    assert ts[0] >= 30_000_000_000 and ts[-1] >= clock.t


def test_that_a_companion_started_long_after_its_peers_accepts_their_frames():
    # Fixture: a peer has been sending for 70 s when we start
    clock, hub = Clock(), MemoryHub()
    a = PeerBus(2, hub.transport(), signing_key=KEY, signing_clock=clock)
    for k in range(70):
        a.publish(time_s=float(k), **state())
        clock.advance_s(1.0)
    b = PeerBus(1, hub.transport(), signing_key=KEY, signing_clock=clock)
    # Test
    a.publish(time_s=70.0, **state())
    b.poll(0.0)
    # Assert
    assert [p.uav_id for p in b.peers(0.0)] == [2] and "replayed" not in b.rejections()


def test_that_a_freshly_restarted_receiver_refuses_a_5_s_old_replay():
    # Fixture: a frame recorded by an attacker, replayed 5 s later to a receiver that just restarted
    clock, t = Clock(), ScriptedTransport()
    PeerBus(2, t, signing_key=KEY, signing_clock=clock).publish(time_s=0.0, force=True, **state())
    recorded = t.outbox[0]
    clock.advance_s(5.0)
    bus, rx = receiver(signing_key=KEY, signing_clock=clock)
    # Test
    rx.inbox.append(recorded)
    bus.poll(0.0)
    # Assert
    assert bus.peers(0.0) == [] and bus.rejections() == {"replayed": 1}


def test_that_a_forged_packet_with_a_huge_timestamp_does_not_lock_out_a_genuine_peer():
    # Fixture: an attacker without the key sends a "signed" frame stamped far in the future
    bus, t = receiver(signing_key=KEY)
    t.inbox.append(orbit_frame(sysid=2, key=bytes([9]) * 32, timestamp=(1 << 48) - 2))
    bus.poll(0.0)
    # Test
    t.inbox.append(orbit_frame(sysid=2, key=KEY, timestamp=10_000_000_000))
    bus.poll(0.1)
    # Assert
    assert [p.uav_id for p in bus.peers(0.1)] == [2]


def test_that_two_signed_buses_talk_and_an_unsigned_bus_is_not_heard():
    hub = MemoryHub()
    a, b = PeerBus(2, hub.transport(), signing_key=KEY), PeerBus(1, hub.transport(), signing_key=KEY)
    c = PeerBus(3, hub.transport())
    for k in range(3):
        a.publish(time_s=k * 0.2, **state())
        c.publish(time_s=k * 0.2, **state())
        b.poll(k * 0.2)
    assert [p.uav_id for p in b.peers(0.4)] == [2]
    assert b.stats(0.4)[2].received == 3 and b.rejections()["unsigned"] == 3


def test_that_a_key_of_the_wrong_length_is_refused():
    with pytest.raises(PeerBusError, match="32 bytes"):
        PeerBus(1, ScriptedTransport(), signing_key=b"short")


# ----------------------------------------------------------------------------- sequence numbers


def test_that_sequence_gaps_count_as_losses():
    # Fixture
    bus, t = receiver()
    delivered = [0, 1, 2, 5, 6, 10]
    t.inbox += [orbit_frame(seq=s) for s in delivered]
    # Test
    bus.poll(0.0)
    # Assert
    s = bus.stats(0.0)[2]
    assert (s.received, s.lost, s.last_seq) == (6, 2 + 3, 10)
    assert s.loss_ratio == pytest.approx(5 / 11)


def test_that_duplicate_and_out_of_order_messages_are_ignored():
    bus, t = receiver()
    t.inbox += [orbit_frame(seq=4, x_m=4.0), orbit_frame(seq=4, x_m=99.0), orbit_frame(seq=3, x_m=3.0)]
    bus.poll(0.0)
    s = bus.stats(0.0)[2]
    assert (s.received, s.duplicates, s.out_of_order) == (1, 1, 1)
    assert bus.peers(0.0)[0].x_m == 4.0


def test_that_an_unsigned_spoofer_jumping_the_sequence_number_never_locks_the_genuine_peer_out():
    # Fixture: the genuine peer at 5 Hz for 55 s; a spoofer under its sysid once a second, seq + 2**23 - 1 (the largest forward step)
    bus, t = receiver()
    accepted = []
    for k in range(275):
        t.inbox.append(orbit_frame(seq=k, x_m=float(k)))
        if k % 5 == 2:
            t.inbox.append(orbit_frame(seq=(k + (1 << 23) - 1) % SEQ_MODULO, x_m=-999.0))
        # Test
        bus.poll(k * 0.2)
        accepted.append(bus.peers(k * 0.2)[0].x_m)
    # Assert: every genuine frame taken, no forged state ever shown
    assert accepted == [float(k) for k in range(275)]
    s = bus.stats(55.0)[2]
    assert s.received == 275 and s.lost == 0


def test_that_a_sequence_jump_continued_by_consecutive_frames_becomes_the_stream():
    bus, t = receiver()
    t.inbox += [orbit_frame(seq=10, x_m=1.0), orbit_frame(seq=11, x_m=1.0)]
    bus.poll(0.0)
    t.inbox += [orbit_frame(seq=5000 + k, x_m=2.0) for k in range(2)]   # e.g. a restart, before the timeout
    bus.poll(0.2)
    assert bus.peers(0.2)[0].x_m == 1.0                                  # the old stream is still live
    t.inbox.append(orbit_frame(seq=5002, x_m=2.0))
    bus.poll(1.0)                                                        # silent 1 s > timeout / 2, < timeout
    assert bus.peers(1.0)[0].x_m == 2.0 and bus.stats(1.0)[2].last_seq == 5002
    assert any(e.kind == "peer_resequenced" for e in bus.drain_events())


def test_that_the_sequence_number_wraps_without_counting_losses():
    bus, t = receiver()
    t.inbox += [orbit_frame(seq=SEQ_MODULO - 2), orbit_frame(seq=SEQ_MODULO - 1), orbit_frame(seq=0),
                orbit_frame(seq=1)]
    bus.poll(0.0)
    s = bus.stats(0.0)[2]
    assert (s.received, s.lost, s.out_of_order) == (4, 0, 0)


def test_that_a_restarted_peer_is_accepted_once_its_old_stream_has_timed_out():
    bus, t = receiver(timeout_s=1.5)
    t.inbox.append(orbit_frame(seq=5000, x_m=1.0))
    bus.poll(0.0)
    t.inbox.append(orbit_frame(seq=0, x_m=2.0))          # restarted: looks old while the stream is live
    bus.poll(0.5)
    assert bus.peers(0.5)[0].x_m == 1.0
    t.inbox.append(orbit_frame(seq=3, x_m=3.0))
    bus.poll(2.0)                                         # old stream timed out, restart accepted
    assert [p.x_m for p in bus.peers(2.0)] == [3.0]


# ----------------------------------------------------------------------------- round trip


finite_m = st.floats(-1.0e6, 1.0e6, allow_nan=False)
angle = st.floats(-1.0e3, 1.0e3, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(x=finite_m, y=finite_m, th=angle, ax=finite_m, ay=finite_m, slot=st.one_of(st.just(NAN), angle),
       v=st.floats(0.0, 200.0), mode=st.sampled_from(list(Mode)), t_s=st.floats(0.0, 1.0e6),
       seq0=st.integers(0, SEQ_MODULO - 1))
def test_that_every_field_round_trips_within_float32_precision(x, y, th, ax, ay, slot, v, mode, t_s, seq0):
    hub = MemoryHub()
    a, b = PeerBus(2, hub.transport()), PeerBus(1, hub.transport())
    a._seq = seq0  # start anywhere in the sequence space
    sent = a.publish(time_s=t_s, force=True, x_m=x, y_m=y, theta_rad=th, mode=mode, anchor_x_m=ax, anchor_y_m=ay,
                     slot_rad=slot, v_mps=v)
    b.poll(0.0)
    (rec,) = b.peer_records(0.0)
    p = rec.state
    f32 = lambda value: float(np.float32(value))  # noqa: E731
    assert (p.uav_id, p.mode, rec.seq) == (2, mode, sent.orbit_seq) and sent.orbit_seq == seq0
    assert (p.x_m, p.y_m, p.theta_rad, p.anchor_x_m, p.anchor_y_m, rec.v_mps) == \
        (f32(x), f32(y), f32(th), f32(ax), f32(ay), f32(v))
    assert (math.isnan(p.slot_rad) and math.isnan(slot)) or p.slot_rad == f32(slot)
    assert rec.sender_time_s == pytest.approx(t_s, abs=1e-6)


def test_that_the_wire_layout_is_the_documented_one():
    t = ScriptedTransport()
    PeerBus(7, t).publish(time_s=1.5, force=True, **state(mode=Mode.ON_CIRCLE, slot_rad=0.75))
    msg = mavlink.MAVLink(None).parse_buffer(t.outbox[0])[0]
    assert (msg.get_type(), msg.get_srcSystem(), msg.get_srcComponent()) == ("DEBUG_FLOAT_ARRAY", 7, 191)
    assert (msg.name, msg.array_id, msg.time_usec) == ("ORBIT", 1, 1_500_000)
    d = msg.data
    assert d[Slot.SEQ] == 0 and d[Slot.MODE] == 4 and d[Slot.X_M] == 100.0 and d[Slot.Y_M] == -200.0
    assert d[Slot.ANCHOR_X_M] == 90.0 and d[Slot.SLOT_RAD] == 0.75 and d[Slot.V_MPS] == 20.0
    assert all(v == 0.0 for v in d[len(Slot):])


def test_that_global_position_int_is_encoded_in_mavlink_units_and_attached_to_the_peer():
    hub = MemoryHub()
    a, b = PeerBus(2, hub.transport()), PeerBus(1, hub.transport())
    a.publish(time_s=2.0, force=True, lat_deg=47.3977419, lon_deg=8.5455938, alt_msl_m=488.25, relative_alt_m=100.0,
              vn_mps=15.0, ve_mps=-3.5, vd_mps=0.2, heading_deg=347.0, **state())
    b.poll(2.0)
    gp = b.peer_records(2.0)[0].global_position
    assert gp.lat_deg == pytest.approx(47.3977419, abs=1e-7) and gp.lon_deg == pytest.approx(8.5455938, abs=1e-7)
    assert (gp.alt_msl_m, gp.relative_alt_m, gp.vn_mps, gp.ve_mps, gp.vd_mps, gp.heading_deg) == \
        pytest.approx((488.25, 100.0, 15.0, -3.5, 0.2, 347.0))


# ----------------------------------------------------------------------------- publishing


def test_that_publish_sends_at_the_configured_rates_when_called_every_tick():
    t = ScriptedTransport()
    bus = PeerBus(2, t, orbit_rate_hz=5.0, global_position_rate_hz=1.0)
    n_orbit = n_gpi = 0
    for k in range(500):                                  # 10 s of 50 Hz ticks with jitter
        tick = k * 0.02 + random.Random(k).uniform(-0.004, 0.004)
        sent = bus.publish(time_s=max(tick, 0.0), lat_deg=47.0, lon_deg=8.0, **state())
        n_orbit += sent.orbit_seq is not None
        n_gpi += sent.global_position
    assert 49 <= n_orbit <= 51
    assert 10 <= n_gpi <= 11
    assert bus.sent == n_orbit + n_gpi


def test_that_publishing_values_peers_would_refuse_raises():
    bus = PeerBus(2, ScriptedTransport())
    for bad in (dict(x_m=NAN), dict(v_mps=-1.0), dict(mode=9), dict(anchor_x_m=NAN),
                dict(mode=Mode.ON_CIRCLE, slot_rad=float("inf"))):
        with pytest.raises(PeerBusError):
            bus.publish(time_s=0.0, force=True, **state(**bad))
    with pytest.raises(PeerBusError, match="time_s"):
        bus.publish(time_s=-1.0, force=True, **state())


def test_that_a_failing_transport_does_not_raise_and_is_reported_once():
    t = ScriptedTransport()
    t.fail_send = True
    bus = PeerBus(2, t)
    for k in range(3):
        assert bus.publish(time_s=k, force=True, **state()).orbit_seq is None
    assert [e.kind for e in bus.drain_events()] == ["send_failed"]
    t.fail_send = False
    assert bus.publish(time_s=4.0, force=True, **state()).orbit_seq == 3  # failed sends were losses


def test_that_peers_within_filters_by_distance():
    bus, t = receiver()
    t.inbox += [orbit_frame(sysid=2, x_m=100.0, y_m=0.0), orbit_frame(sysid=3, x_m=400.0, y_m=300.0)]
    bus.poll(0.0)
    assert [p.uav_id for p in bus.peers_within((0.0, 0.0), 499.0, 0.0)] == [2]
    assert [p.uav_id for p in bus.peers_within((0.0, 0.0), 500.0, 0.0)] == [2, 3]


@pytest.mark.parametrize("kw", [dict(own_id=0), dict(own_id=256), dict(timeout_s=0.0), dict(orbit_rate_hz=-1.0)])
def test_that_bad_constructor_arguments_are_refused(kw):
    args = dict(own_id=1, transport=ScriptedTransport())
    args.update(kw)
    with pytest.raises(PeerBusError):
        PeerBus(**args)


# ----------------------------------------------------------------------------- transport URIs (no sockets)


@pytest.mark.parametrize("uri, kind, host, port, options", [
    ("udp-bcast:14600", "udp-bcast", "255.255.255.255", 14600, {}),
    ("udp-bcast:192.168.1.255:14601", "udp-bcast", "192.168.1.255", 14601, {}),
    ("udp-mcast:239.255.14.60:14602", "udp-mcast", "239.255.14.60", 14602, {"ttl": 1, "loopback": True, "iface": None}),
    ("udp-mcast:239.1.2.3:14603?ttl=2&loop=0&iface=10.0.0.5", "udp-mcast", "239.1.2.3", 14603,
     {"ttl": 2, "loopback": False, "iface": "10.0.0.5"}),
    ("relay:127.0.0.1:14600", "relay", "127.0.0.1", 14600, {}),
])
def test_that_transport_uris_parse(uri, kind, host, port, options):
    spec = parse_transport_uri(uri)
    assert (spec.kind, spec.host, spec.port, spec.options) == (kind, host, port, options)


@pytest.mark.parametrize("uri", ["", "14600", "udp:14600", "udp-bcast:", "udp-bcast:0", "udp-bcast:70000",
                                 "udp-bcast:abc", "udp-bcast:1.2.3:14600", "udp-mcast:10.0.0.1:14600",
                                 "udp-mcast:239.1.1.1", "udp-mcast:239.1.1.1:14600?ttl=0",
                                 "udp-mcast:239.1.1.1:14600?foo=1", "relay:14600", "relay::14600"])
def test_that_bad_transport_uris_are_refused_with_a_message(uri):
    with pytest.raises(PeerBusError, match="transport"):
        parse_transport_uri(uri)
