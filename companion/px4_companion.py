"""``python -m companion.px4_companion``: one UAV's companion on a PX4 fixed-wing, through MAVSDK.

    python -m companion.px4_companion --config SWARM.yaml --id N --autopilot udpin://127.0.0.1:14541
                                      [--peers URI] [--engage] [--log-dir DIR]

Temporary, until the companion loop is unified behind :mod:`companion.autopilot`: the same law
(:class:`CoordinationLaw`), peer bus (:class:`PeerBus`) and logs (:class:`CompanionLogs`) as
``orbit companion``, through :class:`companion.autopilot.px4.PX4Autopilot`. Engagement follows
:class:`companion.autopilot.base.Engagement` (OFFBOARD selected by the operator, or requested once
with ``--engage``; never re-requested once left). Each law tick is caused by a new autopilot
position (GLOBAL_POSITION_INT, its ``time_boot_ms`` is the clock); when the telemetry stops, the
setpoints stop, and PX4 leaves OFFBOARD after COM_OF_LOSS_T. Exit: 0 stopped, 1 refused, 2 bad input.
"""
from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from dataclasses import asdict

from .autopilot.base import (SEVERITY_WARNING, Action, AutopilotRefused, AutopilotState,
                             Engagement)
from .geo import enu_from_geodetic
from .law import CoordinationLaw
from .logs import CompanionLogs, own_row, peer_rows
from .params import ConfigError
from .peerbus import PeerBus, PeerBusError, make_transport
from .setpoints import bank_for_course_rate
from .types import Command, OwnState
from .vehicle import VehicleConfig, load_vehicle_config

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT = 0, 1, 2
#: setpoints streamed before OFFBOARD may be requested (PX4 wants a stream before the switch)
STREAM_BEFORE_REQUEST = 10


