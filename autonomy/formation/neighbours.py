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
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from autonomy.control.path import Path
from autonomy.formation.reassign import FormationState
from autonomy.formation.reference import OffsetFrame, slot_point_ne_m
from autonomy.records import NeighbourPrediction
from bridge.errors import InputError

__all__ = ["NeighbourReport", "dead_reckon_ne_m", "desired_offset_ne_m", "latest_reports", "predict_neighbours"]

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
) -> tuple[NeighbourPrediction, ...]:
    """The controller's ``ControlContext.neighbours``: one prediction per neighbour heard within ``max_age_s``.

    sample_times_s: (S,) the tables' sample times after t0_s (s);
    ``sigma_end_m``: the virtual point's progress at the horizon's end,
    t0_s + sample_times_s[-1] (the time the cohesion term is charged at).
    Without ``path``, ``formation`` and ``sigma_end_m`` every prediction is
    separation only.  Reports older than ``max_age_s`` are dropped: their
    dead reckoning would be guesswork.  This vehicle's own report is skipped.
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
        out.append(NeighbourPrediction(r.vehicle_id, t0_s, positions, offset, reported_t_s=r.t_s))
    return tuple(out)
