"""The emulators' true-state feed for the real-time acoustic channel: the record, the table, the emulator's end."""

from __future__ import annotations

import ast
import math
import socket
import time
from pathlib import Path

import numpy as np
import pytest

from autonomy.emulate import EmulatedProcess, load_emulate_config
from bridge.acoustic.transport import ZenohLinkConfig, open_zenoh_session
from bridge.errors import ConfigError, DecodeError
from vehicle_model.acoustic_channel import (
    ChannelConfig,
    ChannelRunner,
    LossCause,
    Transmission,
    VehicleTruth,
    plan_receptions,
)
from vehicle_model.truth_feed import (
    TRUTH_SAMPLE_BYTES,
    TruthSample,
    TruthSubscriber,
    TruthTable,
    dead_reckon,
    truth_key,
    vehicle_of_truth_key,
)

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "config" / "scenarios" / "paper-fig6.toml"
SAMPLE = TruthSample(2, 1_780_000_000.25, 12.5, -3.0, 0.0, 1.5, -0.25, surfaced=False)


# ------------------------------------------------------------------ the record


def test_a_sample_survives_the_wire_and_is_44_bytes() -> None:
    data = SAMPLE.encode()
    assert len(data) == TRUTH_SAMPLE_BYTES == 44
    assert TruthSample.decode(data) == SAMPLE
    surfaced = TruthSample(3, 5.0, 1.0, 2.0, surfaced=True)
    assert TruthSample.decode(surfaced.encode()).surfaced


@pytest.mark.parametrize(
    ("damage", "match"),
    [
        (lambda b: b[:-1], r"expected 44 bytes, got 43"),
        (lambda b: b + b"\0", r"expected 44 bytes, got 45"),
        (lambda b: b"XX" + b[2:], r"expected the magic b'RT', got b'XX'"),
        (lambda b: b[:2] + bytes([9]) + b[3:], r"expected version 1, got 9"),
        (lambda b: b[:4] + bytes([0x82]) + b[5:], r"unknown flag bits 0x82"),
        (lambda b: b[:8] + b"\xff" * 8 + b[16:], r"every figure must be finite"),  # t_utc_s = NaN
        (lambda b: b[:3] + bytes([0]) + b[4:], r"vehicle_id must be 1\.\.255, got 0"),
    ],
    ids=["short", "long", "magic", "version", "flags", "nan", "vehicle-0"],
)
def test_a_damaged_sample_is_refused_naming_what_is_wrong(damage: object, match: str) -> None:
    with pytest.raises(DecodeError, match=match):
        TruthSample.decode(damage(SAMPLE.encode()))  # type: ignore[operator]


def test_the_key_names_the_fleet_and_the_vehicle_and_refuses_a_fleet_that_would_widen_it() -> None:
    assert truth_key("loopback", 3) == "rasauv/loopback/truth/3"
    assert vehicle_of_truth_key("rasauv/loopback/truth/3") == 3
    assert vehicle_of_truth_key("rasauv/loopback/acoustic/tx/3") is None
    with pytest.raises(ConfigError, match=r"fleet name 'a/\*': expected 1\.\.64 of A-Z a-z 0-9 _ -"):
        truth_key("a/*", 1)


# ------------------------------------------------------------------ the channel's table


def test_between_samples_a_vehicle_is_dead_reckoned_at_its_last_velocity() -> None:
    assert dead_reckon(SAMPLE, SAMPLE.t_utc_s + 2.0) == pytest.approx((15.5, -3.5, 0.0))
    table = TruthTable([1, 2, 3])
    assert table.update(SAMPLE)
    truth = table.truth_at(2, SAMPLE.t_utc_s + 0.4)
    assert truth.known and not truth.surfaced
    assert truth.position_ned_m == pytest.approx((13.1, -3.1, 0.0))


