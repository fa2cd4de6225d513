"""The vehicle-board link as the rest of the code sees it, whichever wire carries what.

A *wire* is one codec on one transport (MAVLink over UDP or in memory, CAN on
a python-can bus).  Each wire has two sides: :class:`BoardWire` is the
autonomy's (frames in, commands out), :class:`BoardSideWire` the board's
(commands in, frames out; the emulator's adapters use it).  A vehicle may take
its sensors from one wire and drive its actuators on another (sensors on the
board's MAVLink serial, thruster and rudder on CAN, say): :class:`BoardLink`
composes them, and configuration (:class:`BoardLinkConfig`) says which.
Nothing above this module knows which wire is which.

Every wire stamps what it receives with the receiver's injected clock: the
board's and the autonomy's clocks are different computers' clocks, and on a
local wire the transit time (milliseconds) is far below a sensor period.

Every wire counts, in ``counters`` (a ``collections.Counter``), what it sent
and received and every frame it dropped, by cause: ``rx.<message>``,
``tx.<message>``, ``drop.<cause>``.  A decoder error is counted and dropped
there; it is never raised to the caller.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from typing import Literal, Protocol, Self

from pydantic import model_validator

from bridge.records import (
    ActuatorCommand,
    ActuatorFrame,
    ActuatorLimits,
    AutonomyHeartbeat,
    BoardInput,
    DepthRequest,
    SensorFrame,
)
from bridge.tomlconfig import FileSection

__all__ = [
    "BoardLink",
    "BoardLinkConfig",
    "BoardSideWire",
    "BoardWire",
    "CanBusConfig",
    "MavlinkWireConfig",
    "WireName",
    "open_board_link",
]

WireName = Literal["mavlink", "can"]


class BoardWire(Protocol):
    """The autonomy's side of one wire to the board."""

    @property
    def counters(self) -> Counter[str]:
        """``rx.<message>``, ``tx.<message>``, ``drop.<cause>`` (read-only: a composed link sums its wires')."""

    def poll(self) -> list[SensorFrame]:
        """Every valid frame received since the last call, oldest first; never raises, never blocks."""

    def send(self, message: BoardInput) -> None:
        """Encode and send one command, depth request or heartbeat."""

    def close(self) -> None: ...


class BoardSideWire(Protocol):
    """The board's side of one wire (what a real board, or the emulator's adapter, runs)."""

    counters: Counter[str]

    def poll(self) -> list[BoardInput]:
        """Every valid command, depth request and autonomy heartbeat received; never raises."""

    def publish(self, frames: Sequence[SensorFrame]) -> None:
        """Encode and send the board's frames (a wire that does not carry a frame's kind skips it)."""

    def close(self) -> None: ...


class MavlinkWireConfig(FileSection):
    """The board's MAVLink wire: UDP addresses as HOST:PORT."""

    bind: str | None = None
    """Where this side listens (the board binds; the autonomy may bind too, for a fixed port)."""
    peer: str | None = None
    """Where this side sends; without one it answers whoever spoke last."""


class CanBusConfig(FileSection):
    """A python-can bus and the DBC that describes its frames."""

    interface: Literal["socketcan", "virtual"] = "socketcan"
    channel: str = "can0"
    dbc: str | None = None
    """Path to the DBC file; None is the project's ``config/can/rasauv.dbc``."""
    status_timeout_s: float = 0.5
    """An actuator status older than this is stale."""


class BoardLinkConfig(FileSection):
    """Which wire carries the sensors and which the actuators (``[board]`` in a vehicle config)."""

    sensors: WireName = "mavlink"
    actuators: WireName = "mavlink"
    mavlink: MavlinkWireConfig | None = None
    can: CanBusConfig | None = None

    @model_validator(mode="after")
    def _wires_configured(self) -> BoardLinkConfig:
        for role, wire in (("sensors", self.sensors), ("actuators", self.actuators)):
            if getattr(self, wire) is None:
                raise ValueError(f"{role} = {wire!r} but there is no [board.{wire}] section")
        return self


class BoardLink:
    """Sensors from one wire, actuators on another (or both on the same one).

    Actuator commands go to the actuator wire; depth requests and heartbeats
    to every distinct wire, so that each board-side process knows the
    autonomy is alive.  The actuators' actual state is taken from the
    actuator wire and every other frame from the sensor wire, so a board that
    publishes everything on both is not heard twice.
    """

    def __init__(self, sensors: BoardWire, actuators: BoardWire) -> None:
        self.sensors = sensors
        self.actuators = actuators
        self._wires: tuple[BoardWire, ...] = (sensors,) if sensors is actuators else (sensors, actuators)

    @property
    def counters(self) -> Counter[str]:
        total: Counter[str] = Counter()
        for wire in self._wires:
            total.update(wire.counters)
        return total

    def poll(self) -> list[SensorFrame]:
        if len(self._wires) == 1:
            return self.sensors.poll()
        frames: list[SensorFrame] = [f for f in self.sensors.poll() if not isinstance(f, ActuatorFrame)]
        frames.extend(f for f in self.actuators.poll() if isinstance(f, ActuatorFrame))
        return frames

    def send(self, message: BoardInput) -> None:
        if isinstance(message, ActuatorCommand):
            self.actuators.send(message)
            return
        assert isinstance(message, DepthRequest | AutonomyHeartbeat)
        for wire in self._wires:
            wire.send(message)

    def close(self) -> None:
        for wire in self._wires:
            wire.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_board_link(
    config: BoardLinkConfig, vehicle_id: int, limits: ActuatorLimits, clock: Callable[[], float]
) -> BoardLink:
    """The autonomy's board link as ``[board]`` describes it (a ConfigError names a bad endpoint)."""
    # Imported here: each wire pulls in its library (pymavlink, python-can), only when configured.
    from bridge.can.link import CanBoardWire
    from bridge.mavlink.board import MavlinkBoardWire, udp_transport

    opened: dict[str, BoardWire] = {}
    try:
        for name in dict.fromkeys((config.sensors, config.actuators)):
            if name == "mavlink":
                assert config.mavlink is not None  # the validator saw to it
                opened[name] = MavlinkBoardWire(udp_transport(config.mavlink), vehicle_id, limits, clock)
            else:
                assert config.can is not None
                opened[name] = CanBoardWire(config.can, clock, limits=limits)
    except BaseException:
        for wire in opened.values():
            wire.close()
        raise
    return BoardLink(opened[config.sensors], opened[config.actuators])
