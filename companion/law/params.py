"""Validated, frozen parameters of the coordination law, and their derived geometry.

Everything here is SI: metres, seconds, radians. YAML keys carry their unit in the name
(``radius_m``, ``omega_max_radps``); degrees appear only in keys that say ``_deg``.
Loading refuses unknown keys, non-finite or non-positive values and inconsistent sets
(``R_o < R_l``, ``v_c`` outside ``[v_min, v_max]``) with a :class:`ConfigError` whose
message names the field and the fix.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Mapping


class ConfigError(ValueError):
    """A configuration value is wrong. ``str()`` is one line: the field, what is wrong, the fix."""

    def __init__(self, field_path: str, problem: str, fix: str = ""):
        self.field_path = field_path
        self.problem = problem
        self.fix = fix
        text = f"{field_path}: {problem}"
        if fix:
            text += f" (fix: {fix})"
        super().__init__(text)


# ----------------------------------------------------------------------------- helpers

#: no configuration number is larger than this in SI units (metres, seconds, m/s, rad/s)
MAX_MAGNITUDE = 1.0e9


def _number(path: str, value: Any) -> float:
    if isinstance(value, str):
        try:
            float(value)
        except ValueError:
            pass
        else:  # YAML 1.1 reads 3e3 (no dot) as text
            raise ConfigError(path, f"is the text {value!r}, not a number (YAML needs a dot: 3.0e3)",
                              "write it as a plain number, e.g. 3000 or 3.0e3")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(path, f"must be a number, got {value!r}", "write a plain number")
    out = float(value)
    if not math.isfinite(out):
        raise ConfigError(path, f"must be finite, got {value!r}", "write a finite number")
    if abs(out) > MAX_MAGNITUDE:   # metres, seconds, m/s: nothing here is that large; 1e300 overflows the geometry
        raise ConfigError(path, f"is too large: {value!r}", f"write a value within +-{MAX_MAGNITUDE:g} (SI units)")
    return out


def _positive(path: str, value: Any) -> float:
    out = _number(path, value)
    if out <= 0.0:
        raise ConfigError(path, f"must be > 0, got {value!r}", "use a positive value")
    return out


def _non_negative(path: str, value: Any) -> float:
    out = _number(path, value)
    if out < 0.0:
        raise ConfigError(path, f"must be >= 0, got {value!r}", "use zero or a positive value")
    return out


def check_keys(path: str, data: Any, allowed: set[str], required: set[str] = frozenset()) -> dict:
    """Refuse a non-mapping, unknown keys and missing required keys, naming the field."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(path, f"must be a mapping, got {type(data).__name__}", "write key: value pairs")
    for key in data:
        if key not in allowed:
            raise ConfigError(
                f"{path}.{key}" if path else str(key),
                "unknown key",
                "remove it or use one of: " + ", ".join(sorted(allowed)),
            )
    for key in sorted(required):
        if key not in data:
            raise ConfigError(f"{path}.{key}" if path else key, "is required", f"add {key}")
    return dict(data)


def _from_mapping(cls, path: str, data: Any, converters: Mapping[str, Any], required: set[str]):
    """Build a frozen dataclass from YAML, each key passed through its validator."""
    raw = check_keys(path, data, set(converters), required)
    kwargs = {key: conv(f"{path}.{key}", raw[key]) for key, conv in converters.items() if key in raw}
    return cls(**kwargs)


#: the coordination strategies ``coordination.strategy`` accepts
STRATEGIES = ("paper", "fast")


def _strategy(path: str, value: Any) -> str:
    if value not in STRATEGIES:
        raise ConfigError(path, f"unknown strategy {value!r}", "use one of: " + ", ".join(STRATEGIES))
    return value


#: how the UAVs space themselves on the circle ``coordination.spacing`` accepts
SPACINGS = ("slots", "even")


def _spacing(path: str, value: Any) -> str:
    if value not in SPACINGS:
        raise ConfigError(path, f"unknown spacing {value!r}", "use one of: " + ", ".join(SPACINGS))
    return value


