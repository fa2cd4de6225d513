"""The MAVLink wire to the vehicle's low-level board: both sides, and the pure codec under them.

The mapping (record <-> message, fields, units, rates) is the table in
``docs/wires.md``; this module is its implementation and the docstrings
below only say what the table cannot.

Layers, from the bottom:

* pure codec functions: a record and a pymavlink message object in, the
  other out (:func:`frame_to_message`, :func:`message_to_frame`,
  :func:`input_to_message`, :func:`message_to_input`).  A message that is
  not a valid record raises :class:`BoardDecodeError` (a
  :class:`~bridge.errors.DecodeError`) whose ``cause`` is the counter name.
* :class:`MavlinkBoardWire`, the autonomy's side (:class:`~bridge.board.BoardWire`),
  and :class:`MavlinkBoardSide`, the board's side
  (:class:`~bridge.board.BoardSideWire`), over any
  :class:`~bridge.transport.DatagramTransport`: one MAVLink packet per
  datagram, every datagram parsed on its own, every error counted in
  ``counters`` and dropped, never raised.

The normalisation constants are the vehicle's actuator limits, passed in as
an :class:`ActuatorLimits` (``bridge`` imports nothing above it).  pymavlink is
untyped: its message objects are :data:`MavMessage` (``Any``) and every field
read from one is converted to a Python number at once.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Final, Self, TypeAlias

from bridge.board import MavlinkWireConfig
from bridge.errors import ConfigError, DecodeError, InputError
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
from bridge.transport import DatagramTransport, UdpTransport, parse_udp_address

__all__ = [
    "DEPTH_STATE_CODES",
    "DEPTH_STATE_NAME",
    "FAULT_SHIFT",
    "BoardDecodeError",
    "CommandAck",
    "MavMessage",
    "MavlinkBoardSide",
    "MavlinkBoardWire",
    "board_heartbeat_message",
    "frame_to_message",
    "from_config",
    "input_to_message",
    "message_to_frame",
    "message_to_input",
    "udp_transport",
]

MavMessage: TypeAlias = Any
"""A pymavlink message object (the library is untyped)."""

Clock = Callable[[], float]

DEPTH_STATE_NAME: Final = "DEPTH_ST"
"""NAMED_VALUE_INT name that carries :class:`DepthStateFrame`."""
DEPTH_STATE_CODES: Final[dict[DepthState, int]] = {
    DepthState.SUBMERGED: 0,
    DepthState.SURFACING: 1,
    DepthState.SURFACED: 2,
    DepthState.DIVING: 3,
}
"""Wire value of each depth state; fixed here, so reordering the enum cannot renumber the wire."""
_DEPTH_STATES: Final = {code: state for state, code in DEPTH_STATE_CODES.items()}

FAULT_SHIFT: Final = 16
"""ActuatorFault bits sit at bit 16 and up of ACTUATOR_OUTPUT_STATUS.active (bits 0, 1 = channels in use)."""
_CHANNELS_IN_USE: Final = 0b11
_KNOWN_FAULTS: Final = int(ActuatorFault.THRUSTER | ActuatorFault.RUDDER | ActuatorFault.COMMAND_TIMEOUT)
_THRUSTER_CHANNEL: Final = 0
_RUDDER_CHANNEL: Final = 1
# SET_ACTUATOR_CONTROL_TARGET group 0 has a standard layout (roll, pitch, yaw, throttle, ...):
# the rudder is the yaw control and the propeller the throttle, so a stock mixer drives them.
_YAW_CONTROL: Final = 2
_THROTTLE_CONTROL: Final = 3
_CONTROL_GROUP: Final = 0

_NO_RETURN_MARGIN_CM: Final = 100
"""A beam with no return reports max_distance + 1 m (ArduPilot's 'out of range high' convention)."""
_UINT16_MAX: Final = 0xFFFF
_MAX_VEHICLE_ID: Final = 255
"""A MAVLink system id: COLLISION.id names the vehicle touched by its system id (1..255; 0: an obstacle)."""
_UINT32_MAX: Final = 0xFFFFFFFF
_UINT64_MAX: Final = 0xFFFFFFFFFFFFFFFF
_NORM_TOLERANCE: Final = 1e-6
"""How far past +-1 a received normalised value may be (float32 rounding) before it is out of range."""
_QUAT_TOLERANCE: Final = 1e-3
_HEARTBEAT_PERIOD_S: Final = 1.0
_TWO_PI: Final = 2.0 * math.pi


class BoardDecodeError(DecodeError):
    """A message that is not a valid record; ``cause`` is the ``drop.<cause>`` counter it goes to."""

    def __init__(self, cause: str, detail: str) -> None:
        super().__init__(f"{cause}: {detail}")
        self.cause = cause


@dataclass(frozen=True)
class CommandAck:
    """A COMMAND_ACK the board sent: ``command`` is the MAV_CMD, ``result`` the MAV_RESULT; receiver's time."""

    t_s: float
    command: int
    result: int


# ------------------------------------------------------------------ small conversions


def _clip_unit(x: float) -> float:
    return min(1.0, max(-1.0, x))


def _usec(t_s: float) -> int:
    """A time field in microseconds (uint64); the sender's clock may start below zero, the wire cannot."""
    if not math.isfinite(t_s):
        return 0
    return min(_UINT64_MAX, max(0, round(t_s * 1e6)))


def _msec32(t_s: float) -> int:
    """A time_boot_ms field: uint32, wraps after 49.7 days as MAVLink's does."""
    return (_usec(t_s) // 1000) & _UINT32_MAX


def _wrap_pi(a: float) -> float:
    """:func:`bridge.angles.wrap_pi` of one float, bit for bit, in plain floats (numpy's per-call cost was
    a fifth of encoding a frame); a float32 pi read back lands on +-pi correctly."""
    a = float(a)
    if not math.isfinite(a):
        return math.nan  # numpy's inf - inf
    # + 0.0: numpy's float ceil of (-1, 0) is -0.0, which turns a -0.0 heading into +0.0; math.ceil's int 0 would not
    return a - _TWO_PI * math.ceil((a - math.pi) * (1.0 / _TWO_PI)) + 0.0


def _finite(value: float, what: str) -> float:
    if not math.isfinite(value):
        raise BoardDecodeError("range", f"{what} is not finite ({value})")
    return value


def _unit(value: float, what: str) -> float:
    """A received normalised value: finite and within [-1, 1] (float32 rounding forgiven)."""
    _finite(value, what)
    if abs(value) > 1.0 + _NORM_TOLERANCE:
        raise BoardDecodeError("range", f"{what} = {value} is outside [-1, 1]")
    return _clip_unit(value)


def _nan_array(n: int) -> list[float]:
    return [math.nan] * n


# ------------------------------------------------------------------ board -> autonomy


def frame_to_message(frame: SensorFrame, scale: ActuatorLimits) -> MavMessage:
    """One sensor frame as the MAVLink message the table gives; time fields from ``frame.t_s`` (the board's clock).

    Out-of-range actuator values are clipped to [-1, 1]; a range beyond what
    uint16 centimetres hold is clipped to 655.34 m.
    """
    m = mavlink
    if isinstance(frame, AhrsFrame):
        return m.MAVLink_attitude_message(
            _msec32(frame.t_s), 0.0, 0.0, _wrap_pi(frame.heading_rad), 0.0, 0.0, frame.yaw_rate_radps
        )
    if isinstance(frame, DvlFrame):
        return m.MAVLink_odometry_message(
            _usec(frame.t_s),
            m.MAV_FRAME_LOCAL_FRD,
            m.MAV_FRAME_BODY_FRD,
            math.nan,
            math.nan,
            math.nan,
            _nan_array(4),
            frame.u_ground_mps,
            frame.v_ground_mps,
            math.nan,
            math.nan,
            math.nan,
            math.nan,
            _nan_array(21),
            _nan_array(21),
            0,
            m.MAV_ESTIMATOR_TYPE_UNKNOWN,
            0,
        )
    if isinstance(frame, GpsFrame):
        h_acc_mm = min(_UINT32_MAX, max(1, round(frame.horizontal_std_m * 1000.0)))
        return m.MAVLink_gps_raw_int_message(
            _usec(frame.t_s),
            m.GPS_FIX_TYPE_3D_FIX,
            round(frame.lat_deg * 1e7),
            round(frame.lon_deg * 1e7),
            0,
            _UINT16_MAX,
            _UINT16_MAX,
            _UINT16_MAX,
            _UINT16_MAX,
            255,
            0,
            h_acc_mm,
            0,
            0,
            0,
            0,
        )
    if isinstance(frame, RangeFrame):
        max_cm = min(_UINT16_MAX - 1, max(1, round(frame.max_range_m * 100.0)))
        if frame.range_m is None:
            current_cm = min(_UINT16_MAX, max_cm + _NO_RETURN_MARGIN_CM)
        else:
            current_cm = min(max_cm, max(0, round(frame.range_m * 100.0)))
        half = 0.5 * _wrap_pi(frame.bearing_rel_rad)
        return m.MAVLink_distance_sensor_message(
            _msec32(frame.t_s),
            0,
            max_cm,
            current_cm,
            m.MAV_DISTANCE_SENSOR_ULTRASOUND,
            0,
            m.MAV_SENSOR_ROTATION_CUSTOM,
            255,
            0.0,
            0.0,
            [math.cos(half), 0.0, 0.0, math.sin(half)],
            0,
        )
    if isinstance(frame, ActuatorFrame):
        actuator = [0.0] * 32
        actuator[_THRUSTER_CHANNEL] = _clip_unit(frame.rpm / scale.rpm_max)
        actuator[_RUDDER_CHANNEL] = _clip_unit(frame.rudder_rad / scale.rudder_max_rad)
        active = _CHANNELS_IN_USE | (int(frame.faults) << FAULT_SHIFT)
        return m.MAVLink_actuator_output_status_message(_usec(frame.t_s), active, actuator)
    if isinstance(frame, DepthStateFrame):
        return m.MAVLink_named_value_int_message(
            _msec32(frame.t_s), DEPTH_STATE_NAME.encode("ascii"), DEPTH_STATE_CODES[frame.state]
        )
    if isinstance(frame, ContactFrame):
        # MAV_COLLISION_SRC_MAVLINK_GPS_GLOBAL_INT: the id is the other vehicle's system id; 0, which
        # is never a vehicle's, is an obstacle. The contact is now (time 0); the signed horizontal
        # distance is minus how far in.
        return m.MAVLink_collision_message(
            m.MAV_COLLISION_SRC_MAVLINK_GPS_GLOBAL_INT,
            0 if frame.other_vehicle_id is None else frame.other_vehicle_id,
            m.MAV_COLLISION_ACTION_REPORT,
            m.MAV_COLLISION_THREAT_LEVEL_HIGH,
            0.0,
            0.0,
            -frame.penetration_m,
        )
    raise InputError(f"frame_to_message: not a sensor frame: {type(frame).__name__}")


def message_to_frame(msg: MavMessage, scale: ActuatorLimits, t_s: float) -> SensorFrame:
    """A board message as its sensor frame, stamped ``t_s`` (the receiver's clock).

    Raises :class:`BoardDecodeError` for a message that is not one of the
    table's, or whose fields are out of range.
    """
    kind = str(msg.get_type())
    if kind == "ATTITUDE":
        heading = _finite(float(msg.yaw), "ATTITUDE.yaw")
        if abs(heading) > math.pi + 1e-5:
            raise BoardDecodeError("range", f"ATTITUDE.yaw = {heading} rad is outside [-pi, pi]")
        return AhrsFrame(t_s, _wrap_pi(heading), _finite(float(msg.yawspeed), "ATTITUDE.yawspeed"))
    if kind == "ODOMETRY":
        if int(msg.frame_id) != mavlink.MAV_FRAME_LOCAL_FRD or int(msg.child_frame_id) != mavlink.MAV_FRAME_BODY_FRD:
            raise BoardDecodeError(
                "frame", f"ODOMETRY frames {msg.frame_id}/{msg.child_frame_id}, expected LOCAL_FRD/BODY_FRD"
            )
        return DvlFrame(t_s, _finite(float(msg.vx), "ODOMETRY.vx"), _finite(float(msg.vy), "ODOMETRY.vy"))
    if kind == "GPS_RAW_INT":
        if int(msg.fix_type) < mavlink.GPS_FIX_TYPE_3D_FIX:
            raise BoardDecodeError("no_fix", f"GPS_RAW_INT.fix_type = {msg.fix_type}")
        lat, lon, h_acc = int(msg.lat) * 1e-7, int(msg.lon) * 1e-7, int(msg.h_acc)
        if not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
            raise BoardDecodeError("range", f"GPS_RAW_INT lat/lon = {lat}/{lon} deg")
        if h_acc == 0:
            raise BoardDecodeError("range", "GPS_RAW_INT.h_acc = 0 (unknown accuracy)")
        return GpsFrame(t_s, lat, lon, h_acc / 1000.0)
    if kind == "DISTANCE_SENSOR":
        return _range_frame(msg, t_s)
    if kind == "ACTUATOR_OUTPUT_STATUS":
        active = int(msg.active)
        if active & _CHANNELS_IN_USE != _CHANNELS_IN_USE:
            raise BoardDecodeError("range", f"ACTUATOR_OUTPUT_STATUS.active = {active:#x}: channels 0, 1 not active")
        fault_bits = active >> FAULT_SHIFT
        if fault_bits & ~_KNOWN_FAULTS:
            raise BoardDecodeError("range", f"ACTUATOR_OUTPUT_STATUS unknown fault bits {fault_bits:#x}")
        rpm = _unit(float(msg.actuator[_THRUSTER_CHANNEL]), "actuator[0]") * scale.rpm_max
        rudder = _unit(float(msg.actuator[_RUDDER_CHANNEL]), "actuator[1]") * scale.rudder_max_rad
        return ActuatorFrame(t_s, rpm, rudder, ActuatorFault(fault_bits))
    if kind == "NAMED_VALUE_INT":
        name = msg.name.decode("ascii", "replace") if isinstance(msg.name, bytes) else str(msg.name)
        if name != DEPTH_STATE_NAME:
            raise BoardDecodeError("unexpected", f"NAMED_VALUE_INT {name!r}")
        state = _DEPTH_STATES.get(int(msg.value))
        if state is None:
            raise BoardDecodeError("range", f"{DEPTH_STATE_NAME} = {msg.value}")
        return DepthStateFrame(t_s, state)
    if kind == "COLLISION":
        return _contact_frame(msg, t_s)
    raise BoardDecodeError("unexpected", f"{kind} is not a board frame")


def _contact_frame(msg: MavMessage, t_s: float) -> ContactFrame:
    if int(msg.src) != mavlink.MAV_COLLISION_SRC_MAVLINK_GPS_GLOBAL_INT:
        raise BoardDecodeError("range", f"COLLISION.src = {msg.src}: expected MAVLINK_GPS_GLOBAL_INT")
    other = int(msg.id)
    if other > _MAX_VEHICLE_ID:
        raise BoardDecodeError("range", f"COLLISION.id = {other} is not a system id")
    delta = float(msg.horizontal_minimum_delta)
    if not (math.isfinite(delta) and delta <= 0.0):
        raise BoardDecodeError("range", f"COLLISION.horizontal_minimum_delta = {delta}: a contact is <= 0 m")
    return ContactFrame(t_s, None if other == 0 else other, -delta)


def _range_frame(msg: MavMessage, t_s: float) -> RangeFrame:
    max_cm, current_cm = int(msg.max_distance), int(msg.current_distance)
    if max_cm == 0:
        raise BoardDecodeError("range", "DISTANCE_SENSOR.max_distance = 0")
    orientation = int(msg.orientation)
    if orientation == mavlink.MAV_SENSOR_ROTATION_NONE:
        bearing = 0.0
    elif orientation == mavlink.MAV_SENSOR_ROTATION_CUSTOM:
        w, x, y, z = map(float, msg.quaternion)
        if not (math.isfinite(w) and math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            raise BoardDecodeError("range", "DISTANCE_SENSOR.quaternion is not finite")
        if abs(x) > _QUAT_TOLERANCE or abs(y) > _QUAT_TOLERANCE or abs(math.hypot(w, z) - 1.0) > _QUAT_TOLERANCE:
            raise BoardDecodeError("range", f"DISTANCE_SENSOR.quaternion {(w, x, y, z)} is not a unit rotation about z")
        bearing = _wrap_pi(2.0 * math.atan2(z, w))
    else:
        # The preset yaw rotations are not used: the message's own text calls YAW_90
        # "left-facing", the opposite of a rotation about FRD z; only the quaternion is unambiguous.
        raise BoardDecodeError("frame", f"DISTANCE_SENSOR.orientation = {orientation}")
    range_m = None if current_cm > max_cm else current_cm / 100.0
    return RangeFrame(t_s, bearing, range_m, max_cm / 100.0)


def board_heartbeat_message() -> MavMessage:
    """The board's HEARTBEAT: a submarine with a generic autopilot, active."""
    m = mavlink
    return m.MAVLink_heartbeat_message(m.MAV_TYPE_SUBMARINE, m.MAV_AUTOPILOT_GENERIC, 0, 0, m.MAV_STATE_ACTIVE, 3)


# ------------------------------------------------------------------ autonomy -> board


def input_to_message(message: BoardInput, scale: ActuatorLimits, vehicle_id: int) -> MavMessage:
    """A command, depth request or heartbeat as its MAVLink message, addressed to the board of ``vehicle_id``.

    Actuator values are normalised and clipped to [-1, 1] (callers count the
    clip with :meth:`ActuatorLimits.clips`).
    """
    m = mavlink
    if isinstance(message, ActuatorCommand):
        controls = [0.0] * 8
        controls[_THROTTLE_CONTROL] = _clip_unit(message.rpm / scale.rpm_max)
        controls[_YAW_CONTROL] = _clip_unit(message.rudder_rad / scale.rudder_max_rad)
        return m.MAVLink_set_actuator_control_target_message(
            _usec(message.t_s), _CONTROL_GROUP, vehicle_id, BOARD_COMPONENT_ID, controls
        )
    if isinstance(message, DepthRequest):
        # Altitude 0 m above mean sea level is the surface; NaN ("no value") asks for the board's
        # own mission depth, which is all a planar model's dive can mean.
        altitude = 0.0 if message.surface else math.nan
        return m.MAVLink_command_long_message(
            vehicle_id,
            BOARD_COMPONENT_ID,
            m.MAV_CMD_DO_CHANGE_ALTITUDE,
            0,
            altitude,
            m.MAV_FRAME_GLOBAL,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        )
    if isinstance(message, AutonomyHeartbeat):
        base_mode = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED if message.armed else 0)
        status = m.MAV_STATE_ACTIVE if message.armed else m.MAV_STATE_STANDBY
        return m.MAVLink_heartbeat_message(
            m.MAV_TYPE_ONBOARD_CONTROLLER, m.MAV_AUTOPILOT_INVALID, base_mode, int(message.mode), status, 3
        )
    raise InputError(f"input_to_message: not a board input: {type(message).__name__}")


def message_to_input(msg: MavMessage, scale: ActuatorLimits, t_s: float, vehicle_id: int) -> BoardInput:
    """An autonomy message as its record, stamped ``t_s`` (the receiver's clock).

    Raises :class:`BoardDecodeError`; a COMMAND_LONG that is not
    MAV_CMD_DO_CHANGE_ALTITUDE raises it with cause ``unsupported_command``.
    """
    kind = str(msg.get_type())
    if kind == "SET_ACTUATOR_CONTROL_TARGET":
        _check_target(msg, vehicle_id)
        if int(msg.group_mlx) != _CONTROL_GROUP:
            raise BoardDecodeError("group", f"SET_ACTUATOR_CONTROL_TARGET.group_mlx = {msg.group_mlx}")
        rpm = _unit(float(msg.controls[_THROTTLE_CONTROL]), "controls[3]") * scale.rpm_max
        rudder = _unit(float(msg.controls[_YAW_CONTROL]), "controls[2]") * scale.rudder_max_rad
        return ActuatorCommand(t_s, rpm, rudder)
    if kind == "COMMAND_LONG":
        _check_target(msg, vehicle_id)
        if int(msg.command) != mavlink.MAV_CMD_DO_CHANGE_ALTITUDE:
            raise BoardDecodeError("unsupported_command", f"MAV_CMD {msg.command}")
        altitude = float(msg.param1)
        if math.isnan(altitude):
            return DepthRequest(t_s, surface=False)
        if altitude == 0.0:
            return DepthRequest(t_s, surface=True)
        raise BoardDecodeError("range", f"DO_CHANGE_ALTITUDE to {altitude} m: only 0 (surface) or NaN (dive)")
    if kind == "HEARTBEAT":
        if int(msg.type) != mavlink.MAV_TYPE_ONBOARD_CONTROLLER:
            raise BoardDecodeError("unexpected", f"HEARTBEAT of MAV_TYPE {msg.type}")
        try:
            mode = MissionMode(int(msg.custom_mode))
        except ValueError:
            raise BoardDecodeError("range", f"HEARTBEAT.custom_mode = {msg.custom_mode}") from None
        return AutonomyHeartbeat(t_s, mode, bool(int(msg.base_mode) & mavlink.MAV_MODE_FLAG_SAFETY_ARMED))
    raise BoardDecodeError("unexpected", f"{kind} is not an autonomy message")


def _check_target(msg: MavMessage, vehicle_id: int) -> None:
    target = int(msg.target_system)
    if target not in (0, vehicle_id):
        raise BoardDecodeError("other_target", f"{msg.get_type()} for system {target}")
    component = int(msg.target_component)
    if component not in (0, BOARD_COMPONENT_ID):
        raise BoardDecodeError("other_target", f"{msg.get_type()} for component {component}")


# ------------------------------------------------------------------ the two endpoints


def _bad_data_cause(reason: str) -> str:
    text = reason.lower()
    for needle, cause in (("crc", "crc"), ("prefix", "bad_prefix"), ("length", "length"), ("signature", "signature")):
        if needle in text:
            return cause
    return "bad_data"


class _Endpoint:
    """One MAVLink identity on a datagram transport: encode and send, receive, parse and filter."""

    def __init__(
        self,
        transport: DatagramTransport,
        vehicle_id: int,
        own_component: int,
        peer_component: int,
        scale: ActuatorLimits,
        clock: Clock,
    ) -> None:
        if not 1 <= vehicle_id <= 255:
            raise InputError(f"MAVLink system id (vehicle id) must be in 1..255, got {vehicle_id}")
        self.transport = transport
        self.vehicle_id = vehicle_id
        self.scale = scale
        self.counters: Counter[str] = Counter()
        self._clock = clock
        self._peer_component = peer_component
        self._codec = new_codec(vehicle_id, own_component)

    def _send(self, msg: MavMessage) -> None:
        data = self._codec.pack(msg)
        self._codec.seq = (self._codec.seq + 1) % 256
        self.transport.send(data)
        self.counters[f"tx.{msg.get_type()}"] += 1

    def _messages(self) -> Iterator[tuple[str, MavMessage]]:
        """Every well-formed message from our peer with its type, in order; everything else counted under ``drop.``."""
        for datagram in self.transport.receive():
            for msg in self._parse(datagram):
                kind = str(msg.get_type())
                if kind == "BAD_DATA":
                    self.counters[f"drop.{_bad_data_cause(str(msg.reason))}"] += 1
                elif kind.startswith("UNKNOWN_"):
                    self.counters["drop.unknown_message"] += 1
                elif int(msg.get_srcSystem()) != self.vehicle_id:
                    self.counters["drop.other_system"] += 1
                elif int(msg.get_srcComponent()) != self._peer_component:
                    self.counters["drop.other_component"] += 1
                else:
                    yield kind, msg

    def _parse(self, datagram: bytes) -> list[MavMessage]:
        codec = self._codec
        try:
            out = codec.parse_buffer(datagram) or []
        except Exception:  # pymavlink is third-party code: whatever it raises on bad bytes stays here
            self.counters["drop.parser"] += 1
            out = []
        if codec.buf_len() > 0:
            self.counters["drop.truncated"] += 1
        # A datagram is a whole packet: what it leaves unparsed must not prefix the next one.
        codec.buf = bytearray()
        codec.buf_index = 0
        codec.expected_length = mavlink.HEADER_LEN_V1 + 2
        codec.have_prefix_error = False
        return out

    def close(self) -> None:
        self.transport.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class MavlinkBoardWire(_Endpoint):
    """The autonomy's side of the board's MAVLink wire (a :class:`~bridge.board.BoardWire`).

    Speaks as component ``AUTONOMY_ON_BOARD_WIRE_COMPONENT_ID`` of system
    ``vehicle_id``; accepts only the board (``BOARD_COMPONENT_ID``) of the
    same system.  The board's HEARTBEAT sets :attr:`last_board_heartbeat_s`
    and its COMMAND_ACKs :attr:`last_ack` (both on this side's clock).
    """

    def __init__(self, transport: DatagramTransport, vehicle_id: int, scale: ActuatorLimits, clock: Clock) -> None:
        super().__init__(transport, vehicle_id, AUTONOMY_ON_BOARD_WIRE_COMPONENT_ID, BOARD_COMPONENT_ID, scale, clock)
        self.last_board_heartbeat_s: float | None = None
        self.last_ack: CommandAck | None = None

    @classmethod
    def from_config(
        cls, config: MavlinkWireConfig, vehicle_id: int, scale: ActuatorLimits, clock: Clock
    ) -> MavlinkBoardWire:
        return cls(udp_transport(config), vehicle_id, scale, clock)

    def poll(self) -> list[SensorFrame]:
        frames: list[SensorFrame] = []
        for kind, msg in self._messages():
            now = self._clock()
            if kind == "HEARTBEAT":
                self.last_board_heartbeat_s = now
            elif kind == "COMMAND_ACK":
                self.last_ack = CommandAck(now, int(msg.command), int(msg.result))
            else:
                try:
                    frames.append(message_to_frame(msg, self.scale, now))
                except BoardDecodeError as exc:
                    self.counters[f"drop.{exc.cause}"] += 1
                    continue
            self.counters[f"rx.{kind}"] += 1
        return frames

    def send(self, message: BoardInput) -> None:
        if isinstance(message, ActuatorCommand):
            if not (math.isfinite(message.rpm) and math.isfinite(message.rudder_rad)):
                # NaN survives clipping; the board would refuse it, so it never goes out.
                self.counters["drop.non_finite_command"] += 1
                return
            saturated = self.scale.saturate(message)
            if saturated.rpm != message.rpm:
                self.counters["clip.rpm"] += 1
            if saturated.rudder_rad != message.rudder_rad:
                self.counters["clip.rudder"] += 1
            message = saturated
        self._send(input_to_message(message, self.scale, self.vehicle_id))


class MavlinkBoardSide(_Endpoint):
    """The board's side of its MAVLink wire (a :class:`~bridge.board.BoardSideWire`).

    Speaks as ``BOARD_COMPONENT_ID`` of system ``vehicle_id``; accepts only
    the autonomy (``AUTONOMY_ON_BOARD_WIRE_COMPONENT_ID``) of the same
    system.  Every COMMAND_LONG is answered with a COMMAND_ACK.  ``publish``
    also sends the board's HEARTBEAT, at most once per
    ``heartbeat_period_s`` of this side's clock.
    """

    def __init__(
        self,
        transport: DatagramTransport,
        vehicle_id: int,
        scale: ActuatorLimits,
        clock: Clock,
        heartbeat_period_s: float = _HEARTBEAT_PERIOD_S,
    ) -> None:
        super().__init__(transport, vehicle_id, BOARD_COMPONENT_ID, AUTONOMY_ON_BOARD_WIRE_COMPONENT_ID, scale, clock)
        self.heartbeat_period_s = heartbeat_period_s
        self._last_heartbeat_s: float | None = None

    @classmethod
    def from_config(
        cls, config: MavlinkWireConfig, vehicle_id: int, scale: ActuatorLimits, clock: Clock
    ) -> MavlinkBoardSide:
        return cls(udp_transport(config), vehicle_id, scale, clock)

    def poll(self) -> list[BoardInput]:
        inputs: list[BoardInput] = []
        for kind, msg in self._messages():
            try:
                record = message_to_input(msg, self.scale, self._clock(), self.vehicle_id)
            except BoardDecodeError as exc:
                self.counters[f"drop.{exc.cause}"] += 1
                if kind == "COMMAND_LONG" and exc.cause != "other_target":
                    denied = exc.cause != "unsupported_command"
                    self._ack(msg, mavlink.MAV_RESULT_DENIED if denied else mavlink.MAV_RESULT_UNSUPPORTED)
                continue
            if kind == "COMMAND_LONG":
                self._ack(msg, mavlink.MAV_RESULT_ACCEPTED)
            self.counters[f"rx.{kind}"] += 1
            inputs.append(record)
        return inputs

    def _ack(self, msg: MavMessage, result: int) -> None:
        self._send(
            mavlink.MAVLink_command_ack_message(
                int(msg.command), result, 0, 0, int(msg.get_srcSystem()), int(msg.get_srcComponent())
            )
        )

    def publish(self, frames: Sequence[SensorFrame]) -> None:
        now = self._clock()
        if self._last_heartbeat_s is None or now - self._last_heartbeat_s >= self.heartbeat_period_s:
            self._last_heartbeat_s = now
            self._send(board_heartbeat_message())
        for frame in frames:
            self._send(frame_to_message(frame, self.scale))


# ------------------------------------------------------------------ configuration


def udp_transport(config: MavlinkWireConfig) -> UdpTransport:
    """The UDP transport a ``[board.mavlink]`` section describes (a ConfigError names the bad key)."""
    bind = parse_udp_address(config.bind, "board.mavlink.bind") if config.bind is not None else None
    peer = parse_udp_address(config.peer, "board.mavlink.peer") if config.peer is not None else None
    if bind is None and peer is None:
        raise ConfigError("board.mavlink: give bind, peer, or both")
    return UdpTransport(bind=bind, peer=peer)


def from_config(config: MavlinkWireConfig, vehicle_id: int, scale: ActuatorLimits, clock: Clock) -> MavlinkBoardWire:
    """The autonomy's side of the board's MAVLink wire, on the UDP addresses of ``config``."""
    return MavlinkBoardWire.from_config(config, vehicle_id, scale, clock)
