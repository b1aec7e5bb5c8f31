"""``orbit preflight``: read what the mission depends on and print pass / warn / fail, with the fix.

    orbit preflight --autopilot URI --config VEHICLE.yaml [--wind-mps W] [--listen-s S]
    orbit preflight --swarm SWARM.yaml [--wind-mps W] [--listen-s S]

Each item has a NAME that the checklists in ``tools/checklists/`` point to. Exit status: 0 when no
item fails (warnings allowed), 1 when any fails, 2 for bad input. Nothing is ever commanded: the
preflight only reads (heartbeats, parameters, telemetry) and listens to the peer bus.

Against a real ArduPlane: point ``--autopilot`` at the telemetry the companion uses (e.g.
``/dev/ttyAMA0,921600`` on the companion itself, or ``udpin:0.0.0.0:14550`` behind MAVProxy /
mavlink-router), with the vehicle's own config; run it before each sortie.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from ..law.params import ConfigError, loop_resonance
from .envelope import envelope
from .preflight_common import FAIL, PASS, WARN, fallback_loiter_item, limit_items  # noqa: F401 - the verdicts
from .preflight_px4 import PX4_PARAMS, check_px4, px4_param_value

#: less wind margin than this (m/s) is a warning: a gust or a wind estimate error breaks the envelope
ENVELOPE_MIN_MARGIN_MPS = 1.0

#: the system-id parameter: MAV_SYSID from ArduPilot 4.7 on, SYSID_THISMAV before, MAV_SYS_ID on PX4
SYSID_PARAMS = ("MAV_SYSID", "SYSID_THISMAV", "MAV_SYS_ID")
PARAMS = ("ROLL_LIMIT_DEG", "AIRSPEED_MIN", "AIRSPEED_MAX", "AIRSPEED_CRUISE", "WP_LOITER_RAD",
          "THR_FAILSAFE", "FS_SHORT_ACTN", "FS_LONG_ACTN", "FS_SHORT_TIMEOUT", "FS_LONG_TIMEOUT", "FS_GCS_ENABL",
          "FENCE_ENABLE", "FENCE_TYPE", "FENCE_ACTION", "FENCE_RADIUS", "FENCE_ALT_MAX")


@dataclass
class Item:
    name: str
    status: str
    reason: str
    fix: str = ""


@dataclass
class Readout:
    """What was read from one autopilot."""

    vehicle_id: int
    heartbeat: object | None = None
    #: the autopilot sysid actually answering on this link (another than vehicle_id: a misconfiguration)
    found_sysid: int | None = None
    params: dict[str, float] = field(default_factory=dict)
    gps: object | None = None
    sys_status: object | None = None
    home: object | None = None
    position: object | None = None
    system_time: object | None = None
    boot_ms: list[tuple[float, int]] = field(default_factory=list)   # (wall s, time_boot_ms)
    signed_frames: int = 0
    frames: int = 0

    @property
    def px4(self) -> bool:
        """The autopilot is PX4 (its parameters, failsafes and modes differ: :mod:`.preflight_px4`)."""
        return self.heartbeat is not None and self.heartbeat.autopilot == 12   # MAV_AUTOPILOT_PX4


def sysid_param(params: dict[str, float]) -> tuple[str, float] | None:
    """(name, value) of the autopilot's system-id parameter, whichever name its firmware uses."""
    for name in SYSID_PARAMS:
        if name in params:
            return name, params[name]
    return None


