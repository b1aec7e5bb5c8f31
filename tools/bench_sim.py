#!/usr/bin/env python3
"""Benchmark (not a test): wall time of the paper scenario and of a 50-UAV scenario on the
kinematic simulator, its real-time factor, the campaign's throughput per core, and the cost of one
guidance decision with 10 and 50 peers in view: a cruising UAV's, and a ``fast`` UAV's in a loop for
a blocked corridor, where rule 7 is tested every tick.

    python tools/bench_sim.py            # targets: paper >= 2000x real time, one decision with 50 peers < 0.5 ms
    python tools/bench_sim.py --profile  # then where the paper scenario's time goes (cProfile, top functions)
    python tools/bench_sim.py --instructions  # then the paper scenario's cost in instructions (valgrind)

Times are the best of several runs (15 for the paper scenario), wall clock and process CPU (on a shared machine the CPU time is
the steadier figure; the load average printed first says how shared it was). The machine itself
changes speed from day to day (the same commit ran the paper scenario at 2087x on 2026-12-14 and at
1077x on 2026-12-18): ``--instructions`` counts what the code costs, whatever the machine's speed
(valgrind's callgrind, the same count on every run), and the rate at which this machine executes
it now.
"""
from __future__ import annotations

import math
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.law import CoordinationLaw          # noqa: E402
from companion.scenario import load_scenario       # noqa: E402
from companion.law.types import Mode, OwnState, PeerState  # noqa: E402
from sitl.generate import make_scenario, random_starts  # noqa: E402
from sitl.kinematic import simulate                 # noqa: E402


def best_of(fn, n=3, clock=time.perf_counter):
    out = []
    for _ in range(n):
        t0 = clock()
        r = fn()
        out.append(clock() - t0)
    return min(out), r


def _peer_ring(n_peers: int, off_m: float) -> list[PeerState]:
    """``n_peers`` loitering peers on a 700 m ring about (3000, 0), all within the paper's detection
    range of its centre; those on the centre's side kept ``off_m`` from the x axis (our corridor)."""
    peers = []
    for k in range(n_peers):
        a = 2 * math.pi * k / n_peers
        x, y = 3000.0 + 700.0 * math.cos(a), 700.0 * math.sin(a)
        if abs(y) < off_m and x < 3000:
            y = math.copysign(off_m, y if y else 1.0)
        peers.append(PeerState(k + 2, x, y, 0.0, Mode.COLLISION_AVOIDANCE, x, y, float("nan")))
    return peers


def decision_cost(n_peers: int, reps: int = 20000) -> float:
    """Seconds per update() of a cruising UAV with n_peers loitering peers all within range,
    none blocking (so every peer's corridor test runs in full)."""
    p = load_scenario().params
    law = CoordinationLaw(1, p)
    law.update(OwnState(3000.0, 0.0, math.pi, 10.0), [], 0.0)
    law.m.mode, law.m.line_phi = Mode.CRUISE, 0.0
    peers = _peer_ring(n_peers, 420.0)      # off our corridor: full test, no block
    own = OwnState(3000.0, 0.0, math.pi, 10.0)
    t = 0.0
    t0 = time.perf_counter()
    for i in range(reps):
        t += 0.05
        law.m.mode = Mode.CRUISE
        law.update(own, peers, t)
    return (time.perf_counter() - t0) / reps


def loop_decision_cost(n_peers: int, reps: int = 20000) -> tuple[float, bool]:
    """Seconds per update() of a ``fast`` UAV in a loop for a blocked corridor, past rule 7's
    once-a-loop lockout, with ``n_peers`` loitering peers in range: each tick runs rule 7's
    geometry, its circle test over the peers and the corridor test from the other circle's Leave
    Point (the memory is put back each tick so that it never turns out). Also whether rule 7 would
    turn out there (so the whole test ran)."""
    from dataclasses import replace
    base = load_scenario().params
    p = replace(base, coordination=replace(base.coordination, strategy="fast"))
    law = CoordinationLaw(1, p)
    own = OwnState(3000.0, 0.0, math.pi / 2, 10.0)      # flying north: the centre on its left
    law.update(own, [], 0.0)
    m = law.m
    peers = _peer_ring(n_peers, 520.0)      # off the corridor from the other circle's Leave Point

    def into_loop():
        m.mode, m.ca_cause, m.ccw, m.exit_turn = Mode.COLLISION_AVOIDANCE, "corridor", False, False
        m.turned, m.t_turned_out = 0.0, -1e9
        m.anchor_x, m.anchor_y = 3000.0, 0.0
        m.loiter_cx, m.loiter_cy = 3000.0 + p.r_l_m, 0.0
        m.last_theta = own.theta_rad

    into_loop()
    law.update(own, peers, 1.0)
    turns_out = m.exit_turn
    t = 1.0
    t0 = time.perf_counter()
    for _ in range(reps):
        t += 0.05
        into_loop()
        law.update(own, peers, t)
    return (time.perf_counter() - t0) / reps, turns_out


