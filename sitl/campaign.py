"""``orbit campaign``: many swarms on the kinematic simulator, each checked and scored against the bound.

    orbit campaign --runs 10000 --seed 1 --n 2-12 --out out/campaign
    orbit campaign SPEC.yaml [--workers 2 | --scheduler tcp://HOST:8786]

A *case* is one swarm: its parameters, drawn from the spec, and its starts (random Assumption-1
starts, :func:`sitl.generate.random_starts`, seeded per case). Every parameter of the spec is a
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
import json
import math
import os
import re
import sys
import time
from pathlib import Path
from typing import Any

from companion.law.fast import TURN_OUT_REASON as _TURN_OUT
from companion.law.params import ConfigError, LawParams
from .campaign_results import _formatted, _print, plot, report, summarize_rows, write_csv  # noqa: F401
from .campaign_spec import (COLUMNS, PARAM_DEFAULTS, RUN_DEFAULTS, Spec, capacity, law_params, make_cases,
                            make_spec)  # noqa: F401


def case_scenario(case: dict):
    """The swarm a case flies: ``(scenario, bound, loop_s)``, ``t_max`` as the run's (below)."""
    from sitl.bound import swarm_bound
    from sitl.generate import make_scenario, random_starts
    p = law_params(case)
    a = p.airframe
    starts = random_starts(case["n"], p, seed=case["seed"])
    dt = case["dt_turn_rad"] / a.omega_max_radps
    loop_s = 2.0 * math.pi / a.omega_max_radps
    sc0 = make_scenario(f"case-{case['case']}", p, starts, dt_s=dt, t_max_s=1.0)
    bound = swarm_bound(sc0)
    t_max = max(case["t_max_s"], 6.0 * bound.swarm_s + 40.0 * loop_s)
    return make_scenario(sc0.name, p, starts, dt_s=dt, t_max_s=t_max, settle_s=case["settle_s"]), bound, loop_s


def write_case(case: dict, out: Path) -> int:
    """``--scenario-of``: the case's swarm as a scenario file that ``orbit simulate`` flies as the
    campaign did (the same law settings, starts, step and ``t_max``; plots and trajectory besides,
    sampled every step)."""
    import yaml
    from companion.scenario import dump_scenario_dict
    sc, bound, _ = case_scenario(case)
    # sampled every step: the summary's times are the transitions' own, as in the campaign's row
    data = dump_scenario_dict(sc.name, sc.params, list(sc.uavs), sc.sim.dt_s, sc.sim.t_max_s, sc.sim.settle_s,
                              sample_s=sc.sim.dt_s)
    path = out / f"case_{case['case']}.yaml"
    head = (f"# orbit campaign case {case['case']} (seed {case['seed']}, strategy {sc.params.coordination.strategy}): "
            f"{len(sc.uavs)} UAVs, Dubins bound {bound.swarm_s:.1f} s\n# orbit simulate {path}\n")
    path.write_text(head + yaml.safe_dump(data, sort_keys=False))
    print(f"case {case['case']}: {path} (orbit simulate {path})")
    return 0