def test_a_vehicle_never_heard_or_silent_too_long_has_no_known_position() -> None:
    table = TruthTable([1, 2, 3], stale_after_s=2.0)
    table.update(SAMPLE)
    assert not table.truth_at(1, SAMPLE.t_utc_s).known
    assert table.truth_at(2, SAMPLE.t_utc_s + 1.9).known
    assert not table.truth_at(2, SAMPLE.t_utc_s + 2.1).known
    assert table.counters["query.unknown"] == 1 and table.counters["query.stale"] == 1


def test_an_older_sample_or_one_of_a_vehicle_outside_the_fleet_is_not_applied() -> None:
    table = TruthTable([1, 2])
    table.update(SAMPLE)
    assert not table.update(TruthSample(2, SAMPLE.t_utc_s - 1.0, 0.0, 0.0))
    assert not table.update(TruthSample(7, SAMPLE.t_utc_s, 0.0, 0.0))
    assert table.latest(2) == SAMPLE
    assert table.counters == {"applied": 1, "drop.old": 1, "drop.unknown_vehicle": 1}


def test_a_frame_to_or_from_a_vehicle_of_unknown_position_is_lost_for_no_truth_and_disturbs_nothing() -> None:
    positions = {1: (0.0, 0.0), 3: (100.0, 0.0)}

    def truth_at(vid: int, t_s: float) -> VehicleTruth:
        if vid == 2:
            return VehicleTruth((math.nan, math.nan, math.nan), known=False)
        return VehicleTruth((*positions[vid], 0.0))

    config = ChannelConfig(bitrate_bps=80.0, max_range_m=1500.0, loss_probability=0.5)
    rng = np.random.default_rng(1)
    out = {r.receiver_id: r for r in plan_receptions(Transmission(1, 0.0, bytes(32)), [1, 2, 3], truth_at, config, rng)}
    assert out[2].loss is LossCause.NO_TRUTH and not out[2].in_water
    assert out[3].loss is None
    # One draw only, for the pair in range: an unknown vehicle changes no other frame's fate.
    again = np.random.default_rng(1)
    again.random()
    assert rng.bit_generator.state == again.bit_generator.state

    runner = ChannelRunner([1, 2, 3], truth_at, ChannelConfig(bitrate_bps=80.0, max_range_m=1500.0), rng)
    runner.transmit(2, 0.0, bytes(32))  # vehicle 2's frame goes nowhere and collides with nothing
    runner.transmit(1, 0.0, bytes(32))
    decided = runner.advance(10.0)
    assert runner.counters["lost.no_truth"] == 3  # 2 -> 1, 2 -> 3, 1 -> 2
    assert [(r.transmission.source_id, r.receiver_id) for r in decided if r.loss is None] == [(1, 3)]


def test_the_subscriber_drops_a_damaged_sample_and_one_filed_under_another_vehicle() -> None:
    class _NoSession:
        def declare_subscriber(self, key: str, handler: object) -> object:
            return object()

    table = TruthTable([1, 2, 3])
    sub = TruthSubscriber(_NoSession(), "f", table)  # type: ignore[arg-type]
    assert sub.take("rasauv/f/truth/2", SAMPLE.encode())
    assert not sub.take("rasauv/f/truth/3", SAMPLE.encode())
    assert not sub.take("rasauv/f/truth/2", SAMPLE.encode()[:10])
    assert sub.counters == {"rx": 3, "drop.key": 1, "drop.decode": 1}


def test_no_daemon_module_reads_the_truth() -> None:
    """The truth is the emulators': nothing the vehicle runs imports the feed or names its keys."""
    vehicle_side = [
        *sorted((ROOT / "autonomy" / "daemon").glob("*.py")),
        *sorted((ROOT / "autonomy" / "vehicle").glob("*.py")),
    ]
    assert vehicle_side
    for path in vehicle_side:
        tree = ast.parse(path.read_text())
        imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module is not None} | {
            a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names
        }
        assert not any("truth_feed" in m for m in imported), path
        assert "/truth/" not in path.read_text(), path


