"""The failsafe rules, one behaviour each (autonomy/vehicle/failsafe.py)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from autonomy.vehicle.failsafe import (
    FailsafeKind,
    FailsafeLimits,
    FailsafeMonitor,
    FailsafeResponse,
    TickObservation,
    inside_polygon,
    persisted_s,
    silent_for_s,
)
from bridge.errors import InputError


def healthy(t_s: float, **changes: object) -> TickObservation:
    """A vehicle with everything in order at ``t_s``: board and neighbours just heard, rudder as commanded."""
    obs = TickObservation(
        t_s=t_s,
        mission_start_s=0.0,
        board_last_s=t_s,
        actuator_last_s=t_s,
        rudder_commanded_rad=0.1,
        rudder_actual_rad=0.1,
        estimator_failed=False,
        degraded_since_s=None,
        acoustic_last_s=t_s,
        position_ne_m=(0.0, 0.0),
        infeasible_since_s=None,
    )
    return dataclasses.replace(obs, **changes)  # type: ignore[arg-type]


def kinds(monitor: FailsafeMonitor, obs: TickObservation) -> set[FailsafeKind]:
    return {a.failsafe for a in monitor.update(obs)}


def test_silent_for_counts_from_the_start_when_never_heard() -> None:
    assert silent_for_s(10.0, None, 4.0) == 6.0
    assert silent_for_s(10.0, 9.0, 4.0) == 1.0


def test_persisted_is_zero_while_the_condition_does_not_hold() -> None:
    assert persisted_s(10.0, None) == 0.0
    assert persisted_s(10.0, 7.5) == 2.5


def test_inside_polygon_by_the_even_odd_rule() -> None:
    square = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
    assert inside_polygon((5.0, 5.0), square)
    assert not inside_polygon((15.0, 5.0), square)
    assert not inside_polygon((-0.1, 5.0), square)


def test_a_healthy_vehicle_trips_nothing() -> None:
    monitor = FailsafeMonitor(1, FailsafeLimits())
    for t in range(0, 100):
        assert monitor.update(healthy(float(t))) == []


def test_board_silent_beyond_its_limit_aborts() -> None:
    monitor = FailsafeMonitor(1, FailsafeLimits(board_silent_s=2.0))
    assert kinds(monitor, healthy(11.9, board_last_s=10.0)) == set()
    actions = monitor.update(healthy(12.1, board_last_s=10.0, actuator_last_s=12.1))
    assert [(a.failsafe, a.response) for a in actions] == [(FailsafeKind.BOARD_SILENT, FailsafeResponse.ABORT)]


def test_a_board_never_heard_is_silent_from_the_monitor_start() -> None:
    monitor = FailsafeMonitor(1, FailsafeLimits(board_silent_s=2.0, actuator_stale_s=2.0), started_s=5.0)
    assert FailsafeKind.BOARD_SILENT not in kinds(monitor, healthy(6.0, board_last_s=None, actuator_last_s=None))
    assert FailsafeKind.BOARD_SILENT in kinds(monitor, healthy(7.5, board_last_s=None, actuator_last_s=None))


def test_stale_actuator_status_aborts_even_with_other_frames_arriving() -> None:
    monitor = FailsafeMonitor(1, FailsafeLimits(actuator_stale_s=2.0))
    assert kinds(monitor, healthy(20.0, actuator_last_s=17.5)) == {FailsafeKind.ACTUATOR_STALE}


def test_a_rudder_that_lags_briefly_is_not_stuck() -> None:
    monitor = FailsafeMonitor(1, FailsafeLimits(rudder_mismatch_s=5.0))
    for k in range(10):  # 1 s of a step not yet followed, then caught up
        assert kinds(monitor, healthy(k * 0.1, rudder_commanded_rad=0.3, rudder_actual_rad=0.0)) == set()
    for k in range(10, 100):
        assert kinds(monitor, healthy(k * 0.1, rudder_commanded_rad=0.3, rudder_actual_rad=0.3)) == set()


def test_a_rudder_off_its_command_for_the_whole_window_is_stuck() -> None:
    monitor = FailsafeMonitor(1, FailsafeLimits(rudder_mismatch_s=5.0))
    tripped = []
    for k in range(80):
        # the command swings, the rudder stays at 10 degrees
        command = 0.3 * math.sin(0.5 * k * 0.1) - 0.35
        tripped += monitor.update(healthy(k * 0.1, rudder_commanded_rad=command, rudder_actual_rad=math.radians(10)))
    assert [a.failsafe for a in tripped] == [FailsafeKind.RUDDER_STUCK]
    assert tripped[0].t_s == pytest.approx(5.0, abs=0.11)
    assert "10.0 deg" in tripped[0].detail


def test_an_unknown_rudder_position_is_not_a_mismatch() -> None:
    monitor = FailsafeMonitor(1, FailsafeLimits(rudder_mismatch_s=1.0))
    for k in range(50):
        assert kinds(monitor, healthy(k * 0.1, rudder_actual_rad=None)) == set()


def test_estimator_failed_aborts_at_once() -> None:
    monitor = FailsafeMonitor(1, FailsafeLimits())
    actions = monitor.update(healthy(3.0, estimator_failed=True))
    assert [(a.failsafe, a.response) for a in actions] == [(FailsafeKind.ESTIMATOR_FAILED, FailsafeResponse.ABORT)]


def test_estimator_degraded_beyond_its_limit_asks_for_a_fix_not_an_abort() -> None:
    monitor = FailsafeMonitor(1, FailsafeLimits(estimator_degraded_max_s=60.0))
    assert kinds(monitor, healthy(150.0, degraded_since_s=100.0)) == set()
    actions = monitor.update(healthy(161.0, degraded_since_s=100.0))
    assert [(a.failsafe, a.response) for a in actions] == [
        (FailsafeKind.ESTIMATOR_DEGRADED, FailsafeResponse.SURFACE_FOR_FIX)
    ]


def test_leaving_the_geofence_aborts() -> None:
    fence = ((-10.0, -10.0), (100.0, -10.0), (100.0, 10.0), (-10.0, 10.0))
    monitor = FailsafeMonitor(1, FailsafeLimits(geofence_ne_m=fence))
    assert kinds(monitor, healthy(1.0, position_ne_m=(50.0, 0.0))) == set()
    assert kinds(monitor, healthy(2.0, position_ne_m=(50.0, 12.0))) == {FailsafeKind.GEOFENCE}


def test_the_mission_time_limit_aborts() -> None:
    monitor = FailsafeMonitor(1, FailsafeLimits(mission_max_s=100.0))
    assert kinds(monitor, healthy(105.0, mission_start_s=10.0)) == set()
    assert kinds(monitor, healthy(111.0, mission_start_s=10.0)) == {FailsafeKind.MISSION_TIME}


def test_mission_limits_wait_for_the_mission_to_start() -> None:
    fence = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))
    monitor = FailsafeMonitor(1, FailsafeLimits(geofence_ne_m=fence, mission_max_s=10.0))
    assert kinds(monitor, healthy(50.0, mission_start_s=None, position_ne_m=(5.0, 5.0))) == set()


def test_no_safe_way_on_beyond_its_limit_is_a_declared_safe_stop_never_an_abort() -> None:
    monitor = FailsafeMonitor(1, FailsafeLimits(infeasible_max_s=10.0))
    assert kinds(monitor, healthy(19.0, infeasible_since_s=10.0)) == set()
    (action,) = monitor.update(healthy(20.5, infeasible_since_s=10.0))
    assert (action.failsafe, action.response) == (FailsafeKind.INFEASIBLE_CONTROL, FailsafeResponse.SAFE_STOP)
    assert "holding clear at" in action.detail


def test_acoustic_silence_from_every_neighbour_holds_then_ends_the_mission() -> None:
    monitor = FailsafeMonitor(1, FailsafeLimits(acoustic_silent_loiter_s=120.0, acoustic_silent_surface_s=600.0))
    actions = monitor.update(healthy(200.0, acoustic_last_s=79.0))
    assert [(a.failsafe, a.response) for a in actions] == [(FailsafeKind.ACOUSTIC_SILENT, FailsafeResponse.LOITER)]
    actions = monitor.update(healthy(700.0, acoustic_last_s=79.0))
    assert [(a.failsafe, a.response) for a in actions] == [
        (FailsafeKind.ACOUSTIC_SILENT_LONG, FailsafeResponse.RECOVER)
    ]
    assert monitor.active == {FailsafeKind.ACOUSTIC_SILENT, FailsafeKind.ACOUSTIC_SILENT_LONG}


def test_a_cleared_condition_is_no_longer_active_and_trips_again_when_it_returns() -> None:
    monitor = FailsafeMonitor(1, FailsafeLimits(acoustic_silent_loiter_s=120.0))
    assert kinds(monitor, healthy(200.0, acoustic_last_s=79.0)) == {FailsafeKind.ACOUSTIC_SILENT}
    assert kinds(monitor, healthy(201.0)) == set() and monitor.active == frozenset()
    assert kinds(monitor, healthy(400.0, acoustic_last_s=250.0)) == {FailsafeKind.ACOUSTIC_SILENT}


def test_each_failsafe_trips_once() -> None:
    monitor = FailsafeMonitor(1, FailsafeLimits(board_silent_s=1.0, actuator_stale_s=100.0))
    first = monitor.update(healthy(5.0, board_last_s=0.0))
    assert [a.failsafe for a in first] == [FailsafeKind.BOARD_SILENT]
    assert monitor.update(healthy(6.0, board_last_s=0.0)) == []
    assert monitor.tripped[FailsafeKind.BOARD_SILENT] == first[0]


def test_limits_refuse_a_non_positive_value_naming_it() -> None:
    with pytest.raises(InputError, match="board_silent_s"):
        FailsafeLimits(board_silent_s=0.0)
    with pytest.raises(InputError, match="geofence_ne_m"):
        FailsafeLimits(geofence_ne_m=((0.0, 0.0), (1.0, 1.0)))


@pytest.mark.slow
def test_a_vehicle_whose_board_falls_silent_aborts_and_says_why(tmp_path: Path) -> None:
    """In the lockstep simulator: vehicle 1's board stops publishing mid-mission (a cut wire)."""
    from autonomy.lookup.tables import ensure_tables
    from autonomy.scenario import load_scenario
    from autonomy.sim import CONTROL_EVERY, PHYSICS_DT_S, _build
    from autonomy.sim_faults import FaultPlan
    from bridge.records import MissionMode
    from vehicle_model import load_vehicle_params

    scenario = load_scenario(Path(__file__).resolve().parents[1] / "config" / "scenarios" / "survey-line.toml")
    tables = ensure_tables(progress=False)
    vehicles, channel, clock, _ = _build(scenario, load_vehicle_params(), tables, tmp_path, 1, FaultPlan(scenario, 1))
    silent_from = 30.0
    for k in range(1, int(40.0 / PHYSICS_DT_S) + 1):
        t = round(k * PHYSICS_DT_S, 9)
        clock[0] = t
        for v in vehicles:
            if v.vid != 1 or t < silent_from:
                v.board.step(t)
        channel.advance(t)
        if k % CONTROL_EVERY == 0:
            for v in vehicles:
                v.loop.tick(t)
    for v in vehicles:
        v.log.close()
    first = vehicles[0].loop
    assert first is not None
    assert first.mode is MissionMode.ABORT
    # The actuator status is the slower stream, so it goes stale first; the whole board follows.
    assert {a.failsafe for a in first.failsafe_actions} == {FailsafeKind.BOARD_SILENT, FailsafeKind.ACTUATOR_STALE}
    assert all(a.response is FailsafeResponse.ABORT for a in first.failsafe_actions)
    assert silent_from + 1.0 < min(a.t_s for a in first.failsafe_actions) < silent_from + 2.5
    assert all(v.loop.failsafe_actions == [] and v.loop.mode is not MissionMode.ABORT for v in vehicles[1:])


def test_a_restarted_loop_counts_acoustic_silence_from_its_own_start() -> None:
    """Resumed 300 s into the mission, having heard no one yet: not 300 s of silence."""
    monitor = FailsafeMonitor(1, FailsafeLimits(acoustic_silent_loiter_s=120.0))
    assert kinds(monitor, healthy(300.0, mission_start_s=0.0, acoustic_last_s=None)) == set()
    assert kinds(monitor, healthy(421.0, mission_start_s=0.0, acoustic_last_s=None)) == {FailsafeKind.ACOUSTIC_SILENT}


def test_a_lag_is_not_carried_over_ticks_that_command_no_rudder() -> None:
    monitor = FailsafeMonitor(1, FailsafeLimits(rudder_mismatch_s=5.0))
    for k in range(20):  # 2 s behind a step
        assert kinds(monitor, healthy(k * 0.1, rudder_commanded_rad=0.3, rudder_actual_rad=0.0)) == set()
    for k in range(20, 100):  # then 8 s not underway (no command, no rudder reported): nothing to compare
        assert kinds(monitor, healthy(k * 0.1, rudder_commanded_rad=None, rudder_actual_rad=None)) == set()
