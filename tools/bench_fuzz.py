"""Benchmark (not a test): the fuzzers of sitl/fuzz.py at full size, one per input path.

    python tools/bench_fuzz.py [--frames 100000] [--seed 1] [--json OUT.json]

Paths: the autopilot link (a real companion over real UDP against the scripted autopilot, forged
frames from its own address and from another one), the peer bus (signed and unsigned, in-process)
and the peer relay (real UDP). The test suite runs the same at 5,000 frames (tests/test_fuzz.py).
Pass criteria (exit 0): 0 crashes, 0 disengagements / engagements / clock faults caused by forged
frames, >= 90 % of the genuine positions accepted, none of the forged ones; every genuine peer
frame taken and no forged peer state; >= 95 % of the genuine traffic through the relay.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl.fuzz import fuzz_autopilot_link, fuzz_peer_bus, fuzz_relay  # noqa: E402


def verdict(r: dict) -> bool:
    if r["crashes"]:
        return False
    if "genuine_positions" in r:
        return (r["engaged_before"] and r["engagements"] == 0 and r["disengagements"] == 0 and r["clock_faults"] == 0
                and r["genuine_accepted"] >= 0.9 * r["genuine_positions"] and r["forged_accepted"] == 0)
    if "genuine_accepted" in r:
        return r["genuine_accepted"] == r["genuine_frames"] and r["forged_state_polls"] == 0
    return r["genuine_received_by_peer"] >= 0.95 * r["genuine_frames"]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    runs = [fuzz_autopilot_link(a.frames, a.seed, rate_hz=2000.0), fuzz_peer_bus(a.frames, a.seed, signed=True),
            fuzz_peer_bus(a.frames, a.seed, signed=False), fuzz_relay(a.frames, a.seed, rate_hz=2000.0)]
    print(f"{'path':45s} {'frames':>7s} {'wall s':>7s} {'crashes':>7s}  genuine taken / sent   forged effects   ok")
    ok_all = True
    for r in runs:
        ok = verdict(r)
        ok_all &= ok
        if "genuine_positions" in r:
            g = f"{r['genuine_accepted']}/{r['genuine_positions']} positions"
            f = (f"eng {r['engagements']} dis {r['disengagements']} clk {r['clock_faults']} "
                 f"acc {r['forged_accepted']}")
        elif "genuine_accepted" in r:
            g = f"{r['genuine_accepted']}/{r['genuine_frames']} frames"
            f = f"forged state {r['forged_state_polls']}"
        else:
            g = f"{r['genuine_received_by_peer']}/{r['genuine_frames']} frames"
            f = f"relay alive {not r['crashes']}"
        print(f"{r['path']:45s} {r['frames']:7d} {r['wall_s']:7.1f} {r['crashes']:7d}  {g:22s} {f:16s} {'yes' if ok else 'NO'}")
    for r in runs:
        print(json.dumps(r))
    if a.json:
        Path(a.json).write_text(json.dumps(runs, indent=1))
    return 0 if ok_all else 1


if __name__ == "__main__":
    sys.exit(main())
