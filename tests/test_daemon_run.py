"""`rasauv daemon`: checked, then flown against `rasauv emulate` as separate processes over real wires.

The wires are the real ones: the board's MAVLink over UDP to an emulator
process, the ground station's MAVLink over UDP (a pymavlink codec here plays
the operator), the acoustic link on a Zenoh session that connects to the
daemon's listen endpoint, systemd's notify socket as a bound AF_UNIX datagram
socket.  One emulator serves the whole module; the daemon runs one after the
other against it: a first run started from the ground station and stopped
with SIGTERM, a second that resumes from the first's snapshot and is killed
with SIGKILL, and a run with a damaged snapshot.
"""

from __future__ import annotations

import math
import os
import queue
import re
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pymap3d
import pytest

from autonomy.cli import main
from autonomy.daemon.check import check_daemon
from autonomy.daemon.resume import snapshot_epoch_utc_s
from autonomy.daemon.state import load_snapshot
from bridge.acoustic.codec import FrameCodec
from bridge.acoustic.messages import NavMessage
from bridge.acoustic.transport import ZenohLinkConfig, open_zenoh_session, tx_key
from bridge.flightlog import FlightLogReader
from bridge.mavlink.dialect import AUTONOMY_COMPONENT_ID, GCS_COMPONENT_ID, mavlink, new_codec
from bridge.records import MissionMode
from bridge.transport import UdpAddress, UdpTransport

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "config" / "scenarios" / "paper-fig6.toml"
FLEET = "daemontest"
# A fast acoustic link for the test (slot 0.92 s, cycle 2.8 s): at 80 bps a NAV goes out every 14 s.
EPOCH = datetime.now(UTC).replace(hour=0, minute=0, second=0, microsecond=0).isoformat().replace("+00:00", "Z")
"""The fleet's epoch: this UTC day's midnight, so mission time is the seconds since."""
UPLOADED_PATH = [(0.0, 0.0), (500.0, 0.0)]
COMMS = "[comms]\nbitrate_bps = 800.0\nframe_bytes = 32\nmax_range_m = 150.0\nloss_probability = 0.0\n"


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Ports:
    board: int = field(default_factory=free_port)
    gcs: int = field(default_factory=free_port)
    zenoh: int = field(default_factory=lambda: free_port(socket.SOCK_STREAM))


def mission_file(directory: Path) -> Path:
    """paper-fig6 with the test's fast acoustic link, launched 10 m further on.

    On the path (progress >= 0) from the start: a NAV carries the progress as 0..20 km, and the
    vehicle loop holds back a NAV of a vehicle still short of the path's start (paper-fig6's
    launch, 5 m short, is silent on the link for its first 16 s).
    """
    text = SCENARIO.read_text()
    text = re.sub(r"\[comms\]\n(?:[a-z_]+ = [^\n]*\n)+", COMMS, text)
    text = text.replace("start = [-5.0, 0.0, 0.0]", "start = [5.0, 0.0, 0.0]")
    text = text.replace("start = [-15.0, ", "start = [-5.0, ")
    path = directory / "mission.toml"
    path.write_text(text)
    return path


def daemon_config(directory: Path, ports: Ports, mission: Path, extra: str = "", mission_extra: str = "") -> Path:
    path = directory / "vehicle-1.toml"
    path.write_text(
        f"""vehicle_id = 1
fleet = "{FLEET}"
fleet_ids = [1, 2, 3]
table_dir = "{ROOT / "tables" / "remus100"}"

[board.mavlink]
peer = "127.0.0.1:{ports.board}"

[gcs]
bind = "127.0.0.1:{ports.gcs}"

[acoustic]
bitrate_bps = 800.0
max_range_m = 150.0

[acoustic.zenoh]
listen = ["tcp/127.0.0.1:{ports.zenoh}"]

[mission]
file = "{mission}"
epoch_utc = {EPOCH}
{mission_extra}
[log]
directory = "log"

[state]
directory = "state"
{extra}"""
    )
    return path


