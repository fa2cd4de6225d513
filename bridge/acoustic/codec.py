"""The acoustic frame: DCCL-style bit packing of the link's messages, a CRC-16 and an optional HMAC tag.

A modem at rate 0 carries 32 bytes in 3.2 s, so nothing is byte-aligned but
the frame.  Each message type has a declarative schema (:data:`SCHEMAS`): a
tuple of :class:`Field` (name, minimum, maximum, resolution), each taking
``ceil(log2(count))`` bits where ``count`` is the number of representable
values, as in DCCL's bounded numeric fields.  A frame is::

    header   version (2) | source id (4) | sequence (12) | authenticated (1) | count - 1 (2)   = 21 bits
    messages count x [ type (2) | the schema's fields ]                        (1..4 messages)
    padding  zero bits to the byte boundary (fewer than 8)
    tag      4 bytes: HMAC-SHA256(fleet key, context | header..padding), truncated   (if authenticated)
    CRC      2 bytes: CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of everything before it

The CRC catches the channel's bit errors, the tag a vehicle without the
fleet key; with a key, a replay window on the 12-bit sequence (serial-number
arithmetic, RFC 1982) refuses frames heard before or too old.  The tag is
checked before the sequence is recorded, so a forged frame cannot push the
window forward.  Every refusal is an :class:`AcousticDecodeError` (a
:class:`~bridge.errors.DecodeError`) with its :class:`RejectCause`.
"""

from __future__ import annotations

import binascii
import functools
import hashlib
import hmac
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import ClassVar

from bridge.acoustic.messages import (
    AcousticMessage,
    FormationPattern,
    MessageType,
    ModeMessage,
    NavHealth,
    NavMessage,
    ObstacleMessage,
    SurfaceEvent,
    SurfaceMessage,
)
from bridge.errors import DecodeError, InputError
from bridge.records import MissionMode

__all__ = [
    "CRC_BYTES",
    "FRAME_VERSION",
    "HEADER_BITS",
    "MAX_MESSAGES_PER_FRAME",
    "SCHEMAS",
    "SEQUENCE_MODULO",
    "TAG_BYTES",
    "AcousticDecodeError",
    "AuthError",
    "CrcError",
    "Field",
    "Frame",
    "FrameCodec",
    "MalformedFrameError",
    "MessageSchema",
    "RejectCause",
    "ReplayError",
    "ReplayState",
    "advance_replay_window",
    "crc16_ccitt",
    "decode_frame",
    "encode_frame",
    "frame_size_bytes",
    "message_bits",
    "resolve_modulo_time",
    "schema_of",
]

FRAME_VERSION = 1
VERSION_BITS = 2
SOURCE_BITS = 4
SEQUENCE_BITS = 12
SEQUENCE_MODULO = 1 << SEQUENCE_BITS
COUNT_BITS = 2
MAX_MESSAGES_PER_FRAME = 1 << COUNT_BITS
TYPE_BITS = 2
HEADER_BITS = VERSION_BITS + SOURCE_BITS + SEQUENCE_BITS + 1 + COUNT_BITS
TAG_BYTES = 4
CRC_BYTES = 2
MIN_KEY_BYTES = 16
_TAG_CONTEXT = b"rasauv/acoustic/v1|"
"""Prefixed to what the tag covers, so a key shared with another protocol cannot forge these frames."""


# ------------------------------------------------------------------ errors


class RejectCause(StrEnum):
    CRC = "crc"
    AUTH = "auth"
    REPLAY = "replay"
    MALFORMED = "malformed"


class AcousticDecodeError(DecodeError):
    """A frame off the acoustic link refused; ``cause`` says why (the modem counts ``drop.<cause>``)."""

    cause: ClassVar[RejectCause]


class CrcError(AcousticDecodeError):
    cause = RejectCause.CRC


class AuthError(AcousticDecodeError):
    cause = RejectCause.AUTH


class ReplayError(AcousticDecodeError):
    cause = RejectCause.REPLAY


class MalformedFrameError(AcousticDecodeError):
    cause = RejectCause.MALFORMED


# ------------------------------------------------------------------ schema


def _as_int(value: float) -> int:
    return round(value)


