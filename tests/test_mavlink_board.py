"""The board's MAVLink wire: every record both ways, over memory and real UDP, and garbage never raises."""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bridge.board import BoardSideWire, BoardWire, MavlinkWireConfig
from bridge.errors import ConfigError, DecodeError
from bridge.mavlink import MavlinkBoardSide, MavlinkBoardWire, from_config
from bridge.mavlink.board import (
    BoardDecodeError,
    frame_to_message,
    input_to_message,
    message_to_frame,
    message_to_input,
)
from bridge.mavlink.dialect import AUTONOMY_ON_BOARD_WIRE_COMPONENT_ID, BOARD_COMPONENT_ID, mavlink, new_codec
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
from bridge.transport import UdpAddress, UdpTransport, memory_pair

VEHICLE = 3
# A reversible thruster, so that both signs of the normalised rpm are exercised.
SCALE = ActuatorLimits(-2400.0, 2400.0, math.radians(13.6))
RX_T = 1234.5  # the receiver's clock: every decoded record carries it

FRAMES: list[SensorFrame] = [
    AhrsFrame(10.0, 1.25, -0.03),
    AhrsFrame(10.1, math.pi, 0.0),
    DvlFrame(10.5, 1.52, -0.07),
    GpsFrame(11.0, 41.185, -8.706, 2.5),
    RangeFrame(11.05, -0.6, 23.45, 60.0),
    RangeFrame(11.1, 0.9, None, 60.0),
    ActuatorFrame(11.2, 1499.0, -0.05),
    ActuatorFrame(11.3, 0.0, 0.0, ActuatorFault.COMMAND_TIMEOUT | ActuatorFault.RUDDER),
    DepthStateFrame(11.4, DepthState.SURFACING),
    ContactFrame(11.5, None, 0.37),
    ContactFrame(11.6, 2, 0.0),
]
INPUTS: list[BoardInput] = [
    ActuatorCommand(5.0, 1500.0, 0.12),
    ActuatorCommand(5.1, 0.0, -math.radians(13.6)),
    DepthRequest(5.2, surface=True),
    DepthRequest(5.3, surface=False),
    AutonomyHeartbeat(5.4, MissionMode.C, armed=True),
    AutonomyHeartbeat(5.5, MissionMode.IDLE, armed=False),
]


def _clock() -> float:
    return RX_T


def _angle_close(a: float, b: float, tol: float) -> bool:
    return abs(math.remainder(a - b, 2.0 * math.pi)) <= tol


def assert_frame_close(sent: SensorFrame, got: SensorFrame) -> None:
    """Equal within the wire's quantisation, stamped by the receiver."""
    assert type(got) is type(sent)
    assert got.t_s == RX_T
    f32 = 1e-6  # float32 relative
    if isinstance(sent, AhrsFrame):
        assert isinstance(got, AhrsFrame)
        assert _angle_close(got.heading_rad, sent.heading_rad, 1e-6)
        assert -math.pi < got.heading_rad <= math.pi
        assert got.yaw_rate_radps == pytest.approx(sent.yaw_rate_radps, rel=f32, abs=1e-9)
    elif isinstance(sent, DvlFrame):
        assert isinstance(got, DvlFrame)
        assert got.u_ground_mps == pytest.approx(sent.u_ground_mps, rel=f32, abs=1e-9)
        assert got.v_ground_mps == pytest.approx(sent.v_ground_mps, rel=f32, abs=1e-9)
    elif isinstance(sent, GpsFrame):
        assert isinstance(got, GpsFrame)
        assert got.lat_deg == pytest.approx(sent.lat_deg, abs=0.51e-7)
        assert got.lon_deg == pytest.approx(sent.lon_deg, abs=0.51e-7)
        assert got.horizontal_std_m == pytest.approx(max(sent.horizontal_std_m, 1e-3), abs=0.51e-3)
    elif isinstance(sent, RangeFrame):
        assert isinstance(got, RangeFrame)
        assert _angle_close(got.bearing_rel_rad, sent.bearing_rel_rad, 1e-6)
        assert got.max_range_m == pytest.approx(sent.max_range_m, abs=0.0051)
        if sent.range_m is None:
            assert got.range_m is None
        else:
            assert got.range_m is not None
            assert got.range_m == pytest.approx(min(sent.range_m, got.max_range_m), abs=0.0051)
    elif isinstance(sent, ActuatorFrame):
        assert isinstance(got, ActuatorFrame)
        assert got.rpm == pytest.approx(sent.rpm, rel=f32, abs=1e-3)
        assert got.rudder_rad == pytest.approx(sent.rudder_rad, rel=f32, abs=1e-7)
        assert got.faults == sent.faults
    elif isinstance(sent, ContactFrame):
        assert isinstance(got, ContactFrame)
        assert got.other_vehicle_id == sent.other_vehicle_id
        assert got.penetration_m == pytest.approx(sent.penetration_m, rel=f32, abs=1e-9)
    else:
        assert got == DepthStateFrame(RX_T, sent.state)


