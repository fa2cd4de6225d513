"""The daemon's config file: the shipped ones load, and every kind of mistake names its key."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from autonomy.daemon.config import DaemonConfig, load_daemon_config, simple_polygon_problem
from bridge.errors import ConfigError
from bridge.mavlink.signing import load_signing_key, passphrase_to_key

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted((ROOT / "config" / "daemon").glob("*.toml"))
SCENARIO = ROOT / "config" / "scenarios" / "paper-fig6.toml"

MINIMAL = f"""\
vehicle_id = 2
fleet = "bench"
fleet_ids = [1, 2]

[board.mavlink]
peer = "127.0.0.1:14602"

[gcs]
bind = "127.0.0.1:0"

[mission]
file = "{SCENARIO}"
epoch_utc = 2026-06-01T09:00:00Z

[log]
directory = "log"

[state]
directory = "/var/lib/rasauv/vehicle-2"
"""


def _write(tmp_path: Path, body: str, extra: str = "") -> Path:
    path = tmp_path / "vehicle.toml"
    path.write_text(body + extra)
    return path


def test_the_shipped_fleet_is_three_vehicles_on_distinct_ports() -> None:
    assert [p.name for p in SHIPPED] == ["vehicle-1.toml", "vehicle-2.toml", "vehicle-3.toml"]
    configs = [load_daemon_config(p) for p in SHIPPED]
    assert [c.vehicle_id for c in configs] == [1, 2, 3]
    assert all(c.fleet_ids == [1, 2, 3] and c.fleet == configs[0].fleet for c in configs)
    endpoints = []
    for c in configs:
        assert c.board.mavlink is not None
        endpoints += [c.board.mavlink.peer, c.gcs.bind, *c.acoustic.zenoh.listen]
    assert len(set(endpoints)) == len(endpoints)
    assert len({c.state_dir for c in configs} | {c.log_dir for c in configs}) == 6


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_config_loads(path: Path) -> None:
    config = load_daemon_config(path)
    assert config.zenoh_link().config_file == str((ROOT / "config" / "zenoh" / "peer.json5").resolve())
    fence = config.failsafe.geofence_ne_m(41.1850, -8.7060)
    assert fence is not None and len(fence) == 4


def test_defaults_are_the_documented_ones(tmp_path: Path) -> None:
    config = load_daemon_config(_write(tmp_path, MINIMAL))
    f = config.failsafe
    assert (f.board_silent_s, f.actuator_stale_s, f.estimator_degraded_max_s) == (2.0, 2.0, 60.0)
    assert (f.acoustic_silent_loiter_s, f.acoustic_silent_surface_s) == (120.0, 600.0)
    assert (f.mission_max_s, f.infeasible_max_s, f.geofence_lat_lon_deg) == (14400.0, 10.0, None)
    assert (config.rates.estimator_hz, config.rates.telemetry_hz) == (20.0, 2.0)
    assert config.rates.controller_period(0.5) == 0.5
    assert (config.vehicle_path, config.table_path, config.signing_key_path) == (None, None, None)
    assert (config.board.sensors, config.board.actuators) == ("mavlink", "mavlink")
    assert config.zenoh_link().fleet == "bench"
    assert config.zenoh_link().config_file is None  # the package default, resolved where the session opens


def test_relative_paths_are_relative_to_the_config_file(tmp_path: Path) -> None:
    (tmp_path / "remus.toml").write_text("")
    config = load_daemon_config(_write(tmp_path, 'vehicle_file = "remus.toml"\ntable_dir = "tables"\n' + MINIMAL))
    assert config.vehicle_path == tmp_path / "remus.toml"
    assert config.table_path == tmp_path / "tables"
    assert config.log_dir == tmp_path / "log"
    assert config.state_dir == Path("/var/lib/rasauv/vehicle-2")


def test_a_controller_period_override_wins_over_delta(tmp_path: Path) -> None:
    config = load_daemon_config(_write(tmp_path, MINIMAL, "[rates]\ncontroller_period_s = 0.25\n"))
    assert config.rates.controller_period(0.5) == 0.25


def test_a_can_board_resolves_its_dbc(tmp_path: Path) -> None:
    (tmp_path / "board.dbc").write_text('VERSION ""\n')
    can = '[board]\nactuators = "can"\n\n[board.can]\ndbc = "board.dbc"\n\n[board.mavlink]'
    board = load_daemon_config(_write(tmp_path, MINIMAL.replace("[board.mavlink]", can))).board_link()
    assert board.can is not None and board.can.dbc == str(tmp_path / "board.dbc")
    assert (board.can.interface, board.can.channel) == ("socketcan", "can0")
    assert (board.sensors, board.actuators) == ("mavlink", "can")


# ------------------------------------------------------------------ errors name the key


def test_an_unknown_key_is_named(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"(?s)vehicle\.toml.*\[failsafe\.board_silence_s\] unknown key"):
        load_daemon_config(_write(tmp_path, MINIMAL, "[failsafe]\nboard_silence_s = 3.0\n"))


@pytest.mark.parametrize(
    ("extra", "key"),
    [
        ('[rates]\nestimator_hz = "20"\n', r"rates\.estimator_hz"),
        ("[failsafe]\ninfeasible_max_s = true\n", r"failsafe\.infeasible_max_s"),
        ("[failsafe]\nboard_silent_s = -1.0\n", r"failsafe\.board_silent_s"),
        ("[acoustic]\nframe_bytes = 32.5\n", r"acoustic\.frame_bytes"),
        ('[acoustic.zenoh]\nlisten = "tcp/127.0.0.1:7451"\n', r"acoustic\.zenoh\.listen"),
    ],
)
def test_a_wrong_type_or_value_is_named(tmp_path: Path, extra: str, key: str) -> None:
    with pytest.raises(ConfigError, match=rf"(?s)vehicle\.toml.*\[{key}\]"):
        load_daemon_config(_write(tmp_path, MINIMAL, extra))


def test_a_missing_section_is_named(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"(?s)\[state\] Field required"):
        load_daemon_config(_write(tmp_path, MINIMAL.replace('[state]\ndirectory = "/var/lib/rasauv/vehicle-2"\n', "")))


@pytest.mark.parametrize(
    ("replace", "by", "match"),
    [
        ("vehicle_id = 2", "vehicle_id = 16", r"\[vehicle_id\] Input should be less than or equal to 15"),
        ("fleet_ids = [1, 2]", "fleet_ids = [1, 3]", r"\[fleet_ids\].*include vehicle_id 2"),
        ("fleet_ids = [1, 2]", "fleet_ids = [1, 2, 2]", r"\[fleet_ids\].*distinct"),
        ('fleet = "bench"', 'fleet = "a/b"', r"\[fleet\].*expected 1\.\.64 of A-Z"),
        (
            'peer = "127.0.0.1:14602"',
            'peer = "localhost"',
            r"\[board\].*board\.mavlink\.peer: expected HOST:PORT, got 'localhost'",
        ),
    ],
)
def test_inconsistent_values_are_named(tmp_path: Path, replace: str, by: str, match: str) -> None:
    with pytest.raises(ConfigError, match=rf"(?s)vehicle\.toml.*{match}"):
        load_daemon_config(_write(tmp_path, MINIMAL.replace(replace, by)))


def test_a_second_fleet_name_under_zenoh_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"(?s)\[acoustic\].*differs from the top-level fleet 'bench'"):
        load_daemon_config(_write(tmp_path, MINIMAL, '[acoustic.zenoh]\nfleet = "other"\n'))


def test_surfacing_on_silence_must_come_after_loitering(tmp_path: Path) -> None:
    extra = "[failsafe]\nacoustic_silent_loiter_s = 300.0\nacoustic_silent_surface_s = 200.0\n"
    with pytest.raises(ConfigError, match=r"(?s)\[failsafe\].*must exceed acoustic_silent_loiter_s"):
        load_daemon_config(_write(tmp_path, MINIMAL, extra))


@pytest.mark.parametrize(
    ("fence", "why"),
    [
        ("[[41.18, -8.71], [41.19, -8.70]]", "at least 3 vertices"),
        ("[[41.18, -8.71], [41.19, -8.70], [41.20, -8.69]]", "fold back"),  # collinear
        ("[[41.18, -8.71], [41.180001, -8.71], [41.18, -8.709999]]", "area is zero"),  # 0.01 m^2
        ("[[41.18, -8.71], [41.19, -8.69], [41.19, -8.71], [41.18, -8.69]]", "edges 0 and 2 cross"),  # a bow tie
        ("[[41.18, -8.71], [41.19, -8.71], [41.18, -8.71], [41.19, -8.69]]", "repeated"),
        ("[[41.18, -8.71], [41.19]]", r"List should have at least 2 items"),
        ("[[91.0, -8.71], [41.19, -8.70], [41.18, -8.69]]", r"vertex 0 \[91\.0, -8\.71\]"),
        ("[[0.0, -179.0], [1.0, 179.0], [1.0, 178.0]]", "antimeridian"),
    ],
)
def test_a_bad_geofence_is_named(tmp_path: Path, fence: str, why: str) -> None:
    with pytest.raises(ConfigError, match=rf"(?s)\[failsafe\.geofence_lat_lon_deg[.\d]*\].*{why}"):
        load_daemon_config(_write(tmp_path, MINIMAL, f"[failsafe]\ngeofence_lat_lon_deg = {fence}\n"))


def test_a_closed_ring_drops_its_repeated_vertex(tmp_path: Path) -> None:
    fence = "[[41.18, -8.71], [41.19, -8.71], [41.19, -8.69], [41.18, -8.71]]"
    config = load_daemon_config(_write(tmp_path, MINIMAL, f"[failsafe]\ngeofence_lat_lon_deg = {fence}\n"))
    assert config.failsafe.geofence_lat_lon_deg == [[41.18, -8.71], [41.19, -8.71], [41.19, -8.69]]


def test_the_geofence_in_the_mission_frame_is_metres_north_and_east() -> None:
    config = load_daemon_config(SHIPPED[0])
    fence = config.failsafe.geofence_ne_m(41.1830, -8.7100)
    assert fence is not None
    assert fence[0] == pytest.approx((0.0, 0.0), abs=1e-6)
    north, east = fence[2]
    assert north == pytest.approx(0.012 * math.pi / 180 * 6_367_000, rel=0.01)
    assert east == pytest.approx(0.008 * math.pi / 180 * 6_388_000 * math.cos(math.radians(41.19)), rel=0.01)


@pytest.mark.parametrize(
    ("vertices", "problem"),
    [
        ([(0.0, 0.0), (0.0, 1.0), (1.0, 1.0), (1.0, 0.0)], None),
        ([(0.0, 0.0), (0.0, 2.0), (1.0, 1.0), (2.0, 2.0), (2.0, 0.0)], None),  # concave is fine
        ([(0.0, 0.0), (0.0, 2.0), (0.0, 1.0), (1.0, 0.0)], "fold back"),  # a spike back along an edge
        ([(0.0, 0.0), (0.0, 2.0), (1.0, 1.0), (0.0, 1.0), (-1.0, 1.0)], "touch"),  # a vertex on an edge
    ],
)
def test_what_a_simple_polygon_is(vertices: list[tuple[float, float]], problem: str | None) -> None:
    found = simple_polygon_problem(vertices)
    assert (found is None) if problem is None else (found is not None and problem in found), found


# ------------------------------------------------------------------ the signing key file


def _with_key(tmp_path: Path, text: str | None, mode: int = 0o600) -> Path:
    if text is not None:
        key = tmp_path / "signing.key"
        key.write_text(text)
        key.chmod(mode)
    return _write(
        tmp_path,
        MINIMAL.replace('[gcs]\nbind = "127.0.0.1:0"', '[gcs]\nbind = "127.0.0.1:0"\nsigning_key_file = "signing.key"'),
    )


def test_a_good_key_file_is_resolved_and_loads(tmp_path: Path) -> None:
    config = load_daemon_config(_with_key(tmp_path, 'passphrase = "sesame"\n', 0o640))
    assert config.signing_key_path == tmp_path / "signing.key"
    gcs = config.gcs_link()
    assert gcs.signing_key_file is not None and load_signing_key(gcs.signing_key_file) == passphrase_to_key("sesame")


def test_a_missing_key_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(
        ConfigError, match=r"(?s)vehicle\.toml: \[gcs\.signing_key_file\] file not found: .*signing\.key"
    ):
        load_daemon_config(_with_key(tmp_path, None))


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ('passphrase = "two words"\n', "printable ASCII without spaces"),
        ('key_hex = "00ff"\n', "64 hexadecimal digits"),
        ("key = 1\n", r"\[key\] unknown key"),
        ("passphrase = \n", "not valid TOML"),
    ],
)
def test_a_malformed_key_file_is_named(tmp_path: Path, text: str, why: str) -> None:
    with pytest.raises(ConfigError, match=rf"(?s)\[gcs\.signing_key_file\] not a valid key file.*signing\.key.*{why}"):
        load_daemon_config(_with_key(tmp_path, text))


def test_a_key_file_every_user_can_read_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"(?s)\[gcs\.signing_key_file\].*mode 0644.*chmod 0640"):
        load_daemon_config(_with_key(tmp_path, 'passphrase = "sesame"\n', 0o644))


@pytest.mark.parametrize(
    ("body", "key"),
    [
        ('vehicle_file = "nowhere.toml"\n' + MINIMAL, "vehicle_file"),
        (MINIMAL + '[acoustic.zenoh]\nconfig_file = "nowhere.json5"\n', r"acoustic\.zenoh\.config_file"),
        (MINIMAL.replace("[board.mavlink]", '[board.can]\ndbc = "nowhere.dbc"\n[board.mavlink]'), r"board\.can\.dbc"),
    ],
)
def test_a_missing_file_is_named(tmp_path: Path, body: str, key: str) -> None:
    with pytest.raises(ConfigError, match=rf"vehicle\.toml: \[{key}\] file not found: .*nowhere"):
        load_daemon_config(_write(tmp_path, body))


def test_the_config_is_frozen(tmp_path: Path) -> None:
    config: DaemonConfig = load_daemon_config(_write(tmp_path, MINIMAL))
    with pytest.raises(ValueError, match="frozen"):
        config.vehicle_id = 3  # type: ignore[misc]


def test_the_failsafe_section_gives_the_vehicle_loop_its_limits_with_the_same_defaults() -> None:
    from autonomy.daemon.config import FailsafeConfig
    from autonomy.vehicle.failsafe import FailsafeLimits

    assert FailsafeConfig().limits(41.185, -8.706) == FailsafeLimits()
    fenced = FailsafeConfig(geofence_lat_lon_deg=[[41.18, -8.71], [41.19, -8.71], [41.19, -8.70]])
    fence = fenced.limits(41.18, -8.71).geofence_ne_m
    assert fence is not None and fence[0] == pytest.approx((0.0, 0.0), abs=1e-6)
    assert fence[1][0] == pytest.approx(1112.0, rel=0.01)  # 0.01 deg of latitude north


# ------------------------------------------------------------------ the mission section


def test_the_mission_waits_for_the_ground_station_by_default(tmp_path: Path) -> None:
    config = load_daemon_config(_write(tmp_path, MINIMAL))
    assert config.mission_path == SCENARIO and not config.mission.autostart
    epoch = config.mission.epoch_utc
    assert epoch is not None and epoch.isoformat() == "2026-06-01T09:00:00+00:00"


def test_a_lone_vehicle_needs_no_epoch(tmp_path: Path) -> None:
    body = MINIMAL.replace("vehicle_id = 2", "vehicle_id = 1").replace("fleet_ids = [1, 2]", "fleet_ids = [1]")
    config = load_daemon_config(_write(tmp_path, body.replace("epoch_utc = 2026-06-01T09:00:00Z\n", "")))
    assert config.mission.epoch_utc is None


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        ("epoch_utc = 2026-06-01T09:00:00\n", r"\[mission\.epoch_utc\] Value error, expected a date-time with"),
        ('epoch_utc = "2026-06-01T09:00:00Z"\n', r"\[mission\.epoch_utc\] Input should be a valid datetime"),
        ("autostart = true\n", r"\[mission\] epoch_utc is required in a fleet of 2 vehicles"),
        ('file = "nowhere.toml"\nepoch_utc = 2026-06-01T09:00:00Z\n', r"\[mission\.file\] file not found: .*nowhere"),
    ],
)
def test_a_bad_mission_section_is_named(tmp_path: Path, extra: str, match: str) -> None:
    body = MINIMAL.replace(f'[mission]\nfile = "{SCENARIO}"\nepoch_utc = 2026-06-01T09:00:00Z\n', "[mission]\n" + extra)
    if "file =" not in extra:
        body = body.replace("[mission]\n", f'[mission]\nfile = "{SCENARIO}"\n')
    with pytest.raises(ConfigError, match=rf"(?s)vehicle\.toml.*{match}"):
        load_daemon_config(_write(tmp_path, body))


def test_a_config_without_a_mission_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"(?s)\[mission\] Field required"):
        block = f'[mission]\nfile = "{SCENARIO}"\nepoch_utc = 2026-06-01T09:00:00Z\n'
        load_daemon_config(_write(tmp_path, MINIMAL.replace(block, "")))
