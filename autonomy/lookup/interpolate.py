"""Proposition 3 interpolation: a value function between the nodes of a regular grid.

The value function ``V`` (cost-to-go) of the look-up-table MPC is stored at
the nodes of a regular n-D grid (typically cross-track error ``e`` [m],
along-track error ``s`` [m], relative heading ``chi`` [rad, periodic]).
Between the nodes it is estimated by linear interpolation on the simplex of
``n + 1`` nodes around the query.

Kuhn (Freudenthal) triangulation
--------------------------------
Write the query in cell coordinates ``u = i + f`` with integer cell index
``i`` and fraction ``f in [0, 1]^n``, and let ``p`` be the permutation that
sorts ``f`` in decreasing order, ``f_{p_1} >= ... >= f_{p_n}``.  The simplex
of the Kuhn triangulation that contains ``u`` has the vertices

    v_0 = i,    v_j = v_{j-1} + e_{p_j}    (j = 1..n),    so v_n = i + (1, ..., 1),

and the barycentric weights of ``u`` in it are

    w_0 = 1 - f_{p_1},    w_j = f_{p_j} - f_{p_{j+1}},    w_n = f_{p_n},

all non-negative and summing to one, with ``sum_j w_j v_j = u``.  The
estimate is ``L(x) = sum_j w_j V(v_j)``; equivalently, telescoping,

    L(x) = V(v_0) + sum_{j=1..n} f_{p_j} (V(v_j) - V(v_{j-1})),

which is what the fast paths evaluate.  Ties in ``f`` may be broken either
way: the vertex whose choice they affect carries zero weight.  (Kuhn 1960,
"Some combinatorial lemmas in topology", IBM J. Res. Dev. 4(5); Munos &
Moore 2002, "Variable resolution discretization in optimal control", Machine
Learning 49, use the same scheme for value functions.)

Properties
----------
* Exact at the nodes and exact for affine ``V``: ``L`` reproduces any affine
  function because the weights are barycentric.
* Bounded by the cell: ``min_corners V <= L(x) <= max_corners V`` (a convex
  combination of corner values), so the interpolant never invents a lower
  cost than any stored one.
* Error bound (the form the tests check).  Let ``M`` bound the spectral norm
  of the Hessian of ``V`` over the cell and ``h_k`` be the grid steps in
  physical units.  Taylor expansion of each ``V(v_j)`` about ``x`` with the
  Lagrange remainder, and ``sum_j w_j (v_j - x) = 0``, give

      |L(x) - V(x)| <= (M / 2) sum_j w_j |v_j - x|^2.

  Every vertex is a corner of the cell, so its k-th coordinate is the cell's
  low or high value and, under the weights ``w``, averages to ``x_k``; the
  sum is therefore a sum of Bernoulli variances,
  ``sum_j w_j |v_j - x|^2 = sum_k h_k^2 f_k (1 - f_k)``, hence

      |L(x) - V(x)| <= (M / 2) sum_k h_k^2 f_k (1 - f_k) <= (M / 8) sum_k h_k^2.

  This is tighter than the often quoted ``(M / 2) (sum_k h_k)^2``, which it
  implies.  For the multilinear interpolant the same argument (it is also a
  convex combination of corners that reproduces affine functions) gives the
  same bound.

Grid edges
----------
Non-periodic axes clamp the query to the axis range: the value function's
owner adds its own out-of-grid penalty, and :func:`outside_grid` tells it
which queries were clamped.  Periodic axes (heading) wrap with period
``step * count``: the last node connects back to the first.

Costs
-----
Everything is vectorised over the queries; the only Python loops are over the
``n`` axes (or the ``n + 1`` simplex vertices, or the ``2^n`` corners).  The
table is read through flat indices built from precomputed strides and
``numpy.take`` on a flat *view* of the table, so a read-only
``numpy.memmap`` is paged in only where queried, never copied whole.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any, TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bridge.errors import RasauvError

__all__ = [
    "GridAxis",
    "GridError",
    "KuhnLocation3",
    "RegularGrid",
    "kuhn_interpolate",
    "kuhn_locate_3d",
    "kuhn_weights",
    "multilinear_interpolate",
    "outside_grid",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]
# A per-axis flat-index step: a plain int on non-periodic axes (always one
# stride) and an array on periodic ones (the seam steps back by count - 1).
_FlatStep: TypeAlias = IntArray | int


class GridError(RasauvError, ValueError):
    """Invalid grid axis, grid, value table or query batch."""


@dataclass(frozen=True)
class GridAxis:
    """One axis of a regular grid.

    Attributes:
        start: coordinate of the first node (axis units, e.g. m or rad).
        step: node spacing ``h > 0`` (axis units).
        count: number of nodes, ``>= 2``.
        periodic: if true the axis wraps with period ``step * count``: the
            node after the last one is the first one again (heading:
            ``start = -pi``, ``step = 2 pi / count``).

    Nodes are at ``start + k * step`` for ``k = 0 .. count - 1``.
    """

    start: float
    step: float
    count: int
    periodic: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.count, bool) or not isinstance(self.count, int | np.integer):
            raise GridError(f"GridAxis.count: expected an integer >= 2, got {self.count!r}")
        if self.count < 2:
            raise GridError(f"GridAxis.count: expected an integer >= 2, got {self.count}")
        try:
            start, step = float(self.start), float(self.step)
        except (TypeError, ValueError) as exc:
            raise GridError(f"GridAxis: expected numbers for start and step, got {self!r}") from exc
        if not math.isfinite(start):
            raise GridError(f"GridAxis.start: expected a finite number, got {start!r}")
        if not (math.isfinite(step) and step > 0.0):
            raise GridError(f"GridAxis.step: expected a finite number > 0, got {step!r}")
        # Normalised to plain Python types so equal axes compare and hash equal.
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "step", step)
        object.__setattr__(self, "count", int(self.count))
        object.__setattr__(self, "periodic", bool(self.periodic))

    @classmethod
    def heading(cls, count: int) -> GridAxis:
        """A periodic heading axis [rad]: nodes ``-pi + k 2 pi / count``, period ``2 pi``."""
        return cls(start=-math.pi, step=2.0 * math.pi / count, count=count, periodic=True)

    @property
    def stop(self) -> float:
        """Coordinate of the last node, ``start + (count - 1) step``."""
        return self.start + (self.count - 1) * self.step

    @property
    def period(self) -> float:
        """Wrap period ``step * count`` (meaningful for periodic axes)."""
        return self.step * self.count

    def nodes(self) -> FloatArray:
        """Node coordinates, shape ``(count,)``."""
        return self.start + self.step * np.arange(self.count, dtype=np.float64)


@dataclass(frozen=True)
class RegularGrid:
    """A regular n-D grid, the Cartesian product of its axes.

    Node ``(k_1, ..., k_n)`` has coordinates ``(axes[0].nodes()[k_1], ...)``;
    a value table for this grid has shape :attr:`shape` in C (row-major)
    order, the last axis varying fastest.
    """

    axes: tuple[GridAxis, ...]

    def __post_init__(self) -> None:
        axes = tuple(self.axes)
        if not axes:
            raise GridError("RegularGrid.axes: expected at least one GridAxis, got none")
        for k, axis in enumerate(axes):
            if not isinstance(axis, GridAxis):
                raise GridError(f"RegularGrid.axes[{k}]: expected a GridAxis, got {type(axis).__name__}")
        object.__setattr__(self, "axes", axes)

    @property
    def ndim(self) -> int:
        return len(self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(axis.count for axis in self.axes)

    @property
    def steps(self) -> tuple[float, ...]:
        return tuple(axis.step for axis in self.axes)

    def points(self) -> FloatArray:
        """All nodes, shape ``(prod(shape), ndim)``, in the C order of a value table."""
        mesh = np.meshgrid(*(axis.nodes() for axis in self.axes), indexing="ij")
        return np.stack([m.reshape(-1) for m in mesh], axis=1)


# --------------------------------------------------------------------------- #
# Validation and cell location (shared by every interpolant).
# --------------------------------------------------------------------------- #


def _as_queries(grid: RegularGrid, queries: ArrayLike) -> FloatArray:
    q = np.asarray(queries, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != grid.ndim:
        raise GridError(f"queries: expected shape (N, {grid.ndim}), got {q.shape}")
    if not np.isfinite(q).all():
        # A NaN state estimate is a bug upstream; interpolating it would hide it.
        raise GridError("queries: expected finite coordinates, got NaN or inf")
    return q


def _flat_table(values: NDArray[Any], grid: RegularGrid) -> NDArray[Any]:
    """A flat view of the table (no copy for C-contiguous tables, memmaps included)."""
    if values.shape != grid.shape:
        raise GridError(f"values: expected shape {grid.shape} to match the grid, got {values.shape}")
    if not (np.issubdtype(values.dtype, np.floating) or np.issubdtype(values.dtype, np.integer)):
        raise GridError(f"values: expected a real numeric dtype, got {values.dtype}")
    # np.asarray drops the memmap subclass (a view, not a copy) so that takes
    # return plain arrays; reshape(-1) is a view for C-contiguous input and a
    # copy only for other layouts, which tables written by np.save are not.
    return np.asarray(values).reshape(-1)


def _c_strides(shape: tuple[int, ...]) -> tuple[int, ...]:
    """Element strides of a C-ordered array: ``stride_k = prod(shape[k+1:])``."""
    strides = [1] * len(shape)
    for k in range(len(shape) - 2, -1, -1):
        strides[k] = strides[k + 1] * shape[k + 1]
    return tuple(strides)


def _cell_coordinates(axis: GridAxis, x: FloatArray) -> tuple[IntArray, FloatArray, _FlatStep, FloatArray | None]:
    """Cell index ``i``, fraction ``f in [0, 1]``, index step to the upper node and the clamped excess.

    With ``u = (x - start) / step`` (node units):

    * non-periodic: ``u`` is clamped to ``[0, count - 1]`` and
      ``i = min(floor(u), count - 2)`` so the top node is reached with
      ``f = 1`` instead of needing a cell beyond the grid; the step is ``+1``.
    * periodic: ``u`` is reduced modulo ``count`` and ``i = min(floor(u),
      count - 1)`` (the min catches ``mod`` rounding up to exactly ``count``);
      the step is ``+1``, or ``1 - count`` across the seam back to node 0.

    The excess is how far beyond the axis range ``x`` was (axis units, >= 0),
    None on periodic axes, which never clamp.
    """
    u = (x - axis.start) * (1.0 / axis.step)
    if axis.periodic:
        # Wrap in node units (any period, any axis unit).  This is not an
        # angle wrap: angles in (-pi, pi] are vehicle_model.angles.wrap_pi's job.
        u = np.mod(u, axis.count)
        # u >= 0, so truncation is floor and cheaper.
        i = np.minimum(u.astype(np.intp), axis.count - 1)
        step: _FlatStep = np.where(i == axis.count - 1, 1 - axis.count, 1).astype(np.intp)
        excess = None
    else:
        c = np.clip(u, 0.0, axis.count - 1)
        excess = np.abs(u - c) * axis.step
        u = c
        i = np.minimum(u.astype(np.intp), axis.count - 2)
        step = 1
    return i, u - i, step, excess


def _locate_with_excess(
    grid: RegularGrid, q: FloatArray
) -> tuple[IntArray, list[FloatArray], list[_FlatStep], list[FloatArray | None]]:
    """Flat index of each query's cell origin, per-axis fractions, flat steps and clamped excess."""
    strides = _c_strides(grid.shape)
    base: IntArray = np.zeros(q.shape[0], dtype=np.intp)
    fracs: list[FloatArray] = []
    flat_steps: list[_FlatStep] = []
    excess: list[FloatArray | None] = []
    for k, axis in enumerate(grid.axes):
        i, f, step, x = _cell_coordinates(axis, q[:, k])
        base += i * strides[k]
        fracs.append(f)
        flat_steps.append(step * strides[k])
        excess.append(x)
    return base, fracs, flat_steps, excess


