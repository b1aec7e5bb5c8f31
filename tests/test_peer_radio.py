"""The peer-radio relay: forwarding, loss, latency, range, hostile bytes, CLI. Real UDP on 127.0.0.1 only,
ports chosen by the OS. Statistical checks use a few hundred packets and wide tolerances."""
from __future__ import annotations

import argparse
import socket
import time

import pytest

from companion.peers import Mode, PeerBus, RelayTransport, make_transport
from sitl import peer_radio
from sitl.peer_radio import PeerRadio
from tests.helpers import wait_until as wait_for

NAN = float("nan")


def state(**over):
    base = dict(x_m=0.0, y_m=0.0, theta_rad=0.0, mode=Mode.CRUISE, anchor_x_m=0.0, anchor_y_m=0.0, slot_rad=NAN,
                v_mps=20.0)
    base.update(over)
    return base




def send_paced(bus, n, receivers=(), t0=0.0, **fields):
    """Publish n ORBIT messages, letting receivers drain as we go (keeps socket buffers from overflowing)."""
    for k in range(n):
        bus.publish(time_s=t0 + 0.2 * k, force=True, **state(**fields))
        if k % 10 == 9:
            time.sleep(0.002)
            for r in receivers:
                r.poll(0.0)


def settle(radio, buses, expected_forwarded, timeout_s=5.0):
    ok = wait_for(lambda: radio.stats()["forwarded"] >= expected_forwarded, timeout_s)
    time.sleep(0.05)
    for b in buses:
        b.poll(0.0)
    return ok


# ----------------------------------------------------------------------------- forwarding


def test_that_the_relay_forwards_to_every_other_client_but_not_back_to_the_sender():
    with PeerRadio() as radio:
        a, b, c = (RelayTransport(*radio.address) for _ in range(3))
        try:
            assert wait_for(lambda: radio.stats()["clients"] == 3)
            a.send(b"hello")  # not MAVLink: a radio forwards bytes all the same
            got = {"b": [], "c": []}

            def both_got_it():
                got["b"] += b.recv_all()
                got["c"] += c.recv_all()
                return got["b"] and got["c"]

            assert wait_for(both_got_it)
            time.sleep(0.05)
            assert a.recv_all() == []
            assert got == {"b": [b"hello"], "c": [b"hello"]}
            assert radio.stats()["unparsed"] == 1
        finally:
            for t in (a, b, c):
                t.close()


def test_that_a_listen_only_bus_registers_and_receives():
    with PeerRadio() as radio:
        talker_link = make_transport(radio.uri)
        talker = PeerBus(2, talker_link)
        listener = PeerBus(1, make_transport(radio.uri))  # never publishes
        assert wait_for(lambda: radio.stats()["clients"] == 2)
        talker.publish(time_s=0.0, force=True, **state())
        assert wait_for(lambda: (listener.poll(0.0), listener.peers(0.0))[1] != [])
        assert radio.clients()[talker_link.local_address] == 2


# ----------------------------------------------------------------------------- loss


def _loss_run(seed):
    with PeerRadio(loss=0.25, seed=seed) as radio:
        a, b = PeerBus(2, make_transport(radio.uri)), PeerBus(1, make_transport(radio.uri), timeout_s=1e9)
        assert wait_for(lambda: radio.stats()["clients"] == 2)
        send_paced(a, 400, receivers=[b])
        assert settle(radio, [b], 400 - radio.stats()["dropped_loss"])
        return radio.stats(), b.stats(0.0)[2]


def test_that_loss_drops_the_stated_fraction_repeatably_and_the_bus_counts_it_from_gaps():
    stats, peer = _loss_run(seed=3)
    # about 25 % lost (binomial sd ~ 8.7 packets on 400)
    assert 60 <= stats["dropped_loss"] <= 140
    assert stats["forwarded"] + stats["dropped_loss"] == 400
    assert peer.received == stats["forwarded"]
    # losses before the first and after the last delivered message cannot show as gaps
    assert stats["dropped_loss"] - 10 <= peer.lost <= stats["dropped_loss"]
    # same seed, same losses
    again, peer2 = _loss_run(seed=3)
    assert (again["dropped_loss"], peer2.received, peer2.lost) == (stats["dropped_loss"], peer.received, peer.lost)


