"""Each vehicle's own reference: the virtual point on the path plus its slot, and the progress coordination.

Geometry.  The virtual point is at along-path progress sigma (the polyline
arc length of :class:`~autonomy.control.path.Path`, on its rounded
corners); the path heading psi(sigma) is the tangent there (clockwise from
north), t = (cos psi, sin psi) ahead and n = (-sin psi, cos psi) to
starboard in (north, east).  A slot offset (a along, c cross) becomes a
world point in one of two frames:

- :attr:`OffsetFrame.ALONG_PATH` (the default): the slot rides the path
  itself, a metres of progress from the virtual point, c metres across at
  the heading there:  p = P(sigma + a) + c n(sigma + a).  On a straight leg
  this is the rigid rotation below; round a corner every slot flies the
  concentric arc, so a vehicle in trail follows the turn instead of being
  swung round the virtual point (132 m behind it for twelve in trail).
- :attr:`OffsetFrame.RIGID`: the pattern rotated as a whole to the heading
  at the virtual point: p = P(sigma) + a t(sigma) + c n(sigma) (DESIGN 5.6
  as written).

Either way the cross offset stays perpendicular to the path heading at the
point it is measured from.  Before the path's start and beyond its end the
path is extended along its first and last legs, so slots in trail exist
while the virtual point is still at sigma = 0.  A slot c metres to the
inside of a turn flies radius R - c: the path's corners must be rounded to
at least the vehicle's turning radius plus the pattern's largest |c|
(:func:`formation_corner_radius_m`).

Progress.  Each vehicle i holds its own copy sigma_i of the virtual point's
progress and advances it at its own speed v_i, corrected toward the others
(the coordinated path following of Ghabcheloo, Aguiar, Pascoal et al.):

    sigma_j^(t)  = sigma_j(t_j) + sigma_j'(t_j) (t - t_j)          (dead reckoning, m)
    e_i          = (1 / |N_i|) sum_{j in N_i} (sigma_j^(t) - sigma_i) (m)
    v_i          = clip(v_d + clip(k e_i, -dv_max, dv_max), v_min, v_max)   (m/s)
    sigma_i(t+dt) = sigma_i(t) + v_i dt

with N_i the neighbours whose last report is younger than ``max_age_s``
(older ones are dropped: the vehicle surfaced or left the link), v_d the
mission's along-path speed, k the gain (1/s).  For two vehicles the
difference decays like exp(-2 k t) until the correction saturates; a report
20 s old is still good to the change of its sender's speed over those 20 s,
which the bounded correction keeps small.  Optionally sigma_i is kept at
most ``leash_m`` ahead of the vehicle's own measured progress, so a vehicle
held back (a detour, a surfacing) reports where it really is and the
others slow down for it instead of its reference running away.  The leash
is one-sided: a vehicle ahead of its slot waits for it.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from autonomy.control.path import Path
from autonomy.control.types import LegReference
from autonomy.formation.reassign import FormationState
from bridge.angles import wrap_pi
from bridge.errors import InputError

__all__ = [
    "CoordinationConfig",
    "OffsetFrame",
    "ProgressReport",
    "ProgressState",
    "SlotReference",
    "consensus_error_m",
    "coordinated_speed_mps",
    "dead_reckon_progress_m",
    "end_shortfall_m",
    "formation_corner_radius_m",
    "measured_progress_m",
    "offset_to_ne_m",
    "path_heading_rad",
    "path_point_ne_m",
    "slot_leg_index",
    "slot_leg_reference",
    "slot_point_ne_m",
    "slot_reference",
    "step_progress",
]

FloatArray = NDArray[np.float64]
Offset = tuple[float, float]


class OffsetFrame(StrEnum):
    ALONG_PATH = "along_path"  # p = P(sigma + a) + c n(sigma + a)
    RIGID = "rigid"  # p = P(sigma) + a t(sigma) + c n(sigma)


# ---------------------------------------------------------------- path geometry


def _leg_headings_rad(path: Path) -> FloatArray:
    w = np.asarray(path.waypoints_ne_m, dtype=np.float64)
    d = np.diff(w, axis=0)
    out: FloatArray = np.arctan2(d[:, 1], d[:, 0])
    return out


def _leg_starts_m(path: Path) -> FloatArray:
    """sigma at each waypoint."""
    out: FloatArray = np.concatenate([[0.0], np.cumsum([path.leg_length_m(i) for i in range(path.n_legs)])])
    return out


def path_heading_rad(path: Path, sigma_m: float) -> float:
    """The path's tangent heading at ``sigma_m`` (rad, clockwise from north, wrapped).

    On corner i's stretch |sigma - sigma_i| < L_i (L_i its tangent length)
    the rounded path is an arc mapped affinely from the stretch, so the
    heading turns linearly: psi = psi_{i-1} + theta_i (sigma - sigma_i + L_i) / (2 L_i),
    theta_i the signed turn.  Elsewhere it is the leg's heading; before the
    start and past the end, the first and last legs'.
    """
    # Scalar math on the path's precomputed floats: this runs several times per vehicle per tick.
    heading = path.leg_headings_rad
    sig = path.waypoint_sigma_m
    for i in range(1, path.n_legs):  # interior waypoint i joins legs i - 1 and i
        lead = path.lead_m(i - 1)
        if lead > 0.0 and abs(sigma_m - sig[i]) < lead:
            theta = _wrap(heading[i] - heading[i - 1])
            return _wrap(heading[i - 1] + theta * (sigma_m - sig[i] + lead) / (2.0 * lead))
    j = min(max(bisect.bisect_right(sig, sigma_m) - 1, 0), path.n_legs - 1)
    return heading[j]


def _wrap(angle_rad: float) -> float:
    return float(wrap_pi(angle_rad)) if not -math.pi < angle_rad <= math.pi else angle_rad


def path_point_ne_m(path: Path, sigma_m: float) -> Offset:
    """The rounded path's point at ``sigma_m``, extended straight along the end legs beyond [0, length]."""
    if 0.0 <= sigma_m <= path.length_m:
        return path.point_at(sigma_m)
    end = 0.0 if sigma_m < 0.0 else path.length_m
    base = path.point_at(end)
    psi = path_heading_rad(path, end)
    beyond = sigma_m - end
    return (base[0] + beyond * math.cos(psi), base[1] + beyond * math.sin(psi))


