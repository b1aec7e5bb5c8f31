"""TelemetryGate and ModeFilter (companion/intake.py) on frame sequences: pure logic, times given."""
from __future__ import annotations

from companion.autopilot.intake import ModeFilter, TelemetryGate

RATE = 8.0          # autopilot s per wall s (a SITL at 8 x)


def gate() -> TelemetryGate:
    return TelemetryGate(v_bound_mps=40.0, lag_bound_s=1.0)


def genuine(g, wall0, t0, n, dt_s=0.1, rate=RATE, lag_s=0.0):
    """``n`` frames of a 10 Hz stream (autopilot time ``dt_s`` apart) at the autopilot's pace."""
    out = []
    for k in range(n):
        t = t0 + k * dt_s
        out.append(g.judge(t, 18.0 * t, 0.0, wall0 + (t - t0) / rate + lag_s))
    return out


def test_that_a_backlog_after_a_stall_does_not_confirm_a_stale_run_begun_before_it():
    g = gate()
    genuine(g, 0.0, 0.0, 80)                         # 1 s wall: the rate is learnt
    assert g.rate is not None and abs(g.rate - RATE) < 0.5
    # a few frames arrive 1.2 s late (a loaded link): stale, a run begins
    v = genuine(g, 1.0, 8.0, 3, lag_s=1.2)
    assert [x.reason for x in v] == ["stale"] * 3
    # Test: the process stops 8 s; then the backlog of the stop arrives in one burst (one wall time)
    burst = [g.judge(8.3 + 0.1 * k, 18.0 * (8.3 + 0.1 * k), 0.0, 10.5 + 0.001 * k) for k in range(20)]
    # Assert: none of it taken as the autopilot's stream
    assert all(x.action == "drop" and x.reason == "stale" for x in burst), [x.action for x in burst]


def test_that_a_stream_that_paused_still_resyncs():
    g = gate()
    genuine(g, 0.0, 0.0, 80)
    # the simulator paused 3 s and goes on from where it was: its frames are 3 s behind, at its pace
    v = genuine(g, 4.0, 8.0, 100)
    assert v[0].reason == "stale" and any(x.action == "resync" for x in v)
    assert sum(x.action == "accept" for x in v) >= 50


def test_that_forged_clocks_before_the_rate_is_known_are_rejected_and_do_not_set_the_rate():
    g = gate()
    wall = [k / 80.0 for k in range(60)]              # 80 frames/s wall: 10 Hz at 8 x
    verdicts = []
    for k, w in enumerate(wall):
        t = 100.0 + RATE * w
        verdicts.append(g.judge(t, 18.0 * t, 0.0, w))
        if k in (4, 9, 10, 11):                       # forged: 30 s ahead, then a fast clock
            tf = t + (30.0 if k == 4 else 3.0 * (k - 8))
            verdicts.append(g.judge(tf, 18.0 * tf, 0.0, w + 0.001))
    assert [v.action for v in verdicts].count("resync") == 0 and [v.action for v in verdicts].count("reboot") == 0
    assert sum(v.reason == "clock_future" for v in verdicts) == 4
    assert g.ever_rated and abs(g.rate - RATE) < 0.5
    assert g.t < 100.0 + RATE * wall[-1] + 0.5


def test_that_a_forged_first_frame_is_replaced_by_the_stream_the_others_agree_on():
    g = gate()
    assert g.judge(130.0, 18.0 * 130.0, 0.0, 0.0).action == "accept"        # forged, 30 s ahead
    v = [g.judge(100.0 + RATE * w, 18.0 * (100.0 + RATE * w), 0.0, w) for w in [k / 80.0 for k in range(1, 60)]]
    assert not any(x.action in ("reboot", "resync") for x in v)
    assert g.ever_rated and abs(g.rate - RATE) < 0.5 and g.t < 110.0
    assert sum(x.action == "accept" for x in v) >= 50


def test_that_a_mode_change_needs_the_believed_mode_silent_for_1_5_of_its_periods():
    f = ModeFilter(0.5)
    for k in range(5):
        assert f.update("GUIDED", "GUIDED", float(k)) == (False, None)
    # a forged pair between the genuine 1 Hz heartbeats: dropped by the next genuine one
    assert f.update("GUIDED", "LOITER", 4.15) == (False, None)
    assert f.update("GUIDED", "LOITER", 4.8) == (False, None)
    assert f.update("GUIDED", "GUIDED", 5.0) == (False, "LOITER")
    # a genuine change: confirmed by its 2nd heartbeat, as before
    assert f.update("GUIDED", "LOITER", 6.0) == (False, None)
    assert f.update("GUIDED", "LOITER", 7.0) == (True, None)


def test_that_the_first_landed_state_needs_confirming_when_asked():
    f = ModeFilter(0.5, confirm_first=True)
    assert f.update(None, 2, 0.0) == (False, None)
    assert f.update(None, 2, 1.0) == (True, None)
    g = ModeFilter(0.5)
    assert g.update(None, 2, 0.0) == (True, None)
