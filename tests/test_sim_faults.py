"""Fault injection in the lockstep simulator: the [[faults]] schema, and each injection piece where it acts.

1. the schema: every error names the key (``faults.<i>...``), as every other key's does;
2. each fault where it acts: the DVL and GPS models, the emulator's rudder, the channel's loss
   windows, the malformed-frame source on a MAVLink wire and at a modem, a killed flight log.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pymap3d
import pytest

from autonomy.scenario import load_scenario
from bridge.acoustic.codec import FrameCodec, encode_frame
from bridge.acoustic.mac import TdmaSchedule
from bridge.acoustic.messages import NavHealth, NavMessage
from bridge.acoustic.modem import AcousticModem
from bridge.errors import ConfigError
from bridge.flightlog import FlightLogReader, FlightLogWriter
from bridge.flightlog import schemas as s
from bridge.mavlink.board import MavlinkBoardSide, MavlinkBoardWire
from bridge.records import ActuatorCommand, ActuatorFrame, AhrsFrame, DvlFrame
from bridge.transport import memory_pair
from vehicle_model import (
    CurrentField,
    EmulatedVehicle,
    EmulatorConfig,
    FaultKind,
    SensorFault,
    StuckRudder,
    VehicleParams,
    VehicleState,
    World,
)
from vehicle_model.acoustic_channel import ChannelConfig, ChannelRunner, LossWindow, VehicleTruth
from vehicle_model.board import actuator_limits
from vehicle_model.sensors import Dvl, DvlConfig, Gps, GpsConfig
from vehicle_model.wire_noise import (
    MAVLINK_MAGIC,
    MalformedFrames,
    NoisyTransport,
    acoustic_accepts,
    mavlink_accepts,
)

ROOT = Path(__file__).resolve().parents[1]
BASE = (ROOT / "config" / "scenarios" / "survey-line.toml").read_text()
ORIGIN = (41.185, -8.706)


# ------------------------------------------------------------------ 1. the schema


def _with_faults(tmp_path: Path, faults: str) -> Path:
    path = tmp_path / "faulty.toml"
    path.write_text(BASE + "\n" + faults)
    return path


def _refused(tmp_path: Path, faults: str) -> str:
    with pytest.raises(ConfigError) as err:
        load_scenario(_with_faults(tmp_path, faults))
    return str(err.value)


def test_a_scenario_without_faults_has_none() -> None:
    assert load_scenario(ROOT / "config" / "scenarios" / "survey-line.toml").faults == []


def test_every_kind_loads_with_its_own_keys_and_the_defaults(tmp_path: Path) -> None:
    scenario = load_scenario(
        _with_faults(
            tmp_path,
            """