def assert_input_close(sent: BoardInput, got: BoardInput) -> None:
    assert type(got) is type(sent)
    assert got.t_s == RX_T
    if isinstance(sent, ActuatorCommand):
        assert isinstance(got, ActuatorCommand)
        assert got.rpm == pytest.approx(sent.rpm, rel=1e-6, abs=1e-3)
        assert got.rudder_rad == pytest.approx(sent.rudder_rad, rel=1e-6, abs=1e-7)
    elif isinstance(sent, DepthRequest):
        assert got == DepthRequest(RX_T, sent.surface)
    else:
        assert isinstance(sent, AutonomyHeartbeat)
        assert got == AutonomyHeartbeat(RX_T, sent.mode, sent.armed)


# ------------------------------------------------------------------ links


Link = tuple[MavlinkBoardWire, MavlinkBoardSide]


@contextmanager
def memory_link() -> Iterator[Link]:
    a, b = memory_pair()
    wire, side = MavlinkBoardWire(a, VEHICLE, SCALE, _clock), MavlinkBoardSide(b, VEHICLE, SCALE, _clock)
    yield wire, side
    wire.close()
    side.close()


def _until(poll: Callable[[], list[Any]], n: int, timeout_s: float = 2.0) -> list[Any]:
    """Poll a UDP endpoint until n records arrived (loopback delivers in microseconds; the bound is for slow CI)."""
    out: list[Any] = []
    deadline = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        out += poll()
        if len(out) < n:
            time.sleep(0.001)
    return out


