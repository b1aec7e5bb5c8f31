"""Flying a scenario on a real airframe: the geometric scale ``k`` (every length and speed times
``k``, angular rates and times unchanged, so every decision of the paper is the same and only
metres change), the planned turn rate kept below the airframe's authority, and the swarm file a
scenario gives the companions."""
from __future__ import annotations

import math
from dataclasses import fields

from companion.geo import geodetic_from_enu
from companion.law.params import Coordination
from companion.scenario import Scenario, parse_scenario

#: scenarios whose v_min is below this are scaled so that v_c becomes TARGET_V_C
MIN_FLYABLE_MPS = 14.0
TARGET_V_C = 20.0
#: coordination keys that are lengths (scaled by k) and per-length gains (divided by k)
_LENGTH_KEYS = ("detection_range_m", "safety_distance_m", "dp_tolerance_m", "fcp_tolerance_m", "doc_tie_m",
                "block_hysteresis_m")
_PER_LENGTH_KEYS = ("line_gain_per_m",)
_SPEED_KEYS = ("design_wind_mps",)


def auto_scale(sc: Scenario) -> float:
    a = sc.params.airframe
    return 1.0 if a.v_min_mps >= MIN_FLYABLE_MPS else TARGET_V_C / a.v_c_mps


def coordination_dict(k: Coordination, scale: float = 1.0) -> dict:
    out = {}
    for f in fields(k):
        v = getattr(k, f.name)
        if v is None:
            continue
        if f.name in _LENGTH_KEYS or f.name in _SPEED_KEYS:
            v = v * scale
        elif f.name in _PER_LENGTH_KEYS:
            v = v / scale
        out[f.name] = v
    return out


def scale_scenario(sc: Scenario, k: float) -> Scenario:
    """Every length and speed times ``k``; angular rates and times unchanged."""
    if k == 1.0:
        return sc
    a, c = sc.params.airframe, sc.params.circle
    data = {
        "name": f"{sc.name}-x{k:g}",
        "circle": {"center_m": [c.center_m[0] * k, c.center_m[1] * k], "radius_m": c.radius_m * k},
        "airframe": {"v_c_mps": a.v_c_mps * k, "v_min_mps": a.v_min_mps * k, "v_max_mps": a.v_max_mps * k,
                     "omega_max_radps": a.omega_max_radps, "r_uav_m": a.r_uav_m * k},
        "coordination": coordination_dict(sc.params.coordination, k),
        "sim": {"dt_s": sc.sim.dt_s, "t_max_s": sc.sim.t_max_s, "sample_s": sc.sim.sample_s,
                "settle_s": sc.sim.settle_s},
        "origin": {"lat_deg": sc.origin.lat_deg, "lon_deg": sc.origin.lon_deg, "alt_m": sc.origin.alt_m},
        "wind": {"speed_mps": sc.wind.speed_mps, "from_deg": sc.wind.from_deg, "turbulence": sc.wind.turbulence,
                 "seed": sc.wind.seed},
        "mission": {"alt_m": sc.mission_alt_m},
        "uavs": [{"id": u.id, "x_m": u.x_m * k, "y_m": u.y_m * k, "theta_deg": math.degrees(u.theta_rad),
                  **({} if u.alt_m is None else {"alt_m": u.alt_m})} for u in sc.uavs],
    }
    return parse_scenario(data, data["name"])


#: an airframe needs turn authority above the planned rate: the demo never plans above this fraction
AIRFRAME_TURN_FRACTION = 0.8


def for_airframe(sc: Scenario) -> Scenario:
    """The scenario with loiters planned at no more than ``AIRFRAME_TURN_FRACTION`` of omega_max
    (a scenario written for the ideal kinematics, like the paper's, plans at omega_max), and the
    ``fast`` strategy's loiters and final arc flown no faster than turns at that fraction
    (``fast_arc_turn_fraction``; at 0.96, 4 % of omega_max left to hold a ground circle, on
    JSBSim and ArduPlane its loiters drifted out by up to 28 m without wind and 61 m in 4 m/s of
    wind, beyond the s + hysteresis its start-turn and looping-peer rules keep from them)."""
    k = sc.params.coordination
    if k.nominal_turn_fraction <= AIRFRAME_TURN_FRACTION and k.fast_arc_turn_fraction <= AIRFRAME_TURN_FRACTION:
        return sc
    from dataclasses import replace
    k = replace(k, nominal_turn_fraction=min(k.nominal_turn_fraction, AIRFRAME_TURN_FRACTION),
                fast_arc_turn_fraction=min(k.fast_arc_turn_fraction, AIRFRAME_TURN_FRACTION))
    return replace(sc, params=type(sc.params)(sc.params.airframe, sc.params.circle, k))


def swarm_dict(sc: Scenario, autopilot_uris: dict[int, str], peers_uri: str, guidance: dict | None = None) -> dict:
    """A swarm file for the scenario: the circle's centre as lat/lon, the scenario's airframe and
    coordination, one vehicle per UAV with its autopilot URI."""
    a, c = sc.params.airframe, sc.params.circle
    lat, lon, _ = geodetic_from_enu(c.center_m[0], c.center_m[1], 0.0, sc.origin)
    return {
        "swarm": {"name": sc.name},
        "mission": {"circle_lat_deg": lat, "circle_lon_deg": lon, "radius_m": c.radius_m, "alt_m": sc.mission_alt_m},
        "airframe": {"v_c_mps": a.v_c_mps, "v_min_mps": a.v_min_mps, "v_max_mps": a.v_max_mps,
                     "omega_max_radps": a.omega_max_radps, "r_uav_m": a.r_uav_m},
        "coordination": coordination_dict(sc.params.coordination),
        "peers": {"uri": peers_uri, "timeout_s": 1.5, "rate_hz": 5.0},
        "guidance": dict(guidance or {"rate_hz": 10}),
        "vehicles": [{"id": u.id, "autopilot": autopilot_uris[u.id]} for u in sc.uavs],
    }
