"""``orbit``: the project's command line. Exit status: 0 ok, 1 ran but failed (not converged or a
violation), 2 bad input (one-line error on stderr naming the field and the fix)."""
from __future__ import annotations

import argparse
import sys

from .law.params import ConfigError

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, like every other bad input
        text = " ".join(str(message).split())
        if "(fix:" not in text:
            text += f" (fix: see '{self.prog} --help')"
        sys.stderr.write(f"{self.prog}: error: {text}\n")
        sys.exit(EXIT_BAD_INPUT)


DESCRIPTION = ("Companion-computer guidance for a fixed-wing swarm: bring N UAVs onto one objective circle "
               "(decentralized FSM coordination), on the kinematic simulator, the JSBSim SITL or real ArduPlane. "
               "Exit status: 0 ok, 1 ran but not ok, 2 bad input (one line on stderr naming the field and the fix).")

#: name -> (module with add_arguments(parser) and run(args), one-line help). Imported only when the
#: subcommand is the one asked for, so ``orbit --help`` loads nothing heavy, and flight code never
#: imports the simulators (``sitl.*``): only these names point there.
SUBCOMMANDS = {
    "simulate": ("sitl.simulate", "fly a scenario on the kinematic simulator (paper eq. 1)"),
    "demo": ("sitl.demo", "fly a scenario end to end: JSBSim + one companion per UAV + relay"),
    "sitl": ("sitl.ardupilot.cli", "start SITL aircraft: JSBSim speaking MAVLink like ArduPlane, or real ArduPlane"),
    "companion": ("companion.process", "run one UAV's companion against its autopilot"),
    "radio": ("sitl.peer_radio", "run the loopback peer-radio relay (range, loss, latency)"),
    "preflight": ("companion.field.preflight", "preflight checks against one autopilot or a swarm"),
    "envelope": ("companion.field.envelope", "go/no-go: is the mission flyable in this wind?"),
    "analyze": ("companion.field.analyze", "analyse a flight's companion logs"),
    "replay": ("companion.field.replay", "re-run the law on recorded inputs and diff the decisions"),
    "campaign": ("sitl.campaign", "fly many random or swept swarms, check and score each against the bound"),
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
