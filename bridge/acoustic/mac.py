"""Medium access on the acoustic link: TDMA slots and the modem's send queue.

One frame in the water at a time, or frames collide at the receivers.  Time
is cut into slots, one per vehicle, the cycle repeating::

    slot_s  = frame air time + longest propagation + guard
            = frame_bytes * 8 / bitrate_bps + max_range_m / 1500 + guard_s
    cycle_s = n_vehicles * slot_s

A vehicle starts a frame only in its own slot and no later than ``guard_s``
after the slot opens, so the frame has reached every vehicle in range before
the next slot: the guard absorbs the tick period of the modem's loop and the
vehicles' clock disagreement.  At rate 0 (80 bps, 32-byte frames, 1500 m)
with a 0.5 s guard a slot is 4.7 s.

The send queue holds what waits for the slot, by priority: MODE, then
SURFACE, then NAV, then OBSTACLE; a newer NAV replaces an unsent older one
(a stale position is worth nothing), and so does a newer MODE (vehicles
follow the latest sequence only).  Several messages share a frame when they
fit, highest priority first.

NAV goes before OBSTACLE because a burst of obstacles comes exactly when
the fleet meets them, and that is when the neighbours' positions matter
most: with obstacles first, four of them fill a 32-byte frame, and vehicles
reshaping for a passage went 50 to 80 s unheard and were dead-reckoned into
each other.  NAV and two obstacles fit a frame, so the obstacles still go.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import StrEnum

from bridge.acoustic.messages import AcousticMessage, ModeMessage, NavMessage, ObstacleMessage, SurfaceMessage
from bridge.errors import InputError

__all__ = [
    "DEFAULT_GUARD_S",
    "SOUND_SPEED_MPS",
    "QueueEvent",
    "SendQueue",
    "TdmaSchedule",
    "air_time_s",
    "cycle_length_s",
    "may_start",
    "propagation_s",
    "slot_length_s",
    "slot_number",
]

SOUND_SPEED_MPS = 1500.0
DEFAULT_GUARD_S = 0.5


def air_time_s(n_bytes: int, bitrate_bps: float) -> float:
    """How long ``n_bytes`` take to leave the transducer: ``8 n / bitrate``."""
    return 8.0 * n_bytes / bitrate_bps


def propagation_s(range_m: float, sound_speed_mps: float = SOUND_SPEED_MPS) -> float:
    return range_m / sound_speed_mps


def slot_length_s(frame_bytes: int, bitrate_bps: float, max_range_m: float, guard_s: float = DEFAULT_GUARD_S) -> float:
    return air_time_s(frame_bytes, bitrate_bps) + propagation_s(max_range_m) + guard_s


def cycle_length_s(n_slots: int, slot_s: float) -> float:
    return n_slots * slot_s


def slot_number(t_s: float, slot_s: float, epoch_s: float = 0.0) -> int:
    """The index of the slot containing ``t_s``, counted from ``epoch_s`` (slot 0 starts there)."""
    return math.floor((t_s - epoch_s) / slot_s)


def may_start(t_s: float, slot_index: int, n_slots: int, slot_s: float, guard_s: float, epoch_s: float = 0.0) -> bool:
    """Whether a frame started at ``t_s`` by the owner of ``slot_index`` ends inside that slot everywhere."""
    n = slot_number(t_s, slot_s, epoch_s)
    if n % n_slots != slot_index:
        return False
    return t_s - (epoch_s + n * slot_s) <= guard_s


@dataclass(frozen=True)
class TdmaSchedule:
    """The fleet's slots: ``vehicle_ids`` in slot order, all sharing ``epoch_s`` on their clocks."""

    vehicle_ids: tuple[int, ...]
    slot_s: float
    guard_s: float = DEFAULT_GUARD_S
    epoch_s: float = 0.0

    def __post_init__(self) -> None:
        if not self.vehicle_ids or len(set(self.vehicle_ids)) != len(self.vehicle_ids):
            raise InputError(f"TDMA: expected distinct vehicle ids, got {self.vehicle_ids}")
        if not (math.isfinite(self.slot_s) and 0.0 <= self.guard_s < self.slot_s):
            raise InputError(f"TDMA: expected 0 <= guard_s < slot_s, got guard {self.guard_s} s, slot {self.slot_s} s")

    @classmethod
    def for_fleet(
        cls,
        vehicle_ids: Sequence[int],
        bitrate_bps: float = 80.0,
        frame_bytes: int = 32,
        max_range_m: float = 1500.0,
        guard_s: float = DEFAULT_GUARD_S,
        epoch_s: float = 0.0,
    ) -> TdmaSchedule:
        """One slot per vehicle in id order, sized for the link (the scenario's ``[comms]``)."""
        slot_s = slot_length_s(frame_bytes, bitrate_bps, max_range_m, guard_s)
        return cls(tuple(sorted(vehicle_ids)), slot_s, guard_s, epoch_s)

    @property
    def cycle_s(self) -> float:
        return cycle_length_s(len(self.vehicle_ids), self.slot_s)

    def slot_index(self, vehicle_id: int) -> int:
        try:
            return self.vehicle_ids.index(vehicle_id)
        except ValueError:
            raise InputError(f"TDMA: vehicle {vehicle_id} has no slot (fleet {self.vehicle_ids})") from None

    def slot_number(self, t_s: float) -> int:
        return slot_number(t_s, self.slot_s, self.epoch_s)

    def owner_at(self, t_s: float) -> int:
        return self.vehicle_ids[self.slot_number(t_s) % len(self.vehicle_ids)]

    def may_start(self, vehicle_id: int, t_s: float) -> bool:
        index = self.slot_index(vehicle_id)
        return may_start(t_s, index, len(self.vehicle_ids), self.slot_s, self.guard_s, self.epoch_s)

    def next_slot_start_s(self, vehicle_id: int, t_s: float) -> float:
        """When ``vehicle_id``'s next slot opens at or after ``t_s``."""
        n = len(self.vehicle_ids)
        k = math.ceil((t_s - self.epoch_s) / self.slot_s)
        k += (self.slot_index(vehicle_id) - k) % n
        return self.epoch_s + k * self.slot_s


