"""Fuzzers, one per input path (issue 9), at a bounded size (5,000 frames each, seeded); the full size
(100,000 per path) is `python tools/bench_fuzz.py`. See sitl/fuzz.py for what each one sends."""
from __future__ import annotations

import pytest

from sitl.fuzz import fuzz_autopilot_link, fuzz_peer_bus, fuzz_relay

N = 5000


def test_that_fuzzed_autopilot_frames_crash_nothing_and_neither_disengage_nor_engage():
    r = fuzz_autopilot_link(N, seed=11, rate_hz=2000.0)
    print(r)
    assert r["engaged_before"]
    assert r["crashes"] == 0
    assert r["engagements"] == 0 and r["disengagements"] == 0 and r["clock_faults"] == 0
    # (a genuine frame late by > 1 s on an overloaded machine is stale by design: hence not 100 %)
    assert r["genuine_positions"] > 0 and r["genuine_accepted"] >= 0.8 * r["genuine_positions"]
    assert r["forged_accepted"] == 0
    assert r["link_rejections"].get("wrong_address", 0) > 0      # some came from another address


@pytest.mark.parametrize("signed", [True, False])
def test_that_fuzzed_peer_datagrams_crash_nothing_and_every_genuine_frame_is_taken(signed):
    r = fuzz_peer_bus(N, seed=12, signed=signed)
    print(r)
    assert r["crashes"] == 0
    assert r["genuine_accepted"] == r["genuine_frames"]
    assert r["forged_state_polls"] == 0
    if signed:
        assert r["other_peers_seen"] == []


def test_that_fuzzed_datagrams_at_the_relay_crash_nothing_and_genuine_traffic_gets_through():
    r = fuzz_relay(N, seed=13)
    print(r)
    assert r["crashes"] == 0
    assert r["genuine_received_by_peer"] >= 0.95 * r["genuine_frames"]
    assert r["relay"]["received"] > 0.9 * N
