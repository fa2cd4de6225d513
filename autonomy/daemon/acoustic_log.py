"""The acoustic modem's frames in the daemon's flight log: ``/acoustic/tx`` and ``/acoustic/rx``.

The daemon puts :class:`LoggedAcousticTransport` between its modem and the
Zenoh transport, so every frame the vehicle puts in the water and every
frame the water delivers to it is in its MCAP log (``rasauv log summary``
counts them; Foxglove shows them), decoded: the sender, the sequence, the
size and the messages (``{"type": "NAV", "x_m": ...}``).  A frame the codec
refuses is logged too, ``accepted`` false with the reason (``crc``,
``malformed`` ...), as the modem counts it.

It decodes with a codec of its own, so the modem's (and its replay window,
with authentication) is untouched; the frames it hands on are the bytes
that came, unchanged.  At 80 bps a vehicle sends a frame every TDMA cycle
and hears one from each neighbour: a few log messages a minute.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from enum import Enum
from typing import Any, Self

from autonomy.flightlog.topics import VehicleLog
from bridge.acoustic.codec import AcousticDecodeError, FrameCodec, schema_of
from bridge.acoustic.messages import AcousticMessage
from bridge.acoustic.transport import AcousticTransport, Arrival

__all__ = ["LoggedAcousticTransport", "message_record"]


def _plain(value: object) -> object:
    return value.value if isinstance(value, Enum) else value


def message_record(message: AcousticMessage) -> dict[str, Any]:
    """A decoded message as the flight log keeps it: its type's name, then its fields (enums as their values)."""
    fields = {f.name: _plain(getattr(message, f.name)) for f in dataclasses.fields(message)}
    return {"type": schema_of(message).type.name, **fields}


class LoggedAcousticTransport:
    """An :class:`~bridge.acoustic.transport.AcousticTransport` that logs what crosses it (see the module docstring).

    ``clock`` gives the log's time of a reception (the daemon's mission
    time); a transmission is logged at the time the modem sends it.
    """

    def __init__(
        self, inner: AcousticTransport, log: VehicleLog, vehicle_id: int, codec: FrameCodec, clock: Callable[[], float]
    ) -> None:
        self.inner = inner
        self._log = log
        self._id = vehicle_id
        self._codec = codec
        self._clock = clock

    def send(self, frame: bytes, t_s: float) -> None:
        self.inner.send(frame, t_s)
        self._record("tx", frame, t_s)

    def receive(self) -> list[Arrival]:
        arrivals = self.inner.receive()
        if arrivals:
            t_s = self._clock()
            for arrival in arrivals:
                self._record("rx", arrival.frame, t_s)
        return arrivals

    def _record(self, direction: str, data: bytes, t_s: float) -> None:
        try:
            frame = self._codec.decode(data, t_s)
        except AcousticDecodeError as exc:
            source = self._id if direction == "tx" else 0  # a refused frame's sender is not known
            self._log.log_acoustic(t_s, direction, source, len(data), accepted=False, reject_cause=exc.cause.value)
            return
        self._log.log_acoustic(
            t_s,
            direction,
            frame.source_id,
            len(data),
            [message_record(m) for m in frame.messages],
            sequence=frame.sequence,
        )

    def close(self) -> None:
        self.inner.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
