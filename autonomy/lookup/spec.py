"""The build spec of a set of look-up tables (TOML), validated at load.

A spec names the vehicle parameter file, the control grid Omega_eps, the
horizon (Delta, m), the initial-velocity bins, the stage-cost weights and the
value-function grids.  Everything the online controller reads is derived from
it and from the vehicle file, and nothing else: the manifest of a built table
records the SHA-256 of both, so a table is never used with another spec or
another vehicle.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import os
from functools import cached_property
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import AfterValidator, BeforeValidator, Field, field_validator, model_validator

from bridge.errors import ConfigError
from bridge.shipped import shipped_file
from bridge.tomlconfig import FileSection, load_toml
from vehicle_model.params import ModelCoefficients
from vehicle_model.trim import straight_run_rpm

__all__ = ["DEFAULT_SPEC_FILE", "TableSpec", "estimated_build_bytes", "file_sha256", "load_spec"]

DEFAULT_SPEC_FILE = shipped_file("tables", "remus100.toml")
"""The default table spec: the checkout's ``tables/remus100.toml``, or the installed copy."""

Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Levels = Annotated[list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=1)]
Axis = Annotated[list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=2)]
"""Levels that are interpolated between (bins) or refined (Omega_eps for Proposition 2): two at least."""


def _strictly_increasing(name: str, values: list[float]) -> list[float]:
    if any(b <= a for a, b in itertools.pairwise(values)):
        raise ValueError(f"{name} must be strictly increasing, got {values}")
    return values


class _Section(FileSection):
    pass


class Controls(_Section):
    """Omega_eps: propeller levels relative to the rate that holds the start speed, absolute rudder levels.

    A candidate's propeller command is ``rpm_factor * n_hold(u0)``, with
    n_hold the straight-run rate of the start speed u0 (of
    ``min_base_speed_mps`` below it, so that a vehicle at rest can start),
    clipped to the propeller's range.  Relative levels give every speed a
    candidate that holds it: a reference speed between absolute levels would
    otherwise be held by dithering between them, with a steady along-track
    error where the thrust that closes it costs more than the error.
    """

    rpm_factor: Axis
    rudder_deg: Axis
    min_base_speed_mps: Positive = 0.5
    later_rpm_factor: Levels | None = None
    later_rudder_deg: Levels | None = None

    @field_validator("rpm_factor", "rudder_deg", "later_rpm_factor", "later_rudder_deg")
    @classmethod
    def _increasing(cls, v: list[float] | None, info: Any) -> list[float] | None:
        return None if v is None else _strictly_increasing(info.field_name, v)

    @field_validator("rpm_factor", "later_rpm_factor")
    @classmethod
    def _positive(cls, v: list[float] | None, info: Any) -> list[float] | None:
        if v is not None and v[0] <= 0.0:
            raise ValueError(f"{info.field_name} levels must be > 0, got {v}")
        return v


class Horizon(_Section):
    delta_s: Positive
    segments: Annotated[int, Field(ge=1, le=3)]
    dt_s: Annotated[float, Field(gt=0.0, le=0.1)]
    samples_per_segment: Annotated[int, Field(ge=1, le=20)]

    @model_validator(mode="after")
    def _whole_steps(self) -> Horizon:
        steps = self.delta_s / self.dt_s
        if abs(steps - round(steps)) > 1e-9 or round(steps) % self.samples_per_segment:
            raise ValueError(
                f"delta_s ({self.delta_s}) must be a whole number of dt_s ({self.dt_s}) steps, "
                f"divisible by samples_per_segment ({self.samples_per_segment})"
            )
        return self

    @property
    def steps_per_segment(self) -> int:
        return round(self.delta_s / self.dt_s)

    @property
    def horizon_s(self) -> float:
        return self.delta_s * self.segments


class Bins(_Section):
    """Initial-velocity bins.

    The sway axis is the sideslip beyond the steady turn's: ``sideslip = v + a r``,
    with ``a`` the ratio -v/r of the vehicle's steady full-rudder turn at the
    nominal speed (from the vehicle model, recorded in the table).  Sway and
    yaw rate move together in every turn, so sheared bins cover the states
    the vehicle visits with a third of the levels a plain v axis needs.
    """

    u_mps: Axis
    sideslip_mps: Axis
    r_radps: Axis
    rudder_deg: Axis

    @field_validator("u_mps", "sideslip_mps", "r_radps", "rudder_deg")
    @classmethod
    def _increasing(cls, v: list[float], info: Any) -> list[float]:
        return _strictly_increasing(info.field_name, v)


