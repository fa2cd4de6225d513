"""Neighbours: constant-velocity predictions at the controller's samples, and the cohesion target from the pattern."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from autonomy.control.cost import cohesion_penalty
from autonomy.control.path import Path
from autonomy.formation import (
    FormationState,
    NeighbourReport,
    Pattern,
    ProgressState,
    dead_reckon_ne_m,
    desired_offset_ne_m,
    latest_reports,
    predict_neighbours,
    slot_point_ne_m,
    slot_reference,
)
from autonomy.formation.neighbours import SLOT_BLEND_S
from bridge.errors import InputError

TAU = np.array([1.0, 2.0, 3.0, 4.0])  # the tables' sample times after t0 (s)
LINE = Path(((0.0, 0.0), (700.0, 0.0)))
EAST = Path(((0.0, 0.0), (0.0, 700.0)))

finite = st.floats(-1e3, 1e3, allow_nan=False)


@given(finite, finite, st.floats(-math.pi, math.pi), st.floats(0.0, 3.0), st.floats(0.0, 30.0))
def test_predictions_are_constant_velocity_motion_from_the_report(
    n: float, e: float, psi: float, speed: float, age_s: float
) -> None:
    report = NeighbourReport(2, 100.0, (n, e), psi, speed)
    (pred,) = predict_neighbours([report], 100.0 + age_s, TAU, own_id=1)
    dt = age_s + TAU
    expected = np.column_stack([n + speed * math.cos(psi) * dt, e + speed * math.sin(psi) * dt])
    np.testing.assert_allclose(pred.positions_ne_m, expected, atol=1e-9)
    assert pred.t0_s == 100.0 + age_s and pred.desired_offset_ne_m is None


def test_the_water_current_is_added_to_a_water_relative_speed() -> None:
    report = NeighbourReport(2, 0.0, (0.0, 0.0), 0.0, 1.0)
    p = dead_reckon_ne_m(report, [10.0], current_ne_mps=(0.0, 0.3))
    np.testing.assert_allclose(p, [[10.0, 3.0]])


def test_only_the_newest_report_of_each_neighbour_counts_and_this_vehicle_is_skipped() -> None:
    reports = [
        NeighbourReport(3, 5.0, (1.0, 0.0), 0.0, 0.0),
        NeighbourReport(2, 8.0, (2.0, 0.0), 0.0, 0.0),
        NeighbourReport(3, 9.0, (3.0, 0.0), 0.0, 0.0),
        NeighbourReport(1, 9.0, (4.0, 0.0), 0.0, 0.0),
    ]
    assert [(r.vehicle_id, r.t_s) for r in latest_reports(reports)] == [(1, 9.0), (2, 8.0), (3, 9.0)]
    preds = predict_neighbours(reports, 10.0, TAU, own_id=1)
    assert [(p.vehicle_id, p.positions_ne_m[0, 0]) for p in preds] == [(2, 2.0), (3, 3.0)]


def test_a_report_older_than_the_age_limit_gives_no_prediction() -> None:
    report = NeighbourReport(2, 0.0, (0.0, 0.0), 0.0, 1.5)
    assert predict_neighbours([report], 61.0, TAU, own_id=1, max_age_s=60.0) == ()


def test_the_cohesion_target_is_this_slot_minus_the_neighbours_rotated_to_the_path_heading() -> None:
    formation = FormationState.initial(Pattern.TRIANGLE, 12.0, [1, 2, 3])
    h = 12.0 * math.sqrt(3.0) / 2.0
    # heading north: along = north, starboard = east; vehicle 3 (starboard rear) relative to 1 (head)
    assert desired_offset_ne_m(LINE, formation, 3, 1, 200.0, 0.0) == pytest.approx((-h, 6.0))
    assert desired_offset_ne_m(LINE, formation, 3, 2, 200.0, 0.0) == pytest.approx((0.0, 12.0))
    # heading east: along = east, starboard = south
    assert desired_offset_ne_m(EAST, formation, 3, 1, 200.0, 0.0) == pytest.approx((-6.0, -h))


def test_predictions_carry_the_target_at_the_horizon_end_and_it_zeroes_the_cohesion_cost_on_the_slot() -> None:
    formation = FormationState.initial(Pattern.TRIANGLE, 12.0, [1, 2, 3])
    t0, sigma_end = 50.0, 75.0 + 1.5 * TAU[-1]
    reports = [
        NeighbourReport(v, t0, slot_point_ne_m(LINE, 75.0, formation.offset_at(v, t0))[0], 0.0, 1.5) for v in (1, 2)
    ]
    preds = predict_neighbours(reports, t0, TAU, own_id=3, path=LINE, formation=formation, sigma_end_m=sigma_end)
    mine_end, _ = slot_point_ne_m(LINE, sigma_end, formation.offset_at(3, t0 + TAU[-1]))
    nb_end = np.stack([p.positions_ne_m[-1] for p in preds])
    offsets = np.array([p.desired_offset_ne_m for p in preds])
    cost = cohesion_penalty(np.array(mine_end)[:, None], nb_end, offsets, weight=1.0)
    assert cost[0] == pytest.approx(0.0, abs=1e-18)


def test_a_neighbour_without_a_slot_is_kept_clear_of_only() -> None:
    formation = FormationState.initial(Pattern.TRIANGLE, 12.0, [1, 3])
    reports = [NeighbourReport(v, 0.0, (0.0, float(v)), 0.0, 1.0) for v in (1, 2)]
    preds = predict_neighbours(reports, 0.0, TAU, own_id=3, path=LINE, formation=formation, sigma_end_m=10.0)
    assert [(p.vehicle_id, p.desired_offset_ne_m is None) for p in preds] == [(1, False), (2, True)]


def test_a_blend_in_progress_moves_the_target() -> None:
    formation = FormationState.initial(Pattern.TRIANGLE, 12.0, [1, 2, 3]).reassigned(
        Pattern.LONGITUDINAL_LINE, t_s=0.0, transition_s=20.0
    )
    start = desired_offset_ne_m(LINE, formation, 3, 1, 100.0, 0.0)
    middle = desired_offset_ne_m(LINE, formation, 3, 1, 100.0, 10.0)
    end = desired_offset_ne_m(LINE, formation, 3, 1, 100.0, 20.0)
    assert start is not None and middle is not None and end is not None
    h = 12.0 * math.sqrt(3.0) / 2.0
    assert start == pytest.approx((-h, 6.0)) and end[1] == 0.0 and end[0] in (-12.0, -24.0)
    assert middle == pytest.approx(((start[0] + end[0]) / 2, (start[1] + end[1]) / 2))


def test_a_non_finite_report_is_an_input_error() -> None:
    with pytest.raises(InputError, match="not finite"):
        predict_neighbours([NeighbourReport(2, 0.0, (math.nan, 0.0), 0.0, 1.0)], 1.0, TAU, own_id=1)


def _slot_of_2(formation: FormationState, progress: ProgressState, t_s: float) -> np.ndarray:
    return np.asarray(slot_reference(LINE, formation, 2, progress, t_s).point_ne_m)


def test_a_neighbour_heading_away_from_its_slot_is_also_kept_clear_of_on_its_way_back_to_it() -> None:
    formation = FormationState.initial(Pattern.TRIANGLE, 12.0, [1, 2, 3])
    progress = ProgressState(100.0, 150.0, 1.5)  # vehicle 2's virtual point, as its NAV told it
    slot = _slot_of_2(formation, progress, 100.0)
    # Heard 10 m off its slot, heading across the path: its dead reckoning leaves the slot, G_j closes on it.
    report = NeighbourReport(2, 100.0, (float(slot[0]), float(slot[1]) + 10.0), math.pi / 2, 1.5)
    preds = predict_neighbours(
        [report], 110.0, TAU, own_id=1, path=LINE, formation=formation, sigma_end_m=172.0, progress={2: progress}
    )
    dead_reckoned, to_slot = preds
    assert dead_reckoned.vehicle_id == to_slot.vehicle_id == 2
    assert dead_reckoned.desired_offset_ne_m is not None and to_slot.desired_offset_ne_m is None
    slot_then = _slot_of_2(formation, progress, 110.0 + TAU[-1])
    left = 10.0 * math.exp(-(10.0 + TAU[-1]) / SLOT_BLEND_S)
    assert np.hypot(*(to_slot.positions_ne_m[-1] - slot_then)) == pytest.approx(left, abs=0.5)
    assert np.hypot(*(dead_reckoned.positions_ne_m[-1] - slot_then)) > 20.0


def test_a_neighbour_flying_its_slot_is_predicted_once() -> None:
    formation = FormationState.initial(Pattern.TRIANGLE, 12.0, [1, 2, 3])
    progress = ProgressState(100.0, 150.0, 1.5)
    slot = _slot_of_2(formation, progress, 100.0)
    report = NeighbourReport(2, 100.0, (float(slot[0]), float(slot[1])), 0.0, 1.5)  # on it, at the path's speed
    preds = predict_neighbours(
        [report], 104.0, TAU, own_id=1, path=LINE, formation=formation, sigma_end_m=162.0, progress={2: progress}
    )
    assert len(preds) == 1


def test_a_prediction_carries_how_much_the_neighbours_velocity_changed_between_its_last_two_reports() -> None:
    before = NeighbourReport(2, 0.0, (0.0, 0.0), 0.0, 1.2)  # north at 1.2 m/s
    turned = NeighbourReport(2, 14.0, (10.0, 5.0), math.pi / 2, 1.2)  # then east at 1.2 m/s
    (pred,) = predict_neighbours([turned], 20.0, TAU, own_id=1, before={2: before})
    assert pred.velocity_change_mps == pytest.approx(1.2 * math.sqrt(2.0))
    (steady,) = predict_neighbours([turned], 20.0, TAU, own_id=1, before={2: turned})
    assert steady.velocity_change_mps == 0.0


def test_a_report_before_too_long_ago_tells_nothing_of_a_manoeuvre() -> None:
    before = NeighbourReport(2, 0.0, (0.0, 0.0), 0.0, 1.2)
    turned = NeighbourReport(2, 90.0, (10.0, 5.0), math.pi / 2, 1.2)
    (pred,) = predict_neighbours([turned], 95.0, TAU, own_id=1, before={2: before}, max_age_s=60.0)
    assert pred.velocity_change_mps == 0.0
