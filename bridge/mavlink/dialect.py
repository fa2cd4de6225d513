"""The one place pymavlink is imported: MAVLink 2, the common dialect.

pymavlink reads ``MAVLINK20`` when its dialect modules are first imported and
defaults to MAVLink 1, so it is set here before the import; every module of
ours that speaks MAVLink imports ``mavlink`` from this module, never pymavlink
directly.  MAVProxy and QGroundControl parse the common messages whatever
dialect they load (ardupilotmega includes common).

:func:`new_codec` returns a :class:`Codec`: pymavlink's ``MAVLink`` with
shortcuts for the one-packet-per-datagram links we run.  pymavlink frames and
unpacks in pure Python, a loop step per byte or field, which was most of what
a message cost the lockstep simulator.  The shortcuts change no byte and no
verdict: ``pack`` writes pymavlink's bytes; the parser takes a datagram that
is one whole packet in one step; ``decode`` builds the message pymavlink
builds from a packet that passes pymavlink's own checks (length, CRC) and
leaves every other packet (a refusal, a signed one, MAVLink 1, an unknown id)
to pymavlink.  The tests hold all three to pymavlink's results.
"""

from __future__ import annotations

import functools
import itertools
import os
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from operator import attrgetter, itemgetter
from typing import Any, TypeAlias

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import common as mavlink

__all__ = [
    "AUTONOMY_COMPONENT_ID",
    "AUTONOMY_ON_BOARD_WIRE_COMPONENT_ID",
    "BOARD_COMPONENT_ID",
    "GCS_COMPONENT_ID",
    "Codec",
    "MessageClass",
    "mavlink",
    "new_codec",
]

AUTONOMY_COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1
"""The autonomy as the ground station sees it: the vehicle's autopilot."""
BOARD_COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1
"""The low-level board on its own wire (it is the autopilot of that wire)."""
AUTONOMY_ON_BOARD_WIRE_COMPONENT_ID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
"""The autonomy on the board wire: a companion computer, as on ArduSub vehicles."""
GCS_COMPONENT_ID = mavlink.MAV_COMP_ID_MISSIONPLANNER

MessageClass: TypeAlias = Any
"""A pymavlink message class (``mavlink.MAVLink_heartbeat_message``...): untyped, like its instances."""

_MAGIC_V2 = mavlink.PROTOCOL_MARKER_V2
_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_HEADER_V2 = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sysid, compid, msgid (24 bit)
_CRC = struct.Struct("<H")
_FRAMING_LEN = mavlink.HEADER_LEN_V2 + 2  # header and checksum around the payload


def _crc16(data: bytes | bytearray) -> int:
    """CRC-16/MCRF4XX, the MAVLink checksum: fastcrc's C when pymavlink found it, pymavlink's own otherwise."""
    fast = mavlink.mcrf4xx
    return int(fast(data, 0xFFFF)) if fast is not None else int(mavlink.x25crc(data).crc)


# ------------------------------------------------------------------ one message class, worked out once


@dataclass(frozen=True)
class _Layout:
    """What the shortcuts need of one message class, from pymavlink's tables (mavgen's rules)."""

    crc_extra: bytes
    """The byte the checksum ends with, ready to append."""
    payload_values: Callable[[Any], Sequence[Any]]
    """A message's values in wire order, as its generated ``pack`` hands them to ``unpacker``."""
    arguments: Callable[[tuple[Any, ...]], Sequence[Any]]
    """The constructor's arguments from ``unpacker``'s tuple, as ``decode`` makes them (arrays as lists)."""
    chars: tuple[int, ...]
    """The constructor arguments that are char fields (``decode`` strips their trailing NULs)."""


@functools.cache
def _layout(cls: MessageClass) -> _Layout:
    return _Layout(
        crc_extra=bytes((cls.crc_extra,)),
        payload_values=_payload_values(cls),
        arguments=_arguments(cls),
        chars=tuple(i for i, t in enumerate(cls.fieldtypes) if t == "char"),
    )


