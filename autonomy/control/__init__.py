"""Control: from the state estimate and a reference to the actuator command.

:class:`RasMpc` is the service's controller; :class:`AsMpc` (the paper's
plain scheme) and the baselines (:mod:`autonomy.control.baselines`) are
selectable by name with :func:`make_controller`, for the benchmark and for
users who want to compare on their own vehicles.
"""

from __future__ import annotations

from collections.abc import Callable

from autonomy.control.config import (
    DEFAULT_CONTROLLERS_FILE,
    DEFAULT_SETTINGS,
    ControllerSettings,
    LosPidConfig,
    MpcConfig,
    NmpcConfig,
    load_controller_settings,
)
from autonomy.control.mpc import AsMpc, CandidateCosts, Controller, CostTerms, RasMpc, Timer, evaluate_candidates
from autonomy.control.path import Path, PathFollower, SpeedSchedule
from autonomy.control.types import (
    NO_CONTEXT,
    ControlContext,
    ControlDecision,
    ControllerName,
    ControlStatus,
    DecisionReason,
    LegReference,
    LoiterReference,
    Reference,
    Relaxation,
)
from autonomy.lookup.tables import LookupTables
from bridge.errors import ConfigError
from vehicle_model import ModelCoefficients

__all__ = [
    "CONTROLLERS",
    "DEFAULT_CONTROLLERS_FILE",
    "DEFAULT_SETTINGS",
    "NO_CONTEXT",
    "AsMpc",
    "CandidateCosts",
    "ControlContext",
    "ControlDecision",
    "ControlStatus",
    "Controller",
    "ControllerName",
    "ControllerSettings",
    "CostTerms",
    "DecisionReason",
    "LegReference",
    "LoiterReference",
    "LosPidConfig",
    "MpcConfig",
    "NmpcConfig",
    "Path",
    "PathFollower",
    "RasMpc",
    "Reference",
    "Relaxation",
    "SpeedSchedule",
    "Timer",
    "evaluate_candidates",
    "load_controller_settings",
    "make_controller",
]

Factory = Callable[[LookupTables, ModelCoefficients, ControllerSettings], Controller]


def _los_pid(t: LookupTables, k: ModelCoefficients, s: ControllerSettings) -> Controller:
    from autonomy.control.baselines.los_pid import LosPid

    return LosPid(k, s.los_pid)


def _nmpc(which: ControllerName) -> Factory:
    def make(t: LookupTables, k: ModelCoefficients, s: ControllerSettings) -> Controller:
        try:
            from autonomy.control.baselines.nmpc import Nmpc
        except ImportError:
            raise ConfigError(f"controller {which.value!r} needs casadi: pip install 'rasauv[bench]'") from None
        return Nmpc(t, k, getattr(s, which.value), name=which)

    return make


CONTROLLERS: dict[ControllerName, Factory] = {
    ControllerName.RAS_MPC: lambda t, k, s: RasMpc(t, s.ras_mpc),
    ControllerName.AS_MPC: lambda t, k, s: AsMpc(t, s.as_mpc),
    ControllerName.LOS_PID: _los_pid,
    ControllerName.NMPC: _nmpc(ControllerName.NMPC),
    ControllerName.NMPC_LONG: _nmpc(ControllerName.NMPC_LONG),
}
"""Every selectable controller; the command line's choices come from here."""


def make_controller(
    name: ControllerName | str,
    tables: LookupTables,
    k: ModelCoefficients,
    settings: ControllerSettings = DEFAULT_SETTINGS,
) -> Controller:
    """A controller by its configuration name, tuned by ``settings``."""
    try:
        key = ControllerName(name)
    except ValueError:
        choices = ", ".join(n.value for n in ControllerName)
        raise ConfigError(f"unknown controller {name!r}; expected one of {choices}") from None
    return CONTROLLERS[key](tables, k, settings)
