"""An obstacle no one circle models (a wall, a non-convex rock) is its parts: bounded circles covering every point.

The specification of map.py's parts: what is covered, how large a part may
be, that a gap between walls stays open, that a round rock stays one circle,
that memory is bounded by the cells and not by the sightings, and what the
acoustic link carries of them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from numpy.typing import NDArray

from autonomy.obstacles.map import (
    ObstacleMap,
    ObstacleMapConfig,
    body_direction,
    cell_keys,
    one_round_obstacle,
    own_circle,
    shadow_circles,
    thin_by_cell,
)
from autonomy.obstacles.passage import PassageWidth, passages_along
from autonomy.obstacles.points import WorldPoints
from autonomy.obstacles.welzl import EnclosingCircle
from autonomy.records import CircleObstacle, Estimate
from vehicle_model.sensors import RangeFinder, RangeFinderConfig
from vehicle_model.state import PSI, STATE_SIZE, X, Y
from vehicle_model.world import Circle, Polygon, World

D_S = 4.7  # wall_gap-101's safety distance
SIGMA_M = 0.3
K = 2.0  # ObstacleMapConfig.inflation_sigmas
R_PART = 4.0  # ObstacleMapConfig.part_max_radius_m

FloatArray = NDArray[np.float64]


def face_points(rng: np.random.Generator, n: int, length_m: float = 200.0) -> FloatArray:
    """``n`` returns off the face of a wall along north = 100, east -100 .. -100 + length, range noise 0.1 m."""
    east = rng.uniform(-100.0, -100.0 + length_m, n)
    north = 100.0 + rng.normal(0.0, 0.1, n)
    return np.column_stack((north, east))


def sweeps(m: ObstacleMap, rng: np.random.Generator, count: int, per_sweep: int = 200) -> list[FloatArray]:
    """``count`` ticks of a wall's face seen whole, ``per_sweep`` returns each (sigma 0.3 m); the points fed."""
    fed = []
    for i in range(count):
        p = face_points(rng, per_sweep)
        m.add_points(WorldPoints(np.full(per_sweep, float(i)), p, np.full(per_sweep, SIGMA_M)))
        m.tick(float(i))
        fed.append(p)
    return fed


def fly(m: ObstacleMap, world: World, start_ne_m: tuple[float, float], distance_m: float, seed: int) -> None:
    """Fly north from ``start`` at 1.5 m/s for ``distance_m``, pinging at 20 Hz, ticking at 1 Hz (nav std 0.3 m)."""
    rf = RangeFinder(RangeFinderConfig(), world, np.random.default_rng(seed))
    state = np.zeros(STATE_SIZE)
    for k in range(round(distance_m / 1.5 * 20.0)):
        t = k / 20.0
        state[X], state[Y], state[PSI] = start_ne_m[0] + 1.5 * t, start_ne_m[1], 0.0
        frame = rf.sample(t, state)
        if frame is not None:
            m.add_ping(frame, Estimate(t, state[X], state[Y], 0.0, 1.5, 0.0, 0.0, position_std_m=SIGMA_M))
        if (k + 1) % 20 == 0:
            m.tick(t)


def wall(north_m: float, east0_m: float, east1_m: float, thickness_m: float = 4.0) -> Polygon:
    return Polygon(
        ((north_m, east0_m), (north_m, east1_m), (north_m + thickness_m, east1_m), (north_m + thickness_m, east0_m))
    )


def discs(obstacles: tuple[CircleObstacle, ...]) -> shapely.Geometry:
    """The union of the circles, as shapely polygons fine enough (256 sides) to measure distances to a mm."""
    return shapely.union_all([shapely.Point(o.center_ne_m).buffer(o.radius_m, quad_segs=64) for o in obstacles])


# ---------------------------------------------------------------- a straight wall


def test_a_straight_walls_points_give_circles_none_larger_than_the_bound() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=D_S))
    sweeps(m, np.random.default_rng(1), 5)
    (rec,) = m.records()
    assert not rec.fitted and len(rec.parts) >= 200.0 / (2.0 * R_PART)
    for part in rec.parts:
        # The bare part is at most R_PART; its keep-clear circle adds k sigma.
        assert part.radius_m <= R_PART + K * SIGMA_M + 1e-9, part
    assert all(o.obstacle_id == rec.obstacle_id for o in m.obstacles())


