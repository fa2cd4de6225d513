"""Pings to points, and the obstacle map: repeated sightings, neighbours' sightings, convergence on the truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autonomy.obstacles.map import (
    MapUpdate,
    ObstacleMap,
    ObstacleMapConfig,
    ObstacleSighting,
    angular_coverage,
    fuse_circles,
    holding_points,
    own_circle,
)
from autonomy.obstacles.passage import PassageWidth, PathRelation, passage_between, passages_along
from autonomy.obstacles.points import PingBuffer, WorldPoints, ping_points
from autonomy.obstacles.welzl import EnclosingCircle, smallest_enclosing_circle
from autonomy.records import CircleObstacle, Estimate
from bridge.errors import InputError
from bridge.records import RangeFrame
from vehicle_model.sensors import RangeFinder, RangeFinderConfig
from vehicle_model.state import PSI, STATE_SIZE, X, Y
from vehicle_model.world import Circle, World

RATE_HZ = 20.0
SPEED_MPS = 1.5
POSITION_STD_M = 0.3


def fly(
    m: ObstacleMap,
    world: World,
    start_ne_m: tuple[float, float],
    heading_rad: float,
    duration_s: float,
    seed: int,
    t0_s: float = 0.0,
) -> list[MapUpdate]:
    """Fly a straight line past the world's obstacles, pinging with the emulator's range finder, ticking at 1 Hz."""
    rf = RangeFinder(RangeFinderConfig(rate_hz=RATE_HZ), world, np.random.default_rng(seed))
    state = np.zeros(STATE_SIZE)
    updates: list[MapUpdate] = []
    for k in range(round(duration_s * RATE_HZ)):
        t = t0_s + k / RATE_HZ
        s = SPEED_MPS * (t - t0_s)
        state[X] = start_ne_m[0] + s * math.cos(heading_rad)
        state[Y] = start_ne_m[1] + s * math.sin(heading_rad)
        state[PSI] = heading_rad
        frame = rf.sample(t, state)
        if frame is not None:
            m.add_ping(frame, Estimate(t, state[X], state[Y], heading_rad, SPEED_MPS, 0.0, 0.0, position_std_m=0.3))
        if (k + 1) % round(RATE_HZ) == 0:
            updates.append(m.tick(t))
    return updates


def true_circle_inside(center: tuple[float, float], radius: float, truth: Circle) -> float:
    """How far the true circle sticks out of (center, radius): <= 0 when it is inside."""
    d = math.hypot(center[0] - truth.center_ne_m[0], center[1] - truth.center_ne_m[1])
    return d + truth.radius_m - radius


# ---------------------------------------------------------------- points


def test_a_ping_lands_where_the_pose_and_range_put_it() -> None:
    # Heading east (90 deg), beam 30 deg to starboard: bearing 120 deg.
    p = ping_points(
        [5.0], [math.radians(30.0)], [20.0], 10.0, 5.0, math.radians(90.0), 0.5, range_std_m=0.1, heading_std_rad=0.01
    )
    b = math.radians(120.0)
    assert p.points_ne_m[0] == pytest.approx((10.0 + 20.0 * math.cos(b), 5.0 + 20.0 * math.sin(b)))
    assert p.sigma_m[0] == pytest.approx(math.sqrt(0.5**2 + 0.1**2 + (20.0 * 0.01) ** 2))
    assert p.t_s.tolist() == [5.0]


def test_a_ping_remembers_the_way_it_looked() -> None:
    # what lies beyond a return, along its look, was never seen (map.py's shadows)
    p = ping_points(
        [5.0], [math.radians(30.0)], [20.0], 10.0, 5.0, math.radians(90.0), 0.5, range_std_m=0.1, heading_std_rad=0.01
    )
    b = math.radians(120.0)
    assert p.looks[0] == pytest.approx((math.cos(b), math.sin(b)))


def test_pings_without_a_return_are_dropped() -> None:
    p = ping_points(
        [0.0, 1.0, 2.0],
        [0.0, 0.1, 0.2],
        [math.nan, 12.0, math.inf],
        0.0,
        0.0,
        0.0,
        0.0,
        range_std_m=0,
        heading_std_rad=0,
    )
    assert p.t_s.tolist() == [1.0]
    assert p.points_ne_m[0] == pytest.approx((12.0 * math.cos(0.1), 12.0 * math.sin(0.1)))


def test_the_buffer_keeps_each_pings_pose() -> None:
    buf = PingBuffer(range_std_m=0.0, heading_std_rad=0.0)
    buf.add(RangeFrame(0.0, 0.0, 10.0, 60.0), Estimate(0.0, 0.0, 0.0, 0.0, 1.5, 0.0, 0.0))
    buf.add(RangeFrame(0.05, 0.0, None, 60.0), Estimate(0.05, 0.1, 0.0, 0.0, 1.5, 0.0, 0.0))
    buf.add(RangeFrame(0.1, 0.0, 10.0, 60.0), Estimate(0.1, 5.0, 0.0, math.pi / 2, 1.5, 0.0, 0.0, position_std_m=2))
    p = buf.drain()
    assert len(buf) == 0 and len(p) == 2
    assert p.points_ne_m == pytest.approx(np.array([[10.0, 0.0], [5.0, 10.0]]))
    assert p.sigma_m.tolist() == [0.0, 2.0]
    assert len(buf.drain()) == 0


def test_ping_points_rejects_mismatched_shapes_and_negative_ranges() -> None:
    with pytest.raises(InputError, match="bearing_rel_rad to be a scalar or an array of 2"):
        ping_points([0.0, 1.0], [0.0, 0.0, 0.0], [1.0, 1.0], 0, 0, 0, 0, range_std_m=0, heading_std_rad=0)
    with pytest.raises(InputError, match="ranges >= 0"):
        ping_points([0.0], [0.0], [-1.0], 0, 0, 0, 0, range_std_m=0, heading_std_rad=0)


# ---------------------------------------------------------------- the map, from the real range finder

TRUTH = Circle((60.0, 20.0), 10.0)


def test_one_pass_characterises_the_circle_and_the_keep_clear_circle_covers_it() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    updates = fly(m, World((TRUTH,)), (0.0, 0.0), 0.0, 60.0, seed=3)
    assert len(m) == 1
    (rec,) = m.records()
    err = math.hypot(rec.center_ne_m[0] - 60.0, rec.center_ne_m[1] - 20.0)
    # One side seen only: the arc's least-squares circle, not its enclosing
    # circle (which sat 1.2 m towards the viewer here; the bound was 1.5 m).
    assert rec.fitted
    assert err < 0.5, f"centre off by {err:.2f} m"
    assert abs(rec.radius_m - 10.0) < 1.0, f"radius {rec.radius_m:.2f} m, true 10 m"
    assert true_circle_inside(rec.center_ne_m, rec.keep_clear_radius_m, TRUTH) <= 0.0
    assert 0.3 < rec.confidence <= 0.6, "one side seen: about half the outline"
    assert rec.own and rec.heard_from == ()
    assert [u.created for u in updates if u.created] == [(1,)]
    (obstacle,) = m.obstacles()
    assert obstacle.radius_m == rec.keep_clear_radius_m and obstacle.safety_m == 4.0


def test_repeated_sightings_from_both_sides_merge_and_converge() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    world = World((TRUTH,))
    fly(m, world, (0.0, 0.0), 0.0, 60.0, seed=3)
    first = m.records()[0]
    fly(m, world, (120.0, 40.0), math.pi, 60.0, seed=4, t0_s=100.0)  # back on the other side, heading south
    assert len(m) == 1
    rec = m.records()[0]
    assert rec.sightings > first.sightings
    assert rec.confidence > first.confidence + 0.3
    err = math.hypot(rec.center_ne_m[0] - 60.0, rec.center_ne_m[1] - 20.0)
    assert err < 0.5, f"centre off by {err:.2f} m after both sides"
    assert abs(rec.radius_m - 10.0) < 0.5
    assert true_circle_inside(rec.center_ne_m, rec.keep_clear_radius_m, TRUTH) <= 0.0


def test_the_papers_thin_passage_stays_two_obstacles() -> None:
    o2, o3 = Circle((300.0, 38.0), 25.0), Circle((320.0, -22.0), 24.0)
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    fly(m, World((o2, o3)), (220.0, 8.0), 0.0, 60.0, seed=5)
    assert len(m) == 2
    recs = sorted(m.records(), key=lambda r: r.center_ne_m[1])
    for rec, truth in zip(recs, (o3, o2), strict=True):
        # Each circle is on its own rock (how close: see the paper-fig6 tests below).
        off = math.hypot(rec.center_ne_m[0] - truth.center_ne_m[0], rec.center_ne_m[1] - truth.center_ne_m[1])
        assert off < truth.radius_m


# ---------------------------------------------------------------- paper-fig6: O2 and O3 from one side

D_S = 4.0  # config/scenarios/paper-fig6.toml safety_distance_m
O1 = Circle((150.0, -8.0), 18.0)
O2 = Circle((300.0, 38.0), 25.0)
O3 = Circle((320.0, -22.0), 24.0)
PATH = ((0.0, 0.0), (700.0, 0.0))
PATTERN_WIDTH_M = 24.0  # the transversal line at 12 m spacing: 2 x 12
VEHICLE_MARGIN_M = 2.0


@pytest.fixture(scope="module")
def fig6_map() -> ObstacleMap:
    """One vehicle's map: past O1 on its right (east = 20), then up the path (east = 0) from north 200 to 305.

    North 305 is where the pass stops short of O3, which reaches 2 m over the
    path: from north 310.4 the vehicle would be inside it (the ray caster
    then returns range 0).
    """
    m = ObstacleMap(ObstacleMapConfig(safety_m=D_S))
    world = World((O1, O2, O3))
    fly(m, world, (60.0, 20.0), 0.0, 140.0 / SPEED_MPS, seed=5)
    fly(m, world, (200.0, 0.0), 0.0, 105.0 / SPEED_MPS, seed=6, t0_s=200.0)
    return m


def _matched(m: ObstacleMap) -> list[tuple[Circle, CircleObstacle, float, float]]:
    """(truth, keep-clear circle, centre error, radius error) per true obstacle, nearest map circle to each."""
    recs = m.records()
    out = []
    for truth in (O1, O2, O3):
        rec = min(recs, key=lambda r: math.dist(r.center_ne_m, truth.center_ne_m))
        obstacle = CircleObstacle(rec.center_ne_m, rec.keep_clear_radius_m, D_S, rec.obstacle_id)
        out.append((truth, obstacle, math.dist(rec.center_ne_m, truth.center_ne_m), rec.radius_m - truth.radius_m))
    return out


def test_fig6_one_sided_arcs_give_the_rocks_circles_not_the_chords(fig6_map: ObstacleMap) -> None:
    assert len(fig6_map) == 3
    for truth, _, off_m, dr_m in _matched(fig6_map)[1:]:
        # The enclosing circles of these arcs were 7.6 m (O2) and 12.1 m (O3)
        # off, 1.2 and 3.3 m small; the fitted ones are within 0.5 m (bound 2 m).
        assert off_m < 2.0 and abs(dr_m) < 2.0, f"{truth}: centre {off_m:.2f} m off, radius {dr_m:+.2f} m"
    assert all(r.fitted for r in fig6_map.records())


def test_fig6_o2_o3_reads_thin_and_o1_o2_wide_from_the_map(fig6_map: ObstacleMap) -> None:
    (_, c1, _, _), (_, c2, _, _), (_, c3, _, _) = _matched(fig6_map)
    g23, _ = passage_between(c2, c3, *PATH)
    # True 6.25 m on the bare circles; the keep-clear circles add k sigma (~1.4 m) each:
    # 3.2 m measured (the enclosing circles gave -3.6 m: blocked).
    assert VEHICLE_MARGIN_M < g23.criterion_m < PATTERN_WIDTH_M + VEHICLE_MARGIN_M, g23
    obstacles = fig6_map.obstacles()
    found = passages_along(
        *PATH, obstacles, pattern_width_m=PATTERN_WIDTH_M, vehicle_margin_m=VEHICLE_MARGIN_M, reach_m=5.0
    )
    by_pair = {frozenset((p.first, p.second)): p for p in found}
    i1, i2, i3 = (obstacles.index(c) for c in (c1, c2, c3))
    o1_o2 = by_pair[frozenset((i1, i2))]
    o2_o3 = by_pair[frozenset((i2, i3))]
    assert (o1_o2.width, o1_o2.relation) == (PassageWidth.WIDE, PathRelation.THROUGH)
    assert (o2_o3.width, o2_o3.relation) == (PassageWidth.THIN, PathRelation.BESIDE)


def test_an_outline_seen_all_round_keeps_the_enclosing_circle() -> None:
    a = np.linspace(0.0, 2.0 * math.pi, 40, endpoint=False)
    pts = np.column_stack((50.0 + 10.0 * np.cos(a), 20.0 + 10.0 * np.sin(a)))
    circle, fitted = own_circle(pts, ObstacleMapConfig(safety_m=4.0))
    assert not fitted
    assert circle.center_ne_m == pytest.approx((50.0, 20.0)) and circle.radius_m == pytest.approx(10.0)


def test_a_fit_larger_than_the_plausible_radius_falls_back_to_the_enclosing_circle() -> None:
    a = np.linspace(-0.05, 0.05, 30)  # a 6 deg arc of a 300 m "rock": a wall, for a 100 m bound
    pts = np.column_stack((300.0 * np.cos(a), 300.0 * np.sin(a)))
    circle, fitted = own_circle(pts, ObstacleMapConfig(safety_m=4.0, fit_max_radius_m=100.0))
    assert not fitted
    assert circle.radius_m == pytest.approx(300.0 * math.sin(0.05))  # the chord's half-length


def test_a_fitted_circle_holds_every_point_seen() -> None:
    a = np.linspace(0.0, math.radians(90.0), 30)
    r = 25.0 + np.random.default_rng(2).normal(0.0, 0.1, a.size)
    pts = np.column_stack((300.0 + r * np.cos(a), 38.0 + r * np.sin(a)))
    circle, fitted = own_circle(pts, ObstacleMapConfig(safety_m=4.0))
    assert fitted
    assert circle.contains(pts, tol_m=1e-9).all()


def test_no_pings_no_change() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    assert m.tick(0.0) == MapUpdate(0)
    assert m.obstacles() == ()


# ---------------------------------------------------------------- neighbours


def test_a_neighbours_sighting_merges_into_an_own_obstacle() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    fly(m, World((TRUTH,)), (0.0, 0.0), 0.0, 60.0, seed=3)
    before = m.records()[0]
    u = m.add_sighting(ObstacleSighting(70.0, 2, (60.5, 20.5), 10.5, 0.6))
    assert u.refined == (before.obstacle_id,) and u.created == ()
    assert len(m) == 1
    rec = m.records()[0]
    assert rec.heard_from == (2,)
    assert rec.confidence > max(before.confidence, 0.6)
    # The keep-clear circle lies between the two estimates (the neighbour's is a keep-clear circle already,
    # not inflated again) and grows by no more than they disagree.
    heard = (60.5, 20.5)
    assert math.dist(rec.center_ne_m, heard) <= math.dist(before.center_ne_m, heard) + 1e-9
    assert rec.keep_clear_radius_m < max(before.keep_clear_radius_m, 10.5) + 0.5


def test_a_neighbours_newer_report_replaces_its_older_one() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    m.add_sighting(ObstacleSighting(0.0, 2, (100.0, 0.0), 12.0, 0.4))
    m.add_sighting(ObstacleSighting(30.0, 2, (100.0, 0.0), 10.0, 0.5))
    (rec,) = m.records()
    # The radius heard is the sender's keep-clear radius already: kept as it is, not inflated a second time.
    assert rec.keep_clear_radius_m == pytest.approx(10.0)
    assert rec.confidence == pytest.approx(0.5)
    assert rec.radius_m == pytest.approx(rec.keep_clear_radius_m - 2.0 * 1.0)  # k = 2, neighbour sigma 1 m
    assert not rec.own and rec.sightings == 2


def test_a_senders_newer_report_that_moved_replaces_its_older_one_and_no_phantom_stays() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    m.add_sighting(ObstacleSighting(0.0, 3, (100.0, 0.0), 10.0, 0.5, obstacle_id=7))  # the rock, from vehicle 3
    m.add_sighting(ObstacleSighting(0.0, 2, (100.0, 25.0), 10.0, 0.1, obstacle_id=4))  # vehicle 2's first, poor look
    assert len(m) == 2
    # Vehicle 2's better estimate of its obstacle 4 lands on the rock: the phantom it made goes.
    u = m.add_sighting(ObstacleSighting(30.0, 2, (101.0, 1.0), 10.5, 0.4, obstacle_id=4))
    assert u.removed == (2,) and u.refined == (1,)
    (rec,) = m.records()
    assert rec.heard_from == (2, 3)


def test_a_senders_report_that_moved_onto_nothing_keeps_its_obstacles_id() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    m.add_sighting(ObstacleSighting(0.0, 2, (100.0, 0.0), 10.0, 0.1, obstacle_id=4))
    u = m.add_sighting(ObstacleSighting(30.0, 2, (100.0, 30.0), 10.0, 0.4, obstacle_id=4))
    assert u.created == () and u.removed == () and u.refined == (1,)
    (rec,) = m.records()
    assert rec.center_ne_m == pytest.approx((100.0, 30.0)) and rec.sightings == 2


def test_estimates_fuse_by_confidence_weight_not_by_union() -> None:
    """Paper-fig6's O2 (R 25) as three vehicles estimated it from arcs: centres 4 m apart, radii right."""
    estimates = [
        EnclosingCircle((299.6, 39.4), 26.5),
        EnclosingCircle((300.0, 39.0), 27.0),
        EnclosingCircle((299.5, 35.0), 25.5),
    ]
    fused = fuse_circles(estimates, [0.4, 0.13, 0.07])
    union = smallest_enclosing_circle(np.concatenate([circle_points(c) for c in estimates]))
    assert fused.radius_m == pytest.approx((0.4 * 26.5 + 0.13 * 27.0 + 0.07 * 25.5) / 0.6)
    assert fused.center_ne_m == pytest.approx(
        ((0.4 * 299.6 + 0.13 * 300.0 + 0.07 * 299.5) / 0.6, (0.4 * 39.4 + 0.13 * 39.0 + 0.07 * 35.0) / 0.6)
    )
    assert union.radius_m > fused.radius_m + 1.5


