"""The records that cross the vehicle-board wire: sensor frames, actuator commands and actual values.

Plain frozen records, SI units, no behaviour: the board (real or emulated)
produces the frames, the MAVLink and CAN codecs carry them, the autonomy's
estimator consumes them; the autonomy produces :class:`ActuatorCommand`.  ``t_s`` is the time of
the measurement on the injected clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum, IntFlag, StrEnum

import numpy as np
from numpy.typing import NDArray

from bridge.errors import ConfigError

__all__ = [
    "CONTACT_REPEAT_S",
    "ActuatorCommand",
    "ActuatorFault",
    "ActuatorFrame",
    "ActuatorLimits",
    "AhrsFrame",
    "AutonomyHeartbeat",
    "BoardInput",
    "ContactFrame",
    "DepthRequest",
    "DepthState",
    "DepthStateFrame",
    "DvlFrame",
    "GpsFrame",
    "MissionMode",
    "RangeFrame",
    "SensorFrame",
    "contact_subject",
]


class DepthState(StrEnum):
    """Where the vehicle is in the water column (a flag in this planar model)."""

    SUBMERGED = "submerged"
    SURFACING = "surfacing"
    SURFACED = "surfaced"
    DIVING = "diving"


@dataclass(frozen=True)
class DvlFrame:
    """Bottom-track velocity over ground, in the body frame (forward, starboard)."""

    t_s: float
    u_ground_mps: float
    v_ground_mps: float


@dataclass(frozen=True)
class AhrsFrame:
    """Heading (clockwise from north, wrapped to (-pi, pi]) and yaw rate."""

    t_s: float
    heading_rad: float
    yaw_rate_radps: float


@dataclass(frozen=True)
class GpsFrame:
    """A geodetic fix (WGS-84), only produced while the vehicle is surfaced."""

    t_s: float
    lat_deg: float
    lon_deg: float
    horizontal_std_m: float


@dataclass(frozen=True)
class RangeFrame:
    """One range-finder return: beam bearing relative to the bow, range or None.

    ``range_m`` is None when nothing lies along the beam within the sensor's
    maximum range.
    """

    t_s: float
    bearing_rel_rad: float
    range_m: float | None
    max_range_m: float


class ActuatorFault(IntFlag):
    """Fault bits the board reports with the actuators' actual state."""

    NONE = 0
    THRUSTER = 1
    RUDDER = 2
    COMMAND_TIMEOUT = 4
    """The board stopped hearing commands and holds the safe state (zero thrust, rudder neutral)."""


@dataclass(frozen=True)
class ActuatorFrame:
    """The actuators' actual (not commanded) state, and the board's fault bits."""

    t_s: float
    rpm: float
    rudder_rad: float
    faults: ActuatorFault = ActuatorFault.NONE


@dataclass(frozen=True)
class DepthStateFrame:
    """Reported on every change of :class:`DepthState`, and once a second (the board's status)."""

    t_s: float
    state: DepthState


CONTACT_REPEAT_S = 1.0
"""The board repeats a contact's report this often while it lasts: one report alone is lost if nobody listens
yet (a board sends to the autonomy it last heard).  A receiver takes a report of what it heard touched within
``1.5 * CONTACT_REPEAT_S`` as the same contact."""


@dataclass(frozen=True)
class ContactFrame:
    """The hull touched something: sent when the contact begins and every CONTACT_REPEAT_S while it lasts.

    ``other_vehicle_id``: the vehicle touched (its acoustic and MAVLink id,
    1..15), or None for an obstacle (a rock, a wall, the seabed).
    ``penetration_m``: how far in (m, >= 0) when it was detected: the
    vehicle's centre inside the obstacle, or how much nearer than
    ``vehicle_model.contacts.CONTACT_M`` the two vehicles' centres were.
    In the emulation layer this is the ground truth; a real board would
    raise it from a shock on its accelerometers.
    """

    t_s: float
    other_vehicle_id: int | None
    penetration_m: float

    def describe(self) -> str:
        """What an operator reads: ``CONTACT with vehicle 2, 0.31 m in`` or ``CONTACT with an obstacle, ...``."""
        return f"CONTACT with {contact_subject(self.other_vehicle_id)}, {self.penetration_m:.2f} m in"


def contact_subject(other_vehicle_id: int | None) -> str:
    """What a contact was with, for an operator: ``vehicle 2``, or ``an obstacle`` (None)."""
    return "an obstacle" if other_vehicle_id is None else f"vehicle {other_vehicle_id}"


SensorFrame = DvlFrame | AhrsFrame | GpsFrame | RangeFrame | ActuatorFrame | DepthStateFrame | ContactFrame


@dataclass(frozen=True)
class ActuatorCommand:
    """What the autonomy asks of the actuators; saturation happens in the plant."""

    t_s: float
    rpm: float
    rudder_rad: float

    def to_array(self) -> NDArray[np.float64]:
        return np.array([self.rpm, self.rudder_rad], dtype=np.float64)


@dataclass(frozen=True)
class DepthRequest:
    """Ask the board to surface (``surface=True``) or to dive back to the mission depth."""

    t_s: float
    surface: bool


class MissionMode(IntEnum):
    """The mission automaton's modes (DESIGN 5.8) as they cross a wire.

    The value is the HEARTBEAT's ``custom_mode`` towards the ground station,
    the CAN heartbeat's mode field and the acoustic MODE message's mode; it
    must never be renumbered.  IDLE is a vehicle with no mission started.
    """

    IDLE = 0
    LOITER = 1
    A = 2
    B = 3
    C = 4
    D = 5
    RECOVERY = 6
    ABORT = 7


@dataclass(frozen=True)
class AutonomyHeartbeat:
    """The autonomy's liveness towards the board, with the mode it is in."""

    t_s: float
    mode: MissionMode
    armed: bool


BoardInput = ActuatorCommand | DepthRequest | AutonomyHeartbeat
"""What travels from the autonomy to the board."""


@dataclass(frozen=True)
class ActuatorLimits:
    """The vehicle's actuator range (from its vehicle file; REMUS 100: 0..2400 rpm, +-13.6 deg).

    The wires need it and cannot read the vehicle file (``bridge`` imports
    nothing above it), so the caller passes it in.  Commands are saturated to
    it before sending; values received outside it are rejected.  On MAVLink,
    +-1 is ``rpm_max`` and ``rudder_max_rad``.
    """

    rpm_min: float
    rpm_max: float
    rudder_max_rad: float

    def __post_init__(self) -> None:
        values = (self.rpm_min, self.rpm_max, self.rudder_max_rad)
        if not all(math.isfinite(v) for v in values) or self.rpm_min >= self.rpm_max or self.rudder_max_rad <= 0.0:
            raise ConfigError(
                "actuator limits: expected finite rpm_min < rpm_max and rudder_max_rad > 0, "
                f"got rpm [{self.rpm_min}, {self.rpm_max}], rudder {self.rudder_max_rad} rad"
            )

    def saturate(self, command: ActuatorCommand) -> ActuatorCommand:
        """``command`` clipped to the limits (the plant saturates the same way); NaN stays NaN."""
        rpm = min(max(command.rpm, self.rpm_min), self.rpm_max)
        rudder = min(max(command.rudder_rad, -self.rudder_max_rad), self.rudder_max_rad)
        if rpm == command.rpm and rudder == command.rudder_rad:
            return command
        return ActuatorCommand(command.t_s, rpm, rudder)
