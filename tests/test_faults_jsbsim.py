"""The fault campaign's harness (sitl/faults.py) on the JSBSim SITL with real companion processes:
one run per interruption kind on one aircraft, scored as the campaign scores them, and the link
proxy's clock samples read from real pymavlink frames."""
from __future__ import annotations

import os

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v10 import ardupilotmega as mav1  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav2  # noqa: E402

from sitl.faults import Fault, _decisions, _gpi_times_ms, run_one  # noqa: E402


def _story(run_dir):
    """The victim companion's decisions from 5 s before the fault on (its log), for a failure's message:
    a flake under load names what the companion saw."""
    out = []
    for path in sorted(run_dir.rglob("decisions.jsonl")):
        out += [(path.parent.name, d.get("t"), d.get("wall"), d.get("event"), d.get("reason", ""))
                for d in _decisions(path) if d.get("event") not in ("transition", "command_ack")
                and isinstance(d.get("t"), (int, float)) and d["t"] >= 25.0][:40]
    return out


@pytest.mark.parametrize("kind, value", [("link_cut", 10.0), ("kill_restart", 3.0), ("stall", 2.0)])
def test_that_one_interruption_stops_commanding_and_the_companion_rejoins(tmp_path, kind, value):
    r = run_one(2, Fault(kind, value, at_s=30.0), str(tmp_path / "run"), n=1, speedup=8.0, settle_s=5.0)
    assert not r.error and not r.companions_died, r
    assert r.rejoin_s is not None, r              # engaged again after the fault (a kill: the restarted one)
    assert r.stale_setpoints == 0, (r, _story(tmp_path / "run"))
    if kind != "kill_restart":
        assert r.stop_commanding_wall_s is not None and r.stop_commanding_wall_s <= 1.0, r
    assert r.converged and r.ok, r


def test_that_the_proxy_reads_the_clock_of_every_position_in_a_datagram():
    e2 = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    e1 = mav1.MAVLink(None, srcSystem=1, srcComponent=1)
    signed = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    signed.signing.secret_key = b"k" * 32
    signed.signing.sign_outgoing = True
    gpi = lambda e, ms: e.global_position_int_encode(ms, 1, 2, 3, 4, 5, 6, 7, 8).pack(e)   # noqa: E731
    data = (e2.heartbeat_encode(1, 3, 0, 15, 4).pack(e2) + gpi(e2, 123_456) + gpi(e1, 7)
            + e2.attitude_encode(5, 0, 0, 0, 0, 0, 0).pack(e2) + gpi(signed, 4_000_000_000) + gpi(e2, 0))
    assert _gpi_times_ms(data) == [123_456, 7, 4_000_000_000, 0]
