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

import json
import math
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from companion.geo import geodetic_from_enu, theta_to_yaw  # noqa: E402
from sitl.ports import free_udp_port  # noqa: E402

from .launcher import ArduPlaneProcess, InstanceBlock, InstanceSpec, default_plane_parm, stop_all  # noqa: E402

from .swarm_defs import (ApVehicle, GUIDED, HERE, HarnessError, LOITER, MODE_NAMES, ORB_STATES, PLANE_PARM,
                         TAKEOFF, TRAINER_PARM, Truth)  # noqa: E402, F401
from .swarm_commands import CommandsMixin  # noqa: E402
from .swarm_monitor import MonitorMixin  # noqa: E402


class ArduPlaneSwarm(MonitorMixin, CommandsMixin):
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
        from ..procs import die_with_parent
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
