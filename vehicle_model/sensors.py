"""Emulated sensors: measurement models, noise, and ways to fail.

Each sensor has a rate, noise figures and its own seeded
``numpy.random.Generator``; the emulator decides when a sample is due and
hands the sensor the true state.  Faults are declared, not random surprises:
a :class:`SensorFault` makes a sensor drop out, stick at its last value or
carry a bias over a time window, and ``dropout_probability`` loses single
samples at random (a DVL losing bottom lock for a ping, a GPS fix not made).
Each sensor counts what its faults did (:attr:`Dvl.fault_counts`: the samples
each declared fault dropped, repeated or offset), for the simulator's record.

Default noise figures are those of the class of sensor a REMUS 100 carries
(a 1.2 MHz DVL, a MEMS AHRS, a small GPS receiver on the surface), chosen
round and documented so that the estimator's tuning has something honest to
match.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import pymap3d
from numpy.typing import NDArray

from bridge.angles import wrap_pi
from bridge.errors import ConfigError
from bridge.records import AhrsFrame, DvlFrame, GpsFrame, RangeFrame
from vehicle_model.hulls import HullsNow, hull_range_m
from vehicle_model.state import PSI, R, U, V, X, Y
from vehicle_model.world import World

__all__ = [
    "Ahrs",
    "AhrsConfig",
    "Dvl",
    "DvlConfig",
    "FaultKind",
    "Gps",
    "GpsConfig",
    "RangeFinder",
    "RangeFinderConfig",
    "SensorFault",
    "dvl_ground_velocity",
    "sweep_bearing_rad",
]


class FaultKind(StrEnum):
    DROPOUT = "dropout"  # no samples at all
    STUCK = "stuck"  # the last good value, repeated
    BIAS = "bias"  # a constant offset on every component


@dataclass(frozen=True)
class SensorFault:
    """A fault active for start_s <= t < end_s."""

    kind: FaultKind
    start_s: float
    end_s: float = math.inf
    bias: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not self.end_s > self.start_s:
            raise ConfigError(f"sensor fault: end_s ({self.end_s}) must be after start_s ({self.start_s})")
        if self.kind is FaultKind.BIAS and not self.bias:
            raise ConfigError("sensor fault: a bias fault needs 'bias' values, one per component")

    def active(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.end_s


def _check_rate(name: str, rate_hz: float) -> None:
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ConfigError(f"{name}: rate_hz must be a positive number, got {rate_hz}")


def _check_probability(name: str, p: float) -> None:
    if not 0.0 <= p <= 1.0:
        raise ConfigError(f"{name}: dropout_probability must be in [0, 1], got {p}")


class _FaultFilter:
    """Applies declared faults and random dropout to a sensor's measurement vector."""

    def __init__(
        self,
        name: str,
        n_components: int,
        faults: tuple[SensorFault, ...],
        dropout_probability: float,
        rng: np.random.Generator,
    ) -> None:
        for f in faults:
            if f.kind is FaultKind.BIAS and len(f.bias) != n_components:
                raise ConfigError(f"{name}: a bias fault needs {n_components} value(s), got {len(f.bias)}")
        _check_probability(name, dropout_probability)
        self._faults = faults
        self._p = dropout_probability
        self._rng = rng
        self._last: NDArray[np.float64] | None = None
        self.dropped = 0
        self.affected: Counter[SensorFault] = Counter()
        """Samples each declared fault changed: dropped, repeated (stuck) or offset (bias)."""

    def __call__(self, t_s: float, z: NDArray[np.float64]) -> NDArray[np.float64] | None:
        if not self._faults and self._p == 0.0:  # a healthy sensor (the usual case): nothing to draw or check
            self._last = z
            return z
        # Draw the dropout coin on every sample, faulted or not, so that a fault
        # window does not shift the random stream of the rest of the run.
        lost = self._p > 0.0 and self._rng.random() < self._p
        active = [f for f in self._faults if f.active(t_s)]
        dropouts = [f for f in active if f.kind is FaultKind.DROPOUT]
        if lost or dropouts:
            self.dropped += 1
            self.affected.update(dropouts)
            return None
        stuck = [f for f in active if f.kind is FaultKind.STUCK]
        if stuck and self._last is not None:
            self.affected.update(stuck)
            return self._last
        for f in active:
            if f.kind is FaultKind.BIAS:
                z = z + np.asarray(f.bias)
                self.affected[f] += 1
        self._last = z
        return z


