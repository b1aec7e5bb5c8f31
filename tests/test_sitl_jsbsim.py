"""The JSBSim SITL over real UDP on 127.0.0.1 with a real pymavlink client.

Tolerances were measured on the orbit_trainer model (see sitl/jsbsim/README.md): a steady
GUIDED bank gives a turn rate 2-3 % below ``g tan(phi) / v`` (the rudder's side force), so the
checks allow 6 %.
"""
from __future__ import annotations

import math
import os
import random
import socket
import time

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from companion.scenario import parse_scenario  # noqa: E402
from sitl.jsbsim import cli  # noqa: E402
from sitl.jsbsim.server import SitlServer, WindSpec  # noqa: E402
from sitl.ports import free_port_block  # noqa: E402

M = mavutil.mavlink
G = 9.80665
SPEEDUP = 15.0


def _free_base(n: int) -> int:
    """A base port whose n endpoints (base + 10 i) are free now."""
    return free_port_block(n)


def _scenario(n: int = 3, wind: dict | None = None):
    uavs = [{"id": i + 1, "x_m": 400.0 * i, "y_m": -300.0 * i, "theta_deg": 30.0 * i} for i in range(n)]
    data = {"name": "sitl-test", "circle": {"center_m": [100.0, -50.0], "radius_m": 300.0},
            "airframe": {"v_c_mps": 17.0, "v_min_mps": 13.0, "v_max_mps": 22.0, "omega_max_radps": 0.25,
                         "r_uav_m": 1.5},
            "uavs": uavs}
    if wind:
        data["wind"] = wind
    return parse_scenario(data, "sitl-test")


class Client:
    """A pymavlink link to one aircraft (udpout), filtering the aircraft's own messages."""

    def __init__(self, port: int, sysid: int, source_system: int = 255, source_component: int = 190):
        self.sysid = sysid
        self.c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=source_system,
                                            source_component=source_component)
        self.hello()

    def hello(self):
        self.c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def recv(self, mtype, timeout=5.0, cond=None):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.c.recv_match(type=mtype, blocking=True, timeout=0.2)
            if m is None:
                continue
            if cond is None or cond(m):
                return m
        return None

    def drain(self):
        while self.c.recv_match(blocking=False) is not None:
            pass

    def command_long(self, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        self.drain()
        self.c.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
        ack = self.recv("COMMAND_ACK", cond=lambda m: m.command == cmd)
        return None if ack is None else ack.result

    def command_int(self, cmd, frame=0, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0):
        self.drain()
        self.c.mav.command_int_send(self.sysid, 1, frame, cmd, 0, 0, p1, p2, p3, p4, x, y, z)
        ack = self.recv("COMMAND_ACK", cond=lambda m: m.command == cmd)
        return None if ack is None else ack.result

    def set_mode(self, mode: int):
        return self.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def roll(self, roll_rad):
        q = [math.cos(roll_rad / 2), math.sin(roll_rad / 2), 0.0, 0.0]
        self.c.mav.set_attitude_target_send(0, self.sysid, 1, 198, q, 0, 0, 0, 0)

    def close(self):
        self.c.close()


def stream_roll(server, client, roll_rad, sim_s):
    """Stream a roll target at about 40 Hz wall until ``sim_s`` more sim seconds have passed."""
    end = server.t_s + sim_s
    while server.t_s < end:
        client.roll(roll_rad)
        time.sleep(0.025)


def sample(server, uav_id, sim_s, every_s=0.25):
    out = []
    end = server.t_s + sim_s
    while server.t_s < end:
        out.append(server.truth(uav_id))
        server.wait_until(server.t_s + every_s, timeout_s=5)
    return out


@pytest.fixture(scope="module")
def sitl(tmp_path_factory):
    out = tmp_path_factory.mktemp("sitl")
    base = _free_base(4)
    srv = SitlServer(_scenario(4), speedup=SPEEDUP, base_port=base, out_dir=out, sample_s=0.5)
    srv.start()
    yield srv
    srv.stop()


# ---------------------------------------------------------------------------- telemetry


def test_that_heartbeat_and_telemetry_arrive_with_the_right_types_and_rates(sitl):
    c = Client(sitl.port_of(1), 1)
    try:
        hb = c.recv("HEARTBEAT", cond=lambda m: m.get_srcSystem() == 1)
        assert hb is not None
        assert hb.type == M.MAV_TYPE_FIXED_WING and hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.custom_mode == 12 and hb.get_srcComponent() == 1
        seen: dict[str, list[int]] = {}
        end = time.monotonic() + 10.0 / SPEEDUP + 1.0
        while time.monotonic() < end:
            m = c.c.recv_match(blocking=True, timeout=0.2)
            if m is None or m.get_srcSystem() != 1:
                continue
            t = m.get_type()
            stamp = getattr(m, "time_boot_ms", None)
            if stamp is None and hasattr(m, "time_usec"):
                stamp = m.time_usec // 1000
            seen.setdefault(t, []).append(stamp if stamp is not None else -1)
        for t in ("HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "SYS_STATUS", "SYSTEM_TIME",
                  "GPS_RAW_INT"):
            assert t in seen, f"no {t}"

        def rate(t):
            s = [x for x in seen[t] if x >= 0]
            return (len(s) - 1) / ((s[-1] - s[0]) / 1000.0)

        assert 0.7 < rate("GLOBAL_POSITION_INT") < 1.3          # ArduPlane 4.7's 1 Hz unasked (MAV1_POSITION)
        assert 0.7 < rate("ATTITUDE") < 1.3
        span_s = (seen["GLOBAL_POSITION_INT"][-1] - seen["GLOBAL_POSITION_INT"][0]) / 1000.0
        assert abs(len(seen["HEARTBEAT"]) - span_s) <= 3           # 1 Hz of sim time
        assert 0.7 < rate("SYSTEM_TIME") < 1.3
        gp = c.recv("GLOBAL_POSITION_INT")
        tr = sitl.truth(1)
        assert abs(gp.relative_alt / 1000.0 - 100.0) < 5.0
        assert abs(math.hypot(gp.vx, gp.vy) / 100.0 - tr.v_mps) < 2.0
        assert abs(gp.time_boot_ms / 1000.0 - sitl.t_s) < 3.0
        gps = c.recv("GPS_RAW_INT")
        assert gps.fix_type == 3 and gps.satellites_visible >= 10
        vfr = c.recv("VFR_HUD")
        assert 13.0 < vfr.airspeed < 21.0
        sy = c.recv("SYS_STATUS")
        assert sy.voltage_battery > 12000 and 0 < sy.battery_remaining <= 100

        # SET_MESSAGE_INTERVAL: ATTITUDE at 10 Hz of sim time
        assert c.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 100000) == M.MAV_RESULT_ACCEPTED
        c.drain()
        stamps = []
        end = time.monotonic() + 6.0 / SPEEDUP + 0.5
        while time.monotonic() < end:
            m = c.recv("ATTITUDE", timeout=1)
            if m is not None:
                stamps.append(m.time_boot_ms)
        r = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1000.0)
        assert 8.0 < r < 12.0
        # REQUEST_MESSAGE: HOME_POSITION at the origin
        c.drain()
        assert c.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION) == M.MAV_RESULT_ACCEPTED
        home = c.recv("HOME_POSITION")
        assert home is not None and abs(home.latitude / 1e7 - sitl.scenario.origin.lat_deg) < 1e-6
    finally:
        c.close()


