"""The bundled PX4 scenario flown on the kinematic simulator as PX4 flies it (no PX4 needed).

PX4 1.15's fixed-wing OFFBOARD holds its trim airspeed whatever the law asks (sitl/px4/README.md), so a
UAV refused at its Decision Point loops in a fixed ``2 pi R_l / v_c``. With ``R_o = 2 R_l`` that is half
the circle's period: two UAVs about half a circle apart on the circle bring one of them into the
clearance arc at every return, for ever, in ``paper`` and ``fast`` alike (fast's loop speed, rule 3,
breaks the cycle only where the speed is flown). The bundled scenario had ``R_o = 2 R_l`` until
2026-12-24; a CI run of the fast PX4 test looped so. Its ``R_o`` now keeps clear of that.
"""
from __future__ import annotations

import copy
import math
import random
from pathlib import Path

import pytest
import yaml

from companion.law.params import loop_resonance
from companion.scenario import parse_scenario
from sitl.kinematic import simulate

BUNDLED = Path(__file__).resolve().parent.parent / "sitl" / "px4" / "scenarios" / "px4_3uav.yaml"
T_MAX_S = 700.0        # the PX4 tests' --t-max-s


def _starts(seed: int, radius_m: float | None = None, strategy: str = "paper") -> dict:
    """The bundled scenario, its starts moved up to 150 m and turned anywhere (as the takeoffs and the
    climb-outs leave them), seeded."""
    d = copy.deepcopy(yaml.safe_load(BUNDLED.read_text()))
    r = random.Random(seed)
    for u in d["uavs"]:
        u["x_m"] += r.uniform(-150.0, 150.0)
        u["y_m"] += r.uniform(-150.0, 150.0)
        u["theta_deg"] = r.uniform(0.0, 360.0)
    d.setdefault("coordination", {})["strategy"] = strategy
    if radius_m is not None:
        d["circle"]["radius_m"] = radius_m
    return d


def _fly(d: dict, fixed: bool):
    sc = parse_scenario(d)
    res = simulate(sc, record=False, t_max_s=T_MAX_S,
                   fixed_speed_mps=sc.params.airframe.v_c_mps if fixed else None)
    on = {tr.uav_id for tr in res.transitions if tr.mode == "ON_CIRCLE"}
    return sc, res, len(on) == len(sc.uavs)


def test_the_loop_resonance_check_and_the_bundled_px4_scenario_clear_of_it():
    sc = parse_scenario(yaml.safe_load(BUNDLED.read_text()))
    assert loop_resonance(sc.params) is None          # R_o = 2.5 R_l
    for r_o, k in ((200.0, 2), (195.0, 2), (205.0, 2), (189.0, None), (211.0, None), (300.0, 3),
                     (250.0, None), (100.0, 1), (1000.0, None)):
        assert loop_resonance(parse_scenario(_starts(0, radius_m=r_o)).params) == k, r_o


@pytest.mark.parametrize("strategy", ["paper", "fast"])
def test_the_bundled_px4_scenario_converges_at_px4s_fixed_speed(strategy):
    for seed in range(25):
        sc, res, converged = _fly(_starts(seed, strategy=strategy), fixed=True)
        assert converged, (strategy, seed, [(t.uav_id, round(t.t_s, 1), t.reason) for t in res.transitions][-4:])
        assert res.violation_steps == 0 and res.min_sep_m >= sc.params.safety_distance_m, (strategy, seed)
        assert res.bound_violations == 0, (strategy, seed)