[[faults]]
kind = "dvl_dropout"
vehicle = 2
at_s = 80.0
duration_s = 60.0
[[faults]]
kind = "gps_jump"
vehicle = 2
at_s = 150.0
duration_s = 90.0
offset_m = [0.0, 50.0]
[[faults]]
kind = "acoustic_loss"
at_s = 60.0
duration_s = 300.0
probability = 0.5
[[faults]]
kind = "daemon_crash"
vehicle = 1
at_s = 120.0
[[faults]]
kind = "stuck_rudder"
vehicle = 3
at_s = 100.0
angle_deg = -5
[[faults]]
kind = "malformed_frames"
at_s = 10.0
duration_s = 150.0
rate_hz = 20.0
""",
        )
    )
    assert [f.kind for f in scenario.faults] == [
        "dvl_dropout", "gps_jump", "acoustic_loss", "daemon_crash", "stuck_rudder", "malformed_frames",
    ]  # fmt: skip
    crash, stuck, noise = scenario.faults[3], scenario.faults[4], scenario.faults[5]
    assert crash.kind == "daemon_crash" and crash.restart_after_s is None
    assert stuck.kind == "stuck_rudder" and stuck.angle_deg == -5.0
    assert noise.kind == "malformed_frames" and noise.wires == ["mavlink", "acoustic"]


def test_an_unknown_kind_is_refused_naming_the_entry_and_the_kinds(tmp_path: Path) -> None:
    msg = _refused(tmp_path, '[[faults]]\nkind = "sonar_blind"\nvehicle = 1\nat_s = 1.0\n')
    assert "[faults.0] Input tag 'sonar_blind' found using 'kind'" in msg
    assert "'dvl_dropout'" in msg and "'malformed_frames'" in msg


def test_an_entry_without_a_kind_is_refused(tmp_path: Path) -> None:
    assert "[faults.0] Unable to extract tag using discriminator 'kind'" in _refused(
        tmp_path, "[[faults]]\nvehicle = 1\nat_s = 1.0\n"
    )


def test_a_missing_key_is_named(tmp_path: Path) -> None:
    msg = _refused(tmp_path, '[[faults]]\nkind = "dvl_dropout"\nvehicle = 2\nat_s = 80.0\n')
    assert "[faults.0.dvl_dropout.duration_s] Field required" in msg


def test_a_key_of_another_kind_is_an_unknown_key(tmp_path: Path) -> None:
    msg = _refused(tmp_path, '[[faults]]\nkind = "daemon_crash"\nvehicle = 1\nat_s = 80.0\nduration_s = 5.0\n')
    assert "[faults.0.daemon_crash.duration_s] unknown key" in msg


DVL = 'kind = "dvl_dropout"\nvehicle = 2\n'


NOISE = 'kind = "malformed_frames"\nat_s = 1.0\nduration_s = 5.0\n'


@pytest.mark.parametrize(
    ("entry", "key", "wording"),
    [
        ('kind = "acoustic_loss"\nat_s = 1.0\nduration_s = 5.0\nprobability = 1.5', "acoustic_loss.probability", "1"),
        (DVL + "at_s = 1.0\nduration_s = 0.0", "dvl_dropout.duration_s", "greater than 0"),
        (DVL + "at_s = -1.0\nduration_s = 5.0", "dvl_dropout.at_s", "greater than or equal"),
        ('kind = "dvl_dropout"\nvehicle = 16\nat_s = 1.0\nduration_s = 5.0', "dvl_dropout.vehicle", "15"),
        (
            'kind = "gps_jump"\nvehicle = 2\nat_s = 1.0\nduration_s = 5.0\noffset_m = [50.0]',
            "gps_jump.offset_m",
            "2 items",
        ),
        ('kind = "stuck_rudder"\nvehicle = 2\nat_s = 1.0\nangle_deg = "hard over"', "stuck_rudder.angle_deg", "number"),
        ('kind = "daemon_crash"\nvehicle = 2\nat_s = 1.0\nrestart_after_s = 0', "daemon_crash.restart_after_s", "0"),
        (NOISE + "rate_hz = 5000.0", "malformed_frames.rate_hz", "1000"),
        (NOISE + 'rate_hz = 20.0\nwires = ["can"]', "malformed_frames.wires.0", "'mavlink' or 'acoustic'"),
        (
            NOISE + 'rate_hz = 20.0\nwires = ["acoustic", "acoustic"]',
            "malformed_frames.wires",
            "each wire at most once",
        ),
        (NOISE + "rate_hz = 20.0\nwires = []", "malformed_frames.wires", "at least 1"),
    ],
)
def test_a_bad_value_is_refused_naming_its_key(tmp_path: Path, entry: str, key: str, wording: str) -> None:
    msg = _refused(tmp_path, f"[[faults]]\n{entry}\n")
    line = next((li for li in msg.splitlines() if li.strip().startswith(f"[faults.0.{key}]")), None)
    assert line is not None, msg
    assert wording in line


@pytest.mark.parametrize(
    ("faults", "line"),
    [
        (
            '[[faults]]\nkind = "dvl_dropout"\nvehicle = 4\nat_s = 1.0\nduration_s = 5.0\n',
            "[faults.0.vehicle] 4 is not one of the [[vehicles]] ids [1, 2, 3]",
        ),
        (
            '[[faults]]\nkind = "stuck_rudder"\nvehicle = 1\nat_s = 600.0\nangle_deg = 5.0\n',
            "[faults.0.at_s] 600.0 s is not before the run's end (duration_s = 600.0)",
        ),
        (
            '[comms]\nloss_probability = 0.3\n[[faults]]\nkind = "acoustic_loss"\nat_s = 1.0\nduration_s = 5.0\n'
            "probability = 0.1\n",
            "[faults.0.probability] 0.1 would lower [comms] loss_probability (0.3)",
        ),
        (
            '[[faults]]\nkind = "daemon_crash"\nvehicle = 1\nat_s = 10.0\nrestart_after_s = 30.0\n'
            '[[faults]]\nkind = "daemon_crash"\nvehicle = 1\nat_s = 20.0\n',
            "[faults.1.at_s] vehicle 1's daemon is already down then (faults.0)",
        ),
        (
            '[[faults]]\nkind = "stuck_rudder"\nvehicle = 1\nat_s = 10.0\nangle_deg = 5.0\n'
            '[[faults]]\nkind = "stuck_rudder"\nvehicle = 1\nat_s = 20.0\nangle_deg = -5.0\n',
            "[faults.1.vehicle] vehicle 1's rudder is already stuck (faults.0)",
        ),
    ],
)
def test_what_an_entry_cannot_check_alone_is_refused_naming_its_key(tmp_path: Path, faults: str, line: str) -> None:
    msg = _refused(tmp_path, faults)
    assert f"  {line}" in msg.splitlines() or any(li.startswith(f"  {line}") for li in msg.splitlines()), msg
    assert "<top level>" not in msg  # the whole file is not shown as 'what came'


def test_a_crash_after_a_restart_is_a_new_crash(tmp_path: Path) -> None:
    scenario = load_scenario(
        _with_faults(
            tmp_path,
            '[[faults]]\nkind = "daemon_crash"\nvehicle = 1\nat_s = 10.0\nrestart_after_s = 30.0\n'
            '[[faults]]\nkind = "daemon_crash"\nvehicle = 1\nat_s = 40.0\n',
        )
    )
    assert [f.at_s for f in scenario.faults] == [10.0, 40.0]


# ------------------------------------------------------------------ 2. each fault where it acts


def _level(u: float = 1.5) -> np.ndarray:
    state = np.zeros(8)
    state[3] = u
    return state


def test_a_dvl_dropout_gives_no_samples_in_its_window_and_counts_them() -> None:
    fault = SensorFault(FaultKind.DROPOUT, 10.0, 70.0)
    dvl = Dvl(DvlConfig(faults=(fault,)), np.random.default_rng(1))
    times = [0.5 * i for i in range(200)]  # 2 Hz for 100 s
    samples = {t: dvl.sample(t, _level(), (0.0, 0.0)) for t in times}
    assert all(samples[t] is None for t in times if 10.0 <= t < 70.0)
    assert all(isinstance(samples[t], DvlFrame) for t in times if not 10.0 <= t < 70.0)
    assert dvl.fault_counts[fault] == dvl.samples_dropped == 120


def test_a_gps_jump_offsets_every_fix_while_active_and_only_then() -> None:
    jump = SensorFault(FaultKind.BIAS, 5.0, 8.0, (0.0, 50.0))
    faulty = Gps(GpsConfig(faults=(jump,)), *ORIGIN, np.random.default_rng(3))
    healthy = Gps(GpsConfig(), *ORIGIN, np.random.default_rng(3))  # the same noise draws
    state = np.zeros(8)
    for t in range(12):
        a, b = faulty.sample(float(t), state), healthy.sample(float(t), state)
        assert a is not None and b is not None
        n, e, _ = pymap3d.geodetic2ned(a.lat_deg, a.lon_deg, 0.0, *ORIGIN, 0.0)
        n0, e0, _ = pymap3d.geodetic2ned(b.lat_deg, b.lon_deg, 0.0, *ORIGIN, 0.0)
        expected_east = 50.0 if 5.0 <= t < 8.0 else 0.0
        assert n - n0 == pytest.approx(0.0, abs=1e-4)
        assert e - e0 == pytest.approx(expected_east, abs=1e-4)
    assert faulty.fault_counts[jump] == 3


def _emulator(params: VehicleParams, stuck: StuckRudder | None) -> EmulatedVehicle:
    config = EmulatorConfig(*ORIGIN, stuck_rudder=stuck)
    return EmulatedVehicle(params, config, World(()), CurrentField(), VehicleState(u_mps=1.5), 7)


def _drive(emu: EmulatedVehicle, rudder_rad: float, until_s: float) -> list[ActuatorFrame]:
    frames: list[ActuatorFrame] = []
    t = emu.t_s
    while t < until_s - 1e-9:
        t = round(t + 0.1, 9)
        emu.apply(ActuatorCommand(t, 1000.0, rudder_rad))
        frames += [f for f in emu.advance_to(t) if isinstance(f, ActuatorFrame)]
    return frames


def test_a_stuck_rudder_holds_its_angle_whatever_is_commanded_and_the_board_reports_it(params: VehicleParams) -> None:
    stuck = math.radians(5.0)
    emu = _emulator(params, StuckRudder(2.0, stuck))
    before = _drive(emu, math.radians(-10.0), 2.0)
    assert before[-1].rudder_rad == pytest.approx(math.radians(-10.0), abs=math.radians(1.0))  # follows, until 2 s
    assert emu.commands_overridden == 0
    after = _drive(emu, math.radians(-10.0), 6.0)
    assert emu.rudder_stuck
    settled = [f for f in after if f.t_s >= 3.5]  # 15 deg at the servo's 30 deg/s, and its time constant
    assert settled and all(f.rudder_rad == pytest.approx(stuck, abs=1e-4) for f in settled)
    assert all(not f.faults for f in after)  # nothing flags it: actual against commanded is the autonomy's to see
    assert emu.commands_overridden == 40  # every command of the 4 s asked for another angle
    _drive(emu, stuck, 7.0)
    assert emu.commands_overridden == 40  # asking for the stuck angle is no override


def test_a_stuck_angle_beyond_the_rudders_travel_is_refused(params: VehicleParams) -> None:
    with pytest.raises(ConfigError, match=r"stuck rudder: 20 deg is beyond the rudder's travel \(\+-13.6 deg\)"):
        _emulator(params, StuckRudder(1.0, math.radians(20.0)))


def _fates(config: ChannelConfig) -> tuple[list[tuple[int, int, str]], ChannelRunner]:
    positions = {1: (0.0, 0.0), 2: (100.0, 0.0), 3: (0.0, 100.0)}

    def truth(vid: int, t_s: float) -> VehicleTruth:
        return VehicleTruth((*positions[vid], 0.0))

    runner = ChannelRunner([1, 2, 3], truth, config, np.random.default_rng(5))
    fates = []
    for k in range(60):  # one frame every 5 s, senders in turn: none overlap
        t0 = 5.0 * k
        runner.transmit(k % 3 + 1, t0, bytes(32))
        for r in runner.advance(t0 + 4.9):
            fates.append((k, r.receiver_id, "delivered" if r.loss is None else r.loss.value))
    return fates, runner


def test_an_acoustic_loss_window_raises_the_loss_on_every_link_and_changes_no_other_frame() -> None:
    window = LossWindow(100.0, 200.0, 1.0)
    lossy, runner = _fates(ChannelConfig(loss_probability=0.2, loss_windows=(window,)))
    plain, _ = _fates(ChannelConfig(loss_probability=0.2))
    inside = [f for f in lossy if 100.0 <= 5.0 * f[0] < 200.0]
    assert inside and all(fate == "random" for _, _, fate in inside)  # both receivers of every sender
    assert [f for f in lossy if f not in inside] == [f for f in plain if not 100.0 <= 5.0 * f[0] < 200.0]
    counts = runner.window_counters[0]
    assert counts["in_water"] == len(inside) == 40 and counts["lost.random"] == 40


def test_overlapping_loss_windows_take_the_highest_and_never_lower_the_base() -> None:
    config = ChannelConfig(loss_probability=0.3, loss_windows=(LossWindow(0, 10, 0.5), LossWindow(5, 20, 0.1)))
    assert [config.loss_probability_at(t) for t in (1.0, 7.0, 15.0, 25.0)] == [0.5, 0.5, 0.3, 0.3]


def _noise(seed: int = 1, rate_hz: float = 20.0) -> MalformedFrames:
    return MalformedFrames(10.0, 20.0, rate_hz, np.random.default_rng(seed), mavlink_accepts, 280, MAVLINK_MAGIC)


def test_malformed_frames_come_at_their_rate_over_their_window_however_often_polled() -> None:
    coarse, fine = _noise(), _noise()
    n_coarse = sum(len(coarse.due(t)) for t in (5.0, 12.0, 19.999, 25.0, 40.0))
    n_fine = sum(len(fine.due(0.01 * k)) for k in range(4000))
    assert n_coarse == n_fine == 200  # 20 Hz for 10 s
    assert coarse.counters["injected"] == 200


def test_malformed_frames_are_reproducible_and_none_parses_as_mavlink(params: VehicleParams) -> None:
    a_end, b_end = memory_pair()
    MavlinkBoardWire(a_end, 1, actuator_limits(params.coefficients), lambda: 0.0).send(
        ActuatorCommand(1.0, 1200.0, 0.1)
    )
    (real,) = b_end.receive()
    a, b = _noise(seed=9), _noise(seed=9)
    for noise in (a, b):
        noise.observe(real)
    frames_a, frames_b = a.due(20.0), b.due(20.0)
    assert frames_a == frames_b
    assert mavlink_accepts(real) and not any(mavlink_accepts(f) for f in frames_a)
    assert all(a.counters[kind] > 0 for kind in ("garbage", "bit_flip", "truncated"))
    assert any(f.startswith(MAVLINK_MAGIC) for f in frames_a if len(f) > 1)


def test_on_a_noisy_mavlink_wire_every_malformed_frame_is_counted_and_dropped_and_every_real_one_arrives(
    params: VehicleParams,
) -> None:
    """Both directions: the board's frames to the autonomy, the autonomy's commands to the board."""
    clock = [0.0]
    limits = actuator_limits(params.coefficients)
    a, b = memory_pair()
    to_autonomy = MalformedFrames(0.0, 10.0, 20.0, np.random.default_rng(1), mavlink_accepts, 280, MAVLINK_MAGIC)
    to_board = MalformedFrames(0.0, 10.0, 20.0, np.random.default_rng(2), mavlink_accepts, 280, MAVLINK_MAGIC)
    wire = MavlinkBoardWire(NoisyTransport(a, to_autonomy, lambda: clock[0]), 2, limits, lambda: clock[0])
    side = MavlinkBoardSide(NoisyTransport(b, to_board, lambda: clock[0]), 2, limits, lambda: clock[0])
    frames, commands = 0, 0
    for k in range(1, 101):
        clock[0] = 0.1 * k
        side.publish([AhrsFrame(clock[0], 0.1, 0.0), ActuatorFrame(clock[0], 1000.0, 0.0)])
        got = wire.poll()
        frames += len(got)
        assert all(isinstance(f, AhrsFrame | ActuatorFrame) for f in got)
        wire.send(ActuatorCommand(clock[0], 1200.0, 0.05))
        commands += len(side.poll())
    assert frames == 200 and commands == 100  # every real one, nothing else
    for end, noise in ((wire, to_autonomy), (side, to_board)):
        drops = sum(n for key, n in end.counters.items() if key.startswith("drop."))
        assert noise.counters["injected"] == 200
        assert drops >= 200  # each malformed datagram at least once (a resync may count one twice)
    assert to_autonomy.counters["bit_flip"] > 0 and to_board.counters["truncated"] > 0


def test_at_a_modem_every_malformed_frame_is_counted_once_and_dropped() -> None:
    from bridge.acoustic.transport import MemoryAcousticTransport

    transport = MemoryAcousticTransport(2)
    modem = AcousticModem(2, transport, TdmaSchedule.for_fleet([1, 2], 80.0, 32, 1500.0), FrameCodec(32))
    noise = MalformedFrames(0.0, 10.0, 20.0, np.random.default_rng(4), acoustic_accepts(32), 40)
    real = encode_frame(1, 7, [NavMessage(3.0, 10.0, 5.0, 0.2, 1.5, 12.0, 1, NavHealth.OK)])
    heard = 0
    for k in range(1, 11):
        noise.observe(real)
        transport.deliver(real, 0.1)
        for frame in noise.due(float(k)):
            transport.deliver(frame)
        heard += len(modem.poll(float(k) + 0.5))
    assert heard == 10 and modem.counters["rx.frame"] == 10
    assert modem.counters["drop.crc"] + modem.counters["drop.malformed"] == noise.counters["injected"] == 200


def test_a_killed_flight_log_reads_to_its_last_whole_chunk(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    writer = FlightLogWriter(path, {"/x": s.ESTIMATOR_STATE}, chunk_interval_s=1.0)
    for k in range(53):  # 5.2 s at 10 Hz; a chunk closes once a second past its first (at 1.0, 2.1, 3.2, 4.3 s)
        writer.write("/x", 0.1 * k, {"t_s": 0.1 * k})
    writer.kill()
    assert writer.write("/x", 6.0, {"t_s": 6.0}) is False  # dead: nothing more is written
    with FlightLogReader(path) as reader:
        times = [m.t_s for m in reader.messages()]
        assert reader.truncated and not reader.complete
    assert times == pytest.approx([0.1 * k for k in range(len(times))])
    assert times[-1] == pytest.approx(4.3)  # the open chunk (4.4 to 5.2 s) is what a kill loses