class _Sensor:
    """What every sensor reports of its faults (the simulator's record of what a declared fault did)."""

    _faults: _FaultFilter

    @property
    def samples_dropped(self) -> int:
        """Samples lost so far, to a dropout fault or at random."""
        return self._faults.dropped

    @property
    def fault_counts(self) -> Mapping[SensorFault, int]:
        """Samples each of the config's faults changed so far: dropped, repeated (stuck) or offset (bias)."""
        return self._faults.affected


# ---------------------------------------------------------------- DVL


def dvl_ground_velocity(state: NDArray[np.float64], current_n_mps: float, current_e_mps: float) -> tuple[float, float]:
    """Velocity over ground in the body frame: nu_r + R(psi)' V_c (m/s)."""
    c, s = math.cos(state[PSI]), math.sin(state[PSI])
    u_g = state[U] + c * current_n_mps + s * current_e_mps
    v_g = state[V] - s * current_n_mps + c * current_e_mps
    return float(u_g), float(v_g)


@dataclass(frozen=True)
class DvlConfig:
    rate_hz: float = 2.0
    noise_mps: float = 0.01  # 1-sigma per axis; ~0.3 % of cruise speed plus a few mm/s
    dropout_probability: float = 0.0
    faults: tuple[SensorFault, ...] = ()

    def __post_init__(self) -> None:
        _check_rate("dvl", self.rate_hz)
        if self.noise_mps < 0.0:
            raise ConfigError(f"dvl: noise_mps must be >= 0, got {self.noise_mps}")


