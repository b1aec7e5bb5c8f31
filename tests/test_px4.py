"""PX4 through MAVSDK: the pure parts always; against the real PX4 v1.15 SIH SITL when ``ORBIT_PX4``
points at ``px4-sitl`` (skipped with the reason otherwise).

Real-binary tests share one airborne aircraft (instance 5, sysid 6; ports 14545/14585/18575) and fly,
in order: the lateral-acceleration sign, one companion end to end (OFFBOARD, ON_CIRCLE), the
operator leaving OFFBOARD, a killed companion. Then the 3-UAV swarm: ``orbit demo --autopilot px4`` (via ``sitl.px4.demo``).
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from companion.autopilot.base import Action, AutopilotState, Engagement
from companion.autopilot.px4_setpoints import (CourseReference, is_offboard, lateral_accel_mirrored, path_setpoint,
                                     px4_mode_name)

PX4 = os.environ.get("ORBIT_PX4")
HAVE_PX4 = bool(PX4) and Path(PX4).is_file() and os.access(PX4, os.X_OK)
needs_px4 = pytest.mark.skipif(not HAVE_PX4, reason="ORBIT_PX4 is unset or not the px4-sitl launcher "
                                                    "(../shared/px4/px4-sitl; build: make px4_sitl sihsim_airplane)")
SPEED = 3.0          # PX4_SIM_SPEED_FACTOR
INSTANCE = 5


# ----------------------------------------------------------------------------- pure

def _state(**kw) -> AutopilotState:
    d = dict(t_s=1.0, lat_deg=47.0, lon_deg=8.0, alt_msl_m=550.0, rel_alt_m=50.0, vn_mps=12.0, ve_mps=0.0,
             vd_mps=0.0, heading_rad=math.pi / 2, armed=True, in_air=True, mode="AUTO.LOITER", guided=False, wall_s=0.0)
    d.update(kw)
    return AutopilotState(**d)


def test_path_setpoint_tangent_and_curvature_signs():
    # course North (theta = pi/2): NED tangent (v, 0); a left turn's left normal is West (east < 0)
    pos, vel, acc = path_setpoint(10.0, 20.0, -50.0, math.pi / 2, 12.0, 0.1, mirrored=False)
    assert pos == (10.0, 20.0, -50.0)
    assert vel[0] == pytest.approx(12.0) and vel[1] == pytest.approx(0.0, abs=1e-9)
    assert acc[1] == pytest.approx(-1.2) and acc[0] == pytest.approx(0.0, abs=1e-9)
    _, _, acc_m = path_setpoint(10.0, 20.0, -50.0, math.pi / 2, 12.0, 0.1, mirrored=True)
    assert acc_m[1] == pytest.approx(1.2)
    # course East (theta = 0): tangent (0, v); right turn (omega < 0) -> right normal is South (north < 0)
    _, vel, acc = path_setpoint(0, 0, 0, 0.0, 10.0, -0.2, mirrored=False)
    assert vel[1] == pytest.approx(10.0) and acc[0] == pytest.approx(-2.0)
    # curvature a / |v|^2 = omega / v: PX4 then turns at omega
    assert math.hypot(*acc[:2]) / math.hypot(*vel[:2]) ** 2 == pytest.approx(0.2 / 10.0)


def test_mirror_applies_to_1_15_only():
    assert lateral_accel_mirrored((1, 15, 4)) and lateral_accel_mirrored((1, 14, 0))
    assert not lateral_accel_mirrored((1, 16, 0))


def test_px4_modes():
    assert px4_mode_name(6 << 16) == "OFFBOARD" and is_offboard(6 << 16)
    assert px4_mode_name((4 << 16) | (3 << 24)) == "AUTO.LOITER" and not is_offboard((4 << 16) | (3 << 24))
    assert px4_mode_name((4 << 16) | (2 << 24)) == "AUTO.TAKEOFF"


def test_course_reference_integrates_and_is_bounded():
    ref = CourseReference()
    assert ref.update(0.0, 0.3, 0.1) == pytest.approx(0.3)
    assert ref.update(0.1, 0.3, 0.1) == pytest.approx(0.31)
    for k in range(2, 100):                      # the aircraft does not turn: the reference stops 20 deg ahead
        th = ref.update(0.1 * k, 0.3, 0.5)
    assert th == pytest.approx(0.3 + math.radians(20.0))
    assert ref.update(20.0, 1.0, 0.1) == pytest.approx(1.0)   # a clock gap restarts it


def test_engagement_rules():
    e = Engagement(request_once=True)
    assert e.update(_state(mode="AUTO.TAKEOFF", rel_alt_m=20.0)) is Action.NONE     # never during takeoff
    assert e.update(_state(rel_alt_m=5.0)) is Action.NONE                            # too low
    assert e.update(_state(), ready=False) is Action.NONE                            # no stream yet
    assert e.update(_state()) is Action.REQUEST
    assert e.update(_state()) is Action.NONE                                         # asked once only
    assert e.update(_state(mode="OFFBOARD", guided=True)) is Action.ENGAGE
    assert e.update(_state(mode="OFFBOARD", guided=True)) is Action.NONE
    assert e.update(_state(mode="AUTO.LOITER")) is Action.DISENGAGE and e.operator_left
    for _ in range(3):
        assert e.update(_state()) is Action.NONE                                     # never re-requested
    assert e.update(_state(mode="OFFBOARD", guided=True)) is Action.ENGAGE          # the operator may, himself
    e2 = Engagement()
    assert e2.update(_state(mode="OFFBOARD", guided=True, armed=False)) is Action.NONE
    assert e2.update(_state(mode="OFFBOARD", guided=True)) is Action.ENGAGE
    assert e2.update(_state(mode="OFFBOARD", guided=True, in_air=False)) is Action.DISENGAGE
    assert not e2.operator_left


def test_an_engaged_aircraft_below_the_floor_is_handed_back():
    """Engaged and down near home's height while the autopilot still says "in the air" (a starved PX4
    SIH plane flew on at 0.5 m for 13 min): stop commanding; engage again only from twice the floor."""
    e = Engagement()
    assert e.update(_state(mode="OFFBOARD", guided=True)) is Action.ENGAGE
    assert e.update(_state(mode="OFFBOARD", guided=True, rel_alt_m=12.0)) is Action.NONE
    assert e.update(_state(mode="OFFBOARD", guided=True, rel_alt_m=0.5)) is Action.DISENGAGE
    assert "floor" in e.reason and not e.operator_left
    assert e.update(_state(mode="OFFBOARD", guided=True, rel_alt_m=0.5)) is Action.NONE
    assert e.update(_state(mode="OFFBOARD", guided=True, rel_alt_m=4.0)) is Action.NONE     # below 2 x floor
    assert e.update(_state(mode="OFFBOARD", guided=True, rel_alt_m=20.0)) is Action.ENGAGE
    assert e.update(_state(mode="OFFBOARD", guided=True, rel_alt_m=float("nan"))) is Action.DISENGAGE


def test_loiter_radius_error_from_a_flown_path():
    from sitl.px4.demo import loiter_errors
    rows = []
    for k in range(200):                      # 100 s of a 104 m loiter about (30, -40), then a cruise
        a = 0.12 * k * 0.5
        rows.append((k * 0.5, 1, 30 + 104 * math.cos(a), -40 + 104 * math.sin(a), 0.0, 12.0, 0.12,
                     "COLLISION_AVOIDANCE"))
    rows += [(100 + k * 0.5, 1, float(k), 0.0, 0.0, 12.0, 0.0, "CRUISE") for k in range(20)]
    (lo,) = loiter_errors(rows, 100.0)
    assert lo["radius_error_m"] == pytest.approx(4.0, abs=0.05) and lo["rms_about_fit_m"] < 0.01


def test_demo_without_px4_is_bad_input(tmp_path, capsys):
    from sitl.px4.demo import main
    old = os.environ.pop("ORBIT_PX4", None)
    try:
        assert main(["--out", str(tmp_path)]) == 2
        assert main(["--px4", str(tmp_path / "nope"), "--out", str(tmp_path)]) == 2
    finally:
        if old is not None:
            os.environ["ORBIT_PX4"] = old
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all("ORBIT_PX4" in line for line in err)


def test_px4_demo_defaults_to_the_px4_scenario_and_refuses_more_px4_than_the_machine_runs(tmp_path, capsys):
    """`orbit demo --autopilot px4` with no scenario flies the bundled 3-UAV PX4 scenario (the paper's
    10 would be refused on 2 cores), and a swarm of PX4 SITL too heavy for this machine is refused
    before anything starts (one line naming --autopilot px4)."""
    from companion.cli import main
    old = os.environ.pop("ORBIT_PX4", None)
    try:
        assert main(["demo", "--autopilot", "px4", "--out", str(tmp_path / "a"), "--no-plots"]) == 2
        first = capsys.readouterr().err.strip().splitlines()
        paper = str(Path(__file__).resolve().parent.parent / "configs/scenarios/paper_10uav.yaml")
        assert main(["demo", paper, "--autopilot", "px4", "--speedup", "50", "--out", str(tmp_path / "b"),
                     "--no-plots"]) == 2
        second = capsys.readouterr().err.strip().splitlines()
    finally:
        if old is not None:
            os.environ["ORBIT_PX4"] = old
    if (os.cpu_count() or 1) * 4.5 < 10 * 2:
        assert len(first) == 1 and "--px4" in first[0] and "--autopilot px4" not in first[0], first
    assert len(second) == 1 and "--autopilot px4" in second[0] and "10 PX4 SITL at 50x" in second[0], second
    assert not (tmp_path / "b").exists()


# ----------------------------------------------------------------------------- real PX4

def _wait(pred, timeout_s: float, poll_s: float = 0.1):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(poll_s)
    return pred()


def _one_uav_scenario(tmp_path: Path) -> Path:
    """The bundled PX4 scenario cut to its first UAV."""
    sc = yaml.safe_load((Path(__file__).resolve().parent.parent / "sitl/px4/scenarios/px4_3uav.yaml").read_text())
    sc["uavs"] = sc["uavs"][:1]
    f = tmp_path / "one.yaml"
    f.write_text(yaml.safe_dump(sc))
    return f


def _sim_wait(gcs, sim_s: float, pred=None, poll_s: float = 0.05):
    """Wait ``sim_s`` seconds of PX4's own clock (``time_boot_ms``), or until ``pred()`` is true.
    PX4 runs at up to SPEED x real time, slower on a loaded machine: wall-time waits scaled by SPEED
    gave it too little sim time (CI: a turn measured before it had settled, a companion stopped in
    CRUISE). A wall cap of sim_s / 0.3 (a PX4 below 0.3x) ends it anyway."""
    t0 = gcs.snapshot().t_boot_s
    end = time.monotonic() + sim_s / 0.3 + 5.0
    while time.monotonic() < end:
        if pred is not None:
            v = pred()
            if v:
                return v
        t = gcs.snapshot().t_boot_s
        if t - t0 >= sim_s:
            break
        time.sleep(poll_s)
    return pred() if pred is not None else None


def _decisions(d: Path) -> list[dict]:
    p = d / "decisions.jsonl"
    return [json.loads(x) for x in p.read_text().splitlines()] if p.exists() else []


class _Aircraft:
    """One PX4 SIH plane in the air, holding (AUTO.LOITER), with the harness's GCS link; unpacks as
    ``inst, gcs, work``. :meth:`restart` flies a fresh PX4 in its place (see :func:`_px4_fault_retry`)."""

    def __init__(self, work: Path):
        self.work, self.inst, self.gcs, self.restarts = work, None, None, 0

    def __iter__(self):
        return iter((self.inst, self.gcs, self.work))

    def fault(self) -> str | None:
        return None if self.gcs is None else self.gcs.snapshot().fault

    def start(self) -> None:
        from sitl.px4.harness import GcsLink, Px4Instance, find_px4
        self.inst = Px4Instance(find_px4(PX4), INSTANCE, self.work / "px4", 47.397742, 8.545594, SPEED).start()
        self.gcs = GcsLink(self.inst)
        self.gcs.take_off(50.0, 240.0, trim_mps=12.0)     # v_c of _swarm_file's airframe
        assert _wait(lambda: self.gcs.mode() == "AUTO.LOITER" and self.gcs.snapshot().rel_alt_m > 35, 200.0), \
            self.gcs.mode()

    def stop(self) -> None:
        if self.gcs is not None:
            self.gcs.close()
        if self.inst is not None:
            self.inst.stop()
            assert not self.inst.alive()

    def restart(self) -> None:
        """A fresh PX4, and the tests' own folders (companion logs, analyses) cleared."""
        import shutil
        self.stop()
        for d in self.work.iterdir():
            if d.is_dir() and d.name != "px4":
                shutil.rmtree(d)
        self.restarts += 1
        self.start()


