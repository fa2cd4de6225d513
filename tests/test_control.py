"""The lookup controllers and LOS+PID: the behaviours the controller issues specify."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from autonomy.bench.tables import SMALL_SPEC_FILE
from autonomy.control import (
    AsMpc,
    ControlContext,
    ControllerName,
    ControlStatus,
    DecisionReason,
    LegReference,
    LoiterReference,
    MpcConfig,
    RasMpc,
    evaluate_candidates,
    load_controller_settings,
    make_controller,
)
from autonomy.control.baselines import LosPid, LosPidConfig
from autonomy.control.cost import (
    circles_ne_m,
    cohesion_penalty,
    command_change_penalty,
    control_cost,
    leg_errors,
    leg_situation,
    leg_terminal_cost,
    obstacle_clearance_m,
    obstacle_penalty,
    running_state_cost,
    separation_penalty,
)
from autonomy.control.mpc import relaxed_window
from autonomy.lookup.attainable import bin_initial_state, build_bin
from autonomy.lookup.frames import leg_frame
from autonomy.lookup.interpolate import kuhn_interpolate
from autonomy.lookup.tables import LookupTables, ensure_tables
from autonomy.lookup.transform import place_cloud
from autonomy.lookup.value import out_of_grid_penalty, trapezoid_weights
from autonomy.records import CircleObstacle, Estimate, NeighbourPrediction
from bridge.angles import wrap_pi
from bridge.errors import ConfigError
from vehicle_model import CurrentField, ModelCoefficients, integrate, straight_run_rpm, trim_thrust_n
from vehicle_model.state import PSI, RUDDER, R, U, V, X, Y

STILL = CurrentField()
LEG = LegReference((0.0, 0.0), (500.0, 0.0), along_m=10.0, t_s=0.0, speed_mps=1.5)


@pytest.fixture(scope="module")
def tables(tmp_path_factory: pytest.TempPathFactory) -> LookupTables:
    return ensure_tables(SMALL_SPEC_FILE, tmp_path_factory.mktemp("ctl") / "t", jobs=1, progress=False)


def _est(
    t: float = 0.0,
    x: float = 8.0,
    y: float = 3.0,
    psi: float = 0.1,
    u: float = 1.5,
    current: tuple[float, float] = (0.0, 0.0),
    std: float = 0.0,
) -> Estimate:
    return Estimate(t, x, y, psi, u, 0.0, 0.0, 0.0, current, std)


def _straight_leg(t_s: float, speed_mps: float) -> LegReference:
    """Due north, the reference point at ``speed_mps`` from the origin at t = 0."""
    return LegReference((0.0, 0.0), (3000.0, 0.0), along_m=speed_mps * t_s, t_s=t_s, speed_mps=speed_mps)


def _fly(
    ctl: object,
    k: ModelCoefficients,
    seconds: float,
    start_y: float = 10.0,
    current: CurrentField = STILL,
    speed_mps: float = 1.5,
) -> tuple[np.ndarray, np.ndarray]:
    """(cross-track, along-track error) every 0.1 s: the plant at 0.05 s, the controller at 10 Hz."""
    x = np.zeros(8)
    x[Y], x[U], x[6] = start_y, speed_mps, 1457.0
    ys, ss = [], []
    for i in range(int(seconds / 0.1)):
        t = i * 0.1
        est = Estimate(t, x[X], x[Y], x[PSI], x[U], x[V], x[R], x[RUDDER], (current.north_mps, current.east_mps))
        d = ctl.step(est, _straight_leg(t, speed_mps))  # type: ignore[attr-defined]
        x = integrate(x, [d.rpm, d.rudder_rad], 2, 0.05, k, current, t0_s=t).final
        ys.append(x[Y])
        ss.append(x[X] - speed_mps * (t + 0.1))
    return np.array(ys), np.array(ss)


# ------------------------------------------------------------------ the cost, term by term, against scalar code


def _placed(tables: LookupTables, est: Estimate, current: tuple[float, float]) -> np.ndarray:
    """World poses (S, 3, K) of every candidate: placement as the paper writes it, no fusion."""
    cloud = tables.body_cloud(est.u_mps, est.v_mps, est.r_radps, est.rudder_rad)
    return place_cloud(cloud.pose, est.x_m, est.y_m, est.psi_rad, tables.sample_times_s, current)


def test_leg_errors_are_the_placed_candidates_seen_from_the_leg(tables: LookupTables) -> None:
    est = _est(x=30.0, y=-4.0, psi=0.4)
    current = (0.1, 0.25)
    leg = LegReference((5.0, 2.0), (300.0, 60.0), along_m=22.0, t_s=0.0, speed_mps=1.3)
    situation = leg_situation(leg.speed_mps, leg.heading_rad, current)
    cloud = tables.body_cloud(est.u_mps, est.v_mps, est.r_radps, est.rudder_rad)
    times = tables.sample_times_s
    e0, a0, _ = leg_frame(est.x_m, est.y_m, est.psi_rad, leg.start_ne_m, leg.heading_rad, 0.0)[0]
    phi = float(wrap_pi(est.psi_rad - leg.heading_rad))
    z = leg_errors(cloud.pose, e0, a0, phi, situation, times, leg.along_at(times))
    world = _placed(tables, est, current)
    for i, kk in itertools.product(range(len(times)), (0, 17, 80)):
        expect = leg_frame(world[i, 0, kk], world[i, 1, kk], world[i, 2, kk], leg.start_ne_m, leg.heading_rad, 0.0)[0]
        expect[1] -= leg.along_at(times[i])
        expect[2] = wrap_pi(expect[2] - situation.crab_rad)
        np.testing.assert_allclose(z[i, :, kk], expect, atol=1e-9)


def test_running_cost_is_the_trapezoid_of_the_stage_cost(tables: LookupTables) -> None:
    rng = np.random.default_rng(3)
    S, K = len(tables.sample_times_s), 7
    z = rng.normal(size=(S, 3, K))
    start = rng.normal(size=3)
    w = np.array([1.0, 0.5, 20.0])
    got = running_state_cost(start, z, w, trapezoid_weights(tables.sample_times_s))
    t = [0.0, *tables.sample_times_s]
    for kk in range(K):
        stage = [float(w @ start**2)] + [float(w @ z[i, :, kk] ** 2) for i in range(S)]
        expect = sum(0.5 * (stage[i] + stage[i + 1]) * (t[i + 1] - t[i]) for i in range(S))
        assert got[kk] == pytest.approx(expect, rel=1e-12)


def test_terminal_cost_blends_the_near_field_quadratic_into_v(tables: LookupTables) -> None:
    sv = tables.straight_values
    blend = sv.blend(1.25)  # between the 1.0 and 1.5 m/s tables
    assert (blend.lower, blend.upper) == (0, 1) and blend.upper_weight == pytest.approx(0.5)
    z_end = np.array([[0.05, 0.4, 6.0, 40.0], [0.1, -0.3, 2.0, -10.0], [0.01, 0.02, 0.3, 2.0]])
    velocity = np.array([[1.25, 1.3, 1.1, 1.4], [0.0, 0.01, -0.02, 0.05], [0.0, 0.01, 0.05, 0.2]])
    command = np.array([[1220.0, 0.0], [1300.0, 0.01], [1000.0, -0.2], [1500.0, 0.2]])
    level, trim_rpm = 0.3, 1200.0
    got = leg_terminal_cost(z_end, velocity, command, sv, blend, trim_rpm, level)
    P = 0.5 * (sv.near_field[0] + sv.near_field[1])
    for kk in range(4):
        Z = np.array(
            [*z_end[:, kk], velocity[0, kk] - 1.25, *velocity[1:, kk], command[kk, 0] - trim_rpm, command[kk, 1]]
        )
        quad = Z @ P @ Z
        pose_level = z_end[:, kk] @ P[:3, :3] @ z_end[:, kk]
        w = min(max((4 * level - pose_level) / (3 * level), 0.0), 1.0)
        q = z_end[:, kk][None]
        v = [
            float(
                kuhn_interpolate(sv.values[i], sv.grid, q)[0]
                + out_of_grid_penalty(sv.grid, q, sv.weights, sv.penalty_horizon_s)[0]
            )
            for i in (0, 1)
        ]
        expect = w * quad + (1 - w) * 0.5 * (v[0] + v[1])
        assert got[kk] == pytest.approx(expect, rel=1e-9), kk
    assert (got[0] - 0) > 0.0 and got[3] > got[0]  # far from the reference V dominates and grows


def test_control_cost_rebased_to_another_trim_equals_building_with_it(k: ModelCoefficients) -> None:
    controls = np.array([[700.0, 0.0], [1500.0, 0.2], [2300.0, -0.1]])
    x0 = bin_initial_state(1.5, 0.0, 0.0, 0.0, k, 0.36)
    nominal = build_bin(x0, controls, 2, 40, 2, 0.05, k, trim_thrust_n(1.5, k), (0.5, 0.2))
    other = build_bin(x0, controls, 2, 40, 2, 0.05, k, trim_thrust_n(1.1, k), (0.5, 0.2))
    shift = trim_thrust_n(1.5, k) - trim_thrust_n(1.1, k)
    rebased = control_cost(nominal.control_cost, nominal.thrust_integral, shift, 0.5, 4.0)
    np.testing.assert_allclose(rebased, other.control_cost, rtol=1e-10)


def test_change_penalty_prices_both_rudder_steps() -> None:
    first, last = np.array([0.0, 0.1, -0.2]), np.array([0.0, -0.1, -0.2])
    got = command_change_penalty(first, last, 0.1, 0.4, 3.0)
    expect = [3.0 * (((f - 0.1) / 0.4) ** 2 + ((s - f) / 0.4) ** 2) for f, s in zip(first, last, strict=True)]
    np.testing.assert_allclose(got, expect)


def test_obstacle_and_separation_penalties_against_their_formulas() -> None:
    clearance = np.array([[1.0, 5.0, 30.0], [2.0, 40.0, 3.0]])
    safety = np.array([4.0, 2.0])
    got = obstacle_penalty(clearance, safety, 10.0, 500.0)
    for kk in range(3):
        expect = sum(500.0 * max(0.0, 1.0 - (clearance[i, kk] - safety[i]) / 10.0) ** 2 for i in range(2))
        assert got[kk] == pytest.approx(expect)
    sep = np.array([2.0, 5.0, 9.0])
    np.testing.assert_allclose(
        separation_penalty(sep, 3.0, 8.0, 200.0), [200.0 * max(0.0, (8.0 - s) / 5.0) ** 2 for s in sep]
    )


def test_cohesion_penalty_against_its_formula() -> None:
    ends = np.array([[10.0, 12.0], [0.0, 3.0]])  # (2, K): two candidates
    nb = np.array([[10.0, 12.0], [0.0, -12.0]])
    offsets = np.array([[0.0, -12.0], [0.0, 12.0]])
    got = cohesion_penalty(ends, nb, offsets, 0.2)
    for kk in range(2):
        p = ends[:, kk]
        expect = 0.2 * sum(float(np.sum((p - nb[j] - offsets[j]) ** 2)) for j in range(2))
        assert got[kk] == pytest.approx(expect)


def test_a_path_that_cuts_a_disc_between_two_samples_has_negative_clearance() -> None:
    path = np.array([[[0.0]], [[0.0]]]).reshape(1, 2, 1)
    path = np.concatenate([path, np.array([[[-3.0], [5.0]]]), np.array([[[3.0], [10.0]]])])  # (3, 2, 1)
    # both samples are 3 m from the circle's centre line; the segment between them crosses it
    clearance = obstacle_clearance_m(path, np.array([[0.0, 7.5]]), np.array([1.0]))
    assert clearance[0, 0] < 0.0


def test_no_obstacles_give_empty_circle_arrays_that_clear_nothing() -> None:
    centers, radii = circles_ne_m(())
    assert centers.shape == (0, 2) and radii.shape == (0,)
    assert obstacle_clearance_m(np.zeros((2, 2, 3)), centers, radii).shape == (0, 3)


def test_circle_arrays_keep_the_obstacles_order() -> None:
    centers, radii = circles_ne_m((CircleObstacle((1.0, 2.0), 3.0, 4.0), CircleObstacle((5.0, 6.0), 7.0, 4.0)))
    assert centers.tolist() == [[1.0, 2.0], [5.0, 6.0]] and radii.tolist() == [3.0, 7.0]


def test_j_is_the_sum_of_its_terms(tables: LookupTables) -> None:
    est = _est()
    nb = (NeighbourPrediction(2, 0.0, np.array([[1.5 * t + 10.0, 12.0] for t in tables.sample_times_s]), (0.0, -12.0)),)
    context = ControlContext((CircleObstacle((25.0, 8.0), 3.0, 2.0),), nb)
    costs = evaluate_candidates(tables, est, LEG, MpcConfig(change_weight=2.0), (0.0, 0.2), context, 0.05)
    t = costs.terms
    for term in (t.running, t.terminal, t.control, t.change, t.obstacle, t.separation, t.cohesion):
        assert term.any()  # every term of this situation applies
    np.testing.assert_allclose(costs.J, t.total(), rtol=1e-12)


def _brute_force_cost(tables: LookupTables, est: Estimate, leg: LegReference, index: int) -> float:
    """J of one candidate, computed on its own with scalar code: the specification of the vectorised J."""
    spec = tables.spec
    q_along, q_cross, q_heading = spec.cost.q
    cloud = tables.body_cloud(est.u_mps, est.v_mps, est.r_radps, est.rudder_rad)
    world = _placed(tables, est, (0.0, 0.0))
    times = [0.0, *tables.sample_times_s.tolist()]
    points = [(est.x_m, est.y_m, est.psi_rad)] + [tuple(world[i, :, index]) for i in range(len(times) - 1)]
    stage = []
    for t, (x, y, psi) in zip(times, points, strict=True):
        e, s, chi = leg_frame(x, y, psi, leg.start_ne_m, leg.heading_rad, leg.along_at(est.t_s + t))[0]
        stage.append(q_cross * e * e + q_along * s * s + q_heading * chi * chi)
    running = sum(0.5 * (stage[i] + stage[i + 1]) * (times[i + 1] - times[i]) for i in range(len(times) - 1))
    x, y, psi = points[-1]
    z_end = leg_frame(x, y, psi, leg.start_ne_m, leg.heading_rad, leg.along_at(est.t_s + times[-1]))[0]
    sv = tables.straight_values
    blend = sv.blend(leg.speed_mps)
    terminal = leg_terminal_cost(
        z_end[:, None],
        cloud.velocity[:, index : index + 1],
        cloud.last_command[index : index + 1],
        sv,
        blend,
        straight_run_rpm(blend.speed_mps, tables.coefficients),
        MpcConfig().near_field_level,
    )[0]
    discount = spec.value.straight.discount**spec.horizon.segments
    return float(running + cloud.control_cost[index] + discount * terminal)


def test_as_mpc_argmin_equals_a_brute_force_evaluation_of_every_candidate(tables: LookupTables) -> None:
    est = _est()
    brute = [_brute_force_cost(tables, est, LEG, i) for i in range(tables.n_candidates)]
    costs = evaluate_candidates(tables, est, LEG, MpcConfig(), (0.0, 0.0))
    np.testing.assert_allclose(costs.J, brute, rtol=1e-9)
    d = AsMpc(tables).step(est, LEG)
    assert d.chosen_index == int(np.argmin(brute))
    assert (d.rpm, d.rudder_rad) == tuple(costs.cloud.first_command[int(np.argmin(brute))])


# ------------------------------------------------------------------ RAS-MPC


def test_relaxed_choice_stays_within_rho_of_the_minimum(tables: LookupTables, k: ModelCoefficients) -> None:
    rho = 0.2
    ctl = RasMpc(tables, MpcConfig(relax_rho=rho, replan_period_s=0.5))
    x = np.zeros(8)
    x[Y], x[PSI], x[U], x[6] = 6.0, 0.3, 1.5, 1457.0
    relooks = 0
    for i in range(200):  # 20 s at 10 Hz
        t = i * 0.1
        d = ctl.step(Estimate(t, x[X], x[Y], x[PSI], x[U], x[V], x[R], x[RUDDER]), LEG)
        if d.relooked:
            relooks += 1
            assert d.cost <= d.cost_min + rho * abs(d.cost_min) + 1e-9
        x = integrate(x, [d.rpm, d.rudder_rad], 2, 0.05, k, t0_s=t).final
    assert relooks >= 40


def test_relaxed_window_is_rho_of_the_minimum_near_the_reference() -> None:
    J = np.array([50.0, 50.2, 400.0, 900.0, 2000.0])
    assert relaxed_window(J, 0.01, 0.0) == pytest.approx(0.5)


def test_relaxed_window_shrinks_to_rho_of_the_spread_far_from_the_reference() -> None:
    # 30 m behind its slot the cost-to-go swamps what 4 s of thrust changes: rho |J*| would take in
    # the slowest command (75 worse) and the nearest-previous rule would hold it.
    J = np.array([10_417.0, 10_440.0, 10_492.0, 10_900.0, 11_600.0])
    assert relaxed_window(J, 0.01, 0.0) == pytest.approx(0.01 * (10_492.0 - 10_417.0))


def test_relaxed_window_never_falls_below_its_floor() -> None:
    assert relaxed_window(np.array([3.0, 3.0, 3.0]), 0.01, 0.2) == 0.2


def test_relaxed_choice_prefers_the_previous_command_among_near_equals(tables: LookupTables) -> None:
    ctl = RasMpc(tables, MpcConfig(relax_rho=0.5))
    first = ctl.step(_est(), LEG)
    second = ctl.step(_est(t=2.0), LEG)  # a new lookup from the same state, with a wide acceptance
    assert (second.rpm, second.rudder_rad) == (first.rpm, first.rudder_rad)


def test_tube_exit_triggers_an_immediate_relookup(tables: LookupTables) -> None:
    ctl = RasMpc(tables, MpcConfig(replan_period_s=None))
    ctl.step(_est(t=0.0), LEG)
    held = ctl.step(_est(t=0.5, x=8.0 + 0.75), LEG)  # about where the plan expects it
    assert not held.relooked and held.reason is DecisionReason.HELD
    pushed = ctl.step(_est(t=1.0, x=8.0 + 1.5, y=3.0 + 6.0), LEG)  # a 6 m gust sideways
    assert pushed.relooked and pushed.reason is DecisionReason.TUBE
    assert pushed.tube_deviation_m > pushed.tube_radius_m


def test_tube_widens_with_the_estimate_uncertainty(tables: LookupTables) -> None:
    ctl = RasMpc(tables, MpcConfig(replan_period_s=None))
    ctl.step(_est(t=0.0), LEG)
    d = ctl.step(_est(t=1.0, x=9.5, y=9.0, std=5.0), LEG)
    assert not d.relooked and d.tube_radius_m > 15.0


def test_as_mpc_holds_its_command_for_delta(tables: LookupTables) -> None:
    ctl = AsMpc(tables)
    assert ctl.step(_est(t=0.0), LEG).relooked
    assert not ctl.step(_est(t=1.9, y=20.0), LEG).relooked  # no tube: even far off, it waits
    assert ctl.step(_est(t=2.0), LEG).reason is DecisionReason.PERIOD


def test_ras_mpc_drifts_the_table_by_the_current_and_as_mpc_does_not(tables: LookupTables) -> None:
    est = _est(current=(0.0, 0.5))
    ras = evaluate_candidates(tables, est, LEG, MpcConfig(), est.current_ne_mps)
    still = evaluate_candidates(tables, est, LEG, MpcConfig(), (0.0, 0.0))
    np.testing.assert_allclose(ras.path_ne_m[-1, 1] - still.path_ne_m[-1, 1], 0.5 * 4.0)
    assert RasMpc(tables)._current(est) == (0.0, 0.5)
    assert AsMpc(tables)._current(est) == (0.0, 0.0)


def test_a_cross_current_sets_the_crab_angle_and_the_water_speed() -> None:
    s = leg_situation(1.5, 0.0, (0.0, 0.3))  # a leg due north, the current to the east
    assert s.crab_rad == pytest.approx(-math.atan2(0.3, 1.5))  # head into it, to port
    assert s.water_speed_mps == pytest.approx(math.hypot(1.5, 0.3))
    assert leg_situation(1.5, 0.0, (0.5, 0.0)).water_speed_mps == pytest.approx(1.0)  # a following current


def test_a_candidate_whose_samples_cross_an_obstacle_is_infeasible_even_if_its_end_is_clear(
    tables: LookupTables,
) -> None:
    est = _est(x=0.0, y=0.0, psi=0.0)
    no_obstacle = evaluate_candidates(tables, est, LEG, MpcConfig(), (0.0, 0.0))
    path = no_obstacle.path_ne_m
    straight = int(np.argmin(np.abs(path[-1, 1]) + np.abs(path[-1, 0] - path[-1, 0].max())))
    mid = path[2, :, straight]  # the straight candidate at t = 2 s
    end = path[-1, :, straight]
    small = (CircleObstacle((float(mid[0]) + 0.7, float(mid[1])), 0.5, 0.3),)
    assert math.hypot(end[0] - small[0].center_ne_m[0], end[1] - small[0].center_ne_m[1]) > 0.8 + 1.0
    costs = evaluate_candidates(tables, est, LEG, MpcConfig(), (0.0, 0.0), ControlContext(small))
    assert not costs.feasible[straight]


def test_controller_never_chooses_an_infeasible_candidate_when_a_feasible_one_exists(
    tables: LookupTables,
) -> None:
    obstacle = ControlContext((CircleObstacle((19.0, 3.5), 3.0, 2.0),))
    d = RasMpc(tables).step(_est(), LEG, obstacle)
    costs = evaluate_candidates(tables, _est(), LEG, MpcConfig(), (0.0, 0.0), obstacle)
    assert d.status is ControlStatus.OK and costs.feasible[d.chosen_index]
    assert d.n_feasible == int(costs.feasible.sum()) < tables.n_candidates


def test_non_finite_estimate_holds_the_previous_command(tables: LookupTables) -> None:
    ctl = RasMpc(tables)
    first = ctl.step(_est(), LEG)
    bad = ctl.step(Estimate(0.1, math.nan, 0.0, 0.0, 1.5, 0.0, 0.0), LEG)
    assert bad.status is ControlStatus.BAD_INPUT
    assert (bad.rpm, bad.rudder_rad) == (first.rpm, first.rudder_rad)


def test_step_reports_what_a_log_needs(tables: LookupTables) -> None:
    d = RasMpc(tables).step(_est(), LEG)
    assert d.relooked and d.reason is DecisionReason.FIRST
    assert 0 <= d.chosen_index < tables.n_candidates
    assert d.n_feasible == tables.n_candidates and math.isfinite(d.cost_min) and d.compute_ms > 0.0
    assert d.speed_mps == pytest.approx(1.5) and not d.speed_clamped


def test_an_injected_timer_gives_reproducible_decisions(tables: LookupTables) -> None:
    def run() -> list[object]:
        ticks = itertools.count()
        ctl = RasMpc(tables, timer=lambda: 0.001 * next(ticks))  # every reading 1 ms later
        return [ctl.step(_est(t=0.5 * i, x=8.0 + 0.75 * i), LEG) for i in range(6)]

    a, b = run(), run()
    assert a == b  # every field, compute time included
    assert all(d.compute_ms == pytest.approx(1.0) for d in a)  # type: ignore[attr-defined]


# ------------------------------------------------------------------ reference speeds


def test_a_reference_speed_outside_the_tables_is_clamped_and_counted(tables: LookupTables) -> None:
    ctl = RasMpc(tables)
    fast = LegReference((0.0, 0.0), (500.0, 0.0), 10.0, 0.0, 3.0)  # the small tables cover 1.0 - 2.0 m/s
    d = ctl.step(_est(), fast)
    assert d.speed_clamped and d.speed_mps == pytest.approx(2.0)
    assert ctl.speed_clamps == 1
    inside = ctl.step(_est(t=0.5), LegReference((0.0, 0.0), (500.0, 0.0), 10.0, 0.5, 1.2))
    assert not inside.speed_clamped and ctl.speed_clamps == 1


@pytest.mark.parametrize("speed_mps", [1.1, 1.8])
def test_ras_mpc_tracks_a_reference_speed_between_the_tabulated_ones(
    speed_mps: float, tables: LookupTables, k: ModelCoefficients
) -> None:
    # from on the line at 1.5 m/s: the along-track error settles once the speed has changed
    ys, ss = _fly(RasMpc(tables), k, 80.0, start_y=0.0, speed_mps=speed_mps)
    tail = slice(-300, None)  # the last 30 s
    assert np.sqrt(np.mean(ss[tail] ** 2)) < 1.0, f"along-track RMS {np.sqrt(np.mean(ss[tail] ** 2)):.2f} m"
    assert np.abs(ys[tail]).max() < 1.0, f"{np.abs(ys[tail]).max():.2f} m off the line"


# ------------------------------------------------------------------ closed loop


@pytest.mark.parametrize(
    "name", [ControllerName.RAS_MPC, ControllerName.AS_MPC, ControllerName.LOS_PID], ids=lambda n: n.value
)
def test_controllers_converge_onto_the_line(name: ControllerName, tables: LookupTables, k: ModelCoefficients) -> None:
    ys, _ = _fly(make_controller(name, tables, k), k, 90.0)
    assert np.abs(ys[-200:]).max() < 1.0, f"still {np.abs(ys[-200:]).max():.2f} m off after 70 s"


@pytest.mark.slow
def test_ras_mpc_holds_the_line_in_a_cross_current_better_than_as_mpc(k: ModelCoefficients) -> None:
    tables = ensure_tables(progress=False)  # the default tables: the small ones are too coarse to hold a line
    current = CurrentField(0.0, 0.3)
    ras, _ = _fly(RasMpc(tables), k, 120.0, current=current)
    as_, _ = _fly(AsMpc(tables), k, 120.0, current=current)
    assert np.sqrt(np.mean(ras[-400:] ** 2)) < 0.5 * np.sqrt(np.mean(as_[-400:] ** 2))


def test_loiter_reference_circles_the_point(tables: LookupTables, k: ModelCoefficients) -> None:
    ctl = RasMpc(tables)
    x = np.zeros(8)
    x[X], x[U], x[6] = 40.0, 1.5, 1457.0
    radii = []
    for i in range(1200):
        t = i * 0.1
        d = ctl.step(Estimate(t, x[X], x[Y], x[PSI], x[U], x[V], x[R], x[RUDDER]), LoiterReference((0.0, 0.0)))
        x = integrate(x, [d.rpm, d.rudder_rad], 2, 0.05, k, t0_s=t).final
        radii.append(math.hypot(x[X], x[Y]))
    r = np.array(radii[-400:])
    assert abs(r.mean() - tables.spec.value.loiter.radius_m) < 3.0 and r.std() < 3.0


def test_a_neighbour_in_the_way_makes_candidates_through_it_infeasible(tables: LookupTables) -> None:
    est = _est(x=0.0, y=0.0, psi=0.0)
    free = evaluate_candidates(tables, est, LEG, MpcConfig(), (0.0, 0.0))
    fastest = int(np.argmax(free.path_ne_m[-1, 0]))
    parked = np.repeat(free.path_ne_m[-1:, :, fastest], len(tables.sample_times_s), axis=0)  # (S, 2)
    nb = ControlContext(neighbours=(NeighbourPrediction(2, 0.0, parked),))  # stopped where the fastest ends
    cfg = MpcConfig(separation_min_m=1.0, separation_soft_m=4.0, separation_growth_mps=0.0)  # a fixed 1 m tube
    costs = evaluate_candidates(tables, est, LEG, cfg, (0.0, 0.0), nb)
    assert not costs.feasible[fastest]
    assert costs.feasible.any()  # the slower candidates stop short of it


def test_cohesion_pulls_towards_the_desired_offset(tables: LookupTables) -> None:
    est = _est(x=0.0, y=0.0, psi=0.0)
    nb_path = np.array([[1.5 * t, 30.0] for t in tables.sample_times_s])  # a neighbour 30 m to starboard
    near = ControlContext(neighbours=(NeighbourPrediction(2, 0.0, nb_path, desired_offset_ne_m=(0.0, -12.0)),))
    far = ControlContext(neighbours=(NeighbourPrediction(2, 0.0, nb_path, desired_offset_ne_m=(0.0, -40.0)),))
    cfg = MpcConfig(cohesion_weight=20.0)
    to_near = evaluate_candidates(tables, est, LEG, cfg, (0.0, 0.0), near)
    to_far = evaluate_candidates(tables, est, LEG, cfg, (0.0, 0.0), far)
    assert to_near.path_ne_m[-1, 1, np.argmin(to_near.J)] > to_far.path_ne_m[-1, 1, np.argmin(to_far.J)]


# ------------------------------------------------------------------ configuration


@pytest.mark.parametrize(
    ("field", "value"),
    [("relax_rho", 1.0), ("obstacle_margin_m", 0.0), ("tube_sigma", -1.0), ("replan_period_s", 0.0)],
)
def test_a_bad_mpc_setting_is_refused_naming_the_field(field: str, value: float) -> None:
    with pytest.raises(ConfigError, match=rf"MpcConfig: invalid settings\n  \[{field}\]"):
        MpcConfig(**{field: value})


def test_separation_limits_out_of_order_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"separation_min_m \(9.0\) must be below separation_soft_m"):
        MpcConfig(separation_min_m=9.0, separation_soft_m=8.0)


def test_controller_settings_load_from_toml_through_the_one_loader(tmp_path: Path) -> None:
    good = tmp_path / "controllers.toml"
    good.write_text("[ras_mpc]\nrelax_rho = 0.1\nreplan_period_s = 1.0\n[los_pid]\nlookahead_m = 15.0\n")
    s = load_controller_settings(good)
    assert s.ras_mpc.relax_rho == 0.1 and s.ras_mpc.replan_period_s == 1.0 and s.los_pid.lookahead_m == 15.0
    bad = tmp_path / "bad.toml"
    bad.write_text("[ras_mpc]\nrelax_rho = 0.1\nrelaxrho = 2\n")
    with pytest.raises(ConfigError, match=r"bad.toml: invalid controller settings\n  \[ras_mpc.relaxrho\] unknown key"):
        load_controller_settings(bad)


def test_an_unknown_controller_name_is_refused_with_the_choices(tables: LookupTables, k: ModelCoefficients) -> None:
    with pytest.raises(ConfigError, match="unknown controller 'pid'; expected one of ras_mpc, as_mpc"):
        make_controller("pid", tables, k)


def test_los_pid_config_is_validated(k: ModelCoefficients) -> None:
    with pytest.raises(ConfigError, match=r"LosPidConfig: invalid settings\n  \[lookahead_m\]"):
        LosPid(k, LosPidConfig(lookahead_m=0.0))


def test_the_shipped_controller_file_holds_the_defaults() -> None:
    from autonomy.control import DEFAULT_SETTINGS

    shipped = Path(__file__).resolve().parents[1] / "config" / "controllers.toml"
    assert load_controller_settings(shipped) == DEFAULT_SETTINGS
