"""`orbit preflight` against the JSBSim SITL over real loopback UDP: it passes on a good setup and
fails with the right item on each bad one (low ROLL_LIMIT_DEG, duplicate sysid, no failsafe, fence
too small)."""
import subprocess
import sys

import pytest
import yaml

from sitl.demo import swarm_dict
from sitl.ports import free_port_block
from companion.peers import PeerBus, make_transport
from companion.scenario import parse_scenario
from companion.law.types import Mode
from sitl.jsbsim.server import SitlServer
from sitl.peer_radio import PeerRadio
from tests.conftest import SMALL_DEMO

GOOD = {"FS_LONG_ACTN": 1, "FS_GCS_ENABL": 1, "FENCE_ENABLE": 1, "FENCE_RADIUS": 1500, "FENCE_ALT_MAX": 150}


def preflight(swarm_file, *extra):
    r = subprocess.run([sys.executable, "-m", "companion.cli", "preflight", "--swarm", str(swarm_file),
                        "--timeout-s", "6", *extra], capture_output=True, text=True, timeout=120)
    return r.returncode, r.stdout + r.stderr


def rows(text, name):
    return [line for line in text.splitlines() if f" {name} " in line]


@pytest.fixture
def sitl(tmp_path, request):
    params, by_id = request.param
    sc = parse_scenario(SMALL_DEMO)
    base = free_port_block(len(sc.uavs))
    srv = SitlServer(sc, speedup=1.0, base_port=base, params={**GOOD, **params}, params_by_id=by_id)
    srv.start()
    with PeerRadio() as radio:
        uris = {u.id: f"udpout:127.0.0.1:{srv.port_of(u.id)}" for u in sc.uavs}
        f = tmp_path / "swarm.yaml"
        f.write_text(yaml.safe_dump(swarm_dict(sc, uris, radio.uri)))
        try:
            yield f, radio
        finally:
            srv.stop()


@pytest.mark.parametrize("sitl", [({}, None)], indirect=True)
def test_that_preflight_passes_on_a_good_setup_with_every_peer_heard(sitl):
    swarm_file, radio = sitl
    # the two companions' peer messages on the bus (as their companions would send them)
    buses = [PeerBus(i, make_transport(radio.uri)) for i in (1, 2)]
    import threading
    import time
    stop = threading.Event()

    def talk():
        t = 0.0
        while not stop.is_set():
            for b in buses:
                b.publish(time_s=t, x_m=900.0, y_m=0.0, theta_rad=0.0, mode=Mode.INITIAL_LOITER, anchor_x_m=900.0,
                          anchor_y_m=0.0, slot_rad=float("nan"), v_mps=18.0)
            t += 0.2
            time.sleep(0.2)

    th = threading.Thread(target=talk, daemon=True)
    th.start()
    try:
        rc, out = preflight(swarm_file, "--listen-s", "4")
    finally:
        stop.set()
        th.join()
        for b in buses:
            b.close()
    assert rc == 0, out
    assert "PREFLIGHT PASSED" in out
    assert all("PASS" in line for line in rows(out, "ROLL_LIMIT") + rows(out, "FENCE") + rows(out, "SYSID_UNIQUE"))
    assert "PASS" in rows(out, "PEERS_HEARD")[0]
    assert "WARN" in rows(out, "SIGNING")[0]              # the SITL does not sign: a warning, not a fail


@pytest.mark.parametrize("sitl", [({"ROLL_LIMIT_DEG": 8}, None)], indirect=True)
def test_that_a_low_roll_limit_fails_with_its_fix(sitl):
    rc, out = preflight(sitl[0], "--listen-s", "0")
    assert rc == 1 and "PREFLIGHT FAILED" in out
    line = rows(out, "ROLL_LIMIT")[0]
    assert "FAIL" in line and "ROLL_LIMIT_DEG 8" in out and "set ROLL_LIMIT_DEG >=" in out


@pytest.mark.parametrize("sitl", [({}, {2: {"SYSID_THISMAV": 1}})], indirect=True)
def test_that_a_duplicate_sysid_fails(sitl):
    rc, out = preflight(sitl[0], "--listen-s", "0")
    assert rc == 1
    assert any("FAIL" in line for line in rows(out, "SYSID_UNIQUE"))
    assert "duplicate system id [1]" in out


@pytest.mark.parametrize("sitl", [({"FS_LONG_ACTN": 0}, None)], indirect=True)
def test_that_no_failsafe_fails(sitl):
    rc, out = preflight(sitl[0], "--listen-s", "0")
    assert rc == 1 and "FAIL" in rows(out, "FAILSAFE_LINK")[0] and "FS_LONG_ACTN" in out


@pytest.mark.parametrize("sitl", [({"FENCE_RADIUS": 300}, None)], indirect=True)
def test_that_a_fence_too_small_for_the_circle_fails(sitl):
    rc, out = preflight(sitl[0], "--listen-s", "0")
    assert rc == 1 and "FAIL" in rows(out, "FENCE")[0] and "FENCE_RADIUS 300" in out


def test_that_preflight_refuses_a_bad_config(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("swarm: {name: x}\nvehicles: []\n")
    r = subprocess.run([sys.executable, "-m", "companion.cli", "preflight", "--swarm", str(f)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("sitl", [({}, None)], indirect=True)
def test_that_a_circle_of_two_loiter_radii_warns_for_paper_and_passes_for_fast(sitl):
    """At a fixed speed (``paper`` flies ``v_c`` everywhere) a loop at the Decision Point lasts half the
    circle's period when ``R_o = 2 R_l``: WARN with the fix (README, "A fixed speed and a circle of whole
    loiter radii"). ``fast`` on ArduPlane flies its speeds: PASS. The good setup above: PASS."""
    swarm_file = sitl[0]
    d = yaml.safe_load(swarm_file.read_text())
    rc, out = preflight(swarm_file, "--listen-s", "0")
    assert "PASS" in rows(out, "LOOP_RESONANCE")[0] and "2.67" in rows(out, "LOOP_RESONANCE")[0], out
    d["mission"]["radius_m"] = 300.0                   # R_l = 18 / (0.8 x 0.15) = 150 m
    swarm_file.write_text(yaml.safe_dump(d))
    rc, out = preflight(swarm_file, "--listen-s", "0")
    line = rows(out, "LOOP_RESONANCE")[0]
    assert rc == 0 and "WARN" in line and "within 5 % of 2" in line and "375 m" in out, out
    d["coordination"] = {**d.get("coordination", {}), "strategy": "fast"}
    swarm_file.write_text(yaml.safe_dump(d))
    rc, out = preflight(swarm_file, "--listen-s", "0")
    assert "PASS" in rows(out, "LOOP_RESONANCE")[0] and "rule 3" in rows(out, "LOOP_RESONANCE")[0], out
