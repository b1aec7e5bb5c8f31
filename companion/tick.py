"""The guidance tick of the companion's loop: one law update per new autopilot position while
engaged, the command to the autopilot, the fallback loiter kept on the law's circle, the peer
publication and the logs (a mixin of :class:`companion.loop.Companion`)."""
from __future__ import annotations

import math
import time

from .autopilot.base import SEVERITY_WARNING, AutopilotState
from .geo import enu_from_geodetic, geodetic_from_enu
from .logs import own_row, peer_rows
from .peers import PeerBusError
from .law.types import OwnState

#: the fallback circle is re-sent once its centre moved this fraction of R_l (at most once a second)
REPOSITION_MOVE_FRACTION = 0.1


class TickMixin:
    # ------------------------------------------------------------------ tick
    def _maybe_tick(self, st: AutopilotState) -> None:
        t = st.t_s
        if not self.ap.tick_ready():
            return   # the autopilot clock's rate is not known yet (0.5 s of telemetry): no staleness check, no tick
        if self.last_tick_t is not None and t - self.last_tick_t < 0.9 / self.cfg.guidance.rate_hz:
            return
        lapse = self.ap.override_lapse_s
        if lapse is not None and self.last_tick_t is not None and t - self.last_tick_t > lapse:
            # No setpoint for longer than the autopilot holds its override (a cut too short for the
            # wall-clock watchdog, e.g. in SITL faster than real time): its fallback flew the aircraft.
            self.logs.decision(t, "telemetry_gap", self._mode_name(),
                               f"{t - self.last_tick_t:.1f} s without a tick (> {lapse:g} s override): "
                               "re-joining through the join protocol")
            self.say("telemetry gap: re-joining", SEVERITY_WARNING)
            self.engage("telemetry gap: re-joining")
        self.last_tick_t = t
        self.tick(st)

    def _late(self, st: AutopilotState) -> bool:
        """Stalled since this telemetry was received (a stop in the middle of a batch or of a tick):
        its setpoint is not sent, and the rest of the batch is dropped as stale too."""
        late = self.clock() - st.wall_s
        if late <= self.cfg.guidance.link_timeout_s:
            return False
        self.drop_batch = True
        self._stalled(f"companion stalled {late:.2f} s after receiving the telemetry of this tick (> "
                      f"{self.cfg.guidance.link_timeout_s:g} s): its setpoint not sent, the rest of the batch dropped")
        return True

    def tick(self, st: AutopilotState) -> None:
        if self._late(st):
            return
        c0 = time.process_time()
        t = st.t_s
        x, y, _ = enu_from_geodetic(st.lat_deg, st.lon_deg, 0.0, self.cfg.origin)
        course, vg = st.course_rad, st.ground_speed_mps
        own = OwnState(x, y, course, vg)
        self.bus.poll(t)
        for ev in self.bus.drain_events():
            self.logs.decision(t, ev.kind, self._mode_name(), ev.detail, peer=ev.uav_id)
        peers = self.bus.peers(t)
        cmd = self.law.update(own, peers, t)
        if self._late(st):       # checked again just before the command goes out: a stop inside the tick
            return
        phi = self.ap.command(st, cmd.v_mps, cmd.omega_radps, self.cfg.mission.alt_m)
        self.latencies_s.append(self.clock() - st.wall_s)
        self._watch_follow(t, course, cmd, st.mode)
        changed = self.last_cmd is None or cmd.mode is not self.last_cmd.mode
        if cmd.transitioned or changed:
            self.logs.decision(t, "transition", cmd.mode.name, cmd.reason, own=own_row(own), peers=peer_rows(peers),
                               cmd=[cmd.v_mps, cmd.omega_radps])
            if changed:
                self.say(f"{cmd.mode.name}: {cmd.reason}")
        if changed or self.state_timer.due(t):
            self.ap.report_state(int(cmd.mode), t)
        self.last_cmd = cmd
        if self.ap.fallback_lookahead_s is not None:
            self._fallback(own, t)
        if math.isfinite(cmd.anchor_x_m) and math.isfinite(cmd.anchor_y_m):
            hdg = st.heading_deg
            if hdg is None and st.heading_rad is not None:
                hdg = (90.0 - math.degrees(st.heading_rad)) % 360.0
            try:
                self.bus.publish(time_s=t, x_m=x, y_m=y, theta_rad=course, mode=cmd.mode, anchor_x_m=cmd.anchor_x_m,
                                 anchor_y_m=cmd.anchor_y_m, slot_rad=cmd.slot_rad, v_mps=min(vg, 200.0),
                                 lat_deg=st.lat_deg, lon_deg=st.lon_deg, alt_msl_m=st.alt_msl_m,
                                 relative_alt_m=st.rel_alt_m, vn_mps=st.vn_mps, ve_mps=st.ve_mps, vd_mps=st.vd_mps,
                                 heading_deg=hdg, force=not self.published)
                self.published = True
            except PeerBusError as exc:
                self.logs.decision(t, "publish_failed", cmd.mode.name, str(exc))
        self.logs.tick(t, own, peers, cmd, phi)
        self.ticks += 1
        self.tick_cpu_s.append(time.process_time() - c0)
        if len(self.latencies_s) > 200_000:
            del self.latencies_s[:100_000], self.tick_cpu_s[:100_000]

    def _watch_follow(self, t: float, course: float, cmd, ap_mode: str) -> None:
        """Alert the log and the ground station when the aircraft stops following the commanded turn
        (:class:`companion.follow.FollowWatch`); what is commanded does not change."""
        verdict = self.follow.update(t, course, cmd.omega_radps)
        if verdict is None:
            return
        kind, turned, commanded = verdict
        w = self.follow.window_s
        if kind == "not_following":
            why = (f"aircraft turned {math.degrees(turned):+.0f} deg in {w:g} s where {math.degrees(commanded):+.0f} deg "
                   f"were commanded (autopilot mode {ap_mode}): it is not following; check its mode, height "
                   "and roll limit, take over if needed")
            self.logs.decision(t, "not_following", cmd.mode.name, why)
            self.say(f"not following: turned {math.degrees(turned):+.0f} of {math.degrees(commanded):+.0f} deg",
                     SEVERITY_WARNING)
        else:
            self.logs.decision(t, "following", cmd.mode.name, f"following again: turned {math.degrees(turned):+.0f} "
                               f"deg in {w:g} s for {math.degrees(commanded):+.0f} deg commanded")

    def _fallback(self, own: OwnState, t: float) -> None:
        """Keep the autopilot's own fallback loiter (centre, radius, direction) on the circle the law
        is flying (:meth:`CoordinationLaw.fallback_loiter`), so when the override lapses the aircraft
        goes on along its planned path instead of turning onto a stale point. Sent when the circle
        changes or its centre moved ``REPOSITION_MOVE_FRACTION * R_l`` (at most once a second), and
        refreshed every ``guidance.reposition_period_s``."""
        fb = self.law.fallback_loiter(own, self.ap.fallback_lookahead_s)
        if not all(math.isfinite(v) for v in fb[:3]):
            return    # never send a non-finite command: the real ArduPlane SITL aborts on NaN arguments
        last = self.fallback_sent
        if last is not None and t - self.fallback_sent_t < 1.0:
            return
        moved = (last is None or last[2:] != fb[2:]
                 or math.hypot(fb[0] - last[0], fb[1] - last[1]) > REPOSITION_MOVE_FRACTION * self.cfg.params.r_l_m)
        if not moved and not self.reposition_timer.due(t):
            return
        if moved:
            self.reposition_timer.reset()
            self.reposition_timer.due(t)
        self.fallback_sent, self.fallback_sent_t = fb, t
        cx, cy, r, ccw = fb
        lat, lon, _ = geodetic_from_enu(cx, cy, 0.0, self.cfg.origin)
        self.ap.set_fallback_loiter(lat, lon, r, ccw, self.cfg.mission.alt_m)

