"""``orbit sitl SCENARIO --autopilot px4 [--px4 PATH] [--speedup K] [--duration-s S]``: one real PX4
SIH SITL per scenario UAV (:class:`sitl.px4.backend.Px4Backend`: instance ``i`` has sysid ``i+1``),
taken off to a hold (AUTO.LOITER) at the mission altitude; then each one's companion URI (for
``orbit companion --autopilot``) and GCS port are printed, and it runs until Ctrl-C, SIGTERM or
``--duration-s`` (sim s after the takeoffs). ``--speedup`` is PX4_SIM_SPEED_FACTOR (default 1)."""
from __future__ import annotations

import argparse
import math
import sys
import time


def run(args: argparse.Namespace) -> int:
    from companion.law.params import ConfigError
    from companion.scenario import load_scenario

    from .backend import Px4Backend
    from .harness import Px4Missing, find_px4, instance_ports
    from ..procs import StopOnSignal, run_until_stopped

    try:
        launcher = find_px4(getattr(args, "px4", None))
    except Px4Missing as exc:
        raise ConfigError("--px4", str(exc), "set ORBIT_PX4 or give --px4 PATH to px4-sitl") from None
    sc = load_scenario(args.scenario)
    speed = 1.0 if args.speedup in (None, 0) else args.speedup
    if not (math.isfinite(speed) and 0 < speed <= 20):
        raise ConfigError("--speedup", f"must be in (0, 20] for PX4 (PX4_SIM_SPEED_FACTOR), got {speed:g}",
                          "use 1 (real time) .. 4")
    if args.param:
        raise ConfigError("--param", "parameters are not set on PX4 by orbit sitl", "set them with a GCS (param set)")
    out = args.out_dir or "out/sitl-px4"
    from pathlib import Path
    Path(out).mkdir(parents=True, exist_ok=True)
    sim = Px4Backend(sc, launcher, out, speed, sample_s=args.sample_s)    # ConfigError: ids must be 1..N
    with StopOnSignal() as stop:
        try:
            print(f"orbit sitl: {len(sc.uavs)} PX4 SIH SITL ({launcher}), speed factor {speed:g}, scenario {sc.name}: "
                  f"taking off to {sc.mission_alt_m:g} m ...", flush=True)
            sim.build()
            while sim._t0_wall is None and sim.error is None and not stop.now:   # noqa: SLF001 - the handover
                time.sleep(0.2)
            if sim.error is not None:
                print(f"orbit sitl: error: {sim.error}", file=sys.stderr)
                return 1
            if stop.now:
                return 0
            print(f"{'UAV':>4} {'SYSID':>5}  {'COMPANION --autopilot':<28} {'GCS (UDP, PX4 listens)':<24} MODE")
            for inst, v, g in zip(sim.instances, sim.vehicles, sim.gcs):
                print(f"{v.uav_id:>4} {inst.sysid:>5}  {sim.autopilot_uris[v.uav_id]:<28} "
                      f"udpout:127.0.0.1:{instance_ports(inst.index)['gcs_local']:<6}       {g.mode()}")
            print(f"truth: {out}/truth.csv   companions: orbit companion --config SWARM.yaml --id N --autopilot URI "
                  "(PX4 told by its heartbeat)   Ctrl-C stops", flush=True)
            err = run_until_stopped(sim, stop, args.duration_s)
            if err is not None:
                print(f"orbit sitl: error: {err}", file=sys.stderr)
                return 1
        finally:
            t_end = sim.t_s
            sim.stop()
    print(f"orbit sitl: stopped at t={t_end:.1f} s sim after the takeoffs")
    return 0
