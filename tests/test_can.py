"""The CAN wire: the project's DBC through cantools, on python-can's virtual bus, both sides."""

from __future__ import annotations

import math
import uuid
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import can
import cantools
import pytest
from cantools.database.can import Database
from hypothesis import given, settings
from hypothesis import strategies as st

from bridge.board import CanBusConfig
from bridge.can import (
    DEFAULT_DBC,
    ActuatorLimits,
    CanBoardSide,
    CanBoardWire,
    CanCodec,
    CanDecodeError,
    DropCause,
    InputDecoder,
    SensorDecoder,
)
from bridge.can.codec import crc8, frame_crc
from bridge.errors import ConfigError, DecodeError, RasauvError
from bridge.records import (
    ActuatorCommand,
    ActuatorFault,
    ActuatorFrame,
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

CODEC = CanCodec.load()
REMUS = ActuatorLimits(rpm_min=0.0, rpm_max=2400.0, rudder_max_rad=math.radians(13.6))


class FakeClock:
    def __init__(self, t_s: float = 100.0) -> None:
        self.t_s = t_s

    def __call__(self) -> float:
        return self.t_s


@dataclass
class Pair:
    wire: CanBoardWire
    board: CanBoardSide
    raw: can.BusABC
    clock: FakeClock

    def inject(self, frame_id: int, data: bytes, *, extended: bool = False, remote: bool = False) -> None:
        """A frame as any other node on the bus could send it."""
        msg = can.Message(arbitration_id=frame_id, data=data, is_extended_id=extended, is_remote_frame=remote)
        self.raw.send(msg)


@contextmanager
def pair(limits: ActuatorLimits | None = None) -> Iterator[Pair]:
    """Autonomy side, board side and a raw node on a fresh virtual bus (a unique channel: no crosstalk)."""
    channel = f"test-{uuid.uuid4().hex}"
    config = CanBusConfig(interface="virtual", channel=channel)
    clock = FakeClock()
    buses = [can.Bus(interface="virtual", channel=channel, receive_own_messages=False) for _ in range(3)]
    try:
        with (
            CanBoardWire(config, clock, bus=buses[0], limits=limits) as wire,
            CanBoardSide(config, clock, bus=buses[1], limits=limits) as board,
        ):
            yield Pair(wire, board, buses[2], clock)
    finally:
        for bus in buses:
            bus.shutdown()


def sealed(name: str, payload: bytes) -> bytes:
    """``payload`` (7 bytes) with the CRC byte the receiver expects for ``name``'s id."""
    return payload + bytes([frame_crc(CODEC.frame_id(name), payload)])


def raw_frame(name: str, raw: dict[str, int], counter: int = 0) -> bytes:
    """A sealed frame from raw signal values, bypassing the codec's range checks (what a faulty node sends)."""
    msg = CODEC.message(name)
    data = bytearray(msg.encode({**raw, "Counter": counter, "Crc": 0}, scaling=False, strict=False))
    return sealed(name, bytes(data[:7]))


def rx_total(counters: Counter[str]) -> int:
    """Frames read: each is counted once, as rx.<Message> or as a receive-side drop."""
    return sum(n for k, n in counters.items() if k.startswith("rx.") or (k.startswith("drop.") and "tx_" not in k))


def angle_diff(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2.0 * math.pi) - math.pi)


HALF_CENTIDEG = math.radians(0.005) + 1e-12


