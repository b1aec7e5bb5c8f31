"""The companion flying JSBSim aircraft over real loopback UDP (SITL thread, relay and companions as
real OS processes). Small fast scenarios and speedup keep each test to seconds or tens of seconds."""
from __future__ import annotations

import json
import math
import os
import socket
import threading
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from sitl.demo import Swarm, fly  # noqa: E402
from companion.peers import orbit_payload  # noqa: E402
from companion.scenario import parse_scenario  # noqa: E402
from sitl.faults import LinkProxy  # noqa: E402
from companion.field.record import read_trajectory, summarize  # noqa: E402

SPEEDUP = 8.0
FAST = {"name": "fast3", "circle": {"center_m": [0, 0], "radius_m": 400.0},
        "airframe": {"v_c_mps": 18.0, "v_min_mps": 15.0, "v_max_mps": 22.0, "omega_max_radps": 0.15, "r_uav_m": 2.0},
        "coordination": {"clearance_c": 2.0, "safety_distance_m": 10.0},
        "sim": {"t_max_s": 600},
        "uavs": [{"id": 1, "x_m": 1000.0, "y_m": 200.0, "theta_deg": 90.0},
                 {"id": 2, "x_m": -300.0, "y_m": 950.0, "theta_deg": 0.0},
                 {"id": 3, "x_m": -400.0, "y_m": -900.0, "theta_deg": 180.0}]}


def scenario(uavs=None, **over):
    d = json.loads(json.dumps(FAST))
    if uavs is not None:
        d["uavs"] = uavs
    d.update(over)
    return parse_scenario(d)


def decisions(d: Path) -> list[dict]:
    p = d / "decisions.jsonl"
    return [json.loads(line) for line in p.read_text().splitlines()] if p.exists() else []


def wait_for(cond, timeout_s: float, what: str):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        v = cond()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def sent_setpoints(tlog: Path, sysid: int) -> list[float]:
    """time_boot_ms (s) of every SET_ATTITUDE_TARGET the companion sent (pymavlink reads our tlog)."""
    log = mavutil.mavlink_connection(str(tlog))
    out = []
    while True:
        m = log.recv_match(type="SET_ATTITUDE_TARGET")
        if m is None:
            break
        if m.get_srcSystem() == sysid and m.get_srcComponent() == 191:
            out.append(m.time_boot_ms / 1000.0)
    return out


def gcs_set_mode(port: int, sysid: int, mode: int) -> None:
    c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    c.mav.command_long_send(sysid, 1, mav.MAV_CMD_DO_SET_MODE, 0, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode,
                            0, 0, 0, 0, 0)
    c.close()


# ----------------------------------------------------------------------------- end to end