class Process:
    """A child process whose stderr lines a thread collects, so that waiting for one never blocks the test."""

    def __init__(self, argv: list[str], env: dict[str, str] | None = None) -> None:
        self.proc = subprocess.Popen(
            argv,
            cwd=ROOT,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})},
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        assert self.proc.stderr is not None
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.put(line.rstrip("\n"))

    def _take(self, timeout_s: float) -> str | None:
        try:
            line = self.lines.get(timeout=timeout_s)
        except queue.Empty:
            return None
        self.seen.append(line)
        return line

    def expect(self, pattern: str, timeout_s: float = 30.0) -> re.Match[str]:
        regex = re.compile(pattern)
        for line in self.seen:
            if m := regex.search(line):
                return m
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            line = self._take(0.05)
            if line is not None and (m := regex.search(line)):
                return m
            if line is None and self.proc.poll() is not None and self.lines.empty():
                break
        tail = "\n".join(self.seen[-30:])
        raise AssertionError(f"no line matching {pattern!r} within {timeout_s} s; last lines:\n{tail}")

    def drain(self) -> list[str]:
        while self._take(0.0) is not None:
            pass
        return self.seen

    def stop(self, sig: signal.Signals = signal.SIGTERM, timeout_s: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            code = self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait()
        time.sleep(0.1)
        self.drain()
        return code


class NotifySocket:
    """systemd's side of sd_notify: a bound AF_UNIX datagram socket; every datagram kept as a dict."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.messages: list[dict[str, str]] = []

    def _read(self, timeout_s: float) -> None:
        while select.select([self.sock], [], [], timeout_s)[0]:
            data = self.sock.recv(4096).decode()
            self.messages.append(dict(line.split("=", 1) for line in data.splitlines() if "=" in line))
            timeout_s = 0.0

    def wait_for(self, key: str, timeout_s: float = 30.0) -> dict[str, str]:
        deadline = time.monotonic() + timeout_s
        while True:
            for m in self.messages:
                if key in m:
                    return m
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"no {key} within {timeout_s} s; got {self.messages[-5:]}")
            self._read(min(left, 0.1))

    def count(self, key: str) -> int:
        self._read(0.0)
        return sum(1 for m in self.messages if key in m)

    def close(self) -> None:
        self.sock.close()


class GroundStation:
    """An operator's MAVLink ground station (system 255) on UDP, talking to the daemon's [gcs] bind."""

    def __init__(self, port: int) -> None:
        self.udp = UdpTransport(bind=UdpAddress("127.0.0.1", 0), peer=UdpAddress("127.0.0.1", port))
        self.codec = new_codec(255, GCS_COMPONENT_ID)
        self.received: list[Any] = []

    def send(self, msg: Any) -> None:
        self.udp.send(msg.pack(self.codec))
        self.codec.seq = (self.codec.seq + 1) % 256

    def hello(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))

    def command(self, command: int, *params: float) -> None:
        p = [*params, *([0.0] * (7 - len(params)))]
        self.send(mavlink.MAVLink_command_long_message(1, AUTONOMY_COMPONENT_ID, command, 0, *p))

    def upload(self, points_ne_m: list[tuple[float, float]], depth_m: float = 2.0) -> Any:
        """The mission protocol: MISSION_COUNT, one MISSION_ITEM_INT per request; the vehicle's MISSION_ACK."""
        self.send(mavlink.MAVLink_mission_count_message(1, AUTONOMY_COMPONENT_ID, len(points_ne_m), 0))
        for seq, (north, east) in enumerate(points_ne_m):
            self.wait("MISSION_REQUEST_INT", seq=seq)
            lat, lon, _ = pymap3d.ned2geodetic(north, east, 0.0, 41.1850, -8.7060, 0.0)
            self.send(
                mavlink.MAVLink_mission_item_int_message(
                    1, AUTONOMY_COMPONENT_ID, seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                    mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, math.nan, round(lat * 1e7), round(lon * 1e7),
                    -depth_m, 0,
                )
            )  # fmt: skip
        return self.wait("MISSION_ACK")

    def wait(self, kind: str, timeout_s: float = 10.0, **fields: Any) -> Any:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.hello()
            select.select([self.udp.fileno()], [], [], 0.1)
            for datagram in self.udp.receive():
                for m in self.codec.parse_buffer(datagram) or []:
                    self.received.append(m)
                    if m.get_type() == kind and all(getattr(m, k) == v for k, v in fields.items()):
                        return m
        raise AssertionError(f"no {kind} {fields} within {timeout_s} s")

    def close(self) -> None:
        self.udp.close()


class AcousticListener:
    """A Zenoh peer that connects to the daemon's listen endpoint and keeps what vehicle 1 transmits."""

    def __init__(self, port: int) -> None:
        self.session = open_zenoh_session(ZenohLinkConfig(fleet=FLEET, connect=[f"tcp/127.0.0.1:{port}"]))
        self.frames: queue.Queue[bytes] = queue.Queue()
        self.subscriber = self.session.declare_subscriber(
            tx_key(FLEET, 1), lambda sample: self.frames.put(sample.payload.to_bytes())
        )

    def nav(self, timeout_s: float) -> NavMessage:
        codec = FrameCodec(32)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                data = self.frames.get(timeout=0.1)
            except queue.Empty:
                continue
            for message in codec.decode(data, time.time()).messages:
                if isinstance(message, NavMessage):
                    return message
        raise AssertionError(f"no NAV frame from vehicle 1 within {timeout_s} s")

    def close(self) -> None:
        self.subscriber.undeclare()  # type: ignore[no-untyped-call]
        self.session.close()  # type: ignore[no-untyped-call]


def start_daemon(config: Path, notify: NotifySocket | None = None) -> Process:
    env = {"WATCHDOG_USEC": "1000000"}
    if notify is not None:
        env["NOTIFY_SOCKET"] = str(notify.path)
    return Process([sys.executable, "-m", "autonomy.cli", "daemon", "--config", str(config)], env)


def log_messages(path: Path) -> tuple[list[Any], FlightLogReader]:
    with FlightLogReader(path) as reader:
        messages = list(reader.messages())
    return messages, reader


# ------------------------------------------------------------------ --check and config errors (fast, in process)


@pytest.fixture
def config_dir(tmp_path: Path) -> tuple[Path, Ports]:
    ports = Ports()
    return daemon_config(tmp_path, ports, mission_file(tmp_path)), ports


def test_check_passes_on_a_good_config(config_dir: tuple[Path, Ports]) -> None:
    lines: list[str] = []
    assert check_daemon(config_dir[0], out=lines.append) == 0, "\n".join(lines)
    names = [line.split()[1] for line in lines]
    assert names == ["config", "vehicle", "tables", "mission", "snapshot", "board", "gcs", "zenoh", "log", "state"]
    assert all(line.startswith("ok") for line in lines), "\n".join(lines)


def _taken_udp(port: int) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port))
    return s