def read_autopilot(uri: str, vehicle_id: int, timeout_s: float = 8.0) -> Readout:
    """Connect, lock onto the autopilot's heartbeat, read the parameters and telemetry we check."""
    from ..autopilot.link import AutopilotLink, is_autopilot_heartbeat, mavlink

    r = Readout(vehicle_id)
    link = AutopilotLink(uri, own_sysid=vehicle_id, target_sysid=vehicle_id, observe_all=True)   # sees every sysid
    try:
        t0 = time.monotonic()
        next_hb = next_req = 0.0
        asked: dict[str, float] = {}
        others: set[int] = set()
        target = vehicle_id
        while time.monotonic() - t0 < timeout_s:
            now = time.monotonic()
            if now >= next_hb:
                link.heartbeat()
                next_hb = now + 1.0
            if r.heartbeat is not None and now >= next_req:
                for msg_id in (mavlink.MAVLINK_MSG_ID_GPS_RAW_INT, mavlink.MAVLINK_MSG_ID_SYS_STATUS,
                               mavlink.MAVLINK_MSG_ID_HOME_POSITION, mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
                               mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT):
                    link.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, msg_id)
                params = PX4_PARAMS if r.px4 else PARAMS
                wanted = params if sysid_param(r.params) is not None else params + SYSID_PARAMS
                for name in wanted:
                    if name not in r.params and now - asked.get(name, -9.0) > 1.0:
                        link.param_request_read(name)
                        asked[name] = now
                next_req = now + 1.0
            link.wait(0.05)
            if r.heartbeat is None and others and now - t0 > 2.0:
                target = min(others)             # another autopilot answers here: read it, report it
                link.target_sysid = target
            for m in link.recv_all():
                if m.get_type() == "HEARTBEAT" and m.get_srcSystem() != vehicle_id \
                        and is_autopilot_heartbeat(m, m.get_srcSystem()):
                    others.add(m.get_srcSystem())
                if m.get_srcSystem() != target or m.get_srcComponent() != 1:
                    continue
                r.frames += 1
                try:
                    if m.get_msgbuf()[0] == 0xFD and m.get_msgbuf()[2] & 0x01:
                        r.signed_frames += 1
                except Exception:  # noqa: BLE001
                    pass
                t = m.get_type()
                if t == "HEARTBEAT":
                    if is_autopilot_heartbeat(m, target):
                        r.heartbeat = m
                        r.found_sysid = target
                elif t == "PARAM_VALUE":
                    name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id.decode().rstrip("\x00")
                    value = px4_param_value(m) if r.px4 else m.param_value
                    if math.isfinite(value):
                        r.params[name] = float(value)
                elif t == "GPS_RAW_INT":
                    r.gps = m
                elif t == "SYS_STATUS":
                    r.sys_status = m
                elif t == "HOME_POSITION":
                    r.home = m
                elif t == "SYSTEM_TIME":
                    r.system_time = m
                    r.boot_ms.append((time.monotonic(), int(m.time_boot_ms)))
                elif t == "GLOBAL_POSITION_INT":
                    r.position = m
                    r.boot_ms.append((time.monotonic(), int(m.time_boot_ms)))
            done = (r.heartbeat is not None and all(n in r.params for n in (PX4_PARAMS if r.px4 else PARAMS))
                    and sysid_param(r.params) is not None and r.gps and r.sys_status
                    and r.home and r.position and len(r.boot_ms) >= 2 and r.boot_ms[-1][0] - r.boot_ms[0][0] > 1.5)
            if done:
                break
    finally:
        link.close()
    return r


