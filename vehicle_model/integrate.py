"""Fixed-step RK4 for one vehicle or N at once.

The same functions take a state of shape (8,) (one vehicle) or (8, N) (N
vehicles or N candidate trajectories): numpy broadcasts over the trailing
axis, so there is no Python loop over N.  Commands are held constant over a
call (piecewise-constant control, as the attainable-set tables need); a caller
that changes the command calls again.

One vehicle (a state of shape (8,)) is stepped on plain floats instead
(:func:`rk4_floats`): numpy's per-operation overhead on an 8-vector costs
several times the arithmetic, and the emulator steps every vehicle 20 times a
simulated second.  The float path does the same operations in the same order,
so both give the same numbers to the last bit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bridge.errors import InputError
from vehicle_model.current import CurrentField
from vehicle_model.dynamics import saturate_command, state_derivative, state_derivative_floats
from vehicle_model.params import ModelCoefficients

__all__ = ["Trajectory", "integrate", "rk4_floats", "rk4_step"]

_STILL_WATER = CurrentField()


def _derivative(
    state: NDArray[np.float64],
    command: NDArray[np.float64],
    k: ModelCoefficients,
    current: CurrentField,
    t_s: float,
) -> NDArray[np.float64]:
    if current.is_uniform:
        cn, ce = current.north_mps, current.east_mps
        return state_derivative(state, command, k, cn, ce)
    cn_a, ce_a = current.velocity_ne(state[0], state[1], t_s)
    return state_derivative(state, command, k, cn_a, ce_a)


def rk4_floats(f: Callable[[list[float], float], list[float]], x: list[float], t_s: float, h_s: float) -> list[float]:
    """One classical Runge-Kutta step of dx/dt = f(x, t) on a list of floats.

    The arithmetic of :func:`rk4_step`, element by element in the same order.
    """
    half = 0.5 * h_s
    k1 = f(x, t_s)
    k2 = f([a + half * b for a, b in zip(x, k1, strict=True)], t_s + half)
    k3 = f([a + half * b for a, b in zip(x, k2, strict=True)], t_s + half)
    k4 = f([a + h_s * b for a, b in zip(x, k3, strict=True)], t_s + h_s)
    sixth = h_s / 6.0
    return [a + sixth * (p + 2.0 * (q + r) + s) for a, p, q, r, s in zip(x, k1, k2, k3, k4, strict=True)]


def _vehicle_rate(
    command: tuple[float, float], k: ModelCoefficients, current: CurrentField
) -> Callable[[list[float], float], list[float]]:
    """f(x, t) of one vehicle on floats under a held command, for :func:`rk4_floats`."""
    rpm_cmd, rudder_cmd = command
    if current.is_uniform:
        cn, ce = current.north_mps, current.east_mps

        def uniform(x: list[float], _t_s: float) -> list[float]:
            return state_derivative_floats(x, rpm_cmd, rudder_cmd, k, cn, ce)

        return uniform

    def varying(x: list[float], t_s: float) -> list[float]:
        cn_t, ce_t = current.velocity_ne_at(x[0], x[1], t_s)
        return state_derivative_floats(x, rpm_cmd, rudder_cmd, k, cn_t, ce_t)

    return varying


def rk4_step(
    state: NDArray[np.float64],
    command: NDArray[np.float64],
    dt_s: float,
    k: ModelCoefficients,
    current: CurrentField = _STILL_WATER,
    t_s: float = 0.0,
) -> NDArray[np.float64]:
    """One classical Runge-Kutta step; ``command`` must already be saturated."""
    h = dt_s
    if state.ndim == 1 and command.ndim == 1:
        rpm_cmd, rudder_cmd = command.tolist()
        f = _vehicle_rate((rpm_cmd, rudder_cmd), k, current)
        return np.array(rk4_floats(f, state.tolist(), t_s, h), dtype=np.float64)
    k1 = _derivative(state, command, k, current, t_s)
    k2 = _derivative(state + (0.5 * h) * k1, command, k, current, t_s + 0.5 * h)
    k3 = _derivative(state + (0.5 * h) * k2, command, k, current, t_s + 0.5 * h)
    k4 = _derivative(state + h * k3, command, k, current, t_s + h)
    return state + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


@dataclass(frozen=True)
class Trajectory:
    """The result of :func:`integrate`.

    ``samples`` has shape (n_samples, 8, ...) with the state after every
    ``sample_every`` steps (the final state included when it falls on one), at
    times ``sample_times_s``.
    """

    final: NDArray[np.float64]
    samples: NDArray[np.float64]
    sample_times_s: NDArray[np.float64]


def integrate(
    state0: ArrayLike,
    command: ArrayLike,
    n_steps: int,
    dt_s: float,
    k: ModelCoefficients,
    current: CurrentField = _STILL_WATER,
    t0_s: float = 0.0,
    sample_every: int = 0,
) -> Trajectory:
    """Integrate ``n_steps`` RK4 steps of ``dt_s`` under a constant command.

    state0: (8,) or (8, N); command: (2,) or (2, N), saturated here.  Step times
    are computed from the step index (t0 + i dt), so long runs do not
    accumulate rounding in the clock.
    """
    if n_steps < 0 or dt_s <= 0.0:
        raise InputError(f"integrate: need n_steps >= 0 and dt_s > 0, got {n_steps}, {dt_s}")
    x = np.array(state0, dtype=np.float64)
    cmd = saturate_command(command, k)
    if cmd.ndim < x.ndim:
        cmd = np.broadcast_to(cmd.reshape(2, *([1] * (x.ndim - 1))), (2, *x.shape[1:]))
    n_samples = n_steps // sample_every if sample_every > 0 else 0
    samples = np.empty((n_samples, *x.shape), dtype=np.float64)
    times = np.empty(n_samples, dtype=np.float64)
    j = 0
    if x.ndim == 1 and cmd.ndim == 1:  # one vehicle: stay on floats between steps
        rpm_cmd, rudder_cmd = cmd.tolist()
        f = _vehicle_rate((rpm_cmd, rudder_cmd), k, current)
        xs: list[float] = x.tolist()
        for i in range(n_steps):
            xs = rk4_floats(f, xs, t0_s + i * dt_s, dt_s)
            if sample_every > 0 and (i + 1) % sample_every == 0:
                samples[j] = xs
                times[j] = t0_s + (i + 1) * dt_s
                j += 1
        return Trajectory(final=np.array(xs, dtype=np.float64), samples=samples, sample_times_s=times)
    for i in range(n_steps):
        x = rk4_step(x, cmd, dt_s, k, current, t0_s + i * dt_s)
        if sample_every > 0 and (i + 1) % sample_every == 0:
            samples[j] = x
            times[j] = t0_s + (i + 1) * dt_s
            j += 1
    return Trajectory(final=x, samples=samples, sample_times_s=times)