@pytest.fixture(scope="module")
def aircraft(tmp_path_factory):
    if not HAVE_PX4:
        pytest.skip("ORBIT_PX4 unset")
    a = _Aircraft(tmp_path_factory.mktemp("px4"))
    try:
        a.start()
        yield a
    finally:
        a.stop()


#: flights of one PX4 test before its PX4 SITL fault fails it (ci55 saw it twice running)
_PX4_FAULT_TRIES = 3


def _px4_fault_retry(test):
    """Fly the test again on a fresh PX4 when it failed after PX4 itself stopped flying: its
    own attitude setpoint went NaN (PX4 1.15.4 SITL under load: TECS' pitch integrator turns NaN at
    an OFFBOARD entry and stays NaN in every mode; the harness's GCS link sees it, ``Truth.fault``).
    Any other failure fails the test, and so does the fault in each of ``_PX4_FAULT_TRIES`` flights,
    with the fault named. (PX4's fix, PX4-Autopilot PR 27749, came after 1.15.4.)"""
    import functools

    @functools.wraps(test)
    def run(aircraft, *args, **kwargs):
        for attempt in range(1, _PX4_FAULT_TRIES + 1):
            try:
                return test(aircraft, *args, **kwargs)
            except Exception:
                fault = aircraft.fault()
                if fault is None:
                    raise
                if attempt == _PX4_FAULT_TRIES:
                    pytest.fail(f"PX4 SITL fault in each of {attempt} flights of {test.__name__}: {fault}")
                print(f"PX4 SITL fault, flying {test.__name__} again on a fresh PX4: {fault}")
                aircraft.restart()
    return run