# ---------------------------------------------------------------------------- guided


def test_that_guided_roll_gives_the_expected_turn_rate_and_radius_then_falls_back_to_loiter(sitl):
    c = Client(sitl.port_of(2), 2, source_system=2, source_component=191)
    try:
        assert c.set_mode(15) == M.MAV_RESULT_ACCEPTED
        phi = math.radians(30)
        stream_roll(sitl, c, phi, 8.0)            # settle into the turn
        start = sitl.t_s
        pts = []
        end = sitl.t_s + 20.0
        while sitl.t_s < end:
            c.roll(phi)
            pts.append(sitl.truth(2))
            time.sleep(0.025)
        assert all(p.guided_overridden for p in pts)
        v = sum(p.v_mps for p in pts) / len(pts)
        omega = -sum(p.omega_radps for p in pts) / len(pts)     # right turn: clockwise
        expected = G * math.tan(phi) / v
        assert omega == pytest.approx(expected, rel=0.06)
        # radius from the points' spread about their centroid (over > 1 full turn)
        cx = sum(p.x_m for p in pts) / len(pts)
        cy = sum(p.y_m for p in pts) / len(pts)
        r = sum(math.hypot(p.x_m - cx, p.y_m - cy) for p in pts) / len(pts)
        assert r == pytest.approx(v * v / (G * math.tan(phi)), rel=0.08)
        assert abs(math.degrees(pts[-1].roll_rad) - 30.0) < 3.0
        assert sitl.t_s - start >= 19.0
        # stop streaming: after 3 s it loiters the guided point (where GUIDED was entered)
        sitl.wait_until(sitl.t_s + 5.0)
        tr = sitl.truth(2)
        assert not tr.guided_overridden and tr.mode == "GUIDED"
        tgt = sitl.vehicle(2).ap.loiter
        track = sample(sitl, 2, 60.0, 1.0)
        d = [math.hypot(p.e_m - tgt.e_m, p.n_m - tgt.n_m) for p in track[-20:]]
        assert max(d) < tgt.radius_m * 1.3 and min(d) > tgt.radius_m * 0.7
    finally:
        c.close()


