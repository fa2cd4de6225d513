"""Whether a mission's sea can be flown at all, before anything flies (shapely).

A generated scenario must leave the fleet a way: not the path itself (an
obstacle on the path is the point), but free water from every start to the
goal, as wide as one vehicle, and room at both ends.  With ``d_s`` the
scenario's safety distance and the margins of :class:`FlyabilityRules`:

1. the area ``A``: the convex hull of the waypoints and the starts, grown by
   ``area_margin_m`` (a generous box round the mission; a way round that
   leaves it does not count);
2. the free water ``F = A \\ U_i (O_i (+) B(d_s + inflation_margin_m))``: every
   obstacle inflated by the clearance the fleet keeps, and a margin;
3. ``F`` eroded by half a vehicle's width, ``F (-) B(vehicle_width_m / 2)``: a neck
   narrower than one vehicle (with ``d_s`` and the margin either side) closes,
   so what stays connected one vehicle can fly;
4. every start and the goal lie in one component of the eroded water;
5. no obstacle surface within ``start_clearance_m`` of a start, nor within
   ``goal_clearance_m`` of the goal (the formation assembles at the start and
   slows to a stop 40 m past the goal).

:func:`flyability_problem` says what fails first, or None.  Pure: shapes in,
a sentence out.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any

import shapely
from pydantic import Field
from shapely.geometry import MultiPoint, Point
from shapely.geometry import Polygon as ShapelyPolygon

from bridge.tomlconfig import Settings
from vehicle_model import Circle, Obstacle

__all__ = ["DEFAULT_RULES", "FlyabilityRules", "flyability_problem", "free_water", "mission_area", "obstacle_shape"]

PointNE = tuple[float, float]
_QUAD_SEGS = 16
"""Segments per quarter circle of a buffer: a circle's polygon is within 0.05 % of its radius."""

Metres = Annotated[float, Field(ge=0.0)]


class FlyabilityRules(Settings):
    """The margins of the check (metres); the defaults are what the generator uses."""

    inflation_margin_m: Metres = 1.0
    """Beyond ``d_s``: the obstacles grow by ``d_s`` + this."""
    vehicle_width_m: Annotated[float, Field(gt=0.0)] = 2.0
    """One vehicle's lane: its beam and tracking error (the avoidance's ``vehicle_margin_m``, 2 m)."""
    area_margin_m: Annotated[float, Field(gt=0.0)] = 150.0
    """How far round the waypoints and starts the fleet may go."""
    start_clearance_m: Metres = 40.0
    goal_clearance_m: Metres = 60.0


DEFAULT_RULES = FlyabilityRules()


def obstacle_shape(obstacle: Obstacle) -> Any:
    """The obstacle as a shapely polygon (a circle to 64 segments)."""
    if isinstance(obstacle, Circle):
        return Point(obstacle.center_ne_m).buffer(obstacle.radius_m, quad_segs=_QUAD_SEGS)
    return ShapelyPolygon(obstacle.vertices_ne_m)


def mission_area(waypoints_ne_m: Sequence[PointNE], starts_ne_m: Sequence[PointNE], margin_m: float) -> Any:
    """The convex hull of the waypoints and the starts, grown by ``margin_m``."""
    return MultiPoint([*waypoints_ne_m, *starts_ne_m]).convex_hull.buffer(margin_m, quad_segs=_QUAD_SEGS)


def free_water(area: Any, obstacles: Sequence[Obstacle], inflation_m: float) -> Any:
    """``area`` less every obstacle grown by ``inflation_m``."""
    if not obstacles:
        return area
    grown = shapely.union_all([obstacle_shape(o).buffer(inflation_m, quad_segs=_QUAD_SEGS) for o in obstacles])
    return area.difference(grown)


def _component(parts: Sequence[Any], point: PointNE) -> int | None:
    p = Point(point)
    for i, part in enumerate(parts):
        if part.contains(p):
            return i
    return None


def _shape_problem(obstacles: Sequence[Obstacle]) -> str | None:
    for i, o in enumerate(obstacles):
        shape = obstacle_shape(o)
        if not shape.is_valid:
            return f"obstacle {i} is not a simple polygon ({shapely.is_valid_reason(shape)})"
    return None


def _clearance_problem(
    obstacles: Sequence[Obstacle], starts_ne_m: Sequence[PointNE], goal_ne_m: PointNE, rules: FlyabilityRules
) -> str | None:
    """The nearest obstacle to any start closer than allowed (the worst pair is named), then the goal's."""
    shapes = [obstacle_shape(o) for o in obstacles]
    near = [
        (float(shape.distance(Point(start))), i, j)
        for j, start in enumerate(starts_ne_m)
        for i, shape in enumerate(shapes)
    ]
    if near and min(near)[0] < rules.start_clearance_m:
        d, i, j = min(near)
        return f"obstacle {i} is {d:.1f} m from start {j} ({rules.start_clearance_m:g} m needed)"
    for i, shape in enumerate(shapes):
        d = float(shape.distance(Point(goal_ne_m)))
        if d < rules.goal_clearance_m:
            return f"obstacle {i} is {d:.1f} m from the goal ({rules.goal_clearance_m:g} m needed)"
    return None


def flyability_problem(
    obstacles: Sequence[Obstacle],
    waypoints_ne_m: Sequence[PointNE],
    starts_ne_m: Sequence[PointNE],
    safety_distance_m: float,
    rules: FlyabilityRules = DEFAULT_RULES,
) -> str | None:
    """Why the fleet could not fly from its starts to the goal (the last waypoint), or None when it could.

    The steps of the module's docstring, in that order; the first that fails
    is the answer.  The goal is ``waypoints_ne_m[-1]``.
    """
    goal = waypoints_ne_m[-1]
    problem = _shape_problem(obstacles) or _clearance_problem(obstacles, starts_ne_m, goal, rules)
    if problem is not None:
        return problem
    area = mission_area(waypoints_ne_m, starts_ne_m, rules.area_margin_m)
    water = free_water(area, obstacles, safety_distance_m + rules.inflation_margin_m)
    lane = water.buffer(-rules.vehicle_width_m / 2.0, quad_segs=_QUAD_SEGS)
    parts = list(shapely.get_parts(lane))
    goal_part = _component(parts, goal)
    if goal_part is None:
        return "the goal is not in free water one vehicle wide"
    for j, start in enumerate(starts_ne_m):
        part = _component(parts, start)
        if part is None:
            return f"start {j} is not in free water one vehicle wide"
        if part != goal_part:
            return (
                f"no way from start {j} to the goal: the obstacles, grown by d_s + "
                f"{rules.inflation_margin_m:g} m, cut the free water one vehicle wide ({len(parts)} pieces)"
            )
    return None
