"""The vehicle model against Prestero's published trials and basic physics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehicle_model import (
    CurrentField,
    ModelCoefficients,
    integrate,
    rk4_step,
    saturate_command,
    speed_step,
    state_derivative,
    steady_turn,
    thrust_n,
)
from vehicle_model.dynamics import state_derivative_floats
from vehicle_model.state import PSI, RPM, RUDDER, R, U, V, X, Y

RUDDER_MAX = math.radians(13.6)


def _within(measured: float, expected: float, rel: float = 0.02) -> None:
    err = abs(measured - expected) / abs(expected)
    assert err <= rel, f"measured {measured:.5g}, expected {expected:.5g}: {100 * err:.2f} % off"


def test_thrust_is_prestero_cruise_thrust_at_1500_rpm(k: ModelCoefficients) -> None:
    assert float(thrust_n(1500.0, k)) == pytest.approx(3.86)
    assert float(thrust_n(750.0, k)) == pytest.approx(3.86 / 4)


def test_straight_run_at_1500_rpm_settles_at_1_54_mps(k: ModelCoefficients) -> None:
    final = integrate(np.zeros(8), [1500.0, 0.0], 2400, 0.05, k).final
    _within(final[U], 1.54)
    assert final[V] == 0.0 and final[R] == 0.0


@pytest.mark.parametrize(
    ("field", "expected"),
    [("u_mps", 1.29), ("v_mps", -0.077), ("r_radps", 0.213), ("diameter_m", 12.1)],
)
def test_steady_turn_matches_prestero(k: ModelCoefficients, field: str, expected: float) -> None:
    turn = steady_turn(k, 1500.0, RUDDER_MAX)
    _within(getattr(turn, field), expected)


def test_simulated_turn_reaches_the_solved_steady_state(k: ModelCoefficients) -> None:
    final = integrate(np.zeros(8), [1500.0, RUDDER_MAX], 4000, 0.05, k).final
    turn = steady_turn(k, 1500.0, RUDDER_MAX)
    np.testing.assert_allclose(final[[U, V, R]], [turn.u_mps, turn.v_mps, turn.r_radps], atol=1e-6)


def test_positive_rudder_turns_to_starboard(k: ModelCoefficients) -> None:
    start = np.zeros(8)
    start[U], start[RPM] = 1.5, 1500.0
    final = integrate(start, [1500.0, math.radians(5.0)], 100, 0.05, k).final
    assert final[R] > 0.0
    assert final[PSI] > 0.0
    assert final[Y] > 0.0  # heading north, a starboard turn moves east


def test_turn_is_mirror_symmetric(k: ModelCoefficients) -> None:
    start = np.zeros(8)
    start[U], start[RPM] = 1.5, 1500.0
    port = integrate(start, [1500.0, -0.1], 200, 0.05, k).final
    stbd = integrate(start, [1500.0, 0.1], 200, 0.05, k).final
    np.testing.assert_allclose(port[[X, U]], stbd[[X, U]], rtol=1e-12)
    np.testing.assert_allclose(port[[Y, PSI, V, R, RUDDER]], -stbd[[Y, PSI, V, R, RUDDER]], rtol=1e-12)


def test_commands_are_saturated_to_the_admissible_set(k: ModelCoefficients) -> None:
    cmd = saturate_command(np.array([[5000.0, -100.0], [1.0, -1.0]]), k)
    np.testing.assert_allclose(cmd, [[2400.0, 0.0], [RUDDER_MAX, -RUDDER_MAX]])


def test_actual_actuators_never_pass_their_limits(k: ModelCoefficients) -> None:
    traj = integrate(np.zeros(8), [9999.0, 1.0], 200, 0.05, k, sample_every=1)
    assert traj.samples[:, RPM].max() <= 2400.0
    assert traj.samples[:, RUDDER].max() <= RUDDER_MAX + 1e-12
    assert traj.final[RPM] == pytest.approx(2400.0, rel=1e-6)
    assert traj.final[RUDDER] == pytest.approx(RUDDER_MAX, rel=1e-6)


def test_rudder_slews_no_faster_than_30_deg_per_s(k: ModelCoefficients) -> None:
    traj = integrate(np.zeros(8), [0.0, RUDDER_MAX], 100, 0.01, k, sample_every=1)
    rate = np.diff(traj.samples[:, RUDDER]) / 0.01
    assert rate.max() <= math.radians(30.0) * (1 + 1e-9)
    # a pure 0.1 s lag would be at 99 % after 0.46 s; the slew limit makes it later
    reached = traj.samples[:, RUDDER] >= 0.99 * RUDDER_MAX
    assert reached.any(), "rudder never reached 99 % of its command within 1 s"
    assert traj.sample_times_s[np.argmax(reached)] > 13.6 * 0.99 / 30.0


def test_propeller_follows_a_0_5_s_first_order_lag(k: ModelCoefficients) -> None:
    traj = integrate(np.zeros(8), [1500.0, 0.0], 10, 0.05, k)
    assert traj.final[RPM] == pytest.approx(1500.0 * (1 - math.exp(-1.0)), rel=1e-5)


def test_vehicle_at_rest_drifts_with_the_current(k: ModelCoefficients) -> None:
    current = CurrentField(north_mps=0.2, east_mps=-0.3)
    final = integrate(np.zeros(8), [0.0, 0.0], 1200, 0.05, k, current).final
    np.testing.assert_allclose(final[[X, Y]], [0.2 * 60.0, -0.3 * 60.0], rtol=1e-9)
    np.testing.assert_allclose(final[[U, V, R]], 0.0, atol=1e-15)


def test_current_adds_to_the_water_relative_motion(k: ModelCoefficients) -> None:
    start = np.zeros(8)
    start[U], start[RPM] = 1.5436048877166448, 1500.0
    still = integrate(start, [1500.0, 0.0], 200, 0.05, k).final
    cross = integrate(start, [1500.0, 0.0], 200, 0.05, k, CurrentField(east_mps=0.3)).final
    assert cross[X] == pytest.approx(still[X], rel=1e-9)
    assert cross[Y] - still[Y] == pytest.approx(0.3 * 10.0, rel=1e-9)


def test_batch_integration_equals_single_vehicle_integration(k: ModelCoefficients) -> None:
    rng = np.random.default_rng(7)
    n = 64
    x0 = np.zeros((8, n))
    x0[X : PSI + 1] = rng.normal(0.0, 50.0, (3, n))
    x0[U], x0[V], x0[R] = rng.uniform(0, 2, n), rng.normal(0, 0.1, n), rng.normal(0, 0.1, n)
    x0[RPM], x0[RUDDER] = rng.uniform(0, 2400, n), rng.uniform(-0.2, 0.2, n)
    cmd = np.stack([rng.uniform(0, 2400, n), rng.uniform(-0.3, 0.3, n)])
    current = CurrentField(0.1, -0.2, gradient_per_s=((0.001, 0.0), (0.0, -0.002)), tidal_period_s=600.0)
    batch = integrate(x0, cmd, 100, 0.05, k, current)
    for i in range(n):
        single = integrate(x0[:, i], cmd[:, i], 100, 0.05, k, current)
        np.testing.assert_allclose(batch.final[:, i], single.final, rtol=1e-12, atol=1e-12)


def test_one_command_broadcasts_over_a_batch(k: ModelCoefficients) -> None:
    x0 = np.zeros((8, 3))
    x0[U] = [0.5, 1.0, 1.5]
    batch = integrate(x0, [1200.0, 0.05], 20, 0.05, k).final
    for i in range(3):
        np.testing.assert_array_equal(batch[:, i], integrate(x0[:, i], [1200.0, 0.05], 20, 0.05, k).final)


def test_sampling_keeps_every_nth_state_with_its_time(k: ModelCoefficients) -> None:
    traj = integrate(np.zeros(8), [1500.0, 0.0], 40, 0.05, k, t0_s=3.0, sample_every=10)
    assert traj.samples.shape == (4, 8)
    np.testing.assert_allclose(traj.sample_times_s, [3.5, 4.0, 4.5, 5.0])
    np.testing.assert_array_equal(traj.samples[-1], traj.final)


def _random_states(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = np.zeros((8, n))
    x[X : PSI + 1] = rng.normal(0.0, 50.0, (3, n))
    x[U], x[V], x[R] = rng.uniform(-0.2, 2.5, n), rng.normal(0, 0.1, n), rng.normal(0, 0.2, n)
    x[RPM], x[RUDDER] = rng.uniform(-100, 2400, n), rng.uniform(-0.3, 0.3, n)
    cmd = np.stack([rng.uniform(0, 2400, n), rng.uniform(-0.24, 0.24, n)])
    return x, cmd


def test_the_float_derivative_is_the_array_derivative(k: ModelCoefficients) -> None:
    """One vehicle's per-step path (plain floats) computes what the batched path does."""
    x, cmd = _random_states(200, 11)
    batch = state_derivative(x, cmd, k, 0.1, -0.2)
    for i in range(x.shape[1]):
        one = state_derivative_floats(x[:, i].tolist(), float(cmd[0, i]), float(cmd[1, i]), k, 0.1, -0.2)
        np.testing.assert_allclose(one, batch[:, i], rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize(
    "current",
    [CurrentField(), CurrentField(0.1, -0.2, gradient_per_s=((0.001, 0.0), (0.0, -0.002)), tidal_period_s=600.0)],
)
def test_one_vehicle_rk4_step_is_the_batched_step(k: ModelCoefficients, current: CurrentField) -> None:
    x, cmd = _random_states(100, 12)
    batch = rk4_step(x, cmd, 0.05, k, current, 37.5)
    for i in range(x.shape[1]):
        one = rk4_step(x[:, i].copy(), cmd[:, i].copy(), 0.05, k, current, 37.5)
        assert one.shape == (8,) and one.dtype == np.float64
        np.testing.assert_allclose(one, batch[:, i], rtol=1e-14, atol=1e-15)


def test_one_command_is_saturated_like_a_batch_of_commands(k: ModelCoefficients) -> None:
    commands = np.array([[5000.0, -100.0, 1200.0, math.nan], [1.0, -1.0, 0.1, 0.0]])
    batch = saturate_command(commands, k)
    for i in range(commands.shape[1]):
        np.testing.assert_array_equal(saturate_command(commands[:, i], k), batch[:, i])


def test_derivative_is_zero_at_rest_in_still_water(k: ModelCoefficients) -> None:
    np.testing.assert_array_equal(state_derivative(np.zeros(8), np.zeros(2), k), np.zeros(8))


def test_speed_step_rise_time_is_finite_and_ordered(k: ModelCoefficients) -> None:
    up = speed_step(k, 1500.0)
    assert up.steady_speed_mps == pytest.approx(1.5436, rel=1e-3)
    assert 5.0 < up.rise_time_90_s < 60.0
    faster = speed_step(k, 2400.0)
    assert faster.rise_time_90_s < up.rise_time_90_s  # quadratic drag: more thrust settles sooner


def test_steady_turn_needs_thrust(k: ModelCoefficients) -> None:
    with pytest.raises(ValueError, match="rpm must be > 0"):
        steady_turn(k, 0.0, RUDDER_MAX)


@pytest.mark.parametrize("rpm", [100.0, 300.0, 700.0, 800.0, 900.0, 1000.0, 1500.0, 2000.0, 2400.0])
def test_a_steady_turn_exists_over_the_whole_admissible_set(rpm: float, k: ModelCoefficients) -> None:
    for rudder_deg in (-13.6, -9.0, -4.5, 0.0, 4.5, 9.0, 13.6):  # 700/13.6, 800/9, 900/4.5 failed before
        t = steady_turn(k, rpm, math.radians(rudder_deg))
        assert math.isfinite(t.u_mps) and t.u_mps > 0.0
        assert (
            abs(t.r_radps) < 1.0 and math.copysign(1.0, t.r_radps) == math.copysign(1.0, rudder_deg)
        ) or t.r_radps == 0


@pytest.mark.parametrize(("to_rpm", "from_rpm"), [(1000.0, 0.0), (2000.0, 1000.0), (700.0, 2400.0), (2400.0, 100.0)])
def test_a_speed_step_exists_between_any_two_rates(to_rpm: float, from_rpm: float, k: ModelCoefficients) -> None:
    s = speed_step(k, to_rpm, from_rpm)
    assert math.isfinite(s.rise_time_90_s) and s.steady_speed_mps > 0.0