def test_that_three_uavs_fly_onto_the_circle_with_their_companions_and_no_pair_too_close(tmp_path):
    sc = scenario()
    with Swarm(sc, tmp_path, speedup=SPEEDUP) as s:
        res = fly(s, 400.0, 40.0)
        assert not res["dead"], [(s.log_dir(u) / "stderr.log").read_text() for u in res["dead"]]
        # hostile traffic on the peer radio and on the autopilot link, while they fly
        hostile = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        hostile.sendto(b"\xfd\x09garbage", ("127.0.0.1", s.radio_port))
        spoof = mav.MAVLink(None, srcSystem=99, srcComponent=191)
        data = orbit_payload(seq=1, mode=4, x_m=0.0, y_m=400.0, theta_rad=0.0, anchor_x_m=0.0, anchor_y_m=400.0,
                             slot_rad=1.0, v_mps=18.0)
        hostile.sendto(spoof.debug_float_array_encode(0, b"ORBIT", 1, data).pack(spoof), ("127.0.0.1", s.radio_port))
        wrongc = mav.MAVLink(None, srcSystem=3, srcComponent=1)
        hostile.sendto(wrongc.debug_float_array_encode(0, b"ORBIT", 1, data).pack(wrongc), ("127.0.0.1", s.radio_port))
        for addr in list(s.sitl.vehicle(1).face.remotes):   # the companion's own autopilot socket
            hostile.sendto(b"\xfd\xff\x00\x00" + os.urandom(300), addr)
            fake = mav.MAVLink(None, srcSystem=7, srcComponent=1)
            hostile.sendto(fake.heartbeat_encode(1, 3, 0, 12, 4).pack(fake), addr)  # another plane, LOITER
        hostile.close()
        t_hostile = s.sitl.t_s
        s.sitl.wait_until(t_hostile + 5.0, 30)
        # a silent peer: stop companion 3, the others must drop it after the timeout
        s.stop_companion(3)
        t_stop = s.sitl.t_s
        s.sitl.wait_until(t_stop + 4.0, 30)
        assert all(p.poll() is None for u, p in s.procs.items() if u != 3), "a companion died"
    t_last3 = max(json.loads(x)["t"] for x in (tmp_path / "uav3" / "inputs.jsonl").read_text().splitlines()
                  if '"own"' in x)
    rows = read_trajectory(tmp_path / "truth.csv")
    rows = [r for r in rows if r[0] <= res["t_end_s"]]
    summ = summarize(rows, sc.params)
    run = summ["run"]
    print("e2e:", {k: run[k] for k in ("t_all_on_circle_s", "min_separation_m", "radius_error_max_m",
                                       "radius_error_rms_m", "min_gap_on_circle_m")})
    assert run["converged"], run
    assert run["min_separation_m"] >= sc.params.safety_distance_m
    assert res["min_sep_m"] >= sc.params.safety_distance_m
    assert run["samples_below_safety_distance"] == 0
    assert run["radius_error_rms_m"] < 15.0
    for uid in (1, 2):
        dec = decisions(tmp_path / f"uav{uid}")
        stats = [d for d in dec if d["event"] == "stats"][-1]
        rej = stats["peer_rejections"]
        assert rej.get("garbage", 0) >= 1 and rej.get("not_in_swarm", 0) >= 1 and rej.get("wrong_component", 0) >= 1
        assert not any(d["event"] == "peer_joined" and d.get("peer") == 99 for d in dec)
        assert stats["bad_frames"] >= 1 or uid != 1
        # the fake heartbeat of sysid 7 (LOITER) did not disengage us
        assert not any(d["event"] == "disengaged" for d in dec)
        drops = [d for d in dec if d["event"] == "peer_dropped" and d.get("peer") == 3]
        assert drops, f"uav{uid} did not drop silent peer 3"
        # measured from companion 3's last tick (its last broadcast), not from when the stop returned:
        # under load the SITL runs on while stop_companion() waits on the wall clock
        assert t_last3 < drops[-1]["t"] <= t_last3 + 1.5 + 1.0
        inputs = [json.loads(line) for line in (tmp_path / f"uav{uid}" / "inputs.jsonl").read_text().splitlines()]
        ticks = [i for i in inputs if "own" in i]
        assert all(p[0] != 99 for i in ticks for p in i["peers"])
        assert not any(p[0] == 3 for i in ticks if i["t"] > drops[-1]["t"] for p in i["peers"])
        # guidance rate kept: ~10 ticks per autopilot second
        span = ticks[-1]["t"] - ticks[0]["t"]
        assert len(ticks) / span == pytest.approx(10.0, rel=0.1)


# ----------------------------------------------------------------------------- refusals

