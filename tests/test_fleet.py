"""`rasauv fleet`: a loopback fleet of processes, its generated configs, `down` by pid, and the whole fleet flown.

The fast tests check what `up` writes before anything runs (distinct ports,
one epoch, every path inside the fleet directory) and that `down` signals
only processes that still run the command line it recorded.  The slow one
is the acceptance test: `rasauv fleet up` with the paper's three vehicles,
real processes over real UDP MAVLink and real Zenoh, MAVProxy on every
vehicle, one daemon killed and restarted as systemd would, `rasauv fleet
down`, and the flight logs read back.
"""

from __future__ import annotations

import functools
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import pytest
from test_daemon_run import NotifySocket, Process
from test_mavproxy_interop import MAVPROXY
from test_mavproxy_interop import Process as GroundStation

from autonomy.cli import main
from autonomy.daemon.config import load_daemon_config
from autonomy.emulate import load_emulate_config
from autonomy.fleet.launch import FleetError, child_environment, default_fleet_dir, start_fleet, stop_fleet
from autonomy.fleet.plan import FleetPlan, Role, free_ports, plan_fleet, write_fleet
from autonomy.fleet.procs import command_line, instances
from autonomy.fleet.state import FleetState, ProcessRecord, latest_fleet_dir, load_fleet_state, save_fleet_state
from autonomy.fleet.status import fleet_contacts, fleet_processes, format_status, query_vehicles
from bridge.errors import ConfigError
from bridge.flightlog import FlightLogReader
from bridge.records import MissionMode

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"
PAPER = SCENARIOS / "paper-fig6.toml"
TABLES = ROOT / "tables" / "remus100"
NOW = datetime(2026, 6, 1, 9, 0, 0, 250_000, tzinfo=UTC)


def _plan(directory: Path, scenario: Path = PAPER, **kwargs: Any) -> FleetPlan:
    return plan_fleet(scenario, directory, TABLES, now_utc=NOW, **kwargs)


@pytest.fixture
def written(tmp_path: Path) -> FleetPlan:
    plan = _plan(tmp_path / "fleet", start_in_s=12.0)
    write_fleet(plan)
    return plan


# ------------------------------------------------------------------ what `up` writes


def _inside(path: Path, directory: Path) -> bool:
    return path.resolve().is_relative_to(directory.resolve())


def test_every_port_of_the_fleet_is_distinct_and_each_link_meets_its_other_end(written: FleetPlan) -> None:
    ports = written.all_ports()
    assert len(ports) == 1 + 4 * 3 and len(set(ports)) == len(ports), ports
    channel = written.channel_endpoint
    gcs = set()
    for vid in written.vehicle_ids:
        daemon = load_daemon_config(written.daemon_config(vid))
        emulator, _ = load_emulate_config(written.emulator_config(vid))
        assert daemon.board.mavlink is not None and emulator.board.mavlink is not None
        assert daemon.board.mavlink.peer == emulator.board.mavlink.bind == f"127.0.0.1:{written.ports[vid].board_udp}"
        assert daemon.acoustic.zenoh.connect == [channel]
        assert emulator.truth is not None and emulator.truth.connect == [channel]
        assert emulator.truth.fleet == daemon.fleet == written.fleet == "paper-fig6"
        assert daemon.gcs.bind == written.gcs_address(vid)
        gcs.add(daemon.gcs.bind)
    assert len(gcs) == 3


def test_the_vehicles_share_one_epoch_ahead_of_now_and_start_on_their_own(written: FleetPlan) -> None:
    epochs = set()
    for vid in written.vehicle_ids:
        daemon = load_daemon_config(written.daemon_config(vid))
        assert daemon.mission.autostart
        assert daemon.fleet_ids == [1, 2, 3]
        epochs.add(daemon.mission.epoch_utc)
    assert epochs == {datetime(2026, 6, 1, 9, 0, 13, tzinfo=UTC)}  # 12 s on, whole seconds, never early
    assert written.epoch_utc - NOW >= timedelta(seconds=12)


