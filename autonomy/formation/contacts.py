"""Range-finder echoes off a neighbour's hull: where it is now, for the separation.

A neighbour's NAV is 5-15 s old when it is used, 30 s and more under loss,
and where it dead-reckons to is 6 m off at the 90th percentile after 8 s,
13 m after 12 s (issue 20, session 5): most close calls between vehicles came
from that, not from the controller.  The range finder sees hulls
(:mod:`vehicle_model.hulls`), and at the ranges where vehicles meet, an
echo is a fix of a neighbour a fraction of a second old.

Runs.  A hull is small: 1.6 m, where a rock or a wall's face is metres
across.  Successive returns of a sweep that lie on one surface (each within
``ECHO_RUN_GAP_M`` of the one before, beyond the beam's own step across at
that range) make a run.  A run wider than ``HULL_EXTENT_MAX_M`` is a rock's
and goes to the map.  A narrow run is a hull's, unless it lies on an
obstacle already mapped (within ``CONTACT_ROCK_M`` of one of its circles: a
vehicle keeps d_s from the rocks, so nothing that close to one is a hull),
and it is never mapped: a passing hull would leave a trail of false rocks.
(A rock too small or too far to give a wider run is mapped when it is
nearer.)  Mapping the returns that no neighbour's gate held (a first try)
put 1245 hull echoes in the map in one generated mission (blocked_gap-104,
against 189 taken as hulls); a vehicle that safe-stopped among the false
rocks drifted 12 m into a true one.

Gating.  A hull's echo at p (north, east; m) at time t is the neighbour j it
is nearest to in units of j's gate,

    |p - D_j(t)| / min(CONTACT_GATE_M + CONTACT_GATE_MPS (t - t_j), CONTACT_GATE_MAX_M)

(D_j the dead reckoning of j's last report, at t_j; a live track gates the
same way, round its own run-on from its last fix).  The gate grows at 1 m/s,
which is what the prediction error grows at (the percentiles above).  An
echo beyond every neighbour's gate is still guessed the nearest's (its
track's ``vehicle_id``): with a few vehicles, the hull is some neighbour's
whose report has run far off, which is the one most worth seeing.  Before any neighbour is heard (at
launch) a narrow return is dropped, and counted: the hulls of a pack of
twelve mapped then were rocks to fly round for good, and the fleet never
formed.

An echo is a fix of a hull's axis (the return moved one hull radius on along
the beam), and the fixes of one hull make a track: a constant-velocity Kalman filter over ground (filterpy's
``predict`` and ``update``; state north, east and their rates).  An echo
within a live track's gate (:func:`nearest_track`) updates it; one beyond
every track's starts a new one there, with the velocity of the nearest
neighbour's last NAV (through the water, plus the current) held loosely
(``TRACK_SPEED_STD_MPS``), since that NAV is seconds old and a neighbour
that slowed or turned since is the one to watch.  A track is a hull's, not
a neighbour's: one track per neighbour (a first try) let an echo of another
hull, or a far one, restart the track of the neighbour right ahead
somewhere else, and its hull was then kept clear of only by its stale NAV
(gen-rock_field-105-short: vehicle 3 ran into vehicle 2 that it had seen
dead ahead at 1 to 3 m for 15 s, its track of "2" flipping between there and
an echo 40 m off).  Restarting a neighbour's track from an echo within its
gate, and giving only echoes beyond every gate tracks of their own (a second
try), had 19 contacts in 80 short missions (seeds 101-180) where a track per
hull has 15 (issue 20, session 10).  Each fix is one measurement (``TRACK_FIX_STD_M``: the echo comes
from anywhere along a 1.6 m hull).  Dead-reckoning the NAV's velocity alone from a fix (a
first try) let a vehicle follow one it saw ahead into contact: the one ahead
had slowed, and its NAV, 22 s old, still said 1.5 m/s.

The controller keeps its hard separation from the track (a separation-only
prediction beside D_j and G_j, whose tube is that of a report as old as the
last fix) for ``CONTACT_HOLD_S`` after its last fix: long enough to bridge the
sweep's return to the hull (1.3-2.7 s), short enough that an unseen
manoeuvre does not carry it far.  A track not fixed for that long is
dropped, and the next echo starts a new one; but one the sweep cannot see
now (run on to abeam, astern or out of range: :func:`live_tracks`) is held
``CONTACT_UNSEEN_HOLD_S``, since not being fixed is then no news.  Contacts never feed the
formation: an echo says where a hull is, not which slot it flies to, and a
misgated one costs a few seconds of room round a rock, not a neighbour lost
from the cohesion.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import predict, update
from numpy.typing import ArrayLike, NDArray

from autonomy.formation.neighbours import NeighbourReport, dead_reckon_ne_m
from autonomy.records import CircleObstacle, Estimate, NeighbourPrediction
from bridge.records import RangeFrame

FloatArray = NDArray[np.float64]

__all__ = [
    "CONTACT_GATE_M",
    "CONTACT_GATE_MAX_M",
    "CONTACT_GATE_MPS",
    "CONTACT_HOLD_S",
    "CONTACT_ROCK_M",
    "CONTACT_UNSEEN_HOLD_S",
    "ECHO_RUN_GAP_M",
    "HULL_EXTENT_MAX_M",
    "HULL_RADIUS_M",
    "TRACK_ACCEL_STD_MPS2",
    "TRACK_FIX_STD_M",
    "TRACK_SPEED_STD_MPS",
    "ContactTrack",
    "contact_predictions",
    "continues_run",
    "echo_point_ne_m",
    "gate_ratio",
    "in_sweep",
    "live_tracks",
    "nearest_neighbour",
    "nearest_track",
    "on_mapped_obstacle",
    "run_extent_m",
    "start_track",
    "update_track",
]

HULL_RADIUS_M = 0.095
"""A REMUS 100's (0.19 m across): from the echo, off the hull's skin, to its axis."""
CONTACT_GATE_M = 3.0
"""The gate round a neighbour's dead reckoning for a fresh report (m): a hull's length and the echo's spread."""
CONTACT_GATE_MPS = 1.0
"""How fast the gate grows with the report's age (m/s): the prediction error's 90th percentile grows so."""
CONTACT_GATE_MAX_M = 15.0
"""The widest gate (m): a report older than ~12 s says little, but an echo 15 m from it may still be its hull."""
CONTACT_ROCK_M = 1.0
"""An echo this near a mapped obstacle's circle (m) is the obstacle's."""
ECHO_RUN_GAP_M = 1.5
"""Two successive returns further apart than this, beyond the beam's step across, are two surfaces (m)."""
HULL_EXTENT_MAX_M = 2.5
"""A run of returns wider than this (m) is not a hull's (1.6 m long, and the beam 3 deg wide)."""
CONTACT_HOLD_S = 4.0
"""How long a contact is kept clear of after its last echo (s), while the sweep can see where it runs to."""
CONTACT_UNSEEN_HOLD_S = 12.0
"""How long a contact the sweep cannot see (abeam, astern, out of range) is kept clear of after its last echo (s)."""


