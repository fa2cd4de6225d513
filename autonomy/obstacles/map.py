"""The obstacle map: clusters of range-finder points and neighbours' sightings, merged into circles.

Pipeline (DESIGN 5.7), one :meth:`ObstacleMap.tick` at a time::

    pings --PingBuffer.add--> buffer --drain (vectorised)--> world points + sigma
      -> pool of unassigned points (the last ``pool_window_s``)
      -> single-linkage clusters (cluster.py)
      -> a cluster whose points link (within ``merge_gap_m``) to known obstacles'
         own points refines them (merged: points bridged them); else one within
         ``merge_gap_m`` of one bare own (or heard-only) circle refines that one;
         otherwise, with >= ``min_cluster_points`` points, it is a new obstacle;
         otherwise it waits in the pool (and ages out)
      -> each obstacle's own circle: the least-squares circle of its own
         points (fit.py) when they cover under half its outline, else their
         smallest enclosing circle (welzl.py); see :func:`own_circle`
      -> the keep-clear circle: that one inflated by k sigma, or, with
         neighbours' reports, the confidence-weighted mean of it and of
         theirs, enlarged to hold the own points (see fuse_circles).
         Circles never merge obstacles; a neighbour's sighting refines the
         one obstacle with the nearest centre (see add_sighting)

Own points merge by union: an obstacle keeps its own returns (thinned to
their convex hull, which leaves the enclosing circle unchanged, since the
smallest enclosing circle of a set is that of its hull, so memory stays
bounded; the fit then sees the arc's outer points only, which biases a
fitted surface outwards by about the range noise, the safe way).

Neighbours' circles fuse by weight, not by union (:func:`fuse_circles`).  A
neighbour's OBSTACLE is an estimate, not a surface point: a circle fitted to
an arc seen from one side is off mostly along the sender's line of sight,
and the smallest circle holding every vehicle's estimate grows with each
one's error.  That union is what closed paper-fig6's thin passage: three
vehicles' circles of O2 and O3, each within 0.3 m of the true radius but
with centres up to 3 m apart, made circles 3.4 m and 3.8 m too large and the
paper's criterion read -0.4 m where the truth is +6.2 m.  So the keep-clear
circle is the confidence-weighted mean of the estimates (this vehicle's own
keep-clear circle and each neighbour's latest), enlarged only as far as
this vehicle's own points need: every own point stays inside by k times its
own sigma.  Own returns are evidence and are never given up; a neighbour's
circle is weighed.  What a neighbour saw of a side this vehicle has not is
then kept clear of by the weighted circle, not the union; the vehicle that
comes near that side sees it with its own range finder, and its own points
then bind.

Each neighbour's report carries its own id for the obstacle
(:attr:`ObstacleSighting.obstacle_id`): the sender's newer report of it
replaces the older one wherever it was filed, so an early, poor circle that
matched no obstacle here (a phantom, heard-only rock) disappears once the
sender's better estimate lands on the real one.

Keep-clear radius (what the controller gets, as
:class:`autonomy.records.CircleObstacle`)::

    R_keep = R + k sigma,    sigma = max over the obstacle's hull points of sigma_p

with ``R`` the enclosing radius, or for a fitted circle ``max |p - c_fit|``
(every point seen stays inside: see :func:`own_circle`), ``sigma_p`` each
point's 1-sigma uncertainty (points.py: the pose's position std when the
ping was taken, range noise, heading error times range),
``neighbour_sigma_m`` for an obstacle heard of only (the two vehicles'
navigation frames disagree by about that much), and ``k = inflation_sigmas``.
The hull points are the ones that can define the circle, so their
uncertainty is the circle's.  The vehicle's *current* position uncertainty
is not added here: the RAS-MPC tube already widens by it
(Estimate.position_std_m), and adding it twice would close thin passages.
``safety_m`` (d_s) is carried separately, as the controller expects.

Confidence grows with sightings::

    c = 1 - (1 - c_own) prod_j (1 - c_j),    c_own = a (1 - 2^-n)

with ``n`` this vehicle's own sightings of it (ticks in which it got new
points), ``a`` the angular coverage of its own points about their own circle's
centre (1 - the largest angular gap / 2 pi: how much of the outline the
sweeps have seen; about the fitted centre of an arc seen from one side it
is the arc's true share, 0.3 to 0.5 on paper-fig6's rocks), and
``c_j`` the latest confidence neighbour ``j`` reported.  It grows with every
sighting but stays below the coverage, so an obstacle seen from one side
only never reads as fully known; neighbours that saw other sides raise it.
This matches the acoustic OBSTACLE message's "how much of the obstacle the
sender's sweeps have seen".  A heuristic (sightings are not independent),
monotone in sightings and bounded by 1.

Free space (clearing.py): every ping, whatever it returned, is also a look
along its beam (:meth:`ObstacleMap.add_look`).  Once ``clear_looks`` beams
have looked straight through an obstacle since its last own sighting, what
they looked through is not there: those points go, the obstacle is refitted
to the rest, and goes from the map when nothing is left; a neighbour's
report looked through (same sender, same id, about the same place) is not
taken again (:attr:`ObstacleMap.refuted_reports` counts those).  The
points tested are its own cells' points and each neighbour's centre.  Only
while the range finder is seen to work (a return that differs from the ping
before it, within ``clear_alive_s``): a dead or stuck sensor reads as
endless water, and must never wipe the rocks the map holds.  What this
removes is a hull the sweep took for a rock (a broadside hull's run is
smeared wider than a hull by the beam), which otherwise stays a rock on the
map for the whole mission: shipped ``twelve`` held 11 to 31 of them per
vehicle, in open water.

Change signalling: :attr:`ObstacleMap.version` increases when an obstacle is
created, merged into another, or its keep-clear circle moves or grows by more
than ``change_threshold_m``; each tick returns a :class:`MapUpdate` naming
what changed, so the automaton knows when a new obstacle was characterised.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from autonomy.obstacles.clearing import looked_through
from autonomy.obstacles.cluster import cluster_points
from autonomy.obstacles.fit import fit_circle
from autonomy.obstacles.points import PingBuffer, WorldPoints
from autonomy.obstacles.welzl import EnclosingCircle, smallest_enclosing_circle
from autonomy.records import CircleObstacle, Estimate
from bridge.errors import InputError
from bridge.records import RangeFrame

__all__ = [
    "MapUpdate",
    "MappedObstacle",
    "ObstacleMap",
    "ObstacleMapConfig",
    "ObstacleSighting",
    "angular_coverage",
    "body_direction",
    "cell_keys",
    "combine_confidence",
    "fuse_circles",
    "keep_clear_radius_m",
    "one_round_obstacle",
    "own_circle",
    "part_circles",
    "shadow_circles",
    "thin_by_cell",
]

FloatArray = NDArray[np.float64]

_PART_JOIN_GAP_M = 1.0
"""A neighbour's part joins the obstacle whose circle it comes this near, edge to edge (see _track_matching)."""


def _positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    ok = math.isfinite(value) and (value >= 0.0 if allow_zero else value > 0.0)
    if not ok:
        raise InputError(
            f"ObstacleMapConfig.{name}: expected a finite number {'>=' if allow_zero else '>'} 0, got {value!r}"
        )


