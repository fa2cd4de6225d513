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
from bridge.tomlconfig import FileSection, Finite, key_error, load_toml
from vehicle_model import Circle, CurrentField, Polygon, VehicleState, World

__all__ = [
    "DEFAULT_SCENARIO_FILE",
    "AcousticLossFault",
    "DaemonCrashFault",
    "DvlDropoutFault",
    "Fault",
    "GpsJumpFault",
    "MalformedFramesFault",
    "Scenario",
    "ScenarioVehicle",
    "StuckRudderFault",
    "load_scenario",
]

DEFAULT_SCENARIO_FILE = shipped_file("config", "scenarios", "paper-fig6.toml")
"""The paper's mission: the checkout's ``config/scenarios/paper-fig6.toml``, or the installed copy."""

Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
# TOML has arrays, not tuples: fixed-length lists, strict on the element type.
PointNE = Annotated[list[Finite], Field(min_length=2, max_length=2)]
Pose = Annotated[list[Finite], Field(min_length=3, max_length=3)]
VehicleId = Annotated[int, Field(ge=1, le=15)]
TimeS = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Probability = Annotated[float, Field(ge=0.0, le=1.0)]
MAX_MALFORMED_RATE_HZ = 1000.0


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


# ------------------------------------------------------------------ [[faults]]
# Each kind is one section class, told apart by ``kind``; ``config/scenarios/README.md`` documents
# what each does in the emulator, on the wires and in the channel (autonomy.sim carries them out).


class DvlDropoutFault(FileSection):
    """The vehicle's DVL gives no samples for ``duration_s`` from ``at_s``."""

    kind: Literal["dvl_dropout"]
    vehicle: VehicleId
    at_s: TimeS
    duration_s: Positive


class GpsJumpFault(FileSection):
    """The vehicle's GPS fixes are offset by ``offset_m`` (north, east) while active (fixes come at the surface)."""

    kind: Literal["gps_jump"]
    vehicle: VehicleId
    at_s: TimeS
    duration_s: Positive
    offset_m: PointNE


class AcousticLossFault(FileSection):
    """The channel loses frames that start in the window with ``probability``, on every link."""

    kind: Literal["acoustic_loss"]
    at_s: TimeS
    duration_s: Positive
    probability: Probability


class DaemonCrashFault(FileSection):
    """The vehicle's daemon stops at ``at_s``; a new one starts ``restart_after_s`` later, if given."""

    kind: Literal["daemon_crash"]
    vehicle: VehicleId
    at_s: TimeS
    restart_after_s: Positive | None = None


class StuckRudderFault(FileSection):
    """From ``at_s`` the vehicle's rudder stays at ``angle_deg``, whatever is commanded (starboard positive)."""

    kind: Literal["stuck_rudder"]
    vehicle: VehicleId
    at_s: TimeS
    angle_deg: Annotated[float, Field(ge=-90.0, le=90.0, allow_inf_nan=False)]


Wire = Literal["mavlink", "acoustic"]
_ALL_WIRES: tuple[Wire, ...] = ("mavlink", "acoustic")


class MalformedFramesFault(FileSection):
    """Garbage and corrupted copies of real frames on every vehicle's ``wires``, ``rate_hz`` each way."""

    kind: Literal["malformed_frames"]
    at_s: TimeS
    duration_s: Positive
    rate_hz: Annotated[float, Field(gt=0.0, le=MAX_MALFORMED_RATE_HZ, allow_inf_nan=False)]
    wires: Annotated[list[Wire], Field(min_length=1)] = Field(default_factory=lambda: list(_ALL_WIRES))

    @model_validator(mode="after")
    def _distinct(self) -> MalformedFramesFault:
        if len(set(self.wires)) != len(self.wires):
            raise key_error("wires", f"each wire at most once, got {self.wires}")
        return self


Fault = Annotated[
    DvlDropoutFault | GpsJumpFault | AcousticLossFault | DaemonCrashFault | StuckRudderFault | MalformedFramesFault,
    Field(discriminator="kind"),
]
VEHICLE_FAULTS = (DvlDropoutFault, GpsJumpFault, DaemonCrashFault, StuckRudderFault)
"""The kinds that concern one vehicle (a ``vehicle`` key)."""


def fault_end_s(fault: Fault) -> float:
    """When a fault stops by itself (s): its window's end, a crash's restart; inf for one that lasts."""
    if isinstance(fault, DaemonCrashFault):
        return math.inf if fault.restart_after_s is None else fault.at_s + fault.restart_after_s
    if isinstance(fault, StuckRudderFault):
        return math.inf
    return fault.at_s + fault.duration_s


def _check_faults(faults: list[Fault], ids: list[int], duration_s: float, base_loss: float) -> None:
    """What one entry cannot say of itself: its vehicle exists, it starts in the run, it does not clash."""
    crashes: dict[int, list[tuple[float, float, int]]] = {}
    stuck: dict[int, int] = {}
    for i, f in enumerate(faults):
        where = f"faults.{i}"
        if isinstance(f, VEHICLE_FAULTS) and f.vehicle not in ids:
            raise key_error(f"{where}.vehicle", f"{f.vehicle} is not one of the [[vehicles]] ids {ids}")
        if f.at_s >= duration_s:
            raise key_error(f"{where}.at_s", f"{f.at_s} s is not before the run's end (duration_s = {duration_s})")
        if isinstance(f, AcousticLossFault) and f.probability < base_loss:
            raise key_error(
                f"{where}.probability",
                f"{f.probability} would lower [comms] loss_probability ({base_loss}): an acoustic_loss fault raises it",
            )
        if isinstance(f, DaemonCrashFault):
            for start, end, j in crashes.get(f.vehicle, []):
                if start <= f.at_s < end or f.at_s <= start < fault_end_s(f):
                    raise key_error(
                        f"{where}.at_s",
                        f"vehicle {f.vehicle}'s daemon is already down then (faults.{j}): a crash needs a running one",
                    )
            crashes.setdefault(f.vehicle, []).append((f.at_s, fault_end_s(f), i))
        if isinstance(f, StuckRudderFault):
            if f.vehicle in stuck:
                raise key_error(
                    f"{where}.vehicle",
                    f"vehicle {f.vehicle}'s rudder is already stuck (faults.{stuck[f.vehicle]}): a rudder jams once",
                )
            stuck[f.vehicle] = i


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
    faults: list[Fault] = Field(default_factory=list)
    expect: ExpectSection = ExpectSection()

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        ids = [v.id for v in self.vehicles]
        if len(set(ids)) != len(ids):
            raise ValueError(f"[[vehicles]] ids must be unique, got {ids}")
        for s in self.surfacing:
            if s.vehicle not in ids:
                raise ValueError(f"[[surfacing]] vehicle {s.vehicle} is not one of the [[vehicles]] ids {ids}")
        _check_faults(self.faults, ids, self.duration_s, self.comms.loss_probability)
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
