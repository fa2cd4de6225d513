"""A path as the controllers see it: a polyline, its corners rounded, and a reference point moving along it.

The path parameter is the polyline's own arc length sigma (what a user means
by "how far along the path"): the reference point is at sigma(t), the
integral of the reference speed (:class:`SpeedSchedule`).

Corners.  A vehicle cannot turn on a point, so each interior corner i (turn
angle theta_i) is rounded by the arc of radius R tangent to both legs, R the
vehicle's turning radius at a fraction of full rudder; the arc starts
L_i = R tan(theta_i / 2) before the waypoint.  The polyline's stretch
[c_i - L_i, c_i + L_i] (length 2 L_i) is mapped affinely onto the arc
(length R theta_i), so the reference point slows round a corner and leaves it
exactly when the polyline's would: the along-track error on the polyline
stays the same through a turn.  L_i is capped at half of each adjacent leg.

Legs.  The controllers track straight legs (one value table serves every
leg and every slot).  :class:`PathFollower` hands the vehicle to the next
leg when the vehicle itself reaches the arc's start less a turn-in distance
(the speed times ``turn_in_s``, the time the rudder and the yaw rate take to
build up): the lead the corner needs, so the turn is flown, not cut.  On the
active leg i the reference point's along-leg coordinate is the projection
of its position on the rounded path while it is on leg i's stretch (the
arc into the leg and the straight part), and continues with the arc length
beyond it either way: continuous, and exact when the vehicle is on its
reference.

A formation slot's path is the polyline shifted by the slot's offset; it
goes through the same corners, so the same rounding and hand-over keep the
formation's shape in turns.
"""

from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from autonomy.control.types import LegReference
from bridge.errors import ConfigError
from vehicle_model import ModelCoefficients, turning_radius_m

__all__ = ["Path", "PathFollower", "SpeedSchedule", "corner_radius_m"]

FloatArray = NDArray[np.float64]


def corner_radius_m(k: ModelCoefficients, speed_mps: float, rudder_fraction: float = 0.75) -> float:
    """The radius a path's corners are rounded to: the steady turn at ``rudder_fraction`` of full rudder.

    Three quarters of full rudder leaves the controller a quarter to correct
    with; the radius barely depends on speed for this vehicle.
    """
    if not 0.0 < rudder_fraction <= 1.0:
        raise ConfigError(f"corner rudder_fraction must be in (0, 1], got {rudder_fraction}")
    return turning_radius_m(k, max(speed_mps, 0.3), rudder_fraction * k.rudder_max_rad)


@dataclass(frozen=True)
class SpeedSchedule:
    """The reference speed over time: (start time s, speed m/s) steps, the first at the start of the run."""

    steps: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        if not self.steps:
            raise ConfigError("a speed schedule needs at least one (t_s, speed_mps) step")
        times = [t for t, _ in self.steps]
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise ConfigError(f"speed schedule times must increase, got {times}")
        for t, v in self.steps:
            if not (math.isfinite(t) and math.isfinite(v) and v >= 0.0):
                raise ConfigError(f"speed schedule step ({t}, {v}): expected a finite time and a speed >= 0")

    @classmethod
    def constant(cls, speed_mps: float, t0_s: float = 0.0) -> SpeedSchedule:
        return cls(((t0_s, speed_mps),))

    def speed_at(self, t_s: float) -> float:
        if t_s < self.steps[0][0]:
            return 0.0
        speed = self.steps[0][1]
        for t, v in self.steps:
            if t <= t_s:
                speed = v
        return speed

    def time_at_distance(self, distance_m: float) -> float:
        """When the reference point has covered ``distance_m`` (inf if the schedule stops short of it)."""
        covered = 0.0
        for i, (t, v) in enumerate(self.steps):
            end = self.steps[i + 1][0] if i + 1 < len(self.steps) else math.inf
            if v > 0.0 and covered + v * (end - t) >= distance_m:
                return t + (distance_m - covered) / v
            covered += v * (end - t) if math.isfinite(end) else 0.0
        return math.inf

    def distance_at(self, t_s: float) -> float:
        """Metres the reference point has covered by ``t_s`` (zero before the first step)."""
        d = 0.0
        for i, (t, v) in enumerate(self.steps):
            if t_s <= t:
                break
            end = self.steps[i + 1][0] if i + 1 < len(self.steps) else math.inf
            d += v * (min(t_s, end) - t)
        return d