def _heading(value_rad: float) -> float:
    # The circular field decodes to [-pi, pi); headings are (-pi, pi] everywhere else.
    return value_rad + 2.0 * math.pi if value_rad <= -math.pi else value_rad


@dataclass(frozen=True)
class Field:
    """One bounded numeric field, DCCL-style: ``count`` values from ``minimum`` in steps of ``resolution``.

    A linear field holds ``minimum + q * resolution`` for ``q`` in
    ``0 .. round((maximum - minimum) / resolution)``; a ``circular`` one (an
    angle, a time modulo a period) holds ``[minimum, maximum)`` and wraps, so
    it spends no code on ``maximum``, which is ``minimum``.  ``clock_modulo``
    marks a time sent modulo ``maximum - minimum`` and resolved on receipt
    (:func:`resolve_modulo_time`).  ``convert`` turns the decoded float into
    the record's type (an int, an enum); it raises ValueError on a code the
    type does not have.
    """

    name: str
    minimum: float
    maximum: float
    resolution: float
    circular: bool = False
    clock_modulo: bool = False
    convert: Callable[[float], object] = float

    def __post_init__(self) -> None:
        if not (self.resolution > 0.0 and self.maximum > self.minimum):
            raise InputError(f"field {self.name}: expected maximum > minimum and resolution > 0")

    @functools.cached_property
    def count(self) -> int:
        steps = round((self.maximum - self.minimum) / self.resolution)
        return steps if self.circular else steps + 1

    @functools.cached_property
    def bits(self) -> int:
        return max(0, math.ceil(math.log2(self.count)))

    def quantise(self, value: float) -> int:
        """The field's code for ``value``; InputError if it is not finite or out of the range."""
        v = float(value)
        if not math.isfinite(v):
            raise InputError(f"field {self.name}: expected a finite value, got {value!r}")
        q = round((v - self.minimum) / self.resolution)
        if self.circular:
            return q % self.count
        if not 0 <= q < self.count:
            raise InputError(f"field {self.name}: expected {self.minimum} .. {self.maximum}, got {value!r}")
        return q

    def value_of(self, code: int) -> float:
        if code >= self.count:
            raise MalformedFrameError(f"field {self.name}: code {code} beyond its {self.count} values")
        return self.minimum + code * self.resolution


@dataclass(frozen=True)
class MessageSchema:
    type: MessageType
    record: Callable[..., AcousticMessage]
    fields: tuple[Field, ...]

    @functools.cached_property
    def bits(self) -> int:
        """The message's size in a frame: its type tag and its fields."""
        return TYPE_BITS + sum(f.bits for f in self.fields)


NAV_TIME_PERIOD_S = 1024.0
POSITION_LIMIT_M = 10_000.0
"""Positions relative to the mission origin; a REMUS 100 formation works well inside +-10 km."""

SCHEMAS: dict[MessageType, MessageSchema] = {
    MessageType.NAV: MessageSchema(
        MessageType.NAV,
        NavMessage,
        (
            Field("t_s", 0.0, NAV_TIME_PERIOD_S, 0.1, circular=True, clock_modulo=True),
            Field("x_m", -POSITION_LIMIT_M, POSITION_LIMIT_M, 0.5),
            Field("y_m", -POSITION_LIMIT_M, POSITION_LIMIT_M, 0.5),
            Field("heading_rad", -math.pi, math.pi, 2.0 * math.pi / 512, circular=True, convert=_heading),
            Field("speed_mps", 0.0, 3.15, 0.05),
            Field("progress_m", 0.0, 20_000.0, 0.5),
            Field("mode_seq", 0, 255, 1, convert=_as_int),
            Field("health", 0, 15, 1, convert=lambda v: NavHealth(round(v))),
        ),
    ),
    MessageType.OBSTACLE: MessageSchema(
        MessageType.OBSTACLE,
        ObstacleMessage,
        (
            Field("centre_x_m", -POSITION_LIMIT_M, POSITION_LIMIT_M, 0.5),
            Field("centre_y_m", -POSITION_LIMIT_M, POSITION_LIMIT_M, 0.5),
            Field("radius_m", 0.0, 511.5, 0.5),
            Field("confidence", 0.0, 1.0, 1.0 / 15),
            Field("obstacle_id", 0, 63, 1, convert=_as_int),
        ),
    ),
    MessageType.MODE: MessageSchema(
        MessageType.MODE,
        ModeMessage,
        (
            Field("seq", 0, 255, 1, convert=_as_int),
            Field("mode", 0, 7, 1, convert=lambda v: MissionMode(round(v))),
            Field("pattern", 0, 3, 1, convert=lambda v: FormationPattern(round(v))),
            Field("spacing_m", 0.0, 127.5, 0.5),
            Field("subject_vehicle", 0, 15, 1, convert=_as_int),
        ),
    ),
    MessageType.SURFACE: MessageSchema(
        MessageType.SURFACE,
        SurfaceMessage,
        (
            Field("event", 0, 1, 1, convert=lambda v: SurfaceEvent(round(v))),
            Field("vehicle", 0, 15, 1, convert=_as_int),
            Field("duration_s", 0.0, 2550.0, 10.0),
        ),
    ),
}