def assert_sensor_close(sent: SensorFrame, got: SensorFrame) -> None:
    assert type(got) is type(sent)
    if isinstance(sent, AhrsFrame) and isinstance(got, AhrsFrame):
        assert angle_diff(got.heading_rad, sent.heading_rad) <= HALF_CENTIDEG
        assert -math.pi < got.heading_rad <= math.pi
        assert got.yaw_rate_radps == pytest.approx(sent.yaw_rate_radps, abs=HALF_CENTIDEG)
    elif isinstance(sent, DvlFrame) and isinstance(got, DvlFrame):
        assert got.u_ground_mps == pytest.approx(sent.u_ground_mps, abs=0.0005 + 1e-12)
        assert got.v_ground_mps == pytest.approx(sent.v_ground_mps, abs=0.0005 + 1e-12)
    elif isinstance(sent, GpsFrame) and isinstance(got, GpsFrame):
        assert got.lat_deg == pytest.approx(sent.lat_deg, abs=0.5e-7 + 1e-12)
        assert got.lon_deg == pytest.approx(sent.lon_deg, abs=0.5e-7 + 1e-12)
        assert got.horizontal_std_m == pytest.approx(sent.horizontal_std_m, abs=0.005 + 1e-12)
    elif isinstance(sent, RangeFrame) and isinstance(got, RangeFrame):
        assert angle_diff(got.bearing_rel_rad, sent.bearing_rel_rad) <= HALF_CENTIDEG
        assert got.max_range_m == pytest.approx(sent.max_range_m, abs=0.005 + 1e-12)
        if sent.range_m is None:
            assert got.range_m is None
        else:
            assert got.range_m == pytest.approx(sent.range_m, abs=0.005 + 1e-12)
    elif isinstance(sent, ActuatorFrame) and isinstance(got, ActuatorFrame):
        assert got.rpm == pytest.approx(sent.rpm, abs=0.25 + 1e-9)
        assert got.rudder_rad == pytest.approx(sent.rudder_rad, abs=HALF_CENTIDEG)
        assert got.faults == sent.faults
    elif isinstance(sent, DepthStateFrame) and isinstance(got, DepthStateFrame):
        assert got.state == sent.state
    elif isinstance(sent, ContactFrame) and isinstance(got, ContactFrame):
        assert got.other_vehicle_id == sent.other_vehicle_id
        assert got.penetration_m == pytest.approx(sent.penetration_m, abs=0.0005 + 1e-12)
    else:  # pragma: no cover
        raise AssertionError(f"unexpected {sent!r}")


def assert_input_close(sent: BoardInput, got: BoardInput) -> None:
    assert type(got) is type(sent)
    if isinstance(sent, ActuatorCommand) and isinstance(got, ActuatorCommand):
        assert got.rpm == pytest.approx(sent.rpm, abs=0.25 + 1e-9)
        assert got.rudder_rad == pytest.approx(sent.rudder_rad, abs=HALF_CENTIDEG)
    else:
        assert got == type(got)(**{**sent.__dict__, "t_s": got.t_s})


ONE_OF_EACH_SENSOR: list[SensorFrame] = [
    AhrsFrame(1.0, math.radians(-123.45), math.radians(4.2)),
    DvlFrame(1.0, 1.532, -0.071),
    GpsFrame(1.0, 41.5234567, -70.6712345, 2.0),
    RangeFrame(1.0, math.radians(37.5), 12.34, 60.0),
    RangeFrame(1.0, math.radians(-60.0), None, 60.0),
    ActuatorFrame(1.0, 1500.0, math.radians(-7.25), ActuatorFault.RUDDER | ActuatorFault.COMMAND_TIMEOUT),
    DepthStateFrame(1.0, DepthState.SURFACING),
    ContactFrame(1.0, None, 0.123),
    ContactFrame(1.0, 3, 0.5),
]
ONE_OF_EACH_INPUT: list[BoardInput] = [
    ActuatorCommand(1.0, 1525.5, math.radians(5.55)),
    DepthRequest(1.0, surface=True),
    DepthRequest(1.0, surface=False),
    AutonomyHeartbeat(1.0, MissionMode.RECOVERY, armed=True),
]


# ---------------------------------------------------------------- the DBC


def test_dbc_parses_with_cantools_and_every_message_is_a_standard_8_byte_frame() -> None:
    db = cantools.database.load_file(DEFAULT_DBC, strict=True)
    assert isinstance(db, Database)
    assert {m.name for m in db.messages} >= set(CODEC.message_names)
    for msg in db.messages:
        assert not msg.is_extended_frame and msg.frame_id <= 0x7FF
        assert msg.length == 8
        for sig in msg.signals:
            assert sig.byte_order == "little_endian"
            assert sig.start + sig.length <= 64, f"{msg.name}.{sig.name}"


def test_dbc_documents_every_message_and_signal() -> None:
    for name in CODEC.message_names:
        msg = CODEC.message(name)
        assert msg.comment, name
        for sig in msg.signals:
            assert sig.comment, f"{name}.{sig.name}"
            assert sig.minimum is not None and sig.maximum is not None


