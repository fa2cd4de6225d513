"""The avoidance policy: when a leg is blocked, and the detour field round what blocks it.

The controller costs what it is given; deciding that a leg is blocked and
building the event-time fast-marching field round the characterised
obstacles (DESIGN 5.3) is the mission layer's, here, so that the vehicle loop
and the benchmarks share one policy.
"""

from __future__ import annotations

import math

import numpy as np

from autonomy.control.cost import obstacle_clearance_m
from autonomy.control.types import LegReference
from autonomy.lookup.obstacle_field import (
    FieldWindow,
    GoalSegment,
    ObstacleFieldError,
    TravelTimeField,
    travel_time_field,
)
from autonomy.records import CircleObstacle, Estimate

__all__ = ["blocking_obstacles", "detour_field", "leg_blocked"]

_PAD_M = 50.0
"""Room about the obstacles and the goal in the detour field's window: the look-ahead (40 m) and some."""


def _segment_blockers(
    a_ne_m: tuple[float, float], b_ne_m: tuple[float, float], obstacles: tuple[CircleObstacle, ...]
) -> tuple[CircleObstacle, ...]:
    """The obstacles whose keep-clear circle (R + d_s) the straight segment a-b enters."""
    if not obstacles:
        return ()
    segment = np.array([[[a_ne_m[0]], [a_ne_m[1]]], [[b_ne_m[0]], [b_ne_m[1]]]])  # (2, 2, 1): one straight path
    centers = np.array([o.center_ne_m for o in obstacles])
    inflated = np.array([o.radius_m + o.safety_m for o in obstacles])
    clearance = obstacle_clearance_m(segment, centers, inflated)[:, 0]  # (M,)
    return tuple(o for o, c in zip(obstacles, clearance, strict=True) if c < 0.0)


def blocking_obstacles(
    est: Estimate, leg: LegReference, obstacles: tuple[CircleObstacle, ...], lookahead_m: float
) -> tuple[CircleObstacle, ...]:
    """The obstacles between the vehicle and the leg ``lookahead_m`` ahead of it (inflated by d_s)."""
    h = leg.heading_rad
    c, s = math.cos(h), math.sin(h)
    along = (est.x_m - leg.start_ne_m[0]) * c + (est.y_m - leg.start_ne_m[1]) * s
    ahead = min(along + lookahead_m, leg.length_m)
    target = (leg.start_ne_m[0] + ahead * c, leg.start_ne_m[1] + ahead * s)
    return _segment_blockers((est.x_m, est.y_m), target, obstacles)


def leg_blocked(est: Estimate, leg: LegReference, obstacles: tuple[CircleObstacle, ...], lookahead_m: float) -> bool:
    """True while an inflated obstacle lies between the vehicle and the leg ``lookahead_m`` ahead of it."""
    return bool(blocking_obstacles(est, leg, obstacles, lookahead_m))


def detour_field(
    leg: LegReference,
    obstacles: tuple[CircleObstacle, ...],
    window_m: float = 300.0,
) -> TravelTimeField | None:
    """The fast-marching field round the obstacles on a leg, to the leg beyond the farthest of them.

    The goal is a 40 m stretch of the leg 5 m past the last obstacle's
    keep-clear circle; the window, at 1 m, is ``window_m`` square about the
    obstacles' mean centre while it holds their discs (R + d_s) and the goal
    with :data:`_PAD_M` to spare (the vehicle is within the leg's look-ahead
    of a blocker), else that bounding box, ``window_m`` at least.  A wall taken
    whole (a long wall's parts, oblique to the leg) put its goal past the
    square's edge, and the marcher refused a goal that covers no node.  None
    without obstacles, or when the marcher refuses the goal all the same (a
    goal inside obstacles): the controller keeps its own obstacle
    constraints, and the control path never raises.
    """
    if not obstacles:
        return None
    h = leg.heading_rad
    c, s = math.cos(h), math.sin(h)
    along = [
        (o.center_ne_m[0] - leg.start_ne_m[0]) * c
        + (o.center_ne_m[1] - leg.start_ne_m[1]) * s
        + o.radius_m
        + o.safety_m
        for o in obstacles
    ]
    a0 = max(along) + 5.0
    a1 = min(a0 + 40.0, max(leg.length_m, a0 + 1.0))
    goal = GoalSegment(
        (leg.start_ne_m[0] + a0 * c, leg.start_ne_m[1] + a0 * s),
        (leg.start_ne_m[0] + a1 * c, leg.start_ne_m[1] + a1 * s),
        3.0,
    )
    centres = np.array([o.center_ne_m for o in obstacles], dtype=np.float64)
    reach = np.array([o.radius_m + o.safety_m for o in obstacles], dtype=np.float64)[:, None]
    ends = np.array([goal.a_ne_m, goal.b_ne_m], dtype=np.float64)
    lo = np.minimum((centres - reach).min(axis=0), ends.min(axis=0)) - _PAD_M
    hi = np.maximum((centres + reach).max(axis=0), ends.max(axis=0)) + _PAD_M
    corner = centres.mean(axis=0) - 0.5 * window_m
    size = np.full(2, window_m)
    if np.any(lo < corner) or np.any(hi > corner + size):
        size = np.maximum(hi - lo, window_m)
        corner = 0.5 * (lo + hi) - 0.5 * size
    window = FieldWindow((float(corner[0]), float(corner[1])), (float(size[0]), float(size[1])), 1.0)
    try:
        return travel_time_field([(o.center_ne_m, o.radius_m) for o in obstacles], obstacles[0].safety_m, goal, window)
    except ObstacleFieldError:
        return None