class PX4Companion:
    def __init__(self, cfg: VehicleConfig, autopilot_uri: str, peers_uri: str | None = None, engage: bool = False,
                 log_dir: str | None = None, connect_timeout_s: float = 90.0):
        from .autopilot.px4 import PX4Autopilot   # MAVSDK is loaded only by the PX4 path
        self.cfg, self.vid = cfg, cfg.vehicle_id
        self.logs = CompanionLogs(log_dir)
        uri = peers_uri or cfg.peers.uri
        try:
            transport = make_transport(uri)
        except PeerBusError as exc:
            raise ConfigError("--peers", str(exc), "use relay:HOST:PORT, udp-bcast:PORT or udp-mcast:GROUP:PORT") from None
        self.bus = PeerBus(self.vid, transport, cfg.peers.swarm_ids, cfg.peers.timeout_s, cfg.peers.signing_key,
                           orbit_rate_hz=cfg.peers.rate_hz, global_position_rate_hz=cfg.peers.rate_hz)
        self.t: float | None = None
        self.ap = PX4Autopilot(autopilot_uri, self.vid,
                               log=lambda ev, reason, **kw: self.logs.decision(self.t, ev, self._mode(), reason, **kw))
        self.connect_timeout_s = connect_timeout_s
        self.eng = Engagement(request_once=engage)
        self.law: CoordinationLaw | None = None
        self.last_cmd: Command | None = None
        self.last_tick_t: float | None = None
        self.last_state_report_t = -math.inf
        self.last_state_wall: float | None = None
        self.link_lost = False
        self.streamed = 0
        self.ticks = 0
        self.published = False
        self.stop_requested = False
        self.exit_code = EXIT_OK
        self.logs.decision(None, "start", None, f"px4 companion {self.vid} on {autopilot_uri}, peers {uri}",
                           engage=engage)

    def _mode(self) -> str | None:
        return None if self.last_cmd is None else self.last_cmd.mode.name

    def say(self, text: str, severity: int = 6) -> None:
        self.ap.status_text(f"ORB{self.vid}: {text}", severity)

    # ------------------------------------------------------------------ run
    def run(self, max_wall_s: float | None = None) -> int:
        try:
            try:
                info = self.ap.connect(self.connect_timeout_s)
            except AutopilotRefused as exc:
                self.exit_code = EXIT_FAIL
                self.logs.decision(None, "refused", None, str(exc))
                sys.stderr.write(f"px4 companion {self.vid}: refused: {exc}\n")
                return self.exit_code
            self.logs.decision(None, "ready", None, f"{info.firmware}: {info.fallback}",
                               roll_limit_deg=round(math.degrees(info.roll_limit_rad), 1),
                               airspeed_trim_mps=info.airspeed_trim_mps, speed_commandable=info.speed_commandable,
                               lateral_accel_mirrored=self.ap.mirrored, params=info.params)
            self.say(f"ready ({info.firmware}); fallback: COM_OF_LOSS_T {info.setpoint_timeout_s:g} s")
            obl = int(info.params.get("COM_OBL_RC_ACT", -1))
            if obl in (0, 1, 2):
                # measured on 1.15.4 SIH: a killed companion left the plane in POSCTL (straight on, no RC)
                why = (f"COM_OBL_RC_ACT={obl}: after offboard loss PX4 goes to a manual-class mode (without RC "
                       "the plane flies straight on); set 5 (Hold: loiter) or 3 (Return)")
                self.logs.decision(None, "warning", None, why)
                self.say("warning: " + why[:40], SEVERITY_WARNING)
            end = None if max_wall_s is None else time.monotonic() + max_wall_s
            while not self.stop_requested and (end is None or time.monotonic() < end):
                st = self.ap.next_state(0.1)
                if st is None:
                    self._silence()
                    continue
                try:
                    self.step(st)
                except Exception as exc:  # noqa: BLE001 - one bad tick never stops the companion
                    self.logs.decision(self.t, "internal_error", self._mode(), repr(exc))
        finally:
            self.close()
        return self.exit_code

    def _silence(self) -> None:
        if self.last_state_wall is None or self.link_lost:
            return
        if time.monotonic() - self.last_state_wall > self.cfg.guidance.link_timeout_s:
            self.link_lost = True
            self.logs.decision(self.t, "link_lost", self._mode(),
                               "no autopilot position: not commanding (PX4 leaves OFFBOARD after COM_OF_LOSS_T)")

    def step(self, st: AutopilotState) -> None:
        self.t = st.t_s
        self.last_state_wall = time.monotonic()
        if self.link_lost:
            self.link_lost = False
            self.logs.decision(st.t_s, "link_restored", self._mode(), f"autopilot in {st.mode}")
        if self.last_tick_t is not None and 0 <= st.t_s - self.last_tick_t < 0.9 / self.cfg.guidance.rate_hz:
            return
        self.last_tick_t = st.t_s
        action = self.eng.update(st, ready=self.streamed >= STREAM_BEFORE_REQUEST)
        if action is Action.ENGAGE:
            self.engage(st)
        elif action is Action.DISENGAGE:
            self.disengage(st)
        elif action is Action.REQUEST:
            self.logs.decision(st.t_s, "engage_requested", None, self.eng.reason)
            if not self.ap.request_guided():
                self.say("OFFBOARD refused", SEVERITY_WARNING)
        if self.law is not None:
            self.tick(st)
        elif not self.eng.operator_left and not self.ap.quiet:
            self.ap.standby(st, self.cfg.mission.alt_m)
            self.streamed += 1

    def engage(self, st: AutopilotState) -> None:
        self.law = CoordinationLaw(self.vid, self.cfg.params)
        self.last_cmd, self.published = None, False
        self.logs.decision(st.t_s, "engaged", None, self.eng.reason)
        self.logs.engage(st.t_s, self.vid, {"airframe": asdict(self.cfg.params.airframe),
                                            "circle": {"radius_m": self.cfg.params.circle.radius_m},
                                            "coordination": asdict(self.cfg.params.coordination)})
        self.say("engaged: " + self.eng.reason)

    def disengage(self, st: AutopilotState) -> None:
        mode = self._mode()
        self.law = None
        if self.eng.operator_left:
            self.ap.stop_commanding("left OFFBOARD: setpoint stream stopped, OFFBOARD never re-requested")
        self.logs.decision(st.t_s, "disengaged", mode, self.eng.reason)
        self.say("disengaged: " + self.eng.reason, SEVERITY_WARNING)
        self.ap.report_state(-1, st.t_s)

    def tick(self, st: AutopilotState) -> None:
        t = st.t_s
        x, y, _ = enu_from_geodetic(st.lat_deg, st.lon_deg, 0.0, self.cfg.origin)
        course, vg = st.course_rad, st.ground_speed_mps
        own = OwnState(x, y, course, vg)
        self.bus.poll(t)
        for ev in self.bus.drain_events():
            self.logs.decision(t, ev.kind, self._mode(), ev.detail, peer=ev.uav_id)
        peers = self.bus.peers(t)
        cmd = self.law.update(own, peers, t)
        self.ap.command(st, cmd.v_mps, cmd.omega_radps, self.cfg.mission.alt_m)
        changed = self.last_cmd is None or cmd.mode is not self.last_cmd.mode
        if cmd.transitioned or changed:
            self.logs.decision(t, "transition", cmd.mode.name, cmd.reason, own=own_row(own), peers=peer_rows(peers),
                               cmd=[cmd.v_mps, cmd.omega_radps])
            if changed:
                self.say(f"{cmd.mode.name}: {cmd.reason}")
        if changed or t - self.last_state_report_t >= 1.0:
            self.ap.report_state(int(cmd.mode), t)
            self.last_state_report_t = t
        self.last_cmd = cmd
        if math.isfinite(cmd.anchor_x_m) and math.isfinite(cmd.anchor_y_m):
            try:
                hdg = None if st.heading_rad is None else (90.0 - math.degrees(st.heading_rad)) % 360.0
                self.bus.publish(time_s=t, x_m=x, y_m=y, theta_rad=course, mode=cmd.mode, anchor_x_m=cmd.anchor_x_m,
                                 anchor_y_m=cmd.anchor_y_m, slot_rad=cmd.slot_rad, v_mps=min(vg, 200.0),
                                 lat_deg=st.lat_deg, lon_deg=st.lon_deg, alt_msl_m=st.alt_msl_m,
                                 relative_alt_m=st.rel_alt_m, vn_mps=st.vn_mps, ve_mps=st.ve_mps, vd_mps=st.vd_mps,
                                 heading_deg=hdg, force=not self.published)
                self.published = True
            except PeerBusError as exc:
                self.logs.decision(t, "publish_failed", cmd.mode.name, str(exc))
        # the bank a coordinated turn at omega needs (logged only: PX4 chooses its own bank)
        self.logs.tick(t, own, peers, cmd, bank_for_course_rate(vg, cmd.omega_radps))
        self.ticks += 1

    def close(self) -> None:
        self.logs.decision(self.t, "stats", self._mode(), "", ticks=self.ticks, setpoints_sent=self.ap.setpoints_sent,
                           send_errors=self.ap.send_errors, stall_stops=self.ap.stall_stops,
                           peer_rejections=self.bus.rejections(), peers_sent=self.bus.sent)
        self.logs.decision(self.t, "stop", self._mode(), "stopped")
        self.ap.close()
        self.bus.close()
        self.logs.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m companion.px4_companion", description=__doc__.splitlines()[0])
    p.add_argument("--config", required=True, help="vehicle YAML, or a swarm YAML with --id")
    p.add_argument("--id", type=int, default=None, help="vehicle id (= PX4 MAV_SYS_ID) in a swarm file")
    p.add_argument("--autopilot", default=None, help="MAVSDK connection, e.g. udpin://127.0.0.1:14541")
    p.add_argument("--peers", default=None, help="peer bus URI (default: peers.uri of the config)")
    p.add_argument("--engage", action="store_true", help="ask PX4 for OFFBOARD once, when airborne and streaming")
    p.add_argument("--log-dir", default=None, help="decisions.jsonl and inputs.jsonl here (default logs/uav<ID>)")
    p.add_argument("--connect-timeout-s", type=float, default=90.0, help="wall s to find the autopilot (default 90)")
    args = p.parse_args(argv)
    try:
        cfg = load_vehicle_config(args.config, args.id)
        uri = args.autopilot or cfg.autopilot_uri
        if not uri:
            raise ConfigError("--autopilot", "no autopilot connection given", "add --autopilot udpin://127.0.0.1:14541")
        comp = PX4Companion(cfg, uri, args.peers, args.engage,
                            args.log_dir if args.log_dir is not None else f"logs/uav{cfg.vehicle_id}",
                            args.connect_timeout_s)
    except ConfigError as exc:
        sys.stderr.write(f"px4 companion: error: {exc}\n")
        return EXIT_BAD_INPUT

    def _stop(signum, frame):  # noqa: ARG001
        comp.stop_requested = True

    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, _stop)
    return comp.run()


if __name__ == "__main__":
    sys.exit(main())
