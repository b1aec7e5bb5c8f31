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
frames' median points every second, each sample moving it by at most 25 %. The first estimate
(after a connection, a resync or a reboot) is learnt robustly: the Theil-Sen line through every
frame seen so far, rejected ones included, once the frames on it span 0.5 s; until then a frame
ahead of that line is ``clock_future`` and a reference off it is replaced by the newest frame on
it, so forged ``time_boot_ms`` slipped in before the rate is known neither poison the rate nor
make the genuine stream look like a reboot (before there is a line, 3 frames 0.05 s apart, the
future bound uses ``rate_max`` against the last frame; the lag check is off until the rate is known).

Recovery: rejected frames that are consistent among themselves (increasing clock, plausible
position steps; for ``stale`` ones also arriving at the autopilot's pace, not as a backlog burst)
form a *run*; any accepted frame ends it, so does a silence longer than ``lag_bound_s`` (a stall
of ours: the backlog that follows must not confirm a run begun before it), and a frame that does not continue it is skipped (it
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
#: while the rate is being learnt: frames kept (wall s back), pairs closer than this in wall time give
#: no slope, at most this many frames in the fit (evenly thinned), and at least this many agreeing
LEARN_KEEP_WALL_S = 3.0
LEARN_MIN_BASE_WALL_S = 0.05
LEARN_FIT_FRAMES = 40
LEARN_MIN_FRAMES = 3
#: a new mode / landed state counts once the believed one has been silent this many of its periods
QUIET_PERIODS = 1.5
#: intervals of the believed state's frames kept for its period (median), and needed before it is used
PERIOD_SAMPLES = 9
PERIOD_MIN_SAMPLES = 3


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
        self._learn: list[tuple[float, float, float, float]] = []   # (t, wall, x, y) every frame while learning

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
            self._learn.append((t_s, wall_s, x_m, y_m))
            return self._accept(t_s, x_m, y_m, wall_s)
        early = self._learning(t_s, x_m, y_m, wall_s) if self.rate is None else None
        if early is not None:
            return self._extend_run(t_s, x_m, y_m, wall_s, *early)
        reason, detail = self._check(t_s, x_m, y_m, wall_s, self.t, self.wall, self.xy)
        if reason is None:
            return self._accept(t_s, x_m, y_m, wall_s)
        if reason == "duplicate":
            return Verdict("drop", reason, detail)
        return self._extend_run(t_s, x_m, y_m, wall_s, reason, detail)

    def _learning(self, t, x, y, wall) -> tuple[str, str] | None:
        """While the clock rate is unknown: the line ``t = rate * wall + b`` most frames agree on
        (Theil-Sen: the median of the pairwise slopes), from every frame seen since the connection
        (or the last resync), rejected ones included. A frame ahead of that line by more than the
        future slack is ``clock_future`` (returned); a reference (last accepted frame) off the line
        is replaced by the newest frame on it, so one forged frame taken before there was a line
        does not make the genuine ones look like a clock going back; once the agreeing frames span
        ``RATE_FIRST_SAMPLE_WALL_S`` their slope is the rate. A minority of forged frames moves
        neither the line nor the rate."""
        pts = [p for p in self._learn if wall - p[1] <= LEARN_KEEP_WALL_S]
        fit = self._fit(pts)
        verdict = None
        if fit is not None:
            slope, b = fit
            tol = self.future_slack_s + 1.25 * slope * FUTURE_SLACK_WALL_S
            inl = [p for p in pts if abs(p[0] - (slope * p[1] + b)) <= tol]
            if len(inl) >= LEARN_MIN_FRAMES and 2 * len(inl) > len(pts):
                last = max(inl, key=lambda p: p[1])
                if abs(self.t - (slope * self.wall + b)) > tol:
                    self._set_ref(last[0], last[2], last[3], last[1])
                    self._pairs = deque(((p[0], p[1]) for p in inl[-ANCHOR_FRAMES:]), maxlen=ANCHOR_FRAMES)
                if last[1] - min(p[1] for p in inl) >= RATE_FIRST_SAMPLE_WALL_S:
                    self.rate, self.ever_rated = slope, True
                    self._pairs = deque(((p[0], p[1]) for p in inl[-ANCHOR_FRAMES:]), maxlen=ANCHOR_FRAMES)
                    t_m, w_m = self._median_pair()
                    self._rate_ref = (w_m, t_m)
                ahead = t - (slope * wall + b)
                if ahead > tol:
                    verdict = ("clock_future", f"time_boot_ms {t:.3f} s is {ahead:.2f} s ahead of the clock the "
                                               f"other {len(inl)} frames agree on")
        if self.rate is None:
            if all(p[0] != t for p in pts):
                pts.append((t, wall, x, y))
            self._learn = pts
        else:
            self._learn = []
        return verdict

    def _fit(self, pts) -> tuple[float, float] | None:
        """(rate, offset) of the Theil-Sen line through ``(wall, t)``, or None (too few, too close, implausible)."""
        if len(pts) < LEARN_MIN_FRAMES:
            return None
        if len(pts) > LEARN_FIT_FRAMES:
            step = len(pts) / LEARN_FIT_FRAMES
            pts = [pts[int(k * step)] for k in range(LEARN_FIT_FRAMES)]
        slopes = [(pj[0] - pi[0]) / (pj[1] - pi[1]) for i, pi in enumerate(pts) for pj in pts[i + 1:]
                  if pj[1] - pi[1] >= LEARN_MIN_BASE_WALL_S]
        if len(slopes) < LEARN_MIN_FRAMES:
            return None
        slopes.sort()
        slope = slopes[len(slopes) // 2]
        if not 0.01 <= slope <= self.rate_max:
            return None
        offs = sorted(p[0] - slope * p[1] for p in pts)
        return slope, offs[len(offs) // 2]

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
        if self.rate is None:
            return _ACCEPT      # the first estimate comes from _learning (every frame, not only the accepted)
        if self._rate_ref is None:
            self._rate_ref = (w_m, t_m)
        else:
            w0, t0 = self._rate_ref
            if w_m - w0 >= RATE_SAMPLE_WALL_S:
                sample = (t_m - t0) / (w_m - w0)
                sample = min(max(sample, (1 - RATE_STEP) * self.rate), (1 + RATE_STEP) * self.rate)
                self.rate = 0.5 * self.rate + 0.5 * sample
                self._rate_ref = (w_m, t_m)
        return _ACCEPT

    def _set_ref(self, t, x, y, wall) -> None:
        self.t, self.wall, self.xy = t, wall, (x, y)
        self._run.clear()

    def _extend_run(self, t, x, y, wall, reason, detail) -> Verdict:
        """A rejected frame: part of a consistent run? A confirmed run becomes the reference."""
        if self._run and wall - self._run[-1][1] > self.lag_bound_s:
            self._run.clear()      # a run never spans a silence (our stall): its backlog must not confirm it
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
                self._learn = list(self._run)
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
    """A new state (the companion filters the heartbeat's ``(custom_mode, armed)`` and the
    EXTENDED_SYS_STATE landed state) counts once it persists: seen in 2 consecutive frames (no frame
    of the believed state between) at least ``confirm_s`` of autopilot time apart, **and** no frame
    of the believed state for ``QUIET_PERIODS`` of its period (the median interval of its recent
    frames; ``period_s`` until ``PERIOD_MIN_SAMPLES`` are seen). A genuine change stops the
    believed state's frames, so it is confirmed as before (2 frames of the new one); a forged pair
    slipped between two genuine 1 Hz frames is followed by the genuine frame within one period and
    dropped. ``confirm_first``: the very first state needs confirming too (else it is taken as is).
    """

    def __init__(self, confirm_s: float, period_s: float = 1.0, confirm_first: bool = False):
        self.confirm_s = float(confirm_s)
        self.default_period_s = float(period_s)
        self.confirm_first = confirm_first
        self.candidate = None
        self.since_s = 0.0
        self.seen = 0
        self.last_believed_s: float | None = None
        self.intervals: deque[float] = deque(maxlen=PERIOD_SAMPLES)

    @property
    def period_s(self) -> float:
        """The believed state's frame period (median of its recent intervals)."""
        if len(self.intervals) < PERIOD_MIN_SAMPLES:
            return self.default_period_s
        ordered = sorted(self.intervals)
        return ordered[len(ordered) // 2]

    def update(self, believed, mode, t_s: float):
        """(confirmed, dropped): ``confirmed`` when ``mode`` is now established; ``dropped`` the
        candidate that did not persist (to be logged), or None."""
        if (believed is None and not self.confirm_first) or (mode == believed and believed is not None) \
                or (mode is None and believed is None):
            if mode == believed and self.last_believed_s is not None and t_s > self.last_believed_s:
                self.intervals.append(t_s - self.last_believed_s)
            self.last_believed_s = t_s
            dropped, self.candidate, self.seen = self.candidate, None, 0
            return believed is None and mode is not None, dropped
        dropped = None
        if self.candidate != mode or t_s < self.since_s:     # (a clock that went back restarts it)
            dropped = self.candidate if self.candidate != mode else None
            self.candidate, self.since_s, self.seen = mode, t_s, 1
            return False, dropped
        self.seen += 1
        quiet = self.last_believed_s is None or t_s - self.last_believed_s >= QUIET_PERIODS * self.period_s
        if t_s - self.since_s >= self.confirm_s and quiet:
            self.candidate, self.seen = None, 0
            self.last_believed_s = t_s        # the new state is the believed one from now on
            return True, None
        return False, None

    @property
    def pending(self) -> bool:
        return self.candidate is not None
