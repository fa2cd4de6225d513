"""The rudder while coasting: a heading hold, because the hull turns on its own with the fins neutral."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autonomy.control.coast import (
    COAST_HEADING_OFFSETS_RAD,
    clear_coast_heading_rad,
    coast_margins_m,
    coast_rudder_rad,
)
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


# Which heading a coast holds: the one it began on, unless that runs it into what it sees.

DRAG = 0.0516  # 1/m, the REMUS 100's coast_drag_per_m
TIMES = np.linspace(1.0, 15.0, 15)
NO_HULLS = np.zeros((0, 15, 2))
NO_ROCKS = (np.zeros((0, 2)), np.zeros(0))


def margins(
    headings_deg: list[float], hulls: np.ndarray = NO_HULLS, rocks: tuple[np.ndarray, np.ndarray] = NO_ROCKS
) -> np.ndarray:
    """The margins of a coast from the origin at 1.5 m/s, no current, separation 4 m, floor 1.5 m."""
    return coast_margins_m((0.0, 0.0), 1.5, np.radians(headings_deg), (0.0, 0.0), TIMES, DRAG, hulls, 4.0, *rocks, 1.5)


def still_hull_at(north_m: float, east_m: float) -> np.ndarray:
    return np.tile([north_m, east_m], (1, 15, 1)).astype(float)


def test_a_coast_with_nothing_seen_has_an_unbounded_margin() -> None:
    assert np.all(np.isinf(margins([0.0, 90.0])))


def test_a_coast_onto_a_hull_ahead_breaks_the_separation_and_one_turned_away_keeps_it() -> None:
    ahead, abeam = margins([0.0, 90.0], still_hull_at(10.0, 0.0))
    assert ahead < 0.0 < abeam


def test_a_coast_is_priced_against_a_rock_by_the_floor() -> None:
    rocks = (np.array([[12.0, 0.0]]), np.array([2.0]))
    ahead, away = margins([0.0, 180.0], rocks=rocks)
    assert ahead < 0.0 and away == pytest.approx(10.0 - 1.5)


def test_a_coast_that_keeps_clear_holds_the_heading_it_began_on() -> None:
    assert clear_coast_heading_rad(0.3, None, lambda h: np.ones_like(h), 0.25) == 0.3


def test_a_coast_that_would_not_keep_clear_turns_by_the_least_that_does_best() -> None:
    hull = still_hull_at(8.0, 0.0)
    heading = clear_coast_heading_rad(0.0, None, lambda h: margins(list(np.degrees(h)), hull), 0.25)
    best = margins(list(np.degrees(COAST_HEADING_OFFSETS_RAD)), hull).max()
    assert heading != 0.0
    assert margins([math.degrees(heading)], hull)[0] >= best - 0.25
    assert abs(heading) == min(
        abs(h) for h in COAST_HEADING_OFFSETS_RAD if margins([math.degrees(h)], hull)[0] >= best - 0.25
    )


def test_a_coast_keeps_the_heading_it_turned_to_while_that_keeps_clear() -> None:
    # the turned-to heading is priced first; the one it began on here keeps clear too
    assert clear_coast_heading_rad(0.0, 1.0, lambda h: np.ones_like(h), 0.25) == 1.0


def test_a_turned_to_heading_that_no_longer_keeps_clear_gives_way_to_the_one_it_began_on() -> None:
    assert clear_coast_heading_rad(0.0, 1.0, lambda h: np.where(h == 1.0, -1.0, 1.0), 0.25) == 0.0
