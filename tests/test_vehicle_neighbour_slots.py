"""Which neighbours a vehicle also keeps clear of where their slots take them: those heard flying to them."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from autonomy.vehicle import VehicleLoop
from bridge.acoustic.messages import NavHealth, NavMessage
from bridge.acoustic.modem import ReceivedMessage


def _hear(loop: VehicleLoop, navs: list[NavMessage], source_id: int = 1) -> None:
    """Deliver the NAVs through the loop's acoustic intake, one poll each, at their own times."""
    for k, nav in enumerate(navs):
        rx = [ReceivedMessage(source_id, nav.t_s, k, nav)]
        loop.modem.poll = lambda t_s, rx=rx: rx  # type: ignore[method-assign]
        loop._take_acoustic(nav.t_s)


def _nav(t_s: float, progress_m: float, mode_seq: int = 0) -> NavMessage:
    return NavMessage(t_s, 0.0, progress_m, 1.5707963, 1.5, progress_m, mode_seq, NavHealth.OK)


@pytest.fixture
def loop(make_loop: Callable[..., VehicleLoop]) -> VehicleLoop:
    return make_loop()


def test_a_neighbour_whose_virtual_point_runs_is_predicted_at_its_rate(loop: VehicleLoop) -> None:
    _hear(loop, [_nav(100.0, 150.0), _nav(114.0, 171.0)])
    progress = loop._neighbour_progress()
    assert progress[1].sigma_m == 171.0 and progress[1].speed_mps == pytest.approx(1.5)


def test_a_neighbour_whose_virtual_point_stood_still_is_held_not_flying_to_its_slot(loop: VehicleLoop) -> None:
    # a lost link's hold keeps the MODE number it follows and circles where it is (acoustic-silence)
    _hear(loop, [_nav(254.0, 176.0), _nav(268.0, 176.0)])
    assert 1 not in loop._neighbour_progress()


def test_a_neighbour_heard_once_is_not_yet_predicted_toward_its_slot(loop: VehicleLoop) -> None:
    _hear(loop, [_nav(100.0, 150.0)])
    assert 1 not in loop._neighbour_progress()


def test_a_neighbour_whose_nav_before_its_last_is_too_old_is_not_predicted_toward_its_slot(loop: VehicleLoop) -> None:
    old = loop.setup.coordination.max_age_s
    _hear(loop, [_nav(100.0, 150.0), _nav(100.0 + old + 1.0, 150.0 + 1.5 * (old + 1.0))])
    assert 1 not in loop._neighbour_progress()


def test_a_neighbour_that_follows_another_decision_is_not_predicted_toward_its_slot(loop: VehicleLoop) -> None:
    # its slot is of another mode or pattern than the one this vehicle places it by
    _hear(loop, [_nav(100.0, 150.0, mode_seq=3), _nav(114.0, 171.0, mode_seq=3)])
    assert 1 not in loop._neighbour_progress()
