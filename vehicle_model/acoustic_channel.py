"""The water between the modems: delay, range, loss, collisions, half duplex, surfaced vehicles.

Part of the emulation layer (DESIGN section 3): the daemon never sees it.  A
frame of ``n`` bytes transmitted by vehicle ``s`` at ``t0`` reaches each other
vehicle ``r`` over the interval::

    arrival_s = t0 + range_m / c          (first bit; c = 1500 m/s)
    end_s     = arrival_s + 8 n / bitrate (last bit: the frame is delivered then)

with ``range_m`` the true 3-D distance at ``t0`` (a vehicle moves a few
metres during a frame, under 1 % of a kilometre's delay).  At ``r`` it is:

0. ``no_truth``: where ``s`` or ``r`` is at ``t0`` is not known (the real-time
   channel has no recent true state of it, :mod:`vehicle_model.truth_feed`);
1. ``surfaced``: ``s`` or ``r`` is at the surface at ``t0`` (a surfaced vehicle is off the link);
2. ``range``: ``range_m > max_range_m`` (too weak to decode, and too weak to disturb anything);
3. ``half_duplex``: ``r`` transmits during ``[arrival_s, end_s]`` (its transducer is busy);
4. ``collision``: another frame's reception at ``r`` overlaps it (both are lost there);
5. ``random``: lost with ``loss_probability`` (one draw of the seeded Generator per
   sender-receiver pair in range, in receiver id order, drawn at ``t0`` so a run is reproducible);
   a :class:`LossWindow` raises that probability for the frames that start inside it, on
   every link (the draws are the same ones: a window changes no other frame's fate);

the first cause that applies is counted (``lost.<cause>``); otherwise it is
``delivered``.  A frame lost at random still occupies the water: it collides.

:func:`plan_receptions` (at transmission time) and :func:`final_loss` (once
every frame that could overlap has started) are the pure core;
:func:`schedule_deliveries` applies both to a batch.  :class:`ChannelRunner`
runs them online; :class:`MemoryAcousticChannel` puts it between in-memory
transports for the lockstep simulator, :class:`ZenohAcousticChannel` between
the vehicles' Zenoh keys for the real-time fleet.
"""

from __future__ import annotations

import bisect
import math
import queue
import threading
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Self

import numpy as np
import zenoh

from bridge.acoustic.mac import SOUND_SPEED_MPS
from bridge.acoustic.transport import (
    MemoryAcousticTransport,
    encode_travel_time,
    rx_key,
    tx_wildcard,
    vehicle_of_tx_key,
)
from bridge.errors import InputError

__all__ = [
    "ChannelConfig",
    "ChannelRunner",
    "LossCause",
    "LossWindow",
    "MemoryAcousticChannel",
    "Reception",
    "Transmission",
    "TruthAt",
    "VehicleTruth",
    "ZenohAcousticChannel",
    "final_loss",
    "plan_receptions",
    "schedule_deliveries",
]


