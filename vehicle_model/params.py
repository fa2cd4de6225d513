"""Vehicle parameters: one TOML file per vehicle, validated at load.

The file holds the coefficients as their source prints them, with the source
named (``[source] reference``).  :func:`load_vehicle_params` validates it and
:meth:`VehicleParams.coefficients` derives, once, the numbers the equations of
motion use, in our sign convention: a positive rudder angle turns the vehicle to
starboard (r > 0, heading increases).  Prestero (2001) uses the opposite sign
for delta_r, so ``rudder_sign = "prestero"`` negates his rudder coefficients
here and nowhere else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from functools import cached_property
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, model_validator

from bridge.errors import ConfigError
from bridge.shipped import shipped_file
from bridge.tomlconfig import FileSection, load_toml

__all__ = [
    "DEFAULT_VEHICLE_FILE",
    "ModelCoefficients",
    "RudderSign",
    "VehicleParams",
    "load_vehicle_params",
]

DEFAULT_VEHICLE_FILE = shipped_file("config", "vehicles", "remus100.toml")
"""The REMUS 100 of the paper: the checkout's ``config/vehicles/remus100.toml``, or the installed copy."""

Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]


class RudderSign(StrEnum):
    """Which way a positive rudder coefficient in the file turns the vehicle."""

    PRESTERO = "prestero"  # positive delta_r turns to port
    STARBOARD_POSITIVE = "starboard_positive"  # ours


class _Section(FileSection):
    pass


class Source(_Section):
    reference: str = Field(min_length=1)
    rudder_sign: RudderSign = Field(strict=False)  # the file has its name as a string


class RigidBody(_Section):
    mass_kg: Positive
    izz_kgm2: Positive
    x_g_m: Finite = 0.0


class Hydrodynamics(_Section):
    """Horizontal-plane coefficients, named as in Prestero (2001), ch. 4."""

    X_uu: Finite
    X_udot: Finite
    X_vr: Finite
    X_rr: Finite
    Y_vv: Finite
    Y_rr: Finite
    Y_vdot: Finite
    Y_rdot: Finite
    Y_uv: Finite
    Y_ur: Finite
    Y_uu_delta: Finite
    N_vv: Finite
    N_rr: Finite
    N_vdot: Finite
    N_rdot: Finite
    N_uv: Finite
    N_ur: Finite
    N_uu_delta: Finite


class Propeller(_Section):
    thrust_ref_n: Positive
    rpm_ref: Positive
    rpm_min: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
    rpm_max: Positive
    time_constant_s: Positive


class Rudder(_Section):
    max_deg: Annotated[float, Field(gt=0.0, lt=90.0)]
    rate_max_dps: Positive
    time_constant_s: Positive


@dataclass(frozen=True)
class ModelCoefficients:
    """The numbers the equations of motion use, in our sign convention.

    Mass matrix (Prestero eq. 3.x, horizontal plane, added mass included)::

        M = [[m - X_udot, 0,              0              ],
             [0,          m - Y_vdot,     m x_g - Y_rdot ],
             [0,          m x_g - N_vdot, Izz - N_rdot   ]]

    Sway and yaw are coupled through M; ``minv_*`` is the inverse of the lower
    2x2 block, precomputed so a derivative evaluation is a few multiply-adds.
    """

    m_surge_kg: float
    minv_vv: float
    minv_vr: float
    minv_rv: float
    minv_rr: float
    # forces and moments, including the rigid-body Coriolis terms
    X_uu: float
    X_vr_total: float  # X_vr + m
    X_rr_total: float  # X_rr + m x_g
    Y_vv: float
    Y_rr: float
    Y_ur_total: float  # Y_ur - m
    Y_uv: float
    Y_uu_delta: float  # starboard-positive rudder
    N_vv: float
    N_rr: float
    N_ur_total: float  # N_ur - m x_g
    N_uv: float
    N_uu_delta: float  # starboard-positive rudder
    # actuators
    thrust_ref_n: float
    rpm_ref: float
    rpm_min: float
    rpm_max: float
    rpm_time_constant_s: float
    rudder_max_rad: float
    rudder_rate_max_radps: float
    rudder_time_constant_s: float

    @property
    def coast_drag_per_m(self) -> float:
        """a = -X_uu / (m - X_udot) (1/m): how fast surge decays with the propeller stopped, u' = -a u |u|."""
        return -self.X_uu / self.m_surge_kg


