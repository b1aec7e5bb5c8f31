"""Fault campaign: seeded 3-UAV swarms x faults on the JSBSim SITL with real companion processes.

    python tools/fault_campaign.py [--seeds 14] [--workers 2] [--speedup 8] [--out out/faults]
                                   [--kinds link_cut,stall] [--n 3]
                                   [--autopilot imitation|arduplane [--arduplane PATH]]

The matrix is sitl/faults.py's MATRIX (15 faults and sizes) x seeds; each run's fault time is drawn
from the seed in 40..160 s of sim time. Writes faults.csv (one row a run), faults.png (minimum
separation against the safety distance per fault; time to stop commanding; time to re-join) and
prints a table per fault. Exit 0 when every run is ok.

``--autopilot arduplane`` flies the faults on real ArduPlane SITL processes (binary from
``--arduplane`` or ``$ORBIT_ARDUPLANE``; a missing one is one line on stderr, exit 2) with the
small matrix ``MATRIX_ARDUPLANE`` (none, link cut 10 s, stall 6 s, kill -9 and restart, peer loss
0.3); ``--seeds 2 --workers 1`` is enough there (each run is 3 ArduPlanes, their physics and 3
companions).
"""
from __future__ import annotations

import argparse
import csv
import random
import sys
import time
import zlib
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl.faults import KINDS, MATRIX, MATRIX_ARDUPLANE, Fault, run_one  # noqa: E402


