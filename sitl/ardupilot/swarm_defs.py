"""The ArduPlane SITL harness's constants and records (truth, one vehicle's link state)."""
from __future__ import annotations

import os
import threading
from dataclasses import dataclass, field
from pathlib import Path

os.environ["MAVLINK20"] = "1"

from .launcher import ArduPlaneProcess  # noqa: E402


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
