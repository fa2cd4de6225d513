"""How a run is scored, on the truth: one definition for the lockstep simulator and a fleet on the real clock.

``rasauv sim`` scores what its emulators did (:mod:`autonomy.sim`);
``rasauv fleet report`` scores what a fleet's emulators logged
(:mod:`autonomy.fleet.report`).  Both hand these functions the same things:
each vehicle's true track, its contacts as its board reported them, its mode
changes, and the scenario's ``[expect]``.  Pure functions, metres and
seconds; and the small statistics every figure is made with (the
benchmarks' too: this module is below the simulator and the benchmarks both).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any, TypeGuard

import numpy as np
from numpy.typing import ArrayLike, NDArray

from autonomy.scenario import ExpectSection
from bridge.records import ContactFrame
from vehicle_model.contacts import VERTICAL_CLEAR_M
from vehicle_model.world import World

__all__ = [
    "GOAL_RADIUS_M",
    "closest_pair",
    "contact_count",
    "contact_entry",
    "expect_failures",
    "is_finite_number",
    "is_subsequence",
    "nearest_rank_percentile",
    "nearest_rock",
    "percentile_or_none",
    "reached_on_path",
    "rms_or_none",
    "truth_figures",
]

FloatArray = NDArray[np.float64]

GOAL_RADIUS_M = 50.0
"""'Near the last waypoint', for the track's nearest point on the path: the formation's extent, with room."""


def nearest_rank_percentile(values: Sequence[float], q: float) -> float:
    """The sample at rank round(q (n - 1)) of the sorted values, q in [0, 1]; NaN for no values.

    A measured value, never an interpolation between two: a p99 of latencies
    is a latency that happened.
    """
    if not values:
        return math.nan
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def rms_or_none(values: ArrayLike) -> float | None:
    """sqrt(mean(x^2)); None for no values (a figure that cannot be computed, not a zero)."""
    x = np.asarray(values, dtype=np.float64)
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def percentile_or_none(values: ArrayLike, q_percent: float) -> float | None:
    """numpy's (interpolated) percentile, q in [0, 100]; None for no values."""
    x = np.asarray(values, dtype=np.float64)
    return float(np.percentile(x, q_percent)) if x.size else None


def is_finite_number(x: object) -> TypeGuard[float]:
    """A finite int or float, not a bool: what a figure read back from a file must be before it is used."""
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def contact_entry(t_s: float, vehicle_id: int, frame: ContactFrame) -> dict[str, Any]:
    """One contact as a summary lists it (both summaries): when it began, whose board, with what, how far in."""
    return {
        "t_s": t_s,
        "vehicle": vehicle_id,
        "with_vehicle": frame.other_vehicle_id,
        "penetration_m": frame.penetration_m,
    }


def contact_count(contacts: Mapping[int, Sequence[ContactFrame]]) -> int:
    """Contacts as the boards reported them (vehicle id -> its contacts as they began): each with an obstacle,
    and each of a pair once.

    Both boards of a pair report its contact, but not always alike: a board steps its physics before the
    next one has (lockstep), or hears the other's truth late (real time), so a graze one catches the other
    may miss.  Each pair counts the larger of its two boards' counts.
    """
    rocks = sum(c.other_vehicle_id is None for frames in contacts.values() for c in frames)
    seen = Counter((vid, c.other_vehicle_id) for vid, frames in contacts.items() for c in frames if c.other_vehicle_id)
    pairs = {(min(a, b), max(a, b)) for a, b in seen}
    return rocks + sum(max(seen[(a, b)], seen[(b, a)]) for a, b in pairs)


def nearest_rock(
    world: World, tracks: Mapping[int, tuple[FloatArray, FloatArray]]
) -> tuple[float, dict[str, Any] | None]:
    """The smallest clearance (m) of any track from any obstacle surface, and where and when (None: no
    obstacle or no sample).  ``tracks``: vehicle id -> ((S,) times s, (S, 2) north-east m)."""
    best, at = math.inf, None
    if not len(world):
        return best, at
    for vid, (t, pts) in tracks.items():
        if not len(t):
            continue
        c = world.clearance_m(pts)
        k = int(np.argmin(c))
        if c[k] < best:
            best = float(c[k])
            at = {"t_s": float(t[k]), "vehicle": vid, "at_ne_m": [float(pts[k, 0]), float(pts[k, 1])]}
    return best, at


