"""``orbit companion``: one UAV's companion process (ArduPlane or PX4, told by its heartbeat).

    orbit companion --config VEHICLE_OR_SWARM.yaml [--id N] --autopilot URI [--peers URI]
                    [--engage] [--log-dir DIR]

The loop is :class:`companion.loop.Companion`; exit status 0 stopped, 1 refused, 2 bad input.
"""
from __future__ import annotations

import argparse
import signal
import sys

from .loop import EXIT_BAD_INPUT, Companion, Phase  # noqa: F401 - Companion and Phase are this module's API
from .law.params import ConfigError
from .vehicle import load_vehicle_config

# ----------------------------------------------------------------------------- CLI

def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    from .argcheck import integer, real
    p.add_argument("--config", required=True, help="vehicle YAML, or a swarm YAML with --id")
    p.add_argument("--id", type=integer(1, 250, example="1"), default=None, help="vehicle id (sysid) in a swarm file")
    p.add_argument("--autopilot", default=None,
                   help="autopilot connection: udpin:0.0.0.0:14550, udpout:HOST:PORT, tcp:HOST:PORT, /dev/ttyAMA0,921600 "
                        "(default: vehicle.autopilot of the config); ArduPlane or PX4, told by its heartbeat")
    p.add_argument("--peers", default=None, help="peer bus URI (default: peers.uri of the config)")
    p.add_argument("--engage", action="store_true",
                   help="ask the autopilot once for its guided mode (ArduPlane GUIDED, PX4 OFFBOARD) when airborne")
    p.add_argument("--log-dir", default=None,
                   help="write decisions.jsonl, inputs.jsonl and autopilot.tlog here (default logs/uav<ID>)")
    p.add_argument("--connect-timeout-s", type=real(0, 86400, lo_open=True, example="60"), default=60.0,
                   help="give up when no autopilot heartbeat arrives within this (wall s; default 60)")
    return p


def run(args: argparse.Namespace) -> int:
    cfg = load_vehicle_config(args.config, args.id)
    uri = args.autopilot or cfg.autopilot_uri
    if uri is None:
        raise ConfigError("--autopilot", "no autopilot connection given", "add --autopilot or vehicle.autopilot")
    from .autopilot.link import parse_autopilot_uri
    parse_autopilot_uri(uri)
    from .argcheck import out_dir
    log_dir = out_dir(args.log_dir if args.log_dir is not None else f"logs/uav{cfg.vehicle_id}", "--log-dir")  # always log
    comp = Companion(cfg, uri, args.peers, args.engage, log_dir, args.connect_timeout_s)
    from .status import attach
    attach(comp)   # live status and events on stdout (companion/status.py)

    def _stop(signum, frame):  # noqa: ARG001
        comp.stop_requested = True

    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return comp.run()
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="orbit companion", description=__doc__.splitlines()[0])
    add_arguments(p)
    args = p.parse_args(argv)
    try:
        return run(args)
    except ConfigError as exc:
        sys.stderr.write(f"orbit companion: error: {exc}\n")
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())