class Cost(_Section):
    """Stage-cost weights; thrust is priced against the trim thrust of the reference speed.

    ``nominal_speed_mps`` is the cruise: the stored control cost is relative
    to its trim (re-based online to the trim of any reference speed), and the
    sideslip shear and the loiter value are taken at it.
    """

    q: Annotated[list[NonNegative], Field(min_length=3, max_length=3)]
    r: Annotated[list[NonNegative], Field(min_length=2, max_length=2)]
    nominal_speed_mps: Positive


def _check_axis(v: tuple[float, float, int]) -> tuple[float, float, int]:
    if not v[1] > v[0] or v[2] < 2:
        raise ValueError(f"must be [min, max, count] with max > min and count >= 2, got {list(v)}")
    return v


def _list_to_tuple(v: Any) -> Any:
    return tuple(v) if isinstance(v, list) else v  # TOML has arrays, not tuples


AxisRange = Annotated[tuple[float, float, int], BeforeValidator(_list_to_tuple), AfterValidator(_check_axis)]


class _ValueGrid(_Section):
    """What every value-iteration solve has: the heading grid and the solver's settings."""

    heading_bins: Annotated[int, Field(ge=4)]
    discount: Annotated[float, Field(gt=0.0, lt=1.0)]
    tolerance: Positive
    max_iterations: Annotated[int, Field(ge=1)]


class StraightValue(_ValueGrid):
    """V(e, s, chi) of leg tracking, one table per reference speed (the paper's Remark 2).

    Online, V at a reference speed between two of ``speeds_mps`` is the
    linear blend of their tables; a speed outside them is clamped to the
    nearest and reported.
    """

    cross_track_m: AxisRange
    along_track_m: AxisRange
    speeds_mps: Annotated[list[Positive], Field(min_length=1)]

    @field_validator("speeds_mps")
    @classmethod
    def _increasing(cls, v: list[float], info: Any) -> list[float]:
        return _strictly_increasing(info.field_name, v)


class LoiterValue(_ValueGrid):
    radius_m: Positive
    radial_m: AxisRange


class Value(_Section):
    straight: StraightValue
    loiter: LoiterValue


class Proposition2(_Section):
    refine: Annotated[int, Field(ge=2, le=8)]
    state_scale: Annotated[list[Positive], Field(min_length=8, max_length=8)]
    samples: Annotated[int, Field(ge=10)]


