"""The project's JSBSim airframe as ArduPlane's physics (ArduPilot's JSON SITL interface).

``python -m sitl.ardupilot.physics SPEC.json`` serves N aircraft in one process, one UDP socket each
(``127.0.0.1:9002+10 I``, I the ArduPlane instance number). ArduPlane sends a binary servo frame
(``<HHI16H``: magic 18458, frame rate, frame count, 16 PWM) and waits for our reply: one JSON line
without spaces (``timestamp``, ``imu.gyro``, ``imu.accel_body``, ``position`` NED m from home,
``velocity`` NED, ``attitude`` roll/pitch/yaw, ``airspeed``). That is the lockstep.

- **Servos straight to the surfaces.** PWM 1000..2000 us -> JSBSim normalised commands: servo 1
  aileron (``(pwm - 1500) / 500``, right roll positive, as ArduPilot), servo 2 elevator and servo
  4 rudder with the sign flipped (ArduPilot: positive = nose up / nose right; JSBSim: positive
  elevator = nose down, positive rudder on this airframe = nose left), servo 3 throttle
  ``(pwm - 1000) / 1000``. ArduPlane's own controllers fly the airframe; the imitation's inner
  loops in ``sitl/jsbsim/model.py`` are not used once released.
- **Air start.** The airframe has no landing gear, so each aircraft starts airborne at its start
  pose and the mission altitude, and until the harness *releases* it (after ArduPlane is armed
  in LOITER) a launch carrier holds it in a gentle clockwise circle at cruise speed: the model's
  own bank/height/speed loops, servos ignored. ArduPlane's EKF aligns on that consistent flight.
- **One clock for the swarm.** A frame of aircraft ``i`` is answered only while its time is not
  ahead of the slowest active aircraft (seen in the last 2 s wall), so all share one sim clock;
  with ``speedup`` K > 0 the slowest is also paced at K sim seconds per wall second.
- **Truth** (one UDP datagram per aircraft every ``sample_s`` of sim time, to ``truth_port``):
  ``{"t","id","lat","lon","alt","vn","ve","roll","yaw","as","rel","ok"}``.
- **Control** (UDP ``control_port``): ``{"cmd":"release","id":N}``, ``{"cmd":"speedup","k":K}``,
  ``{"cmd":"stop"}``.
"""
from __future__ import annotations

import json
import math
import os
import select
import signal
import socket
import struct
import sys
import time
from dataclasses import dataclass

os.environ.setdefault("JSBSIM_DEBUG", "0")

from sitl.jsbsim.model import FT, G, AirframeModel  # noqa: E402

MAGIC_16 = 18458
MAGIC_32 = 29569
FRAME_16 = struct.Struct("<HHI16H")
FRAME_32 = struct.Struct("<HHI32H")
#: ArduPilot's Location offset: metres per 1e-7 degree of latitude (LOCATION_SCALING_FACTOR)
SCALE_M_PER_E7 = 0.011131884502145034
_REPLY = (b'\n{"timestamp":%.6f,"imu":{"gyro":[%.7g,%.7g,%.7g],"accel_body":[%.7g,%.7g,%.7g]},'
          b'"position":[%.4f,%.4f,%.4f],"attitude":[%.7g,%.7g,%.7g],"velocity":[%.5f,%.5f,%.5f],"airspeed":%.5f}\n')


def ned_from_home(lat: float, lon: float, home_lat: float, home_lon: float) -> tuple[float, float]:
    """North/East metres such that ArduPilot's ``home.offset(n, e)`` gives back ``lat, lon``."""
    dlat = lat - home_lat
    n = dlat * 1e7 * SCALE_M_PER_E7
    dlon = (lon - home_lon + 180.0) % 360.0 - 180.0
    e = dlon * 1e7 * SCALE_M_PER_E7 * max(0.01, math.cos(math.radians(home_lat + dlat / 2.0)))
    return n, e


@dataclass
class AircraftSpec:
    uav_id: int
    port: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float       # start altitude
    home_alt_m: float       # ArduPlane's home altitude (the scenario origin)
    yaw_deg: float
    v0_mps: float
    carrier_radius_m: float
    wind_n_mps: float = 0.0
    wind_e_mps: float = 0.0
    turbulence: float = 0.0
    seed: int = 1