def profile(scenario, top: int = 15) -> None:
    import cProfile
    import pstats
    prof = cProfile.Profile()
    prof.runcall(simulate, scenario)
    print(f"profile of the paper scenario (cProfile: its overhead inflates the times; the shares are what counts), "
          f"top {top} by own time:")
    pstats.Stats(prof, stream=sys.stdout).strip_dirs().sort_stats("tottime").print_stats(top)


_ROOT = str(Path(__file__).resolve().parents[1])
_PAPER = ("import sys; sys.path.insert(0, %r); from companion.scenario import load_scenario; "
          "from sitl.kinematic import simulate; sc = load_scenario()" % _ROOT)


def _callgrind(code: str) -> int | None:
    """Instructions a fresh Python executing ``code`` takes (valgrind's callgrind), None if it fails."""
    import re
    import subprocess
    out = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
                          sys.executable, "-c", code], capture_output=True, text=True)
    m = re.search(r"Collected\s*:\s*(\d+)", out.stderr)
    return int(m.group(1)) if out.returncode == 0 and m else None


def instructions(simulated_s: float, cpu_s: float) -> None:
    """The paper scenario's instructions (a run without recording, less the imports and the scenario's
    loading), and the rate this machine ran them at in ``cpu_s``."""
    import shutil
    if shutil.which("valgrind") is None:
        print("instructions: skipped, valgrind not found (Debian: apt install valgrind)")
        return
    base, run = _callgrind(_PAPER), _callgrind(_PAPER + "; simulate(sc, record=False)")
    if base is None or run is None:
        print("instructions: skipped, valgrind failed")
        return
    n = run - base
    need = n / (simulated_s / 2000.0)
    print(f"paper scenario without recording: {n / 1e9:.3f} G instructions (callgrind), "
          f"{n / simulated_s / 1e6:.2f} M per simulated second; this machine ran them at {n / cpu_s / 1e9:.2f} G/s, "
          f"2000x needs {need / 1e9:.2f} G/s")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if hasattr(os, "getloadavg"):
        print("load average %.2f %.2f %.2f (1, 5, 15 min) on %d cores" % (*os.getloadavg(), os.cpu_count() or 0))
    paper = load_scenario()
    # best of 15 (about 4 s each): on a shared machine fewer runs rarely include an undisturbed one
    wall, res = best_of(lambda: simulate(paper), n=15)
    cpu, _ = best_of(lambda: simulate(paper), n=15, clock=time.process_time)
    bare, _ = best_of(lambda: simulate(paper, record=False), n=15, clock=time.process_time)
    n_on = len({tr.uav_id for tr in res.transitions if tr.mode == "ON_CIRCLE"})
    print(f"paper scenario (10 UAVs, dt {paper.sim.dt_s} s): {wall:.3f} s wall, {cpu:.3f} s CPU for "
          f"{res.t_end_s:.0f} s simulated ({res.steps} steps), {n_on}/10 on circle: "
          f"{res.t_end_s / wall:.0f}x real time wall, {res.t_end_s / cpu:.0f}x CPU, "
          f"{res.t_end_s / bare:.0f}x CPU without recording  [target >= 2000x]")
    from sitl.campaign import make_cases, make_spec, run_case
    cases = make_cases(make_spec({"runs": 40, "seed": 1}))
    t0 = time.process_time()
    rows = [run_case(c) for c in cases]
    dt = time.process_time() - t0
    print(f"campaign swarms (N 2-12, R_o 300-2500 m, v_c 8-30 m/s, omega 0.06-0.3 rad/s): {len(rows) / dt * 60:.0f} "
          f"swarms/min per core ({sum(r['ok'] for r in rows)}/{len(rows)} ok)")
    p = paper.params
    sc50 = make_scenario("random-50", p, random_starts(50, p, seed=7, r_max_m=6000.0), dt_s=0.05, t_max_s=4000.0)
    wall50, r50 = best_of(lambda: simulate(sc50), n=1)
    n50 = len({tr.uav_id for tr in r50.transitions if tr.mode == "ON_CIRCLE"})
    print(f"50 random UAVs (dt 0.05 s): {wall50:.2f} s wall for {r50.t_end_s:.0f} s simulated, {n50}/50 on circle, "
          f"min separation {r50.min_sep_m:.1f} m (50 > N_max: the rest wait at their Decision Points)")
    for n in (10, 50):
        c = statistics.median(decision_cost(n) for _ in range(3))
        print(f"one decision, {n} peers in view: {c * 1e3:.4f} ms  [target < 0.5 ms]")
    for n in (10, 50):
        runs = [loop_decision_cost(n) for _ in range(3)]
        c = statistics.median(r[0] for r in runs)
        print(f"one decision of fast in a corridor loop (rule 7 tested every tick), {n} peers in view: "
              f"{c * 1e3:.4f} ms{'' if runs[0][1] else ' (rule 7 refused early: not the whole test)'}  [target < 0.5 ms]")
    if "--profile" in argv:
        profile(paper)
    if "--instructions" in argv:
        instructions(res.t_end_s, bare)
    return 0


if __name__ == "__main__":
    sys.exit(main())