def test_dbc_value_tables_name_every_mission_mode_and_fault_bit() -> None:
    modes = CODEC.message("AutonomyHeartbeat").get_signal_by_name("Mode").choices
    assert modes is not None
    assert {int(k): str(v) for k, v in modes.items()} == {int(m): m.name for m in MissionMode}
    faults = CODEC.message("ActuatorStatus").get_signal_by_name("Faults").choices
    assert faults is not None
    for bit in (ActuatorFault.THRUSTER, ActuatorFault.RUDDER, ActuatorFault.COMMAND_TIMEOUT):
        assert str(faults[int(bit)]) == bit.name


def test_every_sealed_message_has_a_4_bit_counter_before_its_crc_byte() -> None:
    for name in CODEC.message_names:
        signals = {s.name: s for s in CODEC.message(name).signals}
        if name == "GpsFix":  # 8 bytes of position: GpsQuality carries its counter and CRC
            assert "Counter" not in signals
            continue
        assert (signals["Counter"].start, signals["Counter"].length) == (48, 4)
        assert (signals["Crc"].start, signals["Crc"].length) == (56, 8)


def test_crc8_is_sae_j1850() -> None:
    assert crc8(b"123456789") == 0x4B


def test_a_missing_dbc_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not found"):
        CanCodec.load(f"{tmp_path}/none.dbc")


def test_vehicle_limits_beyond_the_dbc_are_a_config_error() -> None:
    with pytest.raises(ConfigError, match="exceed what the DBC carries"):
        SensorDecoder(CODEC, ActuatorLimits(0.0, 3000.0, math.radians(13.6)))


# ---------------------------------------------------------------- round trips on the virtual bus


def test_every_sensor_frame_round_trips_from_the_board_to_the_autonomy() -> None:
    with pair() as p:
        p.board.publish(ONE_OF_EACH_SENSOR)
        got = p.wire.poll()
    assert len(got) == len(ONE_OF_EACH_SENSOR)
    for sent, received in zip(ONE_OF_EACH_SENSOR, got, strict=True):
        assert_sensor_close(sent, received)
    assert p.wire.counters["rx.GpsFix"] == 1 and p.wire.counters["rx.GpsQuality"] == 1
    assert not [k for k in p.wire.counters if k.startswith("drop.")]


def test_every_board_input_round_trips_from_the_autonomy_to_the_board() -> None:
    with pair() as p:
        for message in ONE_OF_EACH_INPUT:
            p.wire.send(message)
        got = p.board.poll()
    assert len(got) == len(ONE_OF_EACH_INPUT)
    for sent, received in zip(ONE_OF_EACH_INPUT, got, strict=True):
        assert_input_close(sent, received)
    assert p.wire.counters["tx.ThrusterCommand"] == 1 and p.wire.counters["tx.RudderCommand"] == 1
    assert p.board.counters["rx.DepthRequest"] == 2


def test_a_contact_deeper_than_the_signal_holds_is_sent_at_its_top_not_refused() -> None:
    with pair() as p:
        p.board.publish([ContactFrame(1.0, None, 80.0)])
        (got,) = p.wire.poll()
    assert isinstance(got, ContactFrame) and got.penetration_m == pytest.approx(65.535)


def test_received_frames_are_stamped_with_the_receivers_clock() -> None:
    with pair() as p:
        p.board.publish([AhrsFrame(1.0, 0.5, 0.0)])
        p.clock.t_s = 250.0
        (frame,) = p.wire.poll()
    assert frame.t_s == 250.0


def test_the_board_records_when_it_last_heard_a_command_and_a_heartbeat() -> None:
    with pair() as p:
        p.clock.t_s = 7.0
        p.wire.send(ActuatorCommand(0.0, 1000.0, 0.0))
        p.wire.send(AutonomyHeartbeat(0.0, MissionMode.A, armed=True))
        p.board.poll()
    assert p.board.last_command_t_s == 7.0
    assert p.board.last_heartbeat_t_s == 7.0


# ---------------------------------------------------------------- rejected and counted


def test_an_unknown_id_is_counted_and_dropped() -> None:
    with pair() as p:
        p.inject(0x7A5, bytes(8))
        assert p.wire.poll() == []
    assert p.wire.counters["drop.unknown_id"] == 1