def _pump(poll: Callable[[], object], done: Callable[[], bool], timeout_s: float = 2.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline:
        poll()
        time.sleep(0.001)


@contextmanager
def udp_link() -> Iterator[Link]:
    """The board listens on a port of its own; the autonomy sends there, the board answers whoever spoke."""
    board_t = UdpTransport(bind=UdpAddress("127.0.0.1", 0))
    autonomy_t = UdpTransport(bind=UdpAddress("127.0.0.1", 0), peer=board_t.local_address)
    wire, side = MavlinkBoardWire(autonomy_t, VEHICLE, SCALE, _clock), MavlinkBoardSide(board_t, VEHICLE, SCALE, _clock)
    try:
        wire.send(AutonomyHeartbeat(0.0, MissionMode.IDLE, armed=False))
        assert len(_until(side.poll, 1)) == 1
        assert board_t.peer == autonomy_t.local_address
        yield wire, side
    finally:
        wire.close()
        side.close()


LINKS = {"memory": memory_link, "udp": udp_link}


def test_the_endpoints_implement_the_board_protocols() -> None:
    with memory_link() as (wire, side):
        w: BoardWire = wire
        s: BoardSideWire = side
        assert w.counters is wire.counters and s.counters is side.counters


@pytest.mark.parametrize("link", LINKS)
def test_every_frame_crosses_the_wire(link: str) -> None:
    with LINKS[link]() as (wire, side):
        side.publish(FRAMES)
        got = _until(wire.poll, len(FRAMES))
    assert len(got) == len(FRAMES)
    for sent, received in zip(FRAMES, got, strict=True):
        assert_frame_close(sent, received)
    assert wire.last_board_heartbeat_s == RX_T
    assert wire.counters["rx.HEARTBEAT"] == 1 and side.counters["tx.HEARTBEAT"] == 1
    assert wire.counters["rx.DISTANCE_SENSOR"] == 2 and side.counters["tx.DISTANCE_SENSOR"] == 2
    assert not any(k.startswith("drop.") for k in wire.counters)


@pytest.mark.parametrize("link", LINKS)
def test_every_input_crosses_the_wire_and_commands_are_acknowledged(link: str) -> None:
    with LINKS[link]() as (wire, side):
        for message in INPUTS:
            wire.send(message)
        got = _until(side.poll, len(INPUTS))
        _pump(wire.poll, lambda: wire.counters["rx.COMMAND_ACK"] >= 2)
    for sent, received in zip(INPUTS, got, strict=True):
        assert_input_close(sent, received)
    assert side.counters["rx.COMMAND_LONG"] == 2 and side.counters["tx.COMMAND_ACK"] == 2
    assert wire.counters["rx.COMMAND_ACK"] == 2
    assert wire.last_ack is not None
    assert (wire.last_ack.command, wire.last_ack.result) == (mavlink.MAV_CMD_DO_CHANGE_ALTITUDE, 0)


def test_sender_time_fields_come_from_the_record_on_the_senders_clock() -> None:
    msg = frame_to_message(DvlFrame(12.345, 1.0, 0.0), SCALE)
    assert msg.time_usec == 12_345_000
    msg = frame_to_message(AhrsFrame(12.345, 0.0, 0.0), SCALE)
    assert msg.time_boot_ms == 12_345
    msg = input_to_message(ActuatorCommand(-1.0, 0.0, 0.0), SCALE, VEHICLE)
    assert msg.time_usec == 0  # a clock that starts below zero cannot go on an unsigned wire


def test_commands_use_the_group_0_layout_normalised_to_the_vehicle_limits() -> None:
    msg = input_to_message(ActuatorCommand(0.0, 1200.0, -math.radians(6.8)), SCALE, VEHICLE)
    assert msg.group_mlx == 0 and (msg.target_system, msg.target_component) == (VEHICLE, BOARD_COMPONENT_ID)
    assert msg.controls[3] == pytest.approx(0.5)  # throttle
    assert msg.controls[2] == pytest.approx(-0.5)  # yaw
    assert [msg.controls[i] for i in (0, 1, 4, 5, 6, 7)] == [0.0] * 6


def test_out_of_range_commands_are_clipped_and_counted() -> None:
    with memory_link() as (wire, side):
        wire.send(ActuatorCommand(0.0, 3000.0, -1.0))
        wire.send(ActuatorCommand(0.1, -5000.0, 0.0))
        got = side.poll()
    assert [(c.rpm, c.rudder_rad) for c in got if isinstance(c, ActuatorCommand)] == [
        (2400.0, pytest.approx(-SCALE.rudder_max_rad)),
        (-2400.0, 0.0),
    ]
    assert wire.counters["clip.rpm"] == 2 and wire.counters["clip.rudder"] == 1


def test_non_finite_commands_never_leave() -> None:
    with memory_link() as (wire, side):
        wire.send(ActuatorCommand(0.0, math.nan, 0.0))
        wire.send(ActuatorCommand(0.0, 100.0, math.inf))
        assert side.poll() == []
    assert wire.counters["drop.non_finite_command"] == 2
    assert wire.counters["tx.SET_ACTUATOR_CONTROL_TARGET"] == 0


def test_actuator_status_carries_the_fault_bits_above_the_active_channels() -> None:
    msg = frame_to_message(ActuatorFrame(0.0, 0.0, 0.0, ActuatorFault.COMMAND_TIMEOUT), SCALE)
    assert msg.active == 0b11 | (4 << 16)
    assert msg.actuator[0] == 0.0 and msg.actuator[1] == 0.0
    msg = frame_to_message(ActuatorFrame(0.0, 2400.0, -SCALE.rudder_max_rad), SCALE)
    assert msg.actuator[:3] == [1.0, -1.0, 0.0]


def test_range_no_return_is_beyond_max_distance_and_bearing_is_a_rotation_about_z() -> None:
    msg = frame_to_message(RangeFrame(0.0, math.radians(30.0), None, 60.0), SCALE)
    assert msg.max_distance == 6000 and msg.current_distance == 6100
    assert msg.orientation == mavlink.MAV_SENSOR_ROTATION_CUSTOM
    assert msg.quaternion == pytest.approx([math.cos(math.radians(15.0)), 0.0, 0.0, math.sin(math.radians(15.0))])
    msg = frame_to_message(RangeFrame(0.0, 0.0, 75.0, 60.0), SCALE)
    assert msg.current_distance == 6000  # a return past the maximum is clipped, not turned into "nothing"


def _bad(msg: Any, cause: str, to_input: bool = False) -> None:
    with pytest.raises(BoardDecodeError) as info:
        if to_input:
            message_to_input(msg, SCALE, RX_T, VEHICLE)
        else:
            message_to_frame(msg, SCALE, RX_T)
    assert info.value.cause == cause
    assert isinstance(info.value, DecodeError)


def test_out_of_range_fields_are_decode_errors() -> None:
    m = mavlink
    _bad(m.MAVLink_attitude_message(0, 0.0, 0.0, math.nan, 0.0, 0.0, 0.0), "range")
    _bad(m.MAVLink_attitude_message(0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.0), "range")
    odo = frame_to_message(DvlFrame(0.0, 1.0, 0.0), SCALE)
    odo.child_frame_id = m.MAV_FRAME_LOCAL_NED
    _bad(odo, "frame")
    gps = frame_to_message(GpsFrame(0.0, 41.0, -8.0, 1.0), SCALE)
    gps.fix_type = m.GPS_FIX_TYPE_2D_FIX
    _bad(gps, "no_fix")
    gps.fix_type, gps.lat = m.GPS_FIX_TYPE_3D_FIX, 910_000_000
    _bad(gps, "range")
    rng = frame_to_message(RangeFrame(0.0, 0.3, 5.0, 60.0), SCALE)
    rng.orientation = m.MAV_SENSOR_ROTATION_YAW_90
    _bad(rng, "frame")
    rng.orientation, rng.quaternion = m.MAV_SENSOR_ROTATION_CUSTOM, [0.7, 0.7, 0.0, 0.0]
    _bad(rng, "range")
    act = frame_to_message(ActuatorFrame(0.0, 100.0, 0.0), SCALE)
    act.actuator[0] = 1.5
    _bad(act, "range")
    act.actuator[0], act.active = 0.5, 0b11 | (64 << 16)
    _bad(act, "range")
    _bad(m.MAVLink_named_value_int_message(0, b"DEPTH_ST", 9), "range")
    _bad(m.MAVLink_named_value_int_message(0, b"OTHER", 1), "unexpected")
    _bad(m.MAVLink_system_time_message(0, 0), "unexpected")
    contact = frame_to_message(ContactFrame(0.0, 2, 0.3), SCALE)
    for field, value in (("horizontal_minimum_delta", 0.5), ("horizontal_minimum_delta", math.nan), ("id", 256)):
        bad = frame_to_message(ContactFrame(0.0, 2, 0.3), SCALE)
        setattr(bad, field, value)
        _bad(bad, "range")
    contact.src = m.MAV_COLLISION_SRC_ADSB
    _bad(contact, "range")
    cmd = input_to_message(ActuatorCommand(0.0, 100.0, 0.0), SCALE, VEHICLE)
    cmd.controls[2] = math.nan
    _bad(cmd, "range", to_input=True)
    cmd.controls[2], cmd.group_mlx = 0.0, 1
    _bad(cmd, "group", to_input=True)
    cmd.group_mlx, cmd.target_system = 0, VEHICLE + 1
    _bad(cmd, "other_target", to_input=True)
    hb = input_to_message(AutonomyHeartbeat(0.0, MissionMode.A, True), SCALE, VEHICLE)
    hb.custom_mode = 99
    _bad(hb, "range", to_input=True)


# ------------------------------------------------------------------ commands the board does not take


def _command_long(command: int, param1: float, source_system: int = VEHICLE) -> bytes:
    codec = new_codec(source_system, AUTONOMY_ON_BOARD_WIRE_COMPONENT_ID)
    msg = mavlink.MAVLink_command_long_message(VEHICLE, BOARD_COMPONENT_ID, command, 0, param1, 0, 0, 0, 0, 0, 0)
    return bytes(msg.pack(codec))


def test_every_command_long_is_answered_even_the_ones_refused() -> None:
    a, b = memory_pair()
    wire, side = MavlinkBoardWire(a, VEHICLE, SCALE, _clock), MavlinkBoardSide(b, VEHICLE, SCALE, _clock)
    a.send(_command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0))
    assert side.poll() == []
    wire.poll()
    assert wire.last_ack is not None and wire.last_ack.result == mavlink.MAV_RESULT_UNSUPPORTED
    a.send(_command_long(mavlink.MAV_CMD_DO_CHANGE_ALTITUDE, -20.0))
    assert side.poll() == []
    wire.poll()
    assert wire.last_ack.result == mavlink.MAV_RESULT_DENIED
    assert side.counters["drop.unsupported_command"] == 1 and side.counters["drop.range"] == 1
    assert side.counters["tx.COMMAND_ACK"] == 2


