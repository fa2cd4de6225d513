"""Tuning of every controller: validated settings, and the TOML file that holds them.

Each controller's settings are a frozen :class:`bridge.tomlconfig.Settings`
(validated at construction, a bad value is a ``ConfigError`` naming the field);
a controller file (``config/controllers.toml``) has one optional section per
controller and goes through the project's one TOML loader.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from pydantic import Field, model_validator

from bridge.shipped import shipped_file
from bridge.tomlconfig import Settings, load_toml

__all__ = [
    "DEFAULT_CONTROLLERS_FILE",
    "DEFAULT_SETTINGS",
    "ControllerSettings",
    "LosPidConfig",
    "MpcConfig",
    "NmpcConfig",
    "load_controller_settings",
]

Positive = Annotated[float, Field(gt=0.0)]
NonNegative = Annotated[float, Field(ge=0.0)]


class MpcConfig(Settings):
    """Tuning of the lookup controllers (AS-MPC and RAS-MPC); every default is the benchmark's.

    relax_rho, relax_floor: RAS-MPC's relaxation, every feasible candidate with
    J <= J* + max(rho min(|J*|, median J - J*), floor) is acceptable
    (:func:`autonomy.control.mpc.relaxed_window`); tube_floor_m and tube_sigma
    size the tube beyond the table's own error; obstacle_margin_m is how far
    beyond d_s the obstacle penalty reaches; separation_min_m is the hard
    inter-vehicle limit, separation_soft_m where its penalty starts;
    field_weight prices a metre of the fast-marching travel distance and
    field_heading_weight the heading away from its descent direction;
    near_field_level is the quadratic cost-to-go level z' P z (pose part)
    below which the terminal cost is the near-field quadratic alone (blended
    into V up to 4 times it; 0 turns it off); change_weight prices the
    rudder steps of a candidate (previous command to first, first to second)
    as a fraction of the rudder's range squared; replan_period_s re-plans
    that often besides the tube's trigger (None: every Delta, as the paper).

    The constraints a candidate meets, and how a lookup gives way when none
    meets them all (:class:`autonomy.control.types.Relaxation`, in this order):
    cohesion_max_m bounds the formation error at the horizon's end (or, when
    it is already beyond, its growth to cohesion_slack_m); lag_max_m bounds
    how far behind the reference point it ends (or its growth to
    lag_slack_m); d_s is stepped down through safety_scales to
    safety_floor_m, never below.  separation_min_m round a neighbour's
    predicted position, widened by separation_growth_mps per second of the
    report's age (up to separation_growth_max_s of it), is never given up.  The safe stop prices each candidate
    coasting on for safe_stop_tail_s after its horizon with the current.
    """

    relax_rho: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.01
    relax_floor: NonNegative = 0.0
    tube_floor_m: Positive = 0.5
    tube_sigma: NonNegative = 3.0
    obstacle_margin_m: Positive = 10.0
    obstacle_weight: NonNegative = 500.0
    separation_min_m: Positive = 4.0
    separation_growth_mps: NonNegative = 0.03
    separation_growth_max_s: NonNegative = 60.0
    separation_soft_m: Positive = 8.0
    separation_weight: NonNegative = 200.0
    cohesion_weight: NonNegative = 0.2
    field_weight: NonNegative = 5.0
    field_heading_weight: NonNegative = 20.0
    leg_clear_lookahead_m: Positive = 40.0
    """How far ahead the avoidance policy (autonomy.obstacles.detour.leg_blocked) looks for a blocked leg."""
    near_field_level: NonNegative = 0.3
    change_weight: NonNegative = 0.0
    replan_period_s: Positive | None = None
    cohesion_max_m: Positive = 20.0
    cohesion_slack_m: NonNegative = 2.0
    lag_max_m: Positive = 20.0
    lag_slack_m: NonNegative = 2.0
    safety_scales: Annotated[tuple[Annotated[float, Field(gt=0.0, lt=1.0)], ...], Field(strict=False)] = (
        0.75,
        0.5,
        0.25,
    )  # a TOML array: a list that becomes the tuple
    safety_floor_m: NonNegative = 1.5
    safe_stop_tail_s: Positive = 30.0

    @model_validator(mode="after")
    def _separation_order(self) -> MpcConfig:
        if self.separation_min_m >= self.separation_soft_m:
            raise ValueError(
                f"separation_min_m ({self.separation_min_m}) must be below separation_soft_m "
                f"({self.separation_soft_m}), where the penalty starts"
            )
        return self


class LosPidConfig(Settings):
    """Line of sight with PID heading and PI speed (what ArduSub, MOOS-IvP and DUNE fly)."""

    lookahead_m: Positive = 20.0
    heading_kp: NonNegative = 1.0  # rad rudder per rad heading error
    heading_ki: NonNegative = 0.02  # per s
    heading_kd: NonNegative = 2.0  # rad rudder per rad/s yaw rate
    speed_kp: NonNegative = 400.0  # rpm per m/s
    speed_ki: NonNegative = 40.0  # rpm per m
    along_gain_per_s: NonNegative = 0.05  # m/s of speed correction per m of along-track error
    speed_min_mps: Positive = 0.7
    speed_max_mps: Positive = 2.3
    loiter_radius_m: Positive = 25.0
    loiter_speed_mps: Positive = 1.5

    @model_validator(mode="after")
    def _speed_order(self) -> LosPidConfig:
        if self.speed_min_mps >= self.speed_max_mps:
            raise ValueError(f"speed_min_mps ({self.speed_min_mps}) must be below speed_max_mps ({self.speed_max_mps})")
        return self


class NmpcConfig(Settings):
    """The CasADi/IPOPT baseline.

    segments x segment_s is the horizon (controls piecewise constant on the
    segments); dt_s the RK4 step of the transcription; terminal "value"
    (the lookup tables' V, as the lookup controllers see it) or "quadratic"
    (the LQR cost-to-go of the linearised tracking problem: what a control
    engineer writes without our tables).
    """

    segments: Annotated[int, Field(ge=1, le=20)] = 2
    segment_s: Positive = 2.0
    dt_s: Annotated[float, Field(gt=0.0, le=0.2)] = 0.1
    max_iterations: Annotated[int, Field(ge=1)] = 100
    terminal: str = Field(default="value", pattern="^(value|quadratic)$")

    @model_validator(mode="after")
    def _whole_steps(self) -> NmpcConfig:
        steps = self.segment_s / self.dt_s
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError(f"segment_s ({self.segment_s}) must be a whole number of dt_s ({self.dt_s}) steps")
        return self


class ControllerSettings(Settings):
    """A controller file: one optional section per controller, the defaults elsewhere."""

    # measured in `rasauv bench control` (README): re-planning every 0.5 s and a 1 % relaxation
    ras_mpc: MpcConfig = MpcConfig(replan_period_s=0.5, relax_rho=0.01)
    as_mpc: MpcConfig = MpcConfig()
    los_pid: LosPidConfig = LosPidConfig()
    nmpc: NmpcConfig = NmpcConfig()
    nmpc_long: NmpcConfig = NmpcConfig(segments=8, terminal="quadratic")


DEFAULT_SETTINGS = ControllerSettings()
"""Every controller's defaults (what the benchmark flies)."""


DEFAULT_CONTROLLERS_FILE = shipped_file("config", "controllers.toml")
"""The shipped controller file (``config/controllers.toml``): every section at the defaults, to copy and edit."""


def load_controller_settings(path: Path | str = DEFAULT_CONTROLLERS_FILE) -> ControllerSettings:
    """Read a controller file; errors name the file, the section and the key."""
    return load_toml(Path(path), ControllerSettings, "controller settings")
