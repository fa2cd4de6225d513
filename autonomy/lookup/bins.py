"""Where a measured velocity falls among the table's initial-velocity bins.

The bins form a rectilinear grid (levels need not be evenly spaced).  A
query is interpolated on the Kuhn simplex of n + 1 bin points around it (the
same triangulation as the value function, :mod:`autonomy.lookup.interpolate`),
so a table read touches n + 1 bins instead of the 2^n of multilinear
interpolation: 5 instead of 16 for (u, v, r, rudder).
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["BinGrid", "BinSimplex", "bin_simplex"]


@dataclass(frozen=True)
class BinSimplex:
    """Flat bin indices (n+1,), barycentric weights (n+1,), and whether the query was clamped."""

    flat_index: NDArray[np.intp]
    weight: NDArray[np.float64]
    clamped: bool


def bin_simplex(axes: Sequence[Sequence[float]] | Sequence[NDArray[np.float64]], query: Sequence[float]) -> BinSimplex:
    """Kuhn simplex of the bin grid around ``query``; outside the grid it is clamped to the edge."""
    return BinGrid(axes).simplex(query)


class BinGrid:
    """The bin levels of a table, with what a lookup needs precomputed (levels as lists, flat strides).

    A handful of scalars per lookup, so plain Python floats and ``bisect``: numpy's
    per-call overhead would cost more than the arithmetic.
    """

    def __init__(self, axes: Sequence[Sequence[float]] | Sequence[NDArray[np.float64]]) -> None:
        self.levels = [[float(v) for v in a] for a in axes]
        n = len(self.levels)
        strides = [1] * n
        for i in range(n - 2, -1, -1):
            strides[i] = strides[i + 1] * len(self.levels[i + 1])
        self.strides = strides

    def simplex(self, query: Sequence[float]) -> BinSimplex:
        n = len(self.levels)
        base = 0
        frac = [0.0] * n
        clamped = False
        for i, (lv, q) in enumerate(zip(self.levels, query, strict=True)):
            if len(lv) == 1:
                clamped |= q != lv[0]
                continue
            qc = min(max(q, lv[0]), lv[-1])
            clamped |= qc != q
            j = min(bisect.bisect_right(lv, qc) - 1, len(lv) - 2)
            base += j * self.strides[i]
            frac[i] = (qc - lv[j]) / (lv[j + 1] - lv[j])
        order = sorted(range(n), key=lambda i: -frac[i])  # stable: ties keep axis order
        f = [frac[i] for i in order]
        weight = [1.0 - f[0], *(f[j] - f[j + 1] for j in range(n - 1)), f[-1]]
        index = [base]
        for i in order:
            index.append(index[-1] + self.strides[i])
        return BinSimplex(flat_index=np.array(index, dtype=np.intp), weight=np.array(weight), clamped=clamped)