# ------------------------------------------------------------------ whom the wire listens to


def test_messages_from_another_system_or_component_are_ignored_and_counted() -> None:
    a, b = memory_pair()
    wire, side = MavlinkBoardWire(a, VEHICLE, SCALE, _clock), MavlinkBoardSide(b, VEHICLE, SCALE, _clock)
    other_board = MavlinkBoardSide(b, VEHICLE + 1, SCALE, _clock)
    other_board.publish([AhrsFrame(0.0, 0.1, 0.0)])
    assert wire.poll() == []
    assert wire.counters["drop.other_system"] == 2  # its heartbeat and its ATTITUDE
    a.send(_command_long(mavlink.MAV_CMD_DO_CHANGE_ALTITUDE, 0.0, source_system=VEHICLE + 1))
    assert side.poll() == []
    assert side.counters["drop.other_system"] == 1 and side.counters["tx.COMMAND_ACK"] == 0
    # The autonomy's own component id is not the board's: a second autonomy cannot pose as the board.
    impostor = MavlinkBoardWire(b, VEHICLE, SCALE, _clock)
    impostor.send(AutonomyHeartbeat(0.0, MissionMode.A, True))
    assert wire.poll() == []
    assert wire.counters["drop.other_component"] == 1


def test_the_board_heartbeat_goes_out_at_1_hz() -> None:
    now = [0.0]
    a, b = memory_pair()
    side = MavlinkBoardSide(b, VEHICLE, SCALE, lambda: now[0])
    for k in range(41):
        now[0] = k * 0.05
        side.publish([])
    assert side.counters["tx.HEARTBEAT"] == 3  # t = 0, 1, 2
    codec = new_codec(VEHICLE, AUTONOMY_ON_BOARD_WIRE_COMPONENT_ID)
    msg = codec.parse_buffer(a.receive()[0])[0]
    assert (msg.type, msg.autopilot) == (mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC)
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (VEHICLE, BOARD_COMPONENT_ID)


