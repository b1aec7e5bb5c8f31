"""``orbit analyze LOG... [--out DIR]``: a flight's companion logs (and SITL truth when present) into
the same ``trajectory.csv``, ``summary.json`` and plots as ``orbit simulate``, plus:

- ``timeline.png`` and ``analysis.json["timeline"]``: each UAV's FSM state against time;
- peer message ages and losses (from the companions' periodic ``stats`` lines and their
  ``peer_dropped`` events) and how often each peer was in view of each law;
- the lag from bank setpoint to the aircraft's bank (``autopilot.tlog``: SET_ATTITUDE_TARGET sent
  against ATTITUDE received, by cross-correlation);
- for PX4, its flight log (ULog: ``--ulog ID=PATH``, or a ``*.ulg`` in the companion's log dir):
  TECS at full throttle or in underspeed, height below the setpoint, roll lag (``px4_log``);
- flags: separation under the safety distance, bank or speed saturation, refused commands, peers
  dropped, the companion's not-following alerts (:mod:`companion.follow`).

LOG: a demo output directory, or companion log directories (each with ``inputs.jsonl`` and
``decisions.jsonl``). Positions: SITL ``truth.csv`` when found beside the logs, else the
companions' own state as their laws saw it; companions' clocks are aligned by their logs' wall
time. Exit status 0 when the flight is clean (no flag), 1 when any flag is raised, 2 bad input.
"""
from __future__ import annotations

import json
import math
import os
import re
import sys
from collections import defaultdict
from pathlib import Path

from ..law.params import ConfigError
from .autopilot_report import autopilot_flags, autopilot_line, autopilot_report
from .px4_log import bank_lag, px4_log_flags, px4_log_line, px4_log_report, ulog_args
from .replay import bad_record, params_from_log, read_jsonl
from ..law.types import Mode

G = 9.80665