def test_every_path_a_process_writes_or_reads_is_inside_the_fleet_directory(written: FleetPlan) -> None:
    d = written.directory
    for vid in written.vehicle_ids:
        daemon = load_daemon_config(written.daemon_config(vid))
        for path in (daemon.log_dir, daemon.state_dir, daemon.mission_path, daemon.path):
            assert _inside(path, d), path
        emulator = tomllib.loads(written.emulator_config(vid).read_text())
        assert _inside(written.vehicle_dir(vid) / emulator["scenario"], d)
    for spec in written.processes():
        assert _inside(spec.log, d)
        assert spec.config is None or _inside(spec.config, d)
    assert written.scenario_file.read_text() == PAPER.read_text()  # a copy, comments and all


def test_the_processes_start_channel_first_then_emulators_then_daemons_with_this_python(written: FleetPlan) -> None:
    specs = written.processes()
    assert [s.name for s in specs] == [
        "channel", "emulator-1", "emulator-2", "emulator-3", "daemon-1", "daemon-2", "daemon-3",
    ]  # fmt: skip
    assert [s.role for s in specs] == [Role.CHANNEL, *[Role.EMULATOR] * 3, *[Role.DAEMON] * 3]
    for s in specs:
        assert s.argv[:3] == (sys.executable, "-m", "autonomy.cli")
    assert specs[0].argv[specs[0].argv.index("--listen") + 1] == written.channel_endpoint
    assert specs[4].argv[3:] == ("daemon", "--config", str(written.daemon_config(1)))


def test_vehicles_keeps_the_scenarios_first_n_and_the_fleet_shrinks_with_it(tmp_path: Path) -> None:
    plan = _plan(tmp_path / "fleet", vehicles=2)
    write_fleet(plan)
    assert plan.vehicle_ids == (1, 2)
    assert load_daemon_config(plan.daemon_config(2)).fleet_ids == [1, 2]
    assert [s.name for s in plan.processes()] == ["channel", "emulator-1", "emulator-2", "daemon-1", "daemon-2"]
    copy = plan.scenario_file.read_text()
    assert copy.count("[[vehicles]]") == 2 and "[[obstacles]]   # O1" in copy


@pytest.mark.parametrize(
    ("scenario", "vehicles", "match"),
    [
        (PAPER, 4, r"--vehicles 4: expected 1 to 3, the \[\[vehicles\]\] of .*paper-fig6\.toml"),
        (
            SCENARIOS / "survey-surfacing.toml",
            1,
            r"(?s)survey-surfacing\.toml with --vehicles 1: invalid scenario.*\[\[surfacing\]\] vehicle 2 is not one",
        ),
    ],
    ids=["too-many", "a-surfacing-of-one-left-out"],
)
def test_vehicles_the_scenario_cannot_give_are_refused_naming_why(
    tmp_path: Path, scenario: Path, vehicles: int, match: str
) -> None:
    with pytest.raises(ConfigError, match=match):
        _plan(tmp_path / "fleet", scenario=scenario, vehicles=vehicles)


def test_a_directory_that_holds_a_fleet_is_not_reused(written: FleetPlan) -> None:
    written.state_file.write_text("{}")
    with pytest.raises(ConfigError, match=r"already holds a fleet \(fleet\.json\); `rasauv fleet down --dir"):
        _plan(written.directory)


def test_a_child_gets_an_absolute_pythonpath_and_not_the_callers_notify_socket(tmp_path: Path) -> None:
    env, added = child_environment(
        {"NOTIFY_SOCKET": "@ours"}, {"PYTHONPATH": ".", "NOTIFY_SOCKET": "/run/systemd/notify", "WATCHDOG_USEC": "5"}
    )
    assert env["PYTHONPATH"] == str(Path(".").resolve()) and env["NOTIFY_SOCKET"] == "@ours"
    assert "WATCHDOG_USEC" not in env
    assert added == {"PYTHONUNBUFFERED": "1", "NOTIFY_SOCKET": "@ours", "PYTHONPATH": str(Path(".").resolve())}


def test_down_and_status_find_the_latest_fleet_or_say_there_is_none(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"no fleet in .*runs/ .*give --dir DIR, or start one with `rasauv fleet up`"):
        latest_fleet_dir(tmp_path / "runs")
    for stamp in ("20260601-090000", "20260601-100000", "20260531-235959"):
        (tmp_path / "runs" / f"fleet-{stamp}").mkdir(parents=True)
        (tmp_path / "runs" / f"fleet-{stamp}" / "fleet.json").write_text("{}")
    assert latest_fleet_dir(tmp_path / "runs").name == "fleet-20260601-100000"
    assert default_fleet_dir(tmp_path / "runs", datetime(2026, 6, 1, 10, 0, 0)).name == "fleet-20260601-100000-2"


