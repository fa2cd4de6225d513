"""Nonlinear MPC with CasADi and IPOPT: what a control engineer would write instead.

The same problem as the lookup controllers, solved online.

Model: the 3-DOF REMUS model with its actuator dynamics
(:func:`vehicle_model.state_derivative`, written again in CasADi symbols), in
the estimated uniform current c = (c_N, c_E)::

    x_dot = u cos(psi) - v sin(psi) + c_N,   y_dot = u sin(psi) + v cos(psi) + c_E,   psi_dot = r,

the kinetics water-relative.  Transcription: horizon T = m Delta with
m = ``config.segments`` and Delta = ``config.segment_s``, the controls
(n_cmd rpm, delta_cmd rad) piecewise constant on the segments, RK4 at
``config.dt_s`` (0.1 s: the rudder's 0.1 s lag is the step's stability
bound), multiple shooting (the states at the segment boundaries are decision
variables tied by equality constraints).  Re-planned every Delta, each solve
warm-started from the previous one shifted by one segment.

Cost (the lookup controllers', :mod:`autonomy.control.cost`): on a leg of
heading psi_L with reference point along_ref(t) moving at the ground speed U,
:func:`autonomy.control.cost.leg_situation` gives the water speed U_w and the
crab angle chi_c, and the stage cost is

    l = q_e e^2 + q_s s^2 + q_chi wrap(psi - psi_L - chi_c)^2
        + r_u (T(n) - T_trim(U_w))^2 + r_r (N_uud u|u| delta)^2,

e the cross-track and s = along - along_ref(t) the along-track error (m),
T(n) the thrust and T_trim(U_w) = -X_u|u| U_w^2 (N), N_uud u|u| delta the
rudder's yaw moment (N m); J = int_0^T l dt (trapezoid at dt) +
gamma^(T / Delta_tab) L_T, gamma the value tables' discount per their
Delta_tab (the tables' Delta, not necessarily this Delta).
The terminal L_T is ``config.terminal``:

- ``"value"``: the lookup controllers' own terminal,
  :func:`autonomy.control.cost.leg_terminal_cost`: V(e, s, chi - chi_c) of the
  tables at U_w (one CasADi linear interpolant per tabulated speed, blended
  between the two that bracket U_w with the weight a parameter), blended with
  the tables' near-field quadratic z' P z near the reference;
- ``"quadratic"``: z' P z alone, P = :func:`autonomy.lookup.near_field.tracking_cost_to_go`
  at U_w computed from the model here, not read from the tables (what a
  control engineer writes without them).

z = (e, s, chi - chi_c, u - U_w, v, r, n - n_trim(U_w), delta) is the
error state of the near field.  U_w, chi_c, the current, the trims and P
are solver parameters, so one solver serves every speed (for ``"value"``,
every speed between one pair of tabulated speeds) for each number of
obstacles in reach; a solver is built on its first use, and that solve's
compute time includes the build (about 0.6 s for ``nmpc``, 3 s for
``nmpc_long``).  IPOPT runs with the exact Hessian on the smooth quadratic
terminal and a limited-memory one on the piecewise-linear V (see
:meth:`Nmpc._build`), at most ``config.max_iterations`` iterations.

Obstacles are hard constraints, |p - c_o|^2 >= (R_o + d_s)^2 at every
integration step, which is what such a controller would do; it has no
travel-time field, so a leg blocked by an obstacle is left to the
constraints and the local optimum they give.  A solve is judged by its
plan, not by IPOPT's return code: the first control is applied whatever the
return, with status INFEASIBLE when the plan flown through the model comes
inside d_s of an obstacle.

casadi is a benchmark extra (``pip install rasauv[bench]``), not needed to
run the service.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from autonomy.control.config import DEFAULT_SETTINGS, NmpcConfig
from autonomy.control.cost import leg_situation
from autonomy.control.mpc import Timer
from autonomy.control.types import (
    NO_CONTEXT,
    ContextSource,
    ControlDecision,
    ControllerName,
    ControlStatus,
    DecisionReason,
    LegReference,
    Reference,
    resolve_context,
)
from autonomy.lookup.near_field import discount_rate_per_s, tracking_cost_to_go
from autonomy.lookup.tables import LookupTables, SpeedBlend
from autonomy.records import CircleObstacle, Estimate
from vehicle_model import CurrentField, ModelCoefficients, integrate, straight_run_rpm, trim_thrust_n

__all__ = ["Nmpc"]

NEAR_FIELD_LEVEL = DEFAULT_SETTINGS.as_mpc.near_field_level
"""The lookup controllers' near-field level, so the ``"value"`` terminal is theirs (NmpcConfig has no such key)."""

