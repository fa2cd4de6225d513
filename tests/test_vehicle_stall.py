"""The mission's dead-end watchdog: a formation that makes no progress says so and the mission goes on."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import pytest

from autonomy.formation import ProgressState
from autonomy.mission.automaton import MissionState
from autonomy.vehicle import VehicleLoop
from bridge.records import MissionMode

M = MissionMode


@pytest.fixture
def loop(make_loop: Callable[..., VehicleLoop]) -> VehicleLoop:
    return make_loop(stall_max_s=100.0, stall_progress_m=5.0)


def _at(loop: VehicleLoop, t_s: float, sigma_m: float, state: MissionState) -> bool:
    loop.progress = ProgressState(t_s, sigma_m, 0.0)
    loop.mission = dataclasses.replace(loop.mission, automaton=state)
    return loop._stalled(t_s, state.mode)  # the watchdog alone, without a whole tick round it


def test_a_formation_that_does_not_advance_is_declared_stalled_after_the_limit(loop: VehicleLoop) -> None:
    waiting = MissionState(M.LOITER, resume=M.A, subject=3)
    assert not any(_at(loop, t, 100.0, waiting) for t in (0.0, 50.0, 99.0))
    assert _at(loop, 101.0, 100.0, waiting)
    assert loop.stalls == [(101.0, M.LOITER)]


def test_progress_restarts_the_wait(loop: VehicleLoop) -> None:
    state = MissionState(M.A)
    assert not _at(loop, 0.0, 100.0, state)
    assert not _at(loop, 90.0, 106.0, state)  # 6 m on: progress
    assert not _at(loop, 180.0, 106.0, state)
    assert _at(loop, 191.0, 106.0, state)


def test_a_change_of_mode_restarts_the_wait(loop: VehicleLoop) -> None:
    assert not _at(loop, 0.0, 100.0, MissionState(M.A))
    assert not _at(loop, 90.0, 100.0, MissionState(M.B))
    assert not _at(loop, 150.0, 100.0, MissionState(M.B))


def test_an_operators_hold_is_never_declared_stalled(loop: VehicleLoop) -> None:
    held = MissionState(M.LOITER, operator_hold=True)
    assert not any(_at(loop, t, 100.0, held) for t in (0.0, 200.0, 1000.0))


def test_the_surface_is_not_watched(loop: VehicleLoop) -> None:
    assert not any(_at(loop, t, 100.0, MissionState(M.D)) for t in (0.0, 200.0, 1000.0))