def _locate(grid: RegularGrid, q: FloatArray) -> tuple[IntArray, list[FloatArray], list[_FlatStep]]:
    """Flat index of each query's cell origin, per-axis fractions and flat steps."""
    base, fracs, flat_steps, _ = _locate_with_excess(grid, q)
    return base, fracs, flat_steps


# --------------------------------------------------------------------------- #
# Kuhn simplex interpolation.
# --------------------------------------------------------------------------- #


def _kuhn_simplex(base: IntArray, fracs: list[FloatArray], flat_steps: list[_FlatStep]) -> tuple[IntArray, FloatArray]:
    """Any n: argsort the fractions; flat vertex indices and the literal weights ``w_j``, (N, n+1)."""
    n = len(fracs)
    N = base.shape[0]
    F = np.stack(fracs, axis=1)
    S = np.stack([np.broadcast_to(s, (N,)) for s in flat_steps], axis=1)
    order = np.argsort(-F, axis=1, kind="stable")  # p: decreasing fractions
    Fp = np.take_along_axis(F, order, axis=1)
    Sp = np.take_along_axis(S, order, axis=1)
    vertices = np.empty((N, n + 1), dtype=np.intp)
    vertices[:, 0] = base
    np.cumsum(Sp, axis=1, out=vertices[:, 1:])  # v_{j+1} = v_j + e_{p_{j+1}}
    vertices[:, 1:] += base[:, None]
    weights = np.empty((N, n + 1), dtype=np.float64)
    weights[:, 0] = 1.0 - Fp[:, 0]
    weights[:, 1:n] = Fp[:, :-1] - Fp[:, 1:]
    weights[:, n] = Fp[:, n - 1]
    return vertices, weights


