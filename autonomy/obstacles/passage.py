"""The passage between two obstacles: the paper's criterion, its Fig. 5 geometry, and the width classes.

Source and what is assumed
--------------------------
The criterion is R. Gomes and F. Lobo Pereira's (the RAS-MPC formation paper
and their ROBOT 2017 paper on formation reconfiguration), as DESIGN 5.7
quotes it: the formation may pass between obstacles O1 and O2 when

    H1 + H2 - R1 - R2 - 2 d_s > 0.

The printed Fig. 5 (H1, H2, L1, L2, point A) could not be retrieved (only
the papers' first pages are in the reference store), so its geometry is
reconstructed, and this is exactly what is assumed::

                                         .---.
                                        ( C2  )   O2, radius R2
                                         '/--'
                                         / H2
      P0 ===========================>===A============> P1   path segment, direction t
      (vehicle)             :          /         :
                            :         / H1       :
                          .-'-.      /           :
                         ( C1  )----'            :
                          '---'  O1, radius R1   :
      |<------- L1 -------->|                    :
      |<------------------ L2 ------------------>|

* A is the point where the path segment crosses the segment of centres
  C1 C2 (the passage's gate); when the path does not cross the free part of
  it, A is the point of the free gate nearest to the path segment.
* H1 = |A - C1| and H2 = |A - C2|, measured along the line of centres, so
  that H1 + H2 = |C1 C2| whenever A lies on it, and the criterion reads:
  the narrowest gap between the circles, |C1 C2| - R1 - R2, exceeds 2 d_s.
  This is the bottleneck every path between the two discs crosses, whatever
  the path's direction.
* L1 and L2 are the along-path distances from the vehicle P0 to the points
  of the path abeam C1 and C2: L_i = (C_i - P0) . t.  They place the pair
  ahead of (or behind) the vehicle; the criterion does not use them.
* d_s for a pair is the mean of the two obstacles' ``safety_m``, so that
  ``2 d_s`` is their sum.

Why not H_i as the perpendicular distances from the path to the centres
(which would make the criterion a corridor parallel to the path)?  On the
paper's own scenario (config/scenarios/paper-fig6.toml) that reading gives
8 + 38 - 18 - 25 - 8 = -5 m for O1-O2, a blocked passage, where the paper's
Fig. 6 tells of a wide one; the line-of-centres reading gives 105.9 m (wide)
for O1-O2 and 6.2 m (thin) for O2-O3 (the file's "14 m gap"), as told.

Width classes, with ``w`` the current pattern's width (the lateral distance
between its outermost vehicles, from the formation layer) and ``m`` a
vehicle's own margin (its beam plus tracking error)::

    wide     H1 + H2 - R1 - R2 - 2 d_s > w + m      the pattern passes as it is
    thin     H1 + H2 - R1 - R2 - 2 d_s > m          one vehicle fits: longitudinal line
    blocked  otherwise                              (tangent circles: gap 0, blocked)

Inequalities are strict: a passage exactly as wide as needed is not wide
enough.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from autonomy.control.cost import circles_ne_m
from autonomy.records import CircleObstacle
from bridge.errors import InputError

__all__ = [
    "Passage",
    "PassageGeometry",
    "PassageWidth",
    "PathRelation",
    "classify_passage",
    "passage_between",
    "passage_criterion_m",
    "passages_along",
]

FloatArray = NDArray[np.float64]

# Distance [m] below which the path counts as crossing the gate (rounding of
# an exact crossing).
_CROSS_TOL_M = 1e-9


class PassageWidth(StrEnum):
    WIDE = "wide"
    THIN = "thin"
    BLOCKED = "blocked"


class PathRelation(StrEnum):
    THROUGH = "through"
    """The path segment crosses the free gate between the two circles."""
    BESIDE = "beside"
    """It does not, but the gate lies ahead within ``reach_m`` of it."""


@dataclass(frozen=True)
class PassageGeometry:
    """Fig. 5's quantities for one pair (see the module docstring).  Lengths in metres."""

    a_ne_m: tuple[float, float]
    h1_m: float
    h2_m: float
    l1_m: float
    l2_m: float
    r1_m: float
    r2_m: float
    safety_m: float
    gap_m: float
    """|C1 C2| - R1 - R2: the narrowest gap (negative when the circles overlap)."""
    criterion_m: float
    """H1 + H2 - R1 - R2 - 2 d_s: the paper's criterion, > 0 to pass."""
    gate_mid_ne_m: tuple[float, float]
    """Middle of the free gate: where a formation centred in the passage crosses it."""
    along_m: float
    """(A - P0) . t: how far ahead the gate is along the path."""
    lateral_m: float
    """Distance from the path segment to A: 0 when the path goes through."""