_TYPE_OF: dict[type, MessageType] = {
    NavMessage: MessageType.NAV,
    ObstacleMessage: MessageType.OBSTACLE,
    ModeMessage: MessageType.MODE,
    SurfaceMessage: MessageType.SURFACE,
}


def schema_of(message: AcousticMessage) -> MessageSchema:
    return SCHEMAS[_TYPE_OF[type(message)]]


def message_bits(message: AcousticMessage | MessageType) -> int:
    """Bits a message of this type takes in a frame (its 2-bit tag included)."""
    schema = SCHEMAS[message] if isinstance(message, MessageType) else schema_of(message)
    return schema.bits


def frame_size_bytes(messages: Sequence[AcousticMessage | MessageType], authenticated: bool = False) -> int:
    """The frame's length on the wire: header, messages, padding, tag, CRC."""
    bits = HEADER_BITS + sum(message_bits(m) for m in messages)
    return (bits + 7) // 8 + (TAG_BYTES if authenticated else 0) + CRC_BYTES


def resolve_modulo_time(t_mod_s: float, period_s: float, rx_t_s: float, max_lead_s: float) -> float:
    """The time congruent to ``t_mod_s`` (mod ``period_s``) in ``(u - period_s, u]``, ``u = rx_t_s + max_lead_s``.

    A NAV's time is sent modulo its period; the receiver takes the latest
    such time not beyond its own clock plus ``max_lead_s`` (how far ahead the
    sender's clock may be), so any message younger than
    ``period_s - max_lead_s`` resolves to its true time.
    """
    upper = rx_t_s + max_lead_s
    return upper - ((upper - t_mod_s) % period_s)


