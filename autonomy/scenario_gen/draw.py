"""The random draws of a generated scenario: missions as users write them, every number from one Generator.

``docs/generated-scenarios.md`` tables every parameter with its range and
law, per kind; the constants below are those tables (a change here is a
change there).  A draw is pure: :func:`draw_scenario` takes a seeded
``numpy.random.Generator`` and always draws the same numbers in the same
order, so one seed gives one scenario.  Whether the draw can be flown is
:mod:`autonomy.scenario_gen.geometry`'s question, asked by
:mod:`autonomy.scenario_gen.generate`.

Order of the draws: the fleet (count, pattern, spacing, d_s), the kind's
scene (path and obstacles, in the mission frame of
:mod:`autonomy.scenario_gen.shapes`), the path speed, the acoustic loss,
the first leg's heading, the current, the surfacings.  Then everything is
turned to the heading and rounded to the decimals the file carries
(``*_DECIMALS``: 0.1 m, 0.1 deg, 0.01 m/s, 1 mm/s toward zero for the
current, 0.01 for the loss, 1 s for the surfacings, 10 s up for the
duration), so the flyability check sees exactly what the file says.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from autonomy.formation import Pattern, slot_offsets
from autonomy.scenario import DEFAULT_SCENARIO_FILE, load_scenario
from autonomy.scenario_gen.shapes import (
    along_extent_m,
    ellipse_polygon,
    moved,
    path_length_m,
    placed,
    point_on_path,
    polyline,
    rotated_ne,
    star_polygon,
    wall_segments,
)
from bridge.errors import ConfigError
from vehicle_model import Circle, Obstacle, Polygon

__all__ = ["Fleet", "GeneratedScenario", "Kind", "draw_scenario"]

PointNE = tuple[float, float]

# --- what the file carries: decimals per quantity (document.py writes them, rounded again) ---
METRES_DECIMALS = 1
"""Positions, radii, spacing, d_s: 0.1 m."""
DEGREES_DECIMALS = 1
SPEED_DECIMALS = 2
CURRENT_DECIMALS = 3
"""1 mm/s, toward zero: a current drawn at most 0.3 m/s is written at most 0.3 m/s."""
LOSS_DECIMALS = 2
SECONDS_DECIMALS = 0

# --- the fleet and the sea, every kind ---
VEHICLES = (3, 8)
SHORT_VEHICLES = (3, 3)
"""Short missions fly in CI: three vehicles, so that each takes seconds."""
SPACING_M = (10.0, 15.0)
SAFETY_DISTANCE_M = (3.0, 5.0)
SPEED_MPS = (1.2, 1.8)
CURRENT_MAX_MPS = 0.3
PAPER_CROSS_CURRENT_MPS = (0.1, 0.3)
LOSS_MAX = 0.4
HEAD_BEHIND_M = 5.0
"""The formation starts in its pattern with its head this far behind the first waypoint (paper-fig6's 5 m)."""
SURFACING_COUNT_P = (0.6, 0.3, 0.1)
"""P(0, 1, 2 surfacings); short missions: SHORT_SURFACING_COUNT_P."""
SHORT_SURFACING_COUNT_P = (0.75, 0.25)
SURFACING_WINDOW = (0.2, 0.7)
"""A surfacing at ASSEMBLY_S plus this fraction of the path's time L / speed."""
SURFACINGS_APART_S = 150.0
"""Two surfacings are at least this far apart (one D at a time); a window narrower than this holds one only."""
VEHICLE_LANE_M = 2.0
"""One vehicle's lane beyond 2 d_s: the avoidance's vehicle_margin_m (a passage is thin when wider)."""

# --- duration: generous, since a run that finishes ends early ---
ASSEMBLY_S = 60.0
"""The start's LOITER: the vehicles reach speed and their slots (about a minute)."""
DURATION_FIXED_S = 300.0
"""The assembly, the end (40 m past the goal, D, the surfacing) and margin."""
DURATION_PATH_FACTOR = 2.0
"""Times the path's time at the path speed, detour included."""
DURATION_PER_SURFACING_S = 240.0

# --- paths ---
LEG_M = (100.0, 300.0)
LEGS_TURN_MAX_DEG = 120.0
ROCKS_LINE_M = (350.0, 700.0)
ROCKS_LEG_M = (200.0, 400.0)
ROCKS_TURN_MAX_DEG = 60.0
STRAIGHT_M = (400.0, 700.0)
SHORT_PATH_M = (150.0, 250.0)
FEATURE_AFTER_START_M = 70.0
"""No obstacle point nearer the first waypoint than this along the path (the formation assembles behind it)."""
FEATURE_BEFORE_GOAL_M = 80.0
"""Nor nearer the goal than this (it stops 40 m past it)."""

# --- features ---
ROCKS_PER_PATH = (1, 3)
CIRCLE_RADIUS_M = (8.0, 25.0)
ROCK_OFF_PATH_M = 10.0
"""A rock's centre is within its radius plus this of the path: on or near it."""
POLYGON_RADIUS_M = (10.0, 25.0)
CONVEX_VERTICES = (6, 12)
CONVEX_ASPECT = (0.4, 1.0)
STAR_VERTICES = (8, 12)
STAR_RADIUS = (0.8, 1.0)
NOTCH_RADIUS = (0.2, 0.3)
"""Notch vertices (1 or 2, not adjacent) at this share of the radius: inside their neighbours' chord."""
WALL_THICKNESS_M = (2.0, 5.0)
WALL_TILT_MAX_DEG = 20.0
WALL_PART_M = (150.0, 250.0)
SHORT_WALL_PART_M = (60.0, 120.0)
GAP_OFF_PATH_M = 15.0
THIN_FREE_M = (5.0, 8.0)
"""A thin gap is 2 d_s + this: one vehicle, with d_s either side (paper-fig6's O2-O3: 6 m)."""
WIDE_EXTRA_M = (5.0, 20.0)
"""A wide gap is 2 d_s + the pattern's width + VEHICLE_LANE_M + this: the pattern passes as it is."""
BLOCKED_FREE_M = (5.0, 20.0)
BLOCKED_PART_M = (30.0, 80.0)
"""The blocked wall's parts are short: both ends within reach."""
PLUG_OVERLAP_M = (2.0, 5.0)
"""The rock closing the gap has radius gap / 2 + this."""
FIELD_ALONG_M = (80.0, 200.0)
FIELD_ACROSS_M = (60.0, 150.0)
SHORT_FIELD_ALONG_M = (50.0, 90.0)
SHORT_FIELD_ACROSS_M = (40.0, 80.0)
FIELD_OFF_PATH_M = 20.0
FIELD_ROCKS = (10, 25)
SHORT_FIELD_ROCKS = (5, 12)
FIELD_ROCK_RADIUS_M = (1.5, 5.0)
FIELD_GAP_EXTRA_M = 5.0
"""Two field rocks' surfaces are at least 2 d_s + this apart: a thin passage between any two."""
FIELD_TRIES_PER_ROCK = 30
PAPER_SHORT_PATH_M = 250.0
PAPER_SHORT_LEAD_M = 110.0
"""Short paper: the thin passage (the file's last two obstacles), the path from this far before it."""


class Kind(StrEnum):
    """What a generated mission is about (``rasauv scenario generate --kind``)."""

    LEGS = "legs"
    CIRCLES = "circles"
    POLYGONS = "polygons"
    WALL_GAP = "wall_gap"
    BLOCKED_GAP = "blocked_gap"
    ROCK_FIELD = "rock_field"
    PAPER = "paper"


@dataclass(frozen=True)
class Fleet:
    """The vehicles (ids 1..count) and their formation."""

    count: int
    pattern: Pattern
    spacing_m: float
    safety_distance_m: float

    @property
    def width_m(self) -> float:
        """The pattern's width: the lateral distance between its outermost slots."""
        return float(np.ptp(slot_offsets(self.pattern, self.count, self.spacing_m)[:, 1]))


@dataclass(frozen=True)
class _Scene:
    """A kind's path and obstacles in the mission frame (first waypoint at the origin, first leg north)."""

    waypoints_ne_m: tuple[PointNE, ...]
    obstacles: tuple[Obstacle, ...]
    feature: str
    detour_m: float
    cross_current: bool = False


@dataclass(frozen=True)
class GeneratedScenario:
    """One drawn mission, in the scenario's frame (NED metres from the origin), rounded as written."""

    seed: int
    kind: Kind
    short: bool
    attempt: int
    """Which draw of (seed, kind, short) this is: 0 unless earlier ones could not be flown."""
    feature: str
    """One line for people on what the kind drew."""
    fleet: Fleet
    waypoints_ne_m: tuple[PointNE, ...]
    speed_mps: float
    current_ne_mps: PointNE
    loss_probability: float
    starts: tuple[tuple[float, float, float], ...]
    """Vehicle i + 1's (north m, east m, heading deg)."""
    obstacles: tuple[Obstacle, ...]
    surfacings: tuple[tuple[float, int], ...]
    """(at_s, vehicle id), in time order."""
    duration_s: float

    @property
    def name(self) -> str:
        return f"gen-{self.kind.value}-{self.seed}" + ("-short" if self.short else "")

    @property
    def path_length_m(self) -> float:
        return path_length_m(self.waypoints_ne_m)


# --- helpers: one number each ---


def _u(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def _count(rng: np.random.Generator, bounds: tuple[int, int]) -> int:
    """A whole number uniform on [low, high], both included."""
    return int(rng.integers(bounds[0], bounds[1] + 1))


def _sign(rng: np.random.Generator) -> float:
    return 1.0 if rng.random() < 0.5 else -1.0


def _r(x: float, digits: int = METRES_DECIMALS) -> float:
    return round(x, digits) + 0.0  # + 0.0: no negative zero in the file


def _rp(p: PointNE) -> PointNE:
    return (_r(p[0]), _r(p[1]))


def _many(n: int, thing: str) -> str:
    return f"{n} {thing}" + ("" if n == 1 else "s")


def _side(cross_m: float) -> str:
    """A cross offset for people: '5 m to port of the path'."""
    if abs(cross_m) < 0.5:
        return "on the path"
    return f"{abs(cross_m):.0f} m to {'port' if cross_m < 0.0 else 'starboard'} of the path"


def _degrees(angle_rad: float) -> str:
    """A signed angle for people, whole degrees: '+56', '-7', '+0' (never '-0')."""
    return f"{round(math.degrees(angle_rad)):+d}"


def _toward_zero(x: float, digits: int) -> float:
    """``x`` cut to ``digits`` decimals toward zero: the double nearest that decimal (n / 10**d, not n * 0.001)."""
    scale = 10.0**digits
    return math.trunc(x * scale) / scale + 0.0


# --- the fleet ---


def _fleet(rng: np.random.Generator, short: bool) -> Fleet:
    count = _count(rng, SHORT_VEHICLES if short else VEHICLES)
    pattern = list(Pattern)[int(rng.integers(len(Pattern)))]
    return Fleet(count, pattern, _r(_u(rng, SPACING_M)), _r(_u(rng, SAFETY_DISTANCE_M)))


# --- the kinds' scenes ---


def _straight(rng: np.random.Generator, short: bool, along_m: tuple[float, float]) -> tuple[float, float]:
    """(path length, feature position along it) for a feature spanning ``along_m`` about its origin.

    The length is uniform on the kind's range, lengthened when the feature
    and the clearances at both ends would not fit; the position uniform
    where they do.
    """
    low, high = SHORT_PATH_M if short else STRAIGHT_M
    back, forward = -along_m[0], along_m[1]
    need = FEATURE_AFTER_START_M + back + forward + FEATURE_BEFORE_GOAL_M
    length = _u(rng, (max(low, need), max(high, need)))
    return length, FEATURE_AFTER_START_M + back + _u(rng, (0.0, length - need))


def _shifted(obstacles: Sequence[Obstacle], along_m: float) -> tuple[Obstacle, ...]:
    return tuple(moved(o, lambda p: (p[0] + along_m, p[1])) for o in obstacles)


def _legs(rng: np.random.Generator, short: bool, fleet: Fleet) -> _Scene:
    if short:
        total = _u(rng, SHORT_PATH_M)
        split = _u(rng, (0.35, 0.65))
        legs = [total] if _count(rng, (1, 2)) == 1 else [total * split, total * (1.0 - split)]
    else:
        legs = [_u(rng, LEG_M) for _ in range(_count(rng, (1, 4)))]
    turns = [_sign(rng) * math.radians(_u(rng, (0.0, LEGS_TURN_MAX_DEG))) for _ in legs[1:]]
    shown = ", ".join(_degrees(t) for t in turns) or "none"
    return _Scene(polyline(legs, turns), (), f"open water, {_many(len(legs), 'leg')}, turns {shown} deg", 0.0)


def _rock_path(rng: np.random.Generator) -> tuple[PointNE, ...]:
    if rng.random() < 0.5:
        return polyline([_u(rng, ROCKS_LINE_M)], [])
    legs = [_u(rng, ROCKS_LEG_M), _u(rng, ROCKS_LEG_M)]
    return polyline(legs, [_sign(rng) * math.radians(_u(rng, (0.0, ROCKS_TURN_MAX_DEG)))])


def _on_path(rng: np.random.Generator, waypoints: Sequence[PointNE], local: Obstacle, radius_m: float) -> Obstacle:
    """``local`` (built about its centre) put on or near the path, uniformly where the clearances allow."""
    length = path_length_m(waypoints)
    low, high = FEATURE_AFTER_START_M + radius_m, length - FEATURE_BEFORE_GOAL_M - radius_m
    s = _u(rng, (low, high)) if high > low else length / 2.0
    reach = radius_m + ROCK_OFF_PATH_M
    cross = _u(rng, (-reach, reach))
    point, heading = point_on_path(waypoints, s)
    return placed(moved(local, lambda p: (p[0], p[1] + cross)), point, heading)


def _one_rock(rng: np.random.Generator, local: Obstacle, radius_m: float) -> _Scene:
    """A short mission's one rock (built about its centre): on or near a straight path sized to fit it."""
    reach = radius_m + ROCK_OFF_PATH_M
    cross = _u(rng, (-reach, reach))
    length, at = _straight(rng, True, (-radius_m, radius_m))
    return _Scene(polyline([length], []), (moved(local, lambda p: (p[0] + at, p[1] + cross)),), "", 0.0)


def _rocks(
    rng: np.random.Generator, short: bool, shapes: list[tuple[Obstacle, float]]
) -> tuple[tuple[PointNE, ...], tuple[Obstacle, ...]]:
    """The path and the rocks (each built about its centre, with its radius) on or near it."""
    if short:
        scene = _one_rock(rng, *shapes[0])
        return scene.waypoints_ne_m, scene.obstacles
    waypoints = _rock_path(rng)
    return waypoints, tuple(_on_path(rng, waypoints, local, radius) for local, radius in shapes)


def _circles(rng: np.random.Generator, short: bool, fleet: Fleet) -> _Scene:
    radii_m = [_u(rng, CIRCLE_RADIUS_M) for _ in range(1 if short else _count(rng, ROCKS_PER_PATH))]
    waypoints, rocks = _rocks(rng, short, [(Circle((0.0, 0.0), r), r) for r in radii_m])
    what = f"{_many(len(rocks), 'circle rock')} (radius {', '.join(f'{r:.0f}' for r in radii_m)} m) on or near the path"
    return _Scene(waypoints, rocks, what, 2.0 * sum(radii_m))


def _convex(rng: np.random.Generator, radius_m: float) -> Polygon:
    k = _count(rng, CONVEX_VERTICES)
    angles = [2.0 * math.pi * (i + _u(rng, (0.0, 1.0))) / k for i in range(k)]
    return ellipse_polygon(angles, radius_m, _u(rng, CONVEX_ASPECT), _u(rng, (0.0, math.pi)))


def _notched(rng: np.random.Generator, radius_m: float) -> Polygon:
    """A star with 1 or 2 notches, not adjacent: each inside its neighbours' chord, so never convex.

    With k >= 8 vertices each jittered within the middle half of its 2 pi / k
    sector, two neighbours of a vertex are at most 1.5 sectors (67.5 deg)
    either side, so their chord passes at least 0.8 R cos 67.5 deg = 0.31 R
    from the centre: a vertex at 0.2-0.3 R is inside it.
    """
    k = _count(rng, STAR_VERTICES)
    angles = [2.0 * math.pi * (i + _u(rng, (0.25, 0.75))) / k for i in range(k)]
    radii = [radius_m * _u(rng, STAR_RADIUS) for _ in range(k)]
    first = _count(rng, (0, k - 1))
    notches = [first] if rng.random() < 0.5 else [first, (first + _count(rng, (2, k - 2))) % k]
    for j in notches:
        radii[j] = radius_m * _u(rng, NOTCH_RADIUS)
    return star_polygon(angles, radii)


def _turned(local: Obstacle, angle_rad: float) -> Obstacle:
    return moved(local, lambda p: rotated_ne(p, angle_rad))


def _polygons(rng: np.random.Generator, short: bool, fleet: Fleet) -> _Scene:
    shapes: list[tuple[Obstacle, float]] = []
    told: list[str] = []
    for _ in range(1 if short else _count(rng, ROCKS_PER_PATH)):
        radius = _u(rng, POLYGON_RADIUS_M)
        convex = rng.random() < 0.5
        local = _convex(rng, radius) if convex else _notched(rng, radius)
        shapes.append((_turned(local, _u(rng, (0.0, 2.0 * math.pi))), radius))
        told.append(f"{'convex' if convex else 'non-convex'} {radius:.0f} m")
    waypoints, rocks = _rocks(rng, short, shapes)
    detour = sum(2.0 * r for _, r in shapes)
    what = f"{_many(len(rocks), 'polygon rock')} ({', '.join(told)}) on or near the path"
    return _Scene(waypoints, rocks, what, detour)


def _wall(rng: np.random.Generator, short: bool, fleet: Fleet, blocked: bool) -> _Scene:
    d_s = fleet.safety_distance_m
    thickness = _u(rng, WALL_THICKNESS_M)
    tilt = math.radians(_u(rng, (-WALL_TILT_MAX_DEG, WALL_TILT_MAX_DEG)))
    centre = _u(rng, (-GAP_OFF_PATH_M, GAP_OFF_PATH_M))
    if blocked:
        width = "blocked"
        free = _u(rng, BLOCKED_FREE_M)
        parts = (_u(rng, BLOCKED_PART_M), _u(rng, BLOCKED_PART_M))
    else:
        width = "thin" if rng.random() < 0.5 else "wide"
        free = _u(rng, THIN_FREE_M) if width == "thin" else fleet.width_m + VEHICLE_LANE_M + _u(rng, WIDE_EXTRA_M)
        part_m = SHORT_WALL_PART_M if short else WALL_PART_M
        parts = (_u(rng, part_m), _u(rng, part_m))
    gap = 2.0 * d_s + free
    obstacles: list[Obstacle] = list(wall_segments(centre, gap, parts, thickness, tilt))
    if blocked:
        plug = gap / 2.0 + _u(rng, PLUG_OVERLAP_M)
        obstacles.append(Circle((centre * math.sin(tilt), centre * math.cos(tilt)), plug))
    length, at = _straight(rng, short, along_extent_m(obstacles))
    ends = (parts[0] + gap / 2.0 - centre, parts[1] + gap / 2.0 + centre)  # from the path, along the wall
    detour = 2.0 * min(ends) + 100.0 if blocked else 2.0 * abs(centre) + 50.0
    what = (
        f"{width} gap of 2 d_s + {free:.1f} m, {_side(centre)}, in a {thickness:.1f} m wall "
        f"{_degrees(tilt)} deg off square (ends {ends[0]:.0f} m to port, {ends[1]:.0f} m to starboard)"
    )
    if blocked:
        what += f", closed by a rock of radius {plug:.1f} m"
    return _Scene(polyline([length], []), _shifted(obstacles, at), what, detour)


def _field(rng: np.random.Generator, short: bool, fleet: Fleet) -> _Scene:
    along = _u(rng, SHORT_FIELD_ALONG_M if short else FIELD_ALONG_M)
    across = _u(rng, SHORT_FIELD_ACROSS_M if short else FIELD_ACROSS_M)
    offset = _u(rng, (-FIELD_OFF_PATH_M, FIELD_OFF_PATH_M))
    wanted = _count(rng, SHORT_FIELD_ROCKS if short else FIELD_ROCKS)
    gap = 2.0 * fleet.safety_distance_m + FIELD_GAP_EXTRA_M
    rocks: list[Circle] = []
    for _ in range(wanted * FIELD_TRIES_PER_ROCK):
        if len(rocks) == wanted:
            break
        radius = _u(rng, FIELD_ROCK_RADIUS_M)
        centre = (_u(rng, (-along / 2.0, along / 2.0)), offset + _u(rng, (-across / 2.0, across / 2.0)))
        if all(math.dist(centre, r.center_ne_m) - radius - r.radius_m >= gap for r in rocks):
            rocks.append(Circle(centre, radius))
    length, at = _straight(rng, short, along_extent_m(rocks))
    what = (
        f"a field of {len(rocks)} rocks (of {wanted} tried) in {along:.0f} m x {across:.0f} m, "
        f"{_side(offset)}, at least 2 d_s + {FIELD_GAP_EXTRA_M:g} m apart"
    )
    return _Scene(polyline([length], []), _shifted(rocks, at), what, across)


@functools.cache
def _paper_sea() -> tuple[tuple[PointNE, ...], tuple[Obstacle, ...]]:
    """paper-fig6's path and obstacles in the mission frame (its first leg due north from the origin)."""
    paper = load_scenario(DEFAULT_SCENARIO_FILE)
    a, b = paper.path.waypoints[0], paper.path.waypoints[1]
    heading = math.atan2(b[1] - a[1], b[0] - a[0])

    def frame(p: Sequence[float]) -> PointNE:
        return rotated_ne((p[0] - a[0], p[1] - a[1]), -heading)

    obstacles = paper.world().obstacles
    if len(obstacles) < 2:
        raise ConfigError(f"{DEFAULT_SCENARIO_FILE}: the paper kind needs the thin passage's two obstacles, got none")
    return tuple(frame(w) for w in paper.path.waypoints), tuple(moved(o, frame) for o in obstacles)


def _paper(rng: np.random.Generator, short: bool, fleet: Fleet) -> _Scene:
    waypoints, obstacles = _paper_sea()
    mirrored = rng.random() < 0.5
    if short:
        obstacles = obstacles[-2:]
        start = along_extent_m(obstacles)[0] - PAPER_SHORT_LEAD_M
        obstacles = _shifted(obstacles, -start)
        waypoints = polyline([PAPER_SHORT_PATH_M], [])
    if mirrored:
        obstacles = tuple(moved(o, lambda p: (p[0], -p[1])) for o in obstacles)
        waypoints = tuple((w[0], -w[1]) for w in waypoints)
    part = "thin passage" if short else "Fig. 6"
    what = f"the paper's {part}, {'mirrored' if mirrored else 'as drawn'}, cross current"
    return _Scene(waypoints, obstacles, what, 100.0, cross_current=True)


def _scene(rng: np.random.Generator, kind: Kind, short: bool, fleet: Fleet) -> _Scene:
    if kind is Kind.LEGS:
        return _legs(rng, short, fleet)
    if kind is Kind.CIRCLES:
        return _circles(rng, short, fleet)
    if kind is Kind.POLYGONS:
        return _polygons(rng, short, fleet)
    if kind is Kind.WALL_GAP or kind is Kind.BLOCKED_GAP:
        return _wall(rng, short, fleet, blocked=kind is Kind.BLOCKED_GAP)
    if kind is Kind.ROCK_FIELD:
        return _field(rng, short, fleet)
    return _paper(rng, short, fleet)


# --- the rest of the mission ---


def _surfacings(rng: np.random.Generator, short: bool, count: int, path_s: float) -> tuple[tuple[float, int], ...]:
    """0, 1 or 2 surfacings (SURFACING_COUNT_P) in the window, each by a different vehicle.

    One: uniform in the window.  Two: the first uniform in the window less
    SURFACINGS_APART_S at its end, the second uniform from the first plus
    SURFACINGS_APART_S to the window's end; a window narrower than
    SURFACINGS_APART_S (a path of under 300 s) holds the first only.
    """
    weights = SHORT_SURFACING_COUNT_P if short else SURFACING_COUNT_P
    n = int(rng.choice(len(weights), p=weights))
    vehicles = [int(v) + 1 for v in rng.choice(count, size=n, replace=False)]
    low, high = (ASSEMBLY_S + f * path_s for f in SURFACING_WINDOW)
    if n == 2 and high - low < SURFACINGS_APART_S:
        n, vehicles = 1, vehicles[:1]
    times: list[float] = []
    if n == 1:
        times = [_u(rng, (low, high))]
    elif n == 2:
        first = _u(rng, (low, high - SURFACINGS_APART_S))
        times = [first, _u(rng, (first + SURFACINGS_APART_S, high))]
    return tuple((_r(t, SECONDS_DECIMALS), v) for t, v in zip(times, vehicles, strict=True))


def _current(rng: np.random.Generator, scene: _Scene, heading_rad: float) -> PointNE:
    if scene.cross_current:
        speed = _u(rng, PAPER_CROSS_CURRENT_MPS)
        n, e = rotated_ne((0.0, _sign(rng) * speed), heading_rad)
    else:
        speed = _u(rng, (0.0, CURRENT_MAX_MPS))
        towards = _u(rng, (0.0, 2.0 * math.pi))
        n, e = speed * math.cos(towards), speed * math.sin(towards)
    return (_toward_zero(n, CURRENT_DECIMALS), _toward_zero(e, CURRENT_DECIMALS))


def _starts(fleet: Fleet, heading_rad: float, heading_deg: float) -> tuple[tuple[float, float, float], ...]:
    offsets = slot_offsets(fleet.pattern, fleet.count, fleet.spacing_m)
    starts = []
    for along, cross in offsets:
        n, e = _rp(rotated_ne((float(along) - HEAD_BEHIND_M, float(cross)), heading_rad))
        starts.append((n, e, heading_deg))
    return tuple(starts)


def draw_scenario(rng: np.random.Generator, kind: Kind, seed: int, short: bool, attempt: int) -> GeneratedScenario:
    """One mission of ``kind`` from ``rng`` (``seed`` and ``attempt`` are recorded, not drawn from)."""
    fleet = _fleet(rng, short)
    scene = _scene(rng, kind, short, fleet)
    speed = _r(_u(rng, SPEED_MPS), SPEED_DECIMALS)
    loss = _r(_u(rng, (0.0, LOSS_MAX)), LOSS_DECIMALS)
    heading_deg = _r(_u(rng, (0.0, 360.0)), DEGREES_DECIMALS) % 360.0
    heading = math.radians(heading_deg)
    current = _current(rng, scene, heading)
    length = path_length_m(scene.waypoints_ne_m)
    surfacings = _surfacings(rng, short, fleet.count, length / speed)
    duration_s = (
        DURATION_FIXED_S
        + DURATION_PATH_FACTOR * (length + scene.detour_m) / speed
        + DURATION_PER_SURFACING_S * len(surfacings)
    )

    def turned(p: PointNE) -> PointNE:
        return _rp(rotated_ne(p, heading))

    return GeneratedScenario(
        seed=seed,
        kind=kind,
        short=short,
        attempt=attempt,
        feature=scene.feature,
        fleet=fleet,
        waypoints_ne_m=tuple(turned(w) for w in scene.waypoints_ne_m),
        speed_mps=speed,
        current_ne_mps=current,
        loss_probability=loss,
        starts=_starts(fleet, heading, heading_deg),
        obstacles=tuple(_rounded(moved(o, turned)) for o in scene.obstacles),
        surfacings=surfacings,
        duration_s=10.0 * math.ceil(duration_s / 10.0),
    )


def _rounded(o: Obstacle) -> Obstacle:
    return Circle(o.center_ne_m, _r(o.radius_m)) if isinstance(o, Circle) else o