def check_vehicle(cfg, r: Readout, wind_mps: float = 0.0) -> list[Item]:
    """Every per-aircraft item, from one readout and the vehicle's config."""
    from ..geo import enu_from_geodetic
    from ..autopilot.link import mavlink

    items: list[Item] = []
    add = lambda *a: items.append(Item(*a))  # noqa: E731
    a = cfg.params.airframe
    hb = r.heartbeat
    if hb is None:
        add("AUTOPILOT_TYPE", FAIL, f"no autopilot heartbeat on this link",
            "check the link URI, baud rate and the autopilot's MAV_SYSID (SYSID_THISMAV before 4.7)")
        return items
    if r.found_sysid != cfg.vehicle_id:
        add("SYSID_UNIQUE", FAIL, f"the autopilot on this link is sysid {r.found_sysid}, not vehicle.id {cfg.vehicle_id}",
            f"set MAV_SYSID (SYSID_THISMAV before 4.7, MAV_SYS_ID on PX4) {cfg.vehicle_id} on it (and reboot), or "
            "fix the config's id")
    if r.px4:
        items.extend(check_px4(cfg, r, Item))
        common_items(cfg, r, wind_mps, r.params.get("FW_R_LIM"), add, speed_flown=False)
        return items
    if hb.type != mavlink.MAV_TYPE_FIXED_WING or hb.autopilot != mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        add("AUTOPILOT_TYPE", FAIL, f"MAV_TYPE {hb.type}, autopilot {hb.autopilot}: not an ArduPilot fixed wing",
            "fly ArduPlane on a fixed-wing airframe")
    else:
        add("AUTOPILOT_TYPE", PASS, "ArduPilot fixed wing")
    p = r.params
    missing = [n for n in PARAMS if n not in p]
    sysid = sysid_param(p)
    if sysid is None:
        missing.append(" or ".join(SYSID_PARAMS))
    if missing:
        add("PARAMS", FAIL, "parameters not read: " + ", ".join(missing), "check the link; retry")
    if sysid is not None and int(sysid[1]) != cfg.vehicle_id and r.found_sysid == cfg.vehicle_id:
        add("SYSID_UNIQUE", FAIL, f"{sysid[0]} {int(sysid[1])} != vehicle.id {cfg.vehicle_id}",
            f"set {sysid[0]} to the companion config's vehicle.id")
    elif sysid is not None and int(sysid[1]) == cfg.vehicle_id == r.found_sysid:
        add("SYSID_UNIQUE", PASS, f"{sysid[0]} {int(sysid[1])} = vehicle.id, and it answers under that id")
    limit_items(add, p, a, cfg.required_bank_deg(), "ROLL_LIMIT_DEG", "AIRSPEED_MIN", "AIRSPEED_MAX")
    fallback_loiter_item(add, "WP_LOITER_RAD", p, "WP_LOITER_RAD", "ROLL_LIMIT_DEG", a, cfg.params.r_l_m,
                         "on a lost companion", "about its last reposition point")
    if "THR_FAILSAFE" in p and "FS_LONG_ACTN" in p:
        ok = p["THR_FAILSAFE"] != 0 and p["FS_LONG_ACTN"] != 0
        add("FAILSAFE_LINK", PASS if ok else FAIL,
            f"THR_FAILSAFE {p['THR_FAILSAFE']:g}, FS_SHORT_ACTN {p.get('FS_SHORT_ACTN', float('nan')):g}, "
            f"FS_LONG_ACTN {p['FS_LONG_ACTN']:g}",
            "" if ok else "enable THR_FAILSAFE and set FS_LONG_ACTN to RTL (1)")
    if "FS_GCS_ENABL" in p:
        ok = p["FS_GCS_ENABL"] != 0
        add("FAILSAFE_GCS", PASS if ok else WARN, f"FS_GCS_ENABL {p['FS_GCS_ENABL']:g}",
            "" if ok else "set FS_GCS_ENABL 1 if the GCS link is your safety link")
    # fence: the circle and every loiter inside it
    if "FENCE_ENABLE" in p:
        home = r.home
        reach = cfg.params.circle.radius_m + cfg.params.safety_distance_m + 2 * cfg.params.r_l_m
        if p["FENCE_ENABLE"] == 0 or not (int(p.get("FENCE_TYPE", 0)) & 2):
            add("FENCE", FAIL, f"FENCE_ENABLE {p['FENCE_ENABLE']:g}, FENCE_TYPE {p.get('FENCE_TYPE', 0):g}: no circle fence",
                "set FENCE_ENABLE 1 and FENCE_TYPE with the circle bit (2)")
        elif home is None:
            add("FENCE", WARN, "home position unknown: fence radius not checked", "wait for a GPS fix and home")
        else:
            e, n, _ = enu_from_geodetic(home.latitude / 1e7, home.longitude / 1e7, home.altitude / 1e3, cfg.origin)
            need = math.hypot(e, n) + reach
            if r.position is not None:
                pe, pn, _ = enu_from_geodetic(r.position.lat / 1e7, r.position.lon / 1e7, 0.0, cfg.origin)
                # the aircraft's own initial loiter and corridor must be inside too
                need = max(need, math.hypot(pe - e, pn - n) + 2 * cfg.params.r_l_m)
            ok = p["FENCE_RADIUS"] >= need
            add("FENCE", PASS if ok else FAIL,
                f"FENCE_RADIUS {p['FENCE_RADIUS']:g} m vs {need:.0f} m needed (circle, loiters and this aircraft about home)",
                "" if ok else f"set FENCE_RADIUS >= {math.ceil(need)} or move home/the circle")
    # altitude plan
    if "FENCE_ALT_MAX" in p:
        alt = cfg.mission.alt_m
        ok = alt + 10.0 <= p["FENCE_ALT_MAX"] or p["FENCE_ENABLE"] == 0
        add("ALTITUDE_PLAN", PASS if (ok and alt >= 30.0) else (WARN if ok else FAIL),
            f"mission altitude {alt:g} m, FENCE_ALT_MAX {p['FENCE_ALT_MAX']:g} m"
            + (" (below 30 m: check terrain)" if alt < 30.0 else ""),
            "" if ok else "keep the mission altitude at least 10 m under FENCE_ALT_MAX")
    common_items(cfg, r, wind_mps, p.get("ROLL_LIMIT_DEG"), add, speed_flown=True)
    return items