def test_the_autonomy_heartbeat_carries_mode_and_armed_flag() -> None:
    msg = input_to_message(AutonomyHeartbeat(0.0, MissionMode.RECOVERY, True), SCALE, VEHICLE)
    assert msg.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    assert msg.custom_mode == 6
    assert msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


# ------------------------------------------------------------------ bytes off the wire


def test_a_datagram_is_parsed_on_its_own() -> None:
    a, b = memory_pair()
    wire = MavlinkBoardWire(a, VEHICLE, SCALE, _clock)
    codec = new_codec(VEHICLE, BOARD_COMPONENT_ID)
    one = bytes(frame_to_message(AhrsFrame(0.0, 0.1, 0.0), SCALE).pack(codec))
    two = bytes(frame_to_message(DvlFrame(0.0, 1.0, 0.0), SCALE).pack(codec))
    b.send(one[:10])  # a truncated packet must not swallow the start of the next datagram
    b.send(one + two)  # two packets in one datagram are both taken
    assert [type(f) for f in wire.poll()] == [AhrsFrame, DvlFrame]
    assert wire.counters["drop.truncated"] == 1
    corrupt = bytearray(one)
    corrupt[-1] ^= 0xFF
    b.send(bytes(corrupt))
    assert wire.poll() == []
    assert wire.counters["drop.crc"] == 1


