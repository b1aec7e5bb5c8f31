"""A companion session end to end over a serial link: the companion opens a pseudo-terminal as
``--autopilot /dev/pts/N,115200`` (pyserial, the same code path as /dev/ttyAMA0 on the aircraft);
a small forwarder thread carries the byte stream between the pty's other end and the JSBSim SITL
aircraft's UDP endpoint, one MAVLink frame per datagram. The companion must find the autopilot,
engage it in GUIDED and command it, and print its live status and events."""
from __future__ import annotations

import json
import os
import select
import socket
import subprocess
import sys
import threading
import time
import tty

import pytest
import yaml

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from sitl.demo import swarm_dict  # noqa: E402
from companion.scenario import parse_scenario  # noqa: E402

pytest.importorskip("serial", reason="pyserial is what opens serial autopilot links")

SCENARIO = {"name": "serial1", "circle": {"center_m": [0, 0], "radius_m": 400.0},
            "airframe": {"v_c_mps": 18.0, "v_min_mps": 15.0, "v_max_mps": 22.0, "omega_max_radps": 0.15,
                         "r_uav_m": 2.0},
            "coordination": {"clearance_c": 2.0, "safety_distance_m": 10.0},
            "uavs": [{"id": 1, "x_m": 1000.0, "y_m": 200.0, "theta_deg": 90.0}]}


def forward(master_fd: int, udp_port: int, stop: threading.Event, counts: dict) -> None:
    """pty master <-> UDP 127.0.0.1:udp_port; frames re-cut from the serial byte stream."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    try:
        while not stop.is_set():
            r, _, _ = select.select([master_fd, sock], [], [], 0.05)
            if master_fd in r:
                try:
                    data = os.read(master_fd, 4096)
                except OSError:      # the companion closed its end
                    data = b""
                for m in parser.parse_buffer(data) or []:
                    if m.get_type() != "BAD_DATA":
                        sock.sendto(m.get_msgbuf(), ("127.0.0.1", udp_port))
                        counts["to_sitl"] += 1
            if sock in r:
                data, _ = sock.recvfrom(65535)
                os.write(master_fd, data)
                counts["to_companion"] += 1
    finally:
        sock.close()


def test_that_a_companion_engages_and_commands_the_sitl_over_a_serial_pty(tmp_path):
    from sitl.jsbsim.server import SitlServer
    from sitl.ports import free_port_block

    master, slave = os.openpty()
    tty.setraw(slave)              # no echo, no line discipline: a serial line carries bytes
    device = os.ttyname(slave)
    sc = parse_scenario(SCENARIO)
    base = free_port_block(1)
    stop, counts = threading.Event(), {"to_sitl": 0, "to_companion": 0}
    (tmp_path / "swarm.yaml").write_text(yaml.safe_dump(swarm_dict(sc, {1: f"{device},115200"},
                                                                   "relay:127.0.0.1:9")))
    with SitlServer(sc, speedup=4.0, base_port=base) as sitl:
        th = threading.Thread(target=forward, args=(master, base, stop, counts), daemon=True)
        th.start()
        proc = subprocess.Popen([sys.executable, "-m", "companion.cli", "companion", "--config",
                                 str(tmp_path / "swarm.yaml"), "--id", "1", "--engage", "--log-dir",
                                 str(tmp_path / "log"), "--connect-timeout-s", "20"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            end = time.monotonic() + 60
            while time.monotonic() < end and proc.poll() is None:
                if sitl.truth(1).mode == "GUIDED" and counts["to_sitl"] > 200:
                    break
                time.sleep(0.1)
            mode = sitl.truth(1).mode
        finally:
            proc.terminate()
            out, err = proc.communicate(timeout=20)
            stop.set()
            th.join(5)
            os.close(master)
            os.close(slave)
    assert mode == "GUIDED", (out[-3000:], err[-3000:], counts)
    events = [json.loads(line)["event"] for line in (tmp_path / "log" / "decisions.jsonl").read_text().splitlines()]
    assert "autopilot_found" in events and "engaged" in events, events
    # the law commanded the aircraft through the serial line: setpoints in the companion's tlog
    from pymavlink import mavutil
    log = mavutil.mavlink_connection(str(tmp_path / "log" / "autopilot.tlog"))
    sent = 0
    while (m := log.recv_match(type="SET_ATTITUDE_TARGET")) is not None:
        sent += m.get_srcSystem() == 1 and m.get_srcComponent() == 191
    assert sent > 5
    # the operator saw it happen: events and the status line on stdout, not \r redraws (not a tty)
    assert "engaged" in out and "uav1 ENGAGED" in out and "\r" not in out, out[-2000:]