def crc16_ccitt(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection (check value 0x29B1 for b"123456789")."""
    return binascii.crc_hqx(data, 0xFFFF)


# ------------------------------------------------------------------ bits


class _BitWriter:
    def __init__(self) -> None:
        self._acc = 0
        self._bits = 0

    def write(self, value: int, bits: int) -> None:
        self._acc = (self._acc << bits) | value
        self._bits += bits

    def to_bytes(self) -> bytes:
        pad = -self._bits % 8
        return (self._acc << pad).to_bytes((self._bits + pad) // 8, "big")


class _BitReader:
    def __init__(self, data: bytes) -> None:
        self._acc = int.from_bytes(data, "big")
        self._left = 8 * len(data)

    @property
    def left(self) -> int:
        return self._left

    def read(self, bits: int) -> int:
        if bits > self._left:
            raise MalformedFrameError(f"frame ends {bits - self._left} bits short of its messages")
        self._left -= bits
        return (self._acc >> self._left) & ((1 << bits) - 1)

    def rest(self) -> int:
        return self._acc & ((1 << self._left) - 1)


# ------------------------------------------------------------------ frames


@dataclass(frozen=True)
class Frame:
    """A decoded frame: who sent it, its sequence, its messages (NAV times resolved on the receiver's clock)."""

    source_id: int
    sequence: int
    messages: tuple[AcousticMessage, ...]
    authenticated: bool
    size_bytes: int


def _tag(key: bytes, body: bytes) -> bytes:
    return hmac.new(key, _TAG_CONTEXT + body, hashlib.sha256).digest()[:TAG_BYTES]


def _check_key(key: bytes | None) -> None:
    if key is not None and len(key) < MIN_KEY_BYTES:
        raise InputError(f"fleet key: expected at least {MIN_KEY_BYTES} bytes, got {len(key)}")


def encode_frame(source_id: int, sequence: int, messages: Sequence[AcousticMessage], key: bytes | None = None) -> bytes:
    """The frame carrying ``messages`` (1..4); InputError on a value out of its field's range."""
    if not 1 <= source_id < (1 << SOURCE_BITS):
        raise InputError(f"source id: expected 1..{(1 << SOURCE_BITS) - 1}, got {source_id}")
    if not 1 <= len(messages) <= MAX_MESSAGES_PER_FRAME:
        raise InputError(f"a frame carries 1..{MAX_MESSAGES_PER_FRAME} messages, got {len(messages)}")
    _check_key(key)
    w = _BitWriter()
    w.write(FRAME_VERSION, VERSION_BITS)
    w.write(source_id, SOURCE_BITS)
    w.write(sequence % SEQUENCE_MODULO, SEQUENCE_BITS)
    w.write(key is not None, 1)
    w.write(len(messages) - 1, COUNT_BITS)
    for message in messages:
        schema = schema_of(message)
        w.write(schema.type, TYPE_BITS)
        for f in schema.fields:
            w.write(f.quantise(getattr(message, f.name)), f.bits)
    body = w.to_bytes()
    if key is not None:
        body += _tag(key, body)
    return body + crc16_ccitt(body).to_bytes(CRC_BYTES, "big")


_MIN_FRAME_BYTES = frame_size_bytes([MessageType.SURFACE])


def decode_frame(
    data: bytes,
    rx_t_s: float,
    key: bytes | None = None,
    max_frame_bytes: int = 32,
    max_clock_lead_s: float = 16.0,
) -> Frame:
    """Decode one frame received at ``rx_t_s`` (the receiver's clock); AcousticDecodeError with its cause.

    With a ``key`` every frame must carry a valid tag; without one, a tagged
    frame is refused too (a vehicle missing the fleet key should show it in
    its counters, not hear half the fleet).  No replay check here: that is
    :class:`FrameCodec`'s state.
    """
    if not _MIN_FRAME_BYTES <= len(data) <= max_frame_bytes:
        raise MalformedFrameError(f"frame of {len(data)} bytes: expected {_MIN_FRAME_BYTES}..{max_frame_bytes}")
    if crc16_ccitt(data[:-CRC_BYTES]) != int.from_bytes(data[-CRC_BYTES:], "big"):
        raise CrcError("CRC-16 mismatch")
    r = _BitReader(data[:-CRC_BYTES])
    version = r.read(VERSION_BITS)
    if version != FRAME_VERSION:
        raise MalformedFrameError(f"frame version {version}: expected {FRAME_VERSION}")
    source_id = r.read(SOURCE_BITS)
    if source_id == 0:
        raise MalformedFrameError("source id 0: expected 1..15")
    sequence = r.read(SEQUENCE_BITS)
    authenticated = bool(r.read(1))
    count = r.read(COUNT_BITS) + 1
    if authenticated:
        if key is None:
            raise AuthError(f"authenticated frame from vehicle {source_id}, but this modem has no fleet key")
        if len(data) < HEADER_BITS // 8 + TAG_BYTES + CRC_BYTES + 1:
            raise MalformedFrameError("authenticated frame too short for its tag")
        body, tag = data[: -CRC_BYTES - TAG_BYTES], data[-CRC_BYTES - TAG_BYTES : -CRC_BYTES]
        if not hmac.compare_digest(tag, _tag(key, body)):
            raise AuthError(f"bad authentication tag on a frame from vehicle {source_id}")
        r = _BitReader(body)
        r.read(HEADER_BITS)
    elif key is not None:
        raise AuthError(f"unauthenticated frame from vehicle {source_id}: the fleet key requires a tag")
    messages = tuple(_read_message(r, rx_t_s, max_clock_lead_s) for _ in range(count))
    if r.left >= 8 or r.rest() != 0:
        raise MalformedFrameError(f"{r.left} bits after the last message: expected only zero padding")
    return Frame(source_id, sequence, messages, authenticated, len(data))


def _read_message(r: _BitReader, rx_t_s: float, max_clock_lead_s: float) -> AcousticMessage:
    schema = SCHEMAS[MessageType(r.read(TYPE_BITS))]
    values: dict[str, object] = {}
    for f in schema.fields:
        value = f.value_of(r.read(f.bits))
        if f.clock_modulo:
            value = resolve_modulo_time(value, f.maximum - f.minimum, rx_t_s, max_clock_lead_s)
        try:
            values[f.name] = f.convert(value)
        except ValueError:
            raise MalformedFrameError(f"{schema.type.name}.{f.name}: no such value {value}") from None
    return schema.record(**values)


# ------------------------------------------------------------------ replay window


@dataclass(frozen=True)
class ReplayState:
    """The newest sequence heard from one source, and which of the ``window`` before it were heard."""

    highest: int
    seen_mask: int
    """Bit i set: sequence ``highest - i`` was heard (bit 0 is ``highest`` itself)."""


def advance_replay_window(state: ReplayState | None, sequence: int, window: int) -> ReplayState | None:
    """The window after accepting ``sequence``, or None if it is a replay (heard before, or too old).

    Serial-number arithmetic modulo 4096: a sequence up to half the modulo
    ahead of the highest is newer; behind it by less than ``window`` it is
    accepted once; anything else is refused.
    """
    if state is None:
        return ReplayState(sequence, 1)
    ahead = (sequence - state.highest) % SEQUENCE_MODULO
    full = (1 << window) - 1
    if 0 < ahead < SEQUENCE_MODULO // 2:
        return ReplayState(sequence, ((state.seen_mask << ahead) | 1) & full)
    behind = (state.highest - sequence) % SEQUENCE_MODULO
    if behind >= window or state.seen_mask >> behind & 1:
        return None
    return ReplayState(state.highest, state.seen_mask | (1 << behind))


class FrameCodec:
    """The frame codec of one modem: its frame size, its fleet key, and the replay windows of its peers."""

    def __init__(
        self,
        frame_bytes: int = 32,
        key: bytes | None = None,
        replay_window: int = 32,
        max_clock_lead_s: float = 16.0,
    ) -> None:
        _check_key(key)
        if frame_bytes < _MIN_FRAME_BYTES:
            raise InputError(f"frame_bytes: expected at least {_MIN_FRAME_BYTES}, got {frame_bytes}")
        if not 1 <= replay_window < SEQUENCE_MODULO // 2:
            raise InputError(f"replay window: expected 1..{SEQUENCE_MODULO // 2 - 1} frames, got {replay_window}")
        self.frame_bytes = frame_bytes
        self.key = key
        self.replay_window = replay_window
        self.max_clock_lead_s = max_clock_lead_s
        self._replay: dict[int, ReplayState] = {}

    @property
    def authenticated(self) -> bool:
        return self.key is not None

    def fits(self, messages: Sequence[AcousticMessage | MessageType]) -> bool:
        return len(messages) <= MAX_MESSAGES_PER_FRAME and (
            frame_size_bytes(messages, self.authenticated) <= self.frame_bytes
        )

    def encode(self, source_id: int, sequence: int, messages: Sequence[AcousticMessage]) -> bytes:
        if not self.fits(messages):
            raise InputError(
                f"{len(messages)} messages take {frame_size_bytes(messages, self.authenticated)} bytes: "
                f"more than the {self.frame_bytes}-byte frame"
            )
        return encode_frame(source_id, sequence, messages, self.key)

    def decode(self, data: bytes, rx_t_s: float) -> Frame:
        frame = decode_frame(data, rx_t_s, self.key, self.frame_bytes, self.max_clock_lead_s)
        if self.key is not None:
            state = advance_replay_window(self._replay.get(frame.source_id), frame.sequence, self.replay_window)
            if state is None:
                raise ReplayError(f"sequence {frame.sequence} from vehicle {frame.source_id} already heard or too old")
            self._replay[frame.source_id] = state
        return frame

    def forget(self, source_id: int) -> None:
        """Drop a peer's replay window (a peer known to have restarted its sequence)."""
        self._replay.pop(source_id, None)
