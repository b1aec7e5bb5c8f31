"""Scenario files: the circle, the airframe, coordination, the simulation and the UAVs' starts.

Schema (keys may be added by other tools; these are never renamed)::

    name: paper-10uav
    circle: {center_m: [0.0, 0.0], radius_m: 1000.0}
    airframe: {v_c_mps: 10.0, v_min_mps: 8.0, v_max_mps: 12.0, omega_max_radps: 0.1, r_uav_m: 1.5}
    coordination: {clearance_c: 2.0}   # optional: detection_range_m, safety_distance_m, thresholds
    sim: {dt_s: 0.05, t_max_s: 4000.0}
    origin: {lat_deg: .., lon_deg: .., alt_m: ..}       # geographic origin of the local frame
    wind: {speed_mps: 0, from_deg: 0, turbulence: 0}    # used by the JSBSim SITL
    uavs:
      - {id: 1, x_m: 3000.0, y_m: 1600.0, theta_deg: -20.0}

``x_m, y_m`` are metres East and North in the scenario's local frame (the circle's centre is
``circle.center_m`` in it); ``theta_deg`` is the heading counter-clockwise from East.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from .params import ConfigError, LawParams, Airframe, Circle, Coordination, check_keys, _number, _positive, _non_negative

BUNDLED = {"paper_10uav": "paper_10uav.yaml"}

#: Default geographic origin: a flat, open field site (documented in the README); any scenario
#: may set its own ``origin``.
DEFAULT_ORIGIN = (47.397742, 8.545594, 488.0)  # lat_deg, lon_deg, alt_m (AMSL)


@dataclass(frozen=True)
class UavStart:
    id: int
    x_m: float
    y_m: float
    theta_rad: float
    #: optional start altitude above the origin (JSBSim SITL); None = the mission altitude
    alt_m: float | None = None


@dataclass(frozen=True)
class SimSettings:
    dt_s: float = 0.05
    t_max_s: float = 4000.0
    sample_s: float = 0.5
    #: stop this long after every UAV is ON_CIRCLE (None: run to t_max_s)
    settle_s: float | None = 120.0


@dataclass(frozen=True)
class Origin:
    lat_deg: float = DEFAULT_ORIGIN[0]
    lon_deg: float = DEFAULT_ORIGIN[1]
    alt_m: float = DEFAULT_ORIGIN[2]


@dataclass(frozen=True)
class Wind:
    speed_mps: float = 0.0
    from_deg: float = 0.0      # the direction it blows FROM, degrees clockwise from North
    turbulence: float = 0.0    # Dryden severity, 0 (none) to 7
    seed: int = 1


@dataclass(frozen=True)
class Scenario:
    name: str
    params: LawParams
    uavs: tuple[UavStart, ...]
    sim: SimSettings = SimSettings()
    origin: Origin = Origin()
    wind: Wind = Wind()
    mission_alt_m: float = 100.0   # above the origin (relative altitude)
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def circle(self) -> Circle:
        return self.params.circle


_TOP_KEYS = {"name", "circle", "airframe", "coordination", "sim", "uavs", "origin", "wind", "mission", "description"}


def parse_scenario(data: Any, source: str = "scenario") -> Scenario:
    """Validate a scenario mapping; raise :class:`ConfigError` naming the first bad field."""
    raw = check_keys("", data, _TOP_KEYS, {"circle", "airframe", "uavs"})
    name = raw.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise ConfigError("name", f"must be a non-empty string, got {name!r}", "write a short name")
    params = LawParams(Airframe.from_dict(raw["airframe"]), Circle.from_dict(raw["circle"]),
                       Coordination.from_dict(raw.get("coordination")))

    s = check_keys("sim", raw.get("sim"), {"dt_s", "t_max_s", "sample_s", "settle_s"})
    settle = s.get("settle_s", SimSettings.settle_s)
    sim = SimSettings(
        dt_s=_positive("sim.dt_s", s.get("dt_s", SimSettings.dt_s)),
        t_max_s=_positive("sim.t_max_s", s.get("t_max_s", SimSettings.t_max_s)),
        sample_s=_positive("sim.sample_s", s.get("sample_s", SimSettings.sample_s)),
        settle_s=None if settle is None else _non_negative("sim.settle_s", settle),
    )
    if sim.dt_s > 1.0:
        raise ConfigError("sim.dt_s", f"must be <= 1 s for the thresholds to hold, got {sim.dt_s:g}", "use 0.05 to 0.5")

    o = check_keys("origin", raw.get("origin"), {"lat_deg", "lon_deg", "alt_m"})
    origin = Origin(_number("origin.lat_deg", o.get("lat_deg", DEFAULT_ORIGIN[0])),
                    _number("origin.lon_deg", o.get("lon_deg", DEFAULT_ORIGIN[1])),
                    _number("origin.alt_m", o.get("alt_m", DEFAULT_ORIGIN[2])))
    if not -85.0 <= origin.lat_deg <= 85.0:
        raise ConfigError("origin.lat_deg", f"must be within [-85, 85], got {origin.lat_deg:g}", "use the field's latitude")
    if not -180.0 <= origin.lon_deg <= 180.0:
        raise ConfigError("origin.lon_deg", f"must be within [-180, 180], got {origin.lon_deg:g}", "use the field's longitude")

    w = check_keys("wind", raw.get("wind"), {"speed_mps", "from_deg", "turbulence", "seed"})
    wind = Wind(_non_negative("wind.speed_mps", w.get("speed_mps", 0.0)),
                _number("wind.from_deg", w.get("from_deg", 0.0)) % 360.0,
                _non_negative("wind.turbulence", w.get("turbulence", 0.0)),
                int(w.get("seed", 1)))
    if wind.turbulence > 7:
        raise ConfigError("wind.turbulence", f"must be a Dryden severity 0..7, got {wind.turbulence:g}", "use 0 to 7")

    m = check_keys("mission", raw.get("mission"), {"alt_m"})
    mission_alt = _positive("mission.alt_m", m.get("alt_m", 100.0))

    uavs_raw = raw["uavs"]
    if not isinstance(uavs_raw, list) or not uavs_raw:
        raise ConfigError("uavs", "must be a non-empty list", "list at least one {id, x_m, y_m, theta_deg}")
    uavs: list[UavStart] = []
    seen: set[int] = set()
    for i, u in enumerate(uavs_raw):
        path = f"uavs[{i}]"
        d = check_keys(path, u, {"id", "x_m", "y_m", "theta_deg", "alt_m"}, {"id", "x_m", "y_m", "theta_deg"})
        uid = d["id"]
        if isinstance(uid, bool) or not isinstance(uid, int) or not 1 <= uid <= 250:
            raise ConfigError(f"{path}.id", f"must be an integer 1..250 (it becomes the MAVLink sysid), got {uid!r}",
                              "number the UAVs 1, 2, 3...")
        if uid in seen:
            raise ConfigError(f"{path}.id", f"duplicate id {uid}", "give every UAV its own id")
        seen.add(uid)
        alt = d.get("alt_m")
        uavs.append(UavStart(uid, _number(f"{path}.x_m", d["x_m"]), _number(f"{path}.y_m", d["y_m"]),
                             math.radians(_number(f"{path}.theta_deg", d["theta_deg"])),
                             None if alt is None else _positive(f"{path}.alt_m", alt)))
    return Scenario(name, params, tuple(uavs), sim, origin, wind, mission_alt, raw)


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Load a scenario file, or the bundled paper scenario when ``path`` is None or a bundled name."""
    if path is None or str(path) in BUNDLED:
        key = "paper_10uav" if path is None else str(path)
        text = resources.files("companion").joinpath("data", "scenarios", BUNDLED[key]).read_text()
        source = key
    else:
        p = Path(path)
        if not p.is_file():
            raise ConfigError(str(path), "no such file", "give the path of a scenario YAML file")
        text, source = p.read_text(), str(p)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise ConfigError(source, f"is not valid YAML{where}", "fix the YAML syntax") from None
    return parse_scenario(data, source)


def dump_scenario_dict(name: str, params: LawParams, starts: list[UavStart], dt_s: float = 0.05,
                       t_max_s: float = 4000.0) -> dict:
    """The schema's mapping for generated scenarios (tools and tests write these)."""
    a, c = params.airframe, params.circle
    k = params.coordination
    coord = {"clearance_c": k.clearance_c}
    if k.safety_distance_m is not None:
        coord["safety_distance_m"] = k.safety_distance_m
    if k.detection_range_m is not None:
        coord["detection_range_m"] = k.detection_range_m
    return {
        "name": name,
        "circle": {"center_m": list(c.center_m), "radius_m": c.radius_m},
        "airframe": {"v_c_mps": a.v_c_mps, "v_min_mps": a.v_min_mps, "v_max_mps": a.v_max_mps,
                     "omega_max_radps": a.omega_max_radps, "r_uav_m": a.r_uav_m},
        "coordination": coord,
        "sim": {"dt_s": dt_s, "t_max_s": t_max_s},
        "uavs": [{"id": u.id, "x_m": u.x_m, "y_m": u.y_m, "theta_deg": math.degrees(u.theta_rad)} for u in starts],
    }