def _arguments(cls: MessageClass) -> Callable[[tuple[Any, ...]], Sequence[Any]]:
    """Argument i (declaration order) is the item, or the list of items, of wire field ``orders[i]``."""
    starts = list(itertools.accumulate(cls.lengths, initial=0))
    slices = [(starts[wire], cls.lengths[wire]) for wire in cls.orders]
    if len(slices) > 1 and all(n == 1 for _, n in slices):
        return itemgetter(*(start for start, _ in slices))  # no arrays: a reordering, done in C
    return lambda values: [values[start] if n == 1 else list(values[start : start + n]) for start, n in slices]


def _payload_values(cls: MessageClass) -> Callable[[Any], Sequence[Any]]:
    """A char field is its raw bytes (``_name_raw``), one ``Ns`` item; any other array goes element by element.

    A run of scalar fields is read with one attrgetter, so a message costs a
    call per run and per array rather than one per field.
    """
    types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    fields = [
        (f"_{name}_raw", 0) if types[name] == "char" else (name, n)
        for name, n in zip(cls.ordered_fieldnames, cls.array_lengths, strict=True)
    ]
    if len(fields) > 1 and not any(n for _, n in fields):
        return attrgetter(*(name for name, _ in fields))  # several names: the tuple of their values
    parts: list[Callable[[Any], Sequence[Any]]] = []
    for is_array, group in itertools.groupby(fields, key=lambda field: field[1] > 0):
        run = list(group)
        if is_array:
            parts += [_array_part(name, n) for name, n in run]
        elif len(run) > 1:
            parts.append(attrgetter(*(name for name, _ in run)))
        else:
            parts.append(_scalar_part(run[0][0]))

    def values(msg: Any) -> list[Any]:
        out: list[Any] = []
        for part in parts:
            out += part(msg)
        return out

    return values


def _array_part(name: str, n: int) -> Callable[[Any], Sequence[Any]]:
    get = attrgetter(name)
    return lambda msg: get(msg)[:n]  # pymavlink packs items 0..n-1


def _scalar_part(name: str) -> Callable[[Any], Sequence[Any]]:
    get = attrgetter(name)
    return lambda msg: (get(msg),)


# ------------------------------------------------------------------ the codec


