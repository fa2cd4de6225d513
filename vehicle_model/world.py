"""Static obstacle world of the planar AUV simulator.

Frame and units
---------------
Everything lives in the local NED frame, projected onto the horizontal
plane: a position is ``(north, east)`` in metres and a batch of positions is
an array of shape ``(N, 2)``.  Bearings are radians clockwise from north, so
a ray with bearing ``b`` has the unit direction ``u = (cos b, sin b)`` in
``(north, east)`` components.

Obstacles
---------
Two shapes are supported:

* :class:`Circle` with centre ``c`` and radius ``R``.
* :class:`Polygon`, a simple polygon (convex or not, either orientation)
  given by its vertices; the closing edge last -> first is implicit.

Geometry
--------
Signed distance ``phi(p)`` from a point ``p`` to an obstacle surface is
negative inside, zero on the surface and positive outside:

* circle: ``phi(p) = |p - c| - R``;
* polygon: ``phi(p) = +/- min_e dist(p, e)`` over the edges ``e = [s, s + d]``,
  where ``dist(p, e) = |p - (s + t* d)|`` with
  ``t* = clip(((p - s) . d) / |d|^2, 0, 1)``.  The sign is negative when
  ``p`` is inside by the even-odd (crossing-number) rule: a ray from ``p``
  towards +north crosses the boundary an odd number of times.

A ray ``r(t) = o + t u``, ``t >= 0``, first meets

* a circle at the smallest non-negative root of
  ``t^2 + 2 b t + k = 0`` with ``b = (o - c) . u`` and
  ``k = |o - c|^2 - R^2``;
* a polygon edge ``s + v d`` (``0 <= v <= 1``) at
  ``t = (w x d) / (u x d)``, ``v = (w x u) / (u x d)`` with ``w = s - o``
  and the planar cross product ``a x b = a_n b_e - a_e b_n``.

All queries are vectorised: points are broadcast against the stacked circle
arrays ``(C,)`` and the stacked polygon edges ``(E,)``, and per-polygon
results are reduced with ``numpy.ufunc.reduceat`` over the polygon edge
offsets.  Memory therefore scales as ``O(N * E)`` per query.  The one
exception is :meth:`World.ray_cast_one_m`, the range finder's single ray a
physics step, which meets the circles one by one on floats: for a handful of
circles numpy's per-call overhead is most of the cost of a batched query.

Why polygons
------------
The autonomy models what the range finder sees by circles only.  Polygons
are here so that the simulator can present shapes that circles fit badly
(long walls, concave harbours) and thereby test that approximation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bridge.errors import RasauvError

__all__ = [
    "Circle",
    "Obstacle",
    "Polygon",
    "World",
    "WorldError",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

# Slack on the edge parameter v in [0, 1]: a ray through a shared vertex is
# otherwise allowed to slip between the two adjacent edges by rounding.
_EDGE_PARAM_SLACK = 1e-12

# Relative area below which a polygon is treated as degenerate; relative to
# the squared bounding-box diagonal so the test is scale invariant.
_DEGENERATE_AREA_RATIO = 1e-12


class WorldError(RasauvError, ValueError):
    """Invalid obstacle definition or query arguments."""


def _finite_pair(value: object, what: str) -> tuple[float, float]:
    """Coerce ``value`` to a pair of finite Python floats or raise."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise WorldError(f"{what}: expected a (north, east) pair of numbers, got {value!r}") from exc
    if arr.shape != (2,):
        raise WorldError(f"{what}: expected a (north, east) pair of numbers, got shape {arr.shape}: {value!r}")
    if not np.all(np.isfinite(arr)):
        raise WorldError(f"{what}: expected finite coordinates, got {value!r}")
    return (float(arr[0]), float(arr[1]))


