"""AS-MPC and RAS-MPC: the command is a table lookup and a minimum, never an optimisation.

AS-MPC step (DESIGN 5.4): place every candidate of the attainable-set table
at the state, J_k = running_k + gamma^m V(end_k) + penalties_k for all k at
once (:func:`evaluate_candidates`, the terms in :mod:`autonomy.control.cost`),
apply the first control of the feasible argmin for Delta, slide.

The reference speed can be any: V, its near-field quadratic and the trim
that prices thrust are those of the water-relative speed the leg asks for,
blended between the speeds the tables cover (clamped outside them and
reported in the decision).

RAS-MPC (DESIGN 5.5) adds three things:

1. relaxed choice: every feasible k with J_k <= J* + max(rho |J*|, floor) is
   acceptable, and of those the one whose first command is nearest the
   previous command is applied (no chattering between near-equal minima);
   rho |J*| is capped at rho times J's spread (:func:`relaxed_window`), since
   far from the reference |J*| is cost-to-go no candidate changes;
2. the loop is closed inside Delta: at every estimator update the observed
   position is compared with the applied candidate's stored trajectory; a
   departure beyond the tube radius (the table's own position error, from
   Proposition 2 and the bin interpolation, plus ``tube_sigma`` times the
   estimate's position standard deviation) triggers a new lookup at once;
3. the estimated water current drifts the table and sets the crab angle
   (AS-MPC plans as if the water were still).

A step never raises on the control path: a non-finite estimate holds the
previous command (status BAD_INPUT).  No candidate meeting every constraint
gives way in a fixed order (:func:`relax`: cohesion, speed, then d_s down
to its floor; the obstacles' floor and the separation tubes never), and
only when even those leave nothing, the safe stop (:func:`safe_stop_index`,
status SAFE_STOP), which the failsafe monitor declares once it persists.
The step's compute time comes from an injected timer, so that a log made
with a fake timer is reproducible bit for bit.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray

from autonomy.control.coast import coast_rudder_rad
from autonomy.control.config import DEFAULT_SETTINGS, MpcConfig
from autonomy.control.cost import (
    LegSituation,
    circles_ne_m,
    coast_tail_ne_m,
    cohesion_penalty,
    command_change_penalty,
    control_cost,
    field_cost,
    formation_error_m,
    leg_errors,
    leg_situation,
    leg_terminal_cost,
    loiter_terminal_cost,
    neighbour_distances_m,
    obstacle_clearance_m,
    obstacle_penalty,
    required_separation_m,
    running_state_cost,
    separation_margin_m,
    separation_penalty,
)
from autonomy.control.types import (
    NO_CONTEXT,
    ContextSource,
    ControlContext,
    ControlDecision,
    ControllerName,
    ControlStatus,
    DecisionReason,
    LegReference,
    LoiterReference,
    Reference,
    Relaxation,
    resolve_context,
)
from autonomy.lookup.frames import loiter_frame
from autonomy.lookup.tables import BodyCloud, LookupTables, SpeedBlend
from autonomy.lookup.transform import place_cloud
from autonomy.lookup.value import trapezoid_weights
from autonomy.records import CircleObstacle, Estimate
from bridge.angles import wrap_pi
from vehicle_model import straight_run_rpm, trim_thrust_n

__all__ = [
    "STOP_NOW",
    "AsMpc",
    "CandidateCosts",
    "Constraints",
    "Controller",
    "CostTerms",
    "RasMpc",
    "Relaxed",
    "Timer",
    "evaluate_candidates",
    "relax",
    "relaxed_window",
    "safe_stop_index",
    "safe_stop_margins_m",
    "stop_now_margins_m",
    "stop_now_ne_m",
]

Timer = Callable[[], float]
"""Seconds from an arbitrary origin (``time.perf_counter`` on a vehicle, a fake in tests)."""


class Controller(Protocol):
    """What every controller offers (AS-MPC, RAS-MPC and the baselines)."""

    @property
    def name(self) -> ControllerName: ...

    def step(self, est: Estimate, reference: Reference, context: ContextSource = NO_CONTEXT) -> ControlDecision: ...

    def reset(self) -> None: ...


@dataclass(frozen=True)
class CostTerms:
    """Each term of J (K,) as :func:`evaluate_candidates` added it (zeros where a term does not apply)."""

    running: NDArray[np.float64]
    terminal: NDArray[np.float64]  # already discounted by gamma^m
    control: NDArray[np.float64]
    change: NDArray[np.float64]
    obstacle: NDArray[np.float64]
    separation: NDArray[np.float64]
    cohesion: NDArray[np.float64]
    field: NDArray[np.float64]

    def total(self) -> NDArray[np.float64]:
        out: NDArray[np.float64] = (
            self.running
            + self.terminal
            + self.control
            + self.change
            + self.obstacle
            + self.separation
            + self.cohesion
            + self.field
        )
        return out


RECOVERY_TOLERANCE_M = 0.25
"""How much deeper than now a candidate may go into a tube or a floor it starts inside (m): its first sample
is a Delta on, and a neighbour's prediction moves by more than this between reports."""


