"""PX4 fixed-wing offboard setpoints and modes: pure functions (no I/O), SI units, NED.

See :mod:`companion.autopilot.px4` for what is sent and why (measured on PX4 v1.15.4 SIH)."""
from __future__ import annotations

import math

from ..law.geometry import wrap_pi

OFFBOARD_MAIN_MODE = 6
PX4_MAIN_MODES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED",
                  8: "RATTITUDE", 9: "SIMPLE", 10: "TERMINATION"}
PX4_AUTO_SUB_MODES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND", 8: "FOLLOW_TARGET",
                      9: "PRECLAND", 10: "VTOL_TAKEOFF"}
#: COM_OBL_RC_ACT values (PX4 1.15 parameter reference): what PX4 does after offboard loss
OBL_ACTIONS = {0: "Position mode", 1: "Altitude mode", 2: "Manual", 3: "Return", 4: "Land", 5: "Hold",
               6: "Terminate", 7: "Disarm"}
#: PX4 fixed-wing offboard takes the lateral acceleration with the wrong sign before this version
#: (measured on 1.15.4; fixed upstream in 04af7db228, 2026): it is then sent mirrored.
LATERAL_ACCEL_MIRRORED_BEFORE = (1, 16, 0)
#: the reference course is kept this close to the measured course (no wind-up in a saturated turn)
COURSE_REF_MAX_ERR_RAD = math.radians(20.0)
#: a gap in the autopilot clock longer than this restarts the reference course
COURSE_REF_MAX_DT_S = 0.5
#: below this ground speed the tangent uses this speed (PX4 needs a non-zero tangent)
MIN_TANGENT_SPEED_MPS = 5.0


def lateral_accel_mirrored(version: tuple[int, int, int]) -> bool:
    """Whether this PX4 version needs the lateral acceleration mirrored."""
    return tuple(version) < LATERAL_ACCEL_MIRRORED_BEFORE


def px4_mode_name(custom_mode: int) -> str:
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    name = PX4_MAIN_MODES.get(main, f"MODE{main}")
    if main == 4:
        name += "." + PX4_AUTO_SUB_MODES.get(sub, str(sub))
    return name


def is_offboard(custom_mode: int) -> bool:
    return (custom_mode >> 16) & 0xFF == OFFBOARD_MAIN_MODE


def path_setpoint(north_m: float, east_m: float, down_m: float, theta_ref_rad: float, speed_mps: float,
                  omega_radps: float, mirrored: bool, lookahead_m: float = 0.0):
    """((n, e, d), (vn, ve, vd), (an, ae, ad)): the path point (the given position moved
    ``lookahead_m`` along the tangent: the same line), its tangent and its curvature feed-forward
    for a turn at ``omega_radps`` (math sign: > 0 turns left) along course ``theta_ref_rad``
    (math angle, CCW from East). NED, SI."""
    chi = math.pi / 2.0 - theta_ref_rad          # NED course, clockwise from North
    v = max(speed_mps, MIN_TANGENT_SPEED_MPS) if math.isfinite(speed_mps) else MIN_TANGENT_SPEED_MPS
    w = omega_radps if math.isfinite(omega_radps) else 0.0
    north_m += lookahead_m * math.cos(chi)
    east_m += lookahead_m * math.sin(chi)
    vel = (v * math.cos(chi), v * math.sin(chi), 0.0)
    # left normal of the NED course chi: (sin chi, -cos chi)
    a = v * w
    acc = (a * math.sin(chi), -a * math.cos(chi), 0.0)
    if mirrored:
        acc = (-acc[0], -acc[1], 0.0)
    return (north_m, east_m, down_m), vel, acc


class CourseReference:
    """``theta_ref``: the law's ``omega`` integrated on the autopilot clock, held within
    :data:`COURSE_REF_MAX_ERR_RAD` of the measured course. Pure."""

    def __init__(self):
        self.theta_rad: float | None = None
        self.t_s: float | None = None

    def reset(self) -> None:
        self.theta_rad = self.t_s = None

    def update(self, t_s: float, course_rad: float, omega_radps: float) -> float:
        if self.theta_rad is None or self.t_s is None or not 0.0 < t_s - self.t_s <= COURSE_REF_MAX_DT_S:
            self.theta_rad = course_rad
        else:
            self.theta_rad = wrap_pi(self.theta_rad + omega_radps * (t_s - self.t_s))
        err = wrap_pi(self.theta_rad - course_rad)
        if abs(err) > COURSE_REF_MAX_ERR_RAD:
            self.theta_rad = wrap_pi(course_rad + math.copysign(COURSE_REF_MAX_ERR_RAD, err))
        self.t_s = t_s
        return self.theta_rad


def mavsdk_uri(uri: str) -> str:
    """``udpin:HOST:PORT`` (pymavlink style) or ``udpin://HOST:PORT`` (MAVSDK) -> MAVSDK's form."""
    u = uri.strip()
    for kind in ("udpin", "udpout", "tcpin", "tcpout", "serial"):
        if u.startswith(kind + ":") and not u.startswith(kind + "://"):
            return f"{kind}://{u[len(kind) + 1:]}"
    return u