def test_a_straight_walls_circles_cover_every_point_seen_by_k_sigma() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=D_S))
    fed = np.concatenate(sweeps(m, np.random.default_rng(2), 5))
    parts = m.records()[0].parts
    centres = np.array([p.center_ne_m for p in parts])
    radii = np.array([p.radius_m for p in parts])
    d = np.hypot(fed[:, None, 0] - centres[None, :, 0], fed[:, None, 1] - centres[None, :, 1])
    # Each of the 1000 points fed (not only those the map kept) is inside some part by k sigma.
    slack = (radii[None, :] - d - K * SIGMA_M).max(axis=1)
    assert slack.min() >= -1e-9, f"a point {-slack.min():.3g} m short of every part"


def test_a_walls_one_enclosing_circle_is_not_one_round_obstacle() -> None:
    pts = face_points(np.random.default_rng(3), 300)
    circle, fitted = own_circle(pts, ObstacleMapConfig(safety_m=D_S))
    # Half the wall's length: the circle that closed the gap beside it.
    assert not fitted and circle.radius_m == pytest.approx(100.0, abs=1.0)
    assert not one_round_obstacle(pts, circle, fitted, ObstacleMapConfig(safety_m=D_S))


# ---------------------------------------------------------------- a gap between two walls

GAP_M = 2.0 * D_S + 6.9  # wall_gap-101's thin gap
WALL_A = wall(100.0, -200.0, 3.0 - GAP_M / 2.0)
WALL_B = wall(100.0, 3.0 + GAP_M / 2.0, 200.0)


@pytest.fixture(scope="module")
def gap_map() -> ObstacleMap:
    """One vehicle's map of two walls with a gap, flown towards the gap from 80 m short to 30 m short of it."""
    m = ObstacleMap(ObstacleMapConfig(safety_m=D_S))
    fly(m, World((WALL_A, WALL_B)), (20.0, 0.0), 50.0, seed=1)
    return m


def test_two_walls_with_a_gap_stay_two_obstacles_of_parts(gap_map: ObstacleMap) -> None:
    recs = gap_map.records()
    assert len(recs) == 2 and all(r.parts for r in recs)
    # The single circles were 20 m in radius, each reaching over the gap to the other wall.
    assert max(o.radius_m for o in gap_map.obstacles()) <= R_PART + K * max(r.sigma_m for r in recs)


def test_a_gap_between_two_walls_seen_from_the_approach_stays_open_to_within_k_sigma_and_half_a_wall(
    gap_map: ObstacleMap,
) -> None:
    a, b = (tuple(o for o in gap_map.obstacles() if o.obstacle_id == r.obstacle_id) for r in gap_map.records())
    open_m = discs(a).distance(discs(b))
    # Each side loses at most k sigma (the keep-clear inflation) and half the wall's thickness (the bulge
    # of the part at the wall's end beyond its end face: R - l/2 <= w/2 for a part l long and w thick).
    sigma = max(r.sigma_m for r in gap_map.records())
    tolerance = 2.0 * (K * sigma + 4.0 / 2.0)
    assert GAP_M - tolerance <= open_m <= GAP_M + 0.5, (
        f"open {open_m:.2f} m, true {GAP_M:.2f} m, tolerance {tolerance:.2f} m"
    )


def test_a_gap_between_two_walls_reads_as_a_passage_for_a_line(gap_map: ObstacleMap) -> None:
    found = passages_along(
        (20.0, 3.0), (300.0, 3.0), gap_map.obstacles(), pattern_width_m=0.0, vehicle_margin_m=2.0, reach_m=20.0
    )
    assert found and all(p.width is not PassageWidth.BLOCKED for p in found)
    # Only gates between the two walls: none between two parts of one wall, none along a wall's face.
    ids = [o.obstacle_id for o in gap_map.obstacles()]
    assert all(ids[p.first] != ids[p.second] for p in found)
    assert all(abs(p.geometry.gate_mid_ne_m[1] - 3.0) < GAP_M / 2.0 for p in found)