class Aircraft:
    def __init__(self, spec: AircraftSpec, rate_hz: float):
        self.spec = spec
        self.rate_hz = rate_hz
        self.model = AirframeModel(spec.lat_deg, spec.lon_deg, spec.alt_amsl_m, math.radians(spec.yaw_deg), spec.v0_mps,
                                   (spec.wind_n_mps, spec.wind_e_mps), spec.turbulence, spec.seed,
                                   physics_hz=rate_hz, loop_div=max(1, int(round(rate_hz / 40.0))))
        self.model.settle(8.0)
        m = self.model
        m.airspeed_cmd_mps = spec.v0_mps
        m.alt_cmd_m = spec.alt_amsl_m
        # the carrier's circle (clockwise, right bank)
        m.bank_cmd_rad = math.atan(spec.v0_mps ** 2 / (G * spec.carrier_radius_m))
        self.f = m.f
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", spec.port))
        self.sock.setblocking(False)
        self.addr = None
        self.pending: bytes | None = None
        self.last_rx_wall = 0.0
        self.steps = 0
        self.t_s = 0.0
        self.released = False
        self.frame_rate = 0
        self.last_count = -1
        self.next_sample = 0.0
        self.healthy = True
        self.pwm = [0, 0, 0, 0]

    def _servos(self, pwm) -> None:
        f = self.f

        def norm(x):
            return max(-1.0, min(1.0, (x - 1500) / 500.0)) if x > 0 else 0.0
        f["fcs/aileron-cmd-norm"] = norm(pwm[0])
        f["fcs/elevator-cmd-norm"] = -norm(pwm[1])
        thr = max(0.0, min(1.0, (pwm[2] - 1000) / 1000.0)) if pwm[2] > 0 else 0.0
        f["fcs/throttle-cmd-norm"] = thr
        f["fcs/rudder-cmd-norm"] = -norm(pwm[3])
        self.model._throttle = thr

    def handle(self, data: bytes) -> bytes | None:
        if len(data) >= FRAME_32.size and struct.unpack_from("<H", data)[0] == MAGIC_32:
            magic, rate, count, *pwm = FRAME_32.unpack_from(data)
        elif len(data) >= FRAME_16.size and struct.unpack_from("<H", data)[0] == MAGIC_16:
            magic, rate, count, *pwm = FRAME_16.unpack_from(data)
        else:
            return None
        if rate and rate != self.frame_rate:
            self.frame_rate = rate
            self.f.set_dt(1.0 / rate)
            self.model.dt = 1.0 / rate
        if count == self.last_count:
            return self.reply()           # a resend: same state again
        self.last_count = count
        self.pwm = pwm[:4]
        if self.healthy:
            if self.released:
                self._servos(pwm)
                self.f.run()
            else:
                self.model.step(1)
            self.healthy = self.model._finite()
        self.steps += 1
        self.t_s += 1.0 / (self.frame_rate or self.rate_hz)
        return self.reply()

    def reply(self) -> bytes:
        f = self.f
        s = self.spec
        mass = f["inertia/mass-slugs"]
        ax = f["forces/fbx-total-lbs"] / mass * FT
        ay = f["forces/fby-total-lbs"] / mass * FT
        az = f["forces/fbz-total-lbs"] / mass * FT
        n, e = ned_from_home(f["position/lat-geod-deg"], f["position/long-gc-deg"], s.lat_deg, s.lon_deg)
        d = -(f["position/h-sl-meters"] - s.home_alt_m)
        if not self.healthy:
            return _REPLY % (self.t_s, 0.0, 0.0, 0.0, 0.0, 0.0, -G, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        # one JSON line, no spaces (ArduPlane's parser needs that): the format string is json.dumps's
        # output with separators (",", ":") for these keys, at a third of its cost per frame
        return _REPLY % (self.t_s, f["velocities/p-rad_sec"], f["velocities/q-rad_sec"], f["velocities/r-rad_sec"],
                         ax, ay, az, n, e, d, f["attitude/phi-rad"], f["attitude/theta-rad"], f["attitude/psi-rad"],
                         f["velocities/v-north-fps"] * FT, f["velocities/v-east-fps"] * FT,
                         f["velocities/v-down-fps"] * FT, f["velocities/vt-fps"] * FT)

    def truth(self) -> bytes:
        f = self.f
        return json.dumps({"t": round(self.t_s, 4), "id": self.spec.uav_id, "lat": f["position/lat-geod-deg"],
                           "lon": f["position/long-gc-deg"], "alt": f["position/h-sl-meters"],
                           "vn": f["velocities/v-north-fps"] * FT, "ve": f["velocities/v-east-fps"] * FT,
                           "roll": f["attitude/phi-rad"], "yaw": f["attitude/psi-rad"],
                           "as": f["velocities/vt-fps"] * FT, "rel": self.released, "ok": self.healthy,
                           "pwm": list(self.pwm)},
                          separators=(",", ":")).encode()


class PhysicsServer:
    def __init__(self, specs: list[AircraftSpec], rate_hz: float, speedup: float, truth_port: int, control_port: int,
                 sample_s: float = 0.5):
        self.aircraft = [Aircraft(s, rate_hz) for s in specs]
        self.by_sock = {a.sock.fileno(): a for a in self.aircraft}
        self.speedup = speedup
        self.sample_s = sample_s
        self.truth_addr = ("127.0.0.1", truth_port)
        self.out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.ctl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.ctl.bind(("127.0.0.1", control_port))
        self.ctl.setblocking(False)
        self.stop = False
        self.pace_t0: float | None = None    # (sim t, wall) of the pacing reference
        self.pace_wall0 = 0.0

    def _control(self) -> None:
        while True:
            try:
                data, _ = self.ctl.recvfrom(4096)
            except BlockingIOError:
                return
            try:
                msg = json.loads(data)
                cmd = msg.get("cmd")
            except (ValueError, AttributeError):
                continue
            if cmd == "release":
                for a in self.aircraft:
                    if a.spec.uav_id == msg.get("id"):
                        a.released = True
            elif cmd == "speedup":
                self.speedup = float(msg.get("k", 0.0))
                self.pace_t0 = None
            elif cmd == "stop":
                self.stop = True

    def run(self) -> None:
        socks = [a.sock for a in self.aircraft] + [self.ctl]
        half_dt = 0.5 / self.aircraft[0].rate_hz if self.aircraft else 0.0
        while not self.stop:
            now = time.monotonic()
            active = {id(a) for a in self.aircraft if now - a.last_rx_wall < 2.0}
            t_min = min((a.t_s for a in self.aircraft if id(a) in active), default=0.0)
            # pacing: the slowest may not run ahead of the wall clock times K
            limit = math.inf
            if self.speedup > 0 and active:
                if self.pace_t0 is None:
                    self.pace_t0, self.pace_wall0 = t_min, now
                limit = self.pace_t0 + (now - self.pace_wall0) * self.speedup
            served = False
            for a in self.aircraft:
                if a.pending is None:
                    continue
                if a.t_s > t_min + half_dt and id(a) in active:
                    continue     # ahead of the swarm: wait for the others
                if a.t_s > limit:
                    continue
                data, a.pending = a.pending, None
                rep = a.handle(data)
                if rep is not None and a.addr is not None:
                    try:
                        a.sock.sendto(rep, a.addr)
                    except OSError:
                        pass
                if a.t_s + 1e-9 >= a.next_sample:
                    a.next_sample += self.sample_s
                    try:
                        self.out.sendto(a.truth(), self.truth_addr)
                    except OSError:
                        pass
                served = True
            # collect new frames (wait briefly only when nothing could be served)
            timeout = 0.0 if served else 0.002
            r, _, _ = select.select(socks, [], [], timeout)
            for s in r:
                if s is self.ctl:
                    self._control()
                    continue
                a = self.by_sock[s.fileno()]
                while True:
                    try:
                        data, addr = s.recvfrom(512)
                    except BlockingIOError:
                        break
                    a.pending, a.addr = data, addr     # only the newest frame matters
                    a.last_rx_wall = time.monotonic()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    with open(argv[0]) as f:
        cfg = json.load(f)
    specs = [AircraftSpec(**a) for a in cfg["aircraft"]]
    srv = PhysicsServer(specs, float(cfg["rate_hz"]), float(cfg.get("speedup", 0.0)), int(cfg["truth_port"]),
                        int(cfg["control_port"]), float(cfg.get("sample_s", 0.5)))

    def _stop(signum, frame):  # noqa: ARG001
        srv.stop = True
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    print(f"physics: {len(specs)} JSBSim aircraft at {cfg['rate_hz']} Hz ready", flush=True)
    srv.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
