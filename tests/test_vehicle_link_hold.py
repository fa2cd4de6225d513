"""The lost link's hold flies one velocity on every vehicle, from wherever each is."""

from __future__ import annotations

import math

import pytest

from autonomy.vehicle.loop import LOITER_SPEED_MPS, link_hold_leg, loiter_leg


def _heading_rad(leg_start: tuple[float, float], leg_end: tuple[float, float]) -> float:
    return math.atan2(leg_end[1] - leg_start[1], leg_end[0] - leg_start[0])


def test_the_lost_links_hold_starts_where_the_vehicle_is() -> None:
    assert link_hold_leg((12.0, -7.0), 100.0).start_ne_m == (12.0, -7.0)


def test_the_lost_links_hold_gives_two_vehicles_anywhere_the_same_heading_and_speed() -> None:
    a, b = link_hold_leg((0.0, 0.0), 200.0), link_hold_leg((35.0, -80.0), 200.0)
    assert _heading_rad(a.start_ne_m, a.end_ne_m) == pytest.approx(_heading_rad(b.start_ne_m, b.end_ne_m))
    assert a.speed_mps == b.speed_mps == LOITER_SPEED_MPS


@pytest.mark.parametrize("t_s", [0.0, 31.0, 159.3, 1000.0])
def test_the_lost_links_hold_turns_with_the_loiters_tangent(t_s: float) -> None:
    hold, loiter = link_hold_leg((5.0, 5.0), t_s), loiter_leg((0.0, 0.0), t_s)
    difference = _heading_rad(hold.start_ne_m, hold.end_ne_m) - _heading_rad(loiter.start_ne_m, loiter.end_ne_m)
    assert math.remainder(difference, 2.0 * math.pi) == pytest.approx(0.0, abs=1e-9)
