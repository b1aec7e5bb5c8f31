"""A campaign's spec (per-case parameters as numbers, ranges or lists; run settings),
validated with one-line errors, and the seeded cases drawn from it."""
from __future__ import annotations

import itertools
import math
import random
import re
from dataclasses import dataclass, field
from typing import Any

from companion.law.params import SPACINGS, STRATEGIES, ConfigError, LawParams, check_keys  # paper, fast; slots, even



#: spec keys that are per-case parameters: number | "lo-hi" | [list], and their defaults
PARAM_DEFAULTS: dict[str, Any] = {
    "n": "2-12",
    "radius_m": "300-2500",
    "v_c_mps": "8-30",
    "v_min_frac": 0.8,           # v_min = v_min_frac * v_c
    "v_max_frac": 1.2,           # v_max = v_max_frac * v_c
    "omega_max_radps": "0.06-0.3",
    "clearance_c": "1.5-3",
    "safety_distance_m": "3-30",
    "r_uav_m": 1.5,
    "strategy": "paper",
}
#: spec keys that shape the campaign
RUN_DEFAULTS: dict[str, Any] = {
    "runs": 100,
    "seed": 1,
    "n_frac_cap": 0.6,
    "dt_turn_rad": 0.02,         # step: dt = dt_turn_rad / omega_max (turn per step)
    "t_max_s": 4000.0,
    "settle_s": 60.0,
    "stall_loops": 20.0,
    "nmax_c": [],                # c values for the ring N_max (tools/nmax.py's method); [] = skip
    "spacing": "slots",          # coordination.spacing of every swarm: slots | even (acts once all are on)
    "fast_arc_turn_fraction": 0.8,   # fast's loiters and final arc turn at this fraction of omega_max
    "alone": False,              # also fly each UAV of a swarm alone: the law's own time, without waiting
    "fast_traffic_reach": 1.0,   # fast's rule 3 reads the peers out to this many detection ranges
}
INT_KEYS = {"n", "runs", "seed"}
COLUMNS = ("case", "seed", "strategy", "n", "radius_m", "v_c_mps", "v_min_mps", "v_max_mps", "omega_max_radps",
           "clearance_c", "safety_distance_m", "r_l_m", "n_cap", "dt_s", "t_max_s", "status", "ok", "converged",
           "deadlock", "t_all_s", "bound_s", "ratio", "slowest_id", "min_sep_m", "min_sep_ratio",
           "violation_steps", "bound_violations", "ca_loops", "last_join_s", "last_id", "last_loops", "last_wait",
           "ratio_alone", "wait_s", "sim_s", "wall_s", "error")

#: the law's field names to the campaign's keys (an error names what the user wrote)
_FLAG_OF = {"radius_m": "radius_m", "v_c_mps": "v_c_mps", "v_max_mps": "v_max_frac", "v_min_mps": "v_min_frac",
            "omega_max_radps": "omega_max_radps", "safety_distance_m": "safety_distance_m", "r_uav_m": "r_uav_m",
            "clearance_c": "clearance_c"}

_NUM = r"(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_RANGE = re.compile(rf"\s*({_NUM})\s*-\s*({_NUM})\s*")


# ----------------------------------------------------------------------------- the spec


@dataclass(frozen=True)
class Spec:
    """A validated campaign: per-case parameters (fixed, range or sweep list) and run settings."""

    params: dict[str, Any]
    runs: int = 100
    seed: int = 1
    n_frac_cap: float = 0.6
    dt_turn_rad: float = 0.02
    t_max_s: float = 4000.0
    settle_s: float = 60.0
    stall_loops: float = 20.0
    nmax_c: tuple[float, ...] = ()
    spacing: str = "slots"
    fast_arc_turn_fraction: float = 0.8
    alone: bool = False
    fast_traffic_reach: float = 1.0
    source: dict = field(default_factory=dict)

    def sweeps(self) -> list[dict[str, Any]]:
        """One dict per combination of the swept (list) parameters ({} when nothing is swept)."""
        keys = [k for k, v in self.params.items() if isinstance(v, list) and k != "strategy"]
        return [dict(zip(keys, combo)) for combo in itertools.product(*(self.params[k] for k in keys))] or [{}]


