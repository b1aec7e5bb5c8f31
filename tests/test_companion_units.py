"""Unit tests of the companion's pure parts: setpoints, configuration, URIs."""
import math

import pytest

from companion.autopilot.link import parse_autopilot_uri
from companion.law.params import ConfigError
from companion.autopilot.setpoints import (ATTITUDE_TYPE_MASK, Periodic, SpeedGate, bank_for_course_rate, clamp_bank,
                                 course_and_speed, right_loiter_centre, roll_of_quaternion, roll_quaternion)
from companion.vehicle import parse_vehicle_config

G = 9.80665


def swarm(**over):
    d = {"swarm": {"name": "t"},
         "mission": {"circle_lat_deg": 47.0, "circle_lon_deg": 8.0, "radius_m": 400.0, "alt_m": 100.0},
         "airframe": {"v_c_mps": 18.0, "v_min_mps": 15.0, "v_max_mps": 22.0, "omega_max_radps": 0.15, "r_uav_m": 2.0},
         "coordination": {"clearance_c": 2.0},
         "peers": {"uri": "relay:127.0.0.1:14600"},
         "guidance": {"rate_hz": 10},
         "vehicles": [{"id": 1, "autopilot": "udpout:127.0.0.1:5760"}, {"id": 2, "autopilot": "udpout:127.0.0.1:5770"}]}
    d.update(over)
    return d


def test_that_a_right_turn_is_a_positive_bank_of_the_coordinated_turn_formula():
    # GIVEN 20 m/s ground speed, a clockwise (right) turn at 0.1 rad/s
    phi = bank_for_course_rate(20.0, -0.1)
    # THEN right wing down, atan(v omega / g)
    assert phi == pytest.approx(math.atan(2.0 / G))
    assert bank_for_course_rate(20.0, 0.1) == pytest.approx(-phi)
    # crab makes the needed bank larger (cos < 1)
    assert bank_for_course_rate(20.0, -0.1, math.radians(20)) > phi


def test_that_bank_is_clamped_and_non_finite_becomes_level():
    assert clamp_bank(1.0, math.radians(30)) == pytest.approx(math.radians(30))
    assert clamp_bank(-1.0, math.radians(30)) == pytest.approx(-math.radians(30))
    assert clamp_bank(float("nan"), 0.5) == 0.0
    assert bank_for_course_rate(float("nan"), -0.1) == 0.0


def test_that_the_quaternion_is_roll_only_and_round_trips():
    for deg in (-40, -5, 0, 12.5, 35):
        q = roll_quaternion(math.radians(deg))
        assert q[2] == 0.0 and q[3] == 0.0
        assert math.isclose(sum(c * c for c in q), 1.0)
        assert roll_of_quaternion(q) == pytest.approx(math.radians(deg))
    assert ATTITUDE_TYPE_MASK == 128 + 64 + 4 + 2


def test_that_course_is_the_math_angle_of_the_ground_velocity():
    assert course_and_speed(0.0, 10.0) == pytest.approx((0.0, 10.0))          # East
    assert course_and_speed(10.0, 0.0)[0] == pytest.approx(math.pi / 2)       # North
    cx, cy = right_loiter_centre(0.0, 0.0, 0.0, 100.0)                        # heading East: centre South
    assert (cx, cy) == pytest.approx((0.0, -100.0))


def test_that_speed_is_sent_on_change_beyond_the_deadband_only():
    g = SpeedGate(0.5)
    assert g.due(18.0, 0.0) == 18.0
    assert g.due(18.3, 0.1) is None
    assert g.due(18.7, 0.2) == 18.7
    g.refused(0.3)
    assert g.due(18.7, 1.0) is None          # held off after a refusal
    assert g.due(18.7, 2.4) == 18.7          # then retried


def test_that_periodic_fires_once_per_period_and_restarts_when_the_clock_goes_back():
    p = Periodic(10.0)
    assert p.due(0.0) and not p.due(5.0) and p.due(10.0)
    assert p.due(-100.0)


def test_that_a_swarm_file_gives_each_vehicle_its_config():
    c = parse_vehicle_config(swarm(), 2)
    assert c.vehicle_id == 2 and c.autopilot_uri == "udpout:127.0.0.1:5770"
    assert c.peers.swarm_ids == (1, 2)
    assert c.params.r_l_m == pytest.approx(150.0)   # 18 / (0.8 * 0.15): planned at the nominal rate
    assert c.params.circle.center_m == (0.0, 0.0)


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d["airframe"].update(bogus=1), "airframe.bogus"),
    (lambda d: d["mission"].pop("alt_m"), "mission.alt_m"),
    (lambda d: d["guidance"].update(rate_hz=50), "guidance.rate_hz"),
    (lambda d: d["guidance"].update(max_bank_deg=10), "guidance.max_bank_deg"),
    (lambda d: d["peers"].update(uri="tcp:nowhere"), "peers.uri"),
    (lambda d: d["peers"].update(signing_key_hex="abc"), "peers.signing_key_hex"),
    (lambda d: d["vehicles"][0].update(autopilot="bogus"), "vehicles[0].autopilot"),   # which vehicle
    (lambda d: d.update(extra=1), "extra"),
])
def test_that_bad_configs_are_refused_naming_the_field(mutate, field):
    d = swarm()
    mutate(d)
    with pytest.raises(ConfigError) as e:
        parse_vehicle_config(d, 1)
    assert e.value.field_path == field
    assert "\n" not in str(e.value)


def test_that_a_swarm_file_needs_a_known_id():
    with pytest.raises(ConfigError):
        parse_vehicle_config(swarm(), None)
    with pytest.raises(ConfigError):
        parse_vehicle_config(swarm(), 7)


@pytest.mark.parametrize("uri, kind", [("udpin:0.0.0.0:14550", "udpin"), ("udpout:127.0.0.1:5760", "udpout"),
                                       ("tcp:10.0.0.2:5760", "tcp"), ("/dev/ttyAMA0,921600", "serial")])
def test_that_mavproxy_style_uris_parse(uri, kind):
    assert parse_autopilot_uri(uri).kind == kind
    assert parse_autopilot_uri("/dev/ttyAMA0,921600").baud == 921600


@pytest.mark.parametrize("uri", ["udp", "udpout:host", "tcp:h:0", "/dev/ttyS0,fast", "http://x"])
def test_that_bad_uris_are_refused(uri):
    with pytest.raises(ConfigError):
        parse_autopilot_uri(uri)
