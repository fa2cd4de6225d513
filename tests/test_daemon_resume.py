"""A restarted daemon's loop: snapshot, resume, estimate; and the daemon's clock, log names and geofence.

The loops here are the real :class:`VehicleLoop` on in-memory wires, as the
lockstep simulator builds them, with the mission the shipped daemon config
names; nothing runs in real time.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

from autonomy.daemon.resume import (
    ESTIMATE_FILE,
    ESTIMATE_MAX_AGE_S,
    SLOT_PRIOR_STD_M,
    load_estimate,
    resume_loop,
    save_estimate,
    snapshot_epoch_utc_s,
    take_snapshot,
)
from autonomy.daemon.run import MissionClock, TickStats, log_file_path
from autonomy.daemon.state import MissionSnapshot
from autonomy.formation import Pattern
from autonomy.obstacles.map import MappedObstacle
from autonomy.obstacles.welzl import EnclosingCircle
from autonomy.vehicle import VehicleLoop
from autonomy.vehicle.failsafe import inside_polygon
from bridge.acoustic.messages import FormationPattern
from bridge.errors import ConfigError
from bridge.records import MissionMode

EPOCH = datetime(2026, 6, 1, 9, 0, tzinfo=UTC).timestamp()


@pytest.fixture
def new_loop(make_loop: Callable[..., VehicleLoop]) -> Callable[[], VehicleLoop]:
    return functools.partial(make_loop, epoch_s=-EPOCH)


def _obstacle(oid: int, center: tuple[float, float], radius: float) -> MappedObstacle:
    return MappedObstacle(oid, center, radius, 0.5, radius + 1.0, 0.8, 12, 40.0, 90.0, True, (1,))


def _snapshot(**changes: object) -> MissionSnapshot:
    base = MissionSnapshot(
        vehicle_id=2,
        written_utc=datetime.fromtimestamp(EPOCH + 300.0, UTC),
        mission_t_s=300.0,
        mode=MissionMode.A,
        pattern=FormationPattern.TRIANGLE,
        decision_seq=3,
        origin_lat_deg=41.1850,
        origin_lon_deg=-8.7060,
        waypoints_ne_m=((0.0, 0.0), (700.0, 0.0)),
        speed_mps=1.5,
        progress_m=250.0,
        highest_seq=3,
        armed=True,
        obstacles=(_obstacle(1, (150.0, -8.0), 18.0),),
    )
    return dataclasses.replace(base, **changes)  # type: ignore[arg-type]


def test_a_snapshot_of_a_resumed_loop_is_the_snapshot_it_resumed_from(new_loop: Callable[[], VehicleLoop]) -> None:
    snap = _snapshot()
    loop = new_loop()
    resume_loop(loop, snap, 300.0, None)
    again = take_snapshot(loop, EPOCH, 300.0, armed=True)
    for name in ("mode", "pattern", "decision_seq", "highest_seq", "progress_m", "leg_index", "surfacings", "armed"):
        assert getattr(again, name) == getattr(snap, name), name
    assert snapshot_epoch_utc_s(again) == pytest.approx(EPOCH, abs=1e-5)
    (o,) = again.obstacles
    assert o.center_ne_m == pytest.approx((150.0, -8.0), abs=0.5)
    assert o.keep_clear_radius_m == pytest.approx(19.0, abs=1.5)


def test_a_resumed_loop_keeps_a_walls_parts_as_parts(new_loop: Callable[[], VehicleLoop]) -> None:
    parts = tuple(EnclosingCircle((300.0, e), 4.5) for e in (-11.0, -5.5, 0.0, 5.5, 11.0))
    wall = dataclasses.replace(_obstacle(4, (300.0, 0.0), 13.5), fitted=False, parts=parts)
    loop = new_loop()
    resume_loop(loop, _snapshot(obstacles=(_obstacle(1, (150.0, -8.0), 18.0), wall)), 300.0, None)
    circles = loop.avoid.obstacles
    # The rock as it was, and the wall as its five parts, not their 16 m enclosing circle.
    assert len(circles) == 6 and max(o.radius_m for o in circles if o.center_ne_m[0] == 300.0) == 4.5


def test_a_resumed_loop_keeps_the_operators_and_the_lost_links_holds_apart(
    new_loop: Callable[[], VehicleLoop],
) -> None:
    for operator_hold, link_hold in ((True, False), (False, True), (True, True)):
        snap = _snapshot(mode=MissionMode.LOITER, operator_hold=operator_hold, link_hold=link_hold)
        loop = new_loop()
        resume_loop(loop, snap, 300.0, None)
        automaton = loop.mission.automaton
        assert (automaton.operator_hold, automaton.link_hold) == (operator_hold, link_hold)
        again = take_snapshot(loop, EPOCH, 300.0, armed=True)
        assert (again.operator_hold, again.link_hold) == (operator_hold, link_hold)


def test_a_resumed_loop_carries_on_in_its_mode_without_starting_again(new_loop: Callable[[], VehicleLoop]) -> None:
    loop = new_loop()
    resume_loop(loop, _snapshot(), 300.0, None)
    tick = loop.tick(300.05)
    assert tick.mode is MissionMode.A and loop.mode_changes[0] == (300.0, MissionMode.A, FormationPattern.TRIANGLE)
    assert all(mode is MissionMode.A for _, mode, _ in loop.mode_changes)  # no START: no LOITER
    assert tick.sigma_m == pytest.approx(250.0, abs=0.5)
    assert tick.command.rpm > 0.0  # under way: no 40 s start ramp from rest


def test_a_loop_resumed_in_c_flies_the_fleets_longitudinal_line(
    new_loop: Callable[[], VehicleLoop],
) -> None:
    loop = new_loop()
    snap = _snapshot(mode=MissionMode.C, pattern=FormationPattern.LONGITUDINAL_LINE, decision_seq=7, highest_seq=8)
    resume_loop(loop, snap, 300.0, None)
    assert loop.formation.pattern is Pattern.LONGITUDINAL_LINE and not loop.formation.in_transition(300.0)
    reference = new_loop()
    expected = reference.formation.reassigned(Pattern.TRANSVERSAL_LINE, 10.0, 0.0)
    expected = expected.reassigned(Pattern.LONGITUDINAL_LINE, 20.0, 0.0)
    assert loop.formation.slots == expected.slots  # triangle -> B's transversal line -> C's longitudinal line
    coordinator = loop.mission.coordinator
    assert coordinator.latest is not None and coordinator.latest.seq == 7 and coordinator.highest_seq == 8
    assert loop.mission.automaton.mode is MissionMode.C


def test_without_a_saved_estimate_the_vehicle_starts_from_its_slot(new_loop: Callable[[], VehicleLoop]) -> None:
    loop = new_loop()
    what = resume_loop(loop, _snapshot(), 300.0, None)
    est = loop.ekf.estimate()
    # vehicle 2 is the triangle's left rear slot: behind the virtual point, to port
    assert est.x_m < 250.0 and est.y_m < 0.0 and abs(est.psi_rad) < 0.1
    assert est.position_std_m == pytest.approx(SLOT_PRIOR_STD_M)
    assert "position from its slot" in what


def test_a_saved_estimate_is_restored_when_recent(tmp_path: Path, new_loop: Callable[[], VehicleLoop]) -> None:
    loop = new_loop()
    loop.ekf.initialise(295.0, 240.0, -7.0, 0.05, 1.4, position_std_m=1.5)
    assert save_estimate(tmp_path, 2, EPOCH, loop.ekf)
    saved = load_estimate(tmp_path, 2, EPOCH, 300.0)
    assert saved is not None and saved.t_s == 295.0
    other = new_loop()
    assert "estimate saved 5.0 s before" in resume_loop(other, _snapshot(), 300.0, saved)
    np.testing.assert_array_equal(other.ekf.x, loop.ekf.x)
    assert other.ekf.position_std_m == pytest.approx(1.5)


@pytest.mark.parametrize(
    ("vehicle", "epoch", "t_s"),
    [(3, EPOCH, 300.0), (2, EPOCH + 60.0, 300.0), (2, EPOCH, 295.0 + ESTIMATE_MAX_AGE_S + 1.0), (2, EPOCH, 290.0)],
    ids=["another-vehicle", "another-mission", "too-old", "from-the-future"],
)
def test_a_saved_estimate_of_another_vehicle_mission_or_time_is_not_used(
    tmp_path: Path, new_loop: Callable[[], VehicleLoop], vehicle: int, epoch: float, t_s: float
) -> None:
    loop = new_loop()
    loop.ekf.initialise(295.0, 240.0, -7.0, 0.05)
    save_estimate(tmp_path, 2, EPOCH, loop.ekf)
    assert load_estimate(tmp_path, vehicle, epoch, t_s) is None


def test_a_damaged_estimate_file_is_a_config_error(tmp_path: Path) -> None:
    (tmp_path / ESTIMATE_FILE).write_text('{"schema_version": 1, "x": [1.0]}')
    with pytest.raises(ConfigError, match=r"(?s)estimate\.json: invalid saved estimate.*\[x\]"):
        load_estimate(tmp_path, 2, EPOCH, 300.0)


# ------------------------------------------------------------------ the daemon's small parts


def test_the_mission_clock_counts_from_the_epoch_and_never_goes_back() -> None:
    wall, mono = [EPOCH - 5.0], [100.0]
    clock = MissionClock(lambda: wall[0], lambda: mono[0], None)
    mono[0] += 2.5
    assert clock() == 2.5  # no epoch yet: seconds since the daemon started
    clock.set_epoch(EPOCH)
    assert clock() == -5.0  # before the epoch
    wall[0] = EPOCH + 10.0
    assert clock() == 10.0
    wall[0] = EPOCH + 9.0  # the wall clock stepped back
    assert clock() == 10.0
    wall[0] = EPOCH + 10.5
    assert clock() == 10.5


def test_a_log_file_is_never_overwritten(tmp_path: Path) -> None:
    started = datetime(2026, 6, 1, 9, 0, 0, 700_000, tzinfo=UTC)
    first = log_file_path(tmp_path, 3, started)
    assert first.name == "vehicle-3-20260601T090000Z.mcap"
    first.write_bytes(b"")
    second = log_file_path(tmp_path, 3, started)
    assert second.name == "vehicle-3-20260601T090000Z-2.mcap"


@pytest.mark.parametrize(
    ("point", "inside"),
    [((5.0, 5.0), True), ((15.0, 5.0), False), ((5.0, -0.1), False), ((0.0, 5.0), True), ((10.0, 10.0), True)],
    ids=["in", "north-of-it", "west-of-it", "on-an-edge", "on-a-vertex"],
)
def test_the_geofence_holds_what_is_inside_or_on_it(point: tuple[float, float], inside: bool) -> None:
    square = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
    assert inside_polygon(point, square) is inside


def test_a_concave_geofence() -> None:
    u_shape = [(0.0, 0.0), (10.0, 0.0), (10.0, 3.0), (3.0, 3.0), (3.0, 7.0), (10.0, 7.0), (10.0, 10.0), (0.0, 10.0)]
    assert inside_polygon((1.0, 5.0), u_shape) and not inside_polygon((6.0, 5.0), u_shape)


def test_tick_stats_say_how_the_ticks_went() -> None:
    stats = TickStats()
    for seconds in (0.002, 0.004):
        stats.add(seconds)
    stats.overruns = 1
    assert stats.line() == "2 ticks, 1 overruns, tick mean 3.00 ms max 4.0 ms"
    assert math.isclose(stats.total_s, 0.006)
