from __future__ import annotations

import numpy as np
import pytest

from bridge.acoustic.codec import encode_frame
from bridge.acoustic.mac import TdmaSchedule
from bridge.acoustic.messages import NavMessage
from bridge.acoustic.modem import AcousticModem
from vehicle_model.acoustic_channel import (
    ChannelConfig,
    ChannelRunner,
    LossCause,
    MemoryAcousticChannel,
    Reception,
    Transmission,
    TruthAt,
    VehicleTruth,
    schedule_deliveries,
)

FRAME = bytes(32)  # 3.2 s at 80 bps; the channel never looks inside
RATE_0 = ChannelConfig(bitrate_bps=80.0, max_range_m=1500.0)


def _truth(positions: dict[int, tuple[float, float]], surfaced: frozenset[int] = frozenset()) -> TruthAt:
    def truth_at(vehicle_id: int, t_s: float) -> VehicleTruth:
        n, e = positions[vehicle_id]
        return VehicleTruth((n, e, 0.0), vehicle_id in surfaced)

    return truth_at


def _run(
    transmissions: list[Transmission],
    positions: dict[int, tuple[float, float]],
    config: ChannelConfig = RATE_0,
    surfaced: frozenset[int] = frozenset(),
    seed: int = 0,
) -> dict[tuple[int, int], Reception]:
    """Each (sender, receiver)'s reception, for cases with one frame per sender."""
    return {
        (r.transmission.source_id, r.receiver_id): r
        for r in _receptions(transmissions, positions, config, surfaced, seed)
    }


def _receptions(
    transmissions: list[Transmission],
    positions: dict[int, tuple[float, float]],
    config: ChannelConfig = RATE_0,
    surfaced: frozenset[int] = frozenset(),
    seed: int = 0,
) -> list[Reception]:
    truth = _truth(positions, surfaced)
    return schedule_deliveries(transmissions, sorted(positions), truth, config, np.random.default_rng(seed))


def test_a_frame_arrives_after_its_air_time_plus_range_over_1500() -> None:
    r = _run([Transmission(1, 10.0, FRAME)], {1: (0.0, 0.0), 2: (600.0, 450.0)})[(1, 2)]
    assert r.loss is None
    assert r.arrival_s == pytest.approx(10.0 + 750.0 / 1500.0)
    assert r.end_s == pytest.approx(10.0 + 3.2 + 0.5)


def test_beyond_max_range_nothing_arrives() -> None:
    r = _run([Transmission(1, 0.0, FRAME)], {1: (0.0, 0.0), 2: (1500.1, 0.0)})[(1, 2)]
    assert r.loss is LossCause.RANGE


def test_at_max_range_the_frame_arrives() -> None:
    assert _run([Transmission(1, 0.0, FRAME)], {1: (0.0, 0.0), 2: (1500.0, 0.0)})[(1, 2)].loss is None


def test_two_frames_overlapping_at_a_receiver_are_both_lost_there() -> None:
    # 1 and 2 are 300 m from 3 (0.2 s) and 1 starts 1 s before 2: [0.2, 3.4] and [1.2, 4.4] overlap at 3.
    out = _run(
        [Transmission(1, 0.0, FRAME), Transmission(2, 1.0, FRAME)],
        {1: (300.0, 0.0), 2: (-300.0, 0.0), 3: (0.0, 0.0)},
    )
    assert out[(1, 3)].loss is LossCause.COLLISION
    assert out[(2, 3)].loss is LossCause.COLLISION


def test_frames_sent_together_do_not_collide_where_propagation_separates_them() -> None:
    # 800 bps: 0.32 s on air.  At 3, frame 1 is in [0.1, 0.42] (150 m), frame 2 in [0.8, 1.12] (1200 m).
    config = ChannelConfig(bitrate_bps=800.0, max_range_m=1500.0)
    out = _run(
        [Transmission(1, 0.0, FRAME), Transmission(2, 0.0, FRAME)],
        {1: (150.0, 0.0), 2: (-1200.0, 0.0), 3: (0.0, 0.0)},
        config,
    )
    assert out[(1, 3)].loss is None and out[(2, 3)].loss is None


