"""The companion's loop: autopilot + peer bus + the law, one loop for ArduPlane and PX4.

The autopilot is a backend of :mod:`companion.autopilot` (ArduPlane on pymavlink, PX4 on MAVSDK),
chosen from its HEARTBEAT's autopilot field or forced with ``autopilot_type`` in the vehicle config.

Phases (:class:`Phase`): CONNECTING (waiting for the autopilot) -> CHECKING (type, parameters) ->
STANDBY (ready, not in the guided mode) <-> ENGAGED (GUIDED / OFFBOARD, armed, in the air: the law
runs and commands stream) ; ENGAGED -> HOLD (link silent or we stalled: nothing is sent; when
telemetry returns, still guided, a fresh law re-joins). REFUSED ends the process with status 1.
Engagement rules: :class:`companion.autopilot.base.Engagement` (shared by both autopilots).

Clocks: the law, the peer bus and every periodic command run on the autopilot's ``time_boot_ms``.
The wall clock is used only to *detect silence* (link watchdog, our own stalls, timeouts). Each
guidance tick is caused by a new autopilot position, so when the telemetry stops, the commands stop
with it. See companion/COMPANION.md.
"""
from __future__ import annotations

import enum
import math
import sys
import time
from dataclasses import asdict, replace
from typing import Callable

from .follow import FollowWatch
from .autopilot.base import SEVERITY_ERROR, SEVERITY_INFO, SEVERITY_WARNING, Action, AutopilotState, Engagement
from .autopilot.link import AutopilotLink
from .autopilot.setpoints import Periodic
from .law import CoordinationLaw
from .law.fast_arrival import arc_speed_mps, final_speeds
from .logs import CompanionLogs
from .law.params import ConfigError, loop_resonance
from .peers import PeerBus, PeerBusError, make_transport
from .tick import TickMixin
from .law.types import Command
from .vehicle import VehicleConfig

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT = 0, 1, 2


class Phase(enum.Enum):
    CONNECTING = "CONNECTING"
    CHECKING = "CHECKING"
    STANDBY = "STANDBY"
    ENGAGED = "ENGAGED"
    HOLD = "HOLD"
    REFUSED = "REFUSED"


def _percentile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


