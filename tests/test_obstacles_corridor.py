"""The formation's lateral shift round obstacles: hand-computed cases of the line across the path and the ramps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autonomy.control.path import Path
from autonomy.formation import FormationState, Pattern, ProgressState, slot_leg_reference, slot_reference
from autonomy.obstacles.corridor import blocked_intervals, lateral_shift, nearest_free_m, spread_shift
from autonomy.records import CircleObstacle
from bridge.errors import InputError

LINE = Path(((0.0, 0.0), (400.0, 0.0)), 20.0)


def test_a_circle_blocks_the_normal_line_on_its_chord() -> None:
    # Centre 10 m ahead and 5 m to starboard, radius 8 + d_s 2 + width 3 = 13: chord half sqrt(13^2 - 10^2).
    lo, hi = blocked_intervals(
        np.array([[0.0, 0.0], [100.0, 0.0]]), np.zeros(2), [CircleObstacle((10.0, 5.0), 8.0, 2.0)], 3.0
    )
    half = math.sqrt(13.0**2 - 10.0**2)
    assert lo[0, 0] == pytest.approx(5.0 - half) and hi[0, 0] == pytest.approx(5.0 + half)
    assert lo[1, 0] == math.inf and hi[1, 0] == -math.inf  # 90 m away: it does not reach the line


def test_the_nearest_free_point_is_the_path_itself_when_clear() -> None:
    assert nearest_free_m(np.array([3.0, -9.0]), np.array([8.0, -2.0])) == 0.0


def test_the_nearest_free_point_is_the_nearer_edge_of_the_block_over_the_path() -> None:
    assert nearest_free_m(np.array([-12.0]), np.array([4.0])) == 4.0
    assert nearest_free_m(np.array([-3.0]), np.array([20.0])) == -3.0


def test_overlapping_intervals_block_together_and_a_gap_between_them_is_free() -> None:
    # [-10, 6] and [5, 30] overlap: one block, nearest free edge -10.
    assert nearest_free_m(np.array([-10.0, 5.0]), np.array([6.0, 30.0])) == -10.0
    # [-10, 6] and [8, 30]: the gap 6..8 is free, and 6 is nearer than -10.
    assert nearest_free_m(np.array([-10.0, 8.0]), np.array([6.0, 30.0])) == 6.0


def test_slack_keeps_clear_of_the_edge_but_takes_the_middle_of_a_narrow_gap() -> None:
    assert nearest_free_m(np.array([-12.0]), np.array([4.0]), slack_m=2.0) == 6.0
    assert nearest_free_m(np.array([-10.0, 8.0]), np.array([6.0, 30.0]), slack_m=2.0) == 7.0  # gap 6..8
    assert nearest_free_m(np.array([-10.0, 20.0]), np.array([6.0, 30.0]), slack_m=2.0) == 8.0


def test_a_free_target_keeps_the_slack_from_its_stretchs_edges() -> None:
    assert nearest_free_m(np.array([-10.0]), np.array([-1.0]), slack_m=2.0) == 1.0
    assert nearest_free_m(np.array([-10.0, 3.0]), np.array([-1.0, 9.0]), slack_m=2.0) == 1.0  # gap -1..3: middle
    assert nearest_free_m(np.array([-10.0]), np.array([-5.0]), slack_m=2.0) == 0.0


def test_a_committed_target_is_held_where_the_gap_reads_closed() -> None:
    assert nearest_free_m(np.array([-10.0]), np.array([10.0]), target_m=4.0, committed=True) == 4.0
    assert nearest_free_m(np.array([-10.0, 8.0]), np.array([3.0, 20.0]), slack_m=2.0, target_m=7.5) == 6.0


def test_a_need_spreads_along_the_path_at_the_slope_limit() -> None:
    sigma = np.arange(0.0, 101.0, 1.0)
    need = np.zeros_like(sigma)
    need[50] = 10.0
    s = spread_shift(sigma, need, 0.5)
    assert s[50] == 10.0 and s[40] == pytest.approx(5.0) and s[30] == 0.0 and s[70] == 0.0
    assert np.max(np.abs(np.diff(s))) <= 0.5 + 1e-12


def test_port_and_starboard_needs_spread_separately() -> None:
    sigma = np.arange(0.0, 101.0, 1.0)
    need = np.zeros_like(sigma)
    need[20], need[80] = 6.0, -4.0
    s = spread_shift(sigma, need, 0.5)
    assert s[20] == 6.0 and s[80] == -4.0 and s[50] == 0.0


def test_a_clear_path_needs_no_shift() -> None:
    assert lateral_shift(LINE, [CircleObstacle((200.0, 60.0), 10.0, 4.0)], 6.0) is None
    assert lateral_shift(LINE, [], 6.0) is None


def test_a_rock_on_the_path_moves_the_whole_pattern_the_short_way_round() -> None:
    """Paper-fig6's O1: centre 8 m to port, R 18, d_s 4, triangle half width 6, margin 2."""
    shift = lateral_shift(LINE, [CircleObstacle((150.0, -8.0), 18.0, 4.0)], 6.0, margin_m=2.0, slack_m=0.0)
    assert shift is not None
    # Abeam the centre: its starboard edge -8 + 18 + 4 + 6 + 1 = 21 m to starboard.
    assert shift.at(150.0) == pytest.approx(21.0, abs=0.5)
    assert shift.at(150.0 - 21.0 / 0.5 - 10.0) == 0.0 and shift.at(300.0) == 0.0
    assert shift.at(130.0) > 0.0


