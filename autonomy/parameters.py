"""The vehicle's declared parameter set: what an operator may read and tune from a ground station.

Names are MAVLink style (UPPER_SNAKE, at most 16 characters) and grouped by
prefix: ``MPC_`` the lookup controller's weights (defaults: the RAS-MPC of
:data:`autonomy.control.config.DEFAULT_SETTINGS`, what the benchmark flies),
``FORM_`` the formation, ``EKF_`` the estimator, ``RATE_`` the loop rates,
``TEL_`` the telemetry rates towards the ground station (0 turns a message
off), ``FS_`` the failsafe timeouts.  The set is declared here, in the
autonomy, because it names the autonomy's settings; the wire engine
(:mod:`bridge.mavlink.params`) knows nothing of what they mean.

Bounds are what the vehicle can fly, not what the settings' types accept:
a weight may be 0 (the term off) but not 1e9.  Two constraints span two
parameters (``MPC_SEP_MIN_M < MPC_SEP_SOFT_M``); :func:`mpc_config` checks
them when the controller's settings are rebuilt and the vehicle keeps its
previous settings if they fail.
"""

from __future__ import annotations

from collections.abc import Mapping

from pydantic import ValidationError

from autonomy.control.config import DEFAULT_SETTINGS, MpcConfig
from bridge.errors import ConfigError
from bridge.mavlink.params import ParamKind, ParamSpec, ParamValue
from bridge.tomlconfig import format_validation_error

__all__ = ["MPC_FIELDS", "VEHICLE_PARAMETERS", "mpc_config"]

_F = ParamKind.FLOAT
_I = ParamKind.INT
_MPC = DEFAULT_SETTINGS.ras_mpc

MPC_FIELDS: Mapping[str, str] = {
    "MPC_RELAX_RHO": "relax_rho",
    "MPC_RELAX_FLOOR": "relax_floor",
    "MPC_TUBE_FLOOR_M": "tube_floor_m",
    "MPC_TUBE_SIGMA": "tube_sigma",
    "MPC_OBST_MARG_M": "obstacle_margin_m",
    "MPC_OBST_W": "obstacle_weight",
    "MPC_SEP_MIN_M": "separation_min_m",
    "MPC_SEP_SOFT_M": "separation_soft_m",
    "MPC_SEP_W": "separation_weight",
    "MPC_COHESION_W": "cohesion_weight",
    "MPC_FIELD_W": "field_weight",
    "MPC_FIELD_HDG_W": "field_heading_weight",
    "MPC_LEG_LOOK_M": "leg_clear_lookahead_m",
    "MPC_NEAR_LEVEL": "near_field_level",
    "MPC_CHANGE_W": "change_weight",
    "MPC_REPLAN_S": "replan_period_s",
}
"""Parameter name -> :class:`MpcConfig` field."""


def _mpc(name: str, lo: float, hi: float, description: str, unit: str = "") -> ParamSpec:
    value = getattr(_MPC, MPC_FIELDS[name])
    return ParamSpec(name, _F, 0.0 if value is None else float(value), lo, hi, description, unit)


