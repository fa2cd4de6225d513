"""``rasauv bench wires``: what the vehicle's wires cost, in CPU, bytes and latency.

Four figures, each measured side by side in one run:

- **Codec cost per message type** (us): encode (record -> bytes) and decode
  (bytes -> record, every check included) for each board message over
  MAVLink and over CAN, and for each ground-station message (pymavlink's
  pack and parse; GLOBAL_POSITION_INT includes the geodetic conversion).
  Median of ``repeats`` batches of ``n`` messages.
- **The whole traffic of one vehicle** as a fraction of one core: a lockstep
  run of ``sim_s`` simulated seconds in which an emulated board publishes
  its sensors at their rates, the autonomy's board wire reads them and sends
  a command at 10 Hz, and the ground-station link is ticked at 20 Hz at the
  default telemetry rates with a ground station sending its 1 Hz heartbeat.
  Only the vehicle computer's side is timed (the board's side runs on the
  board), with ``time.process_time``: CPU seconds per simulated second.
- **Ground-station bytes per second** at the default rates, unsigned and signed.
- **Command round trip** over loopback UDP: a ground station sends
  COMMAND_LONG (GET_HOME_POSITION) to a vehicle process serving the link,
  which waits on its socket between ticks as a real-time loop does; the time
  to its COMMAND_ACK, p50 and p99.
"""

from __future__ import annotations

import functools
import math
import multiprocessing
import select
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from multiprocessing.connection import Connection
from typing import Any

from autonomy.metrics import nearest_rank_percentile
from autonomy.parameters import VEHICLE_PARAMETERS
from bridge.board import BoardSideWire, BoardWire, CanBusConfig
from bridge.can.codec import CanCodec, InputDecoder, InputEncoder, SensorDecoder, SensorEncoder
from bridge.can.link import CanBoardSide, CanBoardWire
from bridge.mavlink.board import (
    MavlinkBoardSide,
    MavlinkBoardWire,
    frame_to_message,
    input_to_message,
    message_to_frame,
    message_to_input,
)
from bridge.mavlink.dialect import AUTONOMY_COMPONENT_ID, GCS_COMPONENT_ID, mavlink, new_codec
from bridge.mavlink.gcs import GroundStationLink, VehicleStatus
from bridge.mavlink.mission import MissionGeometry
from bridge.mavlink.params import ParameterStore
from bridge.records import (
    ActuatorCommand,
    ActuatorFrame,
    AhrsFrame,
    AutonomyHeartbeat,
    DvlFrame,
    GpsFrame,
    MissionMode,
    RangeFrame,
    SensorFrame,
)
from bridge.transport import UdpAddress, UdpTransport, memory_pair
from vehicle_model import CurrentField, EmulatedVehicle, EmulatorConfig, VehicleState, World, load_vehicle_params
from vehicle_model.board import EmulatedBoard, actuator_limits

__all__ = ["WiresBenchResult", "run_wires_bench"]

TARGET_CORE_FRACTION = 0.01
"""The goal: all of one vehicle's ground-station and board traffic under 1 % of one core."""
ORIGIN = (41.1850, -8.7060)
VEHICLE_ID = 1


@dataclass(frozen=True)
class CodecCost:
    wire: str
    message: str
    encode_us: float
    decode_us: float
    bytes: int


@dataclass(frozen=True)
class TrafficCost:
    board_wire: str
    cpu_s: float
    sim_s: float
    core_fraction: float
    board_messages_per_s: float
    gcs_bytes_per_s: float


@dataclass(frozen=True)
class WiresBenchResult:
    codecs: tuple[CodecCost, ...]
    traffic: tuple[TrafficCost, ...]
    gcs_bytes_per_s_unsigned: float
    gcs_bytes_per_s_signed: float
    command_rtt_ms_p50: float
    command_rtt_ms_p99: float
    command_round_trips: int
    target_core_fraction: float
    meets_target: bool

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


# ------------------------------------------------------------------ codec costs


def _median_us(batch: Callable[[], None], n: int, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        batch()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) / n * 1e6


