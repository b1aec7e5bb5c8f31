"""A scripted ArduPlane stand-in on 127.0.0.1 UDP for the companion's intake tests and fuzzers.

It speaks just enough MAVLink 2 (pymavlink) to take a companion through its start-up: HEARTBEAT
(fixed wing, ArduPilot, armed, ``mode``) at ``heartbeat_hz``, GLOBAL_POSITION_INT and ATTITUDE at
``rate_hz`` for an aircraft flying a straight line at ``speed_mps``, PARAM_VALUE for the
parameters asked for, COMMAND_ACK ACCEPTED for every command (DO_SET_MODE changes ``mode``). Its
clock (``time_boot_ms``) runs at ``clock_rate`` times the wall clock. Everything received is kept
in :attr:`received` as ``(wall_s, time_boot_s, message)``.

The companion connects with ``udpout:127.0.0.1:PORT``; :meth:`inject` sends raw bytes from the
same socket (so from the locked autopilot's address), :meth:`inject_from_other` from another one.
No flight dynamics: the JSBSim SITL (``sitl/jsbsim``) is the real thing; this drives input paths.
"""
from __future__ import annotations

import math
import os
import socket
import threading
import time

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from companion.geo import geodetic_from_enu  # noqa: E402

GUIDED, LOITER = 15, 12
DEFAULT_PARAMS = {"ROLL_LIMIT_DEG": 45.0, "AIRSPEED_MIN": 12.0, "AIRSPEED_MAX": 30.0, "WP_LOITER_RAD": 100.0}


class _Origin:
    def __init__(self, lat_deg: float, lon_deg: float):
        self.lat_deg, self.lon_deg, self.alt_m = lat_deg, lon_deg, 0.0