@dataclass(frozen=True)
class Passage:
    """A passage the path goes through or next to: the pair (indices into the obstacles), geometry, class."""

    first: int
    second: int
    geometry: PassageGeometry
    width: PassageWidth
    relation: PathRelation


def passage_criterion_m(h1_m: float, h2_m: float, r1_m: float, r2_m: float, safety_m: float) -> float:
    """H1 + H2 - R1 - R2 - 2 d_s (Gomes and Lobo Pereira): the free width left once d_s is kept from both."""
    return h1_m + h2_m - r1_m - r2_m - 2.0 * safety_m


def classify_passage(criterion_m: float, pattern_width_m: float, vehicle_margin_m: float) -> PassageWidth:
    """Wide if the criterion exceeds ``pattern_width_m + vehicle_margin_m``, thin if above the margin, else blocked."""
    if not (math.isfinite(pattern_width_m) and pattern_width_m >= 0.0):
        raise InputError(
            f"classify_passage: expected pattern_width_m >= 0 (the pattern's lateral extent), got {pattern_width_m!r}"
        )
    if not (math.isfinite(vehicle_margin_m) and vehicle_margin_m >= 0.0):
        raise InputError(f"classify_passage: expected vehicle_margin_m >= 0, got {vehicle_margin_m!r}")
    if criterion_m > pattern_width_m + vehicle_margin_m:
        return PassageWidth.WIDE
    if criterion_m > vehicle_margin_m:
        return PassageWidth.THIN
    return PassageWidth.BLOCKED


def _cross(a: FloatArray, b: FloatArray) -> float:
    """Planar cross product a_n b_e - a_e b_n."""
    return float(a[0] * b[1] - a[1] * b[0])


def _closest_on_segment(p: FloatArray, a: FloatArray, b: FloatArray) -> tuple[FloatArray, float]:
    """Point of [a, b] nearest p, and its parameter: a + clip(((p - a).(b - a)) / |b - a|^2, 0, 1) (b - a)."""
    d = b - a
    dd = float(d @ d)
    s = 0.0 if dd == 0.0 else min(1.0, max(0.0, float((p - a) @ d) / dd))
    return a + s * d, s


