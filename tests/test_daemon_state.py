"""The persisted mission snapshot: round trip, atomic writes that survive a crash, clear refusals, no idle rewrites."""

from __future__ import annotations

import dataclasses
import json
import os
from datetime import UTC, datetime, timedelta, timezone
from pathlib import Path

import pytest

from autonomy.daemon import files as files_module
from autonomy.daemon.state import (
    SNAPSHOT_FILE,
    MissionSnapshot,
    load_snapshot,
    save_snapshot,
    snapshot_record,
)
from autonomy.obstacles.map import MappedObstacle
from autonomy.obstacles.welzl import EnclosingCircle
from bridge.acoustic.messages import FormationPattern
from bridge.errors import ConfigError, InputError
from bridge.records import MissionMode

T0 = datetime(2025, 6, 1, 9, 30, 0, 123456, tzinfo=UTC)
ROCK = MappedObstacle(
    obstacle_id=3,
    center_ne_m=(210.5, -4.25),
    radius_m=6.0,
    sigma_m=0.4,
    keep_clear_radius_m=6.8,
    confidence=0.62,
    sightings=7,
    first_seen_t_s=140.0,
    last_seen_t_s=171.5,
    own=True,
    heard_from=(2, 3),
    fitted=True,
)
SNAP = MissionSnapshot(
    vehicle_id=1,
    written_utc=T0,
    mission_t_s=171.5,
    mode=MissionMode.C,
    pattern=FormationPattern.LONGITUDINAL_LINE,
    decision_seq=4,
    origin_lat_deg=41.185,
    origin_lon_deg=-8.706,
    waypoints_ne_m=((0.0, 0.0), (350.0, 20.0), (700.0, 0.0)),
    speed_mps=1.5,
    progress_m=230.25,
    depths_m=(5.0, 5.0, 8.0),
    mission_pattern=FormationPattern.TRIANGLE,
    resume=None,
    subject_vehicle=0,
    operator_hold=False,
    highest_seq=5,
    leg_index=1,
    armed=True,
    surfacings=((600.0, 2),),
    obstacles=(ROCK,),
)


def _file(directory: Path) -> Path:
    return directory / SNAPSHOT_FILE


def test_a_snapshot_round_trips_exactly(tmp_path: Path) -> None:
    assert save_snapshot(tmp_path, SNAP)
    assert load_snapshot(tmp_path) == SNAP
    assert load_snapshot(tmp_path, vehicle_id=1) == SNAP


def test_a_walls_parts_round_trip(tmp_path: Path) -> None:
    wall = dataclasses.replace(
        ROCK,
        obstacle_id=4,
        fitted=False,
        parts=(EnclosingCircle((300.0, 5.0), 4.6), EnclosingCircle((300.0, 10.5), 4.1)),
    )
    snap = dataclasses.replace(SNAP, obstacles=(ROCK, wall))
    assert save_snapshot(tmp_path, snap)
    assert load_snapshot(tmp_path) == snap


def test_a_snapshot_round_trips_both_holds(tmp_path: Path) -> None:
    held = dataclasses.replace(SNAP, mode=MissionMode.LOITER, operator_hold=True, link_hold=True)
    assert save_snapshot(tmp_path, held)
    assert json.loads(_file(tmp_path).read_text())["link_hold"] is True
    assert load_snapshot(tmp_path) == held


def test_an_older_snapshot_without_link_hold_loads_with_no_link_hold(tmp_path: Path) -> None:
    # Written before the operator's hold and a lost link's were kept apart.
    held = dataclasses.replace(SNAP, mode=MissionMode.LOITER, operator_hold=True)
    save_snapshot(tmp_path, held)
    raw = json.loads(_file(tmp_path).read_text())
    del raw["link_hold"]
    _file(tmp_path).write_text(json.dumps(raw))
    snap = load_snapshot(tmp_path)
    assert snap == held and snap is not None and not snap.link_hold


def test_the_file_is_readable_json_with_names_not_numbers(tmp_path: Path) -> None:
    save_snapshot(tmp_path, SNAP)
    raw = json.loads(_file(tmp_path).read_text())
    assert raw["schema_version"] == 1
    assert (raw["mode"], raw["pattern"], raw["resume"]) == ("C", "longitudinal_line", None)
    assert raw["written_utc"] == "2025-06-01T09:30:00.123456Z"
    assert raw["obstacles"][0]["center_ne_m"] == [210.5, -4.25]


def test_a_time_in_another_zone_is_stored_in_utc(tmp_path: Path) -> None:
    lisbon_summer = timezone(timedelta(hours=1))
    save_snapshot(tmp_path, dataclasses.replace(SNAP, written_utc=T0.astimezone(lisbon_summer)))
    snap = load_snapshot(tmp_path)
    assert snap is not None and snap.written_utc == T0 and snap.written_utc.utcoffset() == timedelta(0)


