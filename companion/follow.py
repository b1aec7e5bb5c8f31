"""Is the aircraft following the companion? A pure watch on the turn actually flown against the
turn commanded, for an alert to the operator (it never changes what is commanded).

Over the last :data:`WINDOW_S` of engaged ticks, the course turned (unwrapped) is compared with the
integral of the law's commanded ``omega`` (each command counted until the next tick). A following
aircraft differs by its roll lag times the rate change, a few tenths of a radian; an aircraft that
turns the other way, holds a loiter of its own or cannot bank differs by more than
:data:`ALERT_RAD` within the window. That happened on the real PX4 when it turned the path into its
own loiter (a height error over NAV_FW_ALT_RAD). The alert clears below half of it.
"""
from __future__ import annotations

import math
from collections import deque

#: the window the turn is compared over (autopilot seconds)
WINDOW_S = 30.0
#: alert when the course turned and the commanded turn differ by more than this over the window
ALERT_RAD = math.pi / 2
#: a gap between ticks longer than this starts the window again
MAX_GAP_S = 1.0


class FollowWatch:
    def __init__(self, window_s: float = WINDOW_S, alert_rad: float = ALERT_RAD):
        self.window_s, self.alert_rad = window_s, alert_rad
        self._s: deque[tuple[float, float, float]] = deque()   # (t, course unwrapped, commanded turn so far)
        self._omega = 0.0
        self.alerted = False

    def reset(self) -> None:
        self._s.clear()
        self._omega = 0.0
        self.alerted = False

    def update(self, t_s: float, course_rad: float, omega_cmd_radps: float) -> tuple[str, float, float] | None:
        """Add a tick; returns ``("not_following" | "following", turned_rad, commanded_rad)`` when the
        verdict changes, else None. Non-finite inputs are ignored."""
        if not (math.isfinite(t_s) and math.isfinite(course_rad) and math.isfinite(omega_cmd_radps)):
            return None
        s = self._s
        if s and not 0.0 < t_s - s[-1][0] <= MAX_GAP_S:
            if t_s <= s[-1][0]:
                return None
            s.clear()
        if s:
            t0, c0, w0 = s[-1]
            course = c0 + math.remainder(course_rad - c0, 2 * math.pi)
            s.append((t_s, course, w0 + self._omega * (t_s - t0)))
        else:
            s.append((t_s, course_rad, 0.0))
        self._omega = omega_cmd_radps
        while len(s) > 2 and s[1][0] <= t_s - self.window_s:
            s.popleft()
        if s[-1][0] - s[0][0] < 0.9 * self.window_s:
            return None
        turned, commanded = s[-1][1] - s[0][1], s[-1][2] - s[0][2]
        err = abs(turned - commanded)
        if not self.alerted and err > self.alert_rad:
            self.alerted = True
            return "not_following", turned, commanded
        if self.alerted and err < 0.5 * self.alert_rad:
            self.alerted = False
            return "following", turned, commanded
        return None