def test_an_extended_id_is_an_unknown_id_even_if_its_number_is_ours() -> None:
    with pair() as p:
        p.inject(CODEC.frame_id("Ahrs"), raw_frame("Ahrs", {"Heading": 0, "YawRate": 0}), extended=True)
        assert p.wire.poll() == []
    assert p.wire.counters["drop.unknown_id"] == 1


def test_a_remote_frame_is_counted_as_a_frame_type_drop() -> None:
    with pair() as p:
        p.inject(CODEC.frame_id("Ahrs"), b"", remote=True)
        assert p.wire.poll() == []
    assert p.wire.counters["drop.frame_type"] == 1


def test_a_short_frame_is_counted_and_dropped() -> None:
    with pair() as p:
        p.inject(CODEC.frame_id("Ahrs"), raw_frame("Ahrs", {"Heading": 0, "YawRate": 0})[:6])
        assert p.wire.poll() == []
    assert p.wire.counters["drop.length"] == 1


def test_a_bad_checksum_is_counted_and_dropped() -> None:
    data = bytearray(raw_frame("Ahrs", {"Heading": 1000, "YawRate": 0}))
    data[0] ^= 0x01
    with pair() as p:
        p.inject(CODEC.frame_id("Ahrs"), bytes(data))
        assert p.wire.poll() == []
    assert p.wire.counters["drop.checksum"] == 1


def test_the_crc_covers_the_id_so_a_payload_under_another_id_is_rejected() -> None:
    with pair() as p:
        p.inject(CODEC.frame_id("Dvl"), raw_frame("Ahrs", {"Heading": 1000, "YawRate": 0}))
        assert p.wire.poll() == []
    assert p.wire.counters["drop.checksum"] == 1


def test_a_value_outside_the_dbc_range_is_counted_and_dropped() -> None:
    with pair() as p:
        p.inject(CODEC.frame_id("Ahrs"), raw_frame("Ahrs", {"Heading": 20000, "YawRate": 0}))  # 200 deg
        assert p.wire.poll() == []
    assert p.wire.counters["drop.out_of_range"] == 1


def test_an_actuator_status_outside_the_vehicles_limits_is_dropped() -> None:
    frame = raw_frame("ActuatorStatus", {"RpmActual": -200, "RudderActual": 0, "Faults": 0})  # -100 rpm
    with pair(limits=REMUS) as p:
        p.inject(CODEC.frame_id("ActuatorStatus"), frame)
        assert p.wire.poll() == []
    assert p.wire.counters["drop.out_of_range"] == 1
    assert p.wire.last_status_t_s is None


def test_a_command_outside_the_vehicles_limits_is_not_applied_by_the_board() -> None:
    with pair(limits=REMUS) as p:
        p.inject(CODEC.frame_id("ThrusterCommand"), raw_frame("ThrusterCommand", {"RpmCmd": -1000}, counter=0))
        p.inject(CODEC.frame_id("RudderCommand"), raw_frame("RudderCommand", {"RudderCmd": 0}, counter=0))
        assert p.board.poll() == []
    assert p.board.counters["drop.out_of_range"] == 1


def test_undefined_fault_bits_are_out_of_range() -> None:
    with pytest.raises(CanDecodeError) as err:
        SensorDecoder(CODEC).decode(
            CODEC.frame_id("ActuatorStatus"),
            raw_frame("ActuatorStatus", {"RpmActual": 0, "RudderActual": 0, "Faults": 8}),
            0.0,
        )
    assert err.value.cause is DropCause.OUT_OF_RANGE


def test_a_repeated_counter_is_dropped_as_stale() -> None:
    frame = raw_frame("Ahrs", {"Heading": 1000, "YawRate": 0}, counter=5)
    with pair() as p:
        p.inject(CODEC.frame_id("Ahrs"), frame)
        p.inject(CODEC.frame_id("Ahrs"), frame)
        assert len(p.wire.poll()) == 1
    assert p.wire.counters["rx.Ahrs"] == 1
    assert p.wire.counters["drop.stale"] == 1


def test_a_counter_gap_is_counted_and_the_frame_accepted() -> None:
    with pair() as p:
        for counter in (3, 4, 7):  # 5 and 6 lost
            p.inject(CODEC.frame_id("Ahrs"), raw_frame("Ahrs", {"Heading": counter, "YawRate": 0}, counter))
        assert len(p.wire.poll()) == 3
    assert p.wire.counters["gap.Ahrs"] == 1


