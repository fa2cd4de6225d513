"""What the controller takes and what it gives: small frozen records, SI units.

The references are geometric (a leg with a reference point moving along it,
or a loiter circle); the formation layer produces them for each vehicle's
slot, so the controller knows nothing of formations beyond what
:class:`ControlContext` carries: the obstacles it keeps clear of, the
neighbours' predicted positions and, when a leg is blocked, the detour field.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import overload

import numpy as np
from numpy.typing import NDArray

from autonomy.lookup.obstacle_field import TravelTimeField
from autonomy.records import CircleObstacle, NeighbourPrediction

__all__ = [
    "NO_CONTEXT",
    "ControlContext",
    "ControlDecision",
    "ControlStatus",
    "ControllerName",
    "DecisionReason",
    "LegReference",
    "LoiterReference",
    "Reference",
    "Relaxation",
]


class ControllerName(StrEnum):
    """The controllers a configuration can name."""

    RAS_MPC = "ras_mpc"
    AS_MPC = "as_mpc"
    LOS_PID = "los_pid"
    NMPC = "nmpc"
    NMPC_LONG = "nmpc_long"


@dataclass(frozen=True)
class LegReference:
    """Track the straight leg from ``start_ne_m`` to ``end_ne_m``.

    The reference point is ``along_m`` along the leg at time ``t_s`` and moves
    at ``speed_mps`` over ground; a formation slot is the same leg shifted by
    its offset (the formation layer does that), so this is all the controller
    needs.
    """

    start_ne_m: tuple[float, float]
    end_ne_m: tuple[float, float]
    along_m: float
    t_s: float
    speed_mps: float

    @property
    def heading_rad(self) -> float:
        return math.atan2(self.end_ne_m[1] - self.start_ne_m[1], self.end_ne_m[0] - self.start_ne_m[0])

    @property
    def length_m(self) -> float:
        return math.hypot(self.end_ne_m[0] - self.start_ne_m[0], self.end_ne_m[1] - self.start_ne_m[1])

    @overload
    def along_at(self, t_s: float) -> float: ...
    @overload
    def along_at(self, t_s: NDArray[np.float64]) -> NDArray[np.float64]: ...
    def along_at(self, t_s: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
        """Where the reference point is along the leg at t_s (m)."""
        return self.along_m + self.speed_mps * (t_s - self.t_s)


@dataclass(frozen=True)
class LoiterReference:
    """Circle clockwise about ``center_ne_m`` (radius from the loiter value table)."""

    center_ne_m: tuple[float, float]


Reference = LegReference | LoiterReference


@dataclass(frozen=True)
class ControlContext:
    """What a controller sees beside the estimate and the reference.

    obstacles: the characterised obstacles (circles with their d_s);
    neighbours: the other vehicles' predicted positions; field: the
    fast-marching detour field the mission layer computes when an obstacle
    blocks the leg (None: follow the leg's value function).
    """

    obstacles: tuple[CircleObstacle, ...] = ()
    neighbours: tuple[NeighbourPrediction, ...] = ()
    field: TravelTimeField | None = None


NO_CONTEXT = ControlContext()
"""Open water, alone."""

ContextSource = ControlContext | Callable[[], ControlContext]
"""A context, or how to build one: a controller that holds its plan between re-plans builds it only when it
re-plans (the vehicle loop's neighbour predictions and detour field are most of its tick's geometry)."""


def resolve_context(source: ContextSource) -> ControlContext:
    return source() if callable(source) else source


class ControlStatus(StrEnum):
    OK = "ok"  # a candidate met every constraint, or those left after a relaxation (ControlDecision.relaxation)
    SAFE_STOP = "safe_stop"  # none keeps even the hard floor: the candidate that stops clearest, drift included
    INFEASIBLE = "infeasible"  # (the baselines) no plan keeps d_s from every obstacle: least-bad command applied
    BAD_INPUT = "bad_input"  # non-finite estimate: previous command held


class Relaxation(StrEnum):
    """How far a lookup gave way before some candidate met what was left, in this fixed order.

    Each level gives up the one before it too: NONE (every constraint),
    COHESION (the formation error bound), SPEED (the along-track lag bound:
    the reference speed), SAFETY_MARGIN (d_s, stepped down to the hard floor),
    SAFE_STOP (not even the floor: the safe stop).  Never given up: the
    obstacle surfaces (the floor) and the neighbours' hulls (the separation
    tube).
    """

    NONE = "none"
    COHESION = "cohesion"
    SPEED = "speed"
    SAFETY_MARGIN = "safety_margin"
    SAFE_STOP = "safe_stop"


class DecisionReason(StrEnum):
    """Why a step ran the lookup (or the solve), or HELD when it kept the plan."""

    HELD = "held"
    FIRST = "first"
    PERIOD = "period"
    TUBE = "tube"


@dataclass(frozen=True)
class ControlDecision:
    """A controller step's command and what a log and a person need to see of it.

    ``speed_mps`` is the reference speed the controller served (water-relative,
    after the clamp to the speeds its tables cover); ``speed_clamped`` says the
    reference asked for a speed outside them.  ``compute_ms`` comes from the
    controller's injected timer.
    """

    t_s: float
    rpm: float
    rudder_rad: float
    status: ControlStatus
    relooked: bool  # this step ran the lookup (or the solve)
    reason: DecisionReason
    chosen_index: int = -1  # the candidate applied; -1: none (a baseline, or a safe stop of the propeller now)
    cost: float = math.nan  # J of the applied candidate
    cost_min: float = math.nan  # J*
    n_feasible: int = 0
    compute_ms: float = 0.0
    tube_deviation_m: float = 0.0
    tube_radius_m: float = 0.0
    using_field: bool = False
    speed_mps: float = math.nan
    speed_clamped: bool = False
    relaxation: Relaxation = Relaxation.NONE
    safety_m: float = math.nan  # the d_s the choice kept (the largest over the near obstacles); nan: none near
