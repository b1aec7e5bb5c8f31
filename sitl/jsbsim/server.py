"""Many simulated aircraft in one process: stepped together, paced by the sim clock, truth to CSV.

``SitlServer(scenario, ...)`` builds one :class:`Vehicle` per scenario UAV (JSBSim model, autopilot,
MAVLink face on ``127.0.0.1:base_port + 10*i``), settles each one out of sight, and runs them at
one physics rate, either in a background thread (:meth:`SitlServer.start` / :meth:`stop`, or as a
context manager) or in the caller's thread (:meth:`SitlServer.run`).
"""
from __future__ import annotations

import csv
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from companion.geo import enu_from_geodetic, geodetic_from_enu, theta_to_yaw, wrap_pi, yaw_to_theta

from .autopilot import MODES, MODE_NAMES, PARAM_ALIASES, Autopilot, NavState, check_param, PARAM_SPECS
from .mavlink_face import MavlinkFace
from .model import AirframeModel, TrueState


class SitlError(RuntimeError):
    """A start-up problem the user can fix (message: one line naming the field and the fix)."""


@dataclass(frozen=True)
class WindSpec:
    speed_mps: float = 0.0
    from_deg: float = 0.0       # where it blows FROM, degrees clockwise from North
    turbulence: float = 0.0     # Dryden severity 0..7
    seed: int = 1

    def ne_mps(self) -> tuple[float, float]:
        """Velocity of the air mass (where it blows TO), North and East components."""
        a = math.radians(self.from_deg)
        return -self.speed_mps * math.cos(a), -self.speed_mps * math.sin(a)


@dataclass(frozen=True)
class Truth:
    """An aircraft's true state, in the law's frame where it says so."""

    t_s: float
    uav_id: int
    sysid: int
    x_m: float              # East of the circle's centre
    y_m: float              # North of the circle's centre
    e_m: float              # East of the origin
    n_m: float              # North of the origin
    alt_rel_m: float        # above the origin / home
    theta_rad: float        # ground course, CCW from East
    v_mps: float            # ground speed
    omega_radps: float      # course rate, CCW positive
    airspeed_mps: float
    roll_rad: float
    yaw_rad: float          # heading, clockwise from North
    mode: str
    guided_overridden: bool
    companion_state: str
    healthy: bool


class Battery:
    """A 4S pack: current from throttle, voltage sagging with use."""

    def __init__(self, capacity_mah: float):
        self.capacity_mah = capacity_mah
        self.used_mah = 0.0
        self.current_a = 0.0

    def update(self, throttle: float, dt_s: float, capacity_mah: float) -> None:
        self.capacity_mah = capacity_mah
        self.current_a = 0.5 + 30.0 * max(0.0, throttle) ** 1.5
        self.used_mah += self.current_a * dt_s / 3.6

    @property
    def remaining_pct(self) -> float:
        if self.capacity_mah <= 0:
            return 100.0
        return max(0.0, 100.0 * (1.0 - self.used_mah / self.capacity_mah))

    @property
    def voltage_v(self) -> float:
        frac = self.remaining_pct / 100.0
        return 4 * (3.5 + 0.7 * frac) - 0.01 * self.current_a