def test_a_counter_step_back_is_rejected_and_the_next_frame_resynchronises() -> None:
    with pair() as p:
        for counter in (10, 11, 9, 10):  # 9 steps back; 10 follows the resynchronised 9
            p.inject(CODEC.frame_id("Ahrs"), raw_frame("Ahrs", {"Heading": counter, "YawRate": 0}, counter))
        assert len(p.wire.poll()) == 3
    assert p.wire.counters["drop.counter"] == 1
    assert p.wire.counters["rx.Ahrs"] == 3


def test_counters_are_checked_per_message_id() -> None:
    with pair() as p:
        p.inject(CODEC.frame_id("Ahrs"), raw_frame("Ahrs", {"Heading": 0, "YawRate": 0}, counter=2))
        p.inject(CODEC.frame_id("DepthState"), raw_frame("DepthState", {"State": 1}, counter=2))
        assert len(p.wire.poll()) == 2
    assert p.wire.counters["drop.stale"] == 0


def test_a_dvl_frame_without_bottom_lock_is_dropped_as_invalid() -> None:
    with pair() as p:
        p.inject(CODEC.frame_id("Dvl"), raw_frame("Dvl", {"UGround": 1500, "VGround": 0, "Valid": 0}))
        assert p.wire.poll() == []
    assert p.wire.counters["drop.invalid"] == 1


def test_a_range_beyond_the_max_range_is_out_of_range() -> None:
    frame = raw_frame("RangePing", {"BearingRel": 0, "Range": 7000, "MaxRange": 6000, "NoReturn": 0})
    with pair() as p:
        p.inject(CODEC.frame_id("RangePing"), frame)
        assert p.wire.poll() == []
    assert p.wire.counters["drop.out_of_range"] == 1


def test_a_gps_quality_without_its_fix_is_dropped_as_unpaired() -> None:
    with pair() as p:
        p.inject(CODEC.frame_id("GpsQuality"), raw_frame("GpsQuality", {"HorizontalStd": 200, "FixCrc": 0}))
        assert p.wire.poll() == []
    assert p.wire.counters["drop.unpaired"] == 1


def test_a_gps_quality_whose_fix_crc_does_not_match_the_fix_is_a_checksum_drop() -> None:
    fix = CODEC.encode("GpsFix", {"Latitude": 41.5, "Longitude": -70.6})
    wrong = (frame_crc(fix.arbitration_id, fix.data) + 1) % 256
    with pair() as p:
        p.inject(fix.arbitration_id, fix.data)
        p.inject(CODEC.frame_id("GpsQuality"), raw_frame("GpsQuality", {"HorizontalStd": 200, "FixCrc": wrong}))
        assert p.wire.poll() == []
    assert p.wire.counters["rx.GpsFix"] == 1
    assert p.wire.counters["drop.checksum"] == 1


def test_a_command_half_without_its_partner_is_never_applied() -> None:
    with pair() as p:
        p.inject(CODEC.frame_id("ThrusterCommand"), raw_frame("ThrusterCommand", {"RpmCmd": 3000}, counter=0))
        p.inject(CODEC.frame_id("ThrusterCommand"), raw_frame("ThrusterCommand", {"RpmCmd": 3000}, counter=1))
        assert p.board.poll() == []
        p.inject(CODEC.frame_id("RudderCommand"), raw_frame("RudderCommand", {"RudderCmd": 500}, counter=1))
        (command,) = p.board.poll()
    assert p.board.counters["unpaired.ThrusterCommand"] == 1
    assert command == ActuatorCommand(command.t_s, 1500.0, math.radians(5.0))


def test_the_other_sides_traffic_is_dropped_by_direction() -> None:
    with pair() as p:
        p.inject(CODEC.frame_id("AutonomyHeartbeat"), raw_frame("AutonomyHeartbeat", {"Mode": 1, "Armed": 0}))
        assert p.wire.poll() == []
    assert p.wire.counters["drop.direction"] == 1


def test_decoder_errors_are_project_errors_naming_their_cause() -> None:
    with pytest.raises(DecodeError) as err:
        InputDecoder(CODEC).decode(0x7A5, bytes(8), 0.0)
    assert isinstance(err.value, RasauvError)
    assert isinstance(err.value, CanDecodeError) and err.value.cause is DropCause.UNKNOWN_ID


