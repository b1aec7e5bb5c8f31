"""The PX4 backend keeps the first cause of a failed run (needs no PX4 binary).

PX4 1.15.4 SITL under load can turn its own attitude setpoint NaN (TECS) during the takeoff; the
backend's GCS link sees it and the swarm harness stops the run. The stop used to make the takeoff
thread report "not every aircraft finished its takeoff in 240 s" over the fault, so the test suite's
retry on that PX4 fault (tests/test_px4.py ``_px4_swarm``) never fired (ci49). That fault can't be
provoked on a real PX4 on demand, so the links here are stand-ins with the GcsLink surface the
backend reads (``take_off``, ``mode``, ``snapshot``, ``sysid``); the backend is the real one.
"""
from __future__ import annotations

import threading
import time
from pathlib import Path

from companion.scenario import load_scenario
from sitl.px4.backend import Px4Backend
from sitl.px4.demo import BUNDLED_SCENARIO
from sitl.px4.harness import Truth

FAULT = "PX4 1: its own attitude setpoint went NaN at t=55.8 s (TECS), so it flies the aircraft no more"


class _Link:
    """An aircraft still climbing in AUTO.TAKEOFF; ``fault`` set once ``fault_after_s`` has passed."""

    def __init__(self, sysid: int, fault_after_s: float | None):
        self.sysid, self._t0, self._after = sysid, time.monotonic(), fault_after_s

    def take_off(self, *_args, **_kwargs) -> None:
        return None

    def mode(self) -> str:
        return "AUTO.TAKEOFF"

    def snapshot(self) -> Truth:
        late = self._after is not None and time.monotonic() - self._t0 > self._after
        return Truth(t_boot_s=1.0, lat_deg=47.4, lon_deg=8.5, rel_alt_m=20.0, fault=FAULT if late else None)


def _backend(tmp_path: Path) -> Px4Backend:
    b = Px4Backend(load_scenario(BUNDLED_SCENARIO), tmp_path / "no-px4-launcher", tmp_path, 2.0)
    b.gcs = [_Link(1, 0.3), _Link(2, None), _Link(3, None)]
    return b


def test_a_px4_fault_in_the_takeoff_stays_the_runs_error_after_the_stop(tmp_path):
    b = _backend(tmp_path)
    b._thread = threading.Thread(target=b._run, daemon=True)
    b._thread.start()
    end = time.monotonic() + 10.0
    while b.error is None and time.monotonic() < end:
        time.sleep(0.05)
    assert b.error == FAULT          # seen while the takeoff is awaited: the harness now stops the run
    b._stop.set()
    b._thread.join(5.0)
    assert not b._thread.is_alive()
    assert b.error == FAULT, b.error   # not overwritten by a takeoff "timeout"


def test_a_stop_in_the_takeoff_without_a_fault_is_not_an_error(tmp_path):
    b = _backend(tmp_path)
    b.gcs = [_Link(1, None), _Link(2, None), _Link(3, None)]
    b._thread = threading.Thread(target=b._run, daemon=True)
    b._thread.start()
    time.sleep(0.5)
    b._stop.set()
    b._thread.join(5.0)
    assert not b._thread.is_alive() and b.error is None
