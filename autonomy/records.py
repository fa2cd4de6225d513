"""Records that more than one layer of the autonomy uses, and so belong to none of them.

The EKF produces an :class:`Estimate` and the controllers consume it; the
obstacle map produces :class:`CircleObstacle` and the formation layer
:class:`NeighbourPrediction`, and the controllers keep clear of both.  Small
frozen dataclasses in SI units (DESIGN section 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["CircleObstacle", "Estimate", "NeighbourPrediction"]


@dataclass(frozen=True)
class Estimate:
    """The state the controller acts on (from the EKF, or the truth in benchmarks).

    Velocities are water-relative; ``rudder_rad`` is the actual rudder angle
    (the board reports it); ``position_std_m`` is the 1-sigma horizontal
    position uncertainty, which widens the RAS-MPC tube.
    """

    t_s: float
    x_m: float
    y_m: float
    psi_rad: float
    u_mps: float
    v_mps: float
    r_radps: float
    rudder_rad: float = 0.0
    current_ne_mps: tuple[float, float] = (0.0, 0.0)
    position_std_m: float = 0.0

    def is_finite(self) -> bool:
        values = (
            self.t_s,
            self.x_m,
            self.y_m,
            self.psi_rad,
            self.u_mps,
            self.v_mps,
            self.r_radps,
            self.rudder_rad,
            *self.current_ne_mps,
            self.position_std_m,
        )
        return all(math.isfinite(v) for v in values)


@dataclass(frozen=True)
class CircleObstacle:
    """An obstacle as the autonomy models it: a circle, kept ``safety_m`` (d_s) clear of.

    A wall or a non-convex rock is several circles of one obstacle (the map's
    parts, autonomy/obstacles/map.py), which share ``obstacle_id``: their
    overlaps are not passages between obstacles (passage.py).
    """

    center_ne_m: tuple[float, float]
    radius_m: float
    safety_m: float
    obstacle_id: int | None = None
    """The map's obstacle this circle is (one of the circles of); None: a circle that is an obstacle of its own."""


@dataclass(frozen=True)
class NeighbourPrediction:
    """A neighbour's predicted positions at the controller's sample times.

    positions_ne_m: (S, 2) at ``t0_s + sample_times`` of the tables; the
    formation layer dead-reckons them from acoustic reports.
    ``desired_offset_ne_m`` is where this vehicle should be relative to the
    neighbour in the current pattern (None: separation only).
    ``reported_t_s`` is when the report the prediction grows from was true
    (None: as of ``t0_s``): the older it is at a sample, the wider the tube
    the controller keeps clear of round the predicted position.
    """

    vehicle_id: int
    t0_s: float
    positions_ne_m: NDArray[np.float64]
    desired_offset_ne_m: tuple[float, float] | None = None
    reported_t_s: float | None = None
    velocity_change_mps: float = 0.0
    """How much its velocity over ground changed between its last two reports (m/s): one that was turning or
    changing speed when last heard strays the further from its dead reckoning, and its tube widens faster."""