_SAMPLE_FRAMES: tuple[SensorFrame, ...] = (
    AhrsFrame(1.0, 0.7, 0.01),
    DvlFrame(1.0, 1.5, -0.02),
    GpsFrame(1.0, 41.18512, -8.70577, 2.0),
    RangeFrame(1.0, 0.3, 42.5, 60.0),
    ActuatorFrame(1.0, 1500.0, 0.05),
)
_SAMPLE_COMMAND = ActuatorCommand(1.0, 1500.0, 0.05)


def _mavlink_board_costs(n: int, repeats: int) -> list[CodecCost]:
    limits = actuator_limits(load_vehicle_params().coefficients)
    tx = new_codec(VEHICLE_ID, 1)
    rx = new_codec(VEHICLE_ID, 191)
    out = []

    def read_frame(msg: Any) -> SensorFrame:
        return message_to_frame(msg, limits, 1.0)

    cases: list[tuple[str, Callable[[], Any], Callable[[Any], Any]]] = [
        (type(f).__name__, functools.partial(frame_to_message, f, limits), read_frame) for f in _SAMPLE_FRAMES
    ]
    cases.append(
        (
            "ActuatorCommand",
            lambda: input_to_message(_SAMPLE_COMMAND, limits, VEHICLE_ID),
            lambda msg: message_to_input(msg, limits, 1.0, VEHICLE_ID),
        )
    )
    for name, make, read in cases:
        packed = make().pack(tx)

        def encode(make: Callable[[], Any] = make) -> None:
            for _ in range(n):
                make().pack(tx)

        def decode(packed: bytes = packed, read: Callable[[Any], Any] = read) -> None:
            for _ in range(n):
                for msg in rx.parse_buffer(packed) or ():
                    read(msg)

        out.append(
            CodecCost(
                "mavlink-board", f"{name} ({make().get_type()})", _median_us(encode, n, repeats),
                _median_us(decode, n, repeats), len(packed),
            )
        )  # fmt: skip
    return out


def _can_costs(n: int, repeats: int) -> list[CodecCost]:
    limits = actuator_limits(load_vehicle_params().coefficients)
    codec = CanCodec.load()
    out = []
    for frame in _SAMPLE_FRAMES:
        encoder = SensorEncoder(codec)
        frames = [encoder.encode(frame) for _ in range(n)]  # counters advance: each decodes as fresh
        per_record = frames[0]

        def encode(frame: SensorFrame = frame) -> None:
            enc = SensorEncoder(codec)
            for _ in range(n):
                enc.encode(frame)

        def decode(frames: list[Any] = frames) -> None:
            dec = SensorDecoder(codec, limits)
            for group in frames:
                for f in group:
                    dec.decode(f.arbitration_id, f.data, 1.0)

        names = "+".join(f.message for f in per_record)
        out.append(
            CodecCost(
                "can", f"{type(frame).__name__} ({names})", _median_us(encode, n, repeats),
                _median_us(decode, n, repeats), sum(len(f.data) for f in per_record),
            )
        )  # fmt: skip
    for record in (_SAMPLE_COMMAND, AutonomyHeartbeat(1.0, MissionMode.A, True)):
        input_encoder = InputEncoder(codec, limits)
        groups = [input_encoder.encode(record) for _ in range(n)]

        def encode_input(record: Any = record) -> None:
            enc = InputEncoder(codec, limits)
            for _ in range(n):
                enc.encode(record)

        def decode_input(groups: list[Any] = groups) -> None:
            dec = InputDecoder(codec, limits)
            for group in groups:
                for f in group:
                    dec.decode(f.arbitration_id, f.data, 1.0)

        names = "+".join(f.message for f in groups[0])
        out.append(
            CodecCost(
                "can", f"{type(record).__name__} ({names})", _median_us(encode_input, n, repeats),
                _median_us(decode_input, n, repeats), sum(len(f.data) for f in groups[0]),
            )
        )  # fmt: skip
    return out