def _segments_closest(p0: FloatArray, p1: FloatArray, q0: FloatArray, q1: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Closest points (on [p0, p1], on [q0, q1]); the crossing point twice when they cross.

    Crossing: with d = p1 - p0, e = q1 - q0, w = q0 - p0 and D = d x e != 0,
    s = (w x e) / D and v = (w x d) / D both in [0, 1].  Otherwise the minimum
    is at an endpoint of one segment against the other.
    """
    d = p1 - p0
    e = q1 - q0
    den = _cross(d, e)
    if den != 0.0:
        w = q0 - p0
        s = _cross(w, e) / den
        v = _cross(w, d) / den
        if 0.0 <= s <= 1.0 and 0.0 <= v <= 1.0:
            x = p0 + s * d
            return x, x
    candidates: list[tuple[FloatArray, FloatArray]] = []
    for q in (q0, q1):
        candidates.append((_closest_on_segment(q, p0, p1)[0], q))
    for p in (p0, p1):
        candidates.append((p, _closest_on_segment(p, q0, q1)[0]))
    return min(candidates, key=lambda c: float(np.hypot(*(c[0] - c[1]))))


def _point(value: tuple[float, float], what: str) -> FloatArray:
    p = np.asarray(value, dtype=np.float64)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise InputError(f"{what}: expected a finite (north, east) pair, got {value!r}")
    return p


def _segment(
    start_ne_m: tuple[float, float], end_ne_m: tuple[float, float]
) -> tuple[FloatArray, FloatArray, float, FloatArray]:
    """The path segment checked: its ends, its length (m, > 0) and its unit direction."""
    p0 = _point(start_ne_m, "passage: start_ne_m")
    p1 = _point(end_ne_m, "passage: end_ne_m")
    length = float(np.hypot(*(p1 - p0)))
    if length == 0.0:
        raise InputError(f"passage: expected a path segment of non-zero length, got start = end = {start_ne_m!r}")
    return p0, p1, length, (p1 - p0) / length


def passage_between(
    o1: CircleObstacle,
    o2: CircleObstacle,
    start_ne_m: tuple[float, float],
    end_ne_m: tuple[float, float],
) -> tuple[PassageGeometry, bool]:
    """Fig. 5's geometry of the pair against the path segment ``start -> end``, and whether the path crosses the gate.

    The free gate is ``[C1 + R1 u, C2 - R2 u]``; when the circles touch or
    overlap it collapses to the point ``C1 + (R1 + g / 2) u`` (g the gap),
    the middle of the overlap.  Coincident centres take ``u`` across the path.
    """
    p0, p1, length, t = _segment(start_ne_m, end_ne_m)
    c1 = _point(o1.center_ne_m, "passage: first obstacle's centre")
    c2 = _point(o2.center_ne_m, "passage: second obstacle's centre")
    r1, r2 = float(o1.radius_m), float(o2.radius_m)
    span = float(np.hypot(*(c2 - c1)))
    u = (c2 - c1) / span if span > 0.0 else np.array([-t[1], t[0]])
    gap = span - r1 - r2
    if gap > 0.0:
        g1, g2 = c1 + r1 * u, c2 - r2 * u
    else:
        g1 = g2 = c1 + (r1 + 0.5 * gap) * u
    on_path, a = _segments_closest(p0, p1, g1, g2)
    lateral = float(np.hypot(*(a - on_path)))
    through = lateral <= _CROSS_TOL_M * max(1.0, length)
    safety = 0.5 * (o1.safety_m + o2.safety_m)
    h1 = float(np.hypot(*(a - c1)))
    h2 = float(np.hypot(*(a - c2)))
    mid = 0.5 * (g1 + g2)
    geometry = PassageGeometry(
        a_ne_m=(float(a[0]), float(a[1])),
        h1_m=h1,
        h2_m=h2,
        l1_m=float((c1 - p0) @ t),
        l2_m=float((c2 - p0) @ t),
        r1_m=r1,
        r2_m=r2,
        safety_m=safety,
        gap_m=gap,
        criterion_m=passage_criterion_m(h1, h2, r1, r2, safety),
        gate_mid_ne_m=(float(mid[0]), float(mid[1])),
        along_m=float((a - p0) @ t),
        lateral_m=0.0 if through else lateral,
    )
    return geometry, through


def passages_along(
    start_ne_m: tuple[float, float],
    end_ne_m: tuple[float, float],
    obstacles: Sequence[CircleObstacle],
    *,
    pattern_width_m: float,
    vehicle_margin_m: float,
    reach_m: float,
) -> tuple[Passage, ...]:
    """The passages the path segment ahead goes through or next to, nearest first.

    Args:
        start_ne_m, end_ne_m: the path segment ahead, from the vehicle (or
            its projection on the path) to the look-ahead point.
        obstacles: the map's circles (keep-clear radii, with d_s).
        pattern_width_m: the current pattern's lateral extent (formation layer).
        vehicle_margin_m: a vehicle's own margin.
        reach_m: a gate farther than this from the segment is not "next to" it.

    A pair is kept when the segment crosses its gate (THROUGH), or when the
    gate is within ``reach_m`` of the segment and not behind its start
    (BESIDE; ``along_m >= 0``).  A pair behind the vehicle is never kept.
    Two kinds of pair are not passages at all:

    * two circles of one obstacle (the same ``obstacle_id``): the map covers
      a wall or a non-convex rock by several circles (map.py's parts), and
      their overlaps, or the gaps under the link distance between them, are
      the obstacle's own body, not water between two obstacles;
    * a pair whose free gate crosses a third circle: that water is not free.
      Between far circles of two walls the gate runs along the walls through
      the circles between, and between the walls of a gap with a rock in it,
      through the rock; the pairs with the third circle are the passages.

    The pairs are screened first, vectorised (with walls as parts, K is a
    hundred circles or more, and the geometry below is scalar): a pair both
    of whose centres lie more than ``reach_m`` to the same side of the path's
    line, or both behind its start, or both more than ``reach_m`` beyond its
    end, cannot be kept (every point of its gate, on the segment of centres,
    is as far), so only the others get the geometry.
    """
    if not (math.isfinite(reach_m) and reach_m >= 0.0):
        raise InputError(f"passages_along: expected reach_m >= 0, got {reach_m!r}")
    found: list[Passage] = []
    pairs = _candidate_pairs(start_ne_m, end_ne_m, obstacles, reach_m)
    crossed = _gates_crossed(*circles_ne_m(obstacles), pairs)
    for (i, j), blocked in zip(pairs, crossed, strict=True):
        if blocked:
            continue
        geometry, through = passage_between(obstacles[i], obstacles[j], start_ne_m, end_ne_m)
        if through:
            relation = PathRelation.THROUGH
        elif geometry.lateral_m <= reach_m and geometry.along_m >= 0.0:
            relation = PathRelation.BESIDE
        else:
            continue
        width = classify_passage(geometry.criterion_m, pattern_width_m, vehicle_margin_m)
        found.append(Passage(i, j, geometry, width, relation))
    found.sort(key=lambda p: (p.geometry.along_m, p.first, p.second))
    return tuple(found)


def _candidate_pairs(
    start_ne_m: tuple[float, float],
    end_ne_m: tuple[float, float],
    obstacles: Sequence[CircleObstacle],
    reach_m: float,
) -> list[tuple[int, int]]:
    """Pairs (i < j) of circles of different obstacles that the screen of :func:`passages_along` leaves."""
    k = len(obstacles)
    if k < 2:
        return []
    p0, _, length, t = _segment(start_ne_m, end_ne_m)
    rel = np.array([o.center_ne_m for o in obstacles], dtype=np.float64) - p0
    along = rel @ t
    cross = rel[:, 1] * t[0] - rel[:, 0] * t[1]
    group = np.array([-1 - n if o.obstacle_id is None else o.obstacle_id for n, o in enumerate(obstacles)])
    i, j = np.triu_indices(k, 1)
    same_side = ((cross[i] > reach_m) & (cross[j] > reach_m)) | ((cross[i] < -reach_m) & (cross[j] < -reach_m))
    behind = (along[i] < 0.0) & (along[j] < 0.0)
    beyond = (along[i] > length + reach_m) & (along[j] > length + reach_m)
    keep = (group[i] != group[j]) & ~same_side & ~behind & ~beyond
    return [(int(a), int(b)) for a, b in zip(i[keep], j[keep], strict=True)]


_PAIRS_PER_BLOCK = 2048
"""Pairs tested against every circle at once in :func:`_gates_crossed` (a block is pairs x circles floats)."""


def _gates_crossed(centres_ne_m: FloatArray, radii_m: FloatArray, pairs: list[tuple[int, int]]) -> NDArray[np.bool_]:
    """(P,) for each pair (i, j) whether its free gate ``[C_i + R_i u, C_j - R_j u]`` enters a third circle
    (R_k, strictly).

    Circles that touch or overlap have no free gate (a point in their
    overlap): nothing crosses it, and the pair reads blocked on its own.
    Vectorised over pairs and circles: with walls as parts and their
    shadows, a map holds hundreds of circles and the pairs run to thousands
    a look; this screen runs before the scalar geometry, which only the
    pairs it leaves get.
    """
    out = np.zeros(len(pairs), dtype=np.bool_)
    if len(pairs) == 0 or radii_m.shape[0] < 3:
        return out
    ij = np.asarray(pairs, dtype=np.intp)
    for lo in range(0, ij.shape[0], _PAIRS_PER_BLOCK):
        i, j = ij[lo : lo + _PAIRS_PER_BLOCK, 0], ij[lo : lo + _PAIRS_PER_BLOCK, 1]
        c1, c2 = centres_ne_m[i], centres_ne_m[j]  # (P, 2)
        span = np.hypot(*(c2 - c1).T)
        gap = span - radii_m[i] - radii_m[j]
        u = (c2 - c1) / np.where(span > 0.0, span, 1.0)[:, None]
        g1 = c1 + radii_m[i][:, None] * u
        rel = centres_ne_m[None] - g1[:, None]  # (P, M, 2)
        s = np.clip(np.einsum("pmk,pk->pm", rel, u), 0.0, np.maximum(gap, 0.0)[:, None])
        off = rel - s[..., None] * u[:, None]
        inside = np.hypot(off[..., 0], off[..., 1]) < radii_m[None]
        rows = np.arange(i.shape[0])
        inside[rows, i] = False
        inside[rows, j] = False
        out[lo : lo + i.shape[0]] = (gap > 0.0) & inside.any(axis=1)
    return out