def offset_to_ne_m(heading_rad: ArrayLike, along_m: ArrayLike, cross_m: ArrayLike) -> FloatArray:
    """(..., 2) a path-frame offset in (north, east): a (cos psi, sin psi) + c (-sin psi, cos psi)."""
    psi = np.asarray(heading_rad, dtype=np.float64)
    a = np.asarray(along_m, dtype=np.float64)
    c = np.asarray(cross_m, dtype=np.float64)
    cs, sn = np.cos(psi), np.sin(psi)
    out: FloatArray = np.stack([a * cs - c * sn, a * sn + c * cs], axis=-1)
    return out


def slot_point_ne_m(
    path: Path, sigma_m: float, offset_m: Offset, frame: OffsetFrame = OffsetFrame.ALONG_PATH
) -> tuple[Offset, float]:
    """(point (north m, east m), heading rad) of the slot at ``offset_m`` (along, cross), virtual point at ``sigma_m``.

    The heading is the path's where the slot is measured from: at sigma + a
    (ALONG_PATH) or at sigma (RIGID).
    """
    a, c = offset_m
    if frame is OffsetFrame.ALONG_PATH:
        s, along = sigma_m + a, 0.0
    else:
        s, along = sigma_m, a
    base = path_point_ne_m(path, s)
    psi = path_heading_rad(path, s)
    cs, sn = math.cos(psi), math.sin(psi)  # offset_to_ne_m, for one point without numpy's overhead
    return (base[0] + along * cs - c * sn, base[1] + along * sn + c * cs), psi


def formation_corner_radius_m(turn_radius_m: float, offsets_m: ArrayLike) -> float:
    """The corner radius a formation's path needs: R_turn + max |c|, so the innermost slot still flies R_turn."""
    o = np.atleast_2d(np.asarray(offsets_m, dtype=np.float64))
    return turn_radius_m + float(np.abs(o[:, 1]).max()) if o.size else turn_radius_m


# ---------------------------------------------------------------- this vehicle's reference


@dataclass(frozen=True)
class SlotReference:
    """Where this vehicle's slot is at ``t_s`` and where it will be ``lookahead_s`` later.

    speed_mps is the slot's chord speed over that lookahead (the
    virtual point's speed, changed by the turn's radius at the slot and by a
    blend in progress).
    """

    t_s: float
    sigma_m: float  # the virtual point's progress
    offset_m: Offset  # the slot's (along, cross) now
    point_ne_m: Offset
    heading_rad: float
    ahead_ne_m: Offset
    lookahead_s: float
    ahead_offset_m: Offset | None = None
    """The slot's (along, cross) at the lookahead; None: as now."""

    @property
    def speed_mps(self) -> float:
        return math.hypot(self.ahead_ne_m[0] - self.point_ne_m[0], self.ahead_ne_m[1] - self.point_ne_m[1]) / (
            self.lookahead_s
        )