class Vehicle:
    """One aircraft: JSBSim model + autopilot + MAVLink face."""

    def __init__(self, index: int, uav: Any, scenario: Any, sysid: int, params: Mapping[str, float],
                 mode: int, wind: WindSpec, physics_hz: float, loop_div: int, settle_s: float,
                 parked: bool = False):
        self.index = index
        self.uav_id = uav.id
        self.sysid = sysid
        self.origin = scenario.origin
        self.home_amsl_m = scenario.origin.alt_m
        self.center = scenario.params.circle.center_m
        alt_rel = uav.alt_m if uav.alt_m is not None else scenario.mission_alt_m
        lat, lon, alt = geodetic_from_enu(uav.x_m, uav.y_m, alt_rel, self.origin)
        p = {k: s.default for k, s in PARAM_SPECS.items()}
        p.update(params)
        v_c = scenario.params.airframe.v_c_mps
        v0 = v_c if p["AIRSPEED_MIN"] <= v_c <= p["AIRSPEED_MAX"] else p["AIRSPEED_CRUISE"]
        self.model = AirframeModel(lat, lon, alt, theta_to_yaw(uav.theta_rad), v0, wind.ne_mps(), wind.turbulence,
                                   wind.seed * 1000 + index, physics_hz=physics_hz, loop_div=loop_div)
        self.model.airspeed_cmd_mps = v0
        self.model.alt_cmd_m = alt
        #: on the ground, disarmed, not flying (``start="disarmed"``): the model is not stepped and
        #: the aircraft stays parked at its scenario position whatever the mode; arming only sets the flag
        self.parked = bool(parked)
        if settle_s > 0 and not self.parked:
            self.model.settle(settle_s)
        self.state: TrueState = self.model.state()
        if self.parked:
            glat, glon, _ = geodetic_from_enu(uav.x_m, uav.y_m, 0.0, self.origin)
            self.state = TrueState(0.0, glat, glon, self.home_amsl_m, 0.0, 0.0, 0.0, 0.0, 0.0,
                                   theta_to_yaw(uav.theta_rad), 0.0, 0.0, 0.0, 0.0, 0.0)
            alt = self.home_amsl_m
        self.t_s = 0.0
        self.companion_state = ""
        self.battery = Battery(p["BATT_CAPACITY"])
        self.ap = Autopilot(p, self.home_amsl_m, mode, self.nav(), v0, alt)
        self.ap.armed = not self.parked
        self.face: MavlinkFace | None = None
        self._course = self.state.course_rad
        self.omega_radps = 0.0
        self.truth = self._truth()

    def nav(self) -> NavState:
        s = self.state
        e, n, _ = enu_from_geodetic(s.lat_deg, s.lon_deg, s.alt_amsl_m, self.origin)
        return NavState(self.t_s, e, n, s.alt_amsl_m, s.ve_mps, s.vn_mps, s.airspeed_mps)

    def set_mode(self, mode: int) -> bool:
        return self.ap.set_mode(mode, self.nav())

    def tick(self, n_steps: int, dt_s: float) -> None:
        ap, m = self.ap, self.model
        if self.parked:
            ap.update(self.nav())
        elif m.healthy:
            ap.update(self.nav())
            m.bank_cmd_rad = ap.bank_cmd_rad
            m.airspeed_cmd_mps = ap.airspeed_cmd_mps
            m.alt_cmd_m = ap.alt_cmd_m
            m.climb_max_mps = ap.params["TECS_CLMB_MAX"]
            m.sink_max_mps = ap.params["TECS_SINK_MAX"]
            m.turn_efficiency = ap.params["SIM_TURN_EFF"]
            m.step(n_steps)
            if m.healthy:
                self.state = m.state()
        self.t_s += dt_s
        self.battery.update(self.state.throttle, dt_s, ap.params["BATT_CAPACITY"])
        c = self.state.course_rad
        raw = -wrap_pi(c - self._course) / dt_s       # course clockwise -> omega CCW
        self._course = c
        a = min(1.0, dt_s / 0.25)
        self.omega_radps += (raw - self.omega_radps) * a
        self.truth = self._truth()

    def _truth(self) -> Truth:
        s = self.state
        e, n, _ = enu_from_geodetic(s.lat_deg, s.lon_deg, s.alt_amsl_m, self.origin)
        return Truth(self.t_s, self.uav_id, self.sysid, e - self.center[0], n - self.center[1], e, n,
                     s.alt_amsl_m - self.home_amsl_m, yaw_to_theta(s.course_rad), s.groundspeed_mps,
                     self.omega_radps, s.airspeed_mps, s.roll_rad, s.yaw_rad, self.ap.mode_name,
                     self.ap.guided_overridden, self.companion_state, self.model.healthy)


def parse_mode(mode: str | int) -> int:
    if isinstance(mode, int):
        if mode not in MODE_NAMES:
            raise SitlError(f"--mode {mode}: unknown ArduPlane mode number (fix: use one of {sorted(MODE_NAMES)})")
        return mode
    key = str(mode).strip().upper()
    if key.isdigit():
        return parse_mode(int(key))
    if key not in MODES:
        raise SitlError(f"--mode {mode}: unknown mode (fix: use one of {', '.join(MODES)})")
    return MODES[key]