class VehicleParams(_Section):
    """A validated vehicle parameter file (see ``config/vehicles/remus100.toml``)."""

    schema_: Literal[1] = Field(alias="schema")
    name: str = Field(min_length=1)
    source: Source
    rigid_body: RigidBody
    hydrodynamics: Hydrodynamics
    propeller: Propeller
    rudder: Rudder

    @model_validator(mode="after")
    def _damping_opposes_motion(self) -> VehicleParams:
        """The quadratic damping must dissipate: with X_u|u|, Y_v|v| or N_r|r| of the wrong sign the
        model gains energy from its own motion and runs away (a flipped sign overflows in seconds)."""
        h = self.hydrodynamics
        wrong = [name for name in ("X_uu", "Y_vv", "N_rr") if not getattr(h, name) < 0.0]
        if wrong:
            raise ValueError(
                f"[hydrodynamics] {', '.join(wrong)} must be negative (quadratic damping opposes the motion); "
                f"got {', '.join(f'{n} = {getattr(h, n)}' for n in wrong)}: a vehicle that would accelerate itself"
            )
        return self

    @cached_property
    def coefficients(self) -> ModelCoefficients:
        rb, h, p, ru = self.rigid_body, self.hydrodynamics, self.propeller, self.rudder
        m, xg = rb.mass_kg, rb.x_g_m
        sign = -1.0 if self.source.rudder_sign is RudderSign.PRESTERO else 1.0
        a, b = m - h.Y_vdot, m * xg - h.Y_rdot
        c, d = m * xg - h.N_vdot, rb.izz_kgm2 - h.N_rdot
        det = a * d - b * c
        if det <= 0.0 or m - h.X_udot <= 0.0:
            raise ConfigError(
                f"vehicle '{self.name}': the mass matrix (with added mass) is not positive "
                f"definite (surge {m - h.X_udot:.3g} kg, sway-yaw determinant {det:.3g}); "
                "check the signs of X_udot, Y_vdot, Y_rdot, N_vdot, N_rdot"
            )
        return ModelCoefficients(
            m_surge_kg=m - h.X_udot,
            minv_vv=d / det,
            minv_vr=-b / det,
            minv_rv=-c / det,
            minv_rr=a / det,
            X_uu=h.X_uu,
            X_vr_total=h.X_vr + m,
            X_rr_total=h.X_rr + m * xg,
            Y_vv=h.Y_vv,
            Y_rr=h.Y_rr,
            Y_ur_total=h.Y_ur - m,
            Y_uv=h.Y_uv,
            Y_uu_delta=sign * h.Y_uu_delta,
            N_vv=h.N_vv,
            N_rr=h.N_rr,
            N_ur_total=h.N_ur - m * xg,
            N_uv=h.N_uv,
            N_uu_delta=sign * h.N_uu_delta,
            thrust_ref_n=p.thrust_ref_n,
            rpm_ref=p.rpm_ref,
            rpm_min=p.rpm_min,
            rpm_max=p.rpm_max,
            rpm_time_constant_s=p.time_constant_s,
            rudder_max_rad=math.radians(ru.max_deg),
            rudder_rate_max_radps=math.radians(ru.rate_max_dps),
            rudder_time_constant_s=ru.time_constant_s,
        )


def load_vehicle_params(path: Path | str = DEFAULT_VEHICLE_FILE) -> VehicleParams:
    """Read and validate a vehicle parameter file.

    Raises :class:`ConfigError` naming the file and every bad key (unknown keys
    are errors, not ignored) with what was expected.
    """
    path = Path(path)
    params = load_toml(path, VehicleParams, "vehicle parameter file")
    if params.propeller.rpm_min >= params.propeller.rpm_max:
        raise ConfigError(
            f"{path}: [propeller] rpm_min ({params.propeller.rpm_min}) must be below "
            f"rpm_max ({params.propeller.rpm_max})"
        )
    _ = params.coefficients  # surfaces a non-physical mass matrix now, not mid-mission
    return params