VEHICLE_PARAMETERS: tuple[ParamSpec, ...] = (
    # the lookup controller (RAS-MPC)
    _mpc("MPC_RELAX_RHO", 0.0, 0.5, "relaxation: acceptable J <= J* + rho min(abs(J*), median J - J*)"),
    _mpc("MPC_RELAX_FLOOR", 0.0, 100.0, "relaxation floor: absolute slack on J*"),
    _mpc("MPC_TUBE_FLOOR_M", 0.05, 20.0, "tube radius floor beyond the table's own error", "m"),
    _mpc("MPC_TUBE_SIGMA", 0.0, 10.0, "tube radius in estimator sigmas"),
    _mpc("MPC_OBST_MARG_M", 0.5, 100.0, "how far beyond d_s the obstacle penalty reaches", "m"),
    _mpc("MPC_OBST_W", 0.0, 1.0e5, "obstacle penalty weight"),
    _mpc("MPC_SEP_MIN_M", 0.5, 50.0, "hard inter-vehicle separation (below MPC_SEP_SOFT_M)", "m"),
    _mpc("MPC_SEP_SOFT_M", 1.0, 100.0, "where the separation penalty starts", "m"),
    _mpc("MPC_SEP_W", 0.0, 1.0e5, "separation penalty weight"),
    _mpc("MPC_COHESION_W", 0.0, 100.0, "formation cohesion weight"),
    _mpc("MPC_FIELD_W", 0.0, 1.0e3, "price of a metre of fast-marching travel distance"),
    _mpc("MPC_FIELD_HDG_W", 0.0, 1.0e3, "price of heading away from the field's descent"),
    _mpc("MPC_LEG_LOOK_M", 1.0, 500.0, "look-ahead for a clear leg", "m"),
    _mpc("MPC_NEAR_LEVEL", 0.0, 10.0, "cost-to-go level below which the near-field quadratic rules (0 off)"),
    _mpc("MPC_CHANGE_W", 0.0, 100.0, "price of rudder steps, fraction of the range squared"),
    _mpc("MPC_REPLAN_S", 0.0, 10.0, "re-plan period besides the tube trigger (0: every Delta)", "s"),
    # the formation
    ParamSpec("FORM_DS_M", _F, 4.0, 0.0, 50.0, "safety distance d_s added to every obstacle radius", "m"),
    # the estimator
    ParamSpec("EKF_SIG_BOUND_M", _F, 25.0, 1.0, 500.0, "position sigma above which the estimate is degraded", "m"),
    # loop rates
    ParamSpec("RATE_EKF_HZ", _F, 10.0, 1.0, 100.0, "estimator update rate", "Hz"),
    ParamSpec("RATE_CTRL_HZ", _F, 10.0, 1.0, 50.0, "controller update rate", "Hz"),
    # telemetry to the ground station (0: off)
    ParamSpec("TEL_SYS_HZ", _F, 1.0, 0.0, 10.0, "SYS_STATUS rate", "Hz"),
    ParamSpec("TEL_ATT_HZ", _F, 4.0, 0.0, 50.0, "ATTITUDE rate", "Hz"),
    ParamSpec("TEL_GPOS_HZ", _F, 2.0, 0.0, 50.0, "GLOBAL_POSITION_INT rate", "Hz"),
    ParamSpec("TEL_LPOS_HZ", _F, 2.0, 0.0, 50.0, "LOCAL_POSITION_NED rate", "Hz"),
    ParamSpec("TEL_MCUR_HZ", _F, 1.0, 0.0, 10.0, "MISSION_CURRENT rate", "Hz"),
    ParamSpec("TEL_HOME_HZ", _F, 0.2, 0.0, 10.0, "HOME_POSITION rate", "Hz"),
    ParamSpec("TEL_NVF_HZ", _F, 1.0, 0.0, 10.0, "NAMED_VALUE_FLOAT figures rate", "Hz"),
    # failsafe timeouts
    ParamSpec("FS_BOARD_S", _F, 1.0, 0.1, 30.0, "board link silent this long: abort and surface", "s"),
    ParamSpec("FS_EKF_S", _F, 10.0, 1.0, 300.0, "estimator degraded this long: abort and surface", "s"),
    ParamSpec("FS_ACOUSTIC_S", _F, 120.0, 5.0, 3600.0, "no acoustic message from the fleet this long: recovery", "s"),
    ParamSpec("FS_NO_CTRL_S", _F, 5.0, 0.5, 120.0, "no safe way on this long: a declared safe stop", "s"),
    ParamSpec(
        "FS_GCS_S", _F, 0.0, 0.0, 3600.0, "ground station silent this long while surfaced: recovery (0 off)", "s"
    ),
    ParamSpec("FS_ACTION", _I, 1, 0, 1, "action on a failsafe: 0 report only, 1 abort and surface"),
)
"""The declared set, in the order PARAM_VALUE indexes it (append new parameters at the end)."""


def mpc_config(values: Mapping[str, ParamValue], base: MpcConfig = _MPC) -> MpcConfig:
    """The controller's settings with the ``MPC_`` parameters applied (ConfigError if inconsistent)."""
    fields: dict[str, float | None] = base.model_dump()
    for name, field in MPC_FIELDS.items():
        if name in values:
            fields[field] = float(values[name])
    if fields["replan_period_s"] == 0.0:
        fields["replan_period_s"] = None
    try:
        return MpcConfig.model_validate(fields)
    except ValidationError as exc:
        raise ConfigError(format_validation_error("parameters", "controller settings", exc)) from None
