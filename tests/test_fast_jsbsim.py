"""The ``fast`` strategy flown on second-order dynamics: the bundled 3-UAV scenario through the real
``orbit demo`` CLI (``--strategy fast``), on JSBSim with the ArduPlane imitation and, when
``ORBIT_ARDUPLANE`` names a binary, on the real ArduPlane SITL. Every companion is a real process
reading the strategy from its swarm file; the checks read the SITL truth (summary.json) and the
companions' own decision logs."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

SCENARIO = Path(__file__).resolve().parents[1] / "configs" / "scenarios" / "sitl_fast3.yaml"
#: sitl_fast3 with UAV 3 where no speed on its radial line meets a free slot: rule 8 steers it
STEER = SCENARIO.with_name("sitl_fast3_steer.yaml")
BIN = os.environ.get("ORBIT_ARDUPLANE")
needs_arduplane = pytest.mark.skipif(not BIN or not Path(BIN).is_file(),
                                     reason="ORBIT_ARDUPLANE is unset or not a file (an ArduPlane SITL binary)")


def fly_fast(out: Path, *extra: str, scenario: Path = SCENARIO):
    r = subprocess.run([sys.executable, "-m", "companion.cli", "demo", str(scenario), "--strategy", "fast",
                        "--speedup", "10", "--settle-s", "20", "--no-plots", "--quiet", "--out", str(out), *extra],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    return json.loads((out / "summary.json").read_text())["run"]


def transitions(out: Path, uid: int) -> list[dict]:
    lines = (out / f"uav{uid}" / "decisions.jsonl").read_text().splitlines()
    return [d for d in map(json.loads, lines) if d["event"] == "transition"]


def check_converged_and_separated(out: Path, run: dict) -> None:
    assert run["strategy"] == "fast" and run["source"].endswith("+companions")
    assert yaml.safe_load((out / "swarm.yaml").read_text())["coordination"]["strategy"] == "fast"
    assert run["converged"] and run["ok"] and run["companions_died"] == []
    assert run["samples_below_safety_distance"] == 0
    assert run["min_separation_m"] >= run["safety_distance_m"], run
    assert run["bound_violations"] == 0
    # the arrival swings by less than s: fast's arcs are flown with the airframe's turn authority left
    # (sitl.scaling.for_airframe; at fast_arc_turn_fraction 0.96 ArduPlane arrived 17 m inside the circle)
    assert run["radius_error_max_m"] < run["safety_distance_m"], run
    for uid in (1, 2, 3):     # every companion's FSM ended on the circle, by the law's own account
        assert transitions(out, uid)[-1]["mode"] == "ON_CIRCLE", transitions(out, uid)[-3:]


def test_that_fast_flies_three_uavs_onto_the_circle_on_jsbsim_without_a_separation_breach(tmp_path):
    out = tmp_path / "out"
    run = fly_fast(out)
    check_converged_and_separated(out, run)
    # the companions flew fast's rules, not the paper's: a shorter (left) start turn is fast-only
    reasons = [d["reason"] for uid in (1, 2, 3) for d in transitions(out, uid)]
    assert any("left turn" in r for r in reasons), reasons


@needs_arduplane
def test_that_fast_flies_three_uavs_onto_the_circle_on_real_arduplane(tmp_path):
    out = tmp_path / "out"
    check_converged_and_separated(out, fly_fast(out, "--autopilot", "arduplane", "--arduplane", BIN))


def test_that_an_unknown_demo_strategy_is_one_line_exit_2_and_nothing_flown(tmp_path):
    r = subprocess.run([sys.executable, "-m", "companion.cli", "demo", str(SCENARIO), "--strategy", "fastest",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "--strategy" in r.stderr and "paper, fast" in r.stderr
    assert not (tmp_path / "o").exists()


@needs_arduplane
def test_that_a_cruise_rule_8_may_steer_on_real_arduplane_still_arrives_within_s_of_the_circle(tmp_path):
    # the takeoffs shift the starts, so UAV 3 steers in some runs only (up to 0.78-1.41 rad in 3 of 5):
    # steered, it began its final turn up to 9 deg off inbound, and ending that turn on psi of turn
    # rather than on the tangent swung it 14.4 m outside the circle (s = 10 m)
    out = tmp_path / "out"
    check_converged_and_separated(out, fly_fast(out, "--autopilot", "arduplane", "--arduplane", BIN, scenario=STEER))
