"""Run outputs shared by every source of trajectories (kinematic sim, JSBSim truth, flight logs).

- ``trajectory.csv``: ``t,id,x,y,theta,v,omega,state`` (s; m East/North of the circle's centre;
  rad CCW from East; m/s; rad/s; FSM state name or empty).
- ``summary.json``: per UAV and per run figures, computed from the rows alone (so every source
  gets the same numbers), with an optional finer minimum separation from the source.
- ``trajectory.png`` (three snapshots in the manner of the paper's Fig. 8-10) and
  ``separation.png`` (minimum separation against time, the safety distance drawn).
"""
from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Iterable, Sequence

from companion.law.params import LawParams
from companion.law.types import Mode

HEADER = ("t", "id", "x", "y", "theta", "v", "omega", "state")
STATES = [m.name for m in Mode]


def write_trajectory(path: Path, rows: Iterable[Sequence]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(HEADER)
        for t, i, x, y, th, v, om, st in rows:
            w.writerow((f"{t:.3f}", i, f"{x:.3f}", f"{y:.3f}", f"{th:.5f}", f"{v:.3f}", f"{om:.5f}", st))


def read_trajectory(path: Path) -> list[tuple]:
    with open(path, newline="") as f:
        r = csv.reader(f)
        head = next(r)
        if tuple(head) != HEADER:
            raise ValueError(f"{path}: header must be {','.join(HEADER)}, got {','.join(head)}")
        return [(float(t), int(i), float(x), float(y), float(th), float(v), float(om), st)
                for t, i, x, y, th, v, om, st in r]


def _by_time(rows: Sequence[Sequence]) -> dict[float, list]:
    out: dict[float, list] = defaultdict(list)
    for row in rows:
        out[row[0]].append(row)
    return dict(sorted(out.items()))


def summarize(rows: Sequence[Sequence], params: LawParams, *, bound_violations: int | None = None,
              min_sep: tuple[float, float, tuple[int, int]] | None = None,
              violation_steps: int | None = None, t_end_s: float | None = None) -> dict:
    """Per-UAV and run figures from trajectory rows; ``min_sep`` (metres, time, pair) if finer."""
    a = params.airframe
    r_o = params.circle.radius_m
    s_safe = params.safety_distance_m
    frames = _by_time(rows)
    times = list(frames)
    dt_sample = (times[1] - times[0]) if len(times) > 1 else 0.0
    per: dict[int, dict] = {}
    last_theta: dict[int, float] = {}
    ca_turn: dict[int, float] = defaultdict(float)
    bounds = 0
    radius_err: list[float] = []
    for t, frame in frames.items():
        for (_, i, x, y, th, v, om, st) in frame:
            u = per.setdefault(i, {"id": i, "t_on_circle_s": None, "time_in_state_s": {s: 0.0 for s in STATES}})
            if st in u["time_in_state_s"]:
                u["time_in_state_s"][st] += dt_sample
            if st == "ON_CIRCLE":
                if u["t_on_circle_s"] is None:
                    u["t_on_circle_s"] = t
                radius_err.append(math.hypot(x, y) - r_o)
            if st == "COLLISION_AVOIDANCE" and i in last_theta:
                d = (th - last_theta[i] + math.pi) % (2 * math.pi) - math.pi
                ca_turn[i] += abs(d)
            last_theta[i] = th
            if v < a.v_min_mps - 1e-6 or v > a.v_max_mps + 1e-6 or abs(om) > a.omega_max_radps + 1e-6:
                bounds += 1
    for i, u in per.items():
        u["ca_loops"] = int(round(ca_turn[i] / (2 * math.pi)))
        u["time_in_state_s"] = {k: round(v, 3) for k, v in u["time_in_state_s"].items()}
    # all on the circle: the first sample from which every UAV stays ON_CIRCLE
    t_all = None
    for t, frame in frames.items():
        if frame and all(row[7] == "ON_CIRCLE" for row in frame) and len(frame) == len(per):
            if t_all is None:
                t_all = t
        else:
            t_all = None
    # separation at every sample
    sep_series = []
    viol_samples = 0
    best = (math.inf, float("nan"), (0, 0))
    for t, frame in frames.items():
        dmin, pair = math.inf, (0, 0)
        for k in range(len(frame)):
            for m in range(k + 1, len(frame)):
                d = math.hypot(frame[k][2] - frame[m][2], frame[k][3] - frame[m][3])
                if d < dmin:
                    dmin, pair = d, (frame[k][1], frame[m][1])
        sep_series.append((t, dmin))
        if dmin < s_safe:
            viol_samples += 1
        if dmin < best[0]:
            best = (dmin, t, pair)
    if min_sep is not None and min_sep[0] < best[0]:
        best = min_sep
    converged = bool(per) and all(u["t_on_circle_s"] is not None for u in per.values()) and t_all is not None
    # spacing of the UAVs on the circle at the end
    final = frames[times[-1]] if times else []
    angles = sorted(math.atan2(r[3], r[2]) % (2 * math.pi) for r in final if r[7] == "ON_CIRCLE")
    gaps = [(angles[(k + 1) % len(angles)] - angles[k]) % (2 * math.pi) for k in range(len(angles))] if len(angles) > 1 else []
    bv = bounds if bound_violations is None else bound_violations
    run = {
        "n_uav": len(per),
        "t_end_s": times[-1] if t_end_s is None and times else t_end_s,
        "t_all_on_circle_s": t_all,
        "converged": converged,
        "min_separation_m": None if not math.isfinite(best[0]) else round(best[0], 3),
        "min_separation_t_s": None if not math.isfinite(best[0]) else best[1],
        "min_separation_pair": list(best[2]),
        "safety_distance_m": s_safe,
        "samples_below_safety_distance": viol_samples,
        "bound_violations": bv,
        "radius_error_max_m": round(max((abs(e) for e in radius_err), default=0.0), 3),
        "radius_error_rms_m": round(math.sqrt(sum(e * e for e in radius_err) / len(radius_err)), 3) if radius_err else 0.0,
        "min_gap_on_circle_m": round(min(gaps) * r_o, 1) if gaps else None,
        "total_ca_loops": sum(u["ca_loops"] for u in per.values()),
        "derived": {k: round(v, 3) for k, v in params.describe().items()},
    }
    if violation_steps is not None:
        run["steps_below_safety_distance"] = violation_steps
    run["ok"] = bool(converged and viol_samples == 0 and (violation_steps or 0) == 0 and bv == 0)
    return {"run": run, "uavs": [per[i] for i in sorted(per)], "separation": sep_series}


def write_summary(path: Path, summary: dict) -> None:
    out = {k: v for k, v in summary.items() if k != "separation"}
    path.write_text(json.dumps(out, indent=2) + "\n")


def plot(out_dir: Path, rows: Sequence[Sequence], params: LawParams, summary: dict, title: str = "") -> None:
    """``trajectory.png`` (three snapshots) and ``separation.png``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r_o = params.circle.radius_m
    by_id: dict[int, list] = defaultdict(list)
    for row in rows:
        by_id[row[1]].append(row)
    t_end = max((r[0] for r in rows), default=0.0)
    t_all = summary["run"].get("t_all_on_circle_s")
    t_last = t_end if t_all is None else min(t_end, t_all + 60.0)
    snaps = [t_last / 3, 2 * t_last / 3, t_last]
    cmap = plt.get_cmap("tab10" if len(by_id) <= 10 else "tab20")
    fig, axes = plt.subplots(1, 3, figsize=(18, 6.4))
    for ax, ts in zip(axes, snaps):
        ax.add_patch(plt.Circle((0, 0), r_o, fill=False, color="k", lw=1.2, ls="--"))
        for n, (i, rr) in enumerate(sorted(by_id.items())):
            col = cmap(n % cmap.N)
            pts = [r for r in rr if r[0] <= ts]
            if not pts:
                continue
            ax.plot([r[2] for r in pts], [r[3] for r in pts], color=col, lw=0.9)
            ca = [r if r[7] == "COLLISION_AVOIDANCE" else None for r in pts]
            seg: list = []
            for r in ca + [None]:
                if r is None:
                    if len(seg) > 1:
                        ax.plot([q[2] for q in seg], [q[3] for q in seg], color=col, lw=2.6, alpha=0.55)
                    seg = []
                else:
                    seg.append(r)
            ax.plot(pts[0][2], pts[0][3], "o", color=col, ms=4)
            last = pts[-1]
            ax.annotate("", xy=(last[2] + 60 * math.cos(last[4]), last[3] + 60 * math.sin(last[4])),
                        xytext=(last[2], last[3]), arrowprops=dict(arrowstyle="->", color=col, lw=1.5))
            ax.text(last[2], last[3], f" {i}", color=col, fontsize=8)
            marks = [r for r in pts if abs((r[0] / 100.0) - round(r[0] / 100.0)) < 1e-6 and r[0] > 0]
            ax.plot([r[2] for r in marks], [r[3] for r in marks], ".", color=col, ms=3)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.set_title(f"t = {ts:.0f} s", y=1.01)  # y given: no costly automatic title placement
        ax.set_xlabel("East of centre (m)")
    axes[0].set_ylabel("North of centre (m)")
    fig.suptitle((title + ": " if title else "") + "paths (dots every 100 s; thick = collision-avoidance loiters)")
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.09, top=0.88, wspace=0.18)  # fixed: tight_layout costs 0.3 s
    fig.savefig(out_dir / "trajectory.png", dpi=100)
    plt.close(fig)

    sep = [(t, d) for t, d in summary.get("separation", []) if math.isfinite(d)]
    fig, ax = plt.subplots(figsize=(9, 4))
    if sep:
        ax.semilogy([t for t, _ in sep], [d for _, d in sep], lw=1.0, label="minimum pairwise distance")
    ax.axhline(params.safety_distance_m, color="r", ls="--", label=f"safety distance {params.safety_distance_m:g} m")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("m")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    ax.set_title((title + ": " if title else "") + "minimum separation", y=1.01)
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.13, top=0.9)
    fig.savefig(out_dir / "separation.png", dpi=100)
    plt.close(fig)


class BackgroundPlot:
    """Draw the plots in a forked child that imports matplotlib while the caller computes (the
    import alone costs ~0.4 s): ``bp = BackgroundPlot(); ...; bp.submit(out_dir, rows, params,
    summary, title); ...; bp.wait()``. Falls back to drawing inline where fork is unavailable."""

    def __init__(self):
        import multiprocessing as mp

        self._proc = self._conn = None
        try:
            ctx = mp.get_context("fork")
        except ValueError:
            return
        parent, child = ctx.Pipe()
        self._proc = ctx.Process(target=_plot_child, args=(child,), daemon=True)
        self._proc.start()
        child.close()
        self._conn = parent

    def submit(self, out_dir: Path, rows, params: LawParams, summary: dict, title: str = "") -> None:
        if self._proc is None:
            plot(out_dir, rows, params, summary, title)
            return
        self._conn.send((Path(out_dir), list(rows), params, summary, title))

    def cancel(self) -> None:
        if self._proc is not None:
            self._conn.close()
            self._proc.join(5)
            self._proc = None

    def wait(self) -> str | None:
        """Block until the plots are written; the child's error text, if it failed."""
        if self._proc is None:
            return None
        try:
            err = self._conn.recv()
        except EOFError:
            err = "the plotting process died"
        self._proc.join(10)
        self._proc = None
        return err


def _plot_child(conn) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401 - the import is the point: it overlaps the parent's work
    try:
        job = conn.recv()
    except EOFError:
        return
    try:
        plot(*job)
        conn.send(None)
    except Exception as exc:  # noqa: BLE001 - reported by the parent, one line
        conn.send(f"{type(exc).__name__}: {exc}")


def print_table(summary: dict, out: Path | None = None) -> None:
    """The one-screen result table."""
    from rich.console import Console
    from rich.table import Table

    run = summary["run"]
    t = Table(title=f"{run.get('scenario', '')} ({run.get('source', '')})", title_justify="left")
    for col in ("UAV", "on circle at (s)", "CA loops", "initial loiter (s)", "cruise (s)",
                "coll. avoid. (s)", "final appr. (s)"):
        t.add_column(col, justify="right")
    for u in sorted(summary["uavs"], key=lambda u: int(u["id"])):
        ts = u["time_in_state_s"]
        t.add_row(str(u["id"]), "-" if u["t_on_circle_s"] is None else f"{u['t_on_circle_s']:.1f}",
                  str(u["ca_loops"]), f"{ts['INITIAL_LOITER']:.0f}", f"{ts['CRUISE']:.0f}",
                  f"{ts['COLLISION_AVOIDANCE']:.0f}", f"{ts['FINAL_APPROACH']:.0f}")
    c = Console(soft_wrap=True)   # long lines stay one line when piped (no wrap at 80 columns)
    c.print(t)
    ms = run["min_separation_m"]
    pair = run["min_separation_pair"]
    pair_s = f"UAVs {pair[0]} and {pair[1]}" if isinstance(pair, (list, tuple)) and len(pair) == 2 else "-"
    t_all = run["t_all_on_circle_s"]
    c.print(f"all on circle at: {'never' if t_all is None else f'{t_all} s'}   "
            f"min separation: {ms} m at t={run['min_separation_t_s']} s ({pair_s})   "
            f"safety distance: {run['safety_distance_m']} m")
    c.print(f"samples below safety distance: {run['samples_below_safety_distance']}   "
            f"bound violations: {run['bound_violations']}   radius error on circle: max {run['radius_error_max_m']} m, "
            f"rms {run['radius_error_rms_m']} m   smallest gap on circle: {run['min_gap_on_circle_m']} m")
    verdict = "[green]CONVERGED, no violation[/]" if run["ok"] else "[red]NOT OK[/] (not converged or a violation)"
    c.print(verdict + (f"   outputs: {out}/" if out else ""))
