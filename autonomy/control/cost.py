"""The AS-MPC cost of every candidate at once: one pure function per term.

Shapes: K candidates, S kept samples after the start (the tables'
``sample_times``), M obstacles, N neighbours.  Positions are world NED (m)
unless a name says otherwise.  Everything is vectorised over candidates;
nothing here loops over them.

J_k = running_k + gamma^m terminal_k + control_k + change_k
      + obstacle_k + separation_k + cohesion_k   (leg or loiter)
J_k = control_k + change_k + field_k + ...          (a leg blocked: the detour field)

with running_k = int l dt (trapezoid over the start and the samples),
l = z' W z on the path-frame error z, and the terminal cost the value table's
V blended with the near-field quadratic (:mod:`autonomy.lookup.near_field`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from autonomy.lookup.obstacle_field import TravelTimeField
from autonomy.lookup.tables import SpeedBlend, StraightValues, ValueTable
from autonomy.records import CircleObstacle
from bridge.angles import wrap_pi

__all__ = [
    "LegSituation",
    "circles_ne_m",
    "coast_distance_m",
    "coast_tail_ne_m",
    "cohesion_penalty",
    "command_change_penalty",
    "control_cost",
    "field_cost",
    "formation_error_m",
    "leg_errors",
    "leg_situation",
    "leg_terminal_cost",
    "loiter_terminal_cost",
    "near_field_weight",
    "neighbour_distances_m",
    "obstacle_clearance_m",
    "obstacle_penalty",
    "required_separation_m",
    "running_state_cost",
    "separation_margin_m",
    "separation_penalty",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LegSituation:
    """A leg as the tables see it, given the water current.

    To make good ``speed_mps`` over ground along a leg in a current with
    components (c_along, c_cross) in the leg frame, the vehicle holds the
    water-relative speed U_w = |(U - c_along, -c_cross)| at the crab angle
    chi_c = atan2(-c_cross, U - c_along) off the leg heading.  The tables
    are of still water, so V and the trim are taken at U_w and the heading
    error is measured from the crab angle (the paper's Remark 2: the value
    function of the situation identified from sensed data).
    """

    speed_mps: float  # over ground, along the leg
    current_along_mps: float
    current_cross_mps: float
    water_speed_mps: float
    crab_rad: float


def leg_situation(speed_mps: float, heading_rad: float, current_ne_mps: tuple[float, float]) -> LegSituation:
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    along = current_ne_mps[0] * c + current_ne_mps[1] * s
    cross = -current_ne_mps[0] * s + current_ne_mps[1] * c
    relative = speed_mps - along
    return LegSituation(speed_mps, along, cross, math.hypot(relative, cross), math.atan2(-cross, relative))


def leg_errors(
    pose_body: FloatArray,
    start_e_m: float,
    start_along_m: float,
    heading_offset_rad: float,
    situation: LegSituation,
    times_s: FloatArray,
    along_ref_m: FloatArray,
) -> FloatArray:
    """Path-frame errors (S, 3, K) of every candidate at the samples: (e, s, chi - chi_c).

    Placement in the world and the change to the leg frame are one rotation:
    with phi = psi0 - psi_leg the vehicle's heading relative to the leg and a
    body-frame sample (x_b, y_b, psi_b) at time t,

        e     = e0 + sin(phi) x_b + cos(phi) y_b + c_cross t,
        along = a0 + cos(phi) x_b - sin(phi) y_b + c_along t,
        s     = along - along_ref(t),   chi = wrap(phi + psi_b - chi_c).

    pose_body: (S, 3, K); start_e_m, start_along_m: the vehicle's e and along
    at the start; along_ref_m: (S,) the reference point's along at the samples.
    """
    c, s = math.cos(heading_offset_rad), math.sin(heading_offset_rad)
    out = np.empty(pose_body.shape)
    # one (2, 2) x (2, K) product per sample: rows (e, along) of the rotated body positions
    np.matmul(np.array([[s, c], [c, -s]]), pose_body[:, :2, :], out=out[:, :2, :])
    out[:, 0, :] += (start_e_m + situation.current_cross_mps * times_s)[:, None]
    out[:, 1, :] += (start_along_m + situation.current_along_mps * times_s - along_ref_m)[:, None]
    out[:, 2, :] = wrap_pi(pose_body[:, 2, :] + (heading_offset_rad - situation.crab_rad))
    return out


def running_state_cost(start_z: FloatArray, z: FloatArray, weights: FloatArray, time_weights: FloatArray) -> FloatArray:
    """(K,) int z' W z dt by the trapezoid rule: start_z (n,) at t = 0, z (S, n, K) at the samples.

    weights: diagonal W (n,); time_weights: (S + 1,) from
    :func:`autonomy.lookup.value.trapezoid_weights`, the rule the value
    iteration integrates the stage cost with.
    """
    S, n, K = z.shape
    w = (time_weights[1:, None] * weights[None, :]).reshape(S * n)  # one weight per (sample, axis)
    out: FloatArray = w @ (z * z).reshape(S * n, K) + time_weights[0] * float(weights @ (start_z * start_z))
    return out


def near_field_weight(pose_level: FloatArray, level: float) -> FloatArray:
    """How much of the terminal cost is the near-field quadratic: 1 below ``level``, 0 above 4 ``level``."""
    out: FloatArray = np.clip((4.0 * level - pose_level) / (3.0 * level), 0.0, 1.0)
    return out


def leg_terminal_cost(
    z_end: FloatArray,
    velocity_end: FloatArray,
    command_end: FloatArray,
    values: StraightValues,
    blend: SpeedBlend,
    trim_rpm: float,
    near_field_level: float,
) -> FloatArray:
    """(K,) the cost-to-go after the horizon, undiscounted.

    z_end: (3, K) path-frame error at the end; velocity_end: (3, K) (u, v, r);
    command_end: (K, 2) the last segment's (rpm, rudder rad), which the
    actuators hold at the end. V from the value tables at the blend's speed;
    within the near field the quadratic z' P z of the full error state
    (e, s, chi, u - U_w, v, r, n - n_trim, delta), blended into V by
    :func:`near_field_weight` of the pose part's level.
    """
    if near_field_level <= 0.0:
        return values(z_end, blend, axis_major=True)
    P = values.near_field_at(blend)
    Z = np.empty((8, z_end.shape[1]))
    Z[0:3] = z_end
    Z[3] = velocity_end[0] - blend.speed_mps
    Z[4:6] = velocity_end[1:3]
    Z[6] = command_end[:, 0] - trim_rpm
    Z[7] = command_end[:, 1]
    quad: FloatArray = (Z * (P @ Z)).sum(axis=0)
    pose = z_end
    level = (pose * (P[:3, :3] @ pose)).sum(axis=0)
    w = near_field_weight(level, near_field_level)
    if w.min() >= 1.0:  # every end point near the reference: the quadratic alone serves
        return quad
    v = values(z_end, blend, axis_major=True)
    out: FloatArray = v + w * (quad - v)
    return out


def loiter_terminal_cost(z_end: FloatArray, value: ValueTable) -> FloatArray:
    """(K,) V of the clockwise loiter at the end states z_end (2, K) = (radial error, heading error)."""
    return value(z_end.T)


def control_cost(
    cost_nominal: FloatArray,
    thrust_integral_ns: FloatArray,
    trim_shift_n: float,
    thrust_weight: float,
    horizon_s: float,
) -> FloatArray:
    """(K,) int (tau - tau_trim')' R (tau - tau_trim') dt, re-based from the tables' nominal trim.

    With D = tau_trim - tau_trim' (``trim_shift_n``) and the stored
    int (tau_u - tau_trim) dt: cost + r_u (2 D int (tau_u - tau_trim) dt + D^2 T).
    Exact: the stage cost is quadratic in the thrust.
    """
    if trim_shift_n == 0.0:
        return cost_nominal
    out: FloatArray = cost_nominal + thrust_weight * (
        2.0 * trim_shift_n * thrust_integral_ns + trim_shift_n * trim_shift_n * horizon_s
    )
    return out


def command_change_penalty(
    first_rudder_rad: FloatArray,
    last_rudder_rad: FloatArray,
    previous_rudder_rad: float,
    span_rad: float,
    weight: float,
) -> FloatArray:
    """(K,) weight ((d_1 - d_prev)^2 + (d_2 - d_1)^2) / span^2: the rudder steps a candidate asks for."""
    a = (first_rudder_rad - previous_rudder_rad) / span_rad
    b = (last_rudder_rad - first_rudder_rad) / span_rad
    out: FloatArray = weight * (a * a + b * b)
    return out


def circles_ne_m(obstacles: Iterable[CircleObstacle]) -> tuple[FloatArray, FloatArray]:
    """(M, 2) the circles' centres (north, east; m) and (M,) their radii (m), as :func:`obstacle_clearance_m`
    takes them; M = 0 for none."""
    circles = list(obstacles)
    centers = np.array([o.center_ne_m for o in circles], dtype=np.float64).reshape(-1, 2)
    radii = np.array([o.radius_m for o in circles], dtype=np.float64).reshape(-1)
    return centers, radii


def obstacle_clearance_m(path_ne_m: FloatArray, centers_ne_m: FloatArray, radii_m: FloatArray) -> FloatArray:
    """Smallest distance (M, K) from each circle's surface to each candidate's path.

    path_ne_m: (S+1, 2, K), the start followed by the samples; the path between
    samples is taken as straight segments, so a candidate cannot cut through a
    disc between two samples unseen.
    """
    a = path_ne_m[:-1]  # (S, 2, K)
    d = path_ne_m[1:] - a
    c = centers_ne_m[:, None, :, None]  # (M, 1, 2, 1)
    ac = c - a[None]  # (M, S, 2, K)
    dd = np.maximum((d * d).sum(axis=1), 1e-12)[None]  # (1, S, K)
    t = np.clip((ac * d[None]).sum(axis=2) / dd, 0.0, 1.0)  # (M, S, K)
    nearest = a[None] + t[:, :, None, :] * d[None]
    dist = np.sqrt(((c - nearest) ** 2).sum(axis=2))  # (M, S, K)
    out: FloatArray = dist.min(axis=1) - radii_m[:, None]
    return out


def obstacle_penalty(clearance_m: FloatArray, safety_m: FloatArray, margin_m: float, weight: float) -> FloatArray:
    """(K,) penalty that grows sharply as the clearance falls towards d_s (the paper's alteration of V).

    weight * sum_i max(0, 1 - (clearance_i - d_s,i) / margin)^2, zero beyond d_s + margin;
    candidates inside d_s are infeasible anyway (the caller masks them).
    """
    x = np.maximum(0.0, 1.0 - (clearance_m - safety_m[:, None]) / margin_m)
    out: FloatArray = weight * (x * x).sum(axis=0)
    return out


def neighbour_distances_m(path_ne_m: FloatArray, neighbours_ne_m: FloatArray) -> FloatArray:
    """Distance (N, S, K) of every candidate to every neighbour at each sample.

    path_ne_m: (S, 2, K) candidate samples; neighbours_ne_m: (N, S, 2) predicted at the same times.
    """
    diff = path_ne_m[None] - neighbours_ne_m[:, :, :, None]  # (N, S, 2, K)
    out: FloatArray = np.sqrt((diff * diff).sum(axis=2))
    return out


def required_separation_m(min_m: float, growth_mps: float, age_s: FloatArray) -> FloatArray:
    """The hard separation (N, S) round each neighbour's predicted position: d_min + g max(age, 0).

    age_s (N, S): how old, at each sample, the report the prediction grows
    from is (s).  A dead-reckoned neighbour drifts from its prediction with
    every second of silence (a turn it made, its speed corrections), so the
    tube it is kept clear of widens at ``growth_mps`` (m of tube per s of age).
    """
    out: FloatArray = min_m + growth_mps * np.maximum(age_s, 0.0)
    return out


def separation_margin_m(distances_m: FloatArray, required_m: FloatArray) -> FloatArray:
    """(K,) min over neighbours and samples of distance - required: >= 0 keeps every tube clear.

    distances_m: (N, S, K) from :func:`neighbour_distances_m`; required_m: (N, S).
    """
    out: FloatArray = (distances_m - required_m[:, :, None]).min(axis=(0, 1))
    return out


def formation_error_m(
    end_ne_m: FloatArray, neighbour_end_ne_m: FloatArray, desired_offset_ne_m: FloatArray
) -> FloatArray:
    """(K,) max_j |(p_k - p_j) - d_j|: the worst slot error against any neighbour at the horizon's end (m).

    Shapes as :func:`cohesion_penalty`.
    """
    err = end_ne_m[None] - (neighbour_end_ne_m + desired_offset_ne_m)[:, :, None]  # (N, 2, K)
    out: FloatArray = np.sqrt((err * err).sum(axis=1)).max(axis=0)
    return out


def coast_distance_m(speed_mps: FloatArray, t_s: FloatArray, drag_per_m: float) -> FloatArray:
    """Distance (m) a hull coasts in ``t_s`` from ``speed_mps`` with the propeller stopped.

    Surge with quadratic drag only, (m - X_udot) u' = X_uu u |u|, gives
    u(t) = u0 / (1 + a u0 t) and x(t) = ln(1 + a u0 t) / a with
    a = -X_uu / (m - X_udot) (1/m; ``drag_per_m``).  Broadcasts.
    """
    u = np.maximum(speed_mps, 0.0)
    out: FloatArray = np.log1p(drag_per_m * u * t_s) / drag_per_m
    return out


def coast_tail_ne_m(
    end_ne_m: FloatArray,
    end_heading_rad: FloatArray,
    end_speed_mps: FloatArray,
    current_ne_mps: tuple[float, float],
    tail_times_s: FloatArray,
    drag_per_m: float,
) -> FloatArray:
    """(T, 2, K) where each candidate drifts after its horizon, propeller stopped: coast plus current.

    end_ne_m: (2, K); end_heading_rad, end_speed_mps: (K,) water-relative
    speed along the heading; tail_times_s: (T,) after the horizon's end.
    The coast holds the end heading (the loop's coast rudder holds one) and
    the water carries the vehicle meanwhile: a stop next to a rock with the
    current setting onto it is not a safe one.
    """
    t = tail_times_s[:, None]  # (T, 1)
    d = coast_distance_m(end_speed_mps[None, :], t, drag_per_m)  # (T, K)
    out = np.empty((t.shape[0], 2, end_ne_m.shape[1]))
    out[:, 0, :] = end_ne_m[0][None] + d * np.cos(end_heading_rad)[None] + current_ne_mps[0] * t
    out[:, 1, :] = end_ne_m[1][None] + d * np.sin(end_heading_rad)[None] + current_ne_mps[1] * t
    return out


def separation_penalty(separation_m: FloatArray, min_m: float, soft_m: float, weight: float) -> FloatArray:
    """(K,) weight max(0, (soft - sep) / (soft - min))^2: zero beyond ``soft_m``, ``weight`` at the hard limit."""
    x = np.maximum(0.0, (soft_m - separation_m) / (soft_m - min_m))
    out: FloatArray = weight * x * x
    return out


def cohesion_penalty(
    end_ne_m: FloatArray, neighbour_end_ne_m: FloatArray, desired_offset_ne_m: FloatArray, weight: float
) -> FloatArray:
    """(K,) weight * sum_j |(p_k - p_j) - offset_j|^2 at the end of the horizon.

    end_ne_m: (2, K); neighbour_end_ne_m, desired_offset_ne_m: (N, 2).
    """
    err = end_ne_m[None] - (neighbour_end_ne_m + desired_offset_ne_m)[:, :, None]  # (N, 2, K)
    out: FloatArray = weight * (err * err).sum(axis=(0, 1))
    return out


def field_cost(
    end_ne_m: FloatArray,
    end_heading_rad: FloatArray,
    field: TravelTimeField,
    distance_weight: float,
    heading_weight: float,
) -> FloatArray:
    """(K,) the detour's cost-to-go: metres of fast-marching travel left, and the heading off its descent.

    end_ne_m: (K, 2); end_heading_rad: (K,).  An end point the field cannot
    reach (inside an inflated obstacle) costs 1e9 per metre-weight.
    """
    travel = field.time_s(end_ne_m) * field.speed_mps  # metres along the detour
    direction = field.gradient_direction(end_ne_m)
    desired = np.arctan2(direction[:, 1], direction[:, 0])
    chi = wrap_pi(end_heading_rad - np.where(np.isfinite(desired), desired, end_heading_rad))
    out: FloatArray = distance_weight * np.where(np.isfinite(travel), travel, 1e9) + heading_weight * chi * chi
    return out