@dataclass(frozen=True)
class Path:
    """A polyline with its interior corners rounded to ``corner_radius_m`` (0: sharp corners)."""

    waypoints_ne_m: tuple[tuple[float, float], ...]
    corner_radius_m: float = 0.0
    _w: FloatArray = field(init=False, repr=False, compare=False)
    _lengths: FloatArray = field(init=False, repr=False, compare=False)
    _dirs: FloatArray = field(init=False, repr=False, compare=False)
    _sigma: FloatArray = field(init=False, repr=False, compare=False)  # arc length at each waypoint
    _tangent: FloatArray = field(init=False, repr=False, compare=False)  # L_i at each waypoint (0 at the ends)
    _turn: FloatArray = field(init=False, repr=False, compare=False)  # signed turn angle at each waypoint
    _scalars: tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]] = field(
        init=False, repr=False, compare=False
    )  # leg headings, sigma at each waypoint, L_i: plain floats for the per-tick scalar geometry
    _legs: tuple[tuple[float, float, float, float, float], ...] = field(init=False, repr=False, compare=False)
    # (north, east of its start, direction north, east, length) of each leg, plain floats: the same
    # arithmetic as the arrays, without numpy's per-call overhead on one point (the loop's every tick)

    def __post_init__(self) -> None:
        if len(self.waypoints_ne_m) < 2:
            raise ConfigError(f"a path needs at least 2 waypoints, got {len(self.waypoints_ne_m)}")
        w = np.asarray(self.waypoints_ne_m, dtype=np.float64)
        if w.ndim != 2 or w.shape[1] != 2 or not np.isfinite(w).all():
            raise ConfigError("path waypoints must be finite [north, east] pairs")
        if not (math.isfinite(self.corner_radius_m) and self.corner_radius_m >= 0.0):
            raise ConfigError(f"corner_radius_m must be finite and >= 0, got {self.corner_radius_m}")
        d = np.diff(w, axis=0)
        lengths = np.hypot(d[:, 0], d[:, 1])
        if (lengths == 0.0).any():
            raise ConfigError("a path may not repeat a waypoint (zero-length leg)")
        dirs = d / lengths[:, None]
        heading = np.arctan2(dirs[:, 1], dirs[:, 0])
        turn = np.zeros(len(w))
        turn[1:-1] = np.angle(np.exp(1j * (heading[1:] - heading[:-1])))
        tangent = self.corner_radius_m * np.tan(np.abs(turn) / 2.0)
        cap = np.full(len(w), np.inf)
        cap[1:-1] = 0.5 * np.minimum(lengths[:-1], lengths[1:])
        tangent = np.minimum(tangent, cap)
        tangent[np.abs(turn) < 1e-9] = 0.0
        for name, value in (
            ("_w", w),
            ("_lengths", lengths),
            ("_dirs", dirs),
            ("_sigma", np.concatenate([[0.0], np.cumsum(lengths)])),
            ("_tangent", tangent),
            ("_turn", turn),
        ):
            object.__setattr__(self, name, value)
        scalars = (tuple(map(float, heading)), tuple(map(float, self._sigma)), tuple(map(float, tangent)))
        object.__setattr__(self, "_scalars", scalars)
        legs = tuple(
            (float(w[i, 0]), float(w[i, 1]), float(dirs[i, 0]), float(dirs[i, 1]), float(lengths[i]))
            for i in range(len(lengths))
        )
        object.__setattr__(self, "_legs", legs)

    @property
    def leg_headings_rad(self) -> tuple[float, ...]:
        """Each leg's heading (rad, clockwise from north), as plain floats."""
        return self._scalars[0]

    @property
    def waypoint_sigma_m(self) -> tuple[float, ...]:
        """The sigma of each waypoint along the (sharp-cornered) polyline, as plain floats."""
        return self._scalars[1]

    @property
    def length_m(self) -> float:
        return float(self._sigma[-1])

    @property
    def n_legs(self) -> int:
        return len(self._lengths)

    def leg_length_m(self, i: int) -> float:
        return float(self._lengths[i])

    def lead_m(self, i: int) -> float:
        """How far before its end leg i hands over: the tangent length of the corner at its end waypoint."""
        return self._scalars[2][i + 1]

    def leg_window(self, i: int) -> tuple[float, float]:
        """The stretch of sigma on which leg i is the geometry: from the arc into it to the arc out of it."""
        return float(self._sigma[i] - self._tangent[i]), float(self._sigma[i + 1] - self._tangent[i + 1])

    def point_at(self, sigma_m: float) -> tuple[float, float]:
        """The reference point on the rounded path at polyline arc length ``sigma_m`` (clamped to the path)."""
        sigmas, tangents = self._scalars[1], self._scalars[2]
        s = min(max(sigma_m, 0.0), sigmas[-1])
        for i in range(1, len(sigmas) - 1):  # inside a corner's stretch: on its arc
            L = tangents[i]
            if L > 0.0 and abs(s - sigmas[i]) < L:
                return self._arc_point(i, (s - (sigmas[i] - L)) / (2.0 * L))
        j = min(bisect.bisect_right(sigmas, s) - 1, len(self._legs) - 1)
        n, e, dn, de, _ = self._legs[j]
        along = s - sigmas[j]
        return n + along * dn, e + along * de

    def _arc_point(self, i: int, fraction: float) -> tuple[float, float]:
        """The point ``fraction`` of the way along corner i's arc (0: its start on leg i - 1)."""
        L, theta = self._tangent[i], self._turn[i]
        radius = L / math.tan(abs(theta) / 2.0)
        start = self._w[i] - L * self._dirs[i - 1]
        side = math.copysign(1.0, theta)  # +1: a turn to starboard (clockwise), the centre to starboard
        d = self._dirs[i - 1]
        normal = side * np.array([-d[1], d[0]])  # towards the centre
        centre = start + radius * normal
        a = fraction * theta
        rel = start - centre
        c, s = math.cos(a), math.sin(a)
        p = centre + np.array([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1]])
        return float(p[0]), float(p[1])

    def reference_along_m(self, i: int, sigma_m: float) -> float:
        """The reference point's coordinate along leg i (m from its start) when it is at ``sigma_m``."""
        lo, hi = self.leg_window(i)

        def project(s: float) -> float:
            return self.point_along_m(i, *self.point_at(s))

        if sigma_m < lo:
            return project(lo) - (lo - sigma_m)
        if sigma_m > hi:
            return project(hi) + (sigma_m - hi)
        return project(sigma_m)

    def point_along_m(self, i: int, x_m: float, y_m: float) -> float:
        """A point's coordinate along leg i's line (m from its start)."""
        d = self._dirs[i]
        return float((x_m - self._w[i, 0]) * d[0] + (y_m - self._w[i, 1]) * d[1])

    def leg(self, i: int, along_m: float, t_s: float, speed_mps: float) -> LegReference:
        a, b = self.waypoints_ne_m[i], self.waypoints_ne_m[i + 1]
        return LegReference(start_ne_m=a, end_ne_m=b, along_m=along_m, t_s=t_s, speed_mps=speed_mps)

    def project_sigma_m(self, x_m: float, y_m: float) -> float:
        """:meth:`project`'s sigma for one point, in plain floats (the same arithmetic, a tenth of the time)."""
        best_d, best = math.inf, 0.0
        sigmas = self._scalars[1]
        for j, (n, e, dn, de, length) in enumerate(self._legs):
            t = min(max((x_m - n) * dn + (y_m - e) * de, 0.0), length)
            d = math.hypot(x_m - (n + t * dn), y_m - (e + t * de))
            if d < best_d:
                best_d, best = d, sigmas[j] + t
        return best

    def project(self, points_ne_m: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Nearest point of the polyline (sharp corners) to each point: (sigma m, signed distance m, heading rad).

        points_ne_m: (N, 2).  The distance is positive to starboard of the
        nearest leg; heading is that leg's.  What a user measures a track
        against: a vehicle that turns early is not charged against a leg it has
        left, and one that cuts a corner is charged for it.
        """
        p = np.atleast_2d(np.asarray(points_ne_m, dtype=np.float64))
        a = self._w[:-1]  # (L, 2)
        rel = p[:, None, :] - a[None]  # (N, L, 2)
        t = np.clip((rel * self._dirs[None]).sum(axis=2), 0.0, self._lengths[None])  # (N, L)
        nearest = a[None] + t[:, :, None] * self._dirs[None]
        dist = np.hypot(p[:, None, 0] - nearest[:, :, 0], p[:, None, 1] - nearest[:, :, 1])
        j = np.argmin(dist, axis=1)
        rows = np.arange(len(p))
        cross = -rel[rows, j, 0] * self._dirs[j, 1] + rel[rows, j, 1] * self._dirs[j, 0]
        signed = np.copysign(dist[rows, j], np.where(cross == 0.0, 1.0, cross))
        heading = np.arctan2(self._dirs[j, 1], self._dirs[j, 0])
        return self._sigma[j] + t[rows, j], signed, heading


class PathFollower:
    """The active leg of one vehicle on one path, and the moving reference point on it.

    Stateful only in the leg index, which never goes back.  ``lookahead_s``
    sets the secant over which the reference point's along-leg speed is
    taken (the controller's horizon): round a corner the point's progress
    along the new leg is not uniform.
    """

    def __init__(self, path: Path, schedule: SpeedSchedule, turn_in_s: float = 1.0, lookahead_s: float = 4.0) -> None:
        if not (turn_in_s >= 0.0 and lookahead_s > 0.0):
            raise ConfigError(f"turn_in_s must be >= 0 and lookahead_s > 0, got {turn_in_s}, {lookahead_s}")
        self.path = path
        self.schedule = schedule
        self.turn_in_s = turn_in_s
        self.lookahead_s = lookahead_s
        self.leg_index = 0

    def reset(self) -> None:
        self.leg_index = 0

    def sigma_at(self, t_s: float) -> float:
        """Where the reference point is on the path at ``t_s`` (polyline arc length, m)."""
        return min(self.schedule.distance_at(t_s), self.path.length_m)

    def finished(self, t_s: float) -> bool:
        return self.sigma_at(t_s) >= self.path.length_m

    def reference(self, t_s: float, x_m: float, y_m: float, speed_mps: float) -> LegReference:
        """The leg to track now, for a vehicle at (x_m, y_m) moving at ``speed_mps``."""
        p = self.path
        while self.leg_index < p.n_legs - 1:
            i = self.leg_index
            along = p.point_along_m(i, x_m, y_m)
            if along < p.leg_length_m(i) - p.lead_m(i) - max(speed_mps, 0.0) * self.turn_in_s:
                break
            self.leg_index += 1
        i = self.leg_index
        sigma = self.sigma_at(t_s)
        along_ref = p.reference_along_m(i, sigma)
        ahead = self.sigma_at(t_s + self.lookahead_s)
        speed = (p.reference_along_m(i, ahead) - along_ref) / self.lookahead_s if ahead > sigma else 0.0
        return p.leg(i, along_ref, t_s, speed)