def circle_points(c: EnclosingCircle, n: int = 360) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return np.column_stack((c.center_ne_m[0] + c.radius_m * np.cos(a), c.center_ne_m[1] + c.radius_m * np.sin(a)))


def test_the_fused_circle_still_holds_every_own_point_by_k_sigma() -> None:
    pts = np.array([[0.0, 10.0], [10.0, 0.0], [0.0, -10.0]])
    held = holding_points(EnclosingCircle((2.0, 0.0), 9.0), pts, np.full(3, 0.5), 2.0)
    assert held.center_ne_m == (2.0, 0.0)
    assert held.radius_m == pytest.approx(math.hypot(2.0, 10.0) + 1.0)
    assert holding_points(EnclosingCircle((0.0, 0.0), 20.0), pts, np.full(3, 0.5), 2.0).radius_m == 20.0


def test_a_far_sighting_is_a_new_obstacle_and_bumps_the_version() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    u1 = m.add_sighting(ObstacleSighting(0.0, 2, (100.0, 0.0), 10.0, 0.4))
    u2 = m.add_sighting(ObstacleSighting(1.0, 3, (300.0, 0.0), 10.0, 0.4))
    u3 = m.add_sighting(ObstacleSighting(2.0, 3, (300.0, 0.0), 10.0, 0.4))  # the same again
    assert (u1.version, u2.version, u3.version) == (1, 2, 2)
    assert u2.created == (2,) and u3.created == () and not u3.removed
    assert [o.center_ne_m for o in m.obstacles()] == [(100.0, 0.0), (300.0, 0.0)] or len(m) == 2