def _board_packets() -> list[bytes]:
    codec = new_codec(VEHICLE, BOARD_COMPONENT_ID)
    return [bytes(frame_to_message(f, SCALE).pack(codec)) for f in FRAMES]


def _autonomy_packets() -> list[bytes]:
    codec = new_codec(VEHICLE, AUTONOMY_ON_BOARD_WIRE_COMPONENT_ID)
    return [bytes(input_to_message(m, SCALE, VEHICLE).pack(codec)) for m in INPUTS]


_FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@_FAST
@given(st.lists(st.binary(min_size=1, max_size=300), min_size=1, max_size=4))
def test_arbitrary_bytes_never_raise_and_are_counted(datagrams: list[bytes]) -> None:
    a, b = memory_pair()
    wire, side = MavlinkBoardWire(a, VEHICLE, SCALE, _clock), MavlinkBoardSide(b, VEHICLE, SCALE, _clock)
    for d in datagrams:
        a.send(d)
        b.send(d)
    wire.poll()
    side.poll()
    for endpoint in (wire, side):
        received = sum(v for k, v in endpoint.counters.items() if not k.startswith("tx."))
        assert received >= len(datagrams)


@_FAST
@given(st.data())
def test_corrupted_packets_never_raise(data: st.DataObject) -> None:
    packets = _board_packets() + _autonomy_packets()
    packet = bytearray(data.draw(st.sampled_from(packets)))
    for _ in range(data.draw(st.integers(1, 4))):
        packet[data.draw(st.integers(0, len(packet) - 1))] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(1, len(packet)))
    a, b = memory_pair()
    wire, side = MavlinkBoardWire(a, VEHICLE, SCALE, _clock), MavlinkBoardSide(b, VEHICLE, SCALE, _clock)
    a.send(bytes(packet[:cut]))
    b.send(bytes(packet[:cut]))
    wire.poll()
    side.poll()
    assert sum(wire.counters.values()) >= 1


finite = st.floats(allow_nan=False, allow_infinity=False, width=32)
times = st.floats(0.0, 1e6)


@st.composite
def frames(draw: st.DrawFn) -> SensorFrame:
    kind = draw(st.sampled_from(["ahrs", "dvl", "gps", "range", "actuator", "depth"]))
    t = draw(times)
    if kind == "ahrs":
        return AhrsFrame(t, draw(st.floats(-math.pi, math.pi)), draw(st.floats(-5.0, 5.0)))
    if kind == "dvl":
        return DvlFrame(t, draw(st.floats(-5.0, 5.0)), draw(st.floats(-5.0, 5.0)))
    if kind == "gps":
        return GpsFrame(t, draw(st.floats(-90.0, 90.0)), draw(st.floats(-180.0, 180.0)), draw(st.floats(0.0, 1e3)))
    if kind == "range":
        max_range = draw(st.floats(0.01, 600.0))
        rng = draw(st.one_of(st.none(), st.floats(0.0, max_range)))
        return RangeFrame(t, draw(st.floats(-math.pi, math.pi)), rng, max_range)
    if kind == "actuator":
        faults = ActuatorFault(draw(st.integers(0, 7)))
        return ActuatorFrame(t, draw(st.floats(-2400.0, 2400.0)), draw(st.floats(-0.2373, 0.2373)), faults)
    return DepthStateFrame(t, draw(st.sampled_from(list(DepthState))))


@st.composite
def inputs(draw: st.DrawFn) -> BoardInput:
    kind = draw(st.sampled_from(["command", "depth", "heartbeat"]))
    t = draw(times)
    if kind == "command":
        return ActuatorCommand(t, draw(st.floats(-2400.0, 2400.0)), draw(st.floats(-0.2373, 0.2373)))
    if kind == "depth":
        return DepthRequest(t, draw(st.booleans()))
    return AutonomyHeartbeat(t, draw(st.sampled_from(list(MissionMode))), draw(st.booleans()))


