"""Range-finder pings to world-frame points, with the estimated pose and a per-point uncertainty.

A ping at time ``t`` has bearing ``beta`` relative to the bow and range
``rho`` (or no return).  With the estimated pose ``(x, y, psi)`` at that
time the return is at

    p = (x + rho cos(psi + beta),  y + rho sin(psi + beta))        (north, east)

(bearings clockwise from north, as :meth:`vehicle_model.world.World.ray_cast_m`
casts them).  Its 1-sigma uncertainty, as one isotropic number, is

    sigma_p = sqrt(sigma_xy^2 + sigma_rho^2 + (rho sigma_psi)^2)

with ``sigma_xy`` the estimate's ``position_std_m``, ``sigma_rho`` the
range noise and ``sigma_psi`` the heading uncertainty.  Range error lies
along the beam and heading error across it; summing both squares bounds the
larger axis of that ellipse, which is what a keep-clear radius needs.

The vehicle loop calls :meth:`PingBuffer.add` per ping (scalar appends
only); the conversion runs vectorised over everything buffered when the map
ticks (:meth:`PingBuffer.drain`).  Pings without a return are dropped there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from autonomy.records import Estimate
from bridge.errors import InputError
from bridge.records import RangeFrame

__all__ = ["PingBuffer", "WorldPoints", "ping_points"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class WorldPoints:
    """Range-finder returns in the world frame.

    ``t_s`` (N,) ping times; ``points_ne_m`` (N, 2) positions ``(north,
    east)`` [m]; ``sigma_m`` (N,) 1-sigma isotropic uncertainty [m];
    ``look_ne`` (N, 2) the unit direction each ping looked in, from the
    vehicle to the point (None: not known, as for points that came from
    elsewhere).  What lies beyond a return along its look was not seen.
    """

    t_s: FloatArray
    points_ne_m: FloatArray
    sigma_m: FloatArray
    look_ne: FloatArray | None = None

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def looks(self) -> FloatArray:
        """(N, 2) ``look_ne``, zeros where it is not known."""
        return np.zeros((len(self), 2)) if self.look_ne is None else self.look_ne

    @staticmethod
    def empty() -> WorldPoints:
        return WorldPoints(np.empty(0), np.empty((0, 2)), np.empty(0))


def _vector(name: str, value: ArrayLike, n: int | None) -> FloatArray:
    arr = np.atleast_1d(np.asarray(value, dtype=np.float64))
    if arr.ndim != 1 or (n is not None and arr.shape[0] not in (1, n)):
        want = "a 1-D array" if n is None else f"a scalar or an array of {n}"
        raise InputError(f"ping_points: expected {name} to be {want}, got shape {arr.shape}")
    return arr


def ping_points(
    t_s: ArrayLike,
    bearing_rel_rad: ArrayLike,
    range_m: ArrayLike,
    x_m: ArrayLike,
    y_m: ArrayLike,
    psi_rad: ArrayLike,
    position_std_m: ArrayLike,
    *,
    range_std_m: float,
    heading_std_rad: float,
) -> WorldPoints:
    """World-frame points of the pings that returned (see the module docstring for the equations).

    Args:
        t_s, bearing_rel_rad, range_m: ``(N,)`` per ping; ``range_m`` NaN or
            inf for no return (those pings are dropped).
        x_m, y_m, psi_rad, position_std_m: the estimated pose per ping,
            ``(N,)`` or scalars shared by all.
        range_std_m, heading_std_rad: 1-sigma range noise [m] and heading
            uncertainty [rad], >= 0.

    Returns:
        The points of the pings with a finite range, in ping order.
    """
    t = _vector("t_s", t_s, None)
    n = t.shape[0]
    beta = _vector("bearing_rel_rad", bearing_rel_rad, n)
    rho = _vector("range_m", range_m, n)
    x, y, psi, std = (
        _vector(k, v, n)
        for k, v in (("x_m", x_m), ("y_m", y_m), ("psi_rad", psi_rad), ("position_std_m", position_std_m))
    )
    if not (range_std_m >= 0.0 and heading_std_rad >= 0.0):
        raise InputError(
            f"ping_points: expected range_std_m, heading_std_rad >= 0, got {range_std_m}, {heading_std_rad}"
        )
    if np.any(rho < 0.0):
        raise InputError("ping_points: expected ranges >= 0 (NaN or inf for no return), got a negative range")
    hit = np.isfinite(rho)
    rho_b, beta_b, x_b, y_b, psi_b, std_b = np.broadcast_arrays(rho, beta, x, y, psi, std)
    r = rho_b[hit]
    b = psi_b[hit] + beta_b[hit]
    points = np.column_stack((x_b[hit] + r * np.cos(b), y_b[hit] + r * np.sin(b)))
    sigma = np.sqrt(std_b[hit] ** 2 + range_std_m**2 + (r * heading_std_rad) ** 2)
    return WorldPoints(t[hit], points, sigma, np.column_stack((np.cos(b), np.sin(b))))


class PingBuffer:
    """Pings with the pose they were taken at, held until the map's next tick.

    ``add`` is what the vehicle loop calls per :class:`RangeFrame`: seven
    float appends, no numpy.  ``drain`` converts them all at once.
    """

    def __init__(self, range_std_m: float, heading_std_rad: float) -> None:
        if not (math.isfinite(range_std_m) and range_std_m >= 0.0):
            raise InputError(f"PingBuffer: expected range_std_m >= 0, got {range_std_m!r}")
        if not (math.isfinite(heading_std_rad) and heading_std_rad >= 0.0):
            raise InputError(f"PingBuffer: expected heading_std_rad >= 0, got {heading_std_rad!r}")
        self._range_std_m = range_std_m
        self._heading_std_rad = heading_std_rad
        self._rows: list[tuple[float, float, float, float, float, float, float]] = []

    def __len__(self) -> int:
        return len(self._rows)

    def add(self, frame: RangeFrame, estimate: Estimate) -> None:
        """Buffer one ping with the estimate current when it arrived; a ping with no return adds no point.

        In open water nearly every ping is one, and converting them all each tick was most of the map's cost.
        """
        if frame.range_m is None:
            return
        self._rows.append(
            (
                frame.t_s,
                frame.bearing_rel_rad,
                frame.range_m,
                estimate.x_m,
                estimate.y_m,
                estimate.psi_rad,
                estimate.position_std_m,
            )
        )

    def drain(self) -> WorldPoints:
        """The buffered pings' world points (vectorised); the buffer is emptied."""
        if not self._rows:
            return WorldPoints.empty()
        a = np.array(self._rows, dtype=np.float64)
        self._rows = []
        return ping_points(
            a[:, 0],
            a[:, 1],
            a[:, 2],
            a[:, 3],
            a[:, 4],
            a[:, 5],
            a[:, 6],
            range_std_m=self._range_std_m,
            heading_std_rad=self._heading_std_rad,
        )
