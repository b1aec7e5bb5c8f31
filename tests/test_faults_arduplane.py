"""One fault run on the real ArduPlane SITL (sitl/faults.py with ``autopilot="arduplane"``): a
10 s cut of the companion's link (ArduPlane's SERIAL1, through the campaign's UDP proxy) while the
companion flies the aircraft onto the circle. Needs ``ORBIT_ARDUPLANE``; skipped with the reason
otherwise."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from sitl.faults import Fault, run_one

BIN = os.environ.get("ORBIT_ARDUPLANE")


@pytest.mark.skipif(not BIN or not Path(BIN).is_file(),
                    reason="ORBIT_ARDUPLANE is unset or not a file (an ArduPlane SITL binary: "
                           "./waf configure --board sitl && ./waf plane)")
def test_that_a_10_s_link_cut_on_arduplane_stops_commanding_and_rejoins(tmp_path):
    r = run_one(1, Fault("link_cut", 10.0, at_s=30.0), str(tmp_path / "run"), n=1, speedup=10.0, settle_s=5.0,
                autopilot="arduplane", arduplane=BIN)
    assert not r.error, r.error
    assert r.stop_commanding_s is not None and r.stop_commanding_s <= 1.0, r
    assert r.stale_setpoints == 0, r
    assert r.rejoin_s is not None, r           # engaged again (a fresh law) after the cut
    assert r.converged and r.ok, r


def test_that_a_missing_arduplane_binary_is_one_line_and_exit_2_before_anything_flies(tmp_path, capsys):
    import importlib.util
    spec = importlib.util.spec_from_file_location("fault_campaign", Path(__file__).parents[1] / "tools" /
                                                  "fault_campaign.py")
    fc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fc)
    code = fc.main(["--autopilot", "arduplane", "--arduplane", str(tmp_path / "nope"), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "--arduplane" in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()