def _swarm_file(work: Path, uid: int, uri: str, centre_lat: float, centre_lon: float) -> Path:
    from sitl.ports import free_udp_port
    f = work / "one.yaml"
    f.write_text(yaml.safe_dump({
        "swarm": {"name": "px4-one"},
        "mission": {"circle_lat_deg": centre_lat, "circle_lon_deg": centre_lon, "radius_m": 150.0, "alt_m": 50.0},
        "airframe": {"v_c_mps": 12.0, "v_min_mps": 10.0, "v_max_mps": 13.5, "omega_max_radps": 0.15, "r_uav_m": 3.0},
        "peers": {"uri": f"relay:127.0.0.1:{free_udp_port()}"}, "guidance": {"rate_hz": 10},
        "vehicles": [{"id": uid, "autopilot": uri}]}))
    return f


def _companion(cfg: Path, inst, log_dir: Path, engage: bool = True) -> subprocess.Popen:
    log_dir.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen([sys.executable, "-m", "companion.process", "--config", str(cfg), "--id",
                             str(inst.sysid), "--autopilot", inst.companion_uri, "--log-dir", str(log_dir),
                             *(["--engage"] if engage else [])],
                            stdout=open(log_dir / "stderr.log", "w"), stderr=subprocess.STDOUT)