# ------------------------------------------------------------------ `down`: by pid, only ours


def _state(directory: Path, records: list[ProcessRecord]) -> FleetState:
    state = FleetState(
        fleet="t",
        directory=str(directory),
        scenario=str(PAPER),
        scenario_source=str(PAPER),
        epoch_utc=NOW,
        created_utc=NOW,
        phase="up",
        channel_endpoint="tcp/127.0.0.1:1",
        ground_stations={},
        processes=records,
    )
    save_fleet_state(state, directory)
    return state


def _record(name: str, role: Role, pid: int, argv: list[str]) -> ProcessRecord:
    return ProcessRecord(
        name=name, role=role, vehicle_id=1, pid=pid, argv=argv, env={}, cwd="/", log="/dev/null", config=None,
        started_utc=NOW,
    )  # fmt: skip


def _sleeper(*marker: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)", *marker])


@pytest.fixture
def sleepers() -> Iterator[list[subprocess.Popen[bytes]]]:
    started: list[subprocess.Popen[bytes]] = []
    yield started
    for p in started:
        if p.poll() is None:
            p.kill()
        p.wait()


def _wait_for_command_line(pid: int, argv: list[str]) -> None:
    deadline = time.monotonic() + 10.0
    while command_line(pid) != tuple(argv) and time.monotonic() < deadline:
        time.sleep(0.02)


def test_down_leaves_alone_a_pid_that_now_runs_another_command_line(
    tmp_path: Path, sleepers: list[subprocess.Popen[bytes]]
) -> None:
    stranger = _sleeper("--someone-elses")
    sleepers.append(stranger)
    ours = [sys.executable, "-m", "autonomy.cli", "daemon", "--config", str(tmp_path / "vehicle-1" / "daemon.toml")]
    _wait_for_command_line(stranger.pid, [sys.executable, "-c", "import time; time.sleep(60)", "--someone-elses"])
    _state(tmp_path, [_record("daemon-1", Role.DAEMON, stranger.pid, ours)])
    said: list[str] = []
    assert stop_fleet(tmp_path, said.append, timeout_s=2.0) == 0
    assert stranger.poll() is None, "down signalled a process that is not the fleet's"
    assert any(
        re.search(
            rf"daemon-1: pid {stranger.pid} now runs `.*--someone-elses`, not the fleet's daemon-1: left alone", s
        )
        for s in said
    ), said
    assert load_fleet_state(tmp_path).phase == "down"


def test_down_stops_the_recorded_process_and_one_restarted_with_its_command_line(
    tmp_path: Path, sleepers: list[subprocess.Popen[bytes]]
) -> None:
    marker = str(tmp_path / "vehicle-2" / "daemon.toml")
    argv = [sys.executable, "-c", "import time; time.sleep(60)", marker]
    first = _sleeper(marker)
    first.kill()
    first.wait()  # the recorded one died (SIGKILL) ...
    again = _sleeper(marker)  # ... and was started again, as systemd would, with the same command line
    sleepers.append(again)
    emulator_argv = [sys.executable, "-c", "import time; time.sleep(60)", str(tmp_path / "emulate.toml")]
    emulator = _sleeper(str(tmp_path / "emulate.toml"))
    sleepers.append(emulator)
    _wait_for_command_line(again.pid, argv)
    _wait_for_command_line(emulator.pid, emulator_argv)
    _state(
        tmp_path,
        [
            _record("daemon-2", Role.DAEMON, first.pid, argv),
            _record("emulator-2", Role.EMULATOR, emulator.pid, emulator_argv),
        ],
    )
    assert [p.note for p in fleet_processes(load_fleet_state(tmp_path))] == [
        f"restarted since up: running as pid {again.pid}",
        "running",
    ]
    said: list[str] = []
    assert stop_fleet(tmp_path, said.append, timeout_s=5.0) == 0
    assert again.wait(timeout=5.0) == -signal.SIGTERM and emulator.wait(timeout=5.0) == -signal.SIGTERM
    assert f"daemon-2 (pid {first.pid}): not running (it had exited)" in said
    assert any(s.startswith(f"daemon-2 (restarted since up) (pid {again.pid}): stopped by SIGTERM") for s in said)
    assert said.index(next(s for s in said if s.startswith("daemon-2 (restarted"))) < said.index(
        next(s for s in said if s.startswith("emulator-2"))
    ), "the daemons stop before their boards"
    assert instances(argv) == []


