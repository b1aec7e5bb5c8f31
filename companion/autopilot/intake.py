"""Plausibility of the autopilot's telemetry: is this GLOBAL_POSITION_INT our aircraft, now?

Pure logic (no I/O, no clock of its own): the caller passes the autopilot time ``t_s``
(``time_boot_ms``), the position in the mission frame (m from the circle centre) and the wall time
``wall_s`` at which the frame was received. :meth:`TelemetryGate.judge` answers with a
:class:`Verdict`; the companion logs and counts the reasons (see companion/COMPANION.md,
"Hardened intake").

A frame is rejected when

- ``position_far``: farther than ``far_limit_m`` from the mission origin (never our aircraft);
- ``position_jump``: farther from the last accepted position than the airframe can fly in the
  autopilot time between them: ``(v_bound) * dt + gps_slack_m``;
- ``clock_future``: its clock is ahead of the wall-predicted autopilot clock by more than
  ``FUTURE_SLACK_WALL_S`` of wall time (+ ``future_slack_s``) (a forged future ``time_boot_ms``
  is not adopted, so the next genuine frame does not look like a clock going back);
- ``stale``: its clock lags the wall-predicted autopilot clock by more than ``lag_bound_s`` wall
  seconds (telemetry queued while we or the link stalled: not to be commanded from);
- ``clock_back``: its clock is behind the last accepted one by more than ``BACK_SLACK_S``;
- ``duplicate``: not newer than the last accepted one (and not a clock going back).

The wall-predicted autopilot clock is ``rate * wall + offset``: ``offset`` the median of
``t - rate * wall`` over the last ``ANCHOR_FRAMES`` accepted frames (so a forged frame taken
among them does not move it), ``rate`` (autopilot seconds per wall second: 1 on an aircraft, the
speed-up in a simulator, where it varies with the machine's load) estimated from the accepted
frames' median points every second, each sample moving it by at most 25 % (until the first
estimate, 0.5 s after the first frame or a resync, the future bound uses ``rate_max`` against the
last frame and the lag check is off).

Recovery: rejected frames that are consistent among themselves (increasing clock, plausible
position steps; for ``stale`` ones also arriving at the autopilot's pace, not as a backlog burst)
form a *run*; any accepted frame ends it, and a frame that does not continue it is skipped (it
starts a new run only once the run is 0.3 s old). A resync restarts the rate estimate (a simulator that
sped up or slowed down). A run of ``run_confirm`` frames lasting at least ``RUN_MIN_WALL_S`` (0.5 s) becomes the new
reference: ``reboot`` when its clock is
behind by more than ``REBOOT_MIN_BACK_S`` (a genuine autopilot reboot: several consecutive frames
on a new clock), ``resync`` otherwise (an EKF position reset, an autopilot that paused, or the
genuine stream again after a forged frame slightly ahead had been accepted). A forged frame among genuine ones never forms a run.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

FAR_LIMIT_M = 100_000.0
GPS_SLACK_M = 50.0
SPEED_SLACK_MPS = 10.0
#: a frame may be ahead of the wall-predicted autopilot clock by this much wall time (transport jitter)
FUTURE_SLACK_WALL_S = 0.25
#: ... plus this much autopilot time (clock granularity); beyond: clock_future
FUTURE_SLACK_S = 0.05
#: a frame behind the last accepted one by more than this (autopilot s) is a clock going back, less a duplicate
BACK_SLACK_S = 1.0
RATE_MAX = 100.0
RUN_CONFIRM = 5
RATE_FIRST_SAMPLE_WALL_S = 0.5
RATE_SAMPLE_WALL_S = 1.0
#: accepted frames whose median clock offset anchors the prediction (a forged frame among them moves nothing)
ANCHOR_FRAMES = 15
#: after the first estimate, one rate sample moves the estimate by at most this fraction
RATE_STEP = 0.25
#: consecutive frames of a run may be at most this far apart (autopilot s)
RUN_MAX_STEP_S = 10.0
#: a run must last this long (wall s) with nothing accepted meanwhile: a genuine stream accepted
#: in between (10 Hz) ends a forger's run however many frames the forger packs into it
RUN_MIN_WALL_S = 0.5
#: a frame that does not continue the run starts a new one only once the run is this old (wall s),
#: so interleaved forged frames do not keep breaking a genuine run
RUN_RESTART_WALL_S = 0.3
#: a confirmed run of frames this far (autopilot s) behind the reference is a reboot; less is a
#: return to the genuine stream after a forged frame slightly ahead had been taken
REBOOT_MIN_BACK_S = 10.0


@dataclass(frozen=True)
class Verdict:
    action: str        # "accept" | "drop" | "reboot" | "resync"
    reason: str = ""   # why dropped (see the module docstring), or what a run confirmed
    detail: str = ""


_ACCEPT = Verdict("accept")


class TelemetryGate:
    def __init__(self, v_bound_mps: float, lag_bound_s: float, *, far_limit_m: float = FAR_LIMIT_M,
                 gps_slack_m: float = GPS_SLACK_M, future_slack_s: float = FUTURE_SLACK_S,
                 rate_max: float = RATE_MAX, run_confirm: int = RUN_CONFIRM):
        self.v_bound_mps = float(v_bound_mps)
        self.lag_bound_s = float(lag_bound_s)
        self.far_limit_m = float(far_limit_m)
        self.gps_slack_m = float(gps_slack_m)
        self.future_slack_s = float(future_slack_s)
        self.rate_max = float(rate_max)
        self.run_confirm = int(run_confirm)
        self.reset()

    def reset(self) -> None:
        """Forget the reference (and the rate): the next valid frame is accepted as is."""
        self.t: float | None = None
        self.wall: float | None = None
        self.xy: tuple[float, float] | None = None
        self.rate: float | None = None
        self.ever_rated = False
        self._rate_ref: tuple[float, float] | None = None
        self._run: list[tuple[float, float, float, float]] = []   # (t, wall, x, y)
        self._pairs: deque[tuple[float, float]] = deque(maxlen=ANCHOR_FRAMES)   # (t, wall) accepted

    # ------------------------------------------------------------------ clocks
    def ap_time(self, wall_s: float) -> float | None:
        """The autopilot time predicted for ``wall_s`` (None before the first accepted frame)."""
        if self.t is None:
            return None
        p = self._predicted(wall_s)
        return self.t + max(0.0, wall_s - self.wall) if p is None else p

    def _median_pair(self) -> tuple[float, float]:
        r = 1.0 if self.rate is None else self.rate
        ordered = sorted(self._pairs, key=lambda p: p[0] - r * p[1])
        return ordered[len(ordered) // 2]

    def _predicted(self, wall_s: float) -> float | None:
        if self.rate is None or not self._pairs:
            return None
        t_m, w_m = self._median_pair()
        return t_m + self.rate * (wall_s - w_m)

    def _rate_hi(self) -> float:
        """An upper bound of the clock rate (the estimate's error is a few %)."""
        return self.rate_max if self.rate is None else 1.25 * self.rate

    def _future_slack(self) -> float:
        return self.future_slack_s + self._rate_hi() * FUTURE_SLACK_WALL_S

    # ------------------------------------------------------------------ judge
    def judge(self, t_s: float, x_m: float, y_m: float, wall_s: float) -> Verdict:
        if not all(math.isfinite(v) for v in (t_s, x_m, y_m, wall_s)):
            return Verdict("drop", "invalid", "non-finite value")
        d0 = math.hypot(x_m, y_m)
        if d0 > self.far_limit_m:
            return Verdict("drop", "position_far", f"{d0 / 1000:.0f} km from the mission origin "
                                                   f"(limit {self.far_limit_m / 1000:g} km)")
        if self.t is None:
            return self._accept(t_s, x_m, y_m, wall_s)
        reason, detail = self._check(t_s, x_m, y_m, wall_s, self.t, self.wall, self.xy)
        if reason is None:
            return self._accept(t_s, x_m, y_m, wall_s)
        if reason == "duplicate":
            return Verdict("drop", reason, detail)
        return self._extend_run(t_s, x_m, y_m, wall_s, reason, detail)

    def _check(self, t, x, y, wall, t0, w0, xy0) -> tuple[str | None, str]:
        dw = max(0.0, wall - w0)
        dt = t - t0
        if dt <= 0.0:
            if dt < -BACK_SLACK_S:
                return "clock_back", f"autopilot clock {t0:.3f} -> {t:.3f} s"
            return "duplicate", ""
        pred = self._predicted(wall)
        ahead = dt - self._rate_hi() * dw if pred is None else t - pred
        if ahead > self._future_slack():
            return "clock_future", f"time_boot_ms {t:.3f} s is {ahead:.2f} s ahead of the autopilot clock"
        if pred is not None:
            lag_s = (pred - t) / self.rate      # wall seconds behind
            if lag_s > self.lag_bound_s:
                return "stale", f"telemetry {lag_s:.2f} s behind the wall clock (bound {self.lag_bound_s:g} s)"
        jump = math.hypot(x - xy0[0], y - xy0[1])
        allowed = self.v_bound_mps * dt + self.gps_slack_m
        if jump > allowed:
            return "position_jump", f"{jump:.0f} m in {dt:.2f} s (at most {allowed:.0f} m)"
        return None, ""

    def _accept(self, t, x, y, wall) -> Verdict:
        self._set_ref(t, x, y, wall)
        self._pairs.append((t, wall))
        t_m, w_m = self._median_pair()
        if self._rate_ref is None:
            self._rate_ref = (w_m, t_m)
        else:
            w0, t0 = self._rate_ref
            if w_m - w0 >= (RATE_FIRST_SAMPLE_WALL_S if self.rate is None else RATE_SAMPLE_WALL_S):
                sample = (t_m - t0) / (w_m - w0)
                if self.rate is None:
                    if 0.01 <= sample <= self.rate_max:
                        self.rate = sample
                        self.ever_rated = True
                else:
                    sample = min(max(sample, (1 - RATE_STEP) * self.rate), (1 + RATE_STEP) * self.rate)
                    self.rate = 0.5 * self.rate + 0.5 * sample
                self._rate_ref = (w_m, t_m)
        return _ACCEPT

    def _set_ref(self, t, x, y, wall) -> None:
        self.t, self.wall, self.xy = t, wall, (x, y)
        self._run.clear()

    def _extend_run(self, t, x, y, wall, reason, detail) -> Verdict:
        """A rejected frame: part of a consistent run? A confirmed run becomes the reference."""
        if self._run:
            rt, rw, rx, ry = self._run[-1]
            dt = t - rt
            ok = (0.0 < dt <= RUN_MAX_STEP_S
                  and math.hypot(x - rx, y - ry) <= self.v_bound_mps * dt + self.gps_slack_m)
            if not ok:
                if wall - rw < RUN_RESTART_WALL_S:
                    return Verdict("drop", reason, detail)   # not this run's: skipped, the run goes on
                self._run.clear()
        self._run.append((t, wall, x, y))
        if len(self._run) >= self.run_confirm:
            t_span = self._run[-1][0] - self._run[0][0]
            w_span = self._run[-1][1] - self._run[0][1]
            # stale frames must arrive at the autopilot's pace (a backlog arrives in a burst)
            paced = w_span >= RUN_MIN_WALL_S and (reason != "stale" or w_span >= 0.5 * t_span / self._rate_hi())
            if paced:
                back = t < self.t - REBOOT_MIN_BACK_S
                n = len(self._run)
                self._set_ref(t, x, y, wall)
                self._pairs.clear()
                self._pairs.append((t, wall))
                if back:
                    self.rate, self._rate_ref = None, (wall, t)
                    return Verdict("reboot", reason, f"{n} consecutive frames on a new clock: {detail}")
                self.rate, self._rate_ref = None, (wall, t)
                return Verdict("resync", reason, f"{n} consecutive consistent frames: {detail}")
        return Verdict("drop", reason, detail)


class ModeFilter:
    """A new autopilot mode (the companion filters (custom_mode, armed)) counts once it persists: seen in 2 consecutive heartbeats (no heartbeat
    of the believed mode between) at least ``confirm_s`` of autopilot time apart."""

    def __init__(self, confirm_s: float):
        self.confirm_s = float(confirm_s)
        self.candidate: int | None = None
        self.since_s = 0.0
        self.seen = 0

    def update(self, believed: int | None, mode: int, t_s: float) -> tuple[bool, int | None]:
        """(confirmed, dropped): ``confirmed`` when ``mode`` is now established; ``dropped`` the
        candidate mode that did not persist (to be logged), or None."""
        if believed is None or mode == believed:
            dropped, self.candidate, self.seen = self.candidate, None, 0
            return believed is None, dropped
        dropped = None
        if self.candidate != mode:
            dropped = self.candidate
            self.candidate, self.since_s, self.seen = mode, t_s, 1
            return False, dropped
        self.seen += 1
        if t_s - self.since_s >= self.confirm_s:
            self.candidate, self.seen = None, 0
            return True, None
        return False, None

    @property
    def pending(self) -> bool:
        return self.candidate is not None
