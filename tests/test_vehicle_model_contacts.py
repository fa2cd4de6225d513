"""Contacts are the emulation layer's ground truth: each reported once, when it begins, by the board."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from bridge.records import CONTACT_REPEAT_S, ActuatorCommand, ContactFrame
from vehicle_model import Circle, CurrentField, EmulatedVehicle, EmulatorConfig, VehicleParams, VehicleState, World
from vehicle_model.contacts import CONTACT_M, MAX_QUIET_S, ContactWatch, quiet_for_s

ORIGIN = (41.185, -8.706)


def test_a_contact_is_reported_when_it_begins_and_not_again_while_it_lasts() -> None:
    watch = ContactWatch()
    assert watch.update(0.0, 0.5, []) == []
    assert watch.update(0.05, -0.2, []) == [ContactFrame(0.05, None, 0.2)]
    assert watch.update(0.10, -0.3, []) == []


def test_a_contact_that_ended_may_begin_again() -> None:
    watch = ContactWatch()
    watch.update(0.0, -0.1, [])
    watch.update(0.05, 0.1, [])
    assert watch.update(0.10, 0.0, []) == [ContactFrame(0.10, None, 0.0)], "on the surface is a contact"


def test_each_vehicle_touched_is_its_own_contact() -> None:
    watch = ContactWatch()
    began = watch.update(1.0, 5.0, [(2, 0.4), (3, 12.0)])
    assert began == [ContactFrame(1.0, 2, pytest.approx(CONTACT_M - 0.4))]  # type: ignore[arg-type]
    assert watch.update(1.05, 5.0, [(2, 0.5), (3, 0.9)]) == [ContactFrame(1.05, 3, pytest.approx(0.1))]  # type: ignore[arg-type]


def test_a_distance_that_is_not_a_number_is_no_contact() -> None:
    assert ContactWatch().update(0.0, float("nan"), [(2, float("nan"))]) == []


def test_the_watch_looks_away_only_as_long_as_nothing_can_close_the_distance() -> None:
    assert quiet_for_s(10.0, 100.0) == pytest.approx(min(10.0 / 5.0, MAX_QUIET_S))
    assert quiet_for_s(1.0, 100.0) == pytest.approx(0.2), "a rock 1 m off: 0.2 s at 5 m/s"
    assert quiet_for_s(50.0, 2.0) == pytest.approx(0.1), "a hull 2 m off closes at both speeds"
    assert quiet_for_s(-0.1, 100.0) == 0.0 and quiet_for_s(float("nan"), 100.0) == 0.0


def _emulator(params: VehicleParams, world: World, hulls: np.ndarray | None = None) -> EmulatedVehicle:
    config = EmulatorConfig(*ORIGIN)
    start = VehicleState(u_mps=1.5)
    return EmulatedVehicle(
        params, config, world, CurrentField(0.0, 0.0), start, 1, None if hulls is None else lambda: hulls
    )


def _drive(emu: EmulatedVehicle, until_s: float) -> list[object]:
    frames: list[object] = []
    t = 0.0
    while t < until_s:
        emu.apply(ActuatorCommand(t, 1500.0, 0.0))
        t += 0.5
        frames += emu.advance_to(t)
    return frames


def test_the_board_reports_running_onto_a_rock_when_it_begins_and_keeps_it_once(params: VehicleParams) -> None:
    emu = _emulator(params, World((Circle((12.0, 0.0), 3.0),)))  # dead ahead, 9 m off
    frames = _drive(emu, 20.0)
    (contact,) = emu.contacts
    assert contact.other_vehicle_id is None and 4.0 < contact.t_s < 9.0 and contact.penetration_m < 0.1
    assert next(f for f in frames if isinstance(f, ContactFrame)) == contact, "on the wire as it begins"


def test_the_board_repeats_a_contact_every_second_while_it_lasts(params: VehicleParams) -> None:
    emu = _emulator(params, World((Circle((12.0, 0.0), 3.0),)))  # driven on into it at full rpm
    reports = [f for f in _drive(emu, 20.0) if isinstance(f, ContactFrame)]
    (contact,) = emu.contacts
    repeats = reports[1:]
    assert len(repeats) >= 3 and all(r.other_vehicle_id is None for r in repeats)
    assert all(b.t_s - a.t_s == pytest.approx(CONTACT_REPEAT_S) for a, b in itertools.pairwise(repeats))
    assert repeats[0].t_s - contact.t_s <= CONTACT_REPEAT_S


def test_the_board_reports_a_hull_it_runs_into_with_that_vehicles_id(params: VehicleParams) -> None:
    emu = _emulator(params, World(()), hulls=np.array([[10.0, 0.0, 0.0, 3.0]]))
    _drive(emu, 20.0)
    assert [c.other_vehicle_id for c in emu.contacts] == [3]
    assert emu.contacts[0].penetration_m < 0.2, "caught within a step of coming within CONTACT_M"


def test_open_water_brings_no_contact(params: VehicleParams) -> None:
    emu = _emulator(params, World((Circle((0.0, 40.0), 3.0),)), hulls=np.array([[0.0, -30.0, 0.0, 2.0]]))
    assert not [f for f in _drive(emu, 20.0) if isinstance(f, ContactFrame)]