def slot_reference(
    path: Path,
    formation: FormationState,
    vehicle_id: int,
    progress: ProgressState,
    t_s: float,
    lookahead_s: float = 4.0,
    frame: OffsetFrame = OffsetFrame.ALONG_PATH,
    shift: Callable[[float], float] | None = None,
) -> SlotReference:
    """This vehicle's slot at ``t_s``, from its progress state (extrapolated to ``t_s``) and the formation.

    ``shift(s)`` (m, to starboard) moves every slot across the path by the
    same amount where its own arc length is ``s``: the formation's way round
    obstacles (autonomy/obstacles/corridor.py).  It is added to the slot's
    cross offset, so ``offset_m`` includes it.
    """
    if not (math.isfinite(lookahead_s) and lookahead_s > 0.0):
        raise InputError(f"lookahead_s must be finite and > 0, got {lookahead_s}")

    def offset_at(sigma_m: float, t: float) -> Offset:
        a, c = formation.offset_at(vehicle_id, t)
        return (a, c) if shift is None else (a, c + shift(sigma_m + a))

    sigma = progress.sigma_at(t_s)
    offset = offset_at(sigma, t_s)
    point, psi = slot_point_ne_m(path, sigma, offset, frame)
    sigma_ahead = progress.sigma_at(t_s + lookahead_s)
    offset_ahead = offset_at(sigma_ahead, t_s + lookahead_s)
    ahead, _ = slot_point_ne_m(path, sigma_ahead, offset_ahead, frame)
    return SlotReference(t_s, sigma, offset, point, psi, ahead, lookahead_s, offset_ahead)


def slot_leg_index(path: Path, leg_index: int, x_m: float, y_m: float, speed_mps: float, turn_in_s: float = 1.0) -> int:
    """The leg the vehicle at (x_m, y_m) tracks: ``leg_index`` or a later one, never an earlier.

    PathFollower's hand-over, pure: leave leg i when the vehicle's own
    along-leg coordinate reaches the corner's arc start less speed x
    turn_in_s.  Valid for any cross offset: the concentric arcs of the slots
    all start on the same normal to the leg.
    """
    i = leg_index
    while i < path.n_legs - 1:
        along = path.point_along_m(i, x_m, y_m)
        if along < path.leg_length_m(i) - path.lead_m(i) - max(speed_mps, 0.0) * turn_in_s:
            break
        i += 1
    return i


def slot_leg_reference(path: Path, leg_index: int, ref: SlotReference) -> LegReference:
    """What the controller tracks: leg ``leg_index`` shifted c metres across, the slot's point moving along it.

    start, end = w_i + c n_i, w_{i+1} + c n_i; along = (p - start) . t_i, and
    the speed the secant of that over the lookahead (round a corner the
    slot's progress along the new leg is not uniform).

    While the slot moves across the path (the formation's shift round an
    obstacle ramping in or out, or a pattern change), the leg is tilted to
    the slot's own track instead: from the slot's point, at the angle
    atan(dc / da) to the leg (dc, da the change of its cross and along
    offsets plus the virtual point's travel over the lookahead; at most
    45 degrees), at the chord speed.  A leg kept parallel would step
    sideways under the controller every tick.
    """
    if not 0 <= leg_index < path.n_legs:
        raise InputError(f"leg_index must be in 0..{path.n_legs - 1}, got {leg_index}")
    psi = float(_leg_headings_rad(path)[leg_index])
    if ref.ahead_offset_m is not None and abs(ref.ahead_offset_m[1] - ref.offset_m[1]) > _TILT_MIN_M:
        return _tilted_leg(psi, ref)
    shift = offset_to_ne_m(psi, 0.0, ref.offset_m[1])
    w0, w1 = path.waypoints_ne_m[leg_index], path.waypoints_ne_m[leg_index + 1]
    start = (w0[0] + float(shift[0]), w0[1] + float(shift[1]))
    end = (w1[0] + float(shift[0]), w1[1] + float(shift[1]))
    cs, sn = math.cos(psi), math.sin(psi)

    def along(p: Offset) -> float:
        return (p[0] - start[0]) * cs + (p[1] - start[1]) * sn

    now = along(ref.point_ne_m)
    speed = (along(ref.ahead_ne_m) - now) / ref.lookahead_s
    return LegReference(start_ne_m=start, end_ne_m=end, along_m=now, t_s=ref.t_s, speed_mps=speed)