def echo_point_ne_m(est: Estimate, frame: RangeFrame) -> tuple[float, float]:
    """Where the echo's hull axis is (north m, east m): the return's range plus a hull radius along the beam.

    ``frame.range_m`` must not be None.
    """
    assert frame.range_m is not None
    r = frame.range_m + HULL_RADIUS_M
    b = est.psi_rad + frame.bearing_rel_rad
    return (est.x_m + r * math.cos(b), est.y_m + r * math.sin(b))


def continues_run(last_ne_m: tuple[float, float], point_ne_m: tuple[float, float], step_m: float) -> bool:
    """Whether ``point_ne_m`` is on the surface of the return before it; ``step_m``: the beams' spacing there (m)."""
    return math.hypot(point_ne_m[0] - last_ne_m[0], point_ne_m[1] - last_ne_m[1]) <= ECHO_RUN_GAP_M + step_m


def run_extent_m(points_ne_m: Iterable[tuple[float, float]]) -> float:
    """The widest distance between two returns of a run (m); 0 for one."""
    p = np.asarray(list(points_ne_m), dtype=np.float64).reshape(-1, 2)
    return float(np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1)).max(initial=0.0))


def on_mapped_obstacle(point: tuple[float, float], obstacles: Iterable[CircleObstacle]) -> bool:
    """Whether the echo at ``point`` is off an obstacle the map holds (within ``CONTACT_ROCK_M`` of a circle)."""
    return any(
        math.hypot(point[0] - o.center_ne_m[0], point[1] - o.center_ne_m[1]) <= o.radius_m + CONTACT_ROCK_M
        for o in obstacles
    )


