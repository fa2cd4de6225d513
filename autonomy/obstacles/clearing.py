"""Free space: which mapped points a range-finder beam has looked straight through.

A return is where the beam met something; everything along the beam before
it (before the sensor's maximum range, for no return) is water.  A mapped
point that a later beam's axis passes within ``lateral_m`` of, and that the
beam ran on past by more than ``beyond_m`` before it returned (or never
returned), was not there when that beam looked.  A rock is never looked
through: every axis that passes one of its points meets its surface at or
before that point.  A hull taken for a rock (a broadside hull's run of echoes
is wider than a hull, the beam's width smears it) is: the hull moves on, and
the beam looks through where it was.

    d = q - o,   a = d . u,   l = |d x u|
    looked through  <=>  l < lateral_m  and  0 < a  and  a + beyond_m < f

with ``o`` the vehicle's estimated position, ``u`` the beam's unit direction
(north, east), ``f`` the range it returned at (the maximum range for none)
and ``q`` the mapped point, all in metres in the map's frame.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["looked_through"]

FloatArray = NDArray[np.float64]


def looked_through(
    origins_ne_m: FloatArray,
    directions_ne: FloatArray,
    free_m: FloatArray,
    points_ne_m: FloatArray,
    *,
    lateral_m: float,
    beyond_m: float,
) -> NDArray[np.bool_]:
    """(R, P): whether beam r looked through point p (see the module docstring).

    Args:
        origins_ne_m: (R, 2) where each beam started.
        directions_ne: (R, 2) unit directions.
        free_m: (R,) how far each beam found only water [m].
        points_ne_m: (P, 2) the mapped points to test.
        lateral_m: how near its axis a beam must pass a point to have seen it.
        beyond_m: how far past a point the beam must have run.
    """
    d = points_ne_m[None, :, :] - origins_ne_m[:, None, :]
    u = directions_ne[:, None, :]
    along = (d * u).sum(axis=2)
    across = np.abs(d[:, :, 0] * u[:, :, 1] - d[:, :, 1] * u[:, :, 0])
    through: NDArray[np.bool_] = (across < lateral_m) & (along > 0.0) & (along + beyond_m < free_m[:, None])
    return through