SPEED_QUANTUM_MPS = 0.01
"""The quadratic terminal's P is computed (and cached) at U_w rounded to this."""

CLEARANCE_TOL_M = 0.01
"""How far inside d_s a plan, flown through the model, may come before it is INFEASIBLE (IPOPT's tolerance)."""

# Parameter vector layout: every number a solve needs besides the decision variables.
_P_X0 = slice(0, 8)  # the estimated state (x, y, psi, u, v, r, n, delta)
_P_START = slice(8, 10)  # leg start (north, east) m
_P_HEADING = 10  # leg heading rad
_P_ALONG0 = 11  # reference point along the leg at the solve m
_P_SPEED = 12  # reference speed over ground m/s
_P_CURRENT = slice(13, 15)  # current (north, east) m/s
_P_CRAB = 15  # chi_c rad
_P_TRIM_THRUST = 16  # T_trim(U_w) N
_P_TERM_SPEED = 17  # the near field's reference surge speed m/s
_P_TERM_RPM = 18  # the near field's trim rpm
_P_BLEND = 19  # weight of the upper tabulated speed's V
_P_MATRIX = slice(20, 84)  # P (8 x 8, column-major)
_P_FIXED = 84
_P_PER_OBSTACLE = 3  # centre north, east m, R + d_s m

# Box on the states: generous, they only keep IPOPT's iterates in the model's domain.
_STATE_BOX = 1e6
_U_MAX_MPS, _V_MAX_MPS, _R_MAX_RADPS = 4.0, 2.0, 2.0


def _derivative(x: Any, w: Any, k: ModelCoefficients, current: Any) -> Any:
    """:func:`vehicle_model.state_derivative` in CasADi symbols, x (8,), w = (n_cmd, delta_cmd), uniform current."""
    psi, u, v, r, n, d = x[2], x[3], x[4], x[5], x[6], x[7]
    ratio = n / k.rpm_ref
    au = ca.fabs(u)
    fx = k.X_uu * u * au + (k.X_vr_total * v + k.X_rr_total * r) * r + k.thrust_ref_n * ratio * ca.fabs(ratio)
    uau_d = u * au * d
    fy = (
        k.Y_vv * v * ca.fabs(v) + k.Y_rr * r * ca.fabs(r) + k.Y_ur_total * u * r + k.Y_uv * u * v + k.Y_uu_delta * uau_d
    )
    fn = (
        k.N_vv * v * ca.fabs(v) + k.N_rr * r * ca.fabs(r) + k.N_ur_total * u * r + k.N_uv * u * v + k.N_uu_delta * uau_d
    )
    rate = (w[1] - d) / k.rudder_time_constant_s
    c, s = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(
        u * c - v * s + current[0],
        u * s + v * c + current[1],
        r,
        fx / k.m_surge_kg,
        k.minv_vv * fy + k.minv_vr * fn,
        k.minv_rv * fy + k.minv_rr * fn,
        (w[0] - n) / k.rpm_time_constant_s,
        ca.fmin(ca.fmax(rate, -k.rudder_rate_max_radps), k.rudder_rate_max_radps),
    )


def _rk4(x: Any, w: Any, dt_s: float, k: ModelCoefficients, current: Any) -> Any:
    k1 = _derivative(x, w, k, current)
    k2 = _derivative(x + 0.5 * dt_s * k1, w, k, current)
    k3 = _derivative(x + 0.5 * dt_s * k2, w, k, current)
    k4 = _derivative(x + dt_s * k3, w, k, current)
    return x + dt_s / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)


