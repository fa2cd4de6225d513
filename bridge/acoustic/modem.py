"""A vehicle's acoustic modem: the send queue, TDMA, the frame codec, over a transport.

The vehicle loop calls, each tick and in this order, :meth:`AcousticModem.send`
for what it has to say (a NAV every tick is fine: only the freshest waits),
:meth:`~AcousticModem.tick` (which transmits when the vehicle's slot opens) and
:meth:`~AcousticModem.poll` (what was heard, stamped with the caller's clock).
``poll`` never raises: a frame the codec refuses is counted by cause and
dropped.

``counters`` (a ``collections.Counter``, as every wire's): ``tx.frame``,
``tx.bytes``, ``tx.<type>`` per message, ``rx.frame``, ``rx.bytes``,
``rx.<type>``; ``drop.crc``, ``drop.auth``, ``drop.replay``,
``drop.malformed`` (frames refused), ``drop.own`` (our own frame heard
back), ``drop.stale`` (a queued NAV or MODE superseded before it was sent),
``drop.queue_full``, ``drop.invalid`` (a message with a value outside its
field's range, refused at ``send``).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Self

from bridge.acoustic.codec import SEQUENCE_MODULO, AcousticDecodeError, FrameCodec, schema_of
from bridge.acoustic.mac import SendQueue, TdmaSchedule
from bridge.acoustic.messages import AcousticMessage
from bridge.acoustic.transport import AcousticTransport
from bridge.errors import InputError

__all__ = ["AcousticModem", "ReceivedMessage"]


@dataclass(frozen=True)
class ReceivedMessage:
    source_id: int
    rx_t_s: float
    """When this modem's ``poll`` took the frame, on the receiver's clock."""
    sequence: int
    message: AcousticMessage
    travel_time_s: float | None = None
    """The frame's one-way travel time, when the modem measured it (transport.Arrival)."""


class AcousticModem:
    def __init__(
        self,
        vehicle_id: int,
        transport: AcousticTransport,
        schedule: TdmaSchedule,
        codec: FrameCodec | None = None,
        max_pending: int = 16,
        first_sequence: int = 0,
    ) -> None:
        self.vehicle_id = vehicle_id
        self.transport = transport
        self.schedule = schedule
        self.codec = codec if codec is not None else FrameCodec()
        schedule.slot_index(vehicle_id)  # refuses a vehicle without a slot now, not at the first tick
        self.queue = SendQueue(max_pending)
        self.counters: Counter[str] = Counter()
        self._sequence = first_sequence % SEQUENCE_MODULO
        self._last_slot: int | None = None

    def send(self, message: AcousticMessage) -> bool:
        """Queue ``message`` for the next slot; False (counted ``drop.invalid``) if it cannot be encoded."""
        try:
            self.codec.encode(self.vehicle_id, 0, [message])
        except InputError:
            self.counters["drop.invalid"] += 1
            return False
        event = self.queue.push(message)
        if event is not None:
            self.counters[f"drop.{event.value}"] += 1
        return True

    def waiting(self, kind: type[AcousticMessage]) -> int:
        """How many messages of this type wait in the queue for a slot."""
        return sum(isinstance(m, kind) for m in self.queue.pending())

    def slot_open(self, t_s: float) -> bool:
        """Whether :meth:`tick` at ``t_s`` may transmit: inside this vehicle's slot, nothing sent in it yet.

        What a caller checks to hand over its freshest state just before the frame is built.
        """
        return self.schedule.may_start(self.vehicle_id, t_s) and self.schedule.slot_number(t_s) != self._last_slot

    def tick(self, t_s: float) -> bytes | None:
        """Transmit one frame if ``t_s`` is inside this vehicle's slot and nothing was sent in it; the frame."""
        if not self.schedule.may_start(self.vehicle_id, t_s):
            return None
        slot = self.schedule.slot_number(t_s)
        if slot == self._last_slot:
            return None
        messages = self.queue.take(self.codec.fits)
        if not messages:
            return None
        frame = self.codec.encode(self.vehicle_id, self._sequence, messages)
        self._sequence = (self._sequence + 1) % SEQUENCE_MODULO
        self._last_slot = slot
        self.transport.send(frame, t_s)
        self.counters["tx.frame"] += 1
        self.counters["tx.bytes"] += len(frame)
        for m in messages:
            self.counters[f"tx.{schema_of(m).type.name.lower()}"] += 1
        return frame

    def poll(self, t_s: float) -> list[ReceivedMessage]:
        """Every message of every valid frame delivered since the last call, stamped ``t_s``; never raises."""
        out: list[ReceivedMessage] = []
        for data, travel_time_s in self.transport.receive():
            try:
                frame = self.codec.decode(data, t_s)
            except AcousticDecodeError as exc:
                self.counters[f"drop.{exc.cause.value}"] += 1
                continue
            if frame.source_id == self.vehicle_id:
                self.counters["drop.own"] += 1
                continue
            self.counters["rx.frame"] += 1
            self.counters["rx.bytes"] += len(data)
            for m in frame.messages:
                self.counters[f"rx.{schema_of(m).type.name.lower()}"] += 1
                out.append(ReceivedMessage(frame.source_id, t_s, frame.sequence, m, travel_time_s))
        return out

    def close(self) -> None:
        self.transport.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