def test_a_vehicle_transmitting_hears_nothing() -> None:
    # 2 transmits over [2.0, 5.2]; 1's frame is at 2 over [0.2, 3.4]: half duplex.
    out = _run([Transmission(1, 0.0, FRAME), Transmission(2, 2.0, FRAME)], {1: (0.0, 0.0), 2: (300.0, 0.0)})
    assert out[(1, 2)].loss is LossCause.HALF_DUPLEX
    # ... and 2's frame reaches 1 over [2.2, 5.4], while 1 transmitted over [0, 3.2]: lost too.
    assert out[(2, 1)].loss is LossCause.HALF_DUPLEX


def test_a_surfaced_receiver_hears_nothing() -> None:
    r = _run([Transmission(1, 0.0, FRAME)], {1: (0.0, 0.0), 2: (10.0, 0.0)}, surfaced=frozenset({2}))[(1, 2)]
    assert r.loss is LossCause.SURFACED


def test_a_surfaced_sender_reaches_nobody() -> None:
    out = _run([Transmission(1, 0.0, FRAME)], {1: (0.0, 0.0), 2: (10.0, 0.0), 3: (20.0, 0.0)}, surfaced=frozenset({1}))
    assert {r.loss for r in out.values()} == {LossCause.SURFACED}


def test_a_surfaced_vehicles_frame_does_not_collide() -> None:
    out = _run(
        [Transmission(1, 0.0, FRAME), Transmission(2, 1.0, FRAME)],
        {1: (300.0, 0.0), 2: (-300.0, 0.0), 3: (0.0, 0.0)},
        surfaced=frozenset({2}),
    )
    assert out[(1, 3)].loss is None


def test_loss_probability_one_loses_everything_in_range_at_random() -> None:
    config = ChannelConfig(loss_probability=1.0)
    r = _run([Transmission(1, 0.0, FRAME)], {1: (0.0, 0.0), 2: (10.0, 0.0)}, config)[(1, 2)]
    assert r.loss is LossCause.RANDOM


def test_a_frame_lost_at_random_still_collides() -> None:
    config = ChannelConfig(loss_probability=1.0)
    out = _run(
        [Transmission(1, 0.0, FRAME), Transmission(2, 1.0, FRAME)],
        {1: (300.0, 0.0), 2: (-300.0, 0.0), 3: (0.0, 0.0)},
        config,
    )
    assert out[(1, 3)].loss is LossCause.COLLISION


def test_random_loss_follows_its_probability_with_a_seeded_generator() -> None:
    config = ChannelConfig(loss_probability=0.3)
    positions = {1: (0.0, 0.0), 2: (10.0, 0.0)}
    txs = [Transmission(1, 10.0 * k, FRAME) for k in range(2000)]
    lost = [r.loss is LossCause.RANDOM for r in _receptions(txs, positions, config, seed=7)]
    again = [r.loss is LossCause.RANDOM for r in _receptions(txs, positions, config, seed=7)]
    assert len(lost) == 2000
    assert lost == again
    assert abs(np.mean(lost) - 0.3) < 0.03, f"lost fraction {np.mean(lost):.3f}"


def test_the_online_runner_decides_as_the_batch_does() -> None:
    positions = {1: (0.0, 0.0), 2: (300.0, 0.0), 3: (0.0, 900.0), 4: (2000.0, 0.0)}
    rng = np.random.default_rng(3)
    txs = [Transmission(int(rng.integers(1, 5)), float(t), FRAME) for t in np.sort(rng.uniform(0.0, 100.0, 40))]
    config = ChannelConfig(loss_probability=0.2)
    batch = _receptions(txs, positions, config, seed=11)
    runner = ChannelRunner(sorted(positions), _truth(positions), config, np.random.default_rng(11))
    online: list[Reception] = []
    pending = list(txs)
    for k in range(1200):
        t = 0.1 * k
        while pending and pending[0].start_s <= t:
            tx = pending.pop(0)
            runner.transmit(tx.source_id, tx.start_s, tx.frame)
        online.extend(runner.advance(t))
    assert len(online) == len(batch)
    for r in online:
        match = [b for b in batch if b.transmission == r.transmission and b.receiver_id == r.receiver_id]
        assert match and match[0].loss is r.loss
    lost = sum(v for k, v in runner.counters.items() if k.startswith("lost."))
    assert runner.counters["delivered"] + lost == len(batch)


