"""Setting an autopilot parameter from the harness: PARAM_SET re-sent until the autopilot echoes it."""
from __future__ import annotations

import time
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink


def set_param_echoed(conn, sysid: int, name: str, value: float, echoed: Callable[[], float | None],
                     forget: Callable[[], None], timeout_s: float = 10.0) -> bool | None:
    """PARAM_SET of a REAL32 ``name`` to ``sysid`` on ``conn``, re-sent every second until ``timeout_s``.
    ``echoed()`` is the value the link last read for it in PARAM_VALUE (None: none yet); ``forget()``
    drops that reading before each send. True: echoed back; False: another value echoed; None: no
    answer (an unknown name or a busy machine)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        forget()
        conn.mav.param_set_send(sysid, 1, name.encode(), float(value), mavlink.MAV_PARAM_TYPE_REAL32)
        step = min(end, time.monotonic() + 1.0)
        while time.monotonic() < step:
            got = echoed()
            if got is not None:
                return abs(got - value) <= 1e-3 * max(1.0, abs(value))
            time.sleep(0.01)
    return None
