"""The vehicle's failsafes: each a limit with a documented default, each trip recorded.

The vehicle loop (simulator and daemon alike) feeds :class:`FailsafeMonitor`
what it saw this tick; the monitor answers with the failsafes that tripped,
each once, as :class:`FailsafeAction` records the loop logs, reports and acts
on.  Each check is a small pure function of times and values, so a test can
state the rule directly:

- board link silent: no frame from the board for ``board_silent_s`` -> abort
  (the board's own command timeout makes the vehicle safe too);
- actuator status stale: no actuator frame for ``actuator_stale_s`` -> abort;
- rudder stuck: the reported rudder more than ``rudder_mismatch_rad`` from
  the commanded one for ``rudder_mismatch_s`` on end -> abort (a rate-limited
  servo lags a step by well under a second; a jammed one never catches up);
- estimator FAILED -> abort (the loop's FAULT); DEGRADED for longer than
  ``estimator_degraded_max_s`` -> surface for a GPS fix, then dive and rejoin;
- outside the geofence polygon, or the mission longer than ``mission_max_s``
  -> abort;
- no safe way on (the controller's SAFE_STOP, or a baseline's INFEASIBLE) for
  ``infeasible_max_s`` on end -> a declared safe stop: recorded and reported,
  the controller keeps holding the vehicle clear and goes on once a way opens.
  Never an abort: a hard geometry is no fault, and a stopped propeller next
  to the rock that made the problem hard lets the current carry the hull
  onto it;
- every neighbour silent: the formation flies on dead-reckoned neighbours,
  after ``acoustic_silent_loiter_s`` holds where it is (LOITER, until one is
  heard again), after ``acoustic_silent_surface_s`` ends the mission at the
  surface (RECOVERY).

Each failsafe trips once while its condition holds, and again if it returns
after clearing; :attr:`FailsafeMonitor.active` is what holds now, for the
loop's level events.

Times in seconds on the loop's clock; positions NED metres from the mission origin.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

from bridge.errors import InputError

__all__ = [
    "FailsafeAction",
    "FailsafeKind",
    "FailsafeLimits",
    "FailsafeMonitor",
    "FailsafeResponse",
    "TickObservation",
    "inside_polygon",
    "persisted_s",
    "silent_for_s",
]


class FailsafeKind(StrEnum):
    BOARD_SILENT = "board_silent"
    ACTUATOR_STALE = "actuator_stale"
    RUDDER_STUCK = "rudder_stuck"
    ESTIMATOR_FAILED = "estimator_failed"
    ESTIMATOR_DEGRADED = "estimator_degraded"
    GEOFENCE = "geofence"
    MISSION_TIME = "mission_time"
    INFEASIBLE_CONTROL = "infeasible_control"
    ACOUSTIC_SILENT = "acoustic_silent"
    ACOUSTIC_SILENT_LONG = "acoustic_silent_long"


class FailsafeResponse(StrEnum):
    ABORT = "abort"
    """Surface: zero thrust, fins neutral (the automaton's ABORT)."""
    SURFACE_FOR_FIX = "surface_for_fix"
    """Surface for a GPS fix, then dive and rejoin (a D of this vehicle's own)."""
    LOITER = "loiter"
    """Hold where the formation is, until the condition clears."""
    RECOVER = "recover"
    """End the mission at the surface and wait for pick-up (RECOVERY)."""
    RECORD = "record"
    """Logged and reported; the mission goes on."""
    SAFE_STOP = "safe_stop"
    """A declared stop: the controller's safe stop holds the vehicle clear (drift included) until a way opens."""


@dataclass(frozen=True)
class FailsafeLimits:
    """The limits; every default is the one the daemon's ``[failsafe]`` documents."""

    board_silent_s: float = 2.0
    actuator_stale_s: float = 2.0
    rudder_mismatch_rad: float = math.radians(8.0)
    rudder_mismatch_s: float = 5.0
    estimator_degraded_max_s: float = 60.0
    acoustic_silent_loiter_s: float = 120.0
    acoustic_silent_surface_s: float = 600.0
    mission_max_s: float = 14400.0
    infeasible_max_s: float = 10.0
    geofence_ne_m: tuple[tuple[float, float], ...] | None = None

    def __post_init__(self) -> None:
        for name in (
            "board_silent_s",
            "actuator_stale_s",
            "rudder_mismatch_rad",
            "rudder_mismatch_s",
            "estimator_degraded_max_s",
            "acoustic_silent_loiter_s",
            "acoustic_silent_surface_s",
            "mission_max_s",
            "infeasible_max_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"FailsafeLimits.{name}: expected a finite value > 0, got {value!r}")
        if self.geofence_ne_m is not None and len(self.geofence_ne_m) < 3:
            raise InputError(f"FailsafeLimits.geofence_ne_m: expected >= 3 vertices, got {len(self.geofence_ne_m)}")


@dataclass(frozen=True)
class FailsafeAction:
    """One failsafe that tripped: when, on which vehicle, what it does, and why (for the log and the GCS)."""

    t_s: float
    vehicle_id: int
    failsafe: FailsafeKind
    response: FailsafeResponse
    detail: str


@dataclass(frozen=True)
class TickObservation:
    """What the loop saw this tick; ``None`` where it has not seen the thing yet."""

    t_s: float
    mission_start_s: float | None
    board_last_s: float | None
    actuator_last_s: float | None
    rudder_commanded_rad: float | None
    rudder_actual_rad: float | None
    estimator_failed: bool
    degraded_since_s: float | None
    acoustic_last_s: float | None
    position_ne_m: tuple[float, float]
    infeasible_since_s: float | None


def silent_for_s(t_s: float, last_s: float | None, since_s: float) -> float:
    """How long something last heard at ``last_s`` (never: counted from ``since_s``) has been silent."""
    return t_s - (since_s if last_s is None else last_s)


def persisted_s(t_s: float, since_s: float | None) -> float:
    """How long a condition that has held since ``since_s`` (None: it does not hold) has held."""
    return 0.0 if since_s is None else t_s - since_s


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


class FailsafeMonitor:
    """Checks one vehicle's limits each tick; each failsafe trips once and then stays tripped."""

    def __init__(self, vehicle_id: int, limits: FailsafeLimits, started_s: float | None = None) -> None:
        self.vehicle_id = vehicle_id
        self.limits = limits
        self.started_s = started_s
        """From when a silence counts if nothing was ever heard (None: the first update's time)."""
        self.tripped: dict[FailsafeKind, FailsafeAction] = {}
        self.active: frozenset[FailsafeKind] = frozenset()
        """The conditions holding at the last update (a trip's response lasts while its condition does)."""
        self._mismatch_since: float | None = None

    def update(self, obs: TickObservation) -> list[FailsafeAction]:
        """The failsafes that trip at this tick (each at most once in a run)."""
        lim, t = self.limits, obs.t_s
        if self.started_s is None:
            self.started_s = t
        found: list[tuple[FailsafeKind, FailsafeResponse, str]] = []
        board = silent_for_s(t, obs.board_last_s, self.started_s)
        if board > lim.board_silent_s:
            found.append((FailsafeKind.BOARD_SILENT, FailsafeResponse.ABORT, f"no board frame for {board:.1f} s"))
        actuators = silent_for_s(t, obs.actuator_last_s, self.started_s)
        if actuators > lim.actuator_stale_s:
            found.append(
                (FailsafeKind.ACTUATOR_STALE, FailsafeResponse.ABORT, f"no actuator status for {actuators:.1f} s")
            )
        # A tick without a command or a reported rudder is no evidence of a mismatch: the watch starts
        # over.  Held over it, a lag that began as the vehicle stopped being underway (the loop then
        # reports neither) ran on unobserved and aborted a healthy vehicle 5 s later ("rudder at 0.0 deg,
        # commanded 0.0 deg", gen-polygons-75-short).
        off = (
            obs.rudder_commanded_rad is not None
            and obs.rudder_actual_rad is not None
            and abs(obs.rudder_actual_rad - obs.rudder_commanded_rad) > lim.rudder_mismatch_rad
        )
        self._mismatch_since = (t if self._mismatch_since is None else self._mismatch_since) if off else None
        if persisted_s(t, self._mismatch_since) >= lim.rudder_mismatch_s:
            found.append(
                (
                    FailsafeKind.RUDDER_STUCK,
                    FailsafeResponse.ABORT,
                    f"rudder at {math.degrees(obs.rudder_actual_rad or 0.0):.1f} deg, commanded "
                    f"{math.degrees(obs.rudder_commanded_rad or 0.0):.1f} deg, for {lim.rudder_mismatch_s:.0f} s",
                )
            )
        if obs.estimator_failed:
            found.append((FailsafeKind.ESTIMATOR_FAILED, FailsafeResponse.ABORT, "navigation estimator FAILED"))
        degraded = persisted_s(t, obs.degraded_since_s)
        if degraded > lim.estimator_degraded_max_s:
            found.append(
                (
                    FailsafeKind.ESTIMATOR_DEGRADED,
                    FailsafeResponse.SURFACE_FOR_FIX,
                    f"estimator DEGRADED for {degraded:.0f} s",
                )
            )
        if obs.mission_start_s is not None:
            if lim.geofence_ne_m is not None and not inside_polygon(obs.position_ne_m, lim.geofence_ne_m):
                n, e = obs.position_ne_m
                found.append(
                    (FailsafeKind.GEOFENCE, FailsafeResponse.ABORT, f"outside the geofence at ({n:.0f}, {e:.0f}) m")
                )
            elapsed = t - obs.mission_start_s
            if elapsed > lim.mission_max_s:
                found.append((FailsafeKind.MISSION_TIME, FailsafeResponse.ABORT, f"mission time {elapsed:.0f} s"))
            silent = silent_for_s(t, obs.acoustic_last_s, max(obs.mission_start_s, self.started_s))
            if silent > lim.acoustic_silent_loiter_s:
                found.append(
                    (FailsafeKind.ACOUSTIC_SILENT, FailsafeResponse.LOITER, f"no neighbour heard for {silent:.0f} s")
                )
            if silent > lim.acoustic_silent_surface_s:
                found.append(
                    (
                        FailsafeKind.ACOUSTIC_SILENT_LONG,
                        FailsafeResponse.RECOVER,
                        f"no neighbour heard for {silent:.0f} s",
                    )
                )
        infeasible = persisted_s(t, obs.infeasible_since_s)
        if infeasible > lim.infeasible_max_s:
            n, e = obs.position_ne_m
            found.append(
                (
                    FailsafeKind.INFEASIBLE_CONTROL,
                    FailsafeResponse.SAFE_STOP,
                    f"no safe way on for {infeasible:.0f} s: holding clear at ({n:.0f}, {e:.0f}) m",
                )
            )
        out = []
        holding = {kind for kind, _, _ in found}
        for kind in [k for k in self.tripped if k not in holding]:
            # Cleared (the DVL is back, a neighbour heard): re-armed, so a second time is recorded too.
            del self.tripped[kind]
        self.active = frozenset(holding)
        for kind, response, detail in found:
            if kind in self.tripped:
                continue
            action = FailsafeAction(t, self.vehicle_id, kind, response, detail)
            self.tripped[kind] = action
            out.append(action)
        return out