def run_case(case: dict) -> dict:
    """Fly one case and check it; never raises (an error is a row with status 'error')."""
    from sitl.kinematic import simulate

    t0 = time.perf_counter()
    row: dict[str, Any] = {k: case.get(k) for k in ("case", "seed", "strategy", "n", "radius_m", "v_c_mps",
                                                      "omega_max_radps", "clearance_c", "safety_distance_m")}
    try:
        sc, bound, loop_s = case_scenario(case)
        p, starts, dt, t_max = sc.params, list(sc.uavs), sc.sim.dt_s, sc.sim.t_max_s
        a = p.airframe
        row.update(v_min_mps=a.v_min_mps, v_max_mps=a.v_max_mps, r_l_m=p.r_l_m, n_cap=capacity(p))
        res = simulate(sc, record=False)
        joins = {tr.uav_id: tr.t_s for tr in res.transitions if tr.mode == "ON_CIRCLE"}
        converged = len(joins) == case["n"]
        last_join = max(joins.values(), default=0.0)
        deadlock = (not converged) and (res.t_end_s - last_join) >= case["stall_loops"] * loop_s
        t_all = last_join if converged else None
        # loops begun (a fast rule-7 turn out of a loop is a transition within one, not a new loop)
        begun = [tr for tr in res.transitions if tr.mode == "COLLISION_AVOIDANCE" and _TURN_OUT not in tr.reason]
        ca = len(begun)
        # what the UAV that joined last waited for: its loops, and why it began the first
        last_id = max(joins, key=joins.get) if joins else None
        loops = [tr.reason for tr in begun if tr.uav_id == last_id]
        last_wait = "" if not loops else ("clearance" if "clearance" in loops[0] else "corridor")
        alone = _alone_s(p, starts, dt, t_max) if case.get("alone") else None
        ok = converged and res.violation_steps == 0 and res.bound_violations == 0
        status = "ok" if ok else ("deadlock" if deadlock else "timeout" if not converged else
                                  "separation" if res.violation_steps else "bounds")
        row.update(dt_s=dt, t_max_s=t_max, status=status, ok=ok, converged=converged, deadlock=deadlock,
                   t_all_s=t_all, bound_s=bound.swarm_s, ratio=(t_all / bound.swarm_s if t_all is not None
                                                                 and bound.swarm_s > 0 else None),
                   slowest_id=bound.slowest_id, min_sep_m=res.min_sep_m,
                   min_sep_ratio=res.min_sep_m / p.safety_distance_m, violation_steps=res.violation_steps,
                   bound_violations=res.bound_violations, ca_loops=ca, last_join_s=last_join, last_id=last_id,
                   last_loops=len(loops), last_wait=last_wait,
                   ratio_alone=None if alone is None else alone / bound.swarm_s,
                   wait_s=None if alone is None or t_all is None else t_all - alone, sim_s=res.t_end_s,
                   error="")
    except Exception as exc:   # a bug or an impossible draw: recorded, the campaign goes on
        row.update(status="error", ok=False, converged=False, deadlock=False, error=f"{type(exc).__name__}: {exc}")
    row["wall_s"] = time.perf_counter() - t0
    return row


def _alone_s(p: LawParams, starts: list, dt_s: float, t_max_s: float) -> float:
    """The time the slowest UAV of a swarm takes onto the circle flying alone (its law with no
    peers): what the swarm's time would be without any waiting (inf if one never arrives)."""
    from sitl.generate import make_scenario
    from sitl.kinematic import simulate

    worst = 0.0
    for u in starts:
        r = simulate(make_scenario("alone", p, [u], dt_s=dt_s, t_max_s=t_max_s, settle_s=0.0), record=False)
        t = [tr.t_s for tr in r.transitions if tr.mode == "ON_CIRCLE"]
        worst = max(worst, t[0] if t else math.inf)
    return worst


def run_cases(cases: list[dict]) -> list[dict]:
    """A batch of cases (one task of the pool or the cluster)."""
    return [run_case(c) for c in cases]


