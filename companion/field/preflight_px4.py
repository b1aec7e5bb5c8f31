"""``orbit preflight`` on a PX4 fixed-wing: the items whose parameters, failsafes and behaviour
differ from ArduPlane's (the shared ones, GPS, battery, clock, signing, envelope, are in
:mod:`.preflight`).

What the companion relies on with PX4 (measured on PX4 v1.15.4 SIH, ../shared/px4/README.md):

- ``FW_R_LIM``: the roll limit; the law's ``omega_max`` at ``v_max`` plus the wind margin needs
  ``atan(V omega / g)`` of bank (ArduPlane: ROLL_LIMIT_DEG).
- ``FW_AIRSPD_MIN``/``MAX`` must contain ``[v_min, v_max]``; in fixed-wing OFFBOARD PX4 flies
  ``FW_AIRSPD_TRIM`` whatever is commanded, so the law's speed changes are not flown: a trim outside
  ``[v_min, v_max]`` fails, and the item says so.
- ``COM_OF_LOSS_T``: how long after the companion's last setpoint PX4 leaves OFFBOARD.
- ``COM_OBL_RC_ACT``: what PX4 does then. Recommended **5 (Hold)**: the aircraft loiters (AUTO.LOITER,
  ``NAV_LOITER_RAD``) where the companion went quiet, the PX4 counterpart of ArduPlane loitering its
  guided point, so it stays in its own part of the pattern and the other companions see a silent
  peer there. 0-2 (Position, Altitude, Manual) are manual-class modes: with a killed companion PX4
  went to POSCTL and, without RC sticks, the plane flew straight on out of the pattern (measured):
  FAIL. 3 (Return) crosses the pattern towards home and 4 (Land) lands where it is: WARN. 6-7
  (Terminate, Disarm) drop the aircraft: FAIL.
- ``NAV_LOITER_RAD``: the Hold loiter must stay inside the law's 2 R_l safety circle.
- ``MAV_SYS_ID`` = the vehicle id (the companion matches its autopilot by system id).
- ``GF_ACTION``/``GF_MAX_HOR_DIST``: a geofence around home that holds the circle and the loiters.
"""
from __future__ import annotations

import math
import struct

from .preflight_common import FAIL, PASS, WARN, fallback_loiter_item, limit_items  # noqa: F401

PX4_PARAMS = ("FW_R_LIM", "FW_AIRSPD_MIN", "FW_AIRSPD_TRIM", "FW_AIRSPD_MAX", "COM_OF_LOSS_T", "COM_OBL_RC_ACT",
              "NAV_LOITER_RAD", "GF_ACTION", "GF_MAX_HOR_DIST")
#: COM_OBL_RC_ACT values (PX4 1.15)
OBL_ACTIONS = {0: "Position mode", 1: "Altitude mode", 2: "Manual", 3: "Return", 4: "Land", 5: "Hold", 6: "Terminate",
               7: "Disarm"}
OBL_RECOMMENDED = 5
#: MAV_PARAM_TYPE values of integers: PX4 sends them bytewise in PARAM_VALUE.param_value (a float)
_INT_TYPES = {1: "<B", 2: "<b", 3: "<H", 4: "<h", 5: "<I", 6: "<i"}


def px4_param_value(m) -> float:
    """A PARAM_VALUE's value from PX4: integer types are sent as their bytes in the float field."""
    fmt = _INT_TYPES.get(getattr(m, "param_type", 9))
    if fmt is None:
        return float(m.param_value)
    raw = struct.pack("<f", m.param_value)
    size = struct.calcsize(fmt)
    return float(struct.unpack(fmt, raw[:size])[0])