@dataclass(frozen=True)
class Constraints:
    """What each of K candidates keeps, for the lookup to give way on in order (:func:`relax`).

    clearance_m (M, K) and safety_m (M,): each near obstacle's surface
    distance along the path (start and samples) and its d_s (M = 0: none
    near); separation_margin_m (K,): distance minus the hard separation tube,
    the worst over neighbours and samples (inf: alone); cohesion_ok, lag_ok
    (K,): the formation error and along-track lag bounds held (True where
    they do not apply).

    The hard constraints hold from where the vehicle is: when it is already
    inside a tube or an obstacle's floor (a neighbour's new report put it
    nearer than predicted; a rock's circle grew with new returns), a
    candidate that gets no deeper than now (separation_now_m, the tube
    margin at the start; clearance_now_m (M,), each obstacle's clearance at
    the start), within RECOVERY_TOLERANCE_M, keeps them: the way out is
    feasible, the way further in is not.  separation_hull_m (K,): distance
    minus separation_min_m itself, no widening, what a safe stop is priced on;
    neighbours_ne_m (N, S, 2), the predictions it was measured to (N = 0:
    none), and separation_min_m, for pricing the stop that is no candidate:
    the propeller stopped now (:func:`stop_now_margins_m`).
    """

    clearance_m: NDArray[np.float64]
    safety_m: NDArray[np.float64]
    centers_ne_m: NDArray[np.float64]  # (M, 2)
    radii_m: NDArray[np.float64]  # (M,)
    separation_margin_m: NDArray[np.float64]
    cohesion_ok: NDArray[np.bool_]
    lag_ok: NDArray[np.bool_]
    floor_m: float  # the hard floor d_s is never relaxed below (d_s itself where that is smaller)
    safety_scales: tuple[float, ...]  # the fractions of d_s tried on the way down to the floor
    separation_now_m: float = math.inf
    clearance_now_m: NDArray[np.float64] | None = None  # None: the start is taken to be clear
    separation_hull_m: NDArray[np.float64] | None = None  # None: the tube margin
    neighbours_ne_m: NDArray[np.float64] = field(default_factory=lambda: np.empty((0, 0, 2)))
    separation_min_m: float = 0.0

    def required_m(self, scale: float) -> NDArray[np.float64]:
        """(M,) the clearance kept from each obstacle at ``scale`` of its d_s: min(d_s, max(floor, scale d_s))."""
        out: NDArray[np.float64] = np.minimum(self.safety_m, np.maximum(self.floor_m, scale * self.safety_m))
        return out

    def keeps_obstacles(self, scale: float) -> NDArray[np.bool_]:
        """(K,) clear of every obstacle by :meth:`required_m` at ``scale``."""
        if self.safety_m.size == 0:
            return np.ones(self.separation_margin_m.shape, dtype=bool)
        out: NDArray[np.bool_] = np.all(self.clearance_m >= self.required_m(scale)[:, None], axis=0)
        return out

    def hard(self) -> NDArray[np.bool_]:
        """(K,) what is never given up: every neighbour's tube and every obstacle's floor, or no deeper than now."""
        sep_limit = min(0.0, self.separation_now_m - RECOVERY_TOLERANCE_M)
        out: NDArray[np.bool_] = self.separation_margin_m >= sep_limit
        if self.safety_m.size:
            floor = self.required_m(0.0)
            if self.clearance_now_m is not None:
                floor = np.minimum(floor, self.clearance_now_m - RECOVERY_TOLERANCE_M)
            out &= np.all(self.clearance_m >= floor[:, None], axis=0)
        return out

    @property
    def hull_margin_m(self) -> NDArray[np.float64]:
        """(K,) distance to the nearest neighbour's prediction minus separation_min_m (inf: alone)."""
        return self.separation_margin_m if self.separation_hull_m is None else self.separation_hull_m

    def applied_safety_m(self, scale: float) -> float:
        """The d_s kept at ``scale``: the largest over the near obstacles (nan: none near)."""
        return float(self.required_m(scale).max()) if self.safety_m.size else math.nan


