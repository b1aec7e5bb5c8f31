"""Forged autopilot frames the hardened link must not act on (issue 9, item 4, the remaining gaps):
a forged pair of heartbeats slipped between the genuine 1 Hz ones, clock-rate poisoning before the
telemetry gate has learnt the autopilot's clock rate, and a forged EXTENDED_SYS_STATE. A real
companion (its own loop in a thread) over real UDP on 127.0.0.1 against the scripted autopilot
(sitl/scripted_autopilot.py); the forged frames come from the autopilot's own address and ids (what
a forger on the link can send)."""
from __future__ import annotations

import os
import threading
import time

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from companion.process import Phase  # noqa: E402
from sitl.scripted_autopilot import GUIDED, LOITER, ScriptedAutopilot  # noqa: E402
from tests.helpers import wait_until  # noqa: E402
from tests.test_link_hardening import Running, engaged, forged_position  # noqa: E402

ON_GROUND, IN_AIR = mav.MAV_LANDED_STATE_ON_GROUND, mav.MAV_LANDED_STATE_IN_AIR


def sleep_to_phase(ap: ScriptedAutopilot, period_s: float, phase_s: float) -> None:
    """Until ``phase_s`` after one of the autopilot's periodic sends (it sends at wall0 + k * period)."""
    now = time.monotonic() - ap.wall0
    time.sleep((phase_s - now) % period_s)


class LandedStates:
    """The genuine EXTENDED_SYS_STATE stream at 1 Hz, from the autopilot's address; ``state`` as set."""

    def __init__(self, ap: ScriptedAutopilot, state: int):
        self.ap, self.state = ap, state
        self.enc = mav.MAVLink(None, srcSystem=ap.sysid, srcComponent=1)
        self.sent: list[float] = []           # wall time of every genuine frame
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def frame(self, state: int) -> bytes:
        return self.enc.extended_sys_state_encode(mav.MAV_VTOL_STATE_UNDEFINED, state).pack(self.enc)

    def _run(self):
        while not self._stop.is_set():
            self.ap.inject(self.frame(self.state))
            self.sent.append(time.monotonic())
            self._stop.wait(1.0)

    def after_next(self, delay_s: float) -> None:
        """Return ``delay_s`` after the next genuine frame."""
        n = len(self.sent)
        assert wait_until(lambda: len(self.sent) > n, 3.0)
        time.sleep(max(0.0, self.sent[-1] + delay_s - time.monotonic()))

    def stop(self):
        self._stop.set()
        self._th.join(2)


# ----------------------------------------------------------------------------- (a) a forged heartbeat pair

def test_that_a_forged_pair_of_non_guided_heartbeats_between_genuine_ones_does_not_disengage(tmp_path):
    with ScriptedAutopilot(heartbeat_hz=1.0) as ap:          # ArduPlane's default heartbeat rate
        run = engaged(ap, tmp_path)
        # Test: three times, two LOITER heartbeats 0.65 s apart, both between two genuine GUIDED ones
        for _ in range(3):
            sleep_to_phase(ap, 1.0, 0.15)
            ap.inject(ap.heartbeat_frame(LOITER))
            time.sleep(0.65)
            ap.inject(ap.heartbeat_frame(LOITER))
            time.sleep(0.3)
        assert wait_until(lambda: run.comp.rejected.get("mode_unconfirmed", 0) >= 3, 5.0)
        ticks = run.comp.ticks
        assert wait_until(lambda: run.comp.ticks > ticks + 5, 5.0)           # commanding goes on
        run.stop()
    assert not run.events("disengaged"), run.events("disengaged")
    assert len(run.events("engaged")) == 1
    assert any(d["reason_code"] == "mode_unconfirmed" for d in run.events("rejected"))


def test_that_a_genuine_mode_change_at_1_hz_still_disengages(tmp_path):
    with ScriptedAutopilot(heartbeat_hz=1.0) as ap:
        run = engaged(ap, tmp_path)
        ap.mode = LOITER
        assert wait_until(lambda: run.events("disengaged"), 6.0)
        run.stop()
    assert "LOITER" in run.events("disengaged")[0]["reason"]


