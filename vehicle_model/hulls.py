"""Other vehicles as range-finder targets: where the beam meets a neighbour's hull.

Part of the emulation layer.  A REMUS 100 is a cylinder 1.6 m long and
0.19 m across; in the planar plant it is a capsule of radius 0.095 m about
its axis, which is modelled as ``HULL_AXIS_POINTS`` discs along it (the
discs overlap, so the outline has no gaps wider than a few millimetres).

Rocks are metres across and the range finder meets them with a single ray
(:meth:`vehicle_model.world.World.ray_cast_one_m`).  A hull is thinner than
the spacing of two pings at any useful range (the beam sweeps 4.5 deg
between pings at 20 Hz and 90 deg/s: 0.8 m at 10 m), so a ray would miss it
on most sweeps where the real sonar would not: a mechanically scanned
sonar's beam is a few degrees wide (a Tritech Micron's, 3 deg horizontally),
and it reports the nearest echo anywhere in it.  So a disc of radius ``r``
at distance ``d`` is in the beam when its bearing is within
``beam_half + asin(r / d)`` of the beam's axis, and its echo is at
``d - r``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "HULL_AXIS_POINTS",
    "HULL_DIAMETER_M",
    "HULL_LENGTH_M",
    "HullsNow",
    "hull_discs_ne_m",
    "hull_range_m",
]

FloatArray = NDArray[np.float64]

HULL_LENGTH_M = 1.6
HULL_DIAMETER_M = 0.19
HULL_AXIS_POINTS = 9
"""Discs along the axis: their centres 0.18 m apart, half the hull's radius of overlap."""

HullsNow = Callable[[], FloatArray]
"""() -> (M, 4) the other hulls in this vehicle's water column now: north (m), east (m), heading (rad) and
the vehicle's id (the range finder reads the first three; the board's contact watch the id too)."""


def hull_discs_ne_m(hulls: FloatArray) -> FloatArray:
    """(M * HULL_AXIS_POINTS, 2) the disc centres (north, east; m) along each hull's axis, bow to tail.

    ``hulls``: (M, 3) or (M, 4) rows of north, east, heading (and an id, unused here).
    """
    r = HULL_DIAMETER_M / 2.0
    s = np.linspace(HULL_LENGTH_M / 2.0 - r, -(HULL_LENGTH_M / 2.0 - r), HULL_AXIS_POINTS)
    h = np.atleast_2d(np.asarray(hulls, dtype=np.float64))[:, :3]
    n = h[:, 0:1] + np.cos(h[:, 2:3]) * s
    e = h[:, 1:2] + np.sin(h[:, 2:3]) * s
    out: FloatArray = np.column_stack([n.ravel(), e.ravel()])
    return out


def hull_range_m(
    origin_n_m: float, origin_e_m: float, bearing_rad: float, hulls: FloatArray, beam_half_rad: float
) -> float:
    """The range (m) of the nearest hull echo in the beam along ``bearing_rad`` (clockwise from north); inf: none.

    ``hulls`` (M, 3) or (M, 4) as :data:`HullsNow` gives them.  A disc the origin is
    inside echoes at 0.
    """
    if len(hulls) == 0:
        return math.inf
    r = HULL_DIAMETER_M / 2.0
    rel = hull_discs_ne_m(hulls) - (origin_n_m, origin_e_m)
    d = np.hypot(rel[:, 0], rel[:, 1])
    off = np.abs(np.angle(np.exp(1j * (np.arctan2(rel[:, 1], rel[:, 0]) - bearing_rad))))
    within = off <= beam_half_rad + np.arcsin(np.minimum(1.0, r / np.maximum(d, 1e-9)))
    if not within.any():
        return math.inf
    return float(np.maximum(d[within] - r, 0.0).min())
