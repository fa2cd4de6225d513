"""Malformed frames on a wire: garbage and corrupted copies of real frames, at a fixed rate, seeded.

Part of the emulation layer: what a noisy serial line, a flaky network or a
modem's false detections hand a receiver.  :class:`MalformedFrames` makes the
frames; :class:`NoisyTransport` puts them on a datagram wire (the board's
MAVLink link, either direction), and the simulator hands them to an acoustic
modem's transport the same way.  The receivers' decoders must count and drop
every one (``drop.<cause>`` in their counters), and nothing they pass up may
come from here.

Timing: over ``start_s <= t < end_s`` one frame is due every ``1 / rate_hz``
seconds from ``start_s``, handed out by :meth:`MalformedFrames.due` at the
first call at or after its time; so the count is exact (``rate_hz`` times the
window) and independent of how often the receiver polls.

Content, one draw of the seeded Generator per choice, so a run is reproducible:

- ``garbage``: 1..``max_bytes`` random bytes; with a ``magic`` prefix given
  (MAVLink's start byte), half of them begin with it, so that the parser gets
  past its first byte and into the header and CRC checks;
- ``bit_flip``: a copy of the last real frame seen with one to three bits flipped;
- ``truncated``: a copy of the last real frame cut short (at least one byte left).

A corrupted copy needs a real frame: until one was seen, garbage is made
instead.  Every frame is checked with ``accepted`` (the receiver's own
decoder, as a pure function) before it goes out, and re-corrupted if it would
pass: a random frame that passes a CRC-16 (one in 65536) would be the CRC's
residual error rate, another test than the decoder's handling of the frames
it must refuse.  So the guarantee is exact: nothing injected is valid.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable

import numpy as np

from bridge.acoustic.codec import AcousticDecodeError, decode_frame
from bridge.errors import InputError
from bridge.mavlink.dialect import mavlink, new_codec
from bridge.transport import DatagramTransport

__all__ = [
    "MAVLINK_MAGIC",
    "MAX_RATE_HZ",
    "MalformedFrames",
    "NoisyTransport",
    "acoustic_accepts",
    "mavlink_accepts",
]

MAVLINK_MAGIC = bytes([mavlink.PROTOCOL_MARKER_V2])
"""The first byte of a MAVLink 2 packet: garbage that starts with it reaches the header and CRC checks."""

MAX_RATE_HZ = 1000.0
"""A bound on the rate, so that a typo cannot make a run that never ends."""
_MAX_TRIES = 16

Accepts = Callable[[bytes, float], bool]
"""(frame, t_s) -> whether the receiver's decoder would accept it."""


def mavlink_accepts(data: bytes, t_s: float = 0.0) -> bool:
    """Whether ``data`` parses as any MAVLink packet at all (from whichever system: stricter than a wire)."""
    codec = new_codec(255, 0)
    try:
        messages = codec.parse_buffer(data) or []
    except Exception:  # pymavlink is third-party code: a parser error is a refusal
        return False
    return any(str(m.get_type()) != "BAD_DATA" for m in messages)


def acoustic_accepts(max_frame_bytes: int, key: bytes | None = None) -> Accepts:
    """The acoustic frame decoder as a predicate: whether a modem with this frame size and key takes a frame."""

    def accepts(data: bytes, t_s: float) -> bool:
        try:
            decode_frame(data, t_s, key, max_frame_bytes)
        except AcousticDecodeError:
            return False
        return True

    return accepts


class MalformedFrames:
    """Malformed frames due over a window at a fixed rate (see the module docstring).

    ``counters``: ``injected`` and one count per kind (``garbage``,
    ``bit_flip``, ``truncated``); ``templates`` the real frames seen.
    """

    def __init__(
        self,
        start_s: float,
        end_s: float,
        rate_hz: float,
        rng: np.random.Generator,
        accepted: Accepts,
        max_bytes: int,
        magic: bytes = b"",
    ) -> None:
        if not (math.isfinite(start_s) and end_s > start_s):
            raise InputError(f"malformed frames: expected start_s < end_s, got {start_s}, {end_s}")
        if not 0.0 < rate_hz <= MAX_RATE_HZ:
            raise InputError(f"malformed frames: rate_hz must be in (0, {MAX_RATE_HZ:g}], got {rate_hz}")
        if max_bytes < 1 + len(magic):
            raise InputError(f"malformed frames: max_bytes must be at least {1 + len(magic)}, got {max_bytes}")
        self.start_s = start_s
        self.end_s = end_s
        self.rate_hz = rate_hz
        self._rng = rng
        self._accepted = accepted
        self._max_bytes = max_bytes
        self._magic = magic
        self._template: bytes | None = None
        self._next = 0  # index of the next frame due: it is due at start_s + next / rate_hz
        self.counters: Counter[str] = Counter()

    def observe(self, frame: bytes) -> None:
        """A real frame on the wire: the template of the next corrupted copy."""
        if frame:
            self._template = bytes(frame)
            self.counters["templates"] += 1

    def due(self, t_s: float) -> list[bytes]:
        """The frames due by ``t_s`` that were not handed out yet, oldest first."""
        out: list[bytes] = []
        while True:
            at = self.start_s + self._next / self.rate_hz
            if at > t_s or at >= self.end_s:
                return out
            self._next += 1
            out.append(self._make(at))

    def _make(self, t_s: float) -> bytes:
        kinds = ("garbage", "bit_flip", "truncated") if self._template is not None else ("garbage",)
        kind = kinds[int(self._rng.integers(len(kinds)))]
        for _ in range(_MAX_TRIES):
            frame = self._corrupt(kind)
            if not self._accepted(frame, t_s):
                break
        else:  # never in practice: a single byte is not a frame of any of our wires
            kind, frame = "garbage", self._magic[:1] or b"\x00"
        self.counters["injected"] += 1
        self.counters[kind] += 1
        return frame

    def _corrupt(self, kind: str) -> bytes:
        rng = self._rng
        if kind == "garbage" or self._template is None:
            n = int(rng.integers(1, self._max_bytes + 1))
            body = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
            if self._magic and rng.random() < 0.5:
                body = (self._magic + body)[: max(n, len(self._magic) + 1)]
            return body
        template = self._template
        if kind == "truncated" and len(template) > 1:
            return template[: int(rng.integers(1, len(template)))]
        data = bytearray(template)
        for bit in rng.choice(8 * len(data), size=min(int(rng.integers(1, 4)), 8 * len(data)), replace=False):
            data[int(bit) // 8] ^= 1 << (int(bit) % 8)
        return bytes(data)


class NoisyTransport:
    """A datagram transport whose receiver also gets the malformed frames due (a :class:`DatagramTransport`).

    What arrives is the real datagrams, in order, then the malformed ones due
    by ``clock()``; each real datagram is also the template of the next
    corrupted copy.  Sending goes to the inner transport untouched.
    """

    def __init__(self, inner: DatagramTransport, noise: MalformedFrames, clock: Callable[[], float]) -> None:
        self.inner = inner
        self.noise = noise
        self._clock = clock

    def send(self, data: bytes) -> None:
        self.inner.send(data)

    def receive(self) -> list[bytes]:
        real = self.inner.receive()
        for datagram in real:
            self.noise.observe(datagram)
        return real + self.noise.due(self._clock())

    def close(self) -> None:
        self.inner.close()