@needs_px4
@_px4_fault_retry
def test_lateral_acceleration_sign_on_the_real_binary(aircraft):
    """A line through the aircraft along its own course (no course loop), curvature for a LEFT turn
    (omega > 0): mirrored, PX4 1.15 turns left at about omega; unmirrored, it turns right."""
    from companion.autopilot.px4 import PX4Autopilot
    inst, gcs, _ = aircraft
    ap = PX4Autopilot(inst.companion_uri, inst.sysid)
    omega = 0.12
    try:
        info = ap.connect(60.0)
        # PX4's SITL start script sets COM_OF_LOSS_T = 0.5 s x PX4_SIM_SPEED_FACTOR (sim seconds)
        assert info.firmware.startswith("PX4 1.15") and ap.mirrored
        assert info.setpoint_timeout_s == pytest.approx(0.5 * SPEED)

        def stream(mirrored: bool, sim_s: float) -> None:
            t_end, wall_end = None, time.monotonic() + sim_s / 0.3 + 5.0
            while time.monotonic() < wall_end:
                st = ap.next_state(1.0)
                if st is None:
                    continue
                t_end = st.t_s + sim_s if t_end is None else t_end      # PX4's clock (time_boot_ms)
                if st.t_s >= t_end:
                    break
                ned = ap.local_ned(st)
                # the point ahead along the tangent, as the backend sends it: a point at the aircraft
                # counts as reached and PX4 loiters round it (CI: -0.126 rad/s both ways, PX4's loiter)
                pos, vel, acc = path_setpoint(ned[0], ned[1], ned[2] + st.rel_alt_m - 50.0, st.course_rad,
                                              st.ground_speed_mps, omega, mirrored, ap.lookahead_m)
                from mavsdk.asyncio.plugins.offboard import AccelerationNed, PositionNedYaw, VelocityNedYaw
                ap._loop.call(ap._offboard.set_position_velocity_acceleration_ned(
                    PositionNedYaw(*pos, 0.0), VelocityNedYaw(*vel, 0.0), AccelerationNed(*acc)), 2.0)
                time.sleep(0.05 / SPEED)

        stream(True, 2.0)
        assert ap.request_guided()
        assert _wait(lambda: gcs.mode() == "OFFBOARD", 10.0)
        rates = {}
        for mirrored in (True, False):
            stream(mirrored, 8.0)                       # settle into the turn
            st0 = gcs.snapshot()
            th0 = math.atan2(st0.vn_mps, st0.ve_mps)
            stream(mirrored, 10.0)
            st1 = gcs.snapshot()
            rates[mirrored] = math.remainder(math.atan2(st1.vn_mps, st1.ve_mps) - th0, 2 * math.pi) / (
                st1.t_boot_s - st0.t_boot_s)
        print("course rate for a commanded left turn of", omega, "rad/s:", rates)
        assert rates[True] == pytest.approx(omega, rel=0.35)
        assert rates[False] < 0.0
    finally:
        gcs.set_mode(4, 3)            # the operator takes it back to AUTO.LOITER
        ap.close()
    assert _wait(lambda: gcs.mode() == "AUTO.LOITER", 10.0)


