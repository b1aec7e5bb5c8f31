"""``orbit campaign``: many swarms on the kinematic simulator, each checked and scored against the bound.

    orbit campaign --runs 10000 --seed 1 --n 2-12 --out out/campaign
    orbit campaign SPEC.yaml [--workers 2 | --scheduler tcp://HOST:8786]

A *case* is one swarm flown by one strategy (``--strategy paper,fast``: each swarm by both, as
consecutive cases with the same parameters and starts): its parameters, drawn from the spec, and
its starts (random Assumption-1 starts, :func:`sitl.generate.random_starts`, seeded per swarm). Every parameter of the spec is a
number (fixed), a range ``"lo-hi"`` (drawn uniformly per case) or a list (swept: the campaign flies
``runs`` cases for every combination of the lists). The cases are flown in-process on the kinematic
simulator (no plots, no trajectory kept) by a local process pool, or by a Dask distributed cluster.

Each run is checked:

- **converged**: every UAV on the circle before ``t_max`` (``t_all_s``: the last UAV's arrival);
- **separation**: the smallest pairwise distance over every step against the safety distance
  (``violation_steps``: steps below it);
- **command bounds**: every command within ``[v_min, v_max]`` and ``|omega| <= omega_max``;
- **deadlock**: defined here as *no progress for a long time*: the run reaches ``t_max`` with a UAV
  not on the circle and no UAV has joined the circle during the last ``stall_loops`` loiter
  periods (``2 pi / omega_max`` each). Progress is a UAV joining the circle: loops at a Decision
  Point are waiting, not progress, and a swarm whose last UAVs only loop for that long is stuck.
  A run that ends at ``t_max`` while UAVs still join is a *timeout* (not converged, no deadlock).
  ``t_max`` is generous: ``max(t_max_s, 6 bound + 40
  loiter periods)``;

and scored: ``ratio = t_all_s / bound_s``, the bound being the slowest UAV's Dubins-shortest
time onto the circle (:mod:`sitl.bound`). ``N`` is drawn up to ``n_frac_cap`` times the circle's
capacity ``N_cap = floor(2 pi R_o / (c l_a + s))`` (the clearance arc each UAV on the circle
claims) and within the ``n`` range.

Outputs in ``--out``: ``runs.csv`` (one row per swarm), ``summary.json`` (the figures, the command,
wall time and throughput), ``ratio_hist.png``, ``min_separation.png`` and ``nmax_vs_c.png``.
Exit status 0 if every run flown is ok, 1 otherwise, 2 on bad input. ``--time-limit-s`` stops a
campaign after that wall time and reports the swarms flown (``stopped_at_time_limit`` in the summary).
"""
from __future__ import annotations

import csv
import itertools
import json
import math
import os
import random
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from companion.params import STRATEGIES, ConfigError, LawParams, check_keys  # STRATEGIES: paper, fast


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
}
INT_KEYS = {"n", "runs", "seed"}
COLUMNS = ("case", "seed", "strategy", "n", "radius_m", "v_c_mps", "v_min_mps", "v_max_mps", "omega_max_radps",
           "clearance_c", "safety_distance_m", "r_l_m", "n_cap", "dt_s", "t_max_s", "status", "ok", "converged",
           "deadlock", "t_all_s", "bound_s", "ratio", "slowest_id", "min_sep_m", "min_sep_ratio",
           "violation_steps", "bound_violations", "ca_loops", "last_join_s", "sim_s", "wall_s", "error")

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
    source: dict = field(default_factory=dict)

    def sweeps(self) -> list[dict[str, Any]]:
        """One dict per combination of the swept (list) parameters ({} when nothing is swept); the
        strategy is not among them: every swarm is flown by each strategy listed."""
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
         "strategy": case["strategy"] if isinstance(case.get("strategy"), str) else "paper"})


def _draw(rng: random.Random, key: str, v: Any) -> Any:
    if isinstance(v, tuple):
        return rng.randint(v[0], v[1]) if key in INT_KEYS else rng.uniform(v[0], v[1])
    return v


