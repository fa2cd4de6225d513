"""Water current: uniform, plus an optional slowly varying part.

    V_c(x, y, t) = Rot(omega t + phase) [c_N, c_E]' + G [x, y]'

with Rot a rotation of the horizontal vector (a tidal current turning with
period 2 pi / omega) and G a constant spatial gradient (shear), in 1/s.  The
current enters the kinematics as eta_dot = R(psi) nu_r + V_c (Fossen 2011,
sec. 10.3); the kinetic equations stay those of the water-relative velocity.
That is exact for a constant uniform current and a good approximation when the
field changes slowly along the vehicle's path (|G| << 1/s, long periods), which
the validation below keeps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bridge.errors import ConfigError

__all__ = ["CurrentField"]

# Beyond this the current field changes too fast along a vehicle's path for the
# relative-velocity model (no current-acceleration terms) to hold.
_MAX_GRADIENT_PER_S = 0.01


@dataclass(frozen=True)
class CurrentField:
    """A water-current field in the local NED frame (m/s)."""

    north_mps: float = 0.0
    east_mps: float = 0.0
    gradient_per_s: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 0.0), (0.0, 0.0))
    tidal_period_s: float = 0.0  # 0: the uniform part does not rotate
    tidal_phase_rad: float = 0.0

    def __post_init__(self) -> None:
        values = [
            self.north_mps,
            self.east_mps,
            self.tidal_period_s,
            self.tidal_phase_rad,
            *self.gradient_per_s[0],
            *self.gradient_per_s[1],
        ]
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(f"current: every value must be finite, got {self}")
        if self.tidal_period_s < 0.0:
            raise ConfigError(f"current: tidal_period_s must be >= 0 (0 disables), got {self.tidal_period_s}")
        if max(abs(g) for row in self.gradient_per_s for g in row) > _MAX_GRADIENT_PER_S:
            raise ConfigError(
                f"current: gradient_per_s entries must be within +-{_MAX_GRADIENT_PER_S} 1/s "
                f"(a slowly varying field), got {self.gradient_per_s}"
            )

    @cached_property
    def is_uniform(self) -> bool:
        """True when the field is the same everywhere and at all times.

        Cached: the integrator asks four times a physics step, and the field is immutable.
        """
        return self.tidal_period_s == 0.0 and not any(g for row in self.gradient_per_s for g in row)

    def velocity_ne(
        self, x_m: ArrayLike, y_m: ArrayLike, t_s: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Current (north, east) in m/s at positions (x_m, y_m) and time t_s."""
        x = np.asarray(x_m, dtype=np.float64)
        y = np.asarray(y_m, dtype=np.float64)
        cn, ce = self.uniform_at(t_s)
        (gnx, gny), (gex, gey) = self.gradient_per_s
        return cn + gnx * x + gny * y, ce + gex * x + gey * y

    def velocity_ne_at(self, x_m: float, y_m: float, t_s: float) -> tuple[float, float]:
        """:meth:`velocity_ne` at one position, on floats (the per-step path of one vehicle)."""
        cn, ce = self.uniform_at(t_s)
        (gnx, gny), (gex, gey) = self.gradient_per_s
        return cn + gnx * x_m + gny * y_m, ce + gex * x_m + gey * y_m

    def uniform_at(self, t_s: float) -> tuple[float, float]:
        """The uniform (position-independent) part at time t_s."""
        if self.tidal_period_s == 0.0:
            return self.north_mps, self.east_mps
        a = 2.0 * math.pi * t_s / self.tidal_period_s + self.tidal_phase_rad
        c, s = math.cos(a), math.sin(a)
        return c * self.north_mps - s * self.east_mps, s * self.north_mps + c * self.east_mps