def _taken_tcp(port: int) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind(("127.0.0.1", port))
    s.listen()
    return s


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    path.write_text(text.replace(old, new) if old else text + new)


TABLES = f'table_dir = "{ROOT / "tables" / "remus100"}"'


@pytest.mark.parametrize(
    ("break_it", "name", "match"),
    [
        (lambda d, p: _taken_udp(p.gcs), "gcs", r"\[gcs\.bind\] 127\.0\.0\.1:\d+: cannot bind"),
        (lambda d, p: _taken_tcp(p.zenoh), "zenoh", r"\[acoustic\.zenoh\.listen\] tcp/127\.0\.0\.1:\d+: cannot bind"),
        (
            lambda d, p: _edit(d / "mission.toml", "", "[path2]\n"),
            "mission",
            r"mission\.toml: invalid scenario.*\[path2\] unknown key",
        ),
        (
            lambda d, p: _edit(d / "mission.toml", "bitrate_bps = 800.0", "bitrate_bps = 80.0"),
            "mission",
            r"\[acoustic\.bitrate_bps\] 800 differs from \[comms\] bitrate_bps 80 of the mission",
        ),
        (
            lambda d, p: _edit(d / "vehicle-1.toml", "fleet_ids = [1, 2, 3]", "fleet_ids = [1, 2]"),
            "mission",
            r"\[fleet_ids\] \[1, 2\] differ from the \[\[vehicles\]\] ids \[1, 2, 3\]",
        ),
        (
            lambda d, p: _edit(d / "vehicle-1.toml", TABLES, 'table_dir = "none"'),
            "tables",
            r"none: not built .*rasauv tables build",
        ),
        (
            lambda d, p: _edit(d / "vehicle-1.toml", "", "[rates]\nestimator_hz = 0\n"),
            "config",
            r"\[rates\.estimator_hz\] Input should be greater than 0",
        ),
    ],
    ids=["gcs-port", "zenoh-port", "mission-key", "comms-differ", "fleet-differs", "no-tables", "bad-rate"],
)
def test_check_names_the_problem(config_dir: tuple[Path, Ports], break_it: Any, name: str, match: str) -> None:
    path, ports = config_dir
    held = break_it(path.parent, ports)
    try:
        lines: list[str] = []
        assert check_daemon(path, out=lines.append) == 2
    finally:
        if isinstance(held, socket.socket):
            held.close()
    failed = [line for line in lines if line.startswith("FAIL")]
    assert len(failed) == 1 and failed[0].split()[1] == name, "\n".join(lines)
    assert re.search(match, failed[0]), failed[0]