def _job(args):
    seed, kind, value, at_s, out, n, speedup, autopilot, arduplane = args
    return run_one(seed, Fault(kind, value, at_s), out, n=n, speedup=speedup, autopilot=autopilot,
                   arduplane=arduplane).row()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=14, help="swarms per fault (default 14: 210 runs)")
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--speedup", type=float, default=8.0)
    ap.add_argument("--n", type=int, default=3, help="UAVs per swarm")
    ap.add_argument("--kinds", default=",".join(KINDS), help="comma-separated fault kinds to run")
    ap.add_argument("--out", default="out/faults")
    ap.add_argument("--autopilot", choices=("imitation", "arduplane"), default="imitation",
                    help="imitation: the JSBSim SITL (default, MATRIX); arduplane: real ArduPlane SITL (MATRIX_ARDUPLANE)")
    ap.add_argument("--arduplane", default=None, metavar="PATH", help="ArduPlane SITL binary (default $ORBIT_ARDUPLANE)")
    ap.add_argument("--from-csv", default=None, metavar="CSV", help="fly nothing: print the table of a finished "
                    "campaign's faults.csv (or faults.partial.csv) as Markdown, re-scored, and redraw faults.png beside it")
    a = ap.parse_args(argv)
    if a.from_csv:
        rows = read_rows(a.from_csv)
        _table(rows, markdown=True)
        _plot(rows, Path(a.from_csv).with_name("faults.png"))
        return 0 if all(r["ok"] for r in rows) else 1
    arduplane = None
    if a.autopilot == "arduplane":
        from companion.law.params import ConfigError
        from sitl.ardupilot.launcher import resolve_binary
        try:
            arduplane = str(resolve_binary(a.arduplane))
        except ConfigError as exc:
            sys.stderr.write(f"fault_campaign: {exc}\n")
            return 2
    matrix = MATRIX_ARDUPLANE if a.autopilot == "arduplane" else MATRIX
    kinds = set(a.kinds.split(","))
    bad = kinds - set(KINDS)
    if bad:
        ap.error(f"--kinds: unknown {sorted(bad)}; choose from {', '.join(KINDS)}")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = []
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        for kind, value in matrix:
            if kind in kinds:
                at_s = random.Random(seed * 1000 + zlib.crc32(kind.encode()) % 997).uniform(40.0, 160.0)
                jobs.append((seed, kind, value, round(at_s, 1), str(out / f"{kind}-{value:g}-s{seed}"), a.n, a.speedup,
                             a.autopilot, arduplane))
    rows, t0 = [], time.monotonic()
    partial = open(out / "faults.partial.csv", "w", newline="")
    pw = None
    with ProcessPoolExecutor(a.workers) as ex:
        futs = [ex.submit(_job, j) for j in jobs]
        for k, f in enumerate(as_completed(futs), 1):
            r = f.result()
            rows.append(r)
            if pw is None:
                pw = csv.DictWriter(partial, fieldnames=list(r))
                pw.writeheader()
            pw.writerow(r)
            partial.flush()                 # an interrupted campaign keeps every finished run
            el = time.monotonic() - t0
            print(f"[{k}/{len(jobs)}] {r['kind']} {r['value']:g} seed {r['seed']}: "
                  f"{'ok' if r['ok'] else 'NOT OK'} min sep {r['min_sep_m']} m, converged {r['converged']}"
                  f"{', ' + r['error'] if r['error'] else ''}  (ETA {el / k * (len(jobs) - k):.0f} s)", flush=True)
    rows.sort(key=lambda r: (r["kind"], r["value"], r["seed"]))
    with open(out / "faults.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    _table(rows)
    _plot(rows, out / "faults.png")
    print(f"{len(rows)} runs in {time.monotonic() - t0:.0f} s wall; {sum(r['ok'] for r in rows)} ok; "
          f"results {out}/faults.csv, {out}/faults.png")
    return 0 if all(r["ok"] for r in rows) else 1


def read_rows(path) -> list[dict]:
    """faults.csv rows with their types back, scored again by RunResult.ok (so a CSV written before
    a change of the scoring gets today's verdict)."""
    import dataclasses
    from sitl.faults import RunResult
    names = {f.name for f in dataclasses.fields(RunResult)}
    return [_rescored(r, RunResult, names) for r in _read_csv(path)]


def _rescored(r: dict, cls, names) -> dict:
    kw = {k: v for k, v in r.items() if k in names}
    kw["companions_died"] = [int(x) for x in str(kw.get("companions_died") or "").split()]
    kw["error"] = kw.get("error") or ""
    kw["speedup_achieved"] = kw.get("speedup_achieved") or 0.0
    kw["a1_at_engage"] = {"True": True, "False": False}.get(str(kw.get("a1_at_engage")), None)
    return cls(**kw).row()


def _read_csv(path) -> list[dict]:
    def num(x):
        return None if x in ("", "None") else float(x)
    out = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            r = dict(r)
            for k in ("value", "at_s", "min_sep_m", "safety_distance_m", "stop_commanding_s", "rejoin_s", "wall_s",
                      "t_all_on_s", "speedup_achieved"):
                if k in r:
                    r[k] = num(r[k])
            for k in ("seed", "n", "stale_setpoints"):
                r[k] = int(r[k])
            for k in ("converged", "ok"):
                r[k] = r[k] == "True"
            if r.get("speedup_achieved") is None:
                r.pop("speedup_achieved", None)
            out.append(r)
    return out


def _table(rows, markdown: bool = False):
    """Per fault and size: runs, ok, converged, minimum separation, the longest time commanding went
    on after a cut or stall began (sim s), stale setpoints, re-join time median / max (sim s)."""
    import statistics
    groups = {}
    for r in rows:
        groups.setdefault((r["kind"], r["value"]), []).append(r)
    cols = ("fault", "size", "runs", "ok", "conv", "min sep m", "stop cmd s", "stop cmd wall s", "stale",
            "rejoin med s", "rejoin max s", "wall med s")
    widths = (14, 6, 6, 5, 6, 10, 11, 16, 7, 13, 13, 11)
    lines = []
    for (kind, value), g in sorted(groups.items()):
        stops = [r["stop_commanding_s"] for r in g if r["stop_commanding_s"] is not None]
        stops_w = [r["stop_commanding_wall_s"] for r in g if r.get("stop_commanding_wall_s") is not None]
        rej = [r["rejoin_s"] for r in g if r["rejoin_s"] is not None]
        lines.append((kind, f"{value:g}", str(len(g)), str(sum(r["ok"] for r in g)), str(sum(r["converged"] for r in g)),
                      f"{min(r['min_sep_m'] for r in g):.1f}", f"{max(stops):.2f}" if stops else "-",
                      f"{max(stops_w):.3f}" if stops_w else "-",
                      str(sum(r["stale_setpoints"] for r in g)), f"{statistics.median(rej):.1f}" if rej else "-",
                      f"{max(rej):.1f}" if rej else "-", f"{statistics.median(r['wall_s'] for r in g):.0f}"))
    if markdown:
        print("| " + " | ".join(cols) + " |")
        print("|" + "|".join("---" for _ in cols) + "|")
        for ln in lines:
            print("| " + " | ".join(ln) + " |")
        return
    print("".join(c.rjust(w) if k else c.ljust(w) for k, (c, w) in enumerate(zip(cols, widths))))
    for ln in lines:
        print("".join(c.rjust(w) if k else c.ljust(w) for k, (c, w) in enumerate(zip(ln, widths))))


def _plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    labels = sorted({(r["kind"], r["value"]) for r in rows})
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for k, lab in enumerate(labels):
        g = [r for r in rows if (r["kind"], r["value"]) == lab]
        axes[0].scatter([k] * len(g), [r["min_sep_m"] for r in g], s=10)
        axes[1].scatter([k] * len(g), [r["stop_commanding_wall_s"] or 0.0 for r in g], s=10)
        axes[2].scatter([k] * len(g), [r["rejoin_s"] if r["rejoin_s"] is not None else float("nan") for r in g], s=10)
    s = rows[0]["safety_distance_m"]
    axes[0].axhline(s, color="r", lw=1, label=f"safety distance {s:g} m")
    axes[0].set_yscale("log")
    axes[0].legend()
    axes[1].axhline(1.0, color="r", lw=1, label="1 s")
    axes[1].legend()
    for ax, title in zip(axes, ("minimum separation (m)", "commanding after the fault began (wall s)",
                                "fault end -> re-joined (sim s)")):
        ax.set_xticks(range(len(labels)))
        ax.set_xticklabels([f"{a} {b:g}" for a, b in labels], rotation=60, ha="right", fontsize=7)
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(main())