def test_a_sighting_overlapping_two_obstacles_refines_the_nearest_and_merges_nothing() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    m.add_sighting(ObstacleSighting(0.0, 2, (100.0, 0.0), 5.0, 0.4, obstacle_id=1))
    m.add_sighting(ObstacleSighting(0.0, 2, (100.0, 20.0), 5.0, 0.4, obstacle_id=2))
    # Overlaps both circles, centre nearer the second (9 m, inside its 10 m): it refines that one only.
    u = m.add_sighting(ObstacleSighting(1.0, 3, (100.0, 11.0), 10.0, 0.4))
    assert u.removed == () and u.refined == (2,) and u.created == ()
    first, second = m.records()
    assert first.heard_from == (2,) and first.keep_clear_radius_m == pytest.approx(5.0)
    assert second.heard_from == (2, 3)


def test_a_sighting_far_from_every_centre_is_a_new_obstacle_even_when_circles_are_close() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    m.add_sighting(ObstacleSighting(0.0, 2, (100.0, 0.0), 5.0, 0.4))
    u = m.add_sighting(ObstacleSighting(1.0, 3, (100.0, 12.0), 5.0, 0.4))  # 2 m between the circles
    assert u.created == (2,) and u.removed == ()
    assert len(m) == 2


def test_a_cluster_near_an_inflated_circle_but_not_linked_to_its_points_stays_its_own_obstacle() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0, min_cluster_points=3))
    a = np.linspace(-0.6, 0.6, 9)
    arc = np.column_stack((50.0 - 10.0 * np.cos(a), 10.0 * np.sin(a)))  # west face of a rock at (50, 0) R 10
    m.add_points(WorldPoints(np.zeros(9), arc, np.full(9, 0.5)))
    m.tick(0.5)
    m.add_sighting(ObstacleSighting(1.0, 2, (50.0, 0.0), 20.0, 0.4))  # a neighbour's far too big circle
    # Another rock's face, 17 m from the own points but 4.6 m outside the heard circle.
    other = np.column_stack((50.0 - 10.0 * np.cos(a), 24.0 + 2.0 * np.sin(a)))
    m.add_points(WorldPoints(np.ones(9), other, np.full(9, 0.5)))
    u = m.tick(1.5)
    assert u.created == (2,) and u.removed == ()
    assert len(m) == 2


