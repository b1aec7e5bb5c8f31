#!/usr/bin/env python3
"""Wall time of the commands a new user runs first, against the README's numbers (not a test).

    python tools/bench_cli.py [--runs 5]

Runs each command as a subprocess ``--runs`` times and prints the best and median wall time and
the CPU time (user + sys of the command and its children) of the best run, with the targets:
``orbit --help`` < 0.3 s, ``orbit simulate`` of the paper scenario, plots included, < 1.5 s.
Wall time depends on what else the machine runs: compare CPU time when it is busy.
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

COMMANDS = [
    ("orbit --help", ["--help"], 0.3),
    ("orbit --version", ["--version"], 0.3),
    ("orbit simulate (plots)", ["simulate", "--quiet", "--out", "{tmp}/sim"], 1.5),
    ("orbit simulate --no-plots", ["simulate", "--quiet", "--no-plots", "--out", "{tmp}/sim2"], None),
]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, MPLBACKEND="Agg")
        print(f"load average {os.getloadavg()[0]:.1f}, {os.cpu_count()} cores")
        for name, argv, target in COMMANDS:
            walls, cpus = [], []
            for _ in range(a.runs):
                r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "companion.cli", *[x.replace("{tmp}", tmp) for x in argv]],
                               check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
                walls.append(time.perf_counter() - t0)
                r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                cpus.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
            k = walls.index(min(walls))
            verdict = "" if target is None else ("  ok" if min(walls) < target else f"  OVER the {target:g} s target")
            print(f"{name:28s} best {min(walls):5.2f} s  median {statistics.median(walls):5.2f} s  "
                  f"cpu {cpus[k]:5.2f} s" + ("" if target is None else f"  (target < {target:g} s)") + verdict)
    return 0


if __name__ == "__main__":
    sys.exit(main())
