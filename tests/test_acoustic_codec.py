from __future__ import annotations

import contextlib
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bridge.acoustic.codec import (
    CRC_BYTES,
    SCHEMAS,
    AcousticDecodeError,
    AuthError,
    CrcError,
    FrameCodec,
    MalformedFrameError,
    ReplayError,
    crc16_ccitt,
    decode_frame,
    encode_frame,
    frame_size_bytes,
    message_bits,
    resolve_modulo_time,
)
from bridge.acoustic.mac import TdmaSchedule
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
from bridge.acoustic.modem import AcousticModem
from bridge.acoustic.transport import MemoryAcousticTransport
from bridge.errors import DecodeError, InputError
from bridge.records import MissionMode

KEY = bytes(range(32))
NAV = NavMessage(1500.3, 120.2, -33.7, 1.0, 1.5, 300.2, 7, NavHealth.SENSOR_FAULT)
OBSTACLE = ObstacleMessage(150.0, -8.0, 18.0, 0.8, obstacle_id=37)
MODE = ModeMessage(3, MissionMode.B, FormationPattern.TRANSVERSAL_LINE, 12.0, 0)
SURFACE = SurfaceMessage(SurfaceEvent.REQUEST, 2, 120.0)
ALL: tuple[AcousticMessage, ...] = (NAV, OBSTACLE, MODE, SURFACE)


def _assert_close(sent: AcousticMessage, got: AcousticMessage) -> None:
    assert type(got) is type(sent)
    for f in SCHEMAS[MessageType[type(sent).__name__.removesuffix("Message").upper()]].fields:
        a, b = getattr(sent, f.name), getattr(got, f.name)
        if f.circular:
            d = (float(a) - float(b) + (f.maximum - f.minimum) / 2) % (f.maximum - f.minimum) - (
                f.maximum - f.minimum
            ) / 2
            assert abs(d) <= f.resolution / 2 + 1e-9, f.name
        else:
            assert abs(float(a) - float(b)) <= f.resolution / 2 + 1e-9, f.name


@pytest.mark.parametrize("message", ALL, ids=lambda m: type(m).__name__)
def test_each_message_type_round_trips_within_half_its_resolution(message: AcousticMessage) -> None:
    frame = decode_frame(encode_frame(1, 5, [message]), rx_t_s=1501.0)
    assert len(frame.messages) == 1
    _assert_close(message, frame.messages[0])


@pytest.mark.parametrize("message_type", list(MessageType))
@pytest.mark.parametrize("authenticated", [False, True])
def test_every_message_type_fits_a_rate_0_frame(message_type: MessageType, authenticated: bool) -> None:
    assert frame_size_bytes([message_type], authenticated) <= 32


def test_all_four_types_share_one_authenticated_rate_0_frame() -> None:
    data = FrameCodec(32, key=KEY).encode(3, 9, ALL)
    assert len(data) <= 32
    frame = FrameCodec(32, key=KEY).decode(data, rx_t_s=1501.0)
    assert [type(m) for m in frame.messages] == [type(m) for m in ALL]
    assert frame.source_id == 3 and frame.sequence == 9 and frame.authenticated


def test_message_sizes_are_the_documented_bit_counts() -> None:
    assert {t: message_bits(t) for t in MessageType} == {
        MessageType.NAV: 91,
        MessageType.OBSTACLE: 54,
        MessageType.MODE: 27,
        MessageType.SURFACE: 15,
    }
    assert len(encode_frame(1, 0, [NAV])) == frame_size_bytes([NAV]) == 16  # (21 + 91) bits = 14 bytes, + CRC


def test_crc_is_ccitt_false() -> None:
    assert crc16_ccitt(b"123456789") == 0x29B1


def test_nav_time_resolves_across_the_modulo_period() -> None:
    nav = NavMessage(5000.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0)
    got = decode_frame(encode_frame(1, 0, [nav]), rx_t_s=5003.2).messages[0]
    assert isinstance(got, NavMessage)
    assert got.t_s == pytest.approx(5000.0)


def test_modulo_time_tolerates_a_sender_clock_slightly_ahead() -> None:
    assert resolve_modulo_time(10.0, 1024.0, rx_t_s=1030.0, max_lead_s=16.0) == pytest.approx(1034.0)


def test_heading_near_pi_decodes_to_pi_not_minus_pi() -> None:
    nav = NavMessage(0.0, 0.0, 0.0, math.pi, 1.0, 0.0, 0)
    got = decode_frame(encode_frame(1, 0, [nav]), rx_t_s=0.0).messages[0]
    assert isinstance(got, NavMessage)
    assert got.heading_rad == pytest.approx(math.pi)


