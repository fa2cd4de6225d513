"""The mission state a restarted daemon resumes from: one JSON file, written atomically, read defensively.

systemd restarts a daemon that crashed or hung (``Restart=on-failure``, the
watchdog); the vehicle is then mid-mission, underwater, with a fleet that
kept going.  What it must not forget is what the loop cannot get back from
its sensors or its neighbours within a TDMA cycle: the mission (path,
origin, speed, the pattern it was flown in), the automaton's state and the
decision sequence it followed, the virtual point's progress, the obstacles
it mapped and the surfacings still to come.  :class:`MissionSnapshot` holds
exactly that, as plain JSON-able values (the ids and names of
:class:`~bridge.records.MissionMode` and
:class:`~bridge.acoustic.messages.FormationPattern`, the map's
:class:`~autonomy.obstacles.map.MappedObstacle` records).

Writing (:func:`save_snapshot`), the loop calls it every tick:

- only when the content changed: the file on disk is read back and
  compared, without the two times (when it was written) and with the
  progress to within ``progress_resolution_m`` (the virtual point moves every
  tick; a metre of it is re-measured from the vehicle's position on resume
  anyway).  Comparing with the file, not with a copy in memory, holds no
  state and is right after a restart too; the file is a few kB in the page
  cache;
- atomically: a temporary file in the same directory, written, flushed and
  fsync'ed, then ``os.replace``'d over the old one, then the directory
  fsync'ed so the rename itself survives a power cut.  A crash at any point
  leaves either the old snapshot or the new one, never a mixture; a
  temporary file left by a crash is never read, and the next write removes it;
- never a file that would not load: the record is validated as the loader
  validates it before it is written (an :class:`~bridge.errors.InputError`
  naming the field: a bug in the caller).  An ``OSError`` (disk full, the
  directory gone) is the caller's to count; nothing is half-written.

Reading (:func:`load_snapshot`): None when there is none; a
:class:`~bridge.errors.ConfigError` naming the file and the field for one
that is corrupt, truncated, of another schema version or another vehicle's.
The daemon then logs it and starts fresh: a bad snapshot never stops it.
"""

from __future__ import annotations

import contextlib
import json
import math
from dataclasses import dataclass, fields
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator

from autonomy.daemon.files import read_state_file, replace_file
from autonomy.obstacles.map import MappedObstacle
from bridge.acoustic.messages import FormationPattern
from bridge.errors import ConfigError, InputError
from bridge.records import MissionMode
from bridge.tomlconfig import Finite, format_validation_error

__all__ = [
    "SNAPSHOT_FILE",
    "SNAPSHOT_SCHEMA_VERSION",
    "MissionSnapshot",
    "load_snapshot",
    "save_snapshot",
    "snapshot_record",
]

SNAPSHOT_SCHEMA_VERSION = 1
"""Bumped when a field changes meaning or a required one is added; a file of another version is refused."""
SNAPSHOT_FILE = "mission.json"
_TEMP_PREFIX = f".{SNAPSHOT_FILE}."
_TEMP_SUFFIX = ".tmp"
_WHEN = ("written_utc", "mission_t_s")
"""When the content was written, not what it says: left out of the comparison."""


