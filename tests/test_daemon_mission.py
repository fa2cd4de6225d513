"""The daemon's mission: the mission file checked against the config, an uploaded path kept over restarts."""

from __future__ import annotations

import dataclasses
from datetime import UTC, datetime
from pathlib import Path

import pytest

from autonomy.daemon.config import DaemonConfig, load_daemon_config
from autonomy.daemon.mission import UPLOAD_FILE, clear_upload, load_mission, load_upload, save_upload
from autonomy.daemon.state import MissionSnapshot
from autonomy.formation import Pattern
from bridge.acoustic.messages import FormationPattern
from bridge.errors import ConfigError
from bridge.mavlink.mission import Mission, MissionGeometry, waypoint_mission
from bridge.records import MissionMode

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "config" / "daemon" / "vehicle-2.toml"
SCENARIO = ROOT / "config" / "scenarios" / "paper-fig6.toml"


def _config(tmp_path: Path, mission_text: str | None = None, **replace: str) -> DaemonConfig:
    mission = tmp_path / "mission.toml"
    mission.write_text(SCENARIO.read_text() if mission_text is None else mission_text)
    text = SHIPPED.read_text().replace('file = "../scenarios/paper-fig6.toml"', f'file = "{mission}"')
    text = text.replace('config_file = "../zenoh/peer.json5"', f'config_file = "{ROOT / "config/zenoh/peer.json5"}"')
    for old, new in replace.items():
        text = text.replace(old, new)
    path = tmp_path / "vehicle-2.toml"
    path.write_text(text)
    return load_daemon_config(path)


def test_the_shipped_mission_is_paper_fig6_for_vehicle_2() -> None:
    mission = load_mission(load_daemon_config(SHIPPED))
    assert mission.name == "paper-fig6" and mission.waypoints_ne_m == ((0.0, 0.0), (700.0, 0.0))
    assert (mission.speed_mps, mission.pattern, mission.spacing_m, mission.safety_distance_m) == (
        1.5,
        Pattern.TRIANGLE,
        12.0,
        4.0,
    )
    assert mission.start == (-15.0, -6.0, 0.0)  # vehicle 2's launch pose, heading in radians
    assert (mission.origin_lat_deg, mission.origin_lon_deg, mission.range_finder_m) == (41.1850, -8.7060, 60.0)
    assert mission.length_m == pytest.approx(700.0)


def test_a_fleet_the_mission_does_not_have_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"\[fleet_ids\] \[1, 2\] differ from the \[\[vehicles\]\] ids \[1, 2, 3\]"):
        load_mission(_config(tmp_path, **{"fleet_ids = [1, 2, 3]": "fleet_ids = [1, 2]"}))


def test_a_vehicle_the_mission_does_not_launch_is_refused(tmp_path: Path) -> None:
    text = SCENARIO.read_text().replace("id = 2\n", "id = 4\n")
    config = _config(tmp_path, text, **{"fleet_ids = [1, 2, 3]": "fleet_ids = [1, 2, 3, 4]"})
    with pytest.raises(ConfigError, match=r"mission\.toml: \[\[vehicles\]\] has no vehicle 2 .*ids: \[1, 3, 4\]"):
        load_mission(config)


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("frame_bytes = 32\n", "frame_bytes = 64\n", "frame_bytes"),
        ("max_range_m = 1500.0\n", "max_range_m = 1000.0\n", "max_range_m"),
    ],
)
def test_acoustic_figures_other_than_the_missions_are_refused(tmp_path: Path, old: str, new: str, key: str) -> None:
    with pytest.raises(ConfigError, match=rf"\[acoustic\.{key}\] .* differs from \[comms\] {key} .*TDMA slots"):
        load_mission(_config(tmp_path, SCENARIO.read_text().replace(old, new)))


def test_a_bad_mission_file_names_its_key(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"(?s)mission\.toml: invalid scenario.*\[path\.speed_mps\]"):
        load_mission(_config(tmp_path, SCENARIO.read_text().replace("speed_mps = 1.5", "speed_mps = -1.5")))