# ----------------------------------------------------------------------------- (b) clock-rate poisoning

def test_that_forged_clocks_before_the_rate_is_learnt_neither_reboot_nor_poison_the_rate(tmp_path):
    with ScriptedAutopilot() as ap:                          # its clock runs at 1 x the wall clock
        run = Running(ap, tmp_path / "log")
        assert wait_until(lambda: run.comp.positions_accepted >= 3, 10.0)
        assert not run.comp.ap.gate.ever_rated, "the rate was learnt before the test could forge"
        # Test: within the first 0.5 s, frames 30 s ahead (the rate could be anything up to 100 x yet),
        # then a short forged stream whose clock runs 20 x
        ap.inject(forged_position(ap, 30.0))
        time.sleep(0.05)
        for k in range(3):
            ap.inject(forged_position(ap, 2.0 + 2.0 * k))
            time.sleep(0.05)
        assert wait_until(lambda: run.comp.phase is Phase.ENGAGED and run.comp.ticks >= 10, 10.0), "never engaged"
        rate = run.comp.ap.gate.rate
        t_ap, t_now = run.comp.t_ap, ap.t_s()
        run.stop()
    assert not run.events("clock_fault") and not run.events("telemetry_resync") and not run.events("disengaged")
    assert 0.8 <= rate <= 1.25, f"learnt clock rate {rate}"
    assert t_ap < t_now + 1.0
    assert run.comp.rejected.get("clock_future", 0) >= 1
    assert any(d["reason_code"] == "clock_future" for d in run.events("rejected"))


# ----------------------------------------------------------------------------- (c) forged landed state

def test_that_one_forged_in_air_frame_does_not_engage_an_aircraft_on_the_ground(tmp_path):
    with ScriptedAutopilot(speed_mps=0.0, mode=GUIDED) as ap:   # armed and in GUIDED, parked
        states = LandedStates(ap, ON_GROUND)
        try:
            run = Running(ap, tmp_path / "log")
            assert wait_until(lambda: run.events("engage_refused"), 10.0), "never asked to engage"
            # Test: one IN_AIR frame right after a genuine ON_GROUND one, twice
            for _ in range(2):
                states.after_next(0.1)
                ap.inject(states.frame(IN_AIR))
            states.after_next(0.5)
            run.stop()
        finally:
            states.stop()
    assert not run.events("engaged"), run.events("engaged")
    assert run.comp.phase is Phase.STANDBY
    assert run.comp.rejected.get("landed_unconfirmed", 0) >= 2
    assert any(d["reason_code"] == "landed_unconfirmed" for d in run.events("rejected"))


def test_that_one_forged_on_ground_frame_does_not_refuse_a_guided_selection_in_flight(tmp_path):
    with ScriptedAutopilot(mode=LOITER) as ap:               # flying, the pilot in LOITER
        states = LandedStates(ap, IN_AIR)
        try:
            run = Running(ap, tmp_path / "log")
            assert wait_until(lambda: run.comp.phase is Phase.STANDBY and run.comp.ap.landed_state == IN_AIR, 10.0)
            # Test: an ON_GROUND frame right after a genuine IN_AIR one; the pilot selects GUIDED meanwhile
            states.after_next(0.02)
            ap.inject(states.frame(ON_GROUND))
            ap.mode = GUIDED
            assert wait_until(lambda: run.comp.phase is Phase.ENGAGED, 5.0), "never engaged"
            ticks = run.comp.ticks
            ap.inject(states.frame(ON_GROUND))               # and one while engaged
            assert wait_until(lambda: run.comp.ticks > ticks + 10, 5.0)
            run.stop()
        finally:
            states.stop()
    assert not run.events("engage_refused"), run.events("engage_refused")
    assert not run.events("disengaged")
    assert run.comp.ap.landed_state == IN_AIR
    assert run.comp.rejected.get("landed_unconfirmed", 0) >= 1