def nmax_ring(c: float, n_limit: int = 60, t_max_s: float = 8000.0, strategy: str = "paper") -> dict:
    """tools/nmax.py's N_max at clearance ``c``: the paper airframe, R_o 1 km, N UAVs on a ring,
    the largest N of an unbroken run of successes from 2."""
    from sitl.generate import ring_params, ring_scenario
    from sitl.kinematic import simulate

    params = ring_params({"clearance_c": c, "strategy": strategy})
    best = 1
    for n in range(2, n_limit + 1):
        sc = ring_scenario(n, params, t_max_s=t_max_s)
        r = simulate(sc, record=False)
        on = len({tr.uav_id for tr in r.transitions if tr.mode == "ON_CIRCLE"})
        if not (on == n and r.violation_steps == 0 and r.bound_violations == 0):
            break
        best = n
    return {"c": c, "n_max": best, "n_cap": capacity(params)}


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
    p.add_argument("--strategy", help="coordination strategy, or a sweep a,b: paper, fast; default paper")
    p.add_argument("--spacing", help="coordination.spacing of every swarm: slots (default) or even (acts once all "
                                     "are on the circle: give a --settle-s to fly it)")
    p.add_argument("--fast-arc-turn-fraction", dest="fast_arc_turn_fraction",
                   help="fast's loiters and final arc at the speed turning at this fraction of omega_max; default "
                        "0.8, the law's (0.96 leaves too little authority for a real airframe: ideal kinematics only)")
    p.add_argument("--alone", action="store_true", default=None,
                   help="also fly each UAV of every swarm alone: columns ratio_alone (the slowest alone / the bound) "
                        "and wait_s (the swarm's time less that)")
    p.add_argument("--fast-traffic-reach", dest="fast_traffic_reach",
                   help="fast's rule 3 (speed for a free slot) reads the peers out to this many detection ranges, as "
                        "far as the radio carries; every other rule only its detection range; default 1 (the paper's model)")
    p.add_argument("--settle-s", dest="settle_s", help="fly on this long after all are on the circle; default 60")
    p.add_argument("--n-frac-cap", dest="n_frac_cap", help="N at most this fraction of the capacity; default 0.6")
    p.add_argument("--dt-turn-rad", dest="dt_turn_rad", help="step as turn per step: dt = this / omega_max; default 0.02")
    p.add_argument("--nmax-c", dest="nmax_c", help="also fly the ring N_max for these c values, e.g. 1.5,2,3")
    p.add_argument("--workers", type=int, default=None, help="local processes (default 2)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address tcp://HOST:8786 (instead of local processes)")
    p.add_argument("--time-limit-s", dest="time_limit_s", type=float, default=None,
                   help="stop after this wall time: cancel the swarms not flown, report those flown")
    p.add_argument("--report", default=None, metavar="RUNS_CSV",
                   help="fly nothing: summarise and plot a runs.csv (or an interrupted runs.partial.csv) into --out")
    p.add_argument("--scenario-of", dest="scenario_of", type=int, default=None, metavar="CASE",
                   help="fly nothing: write the swarm of case CASE (a runs.csv row's case, the same spec) as a "
                        "scenario file, --out/case_CASE.yaml, for orbit simulate")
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
    if args.scenario_of is not None:
        if not 0 <= args.scenario_of < len(cases):
            raise ConfigError("--scenario-of", f"no case {args.scenario_of}: this spec has cases 0..{len(cases) - 1}",
                              "give a case of its runs.csv, with the campaign's own flags")
        return write_case(cases[args.scenario_of], out_dir(args.out, "--out"))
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
            ntask = prog.add_task("N_max", total=len(spec.nmax_c), bad=0)
            if args.scheduler:
                from distributed import Client
                with Client(args.scheduler, timeout="10s") as client:
                    nmax = client.gather(client.map(nmax_ring, list(spec.nmax_c), pure=False))
            else:
                from concurrent.futures import ProcessPoolExecutor
                with ProcessPoolExecutor(max_workers=workers) as pool:
                    nmax = list(pool.map(nmax_ring, spec.nmax_c))
            prog.update(ntask, completed=len(spec.nmax_c))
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
                             "stall_loops": spec.stall_loops, "spacing": spec.spacing,
                             "fast_arc_turn_fraction": spec.fast_arc_turn_fraction, "alone": spec.alone,
                             "fast_traffic_reach": spec.fast_traffic_reach})
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if not args.no_plots:
        plot(out, rows, nmax)
    _print(summary, out)
    return 0 if summary["ok"] == summary["runs"] else 1
