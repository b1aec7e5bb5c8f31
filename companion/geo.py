"""Geodesy helpers: local East-North-Up metres about a geographic origin <-> latitude/longitude.

Pure functions, no I/O. A flat earth with the WGS84 radii of curvature (meridian ``R_N`` and
prime vertical ``R_E`` at the origin's latitude; East scaled by the cosine of the mean latitude
of the two points): a curvilinear map, so ground distances
are right to about 0.1 % within 5 km; it differs from a tangent-plane ENU (pymap3d) by up to 2 m
at 5 km (the Earth's curvature), and the two directions invert each other exactly. ``origin`` is anything with ``lat_deg``, ``lon_deg``
and ``alt_m`` (``alt_m`` AMSL); ``u_m`` is height above the origin.

Headings: ``theta`` is the math angle (radians counter-clockwise from East) the law uses;
``yaw`` is the aviation angle (radians clockwise from North) MAVLink uses.
``theta = pi/2 - yaw``, both wrapped to ``[-pi, pi)``.
"""
from __future__ import annotations

import math
from typing import Any

from .law.geometry import wrap_pi  # one angle convention project-wide: [-pi, pi)

#: WGS84 semi-major axis (m) and first eccentricity squared
WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3


def _radii_m(lat_deg: float) -> tuple[float, float]:
    """(meridian radius R_N, prime-vertical radius R_E) in metres at ``lat_deg``."""
    s = math.sin(math.radians(lat_deg))
    w = 1.0 - WGS84_E2 * s * s
    r_e = WGS84_A_M / math.sqrt(w)
    r_n = WGS84_A_M * (1.0 - WGS84_E2) / (w * math.sqrt(w))
    return r_n, r_e


def enu_from_geodetic(lat_deg: float, lon_deg: float, alt_m: float, origin: Any) -> tuple[float, float, float]:
    """Metres (East, North, Up) of a geodetic point (alt_m AMSL) from ``origin``."""
    r_n, r_e = _radii_m(origin.lat_deg)
    h = origin.alt_m
    dlon = (lon_deg - origin.lon_deg + 180.0) % 360.0 - 180.0
    n_m = math.radians(lat_deg - origin.lat_deg) * (r_n + h)
    e_m = math.radians(dlon) * (r_e + h) * math.cos(math.radians(0.5 * (lat_deg + origin.lat_deg)))
    return e_m, n_m, alt_m - origin.alt_m


def geodetic_from_enu(e_m: float, n_m: float, u_m: float, origin: Any) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_m AMSL) of the point ``e_m`` East, ``n_m`` North, ``u_m`` above ``origin``."""
    r_n, r_e = _radii_m(origin.lat_deg)
    h = origin.alt_m
    lat = origin.lat_deg + math.degrees(n_m / (r_n + h))
    lon = origin.lon_deg + math.degrees(e_m / ((r_e + h) * math.cos(math.radians(0.5 * (lat + origin.lat_deg)))))
    lon = (lon + 180.0) % 360.0 - 180.0
    return lat, lon, origin.alt_m + u_m


def yaw_to_theta(yaw_rad: float) -> float:
    """Aviation yaw (clockwise from North) -> math heading (counter-clockwise from East), wrapped."""
    return wrap_pi(math.pi / 2.0 - yaw_rad)


def theta_to_yaw(theta_rad: float) -> float:
    """Math heading (counter-clockwise from East) -> aviation yaw (clockwise from North), wrapped."""
    return wrap_pi(math.pi / 2.0 - theta_rad)
