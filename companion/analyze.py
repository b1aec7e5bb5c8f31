"""``orbit analyze LOG... [--out DIR]``: a flight's companion logs (and SITL truth when present) into
the same ``trajectory.csv``, ``summary.json`` and plots as ``orbit simulate``, plus:

- ``timeline.png`` and ``analysis.json["timeline"]``: each UAV's FSM state against time;
- peer message ages and losses (from the companions' periodic ``stats`` lines and their
  ``peer_dropped`` events) and how often each peer was in view of each law;
- the lag from bank setpoint to the aircraft's bank (``autopilot.tlog``: SET_ATTITUDE_TARGET sent
  against ATTITUDE received, by cross-correlation);
- flags: separation under the safety distance, bank or speed saturation, refused commands, peers
  dropped.

LOG: a demo output directory, or companion log directories (each with ``inputs.jsonl`` and
``decisions.jsonl``). Positions: SITL ``truth.csv`` when found beside the logs, else the
companions' own state as their laws saw it; companions' clocks are aligned by their logs' wall
time. Exit status 0 when the flight is clean (no flag), 1 when any flag is raised, 2 bad input.
"""
from __future__ import annotations

import json
import math
import os
from collections import defaultdict
from pathlib import Path

from .params import ConfigError
from .replay import params_from_log
from .types import Mode

G = 9.80665


def find_logs(paths: list[str]) -> tuple[list[Path], Path | None]:
    """Companion log directories and a truth.csv, from what the user gave."""
    dirs: list[Path] = []
    truth = None
    for p in map(Path, paths):
        if not p.exists():
            raise ConfigError(str(p), "no such file or directory", "give a demo output or companion log directory")
        if p.is_file():
            if p.name == "truth.csv":
                truth = p
                continue
            p = p.parent
        if (p / "inputs.jsonl").is_file():
            dirs.append(p)
            if truth is None and (p.parent / "truth.csv").is_file():
                truth = p.parent / "truth.csv"
        else:
            subs = sorted(d for d in p.iterdir() if (d / "inputs.jsonl").is_file())
            dirs.extend(subs)
            if (p / "truth.csv").is_file():
                truth = p / "truth.csv"
    if not dirs:
        raise ConfigError(" ".join(paths), "no companion logs (inputs.jsonl) found",
                          "give the directory given to orbit companion --log-dir or an orbit demo --out")
    return sorted(set(dirs)), truth


def _jsonl(path: Path) -> list[dict]:
    out = []
    if not path.is_file():
        return out
    with open(path) as f:
        for line in f:
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                continue    # a torn last line
    return out


