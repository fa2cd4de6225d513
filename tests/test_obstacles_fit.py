"""The least-squares circle fit (fit.py): exact points, a noisy short arc, and the degenerate guards."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autonomy.obstacles.fit import fit_circle
from bridge.errors import InputError

CENTER = (300.0, 38.0)  # O2 of paper-fig6: world coordinates far from the origin
RADIUS = 25.0


def arc(a0_rad: float, a1_rad: float, n: int, radii: np.ndarray | float = RADIUS) -> np.ndarray:
    a = np.linspace(a0_rad, a1_rad, n)
    return np.column_stack((CENTER[0] + radii * np.cos(a), CENTER[1] + radii * np.sin(a)))


def test_exact_points_give_the_exact_circle() -> None:
    f = fit_circle(arc(0.3, 2.0, 20))
    assert f is not None
    assert f.center_ne_m == pytest.approx(CENTER, abs=1e-9)
    assert f.radius_m == pytest.approx(RADIUS, abs=1e-9)
    assert f.rms_residual_m < 1e-9


def test_a_noisy_60_degree_arc_puts_the_centre_within_four_cramer_rao_sigmas() -> None:
    n, noise_m = 40, 0.1  # the range finder's noise
    a = np.linspace(0.0, math.radians(60.0), n)
    rng = np.random.default_rng(7)
    f = fit_circle(arc(0.0, math.radians(60.0), n, RADIUS + rng.normal(0.0, noise_m, n)))
    assert f is not None
    # The geometric fit is the maximum-likelihood circle under Gaussian radial
    # noise; its centre's covariance is sigma^2 (J^T J)^-1 with J the Jacobian
    # rows (-cos a, -sin a, -1) at the truth.  Here that is 0.38 m RMS (a short
    # arc pins the centre far less well than the noise: ~1 / angle^2), so the
    # tolerance is 4 of it, ~1.5 m (a 2-D error beyond 4 RMS has p < 1e-3).
    jac = np.column_stack((-np.cos(a), -np.sin(a), -np.ones(n)))
    cov = noise_m**2 * np.linalg.inv(jac.T @ jac)
    tol_m = 4.0 * math.sqrt(cov[0, 0] + cov[1, 1])
    err = math.hypot(f.center_ne_m[0] - CENTER[0], f.center_ne_m[1] - CENTER[1])
    assert err < tol_m, f"centre off by {err:.2f} m, tolerance {tol_m:.2f} m"
    assert abs(f.radius_m - RADIUS) < 4.0 * math.sqrt(cov[2, 2])
    assert f.rms_residual_m == pytest.approx(noise_m, rel=0.3)


def test_collinear_points_have_no_circle() -> None:
    s = np.linspace(0.0, 10.0, 12)
    assert fit_circle(np.column_stack((100.0 + s, 2.0 * s - 5.0))) is None


def test_a_noisy_straight_line_is_too_flat_to_fit() -> None:
    s = np.linspace(0.0, 20.0, 40)
    noise = np.random.default_rng(3).normal(0.0, 0.1, s.size)
    assert fit_circle(np.column_stack((100.0 + s, 5.0 + noise))) is None


def test_four_returns_of_a_straight_wall_fit_no_circle_above_the_range_noise() -> None:
    # 9.5 m along a straight face, 0.05 m off it: without the floor they fitted a 45 m "rock" (wall_gap-101).
    pts = np.array([[100.0, 0.0], [100.05, 3.0], [100.04, 6.5], [100.0, 9.5]])
    assert fit_circle(pts) is not None
    assert fit_circle(pts, noise_floor_m=0.1) is None


def test_exact_points_on_a_curved_arc_still_fit_above_the_noise_floor() -> None:
    a = np.linspace(0.0, math.radians(60.0), 5)
    fit = fit_circle(np.column_stack((25.0 * np.cos(a), 25.0 * np.sin(a))), noise_floor_m=0.1)
    assert fit is not None and fit.radius_m == pytest.approx(25.0)


def test_fewer_than_three_or_coincident_points_have_no_circle() -> None:
    assert fit_circle([[0.0, 0.0], [1.0, 1.0]]) is None
    assert fit_circle([[2.0, 3.0]] * 5) is None


def test_bad_input_is_an_input_error() -> None:
    with pytest.raises(InputError, match=r"\(N, 2\) array"):
        fit_circle(np.zeros((4, 3)))
    with pytest.raises(InputError, match="finite"):
        fit_circle([[0.0, 0.0], [1.0, math.nan], [2.0, 0.0]])
    with pytest.raises(InputError, match="noise_floor_m >= 0"):
        fit_circle([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]], noise_floor_m=-0.1)