class Codec(mavlink.MAVLink):  # type: ignore[misc]  # pymavlink is untyped
    """pymavlink's MAVLink 2 codec, with whole-packet shortcuts for datagram links (see the module docstring)."""

    def pack(self, msg: Any) -> bytes:
        """``msg.pack(self)``, byte for byte, without pymavlink's per-byte framing loop.

        Unlike ``msg.pack`` it leaves ``msg``'s header and buffer fields as they
        were.  A signing codec takes pymavlink's path (the signature block is
        pymavlink's to write).
        """
        if self.signing.sign_outgoing:
            return bytes(msg.pack(self))
        cls: MessageClass = type(msg)
        layout = _layout(cls)
        payload: bytes = cls.unpacker.pack(*layout.payload_values(msg))
        # MAVLink 2 drops trailing zero bytes of the payload, but keeps at least one
        payload = payload.rstrip(b"\x00") or payload[:1]
        msg_id = cls.id
        header = _HEADER_V2.pack(
            _MAGIC_V2, len(payload), 0, 0, self.seq, self.srcSystem, self.srcComponent, msg_id & 0xFFFF, msg_id >> 16
        )
        body = header + payload
        return body + _CRC.pack(_crc16(body[1:] + layout.crc_extra))

    def parse_buffer(self, s: Any) -> list[Any] | None:
        """pymavlink's ``parse_buffer``; a buffer that is one whole MAVLink 2 packet goes straight to ``decode``.

        pymavlink would find the same single packet one parse step at a time
        and decode it with the same ``decode``; this skips the steps and leaves
        its bookkeeping (counts, parser state) as they would end.  Anything
        else (something buffered, a callback to run, a parser that must raise
        rather than report, v1, bad incompat flags, short, trailing bytes) is
        pymavlink's to parse.
        """
        one_packet = (
            len(s) >= 3
            and s[0] == _MAGIC_V2
            and not s[2] & ~_SIGNED
            and len(s) == s[1] + _FRAMING_LEN + (mavlink.MAVLINK_SIGNATURE_BLOCK_LEN if s[2] & _SIGNED else 0)
        )
        if not one_packet or self.buf_len() != 0 or self.callback is not None or not self.robust_parsing:
            return super().parse_buffer(s)  # type: ignore[no-any-return]
        self.total_bytes_received += len(s)
        packet = bytearray(s)
        try:
            msg = self.decode(packet)
        except mavlink.MAVError as reason:
            msg = mavlink.MAVLink_bad_data(packet, reason.message)
            self.total_receive_errors += 1
        self.total_packets_received += 1
        self.expected_length = mavlink.HEADER_LEN_V2 + 2
        self.have_prefix_error = False
        return [msg]

    def decode(self, msgbuf: bytearray) -> Any:
        """pymavlink's ``decode``; an unsigned packet that passes its checks is built here, without its loops.

        The shortcut only ever accepts: a packet it is not sure of goes to
        pymavlink, so every refusal and its reason are pymavlink's.  The
        message is the one pymavlink builds, field for field, header and
        buffers included.
        """
        msg = self._decode_unsigned(msgbuf)
        return msg if msg is not None else super().decode(msgbuf)

    def _decode_unsigned(self, msgbuf: bytearray) -> Any:
        """The message of a MAVLink 2, unsigned, known, well-formed packet on a codec without a key; else None."""
        if len(msgbuf) < _FRAMING_LEN or msgbuf[0] != _MAGIC_V2 or self.signing.secret_key is not None:
            return None
        _, mlen, incompat, compat, seq, src_system, src_component, id_low, id_high = _HEADER_V2.unpack_from(msgbuf)
        msg_id = id_low | id_high << 16
        cls = mavlink.mavlink_map.get(msg_id)
        if incompat & _SIGNED or mlen != len(msgbuf) - _FRAMING_LEN or cls is None:
            return None
        layout = _layout(cls)
        crc = _CRC.unpack_from(msgbuf, len(msgbuf) - 2)[0]
        if crc != _crc16(msgbuf[1:-2] + layout.crc_extra):
            return None
        unpacker = cls.unpacker
        if mlen >= unpacker.size:  # a longer payload's extra bytes are ignored, as pymavlink does
            values = unpacker.unpack_from(msgbuf, mavlink.HEADER_LEN_V2)
        else:  # MAVLink 2 stripped trailing zeros: put them back
            values = unpacker.unpack(bytes(msgbuf[mavlink.HEADER_LEN_V2 : -2]).ljust(unpacker.size, b"\x00"))
        args = layout.arguments(values)
        if layout.chars:
            args = list(args)
            for i in layout.chars:
                args[i] = args[i].rstrip(b"\x00")
        try:
            msg = cls(*args)
        except Exception:  # pymavlink turns this into its own MAVError: let it
            return None
        msg._signed = False
        msg._msgbuf = msgbuf
        msg._payload = msgbuf[6:-2]  # sic: pymavlink's offset, the MAVLink 1 header length
        msg._crc = crc
        msg._header = mavlink.MAVLink_header(msg_id, incompat, compat, mlen, seq, src_system, src_component)
        return msg


def new_codec(system_id: int, component_id: int) -> Codec:
    """A MAVLink 2 encoder/decoder with no file behind it (we move the bytes ourselves)."""
    codec = Codec(None, srcSystem=system_id, srcComponent=component_id)
    codec.robust_parsing = True  # bad bytes become MAVLink_bad_data, never an exception
    return codec