class CompanionLog:
    def __init__(self, d: Path):
        self.dir = d
        self.inputs = _jsonl(d / "inputs.jsonl")
        self.decisions = _jsonl(d / "decisions.jsonl")
        eng = [r for r in self.inputs if "engage" in r]
        if not eng:
            raise ConfigError(str(d / "inputs.jsonl"), "has no engage line", "analyse a flight that engaged")
        self.uav_id = int(eng[0]["uav_id"])
        self.params = params_from_log(eng[0]["params"])
        self.ticks = [r for r in self.inputs if "own" in r]
        offs = sorted(r["wall"] - r["t"] for r in self.decisions if r.get("t") is not None and r.get("wall"))
        self.wall_offset = offs[len(offs) // 2] if offs else 0.0


def rows_from_logs(logs: list[CompanionLog], sample_s: float) -> list[tuple]:
    base = min(c.wall_offset for c in logs)
    rows = []
    for c in logs:
        shift = c.wall_offset - base
        last = -math.inf
        for r in c.ticks:
            t = round((r["t"] + shift) / sample_s) * sample_s
            if t <= last:
                continue
            last = t
            x, y, th, v = r["own"]
            mode, _, w = r["cmd"]
            rows.append((t, c.uav_id, x, y, th, v, w, Mode(int(mode)).name))
    rows.sort(key=lambda r: (r[0], r[1]))
    # keep only the times every UAV has a sample (summaries compare UAVs at the same instants)
    by_t = defaultdict(list)
    for r in rows:
        by_t[r[0]].append(r)
    n = len(logs)
    return [r for t in sorted(by_t) if len(by_t[t]) == n for r in by_t[t]]


def timeline(c: CompanionLog) -> list[dict]:
    out: list[dict] = []
    for r in c.ticks:
        mode = Mode(int(r["cmd"][0])).name
        if out and out[-1]["state"] == mode and r["t"] - out[-1]["t_end_s"] < 2.0:
            out[-1]["t_end_s"] = r["t"]
        else:
            out.append({"state": mode, "t_start_s": r["t"], "t_end_s": r["t"]})
    return out


def peers_report(c: CompanionLog) -> dict:
    seen = defaultdict(int)
    for r in c.ticks:
        for p in r["peers"]:
            seen[int(p[0])] += 1
    stats = [r for r in c.decisions if r.get("event") == "stats"]
    last = stats[-1] if stats else {}
    dropped = [r for r in c.decisions if r.get("event") == "peer_dropped"]
    return {
        "ticks": len(c.ticks),
        "in_view_fraction": {str(k): round(v / max(1, len(c.ticks)), 3) for k, v in sorted(seen.items())},
        "bus": last.get("peers", {}),
        "dropped": [{"t": r.get("t"), "reason": r.get("reason")} for r in dropped],
    }


def setpoint_lag(c: CompanionLog) -> dict | None:
    """Lag of the aircraft's roll behind the commanded roll, from the tlog (cross-correlation)."""
    path = c.dir / "autopilot.tlog"
    if not path.is_file():
        return None
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    cmd, att = [], []
    try:
        mlog = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
        while True:
            m = mlog.recv_match(type=["SET_ATTITUDE_TARGET", "ATTITUDE"])
            if m is None:
                break
            if m.get_type() == "SET_ATTITUDE_TARGET":
                w, x, y, z = m.q
                cmd.append((m.time_boot_ms / 1000.0, math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))))
            elif m.get_srcComponent() == 1:
                att.append((m.time_boot_ms / 1000.0, m.roll))
    except Exception:  # noqa: BLE001 - a torn tlog: use what was read
        pass
    if len(cmd) < 50 or len(att) < 50:
        return None
    import numpy as np

    t0 = max(cmd[0][0], att[0][0])
    t1 = min(cmd[-1][0], att[-1][0])
    if t1 - t0 < 10.0:
        return None
    grid = np.arange(t0, t1, 0.05)
    ct, cv = np.array(cmd).T
    at, av = np.array(att).T
    ci = np.interp(grid, ct, cv)
    ai = np.interp(grid, at, av)
    dc, da = np.diff(ci), np.diff(ai)   # correlate changes: the law's steps, not its mean bank
    best, lag = -np.inf, 0.0
    for k in range(0, 61):               # 0 .. 3 s
        a = dc[: len(dc) - k] if k else dc
        b = da[k:]
        if len(a) < 20:
            break
        s = float(np.dot(a, b))
        if s > best:
            best, lag = s, k * 0.05
    err = ai - ci
    return {"lag_s": round(lag, 2), "bank_error_rms_deg": round(math.degrees(float(np.sqrt(np.mean(err ** 2)))), 2),
            "samples": int(len(grid))}


def saturation(c: CompanionLog) -> dict:
    a = c.params.airframe
    bank_clamped = speed_sat = 0
    for r in c.ticks:
        mode, v, w = r["cmd"]
        if int(mode) == Mode.ON_CIRCLE and (v <= a.v_min_mps + 1e-6 or v >= a.v_max_mps - 1e-6):
            speed_sat += 1
        phi = r.get("phi")
        vg = r["own"][3]
        if phi is not None and vg is not None:
            want = math.atan(vg * abs(w) / G)
            if abs(phi) < want - math.radians(1.0):
                bank_clamped += 1
    n = max(1, len(c.ticks))
    return {"bank_clamped_fraction": round(bank_clamped / n, 4), "speed_saturated_fraction": round(speed_sat / n, 4)}


def add_arguments(p) -> None:
    p.add_argument("log", nargs="+", help="demo output dir, or companion log dirs (inputs.jsonl, decisions.jsonl)")
    p.add_argument("--out", default=None, help="output directory (default: <first log>/analysis)")
    p.add_argument("--sample-s", type=float, default=0.5)
    p.add_argument("--no-plots", action="store_true")


