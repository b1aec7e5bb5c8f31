"""``orbit``: the project's command line. Exit status: 0 ok, 1 ran but failed (not converged or a
violation), 2 bad input (one-line error on stderr naming the field and the fix)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .params import ConfigError

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, like every other bad input
        sys.stderr.write(f"orbit: error: {message} (fix: see 'orbit {self.prog.split()[-1]} --help')\n")
        sys.exit(EXIT_BAD_INPUT)


def _simulate(args) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from sitl.kinematic import simulate
    from sitl.record import plot, summarize, write_summary, write_trajectory
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    console = Console(stderr=True)
    t_max = scenario.sim.t_max_s
    with Progress(TextColumn("[bold]simulate[/] {task.description}"), BarColumn(),
                  TextColumn("t={task.completed:>6.0f}/{task.total:.0f} s"), TimeElapsedColumn(),
                  console=console, transient=True, disable=args.quiet) as prog:
        task = prog.add_task(scenario.name, total=t_max)

        def progress(t_s, n_on):
            prog.update(task, completed=t_s, description=f"{scenario.name}: {n_on}/{len(scenario.uavs)} on circle")

        res = simulate(scenario, sample_s=args.sample_s, progress=progress)
    summary = summarize(res.rows, scenario.params, bound_violations=res.bound_violations,
                        min_sep=(res.min_sep_m, res.min_sep_t_s, res.min_sep_pair),
                        violation_steps=res.violation_steps, t_end_s=res.t_end_s)
    summary["run"]["scenario"] = scenario.name
    summary["run"]["source"] = "kinematic"
    write_trajectory(out / "trajectory.csv", res.rows)
    write_summary(out / "summary.json", summary)
    (out / "decisions.log").write_text("".join(f"{tr.t_s:9.2f} uav {tr.uav_id:3d} {tr.mode:20s} {tr.reason}\n"
                                               for tr in res.transitions))
    if not args.no_plots:
        plot(out, res.rows, scenario.params, summary, scenario.name)
    print_table(summary, out)
    return EXIT_OK if summary["run"]["ok"] else EXIT_FAIL


def print_table(summary: dict, out: Path | None = None) -> None:
    """The one-screen result table."""
    from rich.console import Console
    from rich.table import Table

    run = summary["run"]
    t = Table(title=f"{run.get('scenario', '')} ({run.get('source', '')})", title_justify="left")
    for col in ("UAV", "on circle at (s)", "CA loops", "initial loiter (s)", "cruise (s)",
                "coll. avoid. (s)", "final appr. (s)"):
        t.add_column(col, justify="right")
    for u in summary["uavs"]:
        ts = u["time_in_state_s"]
        t.add_row(str(u["id"]), "-" if u["t_on_circle_s"] is None else f"{u['t_on_circle_s']:.1f}",
                  str(u["ca_loops"]), f"{ts['INITIAL_LOITER']:.0f}", f"{ts['CRUISE']:.0f}",
                  f"{ts['COLLISION_AVOIDANCE']:.0f}", f"{ts['FINAL_APPROACH']:.0f}")
    c = Console()
    c.print(t)
    ms = run["min_separation_m"]
    c.print(f"all on circle at: {run['t_all_on_circle_s'] if run['t_all_on_circle_s'] is not None else 'never'} s   "
            f"min separation: {ms} m at t={run['min_separation_t_s']} s (UAVs {run['min_separation_pair']})   "
            f"safety distance: {run['safety_distance_m']} m")
    c.print(f"samples below safety distance: {run['samples_below_safety_distance']}   "
            f"bound violations: {run['bound_violations']}   radius error on circle: max {run['radius_error_max_m']} m, "
            f"rms {run['radius_error_rms_m']} m   smallest gap on circle: {run['min_gap_on_circle_m']} m")
    verdict = "[green]CONVERGED, no violation[/]" if run["ok"] else "[red]NOT OK[/] (not converged or a violation)"
    c.print(verdict + (f"   outputs: {out}/" if out else ""))


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="orbit", description=__doc__.split("\n")[0].strip() if __doc__ else None)
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("simulate", help="fly a scenario on the kinematic simulator (paper eq. 1)")
    s.add_argument("scenario", nargs="?", default=None,
                   help="scenario YAML (default: the bundled paper scenario, 10 UAVs)")
    s.add_argument("--out", default="out/simulate", help="output directory (default out/simulate)")
    s.add_argument("--sample-s", type=float, default=0.5, help="trajectory sample period, s (default 0.5)")
    s.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=_simulate)

    _optional_subcommands(sub)
    return ap


def _optional_subcommands(sub) -> None:
    """Subcommands that live in their own modules, each with add_arguments(parser) and run(args)."""
    import importlib

    for name, module, help_text in (
        ("sitl", "sitl.ardupilot.cli", "start SITL aircraft: JSBSim speaking MAVLink like ArduPlane, or real ArduPlane"),
        ("radio", "sitl.peer_radio", "run the loopback peer-radio relay (range, loss, latency)"),
        ("companion", "companion.process", "run one UAV's companion against its autopilot"),
        ("demo", "companion.demo", "fly a scenario end to end: JSBSim + one companion per UAV + relay"),
        ("preflight", "companion.preflight", "preflight checks against one autopilot or a swarm"),
        ("analyze", "companion.analyze", "analyse a flight's companion logs"),
        ("replay", "companion.replay", "re-run the law on recorded inputs and diff the decisions"),
        ("envelope", "companion.envelope", "go/no-go: is the mission flyable in this wind?"),
    ):
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name and (exc.name == module or module.startswith(exc.name + ".")):
                continue  # not built yet
            raise
        p = sub.add_parser(name, help=help_text)
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        sys.stderr.write(f"orbit {args.command}: error: {exc}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
