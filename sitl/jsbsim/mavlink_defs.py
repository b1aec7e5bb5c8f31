"""What the imitation ArduPlane's MAVLink face says and how: stream intervals, version, MAVFTP
codes, the banner, and small helpers shared by its parts."""
from __future__ import annotations

import math
import os
import time

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402


REMOTE_TTL_S = 10.0
#: remotes served at once (each sent within REMOTE_TTL_S); beyond, newcomers are ignored, logged
MAX_REMOTES = 64
MAX_DATAGRAMS_PER_POLL = 64

M = mavlink
#: telemetry intervals with no stream parameter, seconds of sim time (None: only on request).
#: The others come from the ``MAV1_*`` stream-rate parameters (1 Hz by default, as ArduPlane 4.7).
DEFAULT_INTERVALS: dict[int, float | None] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 1.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: None,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: None,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: None,
}
#: what ArduPlane 4.7 reports as its version (4.7.0, FIRMWARE_VERSION_TYPE_DEV)
FLIGHT_SW_VERSION = 0x04070000
#: MAVFTP opcodes and NAK error codes used here
FTP_TERMINATE, FTP_RESET, FTP_LIST, FTP_OPEN_RO, FTP_ACK, FTP_NAK = 1, 2, 3, 4, 128, 129
FTP_ERR_FAIL, FTP_ERR_INVALID_SIZE, FTP_ERR_EOF, FTP_ERR_NOT_FOUND = 1, 3, 6, 10
#: the banner each new listener gets (longer than one STATUSTEXT: sent in MAVLink 2 chunks)
BANNER = "ArduPlane V4.7.0 imitation: orbit_trainer on JSBSim (sitl.jsbsim); not the real autopilot"

ORB_STATES = ("INITIAL_LOITER", "CRUISE", "COLLISION_AVOIDANCE", "FINAL_APPROACH", "ON_CIRCLE")


class _Parser:
    __slots__ = ("mav", "last_wall")

    def __init__(self) -> None:
        self.mav = mavlink.MAVLink(None)
        self.mav.robust_parsing = True
        self.last_wall = time.monotonic()


def _finite(*values: float) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def _clamp_int(v: float, lo: int, hi: int) -> int:
    if not math.isfinite(v):
        return 0
    return int(max(lo, min(hi, round(v))))