class SitlServer:
    """N JSBSim aircraft speaking MAVLink like ArduPlane; see the module docstring.

    ``params`` apply to every aircraft, ``params_by_id`` ({uav_id: {name: value}}) to one.
    ``speedup``: sim seconds per wall second (``0`` or ``inf``: as fast as possible).
    ``wind``: a :class:`WindSpec` or None for the scenario's wind block.
    """

    def __init__(self, scenario: Any, speedup: float = 1.0, base_port: int = 5760, wind: WindSpec | None = None,
                 params: Mapping[str, float] | None = None,
                 params_by_id: Mapping[int, Mapping[str, float]] | None = None,
                 mode: str | int = "LOITER", out_dir: str | Path | None = None, sample_s: float = 0.5,
                 outs: Iterable[tuple[str, int]] = (), duration_s: float | None = None,
                 physics_hz: float = 120.0, loop_div: int = 3, settle_s: float = 15.0, host: str = "127.0.0.1",
                 only_indices: Iterable[int] | None = None, truth_name: str = "truth.csv",
                 start: str = "airborne", turn_efficiency: float | None = None):
        self.scenario = scenario
        #: fly only these aircraft (scenario order, 0-based; ports stay base + 10 i): one part of a
        #: swarm split over processes (``orbit sitl --processes P``)
        self.only = None if only_indices is None else frozenset(only_indices)
        self.truth_name = truth_name
        if start not in ("airborne", "disarmed"):
            raise SitlError(f"--start {start}: unknown start state (fix: use airborne or disarmed)")
        #: "airborne": flying, armed, in ``mode`` (the default); "disarmed": parked on the ground at the
        #: scenario position, disarmed, in ``mode`` (as a real ArduPlane after boot)
        self.start_state = start
        self.speedup = float(speedup)
        if not (self.speedup >= 0):
            raise SitlError(f"--speedup {speedup}: must be >= 0 (fix: use 1 for real time, 0 for max speed)")
        self.base_port = int(base_port)
        if wind is None:
            w = scenario.wind
            wind = WindSpec(w.speed_mps, w.from_deg, w.turbulence, w.seed)
        if not (0 <= wind.turbulence <= 7) or not math.isfinite(wind.speed_mps) or wind.speed_mps < 0:
            raise SitlError("--turbulence/--wind-mps: wind speed must be >= 0 and turbulence 0..7 (fix: use 0..7)")
        self.wind = wind
        self.mode = parse_mode(mode)
        self.out_dir = Path(out_dir) if out_dir is not None else None
        if not sample_s > 0:
            raise SitlError(f"--sample-s {sample_s}: must be > 0 (fix: use 0.5)")
        self.sample_s = float(sample_s)
        self.outs = tuple(outs)
        self.duration_s = duration_s
        self.physics_hz = float(physics_hz)
        self.loop_div = int(loop_div)
        self.tick_dt = self.loop_div / self.physics_hz
        self.settle_s = settle_s
        self.host = host
        self._params_all = dict(params or {})
        if turn_efficiency is not None:
            self._params_all["SIM_TURN_EFF"] = turn_efficiency
        self._params_by_id = {int(k): dict(v) for k, v in (params_by_id or {}).items()}
        ids = {u.id for u in scenario.uavs}
        for uid in self._params_by_id:
            if uid not in ids:
                raise SitlError(f"--param {uid}:...: no UAV with id {uid} in the scenario (fix: use one of {sorted(ids)})")
        for d in [self._params_all, *self._params_by_id.values()]:
            for k, v in list(d.items()):
                try:
                    value = check_param(k, v)
                except ValueError as exc:
                    raise SitlError(str(exc)) from None
                del d[k]
                d[PARAM_ALIASES.get(k, k)] = value
        self.vehicles: list[Vehicle] = []
        self.t_s = 0.0
        self._ticks = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._built = False
        self._csv = None
        self._csv_file = None
        self._next_sample = 0.0
        self._last_flush = 0.0
        self._wall0 = 0.0
        self._wall_run = 0.0
        self.error: BaseException | None = None

    # ------------------------------------------------------------------ build
    def build(self) -> "SitlServer":
        """Bind every endpoint, build and settle every aircraft (idempotent)."""
        if self._built:
            return self
        socks: list[MavlinkFace] = []
        try:
            for i, uav in enumerate(self.scenario.uavs):
                if self.only is not None and i not in self.only:
                    continue
                p = dict(self._params_all)
                p.update(self._params_by_id.get(uav.id, {}))
                sysid = int(p.get("MAV_SYSID", uav.id))
                p["MAV_SYSID"] = sysid
                v = Vehicle(i, uav, self.scenario, sysid, p, self.mode, self.wind, self.physics_hz, self.loop_div,
                            self.settle_s, parked=self.start_state == "disarmed")
                port = self.base_port + 10 * i
                try:
                    v.face = MavlinkFace(v, port, self.outs, self.host)
                except OSError as exc:
                    raise SitlError(f"--base-port {self.base_port}: cannot bind {self.host}:{port} for UAV {uav.id} "
                                    f"({exc.strerror}) (fix: choose another --base-port)") from None
                socks.append(v.face)
                self.vehicles.append(v)
        except BaseException:
            for f in socks:
                f.close()
            self.vehicles.clear()
            raise
        if self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            self._csv_file = open(self.out_dir / self.truth_name, "w", newline="")
            self._csv = csv.writer(self._csv_file)
            self._csv.writerow(["t", "id", "x", "y", "theta", "v", "omega", "state"])
        self._built = True
        return self

    def endpoints(self) -> list[tuple[int, int, str, str]]:
        """(uav id, sysid, "host:port", start mode) per aircraft."""
        return [(v.uav_id, v.sysid, f"{self.host}:{v.face.port}", MODE_NAMES[self.mode]) for v in self.vehicles]

    def port_of(self, uav_id: int) -> int:
        return self.vehicle(uav_id).face.port

    def vehicle(self, uav_id: int) -> Vehicle:
        for v in self.vehicles:
            if v.uav_id == uav_id:
                return v
        raise KeyError(f"no UAV with id {uav_id}")

    def truth(self, uav_id: int) -> Truth:
        """The latest true state of UAV ``uav_id`` (thread-safe snapshot)."""
        return self.vehicle(uav_id).truth

    @property
    def sim_time_s(self) -> float:
        return self.t_s

    @property
    def achieved_speedup(self) -> float:
        wall = (time.monotonic() - self._wall0) if self._thread is not None and self._thread.is_alive() else self._wall_run
        return self.t_s / wall if wall > 0 else 0.0

    # ------------------------------------------------------------------ run
    def step(self) -> None:
        """One tick for every aircraft: read MAVLink, fly, send what is due, sample truth."""
        for v in self.vehicles:
            v.face.poll()
        self._ticks += 1
        self.t_s = self._ticks * self.tick_dt
        for v in self.vehicles:
            v.tick(self.loop_div, self.tick_dt)
            v.t_s = self.t_s
        for v in self.vehicles:
            v.face.send_due(v.t_s)
        self._sample()

    def _sample(self) -> None:
        if self._csv is not None and self.t_s + 1e-6 >= self._next_sample:
            for v in self.vehicles:
                tr = v.truth
                self._csv.writerow([f"{tr.t_s:.3f}", tr.uav_id, f"{tr.x_m:.3f}", f"{tr.y_m:.3f}", f"{tr.theta_rad:.5f}",
                                    f"{tr.v_mps:.3f}", f"{tr.omega_radps:.5f}", tr.companion_state])
            self._next_sample += self.sample_s
            now = time.monotonic()
            if now - self._last_flush >= 0.5:
                self._csv_file.flush()
                self._last_flush = now

    def run(self, duration_s: float | None = None) -> None:
        """Run in this thread until :meth:`request_stop` or ``duration_s`` of sim time (then clean up)."""
        self.build()
        dur = duration_s if duration_s is not None else self.duration_s
        paced = self.speedup > 0 and math.isfinite(self.speedup)
        self._wall0 = time.monotonic()
        t0 = self.t_s
        if self._ticks == 0:
            self._sample()          # the start pose, t = 0
        try:
            while not self._stop.is_set():
                if dur is not None and self.t_s >= dur - 1e-9:
                    break
                self.step()
                if paced:
                    ahead = self._wall0 + (self.t_s - t0) / self.speedup - time.monotonic()
                    if ahead > 0:
                        time.sleep(ahead)
        except BaseException as exc:  # noqa: BLE001 - reported by stop()
            self.error = exc
            raise
        finally:
            self._wall_run = time.monotonic() - self._wall0
            self._flush()

    def _flush(self) -> None:
        if self._csv_file is not None:
            try:
                self._csv_file.flush()
            except ValueError:
                pass

    def request_stop(self) -> None:
        self._stop.set()

    def start(self) -> "SitlServer":
        """Build, then run in a background thread."""
        self.build()
        self._stop.clear()
        self._thread = threading.Thread(target=self._thread_main, name="sitl-jsbsim", daemon=True)
        self._thread.start()
        return self

    def _thread_main(self) -> None:
        try:
            self.run()
        except BaseException:  # noqa: BLE001 - kept in self.error
            pass

    def stop(self) -> None:
        """Stop the sim, close the endpoints and the truth file."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
        for v in self.vehicles:
            if v.face is not None:
                v.face.close()
        if self._csv_file is not None:
            self._csv_file.close()
            self._csv_file = None
            self._csv = None

    def wait_until(self, t_s: float, timeout_s: float = 60.0) -> bool:
        """Block until sim time reaches ``t_s`` (True) or ``timeout_s`` wall seconds pass (False)."""
        end = time.monotonic() + timeout_s
        while self.t_s < t_s:
            if time.monotonic() > end or (self._thread is not None and not self._thread.is_alive()):
                return self.t_s >= t_s
            time.sleep(0.005)
        return True

    def __enter__(self) -> "SitlServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
