"""Other vehicles as range-finder targets: a hull echoes anywhere in the beam's width, the nearest echo wins."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehicle_model import Circle, World
from vehicle_model.hulls import HULL_DIAMETER_M, HULL_LENGTH_M, hull_range_m
from vehicle_model.sensors import RangeFinder, RangeFinderConfig
from vehicle_model.state import PSI, X, Y

BEAM_HALF = math.radians(1.5)


def _hull(n: float, e: float, heading_deg: float) -> np.ndarray:
    return np.array([[n, e, math.radians(heading_deg)]])


def test_a_hull_broadside_ahead_echoes_off_its_near_skin() -> None:
    assert hull_range_m(0.0, 0.0, 0.0, _hull(10.0, 0.0, 90.0), BEAM_HALF) == pytest.approx(10.0 - HULL_DIAMETER_M / 2)


def test_a_hull_end_on_echoes_off_its_nose() -> None:
    r = hull_range_m(0.0, 0.0, 0.0, _hull(10.0, 0.0, 180.0), BEAM_HALF)
    assert r == pytest.approx(10.0 - HULL_LENGTH_M / 2, abs=0.01)


def test_a_hull_off_the_axis_echoes_within_the_beams_width_only() -> None:
    at = 20.0
    inside = _hull(at * math.cos(math.radians(1.4)), at * math.sin(math.radians(1.4)), 0.0)
    outside = _hull(at * math.cos(math.radians(3.0)), at * math.sin(math.radians(3.0)), 0.0)
    assert math.isfinite(hull_range_m(0.0, 0.0, 0.0, inside, BEAM_HALF))
    assert hull_range_m(0.0, 0.0, 0.0, outside, BEAM_HALF) == math.inf


def test_a_hull_behind_the_beam_does_not_echo() -> None:
    assert hull_range_m(0.0, 0.0, 0.0, _hull(-10.0, 0.0, 90.0), BEAM_HALF) == math.inf


def test_no_hulls_no_echo() -> None:
    assert hull_range_m(0.0, 0.0, 0.0, np.empty((0, 3)), BEAM_HALF) == math.inf


def _sample(world: World, hulls: np.ndarray) -> float | None:
    rf = RangeFinder(RangeFinderConfig(noise_m=0.0, sweep_max_rad=0.0), world, np.random.default_rng(1), lambda: hulls)
    s = np.zeros(8)
    s[[X, Y, PSI]] = [0.0, 0.0, 0.0]
    f = rf.sample(0.0, s)
    assert f is not None
    return f.range_m


def test_the_range_finder_returns_a_hull_nearer_than_the_rock_behind_it() -> None:
    r = _sample(World((Circle((40.0, 0.0), 5.0),)), _hull(10.0, 0.0, 90.0))
    assert r == pytest.approx(10.0 - HULL_DIAMETER_M / 2)


def test_the_range_finder_returns_a_rock_nearer_than_the_hull_behind_it() -> None:
    assert _sample(World((Circle((20.0, 0.0), 5.0),)), _hull(30.0, 0.0, 90.0)) == pytest.approx(15.0)


def test_a_hull_beyond_the_range_finders_range_is_no_return() -> None:
    assert _sample(World(()), _hull(80.0, 0.0, 90.0)) is None