def test_three_tdma_modems_over_the_memory_channel_hear_every_frame() -> None:
    positions = {1: (0.0, 0.0), 2: (-10.0, -6.0), 3: (-10.0, 6.0)}
    channel = MemoryAcousticChannel(sorted(positions), _truth(positions), RATE_0, np.random.default_rng(0))
    schedule = TdmaSchedule.for_fleet(sorted(positions))
    modems = [AcousticModem(v, channel.transport(v), schedule) for v in sorted(positions)]
    heard: dict[int, set[int]] = {v: set() for v in positions}
    for k in range(600):  # 60 s at 10 Hz: four cycles of 14.1 s
        t = 0.1 * k
        for m in modems:
            m.send(NavMessage(t, *positions[m.vehicle_id], 0.0, 1.5, 0.0, 0))
            m.tick(t)
        channel.advance(t)
        for m in modems:
            heard[m.vehicle_id].update(r.source_id for r in m.poll(t))
    assert heard == {1: {2, 3}, 2: {1, 3}, 3: {1, 2}}
    assert channel.counters["delivered"] == 2 * channel.counters["tx.frame"]
    assert not any(k.startswith("lost.") for k in channel.counters)
    assert sum(m.counters["rx.frame"] for m in modems) == channel.counters["delivered"]


def test_the_channel_carries_bytes_unchanged() -> None:
    positions = {1: (0.0, 0.0), 2: (10.0, 0.0)}
    channel = MemoryAcousticChannel([1, 2], _truth(positions), RATE_0, np.random.default_rng(0))
    frame = encode_frame(1, 0, [NavMessage(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0)])
    channel.transport(1).send(frame, 0.0)
    channel.advance(0.0)
    assert channel.transport(2).receive() == []
    channel.advance(10.0)
    assert [a.frame for a in channel.transport(2).receive()] == [frame]


def test_a_delivered_frame_carries_its_one_way_travel_time() -> None:
    positions = {1: (0.0, 0.0), 2: (30.0, 40.0)}  # 50 m apart: 1/30 s at 1500 m/s
    channel = MemoryAcousticChannel([1, 2], _truth(positions), RATE_0, np.random.default_rng(0))
    channel.transport(1).send(encode_frame(1, 0, [NavMessage(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0)]), 2.0)
    channel.advance(10.0)
    (arrival,) = channel.transport(2).receive()
    assert arrival.travel_time_s == pytest.approx(50.0 / 1500.0)


def test_the_modem_says_when_its_slot_is_open_and_closes_it_once_it_has_sent() -> None:
    positions = {1: (0.0, 0.0), 2: (10.0, 0.0)}
    channel = MemoryAcousticChannel([1, 2], _truth(positions), RATE_0, np.random.default_rng(0))
    schedule = TdmaSchedule.for_fleet([1, 2])
    modem = AcousticModem(1, channel.transport(1), schedule)
    t = schedule.next_slot_start_s(1, 0.0) + 0.05
    assert modem.slot_open(t)
    assert not modem.slot_open(schedule.next_slot_start_s(2, 0.0) + 0.05)  # the other vehicle's slot
    modem.send(NavMessage(t, 0.0, 0.0, 0.0, 1.0, 0.0, 0))
    assert modem.tick(t) is not None
    assert not modem.slot_open(t + 0.1)
    channel.advance(20.0)
    (rx,) = AcousticModem(2, channel.transport(2), schedule).poll(20.0)
    assert rx.travel_time_s == pytest.approx(10.0 / 1500.0)
