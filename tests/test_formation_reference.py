"""Each vehicle's reference: its slot on the path through turns, and the coordination of the formation's progress."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autonomy.control.path import Path
from autonomy.formation import (
    CoordinationConfig,
    FormationState,
    OffsetFrame,
    Pattern,
    ProgressReport,
    ProgressState,
    dead_reckon_progress_m,
    formation_corner_radius_m,
    path_heading_rad,
    path_point_ne_m,
    slot_leg_index,
    slot_leg_reference,
    slot_offsets,
    slot_point_ne_m,
    slot_reference,
    step_progress,
)
from autonomy.formation.reference import end_shortfall_m
from bridge.errors import InputError

SQUARE = ((0.0, 0.0), (100.0, 0.0), (100.0, 100.0))  # north, then 90 deg to starboard (east)
TURN = Path(SQUARE, corner_radius_m=30.0)  # sigma of the corner: 100; its stretch 70..130


def _tangent(psi: float) -> np.ndarray:
    return np.array([math.cos(psi), math.sin(psi)])


def _starboard(psi: float) -> np.ndarray:
    return np.array([-math.sin(psi), math.cos(psi)])


def test_the_path_heading_turns_linearly_round_the_rounded_corner() -> None:
    assert path_heading_rad(TURN, 50.0) == 0.0
    assert path_heading_rad(TURN, 100.0) == pytest.approx(math.pi / 4)
    assert path_heading_rad(TURN, 150.0) == pytest.approx(math.pi / 2)
    for s in np.linspace(60.0, 140.0, 33):
        a, b = np.array(TURN.point_at(s - 1e-4)), np.array(TURN.point_at(s + 1e-4))
        chord = math.atan2(*(b - a)[::-1])
        assert path_heading_rad(TURN, float(s)) == pytest.approx(chord, abs=1e-5)


@pytest.mark.parametrize("offset", [tuple(o) for o in slot_offsets(Pattern.TRIANGLE, 3, 12.0)] + [(-20.0, -9.0)])
def test_through_a_90_degree_turn_the_cross_offset_stays_perpendicular_to_the_path_heading(
    offset: tuple[float, float],
) -> None:
    a, c = offset
    for sigma in np.linspace(40.0, 170.0, 131):
        p, psi = slot_point_ne_m(TURN, float(sigma), offset)
        base = np.array(path_point_ne_m(TURN, float(sigma) + a))
        assert psi == pytest.approx(path_heading_rad(TURN, float(sigma) + a))
        rel = np.array(p) - base
        assert rel @ _tangent(psi) == pytest.approx(0.0, abs=1e-9)
        assert rel @ _starboard(psi) == pytest.approx(c, abs=1e-9)


def test_the_rigid_frame_rotates_the_whole_offset_to_the_heading_at_the_virtual_point() -> None:
    for sigma in (50.0, 95.0, 110.0, 160.0):
        p, psi = slot_point_ne_m(TURN, sigma, (-10.0, 6.0), OffsetFrame.RIGID)
        rel = np.array(p) - np.array(TURN.point_at(sigma))
        assert psi == pytest.approx(path_heading_rad(TURN, sigma))
        assert (rel @ _tangent(psi), rel @ _starboard(psi)) == pytest.approx((-10.0, 6.0))


def test_slots_in_trail_exist_before_the_path_starts() -> None:
    p, psi = slot_point_ne_m(TURN, 0.0, (-10.0, 6.0))
    assert p == pytest.approx((-10.0, 6.0)) and psi == 0.0


def test_a_slot_inside_the_turn_flies_the_concentric_arc() -> None:
    # the corner's arc: radius 30 about (70, 30); a slot 6 m to starboard (the inside) flies radius 24
    for sigma in np.linspace(72.0, 128.0, 15):
        p, _ = slot_point_ne_m(TURN, float(sigma), (0.0, 6.0))
        assert math.hypot(p[0] - 70.0, p[1] - 30.0) == pytest.approx(24.0)
    assert formation_corner_radius_m(10.0, slot_offsets(Pattern.TRANSVERSAL_LINE, 3, 12.0)) == 22.0


def test_on_a_straight_leg_the_controller_tracks_the_leg_shifted_across_with_the_slot_ahead_or_behind() -> None:
    formation = FormationState.initial(Pattern.TRIANGLE, 12.0, [1, 2, 3])
    progress = ProgressState(t_s=10.0, sigma_m=40.0, speed_mps=1.5)
    ref = slot_reference(TURN, formation, 3, progress, t_s=12.0)
    a, c = formation.offset_at(3, 12.0)
    assert ref.point_ne_m == pytest.approx((43.0 + a, c)) and ref.speed_mps == pytest.approx(1.5)
    leg = slot_leg_reference(TURN, 0, ref)
    assert (leg.start_ne_m, leg.end_ne_m) == ((0.0, c), (100.0, c))
    assert (leg.along_m, leg.speed_mps) == pytest.approx((43.0 + a, 1.5)) and leg.t_s == 12.0


def test_the_slot_leg_hands_over_at_the_arc_start_less_the_turn_in_and_never_goes_back() -> None:
    assert slot_leg_index(TURN, 0, 60.0, 6.0, 1.5) == 0
    assert slot_leg_index(TURN, 0, 69.0, 6.0, 1.5) == 1  # 100 - 30 - 1.5 x 1 s = 68.5
    assert slot_leg_index(TURN, 1, 0.0, 0.0, 1.5) == 1


def test_a_neighbours_stale_report_is_dead_reckoned_at_its_rate() -> None:
    report = ProgressReport(vehicle_id=2, t_s=100.0, progress_m=50.0, rate_mps=1.5)
    assert dead_reckon_progress_m(report, 120.0) == pytest.approx(80.0)
    # 20 s old, and the neighbour really is where the dead reckoning says: no correction
    state = ProgressState(t_s=119.5, sigma_m=79.25, speed_mps=1.5)
    nxt = step_progress(state, 120.0, 1.5, [report], CoordinationConfig(), own_id=1)
    assert (nxt.sigma_m, nxt.speed_mps) == pytest.approx((80.0, 1.5))


def test_the_speed_correction_is_bounded_and_the_speed_stays_in_range() -> None:
    config = CoordinationConfig(gain_per_s=0.05, max_correction_mps=0.3, speed_min_mps=1.4, speed_max_mps=1.7)
    state = ProgressState(0.0, 100.0, 1.5)
    ahead = [ProgressReport(2, 0.0, 1000.0, 1.5)]
    behind = [ProgressReport(2, 0.0, -1000.0, 1.5)]
    assert step_progress(state, 0.0, 1.5, ahead, config).speed_mps == pytest.approx(1.7)
    assert step_progress(state, 0.0, 1.5, behind, config).speed_mps == pytest.approx(1.4)
    loose = CoordinationConfig(gain_per_s=0.05, max_correction_mps=0.3, speed_max_mps=3.0)
    assert step_progress(state, 0.0, 1.5, ahead, loose).speed_mps == pytest.approx(1.8)


def test_a_report_older_than_the_age_limit_is_ignored() -> None:
    config = CoordinationConfig(max_age_s=60.0)
    old = [ProgressReport(2, 0.0, 500.0, 1.5)]
    assert step_progress(ProgressState(61.0, 90.0, 1.5), 61.0, 1.5, old, config).speed_mps == 1.5


def _fly_two(sigma0: tuple[float, float], period_s: float, config: CoordinationConfig, t_end_s: float) -> np.ndarray:
    """Two vehicles that hear each other's progress every ``period_s`` (each report then ages to period_s)."""
    dt = 0.5
    states = [ProgressState(0.0, s, 1.5) for s in sigma0]
    heard: list[ProgressReport | None] = [None, None]  # what vehicle i last heard from the other
    trace = []
    for k in range(1, int(t_end_s / dt) + 1):
        t = k * dt
        states = [
            step_progress(s, t, 1.5, [] if heard[i] is None else [heard[i]], config, own_id=i)  # type: ignore[list-item]
            for i, s in enumerate(states)
        ]
        if k % int(period_s / dt) == 0:  # staggered by half a period would be kinder; this is the worst case
            heard = [states[1].report(1), states[0].report(0)]
        trace.append((t, states[0].sigma_m, states[1].sigma_m, states[0].speed_mps, states[1].speed_mps))
    return np.array(trace)


