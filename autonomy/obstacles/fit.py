"""Least-squares circle through points on an arc: Taubin's algebraic fit, then Gauss-Newton on the geometric one.

Why a fit and not only the enclosing circle: the smallest enclosing circle of
an arc that covers less than half the outline is the circle on the arc's
chord, which bulges towards the viewer (by up to ~0.41 R at a 90 deg arc)
and is smaller than the rock.  A least-squares circle through the arc puts
the centre where the curvature says it is (docs/obstacles.md, "The
thin-passage finding").

Method
------
1. Algebraic fit (G. Taubin, "Estimation of planar curves, surfaces and
   nonplanar space curves defined by implicit equations", IEEE PAMI 13(11),
   1991; in the SVD form of N. Chernov, *Circular and Linear Regression*,
   CRC 2010, sec. 5.9).  The circle ``A z + B x + C y + D = 0`` with
   ``z = x^2 + y^2``, in coordinates centred on the points' mean, minimises
   ``sum (A z_i + B x_i + C y_i + D)^2`` subject to Taubin's constraint
   ``4 A^2 mean(z) + B^2 + C^2 = 1``.  With the mean subtracted, ``D = -A
   mean(z)`` and the solution is the right singular vector of the smallest
   singular value of ``[(z - mean z) / (2 sqrt(mean z)), x, y]``: one SVD of
   an (N, 3) matrix, no loop over points.  Unlike Kasa's fit (plain linear
   least squares on the same equation) it is not biased towards small
   circles on short arcs; it is the usual starting point for step 2.
2. Geometric fit: minimise ``sum (|p_i - c| - r)^2`` by Gauss-Newton from
   the algebraic circle (Jacobian rows ``(-(p_i - c) / |p_i - c|, -1)``),
   with step halving if a step does not lower the cost.  Started this close
   it converges in two or three iterations; ``max_iterations`` bounds it.

Guards (the fit returns ``None``; callers fall back to the enclosing circle)
---------------------------------------------------------------------------
* Fewer than three distinct points, or collinear ones: the thickness of the
  points across their principal axis (the smaller singular value of the
  centred points) is below ``1e-9`` of their length (the larger one); no
  finite circle goes through a line.
* The curvature is not resolved: the points' RMS spread across their
  principal axis (about ``0.3`` of the arc's sagitta for an evenly sampled
  short arc) is under ``min_curvature_snr`` (3) times the geometric fit's
  RMS residual.  Straight noisy points give a ratio near 1 (the "circle"
  fits the noise); a 60 deg arc of a 25 m rock under 0.1 m range noise gives
  about 10.  This is the "too small an arc" guard: it scales with the noise,
  so exact points on a short arc still fit (they do define the circle).
  The residual it uses is at least ``noise_floor_m`` (the map passes the
  range noise, 0.1 m): three points always fit exactly and four nearly so,
  and a residual of zero says nothing about the noise.  Without the floor,
  three or four returns of a straight wall 2 to 7 m long fitted circles of
  17 to 91 m radius (wall_gap-101, each claiming the water behind the wall
  and the gap beside it); with it a fit needs its points to spread at least
  0.3 m across their axis (a sagitta of about 1 m).
* The algebraic curvature coefficient vanishes (|A| at rounding level) or
  a radius comes out non-finite: the best conic is a line.

The fit makes no promise that every point is inside the circle: callers
that need an enclosing radius take ``max |p_i - c|`` about the fitted centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bridge.errors import InputError

__all__ = ["FittedCircle", "fit_circle"]

FloatArray = NDArray[np.float64]

# Smaller / larger singular value of the centred points below which they are collinear.
_COLLINEAR_RATIO = 1e-9
# |A| (curvature coefficient, in coordinates scaled to unit RMS) below which the best conic is a line.
_FLAT_A = 1e-12
# Gauss-Newton stops when a step moves the circle by less than this times the points' scale.
_STEP_TOL = 1e-10
# Step halvings tried before a Gauss-Newton step is given up on.
_MAX_HALVINGS = 8


@dataclass(frozen=True)
class FittedCircle:
    """A least-squares circle: centre ``(north, east)`` [m], radius [m] and how well the points sit on it."""

    center_ne_m: tuple[float, float]
    radius_m: float
    rms_residual_m: float
    """sqrt(mean (|p_i - c| - r)^2): the points' scatter about the circle."""
    iterations: int
    """Gauss-Newton iterations run after the algebraic fit."""


def _as_points(points_ne_m: ArrayLike) -> FloatArray:
    try:
        pts = np.asarray(points_ne_m, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"fit_circle: expected an (N, 2) array of numbers, got {points_ne_m!r}") from exc
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"fit_circle: expected an (N, 2) array, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise InputError("fit_circle: expected finite coordinates, got NaN or inf")
    return pts


