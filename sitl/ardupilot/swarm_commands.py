"""The ArduPlane harness's commands to the aircraft (with ACKs), and the takeoff of the whole swarm up to the handover to the companions."""
from __future__ import annotations

import csv
import math
import os
import time

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from .swarm_defs import TAKEOFF, ApVehicle, HarnessError, LOITER  # noqa: E402


class CommandsMixin:
    """Methods of :class:`sitl.ardupilot.swarm.ArduPlaneSwarm` (a mixin)."""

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
        from ..mavparam import set_param_echoed
        return set_param_echoed(v.conn, v.sysid, name, value, lambda: v.params.get(name),
                                lambda: v.params.pop(name, None), timeout_s)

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
        low_since: dict[int, float] = {}    # released, high by the physics, low by ArduPlane's home: since
        end = time.monotonic() + self.boot_timeout_s
        while any(s != "done" for s in stage.values()):
            now = time.monotonic()
            if self.error is not None:
                # the monitor thread (MAVLink and physics truth) died: nothing below would ever advance
                raise HarnessError(f"takeoff: the MAVLink and truth monitor failed: {self.error!r}") from self.error
            if now > end:
                bad = {u: s for u, s in stage.items() if s != "done"}
                v = self.vehicle(next(iter(bad)))
                seen = (f"physics released {v.phys.get('rel')} at t {v.phys.get('t')} s, height "
                        f"{v.phys.get('alt', math.nan) - self._home(sc.uavs[v.index])[2]:.1f} m"
                        if v.phys is not None else "no physics truth") + \
                    (f", relative alt {v.gpi.relative_alt / 1000.0:.1f} m" if v.gpi is not None else ", no position")
                raise HarnessError(f"takeoff timed out after {self.boot_timeout_s:g} s: stages {bad}; UAV {v.uav_id}: "
                                   f"{seen}; last messages: {v.statustext[-3:]}")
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
                    elif v.phys is not None and v.phys.get("rel") and v.gpi is not None \
                            and v.phys["alt"] - self._home(sc.uavs[v.index])[2] > alt - 20.0:
                        # released and at height by the physics, low by ArduPlane's home for 5 s: the
                        # home moved back into the air (a guard: not seen here); set it again
                        since = low_since.setdefault(v.uav_id, now)
                        if now - since > 5.0:
                            low_since.pop(v.uav_id)
                            stage[v.uav_id] = "home"
                        next_try[v.uav_id] = now + 1.0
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
