from __future__ import annotations

import math

import numpy as np
import pytest

from bridge.errors import ConfigError
from vehicle_model import CurrentField


def test_uniform_current_is_the_same_everywhere() -> None:
    c = CurrentField(0.2, -0.1)
    assert c.is_uniform
    cn, ce = c.velocity_ne(np.array([0.0, 500.0]), np.array([0.0, -300.0]), 1000.0)
    np.testing.assert_array_equal(cn, [0.2, 0.2])
    np.testing.assert_array_equal(ce, [-0.1, -0.1])


def test_gradient_shears_the_current_with_position() -> None:
    c = CurrentField(0.0, 0.1, gradient_per_s=((0.0, 0.0), (0.001, 0.0)))
    assert not c.is_uniform
    _, ce = c.velocity_ne(np.array([0.0, 100.0]), np.zeros(2), 0.0)
    np.testing.assert_allclose(ce, [0.1, 0.2])


def test_tidal_current_turns_with_its_period_and_keeps_its_strength() -> None:
    c = CurrentField(0.3, 0.0, tidal_period_s=1200.0)
    assert c.uniform_at(0.0) == pytest.approx((0.3, 0.0))
    assert c.uniform_at(300.0) == pytest.approx((0.0, 0.3), abs=1e-12)  # a quarter period: to the east
    assert math.hypot(*c.uniform_at(777.0)) == pytest.approx(0.3)


def test_the_one_point_velocity_is_the_batched_velocity() -> None:
    c = CurrentField(0.2, -0.1, gradient_per_s=((0.001, -0.002), (0.003, 0.0005)), tidal_period_s=900.0)
    xs, ys = np.array([0.0, 120.0, -340.0]), np.array([0.0, -75.0, 410.0])
    cn, ce = c.velocity_ne(xs, ys, 123.4)
    for i in range(3):
        assert c.velocity_ne_at(float(xs[i]), float(ys[i]), 123.4) == pytest.approx((cn[i], ce[i]), rel=1e-15)


def test_a_fast_varying_field_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"gradient_per_s entries must be within \+-0\.01 1/s"):
        CurrentField(gradient_per_s=((0.5, 0.0), (0.0, 0.0)))


def test_non_finite_current_is_refused() -> None:
    with pytest.raises(ConfigError, match="every value must be finite"):
        CurrentField(math.nan, 0.0)