@dataclass(frozen=True)
class ObstacleMapConfig:
    """How points become obstacles.  Lengths in metres.

    Attributes:
        safety_m: d_s, the clearance the controller keeps from every circle
            (the scenario's ``safety_distance_m``).
        link_distance_m: single-linkage threshold (cluster.py explains 6 m).
        min_cluster_points: points a cluster needs to become a new obstacle.
        merge_gap_m: a cluster with a point closer than this to a known
            obstacle's own points (their hull) refines it, and merges every
            obstacle it so links; failing that, one closer than this to the
            bare own circle (or a heard-only circle) refines the nearest one.
        range_std_m, heading_std_rad: per-ping noise for the point sigma.
        inflation_sigmas: k in R_keep = R + k sigma.
        neighbour_sigma_m: sigma of an obstacle heard of only (its keep-clear
            circle less k times this is its ``radius_m``).
        neighbour_perimeter_points: vertices of the polygon that stands for
            a neighbour's circle when two of its reports must be joined
            (obstacles it saw apart that this map merged).
        min_report_weight: the weight of a report of confidence 0 in the
            fusion (a first sighting still counts, a little).
        pool_window_s: unassigned points older than this are forgotten.
        change_threshold_m: keep-clear changes below this do not bump the version.
        fit_arcs: model an arc seen over less than half the outline by its
            least-squares circle (fit.py) instead of its enclosing circle.
        fit_max_radius_m: a fitted radius above this is implausible (a wall,
            or noise on a flat arc): the enclosing circle is kept.
        fit_max_rms_m: a fit whose points scatter more than this (RMS) about
            it is not of one round obstacle (two rocks in one cluster, a
            rough or angular face): the enclosing circle is kept.
        part_max_radius_m: the largest circle an obstacle that is not one
            round rock (a wall, a non-convex rock: see :func:`one_round_obstacle`)
            is covered by, once its one circle is over twice this; its parts
            are the circles of its own points in the cells of a world grid of
            side ``sqrt(2)`` times this (see :func:`part_circles`).  Why 4 m: a part claims at most its radius
            of water beyond the points it covers (across a wall's face), so a
            passage between a wall and the next obstacle closes by at most
            that on the wall's side; the narrowest passage worth telling apart
            is ``2 d_s`` plus a vehicle's margin (9 m for d_s 4 m, cluster.py),
            and the keep-clear circle already adds k sigma (1.4 to 4.6 m on
            paper-fig6).  Parts of d_s scale (the paper's 4 m; 3.5 to 4.7 m in
            the generated scenarios) keep that loss under d_s; smaller parts
            gain little under the k sigma every circle carries, and cost
            circles (a 200 m wall is 35 to 50 of them) in the controller,
            the passages and the flight log.
        shadow_parts: how many circles of a part's size each part of a face
            seen from one side gets stacked behind it, where its body lies
            (:func:`shadow_circles`, :func:`body_direction`); 0: none.  Six
            parts of 3.5 to 4.5 m reach 20 to 27 m behind the face: the
            depth of the rocks that close the generated blocked gaps (radius
            11 to 16 m).  Two reached 7 to 9 m, and the water behind read
            open: a vehicle pressed into the corner of a wall and such a rock
            took its safe stop's way out through the face (gen-blocked_gap-18,
            -5, -58 and -157-short, 1 to 9 m into the rock).
        clear_lateral_m, clear_beyond_m: a beam looked through a mapped point
            when its axis passed within the first of it and it ran on past it
            by more than the second (clearing.py).  0.5 m: a rock's surface
            point that far from an axis is still met by it unless the axis
            grazes the rock's very edge; 2 m: past the range noise and the
            drift of this vehicle's own navigation between two looks.
        clear_looks: beams looking through an obstacle, with no own sighting
            of it between, before it goes (a broadside hull's phantom is
            looked through 2 to 4 times a sweep).
        clear_alive_s: looks count only this long after the range finder's
            last live return (see the module docstring).
    """

    safety_m: float
    link_distance_m: float = 6.0
    min_cluster_points: int = 5
    merge_gap_m: float = 6.0
    range_std_m: float = 0.1
    heading_std_rad: float = math.radians(0.6)  # AHRS noise 0.5 deg (+) drift 0.25 deg, rounded up
    inflation_sigmas: float = 2.0
    neighbour_sigma_m: float = 1.0
    neighbour_perimeter_points: int = 32
    min_report_weight: float = 0.02
    pool_window_s: float = 10.0
    change_threshold_m: float = 0.25
    fit_arcs: bool = True
    fit_max_radius_m: float = 100.0
    fit_max_rms_m: float = 1.0
    part_max_radius_m: float = 4.0
    shadow_parts: int = 6
    clear_lateral_m: float = 0.5
    clear_beyond_m: float = 2.0
    clear_looks: int = 6
    clear_alive_s: float = 5.0

    def __post_init__(self) -> None:
        _positive("safety_m", self.safety_m, allow_zero=True)
        _positive("link_distance_m", self.link_distance_m)
        _positive("merge_gap_m", self.merge_gap_m, allow_zero=True)
        _positive("range_std_m", self.range_std_m, allow_zero=True)
        _positive("heading_std_rad", self.heading_std_rad, allow_zero=True)
        _positive("inflation_sigmas", self.inflation_sigmas, allow_zero=True)
        _positive("neighbour_sigma_m", self.neighbour_sigma_m, allow_zero=True)
        _positive("pool_window_s", self.pool_window_s)
        _positive("min_report_weight", self.min_report_weight)
        _positive("change_threshold_m", self.change_threshold_m, allow_zero=True)
        _positive("fit_max_radius_m", self.fit_max_radius_m)
        _positive("fit_max_rms_m", self.fit_max_rms_m)
        _positive("part_max_radius_m", self.part_max_radius_m)
        _positive("clear_lateral_m", self.clear_lateral_m)
        _positive("clear_beyond_m", self.clear_beyond_m, allow_zero=True)
        _positive("clear_alive_s", self.clear_alive_s, allow_zero=True)
        if self.clear_looks < 1:
            raise InputError(f"ObstacleMapConfig.clear_looks: expected >= 1, got {self.clear_looks}")
        if self.shadow_parts < 0:
            raise InputError(f"ObstacleMapConfig.shadow_parts: expected >= 0, got {self.shadow_parts}")
        if self.min_cluster_points < 1:
            raise InputError(f"ObstacleMapConfig.min_cluster_points: expected >= 1, got {self.min_cluster_points}")
        if self.neighbour_perimeter_points < 3:
            raise InputError(
                f"ObstacleMapConfig.neighbour_perimeter_points: expected >= 3, got {self.neighbour_perimeter_points}"
            )

    @property
    def part_cell_m(self) -> float:
        """Side of the grid whose cells make the parts: ``sqrt(2) R_part`` (a cell's circle is at most ``R_part``)."""
        return math.sqrt(2.0) * self.part_max_radius_m


@dataclass(frozen=True)
class ObstacleSighting:
    """An obstacle as one vehicle characterised it: what an acoustic OBSTACLE message carries.

    ``radius_m`` is the sender's keep-clear radius of its own points (R + k
    sigma, R of :func:`own_circle`: fitted or enclosing); ``confidence`` in
    [0, 1].  The loop converts the codec's message
    (``centre_x_m, centre_y_m, radius_m, confidence``) into this record.
    """

    t_s: float
    sender_id: int
    center_ne_m: tuple[float, float]
    radius_m: float
    confidence: float
    obstacle_id: int = 0
    """The sender's own id for the obstacle (modulo 64 on the wire): its newer report replaces this one."""

    def __post_init__(self) -> None:
        values = (self.t_s, *self.center_ne_m, self.radius_m, self.confidence)
        if not all(math.isfinite(v) for v in values):
            raise InputError(f"ObstacleSighting: expected finite t_s, centre, radius and confidence, got {self!r}")
        if self.radius_m < 0.0 or not 0.0 <= self.confidence <= 1.0:
            raise InputError(
                f"ObstacleSighting: expected radius_m >= 0 and confidence in [0, 1], "
                f"got {self.radius_m!r} and {self.confidence!r}"
            )


@dataclass(frozen=True)
class MappedObstacle:
    """One obstacle of the map: its circle (every point seen inside it), uncertainty and provenance."""

    obstacle_id: int
    center_ne_m: tuple[float, float]
    radius_m: float
    """Radius holding everything seen of it, before inflation (see ``fitted``)."""
    sigma_m: float
    """1-sigma uncertainty of the points that define the circle."""
    keep_clear_radius_m: float
    """``radius_m + k sigma_m``: the radius the controller keeps d_s clear of."""
    confidence: float
    sightings: int
    first_seen_t_s: float
    last_seen_t_s: float
    own: bool
    """At least one of this vehicle's own sweeps saw it."""
    heard_from: tuple[int, ...]
    """Neighbours whose sightings are merged in."""
    fitted: bool = False
    """The own points' circle is the least-squares fit of their arc (centre) with ``max |p - c|`` (radius),
    not their smallest enclosing circle: they cover under half the outline."""
    parts: tuple[EnclosingCircle, ...] = ()
    """Empty: the obstacle is its one keep-clear circle.  Else it is not one round rock
    (:func:`one_round_obstacle`) and these keep-clear circles, each at most ``part_max_radius_m`` plus
    k sigma, are what the controller keeps clear of; ``center_ne_m`` and the radii above then describe the
    own points' enclosing circle only."""

    @property
    def keep_clear_circles(self) -> tuple[EnclosingCircle, ...]:
        """The circles the controller gets for this obstacle: the parts, or the one keep-clear circle."""
        return self.parts or (EnclosingCircle(self.center_ne_m, self.keep_clear_radius_m),)