@dataclass(frozen=True)
class Circle:
    """Disc obstacle.

    Attributes:
        center_ne_m: centre ``c = (north, east)`` [m].
        radius_m: radius ``R > 0`` [m].

    Signed distance: ``phi(p) = |p - c| - R``.
    """

    center_ne_m: tuple[float, float]
    radius_m: float

    def __post_init__(self) -> None:
        # Normalised to plain floats so equal circles compare and hash equal
        # whatever numeric types they were built from.
        object.__setattr__(self, "center_ne_m", _finite_pair(self.center_ne_m, "Circle.center_ne_m"))
        try:
            radius = float(self.radius_m)
        except (TypeError, ValueError) as exc:
            raise WorldError(f"Circle.radius_m: expected a finite number > 0, got {self.radius_m!r}") from exc
        if not (math.isfinite(radius) and radius > 0.0):
            raise WorldError(f"Circle.radius_m: expected a finite number > 0, got {radius!r}")
        object.__setattr__(self, "radius_m", radius)


@dataclass(frozen=True)
class Polygon:
    """Simple polygon obstacle, convex or not, in either orientation.

    Attributes:
        vertices_ne_m: vertices ``(north, east)`` [m]; at least three, the
            closing edge last -> first is implicit.

    The enclosed area (shoelace formula)
    ``A = 1/2 |sum_i (n_i e_{i+1} - n_{i+1} e_i)|`` must be non-zero.
    Simplicity (no self-intersection) is assumed, not checked; a
    self-intersecting polygon still gets well-defined even-odd results.
    """

    vertices_ne_m: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        try:
            raw = tuple(self.vertices_ne_m)
        except TypeError as exc:
            raise WorldError(
                f"Polygon.vertices_ne_m: expected a sequence of (north, east) pairs, got {self.vertices_ne_m!r}"
            ) from exc
        if len(raw) < 3:
            raise WorldError(f"Polygon.vertices_ne_m: expected at least 3 vertices, got {len(raw)}")
        vertices = tuple(_finite_pair(v, f"Polygon.vertices_ne_m[{i}]") for i, v in enumerate(raw))
        object.__setattr__(self, "vertices_ne_m", vertices)

        pts = self.vertices_array()
        extent_sq = float(np.sum((pts.max(axis=0) - pts.min(axis=0)) ** 2))
        area = self.area_m2
        if area <= _DEGENERATE_AREA_RATIO * extent_sq:
            raise WorldError(
                f"Polygon.vertices_ne_m: expected a polygon with non-zero area, got "
                f"area {area!r} m^2 (collinear or repeated vertices?): {vertices!r}"
            )

    def vertices_array(self) -> FloatArray:
        """Vertices as a fresh ``(V, 2)`` float array."""
        return np.array(self.vertices_ne_m, dtype=np.float64)

    @property
    def area_m2(self) -> float:
        """Enclosed area ``A`` [m^2] by the shoelace formula (orientation-free)."""
        pts = self.vertices_array()
        nxt = np.roll(pts, -1, axis=0)
        twice_signed = float(np.sum(pts[:, 0] * nxt[:, 1] - nxt[:, 0] * pts[:, 1]))
        return 0.5 * abs(twice_signed)


Obstacle = Circle | Polygon


def _readonly(arr: FloatArray) -> FloatArray:
    arr.flags.writeable = False
    return arr


def _readonly_int(arr: IntArray) -> IntArray:
    arr.flags.writeable = False
    return arr


def _circle_ray_one_m(m_n: float, m_e: float, u_n: float, u_e: float, radius_m: float) -> float:
    """Ray parameter [m] of the first contact with one circle; inf on a miss, 0.0 from inside.

    ``(m_n, m_e) = o - c`` [m] is the ray origin relative to the centre and
    ``(u_n, u_e)`` the unit direction: :meth:`World._circle_ray` for one ray
    and one circle, with the same operations in the same order.
    """
    b = m_n * u_n + m_e * u_e
    k = m_n * m_n + m_e * m_e - radius_m * radius_m
    if k <= 0.0:
        return 0.0
    disc = b * b - k
    if b < 0.0 and disc > 0.0:
        # the near root from the root product t1 t2 = k, as in World._circle_ray
        return k / (math.sqrt(disc) - b)
    return math.inf


def _cross(a_n: FloatArray, a_e: FloatArray, b_n: FloatArray, b_e: FloatArray) -> FloatArray:
    """Planar cross product ``a x b = a_n b_e - a_e b_n`` (broadcasting)."""
    out: FloatArray = a_n * b_e - a_e * b_n
    return out


