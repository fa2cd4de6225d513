from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bridge.acoustic.codec import FrameCodec, decode_frame
from bridge.acoustic.mac import SendQueue, TdmaSchedule, air_time_s, cycle_length_s, slot_length_s
from bridge.acoustic.messages import (
    FormationPattern,
    ModeMessage,
    NavMessage,
    ObstacleMessage,
    SurfaceEvent,
    SurfaceMessage,
)
from bridge.acoustic.modem import AcousticModem
from bridge.acoustic.transport import MemoryAcousticTransport
from bridge.errors import InputError
from bridge.records import MissionMode


def _nav(t_s: float, x_m: float = 0.0) -> NavMessage:
    return NavMessage(t_s, x_m, 0.0, 0.0, 1.5, 0.0, 0)


MODE = ModeMessage(1, MissionMode.A, FormationPattern.TRIANGLE, 12.0)
OBSTACLE = ObstacleMessage(100.0, 5.0, 10.0, 0.5)
SURFACE = SurfaceMessage(SurfaceEvent.DONE, 2)


def test_rate_0_frame_takes_3_2_s_on_air() -> None:
    assert air_time_s(32, 80.0) == pytest.approx(3.2)


def test_rate_0_slot_is_air_time_plus_longest_propagation_plus_guard() -> None:
    assert slot_length_s(32, 80.0, 1500.0, guard_s=0.5) == pytest.approx(3.2 + 1.0 + 0.5)


@pytest.mark.parametrize(("n", "cycle_s"), [(3, 14.1), (5, 23.5), (12, 56.4)])
def test_rate_0_cycle_length(n: int, cycle_s: float) -> None:
    assert TdmaSchedule.for_fleet(range(1, n + 1)).cycle_s == pytest.approx(cycle_s)
    assert cycle_length_s(n, 4.7) == pytest.approx(cycle_s)


def test_slots_go_in_id_order() -> None:
    s = TdmaSchedule.for_fleet([3, 1, 2])
    assert [s.owner_at(t) for t in (0.1, 4.8, 9.5, 14.2)] == [1, 2, 3, 1]


def test_a_vehicle_may_start_only_within_the_guard_of_its_slot_opening() -> None:
    s = TdmaSchedule.for_fleet([1, 2, 3])
    assert s.may_start(2, 4.7) and s.may_start(2, 5.2)
    assert not s.may_start(2, 5.3)
    assert not s.may_start(1, 4.8)


def test_next_slot_start() -> None:
    s = TdmaSchedule.for_fleet([1, 2, 3])
    assert s.next_slot_start_s(1, 0.1) == pytest.approx(14.1)
    assert s.next_slot_start_s(3, 0.1) == pytest.approx(9.4)


def test_a_vehicle_without_a_slot_is_refused() -> None:
    with pytest.raises(InputError, match="vehicle 4 has no slot"):
        AcousticModem(4, MemoryAcousticTransport(4), TdmaSchedule.for_fleet([1, 2, 3]))


@settings(max_examples=100, deadline=None)
@given(ticks=st.lists(st.floats(min_value=0.0, max_value=200.0), min_size=1, max_size=200))
def test_tdma_never_transmits_outside_its_slot(ticks: list[float]) -> None:
    schedule = TdmaSchedule.for_fleet([1, 2, 3])
    modems = {vid: AcousticModem(vid, MemoryAcousticTransport(vid), schedule) for vid in (1, 2, 3)}
    slots_used: set[tuple[int, int]] = set()
    for t in sorted(ticks):
        for vid, modem in modems.items():
            modem.send(_nav(t))
            if modem.tick(t) is not None:
                n = schedule.slot_number(t)
                assert schedule.owner_at(t) == vid
                assert t - (schedule.epoch_s + n * schedule.slot_s) <= schedule.guard_s
                assert (vid, n) not in slots_used
                slots_used.add((vid, n))


def test_one_frame_per_slot() -> None:
    modem = AcousticModem(1, MemoryAcousticTransport(1), TdmaSchedule.for_fleet([1, 2]))
    sent = []
    for k in range(5):
        modem.send(_nav(k * 0.1))
        sent.append(modem.tick(k * 0.1))
    assert sum(f is not None for f in sent) == 1