def _kuhn_general(
    flat: NDArray[Any], base: IntArray, fracs: list[FloatArray], flat_steps: list[_FlatStep]
) -> FloatArray:
    vertices, weights = _kuhn_simplex(base, fracs, flat_steps)
    out: FloatArray = np.einsum("nj,nj->n", weights, np.take(flat, vertices))
    return out


def kuhn_weights(grid: RegularGrid, queries: ArrayLike) -> tuple[IntArray, FloatArray]:
    """The Kuhn simplex of each query: flat node indices and barycentric weights, both (N, n + 1).

    ``kuhn_interpolate(values, grid, q) == (weights * values.ravel()[indices]).sum(1)``; a
    caller that interpolates many tables at the same points (value iteration's
    transition matrix) computes these once.  Same clamping and wrapping.
    """
    q = _as_queries(grid, queries)
    base, fracs, flat_steps = _locate(grid, q)
    return _kuhn_simplex(base, fracs, flat_steps)


def _kuhn_2d(flat: NDArray[Any], base: IntArray, fracs: list[FloatArray], flat_steps: list[_FlatStep]) -> FloatArray:
    """n = 2 without argsort: the permutation is one comparison.

    ``a = max f``, ``c = min f``; ``v_1 = v_0 + e_argmax``, ``v_2 = v_0 + (1, 1)``;
    ``L = V_0 + a (V_1 - V_0) + c (V_2 - V_1)``.
    """
    f0, f1 = fracs
    s0, s1 = flat_steps
    first0 = f0 >= f1
    a = np.where(first0, f0, f1)
    c = np.where(first0, f1, f0)
    V0 = np.take(flat, base)
    V1 = np.take(flat, base + np.where(first0, s0, s1))
    V2 = np.take(flat, base + s0 + s1)
    out: FloatArray = V0 + a * (V1 - V0) + c * (V2 - V1)
    return out