@dataclass(frozen=True)
class MapUpdate:
    """What one tick (or one neighbour sighting) changed; ``version`` is the map's after it."""

    version: int
    created: tuple[int, ...] = ()
    refined: tuple[int, ...] = ()
    removed: tuple[int, ...] = ()
    """Obstacles merged into another (the surviving one is in ``refined``)."""

    @property
    def changed(self) -> bool:
        return bool(self.created or self.refined or self.removed)


def keep_clear_radius_m(radius_m: float, sigma_m: float, inflation_sigmas: float) -> float:
    """R_keep = R + k sigma."""
    return radius_m + inflation_sigmas * sigma_m


def combine_confidence(confidences: FloatArray | list[float]) -> float:
    """c = 1 - prod (1 - c_i): the confidence that at least one sighting was right, if they were independent."""
    c = np.clip(np.asarray(confidences, dtype=np.float64), 0.0, 1.0)
    return float(1.0 - np.prod(1.0 - c))


def fuse_circles(circles: list[EnclosingCircle], weights: list[float] | FloatArray) -> EnclosingCircle:
    """The weighted mean of several estimates of one circle: centre and radius averaged with the same weights.

    c = sum w_i c_i / sum w_i,   R = sum w_i R_i / sum w_i,   weights > 0.

    Averaging radius and centre separately keeps an unbiased radius when the
    estimates differ mainly in where they put the centre (arcs seen from
    different sides); their union would add half the centres' spread to it.
    """
    w = np.asarray(weights, dtype=np.float64)
    if len(circles) == 0 or w.shape != (len(circles),) or not np.all(w > 0.0):
        raise InputError(f"fuse_circles: expected one weight > 0 per circle, got {len(circles)} circles, weights {w}")
    centres = np.array([c.center_ne_m for c in circles])
    radii = np.array([c.radius_m for c in circles])
    total = float(w.sum())
    centre = (w @ centres) / total
    return EnclosingCircle((float(centre[0]), float(centre[1])), float(w @ radii) / total)


def holding_points(
    circle: EnclosingCircle, points_ne_m: FloatArray, sigma_m: FloatArray, inflation_sigmas: float
) -> EnclosingCircle:
    """The circle, its radius grown (never shrunk) so that every point is inside by k times its own sigma."""
    if points_ne_m.shape[0] == 0:
        return circle
    d = np.hypot(points_ne_m[:, 0] - circle.center_ne_m[0], points_ne_m[:, 1] - circle.center_ne_m[1])
    need = float((d + inflation_sigmas * sigma_m).max())
    return EnclosingCircle(circle.center_ne_m, max(circle.radius_m, need))


def angular_coverage(points_ne_m: FloatArray, center_ne_m: tuple[float, float]) -> float:
    """Fraction of the full turn the points wrap about a centre: 1 - (largest angular gap) / 2 pi.

    One point (or all at the centre) covers 0; points all round cover -> 1.
    """
    d = points_ne_m - np.asarray(center_ne_m)
    d = d[np.hypot(d[:, 0], d[:, 1]) > 0.0]
    if d.shape[0] < 2:
        return 0.0
    a = np.sort(np.arctan2(d[:, 1], d[:, 0]))
    gaps = np.diff(np.concatenate([a, a[:1] + 2.0 * math.pi]))
    return float(1.0 - gaps.max() / (2.0 * math.pi))


def own_circle(points_ne_m: FloatArray, config: ObstacleMapConfig) -> tuple[EnclosingCircle, bool]:
    """One vehicle's circle of its own points on an obstacle, and whether it is the fitted one.

    The rule: fit the least-squares circle (fit.py); use it when the fit
    exists (not collinear, curvature above the noise), is plausible (radius
    <= ``fit_max_radius_m``, RMS scatter <= ``fit_max_rms_m``) and the points
    cover at most half the outline about the fitted centre (coverage <= 0.5,
    i.e. they all lie within a half-turn of it).  Otherwise the smallest
    enclosing circle (welzl.py).

    Why coverage: points spanning more than a half-turn of a circle (no
    angular gap of pi or more) have that circle as their smallest enclosing
    circle, so Welzl's circle is then exact for a round obstacle, and for a
    non-round one it is still the smallest disc that holds everything seen,
    with no model assumed.  Under a half-turn, Welzl's circle is the circle
    on the chord and bulges towards the viewer; only there does the fit buy
    anything.

    The fitted circle's radius is ``max |p - c_fit|`` over the points, not the
    fitted radius, so every point seen stays inside (it is >= the enclosing
    circle's radius, since that one is the smallest such disc); it sits
    behind the arc where the enclosing circle sat in front of it.
    """
    mec = smallest_enclosing_circle(points_ne_m)
    if not config.fit_arcs or points_ne_m.shape[0] < 3:
        return mec, False
    fit = fit_circle(points_ne_m, noise_floor_m=config.range_std_m)
    if fit is None or fit.radius_m > config.fit_max_radius_m or fit.rms_residual_m > config.fit_max_rms_m:
        return mec, False
    if angular_coverage(points_ne_m, fit.center_ne_m) > 0.5:
        return mec, False
    d = np.hypot(points_ne_m[:, 0] - fit.center_ne_m[0], points_ne_m[:, 1] - fit.center_ne_m[1])
    return EnclosingCircle(fit.center_ne_m, float(d.max())), True


def one_round_obstacle(
    points_ne_m: FloatArray, circle: EnclosingCircle, fitted: bool, config: ObstacleMapConfig
) -> bool:
    """Whether the one circle of :func:`own_circle` models the points, or they are covered by parts.

    One circle (exactly as :func:`own_circle` gives it) when any of:

    * it is the fitted circle: the points lie on an arc of a round rock
      (fit.py's guards and the plausibility bounds held);
    * it is no larger than twice ``part_max_radius_m``: at most two parts'
      worth of water, and a first look of a few returns cannot yet tell a
      wall's face from a rock's arc (on paper-fig6, first looks of 3 to 6
      returns, 4.0 to 5.3 m, whose curvature is under the range noise, were
      parts for a few ticks under a bound of one part, and that alone took
      the fleet's cross-track RMS in A from 1.3 m to 4.8 m, seed 1);
    * a circle fits the points all the same (:func:`fit_circle` exists, RMS
      <= ``fit_max_rms_m``, radius <= ``fit_max_radius_m``) and only the
      coverage rule chose the enclosing circle: seen more than half round,
      the enclosing circle of a round rock is that rock.

    Otherwise no circle models the points: they lie on a line (a wall's face:
    no curvature above the noise), on a curve flatter than any plausible
    rock (the fit's radius above ``fit_max_radius_m``), or scatter more than
    ``fit_max_rms_m`` about their best circle (a wall's face and its end, a
    non-convex rock), and their one enclosing circle, of half the wall's
    length, claims water where nothing was seen: a gap next to the wall, the
    path through it.  Then :func:`part_circles` covers them.

    Why the fit's residual and not a shape ratio (the enclosing circle's
    area against the points' hull, or the principal axes' ratio): an arc of
    a rock seen from one side is as thin as a wall's face (a 60 deg arc of a
    25 m rock is 25 m long and 3.3 m deep, its hull a tenth of its circle);
    what tells them apart is that the arc's points lie on one circle, which
    is what the residual measures, against the range noise (fit.py's
    curvature guard) and against ``fit_max_rms_m``.  On paper-fig6 every
    circle of every vehicle's map is one of these three cases (825 own
    circles flown: the unfitted ones over 8 m with RMS 0.09 to 0.29 m about
    their best circle), so its rocks stay one circle each, as before.
    """
    if fitted or circle.radius_m <= 2.0 * config.part_max_radius_m:
        return True
    fit = fit_circle(points_ne_m, noise_floor_m=config.range_std_m)
    return fit is not None and fit.radius_m <= config.fit_max_radius_m and fit.rms_residual_m <= config.fit_max_rms_m


def cell_keys(points_ne_m: FloatArray, cell_m: float) -> NDArray[np.int64]:
    """The cell of the world grid of side ``cell_m`` each point falls in, as one integer per point.

    Cell ``(i, j) = (floor(n / cell_m), floor(e / cell_m))``, packed as
    ``i * 2^32 + (j mod 2^32)``: unique for |i|, |j| < 2^31, and sorted by
    ``i`` first.  The grid is the world's, not the obstacle's, so a cell's
    circle changes only when points land in that cell.
    """
    ij = np.floor(np.asarray(points_ne_m, dtype=np.float64).reshape(-1, 2) / cell_m).astype(np.int64)
    keys: NDArray[np.int64] = (ij[:, 0] << 32) | (ij[:, 1] & 0xFFFFFFFF)
    return keys