def test_that_a_low_roll_limit_parameter_clamps_the_bank(sitl):
    c = Client(sitl.port_of(3), 3)
    try:
        c.c.mav.param_request_read_send(3, 1, b"ROLL_LIMIT_DEG", -1)
        pv = c.recv("PARAM_VALUE", cond=lambda m: m.param_id == "ROLL_LIMIT_DEG")
        assert pv is not None and pv.param_value == pytest.approx(45.0)
        c.c.mav.param_set_send(3, 1, b"ROLL_LIMIT_DEG", 15.0, M.MAV_PARAM_TYPE_REAL32)
        pv = c.recv("PARAM_VALUE", cond=lambda m: m.param_id == "ROLL_LIMIT_DEG")
        assert pv is not None and pv.param_value == pytest.approx(15.0)
        c.c.mav.param_set_send(3, 1, b"ROLL_LIMIT_DEG", float("nan"), M.MAV_PARAM_TYPE_REAL32)
        c.c.mav.param_request_list_send(3, 1)
        names = set()
        end = time.monotonic() + 3
        while time.monotonic() < end and len(names) < 12:
            m = c.recv("PARAM_VALUE", timeout=1)
            if m is not None:
                names.add(m.param_id)
        for n in ("MAV_SYSID", "AIRSPEED_MIN", "AIRSPEED_MAX", "AIRSPEED_CRUISE", "WP_LOITER_RAD",
                  "THR_FAILSAFE", "FS_LONG_ACTN", "FENCE_ENABLE", "BATT_CAPACITY"):
            assert n in names or len(names) >= 12
        assert sitl.vehicle(3).ap.params["ROLL_LIMIT_DEG"] == 15.0      # NaN refused
        assert c.set_mode(15) == M.MAV_RESULT_ACCEPTED
        stream_roll(sitl, c, math.radians(40), 8.0)
        assert abs(math.degrees(sitl.truth(3).roll_rad)) < 18.0
        assert abs(math.degrees(sitl.truth(3).roll_rad)) > 12.0
    finally:
        c.close()


def test_that_guided_commands_are_refused_outside_guided(sitl):
    c = Client(sitl.port_of(4), 4)
    try:
        assert c.set_mode(12) == M.MAV_RESULT_ACCEPTED
        assert c.command_int(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 20.0) == M.MAV_RESULT_FAILED
        assert c.command_int(M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 6, z=120.0) == M.MAV_RESULT_FAILED
        lat, lon = int(47.4 * 1e7), int(8.55 * 1e7)
        assert c.command_int(M.MAV_CMD_DO_REPOSITION, 6, -1, 0, 0, 0, lat, lon, 100.0) == M.MAV_RESULT_FAILED
        assert c.command_long(31999) == M.MAV_RESULT_UNSUPPORTED
        assert c.command_long(M.MAV_CMD_DO_SET_MODE, 1, 99) == M.MAV_RESULT_FAILED      # as ArduPlane 4.7
        stream_roll(sitl, c, math.radians(-40), 3.0)
        assert not sitl.truth(4).guided_overridden and sitl.truth(4).mode == "LOITER"
    finally:
        c.close()


def test_that_speed_and_altitude_changes_are_followed(sitl):
    c = Client(sitl.port_of(4), 4)
    try:
        assert c.set_mode(15) == M.MAV_RESULT_ACCEPTED
        assert c.command_int(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 40.0) == M.MAV_RESULT_FAILED  # as ArduPlane 4.7
        assert c.command_int(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 1, 20.0) == M.MAV_RESULT_DENIED
        assert c.command_int(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, float("nan")) == M.MAV_RESULT_DENIED
        assert c.command_int(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 21.0) == M.MAV_RESULT_ACCEPTED
        assert c.command_int(M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 6, z=0.0) == M.MAV_RESULT_DENIED
        assert c.command_int(M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 6, z=125.0) == M.MAV_RESULT_ACCEPTED
        stream_roll(sitl, c, 0.0, 40.0)
        tr = sitl.truth(4)
        assert tr.airspeed_mps == pytest.approx(21.0, abs=1.0)
        assert tr.alt_rel_m == pytest.approx(125.0, abs=3.0)
        # reposition: loiter a point 300 m east, counter-clockwise, radius 80
        e, n = tr.e_m + 300.0, tr.n_m
        from companion.geo import geodetic_from_enu
        lat, lon, _ = geodetic_from_enu(e, n, 0, sitl.scenario.origin)
        res = c.command_int(M.MAV_CMD_DO_REPOSITION, 6, -1, 0, 80.0, 1.0, int(lat * 1e7), int(lon * 1e7), 110.0)
        assert res == M.MAV_RESULT_ACCEPTED
        track = sample(sitl, 4, 70.0, 1.0)
        d = [math.hypot(p.e_m - e, p.n_m - n) for p in track[-15:]]
        assert 60.0 < min(d) and max(d) < 100.0
        assert all(p.omega_radps > 0 for p in track[-15:])        # counter-clockwise
        assert track[-1].alt_rel_m == pytest.approx(110.0, abs=4.0)
    finally:
        c.close()


