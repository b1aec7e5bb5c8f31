"""The go/no-go calculator against hand-computed cases."""
import math
import subprocess
import sys

import pytest
import yaml

from companion.field.envelope import envelope
from tests.helpers import paper_params


def test_paper_parameters_in_calm_air_by_hand():
    e = envelope(paper_params(), 0.0, 45.0)
    assert e["go"]
    assert e["bank_loiter_downwind_deg"] == pytest.approx(5.82, abs=0.01)     # atan(10^2 / (g 100)); paper: 5.8
    assert e["bank_circle_downwind_deg"] == pytest.approx(0.584, abs=0.001)   # atan(10^2 / (g 1000))
    assert e["ground_speed_margin_mps"] == pytest.approx(8.0)
    assert e["max_wind_loiter_mps"] == pytest.approx(0.0)    # R_l = v_c / omega_max leaves no room for wind
    assert e["max_wind_mps"] == pytest.approx(0.0)


def test_a_design_wind_of_2_mps_by_hand():
    p = paper_params(design_wind_mps=2.0)
    assert p.r_l_m == pytest.approx(120.0)
    e = envelope(p, 2.0, 45.0)
    assert e["go"]
    assert e["bank_loiter_downwind_deg"] == pytest.approx(math.degrees(math.atan(144.0 / (9.80665 * 120.0))))
    assert e["max_wind_bank_mps"] == pytest.approx(math.sqrt(9.80665 * 120.0) - 10.0)
    assert e["max_wind_mps"] == pytest.approx(2.0)
    assert not envelope(p, 2.5, 45.0)["go"]                   # past the loiter sizing
    assert not envelope(p, 2.0, 6.0)["go"]                    # a 6 deg roll limit is too low


def test_the_cli_says_go_or_no_go_with_the_exit_status(tmp_path):
    from companion.scenario import load_scenario
    sc = load_scenario().raw
    sc["coordination"] = {"clearance_c": 2.0, "design_wind_mps": 2.0, "nominal_turn_fraction": 1.0}
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(sc))
    cmd = [sys.executable, "-m", "companion.cli", "envelope", str(f)]
    r = subprocess.run(cmd + ["--wind-mps", "1.5"], capture_output=True, text=True)
    assert r.returncode == 0 and "GO" in r.stdout
    r = subprocess.run(cmd + ["--wind-mps", "4"], capture_output=True, text=True)
    assert r.returncode == 1 and "NO-GO" in r.stdout and "design_wind_mps" in r.stdout
    r = subprocess.run(cmd + ["--wind-mps", "-1"], capture_output=True, text=True)
    assert r.returncode == 2 and "--wind-mps" in r.stderr


def test_that_the_nominal_turn_fraction_sizes_the_loiters_and_leaves_wind_margin_by_hand():
    p = paper_params(nominal_turn_fraction=0.8)
    assert p.omega_nom_radps == pytest.approx(0.08)
    assert p.r_l_m == pytest.approx(125.0)                   # 10 / 0.08
    e = envelope(p, 0.0, 45.0)
    assert e["max_wind_loiter_mps"] == pytest.approx(2.5)    # 0.1 * 125 - 10: the reserve, as wind margin
    assert e["max_wind_mps"] == pytest.approx(2.0)          # now the speed bounds (12 - 10) limit, not the loiter


def test_the_cli_names_px4s_roll_limit_and_its_fixed_offboard_airspeed(tmp_path):
    from companion.scenario import load_scenario
    sc = load_scenario().raw
    sc["coordination"] = {"clearance_c": 2.0, "design_wind_mps": 2.0, "nominal_turn_fraction": 1.0}
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(sc))
    cmd = [sys.executable, "-m", "companion.cli", "envelope", str(f), "--wind-mps", "1.5"]
    ap = subprocess.run(cmd, capture_output=True, text=True)
    px4 = subprocess.run(cmd + ["--autopilot", "px4"], capture_output=True, text=True)
    assert "ROLL_LIMIT_DEG" in ap.stdout and "roll limit (ROLL_LIMIT_DEG) 45 deg" in ap.stdout
    assert "roll limit (FW_R_LIM) 50 deg" in px4.stdout and "FW_AIRSPD_TRIM" in px4.stdout
    assert "FW_AIRSPD_TRIM" not in ap.stdout
    # the same roll limit gives the same figures whichever autopilot names it
    same = subprocess.run(cmd + ["--autopilot", "px4", "--roll-limit-deg", "45"], capture_output=True, text=True)
    assert same.stdout.split("maximum wind:")[1].split("(")[0] == ap.stdout.split("maximum wind:")[1].split("(")[0]


def test_fast_is_no_go_in_a_wind_above_its_design_wind_and_paper_is_not(tmp_path):
    """``fast``'s rules 9 and 10 take ground speeds within [v_min - W, v_max + W], W the design wind:
    a stronger wind voids their margin, so the envelope says NO-GO and names the key; the paper's law,
    with the same airframe and wind, is GO (its loiters have the margin)."""
    from companion.scenario import load_scenario
    sc = load_scenario().raw
    sc["coordination"] = {"clearance_c": 2.0, "nominal_turn_fraction": 0.8}        # design wind 0: R_l 125 m
    assert envelope(paper_params(nominal_turn_fraction=0.8), 1.5, 45.0)["go"]
    fast = paper_params(nominal_turn_fraction=0.8, strategy="fast")
    e = envelope(fast, 1.5, 45.0)
    assert not e["go"] and e["max_wind_mps"] == pytest.approx(0.0)
    assert [name for name, *_, ok in e["checks"] if not ok] == ["wind, for fast's rules 9 and 10 (m/s)"]
    windy = paper_params(nominal_turn_fraction=0.8, strategy="fast", design_wind_mps=1.5)
    assert envelope(windy, 1.5, 45.0)["go"] and envelope(windy, 1.5, 45.0)["max_wind_mps"] == pytest.approx(1.5)
    sc["coordination"]["strategy"] = "fast"
    f = tmp_path / "fast.yaml"
    f.write_text(yaml.safe_dump(sc))
    r = subprocess.run([sys.executable, "-m", "companion.cli", "envelope", str(f), "--wind-mps", "1.5"],
                       capture_output=True, text=True)
    assert r.returncode == 1 and "NO-GO" in r.stdout and "design_wind_mps >= 1.5" in r.stdout, r.stdout
