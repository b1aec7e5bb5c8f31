"""A campaign's results: the per-case CSV (written and read back), the summary over the
rows, and the plots."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Iterable

from companion.law.params import ConfigError
from .campaign_spec import COLUMNS, capacity
from .generate import ring_params


#: issue 12's target for the worst swarm (time all on the circle / bound); the summary says what the
#: swarms beyond it waited for
TAIL_RATIO = 1.6
#: bands of crowding, N over the clearance rule's capacity ``floor(2 pi R_o / (c l_a + s))``: the waits
#: the clearance rule imposes grow as the circle fills (the campaign draws N <= n_frac_cap N_cap)
CROWDING_BANDS = ((0.0, 0.25), (0.25, 0.5), (0.5, math.inf))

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
    # the tail beyond the 1.6x target: what its last UAV waited for (none, clearance, corridor)
    tail = [r for r in rows if r.get("ratio") is not None and r["ratio"] > TAIL_RATIO]
    out["tail_ratio"] = TAIL_RATIO
    out["tail_runs"] = len(tail)
    out["tail_last_waited_for"] = {k: sum(1 for r in tail if (r.get("last_wait") or "none") == k)
                                   for k in ("none", "clearance", "corridor")}
    alone = [r["ratio_alone"] for r in rows if r.get("ratio_alone") is not None]
    if alone:
        out["ratio_alone_median"] = _quantile(alone, 0.5)
        out["ratio_alone_max"] = max(alone)
        out["runs_alone_beyond_tail_ratio"] = sum(1 for x in alone if x > TAIL_RATIO)
    out["by_crowding"] = [_band(rows, lo, hi) for lo, hi in CROWDING_BANDS]
    if len(strategies) > 1:
        out["by_strategy"] = {k: summarize_rows([r for r in rows if str(r.get("strategy")) == k]) for k in strategies}
    return out


def _band(rows: list[dict], lo: float, hi: float) -> dict:
    """The ratio over the swarms with ``lo <= N / N_cap < hi``."""
    xs = [r["ratio"] for r in rows if r.get("ratio") is not None and r.get("n") and r.get("n_cap")
          and lo <= r["n"] / r["n_cap"] < hi]
    return {"n_over_cap_from": lo, "n_over_cap_to": None if math.isinf(hi) else hi, "runs": len(xs),
            "ratio_median": _quantile(xs, 0.5), "ratio_p90": _quantile(xs, 0.9), "ratio_p99": _quantile(xs, 0.99),
            "ratio_max": max(xs) if xs else None, "beyond_tail_ratio": sum(1 for x in xs if x > TAIL_RATIO)}


def write_csv(path: Path, rows: Iterable[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(_formatted(r) for r in rows)


def _formatted(r: dict) -> dict:
    return {k: ("" if r.get(k) is None else (f"{r[k]:.6g}" if isinstance(r.get(k), float) else r[k])) for k in COLUMNS}


_INT_COLS = {"case", "seed", "n", "n_cap", "slowest_id", "violation_steps", "bound_violations", "ca_loops",
             "last_id", "last_loops"}
_BOOL_COLS = {"ok", "converged", "deadlock"}
_STR_COLS = {"strategy", "status", "error", "last_wait"}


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
    caps = [capacity(ring_params({"clearance_c": c})) for c in cs]
    ax.plot(cs, caps, color="0.5", label="capacity 2 pi R_o / (c l_a + s) (paper numbers)")
    if nmax:
        ax.plot([d["c"] for d in nmax], [d["n_max"] for d in nmax], "o-", color="tab:red",
                label="N_max flown (ring of starts, tools/nmax.py)")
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
    w = s.get("tail_last_waited_for") or {}
    c.print(f"beyond {s.get('tail_ratio', TAIL_RATIO):g}x the bound: {s.get('tail_runs', 0)} runs; their last UAV "
            f"waited for: nothing {w.get('none', 0)}, a clearance refusal {w.get('clearance', 0)}, "
            f"a blocked corridor {w.get('corridor', 0)}")
    if s.get("ratio_alone_median") is not None:
        c.print(f"each UAV alone, the slowest / bound: median {f(s['ratio_alone_median'])}, max "
                f"{f(s['ratio_alone_max'])}; beyond {s.get('tail_ratio', TAIL_RATIO):g}x alone: "
                f"{s['runs_alone_beyond_tail_ratio']} runs")
    for b in s.get("by_crowding") or []:
        if b["runs"]:
            to = "" if b["n_over_cap_to"] is None else f"{b['n_over_cap_to']:g}"
            c.print(f"  N / capacity {b['n_over_cap_from']:g}-{to}: {b['runs']} runs, ratio median "
                    f"{f(b['ratio_median'])}, p90 {f(b['ratio_p90'])}, p99 {f(b['ratio_p99'])}, max "
                    f"{f(b['ratio_max'])}; {b['beyond_tail_ratio']} beyond {s.get('tail_ratio', TAIL_RATIO):g}x")
    by = s.get("by_strategy") or {}
    for name in sorted(by) if len(by) > 1 else []:
        b = by[name]
        c.print(f"  {name}: {b['ok']}/{b['runs']} ok, {b['deadlocks']} deadlocks, {b['runs_below_safety_distance']} "
                f"below s (min ratio {f(b['min_separation_over_safety_min'])}); ratio median "
                f"{f(b['ratio_median'])}, p90 {f(b['ratio_p90'])}, max {f(b['ratio_max'])}")
    for d in s.get("nmax") or []:
        c.print(f"N_max (ring of starts, paper airframe) at c = {d['c']:g}: {d['n_max']} (capacity {d['n_cap']})")
    c.print(("[green]all runs ok[/]" if s["ok"] == s["runs"] else "[red]NOT all runs ok[/]") + f"   outputs: {out}/")
