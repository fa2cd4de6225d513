"""The daemon's failsafe geometry: whether the vehicle is inside its geofence."""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["inside_polygon"]


def inside_polygon(point_ne_m: tuple[float, float], vertices_ne_m: Sequence[tuple[float, float]]) -> bool:
    """Whether ``point_ne_m`` lies inside the simple polygon ``vertices_ne_m`` (north, east m; on an edge: inside).

    Ray casting (the even-odd rule, W. R. Franklin's PNPOLY): a ray from the
    point to the east crosses the boundary an odd number of times from
    inside.  O(n) in the vertices; a fence has tens.
    """
    x, y = point_ne_m
    n = len(vertices_ne_m)
    inside = False
    for i in range(n):
        (x1, y1), (x2, y2) = vertices_ne_m[i], vertices_ne_m[(i - 1) % n]
        # on the edge itself: inside (a vehicle on the fence line has not left)
        cross = (x2 - x1) * (y - y1) - (y2 - y1) * (x - x1)
        if abs(cross) <= 1e-9 * max(1.0, abs(x2 - x1) + abs(y2 - y1)) and (
            min(x1, x2) - 1e-9 <= x <= max(x1, x2) + 1e-9 and min(y1, y2) - 1e-9 <= y <= max(y1, y2) + 1e-9
        ):
            return True
        if (x1 > x) != (x2 > x):
            y_cross = y1 + (x - x1) * (y2 - y1) / (x2 - x1)
            if y < y_cross:
                inside = not inside
    return inside