def common_items(cfg, r: Readout, wind_mps: float, roll_limit_deg: float | None, add, speed_flown: bool) -> None:
    """The items every autopilot shares: GPS, battery, clock, signing, the wind envelope for its roll
    limit (ROLL_LIMIT_DEG / FW_R_LIM), and the circle against a loop in step with its traffic at a fixed
    speed (``speed_flown``: the autopilot flies the commanded speed, as ArduPlane GUIDED; PX4 OFFBOARD
    flies its trim)."""
    g = r.gps
    if g is None:
        add("GPS", FAIL, "no GPS_RAW_INT", "check the GPS")
    else:
        sats = g.satellites_visible
        st = PASS if (g.fix_type >= 3 and sats >= 8) else (WARN if g.fix_type >= 3 else FAIL)
        add("GPS", st, f"fix type {g.fix_type}, {sats} satellites", "" if st == PASS else "wait for a 3D fix with 8+ satellites")
    s = r.sys_status
    if s is None:
        add("BATTERY", FAIL, "no SYS_STATUS", "check the power module")
    else:
        rem, volt = s.battery_remaining, s.voltage_battery / 1000.0
        st = PASS if rem >= 80 else (WARN if rem >= 50 or rem < 0 else FAIL)
        add("BATTERY", st, f"{volt:.2f} V, {rem}% remaining" if rem >= 0 else f"{volt:.2f} V (remaining unknown)",
            "" if st == PASS else "fly on a full battery")
    # clock: time_boot_ms must advance; the host's UTC against the autopilot's
    if len(r.boot_ms) >= 2 and r.boot_ms[-1][0] > r.boot_ms[0][0]:
        (w0, b0), (w1, b1) = r.boot_ms[0], r.boot_ms[-1]
        rate = (b1 - b0) / 1000.0 / (w1 - w0)
        if rate <= 0.0:
            add("CLOCK", FAIL, "the autopilot's time_boot_ms does not advance", "check the autopilot")
        elif abs(rate - 1.0) > 0.2:
            add("CLOCK", WARN, f"autopilot time runs at {rate:.1f}x the companion's (a SITL with speedup?)",
                "in flight it must be 1.0x: the law runs on the autopilot's clock")
        else:
            add("CLOCK", PASS, f"autopilot time advances at {rate:.2f}x the companion's")
        if r.system_time is not None and r.system_time.time_unix_usec > 0:
            skew = r.system_time.time_unix_usec / 1e6 - time.time()
            if abs(skew) > 2.0:
                add("CLOCK_UTC", WARN, f"companion UTC and autopilot UTC differ by {skew:+.1f} s",
                    "sync the companion's clock (GPS/NTP): signing timestamps and log correlation need it")
    else:
        add("CLOCK", FAIL, "no time_boot_ms read", "check the telemetry rates")
    if r.frames:
        add("SIGNING", PASS if r.signed_frames == r.frames else WARN,
            f"{r.signed_frames}/{r.frames} autopilot frames signed",
            "" if r.signed_frames == r.frames else "provision MAVLink 2 signing (SETUP_SIGNING) on the autopilot")
    p = cfg.params
    fixed = not speed_flown or p.coordination.strategy == "paper"
    k = loop_resonance(p, speed_flown=speed_flown)
    ratio = f"R_o / R_l = {p.circle.radius_m:g} / {p.r_l_m:.0f} m = {p.circle.radius_m / p.r_l_m:.2f}"
    add("LOOP_RESONANCE", PASS if k is None else WARN,
        ratio + (f", within 5 % of {k}: at a fixed speed a loop at the Decision Point lasts 1/{k} of the circle's "
                 "period, and a UAV refused there can meet the same traffic at every return" if k is not None else
                 ("" if fixed else " (fast, its speed flown: rule 3 times its loops)")),
        "" if k is None else f"set mission.radius_m at least 5 % from 1-4 R_l, e.g. {(k + 0.5) * p.r_l_m:.0f} m")
    if roll_limit_deg is not None:
        e = envelope(cfg.params, wind_mps, roll_limit_deg)
        margin = e["max_wind_mps"] - wind_mps
        status = FAIL if not e["go"] else (WARN if margin < ENVELOPE_MIN_MARGIN_MPS else PASS)
        add("ENVELOPE", status,
            f"wind {wind_mps:g} m/s vs a maximum of {e['max_wind_mps']:.1f} m/s for these bounds "
            f"(margin {margin:.1f} m/s)",
            "" if status == PASS else "see 'orbit envelope'; raise coordination.design_wind_mps (or lower "
            "coordination.nominal_turn_fraction) or do not fly")


def check_swarm(readouts: list[Readout], configs: list) -> list[Item]:
    sysids = [r.found_sysid for r in readouts if r.found_sysid is not None]
    dup = sorted({s for s in sysids if sysids.count(s) > 1})
    if dup:
        return [Item("SYSID_UNIQUE", FAIL, f"duplicate system id {dup} across the swarm",
                     "give each autopilot its own MAV_SYSID (SYSID_THISMAV before 4.7) = its vehicle.id")]
    if len(sysids) < len(readouts):
        return [Item("SYSID_UNIQUE", FAIL, "no autopilot heard on some links", "check the links")]
    return [Item("SYSID_UNIQUE", PASS, f"{len(sysids)} unique system ids: {sorted(sysids)}")]


