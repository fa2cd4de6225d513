"""The records that cross the acoustic link between vehicles: NAV, OBSTACLE, MODE and SURFACE.

Plain frozen records, SI units, local NED frame of the mission origin (x
north, y east), no behaviour.  What a formation needs to hear of its
neighbours and no more: the link carries a few hundred bits every several
seconds (DESIGN 5.6-5.8), so every field is quantised by the codec's schema
(:mod:`bridge.acoustic.codec`), and a decoded value differs from the sent one
by at most half its resolution.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, IntFlag

from bridge.records import MissionMode

__all__ = [
    "AcousticMessage",
    "FormationPattern",
    "MessageType",
    "ModeMessage",
    "NavHealth",
    "NavMessage",
    "ObstacleMessage",
    "SurfaceEvent",
    "SurfaceMessage",
]


class MessageType(IntEnum):
    """The 2-bit message tag inside a frame; never renumber (a new type needs a new frame version)."""

    NAV = 0
    OBSTACLE = 1
    MODE = 2
    SURFACE = 3


class FormationPattern(IntEnum):
    """The formation's shape (DESIGN 5.6) as it crosses the wire; never renumber."""

    TRIANGLE = 0
    TRANSVERSAL_LINE = 1
    LONGITUDINAL_LINE = 2


class NavHealth(IntFlag):
    """What a neighbour should know of a vehicle's state before trusting its NAV (4 bits)."""

    OK = 0
    ESTIMATOR_DEGRADED = 1
    """The position estimate's uncertainty is beyond the formation's tolerance (no GPS fix for long)."""
    ACTUATOR_FAULT = 2
    SENSOR_FAULT = 4
    LOW_ENERGY = 8


class SurfaceEvent(IntEnum):
    """Mode D's handshake: a vehicle asks to surface, and says when it is back on the link."""

    REQUEST = 0
    DONE = 1


@dataclass(frozen=True)
class NavMessage:
    """A vehicle's estimated state, the formation's along-path coordination variable, and its health.

    ``t_s`` is the time of the estimate on the sender's clock; on the wire it
    is sent modulo the schema's period and resolved on receipt against the
    receiver's clock (both vehicles' clocks agree to well under that period).
    ``mode_seq`` is the latest MODE sequence the sender has heard, so the
    coordinator sees who has not yet followed a mode change.
    """

    t_s: float
    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float
    progress_m: float
    mode_seq: int
    health: NavHealth = NavHealth.OK


@dataclass(frozen=True)
class ObstacleMessage:
    """An obstacle as characterised by the sender: its smallest enclosing circle (DESIGN 5.7)."""

    centre_x_m: float
    centre_y_m: float
    radius_m: float
    confidence: float
    """0..1: how much of the obstacle the sender's sweeps have seen."""
    obstacle_id: int = 0
    """The sender's own id for the obstacle, modulo 64: a receiver replaces the sender's earlier report of the
    same obstacle with this one even when the circle moved (an improved estimate is not a second rock)."""


@dataclass(frozen=True)
class ModeMessage:
    """The coordinator's mode change (DESIGN 5.8): every vehicle follows the latest ``seq`` it has heard.

    ``seq`` is modulo 256 and compared in serial-number arithmetic (RFC 1982).
    ``spacing_m`` is the pattern's inter-vehicle spacing; ``subject_vehicle``
    names the vehicle a mode concerns (the one that surfaces in D; 0: none).
    """

    seq: int
    mode: MissionMode
    pattern: FormationPattern
    spacing_m: float
    subject_vehicle: int = 0


@dataclass(frozen=True)
class SurfaceMessage:
    """A surfacing request (with how long the vehicle expects to stay up) or its end."""

    event: SurfaceEvent
    vehicle: int
    duration_s: float = 0.0


AcousticMessage = NavMessage | ObstacleMessage | ModeMessage | SurfaceMessage