def _dir_key(p: Path):
    """uav2 before uav10: numbers inside names compare as numbers."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(p))]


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


def _jsonl(path: Path, required: bool) -> list[dict]:
    return [rec for _, rec in read_jsonl(path, required)]


class CompanionLog:
    def __init__(self, d: Path):
        self.dir = d
        self.inputs = _jsonl(d / "inputs.jsonl", True)
        self.decisions = _jsonl(d / "decisions.jsonl", False)
        eng = [r for r in self.inputs if "engage" in r]
        if not eng:
            raise ConfigError(str(d / "inputs.jsonl"), "has no engage line (the companion never engaged)",
                              "analyse a flight that engaged")
        try:
            self.uav_id = int(eng[0]["uav_id"])
        except (KeyError, TypeError, ValueError) as exc:
            raise bad_record(d / "inputs.jsonl", 0, exc) from None
        self.params = params_from_log(eng[0].get("params"), str(d / "inputs.jsonl"))
        self.ticks = []
        for n, r in enumerate(self.inputs, 1):
            if "own" not in r:
                continue
            try:   # the shape every reader below relies on
                own, cmd, peers = r["own"], r["cmd"], r["peers"]
                if len(own) != 4 or len(cmd) != 3 or not isinstance(peers, list):
                    raise ValueError("own/cmd/peers have the wrong length")
                float(r["t"]), Mode(int(cmd[0])), float(cmd[1]), float(cmd[2])
                [int(p[0]) for p in peers]
            except (KeyError, TypeError, ValueError, IndexError) as exc:
                raise bad_record(d / "inputs.jsonl", n, exc) from None
            self.ticks.append(r)
        # autopilot time against wall time, least squares: t = clock_a + clock_b * wall. In a sped-up SITL
        # the slope is the speedup; a real autopilot's is 1 and its offset its boot time.
        pts = [(float(r["wall"]), float(r["t"])) for r in self.decisions
               if isinstance(r.get("t"), (int, float)) and isinstance(r.get("wall"), (int, float))]
        pts += [(w, t) for w, t in ((r.get("wall"), r.get("t")) for r in self.inputs if "engage" in r)
                if isinstance(w, (int, float)) and isinstance(t, (int, float))]
        self.clock_a, self.clock_b = _fit(pts)
        self.tick_times = [float(r["t"]) for r in self.ticks]

    def to_wall(self, t: float) -> float:
        return (t - self.clock_a) / self.clock_b


def _fit(pts: list[tuple[float, float]]) -> tuple[float, float]:
    """(a, b) of t = a + b wall; b = 1 when there is too little to fit."""
    if len(pts) < 2:
        return ((pts[0][1] - pts[0][0]) if pts else 0.0), 1.0
    n = len(pts)
    mw = sum(w for w, _ in pts) / n
    mt = sum(t for _, t in pts) / n
    sww = sum((w - mw) ** 2 for w, _ in pts)
    if sww < 1e-9:
        return mt - mw, 1.0
    b = sum((w - mw) * (t - mt) for w, t in pts) / sww
    if not b > 1e-3:
        b = 1.0
    return mt - b * mw, b


def to_reference(c: "CompanionLog", ref: "CompanionLog", t: float) -> float:
    """``c``'s autopilot time ``t`` on ``ref``'s clock (identity for companions of one SITL, whose
    aircraft share the sim clock)."""
    if abs(c.clock_a - ref.clock_a) < 1e-6 and abs(c.clock_b - ref.clock_b) < 1e-9:
        return t
    return ref.clock_a + ref.clock_b * c.to_wall(t)


def shared_clock(logs: list["CompanionLog"]) -> bool:
    """Do the companions fly on one clock (one SITL's sim time)? Their fits agree to a second over the flight."""
    ref = logs[0]
    for c in logs[1:]:
        for t in (c.tick_times[:1] + c.tick_times[-1:]):
            if abs(to_reference(c, ref, t) - t) > 1.0:
                return False
    return True


def rows_from_logs(logs: list[CompanionLog], sample_s: float) -> list[tuple]:
    same = shared_clock(logs)
    rows = []
    for c in logs:
        last = -math.inf
        for r in c.ticks:
            t_ref = r["t"] if same else to_reference(c, logs[0], r["t"])
            t = round(t_ref / sample_s) * sample_s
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


def peers_report(c: CompanionLog, by_id: dict[int, CompanionLog] | None = None, same_clock: bool = True) -> dict:
    """How often each peer was in the law's view, and each drop judged on the autopilot (sim) clock:
    a drop is *real* when the peer's own log shows it published nothing for the reported silence
    (or its log is not given); otherwise the peer kept publishing on the sim clock and the observer
    received it late: its host fell behind the autopilot clock (a sped-up SITL on a busy machine:
    0.2 s of wall is 1.6 s of sim at 8x). Real drops are flagged; late deliveries are counted."""
    import bisect

    seen = defaultdict(int)
    for r in c.ticks:
        for p in r["peers"]:
            seen[int(p[0])] += 1
    stats = [r for r in c.decisions if r.get("event") == "stats"]
    last = stats[-1] if stats else {}
    real, late = [], []
    for r in c.decisions:
        if r.get("event") != "peer_dropped":
            continue
        t = r.get("t")
        m = re.search(r"silent ([0-9.]+) s", str(r.get("reason", "")))
        peer = by_id.get(r.get("peer")) if by_id else None
        if peer is None or not isinstance(t, (int, float)) or m is None:
            real.append(r)
            continue
        silence = float(m.group(1))
        t_peer = t if same_clock else to_reference(c, peer, t)
        k = bisect.bisect_left(peer.tick_times, t_peer - silence + 0.05)
        published = k < len(peer.tick_times) and peer.tick_times[k] <= t_peer + 1e-6
        (late if published else real).append(r)
    return {
        "ticks": len(c.ticks),
        "in_view_fraction": {str(k): round(v / max(1, len(c.ticks)), 3) for k, v in sorted(seen.items())},
        "bus": last.get("peers", {}),
        "dropped": [{"t": r.get("t"), "peer": r.get("peer"), "reason": r.get("reason")} for r in real],
        "late_deliveries": len(late),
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
    ct, cv = zip(*cmd)
    at, av = zip(*att)
    return bank_lag(ct, cv, at, av)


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
    from ..argcheck import real
    p.add_argument("--sample-s", type=real(0, 1000, lo_open=True, example="0.5"), default=0.5,
                   help="sample period of the rows built from companion logs, s (default 0.5)")
    p.add_argument("--ulog", action="append", metavar="ID=PATH",
                   help="a PX4 flight log (.ulg) of UAV ID; repeatable (a *.ulg in a companion's log dir is read too)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def run(args) -> int:
    from .record import plot, read_trajectory, summarize, write_summary, write_trajectory
    from .record import print_table

    from ..argcheck import out_dir

    def say(text: str) -> None:
        if not getattr(args, "quiet", False):
            print(f"analyze: {text}", file=sys.stderr, flush=True)

    ulogs = ulog_args(getattr(args, "ulog", None))
    dirs, truth = find_logs(args.log)
    dirs.sort(key=_dir_key)
    logs = [CompanionLog(d) for d in dirs]
    unknown = sorted(set(ulogs) - {c.uav_id for c in logs})
    if unknown:
        raise ConfigError("--ulog", f"UAV {unknown[0]} has no companion log here", "give --ulog ID=PATH for a UAV in LOG")
    say(f"read {len(dirs)} companion log(s){' and ' + str(truth) if truth else ''}")
    logs.sort(key=lambda c: c.uav_id)
    params = logs[0].params
    out = out_dir(args.out if args.out else Path(args.log[0]) / "analysis", "--out")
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
    if not summary["run"]["ok"]:   # the table says NOT OK: so does the exit status
        run_ = summary["run"]
        flags.append("not converged" if run_.get("t_all_on_circle_s") is None else
                     f"run not ok: {run_['bound_violations']} bound violation(s), "
                     f"{run_['samples_below_safety_distance']} sample(s) under the safety distance")
    by_id = {c.uav_id: c for c in logs}
    same = shared_clock(logs)
    if summary["run"]["samples_below_safety_distance"]:
        flags.append(f"separation under {params.safety_distance_m:g} m in "
                     f"{summary['run']['samples_below_safety_distance']} samples (min "
                     f"{summary['run']['min_separation_m']} m at t={summary['run']['min_separation_t_s']} s)")
    for k, c in enumerate(logs, 1):
        say(f"UAV {c.uav_id} ({k}/{len(logs)}): timeline, peers, setpoint lag")
        refused = [r for r in c.decisions if r.get("event") in ("refused", "command_refused", "engage_refused")]
        sat = saturation(c)
        rep = {"timeline": timeline(c), "peers": peers_report(c, by_id, same), "setpoint_lag": setpoint_lag(c),
               "saturation": sat, "refused": [{"t": r.get("t"), "event": r["event"], "reason": r.get("reason")}
                                              for r in refused], "autopilot": autopilot_report(c.decisions)}
        ulg = ulogs.get(c.uav_id) or next(iter(sorted(c.dir.glob("*.ulg"))), None)
        if ulg is not None:
            say(f"UAV {c.uav_id}: PX4 log {ulg}")
            rep["px4_log"] = px4_log_report(ulg)
            flags += px4_log_flags(c.uav_id, rep["px4_log"])
        report["uavs"][str(c.uav_id)] = rep
        flags += autopilot_flags(c.uav_id, rep["autopilot"])
        if refused:
            flags.append(f"UAV {c.uav_id}: {len(refused)} refused command(s), first: {refused[0].get('reason')}")
        nf = [r for r in c.decisions if r.get("event") == "not_following"]
        if nf:
            flags.append(f"UAV {c.uav_id}: {len(nf)} not-following alert(s), first at t={nf[0].get('t')} s: {nf[0].get('reason')}")
        if rep["peers"]["dropped"]:
            d = rep["peers"]["dropped"]
            flags.append(f"UAV {c.uav_id}: {len(d)} peer drop(s) (peers silent on the sim clock), first: "
                         f"peer {d[0]['peer']} at t={d[0]['t']} s")
        if sat["bank_clamped_fraction"] > 0.01:
            flags.append(f"UAV {c.uav_id}: bank clamped in {100 * sat['bank_clamped_fraction']:.1f}% of ticks")
        if sat["speed_saturated_fraction"] > 0.05:
            flags.append(f"UAV {c.uav_id}: speed at a bound in {100 * sat['speed_saturated_fraction']:.1f}% of ticks on the circle")
    report["flags"] = flags
    (out / "analysis.json").write_text(json.dumps(report, indent=2) + "\n")
    if not args.no_plots:
        say("plots")
        plot(out, rows, params, summary, "analysis")
        _timeline_plot(out, logs)
    print_table(summary, out)
    for uid, rep in report["uavs"].items():
        lag = rep["setpoint_lag"]
        view = rep["peers"]["in_view_fraction"]
        view_s = ", ".join(f"{p} {100 * f:.0f}%" for p, f in sorted(view.items(), key=lambda kv: int(kv[0]))) or "none"
        late = rep["peers"]["late_deliveries"]
        print(f"UAV {uid}: setpoint-to-bank lag {lag['lag_s'] if lag else '-'} s, "
              f"bank error rms {lag['bank_error_rms_deg'] if lag else '-'} deg; peers in view: {view_s}"
              + (f"; {late} late peer deliveries (host behind the sim clock, not flagged)" if late else "")
              + autopilot_line(rep["autopilot"]) + (px4_log_line(rep["px4_log"]) if "px4_log" in rep else ""))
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
