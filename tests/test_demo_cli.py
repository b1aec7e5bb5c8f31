"""``orbit demo`` from the command line: a small scenario end to end, and bad input."""
import json
import subprocess
import sys

import yaml

from sitl.demo import auto_scale, scale_scenario
from companion.scenario import load_scenario

from tests.conftest import SMALL_DEMO as SMALL


def orbit(*args, timeout=240):
    return subprocess.run([sys.executable, "-m", "companion.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_that_the_demo_flies_a_small_scenario_and_writes_the_simulate_outputs(recorded_demo):
    out, r = recorded_demo
    assert r.returncode == 0, r.stdout + r.stderr
    summ = json.loads((out / "summary.json").read_text())
    assert summ["run"]["converged"] and summ["run"]["bound_violations"] == 0
    assert summ["run"]["scale_k"] == 1.0
    head = (out / "trajectory.csv").read_text().splitlines()[0]
    assert head == "t,id,x,y,theta,v,omega,state"
    assert "CONVERGED" in r.stdout


def test_that_bad_demo_input_is_a_one_line_error_and_exit_2(tmp_path):
    bad = dict(SMALL, airframe=dict(SMALL["airframe"], bogus=1))
    (tmp_path / "b.yaml").write_text(yaml.safe_dump(bad))
    r = orbit("demo", str(tmp_path / "b.yaml"), "--out", str(tmp_path / "o"), timeout=60)
    assert r.returncode == 2 and "airframe.bogus" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = orbit("demo", "--speedup", "-1", "--out", str(tmp_path / "o"), timeout=60)
    assert r.returncode == 2


def test_that_the_paper_scenario_is_scaled_geometrically():
    sc0 = load_scenario(None)
    k = auto_scale(sc0)
    sc = scale_scenario(sc0, k)
    assert k == 2.0
    assert sc.params.airframe.v_c_mps == 20.0 and sc.params.circle.radius_m == 2000.0
    assert sc.params.r_l_m == 200.0 and sc.params.airframe.omega_max_radps == sc0.params.airframe.omega_max_radps
    assert sc.params.describe()["loiter_period_s"] == sc0.params.describe()["loiter_period_s"]
    assert sc.uavs[0].x_m == 2 * sc0.uavs[0].x_m