def fake_autopilot(port_holder: list, mav_type: int, stop: threading.Event, seen: list):
    """A pymavlink 'autopilot' of the wrong type: heartbeats to whoever talks to it."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.05)
    port_holder.append(sock.getsockname()[1])
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    parser = mav.MAVLink(None)
    peer = None
    last = 0.0
    while not stop.is_set():
        try:
            data, peer = sock.recvfrom(4096)
            for m in parser.parse_buffer(data) or []:
                seen.append(m)
        except socket.timeout:
            pass
        if peer and time.monotonic() - last > 0.2:
            last = time.monotonic()
            sock.sendto(enc.heartbeat_encode(mav_type, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4).pack(enc), peer)
    sock.close()


def run_companion(tmp_path, autopilot_uri, engage=True, timeout_s=20.0):
    import subprocess
    import sys

    import yaml
    from sitl.demo import swarm_dict
    sc = scenario(uavs=FAST["uavs"][:1])
    (tmp_path / "swarm.yaml").write_text(yaml.safe_dump(swarm_dict(sc, {1: autopilot_uri}, "relay:127.0.0.1:9")))
    cmd = [sys.executable, "-m", "companion.process", "--config", str(tmp_path / "swarm.yaml"), "--id", "1",
           "--log-dir", str(tmp_path / "log"), "--connect-timeout-s", "10"] + (["--engage"] if engage else [])
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)


def test_that_the_companion_refuses_a_quadrotor(tmp_path):
    port, stop, seen = [], threading.Event(), []
    th = threading.Thread(target=fake_autopilot, args=(port, mav.MAV_TYPE_QUADROTOR, stop, seen), daemon=True)
    th.start()
    wait_for(lambda: port, 5, "fake autopilot")
    try:
        r = run_companion(tmp_path, f"udpout:127.0.0.1:{port[0]}")
    finally:
        stop.set()
        th.join(2)
    assert r.returncode == 1
    assert "QUADROTOR" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    texts = [m.text for m in seen if m.get_type() == "STATUSTEXT"]
    assert any("refused" in t for t in texts)
    # nothing was ever commanded
    assert not any(m.get_type() in ("SET_ATTITUDE_TARGET", "COMMAND_LONG", "COMMAND_INT") for m in seen)


def test_that_the_companion_refuses_an_autopilot_whose_roll_limit_is_too_low(tmp_path):
    from sitl.jsbsim.server import SitlServer
    from sitl.ports import free_port_block
    sc = scenario(uavs=FAST["uavs"][:1])
    base = free_port_block(1)
    with SitlServer(sc, speedup=SPEEDUP, base_port=base, params={"ROLL_LIMIT_DEG": 15}) as sitl:
        r = run_companion(tmp_path, f"udpout:127.0.0.1:{base}")
        assert sitl.truth(1).mode == "LOITER"      # never switched to GUIDED
    assert r.returncode == 1
    assert "ROLL_LIMIT_DEG 15" in r.stderr
    dec = decisions(tmp_path / "log")
    assert [d["event"] for d in dec].count("refused") == 1
    assert not any(d["event"] in ("engaged", "engage_requested") for d in dec)


# ----------------------------------------------------------------------------- stop commanding

ONE = [{"id": 1, "x_m": 700.0, "y_m": 0.0, "theta_deg": 90.0}]


def test_that_it_stops_commanding_within_1_s_when_the_autopilot_leaves_guided_and_never_fights(tmp_path):
    sc = scenario(uavs=ONE)
    with Swarm(sc, tmp_path, speedup=SPEEDUP) as s:
        wait_for(lambda: any(d["event"] == "engaged" for d in decisions(s.log_dir(1))), 20, "engaged")
        s.sitl.wait_until(s.sitl.t_s + 10.0, 30)
        assert s.sitl.truth(1).guided_overridden
        t_change = s.sitl.t_s
        gcs_set_mode(s.base_port, 1, 12)                       # the pilot selects LOITER
        s.sitl.wait_until(t_change + 15.0, 30)
        tr = s.sitl.truth(1)
        assert tr.mode == "LOITER" and not tr.guided_overridden and tr.healthy
        assert abs(tr.alt_rel_m - sc.mission_alt_m) < 15.0
        assert s.procs[1].poll() is None                     # still running, standing by
    last = max(sent_setpoints(s.log_dir(1) / "autopilot.tlog", 1))
    print(f"mode change at {t_change:.2f} s, last setpoint stamped {last:.2f} s ({last - t_change:+.2f} s)")
    assert t_change - 1.0 < last <= t_change + 1.0
    dec = decisions(s.log_dir(1))
    assert any(d["event"] == "disengaged" and "LOITER" in d["reason"] for d in dec)
    assert [d["event"] for d in dec].count("engage_requested") == 1   # never asked for GUIDED again


def test_that_it_stops_commanding_when_the_autopilot_link_goes_silent_and_the_plane_loiters(tmp_path):
    sc = scenario(uavs=ONE)
    proxy = []

    def via_proxy(s):
        proxy.append(LinkProxy(s.base_port, lambda: s.sitl.t_s))
        return {1: f"udpout:127.0.0.1:{proxy[0].port}"}

    try:
        with Swarm(sc, tmp_path, speedup=SPEEDUP, autopilot_uri_of=via_proxy) as s:
            wait_for(lambda: any(d["event"] == "engaged" for d in decisions(s.log_dir(1))), 20, "engaged")
            s.sitl.wait_until(s.sitl.t_s + 10.0, 30)
            assert s.sitl.truth(1).guided_overridden
            t_cut = s.sitl.t_s
            p_cut = s.sitl.truth(1)
            proxy[0].downlink = False                          # the autopilot falls silent to the companion
            s.sitl.wait_until(t_cut + 20.0, 60)
            tr = s.sitl.truth(1)
            assert tr.mode == "GUIDED" and not tr.guided_overridden and tr.healthy     # its own loiter
            assert math.hypot(tr.x_m - p_cut.x_m, tr.y_m - p_cut.y_m) < 3 * sc.params.r_l_m
            after = [sim for sim, _ in proxy[0].setpoints if sim > t_cut]
            print(f"link cut at {t_cut:.2f} s: last setpoint reached the SITL at "
                  f"{max(after) if after else max(x for x, _ in proxy[0].setpoints):.2f} s")
            late = [sim for sim, _ in proxy[0].setpoints if sim > t_cut + 1.0]
            assert not late, f"setpoints reached the autopilot {late[0] - t_cut:.2f} s after the link went silent"
            wait_for(lambda: any(d["event"] == "link_lost" for d in decisions(s.log_dir(1))), 10, "link_lost")
            proxy[0].downlink = True                           # link back, still GUIDED: it resumes
            t_back = s.sitl.t_s
            s.sitl.wait_until(t_back + 3.0, 30)
            assert s.sitl.truth(1).guided_overridden
            assert any(d["event"] == "link_restored" for d in decisions(s.log_dir(1)))
    finally:
        for p in proxy:
            p.close()


# ----------------------------------------------------------------------------- wind

def test_that_it_holds_the_circle_in_wind(tmp_path):
    sc = scenario(uavs=ONE, wind={"speed_mps": 5.0, "from_deg": 270.0})
    with Swarm(sc, tmp_path, speedup=10.0) as s:
        res = fly(s, 400.0, 120.0)
    assert not res["dead"]
    rows = [r for r in read_trajectory(tmp_path / "truth.csv") if r[0] <= res["t_end_s"]]
    on = [r for r in rows if r[7] == "ON_CIRCLE"]
    assert on, "never reached the circle"
    t_on = on[0][0]
    steady = [math.hypot(r[2], r[3]) - 400.0 for r in on if r[0] > t_on + 30.0]
    assert len(steady) > 100
    rms = math.sqrt(sum(e * e for e in steady) / len(steady))
    worst = max(abs(e) for e in steady)
    print(f"wind 5 m/s: radius error rms {rms:.1f} m, max {worst:.1f} m over {len(steady) / 2:.0f} s")
    assert rms < 10.0 and worst < 25.0


# ----------------------------------------------------------------------------- fault campaign

def test_that_a_fault_campaign_run_scores_a_30_s_link_cut(tmp_path):
    from sitl.faults import Fault, run_one
    r = run_one(2, Fault("link_cut", 30.0, 50.0), str(tmp_path), n=2, speedup=SPEEDUP)
    assert not r.error, r.error
    assert r.converged and r.min_sep_m >= r.safety_distance_m
    assert r.stop_commanding_s is not None and r.stop_commanding_s <= 1.0
    assert r.rejoin_s is not None and r.rejoin_s >= 0.0      # held, then re-joined through a fresh law
    assert r.ok


def test_that_a_cut_too_short_for_the_watchdog_but_past_the_override_re_joins(tmp_path):
    # 4 s of sim at 8x is 0.5 s of wall: no link_lost, but ArduPlane's 3 s override lapsed meanwhile
    from sitl.faults import Fault, run_one
    r = run_one(3, Fault("link_cut", 4.0, 50.0), str(tmp_path), n=2, speedup=SPEEDUP)
    assert not r.error, r.error
    dec = decisions(tmp_path / "uav1")
    assert any(d["event"] == "telemetry_gap" for d in dec), [d["event"] for d in dec if d["event"] != "command_ack"]
    assert r.rejoin_s is not None and r.converged and r.min_sep_m >= r.safety_distance_m


# ----------------------------------------------------------------------------- an under-turning airframe

def _fit_circle(pts):
    import numpy as np
    a = np.array([[2 * x, 2 * y, 1.0] for x, y in pts])
    b = np.array([x * x + y * y for x, y in pts])
    cx, cy, c = np.linalg.lstsq(a, b, rcond=None)[0]
    return math.sqrt(c + cx * cx + cy * cy)


@pytest.mark.parametrize("wind_mps", [0.0, 5.0])
def test_that_an_airframe_turning_75_percent_still_flies_the_planned_circles(tmp_path, wind_mps):
    # the imitation set to turn like ArduPilot's `plane` model (SIM_TURN_EFF 0.75): the law's nominal
    # rate and the learnt bank->turn efficiency keep loiters, arrival and the circle on plan
    sc = scenario(uavs=[{"id": 1, "x_m": 1200.0, "y_m": 0.0, "theta_deg": 150.0}],
                  **({"wind": {"speed_mps": wind_mps, "from_deg": 200.0}} if wind_mps else {}))
    with Swarm(sc, tmp_path, speedup=10.0, sitl_kwargs={"params": {"SIM_TURN_EFF": 0.75}}) as s:
        res = fly(s, 400.0, 60.0)
    assert not res["dead"]
    rows = [r for r in read_trajectory(tmp_path / "truth.csv") if r[0] <= res["t_end_s"]]
    r_l, r_o = sc.params.r_l_m, sc.params.circle.radius_m
    loiter = [r for r in rows if r[7] == "INITIAL_LOITER"]
    assert len(loiter) > 20
    radius = _fit_circle([(r[2], r[3]) for r in loiter if r[0] > loiter[0][0] + 8.0])
    on = [r for r in rows if r[7] == "ON_CIRCLE"]
    assert on, "never reached the circle"
    arrival = math.hypot(on[0][2], on[0][3]) - r_o
    steady = [math.hypot(r[2], r[3]) - r_o for r in on if r[0] > on[0][0] + 30.0]
    rms = math.sqrt(sum(e * e for e in steady) / len(steady))
    print(f"turn efficiency 0.75, wind {wind_mps:g} m/s: loiter {radius:.1f} m for R_l {r_l:.0f} m, "
          f"arrival {arrival:+.1f} m, on circle rms {rms:.2f} m")
    assert abs(radius - r_l) <= 0.10 * r_l
    assert abs(arrival) <= 0.10 * r_l
    assert rms <= 3.0
    # it follows: the watch on the turn flown against the turn commanded never alerted
    assert not [e for e in decisions(tmp_path / "uav1") if e["event"] == "not_following"]


def test_that_an_aircraft_turning_a_quarter_of_the_bank_is_reported_as_not_following(tmp_path):
    # SIM_TURN_EFF 0.25: the learnt efficiency stops at 0.5, so the aircraft turns half of what is
    # commanded. The companion says so (its log, and STATUSTEXT to the ground station) and flies on.
    sc = scenario(uavs=[{"id": 1, "x_m": 1200.0, "y_m": 0.0, "theta_deg": 150.0}])
    with Swarm(sc, tmp_path, speedup=10.0, sitl_kwargs={"params": {"SIM_TURN_EFF": 0.25}}) as s:
        res = fly(s, 90.0, None)
    assert not res["dead"]
    nf = [e for e in decisions(tmp_path / "uav1") if e["event"] == "not_following"]
    assert nf, [e["event"] for e in decisions(tmp_path / "uav1")]
    print("not following:", nf[0]["t"], nf[0]["reason"])
    assert "not following" in nf[0]["reason"] and "GUIDED" in nf[0]["reason"]
    assert not [e for e in decisions(tmp_path / "uav1") if e["event"] == "disengaged"]   # it keeps commanding
    from companion.cli import main as orbit
    assert orbit(["analyze", str(tmp_path / "uav1"), "--out", str(tmp_path / "an"), "--no-plots", "--quiet"]) == 1
    flags = json.loads((tmp_path / "an" / "analysis.json").read_text())["flags"]
    assert any("not-following alert" in f for f in flags), flags