@_FAST
@given(st.lists(frames(), min_size=1, max_size=8))
def test_valid_frames_round_trip(sent: list[SensorFrame]) -> None:
    with memory_link() as (wire, side):
        side.publish(sent)
        got = wire.poll()
    assert len(got) == len(sent)
    for s, g in zip(sent, got, strict=True):
        assert_frame_close(s, g)


@_FAST
@given(st.lists(inputs(), min_size=1, max_size=8))
def test_valid_inputs_round_trip(sent: list[BoardInput]) -> None:
    with memory_link() as (wire, side):
        for m in sent:
            wire.send(m)
        got = side.poll()
    assert len(got) == len(sent)
    for s, g in zip(sent, got, strict=True):
        assert_input_close(s, g)


# ------------------------------------------------------------------ configuration


def test_from_config_binds_and_aims_udp() -> None:
    board = MavlinkBoardSide.from_config(MavlinkWireConfig(bind="127.0.0.1:0"), VEHICLE, SCALE, _clock)
    try:
        assert isinstance(board.transport, UdpTransport)
        port = board.transport.local_address.port
        wire = from_config(MavlinkWireConfig(peer=f"127.0.0.1:{port}"), VEHICLE, SCALE, _clock)
        try:
            wire.send(DepthRequest(0.0, surface=True))
            assert _until(board.poll, 1) == [DepthRequest(RX_T, True)]
            _pump(wire.poll, lambda: wire.last_ack is not None)
            assert wire.last_ack is not None and wire.last_ack.result == mavlink.MAV_RESULT_ACCEPTED
        finally:
            wire.close()
    finally:
        board.close()


def test_from_config_names_the_bad_key() -> None:
    with pytest.raises(ConfigError, match=r"board\.mavlink\.peer"):
        from_config(MavlinkWireConfig(peer="nohost"), VEHICLE, SCALE, _clock)
    with pytest.raises(ConfigError, match="bind, peer"):
        from_config(MavlinkWireConfig(), VEHICLE, SCALE, _clock)


# ------------------------------------------------------------------ the codec's shortcuts are pymavlink's results


def _plain_codec(system_id: int, component_id: int) -> Any:
    """pymavlink's own codec, configured as new_codec configures ours."""
    codec = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    codec.robust_parsing = True
    return codec


_FIELD_VALUES: dict[str, st.SearchStrategy[Any]] = {
    "float": st.floats(width=32) | st.just(0.0),
    "double": st.floats() | st.just(0.0),
    "char": st.binary(max_size=1),
    **{f"uint{n}_t": st.integers(0, 2**n - 1) | st.just(0) for n in (8, 16, 32, 64)},
    **{f"int{n}_t": st.integers(-(2 ** (n - 1)), 2 ** (n - 1) - 1) for n in (8, 16, 32, 64)},
}


@st.composite
def any_message(draw: st.DrawFn) -> Any:
    """Any message of the dialect, every field drawn (arrays with trailing zeros, strings short or full)."""
    cls = draw(st.sampled_from(sorted(mavlink.mavlink_map.values(), key=lambda c: c.id)))
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args = []
    for name, kind in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = lengths[name]
        if kind == "char":
            args.append(draw(st.binary(max_size=max(n, 1)).map(lambda b: b.replace(b"\x00", b"a"))))
        elif n:
            args.append(draw(st.lists(_FIELD_VALUES[kind], min_size=n, max_size=n)))
        else:
            args.append(draw(_FIELD_VALUES[kind]))
    return cls(*args)


def _same_message(ours: Any, theirs: Any) -> None:
    """Same class, same fields (NaN equal to NaN), same header and buffers: the object pymavlink builds."""
    assert type(ours) is type(theirs)
    if ours.get_type() == "BAD_DATA":
        assert (ours.reason, bytes(ours.data)) == (theirs.reason, bytes(theirs.data))
        return
    assert vars(ours._header) == vars(theirs._header)
    assert vars(ours).keys() == vars(theirs).keys()
    for key, value in vars(ours).items():
        other = vars(theirs)[key]
        if key != "_header":
            assert repr(value) == repr(other), key  # repr: NaN fields compare equal, types must match


@_FAST
@given(any_message(), st.integers(0, 255))
def test_the_codec_packs_the_bytes_pymavlink_packs(msg: Any, seq: int) -> None:
    codec = new_codec(VEHICLE, BOARD_COMPONENT_ID)
    codec.seq = seq
    assert codec.pack(msg) == bytes(msg.pack(codec))


