"""The rudder while coasting: a heading hold, because the hull turns on its own with the fins neutral."""

from __future__ import annotations

import math

import pytest

from autonomy.control.coast import coast_rudder_rad
from autonomy.records import Estimate

MAX = math.radians(13.6)


def est(psi_deg: float, r_degps: float) -> Estimate:
    return Estimate(0.0, 0.0, 0.0, math.radians(psi_deg), 1.0, 0.0, math.radians(r_degps))


def test_on_heading_and_not_turning_the_rudder_is_neutral() -> None:
    assert coast_rudder_rad(est(30.0, 0.0), math.radians(30.0), MAX) == 0.0


def test_a_turn_to_starboard_is_met_with_port_rudder() -> None:
    assert coast_rudder_rad(est(0.0, 3.0), 0.0, MAX) < 0.0


def test_left_of_the_held_heading_it_steers_to_starboard() -> None:
    assert coast_rudder_rad(est(-5.0, 0.0), 0.0, MAX) == pytest.approx(math.radians(5.0))


def test_the_heading_error_wraps_and_the_rudder_saturates() -> None:
    assert coast_rudder_rad(est(179.0, 0.0), math.radians(-179.0), MAX) == pytest.approx(math.radians(2.0))
    assert coast_rudder_rad(est(0.0, -40.0), 0.0, MAX) == MAX