def test_points_that_link_two_obstacles_merge_them() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0, min_cluster_points=3))
    left = np.column_stack((np.full(5, 50.0), np.linspace(0.0, 8.0, 5)))
    right = np.column_stack((np.full(5, 50.0), np.linspace(20.0, 28.0, 5)))
    m.add_points(WorldPoints(np.zeros(10), np.concatenate([left, right]), np.full(10, 0.5)))
    assert m.tick(0.5).created == (1, 2)
    bridge = np.column_stack((np.full(3, 50.0), np.linspace(12.0, 16.0, 3)))  # links 8 -> 12 -> 16 -> 20
    m.add_points(WorldPoints(np.ones(3), bridge, np.full(3, 0.5)))
    u = m.tick(1.5)
    assert u.removed == (2,) and u.refined == (1,)
    assert len(m) == 1


# ---------------------------------------------------------------- two vehicles, sightings exchanged

NAV_STD_M = 2.0  # position std of paper-fig6's lockstep run near O2/O3 (its point sigmas: 2.3 m)


def test_two_obstacles_14_m_apart_seen_by_two_vehicles_sharing_sightings_stay_two() -> None:
    """Paper-fig6's thin passage (O2, O3: 14.25 m between the surfaces), two vehicles, OBSTACLE frames both ways.

    The vehicles fly up either side of the path (east -12 and +12) with
    their own range finders and seeds, tick at 1 Hz and hear each other's
    sightings every tick.  Before the fix a neighbour's keep-clear radius was
    inflated a second time and the heard circles, within merge_gap_m of both
    rocks' circles, merged them into one.  The navigation std is the
    lockstep run's (point sigma 2.3 m there, 2.1 m here): k sigma = 4.2 m on
    each keep-clear circle, so inflating twice closes the 14 m.
    """
    world = World((O2, O3))
    maps = {1: ObstacleMap(ObstacleMapConfig(safety_m=D_S)), 2: ObstacleMap(ObstacleMapConfig(safety_m=D_S))}
    finders = {
        vid: RangeFinder(RangeFinderConfig(rate_hz=RATE_HZ), world, np.random.default_rng(10 + vid)) for vid in maps
    }
    east = {1: -12.0, 2: 12.0}
    state = np.zeros(STATE_SIZE)
    for k in range(round(90.0 / SPEED_MPS * RATE_HZ)):  # north 205 to 295
        t = k / RATE_HZ
        for vid, m in maps.items():
            state[X], state[Y], state[PSI] = 205.0 + SPEED_MPS * t, east[vid], 0.0
            frame = finders[vid].sample(t, state)
            if frame is not None:
                m.add_ping(frame, Estimate(t, state[X], state[Y], 0.0, SPEED_MPS, 0.0, 0.0, position_std_m=NAV_STD_M))
        if (k + 1) % round(RATE_HZ) == 0:
            for m in maps.values():
                m.tick(t)
            for vid, m in maps.items():
                for s in m.sightings_to_share(vid, t):
                    maps[3 - vid].add_sighting(s)
    for vid, m in maps.items():
        recs = m.records()
        assert len(recs) == 2, f"vehicle {vid}: {recs}"
        assert all(r.heard_from == (3 - vid,) for r in recs), f"vehicle {vid}: each rock heard of from the other"
        for truth in (O2, O3):
            rec = min(recs, key=lambda r: math.dist(r.center_ne_m, truth.center_ne_m))
            off = math.dist(rec.center_ne_m, truth.center_ne_m)
            assert off < 2.0 and abs(rec.radius_m - truth.radius_m) < 2.0, f"vehicle {vid}, {truth}: {rec}"
            assert true_circle_inside(rec.center_ne_m, rec.keep_clear_radius_m, truth) <= 0.0


