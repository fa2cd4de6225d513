"""Horizontal-plane REMUS 100 equations of motion (Prestero 2001, ch. 3-4).

Pure functions of (state, command, coefficients, current) on arrays laid out as
in :mod:`vehicle_model.state` (components on axis 0), so the same code moves
one vehicle (shape (8,)) or N candidate trajectories (shape (8, N)).

Kinetics, water-relative velocity nu_r = (u, v, r), x_g kept general::

    (m - X_udot) u_dot = X_u|u| u|u| + (X_vr + m) v r + (X_rr + m x_g) r^2 + T(n)
    M_22 [v_dot, r_dot]' = [Y_v|v| v|v| + Y_r|r| r|r| + (Y_ur - m) u r + Y_uv u v + Y_uud u|u| d,
                            N_v|v| v|v| + N_r|r| r|r| + (N_ur - m x_g) u r + N_uv u v + N_uud u|u| d]'

Kinematics (NED, heading clockwise from north)::

    x_dot = u cos(psi) - v sin(psi) + c_N
    y_dot = u sin(psi) + v cos(psi) + c_E
    psi_dot = r

Actuators: thrust T = T_ref (n/n_ref)|n/n_ref|; the propeller follows its
command with a first-order lag, the rudder with a first-order lag whose rate is
limited (servo slew).  Commands are saturated before they reach these
equations (:func:`saturate_command`).  Sign: a positive rudder angle d turns the
vehicle to starboard.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bridge.errors import InputError
from vehicle_model.params import ModelCoefficients

__all__ = ["saturate_command", "state_derivative", "state_derivative_floats", "thrust_n"]

# A float for one vehicle stepped in plain Python, an array for N at once: the
# kinetics below is written once, in operations both support (+, *, abs), so
# the two paths compute the same numbers in the same order.
_F = TypeVar("_F", float, NDArray[np.float64])


def thrust_n(rpm: ArrayLike, k: ModelCoefficients) -> NDArray[np.float64]:
    """Propeller thrust in newtons for a propeller rate in rpm."""
    ratio = np.asarray(rpm, dtype=np.float64) / k.rpm_ref
    return k.thrust_ref_n * ratio * np.abs(ratio)


def _clip(value: float, lo: float, hi: float) -> float:
    """np.clip for one float (NaN passes through, as with np.clip)."""
    return min(max(value, lo), hi)


def saturate_command(command: ArrayLike, k: ModelCoefficients) -> NDArray[np.float64]:
    """Clip a (2,) or (2, N) command [rpm, rudder_rad] to the admissible set."""
    c = np.asarray(command, dtype=np.float64)
    if c.shape[0] != 2:
        raise InputError(f"expected a command array with 2 rows (rpm, rudder_rad), got {c.shape}")
    if c.ndim == 1:  # one vehicle's command: two floats, not two np.clip calls and a stack
        rpm, rudder = c.tolist()
        return np.array(
            [_clip(rpm, k.rpm_min, k.rpm_max), _clip(rudder, -k.rudder_max_rad, k.rudder_max_rad)], dtype=np.float64
        )
    return np.stack([np.clip(c[0], k.rpm_min, k.rpm_max), np.clip(c[1], -k.rudder_max_rad, k.rudder_max_rad)])


def _accelerations(u: _F, v: _F, r: _F, n: _F, d: _F, k: ModelCoefficients) -> tuple[_F, _F, _F]:
    """(u_dot, v_dot, r_dot) in m/s^2, m/s^2, rad/s^2: the kinetic equations of the module docstring.

    u, v, r water-relative body velocities (m/s, m/s, rad/s), n propeller rate
    (rpm), d rudder angle (rad); floats or arrays of one shape.
    """
    au, av, ar = abs(u), abs(v), abs(r)
    ratio = n * (1.0 / k.rpm_ref)
    fx = k.X_uu * u * au + (k.X_vr_total * v + k.X_rr_total * r) * r + k.thrust_ref_n * ratio * abs(ratio)
    uau_d = u * au * d
    ur, uv = u * r, u * v
    fy = k.Y_vv * v * av + k.Y_rr * r * ar + k.Y_ur_total * ur + k.Y_uv * uv + k.Y_uu_delta * uau_d
    fn = k.N_vv * v * av + k.N_rr * r * ar + k.N_ur_total * ur + k.N_uv * uv + k.N_uu_delta * uau_d
    return fx * (1.0 / k.m_surge_kg), k.minv_vv * fy + k.minv_vr * fn, k.minv_rv * fy + k.minv_rr * fn


def state_derivative(
    state: NDArray[np.float64],
    command: NDArray[np.float64],
    k: ModelCoefficients,
    current_n_mps: ArrayLike = 0.0,
    current_e_mps: ArrayLike = 0.0,
) -> NDArray[np.float64]:
    """d(state)/dt for a saturated command; shapes (8, ...) and (2, ...)."""
    psi, u, v, r, n, d = state[2], state[3], state[4], state[5], state[6], state[7]
    out = np.empty_like(state)
    c, s = np.cos(psi), np.sin(psi)
    out[0] = u * c - v * s + current_n_mps
    out[1] = u * s + v * c + current_e_mps
    out[2] = r
    out[3], out[4], out[5] = _accelerations(u, v, r, n, d, k)
    out[6] = (command[0] - n) * (1.0 / k.rpm_time_constant_s)
    rate = (command[1] - d) * (1.0 / k.rudder_time_constant_s)
    out[7] = np.clip(rate, -k.rudder_rate_max_radps, k.rudder_rate_max_radps)
    return out


def state_derivative_floats(
    state: Sequence[float],
    rpm_cmd: float,
    rudder_cmd_rad: float,
    k: ModelCoefficients,
    current_n_mps: float = 0.0,
    current_e_mps: float = 0.0,
) -> list[float]:
    """:func:`state_derivative` of one vehicle on plain floats (8 in, 8 out).

    For per-step callers (the emulator, the EKF): on an 8-vector numpy's
    per-operation overhead costs more than the arithmetic.  Same equations,
    same order of operations, so the same numbers to the last bit.
    """
    _, _, psi, u, v, r, n, d = state
    c, s = math.cos(psi), math.sin(psi)
    u_dot, v_dot, r_dot = _accelerations(u, v, r, n, d, k)
    rate = (rudder_cmd_rad - d) * (1.0 / k.rudder_time_constant_s)
    return [
        u * c - v * s + current_n_mps,
        u * s + v * c + current_e_mps,
        r,
        u_dot,
        v_dot,
        r_dot,
        (rpm_cmd - n) * (1.0 / k.rpm_time_constant_s),
        _clip(rate, -k.rudder_rate_max_radps, k.rudder_rate_max_radps),
    ]
