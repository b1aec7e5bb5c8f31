"""``orbit replay LOG``: re-run the law on a flight's recorded inputs and report every decision that
differs from the recorded one. Zero differences on an unchanged law.

LOG is a companion's log directory (or its ``inputs.jsonl``). Each ``engage`` line starts a fresh
law with the recorded parameters; each tick line gives the law exactly what it was given in
flight (own state, the peers it heard, the autopilot time) and the command it answered.
Exit status: 0 no difference, 1 differences, 2 bad input.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from ..law import CoordinationLaw
from ..law.params import Airframe, Circle, ConfigError, Coordination, LawParams
from ..law.types import Mode, OwnState, PeerState

NAN = float("nan")


def _f(v) -> float:
    return NAN if v is None else float(v)


def params_from_log(d: dict, where: str = "engage line") -> LawParams:
    try:
        circle = dict(d["circle"])
        circle["center_m"] = tuple(circle.get("center_m", (0.0, 0.0)))
        return LawParams(Airframe(**d["airframe"]), Circle(**circle), Coordination(**d["coordination"]))
    except ConfigError:
        raise
    except Exception as exc:  # noqa: BLE001 - a hand-edited or foreign log: one line, not a traceback
        raise ConfigError(where, f"has no valid law parameters ({type(exc).__name__}: {exc})",
                          "give a log written by orbit companion") from None


def read_jsonl(path: Path, required: bool = True) -> list[tuple[int, dict]]:
    """``(line number, record)`` of a companion JSON-lines log. A file that is not UTF-8 text or
    whose lines are not JSON objects is a :class:`ConfigError`; only a torn *last* line (a crash
    while writing) is skipped."""
    if not path.is_file():
        if required:
            raise ConfigError(str(path), "no such file", "give a companion log directory (orbit companion --log-dir)")
        return []
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(str(path), "is not a companion log (not UTF-8 text)",
                          "give the inputs.jsonl / decisions.jsonl orbit companion wrote") from None
    lines = text.split("\n")
    last = max((i for i, ln in enumerate(lines) if ln.strip()), default=-1)
    out = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            if i == last and out:
                continue   # torn last line
            raise ConfigError(str(path), f"line {i + 1} is not JSON",
                              "give the inputs.jsonl / decisions.jsonl orbit companion wrote") from None
        if not isinstance(rec, dict):
            raise ConfigError(str(path), f"line {i + 1} is not a JSON object",
                              "give the inputs.jsonl / decisions.jsonl orbit companion wrote")
        out.append((i + 1, rec))
    return out


def bad_record(path: Path, n: int, exc: Exception) -> ConfigError:
    return ConfigError(f"{path}: line {n}", f"is not a companion log record ({type(exc).__name__}: {exc})",
                       "give the inputs.jsonl orbit companion wrote")


@dataclass
class Difference:
    line: int
    t_s: float
    recorded: tuple
    replayed: tuple

    def __str__(self) -> str:
        r, p = self.recorded, self.replayed
        return (f"line {self.line} t={self.t_s:.2f} s: recorded {Mode(r[0]).name} v={r[1]:.3f} omega={r[2]:.5f}"
                f" | replayed {Mode(p[0]).name} v={p[1]:.3f} omega={p[2]:.5f}")


def inputs_path(log: str | Path) -> Path:
    p = Path(log)
    if p.is_dir():
        p = p / "inputs.jsonl"
    if not p.is_file():
        raise ConfigError(str(log), "no inputs.jsonl here", "give a companion log directory (orbit companion --log-dir)")
    return p


def replay(path: Path, v_tol: float = 2e-3, w_tol: float = 2e-5) -> tuple[int, list[Difference], int]:
    """(ticks replayed, differences, laws started). Tolerances cover the log's rounding."""
    law = None
    ticks = 0
    engaged = 0
    diffs: list[Difference] = []
    for n, rec in read_jsonl(path):
        try:
            if "engage" in rec:
                law = CoordinationLaw(int(rec["uav_id"]), params_from_log(rec["params"], f"{path}: line {n}"))
                engaged += 1
                continue
            if law is None or "own" not in rec:
                continue
            x, y, th, v = (_f(a) for a in rec["own"])
            peers = [PeerState(int(p[0]), _f(p[1]), _f(p[2]), _f(p[3]), Mode(int(p[4])), _f(p[5]), _f(p[6]), _f(p[7]),
                               _f(p[8]) if len(p) > 8 else math.nan)   # the speed: logs before it have 8 fields
                     for p in rec["peers"]]
            t = float(rec["t"])
            want = (int(rec["cmd"][0]), float(rec["cmd"][1]), float(rec["cmd"][2]))
            Mode(want[0])
        except ConfigError:
            raise
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise bad_record(path, n, exc) from None
        c = law.update(OwnState(x, y, th, v), peers, t)
        ticks += 1
        got = (int(c.mode), c.v_mps, c.omega_radps)
        if want[0] != got[0] or abs(want[1] - got[1]) > v_tol or abs(want[2] - got[2]) > w_tol \
                or not all(map(math.isfinite, got[1:])):
            diffs.append(Difference(n, t, want, got))
    return ticks, diffs, engaged


def add_arguments(p) -> None:
    p.add_argument("log", nargs="+", help="companion log directory (or inputs.jsonl); several allowed")
    from ..argcheck import integer
    p.add_argument("--show", type=integer(0, example="20"), default=20, help="differences to print per log (default 20)")


def run(args) -> int:
    total = 0
    for log in args.log:
        path = inputs_path(log)
        ticks, diffs, engaged = replay(path)
        if engaged == 0:
            raise ConfigError(str(path), "has no engage line (the companion never engaged)",
                              "replay a log of an engaged flight")
        print(f"{path}: {ticks} ticks replayed over {engaged} engagement(s), {len(diffs)} decision(s) differ")
        for d in diffs[: args.show]:
            print("  " + str(d))
        total += len(diffs)
    print("replay: no difference: the law decides as it did in flight" if total == 0 else
          f"replay: {total} difference(s): the law or its inputs changed since the flight")
    return 0 if total == 0 else 1