@dataclass(frozen=True)
class MissionSnapshot:
    """What the vehicle loop needs to resume a mission after a restart (see the module docstring).

    Positions are NED metres from the mission origin (``origin_*_deg``);
    ``waypoints_ne_m`` the path's (north, east) points, ``depths_m`` one depth
    per waypoint (m, positive down) or none; ``progress_m`` the virtual
    point's arc length sigma along the path.  ``mode``, ``pattern``,
    ``resume``, ``subject_vehicle``, ``operator_hold`` and ``link_hold`` are the
    automaton's :class:`~autonomy.mission.automaton.MissionState` (a snapshot
    written before ``link_hold`` was kept loads with none); ``decision_seq`` the
    sequence number of the MODE decision followed, ``highest_seq`` the highest
    heard.  ``mission_pattern`` is the pattern the mission is flown in (what
    the automaton restores after a passage).  ``surfacings`` the scheduled
    (mission time s, vehicle id) surfacings not yet taken up.  ``written_utc``
    (timezone-aware) and ``mission_t_s`` (the loop's clock) say when this
    content was first written.
    """

    vehicle_id: int
    written_utc: datetime
    mission_t_s: float
    mode: MissionMode
    pattern: FormationPattern
    decision_seq: int
    origin_lat_deg: float
    origin_lon_deg: float
    waypoints_ne_m: tuple[tuple[float, float], ...]
    speed_mps: float
    progress_m: float
    depths_m: tuple[float, ...] = ()
    mission_pattern: FormationPattern = FormationPattern.TRIANGLE
    resume: MissionMode | None = None
    subject_vehicle: int = 0
    operator_hold: bool = False
    link_hold: bool = False
    highest_seq: int = 0
    leg_index: int = 0
    armed: bool = False
    surfacings: tuple[tuple[float, int], ...] = ()
    obstacles: tuple[MappedObstacle, ...] = ()
    started_t_s: float | None = None
    """When the mission started, on the mission clock (the mission-time failsafe counts from it)."""
    schema_version: int = SNAPSHOT_SCHEMA_VERSION


# ------------------------------------------------------------------ the file's schema

_MODES = ", ".join(MissionMode.__members__)
_PATTERNS = ", ".join(p.lower() for p in FormationPattern.__members__)
VehicleId = Annotated[int, Field(ge=1, le=15)]
NonNegative = Annotated[float, Field(ge=0.0)]


class _SnapshotFile(BaseModel):
    """The JSON as written: strict types, no unknown keys, enums by name (readable, and stable by contract)."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False)

    schema_version: int
    vehicle_id: VehicleId
    written_utc: datetime
    mission_t_s: NonNegative
    mode: str
    pattern: str
    decision_seq: Annotated[int, Field(ge=0)]
    origin_lat_deg: Annotated[float, Field(ge=-90.0, le=90.0)]
    origin_lon_deg: Annotated[float, Field(ge=-180.0, le=180.0)]
    waypoints_ne_m: tuple[tuple[Finite, Finite], ...]
    speed_mps: NonNegative
    progress_m: Finite
    depths_m: tuple[NonNegative, ...]
    mission_pattern: str
    resume: str | None
    subject_vehicle: Annotated[int, Field(ge=0, le=15)]
    operator_hold: bool
    link_hold: bool = False
    """Absent from a snapshot written before the two holds were kept apart: no lost link's hold."""
    highest_seq: Annotated[int, Field(ge=0)]
    leg_index: Annotated[int, Field(ge=0)]
    armed: bool
    surfacings: tuple[tuple[NonNegative, VehicleId], ...]
    obstacles: tuple[MappedObstacle, ...]
    started_t_s: Finite | None = None

    @field_validator("mode", "resume")
    @classmethod
    def _a_mode(cls, value: str | None) -> str | None:
        if value is not None and value not in MissionMode.__members__:
            raise ValueError(f"expected one of {_MODES}")
        return value

    @field_validator("pattern", "mission_pattern")
    @classmethod
    def _a_pattern(cls, value: str) -> str:
        if value.upper() not in FormationPattern.__members__ or value != value.lower():
            raise ValueError(f"expected one of {_PATTERNS}")
        return value

    @field_validator("written_utc")
    @classmethod
    def _in_utc(cls, value: datetime) -> datetime:
        if value.utcoffset() is None:
            raise ValueError("expected a UTC time with its zone (…Z)")
        return value

    @field_validator("depths_m")
    @classmethod
    def _one_per_waypoint(cls, value: tuple[float, ...], info: ValidationInfo) -> tuple[float, ...]:
        waypoints = info.data.get("waypoints_ne_m")
        if value and waypoints is not None and len(value) != len(waypoints):
            raise ValueError(f"expected one depth per waypoint ({len(waypoints)}) or none, got {len(value)}")
        return value

    def snapshot(self) -> MissionSnapshot:
        return MissionSnapshot(
            vehicle_id=self.vehicle_id,
            written_utc=self.written_utc.astimezone(UTC),
            mission_t_s=self.mission_t_s,
            mode=MissionMode[self.mode],
            pattern=FormationPattern[self.pattern.upper()],
            decision_seq=self.decision_seq,
            origin_lat_deg=self.origin_lat_deg,
            origin_lon_deg=self.origin_lon_deg,
            waypoints_ne_m=self.waypoints_ne_m,
            speed_mps=self.speed_mps,
            progress_m=self.progress_m,
            depths_m=self.depths_m,
            mission_pattern=FormationPattern[self.mission_pattern.upper()],
            resume=None if self.resume is None else MissionMode[self.resume],
            subject_vehicle=self.subject_vehicle,
            operator_hold=self.operator_hold,
            link_hold=self.link_hold,
            highest_seq=self.highest_seq,
            leg_index=self.leg_index,
            armed=self.armed,
            surfacings=self.surfacings,
            obstacles=self.obstacles,
            started_t_s=self.started_t_s,
            schema_version=self.schema_version,
        )


