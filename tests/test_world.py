"""Specification of the obstacle world (vehicle_model.world)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehicle_model.world import Circle, Obstacle, Polygon, World, WorldError

TOL_M = 1e-9

UNIT_SQUARE = Polygon(((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)))

# L shape: a southern arm n in [10, 11], e in [0, 5] and an eastern arm
# n in [10, 15], e in [4, 5]; the notch n in (11, 15], e in [0, 4) is outside.
L_SHAPE = Polygon(((10.0, 0.0), (10.0, 5.0), (15.0, 5.0), (15.0, 4.0), (11.0, 4.0), (11.0, 0.0)))


def reversed_polygon(polygon: Polygon) -> Polygon:
    return Polygon(tuple(reversed(polygon.vertices_ne_m)))


# --------------------------------------------------------------------------- #
# Scalar reference implementations (deliberately loop-based, independent of
# the vectorised code under test).
# --------------------------------------------------------------------------- #


def ref_segment_distance(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    dn, de = b[0] - a[0], b[1] - a[1]
    len_sq = dn * dn + de * de
    t = 0.0 if len_sq == 0.0 else ((p[0] - a[0]) * dn + (p[1] - a[1]) * de) / len_sq
    t = min(1.0, max(0.0, t))
    return math.hypot(p[0] - (a[0] + t * dn), p[1] - (a[1] + t * de))


def ref_inside(p: tuple[float, float], verts: tuple[tuple[float, float], ...]) -> bool:
    inside = False
    for i in range(len(verts)):
        a, b = verts[i], verts[(i + 1) % len(verts)]
        if (a[1] > p[1]) != (b[1] > p[1]):
            n_cross = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            if n_cross > p[0]:
                inside = not inside
    return inside


def ref_signed_distance(p: tuple[float, float], obstacle: Obstacle) -> float:
    if isinstance(obstacle, Circle):
        c = obstacle.center_ne_m
        return math.hypot(p[0] - c[0], p[1] - c[1]) - obstacle.radius_m
    verts = obstacle.vertices_ne_m
    dist = min(ref_segment_distance(p, verts[i], verts[(i + 1) % len(verts)]) for i in range(len(verts)))
    return -dist if ref_inside(p, verts) else dist


def ref_ray(o: tuple[float, float], bearing: float, obstacle: Obstacle) -> float:
    un, ue = math.cos(bearing), math.sin(bearing)
    if ref_signed_distance(o, obstacle) <= 0.0:
        return 0.0
    if isinstance(obstacle, Circle):
        c = obstacle.center_ne_m
        mn, me = o[0] - c[0], o[1] - c[1]
        b = mn * un + me * ue
        k = mn * mn + me * me - obstacle.radius_m**2
        disc = b * b - k
        if disc <= 0.0 or b >= 0.0:
            return math.inf
        return -b - math.sqrt(disc)
    best = math.inf
    verts = obstacle.vertices_ne_m
    for i in range(len(verts)):
        a, e = verts[i], verts[(i + 1) % len(verts)]
        dn, de = e[0] - a[0], e[1] - a[1]
        denom = un * de - ue * dn
        if denom == 0.0:
            continue
        wn, we = a[0] - o[0], a[1] - o[1]
        t = (wn * de - we * dn) / denom
        v = (wn * ue - we * un) / denom
        if t >= 0.0 and 0.0 <= v <= 1.0:
            best = min(best, t)
    return best


def random_world(rng: np.random.Generator) -> World:
    obstacles: list[Obstacle] = []
    for _ in range(4):
        center = rng.uniform(-50.0, 50.0, size=2)
        obstacles.append(Circle((float(center[0]), float(center[1])), float(rng.uniform(1.0, 10.0))))
        # Star-shaped (hence simple) polygon: sorted angles, random radii.
        n_vertices = int(rng.integers(3, 9))
        angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, size=n_vertices))
        radii = rng.uniform(2.0, 12.0, size=n_vertices)
        middle = rng.uniform(-50.0, 50.0, size=2)
        verts = tuple(
            (float(middle[0] + r * np.cos(a)), float(middle[1] + r * np.sin(a)))
            for a, r in zip(angles, radii, strict=True)
        )
        obstacles.append(Polygon(verts))
    return World(tuple(obstacles))


# --------------------------------------------------------------------------- #
# Circle signed distance
# --------------------------------------------------------------------------- #


def test_circle_signed_distance_outside_is_gap_to_surface() -> None:
    world = World((Circle((0.0, 0.0), 2.0),))
    # |(3, 4)| = 5, minus R = 2.
    assert world.signed_distance_m(np.array([[3.0, 4.0]]))[0, 0] == pytest.approx(3.0, abs=TOL_M)


def test_circle_signed_distance_inside_is_negative_depth() -> None:
    world = World((Circle((1.0, 1.0), 2.0),))
    phi = world.signed_distance_m(np.array([[1.5, 1.0], [1.0, 1.0]]))
    np.testing.assert_allclose(phi[:, 0], [-1.5, -2.0], atol=TOL_M)


def test_circle_signed_distance_on_surface_is_zero() -> None:
    world = World((Circle((0.0, 0.0), 2.0),))
    s = 2.0 / math.sqrt(2.0)
    phi = world.signed_distance_m(np.array([[0.0, 2.0], [-2.0, 0.0], [s, -s]]))
    np.testing.assert_allclose(phi[:, 0], 0.0, atol=TOL_M)


# --------------------------------------------------------------------------- #
# Polygon signed distance
# --------------------------------------------------------------------------- #


def test_polygon_signed_distance_to_an_edge_is_perpendicular_distance() -> None:
    world = World((UNIT_SQUARE,))
    assert world.signed_distance_m(np.array([[2.0, 0.5]]))[0, 0] == pytest.approx(1.0, abs=TOL_M)


def test_polygon_signed_distance_beyond_a_corner_is_distance_to_the_vertex() -> None:
    world = World((UNIT_SQUARE,))
    assert world.signed_distance_m(np.array([[2.0, 2.0]]))[0, 0] == pytest.approx(math.sqrt(2.0), abs=TOL_M)


def test_polygon_signed_distance_is_negative_inside_a_square() -> None:
    world = World((UNIT_SQUARE,))
    # Nearest edge of (0.5, 0.25) is e = 0.
    assert world.signed_distance_m(np.array([[0.5, 0.25]]))[0, 0] == pytest.approx(-0.25, abs=TOL_M)


def test_polygon_signed_distance_is_zero_on_an_edge_and_a_vertex() -> None:
    world = World((UNIT_SQUARE,))
    phi = world.signed_distance_m(np.array([[1.0, 0.5], [0.0, 0.0]]))
    np.testing.assert_allclose(phi[:, 0], 0.0, atol=TOL_M)


def test_point_in_the_notch_of_a_non_convex_polygon_is_outside() -> None:
    world = World((L_SHAPE,))
    # (13, 2) is 2 m from the inner edges e = 4 and n = 11.
    assert world.signed_distance_m(np.array([[13.0, 2.0]]))[0, 0] == pytest.approx(2.0, abs=TOL_M)


def test_point_in_an_arm_of_a_non_convex_polygon_is_inside() -> None:
    world = World((L_SHAPE,))
    phi = world.signed_distance_m(np.array([[10.5, 2.0], [14.0, 4.5]]))
    np.testing.assert_allclose(phi[:, 0], [-0.5, -0.5], atol=TOL_M)


def test_vertex_orientation_does_not_change_signed_distance() -> None:
    rng = np.random.default_rng(20240601)
    points = rng.uniform(8.0, 17.0, size=(200, 2)) - np.array([0.0, 8.0])
    forward = World((L_SHAPE,)).signed_distance_m(points)
    backward = World((reversed_polygon(L_SHAPE),)).signed_distance_m(points)
    np.testing.assert_allclose(forward, backward, atol=TOL_M)


def test_vertex_orientation_does_not_change_ray_ranges() -> None:
    rng = np.random.default_rng(7)
    origins = rng.uniform(-5.0, 20.0, size=(200, 2))
    bearings = rng.uniform(-np.pi, np.pi, size=200)
    forward = World((L_SHAPE,)).ray_cast_m(origins, bearings, 100.0)
    backward = World((reversed_polygon(L_SHAPE),)).ray_cast_m(origins, bearings, 100.0)
    np.testing.assert_allclose(forward, backward, atol=TOL_M)


def test_signed_distance_columns_follow_obstacle_order() -> None:
    world = World((UNIT_SQUARE, Circle((10.0, 0.0), 1.0), L_SHAPE))
    phi = world.signed_distance_m(np.array([[2.0, 0.5]]))
    # Square edge n = 1; circle |(-8, 0.5)| - 1; L-shape edge n = 10 (e = 0.5 in [0, 5]).
    expected = [1.0, math.hypot(8.0, 0.5) - 1.0, 8.0]
    assert phi.shape == (1, 3)
    np.testing.assert_allclose(phi[0], expected, atol=TOL_M)


def test_a_single_point_of_shape_2_is_accepted_and_gives_a_2d_result() -> None:
    world = World((Circle((0.0, 0.0), 1.0),))
    phi = world.signed_distance_m(np.array([3.0, 0.0]))
    assert phi.shape == (1, 1)
    assert phi[0, 0] == pytest.approx(2.0, abs=TOL_M)


def test_an_empty_batch_gives_empty_results() -> None:
    world = World((Circle((0.0, 0.0), 1.0), UNIT_SQUARE))
    points = np.empty((0, 2))
    assert world.signed_distance_m(points).shape == (0, 2)
    assert world.clearance_m(points).shape == (0,)
    assert world.ray_cast_m(points, np.empty(0), 10.0).shape == (0,)


# --------------------------------------------------------------------------- #
# Clearance, nearest obstacle, collision
# --------------------------------------------------------------------------- #


def test_clearance_is_the_minimum_signed_distance_over_obstacles() -> None:
    world = World((Circle((10.0, 0.0), 1.0), Circle((0.0, 5.0), 2.0)))
    # From the origin: 10 - 1 = 9 and 5 - 2 = 3.
    assert world.clearance_m(np.array([[0.0, 0.0]]))[0] == pytest.approx(3.0, abs=TOL_M)


def test_nearest_obstacle_is_the_index_achieving_the_clearance() -> None:
    world = World((Circle((10.0, 0.0), 1.0), Circle((0.0, 5.0), 2.0), UNIT_SQUARE))
    points = np.array([[0.0, 0.0], [9.0, 0.0], [0.0, 4.0], [0.5, 0.5]])
    np.testing.assert_array_equal(world.nearest_obstacle(points), [2, 0, 1, 2])


def test_collides_when_clearance_is_below_the_radius() -> None:
    world = World((Circle((0.0, 0.0), 1.0),))
    points = np.array([[2.0, 0.0]])  # clearance 1 m
    assert world.collides(points, radius_m=1.5).tolist() == [True]
    assert world.collides(points, radius_m=0.5).tolist() == [False]


def test_touching_the_surface_is_not_a_collision() -> None:
    world = World((UNIT_SQUARE,))
    points = np.array([[1.0, 0.5], [0.5, 0.5], [3.0, 0.5]])
    assert world.collides(points).tolist() == [False, True, False]


def test_empty_world_has_infinite_clearance_and_no_collisions() -> None:
    world = World.empty()
    points = np.array([[0.0, 0.0], [1.0, -2.0]])
    assert len(world) == 0
    assert world.signed_distance_m(points).shape == (2, 0)
    np.testing.assert_array_equal(world.clearance_m(points), [np.inf, np.inf])
    np.testing.assert_array_equal(world.nearest_obstacle(points), [-1, -1])
    assert world.collides(points, radius_m=100.0).tolist() == [False, False]


def test_empty_world_ray_ranges_are_infinite() -> None:
    ranges = World.empty().ray_cast_m(np.array([[0.0, 0.0], [3.0, 4.0]]), np.array([0.0, 1.0]), 50.0)
    np.testing.assert_array_equal(ranges, [np.inf, np.inf])


def test_len_counts_obstacles() -> None:
    assert len(World((UNIT_SQUARE, Circle((5.0, 5.0), 1.0)))) == 2


# --------------------------------------------------------------------------- #
# Ray casting
# --------------------------------------------------------------------------- #


def test_ray_hits_a_circle_head_on_at_centre_distance_minus_radius() -> None:
    world = World((Circle((50.0, 0.0), 10.0),))
    assert world.ray_cast_m(np.array([0.0, 0.0]), 0.0, 100.0)[0] == pytest.approx(40.0, abs=TOL_M)


def test_ray_hits_a_circle_off_centre_at_the_chord_entry() -> None:
    world = World((Circle((50.0, 0.0), 10.0),))
    # Offset 6 m: entry at n = 50 - sqrt(100 - 36) = 42.
    assert world.ray_cast_m(np.array([0.0, 6.0]), 0.0, 100.0)[0] == pytest.approx(42.0, abs=TOL_M)


def test_ray_exactly_tangent_to_a_circle_is_a_miss() -> None:
    world = World((Circle((50.0, 0.0), 10.0),))
    assert world.ray_cast_m(np.array([0.0, 10.0]), 0.0, 100.0)[0] == np.inf


def test_ray_passing_beside_a_circle_is_a_miss() -> None:
    world = World((Circle((50.0, 0.0), 10.0),))
    assert world.ray_cast_m(np.array([0.0, 10.5]), 0.0, 100.0)[0] == np.inf


def test_ray_pointing_away_from_a_circle_is_a_miss() -> None:
    world = World((Circle((50.0, 0.0), 10.0),))
    assert world.ray_cast_m(np.array([0.0, 0.0]), math.pi, 100.0)[0] == np.inf


def test_ray_hits_the_nearer_of_two_circles() -> None:
    world = World((Circle((50.0, 0.0), 10.0), Circle((30.0, 0.0), 5.0)))
    assert world.ray_cast_m(np.array([0.0, 0.0]), 0.0, 100.0)[0] == pytest.approx(25.0, abs=TOL_M)


def test_ray_hit_beyond_max_range_is_reported_as_inf() -> None:
    world = World((Circle((50.0, 0.0), 10.0),))
    assert world.ray_cast_m(np.array([0.0, 0.0]), 0.0, 39.0)[0] == np.inf


def test_ray_hit_at_exactly_max_range_is_reported() -> None:
    world = World((Circle((50.0, 0.0), 10.0),))
    assert world.ray_cast_m(np.array([0.0, 0.0]), 0.0, 40.0)[0] == pytest.approx(40.0, abs=TOL_M)


def test_ray_hits_a_polygon_edge_at_an_oblique_angle() -> None:
    square = Polygon(((10.0, -10.0), (30.0, -10.0), (30.0, 10.0), (10.0, 10.0)))
    bearing = math.radians(30.0)
    # Edge n = 10 is met where t cos(30 deg) = 10 (at e = 10 tan(30 deg) ~ 5.77, on the edge).
    expected = 10.0 / math.cos(bearing)
    assert World((square,)).ray_cast_m(np.array([0.0, 0.0]), bearing, 100.0)[0] == pytest.approx(expected, abs=TOL_M)


def test_ray_through_a_non_convex_notch_hits_the_far_arm() -> None:
    # Along n = 13 from e = -3 the ray crosses the notch (outside) and meets
    # the eastern arm at e = 4, not the convex hull (which it meets at e = 2).
    ranges = World((L_SHAPE,)).ray_cast_m(np.array([13.0, -3.0]), math.pi / 2.0, 100.0)
    assert ranges[0] == pytest.approx(7.0, abs=TOL_M)


def test_ray_through_a_polygon_vertex_is_a_hit() -> None:
    # Diagonal ray from (-1, -1) meets the unit square at its vertex (0, 0).
    ranges = World((UNIT_SQUARE,)).ray_cast_m(np.array([-1.0, -1.0]), math.pi / 4.0, 10.0)
    assert ranges[0] == pytest.approx(math.sqrt(2.0), abs=TOL_M)


def test_ray_from_inside_a_circle_has_zero_range() -> None:
    world = World((Circle((0.0, 0.0), 5.0),))
    assert world.ray_cast_m(np.array([1.0, 1.0]), 0.3, 100.0)[0] == 0.0


def test_ray_from_inside_a_polygon_has_zero_range() -> None:
    world = World((L_SHAPE,))
    assert world.ray_cast_m(np.array([10.5, 2.0]), 1.2, 100.0)[0] == 0.0


def test_scalar_bearing_is_broadcast_over_many_origins() -> None:
    world = World((Circle((50.0, 0.0), 10.0),))
    origins = np.array([[0.0, 0.0], [5.0, 0.0], [-5.0, 0.0]])
    np.testing.assert_allclose(world.ray_cast_m(origins, 0.0, 100.0), [40.0, 35.0, 45.0], atol=TOL_M)


def test_single_origin_is_broadcast_over_a_fan_of_bearings() -> None:
    world = World(
        (
            Circle((50.0, 0.0), 10.0),
            Circle((0.0, 30.0), 10.0),
            Circle((-20.0, 0.0), 10.0),
        )
    )
    bearings = np.array([0.0, math.pi / 2.0, math.pi, -math.pi / 2.0])
    ranges = world.ray_cast_m(np.array([0.0, 0.0]), bearings, 100.0)
    np.testing.assert_allclose(ranges, [40.0, 20.0, 10.0, np.inf], atol=TOL_M)


def test_mismatched_origin_and_bearing_counts_are_rejected() -> None:
    world = World((UNIT_SQUARE,))
    with pytest.raises(WorldError, match="cannot broadcast 3 origins against 2 bearings"):
        world.ray_cast_m(np.zeros((3, 2)), np.zeros(2), 10.0)


@pytest.mark.parametrize("max_range_m", [0.0, -1.0, math.nan])
def test_non_positive_or_nan_max_range_is_rejected(max_range_m: float) -> None:
    with pytest.raises(WorldError, match="expected max_range_m > 0"):
        World.empty().ray_cast_m(np.zeros(2), 0.0, max_range_m)


# --------------------------------------------------------------------------- #
# Vectorised results against the scalar reference
# --------------------------------------------------------------------------- #


def test_vectorised_signed_distance_matches_a_per_point_reference() -> None:
    rng = np.random.default_rng(12345)
    world = random_world(rng)
    points = rng.uniform(-65.0, 65.0, size=(300, 2))
    phi = world.signed_distance_m(points)
    expected = np.array(
        [[ref_signed_distance((float(p[0]), float(p[1])), ob) for ob in world.obstacles] for p in points]
    )
    np.testing.assert_allclose(phi, expected, atol=1e-9)
    np.testing.assert_allclose(world.clearance_m(points), expected.min(axis=1), atol=1e-9)
    np.testing.assert_array_equal(world.nearest_obstacle(points), expected.argmin(axis=1))


def test_vectorised_ray_cast_matches_a_per_ray_reference() -> None:
    rng = np.random.default_rng(54321)
    world = random_world(rng)
    origins = rng.uniform(-65.0, 65.0, size=(300, 2))
    bearings = rng.uniform(-np.pi, np.pi, size=300)
    max_range_m = 80.0
    ranges = world.ray_cast_m(origins, bearings, max_range_m)
    expected = []
    for o, b in zip(origins, bearings, strict=True):
        best = min(ref_ray((float(o[0]), float(o[1])), float(b), ob) for ob in world.obstacles)
        expected.append(best if best <= max_range_m else math.inf)
    np.testing.assert_allclose(ranges, np.array(expected), atol=1e-7)


def test_one_ray_query_matches_the_batched_query() -> None:
    rng = np.random.default_rng(2468)
    world = random_world(rng)
    origins = rng.uniform(-65.0, 65.0, size=(300, 2))
    bearings = rng.uniform(-np.pi, np.pi, size=300)
    ranges = world.ray_cast_m(origins, bearings, 80.0)
    for o, b, expected in zip(origins, bearings, ranges, strict=True):
        assert world.ray_cast_one_m(float(o[0]), float(o[1]), float(b), 80.0) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    ("origin", "bearing", "expected"),
    [
        ((0.0, 0.0), 0.0, 40.0),  # head on
        ((0.0, 10.0), 0.0, math.inf),  # tangent: a miss
        ((0.0, 0.0), math.pi, math.inf),  # pointing away
        ((50.0, 0.0), 0.3, 0.0),  # from inside
    ],
)
def test_one_ray_query_on_a_circle(origin: tuple[float, float], bearing: float, expected: float) -> None:
    world = World((Circle((50.0, 0.0), 10.0),))
    assert world.ray_cast_one_m(*origin, bearing, 100.0) == pytest.approx(expected, abs=TOL_M)
    assert world.ray_cast_one_m(*origin, bearing, 39.0) == (0.0 if expected == 0.0 else math.inf)


def test_one_ray_query_rejects_non_finite_input() -> None:
    world = World((Circle((50.0, 0.0), 10.0),))
    with pytest.raises(WorldError):
        world.ray_cast_one_m(math.nan, 0.0, 0.0, 10.0)
    with pytest.raises(WorldError):
        world.ray_cast_one_m(0.0, 0.0, math.inf, 10.0)
    with pytest.raises(WorldError):
        world.ray_cast_one_m(0.0, 0.0, 0.0, 0.0)


# --------------------------------------------------------------------------- #
# Validation
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("radius_m", [-1.0, 0.0, math.inf, math.nan])
def test_circle_rejects_a_non_positive_or_non_finite_radius(radius_m: float) -> None:
    with pytest.raises(WorldError, match=r"Circle\.radius_m: expected a finite number > 0"):
        Circle((0.0, 0.0), radius_m)


def test_circle_rejects_nan_centre_coordinates() -> None:
    with pytest.raises(WorldError, match=r"Circle\.center_ne_m: expected finite coordinates"):
        Circle((math.nan, 0.0), 1.0)


def test_polygon_rejects_fewer_than_three_vertices() -> None:
    with pytest.raises(WorldError, match="expected at least 3 vertices, got 2"):
        Polygon(((0.0, 0.0), (1.0, 0.0)))


def test_polygon_rejects_collinear_vertices() -> None:
    with pytest.raises(WorldError, match="expected a polygon with non-zero area"):
        Polygon(((0.0, 0.0), (1.0, 1.0), (2.0, 2.0)))


def test_polygon_rejects_nan_vertex_coordinates() -> None:
    with pytest.raises(WorldError, match=r"Polygon\.vertices_ne_m\[1\]: expected finite coordinates"):
        Polygon(((0.0, 0.0), (1.0, math.nan), (0.0, 1.0)))


def test_world_rejects_an_object_that_is_not_an_obstacle() -> None:
    with pytest.raises(WorldError, match=r"World\.obstacles\[0\]: expected a Circle or Polygon"):
        World(((0.0, 0.0),))  # type: ignore[arg-type]


def test_queries_reject_points_of_the_wrong_shape() -> None:
    with pytest.raises(WorldError, match=r"expected shape \(N, 2\) or \(2,\), got \(4, 3\)"):
        World.empty().signed_distance_m(np.zeros((4, 3)))


def test_queries_reject_nan_points() -> None:
    with pytest.raises(WorldError, match="expected finite coordinates"):
        World.empty().clearance_m(np.array([[0.0, math.nan]]))


def test_collides_rejects_a_negative_radius() -> None:
    with pytest.raises(WorldError, match="expected a finite radius_m >= 0"):
        World.empty().collides(np.zeros(2), radius_m=-1.0)


def test_world_error_is_a_value_error() -> None:
    assert issubclass(WorldError, ValueError)


def test_ray_running_along_a_polygon_edge_hits_its_first_vertex() -> None:
    # Along n = 0 towards +east from e = -1: collinear with the square's edge
    # (0, 1)-(0, 0); the first contact is the vertex (0, 0).
    ranges = World((UNIT_SQUARE,)).ray_cast_m(np.array([0.0, -1.0]), math.pi / 2.0, 10.0)
    assert ranges[0] == pytest.approx(1.0, abs=TOL_M)