def closest_pair(
    times_s: FloatArray, ids: Sequence[int], positions_ne_m: FloatArray, depths_m: FloatArray
) -> tuple[float, dict[str, Any] | None]:
    """The closest approach (m) of two vehicles on one time base, and where and when (None: fewer than two).

    ``positions_ne_m`` (V, T, 2) and ``depths_m`` (V, T) at ``times_s`` (T,), vehicle ``ids[v]``; two
    vehicles :data:`~vehicle_model.contacts.VERTICAL_CLEAR_M` or more apart in depth pass one above the
    other and do not count.  Ties go to the earliest time, then the first pair.
    """
    best, at = math.inf, None
    for a in range(len(ids)):
        for b in range(a + 1, len(ids)):
            d = np.hypot(*(positions_ne_m[a] - positions_ne_m[b]).T)
            d = np.where(np.abs(depths_m[a] - depths_m[b]) >= VERTICAL_CLEAR_M, np.inf, d)
            if not d.size:
                continue
            k = int(np.argmin(d))
            if d[k] < best or (d[k] == best and at is not None and times_s[k] < at["t_s"]):
                best = float(d[k])
                pa, pb = positions_ne_m[a, k], positions_ne_m[b, k]
                at = {
                    "t_s": float(times_s[k]),
                    "vehicles": [ids[a], ids[b]],
                    "at_ne_m": [[float(pa[0]), float(pa[1])], [float(pb[0]), float(pb[1])]],
                }
    return best, at


def reached_on_path(on_path_ne_m: FloatArray, goal_ne_m: Sequence[float]) -> bool:
    """Whether the track while on the path (modes A-C; (S, 2) north-east m) came within GOAL_RADIUS_M of the
    last waypoint.  Judged on the path, not at the end: a vehicle surfaced for pick-up drifts with the
    current, and the formation flies on past the last waypoint until D reaches each vehicle."""
    if not len(on_path_ne_m):
        return False
    d = np.hypot(on_path_ne_m[:, 0] - goal_ne_m[0], on_path_ne_m[:, 1] - goal_ne_m[1])
    return bool(d.min() < GOAL_RADIUS_M)


def is_subsequence(wanted: Sequence[str], seen: Sequence[str]) -> bool:
    it = iter(seen)
    return all(any(m == w for m in it) for w in wanted)


def expect_failures(
    expect: ExpectSection, reached: bool, modes: Sequence[str], min_clearance_m: float | None, collisions: int
) -> list[str]:
    """What of the scenario's ``[expect]`` the run did not meet (empty: it met all), and any contact."""
    failures = []
    if expect.reach_goal is not None and expect.reach_goal != reached:
        failures.append(f"reach_goal: expected {expect.reach_goal}, got {reached}")
    if expect.mode_subsequence is not None and not is_subsequence(expect.mode_subsequence, modes):
        failures.append(f"mode_subsequence: expected {expect.mode_subsequence} in {list(modes)}")
    if expect.min_clearance_m is not None and min_clearance_m is not None and min_clearance_m < expect.min_clearance_m:
        failures.append(f"min_clearance_m: expected >= {expect.min_clearance_m}, got {min_clearance_m:.2f}")
    if collisions:
        failures.append(f"collisions: {collisions}")
    return failures


def truth_figures(
    reached: bool,
    collisions: int,
    contacts: list[dict[str, Any]],
    clearance: tuple[float, dict[str, Any] | None],
    separation: tuple[float, dict[str, Any] | None],
) -> dict[str, Any]:
    """The summary's fields scored on the truth, as both summaries write them (``clearance`` and
    ``separation``: what :func:`nearest_rock` and :func:`closest_pair` return; inf is None)."""
    return {
        "reached_goal": reached,
        "collisions": collisions,
        "contacts": contacts,
        "min_clearance_m": clearance[0] if math.isfinite(clearance[0]) else None,
        "min_separation_m": separation[0] if math.isfinite(separation[0]) else None,
        # Where and when: the first thing anyone asks of a run that came too close (true positions).
        "min_clearance_at": clearance[1],
        "min_separation_at": separation[1],
    }