def gate_ratio(
    point_ne_m: tuple[float, float],
    t_s: float,
    report: NeighbourReport,
    current_ne_mps: tuple[float, float] = (0.0, 0.0),
) -> float:
    """How far the echo at ``point_ne_m`` (time ``t_s``) is from the report's dead reckoning, in units of its gate."""
    age = max(t_s - report.t_s, 0.0)
    gate = min(CONTACT_GATE_M + CONTACT_GATE_MPS * age, CONTACT_GATE_MAX_M)
    at = dead_reckon_ne_m(report, t_s, current_ne_mps)[0]
    return math.hypot(point_ne_m[0] - at[0], point_ne_m[1] - at[1]) / gate


def _least_gate_ratio(
    point_ne_m: tuple[float, float],
    t_s: float,
    keyed_reports: Iterable[tuple[int, NeighbourReport]],
    current_ne_mps: tuple[float, float],
) -> tuple[int, float] | None:
    """The key whose report the echo is nearest to in units of its gate, and that ratio; None: no report."""
    best: tuple[int, float] | None = None
    for key, report in keyed_reports:
        ratio = gate_ratio(point_ne_m, t_s, report, current_ne_mps)
        if best is None or ratio < best[1]:
            best = (key, ratio)
    return best


def nearest_track(
    point_ne_m: tuple[float, float],
    t_s: float,
    tracks: Mapping[int, ContactTrack],
    current_ne_mps: tuple[float, float] = (0.0, 0.0),
) -> int | None:
    """The key of the track whose gate holds the echo, the nearest in units of its gate; None: no gate holds it."""
    keyed = ((key, track.as_report(current_ne_mps)) for key, track in tracks.items())
    best = _least_gate_ratio(point_ne_m, t_s, keyed, current_ne_mps)
    return best[0] if best is not None and best[1] <= 1.0 else None


def nearest_neighbour(
    point_ne_m: tuple[float, float],
    t_s: float,
    reports: Iterable[NeighbourReport],
    current_ne_mps: tuple[float, float] = (0.0, 0.0),
) -> tuple[int, float] | None:
    """The neighbour whose hull a narrow echo is: the one it is nearest to in units of its gate, and that ratio.

    None: no neighbour heard.  The ratio may be over 1: a neighbour whose
    report has dead-reckoned far off is still where some hull is.
    """
    return _least_gate_ratio(point_ne_m, t_s, ((r.vehicle_id, r) for r in reports), current_ne_mps)


@dataclass(frozen=True)
class ContactTrack:
    """One hull as its echoes show it: x (4,) north, east (m), their rates (m/s) at ``t_s``; P (4, 4).

    ``vehicle_id``: the neighbour it was nearest when it started (a guess: an echo does not say whose).
    """

    vehicle_id: int
    t_s: float
    x: FloatArray
    P: FloatArray
    fixes: int = 1

    @property
    def position_ne_m(self) -> tuple[float, float]:
        return (float(self.x[0]), float(self.x[1]))

    @property
    def velocity_ne_mps(self) -> tuple[float, float]:
        return (float(self.x[2]), float(self.x[3]))

    def run_on_ne_m(self, times_s: ArrayLike) -> FloatArray:
        """(S, 2) where the track's hull is at each of ``times_s``, run on at its velocity from its last fix."""
        dt = np.atleast_1d(np.asarray(times_s, dtype=np.float64)) - self.t_s
        out: FloatArray = np.column_stack([self.x[0] + self.x[2] * dt, self.x[1] + self.x[3] * dt])
        return out

    def as_report(self, current_ne_mps: tuple[float, float] = (0.0, 0.0)) -> NeighbourReport:
        """The track as a NeighbourReport (speed and heading through the water, as a NAV's), for the gate."""
        vn, ve = self.x[2] - current_ne_mps[0], self.x[3] - current_ne_mps[1]
        return NeighbourReport(self.vehicle_id, self.t_s, self.position_ne_m, math.atan2(ve, vn), math.hypot(vn, ve))


TRACK_FIX_STD_M = 0.5
"""One fix's 1-sigma error (m): the echo is off the hull's near skin anywhere along its 1.6 m."""
TRACK_SPEED_STD_MPS = 0.7
"""How little the NAV's velocity is trusted at a track's start (m/s, 1-sigma per axis)."""
TRACK_ACCEL_STD_MPS2 = 0.1
"""The neighbour's manoeuvring (m/s^2, white acceleration): a REMUS turning at its rudder's limit pulls ~0.15."""

_H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
_R = np.eye(2) * TRACK_FIX_STD_M**2