def test_no_snapshot_is_none(tmp_path: Path) -> None:
    assert load_snapshot(tmp_path) is None
    assert load_snapshot(tmp_path / "not-created-yet") is None


def test_a_missing_state_directory_is_created_on_the_first_write(tmp_path: Path) -> None:
    assert save_snapshot(tmp_path / "vehicle-1", SNAP)
    assert load_snapshot(tmp_path / "vehicle-1") == SNAP


# ------------------------------------------------------------------ only when changed


def test_an_unchanged_snapshot_is_not_rewritten(tmp_path: Path) -> None:
    assert save_snapshot(tmp_path, SNAP)
    before = os.stat(_file(tmp_path))
    later = dataclasses.replace(SNAP, written_utc=T0 + timedelta(seconds=5), mission_t_s=176.5, progress_m=230.75)
    assert not save_snapshot(tmp_path, later)  # the times moved, progress by less than a metre
    after = os.stat(_file(tmp_path))
    assert (after.st_ino, after.st_mtime_ns, after.st_size) == (before.st_ino, before.st_mtime_ns, before.st_size)
    assert load_snapshot(tmp_path) == SNAP  # the content's first write time is kept


@pytest.mark.parametrize(
    "change",
    [
        {"mode": MissionMode.A},
        {"decision_seq": 5},
        {"progress_m": 231.25},
        {"obstacles": ()},
        {"obstacles": (dataclasses.replace(ROCK, keep_clear_radius_m=7.0),)},
        {"surfacings": ()},
    ],
    ids=lambda c: next(iter(c)),
)
def test_a_change_is_written_as_a_new_file(tmp_path: Path, change: dict[str, object]) -> None:
    save_snapshot(tmp_path, SNAP)
    inode = os.stat(_file(tmp_path)).st_ino
    changed = dataclasses.replace(SNAP, **change)  # type: ignore[arg-type]
    assert save_snapshot(tmp_path, changed)
    assert os.stat(_file(tmp_path)).st_ino != inode  # replaced, not rewritten in place
    assert load_snapshot(tmp_path) == changed


def test_progress_resolution_zero_writes_every_move(tmp_path: Path) -> None:
    save_snapshot(tmp_path, SNAP)
    assert save_snapshot(tmp_path, dataclasses.replace(SNAP, progress_m=230.26), progress_resolution_m=0.0)


# ------------------------------------------------------------------ crashes


