"""sitl.loops.NearestLoops, the check behind tools/loops.py: the nearest two loiter circles flown in the
same step, read from the laws' memory, two initial circles left out; and the tool's bad input."""
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

from companion.law.types import Mode
from sitl.loops import NearestLoops
from tests.test_fast_strategy import _params

ROOT = Path(__file__).resolve().parent.parent


def _law(uav_id, mode, cx, cy):
    return SimpleNamespace(uav_id=uav_id, m=SimpleNamespace(mode=mode, loiter_cx=cx, loiter_cy=cy))


def test_two_loops_nearer_than_2_r_l_plus_s_are_found_and_two_initial_circles_are_not():
    p = _params("fast")
    need = 2.0 * p.r_l_m + p.safety_distance_m
    watch = NearestLoops(p)
    ca, il = Mode.COLLISION_AVOIDANCE, Mode.INITIAL_LOITER
    # step 1: two initial circles 0.5 of the need apart (Assumption 1's business), a third far off
    watch(0.0, [_law(1, il, 0.0, 0.0), _law(2, il, 0.5 * need, 0.0), _law(3, il, 10 * need, 0.0)])
    assert watch.fraction == math.inf
    # step 2: UAV 1 loops on for a blocked corridor round its initial circle: still initial
    watch(1.0, [_law(1, ca, 0.0, 0.0), _law(2, il, 0.5 * need, 0.0), _law(3, il, 10 * need, 0.0)])
    assert watch.fraction == math.inf
    # step 3: UAV 3 begins a loop 0.9 of the need from UAV 2's circle; UAV 1 is on the circle (not looping)
    watch(2.0, [_law(1, Mode.ON_CIRCLE, 0.0, 0.0), _law(2, il, 0.5 * need, 0.0), _law(3, ca, 1.4 * need, 0.0)])
    assert math.isclose(watch.fraction, 0.9) and watch.what[:2] == (2.0, 2)
    # a farther pair later does not replace the nearest
    watch(3.0, [_law(2, il, 0.5 * need, 0.0), _law(3, ca, 3.0 * need, 0.0)])
    assert math.isclose(watch.fraction, 0.9)


def test_the_tool_refuses_a_bad_range_in_one_line_with_status_2():
    for args in (["--rings", "1-3"], ["--rings", "x"], ["--cases", "9990-10000"], []):
        r = subprocess.run([sys.executable, str(ROOT / "tools" / "loops.py"), *args], capture_output=True, text=True)
        assert r.returncode == 2, args
        assert r.stderr.strip().splitlines()[-1].startswith("loops.py: error: "), r.stderr