class Dvl(_Sensor):
    def __init__(self, config: DvlConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._faults = _FaultFilter("dvl", 2, config.faults, config.dropout_probability, rng)

    def sample(self, t_s: float, state: NDArray[np.float64], current_ne_mps: tuple[float, float]) -> DvlFrame | None:
        u_g, v_g = dvl_ground_velocity(state, *current_ne_mps)
        z = np.array([u_g, v_g]) + self._rng.normal(0.0, self.config.noise_mps, 2)
        out = self._faults(t_s, z)
        return None if out is None else DvlFrame(t_s, float(out[0]), float(out[1]))


# ---------------------------------------------------------------- AHRS


@dataclass(frozen=True)
class AhrsConfig:
    """Heading = psi + b + w; b is a first-order Gauss-Markov bias (slow drift)."""

    rate_hz: float = 10.0
    heading_noise_rad: float = math.radians(0.5)
    yaw_rate_noise_radps: float = math.radians(0.2)
    # stationary standard deviation of the drift: a calibrated AHRS (an uncalibrated MEMS one is
    # nearer 1 deg, which alone costs 1.7 % of distance in dead reckoning)
    bias_std_rad: float = math.radians(0.25)
    bias_time_constant_s: float = 600.0
    dropout_probability: float = 0.0
    faults: tuple[SensorFault, ...] = ()

    def __post_init__(self) -> None:
        _check_rate("ahrs", self.rate_hz)
        if self.bias_time_constant_s <= 0.0:
            raise ConfigError(f"ahrs: bias_time_constant_s must be > 0, got {self.bias_time_constant_s}")


class Ahrs(_Sensor):
    def __init__(self, config: AhrsConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._faults = _FaultFilter("ahrs", 2, config.faults, config.dropout_probability, rng)
        self.bias_rad = float(rng.normal(0.0, config.bias_std_rad))
        self._t_last: float | None = None

    def _advance_bias(self, t_s: float) -> None:
        if self._t_last is not None and t_s > self._t_last:
            a = math.exp(-(t_s - self._t_last) / self.config.bias_time_constant_s)
            self.bias_rad = a * self.bias_rad + math.sqrt(1.0 - a * a) * float(
                self._rng.normal(0.0, self.config.bias_std_rad)
            )
        self._t_last = t_s

    def sample(self, t_s: float, state: NDArray[np.float64]) -> AhrsFrame | None:
        self._advance_bias(t_s)
        c = self.config
        z = np.array(
            [
                state[PSI] + self.bias_rad + self._rng.normal(0.0, c.heading_noise_rad),
                state[R] + self._rng.normal(0.0, c.yaw_rate_noise_radps),
            ]
        )
        out = self._faults(t_s, z)
        return None if out is None else AhrsFrame(t_s, float(wrap_pi(out[0])), float(out[1]))


# ---------------------------------------------------------------- GPS


@dataclass(frozen=True)
class GpsConfig:
    rate_hz: float = 1.0
    noise_m: float = 2.0  # 1-sigma per horizontal axis
    dropout_probability: float = 0.0
    faults: tuple[SensorFault, ...] = ()

    def __post_init__(self) -> None:
        _check_rate("gps", self.rate_hz)


class Gps(_Sensor):
    """Fixes in WGS-84 about a geodetic origin; the emulator only asks while surfaced."""

    def __init__(
        self, config: GpsConfig, origin_lat_deg: float, origin_lon_deg: float, rng: np.random.Generator
    ) -> None:
        if not (-90.0 <= origin_lat_deg <= 90.0 and -180.0 <= origin_lon_deg <= 180.0):
            raise ConfigError(
                f"gps: origin must be lat in [-90, 90], lon in [-180, 180], got ({origin_lat_deg}, {origin_lon_deg})"
            )
        self.config = config
        self.origin = (origin_lat_deg, origin_lon_deg)
        self._rng = rng
        self._faults = _FaultFilter("gps", 2, config.faults, config.dropout_probability, rng)

    def sample(self, t_s: float, state: NDArray[np.float64]) -> GpsFrame | None:
        z = np.array([state[X], state[Y]]) + self._rng.normal(0.0, self.config.noise_m, 2)
        out = self._faults(t_s, z)
        if out is None:
            return None
        lat, lon, _ = pymap3d.ned2geodetic(float(out[0]), float(out[1]), 0.0, self.origin[0], self.origin[1], 0.0)
        return GpsFrame(t_s, float(lat), float(lon), self.config.noise_m)


# ---------------------------------------------------------------- range finder


def sweep_bearing_rad(t_s: float, sweep_max_rad: float, sweep_rate_radps: float) -> float:
    """Beam bearing relative to the bow: a triangle wave over [-max, +max].

    At t = 0 the beam points ahead and moves to starboard.
    """
    if sweep_max_rad == 0.0:
        return 0.0
    s = (sweep_rate_radps * t_s + sweep_max_rad) % (4.0 * sweep_max_rad)
    return -sweep_max_rad + s if s <= 2.0 * sweep_max_rad else 3.0 * sweep_max_rad - s


@dataclass(frozen=True)
class RangeFinderConfig:
    rate_hz: float = 20.0
    range_m: float = 60.0
    sweep_max_rad: float = math.radians(60.0)
    sweep_rate_radps: float = math.radians(90.0)
    noise_m: float = 0.1
    dropout_probability: float = 0.0
    faults: tuple[SensorFault, ...] = ()
    beam_rad: float = math.radians(3.0)
    """The beam's horizontal width, in which a hull echoes (:mod:`vehicle_model.hulls`); rocks meet its axis."""

    def __post_init__(self) -> None:
        _check_rate("range_finder", self.rate_hz)
        if not 0.0 <= self.beam_rad < math.pi / 2.0:
            raise ConfigError(f"range_finder: beam must be in [0, 90) deg, got {math.degrees(self.beam_rad)}")
        if not self.range_m > 0.0:
            raise ConfigError(f"range_finder: range_m must be > 0, got {self.range_m}")
        if not 0.0 <= self.sweep_max_rad <= math.pi:
            raise ConfigError(f"range_finder: sweep must be in [0, 180] deg, got {math.degrees(self.sweep_max_rad)}")
        if self.sweep_rate_radps <= 0.0 and self.sweep_max_rad > 0.0:
            raise ConfigError(f"range_finder: sweep_rate must be > 0, got {self.sweep_rate_radps}")


class RangeFinder(_Sensor):
    """A single beam sweeping about the bow; returns the nearest echo: an obstacle's surface or another hull.

    ``hulls``: where the other vehicles in this one's water column are now
    (None: it is alone, or the emulator does not know).
    """

    def __init__(
        self, config: RangeFinderConfig, world: World, rng: np.random.Generator, hulls: HullsNow | None = None
    ) -> None:
        self.config = config
        self.world = world
        self.hulls = hulls
        self._rng = rng
        self._faults = _FaultFilter("range_finder", 1, config.faults, config.dropout_probability, rng)

    def sample(self, t_s: float, state: NDArray[np.float64]) -> RangeFrame | None:
        c = self.config
        rel = sweep_bearing_rad(t_s, c.sweep_max_rad, c.sweep_rate_radps)
        bearing = float(state[PSI] + rel)
        hit = self.world.ray_cast_one_m(float(state[X]), float(state[Y]), bearing, c.range_m)
        if self.hulls is not None:
            hit = min(hit, hull_range_m(float(state[X]), float(state[Y]), bearing, self.hulls(), c.beam_rad / 2.0))
        noise = float(self._rng.normal(0.0, c.noise_m))
        out = self._faults(t_s, np.array([hit + noise]))
        if out is None:
            return None
        r = float(out[0])
        in_range = math.isfinite(r) and r <= c.range_m
        return RangeFrame(t_s, rel, max(r, 0.0) if in_range else None, c.range_m)
