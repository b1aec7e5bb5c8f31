"""PX4 SITL (v1.15 SIH fixed-wing) instances for the harness: start, take off, watch, stop.

- :func:`find_px4` resolves the ``px4-sitl`` launcher from ``--px4 PATH`` or ``$ORBIT_PX4``
  (:class:`Px4Missing` with a one-line reason otherwise: never vendored, the user builds it
  upstream: ``make px4_sitl sihsim_airplane``, see ../shared/px4/README.md).
- :class:`Px4Instance`: one ``px4-sitl INSTANCE WORKDIR`` in its own process group and work folder;
  instance ``i`` has sysid ``i + 1`` and fixed ports (offboard API: PX4 listens on 14580+i and
  sends to 14540+i; GCS link on 18570+i), checked free before start; home from
  ``PX4_HOME_LAT``/``PX4_HOME_LON`` (SIH's SIH_LOC_LAT0/LON0; SIH has no start heading: the runway
  takeoff goes along its initial heading). ``stop()``: SIGINT, then SIGTERM, then SIGKILL to the group.
- :class:`GcsLink`: the harness's ground-station link (pymavlink ``udpout`` to 18570+i: PX4 takes
  the first sender as its partner), which arms (retrying while the estimator settles), sets the
  takeoff altitude and sends MAV_CMD_NAV_TAKEOFF, and keeps the latest GLOBAL_POSITION_INT,
  HEARTBEAT and the companion's forwarded ``ORB_ST`` as the truth of this aircraft.
"""
from __future__ import annotations

import math
import os
import shutil
import signal
import socket
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from companion.law.types import Mode  # noqa: E402

from ..procs import die_with_parent  # noqa: E402

OFFBOARD_PORT_REMOTE, OFFBOARD_PORT_LOCAL, GCS_PORT_LOCAL = 14540, 14580, 18570
GCS_SYSID = 255
MODE_NAMES = {int(m): m.name for m in Mode}


class Px4Missing(Exception):
    pass


def find_px4(path: str | None = None) -> Path:
    """The px4-sitl launcher from ``path`` or ``$ORBIT_PX4``; :class:`Px4Missing` otherwise."""
    p = path or os.environ.get("ORBIT_PX4")
    if not p:
        raise Px4Missing("no PX4 SITL: give --px4 PATH or set ORBIT_PX4 to px4-sitl "
                         "(build upstream PX4: make px4_sitl sihsim_airplane)")
    f = Path(p)
    if f.is_dir():
        f = f / "px4-sitl"
    if not (f.is_file() and os.access(f, os.X_OK)):
        raise Px4Missing(f"PX4 SITL launcher {p!r} is not an executable file (set ORBIT_PX4 / --px4 to px4-sitl)")
    return f.resolve()


def instance_ports(i: int) -> dict[str, int]:
    return {"offboard_remote": OFFBOARD_PORT_REMOTE + i, "offboard_local": OFFBOARD_PORT_LOCAL + i,
            "gcs_local": GCS_PORT_LOCAL + i}


def ports_free(i: int) -> list[int]:
    """The fixed UDP ports of instance ``i`` that are taken right now."""
    busy = []
    for port in instance_ports(i).values():
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                busy.append(port)
    return busy