def _gcs_costs(n: int, repeats: int) -> list[CodecCost]:
    tx = new_codec(VEHICLE_ID, AUTONOMY_COMPONENT_ID)
    rx = new_codec(255, GCS_COMPONENT_ID)
    geometry = MissionGeometry(*ORIGIN)

    def global_position() -> Any:
        lat, lon = geometry.to_geodetic(120.0, -35.0)
        return mavlink.MAVLink_global_position_int_message(
            1000, round(lat * 1e7), round(lon * 1e7), -2000, -2000, 150, 10, 0, 9000
        )

    factories: list[tuple[str, Callable[[], Any]]] = [
        ("HEARTBEAT", lambda: mavlink.MAVLink_heartbeat_message(12, 0, 129, 2, 4, 3)),
        ("SYS_STATUS", lambda: mavlink.MAVLink_sys_status_message(0, 0, 0, 200, 16000, -1, -1, 0, 0, 0, 0, 0, 0)),
        ("ATTITUDE", lambda: mavlink.MAVLink_attitude_message(1000, 0.0, 0.0, 0.7, 0.0, 0.0, 0.01)),
        ("GLOBAL_POSITION_INT", global_position),
        (
            "LOCAL_POSITION_NED",
            lambda: mavlink.MAVLink_local_position_ned_message(1000, 120.0, -35.0, 2.0, 1.5, 0.1, 0),
        ),
        ("NAMED_VALUE_FLOAT", lambda: mavlink.MAVLink_named_value_float_message(1000, b"FORM_ERR", 1.25)),
        ("COMMAND_ACK", lambda: mavlink.MAVLink_command_ack_message(400, 0, 0, 0, 255, 190)),
    ]
    out = []
    for name, make in factories:
        packed = make().pack(tx)

        def encode(make: Callable[[], Any] = make) -> None:
            for _ in range(n):
                make().pack(tx)

        def decode(packed: bytes = packed) -> None:
            for _ in range(n):
                rx.parse_buffer(packed)

        out.append(
            CodecCost("mavlink-gcs", name, _median_us(encode, n, repeats), _median_us(decode, n, repeats), len(packed))
        )
    return out


# ------------------------------------------------------------------ the whole traffic


def _status(t_s: float) -> VehicleStatus:
    return VehicleStatus(
        t_s=t_s, mode=MissionMode.A, armed=True, system_status=mavlink.MAV_STATE_ACTIVE, x_m=1.5 * t_s, y_m=2.0,
        psi_rad=0.01, vn_mps=1.5, ve_mps=0.0, depth_m=2.0, position_sigma_m=1.2,
        figures=(("FORM_ERR", 1.1), ("J_STAR", 30.0), ("EKF_SIG", 1.2)),
    )  # fmt: skip


def _gcs_link(clock: Callable[[], float], signed: bool) -> tuple[GroundStationLink, Any, Any]:
    vehicle_end, gcs_end = memory_pair()
    key = bytes(range(32)) if signed else None
    link = GroundStationLink(
        vehicle_end, VEHICLE_ID, *ORIGIN, ParameterStore(VEHICLE_PARAMETERS), clock, lambda: 1.8e9 + clock(), key
    )
    gcs = new_codec(255, GCS_COMPONENT_ID)
    if signed:
        gcs.signing.secret_key = key
        gcs.signing.sign_outgoing = True
        gcs.signing.timestamp = int((1.8e9 - 1420070400) * 1e5)
    return link, gcs, gcs_end


def _traffic(board_wire: str, sim_s: float) -> TrafficCost:
    params = load_vehicle_params()
    limits = actuator_limits(params.coefficients)
    now = [0.0]

    def clock() -> float:
        return now[0]

    wire: BoardWire
    side: BoardSideWire
    if board_wire == "mavlink":
        a, b = memory_pair()
        wire = MavlinkBoardWire(a, VEHICLE_ID, limits, clock)
        side = MavlinkBoardSide(b, VEHICLE_ID, limits, clock)
    else:
        channel = f"rasauv-bench-{id(now)}"
        wire = CanBoardWire(CanBusConfig(interface="virtual", channel=channel), clock, limits=limits)
        side = CanBoardSide(CanBusConfig(interface="virtual", channel=channel), clock, limits=limits)
    emulator = EmulatedVehicle(
        params, EmulatorConfig(*ORIGIN), World.empty(), CurrentField(0.1, 0.0), VehicleState(u_mps=1.5), seed=1
    )
    board = EmulatedBoard(emulator, [side])
    link, gcs, gcs_end = _gcs_link(clock, signed=False)
    cpu = 0.0
    received = 0
    tick_s = 0.05
    steps = round(sim_s / tick_s)
    for k in range(1, steps + 1):
        now[0] = k * tick_s
        board.step(now[0])  # the board's side: not the vehicle computer's cost
        if k % 20 == 0:
            gcs_end.send(gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs))
        t0 = time.process_time()
        received += len(wire.poll())
        if k % 2 == 0:
            wire.send(ActuatorCommand(now[0], 1500.0, 0.02))
        link.update(_status(now[0]))
        cpu += time.process_time() - t0
        gcs_end.receive()
    wire.close()
    board.close()
    return TrafficCost(board_wire, cpu, sim_s, cpu / sim_s, received / sim_s, link.bytes_sent / sim_s)