def _taubin(x: FloatArray, y: FloatArray) -> tuple[float, float, float] | None:
    """Taubin's algebraic circle of centred, scaled points (Chernov's SVD form): (a, b, r), or None if flat."""
    z = x * x + y * y
    z_mean = float(z.mean())
    if z_mean <= 0.0:
        return None
    s = 2.0 * math.sqrt(z_mean)
    m = np.column_stack(((z - z_mean) / s, x, y))
    _, _, vt = np.linalg.svd(m, full_matrices=False)
    a_, b_, c_ = vt[2]
    a_ = a_ / s
    if abs(a_) <= _FLAT_A:
        return None
    d_ = -z_mean * a_
    a = -b_ / (2.0 * a_)
    b = -c_ / (2.0 * a_)
    r2 = b_ * b_ + c_ * c_ - 4.0 * a_ * d_
    if not (math.isfinite(r2) and r2 > 0.0):
        return None
    return float(a), float(b), float(math.sqrt(r2) / (2.0 * abs(a_)))


def _cost(x: FloatArray, y: FloatArray, a: float, b: float, r: float) -> float:
    d = np.hypot(x - a, y - b) - r
    return float(d @ d)


def _gauss_newton(
    x: FloatArray, y: FloatArray, a: float, b: float, r: float, max_iterations: int
) -> tuple[float, float, float, int]:
    """Geometric circle fit from (a, b, r): Gauss-Newton with step halving.  Returns (a, b, r, iterations)."""
    cost = _cost(x, y, a, b, r)
    it = 0
    while it < max_iterations:
        it += 1
        dx, dy = x - a, y - b
        rho = np.hypot(dx, dy)
        rho = np.where(rho > 0.0, rho, 1.0)  # a point on the centre: any direction will do
        res = rho - r
        jac = np.column_stack((-dx / rho, -dy / rho, -np.ones_like(rho)))
        step = np.linalg.lstsq(jac, -res, rcond=None)[0]
        lam = 1.0
        for _ in range(_MAX_HALVINGS):
            na, nb, nr = a + lam * step[0], b + lam * step[1], r + lam * step[2]
            new_cost = _cost(x, y, na, nb, nr)
            if new_cost <= cost:
                break
            lam *= 0.5
        else:
            break  # no step lowers the cost: at the minimum (to rounding)
        moved = lam * float(np.max(np.abs(step)))
        a, b, r, cost = float(na), float(nb), float(nr), new_cost
        if moved <= _STEP_TOL:
            break
    return a, b, abs(r), it


def fit_circle(
    points_ne_m: ArrayLike,
    *,
    max_iterations: int = 10,
    min_curvature_snr: float = 3.0,
    noise_floor_m: float = 0.0,
) -> FittedCircle | None:
    """The least-squares circle through ``(N, 2)`` points: Taubin's algebraic fit refined by Gauss-Newton.

    Args:
        points_ne_m: ``(N, 2)`` points ``(north, east)`` [m].
        max_iterations: Gauss-Newton iterations at most (0: the algebraic
            circle alone).
        min_curvature_snr: the points' RMS spread across their principal
            axis must exceed this times the fit's RMS residual, or the arc
            is too flat, for the noise on it, to tell its curvature (None).
        noise_floor_m: the residual that test uses is at least this (the
            points' known noise, the range finder's): see the module docstring.

    Returns:
        The circle, or ``None`` for degenerate input (fewer than 3 points,
        collinear or coincident points, a curvature the noise hides): see the
        module docstring.

    Raises:
        InputError: not an ``(N, 2)`` array of finite numbers, or a negative option.
    """
    if max_iterations < 0:
        raise InputError(f"fit_circle: expected max_iterations >= 0, got {max_iterations!r}")
    if not (math.isfinite(min_curvature_snr) and min_curvature_snr >= 0.0):
        raise InputError(f"fit_circle: expected min_curvature_snr >= 0, got {min_curvature_snr!r}")
    if not (math.isfinite(noise_floor_m) and noise_floor_m >= 0.0):
        raise InputError(f"fit_circle: expected noise_floor_m >= 0, got {noise_floor_m!r}")
    pts = _as_points(points_ne_m)
    if pts.shape[0] < 3:
        return None
    origin = pts.mean(axis=0)
    local = pts - origin
    # Principal axes of the centred points: collinearity and the spread across the arc.
    sv = np.linalg.svd(local, compute_uv=False)
    if sv[0] <= 0.0 or sv[1] <= _COLLINEAR_RATIO * sv[0]:
        return None
    scale = float(math.sqrt(float((local * local).sum()) / pts.shape[0]))
    x, y = local[:, 0] / scale, local[:, 1] / scale
    algebraic = _taubin(x, y)
    if algebraic is None:
        return None
    a, b, r, it = _gauss_newton(x, y, *algebraic, max_iterations)
    if not all(math.isfinite(v) for v in (a, b, r)):
        return None
    rms = math.sqrt(_cost(x, y, a, b, r) / pts.shape[0]) * scale
    across_rms = float(sv[1]) / math.sqrt(pts.shape[0])
    if across_rms < min_curvature_snr * max(rms, noise_floor_m):
        return None
    return FittedCircle(
        (float(origin[0] + a * scale), float(origin[1] + b * scale)),
        float(r * scale),
        float(rms),
        it,
    )
