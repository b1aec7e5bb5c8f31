"""Benchmark the JSBSim SITL: real-time factor for 1, 10 and 50 aircraft, unpaced, telemetry on.

    python tools/bench_sitl.py [--counts 1 10 50] [--sim-s 20] [--base-port 41000]

Every aircraft gets one remote (a UDP socket that sent it a heartbeat) so it packs and sends its
full default telemetry; the remote's socket is never read (the kernel drops the overflow).
"""
from __future__ import annotations

import argparse
import os
import socket
import time

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from companion.scenario import parse_scenario  # noqa: E402
from sitl.jsbsim.server import SitlServer  # noqa: E402


def scenario(n: int):
    uavs = [{"id": i + 1, "x_m": 500.0 * (i % 10), "y_m": 500.0 * (i // 10), "theta_deg": 10.0 * i} for i in range(n)]
    return parse_scenario({"name": f"bench-{n}", "circle": {"radius_m": 500.0},
                           "airframe": {"v_c_mps": 17.0, "v_min_mps": 13.0, "v_max_mps": 22.0,
                                        "omega_max_radps": 0.25, "r_uav_m": 1.5}, "uavs": uavs}, "bench")


def bench(n: int, sim_s: float, base_port: int) -> tuple[float, float]:
    t0 = time.monotonic()
    srv = SitlServer(scenario(n), speedup=0, base_port=base_port).build()
    build_s = time.monotonic() - t0
    remote = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    remote.bind(("127.0.0.1", 0))
    hb = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    for v in srv.vehicles:
        remote.sendto(hb.heartbeat_encode(6, 8, 0, 0, 0).pack(hb), ("127.0.0.1", v.face.port))
    try:
        srv.run(duration_s=sim_s)
    finally:
        srv.stop()
        remote.close()
    tx = sum(v.face.tx_packets for v in srv.vehicles)
    assert tx > 0, "telemetry was not sent"
    return srv.achieved_speedup, build_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--counts", type=int, nargs="+", default=[1, 10, 50])
    ap.add_argument("--sim-s", type=float, default=20.0)
    ap.add_argument("--base-port", type=int, default=41000)
    a = ap.parse_args()
    print(f"{'aircraft':>8} {'real-time factor':>17} {'build+settle s':>15}")
    for n in a.counts:
        rtf, build = bench(n, a.sim_s, a.base_port)
        print(f"{n:>8} {rtf:>16.1f}x {build:>15.2f}")


if __name__ == "__main__":
    main()
