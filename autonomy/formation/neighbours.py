"""From the neighbours' acoustic reports to what the controller keeps clear of and keeps formation with.

Each report gives a neighbour's position, heading and speed at the time it
was true (``t_s``, on the receiver's clock; a frame may be 10-30 s old at
80 bps).  Between reports the neighbour is dead-reckoned at constant
velocity over ground:

    p_j(t) = p_j(t_j) + U_j (cos psi_j, sin psi_j) (t - t_j) + c (t - t_j)

(metres, north-east; c the water current when the reported speed is
water-relative, else zero), evaluated at the controller's sample times
t0 + tau_s (the tables' ``sample_times``).

Cohesion target.  The controller charges |(p_k - p_j) - d_j|^2 at the end of
its horizon (:func:`autonomy.control.cost.cohesion_penalty`), so d_j must be
where this vehicle's slot is relative to neighbour j's in the current
pattern: d_j = P_slot(self) - P_slot(j), both slots placed on the path
(:func:`autonomy.formation.reference.slot_point_ne_m`) for the virtual
point at the horizon's end, with the offsets of the blend at that time.  On
a straight leg this is R(psi) (o_self - o_j), the slot difference rotated to
the path heading.  A neighbour without a slot in the formation (or no
formation) gets no target: separation only.

Where its slot takes it.  Dead reckoning holds a neighbour to its last
heading and speed, and a report is 5-30 s old: meanwhile the neighbour has
turned for its slot in a new pattern, slowed, or looped back to it.  At the
closest approach of two vehicles in fourteen generated missions the
dead-reckoned neighbour was 7 to 30 m from where it truly was.  But a
neighbour in formation flies to its slot, and every vehicle knows where that
slot goes: the path, the pattern and its blend, the shift round the mapped
obstacles, and the neighbour's own virtual point, which its NAV carries
(progress_m).  So a neighbour is also kept clear of where it goes if it
flies to its slot, closing the slot error it had when heard,
e_j = p_j(t_j) - P_slot,j(t_j):

    G_j(t) = P_slot,j(t) + e_j exp(-(t - t_j) / SLOT_BLEND_S)

a second prediction of the same neighbour, for separation only (no
formation target), made when it strays ``GHOST_MIN_M`` from the dead
reckoning somewhere on the horizon.  The hard separation holds round both:
this vehicle cannot tell which the neighbour is doing, and either is a way
it may come.  Putting G_j in D_j's place instead (a first try) halved the
offline prediction error but lost the neighbour that had left its slot to
go round a rock, and paper-fig6 went from 8 to 5 of seeds 1-10.

How it was manoeuvring.  A neighbour heard turning or slowing goes on doing
so, away from the dead reckoning; one flying steady stays on it.  So each
prediction carries |v_j(t_j) - v_j(t_j-1)|, the change of its velocity
between its last two reports, and the controller widens the tube round D_j
the faster for it (autonomy.control.cost.manoeuvre_tube_m).  G_j keeps the
slow growth alone: a manoeuvre to its slot is what G_j predicts.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from autonomy.control.path import Path
from autonomy.formation.reassign import FormationState
from autonomy.formation.reference import OffsetFrame, ProgressState, slot_point_ne_m, slot_reference
from autonomy.records import NeighbourPrediction
from bridge.errors import InputError

__all__ = [
    "SLOT_BLEND_S",
    "NeighbourReport",
    "dead_reckon_ne_m",
    "desired_offset_ne_m",
    "latest_reports",
    "predict_neighbours",
    "toward_slot_ne_m",
    "velocity_change_mps",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class NeighbourReport:
    """A neighbour's state as heard: position (north m, east m), heading (rad), speed (m/s) at ``t_s``."""

    vehicle_id: int
    t_s: float
    position_ne_m: tuple[float, float]
    heading_rad: float
    speed_mps: float

    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in (self.t_s, *self.position_ne_m, self.heading_rad, self.speed_mps))


