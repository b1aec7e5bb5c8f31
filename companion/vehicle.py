"""Vehicle and swarm configuration of the companion process, validated before anything is sent.

A **vehicle file** configures one companion::

    vehicle:      {id: 1, autopilot: "udpout:127.0.0.1:5760"}   # id = the autopilot's MAVLink sysid
    mission:      {circle_lat_deg: 47.3977, circle_lon_deg: 8.5456, radius_m: 2000, alt_m: 100}
    airframe:     {v_c_mps: 20, v_min_mps: 16, v_max_mps: 24, omega_max_radps: 0.1, r_uav_m: 3}
    coordination: {clearance_c: 2.0}                 # the scenario's keys (Coordination.from_dict)
    peers:        {uri: "relay:127.0.0.1:14600", swarm_ids: [1, 2, 3], timeout_s: 1.5, rate_hz: 5,
                   signing_key_hex: "<64 hex digits>"}                          # key optional
    guidance:     {rate_hz: 10, max_bank_deg: 35, wind_margin_mps: 5}           # see Guidance

A **swarm file** shares everything but the vehicle block, and lists the vehicles::

    swarm:    {name: demo}
    mission: ... airframe: ... coordination: ... peers: {uri: ...} guidance: ...
    vehicles: [{id: 1, autopilot: "udpout:127.0.0.1:5760"}, {id: 2, autopilot: ...}]

``load_vehicle_config(path, vehicle_id)`` gives one :class:`VehicleConfig` from either; in a swarm
file ``peers.swarm_ids`` defaults to the listed ids. A vehicle entry may force its autopilot's
backend with ``autopilot_type: ardupilot | px4`` (default ``auto``: chosen from the autopilot's
HEARTBEAT, MAV_AUTOPILOT_ARDUPILOTMEGA or MAV_AUTOPILOT_PX4; see companion/autopilot/). ``mission.alt_m`` is relative to the
autopilot's home. The law's frame is metres East/North of the circle's centre (``companion.geo``
with the centre as origin).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .law.params import (Airframe, Circle, ConfigError, Coordination, LawParams, _number, _positive, check_keys)

G_MPS2 = 9.80665


@dataclass(frozen=True)
class Mission:
    circle_lat_deg: float
    circle_lon_deg: float
    radius_m: float
    alt_m: float            # relative to home (MAVLink GLOBAL_RELATIVE_ALT)


@dataclass(frozen=True)
class Peers:
    uri: str
    swarm_ids: tuple[int, ...]
    timeout_s: float = 1.5
    rate_hz: float = 5.0
    signing_key: bytes | None = None


@dataclass(frozen=True)
class Guidance:
    """How the law's ``(v, omega)`` becomes ArduPlane GUIDED commands (see companion/COMPANION.md).

    - ``rate_hz``: guidance ticks per second of autopilot time (10..20); GLOBAL_POSITION_INT and
      ATTITUDE are requested at this rate and each new position is one tick.
    - ``max_bank_deg``: our own bank cap; the bank sent is ``min(ROLL_LIMIT_DEG, max_bank_deg)``.
    - ``wind_margin_mps``: wind the turn must still make at ``omega_max``; ROLL_LIMIT_DEG must
      allow ``atan((v_max + wind_margin) omega_max / g)``.
    - ``speed_deadband_mps``: a new GUIDED_CHANGE_SPEED only when ``v`` moved more than this.
    - ``reposition_period_s``: the fallback loiter point is refreshed this often (autopilot time).
    - ``link_timeout_s``: no autopilot telemetry for this long (wall clock) = link lost (logged;
      commanding stops anyway with the telemetry, since each tick is driven by a new position).
    - ``climb_rate_mps``: param3 of GUIDED_CHANGE_ALTITUDE.
    - ``heartbeat_rate_hz``: autopilot HEARTBEAT rate we ask for, so a mode change is seen quickly.
    """

    rate_hz: float = 10.0
    max_bank_deg: float = 35.0
    wind_margin_mps: float = 5.0
    speed_deadband_mps: float = 0.5
    reposition_period_s: float = 10.0
    link_timeout_s: float = 1.0
    climb_rate_mps: float = 2.0
    heartbeat_rate_hz: float = 4.0


@dataclass(frozen=True)
class VehicleConfig:
    vehicle_id: int
    autopilot_uri: str | None
    mission: Mission
    params: LawParams
    peers: Peers
    guidance: Guidance
    #: which backend flies it: "ardupilot", "px4", or "auto" (from the autopilot's HEARTBEAT.autopilot)
    autopilot_type: str = "auto"

    @property
    def origin(self) -> "GeoOrigin":
        """The geographic origin of the law's frame: the circle's centre."""
        return GeoOrigin(self.mission.circle_lat_deg, self.mission.circle_lon_deg, 0.0)

    def required_bank_deg(self) -> float:
        """Bank needed for ``omega_max`` at ``v_max`` plus the wind margin (ground speed)."""
        a = self.params.airframe
        return math.degrees(math.atan((a.v_max_mps + self.guidance.wind_margin_mps) * a.omega_max_radps / G_MPS2))


@dataclass(frozen=True)
class GeoOrigin:
    lat_deg: float
    lon_deg: float
    alt_m: float


# ----------------------------------------------------------------------------- parsing

_SHARED = {"mission", "airframe", "coordination", "peers", "guidance"}
_VEHICLE_KEYS = {"id", "autopilot", "autopilot_type", "name"}
AUTOPILOT_TYPES = ("auto", "ardupilot", "px4")


def _sysid(path: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 250:
        raise ConfigError(path, f"must be an integer 1..250 (the autopilot's MAVLink sysid), got {value!r}",
                          "use the autopilot's SYSID_THISMAV")
    return value


def _in(path: str, value: Any, lo: float, hi: float, fix: str) -> float:
    out = _number(path, value)
    if not lo <= out <= hi:
        raise ConfigError(path, f"must lie in [{lo:g}, {hi:g}], got {value!r}", fix)
    return out


def _uri(path: str, value: Any) -> str:
    from .autopilot.link import parse_autopilot_uri
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(path, f"must be a connection string, got {value!r}",
                          "e.g. udpin:0.0.0.0:14550, udpout:127.0.0.1:5760, tcp:host:5760, /dev/ttyAMA0,921600")
    parse_autopilot_uri(value, path)
    return value.strip()


def parse_mission(data: Any) -> Mission:
    d = check_keys("mission", data, {"circle_lat_deg", "circle_lon_deg", "radius_m", "alt_m"},
                   {"circle_lat_deg", "circle_lon_deg", "radius_m", "alt_m"})
    return Mission(_in("mission.circle_lat_deg", d["circle_lat_deg"], -85, 85, "use the circle centre's latitude"),
                   _in("mission.circle_lon_deg", d["circle_lon_deg"], -180, 180, "use the circle centre's longitude"),
                   _in("mission.radius_m", d["radius_m"], 1, 1e5, "give the circle's radius in metres (<= 100 km)"),
                   _in("mission.alt_m", d["alt_m"], 10, 10000, "use the mission height above home, m (>= 10)"))


def parse_peers(data: Any, default_ids: tuple[int, ...] | None, own_id: int) -> Peers:
    from .peers import PeerBusError, parse_transport_uri
    required = {"uri"} | (set() if default_ids else {"swarm_ids"})
    d = check_keys("peers", data, {"uri", "swarm_ids", "timeout_s", "rate_hz", "signing_key_hex"}, required)
    uri = d["uri"]
    if not isinstance(uri, str):
        raise ConfigError("peers.uri", f"must be a string, got {uri!r}", "e.g. relay:127.0.0.1:14600 or udp-bcast:14600")
    try:
        parse_transport_uri(uri)
    except PeerBusError as exc:
        raise ConfigError("peers.uri", str(exc), "use udp-bcast:PORT, udp-mcast:GROUP:PORT or relay:HOST:PORT") from None
    ids_raw = d.get("swarm_ids", list(default_ids or ()))
    if not isinstance(ids_raw, list) or not ids_raw:
        raise ConfigError("peers.swarm_ids", f"must be a non-empty list of sysids, got {ids_raw!r}", "e.g. [1, 2, 3]")
    ids = tuple(_sysid(f"peers.swarm_ids[{i}]", v) for i, v in enumerate(ids_raw))
    if len(set(ids)) != len(ids):
        raise ConfigError("peers.swarm_ids", "has duplicates", "list every sysid once")
    if own_id not in ids:
        raise ConfigError("peers.swarm_ids", f"does not contain this vehicle's id {own_id}", f"add {own_id}")
    timeout = _in("peers.timeout_s", d.get("timeout_s", 1.5), 0.2, 30, "use 1.5 (Paparazzi's choice)")
    rate = _in("peers.rate_hz", d.get("rate_hz", 5.0), 0.5, 50, "use 5")
    if timeout * rate < 2.0:
        raise ConfigError("peers.timeout_s", f"{timeout:g} s is less than two messages at {rate:g} Hz",
                          "raise timeout_s or rate_hz so a single lost message does not drop a peer")
    key = None
    if "signing_key_hex" in d:
        text = d["signing_key_hex"]
        try:
            key = bytes.fromhex(text) if isinstance(text, str) else None
        except ValueError:
            key = None
        if key is None or len(key) != 32:
            raise ConfigError("peers.signing_key_hex", "must be 64 hex digits (32 bytes)",
                              "generate one with: python -c 'import secrets;print(secrets.token_hex(32))'")
    return Peers(uri, ids, timeout, rate, key)


def parse_guidance(data: Any) -> Guidance:
    d = check_keys("guidance", data, {"rate_hz", "max_bank_deg", "wind_margin_mps", "speed_deadband_mps",
                                      "reposition_period_s", "link_timeout_s", "climb_rate_mps",
                                      "heartbeat_rate_hz"})
    g = Guidance()
    return Guidance(
        rate_hz=_in("guidance.rate_hz", d.get("rate_hz", g.rate_hz), 10, 20,
                    "use 10..20 Hz (ArduPlane's attitude override wants 10-20 Hz)"),
        max_bank_deg=_in("guidance.max_bank_deg", d.get("max_bank_deg", g.max_bank_deg), 5, 60, "use 20..45"),
        wind_margin_mps=_in("guidance.wind_margin_mps", d.get("wind_margin_mps", g.wind_margin_mps), 0, 30,
                            "use the strongest wind you will fly in, m/s"),
        speed_deadband_mps=_in("guidance.speed_deadband_mps", d.get("speed_deadband_mps", g.speed_deadband_mps),
                               0.05, 5, "use 0.5"),
        reposition_period_s=_in("guidance.reposition_period_s", d.get("reposition_period_s", g.reposition_period_s),
                                2, 60, "use 10..20"),
        link_timeout_s=_in("guidance.link_timeout_s", d.get("link_timeout_s", g.link_timeout_s), 0.2, 10, "use 1"),
        climb_rate_mps=_in("guidance.climb_rate_mps", d.get("climb_rate_mps", g.climb_rate_mps), 0.5, 10, "use 2"),
        heartbeat_rate_hz=_in("guidance.heartbeat_rate_hz", d.get("heartbeat_rate_hz", g.heartbeat_rate_hz), 1, 10,
                              "use 4"),
    )


def parse_vehicle_config(data: Any, vehicle_id: int | None = None, source: str = "config",
                         id_flag: str | None = "--id") -> VehicleConfig:
    """Validate a vehicle mapping or a swarm mapping (then ``vehicle_id`` picks the vehicle).

    ``id_flag`` is the option that picks a vehicle of a swarm file in the calling command; None: the
    command has none, and a swarm file with no ``vehicle_id`` gives its first vehicle (the shared
    blocks are what such a command reads)."""
    if not isinstance(data, dict):
        raise ConfigError(source, f"must be a YAML mapping, got {type(data).__name__}",
                          "see companion/COMPANION.md for the layout")
    if "vehicles" in data:
        raw = check_keys("", data, _SHARED | {"swarm", "vehicles"}, {"mission", "airframe", "peers", "vehicles"})
        check_keys("swarm", raw.get("swarm"), {"name", "description"})
        vs = raw["vehicles"]
        if not isinstance(vs, list) or not vs:
            raise ConfigError("vehicles", "must be a non-empty list", "list {id, autopilot} per vehicle")
        entries = []
        for i, v in enumerate(vs):
            d = check_keys(f"vehicles[{i}]", v, _VEHICLE_KEYS, {"id"})
            d["id"] = _sysid(f"vehicles[{i}].id", d["id"])
            entries.append(d)
        ids = tuple(d["id"] for d in entries)
        if len(set(ids)) != len(ids):
            raise ConfigError("vehicles", "has duplicate ids", "give every vehicle its own id")
        if vehicle_id is None and id_flag is None:
            vehicle_id = ids[0]
        elif vehicle_id is None:
            fix = ("give it as --swarm instead of --config" if id_flag == "--swarm"
                   else f"add {id_flag} (one of {list(ids)})")
            raise ConfigError(source, "is a swarm file: it needs the vehicle id", fix)
        match = [(i, d) for i, d in enumerate(entries) if d["id"] == vehicle_id]
        if not match:
            raise ConfigError(id_flag or "id", f"vehicle {vehicle_id} is not in the swarm file", f"use one of {list(ids)}")
        veh_index, veh = match[0]
        veh_path, default_ids = f"vehicles[{veh_index}]", ids
    else:
        raw = check_keys("", data, _SHARED | {"vehicle"}, {"vehicle", "mission", "airframe", "peers"})
        veh = check_keys("vehicle", raw["vehicle"], _VEHICLE_KEYS, {"id"})
        veh["id"] = _sysid("vehicle.id", veh["id"])
        if vehicle_id is not None and vehicle_id != veh["id"]:
            raise ConfigError(id_flag or "id", f"{vehicle_id} differs from vehicle.id {veh['id']}",
                              f"drop {id_flag or 'the id'} or fix it")
        veh_path, default_ids = "vehicle", None
    vid = veh["id"]
    uri = _uri(f"{veh_path}.autopilot", veh["autopilot"]) if "autopilot" in veh else None
    ap_type = veh.get("autopilot_type", "auto")
    if ap_type not in AUTOPILOT_TYPES:
        raise ConfigError(f"{veh_path}.autopilot_type", f"must be one of {', '.join(AUTOPILOT_TYPES)}, got {ap_type!r}",
                          "use auto (chosen from the autopilot's heartbeat), ardupilot or px4")
    mission = parse_mission(raw["mission"])
    params = LawParams(Airframe.from_dict(raw["airframe"]), Circle(mission.radius_m, (0.0, 0.0)),
                       Coordination.from_dict(raw.get("coordination")))
    peers = parse_peers(raw["peers"], default_ids, vid)
    guidance = parse_guidance(raw.get("guidance"))
    cfg = VehicleConfig(vid, uri, mission, params, peers, guidance, ap_type)
    need = cfg.required_bank_deg()
    if need > guidance.max_bank_deg:
        raise ConfigError("guidance.max_bank_deg",
                          f"{guidance.max_bank_deg:g} deg is below the {need:.1f} deg that omega_max needs at "
                          f"v_max + wind_margin", "raise max_bank_deg or lower omega_max_radps / v_max_mps")
    return cfg


def load_yaml(path: str | Path) -> Any:
    from .yamlfile import read_yaml
    return read_yaml(path, "a vehicle or swarm YAML file")


def load_vehicle_config(path: str | Path, vehicle_id: int | None = None, id_flag: str | None = "--id") -> VehicleConfig:
    return parse_vehicle_config(load_yaml(path), vehicle_id, str(path), id_flag)


def swarm_ids_of(path: str | Path) -> list[int]:
    """The vehicle ids listed in a swarm file."""
    data = load_yaml(path)
    if not isinstance(data, dict) or "vehicles" not in data:
        raise ConfigError(str(path), "is not a swarm file (no 'vehicles' list)", "see configs/swarms/")
    return [parse_vehicle_config(data, v.get("id") if isinstance(v, dict) else None, str(path)).vehicle_id
            for v in data["vehicles"]]