def make_cases(spec: Spec) -> list[dict]:
    """The campaign's cases, deterministic for the spec: ``runs`` per sweep combination, each swarm
    once per strategy listed (the same parameters and starts, consecutive cases: strategies are
    compared on the same swarms, and a time-limited campaign has flown each about equally).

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
                        stall_loops=spec.stall_loops)
            strategies = spec.params["strategy"]
            for st in (strategies if isinstance(strategies, list) else [strategies]):
                cases.append(dict(case, strategy=st, case=len(cases)))
            k += 1
    return cases


# ----------------------------------------------------------------------------- one run


def run_case(case: dict) -> dict:
    """Fly one case and check it; never raises (an error is a row with status 'error')."""
    from sitl.bound import swarm_bound
    from sitl.generate import make_scenario, random_starts
    from sitl.kinematic import simulate

    t0 = time.perf_counter()
    row: dict[str, Any] = {k: case.get(k) for k in ("case", "seed", "strategy", "n", "radius_m", "v_c_mps",
                                                      "omega_max_radps", "clearance_c", "safety_distance_m")}
    try:
        p = law_params(case)
        a = p.airframe
        row.update(v_min_mps=a.v_min_mps, v_max_mps=a.v_max_mps, r_l_m=p.r_l_m, n_cap=capacity(p))
        starts = random_starts(case["n"], p, seed=case["seed"])
        dt = case["dt_turn_rad"] / a.omega_max_radps
        loop_s = 2.0 * math.pi / a.omega_max_radps
        sc0 = make_scenario(f"case-{case['case']}", p, starts, dt_s=dt, t_max_s=1.0)
        bound = swarm_bound(sc0)
        t_max = max(case["t_max_s"], 6.0 * bound.swarm_s + 40.0 * loop_s)
        sc = make_scenario(sc0.name, p, starts, dt_s=dt, t_max_s=t_max, settle_s=case["settle_s"])
        res = simulate(sc, record=False)
        joins = {tr.uav_id: tr.t_s for tr in res.transitions if tr.mode == "ON_CIRCLE"}
        converged = len(joins) == case["n"]
        last_join = max(joins.values(), default=0.0)
        deadlock = (not converged) and (res.t_end_s - last_join) >= case["stall_loops"] * loop_s
        t_all = last_join if converged else None
        ca = sum(1 for tr in res.transitions if tr.mode == "COLLISION_AVOIDANCE")
        ok = converged and res.violation_steps == 0 and res.bound_violations == 0
        status = "ok" if ok else ("deadlock" if deadlock else "timeout" if not converged else
                                  "separation" if res.violation_steps else "bounds")
        row.update(dt_s=dt, t_max_s=t_max, status=status, ok=ok, converged=converged, deadlock=deadlock,
                   t_all_s=t_all, bound_s=bound.swarm_s, ratio=(t_all / bound.swarm_s if t_all is not None
                                                                 and bound.swarm_s > 0 else None),
                   slowest_id=bound.slowest_id, min_sep_m=res.min_sep_m,
                   min_sep_ratio=res.min_sep_m / p.safety_distance_m, violation_steps=res.violation_steps,
                   bound_violations=res.bound_violations, ca_loops=ca, last_join_s=last_join, sim_s=res.t_end_s,
                   error="")
    except Exception as exc:   # a bug or an impossible draw: recorded, the campaign goes on
        row.update(status="error", ok=False, converged=False, deadlock=False, error=f"{type(exc).__name__}: {exc}")
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_cases(cases: list[dict]) -> list[dict]:
    """A batch of cases (one task of the pool or the cluster)."""
    return [run_case(c) for c in cases]


def nmax_ring(c: float, n_limit: int = 60, t_max_s: float = 8000.0, strategy: str = "paper") -> dict:
    """tools/nmax.py's N_max at clearance ``c``: the paper airframe, R_o 1 km, N UAVs on a ring,
    the largest N of an unbroken run of successes from 2."""
    from sitl.generate import make_scenario, ring_starts
    from sitl.kinematic import simulate

    params = LawParams.from_dicts({"v_c_mps": 10.0, "v_min_mps": 8.0, "v_max_mps": 12.0, "omega_max_radps": 0.1,
                                   "r_uav_m": 1.5}, {"radius_m": 1000.0}, {"clearance_c": c, "strategy": strategy})
    best = 1
    for n in range(2, n_limit + 1):
        sc = make_scenario(f"ring-{n}", params, ring_starts(n, params), dt_s=0.1, t_max_s=t_max_s, settle_s=0.0)
        r = simulate(sc, record=False)
        on = len({tr.uav_id for tr in r.transitions if tr.mode == "ON_CIRCLE"})
        if not (on == n and r.violation_steps == 0 and r.bound_violations == 0):
            break
        best = n
    return {"c": c, "n_max": best, "n_cap": capacity(params), "strategy": strategy}


def _nmax_task(job: tuple[float, str]) -> dict:
    return nmax_ring(job[0], strategy=job[1])


# ----------------------------------------------------------------------------- executors


def _batches(cases: list[dict], size: int) -> list[list[dict]]:
    return [cases[i:i + size] for i in range(0, len(cases), size)]


def execute(cases: list[dict], workers: int = 2, scheduler: str | None = None,
            on_done=None, batch: int | None = None, deadline: float | None = None) -> list[dict]:
    """Fly every case on a local process pool (``workers``) or a Dask cluster (``scheduler``);
    ``on_done(rows)`` after each finished batch. Rows come back in case order.

    ``deadline`` (``time.monotonic()``): once past it, the batches not finished are cancelled and
    only the finished ones are returned."""
    if not cases:
        return []
    size = batch or max(1, min(20, len(cases) // (8 * max(1, workers))))
    chunks = _batches(cases, size)
    rows: list[dict] = []

    def got(part):
        rows.extend(part)
        if on_done is not None:
            on_done(part)

    if scheduler:
        from distributed import Client, as_completed

        with Client(scheduler, timeout="10s") as client:
            futures = client.map(run_cases, chunks, pure=False)
            for fut in as_completed(futures):
                got(fut.result())
                if deadline is not None and time.monotonic() > deadline:
                    client.cancel([f for f in futures if not f.done()])
                    break
    elif workers <= 1:
        for ch in chunks:
            got(run_cases(ch))
            if deadline is not None and time.monotonic() > deadline:
                break
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed as done

        ctx = mp.get_context("spawn" if sys.platform == "darwin" else "fork")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            futures = [pool.submit(run_cases, ch) for ch in chunks]
            for fut in done(futures):
                got(fut.result())
                if deadline is not None and time.monotonic() > deadline:
                    for f in futures:
                        f.cancel()
                    break
    rows.sort(key=lambda r: r["case"])
    return rows


# ----------------------------------------------------------------------------- outputs


def _quantile(xs: list[float], q: float) -> float | None:
    if not xs:
        return None
    xs = sorted(xs)
    k = (len(xs) - 1) * q
    lo, hi = math.floor(k), math.ceil(k)
    return xs[lo] + (xs[hi] - xs[lo]) * (k - lo)


def summarize_rows(rows: list[dict]) -> dict:
    ratios = [r["ratio"] for r in rows if r.get("ratio") is not None]
    seps = [r["min_sep_ratio"] for r in rows if r.get("min_sep_ratio") is not None]
    strategies = sorted({str(r.get("strategy")) for r in rows})
    out = {
        "runs": len(rows),
        "ok": sum(1 for r in rows if r["ok"]),
        "converged": sum(1 for r in rows if r["converged"]),
        "deadlocks": sum(1 for r in rows if r["deadlock"]),
        "timeouts": sum(1 for r in rows if r["status"] == "timeout"),
        "errors": sum(1 for r in rows if r["status"] == "error"),
        "runs_below_safety_distance": sum(1 for r in rows if (r.get("violation_steps") or 0) > 0),
        "steps_below_safety_distance": sum(r.get("violation_steps") or 0 for r in rows),
        "runs_with_bound_violations": sum(1 for r in rows if (r.get("bound_violations") or 0) > 0),
        "runs_faster_than_bound": sum(1 for x in ratios if x < 1.0),
        "ratio_median": _quantile(ratios, 0.5),
        "ratio_p90": _quantile(ratios, 0.9),
        "ratio_max": max(ratios) if ratios else None,
        "ratio_min": min(ratios) if ratios else None,
        "min_separation_m": min((r["min_sep_m"] for r in rows if r.get("min_sep_m") is not None), default=None),
        "min_separation_over_safety_min": min(seps) if seps else None,
    }
    if len(strategies) > 1:
        out["by_strategy"] = {k: summarize_rows([r for r in rows if str(r.get("strategy")) == k]) for k in strategies}
    return out


def write_csv(path: Path, rows: Iterable[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(_formatted(r) for r in rows)


def _formatted(r: dict) -> dict:
    return {k: ("" if r.get(k) is None else (f"{r[k]:.6g}" if isinstance(r.get(k), float) else r[k])) for k in COLUMNS}


_INT_COLS = {"case", "seed", "n", "n_cap", "slowest_id", "violation_steps", "bound_violations", "ca_loops"}
_BOOL_COLS = {"ok", "converged", "deadlock"}
_STR_COLS = {"strategy", "status", "error"}


def read_csv(path: Path) -> list[dict]:
    """Rows of a ``runs.csv`` (or an interrupted campaign's ``runs.partial.csv``), typed as flown."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = []
    for r in rows:
        t: dict[str, Any] = {}
        for k, v in r.items():
            if k in _STR_COLS:
                t[k] = v
            elif k in _BOOL_COLS:
                t[k] = v == "True"
            elif v == "":
                t[k] = None
            elif k in _INT_COLS:
                t[k] = int(v)
            else:
                t[k] = float(v)
        out.append(t)
    return sorted(out, key=lambda r: r["case"])


def report(csv_path: str, out: Path, no_plots: bool = False) -> int:
    """Summary and plots of runs already flown (``orbit campaign --report runs.csv``)."""
    path = Path(csv_path)
    if not path.is_file():
        raise ConfigError("--report", f"no such file {csv_path!r}", "give a campaign's runs.csv or runs.partial.csv")
    try:
        rows = read_csv(path)
    except (ValueError, KeyError) as exc:
        raise ConfigError("--report", f"not a campaign table: {exc}", "give a campaign's runs.csv") from None
    from companion.argcheck import out_dir
    out = out_dir(out, "--out")
    summary = summarize_rows(rows)
    summary.update(source=str(path), throughput_swarms_per_min=None, wall_s=None,
                   cpu_s_per_swarm=sum(r["wall_s"] or 0.0 for r in rows) / max(1, len(rows)))
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if not no_plots:
        plot(out, rows, [])
    _print(summary, out)
    return 0 if summary["ok"] == summary["runs"] else 1


def plot(out: Path, rows: list[dict], nmax: list[dict]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    strategies = sorted({r["strategy"] for r in rows if r.get("strategy")}, key=str)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for s in strategies:
        xs = [r["ratio"] for r in rows if r.get("ratio") is not None and r["strategy"] == s]
        if xs:
            ax.hist(xs, bins=60, alpha=0.6, label=f"{s}: median {_quantile(xs, 0.5):.2f}, "
                                                  f"p90 {_quantile(xs, 0.9):.2f}, max {max(xs):.2f}")
    ax.axvline(1.0, color="k", ls="--", lw=1)
    ax.set_xlabel("time all on circle / Dubins bound")
    ax.set_ylabel("swarms")
    ax.set_title(f"{len(rows)} swarms: time to join against the bound")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "ratio_hist.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    sep = [r["min_sep_m"] for r in rows if r.get("min_sep_m") is not None and math.isfinite(r["min_sep_m"])]
    rat = [r["min_sep_ratio"] for r in rows if r.get("min_sep_ratio") is not None and math.isfinite(r["min_sep_ratio"])]
    if sep:
        axes[0].hist(sep, bins=[10 ** (k / 20) for k in range(0, 81)], color="tab:blue")
        axes[0].set_xscale("log")
    axes[0].set_xlabel("minimum pairwise distance over the run (m)")
    axes[0].set_ylabel("swarms")
    if rat:
        axes[1].hist(rat, bins=[10 ** (k / 20) for k in range(-10, 61)], color="tab:green")
        axes[1].set_xscale("log")
    axes[1].axvline(1.0, color="r", ls="--", label="safety distance")
    axes[1].set_xlabel("minimum distance / safety distance")
    axes[1].legend()
    for a in axes:
        a.grid(alpha=0.3, which="both")
    fig.suptitle("minimum separation per swarm")
    fig.tight_layout()
    fig.savefig(out / "min_separation.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    cs = [1.2 + 0.05 * k for k in range(57)]
    p0 = {"v_c_mps": 10.0, "v_min_mps": 8.0, "v_max_mps": 12.0, "omega_max_radps": 0.1, "r_uav_m": 1.5}
    caps = [capacity(LawParams.from_dicts(p0, {"radius_m": 1000.0}, {"clearance_c": c})) for c in cs]
    ax.plot(cs, caps, color="0.5", label="capacity 2 pi R_o / (c l_a + s) (paper numbers)")
    if nmax:
        for k, st in enumerate(sorted({d.get("strategy", "paper") for d in nmax})):
            pts = sorted((d["c"], d["n_max"]) for d in nmax if d.get("strategy", "paper") == st)
            ax.plot([q[0] for q in pts], [q[1] for q in pts], "o-", color=("tab:red", "tab:purple")[k % 2],
                    label=f"N_max flown, {st} (ring of starts, tools/nmax.py)")
    # what the campaign flew: its largest N per c (all of them converged or not, marked)
    flown = [(float(r["clearance_c"]), int(r["n"]), bool(r.get("converged"))) for r in rows
             if r.get("clearance_c") not in (None, "") and r.get("n") not in (None, "")]
    if flown:
        ax.plot([c for c, _, ok in flown if ok], [n for _, n, ok in flown if ok], ".", ms=2, alpha=0.25,
                color="tab:blue", label="campaign swarms that converged (N, c)")
        bad = [(c, n) for c, n, ok in flown if not ok]
        if bad:
            ax.plot([c for c, _ in bad], [n for _, n in bad], "x", color="k", label="campaign swarms that did not")
    ax.set_xlabel("clearance c")
    ax.set_ylabel("UAVs")
    ax.set_title("N_max against c" + ("" if nmax else " (flown N_max: orbit campaign --nmax-c 1.5,2,3)"))
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "nmax_vs_c.png", dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------- CLI


def add_arguments(p) -> None:
    p.add_argument("spec", nargs="?", default=None, help="campaign spec YAML (keys as the flags, underscores)")
    p.add_argument("--runs", help="swarms (per sweep combination); default 100")
    p.add_argument("--seed", help="master seed; default 1")
    for key, helptext in (("n", "UAVs per swarm"), ("radius_m", "objective radius R_o"),
                          ("v_c_mps", "cruise speed v_c"), ("v_min_frac", "v_min / v_c"),
                          ("v_max_frac", "v_max / v_c"), ("omega_max_radps", "maximum turn rate"),
                          ("clearance_c", "clearance c"), ("safety_distance_m", "safety distance"),
                          ("r_uav_m", "UAV radius")):
        p.add_argument("--" + key.replace("_", "-"), dest=key,
                       help=f"{helptext}: a number, a range lo-hi or a sweep a,b,c; default {PARAM_DEFAULTS[key]}")
    p.add_argument("--strategy", help="coordination strategy: paper, fast, or paper,fast (each swarm flown by "
                                      "both); default paper")
    p.add_argument("--n-frac-cap", dest="n_frac_cap", help="N at most this fraction of the capacity; default 0.6")
    p.add_argument("--dt-turn-rad", dest="dt_turn_rad", help="step as turn per step: dt = this / omega_max; default 0.02")
    p.add_argument("--nmax-c", dest="nmax_c", help="also fly the ring N_max for these c values, e.g. 1.5,2,3")
    p.add_argument("--workers", type=int, default=None, help="local processes (default 2)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address tcp://HOST:8786 (instead of local processes)")
    p.add_argument("--time-limit-s", dest="time_limit_s", type=float, default=None,
                   help="stop after this wall time: cancel the swarms not flown, report those flown")
    p.add_argument("--report", default=None, metavar="RUNS_CSV",
                   help="fly nothing: summarise and plot a runs.csv (or an interrupted runs.partial.csv) into --out")
    p.add_argument("--out", default="out/campaign", help="output directory (default out/campaign)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def spec_from_args(args) -> Spec:
    data: dict[str, Any] = {}
    if args.spec:
        from companion.yamlfile import read_yaml
        data = read_yaml(args.spec, "a campaign spec YAML file") or {}
        if not isinstance(data, dict):
            raise ConfigError("spec", "must be a mapping of keys", "write key: value pairs")
    for key in list(PARAM_DEFAULTS) + list(RUN_DEFAULTS):
        v = getattr(args, key, None)
        if v is not None:
            data[key] = v
    try:
        return make_spec(data)
    except ConfigError as exc:
        raise _flagged(exc, args) from None


def _flagged(exc: ConfigError, args) -> ConfigError:
    """The error naming the flag (or the spec key, when a spec file was given)."""
    flag = "--" + exc.field_path.split("[")[0].replace("_", "-")
    return ConfigError(f"{flag} ({exc.field_path})" if args.spec is None else exc.field_path, exc.problem, exc.fix)


def run(args) -> int:
    if args.report:
        return report(args.report, Path(args.out), args.no_plots)
    from rich.console import Console
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)

    spec = spec_from_args(args)
    workers = args.workers if args.workers is not None else 2
    if workers < 1:
        raise ConfigError("--workers", f"must be >= 1, got {workers}", "use e.g. 2")
    if args.time_limit_s is not None and not (math.isfinite(args.time_limit_s) and args.time_limit_s > 0):
        raise ConfigError("--time-limit-s", f"must be > 0, got {args.time_limit_s:g}", "give seconds, e.g. 900")
    if args.scheduler and not re.fullmatch(r"(tcp|tls|inproc|ws|wss)://\S+", args.scheduler):
        raise ConfigError("--scheduler", f"must be an address like tcp://HOST:8786, got {args.scheduler!r}",
                          "give the Dask scheduler's address")
    try:
        cases = make_cases(spec)
    except ConfigError as exc:
        raise _flagged(exc, args) from None
    from companion.argcheck import out_dir
    out = out_dir(args.out, "--out")
    console = Console(stderr=True)
    t0 = time.perf_counter()
    bad = [0]
    with Progress(TextColumn("[bold]campaign[/]"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[bad]} not ok"), TimeElapsedColumn(), TextColumn("ETA"),
                  TimeRemainingColumn(), console=console, transient=True, disable=args.quiet) as prog:
        task = prog.add_task("swarms", total=len(cases), bad=0)

        # rows are appended to runs.partial.csv as batches finish: an interrupted campaign keeps them
        partial = open(out / "runs.partial.csv", "w", newline="")
        pw = csv.DictWriter(partial, fieldnames=COLUMNS, extrasaction="ignore")
        pw.writeheader()

        def done(part):
            bad[0] += sum(1 for r in part if not r["ok"])
            prog.update(task, advance=len(part), bad=bad[0])
            pw.writerows(_formatted(r) for r in part)
            partial.flush()

        deadline = None if args.time_limit_s is None else time.monotonic() + args.time_limit_s
        try:
            rows = execute(cases, workers=workers, scheduler=args.scheduler, on_done=done, deadline=deadline)
        finally:
            partial.close()
        nmax = []
        if spec.nmax_c:
            st = spec.params["strategy"]
            jobs = [(c, s) for s in (st if isinstance(st, list) else [st]) for c in spec.nmax_c]
            ntask = prog.add_task("N_max", total=len(jobs), bad=0)
            if args.scheduler:
                from distributed import Client
                with Client(args.scheduler, timeout="10s") as client:
                    nmax = client.gather(client.map(_nmax_task, jobs, pure=False))
            else:
                from concurrent.futures import ProcessPoolExecutor
                with ProcessPoolExecutor(max_workers=workers) as pool:
                    nmax = list(pool.map(_nmax_task, jobs))
            prog.update(ntask, completed=len(jobs))
    wall = time.perf_counter() - t0
    write_csv(out / "runs.csv", rows)
    (out / "runs.partial.csv").unlink()
    summary = summarize_rows(rows)
    summary.update(cases_planned=len(cases), stopped_at_time_limit=len(rows) < len(cases),
                   time_limit_s=args.time_limit_s, command="orbit campaign " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["campaign"] else None,
                   wall_s=round(wall, 2), throughput_swarms_per_min=round(len(rows) / wall * 60.0, 1),
                   workers=None if args.scheduler else workers, scheduler=args.scheduler, cpu_count=os.cpu_count(),
                   nmax=nmax, spec={k: (list(v) if isinstance(v, tuple) else v) for k, v in spec.params.items()},
                   settings={"runs": spec.runs, "seed": spec.seed, "n_frac_cap": spec.n_frac_cap,
                             "dt_turn_rad": spec.dt_turn_rad, "t_max_s": spec.t_max_s, "settle_s": spec.settle_s,
                             "stall_loops": spec.stall_loops})
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if not args.no_plots:
        plot(out, rows, nmax)
    _print(summary, out)
    return 0 if summary["ok"] == summary["runs"] else 1


def _print(s: dict, out: Path) -> None:
    from rich.console import Console

    def f(x, fmt="{:.3f}"):
        return "-" if x is None else fmt.format(x)

    c = Console()
    if s.get("stopped_at_time_limit"):
        c.print(f"[yellow]time limit {s['time_limit_s']:g} s: {s['runs']} of {s['cases_planned']} swarms flown[/]")
    head = (f"{s['runs']} swarms in {s['wall_s']:.1f} s ({s['throughput_swarms_per_min']:.0f} swarms/min)"
            if s.get("wall_s") is not None else f"{s['runs']} swarms (from {s.get('source')})")
    c.print(f"{head}: {s['ok']} ok, {s['converged']} converged, {s['deadlocks']} deadlocks, {s['timeouts']} timeouts, "
            f"{s['errors']} errors")
    c.print(f"separation: {s['runs_below_safety_distance']} runs below the safety distance "
            f"(smallest distance / safety distance {f(s['min_separation_over_safety_min'])}); "
            f"command-bound violations in {s['runs_with_bound_violations']} runs")
    c.print(f"time all on circle / bound: median {f(s['ratio_median'])}, p90 {f(s['ratio_p90'])}, "
            f"max {f(s['ratio_max'])}, min {f(s['ratio_min'])} ({s['runs_faster_than_bound']} below 1)")
    for k, b in (s.get("by_strategy") or {}).items():
        c.print(f"  {k}: {b['ok']}/{b['runs']} ok, {b['converged']} converged, {b['deadlocks']} deadlocks, "
                f"{b['runs_below_safety_distance']} below the safety distance (min ratio "
                f"{f(b['min_separation_over_safety_min'])}); ratio median {f(b['ratio_median'])}, "
                f"p90 {f(b['ratio_p90'])}, max {f(b['ratio_max'])}, min {f(b['ratio_min'])}")
    for d in s.get("nmax") or []:
        c.print(f"N_max (ring of starts, paper airframe, {d.get('strategy', 'paper')}) at c = {d['c']:g}: "
                f"{d['n_max']} (capacity {d['n_cap']})")
    c.print(("[green]all runs ok[/]" if s["ok"] == s["runs"] else "[red]NOT all runs ok[/]") + f"   outputs: {out}/")
