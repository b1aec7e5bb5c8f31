"""``orbit simulate [SCENARIO]``: fly a scenario on the kinematic simulator (paper eq. 1) and write
``trajectory.csv``, ``summary.json``, ``decisions.log``, plots and the table (exit 0 ok, 1 not
converged or a violation, 2 bad input)."""
from __future__ import annotations

import sys

EXIT_OK, EXIT_FAIL = 0, 1


def add_arguments(s) -> None:
    from companion.argcheck import real
    s.add_argument("scenario", nargs="?", default=None,
                   help="scenario YAML (default: the bundled paper scenario, 10 UAVs)")
    s.add_argument("--out", default="out/simulate", help="output directory (default out/simulate)")
    s.add_argument("--sample-s", type=real(0, 1000, lo_open=True, example="0.5"), default=None,
                   help="trajectory sample period, s (default: the scenario's sim.sample_s, 0.5 if unset)")
    s.add_argument("--fixed-speed-mps", type=real(0, 1000, lo_open=True, example="12"), default=None,
                   help="every UAV flies this speed whatever its law asks, as PX4's fixed-wing OFFBOARD "
                        "flies its trim (within the airframe's v_min..v_max)")
    s.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    s.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    from companion.argcheck import out_dir
    from companion.law.params import ConfigError, loop_resonance
    from companion.field.record import BackgroundPlot, print_table, summarize, write_summary, write_trajectory
    from companion.progress import Progress
    from companion.scenario import check_starts, load_scenario

    from .kinematic import simulate

    scenario = load_scenario(args.scenario)
    a = scenario.params.airframe
    fixed = args.fixed_speed_mps
    if fixed is not None and not a.v_min_mps <= fixed <= a.v_max_mps:
        raise ConfigError("--fixed-speed-mps", f"must lie in the airframe's v_min_mps..v_max_mps "
                          f"({a.v_min_mps:g}..{a.v_max_mps:g}), got {fixed:g}", "give the autopilot's trim airspeed")
    for w in check_starts(scenario):
        sys.stderr.write(f"orbit simulate: warning: {w}\n")
    k = loop_resonance(scenario.params, speed_flown=fixed is None)
    if k is not None:
        sys.stderr.write(f"orbit simulate: warning: R_o / R_l = {k} at a fixed speed: a UAV refused at its "
                         "Decision Point can loop in step with the traffic on the circle (README)\n")
    out = out_dir(args.out, "--out")
    n = len(scenario.uavs)
    plotter = None if args.no_plots else BackgroundPlot()   # matplotlib loads while the swarm flies
    with Progress("simulate", scenario.sim.t_max_s, disable=args.quiet) as prog:
        def progress(t_s, n_on):
            prog.update(t_s, f"{n_on}/{n} on circle")

        res = simulate(scenario, sample_s=args.sample_s, progress=progress,    # None: the scenario's
                       fixed_speed_mps=fixed)
    summary = summarize(res.rows, scenario.params, bound_violations=res.bound_violations,
                        min_sep=(res.min_sep_m, res.min_sep_t_s, res.min_sep_pair),
                        violation_steps=res.violation_steps, t_end_s=res.t_end_s)
    summary["run"]["scenario"] = scenario.name
    summary["run"]["source"] = "kinematic"
    summary["run"]["fixed_speed_mps"] = fixed
    if plotter is not None:
        plotter.submit(out, res.rows, scenario.params, summary, scenario.name)
    write_trajectory(out / "trajectory.csv", res.rows)
    write_summary(out / "summary.json", summary)
    (out / "decisions.log").write_text("".join(f"{tr.t_s:9.2f} uav {tr.uav_id:3d} {tr.mode:20s} {tr.reason}\n"
                                               for tr in res.transitions))
    print_table(summary, out)
    if plotter is not None and (err := plotter.wait()) is not None:
        sys.stderr.write(f"orbit simulate: plots not written: {err}\n")
    return EXIT_OK if summary["run"]["ok"] else EXIT_FAIL
