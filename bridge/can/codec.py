"""The CAN codec: records to (arbitration id, 8 data bytes) and back, through the project's DBC.

Everything here is pure or holds only sequence state; no bus is touched (that
is :mod:`bridge.can.link`).  The layers, bottom up:

* :class:`CanCodec` loads the DBC with cantools and encodes or decodes one
  frame's *signals*: physical values in the DBC's units (deg, rpm, m/s), each
  frame sealed with its rolling counter and CRC-8.  Decoding checks, in this
  order: known standard id, length (8 bytes), CRC, every signal inside the
  DBC's physical range.
* :class:`SequenceCheck` / :class:`TxSequence`: the 4-bit rolling counters.
* :class:`SensorEncoder` / :class:`InputEncoder` turn records (SI units) into
  frames; :class:`SensorDecoder` / :class:`InputDecoder` turn frames back into
  records, adding what needs state: the counters, the vehicle's actuator
  limits, and the two messages that travel as a pair (ThrusterCommand with
  RudderCommand, GpsFix with GpsQuality).

Every rejection is a :class:`CanDecodeError` (a :class:`bridge.errors.DecodeError`)
whose ``cause`` names the ``drop.<cause>`` counter the link increments.  The
wire carries no timestamps: the receiver stamps what it decodes with its own
clock (``t_s`` passed in), as every wire does (:mod:`bridge.board`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Generic, TypeVar

import cantools.database
from cantools.database.can import Database, Message
from cantools.database.errors import DecodeError as CantoolsDecodeError
from cantools.database.errors import Error as CantoolsError

from bridge.angles import wrap_pi
from bridge.errors import ConfigError, DecodeError, InputError
from bridge.records import (
    ActuatorCommand,
    ActuatorFault,
    ActuatorFrame,
    ActuatorLimits,
    AhrsFrame,
    AutonomyHeartbeat,
    BoardInput,
    ContactFrame,
    DepthRequest,
    DepthState,
    DepthStateFrame,
    DvlFrame,
    GpsFrame,
    MissionMode,
    RangeFrame,
    SensorFrame,
)
from bridge.shipped import shipped_file

__all__ = [
    "COUNTER_MODULO",
    "DEFAULT_DBC",
    "MAX_COUNTER_JUMP",
    "CanCodec",
    "CanDecodeError",
    "CanFrame",
    "DecodedFrame",
    "DropCause",
    "InputDecoder",
    "InputEncoder",
    "Received",
    "SensorDecoder",
    "SensorEncoder",
    "SequenceCheck",
    "TxSequence",
    "crc8",
    "frame_crc",
]

DEFAULT_DBC = shipped_file("config", "can", "rasauv.dbc")
"""The project's DBC: the checkout's ``config/can/rasauv.dbc``, or the installed copy."""

COUNTER_MODULO = 16
"""The rolling counter is 4 bits."""
MAX_COUNTER_JUMP = 8
"""A counter step of 2..8 is a gap (1..7 frames lost, accepted); 9..15 is a step back (rejected)."""

_FRAME_LENGTH = 8
_MAX_STANDARD_ID = 0x7FF
_COUNTER = "Counter"
_CRC = "Crc"
_SEAL = frozenset({_COUNTER, _CRC})

# The messages and signals the code relies on; a DBC given in config must have them all.
_REQUIRED: dict[str, tuple[str, ...]] = {
    "ThrusterCommand": ("RpmCmd", _COUNTER, _CRC),
    "RudderCommand": ("RudderCmd", _COUNTER, _CRC),
    "DepthRequest": ("Request", _COUNTER, _CRC),
    "AutonomyHeartbeat": ("Mode", "Armed", _COUNTER, _CRC),
    "ActuatorStatus": ("RpmActual", "RudderActual", "Faults", _COUNTER, _CRC),
    "Ahrs": ("Heading", "YawRate", _COUNTER, _CRC),
    "Dvl": ("UGround", "VGround", "Valid", _COUNTER, _CRC),
    "GpsFix": ("Latitude", "Longitude"),
    "GpsQuality": ("HorizontalStd", "FixCrc", _COUNTER, _CRC),
    "RangePing": ("BearingRel", "Range", "MaxRange", "NoReturn", _COUNTER, _CRC),
    "DepthState": ("State", _COUNTER, _CRC),
    "Contact": ("Other", "Penetration", _COUNTER, _CRC),
}
_AUTONOMY_TO_BOARD = frozenset({"ThrusterCommand", "RudderCommand", "DepthRequest", "AutonomyHeartbeat"})
_BOARD_TO_AUTONOMY = frozenset(_REQUIRED) - _AUTONOMY_TO_BOARD

# Wire order of DepthState (the DBC's VAL_ table); never reorder.
_DEPTH_STATES: tuple[DepthState, ...] = (
    DepthState.SUBMERGED,
    DepthState.SURFACING,
    DepthState.SURFACED,
    DepthState.DIVING,
)
_REQUEST_DIVE = 1
_REQUEST_SURFACE = 2
_ALL_FAULTS = int(ActuatorFault.THRUSTER | ActuatorFault.RUDDER | ActuatorFault.COMMAND_TIMEOUT)


class DropCause(StrEnum):
    """Why a received frame was rejected: the link counts it as ``drop.<value>``."""

    UNKNOWN_ID = "unknown_id"
    """An id the DBC does not define, or an extended (29-bit) id."""
    FRAME_TYPE = "frame_type"
    """A remote, error or CAN FD frame (the bus is classic CAN data frames only)."""
    DIRECTION = "direction"
    """A known message this side does not consume (the other side's traffic)."""
    LENGTH = "length"
    CHECKSUM = "checksum"
    OUT_OF_RANGE = "out_of_range"
    """A signal outside the DBC's physical range or the vehicle's limits, or no such enum value."""
    STALE = "stale"
    """The same rolling counter as the last accepted frame of that id: a repeat."""
    COUNTER = "counter"
    """The counter stepped back (or jumped more than :data:`MAX_COUNTER_JUMP`): out of sequence."""
    UNPAIRED = "unpaired"
    """A GpsQuality with no GpsFix before it to complete."""
    INVALID = "invalid"
    """The sender marks the measurement invalid (a DVL without bottom lock)."""


class CanDecodeError(DecodeError):
    """A CAN frame that is not a valid message; ``cause`` names the counter, ``message`` the DBC message if known."""

    def __init__(self, cause: DropCause, detail: str, message: str | None = None) -> None:
        super().__init__(f"{message or 'CAN frame'}: {detail}")
        self.cause = cause
        self.message = message


@dataclass(frozen=True)
class CanFrame:
    """One classic CAN data frame with a standard id, and the DBC message it carries."""

    arbitration_id: int
    data: bytes
    message: str


@dataclass(frozen=True)
class DecodedFrame:
    """A frame's signals in the DBC's physical units; ``counter`` is None for a message without one."""

    message: str
    values: Mapping[str, float]
    counter: int | None


T = TypeVar("T", covariant=True)


@dataclass(frozen=True)
class Received(Generic[T]):
    """What one accepted frame yields: zero or more records and extra counter names.

    ``records`` is empty for the first half of a pair (held until the second
    arrives).  ``notes`` are counter names to increment besides
    ``rx.<message>``: ``gap.<message>`` (frames lost before this one) and
    ``unpaired.<message>`` (an earlier accepted half discarded without its partner).
    """

    message: str
    records: tuple[T, ...] = ()
    notes: tuple[str, ...] = ()


# ---------------------------------------------------------------- CRC-8


def _wrap(angle_rad: float) -> float:
    """A scalar through the project's one wrap_pi, to (-pi, pi]."""
    return float(wrap_pi(angle_rad))


def _crc8_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8_TABLE = _crc8_table()


def crc8(data: bytes) -> int:
    """CRC-8 SAE J1850 (poly 0x1D, init 0xFF, xor-out 0xFF; ``crc8(b"123456789") == 0x4B``)."""
    crc = 0xFF
    for byte in data:
        crc = _CRC8_TABLE[crc ^ byte]
    return crc ^ 0xFF


def frame_crc(frame_id: int, payload: bytes) -> int:
    """The CRC of a frame: over the 11-bit id (2 bytes, little-endian) then ``payload``.

    Covering the id (AUTOSAR E2E's "data id") means a payload that is valid
    for one message is rejected when it arrives under another id.
    """
    return crc8(frame_id.to_bytes(2, "little") + payload)


# ---------------------------------------------------------------- limits


# ---------------------------------------------------------------- the DBC


@functools.lru_cache(maxsize=8)
def _load_database(path: str) -> Database:
    # Cached: a DBC is parsed once per process however many wires are built from it.
    try:
        db = cantools.database.load_file(path, strict=True)
    except FileNotFoundError:
        raise ConfigError(f"{path}: CAN database (DBC) not found") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the CAN database: {exc.strerror}") from None
    except (CantoolsError, ValueError) as exc:
        raise ConfigError(f"{path}: not a valid DBC: {exc}") from None
    if not isinstance(db, Database):
        raise ConfigError(f"{path}: expected a CAN database (DBC), got a diagnostics database")
    return db


class CanCodec:
    """The DBC's messages: signals (physical units) to sealed frames and back.

    Stateless apart from the loaded database; build one with :meth:`load`.
    """

    def __init__(self, database: Database, source: str) -> None:
        self.source = source
        self._by_name: dict[str, Message] = {}
        self._by_id: dict[int, Message] = {}
        for name, signals in _REQUIRED.items():
            try:
                msg = database.get_message_by_name(name)
            except KeyError:
                raise ConfigError(f"{source}: the DBC has no message {name}") from None
            self._check_message(msg, signals)
            self._by_name[name] = msg
            self._by_id[msg.frame_id] = msg
        # Messages the DBC adds beyond ours are known ids, but no side consumes them.
        for msg in database.messages:
            if msg.name not in self._by_name and not msg.is_extended_frame:
                self._by_id.setdefault(msg.frame_id, msg)

    def _check_message(self, msg: Message, signals: tuple[str, ...]) -> None:
        where = f"{self.source}: message {msg.name}"
        if msg.is_extended_frame or msg.frame_id > _MAX_STANDARD_ID or msg.length != _FRAME_LENGTH:
            raise ConfigError(f"{where}: expected a standard 11-bit id and 8 bytes")
        have = {s.name: s for s in msg.signals}
        for name in signals:
            if name not in have:
                raise ConfigError(f"{where}: no signal {name}")
        # The seal is fixed: the CRC covers bytes 0..6 and sits in byte 7.
        layout = {_COUNTER: (48, 4), _CRC: (56, 8)}
        for name, (start, length) in layout.items():
            sig = have.get(name)
            if sig is not None and (sig.start, sig.length, sig.byte_order, sig.is_signed) != (
                start,
                length,
                "little_endian",
                False,
            ):
                raise ConfigError(f"{where}: signal {name} must be bits {start}..{start + length - 1}, unsigned Intel")
        for sig in msg.signals:
            if sig.name not in _SEAL and (sig.minimum is None or sig.maximum is None):
                raise ConfigError(f"{where}: signal {sig.name} needs a physical [min|max]")

    @classmethod
    def load(cls, path: Path | str | None = None) -> CanCodec:
        """The codec of the DBC at ``path`` (None: the project's :data:`DEFAULT_DBC`); ConfigError if unusable."""
        source = str(Path(path) if path is not None else DEFAULT_DBC)
        return cls(_load_database(source), source)

    @property
    def message_names(self) -> tuple[str, ...]:
        return tuple(self._by_name)

    def message(self, name: str) -> Message:
        """The cantools message ``name`` (KeyError if the codec does not use it)."""
        return self._by_name[name]

    def frame_id(self, name: str) -> int:
        return self._by_name[name].frame_id

    def step(self, message: str, signal: str) -> float:
        """The quantisation step (DBC factor) of a signal, in its physical unit."""
        return float(self._by_name[message].get_signal_by_name(signal).scale)

    def wire_range(self, message: str, signal: str) -> tuple[float, float]:
        """A signal's physical [min, max] from the DBC."""
        sig = self._by_name[message].get_signal_by_name(signal)
        assert sig.minimum is not None and sig.maximum is not None  # checked at load
        return float(sig.minimum), float(sig.maximum)

    def wire_limits(self) -> ActuatorLimits:
        """The widest actuator limits the wire can carry (the DBC's command ranges)."""
        rpm_lo, rpm_hi = self.wire_range("ThrusterCommand", "RpmCmd")
        rudder_lo, rudder_hi = self.wire_range("RudderCommand", "RudderCmd")
        return ActuatorLimits(rpm_lo, rpm_hi, math.radians(min(-rudder_lo, rudder_hi)))

    def encode(self, message: str, values: Mapping[str, float], counter: int | None = None) -> CanFrame:
        """Seal the physical ``values`` of ``message`` into a frame; InputError if one is not encodable.

        A value within half a quantisation step outside the DBC range (float
        round-off such as ``degrees(radians(13.6))``) is clamped to it; any
        other value outside it, or a non-finite one, is an error.
        """
        msg = self._by_name[message]
        signals: dict[str, float] = {}
        for sig in msg.signals:
            if sig.name in _SEAL:
                continue
            try:
                value = float(values[sig.name])
            except KeyError:
                raise InputError(f"{message}: no value for signal {sig.name}") from None
            assert sig.minimum is not None and sig.maximum is not None
            lo, hi, tol = float(sig.minimum), float(sig.maximum), 0.5 * abs(float(sig.scale))
            if not (math.isfinite(value) and lo - tol <= value <= hi + tol):
                raise InputError(f"{message}.{sig.name}: {value} {sig.unit or ''} outside [{lo}, {hi}]")
            signals[sig.name] = min(max(value, lo), hi)
        has_seal = _COUNTER in (s.name for s in msg.signals)
        if has_seal:
            if counter is None or not 0 <= counter < COUNTER_MODULO:
                raise InputError(f"{message}: a rolling counter in 0..{COUNTER_MODULO - 1} is required, got {counter}")
            signals[_COUNTER] = counter
            signals[_CRC] = 0
        data = bytearray(msg.encode(signals, scaling=True, padding=False, strict=True))
        if has_seal:
            data[7] = frame_crc(msg.frame_id, bytes(data[:7]))
        return CanFrame(msg.frame_id, bytes(data), message)

    def decode(self, frame_id: int, data: bytes) -> DecodedFrame:
        """The signals of one frame; CanDecodeError for an unknown id, bad length, CRC or range."""
        msg = self._by_id.get(frame_id)
        if msg is None:
            raise CanDecodeError(DropCause.UNKNOWN_ID, f"id 0x{frame_id:03X} is not in {Path(self.source).name}")
        name = msg.name
        if len(data) != msg.length:
            raise CanDecodeError(DropCause.LENGTH, f"{len(data)} bytes, expected {msg.length}", name)
        signal_names = {s.name for s in msg.signals}
        if _CRC in signal_names and data[7] != frame_crc(frame_id, bytes(data[:7])):
            raise CanDecodeError(DropCause.CHECKSUM, f"CRC 0x{data[7]:02X} does not match the frame", name)
        try:
            decoded = msg.decode(bytes(data), decode_choices=False, scaling=True)
        except (CantoolsDecodeError, ValueError) as exc:
            raise CanDecodeError(DropCause.LENGTH, f"cannot be decoded: {exc}", name) from None
        if not isinstance(decoded, dict):
            raise CanDecodeError(DropCause.UNKNOWN_ID, "is a container message", name)
        values: dict[str, float] = {}
        for sig in msg.signals:
            raw = decoded.get(sig.name)
            if not isinstance(raw, int | float):
                raise CanDecodeError(DropCause.LENGTH, f"signal {sig.name} missing", name)
            value = float(raw)
            if sig.minimum is not None and sig.maximum is not None:
                # raw * factor is not exact in binary (1360 * 0.01 = 13.600000000000001)
                tol = 1e-6 * abs(float(sig.scale))
                if not float(sig.minimum) - tol <= value <= float(sig.maximum) + tol:
                    raise CanDecodeError(
                        DropCause.OUT_OF_RANGE,
                        f"{sig.name} = {value:g} {sig.unit or ''} outside [{sig.minimum}, {sig.maximum}]",
                        name,
                    )
            values[sig.name] = value
        counter = values.pop(_COUNTER, None)
        values.pop(_CRC, None)
        return DecodedFrame(name, values, None if counter is None else int(counter))

    def is_for_board(self, message: str) -> bool:
        return message in _AUTONOMY_TO_BOARD

    def is_for_autonomy(self, message: str) -> bool:
        return message in _BOARD_TO_AUTONOMY


# ---------------------------------------------------------------- rolling counters


class TxSequence:
    """The sender's rolling counters, one per message name, each starting at 0."""

    def __init__(self) -> None:
        self._next: dict[str, int] = {}

    def peek(self, message: str) -> int:
        return self._next.get(message, 0)

    def advance(self, message: str) -> None:
        self._next[message] = (self.peek(message) + 1) % COUNTER_MODULO


class SequenceCheck:
    """The receiver's rolling-counter continuity, per message (after AUTOSAR E2E profile 1).

    The first frame of a message is accepted and synchronises.  Then, with
    ``step = (counter - last) mod 16``: 1 is in sequence; 0 is a repeat,
    rejected as stale (state kept); 2..:data:`MAX_COUNTER_JUMP` is accepted with
    ``step - 1`` frames lost; a larger step is a step back (a late or replayed
    frame, or a sender that restarted), rejected as out of sequence, and the
    check resynchronises on it so that a restarted sender costs one frame.
    """

    def __init__(self) -> None:
        self._last: dict[str, int] = {}

    def check(self, message: str, counter: int) -> int:
        """The number of frames lost before this one; CanDecodeError (stale, counter) to reject it."""
        last = self._last.get(message)
        if last is None:
            self._last[message] = counter
            return 0
        step = (counter - last) % COUNTER_MODULO
        if step == 0:
            raise CanDecodeError(DropCause.STALE, f"counter {counter} repeated", message)
        self._last[message] = counter
        if step > MAX_COUNTER_JUMP:
            raise CanDecodeError(DropCause.COUNTER, f"counter {counter} after {last}: out of sequence", message)
        return step - 1

    def reset(self) -> None:
        self._last.clear()


# ---------------------------------------------------------------- records to frames


def _checked_limits(codec: CanCodec, limits: ActuatorLimits | None) -> ActuatorLimits:
    wire = codec.wire_limits()
    if limits is None:
        return wire
    if limits.rpm_min < wire.rpm_min or limits.rpm_max > wire.rpm_max or limits.rudder_max_rad > wire.rudder_max_rad:
        raise ConfigError(
            f"{codec.source}: the vehicle's actuator limits (rpm [{limits.rpm_min}, {limits.rpm_max}], "
            f"rudder {math.degrees(limits.rudder_max_rad):.2f} deg) exceed what the DBC carries "
            f"(rpm [{wire.rpm_min}, {wire.rpm_max}], rudder {math.degrees(wire.rudder_max_rad):.2f} deg)"
        )
    return limits


def _check_within(
    limits: ActuatorLimits, rpm: float, rudder_rad: float, rpm_step: float, rudder_step_deg: float
) -> str:
    """Empty if within the limits (to half a quantisation step), else what is not."""
    rpm_tol, rudder_tol = 0.5 * rpm_step, math.radians(0.5 * rudder_step_deg)
    if not limits.rpm_min - rpm_tol <= rpm <= limits.rpm_max + rpm_tol:
        return f"{rpm} rpm outside the vehicle's [{limits.rpm_min}, {limits.rpm_max}]"
    if not abs(rudder_rad) <= limits.rudder_max_rad + rudder_tol:
        limit_deg = math.degrees(limits.rudder_max_rad)
        return f"rudder {math.degrees(rudder_rad):.3f} deg outside the vehicle's +-{limit_deg:.3f}"
    return ""


class InputEncoder:
    """The autonomy's transmit side: commands, depth requests and heartbeats to frames.

    An :class:`ActuatorCommand` becomes a ThrusterCommand and a RudderCommand
    carrying the same counter value (the board pairs them on it).
    """

    def __init__(self, codec: CanCodec, limits: ActuatorLimits | None = None) -> None:
        self.codec = codec
        self.limits = _checked_limits(codec, limits)
        self._seq = TxSequence()

    def encode(self, message: BoardInput) -> list[CanFrame]:
        """The frames for ``message``; InputError (nothing consumed) if a value is not encodable."""
        if isinstance(message, ActuatorCommand):
            problem = _check_within(
                self.limits,
                message.rpm,
                message.rudder_rad,
                self.codec.step("ThrusterCommand", "RpmCmd"),
                self.codec.step("RudderCommand", "RudderCmd"),
            )
            if problem:
                raise InputError(f"actuator command: {problem}")
            counter = self._seq.peek("ThrusterCommand")
            frames = [
                self.codec.encode("ThrusterCommand", {"RpmCmd": message.rpm}, counter),
                self.codec.encode("RudderCommand", {"RudderCmd": math.degrees(message.rudder_rad)}, counter),
            ]
            self._seq.advance("ThrusterCommand")  # only once both halves encoded: the pair stays in step
            return frames
        if isinstance(message, DepthRequest):
            request = _REQUEST_SURFACE if message.surface else _REQUEST_DIVE
            return [self._sealed("DepthRequest", {"Request": request})]
        if isinstance(message, AutonomyHeartbeat):
            return [self._sealed("AutonomyHeartbeat", {"Mode": int(message.mode), "Armed": int(message.armed)})]
        raise InputError(f"the CAN wire does not carry {type(message).__name__}")

    def _sealed(self, name: str, values: Mapping[str, float]) -> CanFrame:
        frame = self.codec.encode(name, values, self._seq.peek(name))
        self._seq.advance(name)
        return frame


class SensorEncoder:
    """The board's transmit side: sensor and actuator frames to CAN frames.

    A :class:`GpsFrame` becomes a GpsFix (8 bytes of position, no room for a
    seal) followed by a GpsQuality that carries the counter and the fix's CRC.
    """

    def __init__(self, codec: CanCodec) -> None:
        self.codec = codec
        self._seq = TxSequence()

    def encode(self, frame: SensorFrame) -> list[CanFrame]:
        """The CAN frames for ``frame``; InputError (nothing consumed) if a value is not encodable."""
        if isinstance(frame, AhrsFrame):
            values = {
                "Heading": math.degrees(_wrap(frame.heading_rad)),
                "YawRate": math.degrees(frame.yaw_rate_radps),
            }
            return [self._sealed("Ahrs", values)]
        if isinstance(frame, DvlFrame):
            return [self._sealed("Dvl", {"UGround": frame.u_ground_mps, "VGround": frame.v_ground_mps, "Valid": 1})]
        if isinstance(frame, GpsFrame):
            fix = self.codec.encode("GpsFix", {"Latitude": frame.lat_deg, "Longitude": frame.lon_deg})
            fix_crc = frame_crc(fix.arbitration_id, fix.data)
            return [fix, self._sealed("GpsQuality", {"HorizontalStd": frame.horizontal_std_m, "FixCrc": fix_crc})]
        if isinstance(frame, RangeFrame):
            if frame.range_m is not None and not frame.range_m <= frame.max_range_m:
                raise InputError(f"range ping: range {frame.range_m} m beyond max range {frame.max_range_m} m")
            values = {
                "BearingRel": math.degrees(_wrap(frame.bearing_rel_rad)),
                "Range": 0.0 if frame.range_m is None else frame.range_m,
                "MaxRange": frame.max_range_m,
                "NoReturn": int(frame.range_m is None),
            }
            return [self._sealed("RangePing", values)]
        if isinstance(frame, ActuatorFrame):
            faults = int(frame.faults)
            if faults & ~_ALL_FAULTS:
                raise InputError(f"actuator status: fault bits 0x{faults:X} not defined on the wire")
            values = {"RpmActual": frame.rpm, "RudderActual": math.degrees(frame.rudder_rad), "Faults": faults}
            return [self._sealed("ActuatorStatus", values)]
        if isinstance(frame, DepthStateFrame):
            return [self._sealed("DepthState", {"State": _DEPTH_STATES.index(frame.state)})]
        if isinstance(frame, ContactFrame):
            other = 0 if frame.other_vehicle_id is None else frame.other_vehicle_id
            # The signal's range bounds how far in a contact can be told: deeper is clipped to it, not refused.
            top = self.codec.wire_range("Contact", "Penetration")[1]
            return [self._sealed("Contact", {"Other": other, "Penetration": min(frame.penetration_m, top)})]
        raise InputError(f"the CAN wire does not carry {type(frame).__name__}")

    def _sealed(self, name: str, values: Mapping[str, float]) -> CanFrame:
        frame = self.codec.encode(name, values, self._seq.peek(name))
        self._seq.advance(name)
        return frame


# ---------------------------------------------------------------- frames to records


def _sequence(seq: SequenceCheck, decoded: DecodedFrame) -> tuple[str, ...]:
    """Check the counter; the notes to count (a gap) if accepted."""
    if decoded.counter is None:
        return ()
    lost = seq.check(decoded.message, decoded.counter)
    return (f"gap.{decoded.message}",) if lost else ()


@dataclass(frozen=True)
class _PendingFix:
    data: bytes
    lat_deg: float
    lon_deg: float
    t_s: float


class SensorDecoder:
    """The autonomy's receive side: CAN frames to sensor frames (SI units, stamped ``t_s``).

    A GpsFix is held until the GpsQuality after it, whose FixCrc must match
    it; a fix replaced before it is completed is noted ``unpaired.GpsFix``.
    """

    def __init__(self, codec: CanCodec, limits: ActuatorLimits | None = None) -> None:
        self.codec = codec
        self.limits = _checked_limits(codec, limits)
        self._seq = SequenceCheck()
        self._fix: _PendingFix | None = None

    def decode(self, frame_id: int, data: bytes, t_s: float) -> Received[SensorFrame]:
        """The records of one frame; CanDecodeError (with its cause) if it is rejected."""
        d = self.codec.decode(frame_id, data)
        if not self.codec.is_for_autonomy(d.message):
            raise CanDecodeError(DropCause.DIRECTION, "is not board-to-autonomy traffic", d.message)
        v = d.values
        name = d.message
        if name == "GpsFix":
            notes = ("unpaired.GpsFix",) if self._fix is not None else ()
            self._fix = _PendingFix(bytes(data), v["Latitude"], v["Longitude"], t_s)
            return Received(name, (), notes)
        # Semantic checks before the counter: a rejected frame must not move the sequence.
        if name == "ActuatorStatus":
            record: SensorFrame = self._actuator_status(v, t_s)
        elif name == "Ahrs":
            record = AhrsFrame(t_s, _wrap(math.radians(v["Heading"])), math.radians(v["YawRate"]))
        elif name == "Dvl":
            if v["Valid"] != 1:
                raise CanDecodeError(DropCause.INVALID, "no bottom lock", name)
            record = DvlFrame(t_s, v["UGround"], v["VGround"])
        elif name == "RangePing":
            record = self._range_ping(v, t_s)
        elif name == "DepthState":
            record = DepthStateFrame(t_s, _DEPTH_STATES[_enum_index(v["State"], len(_DEPTH_STATES), name)])
        elif name == "Contact":
            other = int(v["Other"])
            record = ContactFrame(t_s, None if other == 0 else other, v["Penetration"])
        elif name == "GpsQuality":
            return self._gps_quality(d)
        else:  # pragma: no cover - every board-to-autonomy message is handled above
            raise CanDecodeError(DropCause.DIRECTION, "has no decoder", name)
        return Received(name, (record,), _sequence(self._seq, d))

    def _actuator_status(self, v: Mapping[str, float], t_s: float) -> ActuatorFrame:
        rpm, rudder_rad = v["RpmActual"], math.radians(v["RudderActual"])
        problem = _check_within(
            self.limits,
            rpm,
            rudder_rad,
            self.codec.step("ActuatorStatus", "RpmActual"),
            self.codec.step("ActuatorStatus", "RudderActual"),
        )
        if problem:
            raise CanDecodeError(DropCause.OUT_OF_RANGE, problem, "ActuatorStatus")
        faults = int(v["Faults"])
        if faults & ~_ALL_FAULTS:
            raise CanDecodeError(DropCause.OUT_OF_RANGE, f"undefined fault bits 0x{faults:X}", "ActuatorStatus")
        return ActuatorFrame(t_s, rpm, rudder_rad, ActuatorFault(faults))

    def _range_ping(self, v: Mapping[str, float], t_s: float) -> RangeFrame:
        bearing = _wrap(math.radians(v["BearingRel"]))
        max_range = v["MaxRange"]
        if v["NoReturn"] == 1:
            return RangeFrame(t_s, bearing, None, max_range)
        if v["Range"] > max_range:
            raise CanDecodeError(DropCause.OUT_OF_RANGE, f"range {v['Range']} m beyond max {max_range} m", "RangePing")
        return RangeFrame(t_s, bearing, v["Range"], max_range)

    def _gps_quality(self, d: DecodedFrame) -> Received[SensorFrame]:
        # A quality consumes the pending fix whatever its fate: a fix is never completed twice.
        fix, self._fix = self._fix, None
        if fix is None:
            raise CanDecodeError(DropCause.UNPAIRED, "no GpsFix before it", d.message)
        if int(d.values["FixCrc"]) != frame_crc(self.codec.frame_id("GpsFix"), fix.data):
            raise CanDecodeError(DropCause.CHECKSUM, "FixCrc does not match the GpsFix before it", d.message)
        notes = _sequence(self._seq, d)
        return Received(d.message, (GpsFrame(fix.t_s, fix.lat_deg, fix.lon_deg, d.values["HorizontalStd"]),), notes)


def _enum_index(value: float, count: int, message: str) -> int:
    index = int(value)
    if index != value or not 0 <= index < count:
        raise CanDecodeError(DropCause.OUT_OF_RANGE, f"no enum value {value:g}", message)
    return index


@dataclass(frozen=True)
class _PendingHalf:
    message: str
    counter: int
    value: float
    t_s: float


class InputDecoder:
    """The board's receive side: CAN frames to commands, depth requests and heartbeats.

    A ThrusterCommand and a RudderCommand with the same counter make one
    :class:`ActuatorCommand`, stamped when the second half arrives; a half
    superseded before its partner arrives is noted ``unpaired.<message>``.
    """

    def __init__(self, codec: CanCodec, limits: ActuatorLimits | None = None) -> None:
        self.codec = codec
        self.limits = _checked_limits(codec, limits)
        self._seq = SequenceCheck()
        self._half: _PendingHalf | None = None

    def decode(self, frame_id: int, data: bytes, t_s: float) -> Received[BoardInput]:
        """The records of one frame; CanDecodeError (with its cause) if it is rejected."""
        d = self.codec.decode(frame_id, data)
        if not self.codec.is_for_board(d.message):
            raise CanDecodeError(DropCause.DIRECTION, "is not autonomy-to-board traffic", d.message)
        v = d.values
        name = d.message
        if name in ("ThrusterCommand", "RudderCommand"):
            return self._command_half(d, t_s)
        if name == "DepthRequest":
            request = int(v["Request"])
            if request not in (_REQUEST_DIVE, _REQUEST_SURFACE):
                raise CanDecodeError(DropCause.OUT_OF_RANGE, f"no request {request}", name)
            record: BoardInput = DepthRequest(t_s, surface=request == _REQUEST_SURFACE)
        elif name == "AutonomyHeartbeat":
            try:
                mode = MissionMode(int(v["Mode"]))
            except ValueError:
                raise CanDecodeError(DropCause.OUT_OF_RANGE, f"no mission mode {v['Mode']:g}", name) from None
            record = AutonomyHeartbeat(t_s, mode, armed=v["Armed"] == 1)
        else:  # pragma: no cover - every autonomy-to-board message is handled above
            raise CanDecodeError(DropCause.DIRECTION, "has no decoder", name)
        return Received(name, (record,), _sequence(self._seq, d))

    def _command_half(self, d: DecodedFrame, t_s: float) -> Received[BoardInput]:
        assert d.counter is not None  # both halves are sealed (checked at load)
        if d.message == "ThrusterCommand":
            value = d.values["RpmCmd"]
            problem = _check_within(self.limits, value, 0.0, self.codec.step("ThrusterCommand", "RpmCmd"), 0.0)
        else:
            value = math.radians(d.values["RudderCmd"])
            problem = _check_within(
                self.limits, self.limits.rpm_min, value, 0.0, self.codec.step("RudderCommand", "RudderCmd")
            )
        if problem:
            raise CanDecodeError(DropCause.OUT_OF_RANGE, problem, d.message)
        notes = list(_sequence(self._seq, d))
        half = _PendingHalf(d.message, d.counter, value, t_s)
        other = self._half
        if other is not None and other.message != half.message and other.counter == half.counter:
            self._half = None
            thruster, rudder = (other, half) if other.message == "ThrusterCommand" else (half, other)
            return Received(d.message, (ActuatorCommand(t_s, thruster.value, rudder.value),), tuple(notes))
        if other is not None:
            notes.append(f"unpaired.{other.message}")
        self._half = half
        return Received(d.message, (), tuple(notes))