def test_that_companion_state_and_truth_csv_are_recorded(sitl):
    c = Client(sitl.port_of(1), 1, source_system=1, source_component=191)
    try:
        c.c.mav.named_value_int_send(0, b"ORB_ST", 3)
        sitl.wait_until(sitl.t_s + 2.0)
        assert sitl.truth(1).companion_state == "FINAL_APPROACH"
        c.c.mav.named_value_int_send(0, b"ORB_ST", 99)            # out of range: ignored
        sitl.wait_until(sitl.t_s + 2.0)
        assert sitl.truth(1).companion_state == "FINAL_APPROACH"
    finally:
        c.close()
    sitl.wait_until(sitl.t_s + 3.0)
    time.sleep(0.6)                      # the file is flushed every 0.5 s of wall time
    sitl.wait_until(sitl.t_s + 1.0)
    lines = (sitl.out_dir / "truth.csv").read_text().splitlines()
    assert lines[0] == "t,id,x,y,theta,v,omega,state"
    rows = [ln.split(",") for ln in lines[1:]]
    assert {r[1] for r in rows} == {"1", "2", "3", "4"}
    assert any(r[7] == "FINAL_APPROACH" for r in rows if r[1] == "1")
    r0 = [r for r in rows if r[1] == "1"][0]
    # x, y are about the circle centre (100, -50): UAV 1 starts at the origin
    assert float(r0[2]) == pytest.approx(-100.0, abs=10.0) and float(r0[3]) == pytest.approx(50.0, abs=10.0)


def test_that_garbage_and_malformed_messages_leave_every_aircraft_serving(sitl):
    rng = random.Random(5)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    bad = mavutil.mavlink.MAVLink(None, srcSystem=250, srcComponent=1)
    ports = [sitl.port_of(i) for i in (1, 2, 3, 4)]
    good = bad.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 12, 0, 0, 0, 0, 0).pack(bad)
    for port in ports:
        for _ in range(60):
            s.sendto(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))), ("127.0.0.1", port))
        s.sendto(b"\xfd" * 60000, ("127.0.0.1", port))                 # oversized, all start bytes
        s.sendto(good[:7], ("127.0.0.1", port))                        # truncated
        corrupt = bytearray(good)
        corrupt[-1] ^= 0xFF
        s.sendto(bytes(corrupt), ("127.0.0.1", port))                  # bad CRC
        nan = bad.command_long_encode(0, 0, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, float("nan"), float("inf"),
                                      0, 0, 0, 0, 0).pack(bad)
        s.sendto(nan, ("127.0.0.1", port))
        nanq = bad.set_attitude_target_encode(0, 1, 1, 198, [float("nan")] * 4, 0, 0, 0, 0).pack(bad)
        s.sendto(nanq, ("127.0.0.1", port))
    s.close()
    t0 = sitl.t_s
    assert sitl.wait_until(t0 + 3.0, timeout_s=10)
    for i, port in zip((1, 2, 3, 4), ports):
        c = Client(port, i)
        try:
            hb = c.recv("HEARTBEAT", timeout=5, cond=lambda m, i=i: m.get_srcSystem() == i)
            assert hb is not None, f"UAV {i} stopped serving"
            assert c.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, float("nan"), 1000) == M.MAV_RESULT_DENIED
            assert sitl.truth(i).healthy
        finally:
            c.close()


# ---------------------------------------------------------------------------- wind, start params, cli