def test_a_wall_seen_from_one_side_is_backed_behind_its_face_and_claims_no_more_water_in_front(
    gap_map: ObstacleMap,
) -> None:
    bare = ObstacleMap(ObstacleMapConfig(safety_m=D_S, shadow_parts=0))
    fly(bare, World((WALL_A, WALL_B)), (20.0, 0.0), 50.0, seed=1)
    front = min(o.center_ne_m[0] - o.radius_m for o in gap_map.obstacles())
    assert front == min(o.center_ne_m[0] - o.radius_m for o in bare.obstacles())
    # behind the 3 m thick face (north 100 to 103), what was never seen is kept clear of too
    assert max(o.center_ne_m[0] + o.radius_m for o in gap_map.obstacles()) > 100.0 + 3.0 * R_PART


def test_the_body_behind_a_face_lies_along_its_normal_on_the_side_the_looks_went() -> None:
    face = np.column_stack((np.full(5, 100.0), np.linspace(0.0, 5.0, 5)))  # along east, at north 100
    oblique = 5 * np.array([math.cos(0.6), math.sin(0.6)])  # looking north-east at it
    assert body_direction(face, oblique) == pytest.approx((1.0, 0.0))
    assert body_direction(face, -oblique) == pytest.approx((-1.0, 0.0))


def test_nothing_is_known_behind_a_face_seen_from_both_sides_or_edge_on() -> None:
    face = np.column_stack((np.full(5, 100.0), np.linspace(0.0, 5.0, 5)))
    assert body_direction(face, np.array([3.0, 0.0]) + np.array([-3.0, 0.0])) is None
    assert body_direction(face, np.array([0.0, 5.0])) is None
    assert body_direction(face, None) is None


def test_the_shadows_are_the_parts_own_size_stacked_a_radius_apart_behind_it() -> None:
    part = EnclosingCircle((100.0, 2.0), 4.0)
    assert shadow_circles(part, (1.0, 0.0), 2) == (
        EnclosingCircle((104.0, 2.0), 4.0),
        EnclosingCircle((108.0, 2.0), 4.0),
    )
    assert shadow_circles(part, None, 2) == () and shadow_circles(part, (1.0, 0.0), 0) == ()


# ---------------------------------------------------------------- a round rock

ROCK = Circle((60.0, 20.0), 10.0)


def test_an_arc_of_a_rock_stays_one_circle() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    fly(m, World((ROCK,)), (0.0, 0.0), 90.0, seed=3)
    (rec,) = m.records()
    assert rec.fitted and rec.parts == ()
    (obstacle,) = m.obstacles()
    assert (obstacle.center_ne_m, obstacle.radius_m) == (rec.center_ne_m, rec.keep_clear_radius_m)


def test_an_outline_of_a_rock_seen_all_round_stays_one_circle() -> None:
    a = np.linspace(0.0, 2.0 * math.pi, 60, endpoint=False)
    r = 25.0 + np.random.default_rng(4).normal(0.0, 0.1, a.size)
    pts = np.column_stack((300.0 + r * np.cos(a), 38.0 + r * np.sin(a)))
    config = ObstacleMapConfig(safety_m=4.0)
    circle, fitted = own_circle(pts, config)
    assert not fitted and one_round_obstacle(pts, circle, fitted, config)


def test_a_non_convex_rock_seen_from_inside_its_corner_is_parts_and_the_corner_stays_free() -> None:
    # An L of two 40 m arms, 6 m thick, its inside corner to the south-east; the pass ends 14 m from each arm.
    rock = Polygon(((300.0, 0.0), (340.0, 0.0), (340.0, 40.0), (334.0, 40.0), (334.0, 6.0), (300.0, 6.0)))
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.6))
    fly(m, World((rock,)), (270.0, 22.0), 50.0, seed=5)
    (rec,) = m.records()
    assert rec.parts and max(p.radius_m for p in rec.parts) <= R_PART + K * rec.sigma_m
    end = (320.0, 22.0)
    assert math.dist(end, rec.center_ne_m) < rec.radius_m, "the one circle held the vehicle in the corner"
    clearance = min(math.dist(end, p.center_ne_m) - p.radius_m for p in rec.parts)
    assert clearance > D_S, f"{clearance:.1f} m from the parts"


