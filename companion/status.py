"""The companion's live status for a field operator, on stdout (errors stay on stderr).

Every event the companion logs to ``decisions.jsonl`` is also printed as one line
(``12:03:04 uav1 t=123.4 engaged: GUIDED accepted (--engage)``), and a compact status line shows
the phase, whether the law is engaged and in which state, the peers in view and the link's health::

    uav1 ENGAGED CRUISE t=123.4s peers 2/2 link ok (telemetry 0.1 s ago, rx 5210, bad 0) ticks 1190

On a terminal the status line is redrawn in place (``\\r``) twice a second; when stdout is not a
terminal (journald, a pipe, a file) it is printed as a plain line every ``period_s`` (default 10 s)
and whenever the phase changes, never as ``\\r`` redraws. Attach with :func:`attach`; it hooks the
companion's logger and its timers and touches nothing else.
"""
from __future__ import annotations

import sys
import time

#: events too frequent or too internal to print (they stay in decisions.jsonl)
QUIET_EVENTS = frozenset({"command_ack", "stats"})


class StatusLine:
    def __init__(self, comp, stream=None, period_s: float | None = None):
        self.comp = comp
        self.stream = sys.stdout if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.period_s = (0.5 if self.tty else 10.0) if period_s is None else period_s
        self._next = 0.0
        self._drawn = False
        self._last_phase = None

    # ------------------------------------------------------------------ text
    def status_text(self, now_wall: float) -> str:
        c = self.comp
        phase = c.phase.value
        mode = c._mode_name() if c.phase.value in ("ENGAGED", "HOLD") else None
        t = "-" if c.t_ap is None else f"{c.t_ap:.1f}s"
        try:
            n_peers = len(c.bus.peers(c.t_ap)) if c.t_ap is not None else 0
        except Exception:  # noqa: BLE001 - a status line never stops the companion
            n_peers = 0
        n_swarm = max(0, len(c.cfg.peers.swarm_ids) - 1)
        if c.last_tel_wall is None:
            link = "no telemetry yet"
        else:
            age = now_wall - c.last_tel_wall
            health = "ok" if age <= c.cfg.guidance.link_timeout_s else "SILENT"
            link = f"{health} (telemetry {age:.1f} s ago"
            rx, bad = c.link_counts()
            link += f", rx {rx}, bad {bad})"
        return (f"uav{c.vid} {phase}{' ' + mode if mode else ''} t={t} peers {n_peers}/{n_swarm} link {link} "
                f"ticks {c.ticks}")

    # ------------------------------------------------------------------ output
    def _write(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):  # a closed or broken stdout never stops the companion
            pass

    def event(self, t_s, event: str, mode, reason: str) -> None:
        if event in QUIET_EVENTS:
            return
        clear = "\r\x1b[K" if self.tty and self._drawn else ""
        self._drawn = False
        t = "" if t_s is None else f" t={t_s:.1f}"
        what = event.replace("_", " ")
        detail = f"{mode} " if (mode and event == "transition") else ""
        self._write(f"{clear}{time.strftime('%H:%M:%S')} uav{self.comp.vid}{t} {what}: {detail}{reason}\n")
        self._next = 0.0   # redraw the status right after an event

    def update(self, now_wall: float) -> None:
        phase = self.comp.phase
        if now_wall < self._next and phase is self._last_phase:
            return
        self._next = now_wall + self.period_s
        self._last_phase = phase
        text = self.status_text(now_wall)
        if self.tty:
            self._write("\r\x1b[K" + text)
            self._drawn = True
        else:
            self._write(text + "\n")

    def close(self) -> None:
        if self.tty and self._drawn:
            self._write("\n")
            self._drawn = False


def attach(comp, stream=None, period_s: float | None = None) -> StatusLine:
    """Print ``comp``'s events and its status: wraps ``comp.logs.decision`` and ``comp.timers``."""
    status = StatusLine(comp, stream, period_s)
    decision, timers, close = comp.logs.decision, comp.timers, comp.close

    def decision_and_print(t_s, event, mode=None, reason="", **extra):
        decision(t_s, event, mode, reason, **extra)
        try:
            status.event(t_s, event, mode, reason)
        except Exception:  # noqa: BLE001
            pass

    def timers_and_status(now):
        timers(now)
        try:
            status.update(now)
        except Exception:  # noqa: BLE001
            pass

    def close_and_end():
        close()
        status.close()

    comp.logs.decision = decision_and_print
    comp.timers = timers_and_status
    comp.close = close_and_end
    status.event(None, "start", None, f"companion {comp.vid}, logs in {comp.logs.dir}")
    return status
