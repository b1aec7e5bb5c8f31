"""Parameters refuse what cannot fly, naming the field."""
import pytest

from companion.law.params import ConfigError, LawParams
from tests.helpers import PAPER_AIRFRAME, PAPER_CIRCLE


def _err(airframe=None, circle=None, coordination=None) -> str:
    with pytest.raises(ConfigError) as exc:
        LawParams.from_dicts({**PAPER_AIRFRAME, **(airframe or {})}, {**PAPER_CIRCLE, **(circle or {})},
                             coordination)
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_that_a_circle_smaller_than_the_loiter_radius_is_refused():
    assert _err(circle={"radius_m": 80.0}).startswith("circle.radius_m:")


def test_that_a_cruise_speed_outside_the_bounds_is_refused():
    assert _err(airframe={"v_c_mps": 13.0}).startswith("airframe.v_c_mps:")


@pytest.mark.parametrize("key", ["v_min_mps", "omega_max_radps", "r_uav_m"])
def test_that_non_positive_values_are_refused(key):
    assert _err(airframe={key: 0.0}).startswith(f"airframe.{key}:")


def test_that_unknown_keys_are_refused_with_the_known_ones_listed():
    msg = _err(coordination={"clearence_c": 2.0})
    assert msg.startswith("coordination.clearence_c: unknown key")
    assert "clearance_c" in msg


def test_that_c_must_exceed_one():
    assert _err(coordination={"clearance_c": 1.0}).startswith("coordination.clearance_c:")


def test_that_a_safety_distance_below_contact_is_refused():
    assert _err(coordination={"safety_distance_m": 2.0}).startswith("coordination.safety_distance_m:")


def test_that_strings_and_nan_are_refused():
    assert _err(airframe={"v_max_mps": "fast"}).startswith("airframe.v_max_mps:")
    assert _err(airframe={"v_max_mps": float("nan")}).startswith("airframe.v_max_mps:")


def test_that_params_are_frozen():
    p = LawParams.from_dicts(PAPER_AIRFRAME, PAPER_CIRCLE)
    with pytest.raises(Exception):
        p.r_l_m = 3.0


def test_that_the_nominal_turn_fraction_is_a_fraction_and_sets_r_l():
    assert LawParams.from_dicts(PAPER_AIRFRAME, PAPER_CIRCLE).r_l_m == pytest.approx(125.0)   # default 0.8
    assert _err(coordination={"nominal_turn_fraction": 1.2}).startswith("coordination.nominal_turn_fraction:")
    assert _err(coordination={"nominal_turn_fraction": 0}).startswith("coordination.nominal_turn_fraction:")


def test_that_the_direct_join_switch_takes_true_or_false_only():
    for bad in ("yes", 1, 0.0, None):
        msg = _err(coordination={"strategy": "fast", "fast_direct_join": bad})
        assert msg.startswith("coordination.fast_direct_join: must be true or false"), msg
    on = LawParams.from_dicts(PAPER_AIRFRAME, PAPER_CIRCLE, {"strategy": "fast"})
    off = LawParams.from_dicts(PAPER_AIRFRAME, PAPER_CIRCLE, {"strategy": "fast", "fast_direct_join": False})
    assert on.coordination.fast_direct_join is True and off.coordination.fast_direct_join is False