def test_that_a_steady_wind_drifts_a_fixed_bank_circle_downwind_and_start_params_apply():
    base = _free_base(2)
    wind = WindSpec(speed_mps=5.0, from_deg=0.0)           # from the North: the air moves South
    srv = SitlServer(_scenario(2), speedup=20.0, base_port=base, wind=wind, mode="GUIDED",
                     params_by_id={2: {"SYSID_THISMAV": 7, "WP_LOITER_RAD": -90}})
    with srv:
        c7 = Client(base + 10, 7)
        hb = c7.recv("HEARTBEAT", cond=lambda m: m.get_srcSystem() == 7)
        assert hb is not None and hb.custom_mode == 15
        assert srv.vehicle(2).ap.params["WP_LOITER_RAD"] == -90
        c7.close()
        c = Client(base, 1)
        phi = math.radians(25)
        stream_roll(srv, c, phi, 5.0)
        pts = []
        end = srv.t_s + 60.0
        while srv.t_s < end:
            c.roll(phi)
            pts.append(srv.truth(1))
            time.sleep(0.02)
        c.close()
    # ground track drifts with the wind: mean ground velocity over the run ~ the wind vector
    dt = pts[-1].t_s - pts[0].t_s
    drift_e = (pts[-1].e_m - pts[0].e_m) / dt
    drift_n = (pts[-1].n_m - pts[0].n_m) / dt
    # the end points are not at the same phase of the turn: allow a circle diameter of error
    v = sum(p.airspeed_mps for p in pts) / len(pts)
    diam = 2 * v * v / (G * math.tan(phi))
    assert drift_n == pytest.approx(-5.0, abs=diam / dt + 0.5)
    assert abs(drift_e) < diam / dt + 0.5
    # airspeed held while ground speed varies by about +-wind
    vg = [p.v_mps for p in pts]
    assert max(vg) - min(vg) > 7.0


def test_that_cli_bad_input_exits_2(tmp_path, capsys):
    parser = __import__("argparse").ArgumentParser()
    cli.add_arguments(parser)
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\ncircle: {radius_m: -1}\n")
    assert cli.run(parser.parse_args([str(bad)])) == 2
    err = capsys.readouterr().err
    assert "airframe" in err and err.count("\n") == 1
    assert cli.run(parser.parse_args(["--param", "NOPE=1"])) == 2
    with pytest.raises(SystemExit) as e:    # refused while parsing: exit 2, the flag named
        parser.parse_args(["--turbulence", "9"])
    assert e.value.code == 2 and "--turbulence" in capsys.readouterr().err
    base = _free_base(3)
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", base + 10))
    try:
        assert cli.run(parser.parse_args(["--base-port", str(base), "--duration-s", "1"])) == 2
        err = capsys.readouterr().err
        assert "--base-port" in err and err.count("\n") == 1
    finally:
        blocker.close()


def test_that_cli_runs_for_a_duration_and_writes_truth(tmp_path):
    parser = __import__("argparse").ArgumentParser()
    cli.add_arguments(parser)
    base = _free_base(3)
    args = parser.parse_args(["--base-port", str(base), "--duration-s", "5", "--speedup", "0",
                              "--out-dir", str(tmp_path), "--wind-mps", "3", "--turbulence", "2", "--seed", "4"])
    assert cli.run(args) == 0
    rows = (tmp_path / "truth.csv").read_text().splitlines()
    n = len(__import__("companion.scenario", fromlist=["load_scenario"]).load_scenario(None).uavs)
    assert len(rows) == 1 + n * 11          # t = 0, 0.5, ... 5.0 for each of the bundled scenario's UAVs
    assert rows[1].startswith("0.000,1,3000.000,1600.000,")


def test_that_processes_split_the_swarm_keep_the_ports_and_merge_the_truth(tmp_path):
    """`orbit sitl --processes 2`: two children, each serving its block on the ports of the
    one-process layout; one truth.csv with every aircraft."""
    import subprocess
    import sys as _sys
    from companion.scenario import load_scenario
    n = len(load_scenario(None).uavs)
    base = _free_base(n)
    r = subprocess.run([_sys.executable, "-m", "sitl.jsbsim.cli", "--processes", "2", "--speedup", "0",
                        "--duration-s", "5", "--base-port", str(base), "--out-dir", str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    endpoints = sorted(int(line.split()[2].rsplit(":", 1)[1]) for line in r.stdout.splitlines()
                       if line.strip() and line.split()[0].isdigit() and "127.0.0.1:" in line)
    assert endpoints == [base + 10 * i for i in range(n)]
    rows = (tmp_path / "truth.csv").read_text().splitlines()
    assert rows[0] == "t,id,x,y,theta,v,omega,state"
    assert len(rows) == 1 + n * 11
    assert sorted(int(x.split(",")[1]) for x in rows[1:] if x.startswith("0.000,")) == list(range(1, n + 1))
