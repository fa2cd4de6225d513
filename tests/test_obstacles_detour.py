"""The avoidance policy: a leg is blocked while an inflated obstacle lies ahead on it; the detour goes round it."""

from __future__ import annotations

import numpy as np

from autonomy.control.types import LegReference
from autonomy.obstacles.detour import blocking_obstacles, detour_field, leg_blocked
from autonomy.records import CircleObstacle, Estimate

LEG = LegReference(start_ne_m=(0.0, 0.0), end_ne_m=(400.0, 0.0), along_m=0.0, t_s=0.0, speed_mps=1.5)
ON_PATH = CircleObstacle((100.0, -8.0), 18.0, 4.0)
ASIDE = CircleObstacle((100.0, 60.0), 18.0, 4.0)


def _at(north_m: float, east_m: float = 0.0) -> Estimate:
    return Estimate(0.0, north_m, east_m, 0.0, 1.5, 0.0, 0.0)


def test_an_obstacle_on_the_leg_within_the_lookahead_blocks_it() -> None:
    assert leg_blocked(_at(50.0), LEG, (ON_PATH,), lookahead_m=40.0)


def test_an_obstacle_beyond_the_lookahead_does_not_block_yet() -> None:
    assert not leg_blocked(_at(10.0), LEG, (ON_PATH,), lookahead_m=40.0)


def test_an_obstacle_behind_the_vehicle_or_to_the_side_does_not_block() -> None:
    assert not leg_blocked(_at(140.0), LEG, (ON_PATH,), lookahead_m=40.0)
    assert not leg_blocked(_at(50.0), LEG, (ASIDE,), lookahead_m=100.0)


def test_blocking_obstacles_names_only_the_ones_in_the_way() -> None:
    assert blocking_obstacles(_at(50.0), LEG, (ASIDE, ON_PATH), lookahead_m=100.0) == (ON_PATH,)


def test_no_obstacles_no_field() -> None:
    assert detour_field(LEG, ()) is None


def test_the_detour_field_is_cheaper_past_the_obstacle_than_before_it() -> None:
    field = detour_field(LEG, (ON_PATH,))
    assert field is not None
    before, after = field.time_s([[60.0, 0.0], [135.0, 0.0]])
    assert after < before
    # round the short side (to starboard, east of the obstacle) costs less than round the long side
    starboard, port = field.time_s([[100.0, 20.0], [100.0, -35.0]])
    assert starboard < port


def test_the_field_round_a_long_oblique_wall_reaches_its_goal_past_the_walls_far_end() -> None:
    # 500 m of 4 m parts at 45 deg across the leg: the goal past the far end, 190 m along from the parts'
    # mean, was beyond the 300 m square about it, and the marcher refused it ("covers no node").
    s = np.arange(-250.0, 250.1, 5.6)
    wall = tuple(CircleObstacle((100.0 + 0.7071 * d, 0.7071 * d), 4.0, 4.0, obstacle_id=1) for d in s)
    field = detour_field(LEG, wall)
    assert field is not None
    assert np.isfinite(field.time_s([[40.0, 0.0]])).all()