@dataclass(frozen=True)
class LossWindow:
    """Frames starting in ``start_s <= t0 < end_s`` are lost at random with ``probability`` (all links)."""

    start_s: float
    end_s: float
    probability: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start_s) and self.end_s > self.start_s):
            raise InputError(f"acoustic loss window: expected start_s < end_s, got {self.start_s}, {self.end_s}")
        if not 0.0 <= self.probability <= 1.0:
            raise InputError(f"acoustic loss window: probability must be in [0, 1], got {self.probability}")

    def active(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.end_s


@dataclass(frozen=True)
class ChannelConfig:
    """The link's physics (the scenario's ``[comms]``, less the frame size, which is the modems').

    ``loss_windows``: spells of a higher loss probability (a scenario's
    ``acoustic_loss`` fault); where several overlap the highest applies, and
    never less than ``loss_probability``.
    """

    bitrate_bps: float = 80.0
    max_range_m: float = 1500.0
    loss_probability: float = 0.0
    sound_speed_mps: float = SOUND_SPEED_MPS
    loss_windows: tuple[LossWindow, ...] = ()

    def __post_init__(self) -> None:
        if not (self.bitrate_bps > 0.0 and self.max_range_m > 0.0 and self.sound_speed_mps > 0.0):
            raise InputError("acoustic channel: bitrate_bps, max_range_m and sound_speed_mps must be > 0")
        if not 0.0 <= self.loss_probability <= 1.0:
            raise InputError(f"acoustic channel: loss_probability must be in [0, 1], got {self.loss_probability}")

    def air_time_s(self, n_bytes: int) -> float:
        return 8.0 * n_bytes / self.bitrate_bps

    def loss_probability_at(self, t_s: float) -> float:
        """The chance that a frame starting at ``t_s`` is lost at random."""
        p = self.loss_probability
        for w in self.loss_windows:
            if w.active(t_s):
                p = max(p, w.probability)
        return p


@dataclass(frozen=True)
class VehicleTruth:
    """What the channel needs of a vehicle's true state: where it is, and whether it is at the surface.

    ``known`` False: the channel does not know where the vehicle is (the real-time
    fleet's emulator has not been heard lately); ``position_ned_m`` is then meaningless.
    """

    position_ned_m: tuple[float, float, float]
    surfaced: bool = False
    known: bool = True


TruthAt = Callable[[int, float], VehicleTruth]
"""(vehicle id, t_s) -> the vehicle's true state then (the emulators')."""


class LossCause(StrEnum):
    NO_TRUTH = "no_truth"
    SURFACED = "surfaced"
    RANGE = "range"
    HALF_DUPLEX = "half_duplex"
    COLLISION = "collision"
    RANDOM = "random"


@dataclass(frozen=True)
class Transmission:
    source_id: int
    start_s: float
    frame: bytes


@dataclass(frozen=True)
class Reception:
    """One frame at one receiver: when it is in the water there, and its fate.

    ``loss`` is the cause it is lost for, None if delivered (at ``end_s``).
    Before :func:`final_loss`, only the causes known at transmission time are
    set (no_truth, surfaced, range); ``faded`` is the random draw.  With
    ``no_truth`` the range is NaN and the frame is taken to arrive at once.
    """

    transmission: Transmission
    receiver_id: int
    range_m: float
    arrival_s: float
    end_s: float
    faded: bool
    loss: LossCause | None

    @property
    def in_water(self) -> bool:
        """Whether the frame's energy reaches the receiver (and so can disturb another frame there)."""
        return self.loss not in (LossCause.NO_TRUTH, LossCause.SURFACED, LossCause.RANGE)


def _distance_m(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    return math.dist(a, b)


def plan_receptions(
    transmission: Transmission,
    vehicle_ids: Sequence[int],
    truth_at: TruthAt,
    config: ChannelConfig,
    rng: np.random.Generator,
) -> list[Reception]:
    """Each other vehicle's reception of ``transmission``, with the causes known when it starts."""
    t0 = transmission.start_s
    source = truth_at(transmission.source_id, t0)
    air_s = config.air_time_s(len(transmission.frame))
    out: list[Reception] = []
    for rid in sorted(vehicle_ids):
        if rid == transmission.source_id:
            continue
        receiver = truth_at(rid, t0)
        loss: LossCause | None = None
        faded = False
        if not (source.known and receiver.known):
            out.append(Reception(transmission, rid, math.nan, t0, t0 + air_s, faded, LossCause.NO_TRUTH))
            continue
        range_m = _distance_m(source.position_ned_m, receiver.position_ned_m)
        arrival_s = t0 + range_m / config.sound_speed_mps
        if source.surfaced or receiver.surfaced:
            loss = LossCause.SURFACED
        elif range_m > config.max_range_m:
            loss = LossCause.RANGE
        else:
            faded = bool(rng.random() < config.loss_probability_at(t0))
        out.append(Reception(transmission, rid, range_m, arrival_s, arrival_s + air_s, faded, loss))
    return out


def _overlap(a0: float, a1: float, b0: float, b1: float) -> bool:
    return a0 < b1 and b0 < a1


def final_loss(
    reception: Reception,
    others_at_receiver: Sequence[Reception],
    receiver_transmissions: Sequence[Transmission],
    config: ChannelConfig,
) -> LossCause | None:
    """The reception's fate given every other reception at the same receiver and the receiver's own frames."""
    if not reception.in_water:
        return reception.loss
    for t in receiver_transmissions:
        if _overlap(t.start_s, t.start_s + config.air_time_s(len(t.frame)), reception.arrival_s, reception.end_s):
            return LossCause.HALF_DUPLEX
    for other in others_at_receiver:
        if (
            other.transmission is not reception.transmission
            and other.in_water
            and _overlap(other.arrival_s, other.end_s, reception.arrival_s, reception.end_s)
        ):
            return LossCause.COLLISION
    return LossCause.RANDOM if reception.faded else None


def schedule_deliveries(
    transmissions: Sequence[Transmission],
    vehicle_ids: Sequence[int],
    truth_at: TruthAt,
    config: ChannelConfig,
    rng: np.random.Generator,
) -> list[Reception]:
    """Every reception of a batch of transmissions, fates decided, in order of ``end_s``."""
    ordered = sorted(transmissions, key=lambda t: (t.start_s, t.source_id))
    planned = [r for t in ordered for r in plan_receptions(t, vehicle_ids, truth_at, config, rng)]
    longest_s = max((config.air_time_s(len(t.frame)) for t in ordered), default=0.0)
    out = []
    for rid in sorted(vehicle_ids):
        # Only receptions arriving within one frame's length of each other can overlap: search by arrival.
        here = sorted((r for r in planned if r.receiver_id == rid), key=lambda r: r.arrival_s)
        arrivals = [r.arrival_s for r in here]
        own = [t for t in ordered if t.source_id == rid]
        own_starts = [t.start_s for t in own]
        for r in here:
            near = here[bisect.bisect_left(arrivals, r.arrival_s - longest_s) : bisect.bisect_right(arrivals, r.end_s)]
            mine = own[
                bisect.bisect_left(own_starts, r.arrival_s - longest_s) : bisect.bisect_right(own_starts, r.end_s)
            ]
            out.append(replace(r, loss=final_loss(r, near, mine, config)))
    return sorted(out, key=lambda r: (r.end_s, r.receiver_id))


class ChannelRunner:
    """The channel online: frames go in as they are transmitted, receptions come out once decided.

    A reception is decided at the first :meth:`advance` at or after its
    ``end_s``: any frame that could overlap it at its receiver has started
    by then, so the decision is the batch one.  ``counters``: ``tx.frame``,
    ``tx.bytes``, ``delivered``, ``delivered.bytes``, ``lost.<cause>``;
    ``window_counters`` one Counter per ``config.loss_windows`` entry, of the
    receptions of frames that started in it: ``in_water`` (in range, so the
    loss draw applied), ``lost.<cause>`` and ``delivered``.
    """

    def __init__(
        self, vehicle_ids: Sequence[int], truth_at: TruthAt, config: ChannelConfig, rng: np.random.Generator
    ) -> None:
        self.vehicle_ids = tuple(sorted(vehicle_ids))
        self.truth_at = truth_at
        self.config = config
        self.rng = rng
        self.counters: Counter[str] = Counter()
        self.window_counters: tuple[Counter[str], ...] = tuple(Counter() for _ in config.loss_windows)
        self._pending: list[Reception] = []
        self._recent: list[Reception] = []
        self._transmissions: list[Transmission] = []

    def transmit(self, source_id: int, start_s: float, frame: bytes) -> None:
        t = Transmission(source_id, start_s, bytes(frame))
        self._transmissions.append(t)
        planned = plan_receptions(t, self.vehicle_ids, self.truth_at, self.config, self.rng)
        self._pending.extend(planned)
        self._recent.extend(planned)
        self.counters["tx.frame"] += 1
        self.counters["tx.bytes"] += len(frame)

    def advance(self, t_s: float) -> list[Reception]:
        """The receptions that ended by ``t_s``, fates decided, in order of ``end_s``."""
        due = sorted((r for r in self._pending if r.end_s <= t_s), key=lambda r: (r.end_s, r.receiver_id))
        if not due:
            return []
        self._pending = [r for r in self._pending if r.end_s > t_s]
        out = []
        for r in due:
            others = [o for o in self._recent if o.receiver_id == r.receiver_id]
            own = [t for t in self._transmissions if t.source_id == r.receiver_id]
            decided = replace(r, loss=final_loss(r, others, own, self.config))
            outcome = "delivered" if decided.loss is None else f"lost.{decided.loss.value}"
            if decided.loss is None:
                self.counters["delivered"] += 1
                self.counters["delivered.bytes"] += len(r.transmission.frame)
            else:
                self.counters[outcome] += 1
            for window, counts in zip(self.config.loss_windows, self.window_counters, strict=True):
                if window.active(r.transmission.start_s):
                    counts[outcome] += 1
                    counts["in_water"] += r.in_water
            out.append(decided)
        self._prune(t_s)
        return out

    def _prune(self, t_s: float) -> None:
        # Nothing that ended before the earliest undecided arrival can overlap anything still to decide.
        horizon = min([r.arrival_s for r in self._pending] + [t_s])
        self._recent = [r for r in self._recent if r.end_s > horizon]
        self._transmissions = [
            t for t in self._transmissions if t.start_s + self.config.air_time_s(len(t.frame)) > horizon
        ]


class MemoryAcousticChannel:
    """The channel between in-memory transports, for the lockstep simulator.

    Each tick: every modem ticks (transmitting into its transport), then
    :meth:`advance` moves the frames into the water and delivers what has
    arrived, then every modem polls.
    """

    def __init__(
        self, vehicle_ids: Sequence[int], truth_at: TruthAt, config: ChannelConfig, rng: np.random.Generator
    ) -> None:
        self.runner = ChannelRunner(vehicle_ids, truth_at, config, rng)
        self._transports = {vid: MemoryAcousticTransport(vid) for vid in self.runner.vehicle_ids}

    @property
    def counters(self) -> Counter[str]:
        return self.runner.counters

    def transport(self, vehicle_id: int) -> MemoryAcousticTransport:
        try:
            return self._transports[vehicle_id]
        except KeyError:
            raise InputError(f"acoustic channel: no vehicle {vehicle_id} (fleet {self.runner.vehicle_ids})") from None

    def advance(self, t_s: float) -> list[Reception]:
        sent = [(t0, vid, frame) for vid, tr in self._transports.items() for t0, frame in tr.take_sent()]
        for t0, vid, frame in sorted(sent):
            self.runner.transmit(vid, t0, frame)
        decided = self.runner.advance(t_s)
        for r in decided:
            if r.loss is None:
                # What a modem on a synchronised clock measures: arrival less the transmission's start.
                travel_time_s = r.arrival_s - r.transmission.start_s
                self._transports[r.receiver_id].deliver(r.transmission.frame, travel_time_s)
        return decided


class ZenohAcousticChannel:
    """The channel between the fleet's Zenoh keys, for the real-time fleet (one per fleet process).

    Subscribes ``rasauv/<fleet>/acoustic/tx/*`` and publishes each delivered
    frame on ``rx/<receiver>``, with its one-way travel time (arrival less
    start, what a modem on a synchronised clock measures) as the attachment.
    A frame's start time is ``clock()`` when it arrives (called on a Zenoh
    thread: the clock must be thread-safe, as ``time.monotonic`` is);
    :meth:`advance` (or :meth:`serve` on a thread of the caller's) decides and
    publishes.  A frame from a vehicle not in the fleet is counted
    ``drop.unknown_source``.
    """

    def __init__(
        self,
        session: zenoh.Session,
        fleet: str,
        vehicle_ids: Sequence[int],
        truth_at: TruthAt,
        config: ChannelConfig,
        rng: np.random.Generator,
        clock: Callable[[], float],
    ) -> None:
        self.runner = ChannelRunner(vehicle_ids, truth_at, config, rng)
        self.clock = clock
        self._inbox: queue.SimpleQueue[tuple[float, str, bytes]] = queue.SimpleQueue()
        self._publishers = {vid: session.declare_publisher(rx_key(fleet, vid)) for vid in self.runner.vehicle_ids}
        self._subscriber = session.declare_subscriber(tx_wildcard(fleet), self._on_sample)
        self._closed = False

    @property
    def counters(self) -> Counter[str]:
        return self.runner.counters

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self._inbox.put((self.clock(), str(sample.key_expr), sample.payload.to_bytes()))

    def advance(self, t_s: float | None = None) -> list[Reception]:
        now = self.clock() if t_s is None else t_s
        while True:
            try:
                t0, key, frame = self._inbox.get_nowait()
            except queue.Empty:
                break
            vid = vehicle_of_tx_key(key)
            if vid is None or vid not in self._publishers:
                self.runner.counters["drop.unknown_source"] += 1
                continue
            self.runner.transmit(vid, t0, frame)
        decided = self.runner.advance(now)
        for r in decided:
            if r.loss is None and not self._closed:
                travel_time_s = r.arrival_s - r.transmission.start_s
                self._publishers[r.receiver_id].put(r.transmission.frame, attachment=encode_travel_time(travel_time_s))
        return decided

    def serve(self, stop: threading.Event, period_s: float = 0.005) -> None:
        """Advance every ``period_s`` until ``stop`` is set (run it on a thread)."""
        while not stop.is_set():
            self.advance()
            stop.wait(period_s)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        # zenoh's stubs leave undeclare unannotated (it returns None).
        self._subscriber.undeclare()  # type: ignore[no-untyped-call]
        for p in self._publishers.values():
            p.undeclare()  # type: ignore[no-untyped-call]

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