def dead_reckon_ne_m(
    report: NeighbourReport, times_s: ArrayLike, current_ne_mps: tuple[float, float] = (0.0, 0.0)
) -> FloatArray:
    """(S, 2) p_j(t) = p_j(t_j) + (U_j (cos psi_j, sin psi_j) + c) (t - t_j) at each time of ``times_s``."""
    t = np.atleast_1d(np.asarray(times_s, dtype=np.float64)) - report.t_s
    vn = report.speed_mps * math.cos(report.heading_rad) + current_ne_mps[0]
    ve = report.speed_mps * math.sin(report.heading_rad) + current_ne_mps[1]
    out: FloatArray = np.column_stack([report.position_ne_m[0] + vn * t, report.position_ne_m[1] + ve * t])
    return out


SLOT_BLEND_S = 15.0
"""How fast (s, e-folding) a neighbour closes the slot error it was heard with, in G_j (module docstring)."""
GHOST_MIN_M = 2.0
"""G_j is kept only where it strays this far from the dead reckoning: nearer, D_j's tube already holds it."""


def toward_slot_ne_m(
    report: NeighbourReport,
    times_s: FloatArray,
    dead_reckoned_ne_m: FloatArray,
    path: Path,
    formation: FormationState,
    progress: ProgressState,
    shift: Callable[[float], float] | None = None,
    frame: OffsetFrame = OffsetFrame.ALONG_PATH,
) -> FloatArray | None:
    """(S, 2) G_j at ``times_s``, where the neighbour is if it flies to its slot; None: within GHOST_MIN_M of D_j.

    ``progress`` is the neighbour's virtual point as its report told it; the
    slot moves nearly straight over a horizon of seconds, so it is placed at
    the first and last times and interpolated between.
    """

    def slot_at(t: float) -> NDArray[np.float64]:
        ref = slot_reference(path, formation, report.vehicle_id, progress, t, frame=frame, shift=shift)
        return np.asarray(ref.point_ne_m, dtype=np.float64)

    error = np.asarray(report.position_ne_m) - slot_at(report.t_s)
    first, last = slot_at(float(times_s[0])), slot_at(float(times_s[-1]))
    span = float(times_s[-1] - times_s[0])
    fraction = (times_s - times_s[0]) / span if span > 0.0 else np.zeros_like(times_s)
    w = np.exp(-np.maximum(times_s - report.t_s, 0.0) / SLOT_BLEND_S)[:, None]
    out: FloatArray = first + fraction[:, None] * (last - first) + w * error
    if float(np.hypot(*(out - dead_reckoned_ne_m).T).max()) < GHOST_MIN_M:
        return None
    return out


def velocity_change_mps(before: NeighbourReport, after: NeighbourReport) -> float:
    """|v(after) - v(before)| (m/s): how much a neighbour's velocity (its speed along its heading) changed."""
    dn = after.speed_mps * math.cos(after.heading_rad) - before.speed_mps * math.cos(before.heading_rad)
    de = after.speed_mps * math.sin(after.heading_rad) - before.speed_mps * math.sin(before.heading_rad)
    return math.hypot(dn, de)


def latest_reports(reports: Iterable[NeighbourReport]) -> tuple[NeighbourReport, ...]:
    """The newest report of each vehicle, by ascending id."""
    newest: dict[int, NeighbourReport] = {}
    for r in reports:
        held = newest.get(r.vehicle_id)
        if held is None or r.t_s > held.t_s:
            newest[r.vehicle_id] = r
    return tuple(newest[v] for v in sorted(newest))


def desired_offset_ne_m(
    path: Path,
    formation: FormationState,
    own_id: int,
    other_id: int,
    sigma_m: float,
    t_s: float,
    frame: OffsetFrame = OffsetFrame.ALONG_PATH,
) -> tuple[float, float] | None:
    """d_j = P_slot(own) - P_slot(other) (north m, east m), virtual point at ``sigma_m``, blend at ``t_s``.

    None when either vehicle has no slot in ``formation``.
    """
    if formation.index_of(own_id) is None or formation.index_of(other_id) is None:
        return None
    mine, _ = slot_point_ne_m(path, sigma_m, formation.offset_at(own_id, t_s), frame)
    theirs, _ = slot_point_ne_m(path, sigma_m, formation.offset_at(other_id, t_s), frame)
    return (mine[0] - theirs[0], mine[1] - theirs[1])