def test_at_twice_the_loiter_radius_a_fixed_speed_loops_in_step_with_the_traffic():
    """What the old radius did (the control: the simulator's fixed speed is what makes the difference)."""
    for strategy, seed in (("paper", 2), ("fast", 21)):
        d = _starts(seed, radius_m=200.0, strategy=strategy)
        sc, res, converged = _fly(d, fixed=True)
        assert sc.params.circle.radius_m == pytest.approx(2.0 * sc.params.r_l_m)
        assert not converged, (strategy, seed)
        refusals = [t for t in res.transitions if t.reason.startswith("decision point: clearance blocked")]
        gaps = [b.t_s - a.t_s for a, b in zip(refusals, refusals[1:]) if a.uav_id == b.uav_id]
        loop_s = 2.0 * math.pi * sc.params.r_l_m / sc.params.airframe.v_c_mps
        assert len(gaps) >= 5 and all(abs(g - loop_s) < 0.5 for g in gaps[-5:]), (strategy, gaps, loop_s)
    # fast with its speeds flown (as on ArduPlane) breaks the same cycle by its loop speed (rule 3)
    assert _fly(_starts(21, radius_m=200.0, strategy="fast"), fixed=False)[2]


def test_a_companion_whose_autopilot_flies_its_trim_warns_of_the_resonance(tmp_path):
    """A real companion over UDP on 127.0.0.1 against the scripted ArduPlane, its circle ``2 R_l``: with
    ``fast``, no warning while the autopilot flies the commanded speed; told it does not (PX4 OFFBOARD),
    the warning names the ratio and the fix, once. (``paper`` flies ``v_c`` everywhere: it warns on any
    autopilot.)"""
    from dataclasses import replace

    from sitl.scripted_autopilot import ScriptedAutopilot
    from tests.helpers import wait_until
    from tests.test_link_hardening import Running, swarm_dict

    with ScriptedAutopilot() as ap:
        swarm = swarm_dict(ap.uri)
        from companion.vehicle import parse_vehicle_config
        swarm["mission"]["radius_m"] = 2.0 * parse_vehicle_config(swarm, 1).params.r_l_m
        swarm["coordination"] = {**swarm["coordination"], "strategy": "fast"}
        run = Running(ap, tmp_path / "log", swarm)
        try:
            assert wait_until(lambda: run.comp.law is not None and run.comp.ticks >= 5, 10.0), "never engaged"
            info = run.comp.ap.info
            assert info.speed_commandable and not [d for d in run.events("warning") if "R_o / R_l" in d["reason"]]
            run.comp.handle("ready", replace(info, speed_commandable=False), 0.0)
        finally:
            run.stop()
    said = [d["reason"] for d in run.events("warning") if "R_o / R_l" in d["reason"]]
    assert len(said) == 1 and "R_o / R_l = 2" in said[0] and "5 %" in said[0], said


def test_orbit_simulate_flies_a_fixed_speed_and_refuses_one_outside_the_airframe(tmp_path):
    """The real CLI: ``--fixed-speed-mps`` flies the resonant case of the test above as PX4 would (it
    loops, exit 1, and says why it may); without it ``fast`` gets in; outside ``v_min..v_max`` it is bad
    input (exit 2, one line naming the flag, nothing flown)."""
    import json
    import subprocess
    import sys
    d = _starts(21, radius_m=200.0, strategy="fast")
    d["sim"]["t_max_s"] = T_MAX_S
    cfg = tmp_path / "resonant.yaml"
    cfg.write_text(yaml.safe_dump(d))

    def orbit(*extra):
        return subprocess.run([sys.executable, "-m", "companion.cli", "simulate", str(cfg), "--no-plots", "--quiet",
                               *extra], capture_output=True, text=True, timeout=120)

    r = orbit("--out", str(tmp_path / "fixed"), "--fixed-speed-mps", "12")
    s = json.loads((tmp_path / "fixed" / "summary.json").read_text())["run"]
    assert r.returncode == 1 and not s["converged"] and s["fixed_speed_mps"] == 12.0, r.stderr
    assert "R_o / R_l = 2 at a fixed speed" in r.stderr
    r = orbit("--out", str(tmp_path / "flown"))
    assert r.returncode == 0 and "R_o / R_l" not in r.stderr, r.stderr
    r = orbit("--out", str(tmp_path / "bad"), "--fixed-speed-mps", "50")
    assert r.returncode == 2 and not (tmp_path / "bad").exists()
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "--fixed-speed-mps" in line and "10..13.5" in line, line
