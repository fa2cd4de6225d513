"""The EKF's process model: the vehicle equations, with the current and the compass bias as states.

Filter state (9,), SI units::

    0 x   1 y   2 psi   3 u   4 v   5 r   6 c_N   7 c_E   8 b_psi

(x, y) north and east (m); psi heading (rad); (u, v, r) water-relative body
velocities; (c_N, c_E) the water current (m/s), a random walk; b_psi the AHRS
heading bias (rad), a first-order Gauss-Markov process as the AHRS model has
it.  The bias is not in the issue's list: without it the filter would take
the compass's slow error for white noise, grow overconfident in heading, and
its position covariance would stop covering the dead-reckoning error.

Inputs: the actuators' actual rpm and rudder angle (the board reports them),
held over a prediction step.  x_dot = f(x, a) is vehicle_model's
``state_derivative`` with the current taken from the state; the Jacobian is
analytic (:func:`jacobian`), checked against finite differences in the tests.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
from numpy.typing import NDArray

from vehicle_model import ModelCoefficients
from vehicle_model.dynamics import state_derivative_floats
from vehicle_model.integrate import rk4_floats

__all__ = ["N_STATES", "discretise", "identity", "jacobian", "propagate", "state_rate"]

N_STATES = 9
X, Y, PSI, U, V, R, CN, CE, BIAS = range(9)

# The filter steps one 9-vector at a time, so the rates and the RK4 step are
# computed on plain floats: on arrays this small numpy's per-call overhead is
# most of the cost.  The arithmetic is vehicle_model's, in the same order.


def _rate_floats(
    x: list[float], rpm: float, rudder_rad: float, k: ModelCoefficients, bias_time_constant_s: float
) -> list[float]:
    """dx/dt of the filter state (9 floats): the plant's first six rates, a constant current, a decaying bias."""
    plant = [x[X], x[Y], x[PSI], x[U], x[V], x[R], rpm, rudder_rad]
    d = state_derivative_floats(plant, rpm, rudder_rad, k, x[CN], x[CE])
    return [d[0], d[1], d[2], d[3], d[4], d[5], 0.0, 0.0, -x[BIAS] / bias_time_constant_s]


def state_rate(
    x: NDArray[np.float64], rpm: float, rudder_rad: float, k: ModelCoefficients, bias_time_constant_s: float
) -> NDArray[np.float64]:
    """dx/dt of the filter state (9,) with the actuators held at (rpm, rudder_rad)."""
    return np.array(_rate_floats(x.tolist(), rpm, rudder_rad, k, bias_time_constant_s), dtype=np.float64)


def propagate(
    x: NDArray[np.float64],
    rpm: float,
    rudder_rad: float,
    dt_s: float,
    k: ModelCoefficients,
    bias_time_constant_s: float,
) -> NDArray[np.float64]:
    """One RK4 step of the filter state."""

    def f(s: list[float], _t_s: float) -> list[float]:
        return _rate_floats(s, rpm, rudder_rad, k, bias_time_constant_s)

    return np.array(rk4_floats(f, x.tolist(), 0.0, dt_s), dtype=np.float64)


def jacobian(
    x: NDArray[np.float64], rudder_rad: float, k: ModelCoefficients, bias_time_constant_s: float
) -> NDArray[np.float64]:
    """A = d(state_rate)/dx (9, 9), analytic (the equations of vehicle_model.dynamics)."""
    _, _, psi, u, v, r, _, _, _ = x.tolist()
    c, s = math.cos(psi), math.sin(psi)
    au, av, ar = abs(u), abs(v), abs(r)
    d = rudder_rad
    A = np.zeros((N_STATES, N_STATES))
    A[X, PSI], A[X, U], A[X, V], A[X, CN] = -u * s - v * c, c, -s, 1.0
    A[Y, PSI], A[Y, U], A[Y, V], A[Y, CE] = u * c - v * s, s, c, 1.0
    A[PSI, R] = 1.0
    # force and moment partials (fx, fy, fn) with respect to (u, v, r)
    dfx = (2.0 * k.X_uu * au, k.X_vr_total * r, k.X_vr_total * v + 2.0 * k.X_rr_total * r)
    dfy = (
        k.Y_ur_total * r + k.Y_uv * v + 2.0 * k.Y_uu_delta * au * d,
        2.0 * k.Y_vv * av + k.Y_uv * u,
        2.0 * k.Y_rr * ar + k.Y_ur_total * u,
    )
    dfn = (
        k.N_ur_total * r + k.N_uv * v + 2.0 * k.N_uu_delta * au * d,
        2.0 * k.N_vv * av + k.N_uv * u,
        2.0 * k.N_rr * ar + k.N_ur_total * u,
    )
    A[U, U : R + 1] = [f / k.m_surge_kg for f in dfx]
    A[V, U : R + 1] = [k.minv_vv * fy + k.minv_vr * fn for fy, fn in zip(dfy, dfn, strict=True)]
    A[R, U : R + 1] = [k.minv_rv * fy + k.minv_rr * fn for fy, fn in zip(dfy, dfn, strict=True)]
    A[BIAS, BIAS] = -1.0 / bias_time_constant_s
    return A


@cache
def identity(n: int) -> NDArray[np.float64]:
    """I (n, n), made once (read-only): discretise runs every prediction step."""
    eye = np.eye(n)
    eye.flags.writeable = False
    return eye


def discretise(
    A: NDArray[np.float64],
    Qc: NDArray[np.float64],
    dt_s: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Transition F and process noise Qd for a step of dt_s.

    F = I + A dt + (A dt)^2 / 2;  Qd = (F Qc F' + Qc) dt / 2, the trapezoid rule on
    int_0^dt e^(A s) Qc e^(A' s) ds.  The trapezoid keeps Qd positive semi-definite
    whatever the stiffness: the second-order series Qc dt + (A Qc + Qc A') dt^2 / 2
    does not when the yaw-rate damping times dt is near one (it went indefinite here).
    """
    Adt = A * dt_s
    F = identity(A.shape[0]) + Adt + 0.5 * Adt @ Adt
    Qd = 0.5 * (F @ Qc @ F.T + Qc) * dt_s
    return F, 0.5 * (Qd + Qd.T)
