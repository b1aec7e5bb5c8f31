"""A stall that hits a companion between the start of a loop step and its receive (found by the
fault campaign on a loaded machine: a SIGSTOP there let the next batch, the whole backlog, pass as
fresh telemetry and 109 stale setpoints reached the autopilot). The companion runs in-process over
real UDP on 127.0.0.1 against the scripted autopilot; its link blocks once in its receive, as a
stopped process does, while the autopilot's telemetry queues in the socket."""
from __future__ import annotations

import time

from companion.autopilot.link import AutopilotLink
from companion.process import Companion, Phase
from companion.vehicle import parse_vehicle_config
from sitl.scripted_autopilot import ScriptedAutopilot
from tests.helpers import wait_until
from tests.test_link_hardening import swarm_dict


class StallingLink(AutopilotLink):
    """The real link; ``stall_s`` set: the next receive first blocks that long (the process stopped)."""
    stall_s = 0.0
    resumed_wall: float | None = None

    def recv_all(self):
        if self.stall_s:
            time.sleep(self.stall_s)
            self.stall_s = 0.0
            self.resumed_wall = time.monotonic()
        return super().recv_all()


def _through_a_stall(tmp_path, staller_of, **companion_kw):
    """Engage a companion on the scripted autopilot, stall it once (``staller_of(companion).stall_s`` =
    3 s; that sets ``resumed_wall``) and let it resume. Then nothing was commanded from telemetry older
    than 1 s at the resume, the stall was logged, and it re-joined."""
    import threading
    with ScriptedAutopilot() as ap:
        comp = Companion(parse_vehicle_config(swarm_dict(ap.uri), 1), ap.uri, log_dir=str(tmp_path / "log"),
                         **companion_kw)
        th = threading.Thread(target=comp.run, daemon=True)
        th.start()
        try:
            assert wait_until(lambda: comp.phase is Phase.ENGAGED and comp.ticks >= 10, 10.0), "never engaged"
            st = staller_of(comp)
            st.stall_s = 3.0
            assert wait_until(lambda: st.resumed_wall is not None, 10.0)
            t_resume = ap.t_s()
            assert wait_until(lambda: any(t > t_resume + 0.5 for _, t, _ in ap.received_of("SET_ATTITUDE_TARGET")),
                              10.0), "never resumed"
        finally:
            comp.stop_requested = True
            th.join(5)
        after = [m for w, _, m in ap.received_of("SET_ATTITUDE_TARGET") if w > st.resumed_wall]
    stale = [m.time_boot_ms / 1000.0 for m in after if m.time_boot_ms / 1000.0 < t_resume - 1.0]
    assert not stale, f"{len(stale)} setpoints from the backlog after the stall"
    assert comp.stalls >= 1
    assert comp.phase is Phase.ENGAGED


def test_that_a_stall_before_the_receive_drops_the_backlog_instead_of_commanding_from_it(tmp_path):
    _through_a_stall(tmp_path, lambda comp: comp.link, link_factory=StallingLink)


class StopAfterStart:
    """A monotonic clock; armed, the process stops for ``stall_s`` right after the loop step reads its
    start (a SIGSTOP between the start and the receive, before anything is stamped)."""

    def __init__(self):
        self.stall_s = 0.0
        self.resumed_wall: float | None = None

    def __call__(self) -> float:
        import sys
        t = time.monotonic()
        if self.stall_s and sys._getframe(1).f_code.co_name == "step":
            time.sleep(self.stall_s)
            self.stall_s = 0.0
            self.resumed_wall = time.monotonic()
        return t


def test_that_a_stall_right_after_the_step_starts_drops_the_backlog_too(tmp_path):
    """The frames a step receives are stamped with the step's start: a stop after it, before the
    receive, leaves them older than the link timeout, and none is commanded from."""
    clock = StopAfterStart()
    _through_a_stall(tmp_path, lambda comp: clock, clock=clock)
