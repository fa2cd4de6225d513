"""Free space: what the range finder looks straight through goes from the map; rocks never do."""

from __future__ import annotations

import math

import numpy as np

from autonomy.obstacles.clearing import looked_through
from autonomy.obstacles.map import ObstacleMap, ObstacleMapConfig, ObstacleSighting
from autonomy.records import Estimate
from bridge.records import RangeFrame
from vehicle_model.sensors import RangeFinder, RangeFinderConfig
from vehicle_model.state import PSI, STATE_SIZE, X, Y
from vehicle_model.world import Circle, Polygon, World

RATE_HZ = 20.0
SPEED_MPS = 1.5


def _beam(point: tuple[float, float], free_m: float) -> np.ndarray:
    return looked_through(
        np.zeros((1, 2)), np.array([[1.0, 0.0]]), np.array([free_m]), np.array([point]), lateral_m=0.5, beyond_m=2.0
    )[0]


def test_a_beam_that_ran_well_past_a_point_on_its_axis_looked_through_it() -> None:
    assert _beam((10.0, 0.2), 60.0).tolist() == [True]


def test_a_beam_that_returned_at_the_point_did_not_look_through_it() -> None:
    assert _beam((10.0, 0.0), 10.5).tolist() == [False]


def test_a_beam_passing_beside_or_short_of_a_point_did_not_look_through_it() -> None:
    assert _beam((10.0, 1.0), 60.0).tolist() == [False]
    assert _beam((-10.0, 0.0), 60.0).tolist() == [False]
    assert _beam((50.0, 0.0), 30.0).tolist() == [False]


def fly(m: ObstacleMap, world: World, start_ne_m: tuple[float, float], duration_s: float, t0_s: float = 0.0) -> None:
    """Fly north past the world's obstacles with the emulator's range finder: every ping a look, returns points."""
    rf = RangeFinder(RangeFinderConfig(rate_hz=RATE_HZ), world, np.random.default_rng(1))
    state = np.zeros(STATE_SIZE)
    for k in range(round(duration_s * RATE_HZ)):
        t = t0_s + k / RATE_HZ
        state[X] = start_ne_m[0] + SPEED_MPS * (t - t0_s)
        state[Y] = start_ne_m[1]
        state[PSI] = 0.0
        frame = rf.sample(t, state)
        assert frame is not None
        est = Estimate(t, state[X], state[Y], 0.0, SPEED_MPS, 0.0, 0.0)
        m.add_look(frame, est)
        if frame.range_m is not None:
            m.add_ping(frame, est)
        if (k + 1) % 2 == 0:
            m.tick(t)


def _hull_phantom(m: ObstacleMap, center: tuple[float, float]) -> None:
    """A broadside hull's smeared run, mapped as a rock: an arc of 3 m about ``center``."""
    angles = np.linspace(-0.1, 0.1, 12)
    frames = [RangeFrame(0.05 * i, float(a), 20.0, 60.0) for i, a in enumerate(angles)]
    est = Estimate(0.0, center[0] - 20.0, center[1], 0.0, SPEED_MPS, 0.0, 0.0)
    for f in frames:
        m.add_look(f, est)
        m.add_ping(f, est)
    m.tick(0.6)


def test_a_hull_mapped_as_a_rock_goes_once_the_sweep_looks_through_where_it_was() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    _hull_phantom(m, (20.0, 0.0))
    assert len(m) == 1
    version = m.version
    # The hull moved on; a rock 40 m off keeps the range finder returning, so it is seen to work.
    fly(m, World((Circle((30.0, 25.0), 3.0),)), (0.0, 0.0), 8.0, t0_s=1.0)
    assert all(math.dist(r.center_ne_m, (20.0, 0.0)) > 5.0 for r in m.records())
    assert m.cleared == 1 and m.version > version


def test_a_rock_the_sweep_keeps_meeting_stays_on_the_map() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    fly(m, World((Circle((40.0, 12.0), 4.0),)), (0.0, 0.0), 40.0)
    assert len(m) == 1 and m.cleared == 0


def test_a_range_finder_that_returns_nothing_clears_nothing() -> None:
    """A dead or stuck sensor reads as endless water: the rocks on the map must outlive it."""
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    _hull_phantom(m, (20.0, 0.0))
    fly(m, World(()), (0.0, 0.0), 20.0, t0_s=10.0)
    assert len(m) == 1 and m.cleared == 0


def test_a_neighbours_report_of_what_was_looked_through_is_not_taken_again_unless_it_moved() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    m.add_sighting(ObstacleSighting(0.5, 2, (20.0, 0.0), 3.0, 0.3, obstacle_id=7))
    fly(m, World((Circle((30.0, 25.0), 3.0),)), (0.0, 0.0), 12.0, t0_s=1.0)
    assert all(math.dist(r.center_ne_m, (20.0, 0.0)) > 5.0 for r in m.records())
    held = len(m)
    m.add_sighting(ObstacleSighting(70.0, 2, (20.5, 0.0), 3.0, 0.3, obstacle_id=7))
    assert len(m) == held and m.refuted_reports == 1
    m.add_sighting(ObstacleSighting(71.0, 2, (60.0, -30.0), 3.0, 0.3, obstacle_id=7))
    assert len(m) == held + 1


def test_a_rock_a_hulls_echoes_joined_loses_only_what_the_sweep_looked_through() -> None:
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    fly(m, World((Circle((40.0, 12.0), 4.0),)), (0.0, 0.0), 12.0)
    _hull_phantom(m, (36.0, 5.0))  # a neighbour passing close: its echoes link to the rock's
    assert len(m) == 1
    # The hull has gone: beams through where it was run on to something 50 m off; none meets the rock.
    est = Estimate(30.0, 16.0, 5.0, 0.0, SPEED_MPS, 0.0, 0.0)
    for i, bearing in enumerate(np.tile(np.linspace(-0.08, 0.08, 9), 4)):
        m.add_look(RangeFrame(30.0 + 0.05 * i, float(bearing), 50.0 + 0.3 * (i % 2), 60.0), est)
        if i % 2:
            m.tick(30.0 + 0.05 * i)
    (kept,) = m.records()
    assert m.cleared == 0 and m.trimmed >= 1
    assert math.dist(kept.center_ne_m, (40.0, 12.0)) < 1.5 and kept.radius_m < 5.5


def test_a_trimmed_rock_that_turns_out_a_wall_maps_its_parts() -> None:
    """The cells a trim emptied have no part to compute when the track is found not to be one round rock."""
    rock = Circle((40.0, 12.0), 4.0)
    m = ObstacleMap(ObstacleMapConfig(safety_m=4.0))
    fly(m, World((rock,)), (0.0, 0.0), 12.0)
    _hull_phantom(m, (36.0, 5.0))
    est = Estimate(30.0, 16.0, 5.0, 0.0, SPEED_MPS, 0.0, 0.0)
    for i, bearing in enumerate(np.tile(np.linspace(-0.08, 0.08, 9), 4)):
        m.add_look(RangeFrame(30.0 + 0.05 * i, float(bearing), 50.0 + 0.3 * (i % 2), 60.0), est)
        if i % 2:
            m.tick(30.0 + 0.05 * i)
    assert m.trimmed >= 1
    wall = Polygon(((20.0, 7.0), (60.0, 7.0), (60.0, 8.0), (20.0, 8.0)))  # against the rock's near side
    fly(m, World((rock, wall)), (0.0, -4.0), 30.0, t0_s=40.0)
    assert any(r.parts for r in m.records())
