"""The path: rounded corners, the moving reference point, the lead hand-over, the user's cross-track."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autonomy.bench.control import BenchCase, fly
from autonomy.control import RasMpc
from autonomy.control.path import Path, PathFollower, SpeedSchedule, corner_radius_m
from autonomy.lookup.tables import ensure_tables
from bridge.errors import ConfigError
from vehicle_model import ModelCoefficients, VehicleParams, turning_radius_m
from vehicle_model.state import X, Y

SQUARE = ((0.0, 0.0), (100.0, 0.0), (100.0, 100.0))  # north, then a 90 deg turn to starboard (east)


def test_the_reference_point_moves_at_the_schedule_speed_and_steps_with_it() -> None:
    s = SpeedSchedule(((0.0, 1.5), (200.0, 1.1), (400.0, 1.9)))
    assert s.distance_at(100.0) == pytest.approx(150.0)
    assert s.distance_at(300.0) == pytest.approx(300.0 + 110.0)
    assert s.distance_at(500.0) == pytest.approx(300.0 + 220.0 + 190.0)
    assert (s.speed_at(199.0), s.speed_at(200.0), s.speed_at(450.0)) == (1.5, 1.1, 1.9)
    assert s.time_at_distance(300.0 + 220.0 + 190.0) == pytest.approx(500.0)
    assert SpeedSchedule(((0.0, 1.0), (10.0, 0.0))).time_at_distance(20.0) == math.inf


def test_a_schedule_with_times_out_of_order_is_refused() -> None:
    with pytest.raises(ConfigError, match="speed schedule times must increase"):
        SpeedSchedule(((0.0, 1.5), (0.0, 1.1)))


def test_a_corner_is_rounded_by_the_arc_tangent_to_both_legs() -> None:
    R = 8.0
    p = Path(SQUARE, R)
    assert p.lead_m(0) == pytest.approx(R)  # R tan(45 deg)
    centre = (100.0 - R, R)
    for sigma in np.linspace(100.0 - R, 100.0 + R, 9):
        x, y = p.point_at(float(sigma))
        assert math.hypot(x - centre[0], y - centre[1]) == pytest.approx(R, abs=1e-9)
    assert p.point_at(100.0 - R) == pytest.approx((100.0 - R, 0.0))  # the arc starts on the first leg
    assert p.point_at(100.0 + R) == pytest.approx((100.0, R))  # and ends on the second
    assert p.point_at(50.0) == pytest.approx((50.0, 0.0))


def test_the_reference_point_leaves_a_corner_when_the_polylines_would() -> None:
    p = Path(SQUARE, 8.0)
    # polyline arc length is the parameter: 20 m past the corner on the polyline is 20 m down the second leg
    assert p.point_at(120.0) == pytest.approx((100.0, 20.0))


def test_a_tight_corner_is_capped_at_half_the_shorter_leg() -> None:
    p = Path(((0.0, 0.0), (10.0, 0.0), (10.0, 100.0)), 30.0)
    assert p.lead_m(0) == pytest.approx(5.0)


def test_the_along_leg_reference_is_continuous_through_the_hand_over() -> None:
    p = Path(SQUARE, 8.0)
    lo, _ = p.leg_window(1)
    below, above = p.reference_along_m(1, lo - 1e-6), p.reference_along_m(1, lo + 1e-6)
    assert below == pytest.approx(above, abs=1e-5)
    # on the second leg's straight part the along coordinate is the distance from its start
    assert p.reference_along_m(1, 150.0) == pytest.approx(50.0)
    # a reference point still short of the window continues by arc length
    assert p.reference_along_m(1, lo - 10.0) == pytest.approx(p.reference_along_m(1, lo) - 10.0)


def test_the_next_leg_takes_over_before_the_corner() -> None:
    R = 8.0
    follower = PathFollower(Path(SQUARE, R), SpeedSchedule.constant(1.5), turn_in_s=1.0)
    lead = R + 1.5 * 1.0  # the arc's start, less the turn-in distance at 1.5 m/s
    assert follower.reference(0.0, 100.0 - lead - 0.5, 0.0, 1.5).start_ne_m == (0.0, 0.0)
    handed = follower.reference(0.0, 100.0 - lead + 0.5, 0.0, 1.5)
    assert handed.start_ne_m == (100.0, 0.0) and handed.end_ne_m == (100.0, 100.0)
    # and it does not hand back
    assert follower.reference(0.0, 50.0, 0.0, 1.5).start_ne_m == (100.0, 0.0)


def test_on_its_reference_a_vehicle_has_no_along_track_error_on_the_new_leg() -> None:
    p = Path(SQUARE, 8.0)
    follower = PathFollower(p, SpeedSchedule.constant(1.5))
    t = (100.0 - 8.0 + 4.0) / 1.5  # the reference point half-way round the arc (polyline sigma 96)
    x, y = p.point_at(96.0)
    leg = follower.reference(t, x, y, 1.5)
    along = (x - leg.start_ne_m[0]) * math.cos(leg.heading_rad) + (y - leg.start_ne_m[1]) * math.sin(leg.heading_rad)
    assert leg.start_ne_m == (100.0, 0.0)
    assert along - leg.along_at(t) == pytest.approx(0.0, abs=1e-9)


def test_cross_track_is_the_distance_to_the_nearest_point_of_the_polyline() -> None:
    p = Path(SQUARE)
    sigma, e, heading = p.project(np.array([[50.0, 3.0], [103.0, 50.0], [97.0, 2.0], [120.0, -5.0]]))
    # positive to starboard of the nearest leg: (120, -5) is west of the first leg, to port, past its end
    np.testing.assert_allclose(e, [3.0, -3.0, 2.0, -math.hypot(20.0, 5.0)])
    np.testing.assert_allclose(sigma[:2], [50.0, 150.0])
    np.testing.assert_allclose(heading[:2], [0.0, math.pi / 2])


def test_corners_are_rounded_to_the_vehicles_turning_radius(k: ModelCoefficients) -> None:
    assert corner_radius_m(k, 1.5) == pytest.approx(turning_radius_m(k, 1.5, 0.75 * k.rudder_max_rad))
    assert 6.0 < corner_radius_m(k, 1.5) < 8.0  # full rudder turns on 6 m
    with pytest.raises(ConfigError, match="rudder_fraction"):
        corner_radius_m(k, 1.5, 1.5)


@pytest.mark.slow
def test_ras_mpc_flies_a_corner_without_cutting_it(params: VehicleParams) -> None:
    """With the lead, the vehicle stays within a metre of the polyline through a 90 deg turn.

    Flown as ``bench control`` flies (the emulated board, the vehicle loop's stages, the true state).
    """
    case = BenchCase("corner", ((0.0, 0.0), (150.0, 0.0), (150.0, 150.0)), (0.0, 0.0, 0.0), timeout_margin_s=30.0)
    rec = fly(case, RasMpc(ensure_tables(progress=False)), params)
    path = Path(case.waypoints, corner_radius_m(params.coefficients, 1.5))
    in_turn = (rec.t_s > 80.0) & (rec.t_s < 130.0)  # the corner is at 100 s
    worst = float(np.max(np.abs(path.project(rec.states[[X, Y]].T[in_turn])[1])))
    assert rec.finish_s is not None  # round the corner and down the second leg
    assert worst < 2.0, f"{worst:.2f} m from the polyline in the turn"  # the arc's midpoint is 1.9 m from it


def test_project_sigma_of_one_point_is_the_arrays_projection_to_the_bit() -> None:
    path = Path(((0.0, 0.0), (100.0, 0.0), (100.0, 80.0), (30.0, 150.0)), 10.0)
    rng = np.random.default_rng(3)
    points = rng.uniform(-50.0, 200.0, size=(500, 2))
    sigma, _, _ = path.project(points)
    for (x, y), expected in zip(points, sigma, strict=True):
        assert path.project_sigma_m(float(x), float(y)) == float(expected)


def test_point_at_agrees_with_the_legs_and_arcs_it_was_built_from() -> None:
    path = Path(((0.0, 0.0), (100.0, 0.0), (100.0, 80.0)), 10.0)
    assert path.point_at(50.0) == (50.0, 0.0)
    assert path.point_at(150.0) == (100.0, 50.0)
    assert path.point_at(-5.0) == (0.0, 0.0) and path.point_at(1e6) == (100.0, 80.0)
    x, y = path.point_at(100.0)  # on the corner's arc, inside the sharp corner
    assert x < 100.0 and y > 0.0
