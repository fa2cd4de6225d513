"""A real ground station on the daemon: MAVProxy downloads its mission, arms it, starts it, hears it stop.

MAVProxy runs headless, driven through its stdin as an operator types (as in
``test_mavproxy_interop.py``), against ``rasauv daemon`` and the emulator it
flies, all three separate processes on loopback UDP.
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import pytest
from test_daemon_run import Ports, daemon_config, mission_file
from test_mavproxy_interop import MAVPROXY, Process

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy is not installed (make test installs it)"),
]

ROOT = Path(__file__).resolve().parents[1]


def test_mavproxy_downloads_the_mission_arms_and_starts_the_daemon_and_hears_it_stop(tmp_path: Path) -> None:
    assert MAVPROXY is not None
    ports = Ports()
    mission = mission_file(tmp_path)
    config = daemon_config(tmp_path, ports, mission)
    (tmp_path / "emulate.toml").write_text(
        f'vehicle_id = 1\nscenario = "{mission}"\n\n[board.mavlink]\nbind = "127.0.0.1:{ports.board}"\n'
    )
    python = sys.executable
    emulator = Process([python, "-m", "autonomy.cli", "emulate", "--config", str(tmp_path / "emulate.toml")], ROOT)
    daemon = Process([python, "-m", "autonomy.cli", "daemon", "--config", str(config)], ROOT, stream="stderr")
    (tmp_path / "mavproxy").mkdir()
    gcs = None
    try:
        gcs = Process(
            [
                python,
                MAVPROXY,
                f"--master=udpout:127.0.0.1:{ports.gcs}",
                "--nowait",
                f"--state-basedir={tmp_path / 'mavproxy'}",
                "--default-modules=wp,param,arm,mode,cmdlong,link",
            ],
            tmp_path,
            stdin=True,
        )
        daemon.expect(r"ready: IDLE: waiting for the ground station", timeout_s=30.0)
        gcs.expect(r"Detected vehicle 1:1", timeout_s=30.0)
        gcs.type("wp list")
        gcs.expect(r"Requesting 2 waypoints")
        gcs.expect(r"^16 6 41\.1913030000 -8\.7060000000")  # the mission file's second waypoint, 700 m north
        daemon.expect(r"board heard")
        gcs.type("arm throttle")
        gcs.expect(r"COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
        gcs.type("long MISSION_START")
        gcs.expect(r"COMMAND_ACK: MISSION_START: ACCEPTED")
        gcs.expect(r"AP: mode IDLE -> LOITER")
        daemon.expect(r"mode LOITER \(triangle\)")
        daemon.proc.send_signal(signal.SIGTERM)
        gcs.expect(r"AP: autonomy stopping \(SIGTERM\): thrust off, surfacing")
        assert daemon.proc.wait(timeout=15) == 0
    finally:
        for p in (gcs, daemon, emulator):
            if p is not None:
                p.stop()