def test_status_of_a_fleet_that_is_not_running_says_so_and_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    state = _state(tmp_path, [_record("daemon-1", Role.DAEMON, 2**22 + 12345, ["nothing", "like", "it"])])
    state = state.model_copy(update={"ground_stations": {1: "127.0.0.1:9"}})
    save_fleet_state(state, tmp_path)
    reports = query_vehicles(state.ground_stations, timeout_s=0.5)
    lines = format_status(state, fleet_processes(state), reports, NOW + timedelta(seconds=42))
    assert lines[0].startswith(f"fleet t in {tmp_path} (up): mission time 42 s")
    assert re.search(r"daemon-1\s+\d+\s+not running", "\n".join(lines))
    assert re.search(r"^  1\s+-\s+-\s+-\s+no answer\s+127\.0\.0\.1:9\s+-$", "\n".join(lines), re.M), lines
    assert main(["fleet", "status", "--dir", str(tmp_path), "--timeout", "0.5"]) == 1
    assert "no answer" in capsys.readouterr().out
    assert main(["fleet", "status", "--dir", str(tmp_path), "--timeout", "0.5", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["vehicles"][0]["answered"] is False and data["processes"][0]["running"] is False


def test_status_shows_each_vehicles_contacts_from_its_emulators_file_and_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "emulate.toml"
    config.write_text(f'vehicle_id = 2\nscenario = "{PAPER}"\n[board.mavlink]\nbind = "127.0.0.1:9"\n')
    (tmp_path / "contacts.jsonl").write_text(
        '{"utc": "2027-01-15T08:03:38.100+00:00", "t_s": 218.1, "vehicle": 2, "with_vehicle": null, '
        '"penetration_m": 0.31}\n'
        "not json\n"
        '{"t_s": "soon", "vehicle": 2, "with_vehicle": 1, "penetration_m": 0.2}\n'
        '{"utc": "2026-06-01T09:03:50.250+00:00", "t_s": 231.7, "vehicle": 2, "with_vehicle": 3, '
        '"penetration_m": 0.12}\n'
    )
    record = _record("emulator-2", Role.EMULATOR, 2**22 + 12346, ["nothing"])
    record = record.model_copy(update={"vehicle_id": 2, "config": str(config)})
    state = _state(tmp_path, [record]).model_copy(update={"ground_stations": {2: "127.0.0.1:9"}})
    save_fleet_state(state, tmp_path)
    contacts = fleet_contacts(state)
    assert contacts.total == 2 and contacts.unreadable == 2
    reports = query_vehicles(state.ground_stations, timeout_s=0.5)
    text = "\n".join(format_status(state, fleet_processes(state), reports, NOW, contacts))
    assert "2 (last: vehicle 3, 0.12 m in, at 230 s)" in text and "CONTACTS: 2" in text, "in mission time"
    assert "2 line(s) of the emulators' contact files were not contact records" in text
    assert main(["fleet", "status", "--dir", str(tmp_path), "--timeout", "0.5", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["contacts"] == 2 and data["contact_lines_unreadable"] == 2
    assert [c["with_vehicle"] for c in data["vehicles"][0]["contacts"]] == [None, 3]


# ------------------------------------------------------------------ the acceptance test: a fleet flown for a minute

FLEET_S = 60.0
"""The fleet runs at least this long, from `up` returning to `down`."""
KILLED = 3
"""The daemon killed and restarted: not vehicle 1, the coordinator (its loss would hand coordination over)."""


def _mcaps(directory: Path, vehicle_id: int) -> list[Path]:
    return sorted((directory / f"vehicle-{vehicle_id}" / "log").glob("*.mcap"))


def _navs_heard(directory: Path, receiver: int, sender: int, after_t_s: float = -math.inf) -> list[float]:
    """Mission times after ``after_t_s`` at which ``receiver``'s flight logs show a NAV from ``sender``.

    A file still being written counts, up to its last whole chunk.
    """
    times = []
    for path in _mcaps(directory, receiver):
        with FlightLogReader(path) as reader:
            for m in reader.messages(["/acoustic/rx"]):
                p = m.payload
                nav = any(x["type"] == "NAV" for x in p["messages"])
                if p["accepted"] and p["source_id"] == sender and nav and m.t_s > after_t_s:
                    times.append(m.t_s)
    return times


def _wait(what: str, check: Any, timeout_s: float, every_s: float = 1.0) -> Any:
    deadline = time.monotonic() + timeout_s
    while True:
        value = check()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout_s:g} s")
        time.sleep(every_s)


def _heartbeat_mode(gcs: GroundStation, vehicle_id: int) -> int:
    """The custom_mode of ``vehicle_id``'s latest HEARTBEAT, as MAVProxy shows it."""
    gcs.type(f"vehicle {vehicle_id}")
    gcs.expect(rf"Set vehicle {vehicle_id} ")
    m = gcs.ask("status HEARTBEAT", r"HEARTBEAT \{type : 12, autopilot : 0, base_mode : \d+, custom_mode : (\d+)")
    return int(m.group(1))


@dataclass
class Flight:
    """What the test saw of one fleet, start to end."""

    directory: Path
    up: subprocess.CompletedProcess[str]
    state: FleetState
    detected: list[str] = field(default_factory=list)
    modes_before: dict[int, int] = field(default_factory=dict)
    mode_after: tuple[int, int] | None = None  # (restarted vehicle's, vehicle 1's)
    kill_utc_s: float = 0.0
    restart_t_s: float = 0.0
    restarted: Process | None = None
    restart_ready: dict[str, str] = field(default_factory=dict)
    status: subprocess.CompletedProcess[str] | None = None
    down: subprocess.CompletedProcess[str] | None = None
    up_for_s: float = 0.0
    left_running: list[int] = field(default_factory=list)


def _cli(*args: str, timeout_s: float = 180.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "autonomy.cli", *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout_s
    )


def _fly(tmp_path: Path) -> Iterator[Flight]:
    directory = tmp_path / "fleet"
    # The command's default margin: under `pytest -n 2` the other worker's simulations slow the start-up.
    up = _cli("fleet", "up", "--dir", str(directory), "--start-in", "20")
    assert up.returncode == 0, up.stdout + up.stderr
    up_at = time.monotonic()
    flight = Flight(directory, up, load_fleet_state(directory))
    gcs = None
    notify = NotifySocket(tmp_path / "notify.sock")
    try:
        assert MAVPROXY is not None
        masters = [f"--master=udpout:{flight.state.ground_stations[vid]}" for vid in (1, 2, 3)]
        (tmp_path / "mavproxy").mkdir()
        gcs = GroundStation(
            [sys.executable, MAVPROXY, *masters, "--nowait", f"--state-basedir={tmp_path / 'mavproxy'}",
             "--default-modules=link,mode"],
            tmp_path,
            stdin=True,
        )  # fmt: skip
        for vid in (1, 2, 3):
            flight.detected.append(gcs.expect(rf"Detected vehicle {vid}:1 on link \d", timeout_s=30.0, already=True)[0])
        for vid in (1, 2, 3):
            flight.modes_before[vid] = _heartbeat_mode(gcs, vid)

        # Vehicle 3 is on the link (both others have its NAV), then killed as a crash would, and started again.
        for receiver in (1, 2):
            _wait(
                f"vehicle {receiver} hears a NAV of vehicle {KILLED}",
                functools.partial(_navs_heard, directory, receiver, KILLED),
                60.0,
            )
        record = flight.state.record(f"daemon-{KILLED}")
        flight.kill_utc_s = time.time()
        os.kill(record.pid, signal.SIGKILL)
        _wait("the killed daemon gone", lambda: command_line(record.pid) is None, 5.0, every_s=0.05)
        env = {**record.env, "NOTIFY_SOCKET": str(notify.path)}
        flight.restarted = Process(record.argv, env)
        flight.restart_ready = notify.wait_for("READY", timeout_s=60.0)
        flight.restart_t_s = time.time() - flight.state.epoch_utc.timestamp()
        for receiver in (1, 2):
            _wait(
                f"vehicle {receiver} hears vehicle {KILLED} again after its restart",
                functools.partial(_navs_heard, directory, receiver, KILLED, flight.restart_t_s),
                45.0,
            )

        def same_mode() -> tuple[int, int] | None:
            modes = (_heartbeat_mode(gcs, KILLED), _heartbeat_mode(gcs, 1))
            return modes if modes[0] == modes[1] else None

        flight.mode_after = _wait("the restarted vehicle back in the fleet's mode", same_mode, 20.0)
        flight.status = _cli("fleet", "status", "--dir", str(directory))
        time.sleep(max(0.0, FLEET_S - (time.monotonic() - up_at)))
        flight.up_for_s = time.monotonic() - up_at
        flight.down = _cli("fleet", "down", "--dir", str(directory))
        flight.left_running = [pid for rec in flight.state.processes for pid in instances(rec.argv)]
        yield flight
    finally:
        if gcs is not None:
            gcs.type("exit")
            gcs.stop()
        if (directory / "fleet.json").is_file() and load_fleet_state(directory).phase != "down":
            stop_fleet(directory, lambda line: None, timeout_s=5.0)
        if flight.restarted is not None and flight.restarted.proc.poll() is None:
            flight.restarted.stop(signal.SIGKILL)
        notify.close()


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Flight]:
    if MAVPROXY is None:
        pytest.skip("MAVProxy is not installed (make test installs it)")
    yield from _fly(tmp_path_factory.mktemp("fleet"))


@pytest.mark.slow
def test_up_prints_where_each_ground_station_connects_and_mavproxy_sees_every_vehicles_heartbeat(
    flight: Flight,
) -> None:
    out = flight.up.stdout
    for vid in (1, 2, 3):
        assert f"vehicle {vid}   mavproxy.py --master=udpout:{flight.state.ground_stations[vid]}" in out, out
    assert re.search(r"mission epoch \S+Z \(in \d+ s, autostart\)", out), out  # every daemon ready before the epoch
    assert len(flight.detected) == 3
    # MAVProxy's HEARTBEAT of each: a submarine, in the mission's first mode (IDLE before the epoch, then LOITER).
    assert set(flight.modes_before.values()) <= {int(MissionMode.IDLE), int(MissionMode.LOITER)}, flight.modes_before


@pytest.mark.slow
def test_the_vehicles_hear_each_others_nav_frames(flight: Flight) -> None:
    for receiver in (1, 2, 3):
        for sender in {1, 2, 3} - {receiver}:
            assert _navs_heard(flight.directory, receiver, sender), f"vehicle {receiver} never heard {sender}'s NAV"
    channel_log = (flight.directory / "logs" / "channel.log").read_text()
    assert re.search(r"stopped \(SIGTERM\): \d+ frames transmitted, \d+ receptions delivered \(1->2 \d+", channel_log)
    assert "lost.no_truth" not in channel_log and "no_truth" not in channel_log  # every emulator's truth arrived


@pytest.mark.slow
def test_a_killed_daemon_started_again_resumes_from_its_snapshot_and_rejoins_the_fleet(flight: Flight) -> None:
    assert flight.restarted is not None
    assert "READY" in flight.restart_ready
    flight.restarted.expect(r"mission snapshot at [\d.]+ s of the mission: resumed mode (LOITER|A) \(triangle\)")
    assert not any("mission started" in line for line in flight.restarted.seen), "restarted afresh, not resumed"
    for receiver in (1, 2):  # its NAV frames heard again by the others
        assert _navs_heard(flight.directory, receiver, KILLED, flight.restart_t_s)
    assert flight.mode_after is not None and flight.mode_after[0] == flight.mode_after[1]  # MAVProxy: the fleet's mode
    assert flight.status is not None
    assert flight.status.returncode == 0, flight.status.stdout
    assert re.search(
        rf"daemon-{KILLED}\s+\d+\s+restarted since up: running as pid {flight.restarted.proc.pid}", flight.status.stdout
    )


@pytest.mark.slow
def test_down_stops_every_process_of_the_fleet_after_a_minute_up(flight: Flight) -> None:
    assert flight.up_for_s >= FLEET_S
    assert flight.down is not None
    assert flight.down.returncode == 0, flight.down.stdout + flight.down.stderr
    assert flight.left_running == []
    assert flight.restarted is not None and flight.restarted.proc.wait(timeout=10.0) == 0  # SIGTERM: a clean stop
    out = flight.down.stdout
    assert re.search(rf"daemon-{KILLED} \(pid \d+\): not running \(it had exited\)", out), out
    assert re.search(rf"daemon-{KILLED} \(restarted since up\) \(pid \d+\): stopped by SIGTERM", out), out
    assert out.index("daemon-1 ") < out.index("emulator-1 ") < out.index("channel ")
    assert load_fleet_state(flight.directory).phase == "down"


@pytest.mark.slow
def test_every_flight_log_reads_back_and_the_killed_one_ends_within_a_second_of_the_kill(flight: Flight) -> None:
    from mcap.reader import make_reader

    for vid in (1, 2, 3):
        for path in _mcaps(flight.directory, vid):
            if path == _mcaps(flight.directory, KILLED)[0]:
                continue  # the killed run's: torn, read below
            with path.open("rb") as f:
                assert sum(1 for _ in make_reader(f).iter_messages()) > 100, path
    killed, restarted = _mcaps(flight.directory, KILLED)
    with FlightLogReader(killed) as reader:
        last = max(m.t_s for m in reader.messages())
    assert reader.truncated, "the killed daemon's log should end without its footer"
    kill_t = flight.kill_utc_s - flight.state.epoch_utc.timestamp()
    assert kill_t - last <= 1.0, f"the killed run's log ends {kill_t - last:.2f} s before the kill"
    with FlightLogReader(restarted) as reader:
        list(reader.messages())
    assert reader.complete


@pytest.mark.slow
def test_report_scores_the_run_from_the_truth_logs_and_the_flight_logs(flight: Flight) -> None:
    report = _cli("fleet", "report", "--dir", str(flight.directory), "--json")
    assert report.returncode == 1, "a minute of the paper's mission reaches no goal"
    summary = json.loads(report.stdout)
    assert summary["problems"] == [], "the killed daemon's torn log is read too"
    assert [f.split(":")[0] for f in summary["expect_failures"]] == ["reach_goal", "mode_subsequence"], "a minute in"
    assert summary["collisions"] == 0 and summary["contacts"] == [] and summary["aborts"] == 0
    assert summary["sim_time_s"] > FLEET_S - 25.0, "the truth covers the mission since the epoch"
    assert summary["min_separation_m"] > 3.0 and summary["min_clearance_m"] > 20.0
    assert summary["ekf_position_rms_m"] < 5.0, "the estimates line up with the truth on the mission clock"
    assert [m["mode"] for m in summary["mode_trace"]][:1] == ["LOITER"]
    restarted = summary["vehicles"][str(KILLED)]
    assert len(restarted["logs"]) == 2 and restarted["controller"]["steps"] > 100


@pytest.mark.slow
def test_a_process_that_cannot_start_fails_up_naming_it_and_its_log_and_nothing_is_left_running(
    tmp_path: Path,
) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = int(taken.getsockname()[1])

        def ports(udp: int, tcp: int) -> tuple[list[int], list[int]]:
            u, t = free_ports(udp, tcp)
            return [u[0], port, *u[2:]], t  # vehicle 1's ground-station port is someone else's

        plan = plan_fleet(PAPER, tmp_path / "fleet", TABLES, vehicles=1, start_in_s=30.0, ports=ports)
        said: list[str] = []
        with pytest.raises(FleetError) as failed:
            start_fleet(plan, said.append)
    message = str(failed.value)
    assert re.search(r"daemon-1 exited with 2 before it was ready; its log .*logs/daemon-1\.log ends:", message)
    assert re.search(rf"\| rasauv: error: .*daemon\.toml: \[gcs\] udp transport: cannot bind .*:{port}", message)
    state = load_fleet_state(plan.directory)
    assert state.phase == "failed" and [p.name for p in state.processes] == ["channel", "emulator-1", "daemon-1"]
    assert [pid for rec in state.processes for pid in instances(rec.argv)] == []
    assert any(s.startswith("channel (pid") for s in said)