def test_a_thin_passage_takes_the_longitudinal_line_through_its_gap() -> None:
    """Paper-fig6's O2 and O3 (keep-clear radii a metre over the truth); the path runs inside O3's disc."""
    o2, o3 = CircleObstacle((300.0, 38.0), 26.0, 4.0), CircleObstacle((320.0, -22.0), 25.0, 4.0)
    shift = lateral_shift(LINE, [o2, o3], 0.0, margin_m=2.0)
    assert shift is not None
    for sigma in np.arange(290.0, 331.0, 2.0):
        p = (float(sigma), shift.at(float(sigma)))
        for o in (o2, o3):
            assert math.dist(p, o.center_ne_m) >= o.radius_m + o.safety_m + 1.0 - 1e-6, (sigma, p, o)


def test_bad_widths_are_input_errors() -> None:
    with pytest.raises(InputError, match="half_width_m"):
        lateral_shift(LINE, [CircleObstacle((150.0, 0.0), 5.0, 4.0)], -1.0)


def test_the_shift_moves_every_slot_across_and_tilts_the_leg_while_it_ramps() -> None:
    formation = FormationState.initial(Pattern.TRIANGLE, 12.0, (1, 2, 3))
    progress = ProgressState(0.0, 100.0, 1.5)
    flat = slot_reference(LINE, formation, 2, progress, 0.0)
    ramp = slot_reference(LINE, formation, 2, progress, 0.0, shift=lambda s: 0.5 * max(s - 80.0, 0.0))
    a = flat.offset_m[0]
    assert ramp.offset_m[1] == pytest.approx(flat.offset_m[1] + 0.5 * (100.0 + a - 80.0))
    leg = slot_leg_reference(LINE, 0, ramp)
    heading = math.atan2(leg.end_ne_m[1] - leg.start_ne_m[1], leg.end_ne_m[0] - leg.start_ne_m[0])
    assert heading == pytest.approx(math.atan2(0.5, 1.0), abs=0.02)
    assert leg.start_ne_m == ramp.point_ne_m and leg.along_m == 0.0


O2, O3 = CircleObstacle((300.0, 38.0), 26.0, 4.0), CircleObstacle((320.0, -22.0), 25.0, 4.0)
GATE = (310.0, 7.5)


def test_a_committed_gate_is_held_to_the_exit_of_its_sides() -> None:
    """Triangle half width 6: the gap reads closed for it; committed, all the stretch O2 and O3 reach holds the gate."""
    shift = lateral_shift(LINE, [O2, O3], 6.0, margin_m=2.0, gate_ne_m=GATE)
    assert shift is not None
    # O3 reaches the path until 320 + 25 + 4 + 6 + 1 = 356 m: past the gate's arc length + its reach.
    for sigma in (300.0, 310.0, 330.0, 345.0, 352.0):
        assert shift.at(sigma) == pytest.approx(7.5, abs=0.6), sigma


def test_a_passed_gate_is_held_for_the_restored_pattern() -> None:
    """Without it the restored triangle reads the gap closed behind the formation and goes round the far side."""
    free = lateral_shift(LINE, [O2, O3], 6.0, margin_m=2.0)
    held = lateral_shift(LINE, [O2, O3], 6.0, margin_m=2.0, passed_gates_ne_m=[GATE])
    assert free is not None and held is not None
    assert abs(free.at(350.0)) > 30.0
    assert held.at(350.0) == pytest.approx(7.5, abs=0.6)


def test_the_shift_round_a_wall_of_parts_ramps_all_the_way_instead_of_jumping() -> None:
    # blocked_gap-101's kind: a wall of 4 m parts across the path, its near end 35 m to starboard.
    wall = [CircleObstacle((150.0, e), 4.0, 3.5, obstacle_id=1) for e in np.arange(-60.0, 36.0, 5.6)]
    shift = lateral_shift(LINE, wall, 0.0, margin_m=2.0, slack_m=0.0)
    assert shift is not None
    # Abeam the wall: past its starboard end, 35.2 + 4 + 3.5 + 1 = 43.7 m.
    assert shift.at(150.0) == pytest.approx(43.7, abs=0.5)
    grid = np.arange(0.0, 300.0, 1.0)
    steps = np.abs(np.diff([shift.at(float(s)) for s in grid]))
    assert steps.max() <= 0.5 + 1e-9, f"a jump of {steps.max():.1f} m across in 1 m along"