def test_a_crash_before_the_rename_leaves_the_old_snapshot(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    save_snapshot(tmp_path, SNAP)

    def power_cut(src: object, dst: object) -> None:
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(files_module.os, "replace", power_cut)
    with pytest.raises(OSError, match="Input/output"):
        save_snapshot(tmp_path, dataclasses.replace(SNAP, mode=MissionMode.ABORT))
    monkeypatch.undo()
    assert load_snapshot(tmp_path) == SNAP
    assert sorted(p.name for p in tmp_path.iterdir()) == [SNAPSHOT_FILE]  # its temporary file removed


def test_a_temporary_file_a_crash_left_is_never_read_and_is_cleaned_up(tmp_path: Path) -> None:
    save_snapshot(tmp_path, SNAP)
    whole = _file(tmp_path).read_bytes()
    (tmp_path / f".{SNAPSHOT_FILE}.crashed.tmp").write_bytes(whole[: len(whole) // 2])  # killed mid-write
    (tmp_path / f".{SNAPSHOT_FILE}.empty.tmp").write_bytes(b"")  # killed before writing
    assert load_snapshot(tmp_path) == SNAP
    assert save_snapshot(tmp_path, dataclasses.replace(SNAP, mode=MissionMode.D))
    assert sorted(p.name for p in tmp_path.iterdir()) == [SNAPSHOT_FILE]


@pytest.mark.parametrize("keep", [0, 1, 100, 500, -2])
def test_a_truncated_snapshot_is_refused_naming_the_file_never_loaded_wrong(tmp_path: Path, keep: int) -> None:
    save_snapshot(tmp_path, SNAP)
    whole = _file(tmp_path).read_bytes()
    _file(tmp_path).write_bytes(whole[:keep])  # what a non-atomic writer leaves after a power cut
    with pytest.raises(ConfigError, match=rf"{tmp_path}/mission\.json: not valid JSON .* truncated or damaged"):
        load_snapshot(tmp_path)


def test_every_write_is_flushed_to_disk_file_and_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    synced: list[bool] = []
    real_fsync = os.fsync

    def recording_fsync(fd: int) -> None:
        synced.append(os.path.isdir(f"/proc/self/fd/{fd}"))
        real_fsync(fd)

    monkeypatch.setattr(files_module.os, "fsync", recording_fsync)
    save_snapshot(tmp_path, SNAP)
    assert synced == [False, True]  # the temporary file, then the directory after the rename


# ------------------------------------------------------------------ what a bad file says


def _tamper(directory: Path, **fields: object) -> None:
    raw = json.loads(_file(directory).read_text())
    raw.update(fields)
    _file(directory).write_text(json.dumps(raw))


def test_corrupt_json_names_the_file(tmp_path: Path) -> None:
    _file(tmp_path).write_text('{"schema_version": 1, "vehicle_id": }')
    with pytest.raises(ConfigError, match=rf"{tmp_path}/mission\.json: not valid JSON \(Expecting value at line 1"):
        load_snapshot(tmp_path)


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"schema_version": 2}, r"\[schema_version\] expected 1, got 2: a snapshot of another version"),
        ({"schema_version": None}, r"\[schema_version\] expected 1, got None"),
        ({"mode": "SWIM"}, r"\[mode\] Value error, expected one of IDLE, LOITER, A, B, C, D, RECOVERY, ABORT"),
        ({"pattern": "TRIANGLE"}, r"\[pattern\] Value error, expected one of triangle, transversal_line"),
        ({"decision_seq": "4"}, r"\[decision_seq\] Input should be a valid integer"),
        ({"progress_m": 1e999}, r"\[progress_m\] Input should be a finite number"),
        ({"depths_m": [5.0]}, r"\[depths_m\] Value error, expected one depth per waypoint \(3\) or none, got 1"),
        ({"written_utc": "2025-06-01T09:30:00"}, r"\[written_utc\] Value error, expected a UTC time"),
        ({"obstacles": [{"obstacle_id": 3}]}, r"\[obstacles\.0\.center_ne_m\] "),
        ({"spare": 1}, r"\[spare\] unknown key"),
    ],
)
def test_a_bad_field_is_named(tmp_path: Path, fields: dict[str, object], match: str) -> None:
    save_snapshot(tmp_path, SNAP)
    _tamper(tmp_path, **fields)
    with pytest.raises(ConfigError, match=rf"(?s){tmp_path}/mission\.json.*{match}"):
        load_snapshot(tmp_path)


def test_a_missing_field_is_named(tmp_path: Path) -> None:
    save_snapshot(tmp_path, SNAP)
    raw = json.loads(_file(tmp_path).read_text())
    del raw["waypoints_ne_m"]
    _file(tmp_path).write_text(json.dumps(raw))
    with pytest.raises(
        ConfigError, match=r"(?s)mission\.json: invalid mission snapshot.*\[waypoints_ne_m\] Field required"
    ):
        load_snapshot(tmp_path)


def test_json_that_is_not_an_object_is_refused(tmp_path: Path) -> None:
    _file(tmp_path).write_text("[1, 2]")
    with pytest.raises(ConfigError, match=r"mission\.json: expected a JSON object .*got list"):
        load_snapshot(tmp_path)


def test_binary_garbage_is_refused(tmp_path: Path) -> None:
    _file(tmp_path).write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ConfigError, match=r"mission\.json: not a text file in UTF-8"):
        load_snapshot(tmp_path)


def test_another_vehicles_snapshot_is_refused(tmp_path: Path) -> None:
    save_snapshot(tmp_path, SNAP)
    with pytest.raises(ConfigError, match=r"mission\.json: \[vehicle_id\] expected 2 \(this vehicle\), got 1"):
        load_snapshot(tmp_path, vehicle_id=2)


def test_an_unwritable_snapshot_is_refused_before_touching_the_file(tmp_path: Path) -> None:
    save_snapshot(tmp_path, SNAP)
    before = _file(tmp_path).read_bytes()
    with pytest.raises(InputError, match=r"\[speed_mps\] Input should be a finite number"):
        save_snapshot(tmp_path, dataclasses.replace(SNAP, speed_mps=float("inf")))
    with pytest.raises(InputError, match="timezone-aware"):
        save_snapshot(tmp_path, dataclasses.replace(SNAP, written_utc=datetime(2025, 6, 1), mode=MissionMode.A))
    with pytest.raises(InputError, match="schema_version must be 1"):
        save_snapshot(tmp_path, dataclasses.replace(SNAP, schema_version=7))
    assert _file(tmp_path).read_bytes() == before


def test_the_record_is_plain_json() -> None:
    text = json.dumps(snapshot_record(SNAP), allow_nan=False)
    assert json.loads(text)["surfacings"] == [[600.0, 2]]