def _utc_text(t: datetime) -> str:
    if t.utcoffset() is None:
        raise InputError(f"MissionSnapshot.written_utc: expected a timezone-aware time, got the naive {t!r}")
    return t.astimezone(UTC).isoformat(timespec="microseconds").replace("+00:00", "Z")


def snapshot_record(snap: MissionSnapshot) -> dict[str, Any]:
    """The snapshot as the JSON file holds it: lists, names for enums, the time as ISO 8601 with ``Z``."""
    return {
        "schema_version": snap.schema_version,
        "vehicle_id": snap.vehicle_id,
        "written_utc": _utc_text(snap.written_utc),
        "mission_t_s": snap.mission_t_s,
        "mode": snap.mode.name,
        "pattern": snap.pattern.name.lower(),
        "decision_seq": snap.decision_seq,
        "origin_lat_deg": snap.origin_lat_deg,
        "origin_lon_deg": snap.origin_lon_deg,
        "waypoints_ne_m": [[float(n), float(e)] for n, e in snap.waypoints_ne_m],
        "speed_mps": snap.speed_mps,
        "progress_m": snap.progress_m,
        "depths_m": [float(d) for d in snap.depths_m],
        "mission_pattern": snap.mission_pattern.name.lower(),
        "resume": None if snap.resume is None else snap.resume.name,
        "subject_vehicle": snap.subject_vehicle,
        "operator_hold": snap.operator_hold,
        "link_hold": snap.link_hold,
        "highest_seq": snap.highest_seq,
        "leg_index": snap.leg_index,
        "armed": snap.armed,
        "surfacings": [[float(t), int(v)] for t, v in snap.surfacings],
        "obstacles": [_obstacle_record(o) for o in snap.obstacles],
        "started_t_s": snap.started_t_s,
    }


_OBSTACLE_FIELDS = tuple(f.name for f in fields(MappedObstacle))


def _obstacle_record(o: MappedObstacle) -> dict[str, Any]:
    # By hand, not dataclasses.asdict, which deep-copies at six times the cost: this runs every tick.
    record = {name: getattr(o, name) for name in _OBSTACLE_FIELDS}
    record["center_ne_m"] = [float(c) for c in o.center_ne_m]
    record["heard_from"] = [int(i) for i in o.heard_from]
    record["parts"] = [{"center_ne_m": [float(c) for c in p.center_ne_m], "radius_m": p.radius_m} for p in o.parts]
    return record


# ------------------------------------------------------------------ writing


def _same_content(old: Any, new: dict[str, Any], progress_resolution_m: float) -> bool:
    if not isinstance(old, dict):
        return False
    progress = old.get("progress_m")
    if not isinstance(progress, int | float) or abs(progress - new["progress_m"]) >= progress_resolution_m:
        return False
    skip = {*_WHEN, "progress_m"}
    return {k: v for k, v in old.items() if k not in skip} == {k: v for k, v in new.items() if k not in skip}


