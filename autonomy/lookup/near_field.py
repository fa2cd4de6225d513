"""The cost-to-go near the reference: the quadratic of the linearised tracking problem.

The value iteration's V is piecewise linear on a 3 m x 3 m x 10 deg grid and
diffuses through interpolation where a Delta moves the state by less than a
cell, which is everywhere near the reference: there V is a cone about its
minimum, V(0.5 m, 0, 0) - V(0) = 17 where the stage cost is 0.25 per second.
Near the reference the tracking problem is linear, and its cost-to-go is the
quadratic z' P z of the infinite-horizon LQR (dual-mode MPC: Chen and
Allgoewer 1998, Automatica 34(10), the terminal cost inside the terminal
region).  The controllers blend the two (:func:`autonomy.control.cost.leg_terminal_cost`).

Error state on a straight leg at reference speed U (water-relative),
z = (e, s, chi, u - U, v, r, n - n_trim, delta), with the body kinetics of
:func:`vehicle_model.state_derivative` linearised at the straight run:

    e_dot = U chi + v,   s_dot = u - U,   chi_dot = r,
    [u v r n delta]_dot = A_b [u - U, v, r, n - n_trim, delta] + B_b [n_cmd - n_trim, delta_cmd].

The stage cost is the tables' (Q on e, s, chi; R on (tau - tau_trim),
linearised: tau_u ~ T'(n_trim)(n - n_trim), tau_r = N_uud U^2 delta), so the
quadratic prices exactly what V prices.  Commands are not priced in the
stage cost (the actuator states are); a small ``command_weight`` fraction of
the actuator-state weights regularises the Riccati equation.  The tables'
discount gamma per Delta is the continuous rate alpha = -ln(gamma) / Delta,
solved as the undiscounted problem for A - alpha/2 I.

A fact of the model and the cost weights, not of any table: the NMPC
baseline uses the same quadratic as its terminal cost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_continuous_are

from vehicle_model import ModelCoefficients, state_derivative, straight_run_rpm, thrust_n

__all__ = ["ERROR_STATE", "LinearErrorModel", "discount_rate_per_s", "linear_error_model", "tracking_cost_to_go"]

ERROR_STATE = ("e_m", "s_m", "chi_rad", "du_mps", "v_mps", "r_radps", "dn_rpm", "rudder_rad")
"""The components of the near-field error state, in order."""


@dataclass(frozen=True)
class LinearErrorModel:
    """z_dot = A z + B w about the straight run at ``speed_mps``; w = (n_cmd - n_trim, delta_cmd)."""

    speed_mps: float
    trim_rpm: float
    A: NDArray[np.float64]  # (8, 8)
    B: NDArray[np.float64]  # (8, 2)
    thrust_slope_n_per_rpm: float  # T'(n_trim)
    rudder_moment_nm_per_rad: float  # N_uud U^2


def linear_error_model(k: ModelCoefficients, speed_mps: float) -> LinearErrorModel:
    """Central differences of the model's kinetics at the straight run (exact for the kinematics)."""
    n0 = straight_run_rpm(speed_mps, k)
    x0 = np.zeros(8)
    x0[3], x0[6] = speed_mps, n0
    w0 = np.array([n0, 0.0])
    A = np.zeros((8, 8))
    B = np.zeros((8, 2))
    A[0, 2], A[0, 4], A[1, 3], A[2, 5] = speed_mps, 1.0, 1.0, 1.0
    # state indices of (u, v, r, n, delta) and a step for each that is small beside its scale
    for j, (i, h) in enumerate(zip((3, 4, 5, 6, 7), (1e-4, 1e-4, 1e-4, 1e-1, 1e-5), strict=True)):
        xp, xm = x0.copy(), x0.copy()
        xp[i] += h
        xm[i] -= h
        A[3:8, 3 + j] = (state_derivative(xp, w0, k) - state_derivative(xm, w0, k))[3:8] / (2.0 * h)
    for j, h in enumerate((1e-1, 1e-5)):
        wp, wm = w0.copy(), w0.copy()
        wp[j] += h
        wm[j] -= h
        B[3:8, j] = (state_derivative(x0, wp, k) - state_derivative(x0, wm, k))[3:8] / (2.0 * h)
    slope = float((thrust_n(n0 + 0.1, k) - thrust_n(n0 - 0.1, k)) / 0.2)
    return LinearErrorModel(speed_mps, n0, A, B, slope, k.N_uu_delta * speed_mps * speed_mps)


def tracking_cost_to_go(
    k: ModelCoefficients,
    speed_mps: float,
    q: tuple[float, float, float],
    r: tuple[float, float],
    discount_rate_per_s: float,
    command_weight: float = 1e-3,
) -> NDArray[np.float64]:
    """P (8, 8) with cost-to-go z' P z of the linearised tracking problem.

    q: stage weights on (along-track m, cross-track m, heading rad), the
    tables' order; r: on (thrust N, rudder yaw moment N m);
    discount_rate_per_s: alpha >= 0.
    """
    m = linear_error_model(k, speed_mps)
    q_along, q_cross, q_heading = q
    act = (r[0] * m.thrust_slope_n_per_rpm**2, r[1] * m.rudder_moment_nm_per_rad**2)
    Q = np.diag([q_cross, q_along, q_heading, 0.0, 0.0, 0.0, act[0], act[1]])
    R = np.diag([command_weight * act[0], command_weight * act[1]])
    A = m.A - 0.5 * discount_rate_per_s * np.eye(8)
    P = solve_continuous_are(A, m.B, Q, R)
    out: NDArray[np.float64] = 0.5 * (P + P.T)
    return out


def discount_rate_per_s(discount_per_delta: float, delta_s: float) -> float:
    """alpha with exp(-alpha Delta) = gamma."""
    return -math.log(discount_per_delta) / delta_s
