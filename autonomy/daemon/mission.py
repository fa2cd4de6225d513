"""What one vehicle's daemon flies: its mission file, or the path a ground station uploaded over it.

The mission file is a scenario (``config/scenarios/README.md``) named by the
daemon config's ``[mission] file``; of it the daemon takes what a vehicle
knows before it dives (the origin, the path and its speed, the formation and
its safety distance, the scheduled surfacings, the range finder's reach, its
own start pose) and ignores the sea (obstacles, current, ``[expect]``: the
vehicle finds out for itself).  Loading checks that the file and the config
describe one fleet: the same vehicle ids (each vehicle counts the formation's
slots over them) and the same acoustic link figures (each sizes its TDMA slot
by them); a mismatch is a :class:`~bridge.errors.ConfigError` naming both.

A ground station may upload another path before the mission starts (MAVLink's
mission protocol, :mod:`bridge.mavlink.mission`): it replaces the file's
waypoints, the rest of the mission stays the file's (an upload carries points,
not a formation).  It is kept in the state directory (``uploaded-path.json``,
written atomically and fsync'ed) so that a restarted daemon flies it too, as
an autopilot keeps its uploaded mission over a reboot; a clear removes it
(back to the file's path).  A damaged upload file, or one for another origin
(the mission file changed since), is reported and ignored, never fatal.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from autonomy.control.config import ControllerSettings
from autonomy.daemon.config import DaemonConfig
from autonomy.daemon.files import read_state_file, replace_file
from autonomy.daemon.state import MissionSnapshot
from autonomy.formation import Pattern
from autonomy.lookup.tables import LookupTables
from autonomy.scenario import load_scenario
from autonomy.vehicle import VehicleSetup
from bridge.acoustic.messages import FormationPattern
from bridge.errors import ConfigError
from bridge.mavlink.mission import Mission
from bridge.tomlconfig import Finite, format_validation_error
from vehicle_model import VehicleParams

__all__ = ["UPLOAD_FILE", "DaemonMission", "clear_upload", "load_mission", "load_upload", "save_upload"]

UPLOAD_FILE = "uploaded-path.json"
_UPLOAD_SCHEMA_VERSION = 1
_SAME_M = 1e-3
"""Waypoints within a millimetre are the same mission's (the snapshot's JSON keeps them exactly)."""
_SAME_DEG = 1e-9


@dataclass(frozen=True)
class DaemonMission:
    """One vehicle's mission, as the daemon flies it (positions NED metres from the origin).

    ``start`` is this vehicle's launch pose (north m, east m, heading rad);
    ``surfacings`` the scheduled (mission time s, vehicle id) surfacings;
    ``source`` says where the path came from, for people.
    """

    name: str
    source: str
    origin_lat_deg: float
    origin_lon_deg: float
    waypoints_ne_m: tuple[tuple[float, float], ...]
    depths_m: tuple[float, ...]
    speed_mps: float
    pattern: Pattern
    spacing_m: float
    safety_distance_m: float
    start: tuple[float, float, float]
    surfacings: tuple[tuple[float, int], ...]
    range_finder_m: float

    @property
    def length_m(self) -> float:
        """The path's length along its straight legs (m)."""
        points = self.waypoints_ne_m
        return sum(math.dist(a, b) for a, b in itertools.pairwise(points))

    def describe(self) -> str:
        return (
            f"{self.name} ({self.source}): {len(self.waypoints_ne_m)} waypoints, {self.length_m:.0f} m "
            f"at {self.speed_mps:g} m/s, {self.pattern.value} {self.spacing_m:g} m apart"
        )

    def with_path(
        self, waypoints_ne_m: tuple[tuple[float, float], ...], depths_m: tuple[float, ...], source: str
    ) -> DaemonMission:
        """The same mission over another path (an upload)."""
        return replace(self, waypoints_ne_m=waypoints_ne_m, depths_m=depths_m, source=source)

    def setup(
        self,
        vehicle_id: int,
        fleet_ids: tuple[int, ...],
        params: VehicleParams,
        tables: LookupTables,
        controller_settings: ControllerSettings,
        acoustic_bitrate_bps: float,
    ) -> VehicleSetup:
        """The vehicle loop's setup for this mission (as the simulator's ``_setup`` builds it from a scenario)."""
        return VehicleSetup(
            vehicle_id=vehicle_id,
            fleet_ids=tuple(sorted(fleet_ids)),
            params=params,
            tables=tables,
            origin_lat_deg=self.origin_lat_deg,
            origin_lon_deg=self.origin_lon_deg,
            waypoints_ne_m=self.waypoints_ne_m,
            speed_mps=self.speed_mps,
            pattern=self.pattern,
            spacing_m=self.spacing_m,
            safety_distance_m=self.safety_distance_m,
            start=self.start,
            surfacings=self.surfacings,
            controller_settings=controller_settings,
            acoustic_bitrate_bps=acoustic_bitrate_bps,
            range_finder_m=self.range_finder_m,
        )

    def mismatch(self, snap: MissionSnapshot) -> str | None:
        """Why ``snap`` is not of this mission (None: it is): another origin, path, speed or pattern."""
        if (
            abs(snap.origin_lat_deg - self.origin_lat_deg) > _SAME_DEG
            or abs(snap.origin_lon_deg - self.origin_lon_deg) > _SAME_DEG
        ):
            return (
                f"its origin {snap.origin_lat_deg:.7f}, {snap.origin_lon_deg:.7f} is not the mission's "
                f"{self.origin_lat_deg:.7f}, {self.origin_lon_deg:.7f}"
            )
        ours, theirs = self.waypoints_ne_m, snap.waypoints_ne_m
        if len(ours) != len(theirs) or any(math.dist(a, b) > _SAME_M for a, b in zip(ours, theirs, strict=True)):
            return f"its path of {len(theirs)} waypoints is not the mission's ({self.source}, {len(ours)} waypoints)"
        if abs(snap.speed_mps - self.speed_mps) > 1e-9:
            return f"its speed {snap.speed_mps:g} m/s is not the mission's {self.speed_mps:g} m/s"
        if snap.mission_pattern is not FormationPattern[self.pattern.name]:
            return f"its pattern {snap.mission_pattern.name.lower()} is not the mission's {self.pattern.value}"
        return None


