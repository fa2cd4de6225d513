"""The vehicle's MAVLink 2 link to a standard ground station (QGroundControl, MAVProxy).

One object, one call per tick of the vehicle loop::

    events = link.update(status)   # parse what arrived, answer, send what is due

The vehicle appears as ``MAV_TYPE_SUBMARINE`` / ``MAV_AUTOPILOT_GENERIC``
with system id = vehicle id and component ``MAV_COMP_ID_AUTOPILOT1``; its
mission mode (:class:`~bridge.records.MissionMode`) is the HEARTBEAT's
``custom_mode``.  Out: HEARTBEAT (1 Hz, fixed), SYS_STATUS, ATTITUDE,
GLOBAL_POSITION_INT, LOCAL_POSITION_NED, HOME_POSITION, MISSION_CURRENT,
NAMED_VALUE_FLOAT at :class:`TelemetryRates` (changeable with
MAV_CMD_SET_MESSAGE_INTERVAL), STATUSTEXT for mode and arming changes and
whatever the vehicle passes to :meth:`~GroundStationLink.say`.  In: the mission
protocol (:mod:`bridge.mavlink.mission`), the parameter protocol
(:mod:`bridge.mavlink.params`), COMMAND_LONG and COMMAND_INT, each answered
by one COMMAND_ACK.

Whether a command is accepted is decided here, from the last
:class:`VehicleStatus` the vehicle gave and the stored mission, by the rules
below; an accepted command becomes an event, which the vehicle acts on in
the same tick (the next status shows the result):

=============================== ================================================================
command                         result
=============================== ================================================================
COMPONENT_ARM_DISARM p1=1       ACCEPTED (ArmChanged(True) unless armed); TEMPORARILY_REJECTED
                                if system_status is CRITICAL or EMERGENCY
COMPONENT_ARM_DISARM p1=0       ACCEPTED (ArmChanged(False) if armed); TEMPORARILY_REJECTED
                                while a mission runs unless p2 = 21196 (force, as ArduPilot)
MISSION_START                   DENIED with no mission; TEMPORARILY_REJECTED disarmed; while a
                                mission runs: ACCEPTED, ResumeRequested in an operator's hold
                                (``VehicleStatus.operator_hold``), else TEMPORARILY_REJECTED;
                                else ACCEPTED, MissionStartRequested
DO_SET_MODE                     p1 must carry MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and p2 be IDLE,
                                LOITER, RECOVERY or ABORT (A-D are the automaton's own): ACCEPTED,
                                ModeRequested (none for the mode it is in, but for LOITER until
                                the operator's hold is on); else DENIED
NAV_RETURN_TO_LAUNCH            ACCEPTED, AbortRequested (abort and surface)
GET_HOME_POSITION               ACCEPTED and HOME_POSITION; FAILED with no home
SET_MESSAGE_INTERVAL            ACCEPTED for a telemetry message, interval -1 (off), 0 (default)
                                or >= 20 ms; DENIED otherwise (HEARTBEAT stays at 1 Hz)
GET_MESSAGE_INTERVAL            ACCEPTED and MESSAGE_INTERVAL; DENIED for a message we do not send
REQUEST_MESSAGE                 ACCEPTED and the message once; DENIED for one we cannot send
REQUEST_AUTOPILOT_CAPABILITIES  ACCEPTED and AUTOPILOT_VERSION
anything else                   UNSUPPORTED
=============================== ================================================================

A COMMAND_LONG repeated with a higher ``confirmation`` (the ground
station's retransmission after a lost ACK) is acked again with the first
answer and raises no second event.

Messages addressed to another system id (or to a component other than ours
or 0) are ignored and counted; undecodable bytes are counted by cause, and
nothing received ever raises.  ``counters`` holds ``rx.<MSG>``,
``tx.<MSG>``, ``drop.<cause>`` (a frame thrown away), ``command.<result>``,
``mission.<what>`` and ``param.<what>`` (protocol outcomes); ``bytes_sent``
what went out.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Self, TypeAlias

from pydantic import Field, model_validator

from bridge.angles import wrap_pi
from bridge.mavlink.dialect import AUTONOMY_COMPONENT_ID, mavlink, new_codec
from bridge.mavlink.mission import (
    Mission,
    MissionCleared,
    MissionGeometry,
    MissionProtocol,
    MissionReplaced,
    MissionRules,
)
from bridge.mavlink.params import ParameterChanged, ParameterStore, ParamProtocol
from bridge.mavlink.signing import Signing, load_signing_key
from bridge.records import MissionMode
from bridge.tomlconfig import FileSection
from bridge.transport import DatagramTransport, UdpTransport, parse_udp_address

__all__ = [
    "AbortRequested",
    "ArmChanged",
    "GcsEvent",
    "GcsLinkConfig",
    "GroundStationLink",
    "MissionCleared",
    "MissionReplaced",
    "MissionStartRequested",
    "ModeRequested",
    "ParameterChanged",
    "ResumeRequested",
    "TelemetryRates",
    "VehicleStatus",
]

MavMessage: TypeAlias = Any  # pymavlink is untyped

RUNNING_MODES = frozenset({MissionMode.LOITER, MissionMode.A, MissionMode.B, MissionMode.C, MissionMode.D})
"""A mission is running: uploads and clears are refused, disarming needs force."""
OPERATOR_MODES = frozenset({MissionMode.IDLE, MissionMode.LOITER, MissionMode.RECOVERY, MissionMode.ABORT})
"""The modes DO_SET_MODE may ask for."""
FORCE_DISARM = 21196
MIN_INTERVAL_US = 20_000
_UINT16_MAX = 65535
_STATUSTEXT_CHUNK = 50
_MAX_STATUSTEXT_CHUNKS = 4
_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 255  # 0.1.0, FIRMWARE_VERSION_TYPE_OFFICIAL
_CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
_SENSORS = mavlink.MAV_SYS_STATUS_AHRS | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS

_MSG_ID = {
    "HEARTBEAT": mavlink.MAVLINK_MSG_ID_HEARTBEAT,
    "SYS_STATUS": mavlink.MAVLINK_MSG_ID_SYS_STATUS,
    "ATTITUDE": mavlink.MAVLINK_MSG_ID_ATTITUDE,
    "GLOBAL_POSITION_INT": mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "LOCAL_POSITION_NED": mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "MISSION_CURRENT": mavlink.MAVLINK_MSG_ID_MISSION_CURRENT,
    "HOME_POSITION": mavlink.MAVLINK_MSG_ID_HOME_POSITION,
    "NAMED_VALUE_FLOAT": mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT,
}
_PARAM_MESSAGES = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"})
_MISSION_MESSAGES = frozenset(
    {
        "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT",
        "MISSION_REQUEST", "MISSION_CLEAR_ALL", "MISSION_ACK",
    }
)  # fmt: skip

Rate = Annotated[float, Field(ge=0.0, le=50.0)]


class TelemetryRates(FileSection):
    """Default rates of the streamed messages, in Hz (0: off). HEARTBEAT is always 1 Hz."""

    sys_status_hz: Rate = 1.0
    attitude_hz: Rate = 4.0
    global_position_int_hz: Rate = 2.0
    local_position_ned_hz: Rate = 2.0
    mission_current_hz: Rate = 1.0
    home_position_hz: Rate = 0.2
    named_value_float_hz: Rate = 1.0

    def by_message(self) -> dict[int, float]:
        return {
            _MSG_ID["SYS_STATUS"]: self.sys_status_hz,
            _MSG_ID["ATTITUDE"]: self.attitude_hz,
            _MSG_ID["GLOBAL_POSITION_INT"]: self.global_position_int_hz,
            _MSG_ID["LOCAL_POSITION_NED"]: self.local_position_ned_hz,
            _MSG_ID["MISSION_CURRENT"]: self.mission_current_hz,
            _MSG_ID["HOME_POSITION"]: self.home_position_hz,
            _MSG_ID["NAMED_VALUE_FLOAT"]: self.named_value_float_hz,
        }


class GcsLinkConfig(FileSection):
    """``[gcs]`` of a vehicle config: UDP addresses as HOST:PORT, the signing key file, the rates.

    ``peer`` is where telemetry goes (a ground station listening there, as
    MAVProxy's ``--master=udp:0.0.0.0:14550`` does); ``bind`` where we listen
    (then, without a peer, we answer whoever spoke last, for MAVProxy's
    ``--master=udpout:HOST:PORT``).  At least one is required (TOML has no
    null, so neither has a default a file would have to unset).
    """

    bind: str | None = None
    peer: str | None = None
    signing_key_file: str | None = None
    """A key file (see :mod:`bridge.mavlink.signing`); relative paths are relative to the config's directory."""
    signing_link_id: Annotated[int, Field(ge=0, le=255)] = 0
    rates: TelemetryRates = TelemetryRates()

    @model_validator(mode="after")
    def _an_address(self) -> GcsLinkConfig:
        if self.bind is None and self.peer is None:
            raise ValueError("give bind, peer, or both")
        for what in ("bind", "peer"):
            text = getattr(self, what)
            if text is not None:
                parse_udp_address(text, f"gcs.{what}")
        return self


@dataclass(frozen=True)
class VehicleStatus:
    """What the vehicle tells the ground station each tick.

    Pose and velocity in the local NED frame of the mission origin: ``x_m``
    north, ``y_m`` east, ``psi_rad`` heading clockwise from north,
    ``vn_mps``/``ve_mps`` velocity over ground, ``yaw_rate_radps``;
    ``depth_m`` positive down.  ``system_status`` is a MAV_STATE.
    ``figures`` are NAMED_VALUE_FLOAT (name of at most 10 ASCII characters,
    value), e.g. ``(("FORM_ERR", 1.2), ("J_STAR", 30.0), ("EKF_SIG", 2.1))``.
    ``home_ned_m`` is the home position (None: not known).
    """

    t_s: float
    mode: MissionMode
    armed: bool
    system_status: int = mavlink.MAV_STATE_STANDBY
    x_m: float = 0.0
    y_m: float = 0.0
    psi_rad: float = 0.0
    vn_mps: float = 0.0
    ve_mps: float = 0.0
    yaw_rate_radps: float = 0.0
    depth_m: float = 0.0
    position_sigma_m: float = 0.0
    mission_seq: int = 0
    figures: tuple[tuple[str, float], ...] = ()
    home_ned_m: tuple[float, float] | None = (0.0, 0.0)
    estimator_healthy: bool = True
    battery_fraction: float | None = None
    operator_hold: bool = False
    """The running mission is held where it is at the operator's word (DO_SET_MODE LOITER): MISSION_START
    releases it.  False in any other LOITER (the start's assembly, a wait for a surfaced neighbour, a
    lost link's hold), where there is nothing of the operator's to release."""


@dataclass(frozen=True)
class ArmChanged:
    armed: bool


@dataclass(frozen=True)
class MissionStartRequested:
    pass


@dataclass(frozen=True)
class ResumeRequested:
    """MISSION_START during the mission, in the operator's hold: release it (the automaton's OPERATOR_RESUME)."""


@dataclass(frozen=True)
class ModeRequested:
    mode: MissionMode


@dataclass(frozen=True)
class AbortRequested:
    """NAV_RETURN_TO_LAUNCH: abort the mission and surface."""


GcsEvent: TypeAlias = (
    MissionReplaced
    | MissionCleared
    | ArmChanged
    | MissionStartRequested
    | ResumeRequested
    | ModeRequested
    | AbortRequested
    | ParameterChanged
)


@dataclass
class _Stream:
    interval_s: float | None  # None: off
    default_s: float | None
    next_s: float = field(default=0.0)


def _interval(hz: float) -> float | None:
    return 1.0 / hz if hz > 0.0 else None


def _clamp_int(value: float, lo: int, hi: int) -> int:
    if not math.isfinite(value):
        return 0
    return max(lo, min(hi, round(value)))


class GroundStationLink:
    """The vehicle's end of the ground-station link (see the module docstring).

    ``clock`` is the vehicle's monotonic clock in s (rates, timeouts);
    ``wall_clock_s`` UTC seconds since the Unix epoch (signing timestamps
    only).  With ``signing_key`` (32 bytes) every frame out is signed and
    every frame in must be.
    """

    def __init__(
        self,
        transport: DatagramTransport,
        vehicle_id: int,
        origin_lat_deg: float,
        origin_lon_deg: float,
        params: ParameterStore,
        clock: Callable[[], float],
        wall_clock_s: Callable[[], float],
        signing_key: bytes | None = None,
        rates: TelemetryRates | None = None,
        signing_link_id: int = 0,
        mission_rules: MissionRules | None = None,
    ) -> None:
        self.vehicle_id = vehicle_id
        self.counters: Counter[str] = Counter()
        self.bytes_sent = 0
        self._transport = transport
        self._clock = clock
        self._codec = new_codec(vehicle_id, AUTONOMY_COMPONENT_ID)
        self._signing = Signing(self._codec, signing_key, wall_clock_s, signing_link_id) if signing_key else None
        self.geometry = MissionGeometry(origin_lat_deg, origin_lon_deg)
        self._missions = MissionProtocol(
            vehicle_id, AUTONOMY_COMPONENT_ID, self.geometry, mission_rules, self._locked, self.counters
        )
        self.params = params
        self._params = ParamProtocol(params, self.counters)
        self._events: list[GcsEvent] = []
        params.add_listener(self._on_parameter_changed)
        hz = (rates or TelemetryRates()).by_message()
        self._streams = {msg_id: _Stream(_interval(rate), _interval(rate)) for msg_id, rate in hz.items()}
        self._heartbeat_next_s: float | None = None
        self._status: VehicleStatus | None = None
        self._statustext_id = 0
        self._last_command: tuple[tuple[int, int], int, tuple[float, ...], int] | None = None
        self.gcs_last_heard_s: float | None = None

    # -- construction from a config ------------------------------------------------------

    @classmethod
    def from_config(
        cls,
        config: GcsLinkConfig,
        *,
        vehicle_id: int,
        origin_lat_deg: float,
        origin_lon_deg: float,
        params: ParameterStore,
        clock: Callable[[], float],
        wall_clock_s: Callable[[], float],
        base_dir: Path | None = None,
    ) -> GroundStationLink:
        """A link on UDP as ``config`` says; ConfigError for a bad address or key file."""
        key = None
        if config.signing_key_file is not None:
            path = Path(config.signing_key_file)
            if not path.is_absolute() and base_dir is not None:
                path = base_dir / path
            key = load_signing_key(path)
        bind = parse_udp_address(config.bind, "gcs.bind") if config.bind is not None else None
        peer = parse_udp_address(config.peer, "gcs.peer") if config.peer is not None else None
        transport = UdpTransport(bind=bind, peer=peer)
        return cls(
            transport, vehicle_id, origin_lat_deg, origin_lon_deg, params, clock, wall_clock_s,
            signing_key=key, rates=config.rates, signing_link_id=config.signing_link_id,
        )  # fmt: skip

    # -- the public surface --------------------------------------------------------------

    @property
    def signed(self) -> bool:
        """Whether this link signs what it sends and refuses what is not signed with its key."""
        return self._signing is not None

    @property
    def mission(self) -> Mission | None:
        """The stored mission (None: none uploaded, or cleared)."""
        return self._missions.mission

    @property
    def transport(self) -> DatagramTransport:
        return self._transport

    def load_mission(self, mission: Mission | None) -> None:
        """Hold ``mission`` as the stored one, without an event: one the vehicle had before this link.

        Its mission file, or an upload it persisted before a restart
        (:func:`bridge.mavlink.mission.waypoint_mission` builds one): from now on
        a ground station downloads it and may start it, as if it had uploaded it.
        None: no mission (MISSION_START is then denied).  An upload in progress
        is left to finish (and then replaces this one).
        """
        self._missions.mission = mission

    def update(self, status: VehicleStatus) -> list[GcsEvent]:
        """Parse what arrived, answer it, send what is due; the events of this tick, oldest first."""
        now = self._clock()
        if self._signing is not None:
            self._signing.refresh()
        self._announce_changes(status)
        self._status = status
        for msg in self._receive():
            self._dispatch(msg, status, now)
        for reply in self._missions.tick(now):
            self._send(reply)
        self._events.extend(self._missions.take_events())
        self._send_due(status, now)
        events, self._events = self._events, []
        return events

    def say(self, severity: int, text: str) -> None:
        """Send a STATUSTEXT now (severity a MAV_SEVERITY; text ASCII, split in chunks of 50, at most 200)."""
        data = text.encode("ascii", errors="replace")[: _STATUSTEXT_CHUNK * _MAX_STATUSTEXT_CHUNKS]
        if len(data) <= _STATUSTEXT_CHUNK:
            self._send(mavlink.MAVLink_statustext_message(severity, data, 0, 0))
            return
        self._statustext_id = self._statustext_id % _UINT16_MAX + 1
        for seq, start in enumerate(range(0, len(data), _STATUSTEXT_CHUNK)):
            chunk = data[start : start + _STATUSTEXT_CHUNK]
            self._send(mavlink.MAVLink_statustext_message(severity, chunk, self._statustext_id, seq))

    def set_message_rate(self, msg_id: int, hz: float) -> None:
        """Stream a telemetry message at ``hz`` (0: off); ValueError for a message we do not stream."""
        stream = self._streams.get(msg_id)
        if stream is None or not (math.isfinite(hz) and 0.0 <= hz <= 1e6 / MIN_INTERVAL_US):
            raise ValueError(f"cannot stream message {msg_id} at {hz} Hz")
        stream.interval_s = _interval(hz)
        stream.next_s = self._clock()

    def message_interval_s(self, msg_id: int) -> float | None:
        """The current interval of a message (None: off); KeyError if not a message we stream."""
        if msg_id == _MSG_ID["HEARTBEAT"]:
            return 1.0
        return self._streams[msg_id].interval_s

    def close(self) -> None:
        self._transport.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _on_parameter_changed(self, event: ParameterChanged) -> None:
        # a method, not self._events.append: update() swaps the list each tick
        self._events.append(event)

    # -- receiving -----------------------------------------------------------------------

    def _receive(self) -> list[MavMessage]:
        out: list[MavMessage] = []
        for datagram in self._transport.receive():
            try:
                messages = self._codec.parse_buffer(datagram) or []
            except Exception:  # pymavlink's robust parser still raises on some inputs: never into the loop
                self.counters["drop.decode_error"] += 1
                messages = []
            self._reset_partial()
            out.extend(m for m in messages if self._accepted(m))
        return out

    def _reset_partial(self) -> None:
        # a datagram carries whole frames: a truncated tail must not prefix the next datagram
        codec = self._codec
        if codec.buf_len() > 0:
            self.counters["drop.truncated"] += 1
        codec.buf = bytearray()
        codec.buf_index = 0
        codec.expected_length = mavlink.HEADER_LEN_V1 + 2
        codec.have_prefix_error = False

    def _accepted(self, msg: MavMessage) -> bool:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            if reason == "Invalid signature" and self._signing is not None:
                self.counters[f"drop.{self._signing.rejection_cause(msg.data)}"] += 1
            else:
                self.counters["drop.bad_data"] += 1
            return False
        if kind == "UNKNOWN" or kind.startswith("UNKNOWN_"):
            self.counters["drop.unknown_message"] += 1
            return False
        self.counters[f"rx.{kind}"] += 1
        target_system = getattr(msg, "target_system", None)
        if target_system is not None and target_system != self.vehicle_id:
            self.counters["drop.not_for_us"] += 1
            return False
        target_component = getattr(msg, "target_component", None)
        if target_component is not None and target_component not in (0, AUTONOMY_COMPONENT_ID):
            self.counters["drop.not_for_us"] += 1
            return False
        return True

    def _dispatch(self, msg: MavMessage, status: VehicleStatus, now: float) -> None:
        kind = msg.get_type()
        src = (int(msg.get_srcSystem()), int(msg.get_srcComponent()))
        if kind == "HEARTBEAT":
            if int(msg.type) == mavlink.MAV_TYPE_GCS:
                self.gcs_last_heard_s = now
        elif kind in _MISSION_MESSAGES:
            for reply in self._missions.handle(msg, src, now):
                self._send(reply)
            self._events.extend(self._missions.take_events())
        elif kind in _PARAM_MESSAGES:
            replies, refusals = self._params.handle(msg)
            for reply in replies:
                self._send(reply)
            for text in refusals:
                self.say(mavlink.MAV_SEVERITY_WARNING, text)
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._on_command(msg, kind, src, status)
        elif kind == "SETUP_SIGNING":
            self.counters["drop.setup_signing_ignored"] += 1  # the key comes from the key file only

    # -- commands ------------------------------------------------------------------------

    def _on_command(self, msg: MavMessage, kind: str, src: tuple[int, int], status: VehicleStatus) -> None:
        command = int(msg.command)
        if kind == "COMMAND_LONG":
            params = tuple(float(getattr(msg, f"param{i}")) for i in range(1, 8))
            confirmation = int(msg.confirmation)
        else:
            params = (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4),
                      float(msg.x), float(msg.y), float(msg.z))  # fmt: skip
            confirmation = 0
        last = self._last_command
        if confirmation > 0 and last is not None and last[:3] == (src, command, params):
            self.counters["command.repeat"] += 1
            self._ack(command, last[3], src)
            return
        result, events, extra = self._decide(command, params, status)
        self._last_command = (src, command, params, result)
        self.counters[f"command.{_result_name(result)}"] += 1
        self._ack(command, result, src)
        for message in extra:
            self._send(message)
        self._events.extend(events)

    def _ack(self, command: int, result: int, src: tuple[int, int]) -> None:
        self._send(mavlink.MAVLink_command_ack_message(command, result, 0, 0, src[0], src[1]))

    def _decide(
        self, command: int, p: tuple[float, ...], status: VehicleStatus
    ) -> tuple[int, list[GcsEvent], list[MavMessage]]:
        accepted = mavlink.MAV_RESULT_ACCEPTED
        if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm(p, status)
        if command == mavlink.MAV_CMD_MISSION_START:
            if self.mission is None:
                return mavlink.MAV_RESULT_DENIED, [], []
            return self._mission_start(status)
        if command == mavlink.MAV_CMD_DO_SET_MODE:
            return self._set_mode(p, status)
        if command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return accepted, [AbortRequested()], []
        if command == mavlink.MAV_CMD_GET_HOME_POSITION:
            home = self._home_position(status)
            return (accepted, [], home) if home else (mavlink.MAV_RESULT_FAILED, [], [])
        if command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(p[0], p[1]), [], []
        if command == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            return self._get_interval(p[0])
        if command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            messages = self._requestable(p[0], status)
            return (accepted, [], messages) if messages else (mavlink.MAV_RESULT_DENIED, [], [])
        if command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return accepted, [], [self._autopilot_version()]
        return mavlink.MAV_RESULT_UNSUPPORTED, [], []

    def _mission_start(self, status: VehicleStatus) -> tuple[int, list[GcsEvent], list[MavMessage]]:
        """Start a mission, or, during one, release the operator's hold (the only start a running mission has)."""
        if not status.armed:
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, [], []
        if status.mode in RUNNING_MODES:
            if status.operator_hold:
                return mavlink.MAV_RESULT_ACCEPTED, [ResumeRequested()], []
            # Running and not held: nothing to start or release now (it may be, once the operator holds it).
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, [], []
        return mavlink.MAV_RESULT_ACCEPTED, [MissionStartRequested()], []

    def _arm(self, p: tuple[float, ...], status: VehicleStatus) -> tuple[int, list[GcsEvent], list[MavMessage]]:
        if p[0] == 1.0:
            if status.system_status in (mavlink.MAV_STATE_CRITICAL, mavlink.MAV_STATE_EMERGENCY):
                return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, [], []
            return mavlink.MAV_RESULT_ACCEPTED, [] if status.armed else [ArmChanged(True)], []
        if p[0] == 0.0:
            if status.mode in RUNNING_MODES and round(p[1]) != FORCE_DISARM:
                return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, [], []
            return mavlink.MAV_RESULT_ACCEPTED, [ArmChanged(False)] if status.armed else [], []
        return mavlink.MAV_RESULT_DENIED, [], []

    def _set_mode(self, p: tuple[float, ...], status: VehicleStatus) -> tuple[int, list[GcsEvent], list[MavMessage]]:
        base_mode, custom = p[0], p[1]
        if not (math.isfinite(base_mode) and int(base_mode) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return mavlink.MAV_RESULT_DENIED, [], []
        if not (math.isfinite(custom) and custom == int(custom)) or int(custom) not in {
            m.value for m in OPERATOR_MODES
        }:
            return mavlink.MAV_RESULT_DENIED, [], []
        mode = MissionMode(int(custom))
        # LOITER in a LOITER not yet held (the start's assembly, a wait for a surfaced neighbour) is not a
        # no-op: it puts the operator's hold on, which only the operator's MISSION_START then releases.
        already = mode == status.mode and (mode is not MissionMode.LOITER or status.operator_hold)
        return mavlink.MAV_RESULT_ACCEPTED, [] if already else [ModeRequested(mode)], []

    def _set_interval(self, msg_id_f: float, interval_us: float) -> int:
        if not (math.isfinite(msg_id_f) and math.isfinite(interval_us)):
            return int(mavlink.MAV_RESULT_DENIED)
        stream = self._streams.get(int(msg_id_f))
        if stream is None or (interval_us > 0 and interval_us < MIN_INTERVAL_US) or interval_us < -1:
            return int(mavlink.MAV_RESULT_DENIED)
        if interval_us == -1:
            stream.interval_s = None
        elif interval_us == 0:
            stream.interval_s = stream.default_s
        else:
            stream.interval_s = interval_us * 1e-6
        stream.next_s = self._clock()
        return int(mavlink.MAV_RESULT_ACCEPTED)

    def _get_interval(self, msg_id_f: float) -> tuple[int, list[GcsEvent], list[MavMessage]]:
        msg_id = int(msg_id_f) if math.isfinite(msg_id_f) else -1
        if msg_id != _MSG_ID["HEARTBEAT"] and msg_id not in self._streams:
            return mavlink.MAV_RESULT_DENIED, [], []
        interval = self.message_interval_s(msg_id)
        interval_us = -1 if interval is None else round(interval * 1e6)
        return mavlink.MAV_RESULT_ACCEPTED, [], [mavlink.MAVLink_message_interval_message(msg_id, interval_us)]

    def _requestable(self, msg_id_f: float, status: VehicleStatus) -> list[MavMessage]:
        if not math.isfinite(msg_id_f):
            return []
        msg_id = int(msg_id_f)
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return [self._autopilot_version()]
        return self._build(msg_id, status)

    def _locked(self) -> bool:
        status = self._status
        return status is not None and status.armed and status.mode in RUNNING_MODES

    # -- sending -------------------------------------------------------------------------

    def _send(self, msg: MavMessage) -> None:
        try:
            data = msg.pack(self._codec)
        except Exception:  # a value out of its field's range: a bug of ours, counted, not raised into the loop
            self.counters[f"drop.encode.{msg.get_type()}"] += 1
            return
        self._codec.seq = (self._codec.seq + 1) % 256
        self._transport.send(data)
        self.bytes_sent += len(data)
        self.counters[f"tx.{msg.get_type()}"] += 1

    def _announce_changes(self, status: VehicleStatus) -> None:
        previous = self._status
        if previous is None:
            return
        if status.mode != previous.mode:
            self.say(mavlink.MAV_SEVERITY_INFO, f"mode {previous.mode.name} -> {status.mode.name}")
        if status.armed != previous.armed:
            self.say(mavlink.MAV_SEVERITY_INFO, "armed" if status.armed else "disarmed")

    def _send_due(self, status: VehicleStatus, now: float) -> None:
        if self._heartbeat_next_s is None or now >= self._heartbeat_next_s:
            self._send(self._heartbeat(status))
            self._heartbeat_next_s = _next_due(self._heartbeat_next_s, now, 1.0)
        for msg_id, stream in self._streams.items():
            if stream.interval_s is None or now < stream.next_s:
                continue
            for message in self._build(msg_id, status):
                self._send(message)
            stream.next_s = _next_due(stream.next_s, now, stream.interval_s)

    def _build(self, msg_id: int, status: VehicleStatus) -> list[MavMessage]:
        builders: dict[int, Callable[[VehicleStatus], list[MavMessage]]] = {
            _MSG_ID["HEARTBEAT"]: lambda s: [self._heartbeat(s)],
            _MSG_ID["SYS_STATUS"]: lambda s: [self._sys_status(s)],
            _MSG_ID["ATTITUDE"]: lambda s: [self._attitude(s)],
            _MSG_ID["GLOBAL_POSITION_INT"]: lambda s: [self._global_position(s)],
            _MSG_ID["LOCAL_POSITION_NED"]: lambda s: [self._local_position(s)],
            _MSG_ID["MISSION_CURRENT"]: lambda s: [self._mission_current(s)],
            _MSG_ID["HOME_POSITION"]: self._home_position,
            _MSG_ID["NAMED_VALUE_FLOAT"]: self._named_values,
        }
        builder = builders.get(msg_id)
        return builder(status) if builder is not None else []

    def _heartbeat(self, s: VehicleStatus) -> MavMessage:
        base_mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if s.armed:
            base_mode |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC, base_mode, int(s.mode), s.system_status, 3
        )

    def _sys_status(self, s: VehicleStatus) -> MavMessage:
        health = _SENSORS if s.estimator_healthy else _SENSORS & ~mavlink.MAV_SYS_STATUS_AHRS
        remaining = -1 if s.battery_fraction is None else _clamp_int(100.0 * s.battery_fraction, 0, 100)
        errors = sum(n for k, n in self.counters.items() if k.startswith("drop.")) % (_UINT16_MAX + 1)
        return mavlink.MAVLink_sys_status_message(
            _SENSORS, _SENSORS, health, 0, _UINT16_MAX, -1, remaining, 0, errors, 0, 0, 0, 0, 0, 0, 0
        )

    def _attitude(self, s: VehicleStatus) -> MavMessage:
        return mavlink.MAVLink_attitude_message(
            _boot_ms(s), 0.0, 0.0, float(wrap_pi(s.psi_rad)), 0.0, 0.0, s.yaw_rate_radps
        )

    def _global_position(self, s: VehicleStatus) -> MavMessage:
        lat, lon = self.geometry.to_geodetic(s.x_m, s.y_m)
        alt_mm = _clamp_int(-1000.0 * s.depth_m, -(2**31), 2**31 - 1)
        hdg = (
            _clamp_int(100.0 * (math.degrees(s.psi_rad) % 360.0), 0, 35999) if math.isfinite(s.psi_rad) else _UINT16_MAX
        )
        lat_e7 = _clamp_int(lat * 1e7, -900_000_000, 900_000_000)
        lon_e7 = _clamp_int(lon * 1e7, -1_800_000_000, 1_800_000_000)
        vn_cm = _clamp_int(100.0 * s.vn_mps, -32768, 32767)
        ve_cm = _clamp_int(100.0 * s.ve_mps, -32768, 32767)
        return mavlink.MAVLink_global_position_int_message(
            _boot_ms(s), lat_e7, lon_e7, alt_mm, alt_mm, vn_cm, ve_cm, 0, hdg
        )

    def _local_position(self, s: VehicleStatus) -> MavMessage:
        return mavlink.MAVLink_local_position_ned_message(_boot_ms(s), s.x_m, s.y_m, s.depth_m, s.vn_mps, s.ve_mps, 0.0)

    def _mission_current(self, s: VehicleStatus) -> MavMessage:
        mission = self.mission
        if mission is None:
            state, total = mavlink.MISSION_STATE_NO_MISSION, 0
        else:
            total = len(mission.items)
            state = {
                MissionMode.IDLE: mavlink.MISSION_STATE_NOT_STARTED,
                MissionMode.RECOVERY: mavlink.MISSION_STATE_COMPLETE,
                MissionMode.ABORT: mavlink.MISSION_STATE_PAUSED,
            }.get(s.mode, mavlink.MISSION_STATE_ACTIVE)
        in_mission = 1 if s.mode in RUNNING_MODES else 2
        return mavlink.MAVLink_mission_current_message(
            _clamp_int(s.mission_seq, 0, _UINT16_MAX), total, state, in_mission
        )

    def _home_position(self, s: VehicleStatus) -> list[MavMessage]:
        if s.home_ned_m is None:
            return []
        north, east = s.home_ned_m
        lat, lon = self.geometry.to_geodetic(north, east)
        return [
            mavlink.MAVLink_home_position_message(
                round(lat * 1e7), round(lon * 1e7), 0, north, east, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                max(0, round(s.t_s * 1e6)),
            )
        ]  # fmt: skip

    def _named_values(self, s: VehicleStatus) -> list[MavMessage]:
        out = []
        for name, value in s.figures:
            data = name.encode("ascii", errors="replace")
            if len(data) > 10:
                self.counters["drop.figure_name_too_long"] += 1
                continue
            out.append(mavlink.MAVLink_named_value_float_message(_boot_ms(s), data, float(value)))
        return out

    def _autopilot_version(self) -> MavMessage:
        return mavlink.MAVLink_autopilot_version_message(
            _CAPABILITIES, _SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0, [0] * 18
        )


def _boot_ms(s: VehicleStatus) -> int:
    return int(max(0.0, s.t_s) * 1000.0) % 2**32 if math.isfinite(s.t_s) else 0


def _next_due(previous: float | None, now: float, interval: float) -> float:
    # keep the cadence, but do not burst to catch up after a stall
    if previous is None or now - previous >= interval:
        return now + interval
    return previous + interval


def _result_name(result: int) -> str:
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return str(entry.name).removeprefix("MAV_RESULT_").lower() if entry is not None else str(result)
