"""`rasauv emulate`: one emulated vehicle as its own process, driven over real UDP MAVLink."""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from autonomy.emulate import EmulatedProcess, _announcing, load_emulate_config, run_realtime
from bridge.errors import ConfigError
from bridge.mavlink.board import MavlinkBoardWire
from bridge.records import ActuatorCommand, ActuatorFrame, AhrsFrame
from bridge.transport import UdpAddress, UdpTransport, parse_udp_address
from vehicle_model import load_vehicle_params
from vehicle_model.board import actuator_limits
from vehicle_model.truth_log import read_truth_log

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "config" / "scenarios" / "paper-fig6.toml"


def _config(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "emulate.toml"
    path.write_text(f'vehicle_id = 1\nscenario = "{SCENARIO}"\n{body}')
    return path


def test_the_shipped_example_config_is_valid() -> None:
    config, _ = load_emulate_config(ROOT / "config" / "emulate" / "vehicle-1.toml")
    assert config.board.mavlink is not None


def test_a_config_without_any_board_wire_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"(?s)emulate\.toml.*at least one of \[board\.mavlink\] and \[board\.can\]"):
        load_emulate_config(_config(tmp_path, "[board]\n"))


def test_realtime_runner_keeps_emulated_time_and_never_runs_a_tick_twice() -> None:
    now = [0.0]
    seen: list[float] = []

    def sleep(s: float) -> None:
        now[0] += s

    def step(t: float) -> None:
        seen.append(t)
        now[0] += 0.03 if len(seen) == 3 else 0.0  # one slow tick

    ticks = run_realtime(step, 0.05, lambda: now[0], sleep, lambda: len(seen) < 6, time_factor=2.0)
    assert ticks == 6
    assert seen[:3] == pytest.approx([0.0, 0.05, 0.10])
    assert all(b > a for a, b in itertools.pairwise(seen))


@pytest.mark.slow
def test_emulate_process_streams_sensors_obeys_commands_and_stops_on_sigterm(tmp_path: Path) -> None:
    config = _config(tmp_path, '[board.mavlink]\nbind = "127.0.0.1:0"\n')
    proc = subprocess.Popen(
        [sys.executable, "-m", "autonomy.cli", "emulate", "--config", str(config)],
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        assert proc.stderr is not None
        line = proc.stderr.readline()
        assert "board MAVLink on udp" in line, line
        board = parse_udp_address(line.rsplit(" ", 1)[1].strip())
        scale = actuator_limits(load_vehicle_params().coefficients)
        t0 = time.monotonic()
        clock = lambda: time.monotonic() - t0  # noqa: E731
        with MavlinkBoardWire(UdpTransport(bind=UdpAddress("127.0.0.1", 0), peer=board), 1, scale, clock) as wire:
            frames = []
            while clock() < 4.0:
                wire.send(ActuatorCommand(clock(), 1500.0, 0.0))
                frames.extend(wire.poll())
                time.sleep(0.05)
        rpm = [f.rpm for f in frames if isinstance(f, ActuatorFrame)]
        assert any(isinstance(f, AhrsFrame) for f in frames)
        assert rpm and rpm[-1] > 1000.0, rpm[-5:]
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _inside_a_rock(tmp_path: Path, extra: str = "") -> tuple[EmulatedProcess, Path, list[float]]:
    """Vehicle 1 of paper-fig6 launched inside a rock 1 m across: in contact from its first step."""
    rock = '[[obstacles]]\nkind = "circle"\ncenter = [-5.0, 0.0]\nradius_m = 1.0\n\n[[obstacles]]   # O1'
    scenario = tmp_path / "inside-a-rock.toml"
    scenario.write_text(SCENARIO.read_text().replace("[[obstacles]]   # O1", rock, 1))
    path = tmp_path / "emulate.toml"
    path.write_text(f'vehicle_id = 1\nscenario = "{scenario}"\n{extra}[board.mavlink]\nbind = "127.0.0.1:0"\n')
    config, base = load_emulate_config(path)
    t = [0.0]
    process = EmulatedProcess.from_config(config, base, lambda: t[0])
    process.wall_s = lambda: 1.8e9 + t[0]
    return process, base, t


def _two_seconds(step: Callable[[float], None], t: list[float]) -> None:
    for _ in range(40):
        t[0] = round(t[0] + 0.05, 9)
        step(t[0])


def test_every_contact_is_announced_and_appended_to_the_contacts_file(tmp_path: Path) -> None:
    process, base, t = _inside_a_rock(tmp_path)
    said: list[str] = []
    try:
        _two_seconds(_announcing(process, said.append, 1, base / "contacts.jsonl"), t)
    finally:
        process.close()
    told = [line for line in said if line.startswith("CONTACT")]
    assert told == ["CONTACT with an obstacle, 1.00 m in at 0.1 s"]
    (record,) = [json.loads(line) for line in (base / "contacts.jsonl").read_text().splitlines()]
    assert record["vehicle"] == 1 and record["with_vehicle"] is None and record["t_s"] == 0.05
    assert record["penetration_m"] == 1.0 and record["utc"].endswith("+00:00")


def test_a_contacts_file_that_cannot_be_written_is_said_once_and_the_board_goes_on(tmp_path: Path) -> None:
    process, base, t = _inside_a_rock(tmp_path)
    (base / "a-directory").mkdir()
    said: list[str] = []
    try:
        _two_seconds(_announcing(process, said.append, 1, base / "a-directory"), t)
    finally:
        process.close()
    assert sum(line.startswith("cannot record contacts in") for line in said) == 1
    assert process.board.emulator.t_s == pytest.approx(2.0), "the board stepped on"


def test_the_truth_log_has_the_true_track_at_10_hz_on_utc_and_every_contact(tmp_path: Path) -> None:
    process, base, t = _inside_a_rock(tmp_path, 'truth_log = "truth.mcap"\n')
    try:
        _two_seconds(process.step, t)
    finally:
        process.close()
    track = read_truth_log(base / "truth.mcap")
    assert len(track.utc_s) == 20 and track.utc_s[0] == pytest.approx(1.8e9 + 0.05)
    assert np.diff(track.utc_s) == pytest.approx(np.full(19, 0.1), abs=1e-5)
    assert track.north_m[0] == pytest.approx(-5.0, abs=0.01) and track.depth_m[0] == 10.0
    ((utc, contact),) = track.contacts
    assert utc == pytest.approx(1.8e9 + 0.05) and contact.other_vehicle_id is None