class ScriptedAutopilot:
    def __init__(self, origin_lat_deg: float = 47.0, origin_lon_deg: float = 8.0, sysid: int = 1,
                 start_xy_m: tuple[float, float] = (700.0, 0.0), course_rad: float = math.pi / 2,
                 speed_mps: float = 18.0, rate_hz: float = 10.0, heartbeat_hz: float = 4.0, mode: int = GUIDED,
                 params: dict | None = None, clock_rate: float = 1.0, junk_before_telemetry: bytes | None = None):
        self.origin = _Origin(origin_lat_deg, origin_lon_deg)
        self.sysid = sysid
        self.x0, self.y0 = start_xy_m
        self.course, self.speed = course_rad, speed_mps
        self.rate_hz, self.heartbeat_hz = rate_hz, heartbeat_hz
        self.mode = mode
        self.params = dict(DEFAULT_PARAMS if params is None else params)
        self.clock_rate = clock_rate
        self.junk = junk_before_telemetry
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.005)
        self.other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.other.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.enc = mav.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.client: tuple[str, int] | None = None
        self.received: list[tuple[float, float, object]] = []
        self.positions_sent = 0
        self.genuine_t_ms: list[int] = []     # time_boot_ms of every genuine GLOBAL_POSITION_INT sent
        self.lock = threading.Lock()
        self.wall0 = time.monotonic()
        self.t_offset_s = 0.0          # added to the clock (a reboot sets it so the clock restarts)
        self.telemetry = True          # False: silent (a cut downlink)
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, name="scripted-autopilot", daemon=True)

    # ------------------------------------------------------------------ control
    @property
    def uri(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def start(self) -> "ScriptedAutopilot":
        self._th.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._th.is_alive():
            self._th.join(2.0)
        self.sock.close()
        self.other.close()

    def __enter__(self) -> "ScriptedAutopilot":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def t_s(self) -> float:
        """The autopilot clock (time_boot_ms / 1000)."""
        return (time.monotonic() - self.wall0) * self.clock_rate + self.t_offset_s

    def reboot(self, boot_s: float = 1.0) -> None:
        """The clock restarts at ``boot_s``; the aircraft keeps flying."""
        self.t_offset_s -= self.t_s() - boot_s

    def xy(self, t: float | None = None) -> tuple[float, float]:
        t = (time.monotonic() - self.wall0) * self.clock_rate if t is None else t
        return (self.x0 + self.speed * t * math.cos(self.course), self.y0 + self.speed * t * math.sin(self.course))

    def inject(self, data: bytes) -> None:
        """Raw bytes from the autopilot's own address (what a forger on the same link sends)."""
        if self.client is not None:
            self.sock.sendto(data, self.client)

    def inject_from_other(self, data: bytes) -> None:
        if self.client is not None:
            self.other.sendto(data, self.client)

    def received_of(self, mtype: str) -> list[tuple[float, float, object]]:
        with self.lock:
            return [r for r in self.received if r[2].get_type() == mtype]

    # ------------------------------------------------------------------ frames
    def heartbeat_frame(self, mode: int | None = None) -> bytes:
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_SAFETY_ARMED
        return self.enc.heartbeat_encode(mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
                                         self.mode if mode is None else mode, mav.MAV_STATE_ACTIVE).pack(self.enc)

    def position_frame(self, t_s: float | None = None, xy: tuple[float, float] | None = None) -> bytes:
        t = self.t_s() if t_s is None else t_s
        x, y = self.xy() if xy is None else xy
        lat, lon, _ = geodetic_from_enu(x, y, 0.0, self.origin)
        vn, ve = self.speed * math.sin(self.course), self.speed * math.cos(self.course)
        hdg = int(round(math.degrees(math.atan2(ve, vn)) * 100)) % 36000
        return self.enc.global_position_int_encode(int(t * 1000) & 0xFFFFFFFF, int(round(lat * 1e7)),
                                                   int(round(lon * 1e7)), 100_000, 100_000, int(vn * 100),
                                                   int(ve * 100), 0, hdg).pack(self.enc)

    def attitude_frame(self) -> bytes:
        yaw = math.atan2(math.cos(self.course), math.sin(self.course))   # NED yaw of the course
        return self.enc.attitude_encode(int(self.t_s() * 1000) & 0xFFFFFFFF, 0.0, 0.0, yaw, 0, 0, 0).pack(self.enc)

    # ------------------------------------------------------------------ loop
    def _send(self, data: bytes) -> None:
        if self.client is not None:
            try:
                self.sock.sendto(data, self.client)
            except OSError:
                pass

    def _run(self) -> None:
        parser = mav.MAVLink(None)
        parser.robust_parsing = True
        next_hb = next_tel = time.monotonic()
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65535)
                self.client = addr
                for m in parser.parse_buffer(data) or []:
                    if m.get_type() != "BAD_DATA":
                        self._handle(m)
            except (socket.timeout, BlockingIOError):
                pass
            except OSError:
                if self._stop.is_set():
                    return
            now = time.monotonic()
            if now >= next_hb:
                next_hb = max(next_hb + 1.0 / self.heartbeat_hz, now)
                if self.telemetry:
                    self._send(self.heartbeat_frame())
            if now >= next_tel:
                next_tel = max(next_tel + 1.0 / (self.rate_hz * self.clock_rate), now)
                if self.telemetry:
                    if self.junk is not None:
                        self._send(self.junk)
                    t = self.t_s()
                    self._send(self.position_frame(t))
                    self.genuine_t_ms.append(int(t * 1000) & 0xFFFFFFFF)
                    self.positions_sent += 1
                    self._send(self.attitude_frame())

    def _handle(self, m) -> None:
        with self.lock:
            self.received.append((time.monotonic(), self.t_s(), m))
        t = m.get_type()
        if t == "PARAM_REQUEST_READ":
            name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
            name = name.rstrip("\x00")
            if name in self.params:
                self._send(self.enc.param_value_encode(name.encode(), self.params[name],
                                                       mav.MAV_PARAM_TYPE_REAL32, len(self.params), 0).pack(self.enc))
        elif t in ("COMMAND_LONG", "COMMAND_INT"):
            if m.command == mav.MAV_CMD_DO_SET_MODE:
                self.mode = int(m.param2)
            self._send(self.enc.command_ack_encode(m.command, mav.MAV_RESULT_ACCEPTED, 0, 0, m.get_srcSystem(),
                                                   m.get_srcComponent()).pack(self.enc))