def start_track(
    neighbour: NeighbourReport, point_ne_m: tuple[float, float], t_s: float, current_ne_mps: tuple[float, float]
) -> ContactTrack:
    """A track of ``neighbour`` from its first fix at ``t_s``, moving as its report says (over ground)."""
    vn = neighbour.speed_mps * math.cos(neighbour.heading_rad) + current_ne_mps[0]
    ve = neighbour.speed_mps * math.sin(neighbour.heading_rad) + current_ne_mps[1]
    x = np.array([point_ne_m[0], point_ne_m[1], vn, ve])
    P = np.diag([TRACK_FIX_STD_M**2, TRACK_FIX_STD_M**2, TRACK_SPEED_STD_MPS**2, TRACK_SPEED_STD_MPS**2])
    return ContactTrack(neighbour.vehicle_id, t_s, x, P)


def _transition(dt_s: float) -> tuple[FloatArray, FloatArray]:
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt_s
    q = Q_discrete_white_noise(2, dt_s, TRACK_ACCEL_STD_MPS2**2)  # (position, rate) of one axis
    Q = np.zeros((4, 4))
    Q[np.ix_([0, 2], [0, 2])] = Q[np.ix_([1, 3], [1, 3])] = q
    return F, Q


def update_track(track: ContactTrack, point_ne_m: tuple[float, float], t_s: float) -> ContactTrack:
    """The track after one more fix at ``t_s`` (predicted to it, then updated); a fix older than it is ignored."""
    dt = t_s - track.t_s
    if dt < 0.0:
        return track
    x, P = predict(track.x, track.P, *_transition(dt))
    x, P = update(x, P, np.asarray(point_ne_m, dtype=np.float64), _R, _H)
    return ContactTrack(track.vehicle_id, t_s, np.asarray(x, dtype=np.float64).ravel(), np.asarray(P), track.fixes + 1)


def in_sweep(point_ne_m: tuple[float, float], est: Estimate, sweep_max_rad: float, range_m: float) -> bool:
    """Whether the range finder's beam, sweeping +-``sweep_max_rad`` about the bow to ``range_m``, reaches the point."""
    dn, de = point_ne_m[0] - est.x_m, point_ne_m[1] - est.y_m
    bearing = math.atan2(de, dn) - est.psi_rad
    off_bow = abs(math.atan2(math.sin(bearing), math.cos(bearing)))
    return off_bow <= sweep_max_rad and math.hypot(dn, de) <= range_m


def live_tracks(
    tracks: Mapping[int, ContactTrack], est: Estimate, sweep_max_rad: float, range_m: float
) -> dict[int, ContactTrack]:
    """The tracks still kept clear of at ``est.t_s``: fixed within ``CONTACT_HOLD_S``, or within
    ``CONTACT_UNSEEN_HOLD_S`` when the sweep cannot see where the track runs to now.

    A hull the sweep cannot see is not fixed again, and that says nothing of where it went: dropped after
    the 4 s that bridge the sweep's return, a neighbour last seen ahead that drew abeam was kept clear of
    by its stale NAV alone, and ran into (shipped twelve; gen-blocked_gap-159-short).
    """
    out = {}
    for key, c in tracks.items():
        age = est.t_s - c.t_s
        if age <= CONTACT_HOLD_S:
            out[key] = c
        elif age <= CONTACT_UNSEEN_HOLD_S:
            now = c.run_on_ne_m(est.t_s)[0]
            if not in_sweep((float(now[0]), float(now[1])), est, sweep_max_rad, range_m):
                out[key] = c
    return out


def contact_predictions(
    tracks: Mapping[int, ContactTrack], t0_s: float, sample_times_s: ArrayLike
) -> tuple[NeighbourPrediction, ...]:
    """A separation-only prediction per track fixed within ``CONTACT_UNSEEN_HOLD_S`` of ``t0_s``, in key order
    (the caller keeps only the :func:`live_tracks`).

    Each is the track's position run on at its velocity, from its last fix.
    """
    tau = np.atleast_1d(np.asarray(sample_times_s, dtype=np.float64))
    out = []
    for _, c in sorted(tracks.items()):
        if t0_s - c.t_s > CONTACT_UNSEEN_HOLD_S:
            continue
        out.append(NeighbourPrediction(c.vehicle_id, t0_s, c.run_on_ne_m(t0_s + tau), None, reported_t_s=c.t_s))
    return tuple(out)
