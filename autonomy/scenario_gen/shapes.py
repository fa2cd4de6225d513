"""The shapes a generated scenario is made of, from their parameters: paths, walls, rocks, and moving them.

Deterministic and pure (the random numbers are :mod:`autonomy.scenario_gen.draw`'s).
Shapes are built in a local frame and placed: a feature's frame is (along,
cross) metres at a point of the path, along its leg, cross positive to
starboard; the mission frame has the first waypoint at the origin and the
first leg due north, so there along = north and cross = east; the scenario's
frame is the mission frame turned to the first leg's heading psi (clockwise
from north): ``(n, e) -> (n cos psi - e sin psi, n sin psi + e cos psi)``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence

from bridge.errors import InputError
from vehicle_model import Circle, Obstacle, Polygon

__all__ = [
    "along_extent_m",
    "ellipse_polygon",
    "moved",
    "path_length_m",
    "placed",
    "point_on_path",
    "polyline",
    "rotated_ne",
    "star_polygon",
    "wall_segments",
]

PointNE = tuple[float, float]


def rotated_ne(p: PointNE, heading_rad: float) -> PointNE:
    """``p`` (mission frame) in a frame whose north is turned to ``heading_rad``: (along, cross) -> (n, e)."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return (p[0] * c - p[1] * s, p[0] * s + p[1] * c)


def moved(obstacle: Obstacle, f: Callable[[PointNE], PointNE]) -> Obstacle:
    """The obstacle with every point mapped by ``f`` (a rigid motion or a mirror: a circle stays a circle)."""
    if isinstance(obstacle, Circle):
        return Circle(f(obstacle.center_ne_m), obstacle.radius_m)
    return Polygon(tuple(f(v) for v in obstacle.vertices_ne_m))


def polyline(legs_m: Sequence[float], turns_rad: Sequence[float]) -> tuple[PointNE, ...]:
    """Waypoints from the origin, the first leg due north, turning by ``turns_rad[i]`` (starboard +) after leg i."""
    if len(turns_rad) != len(legs_m) - 1:
        raise InputError(f"polyline: expected {len(legs_m) - 1} turns for {len(legs_m)} legs, got {len(turns_rad)}")
    points: list[PointNE] = [(0.0, 0.0)]
    heading = 0.0
    for i, leg in enumerate(legs_m):
        n, e = points[-1]
        points.append((n + leg * math.cos(heading), e + leg * math.sin(heading)))
        if i < len(turns_rad):
            heading += turns_rad[i]
    return tuple(points)


def path_length_m(waypoints_ne_m: Sequence[PointNE]) -> float:
    return sum(math.dist(a, b) for a, b in itertools.pairwise(waypoints_ne_m))


def point_on_path(waypoints_ne_m: Sequence[PointNE], s_m: float) -> tuple[PointNE, float]:
    """The point at arc length ``s_m`` (clamped to the path) and its leg's heading (rad)."""
    left = max(s_m, 0.0)
    for a, b in itertools.pairwise(waypoints_ne_m):
        leg = math.dist(a, b)
        heading = math.atan2(b[1] - a[1], b[0] - a[0])
        if left <= leg or b == waypoints_ne_m[-1]:
            t = min(left / leg, 1.0) if leg > 0.0 else 0.0
            return (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])), heading
        left -= leg
    raise InputError(f"point_on_path: expected at least 2 waypoints, got {len(waypoints_ne_m)}")


def placed(local: Obstacle, at_ne_m: PointNE, heading_rad: float) -> Obstacle:
    """A shape built in a feature frame (along, cross) put at ``at_ne_m``, its along axis on ``heading_rad``."""

    def f(p: PointNE) -> PointNE:
        n, e = rotated_ne(p, heading_rad)
        return (at_ne_m[0] + n, at_ne_m[1] + e)

    return moved(local, f)


def ellipse_polygon(angles_rad: Sequence[float], radius_m: float, aspect: float, tilt_rad: float) -> Polygon:
    """Vertices on an ellipse (semi-axes ``radius_m`` and ``aspect * radius_m``, turned by ``tilt_rad``): convex.

    Any points on an ellipse taken in angular order make a convex polygon
    (the ellipse is the image of a circle under a linear map, which keeps
    convexity).  ``angles_rad`` increasing, spanning less than a turn.
    """
    pts = [(radius_m * math.cos(a), aspect * radius_m * math.sin(a)) for a in angles_rad]
    return Polygon(tuple(rotated_ne(p, tilt_rad) for p in pts))


def star_polygon(angles_rad: Sequence[float], radii_m: Sequence[float]) -> Polygon:
    """Vertex i at ``radii_m[i]`` from the centre on ``angles_rad[i]`` (increasing): simple, star-shaped.

    Not convex when a vertex lies inside the chord of its two neighbours;
    :mod:`autonomy.scenario_gen.draw` makes sure of one such notch.
    """
    return Polygon(tuple((r * math.cos(a), r * math.sin(a)) for a, r in zip(angles_rad, radii_m, strict=True)))


def _rectangle(u0: float, u1: float, thickness_m: float, tilt_rad: float) -> Polygon:
    """The part [u0, u1] of a wall through the origin, running across the path (tilted by ``tilt_rad``)."""
    d = (math.sin(tilt_rad), math.cos(tilt_rad))  # tilt 0: due east in the feature frame, square across the path
    n = (math.cos(tilt_rad), -math.sin(tilt_rad))
    h = thickness_m / 2.0
    corners = ((u0, -h), (u1, -h), (u1, h), (u0, h))
    return Polygon(tuple((u * d[0] + w * n[0], u * d[1] + w * n[1]) for u, w in corners))


def wall_segments(
    gap_centre_m: float, gap_m: float, lengths_m: tuple[float, float], thickness_m: float, tilt_rad: float
) -> tuple[Polygon, Polygon]:
    """A wall across the path at the origin of the feature frame, with a gap: (port part, starboard part).

    The wall's line runs across the path, ``tilt_rad`` off square; the gap of
    ``gap_m`` is centred ``gap_centre_m`` along that line from the path
    (starboard +); the parts run ``lengths_m`` (port, starboard) from the gap's
    edges.  Each part is a ``thickness_m`` rectangle.
    """
    edge_port, edge_starboard = gap_centre_m - gap_m / 2.0, gap_centre_m + gap_m / 2.0
    port = _rectangle(edge_port - lengths_m[0], edge_port, thickness_m, tilt_rad)
    starboard = _rectangle(edge_starboard, edge_starboard + lengths_m[1], thickness_m, tilt_rad)
    return port, starboard


def _points(o: Obstacle) -> list[PointNE]:
    if isinstance(o, Circle):
        (n, e), r = o.center_ne_m, o.radius_m
        return [(n - r, e - r), (n + r, e + r)]
    return list(o.vertices_ne_m)


def along_extent_m(obstacles: Sequence[Obstacle]) -> tuple[float, float]:
    """(smallest, largest) first coordinate of the obstacles' points (feature frame: along)."""
    values = [p[0] for o in obstacles for p in _points(o)]
    return min(values), max(values)