class Px4Instance:
    def __init__(self, launcher: Path, index: int, workdir: Path, home_lat_deg: float | None = None,
                 home_lon_deg: float | None = None, speed_factor: float = 1.0):
        self.launcher, self.index, self.workdir = launcher, index, Path(workdir)
        self.home = (home_lat_deg, home_lon_deg)
        self.speed_factor = speed_factor
        self.proc: subprocess.Popen | None = None
        self._log = None

    @property
    def sysid(self) -> int:
        return self.index + 1

    @property
    def companion_uri(self) -> str:
        return f"udpin:127.0.0.1:{OFFBOARD_PORT_REMOTE + self.index}"

    def start(self) -> "Px4Instance":
        busy = ports_free(self.index)
        if busy:
            raise RuntimeError(f"PX4 instance {self.index}: UDP ports {busy} are in use (another PX4 SITL running?)")
        if self.workdir.exists():
            shutil.rmtree(self.workdir)
        self.workdir.mkdir(parents=True)
        env = dict(os.environ, PX4_SIM_SPEED_FACTOR=f"{self.speed_factor:g}")
        if self.home[0] is not None:
            # SIH_LOC_LAT0/LON0 are int32 in 1e-7 deg in 1.15 (px4-rc.simulator: param set ... $PX4_HOME_LAT)
            env["PX4_HOME_LAT"], env["PX4_HOME_LON"] = str(round(self.home[0] * 1e7)), str(round(self.home[1] * 1e7))
        self._log = open(self.workdir.parent / f"px4_{self.index}.log", "w")
        self.proc = subprocess.Popen([str(self.launcher), str(self.index), str(self.workdir)], stdout=self._log,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                                     start_new_session=True, preexec_fn=die_with_parent)
        return self

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self) -> None:
        p = self.proc
        if p is not None and p.poll() is None:
            for sig, wait_s in ((signal.SIGINT, 5.0), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
                try:
                    os.killpg(p.pid, sig)
                except ProcessLookupError:
                    break
                try:
                    p.wait(wait_s)
                    break
                except subprocess.TimeoutExpired:
                    continue
        if p is not None:
            try:   # anything left in its group (none expected)
                os.killpg(p.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        if self._log is not None:
            self._log.close()
            self._log = None


@dataclass
class Truth:
    t_boot_s: float = math.nan
    lat_deg: float = math.nan
    lon_deg: float = math.nan
    alt_msl_m: float = math.nan
    rel_alt_m: float = math.nan
    vn_mps: float = 0.0
    ve_mps: float = 0.0
    custom_mode: int | None = None
    armed: bool = False
    orb_state: str = ""
    wall_s: float = 0.0
    fault: str | None = None       # a PX4-internal fault seen on this link (its attitude setpoint went NaN)


def px4_mode(custom_mode: int | None) -> str:
    if custom_mode is None:
        return "?"
    from companion.autopilot.px4_setpoints import px4_mode_name   # the same decoding as the companion's
    return px4_mode_name(custom_mode)


class GcsLink:
    """The harness's GCS link to one PX4 instance, read by a thread."""

    def __init__(self, inst: Px4Instance):
        self.inst = inst
        self.sysid = inst.sysid
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{GCS_PORT_LOCAL + inst.index}",
                                               source_system=GCS_SYSID, source_component=190)
        self.truth = Truth()
        self.acks: dict[int, int] = {}
        self.texts: list[str] = []
        self.params: dict[str, float] = {}
        self._lock = threading.Lock()
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True, name=f"gcs{inst.index}")
        self._thread.start()

    def _run(self) -> None:
        next_hb = 0.0
        while not self._stop:
            now = time.monotonic()
            if now >= next_hb:
                next_hb = now + 1.0
                try:
                    self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                except OSError:
                    pass
            try:
                m = self.conn.recv_match(blocking=True, timeout=0.2)
            except Exception:  # noqa: BLE001
                m = None
            if m is None or m.get_srcSystem() != self.sysid:
                continue
            t = m.get_type()
            with self._lock:
                tr = self.truth
                if t == "GLOBAL_POSITION_INT" and m.get_srcComponent() == 1:
                    tr.t_boot_s, tr.lat_deg, tr.lon_deg = m.time_boot_ms / 1e3, m.lat / 1e7, m.lon / 1e7
                    tr.alt_msl_m, tr.rel_alt_m = m.alt / 1e3, m.relative_alt / 1e3
                    tr.vn_mps, tr.ve_mps, tr.wall_s = m.vx / 100.0, m.vy / 100.0, time.monotonic()
                elif t == "ATTITUDE_TARGET" and m.get_srcComponent() == 1 and tr.fault is None:
                    if not all(math.isfinite(v) for v in (*m.q, m.thrust)):
                        # PX4 1.15.4 SITL under load: TECS' pitch integrator turns NaN at an OFFBOARD entry and
                        # stays NaN (no rate setpoints from then on, in every mode): the aircraft is not flown
                        tr.fault = (f"PX4 {self.sysid}: its own attitude setpoint went NaN at t={tr.t_boot_s:.1f} s "
                                    "(TECS), so it flies the aircraft no more: a PX4 SITL fault, not the companion's")
                elif t == "HEARTBEAT" and m.get_srcComponent() == 1:
                    tr.custom_mode, tr.armed = m.custom_mode, bool(m.base_mode & 128)
                elif t == "NAMED_VALUE_INT":
                    name = m.name if isinstance(m.name, str) else m.name.decode(errors="replace")
                    if name.rstrip("\x00") == "ORB_ST":
                        tr.orb_state = MODE_NAMES.get(m.value, "")
                elif t == "COMMAND_ACK":
                    self.acks[m.command] = m.result
                elif t == "STATUSTEXT":
                    self.texts.append(m.text)
                elif t == "PARAM_VALUE":
                    pid = m.param_id if isinstance(m.param_id, str) else m.param_id.decode(errors="replace")
                    self.params[pid.rstrip("\x00")] = float(m.param_value)

    def snapshot(self) -> Truth:
        with self._lock:
            return Truth(**vars(self.truth))

    def mode(self) -> str:
        return px4_mode(self.snapshot().custom_mode)

    def command(self, cmd: int, *params: float, timeout_s: float = 3.0) -> int | None:
        p = list(params) + [0.0] * (7 - len(params))
        with self._lock:
            self.acks.pop(cmd, None)
        self.conn.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            with self._lock:
                if cmd in self.acks:
                    return self.acks.pop(cmd)
            time.sleep(0.05)
        return None

    def set_mode(self, main_mode: int, sub_mode: int = 0) -> int | None:
        """DO_SET_MODE with PX4's custom main/sub mode (e.g. 4, 3 = AUTO.LOITER): the operator."""
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main_mode, sub_mode)

    def set_param(self, name: str, value: float, timeout_s: float = 10.0) -> None:
        """PARAM_SET of a REAL32 parameter, re-sent until PX4 echoes the value (PARAM_VALUE)."""
        from ..mavparam import set_param_echoed

        def echoed():
            with self._lock:
                return self.params.get(name)

        def forget():
            with self._lock:
                self.params.pop(name, None)
        if set_param_echoed(self.conn, self.sysid, name, value, echoed, forget, timeout_s) is not True:
            raise TimeoutError(f"PX4 {self.sysid}: {name} = {value:g} not confirmed")

    def take_off(self, alt_m: float, timeout_s: float, trim_mps: float | None = None) -> None:
        """Arm (retried while PX4 refuses: its estimator settles ~35 s), then a runway takeoff to
        ``alt_m`` above home (NAV_TAKEOFF param7 is AMSL). Returns once the command is accepted.

        ``trim_mps`` first sets FW_AIRSPD_TRIM, the airspeed PX4 holds in fixed-wing OFFBOARD (the
        law's ``v_c``; ``orbit preflight`` asks the same of a real aircraft). The SIH airframe's
        default, 15 m/s, is above what the SIH plane can fly level (~13.7 m/s at full throttle):
        TECS then runs at full throttle and trades height for the missing speed, and under load
        an aircraft sank 50 m into the ground in OFFBOARD."""
        end = time.monotonic() + timeout_s
        while True:
            tr = self.snapshot()
            if math.isfinite(tr.alt_msl_m):
                break
            if time.monotonic() > end:
                raise TimeoutError(f"PX4 {self.sysid}: no position")
            time.sleep(0.2)
        if trim_mps is not None:
            self.set_param("FW_AIRSPD_TRIM", trim_mps, timeout_s=max(1.0, end - time.monotonic()))
        while self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) != 0:
            if time.monotonic() > end:
                raise TimeoutError(f"PX4 {self.sysid}: arming refused until the timeout")
            time.sleep(2.0)
        tr = self.snapshot()
        home_amsl = tr.alt_msl_m - tr.rel_alt_m
        while self.command(mavlink.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, math.nan, math.nan, math.nan,
                           home_amsl + alt_m) != 0:
            if time.monotonic() > end:
                raise TimeoutError(f"PX4 {self.sysid}: takeoff refused")
            time.sleep(1.0)

    def close(self) -> None:
        self._stop = True
        self._thread.join(2.0)
        try:
            self.conn.close()
        except Exception:  # noqa: BLE001
            pass
