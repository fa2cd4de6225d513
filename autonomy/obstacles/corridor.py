"""The formation's way round obstacles: one lateral shift of the whole pattern along the path.

Each vehicle detouring on its own (detour.py's field round what blocks its
own leg) keeps the vehicle off the rock but not in formation: on
paper-fig6 two of the triangle's vehicles swung round O1 the same way and
met (0.3 m), and the slot error in A reached 23 m.  So the formation moves
as one: every slot is shifted by the same distance across the path,

    slot(sigma) = P(sigma + a) + (c + s(sigma + a)) n(sigma + a),

with ``s`` the shift profile computed here from the map (the formation
layer adds it, formation/reference.py).  Every vehicle computes ``s`` from
its own map; the maps agree to about a metre once sightings are shared
(map.py's fusion), so the slots do too.

The profile, on a grid of path arc length sigma (``step_m``):

1. At each sigma the line across the path at P(sigma) (along the normal n)
   is blocked where it comes within ``rho = R_keep + d_s + w`` of an
   obstacle's centre C, ``w`` the pattern's half width plus half a
   vehicle's margin (passage.py's criterion spends the margin once across
   the gap, so a passage it calls thin leaves a free line here): with a = (C - P).t and c = (C - P).n, the interval
   ``c -+ sqrt(rho^2 - a^2)`` when ``|a| < rho``.
2. The shift needed there is the free point of that line nearest 0 (the
   path itself when it is free), moved ``slack_m`` further from the edge it
   clears but not past the middle of its free stretch: round a rock the
   pattern keeps a little more than d_s plus the margin, and through a
   passage narrower than twice the slack it takes the middle, so that the
   vehicles' tracking and navigation errors are shared by both sides.
3. The needed shifts spread along the path at most ``max_slope`` metres
   across per metre along (a ramp in and out, the pattern never jumps
   sideways): s = max over sigma' of (need(sigma') - k |sigma - sigma'|)
   for the shifts to starboard, and the mirror image for those to port.

Pure functions over the map's circles; lengths in metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from autonomy.control.path import Path
from autonomy.formation.reference import path_heading_rad, path_point_ne_m
from autonomy.records import CircleObstacle
from bridge.errors import InputError

__all__ = ["LateralShift", "blocked_intervals", "lateral_shift", "nearest_free_m", "spread_shift"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LateralShift:
    """A shift profile: ``shift_m[i]`` (m, positive to starboard of the path) at path arc length ``sigma_m[i]``.

    Zero outside the grid; linear between its points.
    """

    sigma_m: FloatArray
    shift_m: FloatArray

    def at(self, sigma_m: float) -> float:
        return float(np.interp(sigma_m, self.sigma_m, self.shift_m, left=0.0, right=0.0))

    @property
    def is_zero(self) -> bool:
        return not bool(np.any(self.shift_m))


def blocked_intervals(
    points_ne_m: FloatArray, headings_rad: FloatArray, obstacles: Sequence[CircleObstacle], width_m: float
) -> tuple[FloatArray, FloatArray]:
    """(lo, hi), each (N, K): where the normal line at each of N path points is blocked by each of K obstacles.

    Cross coordinates in metres, positive to starboard; rows where an
    obstacle does not reach the line are (+inf, -inf), an empty interval.
    """
    centres = np.array([o.center_ne_m for o in obstacles], dtype=np.float64).reshape(-1, 2)
    rho = np.array([o.radius_m + o.safety_m for o in obstacles], dtype=np.float64) + width_m
    d = centres[None, :, :] - points_ne_m[:, None, :]  # (N, K, 2)
    cs, sn = np.cos(headings_rad)[:, None], np.sin(headings_rad)[:, None]
    along = d[:, :, 0] * cs + d[:, :, 1] * sn
    cross = -d[:, :, 0] * sn + d[:, :, 1] * cs
    half = np.sqrt(np.maximum(rho[None, :] ** 2 - along**2, 0.0))
    reach = np.abs(along) < rho[None, :]
    lo = np.where(reach, cross - half, np.inf)
    hi = np.where(reach, cross + half, -np.inf)
    return lo, hi


def nearest_free_m(
    lo: FloatArray, hi: FloatArray, slack_m: float = 0.0, target_m: float = 0.0, committed: bool = False
) -> float:
    """The point of the line nearest ``target_m`` outside every interval [lo_k, hi_k] (ties go to starboard).

    With ``slack_m`` the point keeps that much more from the edges of the
    free stretch it is in (whether it had to move there or was free already),
    but never goes past the stretch's middle: round a rock it keeps a little
    more than the bare minimum, and through a gap narrower than twice the
    slack it takes the gap's middle.  ``committed``:
    when ``target_m`` is blocked, it is kept all the same (a thin passage the
    formation is already in, whose gap the map now reads closed here: going
    round the far side would take the slots across a rock).
    """
    keep = lo < hi
    if not np.any(keep):
        return target_m
    order = np.argsort(lo[keep])
    a, b = lo[keep][order], hi[keep][order]
    # Merge the intervals into disjoint blocks, then the free point nearest 0 is 0 or a block's edge.
    blocks: list[list[float]] = []
    for x, y in zip(a, b, strict=True):
        if blocks and x <= blocks[-1][1]:
            blocks[-1][1] = max(blocks[-1][1], float(y))
        else:
            blocks.append([float(x), float(y)])
    for i, (x, y) in enumerate(blocks):
        if x <= target_m <= y:
            if committed:
                return target_m
            if abs(y - target_m) <= abs(x - target_m):
                beyond = blocks[i + 1][0] if i + 1 < len(blocks) else math.inf
                return min(y + slack_m, 0.5 * (y + beyond))
            before = blocks[i - 1][1] if i > 0 else -math.inf
            return max(x - slack_m, 0.5 * (before + x))
    # The target is free: keep the slack from the edges of its free stretch too (the middle if narrower).
    left = max((y for _, y in blocks if y < target_m), default=-math.inf)
    right = min((x for x, _ in blocks if x > target_m), default=math.inf)
    if right - left <= 2.0 * slack_m:
        return 0.5 * (left + right)
    return min(max(target_m, left + slack_m), right - slack_m)


def spread_shift(sigma_m: FloatArray, need_m: FloatArray, max_slope: float) -> FloatArray:
    """The smallest profile that meets every need and changes by at most ``max_slope`` m per m along.

    Starboard and port needs spread separately (module docstring, 3) and add:
    where both are non-zero the passage was narrower than the pattern.
    """
    dist = np.abs(sigma_m[:, None] - sigma_m[None, :])
    starboard = np.maximum(need_m, 0.0)
    port = np.minimum(need_m, 0.0)
    up = np.max(np.where(starboard[None, :] > 0.0, starboard[None, :] - max_slope * dist, 0.0), axis=1)
    down = np.min(np.where(port[None, :] < 0.0, port[None, :] + max_slope * dist, 0.0), axis=1)
    out: FloatArray = np.maximum(up, 0.0) + np.minimum(down, 0.0)
    return out


def _passage_span_m(
    obstacles: Sequence[CircleObstacle],
    along_m: FloatArray,
    gate_ne_m: tuple[float, float],
    gate_sigma_m: float,
    reach_m: float,
) -> tuple[float, float]:
    """The stretch of path arc length over which the formation is in the passage whose gate is given.

    From where the first of its sides (the obstacles whose keep-clear edge comes within ``reach_m``
    of the gate) reaches the path to where the last one leaves it: the gate's own arc length
    +- ``reach_m`` alone stopped short of the exit, where the line across, read blocked, sent the
    slots round the far side of the rock just passed (42 m across, on paper-fig6).
    """
    lo, hi = gate_sigma_m - reach_m, gate_sigma_m + reach_m
    for o, a in zip(obstacles, along_m, strict=True):
        if math.dist(o.center_ne_m, gate_ne_m) - o.radius_m - o.safety_m < reach_m:
            lo, hi = min(lo, float(a) - reach_m), max(hi, float(a) + reach_m)
    return lo, hi


def lateral_shift(
    path: Path,
    obstacles: Sequence[CircleObstacle],
    half_width_m: float,
    *,
    margin_m: float = 2.0,
    slack_m: float = 2.0,
    step_m: float = 2.0,
    max_slope: float = 0.5,
    gate_ne_m: tuple[float, float] | None = None,
    passed_gates_ne_m: Sequence[tuple[float, float]] = (),
) -> LateralShift | None:
    """The formation's shift profile round ``obstacles`` (module docstring); None when the path is clear.

    ``half_width_m`` is the pattern's lateral half extent (its outermost
    slot's |cross offset|), ``margin_m`` a vehicle's own margin (its beam
    and tracking error; passage.py's ``vehicle_margin_m``, half of it on each
    side).  The grid covers the path extended by the ramps.

    ``gate_ne_m``: the middle of a thin passage the formation is committed
    to (mode C).  Over the stretch of path its sides reach (:func:`_passage_span_m`),
    the shift aims at the gate instead of the path and holds it even where the map
    reads the gap closed.  ``passed_gates_ne_m``: gates of thin passages already
    flown, held the same way: once past, the restored (wider) pattern would
    otherwise read the gap closed behind the formation, and its ramp out of
    the far side of a rock reached forward onto the slots still leaving it.

    Known limit: a ramp is not checked against the obstacles it crosses
    (a shift to clear one rock that ramps into the next); the vehicles'
    own obstacle constraints in the RAS-MPC and the detour field stay
    underneath.
    """
    if not (math.isfinite(half_width_m) and half_width_m >= 0.0):
        raise InputError(f"lateral_shift: expected half_width_m >= 0, got {half_width_m!r}")
    if not (max_slope > 0.0 and step_m > 0.0 and margin_m >= 0.0 and slack_m >= 0.0):
        raise InputError(
            "lateral_shift: expected max_slope > 0, step_m > 0, margin_m >= 0, slack_m >= 0, "
            f"got {max_slope}, {step_m}, {margin_m}, {slack_m}"
        )
    if not obstacles:
        return None
    reach = max(o.radius_m + o.safety_m for o in obstacles) + half_width_m + 0.5 * margin_m + slack_m
    lead = reach / max_slope
    # Only the stretch of path the obstacles can reach, and their ramps, is gridded (path points are
    # scalar Python: the whole of a long path, recomputed as the map changes, cost 10 ms a time).
    along, _, _ = path.project(np.array([o.center_ne_m for o in obstacles], dtype=np.float64))
    lo_m = max(-lead, float(along.min()) - reach - lead)
    hi_m = min(path.length_m + lead, float(along.max()) + reach + lead)
    sigma = np.arange(lo_m, hi_m + step_m, step_m)
    points = np.array([path_point_ne_m(path, float(s)) for s in sigma])
    headings = np.array([path_heading_rad(path, float(s)) for s in sigma])
    lo, hi = blocked_intervals(points, headings, obstacles, half_width_m + 0.5 * margin_m)
    touched = np.flatnonzero(np.any(lo < hi, axis=1))
    if touched.size == 0:
        return None
    need = np.zeros_like(sigma)
    gates = [*passed_gates_ne_m, *(() if gate_ne_m is None else (gate_ne_m,))]
    spans: list[tuple[float, float, float]] = []  # (from sigma, to sigma, gate cross)
    if gates:
        g_along, g_cross, _ = path.project(np.array(gates, dtype=np.float64))
        for g, a, c in zip(gates, g_along, g_cross, strict=True):
            spans.append((*_passage_span_m(obstacles, along, g, float(a), reach), float(c)))
    for i in touched:
        target = next((c for s0, s1, c in spans if s0 <= sigma[i] <= s1), None)
        if target is not None:
            need[i] = nearest_free_m(lo[i], hi[i], slack_m, target_m=target, committed=True)
        else:
            need[i] = nearest_free_m(lo[i], hi[i], slack_m)
    if not np.any(need):
        return None
    sigma, need = _ramp_room(sigma, need, float(np.abs(need).max()) / max_slope, lead, step_m, along, reach, path)
    return LateralShift(sigma, spread_shift(sigma, need, max_slope))


def _ramp_room(
    sigma: FloatArray,
    need: FloatArray,
    ramp_m: float,
    lead_m: float,
    step_m: float,
    along_m: FloatArray,
    reach_m: float,
    path: Path,
) -> tuple[FloatArray, FloatArray]:
    """The grid padded with needless points until the largest need's ramp fits in it, on the same step.

    The grid's lead was the widest circle's reach over the slope: the most a
    shift round one circle can need.  A wall's parts are circles of 4 m, but
    the shift round the wall is the distance to its end, 55 m on
    blocked_gap-101: its ramp (110 m at 0.5) stopped at the grid's edge, 22 m
    out, and the slots jumped sideways onto it there.
    """
    if ramp_m <= lead_m:
        return sigma, need
    lo_m = max(-ramp_m, float(along_m.min()) - reach_m - ramp_m)
    hi_m = min(path.length_m + ramp_m, float(along_m.max()) + reach_m + ramp_m)
    before = max(0, math.ceil((float(sigma[0]) - lo_m) / step_m))
    after = max(0, math.ceil((hi_m - float(sigma[-1])) / step_m))
    padded = np.concatenate(
        [sigma[0] - step_m * np.arange(before, 0, -1), sigma, sigma[-1] + step_m * np.arange(1, after + 1)]
    )
    return padded, np.concatenate([np.zeros(before), need, np.zeros(after)])