_TILT_MIN_M = 0.05
"""A cross change over the lookahead below this (m) leaves the leg parallel to the path."""
_TILTED_LEG_M = 200.0


def _tilted_leg(psi: float, ref: SlotReference) -> LegReference:
    """The leg along the slot's own track while its cross offset changes (slot_leg_reference)."""
    assert ref.ahead_offset_m is not None
    dc = ref.ahead_offset_m[1] - ref.offset_m[1]
    chord = ref.speed_mps * ref.lookahead_s
    da = math.sqrt(max(chord * chord - dc * dc, 0.0))
    tilt = math.atan2(dc, da) if da > abs(dc) else math.copysign(math.pi / 4.0, dc)
    heading = psi + tilt
    start = ref.point_ne_m
    end = (start[0] + _TILTED_LEG_M * math.cos(heading), start[1] + _TILTED_LEG_M * math.sin(heading))
    return LegReference(start_ne_m=start, end_ne_m=end, along_m=0.0, t_s=ref.t_s, speed_mps=ref.speed_mps)


# ---------------------------------------------------------------- progress coordination


@dataclass(frozen=True)
class ProgressReport:
    """A neighbour's progress as its last acoustic frame told it: sigma_j (m) and its rate (m/s) at ``t_s``."""

    vehicle_id: int
    t_s: float
    progress_m: float
    rate_mps: float


@dataclass(frozen=True)
class CoordinationConfig:
    """Gains and bounds of the progress coordination (module docstring's equation).

    gain_per_s: k; max_correction_mps: dv_max, the bound on k e; speed_min_mps
    and speed_max_mps: the vehicle's along-path speed range; max_age_s:
    reports older than this are dropped; leash_m: how far sigma_i may run
    ahead of the vehicle's measured progress (None: no leash).
    """

    gain_per_s: float = 0.02
    max_correction_mps: float = 0.3
    speed_min_mps: float = 0.5
    speed_max_mps: float = 2.2
    max_age_s: float = 60.0
    leash_m: float | None = 20.0

    def __post_init__(self) -> None:
        checks = (
            ("gain_per_s", self.gain_per_s >= 0.0),
            ("max_correction_mps", self.max_correction_mps >= 0.0),
            ("speed_min_mps", self.speed_min_mps >= 0.0),
            ("speed_max_mps", self.speed_max_mps >= self.speed_min_mps),
            ("max_age_s", self.max_age_s > 0.0),
            ("leash_m", self.leash_m is None or self.leash_m > 0.0),
        )
        for name, ok in checks:
            value = getattr(self, name)
            if not ok or (value is not None and not math.isfinite(value)):
                raise InputError(
                    f"coordination {name} = {value}: expected finite, gains >= 0, "
                    "0 <= speed_min_mps <= speed_max_mps, max_age_s > 0, leash_m > 0 or None"
                )


@dataclass(frozen=True)
class ProgressState:
    """This vehicle's copy of the virtual point's progress: sigma_m at t_s, advancing at speed_mps."""

    t_s: float
    sigma_m: float
    speed_mps: float

    def sigma_at(self, t_s: float) -> float:
        """sigma + v (t - t_s): where the virtual point will be at ``t_s`` if nothing changes."""
        return self.sigma_m + self.speed_mps * (t_s - self.t_s)

    def report(self, vehicle_id: int) -> ProgressReport:
        """What this vehicle sends (the NAV frame's progress_m and, as the rate, the speed)."""
        return ProgressReport(vehicle_id, self.t_s, self.sigma_m, self.speed_mps)


def dead_reckon_progress_m(report: ProgressReport, t_s: float) -> float:
    """sigma_j^(t) = sigma_j(t_j) + sigma_j'(t_j) (t - t_j) (m)."""
    return report.progress_m + report.rate_mps * (t_s - report.t_s)


