"""The companion against the real ArduPlane SITL binary (sitl/ardupilot): takeoff, engagement, the
swarm onto the circle, a pilot's mode change, a killed and a stalled companion, and bad binaries.

Needs ``ORBIT_ARDUPLANE`` (the ``arduplane`` SITL binary); without it every flight test is skipped
with the reason. The bad-binary tests always run.
"""
from __future__ import annotations

import json
import math
import os
import signal
import stat
import sys
import time
from pathlib import Path

import pytest
import yaml

from companion.cli import main as orbit_main
from sitl.demo import Swarm
from companion.scenario import parse_scenario

BIN = os.environ.get("ORBIT_ARDUPLANE")
needs_arduplane = pytest.mark.skipif(not BIN or not Path(BIN).is_file(),
                                     reason="ORBIT_ARDUPLANE is unset or not a file (an ArduPlane SITL binary: "
                                            "./waf configure --board sitl && ./waf plane)")
SPEEDUP = 10.0
AIRFRAME = {"v_c_mps": 20.0, "v_min_mps": 16.0, "v_max_mps": 24.0, "omega_max_radps": 0.1, "r_uav_m": 3.0}


def scenario(uavs, t_max_s=500.0, name="ap", wind=None):
    return parse_scenario({"name": name, "circle": {"center_m": [0.0, 0.0], "radius_m": 600.0},
                           "airframe": AIRFRAME, "coordination": {"clearance_c": 2.0, "safety_distance_m": 20.0},
                           "sim": {"t_max_s": t_max_s}, "mission": {"alt_m": 100.0}, "uavs": uavs,
                           **({"wind": wind} if wind else {})}, name)


ONE = [{"id": 1, "x_m": 1300.0, "y_m": 300.0, "theta_deg": 90.0}]


def swarm_of(sc, out, fdm="jsbsim", speedup=SPEEDUP):
    from sitl.ardupilot.swarm import backend_factory
    return Swarm(sc, out, speedup=speedup, backend=backend_factory(BIN, fdm))


def fly_until(swarm, pred, t_max_s, poll_s=0.1):
    """Until ``pred()`` or sim time ``t_max_s``; fails on a dead companion, autopilot or physics."""
    sitl = swarm.sitl
    while sitl.t_s < t_max_s:
        assert sitl.error is None, f"harness: {sitl.error}"
        if pred():
            return True
        time.sleep(poll_s)
    return pred()


def engaged(swarm, uid):
    v = swarm.sitl.vehicle(uid)
    return v.mode == 15 and v.companion_state != ""


def decisions(swarm, uid):
    p = swarm.log_dir(uid) / "decisions.jsonl"
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()] if p.exists() else []


def sent_attitude_targets_ms(swarm, uid):
    """time_boot_ms of every SET_ATTITUDE_TARGET the companion sent (its tlog)."""
    from pymavlink import mavutil
    tl = swarm.log_dir(uid) / "autopilot.tlog"
    m = mavutil.mavlink_connection(str(tl), dialect="ardupilotmega")
    out = []
    while True:
        msg = m.recv_match(type="SET_ATTITUDE_TARGET")
        if msg is None:
            return out
        if msg.get_srcComponent() == 191:
            out.append(msg.time_boot_ms)


# ----------------------------------------------------------------------------- bad binaries (always)

def _orbit(argv, capsys):
    try:
        code = orbit_main(argv)
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err


@pytest.mark.parametrize("cmd", ["demo", "sitl"])
def test_missing_nonexecutable_or_wrong_binary_is_one_line_exit_2(tmp_path, capsys, cmd):
    sc = tmp_path / "s.yaml"
    sc.write_text(yaml.safe_dump({"name": "x", "circle": {"center_m": [0, 0], "radius_m": 600.0}, "airframe": AIRFRAME,
                                  "uavs": ONE}))
    plain = tmp_path / "plain"
    plain.write_text("not a program\n")
    quits = tmp_path / "quits"
    quits.write_text("#!/bin/sh\nexit 0\n")
    quits.chmod(quits.stat().st_mode | stat.S_IXUSR)
    for path, words in ((tmp_path / "nope", "no such file"), (plain, "not an executable"),
                        (quits, "not an ArduPilot SITL binary")):
        code, err = _orbit([cmd, str(sc), "--autopilot", "arduplane", "--arduplane", str(path),
                            *(["--out", str(tmp_path / "o")] if cmd == "demo" else [])], capsys)
        assert code == 2, err
        lines = [x for x in err.splitlines() if x.strip()]
        assert len(lines) == 1 and "--arduplane" in lines[0] and words in lines[0], err
    assert not (tmp_path / "o" / "truth.csv").exists()          # nothing flown


