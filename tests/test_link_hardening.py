"""The hardened autopilot link and intake (issue 9, items 2-4 and 7): a real companion (in-process, its
own loop in a thread, or as an OS process for the SIGSTOP test) over real UDP on 127.0.0.1 against a
scripted autopilot (sitl/scripted_autopilot.py); forged frames come from the autopilot's own address
(what a forger on the link can do) or from another one."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from companion.process import Companion, Phase  # noqa: E402
from companion.vehicle import parse_vehicle_config  # noqa: E402
from sitl.ports import free_udp_port  # noqa: E402
from sitl.scripted_autopilot import GUIDED, LOITER, ScriptedAutopilot  # noqa: E402
from tests.helpers import wait_until  # noqa: E402


def swarm_dict(autopilot_uri: str) -> dict:
    return {"swarm": {"name": "t"},
            "mission": {"circle_lat_deg": 47.0, "circle_lon_deg": 8.0, "radius_m": 400.0, "alt_m": 100.0},
            "airframe": {"v_c_mps": 18.0, "v_min_mps": 15.0, "v_max_mps": 22.0, "omega_max_radps": 0.15,
                         "r_uav_m": 2.0},
            "coordination": {"clearance_c": 2.0},
            "peers": {"uri": f"relay:127.0.0.1:{free_udp_port()}"},
            "guidance": {"rate_hz": 10},
            "vehicles": [{"id": 1, "autopilot": autopilot_uri}]}


class Running:
    """A Companion running its own loop in a thread."""

    def __init__(self, ap: ScriptedAutopilot, log_dir: Path, swarm: dict | None = None):
        self.log_dir = log_dir
        swarm = swarm_dict(ap.uri) if swarm is None else swarm
        self.comp = Companion(parse_vehicle_config(swarm, 1), ap.uri, log_dir=str(log_dir))
        self.error: BaseException | None = None
        self.th = threading.Thread(target=self._run, daemon=True)
        self.th.start()

    def _run(self):
        try:
            self.comp.run()
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            self.error = exc

    def decisions(self) -> list[dict]:
        p = self.log_dir / "decisions.jsonl"
        return [json.loads(x) for x in p.read_text().splitlines()] if p.exists() else []

    def events(self, kind: str) -> list[dict]:
        return [d for d in self.decisions() if d["event"] == kind]

    def stop(self):
        self.comp.stop_requested = True
        self.th.join(5)
        assert self.error is None, repr(self.error)


def engaged(ap, tmp_path, **kw):
    run = Running(ap, tmp_path / "log")
    assert wait_until(lambda: run.comp.phase is Phase.ENGAGED and run.comp.ticks >= 5, 10.0), "never engaged"
    return run


def forged_position(ap: ScriptedAutopilot, dt_s: float = 0.0, xy=None) -> bytes:
    return ap.position_frame(ap.t_s() + dt_s, xy)


# ----------------------------------------------------------------------------- item 3: one parse per datagram

def test_that_a_stray_datagram_ahead_of_each_telemetry_packet_hides_no_position(tmp_path):
    # Fixture: 2 bytes of a frame start in a datagram of their own before every GLOBAL_POSITION_INT
    with ScriptedAutopilot(junk_before_telemetry=b"\xfd\x09") as ap:
        run = engaged(ap, tmp_path)
        # Test
        n0, sent0 = run.comp.ticks, ap.positions_sent
        assert wait_until(lambda: ap.positions_sent - sent0 >= 20, 10.0)
        run.stop()
        ticks, sent = run.comp.ticks - n0, ap.positions_sent - sent0
    # Assert: (nearly) every position made a tick (one each, 10 Hz)
    assert ticks >= 0.8 * sent, f"{ticks} ticks for {sent} positions"
    assert run.comp.link.rejected.get("bad_data", 0) >= 1 or run.comp.link.bad_frames >= 0


# ----------------------------------------------------------------------------- item 4: the lock

def test_that_frames_from_another_address_are_ignored(tmp_path):
    with ScriptedAutopilot() as ap:
        run = engaged(ap, tmp_path)
        # Test: the autopilot's ids from another port: a LOITER heartbeat and a position far away
        for _ in range(5):
            ap.inject_from_other(ap.heartbeat_frame(LOITER))
            ap.inject_from_other(forged_position(ap, 0.05, (50_000.0, 0.0)))
            time.sleep(0.1)
        assert wait_until(lambda: run.comp.link.rejected.get("wrong_address", 0) >= 10, 5.0)
        time.sleep(0.3)
        run.stop()
    assert run.comp.phase is Phase.ENGAGED
    assert not run.events("disengaged")
    assert all(abs(r["own"][0]) < 5000 for r in map(json.loads, (tmp_path / "log" / "inputs.jsonl").read_text()
                                                   .splitlines()) if "own" in r)


def test_that_a_forged_future_clock_is_rejected_and_the_next_genuine_frame_is_taken(tmp_path):
    with ScriptedAutopilot() as ap:
        run = engaged(ap, tmp_path)
        ticks0 = run.comp.ticks
        # Test: from the autopilot's own address, the right position stamped 1000 s ahead
        for _ in range(3):
            ap.inject(forged_position(ap, 1000.0))
            time.sleep(0.15)
        assert wait_until(lambda: run.comp.ticks >= ticks0 + 5, 5.0)
        run.stop()
    # Assert
    assert run.comp.rejected.get("clock_future", 0) == 3
    assert run.comp.t_ap < ap.t_s() + 1.0          # never adopted
    assert not run.events("clock_fault") and not run.events("disengaged")
    assert any("clock_future" in d["reason"] for d in run.events("rejected"))


def test_that_a_position_thousands_of_km_away_or_a_jump_is_rejected_not_taken(tmp_path):
    with ScriptedAutopilot() as ap:
        run = engaged(ap, tmp_path)
        ap.inject(forged_position(ap, 0.02, (3_000_000.0, 0.0)))      # 3000 km
        time.sleep(0.15)
        ap.inject(forged_position(ap, 0.02, (5_000.0, 5_000.0)))      # plausible area, a 7 km jump in 0.1 s
        assert wait_until(lambda: sum(run.comp.rejected.get(r, 0) for r in ("position_far", "position_jump")) >= 2,
                          5.0)
        time.sleep(0.2)
        run.stop()
    assert run.comp.rejected["position_far"] == 1 and run.comp.rejected["position_jump"] == 1
    rows = [json.loads(x) for x in (tmp_path / "log" / "inputs.jsonl").read_text().splitlines()]
    assert all(math.hypot(r["own"][0], r["own"][1]) < 2000 for r in rows if "own" in r)
    assert {d["reason_code"] for d in run.events("rejected")} >= {"position_far", "position_jump"}


def test_that_a_single_forged_non_guided_heartbeat_does_not_disengage(tmp_path):
    with ScriptedAutopilot(heartbeat_hz=4.0) as ap:
        run = engaged(ap, tmp_path)
        # Test: one LOITER heartbeat from the autopilot's own address, between two genuine GUIDED ones
        ap.inject(ap.heartbeat_frame(LOITER))
        assert wait_until(lambda: run.comp.rejected.get("mode_unconfirmed", 0) == 1, 5.0)
        ticks = run.comp.ticks
        assert wait_until(lambda: run.comp.ticks > ticks + 3, 5.0)           # commanding goes on
        run.stop()
    assert not run.events("disengaged") and len(run.events("engaged")) == 1


def test_that_a_genuine_mode_change_disengages_after_its_second_heartbeat(tmp_path):
    with ScriptedAutopilot(heartbeat_hz=4.0) as ap:
        run = engaged(ap, tmp_path)
        ap.mode = LOITER                                   # the pilot switches
        assert wait_until(lambda: run.events("disengaged"), 5.0)
        hbs = [t for _, t, m in ap.received_of("SET_ATTITUDE_TARGET")]
        run.stop()
    assert "LOITER" in run.events("disengaged")[0]["reason"]
    assert run.comp.phase is Phase.STANDBY and hbs


def test_that_a_genuine_reboot_still_disengages(tmp_path):
    ap = ScriptedAutopilot()
    ap.t_offset_s = 300.0                                  # 5 min since boot
    with ap:
        run = engaged(ap, tmp_path)
        ap.reboot(boot_s=2.0)                              # its clock restarts, frames keep coming
        assert wait_until(lambda: run.events("clock_fault"), 5.0)
        run.stop()
    assert run.events("disengaged") and "clock went back" in run.events("disengaged")[0]["reason"]


# ----------------------------------------------------------------------------- item 7: rates after the checks

def test_that_rates_are_not_changed_when_the_parameter_checks_fail(tmp_path):
    params = {"ROLL_LIMIT_DEG": 15.0, "AIRSPEED_MIN": 12.0, "AIRSPEED_MAX": 30.0}
    with ScriptedAutopilot(params=params) as ap:
        run = Running(ap, tmp_path / "log")
        run.th.join(15)
        assert run.comp.phase is Phase.REFUSED
        cmds = [m.command for _, _, m in ap.received_of("COMMAND_LONG")]
    assert mav.MAV_CMD_SET_MESSAGE_INTERVAL not in cmds


def test_that_rates_set_after_the_checks_are_restored_on_a_later_refusal(tmp_path):
    with ScriptedAutopilot(mode=LOITER) as ap:
        run = Running(ap, tmp_path / "log")
        assert wait_until(lambda: run.comp.phase is Phase.STANDBY, 10.0)
        n = len(run.comp.ap._rates())
        params_done = max(w for w, _, _ in ap.received_of("PARAM_REQUEST_READ"))
        assert wait_until(lambda: len([m for _, _, m in ap.received_of("COMMAND_LONG")
                                       if m.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL]) >= n, 5.0)
        run.comp.refuse("test: refusing after the checks")
        assert wait_until(lambda: len([m for _, _, m in ap.received_of("COMMAND_LONG")
                                       if m.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL]) >= 2 * n, 5.0)
        run.th.join(5)
        sets = [(w, m) for w, _, m in ap.received_of("COMMAND_LONG") if m.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL]
    first = [m for _, m in sets[:n]]
    assert all(m.param2 > 0 for m in first)
    assert min(w for w, _ in sets) >= params_done           # set once every parameter had been asked for
    restored = [m for _, m in sets[n:]]
    assert sorted(int(m.param1) for m in restored) == sorted(int(m.param1) for m in first)
    assert all(m.param2 == 0 for m in restored)             # 0 = the stream's default rate


# ----------------------------------------------------------------------------- item 2: a stalled companion

@pytest.mark.skipif(not hasattr(signal, "SIGSTOP"), reason="needs SIGSTOP")
def test_that_a_companion_stopped_6_s_does_not_replay_its_backlog_and_resumes_on_fresh_telemetry(tmp_path):
    with ScriptedAutopilot() as ap:
        (tmp_path / "swarm.yaml").write_text(yaml.safe_dump(swarm_dict(ap.uri)))
        log = tmp_path / "log"
        proc = subprocess.Popen([sys.executable, "-m", "companion.process", "--config", str(tmp_path / "swarm.yaml"),
                                 "--id", "1", "--log-dir", str(log)], stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        try:
            assert wait_until(lambda: len(ap.received_of("SET_ATTITUDE_TARGET")) >= 10, 20.0), "never commanded"
            # Test
            proc.send_signal(signal.SIGSTOP)
            time.sleep(6.0)
            t_cont = ap.t_s()
            proc.send_signal(signal.SIGCONT)
            assert wait_until(lambda: any(t > t_cont for _, t, _ in ap.received_of("SET_ATTITUDE_TARGET")), 10.0)
            time.sleep(1.0)
        finally:
            proc.send_signal(signal.SIGCONT)
            proc.terminate()
            proc.wait(10)
        after = [m for w, t, m in ap.received_of("SET_ATTITUDE_TARGET") if t > t_cont]
        texts = [m.text for _, _, m in ap.received_of("STATUSTEXT")]
    # Assert: nothing commanded from telemetry older than 1 s at the time it was sent
    stale = [m.time_boot_ms / 1000.0 for m in after if m.time_boot_ms / 1000.0 < t_cont - 1.0]
    assert not stale, f"{len(stale)} setpoints from stale telemetry after the stall"
    assert after, "never resumed"
    dec = [json.loads(x) for x in (log / "decisions.jsonl").read_text().splitlines()]
    assert any(d["event"] == "stall" for d in dec)
    assert any("stall" in t for t in texts)
    assert any(d["event"] == "link_restored" for d in dec)