def test_that_no_loss_means_every_packet_arrives():
    with PeerRadio(loss=0.0) as radio:
        a, b = PeerBus(2, make_transport(radio.uri)), PeerBus(1, make_transport(radio.uri), timeout_s=1e9)
        assert wait_for(lambda: radio.stats()["clients"] == 2)
        send_paced(a, 300, receivers=[b])
        assert settle(radio, [b], 300)
        assert (b.stats(0.0)[2].received, b.stats(0.0)[2].lost) == (300, 0)


# ----------------------------------------------------------------------------- latency


def test_that_latency_delays_every_delivery_by_at_least_the_stated_time():
    latency_s = 0.25
    with PeerRadio(latency_s=latency_s) as radio:
        a, b = RelayTransport(*radio.address), RelayTransport(*radio.address)
        try:
            assert wait_for(lambda: radio.stats()["clients"] == 2)
            delays = []
            for k in range(5):
                sent_at = time.monotonic()
                a.send(bytes([k]) + b"x")
                got = []
                assert wait_for(lambda: got.extend(b.recv_all()) or got, timeout_s=5.0)
                delays.append(time.monotonic() - sent_at)
                assert got == [bytes([k]) + b"x"]
            assert min(delays) >= latency_s - 0.01
        finally:
            a.close()
            b.close()


def test_that_delayed_packets_keep_their_order():
    with PeerRadio(latency_s=0.05) as radio:
        a, b = PeerBus(2, make_transport(radio.uri)), PeerBus(1, make_transport(radio.uri), timeout_s=1e9)
        assert wait_for(lambda: radio.stats()["clients"] == 2)
        send_paced(a, 100, receivers=[b])
        assert settle(radio, [b], 100)
        s = b.stats(0.0)[2]
        assert (s.received, s.out_of_order, s.lost) == (100, 0, 0)


# ----------------------------------------------------------------------------- range


def test_that_range_limit_drops_deliveries_between_distant_uavs_learnt_from_passing_messages():
    positions = {1: (0.0, 0.0), 2: (1500.0, 0.0), 3: (5000.0, 0.0)}
    with PeerRadio(range_m=2000.0) as radio:
        buses = {i: PeerBus(i, make_transport(radio.uri), timeout_s=1.5) for i in positions}
        assert wait_for(lambda: radio.stats()["clients"] == 3)
        # round 1 teaches the relay the positions (a receiver's unknown position lets packets through)
        for i, b in buses.items():
            b.publish(time_s=0.0, force=True, **state(x_m=positions[i][0], y_m=positions[i][1]))
        time.sleep(0.2)
        for b in buses.values():
            b.poll(0.0)
        # round 2, ten seconds later on the buses' clocks, so only round-2 messages count
        before = radio.stats()
        for i, b in buses.items():
            b.publish(time_s=10.0, force=True, **state(x_m=positions[i][0], y_m=positions[i][1]))
        assert wait_for(lambda: radio.stats()["forwarded"] - before["forwarded"] >= 2
                        and radio.stats()["dropped_range"] - before["dropped_range"] >= 4)
        time.sleep(0.05)
        seen = {}
        for i, b in buses.items():
            b.poll(10.0)
            seen[i] = [p.uav_id for p in b.peers(10.0)]
        assert seen == {1: [2], 2: [1], 3: []}
        after = radio.stats()
        assert after["dropped_range"] - before["dropped_range"] == 4


def test_that_range_limit_uses_the_position_callback_when_given():
    truth = {1: (0.0, 0.0), 2: (100.0, 0.0)}
    with PeerRadio(range_m=500.0, position_of=truth.get) as radio:
        a, b = PeerBus(2, make_transport(radio.uri)), PeerBus(1, make_transport(radio.uri))
        assert wait_for(lambda: radio.stats()["clients"] == 2)
        b.publish(time_s=0.0, force=True, **state())        # relay learns b's sysid
        a.publish(time_s=0.0, force=True, **state(x_m=1.0e5))  # message claims far away; truth says near
        assert wait_for(lambda: (b.poll(0.0), b.peers(0.0))[1] != [])
        truth[2] = (900.0, 0.0)                              # truth moves it out of range
        before = radio.stats()["dropped_range"]
        a.publish(time_s=1.0, force=True, **state())
        assert wait_for(lambda: radio.stats()["dropped_range"] == before + 1)


