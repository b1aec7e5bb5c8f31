"""``orbit campaign``: the real CLI on small campaigns (tens of swarms, seconds), local pool and Dask."""
import csv
import json
import math

import pytest

from companion.cli import main
from sitl.campaign import make_cases, make_spec, run_case


def _rows(out):
    with open(out / "runs.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_a_random_campaign_flies_checks_and_scores_every_swarm(tmp_path, capsys):
    out = tmp_path / "c"
    rc = main(["campaign", "--runs", "12", "--seed", "5", "--n", "2-6", "--workers", "2", "--quiet", "--out", str(out)])
    rows = _rows(out)
    summary = json.loads((out / "summary.json").read_text())
    assert len(rows) == 12 and summary["runs"] == 12
    assert [int(r["case"]) for r in rows] == list(range(12))
    for r in rows:
        assert r["status"] in ("ok", "deadlock", "timeout", "separation", "bounds"), r["error"]
        n, cap = int(r["n"]), int(r["n_cap"])
        assert 2 <= n <= 6 and n <= 0.6 * cap
        assert 300 <= float(r["radius_m"]) <= 2500 and 8 <= float(r["v_c_mps"]) <= 30
        assert 0.06 <= float(r["omega_max_radps"]) <= 0.3 and 1.5 <= float(r["clearance_c"]) <= 3
        assert 3 <= float(r["safety_distance_m"]) <= 30
        if r["ok"] == "True":
            assert r["converged"] == "True" and int(r["violation_steps"]) == 0 and int(r["bound_violations"]) == 0
            assert float(r["min_sep_m"]) >= float(r["safety_distance_m"])
            # the law can't beat a bound that ignores everyone else
            assert float(r["ratio"]) >= 1.0
            assert float(r["ratio"]) == pytest.approx(float(r["t_all_s"]) / float(r["bound_s"]), rel=1e-4)
    ok = sum(r["ok"] == "True" for r in rows)
    assert summary["ok"] == ok and rc == (0 if ok == 12 else 1)
    ratios = sorted(float(r["ratio"]) for r in rows if r["ratio"])
    assert summary["ratio_max"] == pytest.approx(ratios[-1], rel=1e-4)
    for png in ("ratio_hist.png", "min_separation.png", "nmax_vs_c.png"):
        assert (out / png).stat().st_size > 5000
    assert "swarms/min" in capsys.readouterr().out
    # the same figures again from the table alone
    assert main(["campaign", "--report", str(out / "runs.csv"), "--no-plots", "--out", str(tmp_path / "r")]) == rc
    again = json.loads((tmp_path / "r" / "summary.json").read_text())
    for key in ("runs", "ok", "converged", "deadlocks", "runs_below_safety_distance", "runs_with_bound_violations"):
        assert again[key] == summary[key]
    assert again["ratio_median"] == pytest.approx(summary["ratio_median"], rel=1e-5)


def test_a_case_written_as_a_scenario_flies_in_orbit_simulate_as_it_flew_in_the_campaign(tmp_path, capsys):
    """``--scenario-of K`` writes case K's swarm (law settings, starts, step, t_max) as a scenario file;
    the real ``orbit simulate`` flies it to the campaign row's figures, bit for bit (headings included:
    a heading degrees cannot carry exactly is written in radians)."""
    spec = ["--runs", "8", "--seed", "3", "--n", "3-6", "--strategy", "fast", "--quiet"]
    assert main(["campaign", *spec, "--no-plots", "--out", str(tmp_path / "c")]) in (0, 1)
    rows = {int(r["case"]): r for r in _rows(tmp_path / "c")}
    worst = max((k for k in rows if rows[k]["ratio"]), key=lambda k: float(rows[k]["ratio"]))
    assert main(["campaign", *spec, "--scenario-of", str(worst), "--out", str(tmp_path / "x")]) == 0
    path = tmp_path / "x" / f"case_{worst}.yaml"
    assert str(path) in capsys.readouterr().out
    text = path.read_text()
    assert "strategy: fast" in text and f"orbit simulate {path}" in text
    assert main(["simulate", str(path), "--no-plots", "--quiet", "--out", str(tmp_path / "s")]) == 0
    run = json.loads((tmp_path / "s" / "summary.json").read_text())["run"]
    r = rows[worst]
    assert run["n_uav"] == int(r["n"]) and run["converged"]
    ons = {u["id"]: u["t_on_circle_s"] for u in json.loads((tmp_path / "s" / "summary.json").read_text())["uavs"]}
    assert run["t_all_on_circle_s"] == pytest.approx(float(r["t_all_s"]), abs=1e-3)     # (the row: 3 decimals)
    assert max(ons, key=ons.get) == int(r["last_id"])
    assert run["min_separation_m"] == pytest.approx(float(r["min_sep_m"]), abs=1e-3)


def test_a_time_limit_stops_the_campaign_and_reports_what_was_flown(tmp_path):
    out = tmp_path / "t"
    rc = main(["campaign", "--runs", "40", "--seed", "2", "--n", "2-3", "--workers", "2", "--time-limit-s", "0.01",
               "--quiet", "--no-plots", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    rows = _rows(out)
    assert 0 < len(rows) < 40 and summary["runs"] == len(rows) and summary["cases_planned"] == 40
    assert summary["stopped_at_time_limit"] is True
    assert rc == (0 if summary["ok"] == len(rows) else 1)


def test_cases_are_deterministic_and_a_run_is_reproducible():
    spec = make_spec({"runs": 4, "seed": 9, "n": "2-5"})
    a, b = make_cases(spec), make_cases(spec)
    assert a == b and len({c["seed"] for c in a}) == 4
    assert make_cases(make_spec({"runs": 4, "seed": 10, "n": "2-5"})) != a
    r1, r2 = run_case(a[0]), run_case(a[0])
    r1.pop("wall_s"), r2.pop("wall_s")
    assert r1 == r2


def test_a_yaml_sweep_flies_every_combination(tmp_path):
    spec = tmp_path / "sweep.yaml"
    spec.write_text("runs: 2\nseed: 3\nn: 3\nclearance_c: [1.5, 3.0]\nradius_m: [800, 1200]\n"
                    "v_c_mps: 10\nomega_max_radps: 0.1\nsafety_distance_m: 10\n")
    out = tmp_path / "s"
    rc = main(["campaign", str(spec), "--workers", "1", "--quiet", "--no-plots", "--out", str(out)])
    rows = _rows(out)
    combos = sorted((float(r["clearance_c"]), float(r["radius_m"])) for r in rows)
    assert combos == sorted([(c, rr) for c in (1.5, 3.0) for rr in (800.0, 1200.0)] * 2)
    assert all(int(r["n"]) == 3 for r in rows)
    assert rc == (0 if all(r["ok"] == "True" for r in rows) else 1)


@pytest.mark.parametrize("argv,flag", [
    (["--strategy", "quick"], "--strategy"),
    (["--n", "1-4"], "--n"),
    (["--radius-m", "900-300"], "--radius-m"),
    (["--clearance-c", "abc"], "--clearance-c"),
    (["--runs", "0"], "--runs"),
    (["--workers", "0"], "--workers"),
    (["--scheduler", "localhost"], "--scheduler"),
    (["--time-limit-s", "-5"], "--time-limit-s"),
    (["--safety-distance-m", "2"], "--safety-distance-m"),     # below 2 r_uav: no valid law
    (["--fast-traffic-reach", "0.5"], "--fast-traffic-reach"),  # rule 3 never sees less than the detection range
    (["--scenario-of", "3"], "--scenario-of"),                  # the 3 runs are cases 0..2
    (["--n", "12", "--radius-m", "300", "--clearance-c", "3", "--v-c-mps", "10", "--omega-max-radps", "0.1"], "--n"),   # more than the circle can take
])
def test_bad_input_is_one_line_naming_the_flag_exit_2_nothing_flown(tmp_path, capsys, argv, flag):
    out = tmp_path / "bad"
    assert main(["campaign", "--runs", "3", "--quiet", "--out", str(out)] + argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and flag in err
    assert not out.exists()


def test_an_output_folder_that_is_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["campaign", "--runs", "2", "--quiet", "--out", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--out" in err and f.read_text() == "x"


def test_a_bad_yaml_key_names_the_key(tmp_path, capsys):
    spec = tmp_path / "bad.yaml"
    spec.write_text("runs: 2\nradius: 900\n")
    assert main(["campaign", str(spec), "--quiet", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "radius" in err and "radius_m" in err


def test_the_same_campaign_on_a_dask_cluster_gives_the_same_rows(tmp_path):
    distributed = pytest.importorskip("distributed", reason="dask[distributed] is not installed")
    args = ["--runs", "6", "--seed", "21", "--n", "2-4", "--quiet", "--no-plots"]
    assert main(["campaign", *args, "--workers", "1", "--out", str(tmp_path / "local")]) in (0, 1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp://",
                                  host="127.0.0.1", scheduler_port=0, dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        assert main(["campaign", *args, "--scheduler", cluster.scheduler_address,
                     "--out", str(tmp_path / "dask")]) in (0, 1)
    local, dask = _rows(tmp_path / "local"), _rows(tmp_path / "dask")
    assert len(dask) == 6
    for a, b in zip(local, dask):
        a.pop("wall_s"), b.pop("wall_s")
        assert a == b
    summary = json.loads((tmp_path / "dask" / "summary.json").read_text())
    assert summary["scheduler"].startswith("tcp://127.0.0.1:") and math.isfinite(summary["wall_s"])


def test_a_strategy_sweep_flies_the_same_swarms_and_paper_is_unchanged_beside_fast(tmp_path):
    """--strategy paper,fast: every swarm twice, consecutive cases with the same parameters and
    starts; the paper rows are those of a paper-only campaign (same decisions, same figures)."""
    both = make_cases(make_spec({"runs": 3, "seed": 5, "n": "2-4", "strategy": "paper,fast"}))
    alone = make_cases(make_spec({"runs": 3, "seed": 5, "n": "2-4"}))
    assert [c["strategy"] for c in both] == ["paper", "fast"] * 3
    key = [k for k in alone[0] if k not in ("case", "strategy")]
    for i, c in enumerate(alone):
        assert {k: both[2 * i][k] for k in key} == {k: c[k] for k in key} == {k: both[2 * i + 1][k] for k in key}
    out = tmp_path / "both"
    rc = main(["campaign", "--runs", "3", "--seed", "5", "--n", "2-4", "--strategy", "paper,fast", "--workers", "1",
               "--quiet", "--no-plots", "--out", str(out)])
    rows = _rows(out)
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["by_strategy"]) == {"paper", "fast"}
    for i, c in enumerate(alone):
        r = run_case(c)
        paper = rows[2 * i]
        assert paper["strategy"] == "paper" and float(paper["t_all_s"]) == pytest.approx(r["t_all_s"], rel=1e-5)
        assert float(paper["min_sep_m"]) == pytest.approx(r["min_sep_m"], rel=1e-5)
    assert rc == (0 if all(r["ok"] == "True" for r in rows) else 1)


def test_each_row_says_what_its_last_uav_waited_for_and_alone_how_long_it_would_have_taken(tmp_path, capsys):
    """The columns that split a swarm's time into the law's own path and the waiting: the UAV that
    joined last, its loops and why it began the first (every run); with ``--alone`` each UAV flown
    without peers, the slowest of them against the bound, and the time the swarm lost to waiting."""
    out = tmp_path / "a"
    rc = main(["campaign", "--runs", "8", "--seed", "4", "--n", "3-6", "--strategy", "paper", "--alone",
               "--workers", "2", "--quiet", "--no-plots", "--out", str(out)])
    rows = _rows(out)
    summary = json.loads((out / "summary.json").read_text())
    assert rc in (0, 1) and len(rows) == 8
    for r in rows:
        if r["converged"] != "True":
            continue
        assert 1 <= int(r["last_id"]) <= int(r["n"])
        assert float(r["last_join_s"]) == pytest.approx(float(r["t_all_s"]))
        assert (r["last_wait"] == "") == (int(r["last_loops"]) == 0)
        assert r["last_wait"] in ("", "clearance", "corridor")
        assert int(r["last_loops"]) <= int(r["ca_loops"])
        alone_s = float(r["ratio_alone"]) * float(r["bound_s"])
        assert float(r["wait_s"]) == pytest.approx(float(r["t_all_s"]) - alone_s, abs=1e-2)
        assert 0.9 < float(r["ratio_alone"]) < 3.0
    # the paper's law waits in most swarms (it loops right at the start and yields on its corridor)
    assert sum(int(r["last_loops"]) > 0 for r in rows) >= 1
    tail = [r for r in rows if r["ratio"] and float(r["ratio"]) > 1.6]
    assert summary["tail_runs"] == len(tail) == sum(summary["tail_last_waited_for"].values())
    assert summary["runs_alone_beyond_tail_ratio"] == sum(float(r["ratio_alone"]) > 1.6 for r in rows if r["ratio_alone"])
    # the ratio by crowding, N over the clearance capacity: the bands split the swarms flown
    bands = summary["by_crowding"]
    flown = [r for r in rows if r["ratio"]]
    assert sum(b["runs"] for b in bands) == len(flown) and sum(b["beyond_tail_ratio"] for b in bands) == len(tail)
    for b in bands:
        hi = b["n_over_cap_to"] or float("inf")
        xs = [float(r["ratio"]) for r in flown if b["n_over_cap_from"] <= int(r["n"]) / int(r["n_cap"]) < hi]
        assert b["runs"] == len(xs)
        assert b["ratio_max"] == (pytest.approx(max(xs), abs=1e-5) if xs else None)    # (the CSV rounds)
    printed = capsys.readouterr().out
    assert "waited for" in printed and "alone" in printed and "N / capacity" in printed
    # without --alone the two columns stay empty and nothing extra is flown
    main(["campaign", "--runs", "2", "--seed", "4", "--n", "3-6", "--quiet", "--no-plots", "--out", str(tmp_path / "b")])
    assert all(r["ratio_alone"] == "" and r["wait_s"] == "" for r in _rows(tmp_path / "b"))


def test_a_bad_alone_setting_names_it(tmp_path, capsys):
    spec = tmp_path / "bad.yaml"
    spec.write_text("runs: 2\nalone: maybe\n")
    assert main(["campaign", str(spec), "--quiet", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "alone" in err and not (tmp_path / "o").exists()