class QueueEvent(StrEnum):
    """What a push did to something already queued (the modem counts it as ``drop.<event>``)."""

    REPLACED = "stale"
    FULL = "queue_full"


_PRIORITY: dict[type, int] = {ModeMessage: 0, SurfaceMessage: 1, NavMessage: 2, ObstacleMessage: 3}
_FRESHEST_ONLY = (NavMessage, ModeMessage)


class SendQueue:
    """What waits for the vehicle's slot, taken by priority and freshness (see the module's docstring)."""

    def __init__(self, max_pending: int = 16) -> None:
        if max_pending < 2:
            raise InputError(f"send queue: expected max_pending >= 2, got {max_pending}")
        self.max_pending = max_pending
        self._items: list[tuple[int, int, AcousticMessage]] = []
        self._order = 0

    def __len__(self) -> int:
        return len(self._items)

    def pending(self) -> list[AcousticMessage]:
        """The queued messages in the order they would be sent."""
        return [m for _, _, m in sorted(self._items, key=lambda item: (item[0], item[1]))]

    def push(self, message: AcousticMessage) -> QueueEvent | None:
        """Queue ``message``; says whether an older message was replaced or dropped to make room."""
        event: QueueEvent | None = None
        if isinstance(message, _FRESHEST_ONLY):
            before = len(self._items)
            self._items = [item for item in self._items if type(item[2]) is not type(message)]
            if len(self._items) < before:
                event = QueueEvent.REPLACED
        if len(self._items) >= self.max_pending:
            # Room goes to what matters most: drop the oldest of the lowest priority.
            victim = max(self._items, key=lambda item: (item[0], -item[1]))
            self._items.remove(victim)
            event = QueueEvent.FULL
        self._items.append((_PRIORITY[type(message)], self._order, message))
        self._order += 1
        return event

    def take(self, fits: Callable[[Sequence[AcousticMessage]], bool]) -> list[AcousticMessage]:
        """Remove and return the messages for one frame: by priority, each one that still ``fits``."""
        chosen: list[AcousticMessage] = []
        kept: list[tuple[int, int, AcousticMessage]] = []
        for item in sorted(self._items, key=lambda item: (item[0], item[1])):
            if fits([*chosen, item[2]]):
                chosen.append(item[2])
            else:
                kept.append(item)
        self._items = kept
        return chosen