class Companion(TickMixin):
    """The companion of one vehicle. ``step()`` is one loop iteration; ``run()`` loops until stopped."""

    def __init__(self, cfg: VehicleConfig, autopilot_uri: str, peers_uri: str | None = None, engage: bool = False,
                 log_dir: str | None = None, connect_timeout_s: float = 60.0,
                 link_factory=AutopilotLink, clock: Callable[[], float] = time.monotonic):
        self.cfg, self.vid, self.clock = cfg, cfg.vehicle_id, clock
        self.uri, self.connect_timeout_s, self.link_factory = autopilot_uri, connect_timeout_s, link_factory
        self.logs = CompanionLogs(log_dir)
        self.phase = Phase.CONNECTING
        self.refusal: str | None = None
        self.exit_code = EXIT_OK
        self.stop_requested = False
        self.t_ap: float | None = None          # latest autopilot time, s
        self.last_cmd: Command | None = None
        self.ap = self._backend(cfg.autopilot_type)
        uri = peers_uri or cfg.peers.uri
        try:
            transport = make_transport(uri)
        except (PeerBusError, OSError) as exc:   # OSError: unknown host, address not on this host
            self.ap.close()
            raise ConfigError("--peers" if peers_uri else "peers.uri", getattr(exc, "strerror", None) or str(exc),
                              "use relay:HOST:PORT, udp-bcast:PORT or udp-mcast:GROUP:PORT") from None
        self.bus = PeerBus(self.vid, transport, cfg.peers.swarm_ids, cfg.peers.timeout_s, cfg.peers.signing_key,
                           orbit_rate_hz=cfg.peers.rate_hz, global_position_rate_hz=cfg.peers.rate_hz)
        self.eng = Engagement(request_once=engage, wait_climb_out=self.ap.kind == "px4")
        self.last_tel_wall: float | None = None
        self.last_step_wall: float | None = None
        self.blocked_s = 0.0
        self.drop_batch = False                 # a tick found us stalled: the rest of this batch is stale
        self.link_lost_logged = False
        self.rejoin: str | None = None          # the HOLD ended: re-join through a fresh law
        self.refused_said: str | None = None    # the last "not engaging" reason said
        self.was_guided = False
        # law state
        self.law: CoordinationLaw | None = None
        self.published = False
        self.last_tick_t: float | None = None
        self.last_standby_t: float | None = None
        self.reposition_timer = Periodic(cfg.guidance.reposition_period_s)
        self.state_timer = Periodic(1.0)
        self.fallback_sent: tuple[float, float, float, bool] | None = None
        self.fallback_sent_t = -math.inf
        self.engaged_at: float | None = None
        # measurements
        self.ticks = 0
        self.follow = FollowWatch()
        self.stalls = 0
        self.speed_flown = False         # the autopilot flies the commanded speed: known once it is ready
        self.positions_accepted = 0
        self.latencies_s: list[float] = []
        self.tick_cpu_s: list[float] = []
        self.cpu0 = time.process_time()
        self.logs.decision(None, "start", None, f"companion {self.vid} on {autopilot_uri}, peers {uri}",
                           engage=engage, autopilot_type=cfg.autopilot_type)

    # ------------------------------------------------------------------ backend
    def _backend(self, kind: str):
        log = (lambda event, reason="", **kw: self.logs.decision(self.t_ap, event, self._mode_name(), reason, **kw))
        if kind == "px4":
            from .autopilot.px4 import PX4Autopilot   # MAVSDK is loaded only on the PX4 path
            ap = PX4Autopilot(self.uri, self.vid, log=log, clock=self.clock)
            ap.start_connect(self.connect_timeout_s)
            return ap
        from .autopilot.ardupilot import ArduPlaneAutopilot
        return ArduPlaneAutopilot(self.cfg, self.uri, log=log, say=self.say, clock=self.clock,
                                  tlog_path=self.logs.tlog_path, connect_timeout_s=self.connect_timeout_s,
                                  link_factory=self.link_factory, allow_px4=kind == "auto")

    @property
    def link(self):
        """The pymavlink link of the ArduPlane backend (None on PX4)."""
        return getattr(self.ap, "link", None)

    @property
    def rejected(self) -> dict[str, int]:
        """Autopilot frames not taken, by reason (the backend's intake)."""
        return self.ap.rejected

    def link_counts(self) -> tuple[int, int]:
        s = self.ap.stats()
        return s.get("rx_frames", 0), s.get("bad_frames", 0)

    # ------------------------------------------------------------------ helpers
    def _mode_name(self) -> str | None:
        return None if self.last_cmd is None else self.last_cmd.mode.name

    def say(self, text: str, severity: int = SEVERITY_INFO) -> None:
        """STATUSTEXT for the ground station (through the autopilot's routing)."""
        self.ap.status_text(("ORB%d: " % self.vid) + text, severity)

    def refuse(self, why: str) -> None:
        if self.phase is Phase.REFUSED:
            return
        self.ap.release()               # before REFUSED ends the loop: what we changed goes back
        self.phase = Phase.REFUSED
        self.refusal = why
        self.exit_code = EXIT_FAIL
        self.logs.decision(self.t_ap, "refused", self._mode_name(), why)
        self.say("refused: " + why, SEVERITY_ERROR)
        sys.stderr.write(f"orbit companion {self.vid}: refused: {why}\n")
        sys.stderr.flush()

    # ------------------------------------------------------------------ loop
    def run(self, max_wall_s: float | None = None) -> int:
        end = None if max_wall_s is None else self.clock() + max_wall_s
        try:
            while not self.stop_requested and self.phase is not Phase.REFUSED:
                if end is not None and self.clock() > end:
                    break
                self.ap.wait(0.02)
                self.step()
        finally:
            self.close()
        return self.exit_code

    def step(self) -> None:
        start = self.clock()
        # time we chose to block in the previous step (PX4's Offboard.start) is not a stall
        gap = None if self.last_step_wall is None else start - self.last_step_wall - self.blocked_s
        self.last_step_wall, self.blocked_s = start, 0.0
        # we stalled (SIGSTOP, swap, a long GC): what queued meanwhile is stale, never commanded from.
        # What this poll receives is stamped with the step's start, so a stop after it (before or in the
        # receive) leaves the frames older than the link timeout, and the tick drops them (tick.py: _late)
        stalled = gap is not None and gap > self.cfg.guidance.link_timeout_s
        items = self.ap.poll(start, stale=stalled)
        now = self.clock()
        if stalled:
            self._stalled(f"companion loop stalled {gap:.2f} s (> {self.cfg.guidance.link_timeout_s:g} s): "
                          f"{self.ap.batch_size} queued frames dropped")
        self.drop_batch = False
        for kind, x in items:
            if self.drop_batch and kind == "state":
                continue             # received before the stall a tick found (tick.py: _late)
            try:
                self.handle(kind, x, now)
            except Exception as exc:  # noqa: BLE001 - an input we could not handle never stops us
                self.logs.decision(self.t_ap, "internal_error", self._mode_name(), f"{kind}: {exc!r}")
        self.drop_batch = False
        if self.ap.switch_to == "px4" and self.phase is Phase.CONNECTING:
            self.logs.decision(None, "autopilot_found", None, "PX4 heartbeat: switching to the MAVSDK backend")
            self.ap.close()
            self.ap = self._backend("px4")
            self.eng.wait_climb_out = True
        self.timers(now)

    def handle(self, kind: str, x, now: float) -> None:
        if kind == "state":
            self._state(x, now)
        elif kind == "ready":
            self.phase = Phase.STANDBY
            self.say("ready" if self.ap.kind == "ardupilot" else f"ready ({x.firmware})")
            self.speed_flown = x.speed_commandable
            k = loop_resonance(self.cfg.params, speed_flown=x.speed_commandable)
            if k is not None:
                self.logs.decision(self.t_ap, "warning", None, f"R_o / R_l = {k} at a fixed speed (the paper's law, or an "
                                   f"autopilot that flies its trim): a loop at the Decision Point lasts 1/{k} of the "
                                   "circle's period, so a UAV refused there can meet the same traffic at every return; "
                                   "set the circle's radius at least 5 % away from 1-4 R_l")
                self.say(f"warning: R_o = {k} R_l at a fixed speed: loops in step with the traffic", SEVERITY_WARNING)
            if not x.speed_commandable and self.cfg.params.coordination.strategy == "fast":
                # PX4 fixed-wing OFFBOARD flies its trim airspeed: fast's speed rules are logged, not flown
                p = self.law_params()
                lo, hi = final_speeds(p, arc_speed_mps(p))
                self.logs.decision(self.t_ap, "warning", None, "strategy fast: this autopilot flies its trim "
                                   "airspeed, not the law's speeds (fast's rules 1, 3 and 4 are logged, not flown; "
                                   f"rules 9 and 10 date the final approach at {lo:.2f}..{hi:.2f} m/s)")
                self.say("warning: fast's speeds are not flown here", SEVERITY_WARNING)
        elif kind == "stale" and self.phase is Phase.ENGAGED:
            self._stalled(x)
        elif kind == "reboot":
            self.last_tick_t = None
            if self.phase in (Phase.ENGAGED, Phase.HOLD):
                self.disengage(x)
                self.eng.engaged = False

    def _stalled(self, why: str) -> None:
        """A stall (ours or the telemetry's): stop commanding now; fresh telemetry resumes (re-join)."""
        self.stalls += 1
        self.logs.decision(self.t_ap, "stall", self._mode_name(), why, phase=self.phase.value)
        if self.phase is Phase.ENGAGED:
            self.phase = Phase.HOLD
            self.say("stall: holding", SEVERITY_WARNING)

    def timers(self, now: float) -> None:
        self.ap.timers(now)
        if self.ap.phase == "checking" and self.phase is Phase.CONNECTING:
            self.phase = Phase.CHECKING
        if self.ap.refusal is not None:
            self.refuse(self.ap.refusal)
            return
        # link watchdog (wall clock: detects silence only; commanding stops with the telemetry)
        silent_tel = self.last_tel_wall is None or now - self.last_tel_wall > self.cfg.guidance.link_timeout_s
        silent_hb = self.ap.heartbeat_silent(now)
        if self.phase is Phase.ENGAGED and (silent_tel or silent_hb):
            self.phase = Phase.HOLD
            why = "no telemetry" if silent_tel else "no heartbeat"
            self.logs.decision(self.t_ap, "link_lost", self._mode_name(),
                               f"{why} for > {self.cfg.guidance.link_timeout_s:g} s: not commanding "
                               f"(the autopilot's own fallback: {self.ap.info.fallback if self.ap.info else '?'})")
            self.say("link lost: holding", SEVERITY_WARNING)
        elif self.phase is Phase.STANDBY and silent_hb and not self.link_lost_logged:
            self.link_lost_logged = True
            self.logs.decision(self.t_ap, "link_lost", None, "no autopilot heartbeat")
        elif not silent_hb:
            self.link_lost_logged = False

    # ------------------------------------------------------------------ engagement
    def _state(self, st: AutopilotState, now: float) -> None:
        self.positions_accepted += 1
        self.t_ap = st.t_s
        self.last_tel_wall = now
        if self.phase not in (Phase.STANDBY, Phase.ENGAGED, Phase.HOLD):
            return
        if self.phase is Phase.HOLD:
            # The aircraft flew the autopilot's fallback meanwhile: no stale plan. A fresh law
            # re-enters through the join protocol from where the aircraft really is.
            self.logs.decision(st.t_s, "link_restored", self._mode_name(),
                               f"telemetry back, autopilot in {st.mode}: re-entering through the join protocol")
            self.say("link restored: re-joining")
            self.phase = Phase.STANDBY
            self.rejoin = "link restored"
        if st.guided and not self.was_guided:
            self.refused_said = None       # a new guided selection: say again why we can't engage
        self.was_guided = st.guided
        action = self.eng.update(st, ready=self.ap.request_problem(st) is None)
        if action is Action.DISENGAGE:
            self.rejoin = None
            if self.phase is not Phase.STANDBY or self.law is not None:
                self.disengage(self.eng.reason)
            elif self.eng.operator_left:
                self.ap.disengaged(True)
        elif action is Action.ENGAGE or (self.eng.engaged and self.phase is Phase.STANDBY):
            self.engage(self.rejoin or self.eng.reason)
            self.rejoin = None
        elif action is Action.REQUEST:
            self._request_guided()
        elif self.phase is Phase.STANDBY and (st.guided or (self.eng.request_once and not self.eng.requested)):
            problem = self.ap.airborne_problem(st)
            if problem is not None and problem != self.refused_said:
                self.refused_said = problem
                why = "--engage" if not st.guided else f"autopilot in {st.mode}"
                self.logs.decision(st.t_s, "engage_refused", None, f"{why}: not engaging: {problem}")
                self.say("not engaging: " + problem, SEVERITY_WARNING)
        if self.phase is Phase.ENGAGED:
            self._maybe_tick(st)
        elif self.phase is Phase.STANDBY and not self.eng.operator_left:
            if self.last_standby_t is None or not 0 <= st.t_s - self.last_standby_t < 0.9 / self.cfg.guidance.rate_hz:
                self.last_standby_t = st.t_s
                self.ap.standby(st, self.cfg.mission.alt_m)

    def _request_guided(self) -> None:
        self.logs.decision(self.t_ap, "engage_requested", None, f"--engage: asking for {self.ap.guided_mode} once")

        def result(ok: bool, why: str) -> None:
            if not ok:
                self.logs.decision(self.t_ap, "engage_refused", None, why)
                self.say(f"{self.ap.guided_mode} refused", SEVERITY_WARNING)

        t0 = self.clock()
        self.ap.request_guided(result)
        self.blocked_s += self.clock() - t0

    def law_params(self):
        """The law's parameters. On an autopilot that does not fly the commanded speed, fast's rules 9
        and 10 date the final approach anywhere in the airframe's speed band, not at ``v_arc``."""
        p = self.cfg.params
        if self.speed_flown or p.coordination.strategy != "fast":
            return p
        a = p.airframe
        return replace(p, coordination=replace(p.coordination, fast_speed_tolerance_mps=a.v_max_mps - a.v_min_mps))

    def engage(self, why: str) -> None:
        self.phase = Phase.ENGAGED
        self.law = CoordinationLaw(self.vid, self.law_params())   # every engagement starts the law afresh
        self.last_cmd = None
        self.published = False
        self.reposition_timer.reset()
        self.fallback_sent, self.fallback_sent_t = None, -math.inf
        self.state_timer.reset()
        self.last_tick_t = None
        self.follow.reset()
        self.engaged_at = self.t_ap
        self.logs.decision(self.t_ap, "engaged", None, why)
        self.logs.engage(self.t_ap, self.vid, {"airframe": asdict(self.cfg.params.airframe),
                                               "circle": {"radius_m": self.cfg.params.circle.radius_m},
                                               "coordination": asdict(self.cfg.params.coordination)})
        self.say("engaged: " + why)
        self.ap.engaged(self.cfg.mission.alt_m)

    def disengage(self, why: str) -> None:
        self.phase = Phase.STANDBY
        mode = self._mode_name()
        self.law = None
        self.ap.disengaged(self.eng.operator_left)
        self.logs.decision(self.t_ap, "disengaged", mode, why)
        self.say("disengaged: " + why, SEVERITY_WARNING)
        # ORB_ST -1: "not engaged" (ground stations and the SITL truth stop showing a law state)
        self.ap.report_state(-1, self.t_ap or 0.0)

    # ------------------------------------------------------------------ end
    def stats(self) -> dict:
        cpu = time.process_time() - self.cpu0
        ms = (lambda v: None if v is None else round(1e3 * v, 3))
        return {"ticks": self.ticks, "stale_positions": getattr(self.ap, "stale_positions", 0),
                "latency_p50_ms": ms(_percentile(self.latencies_s, 0.5)),
                "latency_p99_ms": ms(_percentile(self.latencies_s, 0.99)),
                "tick_cpu_p50_ms": ms(_percentile(self.tick_cpu_s, 0.5)),
                "process_cpu_s": round(cpu, 3),
                "process_cpu_per_tick_ms": round(1e3 * cpu / self.ticks, 3) if self.ticks else None,
                **self.ap.stats(), "stalls": self.stalls, "positions_accepted": self.positions_accepted,
                "peer_rejections": self.bus.rejections(), "peers_sent": self.bus.sent,
                "t_engaged_s": self.engaged_at, "t_last_s": self.t_ap, "autopilot": self.ap.kind}

    def close(self) -> None:
        self.logs.decision(self.t_ap, "stats", self._mode_name(), "", **self.stats())
        self.logs.decision(self.t_ap, "stop", self._mode_name(), self.refusal or "stopped", phase=self.phase.value)
        self.ap.close()
        self.bus.close()
        self.logs.close()