def test_that_gpi_positions_serve_the_range_limit_when_no_coordination_message_was_seen():
    radio = PeerRadio(range_m=1000.0)
    try:
        import os
        os.environ["MAVLINK20"] = "1"
        from pymavlink.dialects.v20 import ardupilotmega as mavlink
        m1, m2 = mavlink.MAVLink(None, 1, 191), mavlink.MAVLink(None, 2, 191)
        near = m1.global_position_int_encode(0, 473977420, 85455940, 0, 0, 0, 0, 0, 0).pack(m1)
        far = m2.global_position_int_encode(0, 474077420, 85455940, 0, 0, 0, 0, 0, 0).pack(m2)  # ~1.1 km north
        radio._handle(near, ("127.0.0.1", 1), 0.0)
        radio._handle(far, ("127.0.0.1", 2), 0.0)
        assert radio.stats()["dropped_range"] == 1  # the second (addr 2 -> addr 1) is beyond 1000 m
        assert radio._distance(1, 2) == pytest.approx(1112.0, abs=5.0)
    finally:
        radio.stop()


# ----------------------------------------------------------------------------- robustness


def test_that_hostile_bytes_never_crash_the_relay():
    with PeerRadio(range_m=1000.0) as radio:
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        raw.bind(("127.0.0.1", 0))
        try:
            a, b = PeerBus(2, make_transport(radio.uri)), PeerBus(1, make_transport(radio.uri))
            for junk in (b"\xfd", b"\xfd" * 300, b"\xfe\x09" + b"\x00" * 20, bytes(range(256)) * 40, b"\x00" * 60000):
                raw.sendto(junk, radio.address)
            assert wait_for(lambda: radio.stats()["received"] >= 5)
            b.poll(0.0)  # the junk was forwarded to b: the bus shrugs it off
            assert radio._thread is not None and radio._thread.is_alive()
            a.publish(time_s=0.0, force=True, **state())
            assert wait_for(lambda: (b.poll(0.0), b.peers(0.0))[1] != [])
            assert radio.stats()["unparsed"] >= 5
        finally:
            raw.close()


def test_that_clients_beyond_the_limit_are_dropped_counted_and_logged(capfd):
    with PeerRadio(max_clients=3) as radio:
        socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(5)]
        try:
            for s in socks:
                s.bind(("127.0.0.1", 0))
                s.sendto(b"", radio.address)
            assert wait_for(lambda: radio.stats()["dropped_clients"] == 2)
            # Assert: the first three are served, the two latecomers are not
            assert set(radio.clients()) == {s.getsockname() for s in socks[:3]}
            assert "beyond 3" in capfd.readouterr().err
        finally:
            for s in socks:
                s.close()


def test_that_deliveries_beyond_the_queue_limit_are_dropped_and_counted():
    with PeerRadio(latency_s=30.0, max_queue=50) as radio:
        a, b = PeerBus(2, make_transport(radio.uri)), PeerBus(1, make_transport(radio.uri))
        assert wait_for(lambda: radio.stats()["clients"] == 2)
        for k in range(200):
            a.publish(time_s=k * 0.2, force=True, **state())   # one ORBIT datagram each, one receiver
        assert wait_for(lambda: radio.stats()["received"] == 200)
        st = radio.stats()
        assert st["queued"] == 50 and st["dropped_queue"] == 150
        a.close(), b.close()


@pytest.mark.parametrize("kw", [dict(loss=-0.1), dict(loss=1.5), dict(latency_s=-1.0), dict(range_m=0.0),
                                dict(max_clients=0), dict(max_queue=0)])
def test_that_bad_radio_settings_are_refused(kw):
    with pytest.raises(ValueError):
        PeerRadio(**kw)


# ----------------------------------------------------------------------------- CLI


def test_that_the_cli_runs_for_a_set_duration_and_exits_zero(capsys):
    parser = peer_radio.add_arguments(argparse.ArgumentParser())
    args = parser.parse_args(["--port", "0", "--loss", "0.1", "--latency-ms", "50", "--range-m", "2000",
                              "--duration-s", "0.3", "--stats-interval-s", "0"])
    assert peer_radio.run(args) == 0
    out = capsys.readouterr().out
    assert "relaying on 127.0.0.1:" in out and "range 2000 m" in out and "stopped" in out


def test_that_the_cli_reports_bad_settings_with_exit_code_2(capsys):
    # refused while parsing (argparse: exit 2, the flag named), before anything binds
    with pytest.raises(SystemExit) as e:
        peer_radio.add_arguments(argparse.ArgumentParser()).parse_args(["--port", "0", "--loss", "2"])
    assert e.value.code == 2
    assert "--loss" in capsys.readouterr().err