def test_a_value_outside_its_field_is_refused_at_encode() -> None:
    with pytest.raises(InputError, match=r"x_m: expected -10000\.0 \.\. 10000\.0"):
        encode_frame(1, 0, [NavMessage(0.0, 20_000.0, 0.0, 0.0, 1.0, 0.0, 0)])


def test_nan_is_refused_at_encode() -> None:
    with pytest.raises(InputError, match="finite"):
        encode_frame(1, 0, [NavMessage(0.0, math.nan, 0.0, 0.0, 1.0, 0.0, 0)])


def test_more_than_fits_is_refused() -> None:
    with pytest.raises(InputError, match="more than the 16-byte frame"):
        FrameCodec(16).encode(1, 0, [NAV, OBSTACLE])


@settings(max_examples=400, deadline=None)
@given(data=st.binary(max_size=40), keyed=st.booleans())
def test_random_bytes_raise_only_decode_errors(data: bytes, keyed: bool) -> None:
    with contextlib.suppress(AcousticDecodeError):
        FrameCodec(32, key=KEY if keyed else None).decode(data, rx_t_s=100.0)


@settings(max_examples=300, deadline=None)
@given(data=st.binary(min_size=1, max_size=30))
def test_random_payload_with_a_valid_crc_raises_only_decode_errors(data: bytes) -> None:
    # Past the CRC, the parser itself sees arbitrary bits.
    framed = data + crc16_ccitt(data).to_bytes(CRC_BYTES, "big")
    with contextlib.suppress(AcousticDecodeError):
        decode_frame(framed, rx_t_s=100.0)