@needs_px4
@_px4_fault_retry
def test_single_aircraft_end_to_end_then_operator_leaves_offboard(aircraft):
    inst, gcs, work = aircraft
    tr = gcs.snapshot()
    # the circle 350 m north-east of where the aircraft holds
    lat = tr.lat_deg + 250.0 / 111_320.0
    lon = tr.lon_deg + 250.0 / (111_320.0 * math.cos(math.radians(tr.lat_deg)))
    cfg = _swarm_file(work, inst.sysid, inst.companion_uri, lat, lon)
    d = work / "c1"
    p = _companion(cfg, inst, d)
    try:
        assert _wait(lambda: gcs.mode() == "OFFBOARD", 60.0), "companion --engage never got OFFBOARD"
        evs = _wait(lambda: [e for e in _decisions(d) if e["event"] == "engaged"], 10.0)
        assert evs
        on = _wait(lambda: [e for e in _decisions(d) if e["event"] == "transition" and e["mode"] == "ON_CIRCLE"],
                   0.0, 0.5) or _sim_wait(gcs, 420.0, lambda: [e for e in _decisions(d) if e["event"] == "transition"
                                                           and e["mode"] == "ON_CIRCLE"])
        assert on, [e["mode"] for e in _decisions(d) if e["event"] == "transition"]
        assert gcs.mode() == "OFFBOARD"
        # 20 s on the circle: radius error from PX4's own position
        from companion.geo import enu_from_geodetic
        from companion.vehicle import load_vehicle_config
        origin = load_vehicle_config(cfg, inst.sysid).origin
        errs = []
        t_end = gcs.snapshot().t_boot_s + 20.0
        while gcs.snapshot().t_boot_s < t_end:
            s = gcs.snapshot()
            x, y, _ = enu_from_geodetic(s.lat_deg, s.lon_deg, 0.0, origin)
            errs.append(math.hypot(x, y) - 150.0)
            time.sleep(0.2 / SPEED)
        rms = math.sqrt(sum(e * e for e in errs) / len(errs))
        print(f"single aircraft on the 150 m circle: radius error rms {rms:.2f} m, max {max(map(abs, errs)):.2f} m")
        assert rms < 10.0
        # the operator leaves OFFBOARD
        assert gcs.set_mode(4, 3) == 0
        assert _wait(lambda: [e for e in _decisions(d) if e["event"] == "disengaged"], 10.0)
        # MAVSDK's own 20 Hz re-sending ends at PX4's next non-OFFBOARD heartbeat: the backend logs it
        stopped = _wait(lambda: [e for e in _decisions(d) if e["event"] == "stream_stopped"], 30.0)
        assert stopped, [e["event"] for e in _decisions(d)]
        print("operator left OFFBOARD:", stopped[0]["reason"])
        # then PX4 declares the offboard signal lost after COM_OF_LOSS_T (0.5 s x SPEED of sim time);
        # the margin covers a PX4 that runs slower than SPEED on a loaded machine
        time.sleep(0.5 + 3.0)
        assert gcs.mode() == "AUTO.LOITER", "OFFBOARD was re-requested"
        assert p.poll() is None
        # the stream has stopped: PX4 refuses OFFBOARD now (no offboard signal)
        assert gcs.set_mode(6) != 0
        _sim_wait(gcs, 3.0)
        assert gcs.mode() == "AUTO.LOITER"
        ev = [e["event"] for e in _decisions(d)]
        assert ev.count("engage_requested") == 1 and "stop_commanding" in ev
    finally:
        p.send_signal(signal.SIGTERM)
        p.wait(15)
    assert p.returncode == 0
    # orbit analyze reads a PX4 flight: no autopilot.tlog (MAVSDK), the offboard figures instead
    r = subprocess.run([sys.executable, "-m", "companion.cli", "analyze", str(d), "--out", str(work / "an"),
                        "--no-plots", "--quiet"], capture_output=True, text=True, timeout=120)
    rep = json.loads((work / "an" / "analysis.json").read_text())["uavs"][str(inst.sysid)]
    assert rep["setpoint_lag"] is None and rep["autopilot"]["autopilot"] == "px4"
    assert rep["autopilot"]["setpoints_sent"] > 100 and rep["autopilot"]["com_of_loss_t_s"] == pytest.approx(0.5 * SPEED)
    assert "PX4 offboard:" in r.stdout and "COM_OBL_RC_ACT" in r.stdout
    # ... and PX4's own flight log (ULog) of this flight: how TECS and the roll loop flew the setpoints.
    # FW_AIRSPD_TRIM = v_c (the harness sets it) keeps TECS off full throttle; the SIH default 15 m/s did not
    ulg = sorted((work / "px4" / "rootfs" / "log").glob("*/*.ulg"))[-1]
    r = subprocess.run([sys.executable, "-m", "companion.cli", "analyze", str(d), "--ulog", f"{inst.sysid}={ulg}",
                        "--out", str(work / "an2"), "--no-plots", "--quiet"], capture_output=True, text=True, timeout=180)
    print(r.stdout[-1500:])
    lg = json.loads((work / "an2" / "analysis.json").read_text())["uavs"][str(inst.sysid)]["px4_log"]
    assert lg["fw_airspd_trim_mps"] == pytest.approx(12.0) and lg["offboard_s"] > 20.0
    assert lg["throttle_saturated_fraction"] < 0.1 and lg["height_below_sp_max_m"] < 10.0
    assert 0.0 <= lg["roll_lag"]["lag_s"] < 2.0 and "PX4 log: OFFBOARD" in r.stdout
    assert not [f for f in json.loads((work / "an2" / "analysis.json").read_text())["flags"] if "TECS" in f]