def predict_neighbours(
    reports: Iterable[NeighbourReport],
    t0_s: float,
    sample_times_s: ArrayLike,
    own_id: int,
    path: Path | None = None,
    formation: FormationState | None = None,
    sigma_end_m: float | None = None,
    current_ne_mps: tuple[float, float] = (0.0, 0.0),
    max_age_s: float = 60.0,
    frame: OffsetFrame = OffsetFrame.ALONG_PATH,
    progress: Mapping[int, ProgressState] | None = None,
    shift: Callable[[float], float] | None = None,
    before: Mapping[int, NeighbourReport] | None = None,
) -> tuple[NeighbourPrediction, ...]:
    """The controller's ``ControlContext.neighbours``: a prediction per neighbour heard within ``max_age_s``, or two.

    sample_times_s: (S,) the tables' sample times after t0_s (s);
    ``sigma_end_m``: the virtual point's progress at the horizon's end,
    t0_s + sample_times_s[-1] (the time the cohesion term is charged at).
    Without ``path``, ``formation`` and ``sigma_end_m`` every prediction is
    separation only.  Reports older than ``max_age_s`` are dropped: their
    dead reckoning would be guesswork.  This vehicle's own report is skipped.
    With ``progress`` (each neighbour's virtual point, from the same NAV as
    its report) and ``path`` and ``formation``, a neighbour whose way to its
    slot strays from its dead reckoning gets a second, separation-only
    prediction there (:func:`toward_slot_ne_m`; ``shift``: the slots' shift
    round the obstacles, as :func:`slot_reference` takes it).  With ``before``
    (each neighbour's report before its latest), each prediction carries how
    much the neighbour's velocity changed between the two
    (:func:`velocity_change_mps`; 0 where they are more than ``max_age_s``
    apart), which widens its tube (autonomy.control.cost.manoeuvre_tube_m).
    """
    tau = np.atleast_1d(np.asarray(sample_times_s, dtype=np.float64))
    if tau.ndim != 1 or tau.size == 0 or not np.isfinite(tau).all():
        raise InputError(f"sample_times_s must be a finite non-empty 1-D array, got shape {tau.shape}")
    if not (math.isfinite(t0_s) and math.isfinite(max_age_s) and max_age_s > 0.0):
        raise InputError(f"t0_s must be finite and max_age_s finite and > 0, got {t0_s}, {max_age_s}")
    targets = path is not None and formation is not None and sigma_end_m is not None
    t_end = t0_s + float(tau[-1])
    out: list[NeighbourPrediction] = []
    for r in latest_reports(reports):
        if r.vehicle_id == own_id or t0_s - r.t_s > max_age_s:
            continue
        if not r.is_finite():
            raise InputError(f"neighbour report from vehicle {r.vehicle_id} is not finite: {r}")
        offset = None
        if targets:
            assert path is not None and formation is not None and sigma_end_m is not None
            offset = desired_offset_ne_m(path, formation, own_id, r.vehicle_id, sigma_end_m, t_end, frame)
        positions = dead_reckon_ne_m(r, t0_s + tau, current_ne_mps)
        theirs = None if progress is None else progress.get(r.vehicle_id)
        slotted = (
            toward_slot_ne_m(r, t0_s + tau, positions, path, formation, theirs, shift, frame)
            if theirs is not None
            and theirs.t_s == r.t_s
            and path is not None
            and formation is not None
            and formation.index_of(r.vehicle_id) is not None
            else None
        )
        previous = None if before is None else before.get(r.vehicle_id)
        change = (
            velocity_change_mps(previous, r)
            if previous is not None and previous.is_finite() and 0.0 < r.t_s - previous.t_s <= max_age_s
            else 0.0
        )
        out.append(NeighbourPrediction(r.vehicle_id, t0_s, positions, offset, r.t_s, change))
        if slotted is not None:
            # G_j is the way a manoeuvre to its slot takes it: its tube keeps the slow growth alone.
            out.append(NeighbourPrediction(r.vehicle_id, t0_s, slotted, None, r.t_s))
    return tuple(out)