# ---------------------------------------------------------------- sending


def test_a_command_beyond_the_vehicles_limits_is_saturated_and_counted() -> None:
    with pair(limits=REMUS) as p:
        p.wire.send(ActuatorCommand(0.0, 2600.0, math.radians(-20.0)))
        (command,) = p.board.poll()
    assert isinstance(command, ActuatorCommand)
    assert command.rpm == 2400.0
    assert command.rudder_rad == pytest.approx(-REMUS.rudder_max_rad, abs=HALF_CENTIDEG)
    assert p.wire.counters["clip.ThrusterCommand"] == 1 and p.wire.counters["clip.RudderCommand"] == 1


def test_a_non_finite_command_is_not_sent() -> None:
    with pair() as p:
        p.wire.send(ActuatorCommand(0.0, math.nan, 0.0))
        assert p.board.poll() == []
    assert p.wire.counters["drop.tx_invalid"] == 1
    assert p.wire.counters["tx.ThrusterCommand"] == 0


def test_a_sensor_value_the_wire_cannot_carry_is_not_published() -> None:
    with pair() as p:
        p.board.publish([AhrsFrame(0.0, 0.0, math.radians(400.0)), DvlFrame(0.0, 1.0, 0.0)])
        (frame,) = p.wire.poll()
    assert isinstance(frame, DvlFrame)
    assert p.board.counters["drop.tx_invalid"] == 1


def test_sending_on_a_closed_wire_counts_and_does_not_raise() -> None:
    with pair() as p:
        p.wire.close()
        p.wire.send(AutonomyHeartbeat(0.0, MissionMode.IDLE, armed=False))
        assert p.wire.poll() == []
    assert p.wire.counters["drop.tx_error"] == 1


# ---------------------------------------------------------------- staleness


def test_actuator_status_age_and_staleness_follow_the_injected_clock() -> None:
    with pair() as p:
        assert p.wire.last_status_t_s is None and p.wire.status_stale
        p.board.publish([ActuatorFrame(0.0, 1000.0, 0.0)])
        p.wire.poll()
        assert p.wire.last_status_t_s == 100.0
        p.clock.t_s = 100.3
        assert p.wire.actuator_status_age_s == pytest.approx(0.3)
        assert not p.wire.status_stale
        p.clock.t_s = 100.6  # status_timeout_s = 0.5
        assert p.wire.status_stale
        p.wire.poll()
        p.wire.poll()
    assert p.wire.counters["timeout.ActuatorStatus"] == 1


# ---------------------------------------------------------------- configuration


def test_a_virtual_bus_config_makes_a_working_wire() -> None:
    config = CanBusConfig(interface="virtual", channel=f"test-{uuid.uuid4().hex}", dbc=str(DEFAULT_DBC))
    clock = FakeClock()
    with CanBoardWire(config, clock) as wire, CanBoardSide(config, clock) as board:
        wire.send(AutonomyHeartbeat(0.0, MissionMode.LOITER, armed=True))
        (heartbeat,) = board.poll()
    assert heartbeat == AutonomyHeartbeat(clock.t_s, MissionMode.LOITER, armed=True)


def test_closing_a_wire_shuts_down_the_bus_it_opened() -> None:
    config = CanBusConfig(interface="virtual", channel=f"test-{uuid.uuid4().hex}")
    with CanBoardWire(config, FakeClock()) as wire:
        bus = wire.bus
    with pytest.raises(can.CanOperationError):
        bus.send(can.Message(arbitration_id=1, data=b"", is_extended_id=False))


def test_a_bus_that_cannot_open_is_a_config_error() -> None:
    config = CanBusConfig(interface="socketcan", channel="rasauv-no-such-can")
    with pytest.raises(ConfigError, match="cannot open interface 'socketcan'"):
        CanBoardWire(config, FakeClock())


# ---------------------------------------------------------------- properties

KNOWN_IDS = [CODEC.frame_id(n) for n in CODEC.message_names]
any_id = st.one_of(st.sampled_from(KNOWN_IDS), st.integers(0, 0x7FF))