@needs_px4
@_px4_fault_retry
def test_killed_companion_px4_leaves_offboard(aircraft):
    inst, gcs, work = aircraft
    d0 = yaml.safe_load((work / "one.yaml").read_text())
    d0["vehicles"][0]["autopilot_type"] = "px4"       # forced: straight to the MAVSDK backend
    cfg = work / "forced.yaml"
    cfg.write_text(yaml.safe_dump(d0))
    d = work / "c2"
    p = _companion(cfg, inst, d)
    try:
        assert _wait(lambda: gcs.mode() == "OFFBOARD", 60.0)
        _sim_wait(gcs, 3.0)
    finally:
        p.kill()
        p.wait(5)
    t_kill = gcs.snapshot().t_boot_s
    left = _wait(lambda: gcs.mode() != "OFFBOARD", 10.0, 0.02)
    assert left
    t_left = gcs.snapshot().t_boot_s
    mode = gcs.mode()
    loss_t = 0.5 * SPEED      # COM_OF_LOSS_T in SITL (sim s), see the sign test
    print(f"killed companion: PX4 left OFFBOARD after {t_left - t_kill:.2f} s (COM_OF_LOSS_T {loss_t:g} s) into {mode}")
    assert t_left - t_kill < loss_t + 2.0
    _sim_wait(gcs, 5.0)
    s = gcs.snapshot()
    assert s.armed and s.rel_alt_m > 20.0 and gcs.mode() != "OFFBOARD"


@needs_px4
@_px4_fault_retry
def test_a_companion_forced_to_ardupilot_refuses_a_px4(aircraft):
    inst, gcs, work = aircraft
    d0 = yaml.safe_load((work / "one.yaml").read_text())
    d0["vehicles"][0]["autopilot_type"] = "ardupilot"
    cfg = work / "ardu.yaml"
    cfg.write_text(yaml.safe_dump(d0))
    p = _companion(cfg, inst, work / "c3")
    assert p.wait(60) == 1
    dec = _decisions(work / "c3")
    assert [e["event"] for e in dec].count("refused") == 1
    assert any("not ArduPilot" in e.get("reason", "") for e in dec if e["event"] == "refused")
    assert not any(e["event"] in ("engaged", "engage_requested") for e in dec)
    assert gcs.mode() != "OFFBOARD"


@needs_px4
@_px4_fault_retry
def test_preflight_reads_px4_parameters_and_recommends_com_obl_rc_act(aircraft):
    """orbit preflight on the real PX4: its own parameter names (FW_R_LIM, FW_AIRSPD_*, MAV_SYS_ID,
    COM_OF_LOSS_T, COM_OBL_RC_ACT, read bytewise for integers) and the offboard-loss recommendation."""
    inst, gcs, work = aircraft
    tr = gcs.snapshot()
    cfg = _swarm_file(work, inst.sysid, inst.companion_uri, tr.lat_deg, tr.lon_deg)
    r = subprocess.run([sys.executable, "-m", "companion.cli", "preflight", "--swarm", str(cfg), "--timeout-s", "20",
                        "--listen-s", "1"],
                       capture_output=True, text=True, timeout=120)
    out = r.stdout
    print(out)
    assert "PX4 fixed wing" in out and "FW_R_LIM" in out and "FW_AIRSPD_MIN..MAX" in out
    assert "FW_AIRSPD_TRIM" in out and "COM_OF_LOSS_T" in out
    assert f"MAV_SYS_ID {inst.sysid} = vehicle.id" in out            # an INT32 parameter decoded bytewise
    # the SITL's COM_OBL_RC_ACT is 0 (Position mode): a FAIL that names the recommended value and why
    assert "COM_OBL_RC_ACT 0 (Position mode)" in out and "recommended 5 (Hold)" in out
    assert "set COM_OBL_RC_ACT 5" in out
    assert r.returncode == 1, r.stderr