def test_unset_env_var_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("ORBIT_ARDUPLANE", raising=False)
    code, err = _orbit(["demo", "--autopilot", "arduplane", "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "ORBIT_ARDUPLANE" in err and len(err.strip().splitlines()) == 1, err


# ----------------------------------------------------------------------------- flights

@needs_arduplane
@pytest.mark.parametrize("fdm", ["jsbsim", "plane"])
def test_single_aircraft_takeoff_engage_on_circle(tmp_path, fdm):
    sc = scenario(ONE)
    with swarm_of(sc, tmp_path / "out", fdm) as s:
        v = s.sitl.vehicle(1)
        # the harness's handover: armed, loitering at the mission altitude near the start pose
        assert v.armed and v.truth.alt_rel_m == pytest.approx(100.0, abs=15.0)
        assert math.hypot(v.truth.e_m - 1300.0, v.truth.n_m - 300.0) < 1000.0
        assert fly_until(s, lambda: s.states()[1] == "ON_CIRCLE", 400.0), s.states()
        assert v.mode == 15
        # on the circle: within a loiter radius of R_o
        assert fly_until(s, lambda: False, s.sitl.t_s + 20.0) is False
        r = math.hypot(v.truth.x_m, v.truth.y_m)
        assert abs(r - 600.0) < 100.0, r
    ev = [d["event"] for d in decisions(s, 1)]
    assert "engaged" in ev and "refused" not in ev


@needs_arduplane
@pytest.mark.parametrize("fdm", ["jsbsim", "plane"])
def test_scenario_wind_reaches_the_physics_and_the_circle_is_still_joined(tmp_path, fdm):
    sc = scenario(ONE, wind={"speed_mps": 5.0, "from_deg": 270.0, "turbulence": 0})
    with swarm_of(sc, tmp_path / "out", fdm) as s:
        v = s.sitl.vehicle(1)
        assert fly_until(s, lambda: s.states()[1] == "ON_CIRCLE", 400.0), s.states()
        gs = []
        t_end = s.sitl.t_s + 200.0          # > one lap of the circle (2 pi 600 / 20 = 190 s)
        while s.sitl.t_s < t_end:
            assert s.sitl.error is None
            gs.append(v.truth.v_mps)
            time.sleep(0.1)
    # a 5 m/s wind from the West: ground speed up downwind, down upwind (airspeed held by TECS)
    assert max(gs) - min(gs) > 5.0, (min(gs), max(gs))


@needs_arduplane
def test_three_aircraft_with_relay_all_on_circle_no_separation_violation(tmp_path):
    uavs = [{"id": 1, "x_m": 1300.0, "y_m": 300.0, "theta_deg": 90.0},
            {"id": 2, "x_m": -700.0, "y_m": -1100.0, "theta_deg": 180.0},
            {"id": 3, "x_m": -900.0, "y_m": 1000.0, "theta_deg": 0.0}]
    sc = scenario(uavs, name="ap3")
    best = math.inf
    with swarm_of(sc, tmp_path / "out") as s:
        def all_on():
            nonlocal best
            best = min(best, s.min_separation()[0])
            return all(st == "ON_CIRCLE" for st in s.states().values())
        ok = fly_until(s, all_on, 700.0)
        assert ok, s.states()
        assert fly_until(s, lambda: all_on() and False, s.sitl.t_s + 30.0) is False
    assert best >= sc.params.safety_distance_m, best
    rows = (tmp_path / "out" / "truth.csv").read_text().splitlines()
    assert len(rows) > 100


@needs_arduplane
def test_a_monitor_that_dies_during_takeoff_fails_the_takeoff_at_once_and_leaves_no_process(tmp_path, monkeypatch):
    """The takeoff's steps wait on what the monitor thread reads (MAVLink, the physics' truth): with it
    dead they used to wait out the whole boot timeout (240 s) and report a stage. Now the takeoff
    raises the monitor's own error, and nothing is left running."""
    from sitl.ardupilot.swarm_defs import HarnessError
    from sitl.ardupilot.swarm_monitor import MonitorMixin

    def broken(self, p):
        raise RuntimeError("injected: a truth message the monitor cannot take")
    monkeypatch.setattr(MonitorMixin, "_on_phys", broken)
    sw = swarm_of(scenario(ONE), tmp_path / "out")
    with pytest.raises(HarnessError, match="monitor failed: RuntimeError.*injected"):
        sw.__enter__()
    sitl = sw.sitl
    assert sitl.vehicles and all(not v.proc.alive for v in sitl.vehicles)
    assert sitl.physics is not None and sitl.physics.poll() is not None


@needs_arduplane
def test_pilot_selects_loiter_from_a_second_link_companion_disengages(tmp_path):
    with swarm_of(scenario(ONE), tmp_path / "out") as s:
        assert fly_until(s, lambda: engaged(s, 1), 120.0)
        fly_until(s, lambda: False, s.sitl.t_s + 15.0)
        v = s.sitl.vehicle(1)
        t_change_ms = v.gpi.time_boot_ms
        assert s.sitl.set_mode(1, 12)         # LOITER, from the harness's own link (SERIAL0)
        fly_until(s, lambda: False, s.sitl.t_s + 30.0)
        assert v.mode == 12                    # the companion never took it back
        assert s.procs[1].poll() is None       # and is still running, standing by
    ev = [d["event"] for d in decisions(s, 1)]
    assert "disengaged" in ev
    last = max(sent_attitude_targets_ms(s, 1))
    assert last <= t_change_ms + 1500, (last, t_change_ms)   # nothing commanded after the change (+ detection)


@needs_arduplane
def test_killed_companion_aircraft_stays_guided_on_its_own_loiter(tmp_path):
    with swarm_of(scenario(ONE), tmp_path / "out") as s:
        assert fly_until(s, lambda: engaged(s, 1), 120.0)
        fly_until(s, lambda: False, s.sitl.t_s + 20.0)
        v = s.sitl.vehicle(1)
        e0, n0 = v.truth.e_m, v.truth.n_m
        os.kill(s.procs[1].pid, signal.SIGKILL)
        s.procs[1].wait(5)
        far = 0.0
        t_end = s.sitl.t_s + 90.0
        while s.sitl.t_s < t_end:
            assert s.sitl.error is None
            far = max(far, math.hypot(v.truth.e_m - e0, v.truth.n_m - n0))
            assert v.truth.alt_rel_m > 50.0, v.truth     # no crash
            time.sleep(0.1)
        assert v.mode == 15                  # still GUIDED, on ArduPlane's own loiter
        r_l = s.scenario.params.r_l_m
        assert far < 4 * r_l + 100.0, far    # circling near where the companion left it


@needs_arduplane
def test_stalled_companion_sigstop_6s_then_sigcont_recorded(tmp_path):
    """Records what happens (mode, alt, the companion's decisions) without asserting the companion's
    policy after a stall, which is being changed; asserts only that the aircraft stays flying."""
    with swarm_of(scenario(ONE), tmp_path / "out") as s:
        assert fly_until(s, lambda: engaged(s, 1), 120.0)
        fly_until(s, lambda: False, s.sitl.t_s + 15.0)
        v = s.sitl.vehicle(1)
        t0 = s.sitl.t_s
        p = s.procs[1]
        os.kill(p.pid, signal.SIGSTOP)
        try:
            lo = math.inf
            end = time.monotonic() + 6.0
            while time.monotonic() < end:
                lo = min(lo, v.truth.alt_rel_m)
                time.sleep(0.1)
            mode_stalled = v.mode
        finally:
            os.kill(p.pid, signal.SIGCONT)
        t1 = s.sitl.t_s
        fly_until(s, lambda: False, t1 + 30.0)
        record = {"stall_sim_s": round(t1 - t0, 1), "mode_during": mode_stalled, "mode_after": v.mode,
                  "state_after": v.companion_state, "min_alt_during_m": round(lo, 1),
                  "companion_alive": p.poll() is None,
                  "events": [(d.get("t"), d["event"]) for d in decisions(s, 1) if d["event"] != "command_ack"][-8:]}
        (tmp_path / "stall.json").write_text(json.dumps(record))
        sys.stderr.write(f"stalled companion: {record}\n")
        assert lo > 50.0 and v.truth.alt_rel_m > 50.0          # ArduPlane kept flying it


def _procs_of(root: Path) -> list[int]:
    """Processes whose working folder, command line or stdout is under ``root``."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            cwd = os.readlink(d / "cwd")
            cmd = (d / "cmdline").read_bytes().decode(errors="replace")
            stdout = os.readlink(d / "fd" / "1")      # the relay: only its log is ours
        except OSError:
            continue
        if cwd.startswith(str(root)) or str(root) in cmd or stdout.startswith(str(root)):
            out.append(int(d.name))
    return out


@needs_arduplane
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_interrupted_or_killed_demo_leaves_no_process(tmp_path, sig):
    import subprocess
    (tmp_path / "s.yaml").write_text(yaml.safe_dump({"name": "x", "circle": {"center_m": [0, 0], "radius_m": 600.0},
                                                      "airframe": AIRFRAME, "uavs": ONE}))
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "companion.cli", "demo", str(tmp_path / "s.yaml"), "--autopilot",
                          "arduplane", "--arduplane", BIN, "--out", str(out), "--quiet", "--no-plots"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 120
        while not (out / "uav1" / "decisions.jsonl").exists() and time.monotonic() < end and p.poll() is None:
            time.sleep(0.2)
        assert p.poll() is None and _procs_of(tmp_path), "the demo did not get airborne"
        p.send_signal(sig)
        p.wait(30)
        end = time.monotonic() + 15
        while _procs_of(tmp_path) and time.monotonic() < end:
            time.sleep(0.2)
        assert _procs_of(tmp_path) == []          # arduplane, physics, companion, relay: all gone
    finally:
        if p.poll() is None:
            p.kill()
        for pid in _procs_of(tmp_path):
            os.kill(pid, signal.SIGKILL)


@needs_arduplane
def test_orbit_sitl_arduplane_takes_off_prints_endpoints_and_records_truth(tmp_path):
    import subprocess
    (tmp_path / "s.yaml").write_text(yaml.safe_dump({"name": "x", "circle": {"center_m": [0, 0], "radius_m": 600.0},
                                                      "airframe": AIRFRAME, "uavs": ONE, "mission": {"alt_m": 80.0}}))
    r = subprocess.run([sys.executable, "-m", "companion.cli", "sitl", str(tmp_path / "s.yaml"), "--autopilot",
                        "arduplane", "--arduplane", BIN, "--speedup", "10", "--duration-s", "20",
                        "--out-dir", str(tmp_path / "o"), "--param", "WP_LOITER_RAD=150"],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    assert "udpin:127.0.0.1:" in r.stdout and "tcp:127.0.0.1:" in r.stdout
    rows = [line.split(",") for line in (tmp_path / "o" / "truth.csv").read_text().splitlines()[1:]]
    assert rows and float(rows[-1][0]) >= 19.0
    # LOITER at the mission altitude with the --param radius: course rate v / 150 m
    om = sorted(abs(float(x[6])) for x in rows[-10:])
    assert 20.0 / 250.0 < om[len(om) // 2] < 20.0 / 100.0, om


# ----------------------------------------------------------------------------- a parked aircraft

@needs_arduplane
def test_that_the_companion_never_engages_a_disarmed_aircraft_on_the_ground(tmp_path):
    """ArduPlane accepts GUIDED while disarmed on the ground and then ACCEPTS guided commands: the
    companion must refuse, say why, ask for nothing and send no setpoint, even in GUIDED."""
    import subprocess

    from pymavlink import mavutil

    from sitl.demo import swarm_dict
    from sitl.ardupilot.launcher import ArduPlaneProcess, InstanceBlock, InstanceSpec, default_plane_parm, \
        resolve_binary
    from sitl.ports import free_udp_port

    sc = scenario(ONE)
    binary = resolve_binary(BIN)
    block = InstanceBlock(1)
    port = free_udp_port()
    ap = ArduPlaneProcess(binary, InstanceSpec(1, block.base, 1, (47.397742, 8.545594, 488.0, 0.0), tmp_path / "ap",
                                               "plane", [default_plane_parm(binary)], 5.0,
                                               f"udpclient:127.0.0.1:{port}"))
    cfg = tmp_path / "swarm.yaml"
    cfg.write_text(yaml.safe_dump(swarm_dict(sc, {1: f"udpin:127.0.0.1:{port}"}, "relay:127.0.0.1:9")))
    logs = tmp_path / "uav1"
    comp = gcs = None
    try:
        ap.start()
        gcs = mavutil.mavlink_connection(f"tcp:127.0.0.1:{ap.spec.mavlink_tcp_port}", source_system=255,
                                         source_component=190, retries=50)
        gcs.wait_heartbeat(timeout=60)
        comp = subprocess.Popen([sys.executable, "-m", "companion.process", "--config", str(cfg), "--id", "1",
                                 "--engage", "--log-dir", str(logs)], stdout=subprocess.DEVNULL,
                                stderr=subprocess.STDOUT)

        def dec():
            p = logs / "decisions.jsonl"
            return [json.loads(x) for x in p.read_text().splitlines() if x.strip()] if p.exists() else []

        end = time.monotonic() + 60
        while time.monotonic() < end and not any(d["event"] == "engage_refused" for d in dec()):
            time.sleep(0.2)
        # the pilot (or a mistake) selects GUIDED on the parked aircraft: ArduPlane accepts it
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0,
                                  mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15, 0, 0, 0, 0, 0)
        end = time.monotonic() + 30
        in_guided = False
        while time.monotonic() < end and not in_guided:
            m = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            in_guided = m is not None and m.get_srcSystem() == 1 and m.custom_mode == 15
        time.sleep(3.0)
    finally:
        if comp is not None:
            comp.terminate()
            comp.wait(10)
        if gcs is not None:
            gcs.close()
        ap.stop()
        block.release()
    d = dec()
    events = [x["event"] for x in d]
    refused = [x["reason"] for x in d if x["event"] == "engage_refused"]
    assert in_guided, "ArduPlane did not accept GUIDED on the ground (its behaviour changed?)"
    assert refused and any("disarmed" in r or "ON_GROUND" in r for r in refused), refused
    assert "engaged" not in events and "engage_requested" not in events
    from pymavlink import mavutil as mu
    log = mu.mavlink_connection(str(logs / "autopilot.tlog"), dialect="ardupilotmega")
    sent = []
    while True:
        msg = log.recv_match(type=["SET_ATTITUDE_TARGET", "COMMAND_LONG", "COMMAND_INT"])
        if msg is None:
            break
        if msg.get_srcComponent() == 191 and (msg.get_type() == "SET_ATTITUDE_TARGET"
                                              or msg.command in (mu.mavlink.MAV_CMD_DO_SET_MODE,
                                                                 mu.mavlink.MAV_CMD_GUIDED_CHANGE_SPEED,
                                                                 mu.mavlink.MAV_CMD_DO_REPOSITION)):
            sent.append(msg.get_type())
    assert not sent, f"the companion commanded a parked aircraft: {sent[:5]}"


@needs_arduplane
def test_that_preflight_reads_mav_sysid_from_arduplane_4_7_and_passes_the_sysid_check(tmp_path):
    import subprocess

    from sitl.demo import swarm_dict
    from sitl.ardupilot.launcher import ArduPlaneProcess, InstanceBlock, InstanceSpec, default_plane_parm, \
        resolve_binary

    binary = resolve_binary(BIN)
    block = InstanceBlock(1)
    ap = ArduPlaneProcess(binary, InstanceSpec(1, block.base, 1, (47.397742, 8.545594, 488.0, 0.0), tmp_path / "ap",
                                               "plane", [default_plane_parm(binary)], 5.0))
    cfg = tmp_path / "swarm.yaml"
    cfg.write_text(yaml.safe_dump(swarm_dict(scenario(ONE), {1: f"tcp:127.0.0.1:{ap.spec.mavlink_tcp_port}"},
                                             "relay:127.0.0.1:9")))
    try:
        ap.start()
        time.sleep(1.0)
        t0 = time.monotonic()
        r = subprocess.run([sys.executable, "-m", "companion.cli", "preflight", "--swarm", str(cfg), "--listen-s", "0",
                            "--timeout-s", "30"], capture_output=True, text=True, timeout=120,
                           env=dict(os.environ, COLUMNS="200"))
        took = time.monotonic() - t0
    finally:
        ap.stop()
        block.release()
    out = r.stdout
    print(out, f"preflight took {took:.1f} s")
    lines = [line for line in out.splitlines() if "SYSID_UNIQUE" in line]
    assert lines and all("PASS" in line for line in lines), lines
    assert any("MAV_SYSID 1" in line for line in lines), lines      # the 4.7 name, read
    assert not any("parameters not read" in line and "SYSID" in line for line in out.splitlines())
