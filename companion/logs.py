"""The companion's own logs, JSON lines, each line flushed (a crash loses nothing).

- ``decisions.jsonl``: one line per event: ``{"t": autopilot time s, "wall": unix s, "event": ...,
  "mode": law mode name or null, "reason": ..., ...}``. Events: ``start``, ``autopilot_found``,
  ``refused``, ``ready``, ``engaged``, ``disengaged``, ``transition`` (with the law's inputs at the
  decision: ``own``, ``peers``), ``command_refused``, ``command_ack``, ``link_lost``,
  ``link_restored``, ``clock_fault``, ``peer_joined``, ``peer_dropped``, ``stats``, ``stop``.
- ``inputs.jsonl``: one line per law tick, compact, so ``orbit replay`` can re-run the law exactly:
  ``{"t": s, "own": [x, y, theta, v], "peers": [[id, x, y, theta, mode, ax, ay, slot], ...],
  "cmd": [mode, v, omega], "phi": bank rad}``, plus an ``{"engage": t, "uav_id": .., "params": ..}``
  line each time a fresh law starts (NaN is written as null).
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any, Iterable

from .law.types import Command, OwnState, PeerState


def _clean(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    return v


def own_row(own: OwnState) -> list:
    return [round(own.x_m, 3), round(own.y_m, 3), round(own.theta_rad, 6), round(own.v_mps, 3)]


def peer_rows(peers: Iterable[PeerState]) -> list:
    return [[p.uav_id, round(p.x_m, 3), round(p.y_m, 3), round(p.theta_rad, 6), int(p.mode),
             round(p.anchor_x_m, 3), round(p.anchor_y_m, 3), p.slot_rad if math.isfinite(p.slot_rad) else None,
             round(p.v_mps, 4) if math.isfinite(p.v_mps) else None]
            for p in peers]


class JsonLines:
    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._f = open(self.path, "a", buffering=1)

    def write(self, obj: dict) -> None:
        if self._f is None:
            return
        self._f.write(json.dumps(_clean(obj), separators=(",", ":")) + "\n")
        self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


class CompanionLogs:
    """The decisions log and the inputs log of one companion (None directory: nothing written)."""

    def __init__(self, log_dir: str | Path | None):
        self.dir = None if log_dir is None else Path(log_dir)
        if self.dir is not None:
            self.dir.mkdir(parents=True, exist_ok=True)
            self._dec = JsonLines(self.dir / "decisions.jsonl")
            self._inp = JsonLines(self.dir / "inputs.jsonl")
        else:
            self._dec = self._inp = None

    @property
    def tlog_path(self) -> str | None:
        return None if self.dir is None else str(self.dir / "autopilot.tlog")

    def decision(self, t_s: float | None, event: str, mode: str | None = None, reason: str = "", **extra) -> None:
        if self._dec is not None:
            self._dec.write({"t": t_s, "wall": round(time.time(), 3), "event": event, "mode": mode,
                             "reason": reason, **extra})

    def tick(self, t_s: float, own: OwnState, peers: list[PeerState], cmd: Command, phi_rad: float) -> None:
        if self._inp is not None:
            self._inp.write({"t": round(t_s, 3), "own": own_row(own), "peers": peer_rows(peers),
                             "cmd": [int(cmd.mode), round(cmd.v_mps, 4), round(cmd.omega_radps, 6)],
                             "phi": round(phi_rad, 5)})

    def engage(self, t_s: float, uav_id: int, params: dict) -> None:
        if self._inp is not None:
            self._inp.write({"engage": t_s, "uav_id": uav_id, "params": params})

    def close(self) -> None:
        for f in (self._dec, self._inp):
            if f is not None:
                f.close()