def test_two_vehicles_with_different_progress_reach_consensus_across_20_s_stale_reports() -> None:
    config = CoordinationConfig(gain_per_s=0.02, max_correction_mps=0.3, speed_min_mps=0.5, speed_max_mps=2.2)
    trace = _fly_two((0.0, 20.0), period_s=20.0, config=config, t_end_s=600.0)
    gap = np.abs(trace[:, 2] - trace[:, 1])
    assert gap[0] == pytest.approx(20.0, abs=0.5)
    assert gap[trace[:, 0] >= 300.0].max() < 0.5
    assert gap[trace[:, 0] >= 500.0].max() < 0.05
    speeds = trace[:, 3:]
    assert speeds.min() >= 0.5 and speeds.max() <= 2.2
    assert speeds[-1] == pytest.approx([1.5, 1.5], abs=0.01)


def test_the_leash_keeps_the_reference_near_a_vehicle_held_back() -> None:
    config = CoordinationConfig(leash_m=20.0)
    state = ProgressState(0.0, 100.0, 1.5)
    assert step_progress(state, 10.0, 1.5, [], config, measured_m=60.0).sigma_m == pytest.approx(80.0)


def test_a_vehicle_ahead_of_its_slot_does_not_drag_the_reference_forward() -> None:
    config = CoordinationConfig(leash_m=20.0)
    state = ProgressState(0.0, 100.0, 1.5)
    assert step_progress(state, 10.0, 1.5, [], config, measured_m=160.0).sigma_m == pytest.approx(115.0)


def test_the_virtual_point_stops_at_the_end_of_the_path() -> None:
    state = step_progress(
        ProgressState(0.0, TURN.length_m - 1.0, 1.5), 10.0, 1.5, [], CoordinationConfig(), path_length_m=TURN.length_m
    )
    assert (state.sigma_m, state.speed_mps) == (TURN.length_m, 0.0)


def test_progress_time_may_not_go_back() -> None:
    with pytest.raises(InputError, match="not go back"):
        step_progress(ProgressState(10.0, 0.0, 1.5), 5.0, 1.5, [], CoordinationConfig())


# ---------------------------------------------------------------- the path's end


def test_a_vehicle_on_its_end_slot_or_past_it_on_that_line_falls_short_by_nothing() -> None:
    # TURN ends at (100, 100) heading east; a slot 10 m behind and 5 m to starboard (south)
    assert end_shortfall_m(TURN, 95.0, 90.0, (-10.0, 5.0)) == pytest.approx(0.0, abs=1e-9)
    assert end_shortfall_m(TURN, 95.0, 130.0, (-10.0, 5.0)) == pytest.approx(0.0, abs=1e-9)


def test_a_vehicle_short_along_and_off_to_one_side_falls_short_by_both() -> None:
    assert end_shortfall_m(TURN, 115.0, 70.0, (-10.0, 5.0)) == pytest.approx(math.hypot(20.0, 20.0))
