"""companion.geo: ENU <-> geodetic round trips and heading conversions."""
import math

import pytest

from companion.geo import enu_from_geodetic, geodetic_from_enu, theta_to_yaw, wrap_pi, yaw_to_theta
from companion.scenario import Origin

ORIGIN = Origin(47.397742, 8.545594, 488.0)


@pytest.mark.parametrize("e,n,u", [(0, 0, 0), (1000, 0, 50), (0, -2500, 100), (-3000, 1600, 0), (4000, 4000, 10)])
def test_that_enu_round_trips_to_the_millimetre(e, n, u):
    lat, lon, alt = geodetic_from_enu(e, n, u, ORIGIN)
    e2, n2, u2 = enu_from_geodetic(lat, lon, alt, ORIGIN)
    assert (e2, n2, u2) == pytest.approx((e, n, u), abs=1e-3)


def test_that_one_degree_of_latitude_is_about_111_km():
    _, n, _ = enu_from_geodetic(ORIGIN.lat_deg + 1.0, ORIGIN.lon_deg, ORIGIN.alt_m, ORIGIN)
    assert 111_000 < n < 111_400


def test_that_east_grows_with_longitude_and_shrinks_with_latitude():
    e, n, _ = enu_from_geodetic(ORIGIN.lat_deg, ORIGIN.lon_deg + 0.01, ORIGIN.alt_m, ORIGIN)
    assert n == pytest.approx(0.0, abs=1e-6)
    assert e == pytest.approx(0.01 * math.pi / 180 * 6_389_000 * math.cos(math.radians(ORIGIN.lat_deg)), rel=2e-3)


def test_that_flat_earth_matches_pymap3d_over_five_km():
    pymap3d = pytest.importorskip("pymap3d")
    lat, lon, alt = geodetic_from_enu(3000.0, -4000.0, 100.0, ORIGIN)
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt, ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)
    assert e == pytest.approx(3000.0, abs=2.5)
    assert n == pytest.approx(-4000.0, abs=2.5)


@pytest.mark.parametrize("yaw_deg,theta_deg", [(0, 90), (90, 0), (180, -90), (270, 180), (-90, 180), (45, 45)])
def test_that_yaw_and_theta_convert_both_ways(yaw_deg, theta_deg):
    th = yaw_to_theta(math.radians(yaw_deg))
    assert math.cos(th - math.radians(theta_deg)) == pytest.approx(1.0)
    assert -math.pi <= th < math.pi          # the project's one convention (companion.geometry)
    yaw = theta_to_yaw(math.radians(theta_deg))
    assert math.cos(yaw - math.radians(yaw_deg)) == pytest.approx(1.0)


def test_that_wrap_pi_stays_in_range():
    for a in [-10, -math.pi, 0, math.pi, 3 * math.pi, 7.5]:
        w = wrap_pi(a)
        assert -math.pi <= w < math.pi          # the project's one convention (companion.geometry)
        assert math.cos(w - a) == pytest.approx(1.0)