@dataclass(frozen=True)
class KuhnLocation3:
    """Where N queries fall in a 3-D grid: the four simplex vertices and the sorted fractions.

    ``L = V[v0] + a (V[v1] - V[v0]) + b (V[v2] - V[v1]) + c (V[v3] - V[v2])`` for
    any table on the grid (:meth:`evaluate`), so several tables on one grid
    (the value functions of neighbouring reference speeds) share one location.
    ``excess`` (N, 3) is how far beyond each axis's range the query was
    clamped (axis units; zero on periodic axes and inside the grid).
    """

    vertices: tuple[IntArray, IntArray, IntArray, IntArray]
    a: FloatArray
    b: FloatArray
    c: FloatArray
    excess: FloatArray

    def evaluate(self, flat: NDArray[Any]) -> FloatArray:
        v0, v1, v2, v3 = (np.take(flat, v) for v in self.vertices)
        out: FloatArray = v0 + self.a * (v1 - v0) + self.b * (v2 - v1) + self.c * (v3 - v2)
        return out


@dataclass(frozen=True)
class _Rows3:
    """A 3-D grid's per-axis constants as (3, 1) columns, for row arithmetic on (3, N) queries."""

    start: FloatArray
    inv_step: FloatArray
    step: FloatArray
    upper: FloatArray  # count - 1 (inf on a periodic axis: it wraps instead)
    top_cell: IntArray  # count - 2, or count - 1 on a periodic axis
    strides: IntArray  # (3,)
    periodic: tuple[int, ...]