@dataclass(frozen=True)
class World:
    """Immutable set of obstacles with vectorised geometric queries.

    Attributes:
        obstacles: the ``K`` obstacles; query results use this order.

    At construction the obstacles are packed into stacked arrays: circle
    centres ``(C, 2)`` and radii ``(C,)``, polygon edge starts and ends
    ``(E, 2)`` and the offset of each polygon's first edge ``(P,)`` for
    ``numpy.ufunc.reduceat``.  Queries then cost one broadcast per shape
    family instead of a loop over obstacles.
    """

    obstacles: tuple[Obstacle, ...] = ()

    _circle_index: IntArray = field(init=False, repr=False, compare=False)
    _circle_center_ne_m: FloatArray = field(init=False, repr=False, compare=False)
    _circle_radius_m: FloatArray = field(init=False, repr=False, compare=False)
    _circles: tuple[tuple[float, float, float], ...] = field(init=False, repr=False, compare=False)
    _polygon_index: IntArray = field(init=False, repr=False, compare=False)
    _edge_start_ne_m: FloatArray = field(init=False, repr=False, compare=False)
    _edge_end_ne_m: FloatArray = field(init=False, repr=False, compare=False)
    _edge_offsets: IntArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        obstacles = tuple(self.obstacles)
        for i, obstacle in enumerate(obstacles):
            if not isinstance(obstacle, Circle | Polygon):
                raise WorldError(
                    f"World.obstacles[{i}]: expected a Circle or Polygon, got {type(obstacle).__name__}: {obstacle!r}"
                )
        object.__setattr__(self, "obstacles", obstacles)

        circle_index: list[int] = []
        centers: list[tuple[float, float]] = []
        radii: list[float] = []
        polygon_index: list[int] = []
        starts: list[FloatArray] = []
        offsets: list[int] = []
        n_edges = 0
        for i, obstacle in enumerate(obstacles):
            if isinstance(obstacle, Circle):
                circle_index.append(i)
                centers.append(obstacle.center_ne_m)
                radii.append(obstacle.radius_m)
            else:
                polygon_index.append(i)
                offsets.append(n_edges)
                verts = obstacle.vertices_array()
                starts.append(verts)
                n_edges += verts.shape[0]

        start = np.concatenate(starts) if starts else np.empty((0, 2), dtype=np.float64)
        # End of each edge is the next vertex of the same polygon, wrapping.
        end = np.concatenate([np.roll(s, -1, axis=0) for s in starts]) if starts else np.empty((0, 2), dtype=np.float64)
        set_ = object.__setattr__
        set_(self, "_circle_index", _readonly_int(np.array(circle_index, dtype=np.intp)))
        set_(
            self,
            "_circle_center_ne_m",
            _readonly(np.array(centers, dtype=np.float64).reshape(-1, 2)),
        )
        set_(self, "_circle_radius_m", _readonly(np.array(radii, dtype=np.float64)))
        # (north, east, radius) as floats, for the one-ray query
        set_(self, "_circles", tuple((c[0], c[1], r) for c, r in zip(centers, radii, strict=True)))
        set_(self, "_polygon_index", _readonly_int(np.array(polygon_index, dtype=np.intp)))
        set_(self, "_edge_start_ne_m", _readonly(start))
        set_(self, "_edge_end_ne_m", _readonly(end))
        set_(self, "_edge_offsets", _readonly_int(np.array(offsets, dtype=np.intp)))

    @classmethod
    def empty(cls) -> World:
        """World without obstacles."""
        return cls(())

    def __len__(self) -> int:
        return len(self.obstacles)

    # ------------------------------------------------------------------ #
    # Input coercion
    # ------------------------------------------------------------------ #

    @staticmethod
    def _as_points(points_ne_m: ArrayLike, what: str) -> FloatArray:
        """Coerce to a finite ``(N, 2)`` float array; a ``(2,)`` point gives N = 1."""
        try:
            pts = np.asarray(points_ne_m, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise WorldError(f"{what}: expected numeric (N, 2) array, got {points_ne_m!r}") from exc
        if pts.ndim == 1:
            pts = pts.reshape(1, -1)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise WorldError(f"{what}: expected shape (N, 2) or (2,), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise WorldError(f"{what}: expected finite coordinates, got NaN or inf")
        return pts

    # ------------------------------------------------------------------ #
    # Building blocks, each vectorised over points x shapes
    # ------------------------------------------------------------------ #

    def _inside_polygons(self, pts: FloatArray) -> BoolArray:
        """Even-odd inside test, ``(N, P)``.

        A ray from ``p`` towards +north crosses edge ``[s, f]`` iff the edge
        straddles ``p``'s east coordinate, half-open as
        ``(s_e > p_e) != (f_e > p_e)`` so a vertex on the ray is counted once,
        and the crossing north ``s_n + (p_e - s_e)(f_n - s_n)/(f_e - s_e)``
        lies beyond ``p_n``.
        """
        s = self._edge_start_ne_m
        f = self._edge_end_ne_m
        p_n = pts[:, 0:1]
        p_e = pts[:, 1:2]
        straddles = (s[:, 1] > p_e) != (f[:, 1] > p_e)  # (N, E)
        de = f[:, 1] - s[:, 1]
        # Non-straddling edges (incl. east-constant ones) never count, so a
        # dummy denominator only keeps the division warning-free.
        safe_de = np.where(de != 0.0, de, 1.0)
        crossing_n = s[:, 0] + (p_e - s[:, 1]) * (f[:, 0] - s[:, 0]) / safe_de
        crosses = straddles & (crossing_n > p_n)
        counts = np.add.reduceat(crosses.astype(np.intp), self._edge_offsets, axis=1)
        inside: BoolArray = (counts % 2) == 1
        return inside

    def _circle_signed_distance(self, pts: FloatArray) -> FloatArray:
        """``|p - c| - R``, ``(N, C)``."""
        c = self._circle_center_ne_m
        out: FloatArray = np.hypot(pts[:, 0:1] - c[:, 0], pts[:, 1:2] - c[:, 1]) - self._circle_radius_m
        return out

    def _polygon_signed_distance(self, pts: FloatArray) -> FloatArray:
        """Signed distance to each polygon boundary, ``(N, P)``."""
        s = self._edge_start_ne_m
        d = self._edge_end_ne_m - s  # (E, 2)
        w_n = pts[:, 0:1] - s[:, 0]  # (N, E)
        w_e = pts[:, 1:2] - s[:, 1]
        len_sq = d[:, 0] ** 2 + d[:, 1] ** 2
        # A repeated vertex gives a zero-length edge whose nearest point is
        # its start; t = 0 says exactly that without dividing by zero.
        safe_len_sq = np.where(len_sq > 0.0, len_sq, 1.0)
        t = np.clip((w_n * d[:, 0] + w_e * d[:, 1]) / safe_len_sq, 0.0, 1.0)
        edge_dist = np.hypot(w_n - t * d[:, 0], w_e - t * d[:, 1])
        dist = np.minimum.reduceat(edge_dist, self._edge_offsets, axis=1)
        out: FloatArray = np.where(self._inside_polygons(pts), -dist, dist)
        return out

    def _circle_ray(self, o: FloatArray, u: FloatArray) -> FloatArray:
        """Ray parameter of the first circle contact, ``(N, C)``; inf on a miss."""
        c = self._circle_center_ne_m
        r = self._circle_radius_m
        m_n = o[:, 0:1] - c[:, 0]
        m_e = o[:, 1:2] - c[:, 1]
        b = m_n * u[:, 0:1] + m_e * u[:, 1:2]
        k = m_n**2 + m_e**2 - r**2
        disc = b**2 - k
        origin_inside = k <= 0.0
        # Outside (k > 0) the roots share a sign, so a hit needs the circle
        # ahead (b < 0).  Strict disc > 0: a tangent ray only grazes a point
        # and is reported as a miss, which keeps the result stable to rounding.
        hit_ahead = (k > 0.0) & (b < 0.0) & (disc > 0.0)
        sqrt_disc = np.sqrt(np.where(hit_ahead, disc, 0.0))
        # t = -b - sqrt(disc) cancels badly for small, far circles; the root
        # product t1 t2 = k gives the near root from the well-conditioned far one.
        far_root = np.where(hit_ahead, sqrt_disc - b, 1.0)
        near_root = k / far_root
        out: FloatArray = np.where(origin_inside, 0.0, np.where(hit_ahead, near_root, np.inf))
        return out

    def _polygon_ray(self, o: FloatArray, u: FloatArray) -> FloatArray:
        """Ray parameter of the first polygon boundary contact, ``(N, P)``; inf on a miss."""
        s = self._edge_start_ne_m
        d = self._edge_end_ne_m - s  # (E, 2)
        u_n = u[:, 0:1]
        u_e = u[:, 1:2]
        w_n = s[:, 0] - o[:, 0:1]  # (N, E)
        w_e = s[:, 1] - o[:, 1:2]
        denom = _cross(u_n, u_e, d[:, 0], d[:, 1])
        # A ray parallel to an edge can only run along it; it then enters via
        # a vertex shared with a non-parallel neighbour, which reports the hit.
        valid = denom != 0.0
        safe_denom = np.where(valid, denom, 1.0)
        t = _cross(w_n, w_e, d[:, 0], d[:, 1]) / safe_denom
        v = _cross(w_n, w_e, u_n, u_e) / safe_denom
        hit = valid & (t >= 0.0) & (v >= -_EDGE_PARAM_SLACK) & (v <= 1.0 + _EDGE_PARAM_SLACK)
        t_hit = np.where(hit, t, np.inf)
        first = np.minimum.reduceat(t_hit, self._edge_offsets, axis=1)
        out: FloatArray = np.where(self._inside_polygons(o), 0.0, first)
        return out

    # ------------------------------------------------------------------ #
    # Public queries
    # ------------------------------------------------------------------ #

    def signed_distance_m(self, points_ne_m: ArrayLike) -> FloatArray:
        """Signed distance from each point to each obstacle surface.

        Args:
            points_ne_m: ``(N, 2)`` points ``(north, east)`` [m], or one ``(2,)`` point.

        Returns:
            ``(N, K)`` array, column ``k`` for ``obstacles[k]``: negative
            inside, 0 on the surface, positive outside.  Circle:
            ``|p - c| - R``; polygon: distance to the nearest edge, negated
            inside by the even-odd rule.
        """
        pts = self._as_points(points_ne_m, "signed_distance_m: points_ne_m")
        out = np.empty((pts.shape[0], len(self.obstacles)), dtype=np.float64)
        if self._circle_index.size:
            out[:, self._circle_index] = self._circle_signed_distance(pts)
        if self._polygon_index.size:
            out[:, self._polygon_index] = self._polygon_signed_distance(pts)
        return out

    def clearance_m(self, points_ne_m: ArrayLike) -> FloatArray:
        """Clearance ``min_k phi_k(p)`` [m], ``(N,)``; ``inf`` in an empty world.

        Negative values are the penetration depth into the deepest-reaching
        obstacle's surface (the one whose surface is nearest).
        """
        phi = self.signed_distance_m(points_ne_m)
        if phi.shape[1] == 0:
            return np.full(phi.shape[0], np.inf)
        out: FloatArray = phi.min(axis=1)
        return out

    def nearest_obstacle(self, points_ne_m: ArrayLike) -> IntArray:
        """Index ``argmin_k phi_k(p)`` of the obstacle setting the clearance, ``(N,)``.

        Ties go to the lowest index; ``-1`` in an empty world.
        """
        phi = self.signed_distance_m(points_ne_m)
        if phi.shape[1] == 0:
            return np.full(phi.shape[0], -1, dtype=np.intp)
        out: IntArray = np.argmin(phi, axis=1).astype(np.intp)
        return out

    def collides(self, points_ne_m: ArrayLike, radius_m: float = 0.0) -> BoolArray:
        """Whether a disc of ``radius_m`` at each point overlaps an obstacle, ``(N,)``.

        Collision is ``clearance < radius_m``; touching (equality) is not a
        collision, so a point on a surface with ``radius_m = 0`` is free.
        """
        radius = float(radius_m)
        if not (math.isfinite(radius) and radius >= 0.0):
            raise WorldError(f"collides: expected a finite radius_m >= 0, got {radius_m!r}")
        out: BoolArray = self.clearance_m(points_ne_m) < radius
        return out

    def ray_cast_m(
        self,
        origins_ne_m: ArrayLike,
        bearings_rad: ArrayLike,
        max_range_m: float,
    ) -> FloatArray:
        """Range along each ray to the first obstacle surface.

        Ray ``i`` is ``o_i + t (cos b_i, sin b_i)``, ``t >= 0``.

        Args:
            origins_ne_m: ``(N, 2)`` origins, or one ``(2,)`` origin shared by all rays.
            bearings_rad: ``(N,)`` bearings clockwise from north, or one
                scalar shared by all rays.  Origins and bearings are
                broadcast against each other.
            max_range_m: sensor range [m], ``> 0``; ``inf`` allowed.

        Returns:
            ``(N,)`` ranges [m]: the smallest ``t`` at which the ray meets a
            surface, ``0.0`` if the origin is inside (or on) an obstacle,
            ``inf`` if nothing is met with ``t <= max_range_m``.  A ray that
            only touches a circle tangentially counts as a miss.
        """
        max_range = float(max_range_m)
        if math.isnan(max_range) or max_range <= 0.0:
            raise WorldError(f"ray_cast_m: expected max_range_m > 0, got {max_range_m!r}")
        origins = self._as_points(origins_ne_m, "ray_cast_m: origins_ne_m")
        bearings = np.asarray(bearings_rad, dtype=np.float64)
        if bearings.ndim > 1:
            raise WorldError(f"ray_cast_m: expected bearings_rad of shape (N,) or scalar, got {bearings.shape}")
        if not np.all(np.isfinite(bearings)):
            raise WorldError("ray_cast_m: expected finite bearings_rad, got NaN or inf")
        try:
            o_n, o_e, b = np.broadcast_arrays(origins[:, 0], origins[:, 1], np.atleast_1d(bearings))
        except ValueError as exc:
            raise WorldError(
                f"ray_cast_m: cannot broadcast {origins.shape[0]} origins against "
                f"{bearings.size} bearings; expected equal counts or one of them single"
            ) from exc
        o = np.stack([o_n, o_e], axis=1)
        u = np.stack([np.cos(b), np.sin(b)], axis=1)

        ranges = np.full(o.shape[0], np.inf)
        if self._circle_index.size:
            ranges = np.minimum(ranges, self._circle_ray(o, u).min(axis=1))
        if self._polygon_index.size:
            ranges = np.minimum(ranges, self._polygon_ray(o, u).min(axis=1))
        out: FloatArray = np.where(ranges <= max_range, ranges, np.inf)
        return out

    def ray_cast_one_m(self, origin_n_m: float, origin_e_m: float, bearing_rad: float, max_range_m: float) -> float:
        """:meth:`ray_cast_m` for one ray given as floats; the range [m], ``inf`` on no hit.

        The per-sample query of the range finder.  Circles are met one by one
        on floats (:func:`_circle_ray_one_m`, the same arithmetic as the
        batched query, so the same result); polygons still go through the
        vectorised edge test.
        """
        max_range = float(max_range_m)
        if math.isnan(max_range) or max_range <= 0.0:
            raise WorldError(f"ray_cast_one_m: expected max_range_m > 0, got {max_range_m!r}")
        if not (math.isfinite(origin_n_m) and math.isfinite(origin_e_m)):
            raise WorldError("ray_cast_one_m: origin: expected finite coordinates, got NaN or inf")
        if not math.isfinite(bearing_rad):
            raise WorldError("ray_cast_one_m: expected a finite bearing_rad, got NaN or inf")
        u_n, u_e = math.cos(bearing_rad), math.sin(bearing_rad)
        nearest = math.inf
        for c_n, c_e, radius in self._circles:
            nearest = min(nearest, _circle_ray_one_m(origin_n_m - c_n, origin_e_m - c_e, u_n, u_e, radius))
        if self._polygon_index.size:
            o = np.array([[origin_n_m, origin_e_m]], dtype=np.float64)
            u = np.array([[u_n, u_e]], dtype=np.float64)
            nearest = min(nearest, float(self._polygon_ray(o, u).min()))
        return nearest if nearest <= max_range else math.inf
