"""The ArduPlane harness's monitor thread: every aircraft's MAVLink and the physics' truth, sampled into ``truth.csv``."""
from __future__ import annotations

import json
import math
import os
import time

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from companion.geo import enu_from_geodetic, wrap_pi, yaw_to_theta  # noqa: E402

from .swarm_defs import MODE_NAMES, ORB_STATES, ApVehicle, HarnessError, Truth  # noqa: E402


class MonitorMixin:
    """Methods of :class:`sitl.ardupilot.swarm.ArduPlaneSwarm` (a mixin)."""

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