def _rows3(grid: RegularGrid) -> _Rows3:
    cached = _ROWS3.get(grid)
    if cached is None:
        ax = grid.axes

        def col(v: list[float]) -> FloatArray:
            return np.array(v, dtype=np.float64)[:, None]

        cached = _Rows3(
            start=col([a.start for a in ax]),
            inv_step=col([1.0 / a.step for a in ax]),
            step=col([a.step for a in ax]),
            upper=col([np.inf if a.periodic else a.count - 1.0 for a in ax]),
            top_cell=np.array([[a.count - 1 if a.periodic else a.count - 2] for a in ax], dtype=np.intp),
            strides=np.array(_c_strides(grid.shape), dtype=np.intp),
            periodic=tuple(k for k, a in enumerate(ax) if a.periodic),
        )
        _ROWS3[grid] = cached
    return cached


_ROWS3: dict[RegularGrid, _Rows3] = {}


def kuhn_locate_3d(grid: RegularGrid, queries: ArrayLike, *, axis_major: bool = False) -> KuhnLocation3:
    """The Kuhn simplex of each query in a 3-D grid, for :meth:`KuhnLocation3.evaluate`.

    queries: (N, 3), or (3, N) with ``axis_major`` (each coordinate a
    contiguous row, as the controller's end points come).  The same cells,
    fractions, clamping and wrapping as :func:`_cell_coordinates`, computed
    as whole-row operations on the (3, N) layout (the controller locates 1225
    end points per lookup, where a numpy call's overhead is the cost), with a
    floor in place of ``np.mod`` on the periodic axis.
    """
    if grid.ndim != 3:
        raise GridError(f"kuhn_locate_3d: expected a 3-D grid, got {grid.ndim}-D")
    if axis_major:
        q = np.asarray(queries, dtype=np.float64)
        if q.ndim != 2 or q.shape[0] != 3:
            raise GridError(f"queries: expected shape (3, N), got {q.shape}")
        if not np.isfinite(q).all():
            raise GridError("queries: expected finite coordinates, got NaN or inf")
    else:
        q = _as_queries(grid, queries).T
    g = _rows3(grid)
    u = (q - g.start) * g.inv_step  # node units, (3, N)
    for k in g.periodic:
        count = grid.axes[k].count
        u[k] -= count * np.floor(u[k] * (1.0 / count))
    clamped = np.clip(u, 0.0, g.upper)
    excess = np.abs(u - clamped) * g.step  # zero inside the grid and on the periodic axis
    i = np.minimum(clamped.astype(np.intp), g.top_cell)  # clamped >= 0: truncation is floor
    f = clamped - i
    st = g.strides
    base = i[0] * st[0] + i[1] * st[1] + i[2] * st[2]
    steps = np.empty(i.shape, dtype=np.intp)
    steps[:] = st[:, None]
    for k in g.periodic:  # across the seam the step goes back to node 0
        count = grid.axes[k].count
        steps[k] = np.where(i[k] == count - 1, (1 - count) * st[k], st[k])
    return _kuhn_3d_location(base, [f[0], f[1], f[2]], [steps[0], steps[1], steps[2]], excess.T)


def _kuhn_3d_location(
    base: IntArray, fracs: list[FloatArray], flat_steps: list[_FlatStep], excess: FloatArray
) -> KuhnLocation3:
    """n = 3 without argsort: only the largest and smallest fraction's axes matter.

    With ``a >= b >= c`` the sorted fractions, ``v_1 = v_0 + e_argmax``,
    ``v_3 = v_0 + (1, 1, 1)`` and ``v_2 = v_3 - e_argmin``, so three pairwise
    comparisons select all six orderings;
    ``L = V_0 + a (V_1 - V_0) + b (V_2 - V_1) + c (V_3 - V_2)``.
    """
    f0, f1, f2 = fracs
    s0, s1, s2 = flat_steps
    ge01 = f0 >= f1
    ge02 = f0 >= f2
    ge12 = f1 >= f2
    # argmax: 0 if f0 beats both, else the larger of f1, f2.
    step_max = np.where(ge01 & ge02, s0, np.where(ge12, s1, s2))
    # argmin: 0 if f0 loses to both, else the smaller of f1, f2.
    step_min = np.where(~(ge01 | ge02), s0, np.where(ge12, s2, s1))
    a = np.maximum(np.maximum(f0, f1), f2)
    c = np.minimum(np.minimum(f0, f1), f2)
    b = (f0 + f1 + f2) - a - c
    # numpy's stubs (2.4) widen an intp array plus ``int | IntArray`` to float64; the values stay intp.
    top: IntArray = np.add(base, s0 + s1 + s2, dtype=np.intp)
    v1: IntArray = np.add(base, step_max, dtype=np.intp)
    v2: IntArray = np.subtract(top, step_min, dtype=np.intp)
    return KuhnLocation3((base, v1, v2, top), a, b, c, excess)