def test_only_own_obstacles_are_shared_and_only_when_they_change() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    m.add_sighting(ObstacleSighting(0.0, 2, (300.0, 0.0), 10.0, 0.4))
    fly(m, World((TRUTH,)), (0.0, 0.0), 0.0, 60.0, seed=3)
    shared = m.sightings_to_share(sender_id=1, t_s=60.0)
    assert len(shared) == 1
    (s,) = shared
    rec = next(r for r in m.records() if r.own)
    assert s.sender_id == 1 and s.center_ne_m == pytest.approx(rec.center_ne_m)
    assert s.radius_m == pytest.approx(rec.keep_clear_radius_m)
    assert m.sightings_to_share(sender_id=1, t_s=61.0) == ()


def test_the_world_points_path_feeds_the_same_tick() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0, min_cluster_points=3))
    a = np.linspace(-1.0, 1.0, 9)
    pts = np.column_stack((50.0 + 5.0 * np.cos(a), 5.0 * np.sin(a)))
    m.add_points(WorldPoints(np.zeros(9), pts, np.full(9, 0.5)))
    u = m.tick(0.5)
    assert u.created == (1,)
    (rec,) = m.records()
    assert rec.sigma_m == 0.5 and rec.keep_clear_radius_m == pytest.approx(rec.radius_m + 1.0)


def test_coverage_of_a_half_and_a_whole_outline() -> None:
    a = np.linspace(0.0, math.pi, 50)
    half = np.column_stack((np.cos(a), np.sin(a)))
    assert angular_coverage(half, (0.0, 0.0)) == pytest.approx(0.5)
    a = np.linspace(0.0, 2.0 * math.pi, 50, endpoint=False)
    assert angular_coverage(np.column_stack((np.cos(a), np.sin(a))), (0.0, 0.0)) == pytest.approx(0.98)


def test_bad_config_and_sightings_are_input_errors() -> None:
    with pytest.raises(InputError, match="link_distance_m: expected a finite number > 0"):
        ObstacleMapConfig(safety_m=4.0, link_distance_m=0.0)
    with pytest.raises(InputError, match="confidence in \\[0, 1\\]"):
        ObstacleSighting(0.0, 2, (0.0, 0.0), 5.0, 1.5)
