"""A range-finder echo where a neighbour may be is that neighbour's hull: kept clear of, never mapped."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autonomy.formation.contacts import (
    CONTACT_GATE_M,
    CONTACT_GATE_MAX_M,
    CONTACT_HOLD_S,
    CONTACT_UNSEEN_HOLD_S,
    ECHO_RUN_GAP_M,
    HULL_RADIUS_M,
    ContactTrack,
    contact_predictions,
    continues_run,
    echo_point_ne_m,
    gate_ratio,
    in_sweep,
    live_tracks,
    nearest_neighbour,
    nearest_track,
    on_mapped_obstacle,
    run_extent_m,
    start_track,
    update_track,
)
from autonomy.formation.neighbours import NeighbourReport
from autonomy.records import CircleObstacle, Estimate
from bridge.records import RangeFrame

EAST = math.pi / 2


def _report(vid: int, t_s: float, n: float, e: float, heading: float = EAST, speed: float = 1.5) -> NeighbourReport:
    return NeighbourReport(vid, t_s, (n, e), heading, speed)


def test_the_echo_point_is_on_the_hull_axis_one_radius_past_the_return() -> None:
    est = Estimate(0.0, 10.0, 0.0, EAST, 1.5, 0.0, 0.0)
    point = echo_point_ne_m(est, RangeFrame(0.0, -EAST, 20.0, 60.0))  # heading east, beam to port: north
    assert point == pytest.approx((30.0 + HULL_RADIUS_M, 0.0))


def test_an_echo_at_a_fresh_reports_dead_reckoning_is_well_within_its_gate() -> None:
    # heard 2 s ago at (0, 0) going east at 1.5 m/s: now at (0, 3)
    assert gate_ratio((0.5, 3.0), 2.0, _report(2, 0.0, 0.0, 0.0)) == pytest.approx(0.5 / (CONTACT_GATE_M + 2.0))


def test_the_gate_widens_with_the_reports_age_up_to_its_cap() -> None:
    still = _report(2, 0.0, 0.0, 0.0, speed=0.0)
    assert gate_ratio((12.0, 0.0), 5.0, still) > 1.0
    assert gate_ratio((12.0, 0.0), 10.0, still) <= 1.0
    assert gate_ratio((CONTACT_GATE_MAX_M, 0.0), 1000.0, still) == pytest.approx(1.0)


def test_a_hulls_echo_is_the_neighbour_it_is_nearest_to_in_gate_units() -> None:
    fresh = _report(2, 9.0, 0.0, 0.0, speed=0.0)  # gate 4 m: the echo is 3 m off, 0.75 of it
    old = _report(3, 0.0, 0.0, 5.0, speed=0.0)  # gate 13 m: the echo is 2 m off, 0.15 of it
    assert nearest_neighbour((0.0, 3.0), 10.0, [fresh, old]) == (3, pytest.approx(2.0 / 13.0))


def test_a_hulls_echo_beyond_every_gate_is_still_the_nearest_neighbours() -> None:
    vid, ratio = nearest_neighbour((0.0, 40.0), 0.0, [_report(2, 0.0, 0.0, 0.0)]) or (None, 0.0)
    assert vid == 2 and ratio > 1.0


def test_no_neighbour_heard_no_hull() -> None:
    assert nearest_neighbour((0.0, 3.0), 0.0, []) is None


def test_an_echo_off_a_mapped_obstacle_is_the_obstacles() -> None:
    rock = CircleObstacle((0.0, 10.0), 5.0, 3.0)
    assert on_mapped_obstacle((0.0, 5.2), (rock,))
    assert not on_mapped_obstacle((0.0, 3.0), (rock,))


def test_a_track_starts_at_its_fix_with_the_velocity_its_nav_gave_over_ground() -> None:
    c = start_track(_report(2, 0.0, 0.0, 0.0), (1.0, 2.0), 7.0, (0.2, 0.0))
    assert (c.vehicle_id, c.t_s, c.position_ne_m) == (2, 7.0, (1.0, 2.0))
    assert c.velocity_ne_mps == pytest.approx((0.2, 1.5))


def test_a_track_learns_that_its_neighbour_slowed_from_its_fixes() -> None:
    # the NAV says 1.5 m/s east; the hull's echoes stand still
    c = start_track(_report(2, 0.0, 0.0, 0.0), (0.0, 10.0), 0.0, (0.0, 0.0))
    for k in range(1, 9):
        c = update_track(c, (0.0, 10.0), 0.5 * k)
    assert abs(c.velocity_ne_mps[1]) < 0.3 and c.position_ne_m[1] == pytest.approx(10.0, abs=0.3)


def test_a_fix_older_than_the_track_is_ignored() -> None:
    c = start_track(_report(2, 0.0, 0.0, 0.0), (0.0, 10.0), 5.0, (0.0, 0.0))
    assert update_track(c, (0.0, 0.0), 4.0) is c


def test_a_track_is_kept_clear_of_run_on_at_its_velocity_for_separation_only() -> None:
    c = start_track(_report(2, 9.0, 0.0, -13.5), (0.0, 0.0), 9.0, (0.0, 0.0))
    c = update_track(c, (0.0, 1.5), 10.0)  # as the NAV said: 1.5 m/s east
    (p,) = contact_predictions({2: c}, 11.0, np.array([0.0, 2.0]))
    assert p.positions_ne_m == pytest.approx(np.array([[0.0, 3.0], [0.0, 6.0]]), abs=0.05)
    assert p.desired_offset_ne_m is None and p.reported_t_s == 10.0


def test_an_echo_goes_to_the_track_whose_gate_holds_it_or_to_none() -> None:
    near = start_track(_report(2, 0.0, 0.0, 0.0), (0.0, 0.0), 10.0, (0.0, 0.0))
    far = start_track(_report(2, 0.0, 0.0, 0.0), (0.0, 30.0), 10.0, (0.0, 0.0))
    tracks = {1: near, 2: far}
    assert nearest_track((0.5, 0.0), 10.2, tracks) == 1
    assert nearest_track((0.0, 29.0), 10.2, tracks) == 2
    assert nearest_track((0.0, 15.0), 10.2, tracks) is None


def test_a_track_not_fixed_again_is_never_predicted_past_the_longest_hold() -> None:
    c = update_track(start_track(_report(2, 0.0, 0.0, 0.0), (0.0, 0.0), 0.0, (0.0, 0.0)), (0.0, 1.5), 1.0)
    assert contact_predictions({2: c}, 1.0 + CONTACT_UNSEEN_HOLD_S + 0.1, np.array([0.0])) == ()


def _still_track(n: float, e: float) -> ContactTrack:
    return start_track(_report(2, 0.0, 0.0, 0.0, speed=0.0), (n, e), 0.0, (0.0, 0.0))


def _looking_north(t_s: float) -> Estimate:
    return Estimate(t_s, 0.0, 0.0, 0.0, 1.5, 0.0, 0.0)


def test_a_track_the_sweep_can_see_is_dropped_after_the_short_hold() -> None:
    ahead = {1: _still_track(10.0, 0.0)}
    assert live_tracks(ahead, _looking_north(CONTACT_HOLD_S - 0.1), math.radians(60.0), 60.0) == ahead
    assert live_tracks(ahead, _looking_north(CONTACT_HOLD_S + 0.1), math.radians(60.0), 60.0) == {}


def test_a_track_abeam_where_the_sweep_cannot_see_is_held_longer() -> None:
    abeam = {1: _still_track(0.0, 10.0)}
    assert live_tracks(abeam, _looking_north(CONTACT_UNSEEN_HOLD_S - 0.1), math.radians(60.0), 60.0) == abeam
    assert live_tracks(abeam, _looking_north(CONTACT_UNSEEN_HOLD_S + 0.1), math.radians(60.0), 60.0) == {}


def test_the_sweep_reaches_ahead_within_its_arc_and_range_only() -> None:
    est = _looking_north(0.0)
    assert in_sweep((10.0, 5.0), est, math.radians(60.0), 60.0)
    assert not in_sweep((-10.0, 0.0), est, math.radians(60.0), 60.0)
    assert not in_sweep((70.0, 0.0), est, math.radians(60.0), 60.0)


def test_a_track_gates_as_a_report_through_the_water() -> None:
    c = start_track(_report(2, 0.0, 0.0, 0.0), (0.0, 0.0), 0.0, (0.3, 0.0))
    r = c.as_report((0.3, 0.0))
    assert r.heading_rad == pytest.approx(EAST) and r.speed_mps == pytest.approx(1.5)


def test_a_return_continues_the_run_of_the_one_before_within_the_gap_beyond_the_beams_step() -> None:
    assert continues_run((0.0, 0.0), (0.0, ECHO_RUN_GAP_M + 0.7), 0.8)
    assert not continues_run((0.0, 0.0), (0.0, ECHO_RUN_GAP_M + 0.9), 0.8)


def test_a_runs_extent_is_its_widest_span() -> None:
    assert run_extent_m([(0.0, 0.0), (3.0, 4.0), (1.0, 1.0)]) == pytest.approx(5.0)
    assert run_extent_m([(2.0, 2.0)]) == 0.0
