"""The field tools on a recorded JSBSim demo: analyze reproduces the demo's summary from its logs,
replay finds no difference with an unchanged law (and finds them with a changed one)."""
import json
import subprocess
import sys

import pytest


def orbit(*args, timeout=240):
    return subprocess.run([sys.executable, "-m", "companion.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_that_analyze_reproduces_the_demos_summary_from_its_logs(recorded_demo, tmp_path):
    out, r = recorded_demo
    assert r.returncode == 0, r.stdout + r.stderr
    demo = json.loads((out / "summary.json").read_text())["run"]
    a = orbit("analyze", str(out), "--out", str(tmp_path / "a"), "--no-plots")
    assert a.returncode in (0, 1), a.stderr
    got = json.loads((tmp_path / "a" / "summary.json").read_text())["run"]
    for key in ("converged", "t_all_on_circle_s", "min_separation_m", "min_separation_pair",
                "samples_below_safety_distance", "bound_violations", "radius_error_max_m", "n_uav"):
        assert got[key] == demo[key], key
    rep = json.loads((tmp_path / "a" / "analysis.json").read_text())
    assert set(rep["uavs"]) == {"1", "2"}
    for u in rep["uavs"].values():
        assert u["timeline"][-1]["state"] == "ON_CIRCLE"
        assert u["setpoint_lag"] is not None and 0.0 <= u["setpoint_lag"]["lag_s"] <= 3.0
        assert u["peers"]["in_view_fraction"]            # each law saw the other


def test_that_analyze_without_truth_rebuilds_the_trajectory_from_the_companions(recorded_demo, tmp_path):
    out, _ = recorded_demo
    a = orbit("analyze", str(out / "uav1"), str(out / "uav2"), "--out", str(tmp_path / "b"), "--no-plots")
    assert a.returncode in (0, 1), a.stderr
    # uav dirs lie beside truth.csv, so analyze uses it; copy the logs alone to check the fallback
    import shutil
    for u in ("uav1", "uav2"):
        shutil.copytree(out / u, tmp_path / "logs" / u)
    a = orbit("analyze", str(tmp_path / "logs"), "--out", str(tmp_path / "c"), "--no-plots")
    assert a.returncode in (0, 1), a.stderr
    run = json.loads((tmp_path / "c" / "summary.json").read_text())["run"]
    assert run["converged"] and run["n_uav"] == 2 and run["source"] == "companion logs"


def test_that_replay_finds_no_difference_on_the_recorded_demo(recorded_demo):
    out, _ = recorded_demo
    r = orbit("replay", str(out / "uav1"), str(out / "uav2"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 decision(s) differ" in r.stdout


def test_that_replay_finds_the_differences_of_a_changed_law(recorded_demo, tmp_path):
    out, _ = recorded_demo
    lines = (out / "uav1" / "inputs.jsonl").read_text().splitlines()
    changed = []
    for line in lines:
        rec = json.loads(line)
        if "engage" in rec:
            rec["params"]["coordination"]["k_heading_radps"] *= 2.0   # a different law
        changed.append(json.dumps(rec))
    (tmp_path / "inputs.jsonl").write_text("\n".join(changed) + "\n")
    r = orbit("replay", str(tmp_path))
    assert r.returncode == 1 and "differ" in r.stdout


def test_that_replay_and_analyze_refuse_a_directory_without_logs(tmp_path):
    for cmd in ("replay", "analyze"):
        r = orbit(cmd, str(tmp_path))
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def test_that_analyze_refuses_a_ulog_that_is_not_one_or_of_an_unknown_uav(recorded_demo, tmp_path):
    """--ulog ID=PATH: a file that is not a PX4 ULog, or a UAV with no companion log, is bad input
    (exit 2, one line naming --ulog), not a crash."""
    out, _ = recorded_demo
    junk, torn = tmp_path / "junk.ulg", tmp_path / "torn.ulg"
    junk.write_bytes(b"not a flight log\n" * 64)
    torn.write_bytes(b"ULog\x01\x12\x35" + bytes(range(256)) * 4)      # the magic, then nothing PX4 wrote
    for uid, f in (("1", junk), ("2", torn), ("7", junk)):
        a = orbit("analyze", str(out), "--ulog", f"{uid}={f}", "--out", str(tmp_path / uid), "--no-plots",
                  "--quiet")
        assert a.returncode == 2, a.stdout + a.stderr
        line = a.stderr.strip()
        assert len(line.splitlines()) == 1 and "--ulog" in line and "Traceback" not in a.stderr
