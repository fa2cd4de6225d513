"""The acoustic link over real Zenoh sessions on loopback: a second process, the channel between."""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import zenoh

from bridge.acoustic.codec import decode_frame, encode_frame
from bridge.acoustic.messages import NavMessage, ObstacleMessage
from bridge.acoustic.transport import (
    ZenohAcousticTransport,
    ZenohLinkConfig,
    decode_travel_time,
    encode_travel_time,
    open_zenoh_session,
    rx_key,
    tx_key,
    vehicle_of_tx_key,
    zenoh_config,
)
from bridge.errors import ConfigError
from vehicle_model.acoustic_channel import ChannelConfig, VehicleTruth, ZenohAcousticChannel

REPO = Path(__file__).resolve().parents[1]
FLEET = "test"
# 80 kbps: a frame takes a few ms on air, so a test does not wait seconds per frame.
FAST = ChannelConfig(bitrate_bps=80_000.0, max_range_m=1500.0)
N_FRAMES = 5


def _frames(source_id: int) -> list[bytes]:
    return [
        encode_frame(
            source_id,
            k,
            [NavMessage(10.0 + k, 5.0 * k, -3.0, 0.5, 1.5, 20.0 * k, k), ObstacleMessage(100.0, 8.0, 12.0, 0.6)],
        )
        for k in range(N_FRAMES)
    ]


_CHILD = """
import json, sys, time
from bridge.acoustic.transport import ZenohAcousticTransport, open_zenoh_session, zenoh_config
from tests.test_acoustic_zenoh import N_FRAMES, _frames
port = int(sys.argv[1])
session = open_zenoh_session(zenoh_config("peer", connect=[f"tcp/127.0.0.1:{port}"]))
with ZenohAcousticTransport(session, "test", 2, owns_session=True) as transport:
    time.sleep(0.5)
    print("ready", flush=True)
    sys.stdin.readline()
    for frame in _frames(2):
        transport.send(frame, 0.0)
        time.sleep(0.05)
    print("sent", flush=True)
    got = []
    deadline = time.monotonic() + 10.0
    while len(got) < N_FRAMES and time.monotonic() < deadline:
        got.extend(a.frame for a in transport.receive())
        time.sleep(0.01)
    print(json.dumps([f.hex() for f in got]), flush=True)
"""


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _truth(vehicle_id: int, t_s: float) -> VehicleTruth:
    return VehicleTruth((10.0 * vehicle_id, 0.0, 0.0))


@pytest.fixture
def listening_session() -> Iterator[tuple[zenoh.Session, int]]:
    port = _free_port()
    session = open_zenoh_session(zenoh_config("peer", listen=[f"tcp/127.0.0.1:{port}"]))
    try:
        yield session, port
    finally:
        session.close()  # type: ignore[no-untyped-call]


@pytest.mark.slow
def test_the_same_frames_cross_zenoh_between_two_processes(listening_session: tuple[zenoh.Session, int]) -> None:
    session, port = listening_session
    stop = threading.Event()
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    with (
        ZenohAcousticChannel(session, FLEET, [1, 2], _truth, FAST, np.random.default_rng(0), time.monotonic) as channel,
        ZenohAcousticTransport(session, FLEET, 1) as vehicle_1,
        subprocess.Popen(
            [sys.executable, "-c", _CHILD, str(port)],
            cwd=REPO,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        ) as child,
    ):
        server = threading.Thread(target=channel.serve, args=(stop,), daemon=True)
        server.start()
        try:
            assert child.stdin is not None and child.stdout is not None
            assert child.stdout.readline().strip() == "ready"
            child.stdin.write("go\n")
            child.stdin.flush()
            assert child.stdout.readline().strip() == "sent"
            time.sleep(0.1)
            for frame in _frames(1):
                vehicle_1.send(frame, 0.0)
                time.sleep(0.05)
            heard_by_2 = [bytes.fromhex(h) for h in json.loads(child.stdout.readline())]
            deadline = time.monotonic() + 5.0
            heard_by_1: list[bytes] = []
            while len(heard_by_1) < N_FRAMES and time.monotonic() < deadline:
                heard_by_1.extend(a.frame for a in vehicle_1.receive())
                time.sleep(0.01)
            assert child.wait(timeout=10.0) == 0
        finally:
            stop.set()
            server.join(timeout=2.0)
            if child.poll() is None:
                child.kill()
    assert heard_by_2 == _frames(1)
    assert heard_by_1 == _frames(2)
    assert [decode_frame(f, 10.0).messages for f in heard_by_1] == [decode_frame(f, 10.0).messages for f in _frames(2)]
    assert channel.counters["delivered"] == 2 * N_FRAMES
    assert channel.counters["tx.frame"] == 2 * N_FRAMES


@pytest.mark.slow
def test_a_frame_from_outside_the_fleet_is_counted_not_delivered(listening_session: tuple[zenoh.Session, int]) -> None:
    session, _ = listening_session
    with ZenohAcousticChannel(session, FLEET, [1, 2], _truth, FAST, np.random.default_rng(0), time.monotonic) as ch:
        session.put(tx_key(FLEET, 9), _frames(1)[0])
        deadline = time.monotonic() + 2.0
        while ch.counters["drop.unknown_source"] == 0 and time.monotonic() < deadline:
            ch.advance()
            time.sleep(0.01)
    assert ch.counters["drop.unknown_source"] == 1


def test_keys_follow_the_fleet_layout() -> None:
    assert tx_key("alpha", 3) == "rasauv/alpha/acoustic/tx/3"
    assert rx_key("alpha", 3) == "rasauv/alpha/acoustic/rx/3"
    assert vehicle_of_tx_key("rasauv/alpha/acoustic/tx/3") == 3
    assert vehicle_of_tx_key("rasauv/alpha/acoustic/rx/3") is None


def test_a_fleet_name_with_key_expression_characters_is_refused() -> None:
    with pytest.raises(ConfigError, match="fleet name 'a/\\*'"):
        tx_key("a/*", 1)


def test_the_shipped_peer_config_loads() -> None:
    config = zenoh_config("peer", listen=["tcp/127.0.0.1:0"], config_file=REPO / "config/zenoh/peer.json5")
    assert '"peer"' in config.get_json("mode")
    assert config.get_json("scouting/multicast/enabled") == "false"


def test_a_bad_endpoint_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="cannot open the Zenoh session"):
        open_zenoh_session(ZenohLinkConfig(listen=["nonsense/127.0.0.1:1"]))


def test_a_deliverys_travel_time_attachment_is_used_only_when_it_is_a_time() -> None:
    assert decode_travel_time(encode_travel_time(0.0125)) == 0.0125
    assert decode_travel_time(None) is None
    assert decode_travel_time(b"\x00" * 4) is None
    assert decode_travel_time(encode_travel_time(-1.0)) is None
    assert decode_travel_time(encode_travel_time(math.nan)) is None
