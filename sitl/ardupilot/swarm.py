"""A swarm of real ArduPlane SITL aircraft: launch, physics, takeoff, monitoring, truth, shutdown.

:class:`ArduPlaneSwarm` is a SITL backend for :class:`sitl.swarm_harness.Swarm` with the monitoring API of
:class:`sitl.jsbsim.server.SitlServer` (``vehicles[i].uav_id``, ``vehicles[i].truth``, ``t_s``,
``error``, ``achieved_speedup``, ``build()``, ``start()``, ``stop()``, ``truth.csv`` in ``out_dir``):

- ``build()`` starts the physics (``--fdm jsbsim``: one ``python -m sitl.ardupilot.physics``
  process for the swarm) and one ``arduplane`` per aircraft, connects the harness's own pymavlink
  link to each (SERIAL0, TCP), sets the parameters, and takes every aircraft to a loiter at the
  mission altitude near its start pose (builtin ``plane``: TAKEOFF mode with TKOFF_ALT, then
  LOITER; JSBSim: air start, LOITER, arm, release from the launch carrier). Sim time ``t = 0`` of
  the run is the end of ``build()``: the handover.
- Each companion gets its own link: ArduPlane's SERIAL1 is ``udpclient:127.0.0.1:PORT`` and the
  companion listens on ``udpin:127.0.0.1:PORT`` (:attr:`autopilot_uris`).
- Truth: from the physics process (JSBSim) or from each ArduPlane's GLOBAL_POSITION_INT (builtin
  ``plane``); the companion's FSM state from the ORB_ST NAMED_VALUE_INT the companion sends, which
  ArduPlane routes to our link.
"""
from __future__ import annotations

import csv
import json
import math
import os
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from companion.geo import enu_from_geodetic, geodetic_from_enu, theta_to_yaw, wrap_pi, yaw_to_theta  # noqa: E402
from sitl.ports import free_udp_port  # noqa: E402

from .launcher import ArduPlaneProcess, InstanceBlock, InstanceSpec, default_plane_parm, stop_all  # noqa: E402

HERE = Path(__file__).resolve().parent
TRAINER_PARM = HERE / "orbit_trainer.parm"
PLANE_PARM = HERE / "plane_builtin.parm"
ORB_STATES = ("INITIAL_LOITER", "CRUISE", "COLLISION_AVOIDANCE", "FINAL_APPROACH", "ON_CIRCLE")
MODE_NAMES = {0: "MANUAL", 1: "CIRCLE", 2: "STABILIZE", 5: "FBWA", 6: "FBWB", 7: "CRUISE", 10: "AUTO", 11: "RTL",
              12: "LOITER", 13: "TAKEOFF", 15: "GUIDED"}
LOITER, TAKEOFF, GUIDED = 12, 13, 15


class HarnessError(RuntimeError):
    """The harness could not bring the swarm up (message: what and where to look)."""


@dataclass(frozen=True)
class Truth:
    """As :class:`sitl.jsbsim.server.Truth` (the fields the demo and tests read)."""

    t_s: float
    uav_id: int
    sysid: int
    x_m: float
    y_m: float
    e_m: float
    n_m: float
    alt_rel_m: float
    theta_rad: float
    v_mps: float
    omega_radps: float
    airspeed_mps: float
    roll_rad: float
    yaw_rad: float
    mode: str
    guided_overridden: bool
    companion_state: str
    healthy: bool


@dataclass
class ApVehicle:
    index: int
    uav_id: int
    sysid: int
    proc: ArduPlaneProcess
    companion_port: int
    conn: object = None
    mode: int | None = None
    armed: bool = False
    hb_wall: float = 0.0
    gpi: object = None
    vfr: object = None
    roll_rad: float = 0.0
    yaw_rad: float = 0.0
    companion_state: str = ""
    acks: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)
    statustext: list = field(default_factory=list)
    phys: dict | None = None        # latest physics truth (jsbsim)
    truth: Truth | None = None
    _course: float | None = None
    _course_t: float | None = None
    omega_radps: float = 0.0
    lock: threading.Lock = field(default_factory=threading.Lock)