@dataclass(frozen=True)
class CandidateCosts:
    """J (K,), its terms, the constraints each candidate keeps and what the tables served.

    ``feasible`` is the full constraint set (nothing relaxed); ``constraints``
    what :func:`relax` gives way on when that is empty.
    """

    J: NDArray[np.float64]
    terms: CostTerms
    constraints: Constraints
    cloud: BodyCloud
    start: Estimate
    current_ne_mps: tuple[float, float]
    sample_times_s: NDArray[np.float64]
    using_field: bool
    speed: SpeedBlend | None  # None on a loiter

    @cached_property
    def relaxed(self) -> Relaxed:
        """What a lookup may choose from, giving way in the fixed order (:func:`relax`)."""
        return relax(self.constraints, np.isfinite(self.J))

    @property
    def feasible(self) -> NDArray[np.bool_]:
        """(K,) every constraint held (nothing given up); empty when the lookup had to give way."""
        r = self.relaxed
        return r.feasible if r.relaxation is Relaxation.NONE else np.zeros_like(r.feasible)

    @cached_property
    def path_ne_m(self) -> NDArray[np.float64]:
        """(S+1, 2, K) world positions of every candidate: the start, then the samples."""
        return _world_path(self.cloud, self.start, self.sample_times_s, self.current_ne_mps)


def _world_path(
    cloud: BodyCloud, est: Estimate, times_s: NDArray[np.float64], current_ne_mps: tuple[float, float]
) -> NDArray[np.float64]:
    pose = place_cloud(cloud.pose, est.x_m, est.y_m, est.psi_rad, times_s, current_ne_mps)
    K = pose.shape[2]
    path = np.empty((pose.shape[0] + 1, 2, K))
    path[0, 0], path[0, 1] = est.x_m, est.y_m
    path[1:] = pose[:, :2, :]
    return path


def _near_obstacles(
    obstacles: tuple[CircleObstacle, ...],
    est: Estimate,
    reach_m: float,
    current_ne_mps: tuple[float, float],
    horizon_s: float,
) -> tuple[CircleObstacle, ...]:
    """The obstacles some candidate can come within the penalty's reach of; the others cost nothing."""
    drift = horizon_s * (abs(current_ne_mps[0]) + abs(current_ne_mps[1]))
    return tuple(
        o
        for o in obstacles
        if math.hypot(o.center_ne_m[0] - est.x_m, o.center_ne_m[1] - est.y_m) - o.radius_m - o.safety_m
        < reach_m + drift
    )


def _report_ages_s(context: ControlContext, sample_times_s: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, S) how old each neighbour's report is at each sample (s); 0 where a prediction carries no report time."""
    ages = np.empty((len(context.neighbours), sample_times_s.shape[0]))
    for j, n in enumerate(context.neighbours):
        reported = n.t0_s if n.reported_t_s is None else n.reported_t_s
        ages[j] = n.t0_s - reported + sample_times_s
    return ages