# ---------------------------------------------------------------- memory


def test_memory_stays_bounded_by_the_cells_a_wall_covers_not_by_its_sightings() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=D_S))
    rng = np.random.default_rng(6)
    sweeps(m, rng, 20)
    after_20 = m.points_held
    sweeps(m, rng, 100)
    cells = len(m.records()[0].parts)
    # 24000 points fed, 560 held: each cell keeps the hull of its points, whose vertices grow as the log of
    # the points in it (about (8/3) ln n for uniform points in a rectangle, Renyi and Sulanke 1963).
    assert m.points_held <= 20 * cells, (m.points_held, cells)
    assert m.points_held < 1.5 * after_20, f"{after_20} after 20 sightings, {m.points_held} after 120"


def test_thinning_keeps_each_cells_hull_so_every_point_stays_inside_its_cells_part() -> None:
    rng = np.random.default_rng(7)
    pts = face_points(rng, 2000, length_m=30.0)
    keys = cell_keys(pts, math.sqrt(2.0) * R_PART)
    kept, _, kept_keys = thin_by_cell(pts, np.full(len(pts), SIGMA_M), keys)
    assert len(kept) < len(pts) / 10
    for key in np.unique(keys):
        hull = shapely.MultiPoint(kept[kept_keys == key]).convex_hull
        inside = shapely.MultiPoint(pts[keys == key])
        assert hull.buffer(1e-9).covers(inside), f"cell {key}: a point thinned away outside the kept hull"


# ---------------------------------------------------------------- the acoustic link


def test_a_walls_parts_are_shared_one_obstacle_message_each_under_ids_of_their_own() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=D_S))
    sweeps(m, np.random.default_rng(8), 3)
    shared = m.parts_to_share(sender_id=2, t_s=3.0)
    assert len(shared) == len(m.records()[0].parts)
    assert len({s.obstacle_id for s in shared}) == len(shared)
    assert m.sightings_to_share(2, 3.0) == ()  # not also as its one circle
    assert m.parts_to_share(2, 4.0) == ()  # nothing changed


def test_a_neighbours_parts_of_a_wall_stay_parts_and_are_not_joined_into_one_circle() -> None:
    sender = ObstacleMap(ObstacleMapConfig(safety_m=D_S))
    sweeps(sender, np.random.default_rng(9), 3)
    receiver = ObstacleMap(ObstacleMapConfig(safety_m=D_S))
    for s in sender.parts_to_share(sender_id=2, t_s=3.0):
        receiver.add_sighting(s)
    biggest = max(o.radius_m for o in receiver.obstacles())
    assert biggest <= R_PART + K * SIGMA_M + 1e-9, f"a heard circle of {biggest:.1f} m"
    assert len(receiver.obstacles()) == len(sender.obstacles())
    # Heard one by one along the wall, each overlaps the last: one obstacle here, one decision in B.
    assert len(receiver) == 1


def test_the_first_part_shared_replaces_the_walls_one_circle_shared_before() -> None:
    sender = ObstacleMap(ObstacleMapConfig(safety_m=D_S))
    rng = np.random.default_rng(10)
    first = face_points(rng, 40, length_m=6.0)  # a first short look: one circle of 3 m
    sender.add_points(WorldPoints(np.zeros(40), first, np.full(40, SIGMA_M)))
    sender.tick(0.0)
    (whole,) = sender.sightings_to_share(2, 0.0)
    receiver = ObstacleMap(ObstacleMapConfig(safety_m=D_S))
    receiver.add_sighting(whole)
    sweeps(sender, rng, 3)
    parts = sender.parts_to_share(2, 3.0)
    assert whole.obstacle_id in {s.obstacle_id for s in parts}
    for s in parts:
        receiver.add_sighting(s)
    assert len(receiver.obstacles()) == len(parts), "the first report left beside the parts"