def _on_disk(path: Path) -> Any:
    """The file's JSON, or None when there is none or it does not parse (then it is rewritten)."""
    try:
        return json.loads(path.read_bytes())
    except (OSError, ValueError):
        return None


def _remove_stale_temporaries(directory: Path) -> None:
    """Temporary files an interrupted write left behind (a crash runs no cleanup)."""
    for p in directory.glob(f"{_TEMP_PREFIX}*{_TEMP_SUFFIX}"):
        with contextlib.suppress(OSError):
            p.unlink()


def save_snapshot(directory: Path | str, snap: MissionSnapshot, *, progress_resolution_m: float = 1.0) -> bool:
    """Write ``snap`` to ``directory/mission.json`` if its content changed; True if it was written.

    See the module docstring for what counts as a change and how the write
    is made atomic.  Raises InputError for a snapshot that would not load (a
    non-finite number, a naive time: the field is named), OSError when the
    directory cannot be written; the old file is intact either way.
    """
    if not (math.isfinite(progress_resolution_m) and progress_resolution_m >= 0.0):
        raise InputError(f"save_snapshot: progress_resolution_m must be finite and >= 0, got {progress_resolution_m}")
    if snap.schema_version != SNAPSHOT_SCHEMA_VERSION:
        raise InputError(f"save_snapshot: schema_version must be {SNAPSHOT_SCHEMA_VERSION}, got {snap.schema_version}")
    directory = Path(directory)
    record = snapshot_record(snap)
    if _same_content(_on_disk(directory / SNAPSHOT_FILE), record, progress_resolution_m):
        return False
    try:
        _SnapshotFile.model_validate_json(json.dumps(record))
    except (ValidationError, ValueError) as exc:
        detail = (
            format_validation_error("MissionSnapshot", "snapshot", exc) if isinstance(exc, ValidationError) else exc
        )
        raise InputError(f"save_snapshot: not written, it would not load: {detail}") from None
    directory.mkdir(parents=True, exist_ok=True)
    data = json.dumps(record, indent=1, allow_nan=False).encode() + b"\n"
    _remove_stale_temporaries(directory)
    replace_file(directory / SNAPSHOT_FILE, data, durable=True)  # its temporaries are the ones removed above
    return True


# ------------------------------------------------------------------ reading


def load_snapshot(directory: Path | str, vehicle_id: int | None = None) -> MissionSnapshot | None:
    """The snapshot in ``directory``, None if there is none; ConfigError naming the file and field if it is bad.

    ``vehicle_id``: refuse another vehicle's snapshot (a state directory
    copied, or a config's id changed).
    """
    path = Path(directory) / SNAPSHOT_FILE
    data = read_state_file(path, "the mission snapshot")
    if data is None:
        return None
    try:
        raw = json.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a text file in UTF-8 (byte {exc.start}); a damaged mission snapshot") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(
            f"{path}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno}): "
            "a truncated or damaged mission snapshot"
        ) from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: expected a JSON object (a mission snapshot), got {type(raw).__name__}")
    version = raw.get("schema_version")
    if version != SNAPSHOT_SCHEMA_VERSION or isinstance(version, bool):
        raise ConfigError(
            f"{path}: [schema_version] expected {SNAPSHOT_SCHEMA_VERSION}, got {version!r}: "
            "a snapshot of another version of rasauv"
        )
    try:
        snap = _SnapshotFile.model_validate_json(data).snapshot()
    except ValidationError as exc:
        raise ConfigError(format_validation_error(path, "mission snapshot", exc)) from None
    if vehicle_id is not None and snap.vehicle_id != vehicle_id:
        raise ConfigError(f"{path}: [vehicle_id] expected {vehicle_id} (this vehicle), got {snap.vehicle_id}")
    return snap