# ------------------------------------------------------------------ an upload, kept


def _upload(points: tuple[tuple[float, float], ...]) -> Mission:
    return waypoint_mission(MissionGeometry(41.1850, -8.7060), points, (2.0,) * len(points))


def test_an_upload_is_kept_and_flown_after_a_restart(tmp_path: Path) -> None:
    mission = load_mission(load_daemon_config(SHIPPED))
    points = ((0.0, 0.0), (300.0, 100.0), (600.0, 0.0))
    uploaded = save_upload(tmp_path, 2, mission, _upload(points))
    assert [c for p in uploaded.waypoints_ne_m for c in p] == pytest.approx([c for p in points for c in p], abs=0.02)
    assert uploaded.depths_m == (2.0, 2.0, 2.0) and uploaded.source.startswith("uploaded by the ground station")
    again = load_upload(tmp_path, 2, mission)
    assert again is not None and again.waypoints_ne_m == uploaded.waypoints_ne_m
    assert (again.speed_mps, again.pattern, again.start) == (mission.speed_mps, mission.pattern, mission.start)
    assert clear_upload(tmp_path) and load_upload(tmp_path, 2, mission) is None and not clear_upload(tmp_path)


def test_an_upload_for_another_origin_or_vehicle_is_refused(tmp_path: Path) -> None:
    mission = load_mission(load_daemon_config(SHIPPED))
    save_upload(tmp_path, 2, mission, _upload(((0.0, 0.0), (100.0, 0.0))))
    moved = dataclasses.replace(mission, origin_lat_deg=41.19)
    with pytest.raises(ConfigError, match=r"uploaded-path\.json: \[origin_lat_deg, origin_lon_deg\].*changed"):
        load_upload(tmp_path, 2, moved)
    with pytest.raises(ConfigError, match=r"\[vehicle_id\] expected 3 \(this vehicle\), got 2"):
        load_upload(tmp_path, 3, mission)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("{", r"not valid JSON"),
        ('{"schema_version": 9}', r"\[schema_version\] expected 1, got 9"),
        ('{"schema_version": 1, "vehicle_id": 2}', r"invalid uploaded path.*\[uploaded_utc\] Field required"),
    ],
)
def test_a_damaged_upload_file_is_a_config_error(tmp_path: Path, text: str, match: str) -> None:
    (tmp_path / UPLOAD_FILE).write_text(text)
    with pytest.raises(ConfigError, match=rf"(?s){match}"):
        load_upload(tmp_path, 2, load_mission(load_daemon_config(SHIPPED)))


# ------------------------------------------------------------------ is a snapshot of this mission?


def _snapshot(**changes: object) -> MissionSnapshot:
    base = MissionSnapshot(
        vehicle_id=2,
        written_utc=datetime(2026, 6, 1, 9, 0, 10, tzinfo=UTC),
        mission_t_s=10.0,
        mode=MissionMode.A,
        pattern=FormationPattern.TRIANGLE,
        decision_seq=2,
        origin_lat_deg=41.1850,
        origin_lon_deg=-8.7060,
        waypoints_ne_m=((0.0, 0.0), (700.0, 0.0)),
        speed_mps=1.5,
        progress_m=50.0,
    )
    return dataclasses.replace(base, **changes)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("changes", "why"),
    [
        ({}, None),
        ({"origin_lon_deg": -8.7}, "origin"),
        ({"waypoints_ne_m": ((0.0, 0.0), (700.0, 10.0))}, "path of 2 waypoints"),
        ({"speed_mps": 1.2}, "speed 1.2"),
        ({"mission_pattern": FormationPattern.LONGITUDINAL_LINE}, "pattern longitudinal_line"),
    ],
)
def test_a_snapshot_is_this_missions_only_for_the_same_origin_path_speed_and_pattern(
    changes: dict[str, object], why: str | None
) -> None:
    found = load_mission(load_daemon_config(SHIPPED)).mismatch(_snapshot(**changes))
    assert (found is None) if why is None else (found is not None and why in found), found
