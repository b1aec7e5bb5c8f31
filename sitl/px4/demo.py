"""``python -m sitl.px4.demo [SCENARIO] [orbit demo options]``: ``orbit demo --autopilot px4`` on the
bundled PX4 scenario (speedup 3 by default), plus each loiter's radius error in ``summary.json``.

``orbit demo --autopilot px4`` (sitl/demo.py with :mod:`sitl.px4.backend`): one PX4 SITL (v1.15
SIH fixed-wing) per UAV (instance = index, sysid = index + 1, home at the UAV's start position), the
peer-radio relay, and one ``orbit companion --engage`` (``python -m companion.process``) per UAV, which asks for
OFFBOARD once its aircraft is out of its runway takeoff. The truth is each PX4's GLOBAL_POSITION_INT
on the harness's GCS link, the state the ``ORB_ST`` its companion reports (forwarded by PX4).
``loiters``: each initial / collision-avoidance loiter's radius (circle fit to the flown path) vs R_l.

The SIH plane flies ~12-13.7 m/s whatever is asked (PX4 offboard flies FW_AIRSPD_TRIM), so the
scenario's v_c should be ~12 m/s (bundled: sitl/px4/scenarios/px4_3uav.yaml). SIH has no start
heading: every aircraft takes off along SIH's initial heading; the scenario's theta is ignored.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from companion.law.params import ConfigError
from companion.scenario import load_scenario

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT = 0, 1, 2
BUNDLED_SCENARIO = Path(__file__).with_name("scenarios") / "px4_3uav.yaml"
DEFAULT_SPEED_FACTOR = 3.0


def fit_circle(pts: list[tuple[float, float]]) -> tuple[float, float, float, float] | None:
    """Least-squares circle (Kasa): (cx, cy, r, rms of the radial residual)."""
    n = len(pts)
    if n < 8:
        return None
    import numpy as np
    a = np.array([[2 * x, 2 * y, 1.0] for x, y in pts])
    b = np.array([x * x + y * y for x, y in pts])
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    cx, cy, c = sol
    r = math.sqrt(max(c + cx * cx + cy * cy, 0.0))
    res = [math.hypot(x - cx, y - cy) - r for x, y in pts]
    return cx, cy, r, math.sqrt(sum(e * e for e in res) / n)


def loiter_errors(rows, r_l_m: float, settle_s: float = 10.0, min_arc_s: float = 20.0) -> list[dict]:
    """Per loiter (a run of INITIAL_LOITER or COLLISION_AVOIDANCE of one UAV, its first
    ``settle_s`` dropped: the roll-in, and at least ``min_arc_s`` left: a short arc does not fix a
    radius): fitted radius minus R_l, and the rms about the fit."""
    out = []
    by: dict[int, list] = {}
    for r in rows:
        by.setdefault(r[1], []).append(r)
    for uid, rr in by.items():
        seg: list = []
        for r in rr + [None]:
            if r is not None and r[7] in ("INITIAL_LOITER", "COLLISION_AVOIDANCE") and (not seg or seg[-1][7] == r[7]):
                seg.append(r)
                continue
            if seg:
                pts = [(q[2], q[3]) for q in seg if q[0] - seg[0][0] >= settle_s]
                f = fit_circle(pts) if seg[-1][0] - seg[0][0] >= settle_s + min_arc_s else None
                if f is not None:
                    out.append({"id": uid, "state": seg[0][7], "t0_s": seg[0][0], "duration_s": round(seg[-1][0] - seg[0][0], 1),
                                "radius_fit_m": round(f[2], 2), "radius_error_m": round(f[2] - r_l_m, 2),
                                "rms_about_fit_m": round(f[3], 2)})
            seg = [r] if r is not None and r[7] in ("INITIAL_LOITER", "COLLISION_AVOIDANCE") else []
    return out


def main(argv: list[str] | None = None) -> int:
    """``orbit demo SCENARIO --autopilot px4 ...`` (default scenario: px4_3uav, --speedup 3), then the
    loiters' radius errors from its trajectory.csv added to its summary.json."""
    from sitl.demo import main as demo_main
    from companion.field.record import read_trajectory
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0].startswith("-"):
        args.insert(0, str(BUNDLED_SCENARIO))
    if "--speedup" not in args:
        args += ["--speedup", f"{DEFAULT_SPEED_FACTOR:g}"]
    if "--out" not in args:
        args += ["--out", "out/px4-demo"]
    rc = demo_main([*args, "--autopilot", "px4"])
    out = Path(args[args.index("--out") + 1])
    if rc == EXIT_BAD_INPUT or not (out / "trajectory.csv").exists() or not (out / "summary.json").exists():
        return rc
    try:
        sc = load_scenario(args[0])
    except ConfigError:
        return rc
    summary = json.loads((out / "summary.json").read_text())
    summary["loiters"] = loiter_errors(read_trajectory(out / "trajectory.csv"), sc.params.r_l_m)
    errs = [abs(x["radius_error_m"]) for x in summary["loiters"]]
    summary["run"]["loiter_radius_error_max_m"] = max(errs) if errs else None
    summary["run"]["loiter_rms_about_fit_max_m"] = max((x["rms_about_fit_m"] for x in summary["loiters"]),
                                                       default=None)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps({"loiters": summary["loiters"]}))
    return rc


if __name__ == "__main__":
    sys.exit(main())