def _kuhn_3d(flat: NDArray[Any], base: IntArray, fracs: list[FloatArray], flat_steps: list[_FlatStep]) -> FloatArray:
    return _kuhn_3d_location(base, fracs, flat_steps, np.zeros((base.shape[0], 3))).evaluate(flat)


def kuhn_interpolate(
    values: NDArray[Any], grid: RegularGrid, queries: ArrayLike, *, fast_path: bool = True
) -> FloatArray:
    """Linear interpolation of ``values`` on the Kuhn simplex around each query.

    Args:
        values: table of ``V`` at the grid nodes, shape ``grid.shape``
            (C order); float or integer, read-only memmaps welcome (only the
            queried entries are read).  Its finiteness is not checked: that
            would read the whole table.
        grid: the grid of the table.
        queries: points, shape ``(N, grid.ndim)``, in axis units; must be
            finite.  Non-periodic coordinates are clamped to the axis range
            (see :func:`outside_grid`), periodic ones wrapped.
        fast_path: use the argsort-free evaluation for ``n = 2`` and
            ``n = 3`` (the default); ``False`` forces the general
            ``n``-D path, which the fast paths are tested against.

    Returns:
        ``L(x)`` per query, shape ``(N,)``, float64.  See the module
        docstring for the weights and the error bound
        ``|L - V| <= (M / 8) sum_k h_k^2``.

    Raises:
        GridError: on a table/grid shape mismatch, a bad query shape or a
            non-finite query.
    """
    flat = _flat_table(values, grid)
    q = _as_queries(grid, queries)
    base, fracs, flat_steps = _locate(grid, q)
    if fast_path and grid.ndim == 3:
        return _kuhn_3d(flat, base, fracs, flat_steps)
    if fast_path and grid.ndim == 2:
        return _kuhn_2d(flat, base, fracs, flat_steps)
    return _kuhn_general(flat, base, fracs, flat_steps)


def multilinear_interpolate(values: NDArray[Any], grid: RegularGrid, queries: ArrayLike) -> FloatArray:
    """Standard multilinear interpolation over the ``2^n`` corners of each query's cell.

    ``L(x) = sum_{c in {0,1}^n} V(i + c) prod_k (f_k if c_k else 1 - f_k)``.
    Same clamping/wrapping, arguments and error bound as
    :func:`kuhn_interpolate`; it reads ``2^n`` instead of ``n + 1`` table
    entries per query and is here for comparison.
    """
    flat = _flat_table(values, grid)
    q = _as_queries(grid, queries)
    base, fracs, flat_steps = _locate(grid, q)
    out: FloatArray = np.zeros(q.shape[0], dtype=np.float64)
    for corner in itertools.product((0, 1), repeat=grid.ndim):
        index = base.copy()
        weight = np.ones(q.shape[0], dtype=np.float64)
        for k, upper in enumerate(corner):
            if upper:
                index += flat_steps[k]
                weight *= fracs[k]
            else:
                weight *= 1.0 - fracs[k]
        out += weight * np.take(flat, index)
    return out


def outside_grid(grid: RegularGrid, queries: ArrayLike) -> BoolArray:
    """True for queries that the interpolants clamp: outside ``[start, stop]`` on a non-periodic axis.

    Periodic axes never clamp.  Shape ``(N,)``.
    """
    q = _as_queries(grid, queries)
    outside: BoolArray = np.zeros(q.shape[0], dtype=np.bool_)
    for k, axis in enumerate(grid.axes):
        if not axis.periodic:
            outside |= (q[:, k] < axis.start) | (q[:, k] > axis.stop)
    return outside