def test_a_config_error_exits_2_naming_the_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = daemon_config(tmp_path, Ports(), mission_file(tmp_path), extra="[failsafe]\nboard_silence_s = 1.0\n")
    assert main(["daemon", "--config", str(path)]) == 2
    assert re.search(r"(?s)vehicle-1\.toml.*\[failsafe\.board_silence_s\] unknown key", capsys.readouterr().err)


def test_a_port_taken_at_the_start_exits_2_naming_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ports = Ports()
    path = daemon_config(tmp_path, ports, mission_file(tmp_path))
    with _taken_udp(ports.gcs):
        assert main(["daemon", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert re.search(r"rasauv: error: .*vehicle-1\.toml: \[gcs\] udp transport: cannot bind 127\.0\.0\.1:\d+", err), err


# ------------------------------------------------------------------ the daemon in real time


@dataclass
class Run:
    """One daemon run, and what the test's side of the wires saw of it."""

    daemon: Process
    notify: NotifySocket
    log_path: Path
    exit_code: int | None = None
    nav: NavMessage | None = None
    heartbeat: Any = None
    watchdog_pings: int = 0
    kill_utc_s: float | None = None
    snapshot_progress_m: float | None = None
    upload_ack: Any = None


@pytest.fixture(scope="module")
def fleet_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Ports, Path]:
    directory = tmp_path_factory.mktemp("daemon")
    ports = Ports()
    config = daemon_config(directory, ports, mission_file(directory))
    return directory, ports, config


@pytest.fixture(scope="module")
def emulator(fleet_dir: tuple[Path, Ports, Path]) -> Iterator[Process]:
    directory, ports, _ = fleet_dir
    config = directory / "emulate.toml"
    scenario = directory / "mission.toml"
    config.write_text(f'vehicle_id = 1\nscenario = "{scenario}"\n\n[board.mavlink]\nbind = "127.0.0.1:{ports.board}"\n')
    emu = Process([sys.executable, "-m", "autonomy.cli", "emulate", "--config", str(config)])
    emu.expect(r"board MAVLink on udp")
    yield emu
    assert emu.stop() == 0


@pytest.fixture(scope="module")
def first_run(fleet_dir: tuple[Path, Ports, Path], emulator: Process) -> Iterator[Run]:
    """Started by the ground station (ARM, MISSION_START), flown 4 s, stopped with SIGTERM."""
    directory, ports, config = fleet_dir
    notify = NotifySocket(directory / "notify-1.sock")
    daemon = start_daemon(config, notify)
    gcs = GroundStation(ports.gcs)
    acoustic = None
    try:
        log_path = Path(daemon.expect(r"flight log (\S+)").group(1))
        notify.wait_for("READY")
        acoustic = AcousticListener(ports.zenoh)  # once the daemon listens: a connect retried later waits seconds
        gcs.wait("HEARTBEAT", custom_mode=int(MissionMode.IDLE))
        daemon.expect(r"board heard")
        run_upload = gcs.upload(UPLOADED_PATH)
        gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        gcs.wait("COMMAND_ACK", command=mavlink.MAV_CMD_COMPONENT_ARM_DISARM, result=mavlink.MAV_RESULT_ACCEPTED)
        gcs.command(mavlink.MAV_CMD_MISSION_START)
        gcs.wait("COMMAND_ACK", command=mavlink.MAV_CMD_MISSION_START, result=mavlink.MAV_RESULT_ACCEPTED)
        daemon.expect(r"mode LOITER", timeout_s=5.0)
        run = Run(daemon, notify, log_path, upload_ack=run_upload)
        run.heartbeat = gcs.wait("HEARTBEAT", custom_mode=int(MissionMode.LOITER))
        run.nav = acoustic.nav(timeout_s=6.0)
        time.sleep(max(0.0, 4.0 - 0.5))
        run.watchdog_pings = notify.count("WATCHDOG")
        emulator.drain()
        run.exit_code = daemon.stop(signal.SIGTERM)
        snapshot = load_snapshot(directory / "state", 1)
        run.snapshot_progress_m = None if snapshot is None else snapshot.progress_m
        yield run
    finally:
        gcs.close()
        if acoustic is not None:
            acoustic.close()
        if daemon.proc.poll() is None:
            daemon.stop(signal.SIGKILL)
        notify.close()


@pytest.mark.slow
def test_the_daemon_is_ready_for_systemd_and_pings_its_watchdog(first_run: Run) -> None:
    ready = first_run.notify.wait_for("READY")
    assert "STATUS" in ready and "IDLE" in ready["STATUS"]
    assert first_run.watchdog_pings >= 4  # every 0.5 s (half of WATCHDOG_USEC) over 3-4 s
    statuses = [m["STATUS"] for m in first_run.notify.messages if "STATUS" in m]
    assert any(s.startswith("LOITER") and " at 41.1" in s for s in statuses), statuses


@pytest.mark.slow
def test_the_ground_station_starts_the_mission_and_sees_the_mode(first_run: Run) -> None:
    hb = first_run.heartbeat
    assert hb.type == mavlink.MAV_TYPE_SUBMARINE and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    first_run.daemon.expect(r"mission started")


@pytest.mark.slow
def test_a_path_uploaded_before_the_start_is_flown_and_kept(
    fleet_dir: tuple[Path, Ports, Path], first_run: Run
) -> None:
    assert first_run.upload_ack.type == mavlink.MAV_MISSION_ACCEPTED
    first_run.daemon.expect(r"path uploaded: 2 waypoints, 500 m, flown from the start")
    first_run.daemon.expect(r"mission started at .*: paper-fig6 \(uploaded by the ground station")
    assert (fleet_dir[0] / "state" / "uploaded-path.json").is_file()


@pytest.mark.slow
def test_the_daemon_tells_the_fleet_where_it_is(first_run: Run) -> None:
    nav = first_run.nav
    assert nav is not None
    assert (nav.x_m, nav.y_m) == pytest.approx((5.0, 0.0), abs=3.0)  # where it was launched, a few seconds in


@pytest.mark.slow
def test_the_flight_log_has_the_estimates_and_commands(first_run: Run) -> None:
    messages, reader = log_messages(first_run.log_path)
    assert reader.complete and not reader.truncated
    topics = {m.topic for m in messages}
    assert {"/estimate", "/command", "/decision", "/mode", "/sensor/ahrs", "/log"} <= topics
    estimates = [m for m in messages if m.topic == "/estimate"]
    assert len(estimates) > 40  # 20 Hz for a few seconds
    assert reader.metadata["rasauv.vehicle"]["vehicle_id"] == "1"


@pytest.mark.slow
def test_sigterm_stops_safely_and_exits_0(first_run: Run, emulator: Process) -> None:
    assert first_run.exit_code == 0
    assert first_run.notify.count("STOPPING") == 1
    messages, _ = log_messages(first_run.log_path)
    last = [m.payload for m in messages if m.topic == "/command"][-1]
    assert (last["rpm"], last["rudder_rad"]) == (0.0, 0.0)
    emulator.expect(r"vehicle 1: depth SURFACING", timeout_s=5.0)  # the daemon asked the board to surface
    first_run.daemon.expect(r"stopped \(SIGTERM\): \d+ ticks, \d+ overruns")


@pytest.fixture(scope="module")
def second_run(fleet_dir: tuple[Path, Ports, Path], first_run: Run) -> Iterator[Run]:
    """The same config again: resumes from the first run's snapshot; killed with SIGKILL after 3 s."""
    directory, ports, config = fleet_dir
    notify = NotifySocket(directory / "notify-2.sock")
    daemon = start_daemon(config, notify)
    gcs = GroundStation(ports.gcs)
    acoustic = None
    try:
        log_path = Path(daemon.expect(r"flight log (\S+)").group(1))
        notify.wait_for("READY")
        acoustic = AcousticListener(ports.zenoh)  # once the daemon listens: a connect retried later waits seconds
        run = Run(daemon, notify, log_path)
        run.heartbeat = gcs.wait("HEARTBEAT", custom_mode=int(MissionMode.LOITER))
        run.nav = acoustic.nav(timeout_s=6.0)
        time.sleep(1.0)
        run.kill_utc_s = time.time()
        run.exit_code = daemon.stop(signal.SIGKILL)
        yield run
    finally:
        gcs.close()
        if acoustic is not None:
            acoustic.close()
        if daemon.proc.poll() is None:
            daemon.stop(signal.SIGKILL)
        notify.close()


@pytest.mark.slow
def test_a_restart_resumes_from_the_snapshot(first_run: Run, second_run: Run) -> None:
    assert first_run.snapshot_progress_m is not None
    m = second_run.daemon.expect(r"resumed mode LOITER \(triangle\), progress ([\d.]+) m, decision seq 1")
    assert float(m.group(1)) == pytest.approx(first_run.snapshot_progress_m, abs=0.06)
    assert second_run.log_path != first_run.log_path  # a new file per run, never overwritten
    assert second_run.heartbeat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # armed, as before the stop
    assert second_run.nav is not None  # back on the acoustic link
    second_run.daemon.expect(r"path uploaded by the ground station .* \(2 waypoints\), kept over the restart")
    second_run.daemon.expect(r"mission started|mission snapshot at")
    assert not any("mission started" in line for line in second_run.daemon.seen)  # resumed, not restarted
    assert not any("failsafe" in line for line in second_run.daemon.seen)  # the board was given time to answer


@pytest.mark.slow
def test_a_killed_daemons_log_is_readable_to_within_a_second_of_the_kill(
    fleet_dir: tuple[Path, Ports, Path], second_run: Run
) -> None:
    assert second_run.exit_code == -signal.SIGKILL
    snapshot = load_snapshot(fleet_dir[0] / "state", 1)
    assert snapshot is not None and second_run.kill_utc_s is not None
    kill_t = second_run.kill_utc_s - snapshot_epoch_utc_s(snapshot)
    messages, reader = log_messages(second_run.log_path)
    assert reader.truncated and not reader.complete
    last = max(m.t_s for m in messages)
    assert kill_t - last <= 1.0, f"the log ends {kill_t - last:.2f} s before the kill"
    assert any(m.topic == "/estimate" and m.t_s > kill_t - 1.0 for m in messages)


@pytest.mark.slow
def test_a_damaged_snapshot_is_reported_and_the_daemon_starts_fresh(
    tmp_path: Path, fleet_dir: tuple[Path, Ports, Path], second_run: Run
) -> None:
    _, ports, _ = fleet_dir
    config = daemon_config(tmp_path, ports, mission_file(tmp_path))
    (tmp_path / "state").mkdir()
    (tmp_path / "state" / "mission.json").write_text('{"schema_version": 1, "vehicle_id": 1, "mode": "A"')
    notify = NotifySocket(tmp_path / "notify.sock")
    daemon = start_daemon(config, notify)
    try:
        daemon.expect(r"mission snapshot ignored, starting fresh: .*mission\.json: not valid JSON")
        assert "IDLE" in notify.wait_for("READY")["STATUS"]
        assert daemon.stop() == 0
    finally:
        notify.close()


def test_the_shipped_emulators_answer_the_shipped_daemons() -> None:
    """config/emulate/vehicle-N.toml binds the board port config/daemon/vehicle-N.toml talks to: a loopback fleet."""
    from autonomy.daemon.config import load_daemon_config
    from autonomy.emulate import load_emulate_config

    gcs_ports = set()
    for n in (1, 2, 3):
        emulate, _ = load_emulate_config(ROOT / "config" / "emulate" / f"vehicle-{n}.toml")
        daemon = load_daemon_config(ROOT / "config" / "daemon" / f"vehicle-{n}.toml")
        assert emulate.vehicle_id == daemon.vehicle_id == n
        assert emulate.board.mavlink is not None and daemon.board.mavlink is not None
        assert emulate.board.mavlink.bind == daemon.board.mavlink.peer
        assert emulate.gcs is not None
        gcs_ports |= {emulate.gcs.bind, daemon.gcs.bind}
    assert len(gcs_ports) == 6
