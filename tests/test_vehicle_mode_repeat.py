"""The coordinator's repeats of a MODE that a vehicle has not acknowledged: one in each of its own slots."""

from __future__ import annotations

from collections.abc import Callable

from autonomy.vehicle import VehicleLoop


def test_a_decision_not_yet_heard_by_all_is_repeated_in_each_of_the_coordinators_slots(
    make_loop: Callable[..., VehicleLoop],
) -> None:
    loop = make_loop()
    schedule = loop.modem.schedule
    repeat_s = loop.mission.coordinator.config.rebroadcast_s
    # Within a cycle, so that no slot of its own goes out without it; not within a slot, so that
    # the queued copy is not replaced by itself tick after tick.
    assert schedule.slot_s <= repeat_s < schedule.cycle_s
