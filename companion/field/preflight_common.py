"""What both autopilots' preflight checks share: the verdicts, and the roll-limit and airspeed-range
items under either autopilot's parameter names (ArduPlane ROLL_LIMIT_DEG / AIRSPEED_MIN..MAX, PX4
FW_R_LIM / FW_AIRSPD_MIN..MAX)."""
from __future__ import annotations

import math

PASS, WARN, FAIL = "PASS", "WARN", "FAIL"
G = 9.80665


def limit_items(add, p: dict, a, need_bank_deg: float, roll: str, lo: str, hi: str) -> None:
    """ROLL_LIMIT (``p[roll]`` against the bank the mission needs) and AIRSPEED_RANGE (``p[lo]..p[hi]``
    must hold ``[v_min, v_max]`` of the airframe ``a``), each only when the parameters were read."""
    if roll in p:
        ok = p[roll] >= need_bank_deg
        add("ROLL_LIMIT", PASS if ok else FAIL,
            f"{roll} {p[roll]:g} vs {need_bank_deg:.1f} deg needed (omega_max at v_max plus the wind margin)",
            "" if ok else f"set {roll} >= {math.ceil(need_bank_deg)}")
    if lo in p and hi in p:
        ok = p[lo] <= a.v_min_mps and p[hi] >= a.v_max_mps
        add("AIRSPEED_RANGE", PASS if ok else FAIL,
            f"{lo.rsplit('_', 1)[0]}_MIN..MAX {p[lo]:g}..{p[hi]:g} vs [v_min, v_max] = "
            f"[{a.v_min_mps:g}, {a.v_max_mps:g}] m/s",
            "" if ok else f"widen {lo}/{hi.rsplit('_', 1)[1]} or narrow v_min_mps/v_max_mps in the config")


def fallback_loiter_item(add, name: str, p: dict, radius: str, roll: str, a, r_l_m: float, when: str,
                         about: str) -> None:
    """The autopilot's own fallback loiter radius ``p[radius]``: FAIL outside the law's safety circle
    (2 R_l), WARN tighter than the turn at cruise with the roll limit ``p[roll]``; ``when`` and
    ``about`` say when and about what point the aircraft loiters so."""
    if radius not in p:
        return
    w = abs(p[radius])
    r_turn = a.v_c_mps ** 2 / (G * math.tan(math.radians(max(1.0, p.get(roll, 45.0)))))
    if w > 2 * r_l_m:
        add(name, FAIL, f"fallback loiter radius {radius} {w:g} m leaves the law's safety circle "
            f"(2 R_l = {2 * r_l_m:.0f} m)", f"set {radius} <= {2 * r_l_m:.0f}")
    elif w < r_turn:
        add(name, WARN, f"{radius} {w:g} m is tighter than the turn at cruise ({r_turn:.0f} m)",
            f"set {radius} >= {math.ceil(r_turn)}")
    else:
        add(name, PASS, f"{when} the plane loiters {w:g} m {about} (within the law's 2 R_l = "
            f"{2 * r_l_m:.0f} m safety circle)")
