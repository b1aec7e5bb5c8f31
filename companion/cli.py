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
        text = " ".join(str(message).split())
        if "(fix:" not in text:
            text += f" (fix: see '{self.prog} --help')"
        sys.stderr.write(f"{self.prog}: error: {text}\n")
        sys.exit(EXIT_BAD_INPUT)


def _simulate(args) -> int:
    from sitl.kinematic import simulate
    from sitl.record import BackgroundPlot, summarize, write_summary, write_trajectory
    from .argcheck import out_dir
    from .progress import Progress
    from .scenario import check_starts, load_scenario

    scenario = load_scenario(args.scenario)
    for w in check_starts(scenario):
        sys.stderr.write(f"orbit simulate: warning: {w}\n")
    out = out_dir(args.out, "--out")
    n = len(scenario.uavs)
    plotter = None if args.no_plots else BackgroundPlot()   # matplotlib loads while the swarm flies
    with Progress("simulate", scenario.sim.t_max_s, disable=args.quiet) as prog:
        def progress(t_s, n_on):
            prog.update(t_s, f"{n_on}/{n} on circle")

        res = simulate(scenario, sample_s=args.sample_s, progress=progress)
    summary = summarize(res.rows, scenario.params, bound_violations=res.bound_violations,
                        min_sep=(res.min_sep_m, res.min_sep_t_s, res.min_sep_pair),
                        violation_steps=res.violation_steps, t_end_s=res.t_end_s)
    summary["run"]["scenario"] = scenario.name
    summary["run"]["source"] = "kinematic"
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


def print_table(summary: dict, out: Path | None = None) -> None:
    """The one-screen result table."""
    from rich.console import Console
    from rich.table import Table

    run = summary["run"]
    t = Table(title=f"{run.get('scenario', '')} ({run.get('source', '')})", title_justify="left")
    for col in ("UAV", "on circle at (s)", "CA loops", "initial loiter (s)", "cruise (s)",
                "coll. avoid. (s)", "final appr. (s)"):
        t.add_column(col, justify="right")
    for u in sorted(summary["uavs"], key=lambda u: int(u["id"])):
        ts = u["time_in_state_s"]
        t.add_row(str(u["id"]), "-" if u["t_on_circle_s"] is None else f"{u['t_on_circle_s']:.1f}",
                  str(u["ca_loops"]), f"{ts['INITIAL_LOITER']:.0f}", f"{ts['CRUISE']:.0f}",
                  f"{ts['COLLISION_AVOIDANCE']:.0f}", f"{ts['FINAL_APPROACH']:.0f}")
    c = Console(soft_wrap=True)   # long lines stay one line when piped (no wrap at 80 columns)
    c.print(t)
    ms = run["min_separation_m"]
    pair = run["min_separation_pair"]
    pair_s = f"UAVs {pair[0]} and {pair[1]}" if isinstance(pair, (list, tuple)) and len(pair) == 2 else "-"
    t_all = run["t_all_on_circle_s"]
    c.print(f"all on circle at: {'never' if t_all is None else f'{t_all} s'}   "
            f"min separation: {ms} m at t={run['min_separation_t_s']} s ({pair_s})   "
            f"safety distance: {run['safety_distance_m']} m")
    c.print(f"samples below safety distance: {run['samples_below_safety_distance']}   "
            f"bound violations: {run['bound_violations']}   radius error on circle: max {run['radius_error_max_m']} m, "
            f"rms {run['radius_error_rms_m']} m   smallest gap on circle: {run['min_gap_on_circle_m']} m")
    verdict = "[green]CONVERGED, no violation[/]" if run["ok"] else "[red]NOT OK[/] (not converged or a violation)"
    c.print(verdict + (f"   outputs: {out}/" if out else ""))


DESCRIPTION = ("Companion-computer guidance for a fixed-wing swarm: bring N UAVs onto one objective circle "
               "(decentralized FSM coordination), on the kinematic simulator, the JSBSim SITL or real ArduPlane. "
               "Exit status: 0 ok, 1 ran but not ok, 2 bad input (one line on stderr naming the field and the fix).")

#: name -> (module with add_arguments(parser) and run(args), one-line help). Imported only when the
#: subcommand is the one asked for, so ``orbit --help`` loads nothing heavy.
SUBCOMMANDS = {
    "simulate": (None, "fly a scenario on the kinematic simulator (paper eq. 1)"),
    "demo": ("companion.demo", "fly a scenario end to end: JSBSim + one companion per UAV + relay"),
    "sitl": ("sitl.ardupilot.cli", "start SITL aircraft: JSBSim speaking MAVLink like ArduPlane, or real ArduPlane"),
    "companion": ("companion.process", "run one UAV's companion against its autopilot"),
    "radio": ("sitl.peer_radio", "run the loopback peer-radio relay (range, loss, latency)"),
    "preflight": ("companion.preflight", "preflight checks against one autopilot or a swarm"),
    "envelope": ("companion.envelope", "go/no-go: is the mission flyable in this wind?"),
    "analyze": ("companion.analyze", "analyse a flight's companion logs"),
    "replay": ("companion.replay", "re-run the law on recorded inputs and diff the decisions"),
}


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("orbit-companion")
    except PackageNotFoundError:
        return "unknown (not installed)"


class _VersionAction(argparse.Action):
    """``--version``; the package metadata is read only when asked (it costs 50 ms)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest, nargs=0, default=default, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        sys.stdout.write(f"orbit-companion {_version()}\n")
        parser.exit(0)


def _add_simulate_arguments(s) -> None:
    from .argcheck import real
    s.add_argument("scenario", nargs="?", default=None,
                   help="scenario YAML (default: the bundled paper scenario, 10 UAVs)")
    s.add_argument("--out", default="out/simulate", help="output directory (default out/simulate)")
    s.add_argument("--sample-s", type=real(0, 1000, lo_open=True, example="0.5"), default=0.5,
                   help="trajectory sample period, s (default 0.5)")
    s.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=_simulate)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The ``orbit`` parser. With ``only``, just that subcommand's module is imported and given its
    arguments (the others appear in the help by name); without, every subcommand is built."""
    ap = _Parser(prog="orbit", description=DESCRIPTION)
    ap.add_argument("--version", action=_VersionAction, help="print the installed version and exit")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")
    for name, (module, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if only is not None and name != only:
            continue
        if module is None:
            _add_simulate_arguments(p)
            continue
        import importlib
        mod = importlib.import_module(module)
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)
    return ap


def _chosen(argv: list[str]) -> str | None:
    """The subcommand named on the command line ('' when none is: then none needs importing)."""
    for a in argv:
        if a in SUBCOMMANDS:
            return a
        if not a.startswith("-"):
            return ""
    return ""


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(_chosen(argv)).parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        sys.stderr.write(f"orbit {args.command}: error: {' '.join(str(exc).split())}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
