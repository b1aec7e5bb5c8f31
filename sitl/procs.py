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