def _value(path: str, key: str, v: Any) -> Any:
    """A fixed number, a (lo, hi) range tuple, or a list of fixed values; validated."""
    if key == "strategy":
        if isinstance(v, str) and "," in v:
            v = [x.strip() for x in v.split(",")]
        vals = v if isinstance(v, list) else [v]
        for s in vals:
            if s not in STRATEGIES:
                raise ConfigError(path, f"unknown strategy {s!r}", "use one of: " + ", ".join(STRATEGIES))
        return list(vals) if isinstance(v, list) else v
    if isinstance(v, list):
        if not v:
            raise ConfigError(path, "empty list", "give at least one value")
        return [_value(f"{path}[{i}]", key, x) for i, x in enumerate(v)]
    if isinstance(v, str):
        m = _RANGE.fullmatch(v)
        if m:
            lo, hi = float(m.group(1)), float(m.group(2))
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
                raise ConfigError(path, f"range {v!r} must be lo-hi with lo <= hi", "write e.g. 2-12")
            if key in INT_KEYS and (lo != int(lo) or hi != int(hi)):
                raise ConfigError(path, f"range {v!r} must be whole numbers", "write e.g. 2-12")
            if lo <= 0:
                raise ConfigError(path, f"range {v!r} must be positive", "use values > 0")
            return (int(lo), int(hi)) if key in INT_KEYS else (lo, hi)
        if "," in v:
            return _value(path, key, [_parse_number(f"{path}", x.strip(), key) for x in v.split(",")])
        v = _parse_number(path, v, key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise ConfigError(path, f"must be a positive number, a range 'lo-hi' or a list, got {v!r}",
                          "write e.g. 10, 8-30 or [1.5, 2, 3]")
    if key in INT_KEYS:
        if v != int(v):
            raise ConfigError(path, f"must be a whole number, got {v!r}", "write e.g. 6")
        return int(v)
    return float(v)


def _parse_number(path: str, s: str, key: str) -> float:
    try:
        return int(s) if key in INT_KEYS and re.fullmatch(r"\d+", s) else float(s)
    except ValueError:
        raise ConfigError(path, f"not a number, range 'lo-hi' or list 'a,b,c': {s!r}",
                          "write e.g. 10, 8-30 or 1.5,2,3") from None


def make_spec(data: Any, source: str = "spec") -> Spec:
    """Validate a spec mapping (YAML or flags); unknown keys, bad values and ranges refused."""
    raw = check_keys("", data, set(PARAM_DEFAULTS) | set(RUN_DEFAULTS))
    params = {k: _value(k, k, raw.get(k, d)) for k, d in PARAM_DEFAULTS.items()}
    run: dict[str, Any] = {}
    for k, d in RUN_DEFAULTS.items():
        v = raw.get(k, d)
        if k == "nmax_c":
            vals = v if isinstance(v, list) else ([] if v in (None, "") else [v])
            if isinstance(v, str):
                vals = [x for x in v.split(",") if x.strip()]
            out = []
            for i, x in enumerate(vals):
                x = _value(f"nmax_c[{i}]", "c", x)
                if not isinstance(x, float) or x <= 1.0:
                    raise ConfigError(f"nmax_c[{i}]", f"must be a number > 1, got {x!r}", "write e.g. 1.5,2,3")
                out.append(x)
            run[k] = tuple(out)
            continue
        if k == "alone":
            if isinstance(v, str) and v.lower() in ("true", "false", "1", "0", "yes", "no"):
                v = v.lower() in ("true", "1", "yes")
            if not isinstance(v, bool):
                raise ConfigError(k, f"must be true or false, got {v!r}", "write alone: true")
            run[k] = v
            continue
        if k == "spacing":
            if v not in SPACINGS:
                raise ConfigError(k, f"unknown spacing {v!r}", "use one of: " + ", ".join(SPACINGS))
            run[k] = v
            continue
        v = _value(k, k, v)
        if isinstance(v, (list, tuple)):
            raise ConfigError(k, "must be a single number", f"write e.g. {d}")
        run[k] = v
    for k in ("v_min_frac", "v_max_frac"):
        vals = params[k] if isinstance(params[k], list) else [params[k]]
        for v in vals:
            lo, hi = v if isinstance(v, tuple) else (v, v)
            if k == "v_min_frac" and hi > 1.0 or k == "v_max_frac" and lo < 1.0:
                raise ConfigError(k, f"{k} must keep v_c within [v_min, v_max], got {v!r}",
                                  "v_min_frac <= 1 <= v_max_frac")
    for k in ("n",):
        for v in (params[k] if isinstance(params[k], list) else [params[k]]):
            lo = v[0] if isinstance(v, tuple) else v
            if lo < 2:
                raise ConfigError(k, f"a swarm needs at least 2 UAVs, got {v!r}", "write e.g. 2-12")
    if not run["fast_arc_turn_fraction"] <= 1.0:
        raise ConfigError("fast_arc_turn_fraction", f"must be in (0, 1] (a fraction of omega_max), got "
                          f"{run['fast_arc_turn_fraction']:g}", "write 0.8 (the law's default) or 0.96 (ideal kinematics)")
    if not (math.isfinite(run["fast_traffic_reach"]) and run["fast_traffic_reach"] >= 1.0):
        raise ConfigError("fast_traffic_reach", f"must be >= 1 (detection ranges), got {run['fast_traffic_reach']:g}",
                          "write 1 (the paper's model) or the radio's reach, e.g. 3")
    if not 0.0 < run["n_frac_cap"] <= 1.0:
        raise ConfigError("n_frac_cap", f"must be in (0, 1], got {run['n_frac_cap']:g}", "write e.g. 0.6")
    return Spec(params=params, **run, source=dict(raw) if isinstance(raw, dict) else {})


# ----------------------------------------------------------------------------- cases


def capacity(params: LawParams) -> int:
    """How many clearance arcs ``c l_a + s`` fit round the circle (companion.scenario.clearance_n_max)."""
    from companion.scenario import clearance_n_max
    return clearance_n_max(params)


def law_params(case: dict) -> LawParams:
    v_c = case["v_c_mps"]
    return LawParams.from_dicts(
        {"v_c_mps": v_c, "v_min_mps": case["v_min_frac"] * v_c, "v_max_mps": case["v_max_frac"] * v_c,
         "omega_max_radps": case["omega_max_radps"], "r_uav_m": case["r_uav_m"]},
        {"radius_m": case["radius_m"]},
        {"clearance_c": case["clearance_c"], "safety_distance_m": case["safety_distance_m"],
         "strategy": case["strategy"] if isinstance(case.get("strategy"), str) else "paper",
         "spacing": case.get("spacing", "slots"),
         "fast_arc_turn_fraction": case.get("fast_arc_turn_fraction", 0.8),
         "fast_traffic_reach": case.get("fast_traffic_reach", 1.0)})


def _draw(rng: random.Random, key: str, v: Any) -> Any:
    if isinstance(v, tuple):
        return rng.randint(v[0], v[1]) if key in INT_KEYS else rng.uniform(v[0], v[1])
    return v


def make_cases(spec: Spec) -> list[dict]:
    """The campaign's cases, deterministic for the spec: ``runs`` per sweep combination.

    Parameters are drawn until they make a valid law (``R_o >= R_l``, safety distance >= 2 r_uav)
    whose capacity admits the drawn ``N`` (``N <= n_frac_cap N_cap``).
    """
    cases = []
    k = 0
    for combo in spec.sweeps():
        for _ in range(spec.runs):
            rng = random.Random(spec.seed * 1_000_003 + k)
            last: ConfigError | None = None
            for _attempt in range(1000):
                case = {key: _draw(rng, key, combo.get(key, v)) for key, v in spec.params.items()}
                try:
                    p = law_params(case)
                except ConfigError as exc:
                    last = exc
                    continue
                last = None
                cap_n = int(math.floor(spec.n_frac_cap * capacity(p)))
                n_lo = spec.params["n"][0] if isinstance(spec.params["n"], tuple) else case["n"]
                if cap_n < n_lo:
                    continue
                if isinstance(combo.get("n", spec.params["n"]), tuple):
                    lo, hi = combo.get("n", spec.params["n"])
                    case["n"] = rng.randint(lo, min(hi, cap_n))
                elif case["n"] > cap_n:
                    continue
                break
            else:
                if last is not None:
                    raise ConfigError(_FLAG_OF.get(last.field_path.split(".")[-1], last.field_path),
                                      "no drawn parameters make a valid law: " + last.problem,
                                      last.fix or "widen the ranges")
                raise ConfigError("n", "no drawn parameters admit the requested N within n_frac_cap of the "
                                  "circle's capacity", "lower n, raise radius_m or n_frac_cap")
            case["seed"] = rng.randrange(2 ** 31)
            case.update(dt_turn_rad=spec.dt_turn_rad, t_max_s=spec.t_max_s, settle_s=spec.settle_s,
                        stall_loops=spec.stall_loops, spacing=spec.spacing,
                        fast_arc_turn_fraction=spec.fast_arc_turn_fraction, alone=spec.alone,
                        fast_traffic_reach=spec.fast_traffic_reach)
            # each swarm once per strategy listed: the same parameters and starts, consecutive cases
            strategies = spec.params["strategy"]
            for st in (strategies if isinstance(strategies, list) else [strategies]):
                cases.append(dict(case, strategy=st, case=len(cases)))
            k += 1
    return cases


# ----------------------------------------------------------------------------- one run
