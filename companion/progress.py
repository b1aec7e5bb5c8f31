"""Progress for long commands: a rich bar (with total and ETA) on a terminal; when stderr is not a
terminal (piped, a log file, journald) one short plain line every few seconds, never wider than
80 columns and never a bare ``\\r`` redraw or a blank line."""
from __future__ import annotations

import sys
import time


def _fmt_s(s: float | None) -> str:
    if s is None or s != s or s < 0:
        return "?"
    return f"{s:.0f} s" if s < 120 else f"{s / 60:.1f} min"


class Progress:
    """``with Progress("simulate", total_s) as p: p.update(done_s, "3/10 on circle")``; sim seconds."""

    def __init__(self, label: str, total: float, *, unit: str = "s", disable: bool = False, every_s: float = 2.0,
                 stream=None):
        self.label, self.total, self.unit, self.disable, self.every_s = label, float(total), unit, disable, every_s
        self.stream = sys.stderr if stream is None else stream
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._rich = None
        self._task = None
        self._t0 = time.monotonic()
        self._last = -1e9
        self._done = 0.0

    def __enter__(self) -> "Progress":
        if self.disable:
            return self
        self._t0 = time.monotonic()
        if self.tty:
            from rich.console import Console
            from rich.progress import BarColumn, Progress as RichProgress, TextColumn, TimeElapsedColumn, \
                TimeRemainingColumn
            self._rich = RichProgress(TextColumn(f"[bold]{self.label}[/] {{task.description}}"), BarColumn(),
                                      TextColumn(f"{{task.completed:>6.0f}}/{{task.total:.0f}} {self.unit}"),
                                      TimeElapsedColumn(), TextColumn("ETA <="), TimeRemainingColumn(),
                                      console=Console(stderr=True), transient=True)
            self._rich.__enter__()
            self._task = self._rich.add_task("", total=self.total)
        return self

    def update(self, done: float, text: str = "") -> None:
        if self.disable:
            return
        self._done = done
        if self._rich is not None:
            self._rich.update(self._task, completed=done, description=text)
            return
        now = time.monotonic()
        if now - self._last < self.every_s:
            return
        self._last = now
        self.stream.write(self.line(done, text, now) + "\n")
        self.stream.flush()

    def line(self, done: float, text: str, now: float | None = None) -> str:
        el = (time.monotonic() if now is None else now) - self._t0
        eta = el * (self.total - done) / done if done > 0 else None
        pct = 100.0 * done / self.total if self.total > 0 else 0.0
        # the total is a maximum (runs stop once settled), so the ETA is an upper bound
        head = f"{self.label} {done:.0f}/{self.total:.0f} {self.unit} {pct:3.0f}% ETA <={_fmt_s(eta)}"
        out = f"{head}  {text}" if text else head
        return out[:79]

    def __exit__(self, *exc) -> None:
        if self._rich is not None:
            self._rich.__exit__(*exc)
            self._rich = None
