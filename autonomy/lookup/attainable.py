"""Attainable-set tables: the cloud of end points of every control sequence.

For one initial-velocity bin (u, v, r, actual rudder) and every control
sequence piecewise constant on m segments of length Delta, drawn from the
grid Omega_eps, integrate the vehicle model from pose 0 and keep, in the
body frame of the start (x forward, y to starboard, heading change):

- the pose at ``samples_per_segment`` instants per segment (the last one is
  the end pose), for the running cost and the collision checks;
- the end velocity (u, v, r);
- the integrated control cost  int (tau - tau_trim)' R (tau - tau_trim) dt,
  with tau = (thrust, rudder yaw moment) from the *actual* actuator states.

The dynamics are invariant to translation and rotation of the start pose and
the water-relative equations do not see a uniform current, so online the
table is rotated by psi, translated to (x, y) and drifted by the current
times the elapsed time (:mod:`autonomy.lookup.transform`).

Sequences are ordered first-control-major: with n_1 first and n_2 later
controls per segment, sequence k applies ``first[k // n_2**(m-1)]`` first.
Branches share their first segments, so the build integrates
n_1 + n_1 n_2 + ... segment-trajectories, not m n_1 n_2^(m-1).

The propeller starts at the rate that holds the bin's surge speed on a
straight course (the actual rpm is not a bin axis: the 0.5 s propeller lag is
short beside Delta), the rudder at the bin's actual angle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vehicle_model import ModelCoefficients, integrate, steady_turn, straight_run_rpm, thrust_n
from vehicle_model.state import PSI, RPM, RUDDER, R, U, V, X, Y

__all__ = [
    "BinTrajectories",
    "bin_initial_state",
    "build_bin",
    "control_cost_rate",
    "sideslip_mps",
    "steady_turn_sideslip_per_yaw_rate_m",
]


def sideslip_mps(v_mps: float, r_radps: float, sideslip_per_yaw_rate_m: float) -> float:
    """The sheared sway bin coordinate: v beyond the steady turn's, v + a r (m/s)."""
    return v_mps + sideslip_per_yaw_rate_m * r_radps


def bin_initial_state(
    u_mps: float,
    sideslip_mps: float,
    r_radps: float,
    rudder_rad: float,
    k: ModelCoefficients,
    sideslip_per_yaw_rate_m: float,
) -> NDArray[np.float64]:
    """The full state (8,) a bin's trajectories start from: v = sideslip - a r, propeller at the straight-run rate."""
    x0 = np.zeros(8)
    x0[U], x0[V], x0[R] = u_mps, sideslip_mps - sideslip_per_yaw_rate_m * r_radps, r_radps
    x0[RPM], x0[RUDDER] = straight_run_rpm(u_mps, k), rudder_rad
    return x0


def steady_turn_sideslip_per_yaw_rate_m(k: ModelCoefficients, speed_mps: float) -> float:
    """a = -v / r of the steady full-rudder turn at the straight-run rate of ``speed_mps`` (m)."""
    turn = steady_turn(k, straight_run_rpm(speed_mps, k), k.rudder_max_rad)
    return -turn.v_mps / turn.r_radps


def control_cost_rate(
    states: NDArray[np.float64],
    k: ModelCoefficients,
    tau_trim_n: float | NDArray[np.float64],
    r_weights: tuple[float, float],
) -> NDArray[np.float64]:
    """(tau - tau_trim)' R (tau - tau_trim) at states (..., 8, N): the control part of the stage cost.

    tau_trim_n: one trim thrust, or one per state (N,).
    """
    u = states[..., U, :]
    tau_u = thrust_n(states[..., RPM, :], k) - tau_trim_n
    tau_r = k.N_uu_delta * u * np.abs(u) * states[..., RUDDER, :]
    return r_weights[0] * tau_u**2 + r_weights[1] * tau_r**2


@dataclass(frozen=True)
class BinTrajectories:
    """The table entries of one velocity bin; K = n_controls ** segments.

    pose: (S, 3, K) x, y (m, start body frame), heading change (rad) at the
    kept samples; velocity: (3, K) end (u, v, r); control_cost: (K,)
    int (tau - tau_trim)' R (tau - tau_trim) dt; thrust_integral: (K,)
    int (tau_u - tau_trim) dt (N s), which re-bases the control cost to the
    trim of another speed:  with D = tau_trim - tau_trim',
    int (tau_u - tau_trim')^2 dt = int (tau_u - tau_trim)^2 dt + 2 D int (tau_u - tau_trim) dt + D^2 T.
    """

    pose: NDArray[np.float64]
    velocity: NDArray[np.float64]
    control_cost: NDArray[np.float64]
    thrust_integral: NDArray[np.float64]


def build_bin(
    x0: NDArray[np.float64],
    controls: NDArray[np.float64] | list[NDArray[np.float64]],
    segments: int,
    steps_per_segment: int,
    samples_per_segment: int,
    dt_s: float,
    k: ModelCoefficients,
    tau_trim_n: float,
    r_weights: tuple[float, float],
) -> BinTrajectories:
    """Integrate every control sequence from x0 (8,).

    controls: (n, 2) (rpm, rudder_rad) for every segment, or one such grid per segment.
    """
    grids = controls if isinstance(controls, list) else [controls] * segments
    every = steps_per_segment // samples_per_segment
    states = x0.reshape(8, 1)
    cost = np.zeros(1)
    thrust = np.zeros(1)
    kept: list[NDArray[np.float64]] = []  # per segment, (samples_per_segment, 8, branches)
    for grid in grids[:segments]:
        n = len(grid)
        branches = states.shape[1]
        start = np.repeat(states, n, axis=1)
        cmd = np.tile(grid.T, (1, branches))
        traj = integrate(start, cmd, steps_per_segment, dt_s, k, sample_every=1)
        rate = control_cost_rate(np.concatenate([start[None], traj.samples]), k, tau_trim_n, r_weights)
        cost = np.repeat(cost, n) + dt_s * (0.5 * (rate[0] + rate[-1]) + rate[1:-1].sum(axis=0))
        tau_u = thrust_n(np.concatenate([start[None, RPM], traj.samples[:, RPM]]), k) - tau_trim_n
        thrust = np.repeat(thrust, n) + dt_s * (0.5 * (tau_u[0] + tau_u[-1]) + tau_u[1:-1].sum(axis=0))
        kept = [np.repeat(s, n, axis=-1) for s in kept]
        kept.append(traj.samples[every - 1 :: every])
        states = traj.final
    samples = np.concatenate(kept)  # (S, 8, K)
    pose = samples[:, [X, Y, PSI], :]
    return BinTrajectories(pose=pose, velocity=states[[U, V, R]], control_cost=cost, thrust_integral=thrust)
