"""The real `orbit` CLI: outputs, exit codes, and the one-line error for bad scenario files."""
import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ORBIT = [sys.executable, "-m", "companion.cli"]
ROOT = Path(__file__).resolve().parents[1]


def run(*args, cwd=None):
    return subprocess.run([*ORBIT, *args], capture_output=True, text=True, cwd=cwd or ROOT, timeout=300)


def small_scenario(tmp_path, **over):
    sc = {
        "name": "two",
        "circle": {"center_m": [500.0, -200.0], "radius_m": 1000.0},
        "airframe": {"v_c_mps": 10.0, "v_min_mps": 8.0, "v_max_mps": 12.0, "omega_max_radps": 0.1, "r_uav_m": 1.5},
        "coordination": {"clearance_c": 2.0},
        "sim": {"dt_s": 0.1, "t_max_s": 3000.0},
        "uavs": [{"id": 1, "x_m": 3000.0, "y_m": 1600.0, "theta_deg": -20.0},
                 {"id": 2, "x_m": -1500.0, "y_m": -2000.0, "theta_deg": 45.0}],
    }
    sc.update(over)
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(sc))
    return path


def test_that_simulate_writes_every_output_and_exits_0_when_converged(tmp_path):
    out = tmp_path / "out"
    r = run("simulate", str(small_scenario(tmp_path)), "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    rows = list(csv.reader(open(out / "trajectory.csv")))
    assert rows[0] == ["t", "id", "x", "y", "theta", "v", "omega", "state"]
    states = {row[7] for row in rows[1:]}
    assert {"INITIAL_LOITER", "CRUISE", "FINAL_APPROACH", "ON_CIRCLE"} <= states
    ts = sorted({float(row[0]) for row in rows[1:]})
    assert ts[1] - ts[0] == pytest.approx(0.5)
    # positions are relative to the circle's centre: on the circle at the end
    last = [row for row in rows[1:] if float(row[0]) == ts[-1]]
    for row in last:
        assert math.hypot(float(row[2]), float(row[3])) == pytest.approx(1000.0, abs=1.0)
    s = json.loads((out / "summary.json").read_text())
    assert s["run"]["converged"] is True and s["run"]["t_all_on_circle_s"] is not None
    assert s["run"]["samples_below_safety_distance"] == 0 and s["run"]["bound_violations"] == 0
    assert {u["id"] for u in s["uavs"]} == {1, 2}
    assert all(u["t_on_circle_s"] > 0 for u in s["uavs"])
    assert (out / "trajectory.png").stat().st_size > 10000
    assert (out / "separation.png").stat().st_size > 5000
    assert "CONVERGED" in r.stdout


def test_that_a_run_that_does_not_converge_exits_1(tmp_path):
    out = tmp_path / "out"
    r = run("simulate", str(small_scenario(tmp_path, sim={"dt_s": 0.1, "t_max_s": 100.0})), "--out", str(out),
            "--quiet", "--no-plots")
    assert r.returncode == 1
    assert json.loads((out / "summary.json").read_text())["run"]["converged"] is False


@pytest.mark.parametrize("patch,field", [
    ({"circle": {"radius_m": 50.0}}, "circle.radius_m"),
    ({"airframe": {"v_c_mps": 20.0, "v_min_mps": 8.0, "v_max_mps": 12.0, "omega_max_radps": 0.1, "r_uav_m": 1.5}},
     "airframe.v_c_mps"),
    ({"airframe": {"v_c_mps": 10.0, "v_min_mps": 8.0, "v_max_mps": 12.0, "omega_max_radps": -0.1, "r_uav_m": 1.5}},
     "airframe.omega_max_radps"),
    ({"coordination": {"clearance_c": 2.0, "safety_margin": 5}}, "coordination.safety_margin"),
    ({"uavs": [{"id": 1, "x_m": 0, "y_m": 0}]}, "uavs[0].theta_deg"),
    ({"uavs": [{"id": 1, "x_m": 0, "y_m": 0, "theta_deg": 90, "theta_rad": 1.5708}]}, "uavs[0].theta_deg"),
    ({"uavs": [{"id": 1, "x_m": 0, "y_m": 0, "theta_rad": "north"}]}, "uavs[0].theta_rad"),
    ({"uavs": [{"id": 1, "x_m": 0, "y_m": 0, "theta_deg": 0}, {"id": 1, "x_m": 9, "y_m": 0, "theta_deg": 0}]},
     "uavs[1].id"),
    ({"sim": {"dt_s": 0}}, "sim.dt_s"),
    ({"colour": "red"}, "colour"),
])
def test_that_bad_scenario_files_give_a_one_line_error_naming_the_field_and_exit_2(tmp_path, patch, field):
    out = tmp_path / "out"
    r = run("simulate", str(small_scenario(tmp_path, **patch)), "--out", str(out), "--quiet")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and "fix:" in lines[0]
    assert not (out / "trajectory.csv").exists()


def test_that_broken_yaml_and_missing_files_exit_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("circle: {radius_m: 1000\nuavs: [")
    r = run("simulate", str(bad), "--out", str(tmp_path / "o"), "--quiet")
    assert r.returncode == 2 and "not valid YAML" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = run("simulate", str(tmp_path / "nope.yaml"), "--quiet")
    assert r.returncode == 2 and "no such file" in r.stderr
    r = run("simulate", "--sample-s", "fast")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
