"""Benchmark (not a test): the demo's real-time factor, the companion's CPU per tick and the latency
from a telemetry message (GLOBAL_POSITION_INT datagram read) to the setpoint it causes
(SET_ATTITUDE_TARGET written), p50/p99, at several speedups.

    python tools/bench_companion.py [SCENARIO] [--speedups 4,8,12] [--sim-s 150]

For each speedup it flies the scenario (scaled as ``orbit demo`` does) for ``--sim-s`` seconds of
sim time and reads every companion's ``stats`` line. "rate ok" means every companion ticked at
its guidance rate (>= 95 % of 10 Hz of autopilot time) - the criterion for the demo's default.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl.demo import Swarm, auto_scale, scale_scenario  # noqa: E402
from companion.scenario import load_scenario  # noqa: E402


def bench(sc, speedup: float, sim_s: float, out: Path) -> dict:
    with Swarm(sc, out, speedup=speedup) as s:
        wall0 = time.monotonic()
        s.sitl.wait_until(sim_s, timeout_s=sim_s / speedup * 4 + 60)
        wall = time.monotonic() - wall0
        rtf = s.sitl.achieved_speedup
    stats, rates, lat_all = [], [], []
    for uid in s.companion_ids:
        lines = [json.loads(x) for x in (s.log_dir(uid) / "decisions.jsonl").read_text().splitlines()]
        st = [x for x in lines if x["event"] == "stats"][-1]
        stats.append(st)
        ticks = [json.loads(x)["t"] for x in (s.log_dir(uid) / "inputs.jsonl").read_text().splitlines() if '"own"' in x]
        if len(ticks) > 1:
            rates.append((len(ticks) - 1) / (ticks[-1] - ticks[0]))
        lat_all.append(st)
    return {
        "speedup": speedup, "achieved": round(rtf, 2), "wall_s": round(wall, 1), "n": len(stats),
        "tick_rate_min_hz": round(min(rates), 2) if rates else None,
        "latency_p50_ms": round(statistics.median(x["latency_p50_ms"] for x in stats), 3),
        "latency_p99_ms_worst": max(x["latency_p99_ms"] for x in stats),
        "tick_cpu_p50_ms": round(statistics.median(x["tick_cpu_p50_ms"] for x in stats), 3),
        "process_cpu_per_tick_ms": round(statistics.median(x["process_cpu_per_tick_ms"] for x in stats), 3),
        "rate_ok": bool(rates) and min(rates) >= 9.5 and rtf >= 0.9 * speedup,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=None)
    ap.add_argument("--speedups", default="4,8,12")
    ap.add_argument("--sim-s", type=float, default=150.0)
    args = ap.parse_args(argv)
    sc0 = load_scenario(args.scenario)
    sc = scale_scenario(sc0, auto_scale(sc0))
    print(f"{sc.name}: {len(sc.uavs)} UAVs, {args.sim_s:g} s of sim time per run")
    hdr = ("speedup", "achieved", "wall_s", "tick_rate_min_hz", "latency_p50_ms", "latency_p99_ms_worst",
           "tick_cpu_p50_ms", "process_cpu_per_tick_ms", "rate_ok")
    print("  ".join(hdr))
    for sp in (float(x) for x in args.speedups.split(",")):
        with tempfile.TemporaryDirectory() as d:
            r = bench(sc, sp, args.sim_s, Path(d))
        print("  ".join(str(r[h]) for h in hdr), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