def test_nothing_queued_sends_nothing() -> None:
    assert AcousticModem(1, MemoryAcousticTransport(1), TdmaSchedule.for_fleet([1, 2])).tick(0.0) is None


def test_priority_is_mode_surface_nav_obstacle() -> None:
    q = SendQueue()
    for m in (OBSTACLE, _nav(0.0), SURFACE, MODE):
        q.push(m)
    assert q.pending() == [MODE, SURFACE, _nav(0.0), OBSTACLE]


def test_a_burst_of_obstacles_does_not_keep_the_position_off_the_frame() -> None:
    transport = MemoryAcousticTransport(1)
    modem = AcousticModem(1, transport, TdmaSchedule.for_fleet([1, 2]), FrameCodec(32))
    for i in range(8):
        modem.send(ObstacleMessage(10.0 * i, 0.0, 5.0, 0.5))
    modem.send(_nav(0.0))
    frame = modem.tick(0.0)
    assert frame is not None
    sent = decode_frame(frame, rx_t_s=0.0).messages
    assert sent[0] == _nav(0.0) and any(isinstance(m, ObstacleMessage) for m in sent)


def test_a_newer_nav_replaces_an_unsent_older_one() -> None:
    modem = AcousticModem(1, MemoryAcousticTransport(1), TdmaSchedule.for_fleet([1, 2]))
    modem.send(_nav(1.0, x_m=1.0))
    modem.send(_nav(2.0, x_m=2.0))
    assert modem.queue.pending() == [_nav(2.0, x_m=2.0)]
    assert modem.counters["drop.stale"] == 1


def test_a_newer_mode_replaces_an_unsent_older_one() -> None:
    q = SendQueue()
    q.push(MODE)
    newer = ModeMessage(2, MissionMode.B, FormationPattern.TRANSVERSAL_LINE, 12.0)
    q.push(newer)
    assert q.pending() == [newer]


def test_obstacles_queue_rather_than_replace() -> None:
    q = SendQueue()
    other = ObstacleMessage(200.0, 5.0, 10.0, 0.5)
    q.push(OBSTACLE)
    q.push(other)
    assert q.pending() == [OBSTACLE, other]


def test_a_full_queue_drops_its_oldest_lowest_priority_message() -> None:
    q = SendQueue(max_pending=3)
    first = ObstacleMessage(1.0, 0.0, 1.0, 0.5)
    q.push(first)
    q.push(OBSTACLE)
    q.push(MODE)
    assert q.push(SURFACE) is not None
    assert q.pending() == [MODE, SURFACE, OBSTACLE]


def test_several_messages_share_a_frame_and_the_rest_waits() -> None:
    transport = MemoryAcousticTransport(1)
    modem = AcousticModem(1, transport, TdmaSchedule.for_fleet([1, 2]), FrameCodec(32))
    for i in range(3):
        modem.send(ObstacleMessage(10.0 * i, 0.0, 5.0, 0.5))
    modem.send(MODE)
    modem.send(_nav(0.0))
    frame = modem.tick(0.0)
    assert frame is not None and len(frame) <= 32
    sent = decode_frame(frame, rx_t_s=0.0).messages
    assert sent[0] == MODE and len(sent) >= 3
    assert len(modem.queue) == 5 - len(sent)


def test_a_message_out_of_its_fields_range_is_dropped_at_send() -> None:
    modem = AcousticModem(1, MemoryAcousticTransport(1), TdmaSchedule.for_fleet([1, 2]))
    assert not modem.send(_nav(0.0, x_m=1e6))
    assert modem.counters["drop.invalid"] == 1 and len(modem.queue) == 0


def test_the_sequence_advances_per_frame() -> None:
    schedule = TdmaSchedule.for_fleet([1, 2])
    modem = AcousticModem(1, MemoryAcousticTransport(1), schedule, first_sequence=4095)
    seqs = []
    for t in (0.0, schedule.cycle_s):
        modem.send(_nav(t))
        frame = modem.tick(t)
        assert frame is not None
        seqs.append(decode_frame(frame, rx_t_s=t).sequence)
    assert seqs == [4095, 0]