def load_mission(config: DaemonConfig) -> DaemonMission:
    """The mission of ``config``'s ``[mission] file``, checked against the config (ConfigError names both)."""
    path = config.mission_path
    scenario = load_scenario(path)
    ids = sorted(v.id for v in scenario.vehicles)
    if config.vehicle_id not in ids:
        raise ConfigError(
            f"{path}: [[vehicles]] has no vehicle {config.vehicle_id} (the vehicle_id of {config.path}); ids: {ids}"
        )
    if sorted(config.fleet_ids) != ids:
        raise ConfigError(
            f"{config.path}: [fleet_ids] {sorted(config.fleet_ids)} differ from the [[vehicles]] ids {ids} of the "
            f"mission {path}: every vehicle must count the same formation slots"
        )
    acoustic, comms = config.acoustic, scenario.comms
    for key, ours, theirs in (
        ("bitrate_bps", acoustic.bitrate_bps, comms.bitrate_bps),
        ("frame_bytes", acoustic.frame_bytes, comms.frame_bytes),
        ("max_range_m", acoustic.max_range_m, comms.max_range_m),
    ):
        if ours != theirs:
            raise ConfigError(
                f"{config.path}: [acoustic.{key}] {ours:g} differs from [comms] {key} {theirs:g} of the mission "
                f"{path}: the TDMA slots would not match the fleet's"
            )
    north, east, heading_deg = scenario.vehicle(config.vehicle_id).start
    return DaemonMission(
        name=scenario.name,
        source=f"mission file {path}",
        origin_lat_deg=scenario.origin.lat_deg,
        origin_lon_deg=scenario.origin.lon_deg,
        waypoints_ne_m=tuple((float(w[0]), float(w[1])) for w in scenario.path.waypoints),
        depths_m=(),
        speed_mps=scenario.path.speed_mps,
        pattern=Pattern(scenario.formation.pattern),
        spacing_m=scenario.formation.spacing_m,
        safety_distance_m=scenario.formation.safety_distance_m,
        start=(north, east, math.radians(heading_deg)),
        surfacings=tuple(sorted((s.at_s, s.vehicle) for s in scenario.surfacing)),
        range_finder_m=scenario.range_finder.range_m,
    )


# ------------------------------------------------------------------ an uploaded path, kept over restarts