def thin_by_cell(
    points_ne_m: FloatArray, sigma_m: FloatArray, keys: NDArray[np.int64]
) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
    """Each cell's points (and sigmas) thinned to the vertices of their convex hull, in cell order.

    The circle of a cell holds the hull of its points if it holds the
    vertices (a disc is convex), so every point thinned away stays inside
    its cell's part; memory is then bounded by the cells an obstacle covers
    times the vertices of a hull of noisy points in a cell (a handful), not
    by the time it has been seen.
    """
    if keys.size == 0:
        return np.empty((0, 2)), np.empty(0), np.empty(0, dtype=np.int64)
    order = np.argsort(keys, kind="stable")
    p, s, k = points_ne_m[order], sigma_m[order], keys[order]
    out_p: list[FloatArray] = []
    out_s: list[FloatArray] = []
    out_k: list[NDArray[np.int64]] = []
    for idx in np.split(np.arange(k.size), np.flatnonzero(np.diff(k)) + 1):
        hull, hull_sigma = _hull(p[idx], s[idx])
        out_p.append(hull)
        out_s.append(hull_sigma)
        out_k.append(np.full(hull.shape[0], k[idx[0]], dtype=np.int64))
    return np.concatenate(out_p), np.concatenate(out_s), np.concatenate(out_k)


def part_circles(
    points_ne_m: FloatArray, sigma_m: FloatArray, inflation_sigmas: float
) -> tuple[EnclosingCircle, EnclosingCircle]:
    """One part: the smallest enclosing circle of one cell's points, and that circle grown to hold each by k sigma.

    ``(bare, keep)``: ``bare`` has radius at most half the cell's diagonal
    (``part_max_radius_m`` for the map's cells), ``keep`` radius
    ``max(R, max_i |p_i - c| + k sigma_i)`` about the same centre.
    """
    bare = smallest_enclosing_circle(points_ne_m)
    return bare, holding_points(bare, points_ne_m, sigma_m, inflation_sigmas)


def body_direction(points_ne_m: FloatArray, look_sum: FloatArray | None) -> tuple[float, float] | None:
    """The unit direction (north, east) in which a face's body lies behind its returns; None: not known.

    ``look_sum`` is the sum of the unit looks (vehicle to point) of the
    returns.  The face's own normal (across the principal axis of its
    points) turned to point along the looks, where the points show a face
    (two or more, spread along a line); else the mean look itself.  None
    where the looks cancel (seen from both sides: a wall's two faces) or run
    along the face (seen edge on): then nothing is known to lie behind.
    """
    if look_sum is None:
        return None
    norm = float(np.hypot(*look_sum))
    if norm < 1e-9:
        return None
    look = np.asarray(look_sum, dtype=np.float64) / norm
    if points_ne_m.shape[0] >= 2:
        d = points_ne_m - points_ne_m.mean(axis=0)
        _, s, vt = np.linalg.svd(d, full_matrices=False)
        if s[0] > 1e-6 and (s.shape[0] < 2 or s[1] < 0.5 * s[0]):
            normal = np.array([-vt[0, 1], vt[0, 0]])
            along_look = float(normal @ look)
            if abs(along_look) < _EDGE_ON:
                return None
            n = normal if along_look > 0.0 else -normal
            return float(n[0]), float(n[1])
    return float(look[0]), float(look[1])


_EDGE_ON = 0.1
"""|cos| between a face's normal and the looks at it below which it was seen edge on: no side is known."""


def shadow_circles(
    part: EnclosingCircle, direction: tuple[float, float] | None, count: int
) -> tuple[EnclosingCircle, ...]:
    """``count`` circles of the part's radius stacked behind it along ``direction``, each a radius further on.

    A face seen from one side is mapped as parts along the returns; the body
    behind them was never seen, and to the controller it was open water: a
    safe stop took a drift end 10 m inside a rock for clear water 20 m out
    and drove through the face into it (gen-blocked_gap-200-short).  The
    shadows claim what lies behind the face, and no more across it than the
    part itself: a passage beside the face narrows by nothing.
    """
    if direction is None or count <= 0:
        return ()
    (cx, cy), r = part.center_ne_m, part.radius_m
    return tuple(
        EnclosingCircle((cx + j * r * direction[0], cy + j * r * direction[1]), r) for j in range(1, count + 1)
    )