def evaluate_candidates(
    tables: LookupTables,
    est: Estimate,
    reference: Reference,
    config: MpcConfig,
    current_ne_mps: tuple[float, float],
    context: ControlContext = NO_CONTEXT,
    previous_rudder_rad: float | None = None,
) -> CandidateCosts:
    """J, its terms and the constraints of every candidate from ``est`` (pure in its inputs).

    ``current_ne_mps`` is the current the tables are drifted by (RAS-MPC: the
    estimate's; AS-MPC: none); ``previous_rudder_rad`` the command the change
    penalty measures from (None: no change penalty).
    """
    cloud = tables.body_cloud(est.u_mps, est.v_mps, est.r_radps, est.rudder_rad)
    times = tables.sample_times_s
    K = cloud.pose.shape[2]
    tw = trapezoid_weights(times)
    zeros = np.zeros(K)  # every term that does not apply
    running = terminal = field = zeros
    control = cloud.control_cost
    gamma_m = 1.0
    blend: SpeedBlend | None = None
    using_field = False
    lag_end: NDArray[np.float64] | None = None  # (K,) m behind the reference point at the horizon's end
    lag_now = 0.0
    if isinstance(reference, LegReference):
        # The mission layer gives a field only while the leg is blocked (autonomy.obstacles.detour).
        using_field = context.field is not None
        situation = leg_situation(reference.speed_mps, reference.heading_rad, current_ne_mps)
        sv = tables.straight_values
        blend = sv.blend(situation.water_speed_mps)
        control = control_cost(
            cloud.control_cost,
            cloud.thrust_integral,
            trim_thrust_n(tables.nominal_speed_mps, tables.coefficients)
            - trim_thrust_n(blend.speed_mps, tables.coefficients),
            tables.spec.cost.r[0],
            tables.horizon_s,
        )
        detour = context.field if using_field else None
        if detour is not None:
            path = _world_path(cloud, est, times, current_ne_mps)
            heading = est.psi_rad + cloud.pose[-1, 2, :]
            field = field_cost(path[-1].T, heading, detour, config.field_weight, config.field_heading_weight)
        else:
            running, terminal, lag_end, lag_now = _leg_terms(
                tables, est, reference, situation, blend, cloud, config, tw
            )
            gamma_m = sv.discount_per_delta**tables.spec.horizon.segments
    else:
        running, terminal = _loiter_terms(tables, est, reference, cloud, current_ne_mps, tw)
        gamma_m = tables.loiter_value.discount_per_delta**tables.spec.horizon.segments
    terminal = gamma_m * terminal

    change = zeros
    if previous_rudder_rad is not None and config.change_weight > 0.0:
        change = command_change_penalty(
            cloud.first_command[:, 1],
            cloud.last_command[:, 1],
            previous_rudder_rad,
            _rudder_span(tables),
            config.change_weight,
        )

    obstacle = separation = cohesion = zeros
    everywhere = np.ones(K, dtype=bool)
    clearance, safety, centers, radii = np.empty((0, K)), np.empty(0), np.empty((0, 2)), np.empty(0)
    sep_margin, cohesion_ok = np.full(K, np.inf), everywhere
    sep_hull, sep_now, clearance_now = sep_margin, math.inf, None
    nb = np.empty((0, times.size, 2))
    reach = tables.max_reach_m + config.obstacle_margin_m
    near = _near_obstacles(context.obstacles, est, reach, current_ne_mps, tables.horizon_s)
    costs_path = _world_path(cloud, est, times, current_ne_mps) if near or context.neighbours else zeros[None, None]
    if near:
        centers, radii = circles_ne_m(near)
        safety = np.array([o.safety_m for o in near])
        clearance = obstacle_clearance_m(costs_path, centers, radii)  # (M, K)
        obstacle = obstacle_penalty(clearance, safety, config.obstacle_margin_m, config.obstacle_weight)
        clearance_now = np.hypot(centers[:, 0] - est.x_m, centers[:, 1] - est.y_m) - radii  # (M,) at the start
    if context.neighbours:
        nb = np.stack([n.positions_ne_m for n in context.neighbours])  # (N, S, 2)
        distances = neighbour_distances_m(costs_path[1:], nb)
        sep = distances.min(axis=(0, 1))
        separation = separation_penalty(
            sep, config.separation_min_m, config.separation_soft_m, config.separation_weight
        )
        required = required_separation_m(
            config.separation_min_m,
            config.separation_growth_mps,
            np.minimum(_report_ages_s(context, times), config.separation_growth_max_s),
        )
        sep_margin = separation_margin_m(distances, required)
        sep_hull = sep - config.separation_min_m
        here = np.hypot(nb[:, 0, 0] - est.x_m, nb[:, 0, 1] - est.y_m)  # (N,) now to each first prediction
        sep_now = float((here - required[:, 0]).min())
        with_offset = [n for n in context.neighbours if n.desired_offset_ne_m is not None]
        if with_offset:
            nb_end = np.array([n.positions_ne_m[-1] for n in with_offset])
            offsets = np.array([n.desired_offset_ne_m for n in with_offset], dtype=np.float64)
            cohesion = cohesion_penalty(costs_path[-1], nb_end, offsets, config.cohesion_weight)
            error = formation_error_m(costs_path[-1], nb_end, offsets)
            nb_first = np.array([n.positions_ne_m[0] for n in with_offset])
            now = float(formation_error_m(costs_path[0][:, :1], nb_first, offsets)[0])
            cohesion_ok = error <= max(config.cohesion_max_m, now + config.cohesion_slack_m)
    lag_ok = everywhere
    if lag_end is not None:
        lag_ok = lag_end <= max(config.lag_max_m, lag_now + config.lag_slack_m)
    terms = CostTerms(running, terminal, control, change, obstacle, separation, cohesion, field)
    J = terms.total()
    return CandidateCosts(
        J=J,
        terms=terms,
        constraints=Constraints(
            clearance,
            safety,
            centers,
            radii,
            sep_margin,
            cohesion_ok,
            lag_ok,
            config.safety_floor_m,
            config.safety_scales,
            separation_now_m=sep_now,
            clearance_now_m=clearance_now,
            separation_hull_m=sep_hull,
            neighbours_ne_m=nb,
            separation_min_m=config.separation_min_m,
        ),
        cloud=cloud,
        start=est,
        current_ne_mps=current_ne_mps,
        sample_times_s=times,
        using_field=using_field,
        speed=blend,
    )


def _rudder_span(tables: LookupTables) -> float:
    levels = tables.spec.controls.rudder_deg
    return math.radians(levels[-1] - levels[0])


