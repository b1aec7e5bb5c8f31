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
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

from .law.params import ConfigError, LawParams, Airframe, Circle, Coordination, check_keys, _number, _positive, _non_negative
from .law.geometry import right_loiter_centre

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


#: starts and circles farther than this from the origin are refused (typos like 1e300 overflow the geometry)
MAX_EXTENT_M = 1.0e6


def _seed(path: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2 ** 31:
        raise ConfigError(path, f"must be an integer 0..2147483647, got {value!r}", "write e.g. seed: 1")
    return value


def _coord(path: str, value: Any) -> float:
    out = _number(path, value)
    if abs(out) > MAX_EXTENT_M:
        raise ConfigError(path, f"must be within {MAX_EXTENT_M:g} m of the origin, got {value!r}",
                          "give metres East/North of the origin")
    return out


def parse_scenario(data: Any, source: str = "scenario") -> Scenario:
    """Validate a scenario mapping; raise :class:`ConfigError` naming the first bad field."""
    if not isinstance(data, dict):
        raise ConfigError(source, f"must be a mapping of keys (circle, airframe, uavs, ...), got {type(data).__name__}",
                          "see the scenario layout in the README")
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
    if not 1e-3 <= sim.dt_s <= 1.0:
        raise ConfigError("sim.dt_s", f"must be in [0.001, 1] s (thresholds hold, runs end), got {sim.dt_s:g}",
                          "use 0.05 to 0.5")
    if sim.t_max_s > 1e6:
        raise ConfigError("sim.t_max_s", f"must be <= 1e6 s (11 days), got {sim.t_max_s:g}", "use e.g. 4000")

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
                _seed("wind.seed", w.get("seed", 1)))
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
        d = check_keys(path, u, {"id", "x_m", "y_m", "theta_deg", "theta_rad", "alt_m"}, {"id", "x_m", "y_m"})
        if ("theta_deg" in d) == ("theta_rad" in d):
            raise ConfigError(f"{path}.theta_deg", "give the heading once: theta_deg, or theta_rad" +
                              (", not both" if "theta_deg" in d else ""), "write theta_deg: 90 (north, ENU)")
        uid = d["id"]
        if isinstance(uid, bool) or not isinstance(uid, int) or not 1 <= uid <= 250:
            raise ConfigError(f"{path}.id", f"must be an integer 1..250 (it becomes the MAVLink sysid), got {uid!r}",
                              "number the UAVs 1, 2, 3...")
        if uid in seen:
            raise ConfigError(f"{path}.id", f"duplicate id {uid}", "give every UAV its own id")
        seen.add(uid)
        alt = d.get("alt_m")
        uavs.append(UavStart(uid, _coord(f"{path}.x_m", d["x_m"]), _coord(f"{path}.y_m", d["y_m"]),
                             math.radians(_number(f"{path}.theta_deg", d["theta_deg"])) if "theta_deg" in d
                             else _number(f"{path}.theta_rad", d["theta_rad"]),
                             None if alt is None else _positive(f"{path}.alt_m", alt)))
    return Scenario(name, params, tuple(uavs), sim, origin, wind, mission_alt, raw)


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Load a scenario file, or the bundled paper scenario when ``path`` is None or a bundled name."""
    from .yamlfile import parse_yaml, read_yaml

    if path is None or str(path) in BUNDLED:
        key = "paper_10uav" if path is None else str(path)
        text = resources.files("companion").joinpath("data", "scenarios", BUNDLED[key]).read_text()
        return parse_scenario(parse_yaml(text, key), key)
    return parse_scenario(read_yaml(path, "a scenario YAML file"), str(path))


def _heading(theta_rad: float) -> dict:
    """``theta_deg`` when some float reads back (``math.radians``) as exactly ``theta_rad``, else
    ``theta_rad``: a dumped swarm flies as the original, bit for bit."""
    up = down = math.degrees(theta_rad)
    for _ in range(4):
        for c in (up, down):
            if math.radians(c) == theta_rad:
                return {"theta_deg": c}
        up, down = math.nextafter(up, math.inf), math.nextafter(down, -math.inf)
    return {"theta_rad": theta_rad}


def dump_scenario_dict(name: str, params: LawParams, starts: list[UavStart], dt_s: float = 0.05,
                       t_max_s: float = 4000.0, settle_s: float | None = None, sample_s: float | None = None) -> dict:
    """The schema's mapping for generated scenarios (tools, tests and ``orbit campaign --scenario-of``
    write these): every coordination setting that is not the default, headings that read back exact."""
    a, c = params.airframe, params.circle
    k = params.coordination
    coord = {"clearance_c": k.clearance_c}
    for f in fields(k):
        v = getattr(k, f.name)
        if f.name != "clearance_c" and v is not None and v != f.default:
            coord[f.name] = v
    sim = {"dt_s": dt_s, "t_max_s": t_max_s, **({"settle_s": settle_s} if settle_s is not None else {}),
           **({"sample_s": sample_s} if sample_s is not None else {})}
    return {
        "name": name,
        "circle": {"center_m": list(c.center_m), "radius_m": c.radius_m},
        "airframe": {"v_c_mps": a.v_c_mps, "v_min_mps": a.v_min_mps, "v_max_mps": a.v_max_mps,
                     "omega_max_radps": a.omega_max_radps, "r_uav_m": a.r_uav_m},
        "coordination": coord,
        "sim": sim,
        "uavs": [{"id": u.id, "x_m": u.x_m, "y_m": u.y_m, **_heading(u.theta_rad)} for u in starts],
    }


def assumption1_conflicts(scenario: Scenario) -> list[tuple[int, int]]:
    """Pairs of UAV ids whose starts break the paper's Assumption 1: the squares of edge
    ``2 (R_l + r_uav)`` centred on each initial (right) loiter circle, one edge parallel to the
    corridor, overlap (see companion/law/geometry.py)."""
    from .law.geometry import assumption1_square, squares_overlap

    p = scenario.params
    cx0, cy0 = p.circle.center_m
    half = p.r_l_m + p.airframe.r_uav_m
    sq = [(u.id, *assumption1_square(u.x_m - cx0, u.y_m - cy0, u.theta_rad, p.r_l_m)) for u in scenario.uavs]
    out = []
    # sort by x so only neighbours within one square diagonal are tested (N log N for big swarms)
    sq.sort(key=lambda s: s[1][0])
    reach = 2.0 * math.sqrt(2.0) * half
    for a in range(len(sq)):
        for b in range(a + 1, len(sq)):
            if sq[b][1][0] - sq[a][1][0] > reach:
                break
            if squares_overlap(sq[a][1], sq[a][2], sq[b][1], sq[b][2], half):
                out.append(tuple(sorted((sq[a][0], sq[b][0]))))
    return sorted(out)


def clearance_n_max(params: LawParams) -> int:
    """The clearance rule's estimate of N_max: a UAV joins only when an arc ``(c l_a + s)`` behind its
    arrival point is empty, so about ``floor(2 pi R_o / (c l_a + s))`` fit. An estimate, not a
    bound (UAVs close up on the circle: 20 of a ring of 25 joined where it says 17);
    ``tools/nmax.py`` measures the N the simulator brings on."""
    return int(2.0 * math.pi / params.clearance_rad)


def check_starts(scenario: Scenario, field: str = "uavs") -> list[str]:
    """Refuse starts that break Assumption 1, naming the pairs (:class:`ConfigError`); return
    warnings (N above the clearance rule's N_max) for the caller to print."""
    bad = assumption1_conflicts(scenario)
    if bad:
        pairs = ", ".join(f"{a}-{b}" for a, b in bad[:5]) + (f" and {len(bad) - 5} more" if len(bad) > 5 else "")
        raise ConfigError(field, f"UAVs {pairs} start too close: their Assumption-1 squares "
                          f"(edge 2 (R_l + r_uav) = {2 * (scenario.params.r_l_m + scenario.params.airframe.r_uav_m):.0f} m "
                          "about each initial loiter circle) overlap", "move the starts apart")
    warnings = []
    p = scenario.params
    centres = [(u.id, right_loiter_centre(u.x_m, u.y_m, u.theta_rad, p.r_l_m)) for u in scenario.uavs]
    near = [(a, b, math.dist(ca, cb) - 2.0 * p.r_l_m) for i, (a, ca) in enumerate(centres)
            for b, cb in centres[i + 1:] if math.dist(ca, cb) - 2.0 * p.r_l_m < p.safety_distance_m]
    if near:
        a, b, gap = min(near, key=lambda t: t[2])
        warnings.append(f"the initial loiter circles of UAVs {a} and {b} are {gap:.1f} m apart, under the safety "
                        f"distance {p.safety_distance_m:g} m ({len(near)} pair(s)): Assumption 1 allows it, but two "
                        "UAVs loitering side by side may come that close before the law decides anything")
    n, n_max = len(scenario.uavs), clearance_n_max(scenario.params)
    if n > n_max:
        warnings.append(f"{n} UAVs is more than the clearance rule's estimate N_max ~ {n_max} for this circle "
                        f"(2 pi R_o / (c l_a + s)): those that find no gap keep loitering at their Decision "
                        f"Points (tools/nmax.py measures the limit)")
    return warnings