def check_px4(cfg, r, Item) -> list:
    """The PX4-specific items of one aircraft, from its readout and the vehicle's config."""
    items: list = []
    add = lambda *a: items.append(Item(*a))  # noqa: E731
    hb, p, a = r.heartbeat, r.params, cfg.params.airframe
    if hb.type != 1:   # MAV_TYPE_FIXED_WING
        add("AUTOPILOT_TYPE", FAIL, f"PX4 with MAV_TYPE {hb.type}: not a fixed wing", "fly a PX4 fixed-wing airframe")
    else:
        add("AUTOPILOT_TYPE", PASS, "PX4 fixed wing (the companion flies it through MAVSDK, OFFBOARD)")
    missing = [n for n in PX4_PARAMS + ("MAV_SYS_ID",) if n not in p]
    if missing:
        add("PARAMS", FAIL, "parameters not read: " + ", ".join(missing), "check the link; retry")
    if "MAV_SYS_ID" in p:
        sid = int(p["MAV_SYS_ID"])
        if sid != cfg.vehicle_id:
            add("SYSID_UNIQUE", FAIL, f"MAV_SYS_ID {sid} != vehicle.id {cfg.vehicle_id}",
                "set MAV_SYS_ID to the companion config's vehicle.id (and reboot)")
        elif r.found_sysid == cfg.vehicle_id:
            add("SYSID_UNIQUE", PASS, f"MAV_SYS_ID {sid} = vehicle.id, and it answers under that id")
    limit_items(add, p, a, cfg.required_bank_deg(), "FW_R_LIM", "FW_AIRSPD_MIN", "FW_AIRSPD_MAX")
    if "FW_AIRSPD_TRIM" in p:
        trim = p["FW_AIRSPD_TRIM"]
        ok = a.v_min_mps <= trim <= a.v_max_mps
        add("AIRSPEED_TRIM", PASS if ok else FAIL,
            f"PX4 flies FW_AIRSPD_TRIM {trim:g} m/s in OFFBOARD (the law's speed commands are not flown); "
            f"[v_min, v_max] = [{a.v_min_mps:g}, {a.v_max_mps:g}]",
            "" if ok else f"set FW_AIRSPD_TRIM to v_c ({a.v_c_mps:g}) or fix the airframe block")
    if "COM_OF_LOSS_T" in p:
        t = p["COM_OF_LOSS_T"]
        ok = 0 < t <= 2.0
        add("OFFBOARD_LOSS", PASS if ok else WARN,
            f"COM_OF_LOSS_T {t:g} s: PX4 leaves OFFBOARD that long after the companion's last setpoint",
            "" if ok else "set COM_OF_LOSS_T to about 1 s (a silent companion's last setpoint is flown meanwhile)")
    if "COM_OBL_RC_ACT" in p:
        v = int(p["COM_OBL_RC_ACT"])
        name = OBL_ACTIONS.get(v, f"unknown {v}")
        why = (f"COM_OBL_RC_ACT {v} ({name}) after offboard loss; recommended {OBL_RECOMMENDED} "
               f"({OBL_ACTIONS[OBL_RECOMMENDED]}): the aircraft loiters where its companion went quiet, "
               "as ArduPlane loiters its guided point")
        if v == OBL_RECOMMENDED:
            add("OFFBOARD_FAILSAFE", PASS, why)
        elif v in (3, 4):
            add("OFFBOARD_FAILSAFE", WARN, why + ("; Return crosses the pattern towards home" if v == 3
                                                  else "; Land comes down where it is"),
                f"set COM_OBL_RC_ACT {OBL_RECOMMENDED}")
        else:
            add("OFFBOARD_FAILSAFE", FAIL, why + ("; a manual-class mode without RC flies straight on out of the "
                                                  "pattern (measured: a killed companion left the plane in POSCTL)"
                                                  if v in (0, 1, 2) else "; it drops the aircraft"),
                f"set COM_OBL_RC_ACT {OBL_RECOMMENDED}")
    fallback_loiter_item(add, "LOITER_RADIUS", p, "NAV_LOITER_RAD", "FW_R_LIM", a, cfg.params.r_l_m,
                         "on offboard loss (Hold)", "about where it was")
    if "GF_ACTION" in p and "GF_MAX_HOR_DIST" in p:
        reach = cfg.params.circle.radius_m + cfg.params.safety_distance_m + 2 * cfg.params.r_l_m
        need_m = reach
        if r.home is not None:
            from ..geo import enu_from_geodetic
            e, n, _ = enu_from_geodetic(r.home.latitude / 1e7, r.home.longitude / 1e7, 0.0, cfg.origin)
            need_m = math.hypot(e, n) + reach
        act, dist = int(p["GF_ACTION"]), p["GF_MAX_HOR_DIST"]
        if act == 0 or dist <= 0:
            add("FENCE", WARN, f"GF_ACTION {act}, GF_MAX_HOR_DIST {dist:g}: no horizontal geofence",
                f"set GF_MAX_HOR_DIST >= {math.ceil(need_m)} and GF_ACTION (e.g. 3 Return)")
        else:
            ok = dist >= need_m
            add("FENCE", PASS if ok else FAIL, f"GF_MAX_HOR_DIST {dist:g} m vs {need_m:.0f} m needed (circle and loiters "
                "about home)", "" if ok else f"set GF_MAX_HOR_DIST >= {math.ceil(need_m)} or move home/the circle")
    return items
