"""The online side of the tables: what the controller reads each step.

:class:`LookupTables` opens a verified table directory (memory-mapped) and
offers the two reads of the AS-MPC step:

- :meth:`LookupTables.candidates`: every control sequence's trajectory from
  the estimated state, placed in the world: the velocity bins interpolated on
  their Kuhn simplex (n + 1 = 5 bins read), then rotated, translated and
  drifted by the estimated current (:func:`autonomy.lookup.transform.place_cloud`);
- :class:`ValueTable`: V between grid points (Proposition 3), plus the
  out-of-grid penalty the value iteration used, so both agree on the edge.

Nothing here allocates per candidate in Python; a step is a handful of
vectorised array operations over all K candidates.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from autonomy.lookup.attainable import sideslip_mps
from autonomy.lookup.bins import BinGrid
from autonomy.lookup.interpolate import RegularGrid, kuhn_interpolate, kuhn_locate_3d
from autonomy.lookup.spec import DEFAULT_SPEC_FILE, TableSpec, load_spec
from autonomy.lookup.store import StaleTableError, StoredTable, default_table_dir, open_table_dir
from autonomy.lookup.transform import place_cloud
from autonomy.lookup.value import loiter_grid, out_of_grid_penalty, straight_grid
from vehicle_model import ModelCoefficients, load_vehicle_params

__all__ = [
    "BodyCloud",
    "CandidateSet",
    "LookupTables",
    "SpeedBlend",
    "StraightValues",
    "ValueTable",
    "ensure_tables",
    "speed_blend",
]


@dataclass(frozen=True)
class BodyCloud:
    """All K candidates from one velocity, in the body frame of the start (before placement).

    pose: (S, 3, K) x forward, y to starboard (m), heading change (rad) at the
    tables' ``sample_times_s``; velocity: (3, K) end (u, v, r);
    control_cost: (K,) int (tau - tau_trim)' R (tau - tau_trim) dt at the
    nominal speed's trim; thrust_integral: (K,) int (tau_u - tau_trim) dt (N s),
    to re-base it; first_command, last_command: (K, 2) (rpm, rudder rad) of
    the first and the last segment (the propeller levels are relative to the
    start speed's straight-run rate, so these depend on the velocity);
    clamped: the velocity was outside the bins and was clamped.
    """

    pose: NDArray[np.float64]
    velocity: NDArray[np.float64]
    control_cost: NDArray[np.float64]
    thrust_integral: NDArray[np.float64]
    first_command: NDArray[np.float64]
    last_command: NDArray[np.float64]
    clamped: bool


@dataclass(frozen=True)
class CandidateSet:
    """All K candidates from one state.

    pose: (S, 3, K) world x, y (m), heading (rad, unwrapped) at ``sample_times_s`` (S,);
    velocity: (3, K) end (u, v, r); control_cost: (K,); first_command: (K, 2) (rpm, rudder_rad);
    clamped: the state was outside the velocity bins and was clamped to their edge.
    """

    pose: NDArray[np.float64]
    velocity: NDArray[np.float64]
    control_cost: NDArray[np.float64]
    first_command: NDArray[np.float64]
    sample_times_s: NDArray[np.float64]
    clamped: bool


@dataclass(frozen=True)
class ValueTable:
    """V on a grid, with the stage-cost weights and horizon its out-of-grid penalty uses."""

    grid: RegularGrid
    values: NDArray[Any]
    weights: NDArray[np.float64]
    penalty_horizon_s: float
    discount_per_delta: float

    def __call__(self, z: ArrayLike) -> NDArray[np.float64]:
        """V at reference-frame states z (N, n)."""
        q = np.asarray(z, dtype=np.float64)
        out: NDArray[np.float64] = kuhn_interpolate(self.values, self.grid, q) + out_of_grid_penalty(
            self.grid, q, self.weights, self.penalty_horizon_s
        )
        return out


@dataclass(frozen=True)
class SpeedBlend:
    """Which of the tabulated reference speeds serve ``speed_mps``: lower and upper index, upper's weight.

    ``requested_mps`` outside the tabulated range is clamped to its edge
    (``clamped``), so V and the trim are those of the nearest covered speed.
    """

    lower: int
    upper: int
    upper_weight: float
    speed_mps: float
    requested_mps: float

    @property
    def clamped(self) -> bool:
        return self.speed_mps != self.requested_mps


def speed_blend(speeds_mps: NDArray[np.float64] | list[float], speed_mps: float) -> SpeedBlend:
    """Linear interpolation weights of ``speed_mps`` among increasing ``speeds_mps``, clamped at the ends."""
    levels = [float(v) for v in speeds_mps]
    s = min(max(speed_mps, levels[0]), levels[-1])
    if len(levels) == 1:
        return SpeedBlend(0, 0, 0.0, s, speed_mps)
    j = min(bisect.bisect_right(levels, s) - 1, len(levels) - 2)
    w = (s - levels[j]) / (levels[j + 1] - levels[j])
    if w == 0.0:
        return SpeedBlend(j, j, 0.0, s, speed_mps)
    if w == 1.0:
        return SpeedBlend(j + 1, j + 1, 0.0, s, speed_mps)
    return SpeedBlend(j, j + 1, w, s, speed_mps)


@dataclass(frozen=True)
class StraightValues:
    """V(e, s, chi) of leg tracking for each tabulated reference speed, and the near-field quadratics.

    ``values``: (n_speeds, n_e, n_s, n_chi); ``near_field``: (n_speeds, 8, 8),
    the P of :func:`autonomy.lookup.near_field.tracking_cost_to_go` at each speed.
    """

    grid: RegularGrid
    values: NDArray[Any]
    speeds_mps: NDArray[np.float64]
    near_field: NDArray[np.float64]
    weights: NDArray[np.float64]
    penalty_horizon_s: float
    discount_per_delta: float
    flat: NDArray[Any] = field(init=False, repr=False, compare=False)
    """One row per speed: a flat view of each table (no copy of the memory map)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "flat", np.asarray(self.values).reshape(len(self.speeds_mps), -1))

    def blend(self, speed_mps: float) -> SpeedBlend:
        return speed_blend(self.speeds_mps, speed_mps)

    def table(self, index: int) -> ValueTable:
        """The value table of one tabulated speed."""
        return ValueTable(self.grid, self.values[index], self.weights, self.penalty_horizon_s, self.discount_per_delta)

    def __call__(self, z: ArrayLike, blend: SpeedBlend, *, axis_major: bool = False) -> NDArray[np.float64]:
        """V at path-frame states z (N, 3), or (3, N) with ``axis_major``, for the reference speed of
        ``blend``, out-of-grid penalty included."""
        loc = kuhn_locate_3d(self.grid, z, axis_major=axis_major)
        v = loc.evaluate(self.flat[blend.lower])
        if blend.upper_weight:
            v += blend.upper_weight * (loc.evaluate(self.flat[blend.upper]) - v)
        # the out-of-grid penalty of :func:`out_of_grid_penalty`, from the clamping the location did
        v += (loc.excess * loc.excess) @ (self.weights * self.penalty_horizon_s)
        return v

    def near_field_at(self, blend: SpeedBlend) -> NDArray[np.float64]:
        """P (8, 8) at the reference speed of ``blend`` (linear in speed between the tabulated ones)."""
        P = self.near_field[blend.lower]
        if blend.upper_weight:
            P = P + blend.upper_weight * (self.near_field[blend.upper] - P)
        return np.asarray(P)