class _UploadFile(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False)

    schema_version: int
    vehicle_id: Annotated[int, Field(ge=1, le=15)]
    uploaded_utc: datetime
    origin_lat_deg: Annotated[float, Field(ge=-90.0, le=90.0)]
    origin_lon_deg: Annotated[float, Field(ge=-180.0, le=180.0)]
    waypoints_ne_m: Annotated[tuple[tuple[Finite, Finite], ...], Field(min_length=2)]
    depths_m: tuple[Annotated[float, Field(ge=0.0)], ...]


def _upload_source(uploaded_utc: datetime) -> str:
    return f"uploaded by the ground station {uploaded_utc.astimezone(UTC):%Y-%m-%d %H:%M:%SZ}"


def save_upload(state_dir: Path, vehicle_id: int, mission: DaemonMission, uploaded: Mission) -> DaemonMission:
    """Keep an accepted upload (durably) and return ``mission`` over its path; OSError is the caller's."""
    now = datetime.now(UTC)
    record = {
        "schema_version": _UPLOAD_SCHEMA_VERSION,
        "vehicle_id": vehicle_id,
        "uploaded_utc": now.isoformat(timespec="seconds").replace("+00:00", "Z"),
        "origin_lat_deg": mission.origin_lat_deg,
        "origin_lon_deg": mission.origin_lon_deg,
        "waypoints_ne_m": [[float(n), float(e)] for n, e in uploaded.waypoints_ned_m],
        "depths_m": [max(0.0, float(d)) for d in uploaded.depths_m],
    }
    state_dir.mkdir(parents=True, exist_ok=True)
    replace_file(state_dir / UPLOAD_FILE, json.dumps(record, indent=1).encode() + b"\n", durable=True)
    return mission.with_path(
        tuple((float(n), float(e)) for n, e in uploaded.waypoints_ned_m),
        tuple(max(0.0, float(d)) for d in uploaded.depths_m),
        _upload_source(now),
    )


def load_upload(state_dir: Path, vehicle_id: int, mission: DaemonMission) -> DaemonMission | None:
    """``mission`` over the path kept in ``state_dir`` (None: no upload kept); ConfigError for a bad file.

    A file of another vehicle or for another origin is refused (ConfigError naming the field):
    the daemon then flies the mission file's path and says why.
    """
    path = state_dir / UPLOAD_FILE
    data = read_state_file(path, "the uploaded path")
    if data is None:
        return None
    try:
        raw = json.loads(data)
        version = raw.get("schema_version") if isinstance(raw, dict) else None
        if version != _UPLOAD_SCHEMA_VERSION:
            raise ConfigError(f"{path}: [schema_version] expected {_UPLOAD_SCHEMA_VERSION}, got {version!r}")
        upload = _UploadFile.model_validate_json(data)
    except ValueError as exc:
        if isinstance(exc, ConfigError):
            raise
        if isinstance(exc, ValidationError):
            raise ConfigError(format_validation_error(path, "uploaded path", exc)) from None
        raise ConfigError(f"{path}: not valid JSON ({exc}): a damaged uploaded path") from None
    if upload.vehicle_id != vehicle_id:
        raise ConfigError(f"{path}: [vehicle_id] expected {vehicle_id} (this vehicle), got {upload.vehicle_id}")
    if (
        abs(upload.origin_lat_deg - mission.origin_lat_deg) > _SAME_DEG
        or abs(upload.origin_lon_deg - mission.origin_lon_deg) > _SAME_DEG
    ):
        raise ConfigError(
            f"{path}: [origin_lat_deg, origin_lon_deg] {upload.origin_lat_deg}, {upload.origin_lon_deg} is not the "
            f"origin of {mission.source} ({mission.origin_lat_deg}, {mission.origin_lon_deg}): the mission file "
            "changed since the upload"
        )
    if upload.depths_m and len(upload.depths_m) != len(upload.waypoints_ne_m):
        raise ConfigError(f"{path}: [depths_m] expected one per waypoint ({len(upload.waypoints_ne_m)}) or none")
    return mission.with_path(upload.waypoints_ne_m, upload.depths_m, _upload_source(upload.uploaded_utc))


def clear_upload(state_dir: Path) -> bool:
    """Forget the kept upload (a ground station's clear); True if there was one."""
    try:
        (state_dir / UPLOAD_FILE).unlink()
    except FileNotFoundError:
        return False
    return True