@needs_px4
def test_orbit_sitl_px4_takes_one_aircraft_off_and_prints_its_companion_uri(tmp_path):
    f = _one_uav_scenario(tmp_path)
    r = subprocess.run([sys.executable, "-m", "companion.cli", "sitl", str(f), "--autopilot", "px4", "--px4", PX4,
                        "--speedup", str(SPEED), "--duration-s", "3", "--out-dir", str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=400)
    print(r.stdout, r.stderr[-2000:])
    assert r.returncode == 0, r.stderr[-2000:]
    assert "udpin:127.0.0.1:14540" in r.stdout          # instance 0, sysid 1: orbit companion --autopilot
    assert "AUTO.LOITER" in r.stdout and "stopped at t=" in r.stdout
    rows = (tmp_path / "out" / "truth.csv").read_text().splitlines()
    assert len(rows) > 2


def test_autopilot_type_is_validated_in_one_line(tmp_path):
    from companion.process import main
    cfg = _swarm_file(tmp_path, 1, "udpin:127.0.0.1:14541", 47.0, 8.0)
    d = yaml.safe_load(cfg.read_text())
    d["vehicles"][0]["autopilot_type"] = "inav"
    cfg.write_text(yaml.safe_dump(d))
    import io
    from contextlib import redirect_stderr
    err = io.StringIO()
    with redirect_stderr(err):
        assert main(["--config", str(cfg), "--id", "1"]) == 2
    line = err.getvalue().strip()
    assert len(line.splitlines()) == 1 and "vehicles[0].autopilot_type" in line and "ardupilot" in line


def _px4_swarm(out: Path, *extra: str) -> dict:
    """``orbit demo --autopilot px4`` on the bundled 3-UAV PX4 scenario (plus the loiters' radius
    errors), flown again on fresh PX4s after a PX4 SITL fault (see _px4_fault_retry); checked
    converged with no sample below the safety distance."""
    from sitl.px4.demo import main
    # 3 PX4 at 2x: 6 real-time PX4s on 2 cores leaves room for the companions on a loaded machine
    argv = ["--out", str(out), "--speedup", "2", "--settle-s", "20", "--t-max-s", "700", "--no-plots", "--quiet", *extra]
    import shutil
    for attempt in range(1, _PX4_FAULT_TRIES + 1):     # see _px4_fault_retry
        rc = main(argv)
        s = json.loads((out / "summary.json").read_text())["run"]
        fault = s.get("simulator_error") or ""
        if "attitude setpoint went NaN" not in fault:
            break
        if attempt == _PX4_FAULT_TRIES:
            pytest.fail(f"PX4 SITL fault in each of {attempt} flights of the swarm: {fault}")
        print("PX4 SITL fault, flying the swarm again on fresh PX4s:", fault)
        shutil.rmtree(out)
    print("3-UAV PX4 swarm:", {k: s.get(k) for k in ("strategy", "t_all_on_circle_s", "min_separation_m",
                                                      "radius_error_rms_m", "radius_error_max_m", "loiter_radius_error_max_m")})
    assert "samples_below_safety_distance" in s, f"no flight recorded: {s.get('simulator_error')}"
    assert s["samples_below_safety_distance"] == 0 and s["min_separation_m"] >= s["safety_distance_m"]
    assert s["converged"], s
    assert rc == 0
    assert s["source"] == "px4-sih+companions"
    return s


@needs_px4
def test_three_aircraft_swarm_flies_the_fast_strategy_onto_the_circle(tmp_path):
    """``coordination.strategy: fast`` on the real PX4 (offboard through MAVSDK), every companion a
    real process reading the strategy from its swarm file, as on ArduPlane (test_fast_jsbsim)."""
    out = tmp_path / "fast"
    s = _px4_swarm(out, "--strategy", "fast")
    assert s["strategy"] == "fast"
    swarm = yaml.safe_load((out / "swarm.yaml").read_text())
    assert swarm["coordination"]["strategy"] == "fast"
    # PX4 does not fly fast's speeds, so rules 9 and 10 date the final approach over v_min..v_max
    from companion.law.fast_arrival import arc_speed_mps
    from companion.vehicle import parse_vehicle_config
    p = parse_vehicle_config(swarm, 1).params
    a, w = p.airframe, p.coordination.design_wind_mps
    band = f"{a.v_min_mps - w:.2f}..{arc_speed_mps(p) + a.v_max_mps - a.v_min_mps + w:.2f} m/s"
    for uid in (1, 2, 3):
        events = [json.loads(x) for x in (out / f"uav{uid}" / "decisions.jsonl").read_text().splitlines()]
        modes = [d.get("mode") for d in events if d.get("event") == "transition"]
        assert modes and modes[-1] == "ON_CIRCLE", (uid, modes)
        # told that PX4 flies its trim, not fast's speeds
        assert any(d["event"] == "warning" and "strategy fast" in d["reason"] and band in d["reason"]
                   for d in events), (uid, band)


@needs_px4
def test_three_aircraft_swarm(tmp_path):
    out = tmp_path / "swarm"
    s = _px4_swarm(out, "--px4-logs")
    assert s["loiter_radius_error_max_m"] is not None     # the paper's loiters are long enough to fit
    # PX4's own logs of the flight (--px4-logs: uavN/px4.ulg), read by orbit analyze: with the trim at v_c
    # TECS keeps throttle in hand the whole flight (at the SIH default 15 m/s it sat at full throttle
    # from about 110 s of OFFBOARD on, 3-4 m low)
    r = subprocess.run([sys.executable, "-m", "companion.cli", "analyze", str(out), "--out", str(tmp_path / "an"),
                        "--no-plots", "--quiet"], capture_output=True, text=True, timeout=300)
    assert r.returncode in (0, 1), r.stderr[-2000:]      # 1: flags, e.g. the SITL's COM_OBL_RC_ACT 0
    rep = json.loads((tmp_path / "an" / "analysis.json").read_text())
    for uid in ("1", "2", "3"):
        lg = rep["uavs"][uid]["px4_log"]
        print(f"UAV {uid} PX4 log:", {k: lg.get(k) for k in ("offboard_s", "throttle_saturated_fraction",
                                                               "airspeed_median_mps", "height_below_sp_rms_m")})
        assert lg["fw_airspd_trim_mps"] == pytest.approx(12.0) and lg["offboard_s"] > 100.0
        assert lg["throttle_saturated_fraction"] < 0.1 and lg["height_below_sp_max_m"] < 10.0
    assert not [f for f in rep["flags"] if "TECS" in f or "not-following" in f], rep["flags"]
    for f in out.glob("uav*/px4.ulg"):     # 100-350 MB each
        f.unlink()


@needs_px4
def test_a_killed_px4_harness_leaves_no_px4_behind(tmp_path):
    """kill -9 of `orbit sitl --autopilot px4` (no cleanup runs): its PX4 dies with it (PR_SET_PDEATHSIG)."""
    f = _one_uav_scenario(tmp_path)
    p = subprocess.Popen([sys.executable, "-m", "companion.cli", "sitl", str(f), "--autopilot", "px4", "--px4", PX4,
                          "--out-dir", str(tmp_path / "out")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def children():
        out = []
        for d in Path("/proc").iterdir():
            try:
                stat = (d / "stat").read_text()
                if d.name.isdigit() and int(stat.rsplit(")", 1)[1].split()[1]) == p.pid and "px4" in stat:
                    out.append(int(d.name))
            except (OSError, ValueError, IndexError):
                continue
        return out

    try:
        kids = _wait(children, 60.0)
        assert kids, "no PX4 started"
        p.kill()
        p.wait(10)

        def alive(pid):       # a zombie left to a PID 1 that does not reap counts as gone
            try:
                return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
            except (OSError, IndexError):
                return False
        assert _wait(lambda: not any(alive(k) for k in kids), 10.0), [k for k in kids if alive(k)]
    finally:
        if p.poll() is None:
            p.kill()
        for k in children():
            os.kill(k, signal.SIGKILL)


def test_the_harness_sees_px4_stop_flying_when_its_attitude_setpoint_turns_nan():
    """GcsLink (the harness's ground-station link) marks an aircraft faulted when PX4's own
    ATTITUDE_TARGET turns non-finite (PX4 1.15.4 SITL: TECS NaN at an OFFBOARD entry), so a run is
    reported void (Px4Backend.error) instead of failing later as the companion's; a finite one never.
    A stand-in PX4 on a real UDP socket at the port the link sends to."""
    import socket as so
    os.environ["MAVLINK20"] = "1"
    from pymavlink.dialects.v20 import common as mav
    from sitl.px4.harness import GCS_PORT_LOCAL, GcsLink, ports_free

    index = next(i for i in range(40, 90) if not ports_free(i))
    sock = so.socket(so.AF_INET, so.SOCK_DGRAM)
    sock.bind(("127.0.0.1", GCS_PORT_LOCAL + index))
    sock.settimeout(5.0)

    class Inst:
        pass
    inst = Inst()
    inst.index, inst.sysid = index, index + 1
    gcs = GcsLink(inst)
    try:
        _, gcs_addr = sock.recvfrom(1024)          # its heartbeat: where it listens
        px4 = mav.MAVLink(None, srcSystem=inst.sysid, srcComponent=1)
        px4.robust_parsing = True

        def send(q, thrust):
            sock.sendto(px4.attitude_target_encode(1000, 0, q, 0.0, 0.0, 0.0, thrust).pack(px4), gcs_addr)
        for _ in range(20):
            send([0.99, 0.1, 0.0, 0.0], 0.6)
            time.sleep(0.01)
        time.sleep(0.3)
        assert gcs.snapshot().fault is None
        send([float("nan")] * 4, 0.6)
        assert _wait(lambda: gcs.snapshot().fault, 3.0)
        assert "attitude setpoint went NaN" in gcs.snapshot().fault
    finally:
        gcs.close()
        sock.close()