def run(args) -> int:
    from sitl.record import plot, read_trajectory, summarize, write_summary, write_trajectory
    from .cli import print_table

    dirs, truth = find_logs(args.log)
    logs = [CompanionLog(d) for d in dirs]
    params = logs[0].params
    out = Path(args.out) if args.out else Path(args.log[0]) / "analysis"
    out.mkdir(parents=True, exist_ok=True)
    if truth is not None:
        rows = read_trajectory(truth)
        source = f"truth ({truth})"
    else:
        rows = rows_from_logs(logs, args.sample_s)
        source = "companion logs"
    if not rows:
        raise ConfigError(str(args.log[0]), "no samples to analyse", "check the logs")
    a = params.airframe
    bad_cmds = sum(1 for c in logs for r in c.ticks
                   if not (a.v_min_mps - 1e-6 <= r["cmd"][1] <= a.v_max_mps + 1e-6)
                   or abs(r["cmd"][2]) > a.omega_max_radps + 1e-6)
    summary = summarize(rows, params, bound_violations=bad_cmds)
    summary["run"]["source"] = source
    summary["run"]["scenario"] = "analysis"
    write_trajectory(out / "trajectory.csv", rows)
    write_summary(out / "summary.json", summary)
    report = {"source": source, "uavs": {}}
    flags = []
    if summary["run"]["samples_below_safety_distance"]:
        flags.append(f"separation under {params.safety_distance_m:g} m in "
                     f"{summary['run']['samples_below_safety_distance']} samples (min "
                     f"{summary['run']['min_separation_m']} m at t={summary['run']['min_separation_t_s']} s)")
    for c in logs:
        refused = [r for r in c.decisions if r.get("event") in ("refused", "command_refused", "engage_refused")]
        sat = saturation(c)
        rep = {"timeline": timeline(c), "peers": peers_report(c), "setpoint_lag": setpoint_lag(c),
               "saturation": sat, "refused": [{"t": r.get("t"), "event": r["event"], "reason": r.get("reason")}
                                              for r in refused]}
        report["uavs"][str(c.uav_id)] = rep
        if refused:
            flags.append(f"UAV {c.uav_id}: {len(refused)} refused command(s), first: {refused[0].get('reason')}")
        if rep["peers"]["dropped"]:
            flags.append(f"UAV {c.uav_id}: {len(rep['peers']['dropped'])} peer drop(s)")
        if sat["bank_clamped_fraction"] > 0.01:
            flags.append(f"UAV {c.uav_id}: bank clamped in {100 * sat['bank_clamped_fraction']:.1f}% of ticks")
        if sat["speed_saturated_fraction"] > 0.05:
            flags.append(f"UAV {c.uav_id}: speed at a bound in {100 * sat['speed_saturated_fraction']:.1f}% of ticks on the circle")
    report["flags"] = flags
    (out / "analysis.json").write_text(json.dumps(report, indent=2) + "\n")
    if not args.no_plots:
        plot(out, rows, params, summary, "analysis")
        _timeline_plot(out, logs)
    print_table(summary, out)
    for uid, rep in report["uavs"].items():
        lag = rep["setpoint_lag"]
        print(f"UAV {uid}: setpoint-to-bank lag {lag['lag_s'] if lag else '-'} s, "
              f"bank error rms {lag['bank_error_rms_deg'] if lag else '-'} deg, "
              f"peers in view {rep['peers']['in_view_fraction']}")
    if flags:
        print("FLAGS:\n  " + "\n  ".join(flags))
        print("Next: read the flagged UAVs' decisions.jsonl around those times; replay with 'orbit replay'.")
        return 1
    print("No flags. Next: 'orbit replay' each companion log to confirm the law decides as it did.")
    return 0


def _timeline_plot(out: Path, logs: list[CompanionLog]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"INITIAL_LOITER": "#999999", "CRUISE": "#1f77b4", "COLLISION_AVOIDANCE": "#d62728",
               "FINAL_APPROACH": "#ff7f0e", "ON_CIRCLE": "#2ca02c"}
    fig, ax = plt.subplots(figsize=(10, 0.5 + 0.4 * len(logs)))
    for k, c in enumerate(sorted(logs, key=lambda c: c.uav_id)):
        for seg in timeline(c):
            ax.barh(k, seg["t_end_s"] - seg["t_start_s"] + 0.1, left=seg["t_start_s"], color=colours[seg["state"]])
    ax.set_yticks(range(len(logs)), [f"UAV {c.uav_id}" for c in sorted(logs, key=lambda c: c.uav_id)])
    ax.set_xlabel("autopilot time (s)")
    for name, col in colours.items():
        ax.barh(0, 0, color=col, label=name)
    ax.legend(fontsize=7, ncol=5, loc="upper center", bbox_to_anchor=(0.5, -0.25 if len(logs) > 2 else -0.6))
    fig.tight_layout()
    fig.savefig(out / "timeline.png", dpi=100)
    plt.close(fig)