class TableSpec(_Section):
    """A validated table build spec; ``path`` is where it was read from."""

    schema_: Literal[2] = Field(alias="schema")
    name: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
    """A name, not a path: the tables go to ``<name>/`` of the default table directory (store.default_table_dir)."""
    vehicle: str
    controls: Controls
    horizon: Horizon
    bins: Bins
    cost: Cost
    value: Value
    proposition2: Proposition2
    path: Path = Field(exclude=True)

    @property
    def vehicle_path(self) -> Path:
        p = Path(self.vehicle)
        return p if p.is_absolute() else (self.path.parent / p).resolve()

    @cached_property
    def control_grid(self) -> NDArray[np.float64]:
        """Omega_eps as an array (n_controls, 2) of (rpm factor, rudder_rad), rpm-major: the first segment's."""
        return _grid(self.controls.rpm_factor, self.controls.rudder_deg)

    @cached_property
    def later_control_grid(self) -> NDArray[np.float64]:
        """The controls of the segments after the first, (n_later, 2); ``[controls] later_*`` or Omega_eps.

        The default spec holds the speed after the first segment (factor 1 only,
        every rudder level): in closed loop a second speed change adds nothing the
        first segment and V do not (``rasauv bench tables --study``), and it is 4/5
        of the candidates.
        """
        c = self.controls
        return _grid(
            c.later_rpm_factor if c.later_rpm_factor is not None else c.rpm_factor,
            c.later_rudder_deg if c.later_rudder_deg is not None else c.rudder_deg,
        )

    def segment_grids(self) -> list[NDArray[np.float64]]:
        """The control grid of each segment: Omega_eps, then the later grid."""
        return [self.control_grid] + [self.later_control_grid] * (self.horizon.segments - 1)

    def base_rpm(self, u_mps: float, k: ModelCoefficients) -> float:
        """The propeller rate the factors multiply at start speed ``u_mps``: the straight-run rate."""
        return straight_run_rpm(max(u_mps, self.controls.min_base_speed_mps), k)

    def absolute_controls(
        self, base_rpm: float, k: ModelCoefficients, grid: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """A control grid (Omega_eps by default) as (rpm, rudder_rad) for a base rate, clipped to the propeller."""
        g = (self.control_grid if grid is None else grid).copy()
        g[:, 0] = np.clip(g[:, 0] * base_rpm, k.rpm_min, k.rpm_max)
        return g

    @cached_property
    def bin_axes(self) -> tuple[NDArray[np.float64], ...]:
        """The bin levels (u m/s, sideslip m/s, r rad/s, rudder rad)."""
        b = self.bins
        return (np.array(b.u_mps), np.array(b.sideslip_mps), np.array(b.r_radps), np.radians(b.rudder_deg))

    @property
    def bin_shape(self) -> tuple[int, ...]:
        return tuple(len(a) for a in self.bin_axes)

    @property
    def n_candidates(self) -> int:
        return int(np.prod([len(g) for g in self.segment_grids()]))

    def as_dict(self) -> dict[str, Any]:
        return self.model_dump(by_alias=True, mode="json")


def _grid(rpm_factor: list[float], rudder_deg: list[float]) -> NDArray[np.float64]:
    rpm, rud = np.meshgrid(rpm_factor, np.radians(rudder_deg), indexing="ij")
    return np.stack([rpm.ravel(), rud.ravel()], axis=1)


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def load_spec(path: Path | str = DEFAULT_SPEC_FILE) -> TableSpec:
    """Read and validate a table build spec; errors name the file and the key.

    Beyond the schema: the controls and the actual-rudder bins must lie within
    the limits of the vehicle file the spec names (a table of commands the
    vehicle cannot fly is refused, naming the key and the limit), and the
    build must fit in memory.
    """
    path = Path(path).resolve()
    spec = load_toml(path, TableSpec, "table spec", extra={"path": path})
    if not spec.vehicle_path.is_file():
        raise ConfigError(f"{path}: [vehicle] file not found: {spec.vehicle_path}")
    from vehicle_model.params import load_vehicle_params

    _check_limits(path, spec, load_vehicle_params(spec.vehicle_path).coefficients)
    _check_size(path, spec)
    return spec


def _check_limits(path: Path, spec: TableSpec, k: ModelCoefficients) -> None:
    limit_deg = math.degrees(k.rudder_max_rad)
    c = spec.controls
    for key, levels in (
        ("controls.rudder_deg", c.rudder_deg),
        ("controls.later_rudder_deg", c.later_rudder_deg or []),
        ("bins.rudder_deg", spec.bins.rudder_deg),
    ):
        worst = max((abs(v) for v in levels), default=0.0)
        if worst > limit_deg + 1e-9:
            raise ConfigError(
                f"{path}: [{key}] {worst:g} deg is beyond the rudder's limit of {limit_deg:g} deg "
                f"in {spec.vehicle_path} ([rudder] max_deg); the vehicle cannot fly it"
            )
    slowest = straight_run_rpm(c.min_base_speed_mps, k)
    for key, factors in (("controls.rpm_factor", c.rpm_factor), ("controls.later_rpm_factor", c.later_rpm_factor)):
        if factors and max(factors) * slowest > k.rpm_max:
            raise ConfigError(
                f"{path}: [{key}] {max(factors):g} times the holding rate at {c.min_base_speed_mps:g} m/s "
                f"({slowest:.0f} rpm) is beyond the propeller's {k.rpm_max:g} rpm in {spec.vehicle_path} "
                "([propeller] rpm_max): every bin would clip it"
            )


def estimated_build_bytes(spec: TableSpec) -> tuple[int, int]:
    """Peak memory of a build, roughly: (the candidate arrays, the largest value iteration's transitions)."""
    K = spec.n_candidates
    S = spec.horizon.segments * spec.horizon.samples_per_segment
    bins = int(np.prod(spec.bin_shape))
    arrays = bins * K * (S * 3 + 3 + 2) * 4 * 2  # float32, held once as float64 results before the cast
    sv = spec.value.straight
    points = sv.cross_track_m[2] * sv.along_track_m[2] * sv.heading_bins
    transitions = points * len(spec.control_grid) * (4 * 16 + S * 3 * 8)  # sparse weights and the paths
    return int(arrays), int(transitions)


def _check_size(path: Path, spec: TableSpec) -> None:
    arrays, transitions = estimated_build_bytes(spec)
    try:
        have = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # not a POSIX system: no check
        return
    if arrays + transitions > have // 2:
        raise ConfigError(
            f"{path}: building these tables needs about {(arrays + transitions) / 1e9:.1f} GB "
            f"({arrays / 1e9:.1f} GB for {spec.n_candidates} candidates x {int(np.prod(spec.bin_shape))} bins, "
            f"{transitions / 1e9:.1f} GB for the value iteration's grid), more than half this machine's "
            f"{have / 1e9:.1f} GB; use fewer [controls] or [bins] levels, or a coarser [value.straight] grid"
        )
