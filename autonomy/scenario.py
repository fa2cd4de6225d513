"""Scenario files (schema 1, ``config/scenarios/README.md``): loaded and validated once.

A scenario fully describes a simulated mission.  Loading checks every key
against the schema (an unknown key is an error naming it, a wrong type or
value names the key and what was expected), and the result is frozen.  The
helpers turn its sea into the plant's objects (:meth:`Scenario.world`,
:meth:`Scenario.current`); the emulator and the simulator build on those.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, model_validator

from bridge.errors import ConfigError
from bridge.shipped import shipped_file
from bridge.tomlconfig import FileSection, load_toml
from vehicle_model import Circle, CurrentField, Polygon, VehicleState, World

__all__ = [
    "DEFAULT_SCENARIO_FILE",
    "Scenario",
    "ScenarioVehicle",
    "load_scenario",
]

DEFAULT_SCENARIO_FILE = shipped_file("config", "scenarios", "paper-fig6.toml")
"""The paper's mission: the checkout's ``config/scenarios/paper-fig6.toml``, or the installed copy."""

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
# TOML has arrays, not tuples: fixed-length lists, strict on the element type.
PointNE = Annotated[list[Finite], Field(min_length=2, max_length=2)]
Pose = Annotated[list[Finite], Field(min_length=3, max_length=3)]


class Origin(FileSection):
    lat_deg: Annotated[float, Field(ge=-90.0, le=90.0)]
    lon_deg: Annotated[float, Field(ge=-180.0, le=180.0)]


class PathSection(FileSection):
    waypoints: Annotated[list[PointNE], Field(min_length=2)]
    speed_mps: Positive


class FormationSection(FileSection):
    pattern: Literal["triangle", "transversal_line", "longitudinal_line"]
    spacing_m: Positive
    safety_distance_m: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]


class CurrentSection(FileSection):
    north_mps: Finite = 0.0
    east_mps: Finite = 0.0


class RangeFinderSection(FileSection):
    range_m: Positive = 60.0
    sweep_deg: Annotated[float, Field(ge=0.0, le=180.0)] = 60.0


class CommsSection(FileSection):
    bitrate_bps: Positive = 80.0
    frame_bytes: Annotated[int, Field(ge=8, le=4096)] = 32
    max_range_m: Positive = 1500.0
    loss_probability: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0


class ScenarioVehicle(FileSection):
    id: Annotated[int, Field(ge=1, le=15)]
    start: Pose
    """(north m, east m, heading deg)."""

    def initial_state(self) -> VehicleState:
        n, e, heading_deg = self.start
        return VehicleState(x_m=n, y_m=e, psi_rad=math.radians(heading_deg))


class CircleObstacleSection(FileSection):
    kind: Literal["circle"]
    center: PointNE
    radius_m: Positive


class PolygonObstacleSection(FileSection):
    kind: Literal["polygon"]
    vertices: Annotated[list[PointNE], Field(min_length=3)]


class SurfacingSection(FileSection):
    at_s: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
    vehicle: Annotated[int, Field(ge=1, le=15)]


Mode = Literal["LOITER", "A", "B", "C", "D", "RECOVERY", "ABORT"]


class ExpectSection(FileSection):
    reach_goal: bool | None = None
    mode_subsequence: list[Mode] | None = None
    min_clearance_m: Annotated[float, Field(ge=0.0)] | None = None


class Scenario(FileSection):
    schema_: Literal[1] = Field(alias="schema")
    name: str
    description: str = ""
    seed: int
    duration_s: Positive
    origin: Origin
    path: PathSection
    formation: FormationSection
    current: CurrentSection = CurrentSection()
    range_finder: RangeFinderSection = RangeFinderSection()
    comms: CommsSection = CommsSection()
    vehicles: Annotated[list[ScenarioVehicle], Field(min_length=1)]
    obstacles: list[Annotated[CircleObstacleSection | PolygonObstacleSection, Field(discriminator="kind")]] = Field(
        default_factory=list
    )
    surfacing: list[SurfacingSection] = Field(default_factory=list)
    expect: ExpectSection = ExpectSection()

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        ids = [v.id for v in self.vehicles]
        if len(set(ids)) != len(ids):
            raise ValueError(f"[[vehicles]] ids must be unique, got {ids}")
        for s in self.surfacing:
            if s.vehicle not in ids:
                raise ValueError(f"[[surfacing]] vehicle {s.vehicle} is not one of the [[vehicles]] ids {ids}")
        return self

    def vehicle(self, vehicle_id: int) -> ScenarioVehicle:
        for v in self.vehicles:
            if v.id == vehicle_id:
                return v
        ids = [v.id for v in self.vehicles]
        raise ConfigError(f"scenario {self.name}: no vehicle with id {vehicle_id} (ids: {ids})")

    def world(self) -> World:
        """The obstacles as the plant sees them (the autonomy only through its range finder)."""
        shapes: list[Circle | Polygon] = []
        for o in self.obstacles:
            if isinstance(o, CircleObstacleSection):
                shapes.append(Circle((o.center[0], o.center[1]), o.radius_m))
            else:
                shapes.append(Polygon(tuple((v[0], v[1]) for v in o.vertices)))
        return World(tuple(shapes))

    def current_field(self) -> CurrentField:
        return CurrentField(north_mps=self.current.north_mps, east_mps=self.current.east_mps)


def load_scenario(path: Path | str = DEFAULT_SCENARIO_FILE) -> Scenario:
    """Read and validate a scenario file; a ConfigError names the file and the key."""
    return load_toml(Path(path), Scenario, "scenario")