def _leg_terms(
    tables: LookupTables,
    est: Estimate,
    leg: LegReference,
    situation: LegSituation,
    blend: SpeedBlend,
    cloud: BodyCloud,
    config: MpcConfig,
    tw: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]:
    """Running and (undiscounted) terminal cost of every candidate on a leg, its lag at the end and the lag now.

    The lag is how far behind the reference point (m along the leg): -s.
    """
    times = tables.sample_times_s
    ch, sh = math.cos(leg.heading_rad), math.sin(leg.heading_rad)
    dx, dy = est.x_m - leg.start_ne_m[0], est.y_m - leg.start_ne_m[1]
    e0, along0 = -dx * sh + dy * ch, dx * ch + dy * sh  # lookup.frames.leg_frame, for one point
    phi = float(wrap_pi(est.psi_rad - leg.heading_rad))
    z = leg_errors(cloud.pose, e0, along0, phi, situation, times, leg.along_at(times + est.t_s))
    start = np.array([e0, along0 - leg.along_at(est.t_s), float(wrap_pi(phi - situation.crab_rad))])
    sv = tables.straight_values
    running = running_state_cost(start, z, sv.weights, tw)
    terminal = leg_terminal_cost(
        z[-1],
        cloud.velocity,
        cloud.last_command,
        sv,
        blend,
        straight_run_rpm(blend.speed_mps, tables.coefficients),
        config.near_field_level,
    )
    return running, terminal, -z[-1, 1, :], -float(start[1])


