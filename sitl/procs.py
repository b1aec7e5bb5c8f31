"""Child processes of the harness that die with it (no orphan autopilot, physics or companion)."""
from __future__ import annotations

import ctypes
import signal

try:   # loaded here, in the parent: nothing is loaded between fork and exec (threads may hold locks)
    _prctl = ctypes.CDLL(None, use_errno=True).prctl
except (OSError, AttributeError):
    _prctl = None


def die_with_parent() -> None:
    """``preexec_fn``: the kernel SIGKILLs the child when the parent (thread) that started it dies."""
    if _prctl is not None:
        _prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG


class StopOnSignal:
    """``with StopOnSignal() as stop:`` SIGINT and SIGTERM set ``stop.now`` instead of raising (the
    harness then stops its processes in order); the previous handlers come back on exit."""

    def __init__(self):
        self.now = False
        self._old: dict = {}

    def _set(self, signum, frame) -> None:  # noqa: ARG002
        self.now = True

    def __enter__(self) -> "StopOnSignal":
        self._old = {s: signal.signal(s, self._set) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


def run_until_stopped(sim, stop: StopOnSignal, duration_s: float | None, poll_s: float = 0.2) -> str | None:
    """Wait until a signal, ``duration_s`` of ``sim.t_s`` (sim seconds) or ``sim.error``; returns the error."""
    import time
    while not stop.now and sim.error is None:
        if duration_s is not None and sim.t_s >= duration_s:
            break
        time.sleep(poll_s)
    return sim.error