class ArduPlaneSwarm:
    """See the module docstring. ``fdm``: ``"jsbsim"`` (default) or ``"plane"``."""

    def __init__(self, scenario, binary: Path, out_dir: str | Path, fdm: str = "jsbsim", speedup: float = 8.0,
                 sample_s: float = 0.5, params: dict | None = None, boot_timeout_s: float = 240.0,
                 physics_rate_hz: float = 200.0):
        if fdm not in ("jsbsim", "plane"):
            raise ValueError(fdm)
        self.scenario = scenario
        self.binary = Path(binary)
        self.out_dir = Path(out_dir)
        self.fdm = fdm
        self.speedup = float(speedup)
        self.sample_s = float(sample_s)
        self.extra_params = dict(params or {})
        self.boot_timeout_s = boot_timeout_s
        self.rate_hz = physics_rate_hz
        self.origin = scenario.origin
        self.center = scenario.params.circle.center_m
        self.vehicles: list[ApVehicle] = []
        self.block: InstanceBlock | None = None
        self.physics: subprocess.Popen | None = None
        self._phys_log = None
        self.truth_sock: socket.socket | None = None
        self.control_port = 0
        self.t_s = 0.0
        self.error: BaseException | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._t0_phys: float | None = None      # physics time of the handover
        self._t0_boot: dict[int, float] = {}    # plane: each autopilot's time_boot at the handover
        self._wall0 = 0.0
        self._wall_end: float | None = None
        self._csv_file = None
        self._csv = None
        self._next_sample = 0.0
        self._handed_over = False
        n = len(scenario.uavs)
        self.autopilot_uris: dict[int, str] = {}
        self._companion_ports = {u.id: free_udp_port() for u in scenario.uavs}
        for u in scenario.uavs:
            self.autopilot_uris[u.id] = f"udpin:127.0.0.1:{self._companion_ports[u.id]}"
        self.n = n

    # ------------------------------------------------------------------ helpers
    def vehicle(self, uav_id: int) -> ApVehicle:
        for v in self.vehicles:
            if v.uav_id == uav_id:
                return v
        raise KeyError(uav_id)

    def truth(self, uav_id: int) -> Truth:
        return self.vehicle(uav_id).truth

    @property
    def achieved_speedup(self) -> float:
        if not self._handed_over:
            return 0.0
        wall = (self._wall_end or time.monotonic()) - self._wall0
        return self.t_s / wall if wall > 0 else 0.0

    def _home(self, u) -> tuple[float, float, float, float]:
        lat, lon, _ = geodetic_from_enu(u.x_m, u.y_m, 0.0, self.origin)
        return lat, lon, self.origin.alt_m, math.degrees(theta_to_yaw(u.theta_rad)) % 360.0

    def _control(self, obj: dict) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(json.dumps(obj).encode(), ("127.0.0.1", self.control_port))

    # ------------------------------------------------------------------ build
    def build(self) -> "ArduPlaneSwarm":
        try:
            self._launch()
            self._takeoff_all()
            self._handover()
        except BaseException:
            self.stop()
            raise
        return self

    def _launch(self) -> None:
        sc = self.scenario
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.block = InstanceBlock(self.n)
        if self.fdm == "jsbsim":
            defaults = [p for p in (default_plane_parm(self.binary), TRAINER_PARM) if p is not None]
            model = "JSON:127.0.0.1"
            ap_speedup = 100.0           # the physics paces the lockstep
        else:
            shared = default_plane_parm(self.binary)
            defaults = [shared if shared is not None else PLANE_PARM, PLANE_PARM]
            defaults = list(dict.fromkeys(defaults))
            model = "plane"
            ap_speedup = self.speedup if self.speedup > 0 else 100.0
        specs = []
        for i, u in enumerate(sc.uavs):
            specs.append(InstanceSpec(u.id, self.block.base + i, u.id, self._home(u),
                                      self.out_dir / f"arduplane{u.id}", model, defaults, ap_speedup,
                                      f"udpclient:127.0.0.1:{self._companion_ports[u.id]}"))
        if self.fdm == "jsbsim":
            self._start_physics(specs)
        for i, s in enumerate(specs):
            proc = ArduPlaneProcess(self.binary, s).start()
            self.vehicles.append(ApVehicle(i, s.uav_id, s.sysid, proc, self._companion_ports[s.uav_id]))
        for v in self.vehicles:
            self._connect(v)
        self._thread = threading.Thread(target=self._monitor, name="arduplane-monitor", daemon=True)
        self._thread.start()

    def _start_physics(self, specs: list[InstanceSpec]) -> None:
        sc = self.scenario
        w = sc.wind
        a = math.radians(w.from_deg)
        wn, we = -w.speed_mps * math.cos(a), -w.speed_mps * math.sin(a)
        self.truth_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.truth_sock.bind(("127.0.0.1", 0))
        self.truth_sock.setblocking(False)
        self.control_port = free_udp_port()
        v0 = sc.params.airframe.v_c_mps
        acs = []
        for i, (s, u) in enumerate(zip(specs, sc.uavs)):
            alt_rel = u.alt_m if u.alt_m is not None else sc.mission_alt_m
            acs.append({"uav_id": u.id, "port": s.json_port, "lat_deg": s.home[0], "lon_deg": s.home[1],
                        "alt_amsl_m": sc.origin.alt_m + alt_rel, "home_alt_m": sc.origin.alt_m, "yaw_deg": s.home[3],
                        "v0_mps": v0, "carrier_radius_m": max(sc.params.r_l_m, 100.0), "wind_n_mps": wn,
                        "wind_e_mps": we, "turbulence": w.turbulence, "seed": w.seed * 1000 + i})
        cfg = {"aircraft": acs, "rate_hz": self.rate_hz, "speedup": 0.0,
               "truth_port": self.truth_sock.getsockname()[1], "control_port": self.control_port,
               "sample_s": min(self.sample_s, 0.1)}
        spec_file = self.out_dir / "physics.json"
        spec_file.write_text(json.dumps(cfg, indent=1))
        self._phys_log = open(self.out_dir / "physics.log", "w")
        from .launcher import die_with_parent
        self.physics = subprocess.Popen([sys.executable, "-m", "sitl.ardupilot.physics", str(spec_file)],
                                        stdout=self._phys_log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                        preexec_fn=die_with_parent, env=dict(os.environ, PYTHONUNBUFFERED="1"))
        end = time.monotonic() + 60
        while time.monotonic() < end:
            if self.physics.poll() is not None:
                raise HarnessError(f"physics process exited ({self.physics.returncode}): see {self.out_dir}/physics.log")
            if "ready" in (self.out_dir / "physics.log").read_text():
                return
            time.sleep(0.05)
        raise HarnessError("physics process not ready after 60 s")

    def _connect(self, v: ApVehicle) -> None:
        port = v.proc.spec.mavlink_tcp_port
        end = time.monotonic() + 20
        last = None
        while time.monotonic() < end:
            if not v.proc.alive:
                raise HarnessError(f"arduplane for UAV {v.uav_id} exited ({v.proc.proc.returncode}) at start: "
                                   f"{v.proc.log_tail()} (is it a working ArduPlane SITL binary?)")
            try:
                s = socket.create_connection(("127.0.0.1", port), timeout=1)
                s.close()
                break
            except OSError as exc:
                last = exc
                time.sleep(0.1)
        else:
            raise HarnessError(f"arduplane for UAV {v.uav_id}: no MAVLink on TCP {port} after 20 s ({last}); "
                               f"log: {v.proc.log_tail()}")
        time.sleep(0.2)
        v.conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=250, source_component=190,
                                            autoreconnect=False, retries=20)

    # ------------------------------------------------------------------ monitor
    def _monitor(self) -> None:
        try:
            while not self._stop.is_set():
                got = False
                for v in self.vehicles:
                    for _ in range(200):
                        try:
                            m = v.conn.recv_match(blocking=False)
                        except Exception:  # noqa: BLE001 - a broken frame or a closed link
                            m = None
                        if m is None:
                            break
                        got = True
                        self._on_msg(v, m)
                if self.truth_sock is not None:
                    while True:
                        try:
                            data = self.truth_sock.recv(2048)
                        except (BlockingIOError, OSError):
                            break
                        got = True
                        try:
                            p = json.loads(data)
                            self._on_phys(p)
                        except (ValueError, KeyError):
                            pass
                if self._handed_over:
                    self._update_clock()
                    self._sample()
                    self._check_alive()
                if not got:
                    time.sleep(0.005)
        except BaseException as exc:  # noqa: BLE001
            self.error = exc

    def _check_alive(self) -> None:
        for v in self.vehicles:
            if not v.proc.alive:
                raise HarnessError(f"arduplane of UAV {v.uav_id} exited ({v.proc.proc.returncode}): {v.proc.log_tail()}")
        if self.physics is not None and self.physics.poll() is not None:
            raise HarnessError(f"physics process exited ({self.physics.returncode}): see {self.out_dir}/physics.log")

    def _on_msg(self, v: ApVehicle, m) -> None:
        t = m.get_type()
        src = m.get_srcSystem()
        if t == "NAMED_VALUE_INT":
            if m.name.rstrip("\x00") == "ORB_ST" and src == v.sysid:
                v.companion_state = ORB_STATES[m.value] if 0 <= m.value < len(ORB_STATES) else ""
            return
        if src != v.sysid or m.get_srcComponent() != 1:
            return
        if t == "HEARTBEAT":
            v.mode = m.custom_mode
            v.armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            v.hb_wall = time.monotonic()
        elif t == "GLOBAL_POSITION_INT":
            v.gpi = m
            if self.fdm == "plane":
                self._truth_from_gpi(v, m)
        elif t == "ATTITUDE":
            v.roll_rad, v.yaw_rad = m.roll, m.yaw
        elif t == "VFR_HUD":
            v.vfr = m
        elif t == "COMMAND_ACK":
            v.acks[m.command] = m.result
        elif t == "PARAM_VALUE":
            v.params[m.param_id.rstrip("\x00")] = m.param_value
        elif t == "STATUSTEXT":
            v.statustext.append(m.text)
            del v.statustext[:-50]

    def _course_rate(self, v: ApVehicle, t: float, course_cw: float) -> float:
        if v._course is not None and v._course_t is not None and t > v._course_t:
            dt = t - v._course_t
            raw = -wrap_pi(course_cw - v._course) / dt
            v.omega_radps += (raw - v.omega_radps) * min(1.0, dt / 0.25)
        v._course, v._course_t = course_cw, t
        return v.omega_radps

    def _make_truth(self, v, t, lat, lon, alt_amsl, vn, ve, airspeed, roll, yaw, ok) -> None:
        e, n, _ = enu_from_geodetic(lat, lon, alt_amsl, self.origin)
        course = math.atan2(ve, vn)
        om = self._course_rate(v, t, course)
        v.truth = Truth(t, v.uav_id, v.sysid, e - self.center[0], n - self.center[1], e, n, alt_amsl - self.origin.alt_m,
                        yaw_to_theta(course), math.hypot(vn, ve), om, airspeed, roll, yaw,
                        MODE_NAMES.get(v.mode, str(v.mode)), False, v.companion_state, ok)

    def _on_phys(self, p: dict) -> None:
        v = self.vehicle(int(p["id"]))
        v.phys = p
        t = p["t"] - (self._t0_phys if self._t0_phys is not None else p["t"])
        self._make_truth(v, t, p["lat"], p["lon"], p["alt"], p["vn"], p["ve"], p["as"], p["roll"], p["yaw"],
                         bool(p["ok"]))

    def _truth_from_gpi(self, v: ApVehicle, m) -> None:
        tb = m.time_boot_ms / 1000.0
        t = tb - self._t0_boot.get(v.uav_id, tb)
        airspeed = v.vfr.airspeed if v.vfr is not None else math.hypot(m.vx, m.vy) / 100.0
        self._make_truth(v, t, m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0, m.vx / 100.0, m.vy / 100.0, airspeed,
                         v.roll_rad, v.yaw_rad, True)

    def _update_clock(self) -> None:
        ts = [v.truth.t_s for v in self.vehicles if v.truth is not None]
        if ts:
            self.t_s = max(self.t_s, min(ts))

    def _sample(self) -> None:
        if self._csv is None or self.t_s + 1e-6 < self._next_sample:
            return
        for v in self.vehicles:
            tr = v.truth
            if tr is None:
                continue
            self._csv.writerow([f"{self._next_sample:.3f}", tr.uav_id, f"{tr.x_m:.3f}", f"{tr.y_m:.3f}",
                                f"{tr.theta_rad:.5f}", f"{tr.v_mps:.3f}", f"{tr.omega_radps:.5f}",
                                v.companion_state])
        self._next_sample += self.sample_s
        self._csv_file.flush()

    # ------------------------------------------------------------------ commands
    def send_command(self, v: ApVehicle, cmd: int, *p: float) -> None:
        p = list(p) + [0.0] * (7 - len(p))
        v.acks.pop(cmd, None)
        v.conn.mav.command_long_send(v.sysid, 1, cmd, 0, *p)

    def wait_ack(self, v: ApVehicle, cmd: int, timeout_s: float = 3.0) -> int | None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if cmd in v.acks:
                return v.acks[cmd]
            time.sleep(0.01)
        return None

    def set_mode(self, uav_id: int, mode: int, timeout_s: float = 5.0) -> bool:
        v = self.vehicle(uav_id)
        for _ in range(3):
            self.send_command(v, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
            if self.wait_ack(v, mavlink.MAV_CMD_DO_SET_MODE, timeout_s / 3) == 0:
                return True
        return False

    def set_param(self, v: ApVehicle, name: str, value: float, timeout_s: float = 10.0) -> bool | None:
        """True: set (echoed back); False: ArduPlane echoed another value; None: no answer (unknown name
        or a busy machine: PARAM_SET is re-sent every second until ``timeout_s``)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            v.params.pop(name, None)
            v.conn.mav.param_set_send(v.sysid, 1, name.encode(), float(value), mavlink.MAV_PARAM_TYPE_REAL32)
            step = min(end, time.monotonic() + 1.0)
            while time.monotonic() < step:
                if name in v.params:
                    return abs(v.params[name] - value) <= 1e-3 * max(1.0, abs(value))
                time.sleep(0.01)
        return None

    def _rates(self, v: ApVehicle) -> None:
        for msg_id, hz in ((mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10), (mavlink.MAVLINK_MSG_ID_ATTITUDE, 10),
                           (mavlink.MAVLINK_MSG_ID_HEARTBEAT, 4), (mavlink.MAVLINK_MSG_ID_VFR_HUD, 4)):
            self.send_command(v, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)
            self.wait_ack(v, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 1.0)

    # ------------------------------------------------------------------ takeoff
    def mission_params(self) -> dict[str, float]:
        sc = self.scenario
        p = {"WP_LOITER_RAD": round(sc.params.r_l_m), "TKOFF_ALT": sc.mission_alt_m, "RTL_ALTITUDE": sc.mission_alt_m}
        if self.fdm == "plane":
            w = sc.wind
            p.update({"SIM_WIND_SPD": w.speed_mps, "SIM_WIND_DIR": w.from_deg, "SIM_WIND_TURB": w.turbulence})
        p.update(self.extra_params)
        return p

    def _takeoff_all(self) -> None:
        """Every aircraft to a loiter at mission altitude; all in parallel, one step machine each."""
        sc = self.scenario
        alt = sc.mission_alt_m
        params = self.mission_params()
        stage = {v.uav_id: "hb" for v in self.vehicles}
        next_try = {v.uav_id: 0.0 for v in self.vehicles}
        end = time.monotonic() + self.boot_timeout_s
        while any(s != "done" for s in stage.values()):
            now = time.monotonic()
            if now > end:
                bad = {u: s for u, s in stage.items() if s != "done"}
                v = self.vehicle(next(iter(bad)))
                raise HarnessError(f"takeoff timed out after {self.boot_timeout_s:g} s: stages {bad}; "
                                   f"last messages of UAV {v.uav_id}: {v.statustext[-3:]}")
            for v in self.vehicles:
                if not v.proc.alive:
                    raise HarnessError(f"arduplane for UAV {v.uav_id} died during takeoff: {v.proc.log_tail()}")
                if self.physics is not None and self.physics.poll() is not None:
                    raise HarnessError(f"physics process died: see {self.out_dir}/physics.log")
                s = stage[v.uav_id]
                if s == "done" or now < next_try[v.uav_id]:
                    continue
                if s == "hb":
                    if v.mode is not None and v.gpi is not None:
                        self._rates(v)
                        for k, val in params.items():
                            ok = self.set_param(v, k, val)
                            if not ok:
                                raise HarnessError(f"UAV {v.uav_id}: parameter {k}={val:g} " + (
                                    "not answered by ArduPlane in 10 s (unknown name?)" if ok is None
                                    else f"refused: ArduPlane kept {v.params.get(k)}"))
                        stage[v.uav_id] = "mode"
                    elif v.mode is not None:
                        self._rates(v)
                        next_try[v.uav_id] = now + 1.0
                elif s == "mode":
                    ok = self.set_mode(v.uav_id, TAKEOFF if self.fdm == "plane" else LOITER)
                    stage[v.uav_id] = "arm" if ok else "mode"
                    next_try[v.uav_id] = now + (0.0 if ok else 2.0)
                elif s == "arm":
                    if v.armed:
                        if self.fdm == "jsbsim":
                            stage[v.uav_id] = "home"
                        else:
                            stage[v.uav_id] = "climb"
                        continue
                    self.send_command(v, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                    next_try[v.uav_id] = now + 2.0
                elif s == "climb":
                    if v.gpi is not None and v.gpi.relative_alt / 1000.0 >= alt - 5.0:
                        stage[v.uav_id] = "loiter"
                elif s == "loiter":
                    if self.set_mode(v.uav_id, LOITER):
                        stage[v.uav_id] = "done"
                elif s == "home":
                    # arming in the air made the air position home: put home back on the ground below
                    # the start pose (origin altitude), so relative altitudes mean height above ground
                    lat, lon, alt0, _ = self._home(sc.uavs[v.index])
                    self.send_command(v, mavlink.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, lat, lon, alt0)
                    if self.wait_ack(v, mavlink.MAV_CMD_DO_SET_HOME, 2.0) == 0:
                        self._control({"cmd": "release", "id": v.uav_id})
                        stage[v.uav_id] = "released"
                    next_try[v.uav_id] = now + 1.0
                elif s == "released":
                    if v.phys is not None and v.phys.get("rel") and v.gpi is not None \
                            and v.gpi.relative_alt / 1000.0 > alt - 20.0:
                        stage[v.uav_id] = "done"
                    else:
                        self._control({"cmd": "release", "id": v.uav_id})
                        next_try[v.uav_id] = now + 1.0
            time.sleep(0.02)

    def _handover(self) -> None:
        """t = 0 of the run: truth from now on, paced at the requested speedup."""
        if self.fdm == "jsbsim":
            self._control({"cmd": "speedup", "k": self.speedup})
            ts = [v.phys["t"] for v in self.vehicles if v.phys is not None]
            self._t0_phys = max(ts) if ts else 0.0
        else:
            for v in self.vehicles:
                self._t0_boot[v.uav_id] = v.gpi.time_boot_ms / 1000.0 if v.gpi is not None else 0.0
        for v in self.vehicles:
            v.truth = None
            v._course = None
        if self.out_dir is not None:
            self._csv_file = open(self.out_dir / "truth.csv", "w", newline="")
            self._csv = csv.writer(self._csv_file)
            self._csv.writerow(["t", "id", "x", "y", "theta", "v", "omega", "state"])
        self.t_s = 0.0
        self._next_sample = 0.0
        self._wall0 = time.monotonic()
        self._handed_over = True
        end = time.monotonic() + 10
        while any(v.truth is None for v in self.vehicles) and time.monotonic() < end:
            time.sleep(0.02)

    def start(self) -> "ArduPlaneSwarm":
        """Nothing left to start: the swarm runs from ``build()`` on (kept for the SitlServer API)."""
        if not self.vehicles:
            self.build()
        return self

    def wait_until(self, t_s: float, timeout_s: float = 60.0) -> bool:
        end = time.monotonic() + timeout_s
        while self.t_s < t_s:
            if time.monotonic() > end or self.error is not None:
                return self.t_s >= t_s
            time.sleep(0.02)
        return True

    # ------------------------------------------------------------------ stop
    def stop(self) -> None:
        """ArduPlane first (SIGTERM, grace, SIGKILL), then the physics; close the truth file."""
        if self._wall_end is None and self._handed_over:
            self._wall_end = time.monotonic()
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5)
        for v in self.vehicles:
            try:
                if v.conn is not None:
                    v.conn.close()
            except OSError:
                pass
        stop_all([v.proc for v in self.vehicles])
        if self.physics is not None:
            if self.physics.poll() is None:
                self.physics.terminate()
                try:
                    self.physics.wait(5)
                except subprocess.TimeoutExpired:
                    self.physics.kill()
                    self.physics.wait(5)
        if self._phys_log is not None:
            self._phys_log.close()
            self._phys_log = None
        if self.truth_sock is not None:
            self.truth_sock.close()
            self.truth_sock = None
        if self._csv_file is not None:
            self._csv_file.close()
            self._csv_file = None
            self._csv = None
        if self.block is not None:
            self.block.release()
            self.block = None

    def __enter__(self) -> "ArduPlaneSwarm":
        return self.build()

    def __exit__(self, *exc) -> None:
        self.stop()


def backend_factory(arduplane: str | None, fdm: str = "jsbsim", **kwargs):
    """For :class:`sitl.swarm_harness.Swarm`'s ``backend``: resolves the binary now (a ConfigError for
    a missing or bad one, before anything starts) and builds the swarm later."""
    from .launcher import resolve_binary
    binary = resolve_binary(arduplane)

    def make(scenario, out_dir, speedup, sample_s):
        return ArduPlaneSwarm(scenario, binary, out_dir, fdm=fdm, speedup=speedup, sample_s=sample_s, **kwargs)
    return make