def _loiter_terms(
    tables: LookupTables,
    est: Estimate,
    loiter: LoiterReference,
    cloud: BodyCloud,
    current_ne_mps: tuple[float, float],
    tw: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    vt = tables.loiter_value
    R0 = tables.spec.value.loiter.radius_m
    pose = place_cloud(cloud.pose, est.x_m, est.y_m, est.psi_rad, tables.sample_times_s, current_ne_mps)
    S, _, K = pose.shape
    z = loiter_frame(pose[:, 0], pose[:, 1], pose[:, 2], loiter.center_ne_m, R0).reshape(S, K, 2).transpose(0, 2, 1)
    start = loiter_frame(est.x_m, est.y_m, est.psi_rad, loiter.center_ne_m, R0)[0]
    running = running_state_cost(start, z, vt.weights, tw)
    return running, loiter_terminal_cost(z[-1], vt)


@dataclass(frozen=True)
class Relaxed:
    """The candidates a lookup may choose from, and how far it gave way to have any.

    ``safety_scale`` is the fraction of d_s kept (1: all of it; the floor
    holds below any scale).  With SAFE_STOP nothing is left to choose from:
    :func:`safe_stop_index` picks the candidate.
    """

    feasible: NDArray[np.bool_]
    relaxation: Relaxation
    safety_scale: float


def relax(constraints: Constraints, usable: NDArray[np.bool_]) -> Relaxed:
    """Give way in the fixed order until some candidate is left: cohesion, speed, then d_s down to the floor.

    usable (K,): candidates with a finite cost.  Each level keeps given up
    what the levels before it gave up.  The hard constraints (the separation
    tubes, the obstacles' floor) hold at every level; when even they leave
    nothing, the result is SAFE_STOP.
    """
    c = constraints
    hard = usable & c.hard()
    full = hard & c.keeps_obstacles(1.0)
    for relaxation, mask in (
        (Relaxation.NONE, full & c.cohesion_ok & c.lag_ok),
        (Relaxation.COHESION, full & c.lag_ok),
        (Relaxation.SPEED, full),
    ):
        if mask.any():
            return Relaxed(mask, relaxation, 1.0)
    for scale in (*sorted(c.safety_scales, reverse=True), 0.0):
        mask = hard & c.keeps_obstacles(scale)
        if mask.any():
            return Relaxed(mask, Relaxation.SAFETY_MARGIN, scale)
    return Relaxed(hard, Relaxation.SAFE_STOP, 0.0)


SAFE_STOP_TAIL_SAMPLES = 8
"""Points of the coast after the horizon that a safe stop is priced at (evenly over the tail)."""


def _safe_stop_tail_times_s(tail_s: float) -> NDArray[np.float64]:
    return np.linspace(tail_s / SAFE_STOP_TAIL_SAMPLES, tail_s, SAFE_STOP_TAIL_SAMPLES)


def _safe_stop_tail_ne_m(costs: CandidateCosts, drag_per_m: float, tail_s: float) -> NDArray[np.float64]:
    """(T+1, 2, K) each candidate's end and its coast and drift after it, propeller stopped."""
    cloud, est = costs.cloud, costs.start
    end = costs.path_ne_m[-1]  # (2, K)
    tail = coast_tail_ne_m(
        end,
        est.psi_rad + cloud.pose[-1, 2, :],
        cloud.velocity[0],
        costs.current_ne_mps,
        _safe_stop_tail_times_s(tail_s),
        drag_per_m,
    )
    return np.concatenate([end[None], tail])


def stop_now_ne_m(costs: CandidateCosts, drag_per_m: float, tail_s: float) -> NDArray[np.float64]:
    """(S+1+T, 2) the propeller stopped now, the heading held: the start, the horizon's samples, the tail's."""
    est = costs.start
    times = np.concatenate([costs.sample_times_s, costs.sample_times_s[-1] + _safe_stop_tail_times_s(tail_s)])
    coast = coast_tail_ne_m(
        np.array([[est.x_m], [est.y_m]]),
        np.array([est.psi_rad]),
        np.array([est.u_mps]),
        costs.current_ne_mps,
        times,
        drag_per_m,
    )[:, :, 0]
    return np.concatenate([[[est.x_m, est.y_m]], coast])


def _end_margins_m(
    c: Constraints, horizon_end_ne_m: NDArray[np.float64], drift_end_ne_m: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(K,) where each stop leaves the vehicle: the least, over the obstacles' floors at the drift's end
    and the neighbours' separation at the horizon's end (their predictions go no further), of the margin
    (m); zeros with neither near.  Ends (2, K)."""
    end = np.full(horizon_end_ne_m.shape[1], np.inf)
    if c.safety_m.size:
        last = obstacle_clearance_m(drift_end_ne_m[None].repeat(2, axis=0), c.centers_ne_m, c.radii_m)
        end = np.minimum(end, (last - c.required_m(0.0)[:, None]).min(axis=0))
    if c.neighbours_ne_m.shape[0]:
        gap = horizon_end_ne_m[None] - c.neighbours_ne_m[:, -1, :, None]  # (N, 2, K)
        end = np.minimum(end, np.hypot(gap[:, 0], gap[:, 1]).min(axis=0) - c.separation_min_m)
    return np.where(np.isfinite(end), end, 0.0)


def safe_stop_margins_m(
    costs: CandidateCosts, drag_per_m: float, tail_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(K,) each candidate's worst margin to what is never given up, and (K,) where its stop leaves it.

    The worst margin is the least, over its path and the coast and drift
    that follow the horizon with the propeller stopped
    (:func:`autonomy.control.cost.coast_tail_ne_m`), of: the distance to
    each neighbour's prediction beyond separation_min_m over the horizon (not
    the widened tube: a safe stop weighs the rock and the neighbour on the
    same footing, and a tube widened by a stale report would drive it from a
    guess onto a rock), and each obstacle's clearance minus its floor.  Where
    it leaves the vehicle: :func:`_end_margins_m`.  Larger is safer (m).
    """
    c = costs.constraints
    worst = c.hull_margin_m.copy()
    tail = _safe_stop_tail_ne_m(costs, drag_per_m, tail_s)
    end = _end_margins_m(c, costs.path_ne_m[-1], tail[-1])
    if c.safety_m.size == 0:
        return worst, end
    floor = c.required_m(0.0)[:, None]
    worst = np.minimum(worst, (c.clearance_m - floor).min(axis=0))
    drift = obstacle_clearance_m(tail, c.centers_ne_m, c.radii_m)  # (M, K)
    return np.minimum(worst, (drift - floor).min(axis=0)), end


def stop_now_margins_m(costs: CandidateCosts, drag_per_m: float, tail_s: float) -> tuple[float, float]:
    """The worst margin and the end margin of stopping the propeller now (:func:`stop_now_ne_m`), priced as
    :func:`safe_stop_margins_m` prices a candidate's stop."""
    c = costs.constraints
    path = stop_now_ne_m(costs, drag_per_m, tail_s)
    s = costs.sample_times_s.size
    worst = math.inf
    if c.neighbours_ne_m.shape[0]:
        gap = path[1 : s + 1][None] - c.neighbours_ne_m  # (N, S, 2)
        worst = float(np.hypot(gap[..., 0], gap[..., 1]).min()) - c.separation_min_m
    if c.safety_m.size:
        clear = obstacle_clearance_m(path[:, :, None], c.centers_ne_m, c.radii_m)[:, 0]  # (M,)
        worst = min(worst, float((clear - c.required_m(0.0)).min()))
    end = float(_end_margins_m(c, path[s][:, None], path[-1][:, None])[0])
    return worst, end


STOP_NOW = -1
"""The safe stop that is no candidate: the propeller stopped now, the heading held (:func:`stop_now_ne_m`)."""


def safe_stop_index(costs: CandidateCosts, drag_per_m: float, tail_s: float) -> int:
    """The safe stop: among the stops as safe as the safest, the one that leaves the vehicle clearest.

    The stops are each candidate's (its horizon, then the propeller
    stopped) and ``STOP_NOW``, the propeller stopped at once.  Every
    candidate keeps at least half the reference's rpm over its horizon: a
    vehicle behind one that had stopped, in safe stops re-chosen every
    Delta, crept on into it at 0.5 m/s (gen-paper-127-short, 0.1 m).  As
    safe: a worst margin (path, coast and drift) within RECOVERY_TOLERANCE_M
    of the largest.  Inside an obstacle's floor already, every candidate's
    worst is where it starts, and the largest worst alone picked by cost: a
    vehicle drifted 4 m into a rock crept 4 m deeper at the slowest
    propeller (gen-paper-1007-short).  Where the stop leaves it tells them
    apart, and takes the way out.  Ties go to the lower J (STOP_NOW's is
    infinite).
    """
    margin, end = safe_stop_margins_m(costs, drag_per_m, tail_s)
    now_margin, now_end = stop_now_margins_m(costs, drag_per_m, tail_s)
    margin, end = np.append(margin, now_margin), np.append(end, now_end)
    J = np.append(np.where(np.isfinite(costs.J), costs.J, np.inf), np.inf)
    as_safe = margin >= margin.max() - RECOVERY_TOLERANCE_M
    k = int(np.lexsort((J, -end, ~as_safe))[0])
    return STOP_NOW if k == J.size - 1 else k


@dataclass(frozen=True)
class _Plan:
    t0_s: float
    index: int
    path_ne_m: NDArray[np.float64]  # (S+1, 2) expected positions at t0 + [0, times]
    times_s: NDArray[np.float64]  # (S+1,)
    rpm: float
    rudder_rad: float
    cost: float
    cost_min: float
    n_feasible: int
    status: ControlStatus
    using_field: bool
    speed_mps: float
    speed_clamped: bool
    relaxation: Relaxation
    safety_m: float


class AsMpc:
    """The attainable-set MPC of the paper: lookup, minimum, apply for Delta."""

    name: ClassVar[ControllerName] = ControllerName.AS_MPC
    robust = False

    def __init__(self, tables: LookupTables, config: MpcConfig | None = None, timer: Timer = time.perf_counter) -> None:
        self.tables = tables
        self.config: MpcConfig = config if config is not None else getattr(DEFAULT_SETTINGS, self.name.value)
        self.timer = timer
        self._plan: _Plan | None = None
        self._plan_times = np.concatenate([[0.0], tables.sample_times_s])
        self.speed_clamps = 0
        """Lookups whose reference speed was outside the tables' and was clamped."""
        self.relaxations: Counter[Relaxation] = Counter()
        """Lookups that gave way, by how far (SAFE_STOP: the safe stops)."""
        k = tables.coefficients
        self._drag_per_m = k.coast_drag_per_m

    def reset(self) -> None:
        self._plan = None

    def _current(self, est: Estimate) -> tuple[float, float]:
        return (0.0, 0.0)

    def _choose(self, costs: CandidateCosts, allowed: NDArray[np.bool_]) -> int:
        J = np.where(allowed, costs.J, np.inf)
        return int(np.argmin(J))

    def _tube(self, est: Estimate) -> tuple[bool, float, float]:
        return False, 0.0, 0.0

    def step(self, est: Estimate, reference: Reference, context: ContextSource = NO_CONTEXT) -> ControlDecision:
        t_start = self.timer()
        plan = self._plan
        if not est.is_finite():
            rpm, rud = (plan.rpm, plan.rudder_rad) if plan else (0.0, 0.0)
            return ControlDecision(
                est.t_s,
                rpm,
                rud,
                ControlStatus.BAD_INPUT,
                False,
                DecisionReason.HELD,
                compute_ms=(self.timer() - t_start) * 1e3,
            )
        reason = DecisionReason.HELD
        if plan is None:
            reason = DecisionReason.FIRST
        elif est.t_s - plan.t0_s >= (self.config.replan_period_s or self.tables.delta_s) - 1e-9:
            reason = DecisionReason.PERIOD
        deviation = radius = 0.0
        if plan is not None and reason is DecisionReason.HELD:
            off, deviation, radius = self._tube(est)
            if off:
                reason = DecisionReason.TUBE
        if reason is not DecisionReason.HELD or plan is None:  # (no plan: reason is FIRST)
            plan = self._lookup(est, reference, resolve_context(context))
            self._plan = plan
        return ControlDecision(
            t_s=est.t_s,
            rpm=plan.rpm,
            rudder_rad=plan.rudder_rad,
            status=plan.status,
            relooked=reason is not DecisionReason.HELD,
            reason=reason,
            chosen_index=plan.index,
            cost=plan.cost,
            cost_min=plan.cost_min,
            n_feasible=plan.n_feasible,
            compute_ms=(self.timer() - t_start) * 1e3,
            tube_deviation_m=deviation,
            tube_radius_m=radius,
            using_field=plan.using_field,
            speed_mps=plan.speed_mps,
            speed_clamped=plan.speed_clamped,
            relaxation=plan.relaxation,
            safety_m=plan.safety_m,
        )

    def _lookup(self, est: Estimate, reference: Reference, context: ControlContext) -> _Plan:
        previous = self._plan.rudder_rad if self._plan is not None else None
        current = self._current(est)
        costs = evaluate_candidates(self.tables, est, reference, self.config, current, context, previous)
        relaxed = costs.relaxed
        n_feasible = int(relaxed.feasible.sum())
        if n_feasible:
            k = self._choose(costs, relaxed.feasible)
            status = ControlStatus.OK
            cost_min = float(costs.J[relaxed.feasible].min())
            safety = costs.constraints.applied_safety_m(relaxed.safety_scale)
        else:
            k = safe_stop_index(costs, self._drag_per_m, self.config.safe_stop_tail_s)
            status = ControlStatus.SAFE_STOP
            cost_min = safety = math.nan
        if relaxed.relaxation is not Relaxation.NONE:
            self.relaxations[relaxed.relaxation] += 1
        times = self._plan_times
        if k == STOP_NOW:
            rpm, rudder = 0.0, coast_rudder_rad(est, est.psi_rad, self.tables.coefficients.rudder_max_rad)
            path = stop_now_ne_m(costs, self._drag_per_m, self.config.safe_stop_tail_s)[: times.size]
        else:
            rpm, rudder = costs.cloud.first_command[k]
            chosen = place_cloud(costs.cloud.pose[:, :, k : k + 1], est.x_m, est.y_m, est.psi_rad, times[1:], current)
            path = np.concatenate([[[est.x_m, est.y_m]], chosen[:, :2, 0]])
        clamped = costs.speed is not None and costs.speed.clamped
        self.speed_clamps += clamped
        return _Plan(
            t0_s=est.t_s,
            index=k,
            path_ne_m=path,
            times_s=times,
            rpm=float(rpm),
            rudder_rad=float(rudder),
            cost=math.nan if k == STOP_NOW else float(costs.J[k]),
            cost_min=cost_min,
            n_feasible=n_feasible,
            status=status,
            using_field=costs.using_field,
            speed_mps=costs.speed.speed_mps if costs.speed is not None else math.nan,
            speed_clamped=clamped,
            relaxation=relaxed.relaxation,
            safety_m=safety,
        )


def relaxed_window(J: NDArray[np.float64], rho: float, floor: float) -> float:
    """How far above J* a candidate is still acceptable to the relaxed choice: rho |J*|, at most rho of J's
    spread (median J - J*) over ``J`` (the allowed candidates' costs, finite), and at least ``floor``.

    The paper's rho |J*| alone scales with the cost-to-go that no candidate can change: 30 m behind its slot
    after a surfacing, J* was 10 000 and full thrust beat the slowest command by 75 over a 4 s horizon, so
    the window (100) took both in and the nearest-to-previous rule held the slowest for 30 s while the
    vehicle drifted off at 0.3 m/s (gen-legs-46-short).  Near the reference the spread is the larger and
    the window is the paper's."""
    j_star = float(J.min())
    spread = float(np.median(J)) - j_star
    return max(rho * min(abs(j_star), spread), floor)


class RasMpc(AsMpc):
    """Robust AS-MPC: relaxed choice, tube-triggered relookup, current in the table translation."""

    name: ClassVar[ControllerName] = ControllerName.RAS_MPC
    robust = True

    def _current(self, est: Estimate) -> tuple[float, float]:
        return est.current_ne_mps

    def _choose(self, costs: CandidateCosts, allowed: NDArray[np.bool_]) -> int:
        J = np.where(allowed, costs.J, np.inf)
        j_star = float(J.min())
        plan = self._plan
        if plan is None:
            return int(np.argmin(J))
        window = relaxed_window(J[allowed], self.config.relax_rho, self.config.relax_floor)
        acceptable = np.flatnonzero(j_star + window >= J)
        first = costs.cloud.first_command[acceptable]
        k = self.tables.coefficients
        dist = ((first[:, 0] - plan.rpm) / (k.rpm_max - k.rpm_min)) ** 2 + (
            (first[:, 1] - plan.rudder_rad) / _rudder_span(self.tables)
        ) ** 2
        # nearest previous command among the acceptable; ties go to the lower cost
        nearest = acceptable[dist <= dist.min()]
        return int(nearest[np.argmin(J[nearest])])

    def _tube(self, est: Estimate) -> tuple[bool, float, float]:
        plan = self._plan
        if plan is None:
            return False, 0.0, 0.0
        dt = est.t_s - plan.t0_s
        ex = float(np.interp(dt, plan.times_s, plan.path_ne_m[:, 0]))
        ey = float(np.interp(dt, plan.times_s, plan.path_ne_m[:, 1]))
        deviation = math.hypot(est.x_m - ex, est.y_m - ey)
        radius = self.config.tube_floor_m + self.tables.position_error_m + self.config.tube_sigma * est.position_std_m
        return deviation > radius, deviation, radius