def _wrap(angle: Any) -> Any:
    """wrap_pi in symbols (smooth everywhere but at +-pi)."""
    return ca.atan2(ca.sin(angle), ca.cos(angle))


@dataclass(frozen=True)
class _Solver:
    nlp: Any  # the casadi nlpsol Function
    lbg: NDArray[np.float64]
    ubg: NDArray[np.float64]
    lbx: NDArray[np.float64]
    ubx: NDArray[np.float64]


@dataclass(frozen=True)
class _Plan:
    t0_s: float
    rpm: float
    rudder_rad: float
    status: ControlStatus
    cost: float
    speed_mps: float
    speed_clamped: bool


@dataclass(frozen=True)
class _Terminal:
    """What a solve's terminal needs: the solver key and the parameters of the speed served."""

    key: tuple[int, int]  # (lower, upper) tabulated speed for "value"; (-1, -1) for "quadratic"
    blend_weight: float
    speed_mps: float  # the near field's reference surge speed
    trim_rpm: float
    matrix: NDArray[np.float64]  # P (8, 8)
    clamped: bool


class Nmpc:
    """CasADi/IPOPT multiple-shooting NMPC on a leg; one class for ``nmpc`` and ``nmpc_long``.

    ``name`` is an instance attribute (one class, two configuration names).
    """

    def __init__(
        self,
        tables: LookupTables,
        k: ModelCoefficients,
        config: NmpcConfig | None = None,
        name: ControllerName = ControllerName.NMPC,
        timer: Timer = time.perf_counter,
    ) -> None:
        self.name = name
        self.config: NmpcConfig = config if config is not None else getattr(DEFAULT_SETTINGS, name.value)
        self.tables, self.k, self.timer = tables, k, timer
        spec = tables.spec
        self.segments = self.config.segments
        self.segment_s = self.config.segment_s
        self.dt_s = self.config.dt_s
        self.steps_per_segment = round(self.segment_s / self.dt_s)
        self.horizon_s = self.segments * self.segment_s
        self.q_along, self.q_cross, self.q_heading = spec.cost.q
        self.r_thrust, self.r_moment = spec.cost.r
        gamma, table_delta_s = spec.value.straight.discount, spec.horizon.delta_s
        self.discount_rate_per_s = discount_rate_per_s(gamma, table_delta_s)
        # Either terminal is discounted by gamma^(T / Delta_tab), as the lookup controllers discount
        # V and their near-field quadratic (the same P) alike: P's discount rate discounts the cost
        # from T on, not the delay until T.
        self.terminal_discount = gamma ** (self.horizon_s / table_delta_s)
        self.speed_clamps = 0
        """Solves whose water speed was outside the value tables' speeds ("value" terminal only)."""
        self._interpolants: dict[int, Any] = {}
        self._solvers: dict[tuple[tuple[int, int], int], _Solver] = {}
        self._quadratic: dict[float, NDArray[np.float64]] = {}
        self._plan: _Plan | None = None
        self._warm: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None

    def reset(self) -> None:
        self._plan, self._warm = None, None

    # ------------------------------------------------------------------ terminal

    def quadratic_terminal(self, water_speed_mps: float) -> NDArray[np.float64]:
        """P (8, 8) of the ``"quadratic"`` terminal at U_w: the LQR cost-to-go of the model, no table read.

        tracking_cost_to_go(k, U_w, q, r, alpha) at U_w rounded to
        ``SPEED_QUANTUM_MPS`` (cached), alpha = -ln(gamma) / Delta_tab.
        """
        speed = round(round(water_speed_mps / SPEED_QUANTUM_MPS) * SPEED_QUANTUM_MPS, 6)
        P = self._quadratic.get(speed)
        if P is None:
            q = (self.q_along, self.q_cross, self.q_heading)
            P = tracking_cost_to_go(self.k, speed, q, (self.r_thrust, self.r_moment), self.discount_rate_per_s)
            self._quadratic[speed] = P
        return P

    def _terminal(self, water_speed_mps: float) -> _Terminal:
        if self.config.terminal == "quadratic":
            P = self.quadratic_terminal(water_speed_mps)
            n_trim = straight_run_rpm(water_speed_mps, self.k)
            return _Terminal((-1, -1), 0.0, water_speed_mps, n_trim, P, False)
        sv = self.tables.straight_values
        blend: SpeedBlend = sv.blend(water_speed_mps)
        P = sv.near_field_at(blend)
        n_trim = straight_run_rpm(blend.speed_mps, self.k)
        return _Terminal((blend.lower, blend.upper), blend.upper_weight, blend.speed_mps, n_trim, P, blend.clamped)

    def _interpolant(self, index: int) -> Any:
        """V of one tabulated speed as a CasADi linear interpolant on (e, s, chi).

        The periodic heading axis is closed by repeating its first node at +pi.
        CasADi's is multilinear on each cell where the tables' is the Kuhn
        simplex interpolant: both are exact at the nodes and linear along the
        axes, and differ inside a cell by less than the cell's curvature.
        """
        f = self._interpolants.get(index)
        if f is None:
            sv = self.tables.straight_values
            values = np.asarray(sv.values[index], dtype=np.float64)
            axes = [a.nodes() for a in sv.grid.axes]
            if sv.grid.axes[-1].periodic:
                axes[-1] = np.append(axes[-1], axes[-1][0] + sv.grid.axes[-1].period)
                values = np.concatenate([values, values[..., :1]], axis=-1)
            f = ca.interpolant(f"V{index}", "linear", [a.tolist() for a in axes], values.ravel(order="F").tolist())
            self._interpolants[index] = f
        return f

    def _value_terminal(self, z: Any, key: tuple[int, int], blend_weight: Any, P: Any) -> Any:
        """The lookup controllers' leg terminal (:func:`autonomy.control.cost.leg_terminal_cost`) in symbols.

        V(z) = V_lo(z_c) + w (V_hi(z_c) - V_lo(z_c)) + sum_i q_i T_pen excess_i^2, with
        z_c the pose error clamped to the grid (the tables clamp, CasADi's
        interpolant would extrapolate) and the out-of-grid penalty the value
        iteration used; then L_T = b z' P z + (1 - b) V with
        b = clip((4 L - z_p' P_pp z_p) / (3 L), 0, 1), L the near-field level.

        V is piecewise linear, so L_T has kinks (on the cell faces, and where
        b saturates) and IPOPT sees a nonsmooth NLP; the near-field blend is
        kept all the same: inside it (the neighbourhood of the line where the
        controller spends its time) L_T is the smooth quadratic, where V alone
        is a cone about its minimum.  Measured from 10 m off (small tables,
        90 s): with the blend 27 iterations a solve and 33 ms p50; without,
        93 iterations (most solves stop at 100) and 347 ms, with an exact
        Hessian a 0.7 m weave besides.

        The near field's z takes n and delta from the end state, where the
        lookup controllers take the last segment's command (their tables
        keep no end actuator state); after a segment under one command they
        differ by e^(-Delta / 0.5 s) of the propeller's step.
        """
        sv = self.tables.straight_values
        pose = z[0:3]
        clamped = []
        penalty = 0
        for i, axis in enumerate(sv.grid.axes):
            if axis.periodic:
                clamped.append(pose[i])
                continue
            clamped.append(ca.fmin(ca.fmax(pose[i], axis.start), axis.stop))
            excess = ca.fmax(axis.start - pose[i], 0) + ca.fmax(pose[i] - axis.stop, 0)
            penalty += float(sv.weights[i]) * sv.penalty_horizon_s * excess**2
        zc = ca.vertcat(*clamped)
        lower, upper = key
        v = self._interpolant(lower)(zc)
        if upper != lower:
            v += blend_weight * (self._interpolant(upper)(zc) - v)
        v += penalty
        if NEAR_FIELD_LEVEL <= 0.0:
            return v
        quad = ca.dot(z, ca.mtimes(P, z))
        level = ca.dot(pose, ca.mtimes(P[0:3, 0:3], pose))
        b = ca.fmin(ca.fmax((4.0 * NEAR_FIELD_LEVEL - level) / (3.0 * NEAR_FIELD_LEVEL), 0.0), 1.0)
        return b * quad + (1.0 - b) * v

    # ------------------------------------------------------------------ problem

    def _segment(self, n_obstacles: int) -> Any:
        """One segment as a CasADi Function: (x_a, w, t_a, p) -> (x_b, int_seg l dt, clearances).

        M RK4 steps of dt under the constant control w from x_a at time t_a
        (s after the solve); the running cost by the trapezoid rule on the
        steps; the clearances |p - c_o|^2 - (R_o + d_s)^2 (m^2) after every
        step, step-major.  Built once in SX and called N times, so the
        Python loop that writes the expression runs M steps, not N M.
        """
        k, M, dt = self.k, self.steps_per_segment, self.dt_s
        x_a = ca.SX.sym("x_a", 8)
        w = ca.SX.sym("w", 2)
        t_a = ca.SX.sym("t_a")
        p = ca.SX.sym("p", _P_FIXED + _P_PER_OBSTACLE * n_obstacles)
        current = p[_P_CURRENT]
        x = x_a
        l_prev = self._stage(x, t_a, p)
        cost = 0
        clearances = []
        for j in range(M):
            x = _rk4(x, w, dt, k, current)
            l_next = self._stage(x, t_a + (j + 1) * dt, p)
            cost += 0.5 * dt * (l_prev + l_next)
            l_prev = l_next
            for o in range(n_obstacles):
                c = p[_P_FIXED + _P_PER_OBSTACLE * o : _P_FIXED + _P_PER_OBSTACLE * (o + 1)]
                clearances.append((x[0] - c[0]) ** 2 + (x[1] - c[1]) ** 2 - c[2] ** 2)
        return ca.Function("segment", [x_a, w, t_a, p], [x, cost, ca.vertcat(*clearances)])

    def _leg_errors(self, x: Any, t_s: Any, p: Any) -> tuple[Any, Any, Any]:
        """(e, s, chi - chi_c) of the state x at t_s after the solve, on the leg in p."""
        start, heading = p[_P_START], p[_P_HEADING]
        ch, sh = ca.cos(heading), ca.sin(heading)
        dx, dy = x[0] - start[0], x[1] - start[1]
        e = -dx * sh + dy * ch
        s = dx * ch + dy * sh - (p[_P_ALONG0] + p[_P_SPEED] * t_s)
        return e, s, _wrap(x[2] - heading - p[_P_CRAB])

    def _stage(self, x: Any, t_s: Any, p: Any) -> Any:
        """l(x, t): Q on the leg errors, R on the thrust off trim and on the rudder's yaw moment."""
        k = self.k
        e, s, chi = self._leg_errors(x, t_s, p)
        ratio = x[6] / k.rpm_ref
        tau_u = k.thrust_ref_n * ratio * ca.fabs(ratio) - p[_P_TRIM_THRUST]
        tau_r = k.N_uu_delta * x[3] * ca.fabs(x[3]) * x[7]
        return (
            self.q_cross * e**2
            + self.q_along * s**2
            + self.q_heading * chi**2
            + self.r_thrust * tau_u**2
            + self.r_moment * tau_r**2
        )

    def _build(self, key: tuple[int, int], n_obstacles: int) -> _Solver:
        k, N = self.k, self.segments
        # SX throughout: calling the SX segment Function on SX inlines it, so IPOPT gets one
        # flat expression graph (and, for the quadratic terminal, an exact Hessian of it).
        # Measured on nmpc_long (2 shared cores): SX 3 s to build, 85 ms p50 a solve; MX calls
        # 0.8 s and 117 ms; MX with expand=True the same as SX.
        X = ca.SX.sym("X", 8, N + 1)
        W = ca.SX.sym("W", 2, N)
        p = ca.SX.sym("p", _P_FIXED + _P_PER_OBSTACLE * n_obstacles)
        segment = self._segment(n_obstacles)
        J = 0
        g = [X[:, 0] - p[_P_X0]]
        lbg, ubg = [0.0] * 8, [0.0] * 8
        for i in range(N):
            x_b, cost, clearances = segment(X[:, i], W[:, i], i * self.segment_s, p)
            J += cost
            if n_obstacles:
                g.append(clearances)
                lbg += [0.0] * clearances.numel()
                ubg += [math.inf] * clearances.numel()
            g.append(X[:, i + 1] - x_b)
            lbg += [0.0] * 8
            ubg += [0.0] * 8
        J += self.terminal_discount * self._terminal_cost(key, n_obstacles)(X[:, N], p)

        nlp = {"x": ca.vertcat(ca.vec(X), ca.vec(W)), "f": J, "g": ca.vertcat(*g), "p": p}
        opts: dict[str, Any] = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": self.config.max_iterations,
            "ipopt.tol": 1e-4,
            "ipopt.acceptable_tol": 1e-3,
            # IPOPT's line search tries steps that overflow the RK4 chain and backs off from
            # them; CasADi would print a warning for every such trial (hundreds per run)
            "show_eval_warnings": False,
        }
        if self.config.terminal == "value":
            # V is piecewise linear: its exact Hessian is zero inside the cells and undefined on
            # their faces, so Newton steps jump from cell to cell; L-BFGS builds its curvature
            # from gradient differences across the kinks, a smoothed V.  From 10 m off and 20 m
            # behind: exact, 36 of 45 solves stop at 100 iterations and the vehicle weaves
            # (1.1 m RMS, the along-track error halved in 60 s); L-BFGS, 17 of 45, 0.01 m and
            # closed in 60 s.  The quadratic terminal is smooth: exact, 6 iterations a solve
            # on nmpc_long where L-BFGS takes 70 (780 ms p50).
            opts["ipopt.hessian_approximation"] = "limited-memory"
        tag = "quadratic" if key[0] < 0 else f"value_{key[0]}_{key[1]}"
        solver = ca.nlpsol(f"{self.name.value}_{tag}_{n_obstacles}", "ipopt", nlp, opts)
        x_lo = [-_STATE_BOX, -_STATE_BOX, -_STATE_BOX, -1.0, -_V_MAX_MPS, -_R_MAX_RADPS, k.rpm_min, -k.rudder_max_rad]
        x_hi = [_STATE_BOX, _STATE_BOX, _STATE_BOX, _U_MAX_MPS, _V_MAX_MPS, _R_MAX_RADPS, k.rpm_max, k.rudder_max_rad]
        w_lo = [k.rpm_min, -k.rudder_max_rad]
        w_hi = [k.rpm_max, k.rudder_max_rad]
        return _Solver(
            solver,
            np.array(lbg),
            np.array(ubg),
            np.array(x_lo * (N + 1) + w_lo * N),
            np.array(x_hi * (N + 1) + w_hi * N),
        )

    def _terminal_cost(self, key: tuple[int, int], n_obstacles: int) -> Any:
        """L_T(x_T, p) as a CasADi Function of the end state and the parameters."""
        xe = ca.SX.sym("x_T", 8)
        p = ca.SX.sym("p", _P_FIXED + _P_PER_OBSTACLE * n_obstacles)
        e, s, chi = self._leg_errors(xe, self.horizon_s, p)
        z = ca.vertcat(e, s, chi, xe[3] - p[_P_TERM_SPEED], xe[4], xe[5], xe[6] - p[_P_TERM_RPM], xe[7])
        P = ca.reshape(p[_P_MATRIX], 8, 8)
        if self.config.terminal == "quadratic":
            terminal = ca.dot(z, ca.mtimes(P, z))
        else:
            terminal = self._value_terminal(z, key, p[_P_BLEND], P)
        return ca.Function("terminal", [xe, p], [terminal])

    def _solver(self, key: tuple[int, int], n_obstacles: int) -> _Solver:
        s = self._solvers.get((key, n_obstacles))
        if s is None:
            s = self._build(key, n_obstacles)
            self._solvers[(key, n_obstacles)] = s
        return s

    # ------------------------------------------------------------------ step

    def step(self, est: Estimate, reference: Reference, context: ContextSource = NO_CONTEXT) -> ControlDecision:
        """Solve every Delta (FIRST, then PERIOD), hold the first control in between (HELD).

        A non-finite estimate, a non-finite leg or a loiter reference (the
        NMPC tracks legs only) holds the previous command with status
        BAD_INPUT, as does a water speed with no quadratic cost-to-go (U_w
        near 0: the rudder has no authority).  A plan that, flown through the
        model, comes inside d_s of an obstacle is applied with status
        INFEASIBLE; a solve with no usable result (a CasADi error, a
        non-finite solution) holds the previous command, INFEASIBLE.  Never
        raises.
        """
        t_start = self.timer()
        plan = self._plan
        if not (est.is_finite() and isinstance(reference, LegReference) and _finite_leg(reference)):
            rpm, rudder = (plan.rpm, plan.rudder_rad) if plan is not None else (0.0, 0.0)
            return ControlDecision(
                est.t_s,
                rpm,
                rudder,
                ControlStatus.BAD_INPUT,
                False,
                DecisionReason.HELD,
                compute_ms=(self.timer() - t_start) * 1e3,
            )
        if plan is not None and 0.0 <= est.t_s - plan.t0_s < self.segment_s - 1e-9:
            reason = DecisionReason.HELD
        else:  # a clock that stepped back re-plans too
            reason = DecisionReason.FIRST if plan is None else DecisionReason.PERIOD
            plan = self._solve(est, reference, resolve_context(context).obstacles)
            self._plan = plan
        return ControlDecision(
            t_s=est.t_s,
            rpm=plan.rpm,
            rudder_rad=plan.rudder_rad,
            status=plan.status,
            relooked=reason is not DecisionReason.HELD,
            reason=reason,
            cost=plan.cost,
            cost_min=plan.cost,
            n_feasible=int(plan.status is ControlStatus.OK),
            compute_ms=(self.timer() - t_start) * 1e3,
            speed_mps=plan.speed_mps,
            speed_clamped=plan.speed_clamped,
        )

    def _solve(self, est: Estimate, leg: LegReference, obstacles: Sequence[CircleObstacle]) -> _Plan:
        k, N = self.k, self.segments
        situation = leg_situation(leg.speed_mps, leg.heading_rad, est.current_ne_mps)
        water_speed = situation.water_speed_mps
        previous = self._plan
        hold = (previous.rpm, previous.rudder_rad) if previous is not None else (0.0, 0.0)
        try:
            terminal = self._terminal(water_speed)
        except (ValueError, np.linalg.LinAlgError):  # no cost-to-go at this speed: hold, as a bad input
            return _Plan(est.t_s, *hold, ControlStatus.BAD_INPUT, math.nan, water_speed, False)
        self.speed_clamps += terminal.clamped
        near = self._reachable(est, obstacles)
        solver = self._solver(terminal.key, len(near))
        # The propeller rate is not estimated: after a segment under one command (four of its
        # 0.5 s time constants) it is the command; before the first, the straight run at u.
        rpm0 = previous.rpm if previous is not None else straight_run_rpm(est.u_mps, k)
        x0 = np.array([est.x_m, est.y_m, est.psi_rad, est.u_mps, est.v_mps, est.r_radps, rpm0, est.rudder_rad])
        p = np.empty(_P_FIXED + _P_PER_OBSTACLE * len(near))
        p[_P_X0] = x0
        p[_P_START] = leg.start_ne_m
        p[_P_HEADING] = leg.heading_rad
        p[_P_ALONG0] = leg.along_at(est.t_s)
        p[_P_SPEED] = leg.speed_mps
        p[_P_CURRENT] = est.current_ne_mps
        p[_P_CRAB] = situation.crab_rad
        p[_P_TRIM_THRUST] = trim_thrust_n(water_speed, k)
        p[_P_TERM_SPEED] = terminal.speed_mps
        p[_P_TERM_RPM] = terminal.trim_rpm
        p[_P_BLEND] = terminal.blend_weight
        p[_P_MATRIX] = terminal.matrix.ravel(order="F")
        for o, obstacle in enumerate(near):
            at = _P_FIXED + _P_PER_OBSTACLE * o
            p[at : at + 2] = obstacle.center_ne_m
            p[at + 2] = obstacle.radius_m + obstacle.safety_m
        if self._warm is None:
            xg = np.tile(x0, (N + 1, 1)).T
            wg = np.tile([straight_run_rpm(water_speed, k), 0.0], (N, 1)).T
        else:  # the previous solution shifted by one segment, its last node and control repeated
            xw, ww = self._warm
            xg = np.column_stack([x0, xw[:, 2:], xw[:, -1:]])
            wg = np.column_stack([ww[:, 1:], ww[:, -1:]])
        guess = np.concatenate([xg.ravel(order="F"), wg.ravel(order="F")])
        try:
            sol = solver.nlp(x0=guess, lbx=solver.lbx, ubx=solver.ubx, lbg=solver.lbg, ubg=solver.ubg, p=p)
        except RuntimeError:  # casadi's evaluation errors: hold the previous command, least-bad
            self._warm = None
            return _Plan(est.t_s, *hold, ControlStatus.INFEASIBLE, math.nan, water_speed, terminal.clamped)
        z = np.asarray(sol["x"], dtype=np.float64).ravel()
        cost = float(sol["f"])
        if not (np.isfinite(z).all() and math.isfinite(cost)):
            self._warm = None
            return _Plan(est.t_s, *hold, ControlStatus.INFEASIBLE, math.nan, water_speed, terminal.clamped)
        xs = z[: 8 * (N + 1)].reshape(N + 1, 8).T
        ws = np.clip(
            z[8 * (N + 1) :].reshape(N, 2).T, [[k.rpm_min], [-k.rudder_max_rad]], [[k.rpm_max], [k.rudder_max_rad]]
        )
        self._warm = (xs, ws)
        # IPOPT stopping at max_iter still gives a usable plan: judge the plan, not the return
        # code, by flying its controls through the model (the shooting defects of an
        # unconverged iterate would hide a collision).
        status = ControlStatus.OK
        if near and self._plan_margin_m(x0, ws, est.current_ne_mps, near) < -CLEARANCE_TOL_M:
            status = ControlStatus.INFEASIBLE
        return _Plan(est.t_s, float(ws[0, 0]), float(ws[1, 0]), status, cost, water_speed, terminal.clamped)

    def _reachable(self, est: Estimate, obstacles: Sequence[CircleObstacle]) -> tuple[CircleObstacle, ...]:
        """The obstacles some admissible plan can reach within the horizon; the others are no constraint.

        Reach: T (|(u_max, v_max)| + |c|), the state box's fastest ground speed.
        """
        c_n, c_e = est.current_ne_mps
        reach_m = self.horizon_s * (math.hypot(_U_MAX_MPS, _V_MAX_MPS) + math.hypot(c_n, c_e))
        return tuple(
            o
            for o in obstacles
            if math.hypot(o.center_ne_m[0] - est.x_m, o.center_ne_m[1] - est.y_m) - o.radius_m - o.safety_m < reach_m
        )

    def _plan_margin_m(
        self,
        x0: NDArray[np.float64],
        controls: NDArray[np.float64],
        current_ne_mps: tuple[float, float],
        obstacles: Sequence[CircleObstacle],
    ) -> float:
        """min over the RK4 steps and obstacles of |p - c_o| - R_o - d_s (m) of the plan flown from x0."""
        current = CurrentField(*current_ne_mps)
        centers = np.array([o.center_ne_m for o in obstacles])
        inflated = np.array([o.radius_m + o.safety_m for o in obstacles])
        x = x0
        margin = math.inf
        for i in range(controls.shape[1]):
            traj = integrate(x, controls[:, i], self.steps_per_segment, self.dt_s, self.k, current, sample_every=1)
            pos = traj.samples[:, 0:2]  # (M, 2)
            dist = np.hypot(pos[:, None, 0] - centers[None, :, 0], pos[:, None, 1] - centers[None, :, 1])
            margin = min(margin, float((dist - inflated[None, :]).min()))
            x = traj.final
        return margin


def _finite_leg(leg: LegReference) -> bool:
    return all(math.isfinite(v) for v in (*leg.start_ne_m, *leg.end_ne_m, leg.along_m, leg.t_s, leg.speed_mps))
