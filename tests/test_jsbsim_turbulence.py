"""The JSBSim airframe restarted after its hidden settle in wind with turbulence stays a flying
aircraft: the fault campaign's gust seed 12 (turbulence 3, seed 12001, a 5 m/s wind from 84 deg)
diverged to 1e26 m/s within 0.1 s of the restart before the settle was flown in the mean wind only."""
import math

import pytest

from companion.geo import geodetic_from_enu

jsbsim = pytest.importorskip("jsbsim")


class _Origin:
    lat_deg, lon_deg, alt_m = 47.397742, 8.545594, 488.0


@pytest.mark.parametrize("seed,yaw_rad", [(12001, math.pi / 2 + 0.7869407352577129), (12001, 0.3), (7003, 2.0)])
def test_restart_after_settle_in_turbulence_keeps_flying(seed, yaw_rad):
    from sitl.jsbsim.model import AirframeModel
    lat, lon, alt = geodetic_from_enu(-868.18, 39.31, 100.0, _Origin())
    w, frm = 5.0, math.radians(84.0)
    m = AirframeModel(lat, lon, alt, yaw_rad, 18.0, (-w * math.cos(frm), -w * math.sin(frm)), 3.0, seed)
    m.settle(15.0)
    speeds = []
    for _ in range(20 * 10):              # 20 s at 10 Hz
        m.step(12)
        s = m.state()
        speeds.append(math.hypot(s.vn_mps, s.ve_mps))
        assert m.healthy
    assert max(speeds) < 40.0 and min(speeds) > 5.0, (min(speeds), max(speeds))
    assert abs(m.state().alt_amsl_m - alt) < 30.0