class LookupTables:
    """A verified, memory-mapped table directory."""

    def __init__(self, stored: StoredTable, spec: TableSpec) -> None:
        a = stored.arrays
        self.spec = spec
        self.coefficients: ModelCoefficients = load_vehicle_params(spec.vehicle_path).coefficients
        """The vehicle the tables were built for (the manifest's checksum covers its file)."""
        self.manifest = stored.manifest
        self.directory = stored.directory
        self.controls: NDArray[np.float64] = np.asarray(a["controls"])
        self.sequences: NDArray[np.int32] = np.asarray(a["sequences"])
        self.sample_times_s: NDArray[np.float64] = np.asarray(a["sample_times"])
        self.later_controls: NDArray[np.float64] = np.asarray(a["later_controls"])
        self._first = self.controls[self.sequences[:, 0]]  # (K, 2) (rpm factor, rudder rad)
        last = self.later_controls if self.sequences.shape[1] > 1 else self.controls
        self._last = last[self.sequences[:, -1]]
        self._rpm_base = np.asarray(a["rpm_base"], dtype=np.float64).reshape(-1)
        self.bin_axes = spec.bin_axes
        self._bins = BinGrid(spec.bin_axes)
        self.sideslip_per_yaw_rate_m = float(a["sideslip_per_yaw_rate"][0])
        """a of the sheared sway bins: sideslip = v + a r (m)."""
        self.position_error_m = float(a["position_error_m"][0])
        """How far a true trajectory may lie from the table's, in metres, before any disturbance.

        The largest end-position Hausdorff distance to the 4x finer control grid
        (Proposition 2, positions only) plus the RMS velocity-bin interpolation
        error: the floor of the RAS-MPC tube.
        """
        nb = len(self.bin_axes)
        # Plain-ndarray views of the maps (memmap's own indexing costs more than the
        # read), bins flattened, one row per bin: a read is n + 1 rows and a matvec.
        self._pose_shape = a["pose"].shape[nb:]
        self._pose = np.asarray(a["pose"]).reshape(-1, int(np.prod(self._pose_shape)))
        self._velocity = np.asarray(a["velocity"]).reshape(-1, 3 * a["velocity"].shape[-1])
        n_k = a["control_cost"].shape[-1]
        self._cost = np.concatenate(
            [np.asarray(a["control_cost"]).reshape(-1, n_k), np.asarray(a["thrust_integral"]).reshape(-1, n_k)],
            axis=1,
        )
        pose = self._pose.reshape(-1, *self._pose_shape)
        # read once at open (the whole map), so no control step pays for it
        self.max_reach_m = float(np.sqrt(np.max(pose[:, :, 0, :] ** 2 + pose[:, :, 1, :] ** 2)))
        """The farthest any candidate's sample gets from its start, over all bins (m)."""
        q_along, q_cross, q_heading = spec.cost.q
        sv, lv = spec.value.straight, spec.value.loiter
        horizon = spec.horizon.delta_s
        self.straight_values = StraightValues(
            straight_grid(sv.cross_track_m, sv.along_track_m, sv.heading_bins),
            a["v_straight"],
            np.asarray(a["straight_speeds"], dtype=np.float64),
            np.asarray(a["near_field"], dtype=np.float64),
            np.array([q_cross, q_along, q_heading]),
            horizon / (1.0 - sv.discount),
            sv.discount,
        )
        self.loiter_value = ValueTable(
            loiter_grid(lv.radial_m, lv.heading_bins),
            a["v_loiter"],
            np.array([q_cross, q_heading]),
            horizon / (1.0 - lv.discount),
            lv.discount,
        )

    @classmethod
    def open(
        cls,
        directory: Path | str | None = None,
        spec: TableSpec | Path | str = DEFAULT_SPEC_FILE,
        check_sums: bool = True,
    ) -> LookupTables:
        """The verified tables of ``spec`` in ``directory`` (None: :func:`default_table_dir`); never builds.

        Missing or stale tables are a :class:`~autonomy.lookup.store.TableError`
        that names the command building them there.
        """
        s = spec if isinstance(spec, TableSpec) else load_spec(spec)
        where = Path(directory) if directory is not None else default_table_dir(s)
        return cls(open_table_dir(where, s, check_sums=check_sums), s)

    @property
    def n_candidates(self) -> int:
        return int(self.sequences.shape[0])

    @property
    def delta_s(self) -> float:
        return float(self.spec.horizon.delta_s)

    @property
    def horizon_s(self) -> float:
        return float(self.sample_times_s[-1])

    @property
    def nominal_speed_mps(self) -> float:
        return float(self.spec.cost.nominal_speed_mps)

    @property
    def straight_value(self) -> ValueTable:
        """V of leg tracking at the nominal speed (the tabulated speed nearest it)."""
        speeds = self.straight_values.speeds_mps
        return self.straight_values.table(int(np.argmin(np.abs(speeds - self.nominal_speed_mps))))

    @property
    def proposition2_measured(self) -> float:
        """Largest measured Hausdorff distance over the bins, in the spec's scaled norm."""
        return float(self.manifest["proposition2"]["measured_max"])

    def body_cloud(self, u_mps: float, v_mps: float, r_radps: float, rudder_rad: float) -> BodyCloud:
        """Every candidate from this velocity and actual rudder, interpolated between bins (start body frame)."""
        w_mps = sideslip_mps(v_mps, r_radps, self.sideslip_per_yaw_rate_m)
        sx = self._bins.simplex((u_mps, w_mps, r_radps, rudder_rad))
        # in the tables' float32: half the time of a float64 product, and 2e-7 m from it
        w = sx.weight.astype(np.float32)
        idx = sx.flat_index
        pose = (w @ self._pose[idx]).reshape(self._pose_shape).astype(np.float64)
        velocity = (w @ self._velocity[idx]).reshape(3, -1).astype(np.float64)
        cost = (w @ self._cost[idx]).astype(np.float64)
        n_k = velocity.shape[1]
        base = float(sx.weight @ self._rpm_base[idx])
        return BodyCloud(
            pose,
            velocity,
            cost[:n_k],
            cost[n_k:],
            self._commands(self._first, base),
            self._commands(self._last, base),
            sx.clamped,
        )

    def _commands(self, relative: NDArray[np.float64], base_rpm: float) -> NDArray[np.float64]:
        # the build's rule, so a candidate's command online is the one its trajectory was built with
        return self.spec.absolute_controls(base_rpm, self.coefficients, relative)

    def candidates(
        self,
        x_m: float,
        y_m: float,
        psi_rad: float,
        u_mps: float,
        v_mps: float,
        r_radps: float,
        rudder_rad: float,
        current_ne_mps: tuple[float, float] = (0.0, 0.0),
    ) -> CandidateSet:
        """Every candidate trajectory from the given state, in the world frame (control cost at the nominal trim)."""
        b = self.body_cloud(u_mps, v_mps, r_radps, rudder_rad)
        pose = place_cloud(b.pose, x_m, y_m, psi_rad, self.sample_times_s, current_ne_mps)
        return CandidateSet(pose, b.velocity, b.control_cost, b.first_command, self.sample_times_s, b.clamped)


def ensure_tables(
    spec_path: Path | str = DEFAULT_SPEC_FILE,
    directory: Path | None = None,
    jobs: int = 2,
    progress: bool = True,
) -> LookupTables:
    """Open the tables of a spec, building them first (once, with a progress bar) if absent.

    A table that exists but fails verification is rebuilt only when it is
    stale (another spec or vehicle file); a damaged one is an error, so a
    corrupted disk is seen, not papered over.
    """
    from autonomy.lookup.build import build_tables

    spec = load_spec(spec_path)
    directory = directory if directory is not None else default_table_dir(spec)
    if not (directory / "manifest.json").is_file():
        build_tables(spec, directory, jobs=jobs, progress=progress)
    try:
        return LookupTables.open(directory, spec)
    except StaleTableError:
        build_tables(spec, directory, jobs=jobs, progress=progress)
        return LookupTables.open(directory, spec)
