"""Where the fleet surfaces: at the path's end when it is there (not its virtual point), never adrift onto a rock."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import pytest

from autonomy.formation import NeighbourReport, ProgressState
from autonomy.mission.automaton import MissionState
from autonomy.mission.coordinator import heard
from autonomy.records import Estimate
from autonomy.vehicle import VehicleLoop
from autonomy.vehicle.loop import ARRIVAL_SLACK_M
from bridge.acoustic.messages import ObstacleMessage
from bridge.records import MissionMode


@pytest.fixture
def loop(make_loop: Callable[..., VehicleLoop]) -> VehicleLoop:
    out = make_loop(arrival_wait_s=100.0)
    out.mission = dataclasses.replace(out.mission, automaton=MissionState(MissionMode.A))
    return out


def _on_slot(loop: VehicleLoop, vid: int, t_s: float, short_m: float = 0.0) -> tuple[float, float]:
    """Where ``vid``'s slot puts it with the virtual point ``short_m`` short of the last waypoint."""
    loop.progress = ProgressState(t_s, loop.path.length_m - short_m, 0.0)
    point = loop._slot(vid, t_s).point_ne_m
    loop.progress = ProgressState(t_s, loop.path.length_m, 0.0)
    return point


def _estimate(t_s: float, at: tuple[float, float]) -> Estimate:
    return Estimate(t_s, at[0], at[1], 0.0, 1.5, 0.0, 0.0)


def _hear(loop: VehicleLoop, vid: int, t_s: float, at: tuple[float, float], speed_mps: float = 0.0) -> None:
    loop._neighbour_reports[vid] = NeighbourReport(vid, t_s, at, 0.0, speed_mps)
    loop.mission = dataclasses.replace(loop.mission, coordinator=heard(loop.mission.coordinator, vid, t_s))


def test_the_end_is_reached_when_every_vehicle_heard_is_there(loop: VehicleLoop) -> None:
    for vid in (1, 3):
        _hear(loop, vid, 0.0, _on_slot(loop, vid, 0.0))
    assert loop._arrived(1.0, _estimate(1.0, _on_slot(loop, 2, 1.0)))


def test_a_vehicle_short_of_the_end_holds_it_back(loop: VehicleLoop) -> None:
    _hear(loop, 1, 0.0, _on_slot(loop, 1, 0.0))
    _hear(loop, 3, 0.0, _on_slot(loop, 3, 0.0, short_m=3 * ARRIVAL_SLACK_M))
    assert loop._short_of_end_m(1.0, _estimate(1.0, _on_slot(loop, 2, 1.0))).keys() == {3}
    assert not loop._arrived(1.0, _estimate(1.0, _on_slot(loop, 2, 1.0)))


def test_a_neighbour_closing_at_its_reported_speed_is_counted_where_it_will_be(loop: VehicleLoop) -> None:
    _hear(loop, 1, 0.0, _on_slot(loop, 1, 0.0))
    _hear(loop, 3, 0.0, _on_slot(loop, 3, 0.0, short_m=3 * ARRIVAL_SLACK_M), speed_mps=1.5)
    assert loop._short_of_end_m(30.0, _estimate(30.0, _on_slot(loop, 2, 30.0))) == {}


def test_a_vehicle_level_with_the_end_but_off_to_one_side_holds_it_back(loop: VehicleLoop) -> None:
    """Round a wall 50 m to port, its projection on the path has come as far as its slot's."""
    _hear(loop, 1, 0.0, _on_slot(loop, 1, 0.0))
    slot = _on_slot(loop, 3, 0.0)
    heading = loop.path.leg_headings_rad[-1]
    aside = (slot[0] + 3 * ARRIVAL_SLACK_M * math.sin(heading), slot[1] - 3 * ARRIVAL_SLACK_M * math.cos(heading))
    _hear(loop, 3, 0.0, aside)
    assert loop._short_of_end_m(1.0, _estimate(1.0, _on_slot(loop, 2, 1.0))).keys() == {3}


def test_a_vehicle_past_the_end_on_its_slot_line_has_arrived(loop: VehicleLoop) -> None:
    """The formation flies on past the last waypoint until D reaches it."""
    heading = loop.path.leg_headings_rad[-1]
    slot = _on_slot(loop, 2, 1.0)
    past = (slot[0] + 3 * ARRIVAL_SLACK_M * math.cos(heading), slot[1] + 3 * ARRIVAL_SLACK_M * math.sin(heading))
    assert 2 not in loop._short_of_end_m(1.0, _estimate(1.0, past))


def test_this_vehicle_short_of_the_end_holds_it_back(loop: VehicleLoop) -> None:
    assert loop._short_of_end_m(1.0, _estimate(1.0, _on_slot(loop, 2, 1.0, short_m=50.0))).keys() == {2}


def test_a_vehicle_not_heard_lately_does_not_hold_the_end(loop: VehicleLoop) -> None:
    _hear(loop, 3, 0.0, _on_slot(loop, 3, 0.0, short_m=100.0))
    t = loop.mission.coordinator.config.liveness_timeout_s + 1.0
    assert 3 not in loop._short_of_end_m(t, _estimate(t, _on_slot(loop, 2, t)))


def test_the_fleet_goes_on_without_a_vehicle_that_is_not_there_after_the_wait(loop: VehicleLoop) -> None:
    here = _on_slot(loop, 2, 0.0)
    waits = []
    for t in (0.0, 20.0, 40.0, 60.0, 80.0, 99.0, 100.0):
        _hear(loop, 3, t, _on_slot(loop, 3, t, short_m=100.0))  # still heard, still stuck
        waits.append(not loop._arrived(t, _estimate(t, here)))
    assert waits == [True] * 6 + [False]


def _rock(loop: VehicleLoop, centre: tuple[float, float], radius_m: float) -> None:
    loop.avoid.heard(ObstacleMessage(centre[0], centre[1], radius_m, 1.0, 7), 1, 0.0)
    loop.avoid.map.tick(0.0)
    assert loop.avoid.obstacles


def _adrift(current: tuple[float, float]) -> Estimate:
    return Estimate(0.0, 100.0, 0.0, 0.0, 0.0, 0.0, 0.0, current_ne_mps=current)  # way off: it drifts


def test_a_surfacing_waits_while_the_current_would_set_the_vehicle_onto_a_rock(loop: VehicleLoop) -> None:
    _rock(loop, (100.0, 30.0), 10.0)  # 20 m to the east; 0.25 m/s east is 30 m in two minutes
    loop._surfacings = [(0.0, 2)]
    assert not loop._surface_clear(0.0, _adrift((0.0, 0.25)), 2)


def test_a_surfacing_goes_ahead_where_the_drift_keeps_clear(loop: VehicleLoop) -> None:
    _rock(loop, (100.0, 30.0), 10.0)
    loop._surfacings = [(0.0, 2)]
    assert loop._surface_clear(0.0, _adrift((0.0, -0.25)), 2)  # setting away from it
