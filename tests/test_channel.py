"""`rasauv channel`: the real-time acoustic channel between Zenoh peers, deciding from the emulators' truth feed."""

from __future__ import annotations

import queue
import re
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import pytest

from autonomy.channel import ChannelSettings, reception_line, serve_channel
from bridge.acoustic.transport import ZenohAcousticTransport, ZenohLinkConfig, open_zenoh_session
from bridge.errors import ConfigError
from vehicle_model.acoustic_channel import LossCause, Reception, Transmission
from vehicle_model.truth_feed import TruthSample, truth_key

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "config" / "scenarios" / "paper-fig6.toml"
FLEET = "channeltest"


def _fast_scenario(directory: Path) -> Path:
    """paper-fig6 at 80 kbps: a frame is 3 ms on air, so the test waits for Zenoh, not for the water."""
    text = re.sub(r"bitrate_bps = [\d.]+", "bitrate_bps = 80000.0", SCENARIO.read_text())
    path = directory / "scenario.toml"
    path.write_text(text)
    return path


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_a_reception_line_says_who_to_whom_its_fate_range_and_delay() -> None:
    t = Transmission(3, 1_780_000_000.0, bytes(32))
    delivered = Reception(t, 1, 15.0, t.start_s + 0.01, t.start_s + 3.21, False, None)
    assert reception_line(delivered) == "20:26:40.0 frame 3 -> 1: delivered, 15 m, 10 ms"
    lost = Reception(t, 2, float("nan"), t.start_s, t.start_s + 3.2, False, LossCause.NO_TRUTH)
    assert reception_line(lost) == "20:26:40.0 frame 3 -> 2: lost (no_truth)"


def test_a_listen_endpoint_that_cannot_be_used_is_refused_naming_it(tmp_path: Path) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        endpoint = f"tcp/127.0.0.1:{taken.getsockname()[1]}"
        settings = ChannelSettings(_fast_scenario(tmp_path), FLEET, listen=(endpoint,))
        with pytest.raises(ConfigError, match=rf"listen \['{endpoint}'\], connect \[\] .*: cannot open the Zenoh"):
            serve_channel(settings, say=lambda line: None, stopping=lambda: "test")


@pytest.mark.slow
def test_frames_reach_the_vehicles_whose_true_positions_are_known_and_no_other(tmp_path: Path) -> None:
    port = _free_tcp_port()
    settings = ChannelSettings(_fast_scenario(tmp_path), FLEET, listen=(f"tcp/127.0.0.1:{port}",))
    lines: queue.Queue[str] = queue.Queue()
    stop = threading.Event()
    result: list[Counter[str]] = []
    server = threading.Thread(
        target=lambda: result.append(serve_channel(settings, lines.put, lambda: "test" if stop.is_set() else None))
    )
    server.start()
    session = None
    try:
        assert "ready: fleet channeltest, vehicles 1, 2, 3" in lines.get(timeout=10.0)
        session = open_zenoh_session(ZenohLinkConfig(fleet=FLEET, connect=[f"tcp/127.0.0.1:{port}"]))
        modems = {vid: ZenohAcousticTransport(session, FLEET, vid) for vid in (1, 2, 3)}
        truth = {vid: session.declare_publisher(truth_key(FLEET, vid)) for vid in (1, 2)}  # vehicle 3: none
        time.sleep(1.0)  # the subscriptions propagate

        def publish_truth() -> None:
            for vid, pub in truth.items():
                pub.put(TruthSample(vid, time.time(), 10.0 * vid, 0.0).encode())

        heard: dict[int, list[bytes]] = {1: [], 2: [], 3: []}
        travel: list[float | None] = []
        deadline = time.monotonic() + 10.0
        sent = False
        while time.monotonic() < deadline and not heard[2]:
            publish_truth()
            if not sent:
                time.sleep(0.2)
                modems[1].send(b"from 1", 0.0)
                modems[3].send(b"from 3", 0.0)
                sent = True
            for vid, modem in modems.items():
                arrivals = modem.receive()
                heard[vid].extend(a.frame for a in arrivals)
                travel.extend(a.travel_time_s for a in arrivals)
            time.sleep(0.05)
        time.sleep(0.3)
        for vid, modem in modems.items():
            heard[vid].extend(a.frame for a in modem.receive())
        for modem in modems.values():
            modem.close()
    finally:
        stop.set()
        server.join(timeout=10.0)
        if session is not None:
            session.close()  # type: ignore[no-untyped-call]
    assert heard == {1: [], 2: [b"from 1"], 3: []}
    assert travel == [pytest.approx(10.0 / 1500.0, abs=1e-3)]  # 10 m apart: the time a synchronised modem measures
    counters = result[0]
    assert counters["link.delivered.1-2"] == 1
    assert counters["link.lost.no_truth.1-3"] == 1
    assert counters["link.lost.no_truth.3-1"] == counters["link.lost.no_truth.3-2"] == 1
    said = []
    while not lines.empty():
        said.append(lines.get())
    assert any(re.search(r"frame 1 -> 2: delivered, 10 m, 7 ms", line) for line in said), said
    assert any(re.search(r"stopped \(test\): 2 frames transmitted, 1 receptions delivered \(1->2 1\)", s) for s in said)


def test_the_command_line_refuses_a_fleet_name_that_would_widen_the_keys(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "autonomy.cli", "channel", "--fleet", "a/*", "--scenario", str(SCENARIO)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert "rasauv: error: fleet name 'a/*': expected 1..64 of A-Z a-z 0-9 _ -" in done.stderr