def _switch(path: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(path, f"must be true or false, got {value!r}", "write true or false")
    return value


# ----------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class Airframe:
    """Kinematic bounds of eq. (1) and the vehicle's physical radius."""

    v_c_mps: float
    v_min_mps: float
    v_max_mps: float
    omega_max_radps: float
    r_uav_m: float

    def validate(self, path: str = "airframe") -> "Airframe":
        if self.v_max_mps <= self.v_min_mps:
            raise ConfigError(f"{path}.v_max_mps", f"must be > v_min_mps ({self.v_min_mps:g}), got {self.v_max_mps:g}",
                              "raise v_max_mps or lower v_min_mps")
        if not self.v_min_mps <= self.v_c_mps <= self.v_max_mps:
            raise ConfigError(f"{path}.v_c_mps",
                              f"must lie in [v_min_mps, v_max_mps] = [{self.v_min_mps:g}, {self.v_max_mps:g}], got {self.v_c_mps:g}",
                              "choose a cruise speed between the bounds")
        return self

    @classmethod
    def from_dict(cls, data: Any, path: str = "airframe") -> "Airframe":
        conv = {f.name: _positive for f in fields(cls)}
        return _from_mapping(cls, path, data, conv, set(conv)).validate(path)


@dataclass(frozen=True)
class Circle:
    """The objective circle, in the local East-North frame (metres)."""

    radius_m: float
    center_m: tuple[float, float] = (0.0, 0.0)

    @classmethod
    def from_dict(cls, data: Any, path: str = "circle") -> "Circle":
        def center(p, v):
            if not isinstance(v, (list, tuple)) or len(v) != 2:
                raise ConfigError(p, f"must be [east_m, north_m], got {v!r}", "write two numbers in brackets")
            return (_number(p + "[0]", v[0]), _number(p + "[1]", v[1]))

        def radius(p, v):
            r = _positive(p, v)
            if r > 1.0e5:
                raise ConfigError(p, f"must be <= 100 km, got {v!r}", "give the circle's radius in metres")
            return r

        out = _from_mapping(cls, path, data, {"center_m": center, "radius_m": radius}, {"radius_m"})
        return out

@dataclass(frozen=True)
class Coordination:
    """Coordination parameters; ``None`` means 'the paper's default', resolved in :class:`LawParams`.

    Thresholds replace the paper's equalities (its own conclusion asks for it):

    - ``leave_tolerance_rad``: the Leave Point fires once the bearing to the centre minus the
      heading has come within this of zero (it grows monotonically while loitering clockwise).
    - ``dp_tolerance_m``: the Decision Point decision is taken this far *before* the exact DP,
      so a step that jumps past it still loiters outside the circle's safety margin.
    - ``fcp_tolerance_m``: the Final Approach turn starts this far before the exact FCP (0: the
      half-step lead alone centres it on the FCP).
    - ``loop_tolerance_rad``: a loiter counts as complete after ``2 pi - loop_tolerance_rad``
      of turn; the arc of the Final Approach after ``psi - loop_tolerance_rad``.
    - ``doc_tie_m``: two DOCs within this are equal for the priority rule (then heading decides).
    - ``block_hysteresis_m``: a corridor counts as free again only once the blocking distance
      exceeds its threshold by this much, so a jittery peer position cannot make the state chatter.
    """

    clearance_c: float = 2.0
    detection_range_m: float | None = None
    safety_distance_m: float | None = None
    leave_tolerance_rad: float = 0.02
    dp_tolerance_m: float = 2.0
    fcp_tolerance_m: float = 0.0
    loop_tolerance_rad: float = 0.02
    doc_tie_m: float = 1.0
    block_hysteresis_m: float = 5.0
    k_radial: float = 2.0          # on-circle: dimensionless gain of the radial vector field
    k_heading_radps: float = 0.5   # on-circle and cruise: heading-error gain, 1/s
    k_phase_per_s: float = 0.05    # on-circle: speed correction = k_phase_per_s * R_o * phase error (m/s)
    line_gain_per_m: float = 0.01  # cruise: cross-track error to heading correction, rad per metre
    #: wind the loiters are sized for: R_l = (v_c + W) / omega_nom, so a ground-referenced loiter
    #: stays within the nominal rate downwind (0 = the paper's R_l = v_c / omega_max)
    design_wind_mps: float = 0.0
    #: loiters and the final arc are planned at omega_nom = this fraction of omega_max, so the turn
    #: rate between omega_nom and omega_max is authority left to correct what a real airframe
    #: really flies (1.0 = the paper's ideal kinematics, no authority left)
    nominal_turn_fraction: float = 0.8
    #: ``paper`` (the paper's law, the default) or ``fast`` (companion/law/fast.py: the shorter start
    #: turn, following on a shared corridor, speed chosen to meet a free slot; README "The law")
    strategy: str = "paper"
    #: ``fast`` only: loiters and the final arc (radius R_l) are flown at the speed that turns at
    #: this fraction of omega_max, at most v_max (and never below v_c). The default keeps 20 % of the
    #: turn rate to hold the ground circle, as nominal_turn_fraction does: at 0.96 (4 % left) loiters
    #: drifted out 28 m on ArduPlane and 61 m on JSBSim in 4 m/s of wind. 0.96 suits the ideal
    #: kinematics (a campaign) only.
    fast_arc_turn_fraction: float = 0.8
    #: ``fast`` only: rule 3 (the speed that meets a free slot, an optimisation and never a safety
    #: gate) reads the peers out to this many detection ranges, where the radio carries that far;
    #: every other rule sees the detection range only. 1 = the paper's limited detection everywhere
    fast_traffic_reach: float = 1.0
    #: ``fast`` only: how far the airframe's ground speed along the final approach may differ from the
    #: commanded ``v_arc`` either way, wind aside (speed tracking, the acceleration from a slower
    #: cruise). Rules 9 and 10 date our arrival with it: the real ArduPlane flew its final approaches
    #: at 17.3-20.0 m/s for 18 (mean 18.2-18.5), the JSBSim stand-in within 0.4 m/s. An autopilot that
    #: does not fly the commanded speed (PX4 OFFBOARD) is dated over v_min..v_max, whatever this says
    fast_speed_tolerance_mps: float = 1.0
    #: ``fast`` only: rule 11, the direct join (companion/law/fast_direct.py): from a loiter, straight and
    #: the final right turn on whatever line is shortest, once no peer off the circle can reach that way in
    fast_direct_join: bool = True
    #: on the circle: ``slots`` (each UAV keeps the slot it arrived in, the paper's) or ``even`` (once
    #: every peer in view is on the circle, each UAV steers to the middle of its neighbours ahead and
    #: behind, so the swarm spreads evenly; README "Even spacing")
    spacing: str = "slots"

    @classmethod
    def from_dict(cls, data: Any, path: str = "coordination") -> "Coordination":
        conv: dict[str, Any] = {f.name: _positive for f in fields(cls)}
        conv["strategy"] = _strategy
        conv["spacing"] = _spacing
        conv["fast_direct_join"] = _switch
        for name in ("leave_tolerance_rad", "dp_tolerance_m", "fcp_tolerance_m", "loop_tolerance_rad",
                     "doc_tie_m", "block_hysteresis_m", "design_wind_mps", "fast_speed_tolerance_mps"):
            conv[name] = _non_negative
        out = _from_mapping(cls, path, data, conv, set())
        if out.nominal_turn_fraction > 1.0:
            raise ConfigError(f"{path}.nominal_turn_fraction",
                              f"must be in (0, 1] (a fraction of omega_max), got {out.nominal_turn_fraction:g}",
                              "use 0.8 (20 % of the turn rate kept to correct errors), or 1.0 for the paper's ideal")
        if out.fast_arc_turn_fraction > 1.0:
            raise ConfigError(f"{path}.fast_arc_turn_fraction",
                              f"must be in (0, 1] (a fraction of omega_max), got {out.fast_arc_turn_fraction:g}",
                              "use 0.8 (20 % of the turn rate kept to hold the circle), 0.96 on the ideal kinematics only")
        if not (math.isfinite(out.fast_traffic_reach) and out.fast_traffic_reach >= 1.0):
            raise ConfigError(f"{path}.fast_traffic_reach", f"must be >= 1 (detection ranges), got {out.fast_traffic_reach:g}",
                              "use 1 (the paper's limited detection) or how far the radio carries, e.g. 3")
        if out.clearance_c <= 1.0:
            raise ConfigError(f"{path}.clearance_c", f"must be > 1 (the paper's condition), got {out.clearance_c:g}",
                              "use 2.0, the paper's conservative value")
        return out


@dataclass(frozen=True)
class LawParams:
    """Everything the law needs, validated, with the derived geometry computed once.

    Derived (paper section 3, ALGORITHM.md):

    - ``omega_nom_radps = f omega_max``: the nominal turn rate loiters are planned at (``f`` the
      nominal turn fraction); the law may turn up to ``omega_max`` to correct errors.
    - ``r_l_m = (v_c + W) / omega_nom``: loiter radius (``W`` the design wind, 0 by default).
    - ``d_fcp_m = sqrt(R_o^2 + 2 R_o R_l)``: distance of the Final Cruise Point from the centre.
    - ``d_dp_m = sqrt((R_o + R_l + s)^2 - R_l^2)``: distance of the Decision Point, ``s`` the
      safety distance (the paper's ``2 r_uav``).
    - ``psi_rad = arccos(R_l / (R_o + R_l))``: turn of the Final Approach; ``l_a_m = R_l psi``.
    - ``arrival_offset_rad = atan(R_l / d_fcp)``: ``alpha_arr - phi``.
    - ``clearance_rad = (c l_a + s) / R_o``: the arc behind ``alpha_arr`` that must be empty.
    """

    airframe: Airframe
    circle: Circle
    coordination: Coordination
    omega_nom_radps: float = field(init=False)
    r_l_m: float = field(init=False)
    safety_distance_m: float = field(init=False)
    detection_range_m: float = field(init=False)
    d_fcp_m: float = field(init=False)
    d_dp_m: float = field(init=False)
    psi_rad: float = field(init=False)
    l_a_m: float = field(init=False)
    arrival_offset_rad: float = field(init=False)
    clearance_rad: float = field(init=False)
    omega_circle_radps: float = field(init=False)

    def __post_init__(self):
        a, c, k = self.airframe, self.circle, self.coordination
        w_nom = k.nominal_turn_fraction * a.omega_max_radps
        r_l = (a.v_c_mps + k.design_wind_mps) / w_nom
        r_o = c.radius_m
        if r_o < r_l:
            raise ConfigError("circle.radius_m",
                              f"must be >= the loiter radius R_l = (v_c + design wind)/omega_nom = {r_l:.1f} m, got {r_o:g}",
                              f"enlarge the circle to at least {r_l:.1f} m or raise omega_max_radps")
        s = 2.0 * a.r_uav_m if k.safety_distance_m is None else k.safety_distance_m
        if s < 2.0 * a.r_uav_m:
            raise ConfigError("coordination.safety_distance_m",
                              f"must be >= 2 r_uav = {2 * a.r_uav_m:g} m (contact), got {s:g}",
                              "use at least twice r_uav_m")
        det = (4.0 * math.sqrt(2.0) + 2.0) * r_l + s if k.detection_range_m is None else k.detection_range_m
        d_fcp = math.sqrt(r_o * r_o + 2.0 * r_o * r_l)
        d_dp = math.sqrt((r_o + r_l + s) ** 2 - r_l * r_l)
        psi = math.acos(r_l / (r_o + r_l))
        l_a = r_l * psi
        put = object.__setattr__
        put(self, "omega_nom_radps", w_nom)
        put(self, "r_l_m", r_l)
        put(self, "safety_distance_m", s)
        put(self, "detection_range_m", det)
        put(self, "d_fcp_m", d_fcp)
        put(self, "d_dp_m", d_dp)
        put(self, "psi_rad", psi)
        put(self, "l_a_m", l_a)
        put(self, "arrival_offset_rad", math.atan(r_l / d_fcp))
        put(self, "clearance_rad", (k.clearance_c * l_a + s) / r_o)
        put(self, "omega_circle_radps", a.v_c_mps / r_o)
        if a.v_c_mps / r_o > a.omega_max_radps:  # implied by R_o >= R_l; kept as a guard
            raise ConfigError("circle.radius_m", "v_c / R_o exceeds omega_max", "enlarge the circle")

    @classmethod
    def from_dicts(cls, airframe: Any, circle: Any, coordination: Any = None) -> "LawParams":
        return cls(Airframe.from_dict(airframe), Circle.from_dict(circle), Coordination.from_dict(coordination))

    def describe(self) -> dict[str, float]:
        """Derived values for reports, in the units their names say."""
        return {
            "R_l_m": self.r_l_m,
            "omega_nom_radps": self.omega_nom_radps,
            "d_fcp_m": self.d_fcp_m,
            "d_dp_m": self.d_dp_m,
            "psi_deg": math.degrees(self.psi_rad),
            "l_a_m": self.l_a_m,
            "arrival_offset_deg": math.degrees(self.arrival_offset_rad),
            "clearance_arc_m": self.clearance_rad * self.circle.radius_m,
            "clearance_deg": math.degrees(self.clearance_rad),
            "detection_range_m": self.detection_range_m,
            "safety_distance_m": self.safety_distance_m,
            "loiter_period_s": 2 * math.pi * self.r_l_m / self.airframe.v_c_mps,
        }


def loop_resonance(params: LawParams, speed_flown: bool = False, tolerance: float = 0.05, k_max: int = 4) -> int | None:
    """``k`` when the UAVs fly a fixed speed and ``R_o / R_l`` is within ``tolerance`` (relative) of a whole
    number ``k <= k_max``, else None. The speed is fixed under the paper's law (``v_c`` everywhere) and,
    for either strategy, where the autopilot does not fly the commanded speed (``speed_flown`` False:
    PX4's fixed-wing OFFBOARD flies its trim). A loop of ``R_l`` then lasts ``1/k`` of the circle's
    period, so a UAV refused at its Decision Point meets the traffic on the circle at the same ``k``
    points of it loop after loop, and can be refused at each of them for ever. With 3 UAVs and starts
    perturbed (tests/test_px4_scenario.py): at ``2 R_l`` 136 of 1,000 in ``paper`` and 21 in ``fast``
    (none with fast's speeds flown), at ``1.05 R_l`` 48 of 300 in ``paper``; none at 1.9, 2.1, 3 and 4
    ``R_l``. The more UAVs on the circle, the more of a larger ``k``'s points they can hold."""
    if speed_flown and params.coordination.strategy != "paper":
        return None
    ratio = params.circle.radius_m / params.r_l_m
    k = round(ratio)
    return k if 1 <= k <= k_max and abs(ratio - k) <= tolerance * k else None