def _gcs_bytes_per_s(signed: bool, sim_s: float) -> float:
    now = [0.0]
    link, gcs, gcs_end = _gcs_link(lambda: now[0], signed)
    for k in range(1, round(sim_s / 0.05) + 1):
        now[0] = k * 0.05
        if k % 20 == 0:
            gcs_end.send(gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs))
        link.update(_status(now[0]))
        gcs_end.receive()
    return link.bytes_sent / sim_s


# ------------------------------------------------------------------ command round trip


def _serve_gcs(conn: Connection) -> None:
    """The vehicle's side in its own process: tick at 20 Hz, wake early when a datagram arrives."""
    transport = UdpTransport(bind=UdpAddress("127.0.0.1", 0))
    start = time.monotonic()

    def clock() -> float:
        return time.monotonic() - start

    link = GroundStationLink(transport, VEHICLE_ID, *ORIGIN, ParameterStore(VEHICLE_PARAMETERS), clock, time.time)
    conn.send(transport.local_address.port)
    next_tick = 0.0
    while not conn.poll():
        timeout = max(0.0, next_tick - clock())
        ready, _, _ = select.select([transport.fileno()], [], [], timeout)
        link.update(_status(clock()))
        if not ready:
            next_tick = clock() + 0.05
    link.close()


def _command_round_trips(n: int) -> list[float]:
    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_serve_gcs, args=(child,), daemon=True)
    proc.start()
    try:
        port = parent.recv()
        gcs = new_codec(255, GCS_COMPONENT_ID)
        rtts: list[float] = []
        with UdpTransport(bind=UdpAddress("127.0.0.1", 0), peer=UdpAddress("127.0.0.1", port)) as t:
            t.send(gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs))
            time.sleep(0.2)
            t.receive()
            for _ in range(n):
                cmd = gcs.command_long_encode(VEHICLE_ID, 1, mavlink.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0)
                t0 = time.perf_counter()
                t.send(cmd.pack(gcs))
                rtts.append(_wait_for_ack(t, gcs, t0))
                time.sleep(0.01)
        return [r for r in rtts if math.isfinite(r)]
    finally:
        parent.send("stop")
        proc.join(timeout=5)
        if proc.is_alive():
            proc.kill()


def _wait_for_ack(t: UdpTransport, gcs: Any, t0: float, timeout_s: float = 1.0) -> float:
    while time.perf_counter() - t0 < timeout_s:
        select.select([t.fileno()], [], [], 0.01)
        for datagram in t.receive():
            for msg in gcs.parse_buffer(datagram) or ():
                if msg.get_type() == "COMMAND_ACK":
                    return (time.perf_counter() - t0) * 1e3
    return math.inf


def run_wires_bench(quick: bool = False) -> WiresBenchResult:
    n, repeats = (200, 3) if quick else (2000, 5)
    sim_s = 20.0 if quick else 120.0
    codecs = tuple(_mavlink_board_costs(n, repeats) + _can_costs(n, repeats) + _gcs_costs(n, repeats))
    traffic = (_traffic("mavlink", sim_s), _traffic("can", sim_s))
    rtts = _command_round_trips(30 if quick else 300)
    worst = max(t.core_fraction for t in traffic)
    return WiresBenchResult(
        codecs=codecs,
        traffic=traffic,
        gcs_bytes_per_s_unsigned=_gcs_bytes_per_s(False, sim_s),
        gcs_bytes_per_s_signed=_gcs_bytes_per_s(True, sim_s),
        command_rtt_ms_p50=nearest_rank_percentile(rtts, 0.5),
        command_rtt_ms_p99=nearest_rank_percentile(rtts, 0.99),
        command_round_trips=len(rtts),
        target_core_fraction=TARGET_CORE_FRACTION,
        meets_target=worst < TARGET_CORE_FRACTION,
    )