def test_a_signing_codec_packs_through_pymavlink() -> None:
    codec = new_codec(VEHICLE, BOARD_COMPONENT_ID)
    codec.signing.secret_key, codec.signing.sign_outgoing, codec.signing.timestamp = bytes(32), True, 1000
    data = codec.pack(mavlink.MAVLink_heartbeat_message(12, 0, 129, 2, 4, 3))
    assert data[2] & mavlink.MAVLINK_IFLAG_SIGNED and len(data) == 12 + 9 + 13


def _parses_alike(datagram: bytes) -> None:
    """Our codec and pymavlink's: the same messages (or bad data, same reason), the same parser state and counts."""
    ours, theirs = new_codec(VEHICLE, 191), _plain_codec(VEHICLE, 191)
    got, expected = ours.parse_buffer(datagram), theirs.parse_buffer(datagram)
    assert (got is None) == (expected is None)
    assert len(got or []) == len(expected or [])
    for a, b in zip(got or [], expected or [], strict=True):
        _same_message(a, b)
    state = ("buf", "buf_index", "expected_length", "have_prefix_error")
    counts = ("total_bytes_received", "total_packets_received", "total_receive_errors")
    for name in state + counts:
        assert getattr(ours, name) == getattr(theirs, name), name


@_FAST
@given(any_message(), st.integers(0, 255))
def test_the_codec_decodes_every_message_as_pymavlink_does(msg: Any, seq: int) -> None:
    codec = new_codec(VEHICLE, BOARD_COMPONENT_ID)
    codec.seq = seq
    _parses_alike(codec.pack(msg))


@_FAST
@given(st.data())
def test_the_codec_refuses_damaged_packets_as_pymavlink_does(data: st.DataObject) -> None:
    """Bytes changed, the packet cut short or followed by more: pymavlink's verdicts, reasons and state."""
    packet = bytearray(new_codec(VEHICLE, BOARD_COMPONENT_ID).pack(data.draw(any_message())))
    for _ in range(data.draw(st.integers(0, 3))):
        packet[data.draw(st.integers(0, len(packet) - 1))] = data.draw(st.integers(0, 255))
    cut = data.draw(st.one_of(st.just(len(packet)), st.integers(1, len(packet))))
    _parses_alike(bytes(packet[:cut]) + data.draw(st.one_of(st.just(b""), st.binary(max_size=3))))


def test_the_codec_leaves_signed_packets_to_pymavlink() -> None:
    signer = new_codec(VEHICLE, BOARD_COMPONENT_ID)
    signer.signing.secret_key, signer.signing.sign_outgoing, signer.signing.timestamp = bytes(32), True, 1000
    signed = signer.pack(mavlink.MAVLink_heartbeat_message(12, 0, 129, 2, 4, 3))
    for key in (None, bytes(32), bytes(range(32))):
        ours, theirs = new_codec(VEHICLE, 191), _plain_codec(VEHICLE, 191)
        ours.signing.secret_key = theirs.signing.secret_key = key
        got, expected = ours.parse_buffer(signed), theirs.parse_buffer(signed)
        _same_message(got[0], expected[0])
        assert ours.signing.sig_count == theirs.signing.sig_count == 1


@pytest.mark.parametrize(
    "angle",
    [0.0, -0.0, math.pi, -math.pi, 2 * math.pi, -3 * math.pi, 1e300, -1e300, 5e-324, math.nan, math.inf, -math.inf]
    + [float(x) for x in (3.1415927, -3.1415927)]  # float32 pi read back
    + [k * 0.7 - 20.0 for k in range(60)],
)
def test_the_scalar_wrap_is_the_projects_wrap_pi_bit_for_bit(angle: float) -> None:
    from bridge.angles import wrap_pi
    from bridge.mavlink.board import _wrap_pi

    with np.errstate(invalid="ignore"):
        expected = float(wrap_pi(angle))
    got = _wrap_pi(angle)
    assert struct.pack("<d", got) == struct.pack("<d", expected) or (math.isnan(got) and math.isnan(expected))