@st.composite
def sealed_frames(draw: st.DrawFn) -> tuple[int, bytes]:
    """A known id and random signals with a valid CRC: past the checksum, into the semantic checks."""
    name = draw(st.sampled_from(CODEC.message_names))
    if name == "GpsFix":
        return CODEC.frame_id(name), draw(st.binary(min_size=8, max_size=8))
    return CODEC.frame_id(name), sealed(name, draw(st.binary(min_size=7, max_size=7)))


@given(frames=st.lists(st.tuples(any_id, st.binary(max_size=8), st.booleans()) | sealed_frames(), max_size=20))
@settings(max_examples=150, deadline=None)
def test_arbitrary_frames_into_either_side_never_raise_and_are_each_counted_once(
    frames: list[tuple[int, bytes] | tuple[int, bytes, bool]],
) -> None:
    with pair(limits=REMUS) as p:
        for frame in frames:
            frame_id, data = frame[0], frame[1]
            p.inject(frame_id, data, extended=len(frame) == 3 and bool(frame[2]))
        p.wire.poll()
        p.board.poll()
    assert rx_total(p.wire.counters) == len(frames)
    assert rx_total(p.board.counters) == len(frames)


@given(frame_id=any_id, data=st.binary(max_size=8) | sealed_frames().map(lambda f: f[1]), t_s=st.floats(0, 1e6))
@settings(max_examples=300, deadline=None)
def test_the_decoders_raise_only_decode_errors(frame_id: int, data: bytes, t_s: float) -> None:
    for decoder in (SensorDecoder(CODEC, REMUS), InputDecoder(CODEC, REMUS)):
        try:
            received = decoder.decode(frame_id, data, t_s)
        except CanDecodeError as exc:
            assert isinstance(exc.cause, DropCause)
        else:
            assert received.message in CODEC.message_names


angles = st.floats(-math.pi, math.pi, allow_nan=False).filter(lambda a: a > -math.pi)
sensor_frames: st.SearchStrategy[SensorFrame] = st.one_of(
    st.builds(AhrsFrame, st.just(0.0), angles, st.floats(-math.pi, math.pi)),
    st.builds(DvlFrame, st.just(0.0), st.floats(-10.0, 10.0), st.floats(-10.0, 10.0)),
    st.builds(GpsFrame, st.just(0.0), st.floats(-90.0, 90.0), st.floats(-180.0, 180.0), st.floats(0.0, 655.35)),
    st.floats(0.01, 655.35).flatmap(
        lambda max_m: st.builds(RangeFrame, st.just(0.0), angles, st.none() | st.floats(0.0, max_m), st.just(max_m))
    ),
    st.builds(
        ActuatorFrame,
        st.just(0.0),
        st.floats(-2400.0, 2400.0),
        st.floats(-math.radians(13.6), math.radians(13.6)),
        st.integers(0, 7).map(ActuatorFault),
    ),
    st.builds(DepthStateFrame, st.just(0.0), st.sampled_from(DepthState)),
)
board_inputs: st.SearchStrategy[BoardInput] = st.one_of(
    st.builds(
        ActuatorCommand, st.just(0.0), st.floats(-2400.0, 2400.0), st.floats(-math.radians(13.6), math.radians(13.6))
    ),
    st.builds(DepthRequest, st.just(0.0), st.booleans()),
    st.builds(AutonomyHeartbeat, st.just(0.0), st.sampled_from(MissionMode), st.booleans()),
)


@given(frames=st.lists(sensor_frames, min_size=1, max_size=20))
@settings(max_examples=100, deadline=None)
def test_valid_sensor_frames_round_trip_within_the_quantisation_step(frames: list[SensorFrame]) -> None:
    with pair() as p:
        p.board.publish(frames)
        got = p.wire.poll()
    assert len(got) == len(frames)
    for sent, received in zip(frames, got, strict=True):
        assert_sensor_close(sent, received)


@given(messages=st.lists(board_inputs, min_size=1, max_size=20))
@settings(max_examples=100, deadline=None)
def test_valid_board_inputs_round_trip_within_the_quantisation_step(messages: list[BoardInput]) -> None:
    with pair() as p:
        for message in messages:
            p.wire.send(message)
        got = p.board.poll()
    assert len(got) == len(messages)
    for sent, received in zip(messages, got, strict=True):
        assert_input_close(sent, received)