def listen_peers(cfg, expect: list[int], listen_s: float) -> Item:
    """Join the peer bus as an observer and report which vehicles are heard."""
    from ..peers import PeerBus, make_transport

    if listen_s <= 0 or not expect:
        return Item("PEERS_HEARD", WARN, "peer bus not checked", "run with --listen-s 5 while the companions run")
    bus = PeerBus(255, make_transport(cfg.peers.uri), swarm_ids=expect, timeout_s=max(listen_s, 1.5),
                  signing_key=cfg.peers.signing_key)
    heard: set[int] = set()
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < listen_s:
            now = time.monotonic()
            bus.poll(now)
            heard |= {p.uav_id for p in bus.peers(now)}
            if heard >= set(expect):
                break
            time.sleep(0.05)
    finally:
        bus.close()
    missing = sorted(set(expect) - heard)
    if missing:
        return Item("PEERS_HEARD", FAIL, f"not heard on {cfg.peers.uri} in {listen_s:g} s: {missing}",
                    "start those companions; check the peer radios, the bus URI and the swarm key")
    return Item("PEERS_HEARD", PASS, f"all {len(expect)} vehicles heard on {cfg.peers.uri}")


def print_items(title: str, items: list[Item]) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    t = Table(title=escape(title), title_justify="left")
    for col in ("check", "result", "reason", "fix"):
        t.add_column(col, overflow="fold")
    colour = {PASS: "green", WARN: "yellow", FAIL: "red"}
    for it in items:
        # escape: a reason like "[v_min, v_max] = [15, 22]" is text, not rich markup
        t.add_row(escape(it.name), f"[{colour[it.status]}]{it.status}[/]", escape(it.reason), escape(it.fix))
    Console(width=160).print(t)


def add_arguments(p) -> None:
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--swarm", help="swarm YAML: check every vehicle it lists")
    g.add_argument("--config", help="one vehicle's config YAML (with --autopilot)")
    p.add_argument("--autopilot", help="MAVLink URI of that vehicle's autopilot (default: the config's)")
    from ..argcheck import real
    p.add_argument("--wind-mps", type=real(0, 60, example="5"), default=0.0,
                   help="wind to check the envelope against, m/s (default 0)")
    p.add_argument("--listen-s", type=real(0, 600, example="5"), default=5.0,
                   help="seconds to listen to the peer bus (0: skip)")
    p.add_argument("--timeout-s", type=real(0, 600, lo_open=True, example="8"), default=8.0,
                   help="seconds to read each autopilot")


def run(args) -> int:
    from ..vehicle import load_vehicle_config, swarm_ids_of

    if args.swarm:
        ids = swarm_ids_of(args.swarm)
        if not ids:
            raise ConfigError("vehicles", "lists no vehicle", "list each vehicle as {id, autopilot}")
        configs = [load_vehicle_config(args.swarm, i) for i in ids]
    else:
        cfg = load_vehicle_config(args.config, id_flag="--swarm")
        configs = [cfg]
        ids = list(cfg.peers.swarm_ids) or [cfg.vehicle_id]
    failed = False
    readouts = []
    for cfg in configs:
        uri = args.autopilot if (args.autopilot and not args.swarm) else cfg.autopilot_uri
        if not uri:
            raise ConfigError(f"vehicle {cfg.vehicle_id}.autopilot", "no autopilot URI", "give --autopilot URI")
        r = read_autopilot(uri, cfg.vehicle_id, args.timeout_s)
        readouts.append(r)
        items = check_vehicle(cfg, r, args.wind_mps)
        print_items(f"vehicle {cfg.vehicle_id} at {uri}", items)
        failed |= any(i.status == FAIL for i in items)
    swarm_items = check_swarm(readouts, configs) if len(readouts) > 1 else []
    swarm_items.append(listen_peers(configs[0], [i for i in ids], args.listen_s))
    print_items("swarm" if args.swarm else "peers", swarm_items)
    failed |= any(i.status == FAIL for i in swarm_items)
    if failed:
        print("PREFLIGHT FAILED: fix every FAIL above, then run it again.")
        return 1
    print("PREFLIGHT PASSED" + (" with warnings: read each WARN aloud" if any(
        i.status == WARN for i in swarm_items) else "") + ". Next: engage per tools/checklists/field-preflight.md.")
    return 0