# ------------------------------------------------------------------ the emulator's [truth]


def _emulate_config(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "emulate.toml"
    path.write_text(f'vehicle_id = 2\nscenario = "{SCENARIO}"\n[board.mavlink]\nbind = "127.0.0.1:0"\n{body}')
    return path


def test_a_truth_feed_faster_than_real_time_is_refused(tmp_path: Path) -> None:
    path = _emulate_config(tmp_path, '[truth]\nfleet = "f"\n')
    path.write_text(path.read_text().replace("vehicle_id = 2\n", "vehicle_id = 2\ntime_factor = 4.0\n"))
    with pytest.raises(ConfigError, match=r"(?s)emulate\.toml.*\[truth\] needs time_factor = 1 \(got 4\)"):
        load_emulate_config(path)


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ("[truth]\n", r"\[truth\.fleet\] Field required"),
        ('[truth]\nfleet = "a b"\n', r"\[truth\.fleet\] .*fleet name 'a b': expected 1\.\.64 of A-Z a-z 0-9 _ -"),
        ('[truth]\nfleet = "f"\nrate_hz = 0\n', r"\[truth\.rate_hz\] Input should be greater than 0"),
    ],
    ids=["no-fleet", "bad-fleet", "zero-rate"],
)
def test_a_bad_truth_section_names_its_key(tmp_path: Path, body: str, match: str) -> None:
    with pytest.raises(ConfigError, match=rf"(?s)emulate\.toml.*{match}"):
        load_emulate_config(_emulate_config(tmp_path, body))


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.slow
def test_an_emulator_with_truth_publishes_its_true_state_over_zenoh(tmp_path: Path) -> None:
    port = _free_tcp_port()
    channel_side = open_zenoh_session(ZenohLinkConfig(fleet="f", listen=[f"tcp/127.0.0.1:{port}"]))
    table = TruthTable([1, 2, 3])
    try:
        with TruthSubscriber(channel_side, "f", table):
            config, base = load_emulate_config(
                _emulate_config(tmp_path, f'[truth]\nfleet = "f"\nconnect = ["tcp/127.0.0.1:{port}"]\nrate_hz = 10\n')
            )
            started = time.monotonic()
            process = EmulatedProcess.from_config(config, base, lambda: time.monotonic() - started)
            try:
                assert any("rasauv/f/truth/2 at 10 Hz" in line for line in process.endpoints())
                deadline = time.monotonic() + 5.0
                while table.latest(2) is None and time.monotonic() < deadline:
                    process.step(time.monotonic() - started)
                    time.sleep(0.02)
            finally:
                process.close()
    finally:
        channel_side.close()  # type: ignore[no-untyped-call]
    sample = table.latest(2)
    assert sample is not None, "no truth sample within 5 s"
    assert (sample.north_m, sample.east_m) == pytest.approx((-15.0, -6.0), abs=0.1)  # paper-fig6's vehicle 2
    assert abs(sample.t_utc_s - time.time()) < 10.0 and not sample.surfaced


def test_the_shipped_emulators_feed_the_channel_the_shipped_daemons_connect_to() -> None:
    from autonomy.daemon.config import load_daemon_config

    listens = set()
    for n in (1, 2, 3):
        emulate, _ = load_emulate_config(ROOT / "config" / "emulate" / f"vehicle-{n}.toml")
        daemon = load_daemon_config(ROOT / "config" / "daemon" / f"vehicle-{n}.toml")
        assert emulate.truth is not None
        assert emulate.truth.fleet == daemon.fleet == "loopback"
        assert emulate.truth.connect == daemon.acoustic.zenoh.connect == ["tcp/127.0.0.1:7447"]  # the channel's
        listens |= {*emulate.truth.listen, *daemon.acoustic.zenoh.listen}
    assert len(listens) == 6 and "tcp/127.0.0.1:7447" not in listens