def consensus_error_m(
    sigma_m: float, reports: Iterable[ProgressReport], t_s: float, max_age_s: float, own_id: int | None = None
) -> tuple[float, int]:
    """(e_i m, |N_i|): the mean dead-reckoned lead of the fresh neighbours over sigma_i; (0, 0) with none."""
    total, count = 0.0, 0
    for r in reports:
        if r.vehicle_id == own_id or t_s - r.t_s > max_age_s:
            continue
        if not (math.isfinite(r.progress_m) and math.isfinite(r.rate_mps) and math.isfinite(r.t_s)):
            raise InputError(f"progress report from vehicle {r.vehicle_id} is not finite: {r}")
        total += dead_reckon_progress_m(r, t_s) - sigma_m
        count += 1
    return (total / count if count else 0.0), count


def coordinated_speed_mps(nominal_mps: float, error_m: float, config: CoordinationConfig) -> float:
    """v_i = clip(v_d + clip(k e_i, -dv_max, dv_max), v_min, v_max) (m/s)."""
    correction = min(max(config.gain_per_s * error_m, -config.max_correction_mps), config.max_correction_mps)
    return min(max(nominal_mps + correction, config.speed_min_mps), config.speed_max_mps)


def measured_progress_m(path: Path, x_m: float, y_m: float, along_offset_m: float) -> float:
    """The virtual-point progress a vehicle's position implies: its projection's sigma less its along offset.

    Before the start and past the end the path is extended along its end legs
    (as the slots are), so a trailing vehicle behind the first waypoint
    measures a negative progress instead of the start's 0.
    """
    sigma = path.project_sigma_m(x_m, y_m)
    if sigma <= 0.0:
        sigma = min(0.0, path.point_along_m(0, x_m, y_m))
    elif sigma >= path.length_m:
        last = path.n_legs - 1
        sigma = path.length_m + max(0.0, path.point_along_m(last, x_m, y_m) - path.leg_length_m(last))
    return sigma - along_offset_m


def end_shortfall_m(path: Path, x_m: float, y_m: float, offset_m: Offset) -> float:
    """How far (m) a vehicle at (x, y) is from its slot at the path's end: along short of it, and across.

    hypot(max(L - progress, 0), cross - c): past the end along the path
    counts as there (the formation flies on), but off to one side does not.
    A vehicle round a wall 50 m to port is short of the end however far its
    projection has come (gen-blocked_gap-129-short: one surfaced there).
    The cross distance is taken from the last leg's line beyond the end.
    """
    along, cross_offset = offset_m
    progress = measured_progress_m(path, x_m, y_m, along)
    s = path.project_sigma_m(x_m, y_m)  # on the polyline: beyond the end, the end itself
    base = path_point_ne_m(path, s)
    psi = path_heading_rad(path, s)
    cross = -(x_m - base[0]) * math.sin(psi) + (y_m - base[1]) * math.cos(psi)  # + to starboard, as the slots
    return math.hypot(max(path.length_m - progress, 0.0), cross - cross_offset)


def step_progress(
    state: ProgressState,
    t_s: float,
    nominal_mps: float,
    reports: Iterable[ProgressReport],
    config: CoordinationConfig,
    own_id: int | None = None,
    measured_m: float | None = None,
    path_length_m: float = math.inf,
) -> ProgressState:
    """The progress state at ``t_s``: sigma advanced at the previous speed, then the speed re-decided.

    sigma(t) = sigma(t_prev) + v_prev (t - t_prev), kept at most ``leash_m``
    ahead of ``measured_m`` (when given) and not past ``path_length_m``; then v from
    :func:`coordinated_speed_mps` on the consensus error at t (0 once the
    virtual point has reached the end).  ``reports`` may include this
    vehicle's own (``own_id``), which is skipped.  sigma may be negative: a
    formation launched short of the first waypoint starts from where it is
    (the path extends straight back from its start, path_point_ne_m).
    """
    if not (math.isfinite(t_s) and t_s >= state.t_s):
        raise InputError(f"progress time must be finite and not go back: {state.t_s} -> {t_s}")
    sigma = state.sigma_at(t_s)
    if measured_m is not None and config.leash_m is not None:
        # One-sided: the virtual point waits for a vehicle held back, but is never dragged forward by one
        # ahead of its slot.  Dragged, it carried the slot along and the vehicle stayed ahead: after
        # paper-fig6's thin passage three vehicles' copies of the progress were 40 m apart.
        sigma = min(sigma, measured_m + config.leash_m)
    sigma = min(sigma, path_length_m)
    if sigma >= path_length_m:
        return ProgressState(t_s, sigma, 0.0)
    error, _ = consensus_error_m(sigma, reports, t_s, config.max_age_s, own_id)
    return ProgressState(t_s, sigma, coordinated_speed_mps(nominal_mps, error, config))
