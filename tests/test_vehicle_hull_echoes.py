"""A narrow run of returns is a heard neighbour's hull, and is never mapped; a rock's face is mapped whole."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest

from autonomy.vehicle import VehicleLoop
from bridge.acoustic.messages import NavHealth, NavMessage
from bridge.acoustic.modem import ReceivedMessage
from bridge.records import RangeFrame


@pytest.fixture
def loop(make_loop: Callable[..., VehicleLoop]) -> VehicleLoop:
    loop = make_loop()
    nav = NavMessage(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, NavHealth.OK)  # vehicle 1, still, 0 s old at the ping
    loop.modem.poll = lambda t_s: [ReceivedMessage(1, 0.0, 0, nav)]  # type: ignore[method-assign]
    loop._take_acoustic(0.0)
    return loop


def _return_at(loop: VehicleLoop, n: float, e: float) -> RangeFrame:
    est = loop.ekf.estimate()
    bearing = math.atan2(e - est.y_m, n - est.x_m) - est.psi_rad
    return RangeFrame(0.0, bearing, math.hypot(n - est.x_m, e - est.y_m), 60.0)


def _mapped(loop: VehicleLoop) -> list[RangeFrame]:
    seen: list[RangeFrame] = []
    loop.avoid.ping = lambda frame, est: seen.append(frame)  # type: ignore[method-assign]
    return seen


def _sweep(loop: VehicleLoop, points: list[tuple[float, float]]) -> None:
    """The returns one after the other, then a ping with none (which closes the run)."""
    for n, e in points:
        loop._on_frame(_return_at(loop, n, e))
    loop._on_frame(RangeFrame(0.0, 0.0, None, 60.0))


def test_a_return_at_a_heard_neighbour_is_its_contact_and_is_not_mapped(loop: VehicleLoop) -> None:
    mapped = _mapped(loop)
    _sweep(loop, [(1.0, 0.0)])
    assert mapped == [] and loop.hull_echoes[1] == 1
    assert [c.vehicle_id for c in loop._contacts.values()] == [1]


def test_an_echo_of_another_hull_starts_its_own_track_and_leaves_the_near_one_alone(loop: VehicleLoop) -> None:
    """One track per neighbour let a far echo restart the track of the hull right ahead (gen-rock_field-105)."""
    _sweep(loop, [(1.0, 0.0)])
    (near,) = loop._contacts.values()
    _sweep(loop, [(0.0, 40.0)])
    assert len(loop._contacts) == 2 and near in loop._contacts.values()


def test_a_second_echo_within_a_tracks_gate_updates_that_track(loop: VehicleLoop) -> None:
    _sweep(loop, [(1.0, 0.0)])
    _sweep(loop, [(1.5, 0.0)])
    (track,) = loop._contacts.values()
    assert track.fixes == 2


def test_a_narrow_return_far_from_every_neighbours_gate_is_still_a_hull_and_not_mapped(loop: VehicleLoop) -> None:
    mapped = _mapped(loop)
    _sweep(loop, [(0.0, 40.0)])
    assert mapped == [] and loop.hull_echoes[1] == 1


def test_a_narrow_return_before_any_neighbour_is_heard_is_dropped_and_counted(
    make_loop: Callable[..., VehicleLoop],
) -> None:
    # at launch, a pack's hulls: mapped, they would be rocks for good
    loop = make_loop()
    mapped = _mapped(loop)
    _sweep(loop, [(0.0, 40.0)])
    assert mapped == [] and not loop.hull_echoes and loop.echoes_unheard == 1


def test_a_rocks_face_beside_a_neighbour_is_mapped_whole(loop: VehicleLoop) -> None:
    # five returns a metre apart on one surface through the neighbour's gate: 4 m across, no hull
    mapped = _mapped(loop)
    _sweep(loop, [(1.0, -2.0 + k) for k in range(5)])
    assert len(mapped) == 5 and not loop.hull_echoes


def test_the_wait_for_a_run_to_end_holds_a_narrow_one_only(loop: VehicleLoop) -> None:
    mapped = _mapped(loop)
    loop._on_frame(_return_at(loop, 1.0, 0.0))
    assert mapped == [] and not loop.hull_echoes  # not yet known to stay narrow