@settings(max_examples=300, deadline=None)
@given(bit=st.integers(min_value=0, max_value=8 * 32 - 1), keyed=st.booleans())
def test_a_flipped_bit_is_caught_by_the_crc(bit: int, keyed: bool) -> None:
    data = bytearray(encode_frame(2, 77, list(ALL), key=KEY if keyed else None))
    data[(bit // 8) % len(data)] ^= 1 << (bit % 8)
    with pytest.raises(CrcError):
        decode_frame(bytes(data), rx_t_s=1501.0, key=KEY if keyed else None)


def test_decode_errors_are_project_decode_errors() -> None:
    with pytest.raises(DecodeError):
        decode_frame(b"\x00", rx_t_s=0.0)


def test_a_frame_shorter_than_any_message_is_malformed() -> None:
    with pytest.raises(MalformedFrameError, match="expected"):
        decode_frame(b"\x40\x00\x00", rx_t_s=0.0)


def test_a_frame_longer_than_the_frame_size_is_malformed() -> None:
    with pytest.raises(MalformedFrameError):
        decode_frame(encode_frame(1, 0, list(ALL)), rx_t_s=0.0, max_frame_bytes=16)


def _recrc(body: bytes) -> bytes:
    return body + crc16_ccitt(body).to_bytes(CRC_BYTES, "big")


def test_an_unknown_version_is_malformed() -> None:
    body = bytearray(encode_frame(1, 0, [SURFACE])[:-CRC_BYTES])
    body[0] = (body[0] & 0x3F) | 0x80  # version 2
    with pytest.raises(MalformedFrameError, match="version 2"):
        decode_frame(_recrc(bytes(body)), rx_t_s=0.0)


def test_an_enum_code_the_type_lacks_is_malformed() -> None:
    # The pattern field has 2 bits; code 3 is no FormationPattern.
    mode = ModeMessage(0, MissionMode.A, FormationPattern.TRIANGLE, 0.0, 0)
    bits = int.from_bytes(encode_frame(1, 0, [mode])[:-CRC_BYTES], "big")
    n_bits = 8 * (len(encode_frame(1, 0, [mode])) - CRC_BYTES)
    pattern_at = n_bits - (21 + 2 + 8 + 3 + 2)  # header, type, seq, mode, then the pattern's 2 bits
    bits |= 0b11 << pattern_at
    with pytest.raises(MalformedFrameError, match="pattern"):
        decode_frame(_recrc(bits.to_bytes(n_bits // 8, "big")), rx_t_s=0.0)


def test_nonzero_padding_is_malformed() -> None:
    body = bytearray(encode_frame(1, 0, [SURFACE])[:-CRC_BYTES])
    body[-1] |= 1
    with pytest.raises(MalformedFrameError, match="padding"):
        decode_frame(_recrc(bytes(body)), rx_t_s=0.0)


def test_a_wrong_key_is_refused_as_auth() -> None:
    data = encode_frame(1, 0, [NAV], key=bytes(32))
    with pytest.raises(AuthError, match="bad authentication tag"):
        FrameCodec(key=KEY).decode(data, rx_t_s=1501.0)


def test_an_unsigned_frame_is_refused_when_a_key_is_set() -> None:
    with pytest.raises(AuthError, match="requires a tag"):
        FrameCodec(key=KEY).decode(encode_frame(1, 0, [NAV]), rx_t_s=1501.0)


def test_a_signed_frame_is_refused_without_a_key() -> None:
    with pytest.raises(AuthError, match="no fleet key"):
        FrameCodec().decode(encode_frame(1, 0, [NAV], key=KEY), rx_t_s=1501.0)


def test_the_tag_costs_32_bits() -> None:
    assert frame_size_bytes([NAV], True) - frame_size_bytes([NAV], False) == 4


def test_a_short_key_is_refused() -> None:
    with pytest.raises(InputError, match="at least 16 bytes"):
        FrameCodec(key=b"short")


def test_a_frame_heard_twice_is_a_replay() -> None:
    codec = FrameCodec(key=KEY)
    data = encode_frame(1, 10, [NAV], key=KEY)
    codec.decode(data, rx_t_s=1501.0)
    with pytest.raises(ReplayError):
        codec.decode(data, rx_t_s=1502.0)


def test_a_late_frame_within_the_window_is_accepted_once() -> None:
    codec = FrameCodec(key=KEY, replay_window=8)
    codec.decode(encode_frame(1, 10, [NAV], key=KEY), rx_t_s=1501.0)
    late = encode_frame(1, 7, [NAV], key=KEY)
    codec.decode(late, rx_t_s=1501.0)
    with pytest.raises(ReplayError):
        codec.decode(late, rx_t_s=1501.0)


def test_a_frame_older_than_the_window_is_a_replay() -> None:
    codec = FrameCodec(key=KEY, replay_window=8)
    codec.decode(encode_frame(1, 20, [NAV], key=KEY), rx_t_s=1501.0)
    with pytest.raises(ReplayError):
        codec.decode(encode_frame(1, 12, [NAV], key=KEY), rx_t_s=1501.0)


def test_the_sequence_wraps_without_a_replay() -> None:
    codec = FrameCodec(key=KEY)
    codec.decode(encode_frame(1, 4095, [NAV], key=KEY), rx_t_s=1501.0)
    assert codec.decode(encode_frame(1, 4096, [NAV], key=KEY), rx_t_s=1501.0).sequence == 0


def test_a_forged_frame_does_not_move_the_replay_window() -> None:
    codec = FrameCodec(key=KEY)
    codec.decode(encode_frame(1, 10, [NAV], key=KEY), rx_t_s=1501.0)
    with pytest.raises(AuthError):
        codec.decode(encode_frame(1, 2000, [NAV], key=bytes(32)), rx_t_s=1501.0)
    assert codec.decode(encode_frame(1, 11, [NAV], key=KEY), rx_t_s=1501.0).sequence == 11


@settings(max_examples=200, deadline=None)
@given(frames=st.lists(st.binary(max_size=40), max_size=6), keyed=st.booleans())
def test_the_modems_poll_never_raises(frames: list[bytes], keyed: bool) -> None:
    transport = MemoryAcousticTransport(1)
    modem = AcousticModem(1, transport, TdmaSchedule.for_fleet([1, 2]), FrameCodec(key=KEY if keyed else None))
    for f in frames:
        transport.deliver(f)
    assert modem.poll(10.0) == []
    assert sum(v for k, v in modem.counters.items() if k.startswith("drop.")) == len(frames)


def test_the_modem_counts_refusals_by_cause() -> None:
    transport = MemoryAcousticTransport(1)
    modem = AcousticModem(1, transport, TdmaSchedule.for_fleet([1, 2]), FrameCodec(key=KEY))
    good = encode_frame(2, 1, [NAV], key=KEY)
    bad_crc = bytes([good[0] ^ 0x01]) + good[1:]
    for f in (good, good, bad_crc, encode_frame(2, 2, [NAV]), b"\x00"):
        transport.deliver(f)
    received = modem.poll(1501.0)
    assert [r.source_id for r in received] == [2]
    assert {k: v for k, v in modem.counters.items() if k.startswith("drop.")} == {
        "drop.replay": 1,
        "drop.crc": 1,
        "drop.auth": 1,
        "drop.malformed": 1,
    }
