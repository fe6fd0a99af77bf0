"""The environment model: validation, normalisation and the documented direction of each effect."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from grammargrasp.environment import DEFAULT_FRICTION_MODEL, Environment, FrictionModel
from grammargrasp.errors import InputError


def test_reference_conditions_give_factor_one():
    m = DEFAULT_FRICTION_MODEL
    assert Environment(m.rh_ref, m.t_ref, 0.0).friction_factor == pytest.approx(1.0, abs=1e-12)


def test_humidity_raises_friction_up_to_the_peak_then_lowers_it():
    f = [Environment(rh, 20.0, 0.0).friction_factor for rh in (0.0, 30.0, 60.0, 80.0, 100.0)]
    assert f[0] < f[1] < f[2]  # rises mildly up to rh_peak = 60 %
    assert f[2] > f[3] > f[4]  # a water film lubricates beyond it
    assert f[2] / f[0] == pytest.approx(1.0 + DEFAULT_FRICTION_MODEL.a_h, rel=1e-9)


def test_temperature_softens_and_irradiance_heats():
    cold, warm = Environment(50, 0.0, 0.0), Environment(50, 40.0, 0.0)
    assert warm.friction_factor < cold.friction_factor
    sunny = Environment(50, 20.0, 1000.0)
    heated = Environment(50, 20.0 + DEFAULT_FRICTION_MODEL.k_irr * 1000.0, 0.0)
    assert sunny.friction_factor == pytest.approx(heated.friction_factor, rel=1e-12)


@pytest.mark.parametrize("field,value", [
    ("relative_humidity", -1.0), ("relative_humidity", 101.0), ("temperature", float("nan")),
    ("irradiance", float("inf")), ("irradiance", -5.0), ("gravity", -9.81), ("gravity", 100.0),
    ("temperature", "warm"), ("gravity", True),
])
def test_bad_values_name_the_field(field, value):
    with pytest.raises(InputError, match=field):
        Environment(**{field: value})


def test_frozen_vector_round_trip_and_parse():
    env = Environment(35.0, 25.0, 400.0, 3.7)
    with pytest.raises(dataclasses.FrozenInstanceError):
        env.temperature = 30.0  # type: ignore[misc]
    np.testing.assert_array_equal(env.vector, [35.0, 25.0, 400.0])
    assert Environment.from_vector(env.vector, gravity=3.7) == env
    assert Environment.parse("rh=35,t=25,irr=400,g=3.7") == env
    assert Environment.parse("g=0").gravity == 0.0
    with pytest.raises(InputError):
        Environment.parse("humidity=30")
    with pytest.raises(InputError):
        Environment.parse("rh=wet")
    assert set(env.to_dict()) >= {"relative_humidity_pct", "temperature_C", "irradiance_W_m2", "gravity_m_s2"}


def test_model_validation():
    with pytest.raises(InputError, match="a_h"):
        FrictionModel(a_h=-0.1)
    with pytest.raises(InputError, match="rh_peak"):
        FrictionModel(rh_peak=0.0)


@given(st.floats(0, 100), st.floats(-40, 80), st.floats(0, 1500))
def test_factor_is_finite_and_guarded(rh, t, irr):
    f = Environment(rh, t, irr).friction_factor
    m = DEFAULT_FRICTION_MODEL
    assert math.isfinite(f) and m.factor_min <= f <= m.factor_max