def _hull(points: FloatArray, sigma: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The points (and sigmas) on the convex hull: the only ones that can shape the enclosing circle."""
    if points.shape[0] <= 3:
        return points, sigma
    try:
        keep = ConvexHull(points).vertices
    except QhullError:
        # Collinear or coincident: the extremes along the line of greatest spread.
        d = points - points.mean(axis=0)
        _, _, vt = np.linalg.svd(d, full_matrices=False)
        s = d @ vt[0]
        keep = np.unique([int(np.argmin(s)), int(np.argmax(s))])
    return points[keep], sigma[keep]


def _perimeter(center: tuple[float, float], radius_m: float, n: int) -> FloatArray:
    """Vertices of the regular n-gon circumscribed about the circle: radius R / cos(pi / n)."""
    a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    r = radius_m / math.cos(math.pi / n)
    return np.column_stack((center[0] + r * np.cos(a), center[1] + r * np.sin(a)))


@dataclass
class _Track:
    """One obstacle's mutable state inside the map (never handed out)."""

    obstacle_id: int
    first_seen_t_s: float
    last_seen_t_s: float
    own_points: FloatArray = field(default_factory=lambda: np.empty((0, 2)))
    own_sigma: FloatArray = field(default_factory=lambda: np.empty(0))
    own_sightings: int = 0
    heard: dict[tuple[int, int], ObstacleSighting] = field(default_factory=dict)
    """Each neighbour's latest report, by (sender id, the sender's obstacle id)."""
    sightings: int = 0
    circle: EnclosingCircle = field(default_factory=lambda: EnclosingCircle((0.0, 0.0), 0.0))
    keep: EnclosingCircle = field(default_factory=lambda: EnclosingCircle((0.0, 0.0), 0.0))
    own_circle: EnclosingCircle | None = None
    fitted: bool = False
    sigma_m: float = 0.0
    round: bool = True
    """One circle models it (:func:`one_round_obstacle`); else it is its parts."""
    cell_points: FloatArray = field(default_factory=lambda: np.empty((0, 2)))
    """The own points thinned per cell of the part grid (:func:`thin_by_cell`), with their sigmas and cells."""
    cell_sigma: FloatArray = field(default_factory=lambda: np.empty(0))
    cell_keys: NDArray[np.int64] = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    cell_look: dict[int, FloatArray] = field(default_factory=dict)
    """Cell -> the sum of the unit looks (vehicle to point) of every own return that fell in it."""
    cell_shadows: dict[int, tuple[EnclosingCircle, ...]] = field(default_factory=dict)
    """Cell -> the circles behind its part, where the face's unseen body lies (:func:`shadow_circles`)."""
    dirty: set[int] = field(default_factory=set)
    """Cells whose points changed since their part was last computed."""
    own_parts: dict[int, tuple[EnclosingCircle, EnclosingCircle]] = field(default_factory=dict)
    """Cell -> (bare, keep-clear) part circle of the own points in it (computed while not round)."""
    parts: tuple[EnclosingCircle, ...] = ()
    """The keep-clear circles when not round: the own parts, then the neighbours' circles kept beside them."""
    part_ids: dict[int, int] = field(default_factory=dict)
    """Cell -> the id its part is shared under (the sender's id for it on the wire, modulo 64)."""
    part_shared: dict[int, EnclosingCircle] = field(default_factory=dict)
    versioned: tuple[EnclosingCircle, ...] | None = None
    shared: EnclosingCircle | None = None
    looked_through: int = 0
    """Beams that looked through it since its last own sighting (clearing.py)."""
    cell_looked: NDArray[np.bool_] = field(default_factory=lambda: np.empty(0, dtype=np.bool_))
    """Per cell point: a beam looked through it since the last own sighting."""
    heard_looked: set[tuple[int, int]] = field(default_factory=set)
    """The reports whose centre a beam looked through since the last own sighting."""


class ObstacleMap:
    """One vehicle's obstacle map (stateful; the math is in the module's pure functions).

    Per ping: :meth:`add_ping`.  Per tick: :meth:`tick`, then
    :meth:`obstacles` for the controller and :meth:`sightings_to_share` for
    the acoustic link.  Per OBSTACLE message heard: :meth:`add_sighting`.
    """

    def __init__(self, config: ObstacleMapConfig) -> None:
        self.config = config
        self._buffer = PingBuffer(config.range_std_m, config.heading_std_rad)
        self._pool = WorldPoints.empty()
        self._tracks: dict[int, _Track] = {}
        self._filed: dict[tuple[int, int], int] = {}  # (sender, its obstacle id) -> the track holding that report
        self._next_id = 1
        self._version = 0
        # What obstacles() and records() hand out, built once per change (the loop asks several times a tick).
        self._records: tuple[MappedObstacle, ...] | None = None
        self._obstacles: tuple[CircleObstacle, ...] | None = None
        # Free space: each ping's beam (origin north, east, direction north, east, free range), the last
        # ping's range and when the sensor last returned something that changed.
        self._looks: list[tuple[float, float, float, float, float]] = []
        self._last_range_m: float | None = None
        self._alive_t_s = -math.inf
        self._refuted: dict[tuple[int, int], tuple[float, float]] = {}
        self.cleared = 0
        """Obstacles removed because the range finder looked through them."""
        self.trimmed = 0
        """Obstacles that lost the points the range finder looked through, and kept the rest."""
        self.refuted_reports = 0
        """Neighbours' reports not taken again: of an obstacle this map looked through."""

    @property
    def version(self) -> int:
        """Increases whenever an obstacle is created, merged or changes by more than the threshold."""
        return self._version

    def __len__(self) -> int:
        return len(self._tracks)

    @property
    def points_held(self) -> int:
        """Own points the map keeps, all obstacles: their hulls, and each cell's hull for the parts."""
        return sum(t.own_points.shape[0] + t.cell_points.shape[0] for t in self._tracks.values())

    # ------------------------------------------------------------------ inputs

    def add_ping(self, frame: RangeFrame, estimate: Estimate) -> None:
        """Buffer one range-finder ping with the estimate current when it arrived (cheap: no numpy)."""
        self._buffer.add(frame, estimate)

    def add_look(self, frame: RangeFrame, estimate: Estimate) -> None:
        """One ping as a look along its beam: water up to its return (the maximum range for none).

        Every ping, rock, hull or nothing (cheap: no numpy).
        """
        if frame.range_m is not None and frame.range_m != self._last_range_m:
            self._alive_t_s = frame.t_s
        self._last_range_m = frame.range_m
        free = frame.max_range_m if frame.range_m is None else frame.range_m
        if not (math.isfinite(free) and frame.t_s - self._alive_t_s <= self.config.clear_alive_s):
            return
        b = estimate.psi_rad + frame.bearing_rel_rad
        self._looks.append((estimate.x_m, estimate.y_m, math.cos(b), math.sin(b), free))

    def add_points(self, points: WorldPoints) -> None:
        """Feed already-converted world points (tests, or a batch from a log) into the next tick."""
        self._pool = _concat(self._pool, points)

    def tick(self, t_s: float) -> MapUpdate:
        """Convert buffered pings, cluster the unassigned points, refine or create obstacles."""
        self._pool = _concat(self._pool, self._buffer.drain())
        fresh = self._pool.t_s >= t_s - self.config.pool_window_s
        pool = _select(self._pool, fresh)
        if len(pool) == 0:
            self._pool = pool
            removed: list[int] = []
            trimmed: list[int] = []
            self._clear(set(), removed, trimmed)
            return self._finish([], trimmed, removed) if removed or trimmed else MapUpdate(self._version)
        labels = cluster_points(pool.points_ne_m, self.config.link_distance_m)
        order = np.argsort(labels, kind="stable")
        bounds = np.flatnonzero(np.diff(labels[order])) + 1
        consumed = np.zeros(len(pool), dtype=np.bool_)
        created: list[int] = []
        refined: list[int] = []
        removed = []
        for idx in np.split(order, bounds):
            cluster = _select(pool, idx)
            linked = self._tracks_linked_to(cluster.points_ne_m)
            nearest = None if linked else self._track_nearest_circle(cluster.points_ne_m)
            if linked:
                # The cluster's points link to the own points of every one of these: one obstacle.
                target = self._merge_tracks(linked, removed)
                self._absorb(target, cluster, t_s)
                refined.append(target.obstacle_id)
            elif nearest is not None:
                # Near a circle only (the far side of a fitted one, a heard one): refine that one, merge nothing.
                self._absorb(nearest, cluster, t_s)
                refined.append(nearest.obstacle_id)
            elif len(cluster) >= self.config.min_cluster_points:
                track = self._new_track(t_s)
                self._absorb(track, cluster, t_s)
                created.append(track.obstacle_id)
            else:
                continue
            consumed[idx] = True
        self._pool = _select(pool, ~consumed)
        self._clear(set(created + refined), removed, refined)
        return self._finish(created, refined, removed)

    def add_sighting(self, sighting: ObstacleSighting) -> MapUpdate:
        """Merge a neighbour's sighting into the one obstacle it matches (nearest centre), or make it a new one.

        It matches a track when one circle's centre lies inside the other
        (centre distance < the larger keep-clear radius); of several, the
        nearest centre.  A sighting never merges two tracks: only points that
        link do (see :meth:`tick`).  The sender's latest report of an
        obstacle (same sender, same ``obstacle_id``) replaces its earlier
        one, wherever that was filed: when the estimate moved onto another
        obstacle, the track the old report alone made (heard of only, no
        other report) goes, or takes the new report if it matches nothing
        else, so that the obstacle keeps its id.
        """
        key = (sighting.sender_id, sighting.obstacle_id)
        where = self._refuted.get(key)
        if where is not None:
            if math.dist(where, sighting.center_ne_m) <= max(sighting.radius_m, self.config.clear_beyond_m):
                self.refuted_reports += 1
                return MapUpdate(self._version)
            del self._refuted[key]  # it moved: a new estimate, weighed as any
        old = self._tracks.get(self._filed.get(key, -1))
        track = self._track_matching(sighting.center_ne_m, sighting.radius_m)
        created: list[int] = []
        refined: list[int] = []
        removed: list[int] = []
        if old is not None:
            del old.heard[key]
        if track is None:
            if old is not None and not old.heard and old.own_points.shape[0] == 0:
                track = old
            else:
                track = self._new_track(sighting.t_s)
                created.append(track.obstacle_id)
        if not created:
            refined.append(track.obstacle_id)
        track.heard[key] = sighting
        self._filed[key] = track.obstacle_id
        track.sightings += 1
        track.last_seen_t_s = max(track.last_seen_t_s, sighting.t_s)
        self._refit(track)
        if old is not None and old is not track:
            if old.heard or old.own_points.shape[0]:
                self._refit(old)
                refined.append(old.obstacle_id)
            else:
                del self._tracks[old.obstacle_id]
                removed.append(old.obstacle_id)
        return self._finish(created, refined, removed)

    # ----------------------------------------------------------------- outputs

    def obstacles(self) -> tuple[CircleObstacle, ...]:
        """The obstacles for the controller: keep-clear circles with d_s, in id order (an obstacle's parts together).

        Each circle carries its obstacle's id, so the parts of one wall are
        not read as passages between obstacles (passage.py).
        """
        if self._obstacles is None:
            d_s = self.config.safety_m
            self._obstacles = tuple(
                CircleObstacle(c.center_ne_m, c.radius_m, d_s, r.obstacle_id)
                for r in self.records()
                for c in r.keep_clear_circles
            )
        return self._obstacles

    def records(self) -> tuple[MappedObstacle, ...]:
        """Every obstacle with its provenance, in id order."""
        if self._records is None:
            self._records = tuple(self._record(t) for _, t in sorted(self._tracks.items()))
        return self._records

    def sightings_to_share(self, sender_id: int, t_s: float) -> tuple[ObstacleSighting, ...]:
        """Own obstacles new or changed (by more than the threshold) since last shared, as OBSTACLE contents.

        The circle shared is that of this vehicle's own points only (never
        what it heard), inflated by its own points' sigma.  An obstacle that
        is its parts is shared by :meth:`parts_to_share` instead.
        """
        out: list[ObstacleSighting] = []
        for _, track in sorted(self._tracks.items()):
            own = track.own_circle
            if own is None or not track.round:
                continue
            sigma = float(track.own_sigma.max())
            shared = EnclosingCircle(
                own.center_ne_m, keep_clear_radius_m(own.radius_m, sigma, self.config.inflation_sigmas)
            )
            if track.shared is not None and not self._moved(track.shared, shared):
                continue
            track.shared = shared
            track.part_shared.clear()  # the receivers' copy of the part under this id is replaced: share anew
            own_conf = self._own_confidence(track)
            out.append(
                ObstacleSighting(
                    t_s, sender_id, shared.center_ne_m, shared.radius_m, own_conf, obstacle_id=track.obstacle_id % 64
                )
            )
        return tuple(out)

    def parts_to_share(self, sender_id: int, t_s: float) -> tuple[ObstacleSighting, ...]:
        """The own parts new or changed (by more than the threshold) since last shared: one OBSTACLE each.

        Each part is shared as an obstacle of its own, under an id of its own
        (drawn from the obstacles' ids, so no two alive ids of this map are
        the same before they wrap modulo 64), in the unchanged OBSTACLE
        message (54 bits): beside a NAV a 32-byte frame holds one when
        authenticated (27 bytes; two take 34) and two when not (30 bytes;
        docs/acoustic.md), where a wall's tens of circles in one message
        would not fit at all, and a part index beside the obstacle's id would
        cost bits in every OBSTACLE and buy the receiver nothing it files
        differently.  The first part shared of an obstacle once shared whole
        takes the obstacle's own id, the one nearest that circle's centre: a
        receiver's copy of the one big circle (the wall's, the gap closed)
        is replaced, not left beside the parts.  The receiver files each as
        any sighting (:meth:`add_sighting`).  How often they go: the caller's
        (the vehicle's Avoidance sends parts one at a time, when nothing else
        waits for the link).  Confidence: the obstacle's own.
        """
        out: list[ObstacleSighting] = []
        for _, track in sorted(self._tracks.items()):
            if track.round or not track.own_parts:
                continue
            if track.obstacle_id not in track.part_ids.values():
                old = track.shared
                first = min(track.own_parts, key=lambda key: _distance_to(track.own_parts[key][1], old))
                track.part_ids[first] = track.obstacle_id
                track.shared = None
            conf = self._own_confidence(track)
            for key, keep in _along_the_obstacle(track):
                last = track.part_shared.get(key)
                if last is not None and not self._moved(last, keep):
                    continue
                if key not in track.part_ids:
                    track.part_ids[key] = self._next_id
                    self._next_id += 1
                track.part_shared[key] = keep
                out.append(
                    ObstacleSighting(
                        t_s, sender_id, keep.center_ne_m, keep.radius_m, conf, obstacle_id=track.part_ids[key] % 64
                    )
                )
        return tuple(out)

    # --------------------------------------------------------------- internals

    def _clear(self, sighted: set[int], removed: list[int], trimmed: list[int]) -> None:
        """Count this tick's looks through each obstacle not sighted again; take out what they looked through.

        Once ``clear_looks`` beams have looked through an obstacle since its
        last own sighting, what they passed goes: its own points (each cell's,
        every point a part or the hull stands on) and the neighbours' centres
        that a beam looked through.  What no beam passed stays, and the
        obstacle is refitted to it (``trimmed``); one left with no point and
        no report goes (``removed``).  Whole, a rock went with the echoes of a
        hull that had passed close enough to join it: on gen-paper-176-short
        the 25 m rock was cleared and a vehicle flew 16 m into it.  A beam
        cannot look through a rock's own surface, so those points stay.
        """
        looks, self._looks = self._looks, []
        for oid in sighted:
            if oid in self._tracks:
                self._tracks[oid].looked_through = 0
                self._tracks[oid].heard_looked.clear()
        if not looks or not self._tracks:
            return
        beams = np.array(looks, dtype=np.float64)
        c = self.config
        for oid, track in list(self._tracks.items()):
            if oid in sighted:
                continue
            n = track.cell_points.shape[0]
            if track.cell_looked.shape[0] != n:
                track.cell_looked = np.zeros(n, dtype=np.bool_)
            heard_keys = sorted(track.heard)
            heard = np.array([track.heard[k].center_ne_m for k in heard_keys], dtype=np.float64).reshape(-1, 2)
            through = looked_through(
                beams[:, 0:2],
                beams[:, 2:4],
                beams[:, 4],
                np.concatenate([track.cell_points, heard]),
                lateral_m=c.clear_lateral_m,
                beyond_m=c.clear_beyond_m,
            )
            track.looked_through += int(through.any(axis=1).sum())
            hit: NDArray[np.bool_] = np.asarray(through.any(axis=0))
            track.cell_looked |= hit[:n]
            track.heard_looked.update(key for key, h in zip(heard_keys, hit[n:], strict=True) if h)
            if track.looked_through < c.clear_looks:
                continue
            if self._trim(track):
                trimmed.append(oid)
                self.trimmed += 1
            else:
                del self._tracks[oid]
                removed.append(oid)
                self.cleared += 1

    def _trim(self, track: _Track) -> bool:
        """Drop what the beams looked through (:meth:`_clear`), refit to the rest; False: nothing is left."""
        for key in track.heard_looked:
            report = track.heard.pop(key, None)
            if report is not None:  # not filed elsewhere since (a newer report of it moved)
                self._refuted[key] = report.center_ne_m
                self._filed.pop(key, None)
        gone = track.cell_looked
        emptied = set(np.unique(track.cell_keys[gone]).tolist())
        track.cell_points, track.cell_sigma = track.cell_points[~gone], track.cell_sigma[~gone]
        track.cell_keys = track.cell_keys[~gone]
        left = set(np.unique(track.cell_keys).tolist())
        for key in emptied - left:
            track.own_parts.pop(key, None)
            track.cell_shadows.pop(key, None)
            track.cell_look.pop(key, None)
        # A round track's cells stay dirty until it is not round: an emptied one has no part to compute
        # (paper-fig6 seed 1 stopped on it, a part asked of no points).
        track.dirty.difference_update(emptied - left)
        track.dirty.update(emptied & left)
        # Every point of the hull is one of its cell's hull points: the hull of what is left is theirs.
        track.own_points, track.own_sigma = _hull(track.cell_points, track.cell_sigma)
        track.cell_looked = np.zeros(track.cell_points.shape[0], dtype=np.bool_)
        track.heard_looked.clear()
        track.looked_through = 0
        if track.own_points.shape[0] == 0 and not track.heard:
            return False
        self._refit(track)
        return True

    def _new_track(self, t_s: float) -> _Track:
        track = _Track(self._next_id, t_s, t_s)
        self._tracks[track.obstacle_id] = track
        self._next_id += 1
        return track

    def _tracks_linked_to(self, points: FloatArray) -> list[_Track]:
        """Tracks whose own points some point links to: within ``merge_gap_m`` of their convex hull (single linkage).

        The own points are kept as their hull, so the hull (region) stands
        for them; a neighbour's circle or a fitted far side never links.
        """
        gap = self.config.merge_gap_m
        return [
            t
            for _, t in sorted(self._tracks.items())
            if t.own_points.shape[0] and _distance_to_hull(points, t.own_points) < gap
        ]

    def _track_nearest_circle(self, points: FloatArray) -> _Track | None:
        """The one track whose reference circle the points come nearest, if within ``merge_gap_m``; else None.

        The reference circle is the bare own circle (the fitted circle claims
        the far side of the rock the own points saw), or for a track heard
        of only, its keep-clear circle.  Never the union with what was heard.
        For an obstacle that is its parts, the bare parts: its one enclosing
        circle, of half a wall's length, would take in the next wall's points.
        """
        best: _Track | None = None
        best_gap = self.config.merge_gap_m
        for _, t in sorted(self._tracks.items()):
            if not t.round:
                refs = [bare for bare, _ in t.own_parts.values()]
            elif t.own_circle is not None:
                refs = [t.own_circle]
            else:
                refs = list(t.parts or (t.keep,))
            for ref in refs:
                d = np.hypot(points[:, 0] - ref.center_ne_m[0], points[:, 1] - ref.center_ne_m[1])
                g = float((d - ref.radius_m).min())
                if g < best_gap:
                    best, best_gap = t, g
        return best

    def _track_matching(self, center: tuple[float, float], radius_m: float) -> _Track | None:
        """The track with the nearest centre among those where one circle holds the other's centre.

        For an obstacle that is its parts, each part is such a circle.  A
        part-sized report (:meth:`_part_sized`: a neighbour shares a wall as
        parts) matches a circle it overlaps or comes within
        :data:`_PART_JOIN_GAP_M` of, the nearest edge first: a wall's parts
        are some metres apart and seldom hold each other's centres, so the
        parts of one wall heard one by one join one obstacle here, not one
        each (each new id set off another characterisation in B).  Adjacent
        parts of a face come no further apart than the returns' spacing less
        k sigma each (0.5 m at most on a 200 m face seen whole); across a
        passage worth the name (2 d_s plus a margin: 9 m at least) keep-clear
        circles come within 1 m only when k sigma exceeds 4 m.
        """
        best: _Track | None = None
        best_d = math.inf
        part = self._part_sized(radius_m)
        for _, t in sorted(self._tracks.items()):
            for circle in t.parts or (t.keep,):
                d = math.dist(center, circle.center_ne_m)
                if part:
                    d -= radius_m + circle.radius_m
                    if d < _PART_JOIN_GAP_M and d < best_d:
                        best, best_d = t, d
                elif d < max(radius_m, circle.radius_m) and d < best_d:
                    best, best_d = t, d
        return best

    def _merge_tracks(self, tracks: list[_Track], removed: list[int]) -> _Track:
        """Fold every track after the first into the first (a cluster bridged them: one obstacle)."""
        target = tracks[0]
        for other in tracks[1:]:
            target.own_points = np.concatenate([target.own_points, other.own_points])
            target.own_sigma = np.concatenate([target.own_sigma, other.own_sigma])
            self._add_to_cells(target, other.cell_points, other.cell_sigma)
            for cell, look in other.cell_look.items():
                target.cell_look[cell] = target.cell_look.get(cell, np.zeros(2)) + look
            target.part_ids = {**other.part_ids, **target.part_ids}
            target.own_sightings += other.own_sightings
            for key, report in other.heard.items():
                # Both were separate obstacles to that sender too: both reports are kept, by their own ids.
                target.heard[key] = report
                self._filed[key] = target.obstacle_id
            target.sightings += other.sightings
            target.first_seen_t_s = min(target.first_seen_t_s, other.first_seen_t_s)
            target.last_seen_t_s = max(target.last_seen_t_s, other.last_seen_t_s)
            del self._tracks[other.obstacle_id]
            removed.append(other.obstacle_id)
        return target

    def _absorb(self, track: _Track, cluster: WorldPoints, t_s: float) -> None:
        """Union a cluster's points into a track, refit, and count the sighting."""
        pts = np.concatenate([track.own_points, cluster.points_ne_m])
        sig = np.concatenate([track.own_sigma, cluster.sigma_m])
        hull, hull_sigma = _hull(pts, sig)
        # Most sightings of a rock already seen fall inside the hull of its points (two in three on
        # paper-fig6): the own circle, a function of the hull alone, is then the same and not refitted.
        same = np.array_equal(hull, track.own_points) and np.array_equal(hull_sigma, track.own_sigma)
        track.own_points, track.own_sigma = hull, hull_sigma
        self._add_to_cells(track, cluster.points_ne_m, cluster.sigma_m, cluster.looks)
        track.sightings += 1
        track.own_sightings += 1
        track.last_seen_t_s = max(track.last_seen_t_s, t_s)
        self._refit(track, own_unchanged=same)

    def _add_to_cells(
        self, track: _Track, points: FloatArray, sigma: FloatArray, looks: FloatArray | None = None
    ) -> None:
        """Union points into the track's per-cell store, re-thinning only the cells they fall in; sum their looks."""
        if points.shape[0] == 0:
            return
        keys = cell_keys(points, self.config.part_cell_m)
        if looks is not None:
            cells, which = np.unique(keys, return_inverse=True)
            sums = np.zeros((cells.shape[0], 2))
            np.add.at(sums, which, looks)
            for key, add in zip(cells.tolist(), sums, strict=True):
                track.cell_look[key] = track.cell_look.get(key, np.zeros(2)) + add
        touched = np.isin(track.cell_keys, keys)
        p, s, k = thin_by_cell(
            np.concatenate([track.cell_points[touched], points]),
            np.concatenate([track.cell_sigma[touched], sigma]),
            np.concatenate([track.cell_keys[touched], keys]),
        )
        track.cell_points = np.concatenate([track.cell_points[~touched], p])
        track.cell_sigma = np.concatenate([track.cell_sigma[~touched], s])
        track.cell_keys = np.concatenate([track.cell_keys[~touched], k])
        track.cell_looked = np.zeros(track.cell_keys.shape[0], dtype=np.bool_)  # a sighting: looks count afresh
        track.dirty.update(int(key) for key in np.unique(keys))

    def _refit_parts(self, track: _Track) -> None:
        """The parts of a track no one circle models: each dirty cell's circle, then the neighbours' kept beside.

        A neighbour's circle is kept when its centre is outside every own
        part (the own points already cover that water) and it is part-sized
        (:meth:`_part_sized`): the own points show that the obstacle is not
        one round rock, so a neighbour's one big circle of it is the very
        circle that closed the gap.  Heard circles are not averaged with the
        parts: a part is where own points are.
        """
        c = self.config
        k = c.inflation_sigmas
        for key in sorted(track.dirty):
            inside = track.cell_keys == key
            track.own_parts[key] = part_circles(track.cell_points[inside], track.cell_sigma[inside], k)
            direction = body_direction(track.cell_points[inside], track.cell_look.get(key))
            track.cell_shadows[key] = shadow_circles(track.own_parts[key][1], direction, c.shadow_parts)
        track.dirty.clear()
        own = [keep for _, (_, keep) in sorted(track.own_parts.items())]
        heard = [
            EnclosingCircle(r.center_ne_m, r.radius_m)
            for _, r in sorted(track.heard.items())
            if self._part_sized(r.radius_m) and not any(p.contains(np.array(r.center_ne_m))[0] for p in own)
        ]
        shadows = [circle for _, behind in sorted(track.cell_shadows.items()) for circle in behind]
        track.parts = (*own, *heard, *shadows)

    def _refit(self, track: _Track, own_unchanged: bool = False) -> None:
        """The own points' circle (fitted or enclosing), then the keep-clear circle fused with the neighbours'.

        A neighbour's radius is already a keep-clear radius (its R + k sigma),
        so it enters as it is.  The own circle enters inflated by k times the
        own points' sigma, weighted by this vehicle's own confidence; each
        neighbour's by the confidence it reported (at least
        ``min_report_weight``), its reports of obstacles this map merged
        joined into their enclosing circle first (see the module docstring
        for why a weighted mean and not the union).  The result holds every
        own point by k times its sigma.  ``circle`` is the keep-clear circle
        less k ``sigma_m``.
        """
        c = self.config
        k = c.inflation_sigmas
        if track.own_points.shape[0]:
            if not (own_unchanged and track.own_circle is not None):
                track.own_circle, track.fitted = own_circle(track.own_points, c)
                track.round = one_round_obstacle(track.own_points, track.own_circle, track.fitted, c)
            track.sigma_m = float(track.own_sigma.max())
        else:
            track.own_circle, track.fitted, track.round = None, False, True
            track.sigma_m = c.neighbour_sigma_m
        own = track.own_circle
        if own is not None and not track.round:
            # Not one round rock: its parts for the controller; the own enclosing circle only describes it.
            self._refit_parts(track)
            track.keep = holding_points(
                EnclosingCircle(own.center_ne_m, keep_clear_radius_m(own.radius_m, track.sigma_m, k)),
                track.own_points,
                track.own_sigma,
                k,
            )
            track.circle = own
            return
        track.parts = ()
        estimates: list[EnclosingCircle] = []
        weights: list[float] = []
        if own is not None:
            estimates.append(EnclosingCircle(own.center_ne_m, keep_clear_radius_m(own.radius_m, track.sigma_m, k)))
            weights.append(max(self._own_confidence(track), c.min_report_weight))
        by_sender: dict[int, list[ObstacleSighting]] = {}
        for (sender, _), report in sorted(track.heard.items()):
            by_sender.setdefault(sender, []).append(report)
        heard_parts: list[EnclosingCircle] = []
        n = c.neighbour_perimeter_points
        whole = own is not None and not self._part_sized(own.radius_m)
        for all_reports in by_sender.values():
            small = [r for r in all_reports if self._part_sized(r.radius_m)]
            reports = all_reports
            if len(small) >= 2 or (small and whole):
                # That sender's parts of a wall: circles of their own, never joined (their enclosing circle is
                # the wall's one circle again) nor averaged with this vehicle's circle.  One part beside an own
                # circle larger than any part is a part too: averaged as that sender's whole estimate, the one
                # face part of O2 a neighbour had sent pulled this vehicle's O2 14 m toward O3 (paper-fig6,
                # seed 6); the thin passage read blocked, and the fleet flew it in the triangle, 1.6 m off O2.
                heard_parts += [EnclosingCircle(r.center_ne_m, r.radius_m) for r in small]
                reports = [r for r in all_reports if not self._part_sized(r.radius_m)]
            if not reports:
                continue
            if len(reports) == 1:
                estimates.append(EnclosingCircle(reports[0].center_ne_m, reports[0].radius_m))
            else:
                perimeters = [_perimeter(r.center_ne_m, r.radius_m, n) for r in reports]
                estimates.append(smallest_enclosing_circle(np.concatenate(perimeters)))
            weights.append(max(max(r.confidence for r in reports), c.min_report_weight))
        if not estimates:
            # Heard of only, as a neighbour's parts: described by their enclosing circle, kept clear of as parts.
            outline = np.concatenate([_perimeter(h.center_ne_m, h.radius_m, n) for h in heard_parts])
            track.keep = smallest_enclosing_circle(outline)
            track.circle = EnclosingCircle(track.keep.center_ne_m, max(track.keep.radius_m - k * track.sigma_m, 0.0))
            track.parts = tuple(heard_parts)
            return
        fused = estimates[0] if len(estimates) == 1 else fuse_circles(estimates, weights)
        track.keep = holding_points(fused, track.own_points, track.own_sigma, k)
        track.circle = EnclosingCircle(track.keep.center_ne_m, max(track.keep.radius_m - k * track.sigma_m, 0.0))
        beside = [h for h in heard_parts if not track.keep.contains(np.array(h.center_ne_m))[0]]
        track.parts = (track.keep, *beside) if beside else ()

    def _part_sized(self, radius_m: float) -> bool:
        """A neighbour's report no larger than a part can be: ``2 R_part``.

        A part's keep-clear radius is at most ``R_part + k sigma``; twice the
        bound takes sigma up to ``R_part / k`` (2 m: paper-fig6's worst
        navigation reached 2.3 m, the generated scenarios' under 1 m).  A rock
        that small heard as several reports is kept clear of as those circles
        rather than their enclosing one, which for a rock that small is
        little different.
        """
        return radius_m <= 2.0 * self.config.part_max_radius_m

    def _keep_clear(self, track: _Track) -> tuple[EnclosingCircle, ...]:
        """What the controller gets for the track: its parts, or its one keep-clear circle."""
        return track.parts or (track.keep,)

    def _moved_any(self, a: tuple[EnclosingCircle, ...], b: tuple[EnclosingCircle, ...]) -> bool:
        return len(a) != len(b) or any(self._moved(x, y) for x, y in zip(a, b, strict=True))

    def _moved(self, a: EnclosingCircle, b: EnclosingCircle) -> bool:
        shift = math.hypot(a.center_ne_m[0] - b.center_ne_m[0], a.center_ne_m[1] - b.center_ne_m[1])
        thr = self.config.change_threshold_m
        return shift > thr or abs(a.radius_m - b.radius_m) > thr

    def _finish(self, created: list[int], refined: list[int], removed: list[int]) -> MapUpdate:
        """Bump the version for what changed enough; report it.  Every change to the tracks ends here."""
        self._records = self._obstacles = None
        significant = bool(created or removed)
        for oid in dict.fromkeys(created + refined):
            track = self._tracks.get(oid)
            if track is None:
                continue
            keep = self._keep_clear(track)
            if track.versioned is None or self._moved_any(track.versioned, keep):
                track.versioned = keep
                significant = True
        if significant:
            self._version += 1
        alive = [r for r in dict.fromkeys(refined) if r in self._tracks and r not in created]
        return MapUpdate(self._version, tuple(created), tuple(alive), tuple(removed))

    @staticmethod
    def _own_confidence(t: _Track) -> float:
        """c_own = a (1 - 2^-n): coverage of the own points about the centre, times the sightings' factor."""
        if t.own_sightings == 0 or t.own_circle is None:
            return 0.0
        return angular_coverage(t.own_points, t.own_circle.center_ne_m) * (1.0 - 0.5**t.own_sightings)

    def _record(self, t: _Track) -> MappedObstacle:
        own_conf = self._own_confidence(t)
        latest = [report.confidence for report in t.heard.values()]
        conf = combine_confidence([own_conf, *latest])
        return MappedObstacle(
            obstacle_id=t.obstacle_id,
            center_ne_m=t.circle.center_ne_m,
            radius_m=t.circle.radius_m,
            sigma_m=t.sigma_m,
            keep_clear_radius_m=t.keep.radius_m,
            confidence=conf,
            sightings=t.sightings,
            first_seen_t_s=t.first_seen_t_s,
            last_seen_t_s=t.last_seen_t_s,
            own=t.own_points.shape[0] > 0,
            heard_from=tuple(sorted({sender for sender, _ in t.heard})),
            fitted=t.fitted,
            parts=t.parts,
        )


def _along_the_obstacle(track: _Track) -> list[tuple[int, EnclosingCircle]]:
    """The own parts' (cell, keep-clear circle), in order along the own points' principal axis.

    Shared in this order, a wall's parts reach a receiver each next to the
    last, so each overlaps one heard already and joins its obstacle there.
    """
    d = track.own_points - track.own_points.mean(axis=0)
    axis = np.linalg.svd(d, full_matrices=False)[2][0] if d.shape[0] >= 2 else np.array([1.0, 0.0])
    items = sorted(track.own_parts.items())
    along = [float(np.dot(keep.center_ne_m, axis)) for _, (_, keep) in items]
    return [(key, keep) for _, (key, (_, keep)) in sorted(zip(along, items, strict=True), key=lambda z: z[0])]


def _distance_to(circle: EnclosingCircle, other: EnclosingCircle | None) -> float:
    """Distance between two circles' centres; 0 when there is no other."""
    return 0.0 if other is None else math.dist(circle.center_ne_m, other.center_ne_m)


def _distance_to_hull(points: FloatArray, hull: FloatArray) -> float:
    """Smallest distance from any of ``points`` to the convex polygon ``hull`` (vertices in order; 0 inside).

    ``hull`` is what :func:`_hull` keeps: the vertices of a convex hull in
    order, or one to three points (any order: three points are a triangle
    whatever their order), or a segment's two ends.
    """
    a = hull
    b = np.roll(hull, -1, axis=0)
    ab = b - a  # (H, 2)
    ap = points[:, None, :] - a[None, :, :]  # (N, H, 2)
    len2 = np.einsum("ij,ij->i", ab, ab)
    u = np.clip(np.einsum("nhj,hj->nh", ap, ab) / np.where(len2 > 0.0, len2, 1.0), 0.0, 1.0)
    closest = ap - u[:, :, None] * ab[None, :, :]
    d = np.hypot(closest[:, :, 0], closest[:, :, 1]).min(axis=1)
    if hull.shape[0] >= 3:
        cross = ab[None, :, 0] * ap[:, :, 1] - ab[None, :, 1] * ap[:, :, 0]
        inside = (cross >= 0.0).all(axis=1) | (cross <= 0.0).all(axis=1)
        d = np.where(inside, 0.0, d)
    return float(d.min())


def _concat(a: WorldPoints, b: WorldPoints) -> WorldPoints:
    if len(b) == 0:
        return a
    if len(a) == 0:
        return b
    return WorldPoints(
        np.concatenate([a.t_s, b.t_s]),
        np.concatenate([a.points_ne_m, b.points_ne_m]),
        np.concatenate([a.sigma_m, b.sigma_m]),
        np.concatenate([a.looks, b.looks]),
    )


def _select(p: WorldPoints, which: NDArray[np.bool_] | NDArray[np.intp]) -> WorldPoints:
    return WorldPoints(p.t_s[which], p.points_ne_m[which], p.sigma_m[which], p.looks[which])
