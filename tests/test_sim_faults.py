"""Fault injection in the lockstep simulator: the [[faults]] schema, each injection piece, and each shipped case.

Three layers, as the feature has them:

1. the schema: every error names the key (``faults.<i>...``), as every other key's does;
2. each fault where it acts: the DVL and GPS models, the emulator's rudder, the channel's loss
   windows, the malformed-frame source on a MAVLink wire and at a modem, a killed flight log,
   the seeding;
3. end to end (slow): every scenario in ``config/scenarios/faults/`` flown by ``rasauv sim``: it
   completes, summary.json records the fault, nothing collides, every log reads (a crashed
   daemon's up to its crash), and the outcome each fault has today.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
import pytest

from autonomy.cli import main
from autonomy.scenario import Scenario, load_scenario
from autonomy.sim import coast, last_logged_estimate
from autonomy.sim_faults import FaultPlan
from bridge.acoustic.codec import FrameCodec, encode_frame
from bridge.acoustic.mac import TdmaSchedule
from bridge.acoustic.messages import NavHealth, NavMessage
from bridge.acoustic.modem import AcousticModem
from bridge.errors import ConfigError
from bridge.flightlog import FlightLogReader, FlightLogWriter
from bridge.flightlog import schemas as s
from bridge.flightlog.reader import read_log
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
from vehicle_model.contacts import CONTACT_M
from vehicle_model.sensors import Dvl, DvlConfig, Gps, GpsConfig
from vehicle_model.wire_noise import (
    MAVLINK_MAGIC,
    MalformedFrames,
    NoisyTransport,
    acoustic_accepts,
    mavlink_accepts,
)

ROOT = Path(__file__).resolve().parents[1]
FAULTS_DIR = ROOT / "config" / "scenarios" / "faults"
BASE = (ROOT / "config" / "scenarios" / "survey-line.toml").read_text()
ORIGIN = (41.185, -8.706)
KINDS = {"dvl_dropout", "gps_jump", "acoustic_loss", "daemon_crash", "stuck_rudder", "malformed_frames"}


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


def test_a_stuck_angle_beyond_the_rudders_travel_is_refused_by_the_simulator(tmp_path: Path) -> None:
    path = _with_faults(tmp_path, '[[faults]]\nkind = "stuck_rudder"\nvehicle = 3\nat_s = 1.0\nangle_deg = 20.0\n')
    out = tmp_path / "out"
    assert main(["sim", str(path), "--out", str(out), "--quiet"]) == 2
    assert not (out / "summary.json").exists()


def test_the_shipped_fault_scenarios_load_and_cover_every_kind() -> None:
    files = sorted(FAULTS_DIR.glob("*.toml"))
    kinds = set()
    for path in files:
        scenario = load_scenario(path)
        assert scenario.faults, f"{path.name}: no [[faults]]"
        kinds |= {f.kind for f in scenario.faults}
    assert kinds == KINDS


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


def test_the_last_logged_estimate_is_read_back_from_a_killed_log(tmp_path: Path) -> None:
    from autonomy.flightlog.topics import VehicleLog
    from autonomy.records import Estimate

    log = VehicleLog.open(tmp_path / "v.mcap", vehicle_id=3)
    for k in range(35):
        log.log_estimate(Estimate(0.1 * k, 1.0 * k, -2.0, 0.3, 1.5, 0.0, 0.01, position_std_m=0.9))
    log.kill()
    last = last_logged_estimate(tmp_path / "v.mcap")
    assert last is not None and 2.0 <= last.t_s < 3.4
    assert last.x_m == pytest.approx(10.0 * last.t_s) and last.position_std_m == 0.9


def test_a_stopped_propeller_coasts_a_bounded_distance_slowing_down(params: VehicleParams) -> None:
    d10, u10 = coast(params.coefficients, 1.5, 10.0)
    d30, u30 = coast(params.coefficients, 1.5, 30.0)
    assert 0.0 < u30 < u10 < 1.5
    assert d10 < d30 < 1.5 * 30.0
    assert coast(params.coefficients, 1.5, 0.0) == (0.0, 1.5)


def test_fault_randomness_is_seeded_per_fault_and_per_receiver() -> None:
    scenario = load_scenario(FAULTS_DIR / "malformed-frames.toml")

    def drawn(plan: FaultPlan) -> list[bytes]:
        ends = [plan.noise(vid, end)[0] for vid in (1, 2, 3) for end in ("mavlink.autonomy", "acoustic")]
        return [frame for noise in ends for frame in noise.due(50.0)]

    assert drawn(FaultPlan(scenario, 1)) == drawn(FaultPlan(scenario, 1))
    assert drawn(FaultPlan(scenario, 1)) != drawn(FaultPlan(scenario, 2))
    ends = [FaultPlan(scenario, 1).noise(vid, "mavlink.board")[0].due(50.0) for vid in (1, 2)]
    assert ends[0] != ends[1]  # each receiver has its own stream


def test_a_plan_without_faults_declares_nothing() -> None:
    scenario: Scenario = load_scenario(ROOT / "config" / "scenarios" / "survey-line.toml")
    plan = FaultPlan(scenario, 1)
    assert plan.loss_windows() == () and plan.crashes() == []
    assert all(plan.noise(1, end) == [] for end in ("mavlink.autonomy", "mavlink.board", "acoustic"))
    assert plan.dvl_faults(1) == () and plan.gps_faults(1) == () and plan.stuck_rudder(1) is None


# ------------------------------------------------------------------ 3. end to end

_RUNS: dict[str, Path] = {}


def _flown(name: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped scenario flown once per test session (its tests share the run)."""
    if name not in _RUNS:
        out = tmp_path_factory.mktemp(name) / "out"
        assert main(["sim", str(FAULTS_DIR / f"{name}.toml"), "--out", str(out), "--quiet"]) == 0
        _RUNS[name] = out
    return _RUNS[name]


def _summary(out: Path) -> dict[str, Any]:
    summary: dict[str, Any] = json.loads((out / "summary.json").read_text())
    return summary


def _messages(path: Path, topics: tuple[str, ...]) -> list[tuple[str, float, dict[str, Any]]]:
    return [(m.topic, m.t_s, m.payload) for m in read_log(path, topics)]


NAMES = sorted(p.stem for p in FAULTS_DIR.glob("*.toml"))


def _one_worker(names: list[str]) -> list[Any]:
    """Each scenario's tests on one xdist worker, so the run they share is flown once, not once per worker."""
    return [pytest.param(n, marks=pytest.mark.xdist_group(f"flight-{n}")) for n in names]


@pytest.mark.slow
@pytest.mark.parametrize("name", _one_worker(NAMES))
def test_the_fault_scenario_completes_and_its_summary_records_each_fault(
    name: str, tmp_path_factory: pytest.TempPathFactory
) -> None:
    out = _flown(name, tmp_path_factory)
    summary = _summary(out)
    scenario = load_scenario(FAULTS_DIR / f"{name}.toml")
    assert summary["sim_time_s"] <= scenario.duration_s
    assert [f["kind"] for f in summary["faults"]] == [f.kind for f in scenario.faults]
    for record, fault in zip(summary["faults"], scenario.faults, strict=True):
        assert record["scheduled"] == fault.model_dump(mode="json")
        assert record["active_from_s"] == pytest.approx(fault.at_s, abs=0.1)
        assert record["active_from_s"] <= record["active_until_s"] <= summary["sim_time_s"]
        assert record["effect"]
    assert set(summary["wires"]) == {"1", "2", "3"}
    assert summary["mode_trace"][0]["mode"] == "LOITER"


@pytest.mark.slow
@pytest.mark.parametrize("name", _one_worker(NAMES))
def test_nothing_collides(name: str, tmp_path_factory: pytest.TempPathFactory) -> None:
    summary = _summary(_flown(name, tmp_path_factory))
    assert summary["collisions"] == 0, summary["min_separation_m"]


@pytest.mark.slow
@pytest.mark.parametrize("name", _one_worker(NAMES))
def test_every_flight_log_reads_and_a_crashed_daemons_up_to_its_crash(
    name: str, tmp_path_factory: pytest.TempPathFactory
) -> None:
    out = _flown(name, tmp_path_factory)
    summary = _summary(out)
    crashed = {
        record["scheduled"]["vehicle"]: record for record in summary["faults"] if record["kind"] == "daemon_crash"
    }
    logs = sorted(out.glob("*.mcap"))
    assert len(logs) == 3 + sum(r["effect"]["restarted_at_s"] is not None for r in crashed.values())
    for path in logs:
        with FlightLogReader(path) as reader:
            times = [m.t_s for m in reader.messages()]
            ended_whole = reader.complete and not reader.truncated
        assert times, path.name
        vid = int(path.stem.split("-")[1])
        killed = vid in crashed and path.name == f"vehicle-{vid}.mcap"
        if killed:
            at = crashed[vid]["active_from_s"]
            assert not ended_whole, f"{path.name}: a killed daemon leaves no footer"
            assert at - 2.0 <= max(times) <= at, f"{path.name}: ends at {max(times)}, crash at {at}"
        else:
            assert ended_whole, path.name


@pytest.mark.slow
@pytest.mark.parametrize(
    "name", _one_worker([n for n in NAMES if load_scenario(FAULTS_DIR / f"{n}.toml").expect.reach_goal])
)
def test_a_fault_the_fleet_flies_through_meets_its_expectations(
    name: str, tmp_path_factory: pytest.TempPathFactory
) -> None:
    summary = _summary(_flown(name, tmp_path_factory))
    assert summary["expect_ok"] is True, summary["expect_failures"]
    assert set(summary["final_modes"].values()) == {"RECOVERY"}


def _wire_ok(summary: dict[str, Any]) -> None:
    """Every board message reached the vehicle's daemon or its dead port, nothing else did, and the board took
    every command: the counts match to the last tick's messages, still in flight at the end."""
    for vid, ends in summary["wires"].items():
        auto, board = ends["mavlink.autonomy"], ends["mavlink.board"]
        assert 0 <= board["tx"] - auto["rx"] - auto["unheard"] <= 10, (vid, board["tx"], auto)
        assert 0 <= auto["tx"] - board["rx"] <= 2, (vid, auto["tx"], board)


@pytest.mark.slow
@pytest.mark.parametrize("name", _one_worker(NAMES))
def test_every_message_on_the_board_wire_is_accounted_for(name: str, tmp_path_factory: pytest.TempPathFactory) -> None:
    _wire_ok(_summary(_flown(name, tmp_path_factory)))


@pytest.mark.xdist_group("flight-malformed-frames")
@pytest.mark.slow
def test_malformed_frames_on_every_wire_are_counted_and_dropped_and_none_reaches_the_loop(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    summary = _summary(_flown("malformed-frames", tmp_path_factory))
    (fault,) = summary["faults"]
    injected = fault["effect"]["injected"]
    assert fault["effect"]["frames_injected"] == 3 * 3 * 20 * 150  # 3 vehicles x 3 receiving ends, 20 Hz, 150 s
    assert all(n > 0 for n in fault["effect"]["by_kind"].values())
    delivered = summary["acoustic"]["frames_delivered"]
    assert sum(ends["acoustic"]["rx"] for ends in summary["wires"].values()) <= delivered
    for vid, ends in summary["wires"].items():
        for end in ("mavlink.autonomy", "mavlink.board"):
            assert sum(ends[end]["drop"].values()) >= injected[vid][end], (vid, end)
        refused = ends["acoustic"]["drop"]
        assert refused.get("crc", 0) + refused.get("malformed", 0) == injected[vid]["acoustic"], vid
    assert summary["reached_goal"] is True and set(summary["final_modes"].values()) == {"RECOVERY"}


@pytest.mark.xdist_group("flight-dvl-dropout")
@pytest.mark.slow
def test_a_dvl_dropout_of_60_s_is_flown_through_on_dead_reckoning(tmp_path_factory: pytest.TempPathFactory) -> None:
    out = _flown("dvl-dropout", tmp_path_factory)
    summary = _summary(out)
    (fault,) = summary["faults"]
    at, end = fault["active_from_s"], fault["active_until_s"]
    assert end - at == 60.0 and fault["effect"]["samples_dropped"] == 120  # 60 s at 2 Hz
    dvl_times = [t for _, t, _ in _messages(out / "vehicle-2.mcap", ("/sensor/dvl",))]
    assert [t for t in dvl_times if at - 1.0 <= t < at + 0.2] and [t for t in dvl_times if end <= t < end + 1.0]
    assert not [t for t in dvl_times if at + 0.2 <= t < end]  # the loop heard none (stamped on its clock)
    assert summary["ekf_position_rms_m"] < 2.0
    assert summary["reached_goal"] is True and set(summary["final_modes"].values()) == {"RECOVERY"}


@pytest.mark.xdist_group("flight-gps-jump-surfacing")
@pytest.mark.slow
def test_a_50_m_gps_jump_at_a_surfacing_is_gated_out_by_the_ekf(tmp_path_factory: pytest.TempPathFactory) -> None:
    out = _flown("gps-jump-surfacing", tmp_path_factory)
    summary = _summary(out)
    (fault,) = summary["faults"]
    assert fault["effect"]["fixes_offset"] >= 10  # the surfaced fixes of vehicle 2's mode D
    offsets = []
    estimate: dict[str, Any] = {}
    for topic, t_s, payload in _messages(out / "vehicle-2.mcap", ("/estimate", "/sensor/gps")):
        if topic == "/estimate":
            estimate = payload
        elif fault["active_from_s"] <= t_s < fault["active_until_s"]:
            n, e, _ = pymap3d.geodetic2ned(payload["lat_deg"], payload["lon_deg"], 0.0, *ORIGIN, 0.0)
            offsets.append(math.hypot(n - estimate["x_m"], e - estimate["y_m"]))
    assert len(offsets) == fault["effect"]["fixes_offset"]
    assert min(offsets) > 40.0, "the estimate followed a jumped fix"
    assert summary["ekf_position_rms_m"] < 2.0
    assert summary["reached_goal"] is True and summary["expect_ok"] is True, summary["expect_failures"]


@pytest.mark.xdist_group("flight-acoustic-loss")
@pytest.mark.slow
def test_half_the_acoustic_frames_lost_for_five_minutes_the_fleet_still_flies_the_mission(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    summary = _summary(_flown("acoustic-loss", tmp_path_factory))
    (fault,) = summary["faults"]
    effect = fault["effect"]
    assert fault["active_until_s"] - fault["active_from_s"] == pytest.approx(300.0)
    in_range = effect["receptions_in_range"]
    assert in_range > 50 and 0.3 < effect["lost"].get("random", 0) / in_range < 0.7
    assert summary["reached_goal"] is True and set(summary["final_modes"].values()) == {"RECOVERY"}


@pytest.mark.xdist_group("flight-coordinator-crash")
@pytest.mark.slow
def test_after_the_coordinators_crash_the_next_id_issues_the_decisions(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    out = _flown("coordinator-crash", tmp_path_factory)
    summary = _summary(out)
    (fault,) = summary["faults"]
    effect = fault["effect"]
    crash_s = fault["scheduled"]["at_s"]
    assert fault["active_from_s"] == crash_s and effect["restarted_at_s"] is None
    assert fault["active_until_s"] == summary["sim_time_s"]
    assert effect["mode_frames_sent_while_down"]["2"] > 0 and effect["mode_frames_sent_while_down"]["3"] == 0
    assert effect["board_command_timeouts"] == 1  # its board went to its safe state once, and stayed there
    assert effect["unheard"]["mavlink"] > 0
    trace = [(m["t"], m["mode"]) for m in summary["mode_trace"]]  # vehicle 2's: vehicle 1 went down
    assert [m for t, m in trace if t > crash_s] == ["D", "RECOVERY"]
    modes_3 = [(t, p["mode"], p["sequence"]) for _, t, p in _messages(out / "vehicle-3.mcap", ("/mode",))]
    before = max(seq for t, _, seq in modes_3 if t < crash_s)
    after = [(t, mode, seq) for t, mode, seq in modes_3 if t > crash_s]
    assert [mode for _, mode, _ in after] == ["D", "RECOVERY"]
    # D at the path's end is each vehicle's own (anticipated); the RECOVERY it follows is the next id's decision,
    # past the liveness timeout, the sequence continued
    (recovery_t, _, recovery_seq) = after[1]
    assert recovery_t > crash_s + 90.0 and recovery_seq > before
    assert summary["final_modes"] == {"1": None, "2": "RECOVERY", "3": "RECOVERY"}
    assert summary["reached_goal"] is False  # vehicle 1 never got there


@pytest.mark.xdist_group("flight-coordinator-crash")
@pytest.mark.slow
def test_after_the_coordinators_crash_its_board_lets_it_rise_clear_of_the_fleet(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    """The survivors do not sense it (the emulated range finder sees no vehicles) and dead-reckon it on;
    what keeps them apart is the board's safe state: thrust zero, and the hull's buoyancy takes it up."""
    out = _flown("coordinator-crash", tmp_path_factory)
    summary = _summary(out)
    assert summary["collisions"] == 0 and summary["min_separation_m"] > CONTACT_M
    (fault,) = summary["faults"]
    # 1 s of the board's command timeout, then the 60 s buoyant ascent
    assert fault["effect"]["surfaced_at_s"] == pytest.approx(fault["active_from_s"] + 61.0, abs=0.5)


@pytest.mark.xdist_group("flight-daemon-restart")
@pytest.mark.slow
def test_a_restarted_daemon_resumes_its_snapshot_from_its_last_logged_estimate_and_ends_with_the_fleet(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    out = _flown("daemon-restart", tmp_path_factory)
    summary = _summary(out)
    (fault,) = summary["faults"]
    effect = fault["effect"]
    crash_s = fault["scheduled"]["at_s"]
    restart_s = crash_s + fault["scheduled"]["restart_after_s"]
    assert (fault["active_from_s"], fault["active_until_s"]) == (crash_s, restart_s)
    assert effect["restarted_at_s"] == restart_s
    assert effect["log_files"] == ["vehicle-3.mcap", "vehicle-3-restart-1.mcap"]
    assert effect["board_command_timeouts"] == 1
    last = last_logged_estimate(out / "vehicle-3.mcap")
    assert last is not None
    fresh = _messages(out / "vehicle-3-restart-1.mcap", ("/estimate", "/mode"))
    first_mode = next(p for topic, _, p in fresh if topic == "/mode")
    assert (first_mode["t_s"], first_mode["mode"]) == (restart_s, "A")  # resumed from the snapshot, no START
    # Its board had let the vehicle rise while no one commanded it: the resumed mission dives back first.
    states = [p["state"] for _, _, p in _messages(out / "vehicle-3-restart-1.mcap", ("/sensor/depth_state",))]
    changes = [st for i, st in enumerate(states) if i == 0 or st != states[i - 1]]
    assert changes[:3] == ["surfacing", "diving", "submerged"]  # and up again at the end of the path
    assert summary["reached_goal"] is True  # diving back under power, it catches the fleet up
    assert (out / "state-3" / "mission.json").is_file()
    first = next(p for topic, _, p in fresh if topic == "/estimate")
    assert first["t_s"] == pytest.approx(restart_s, abs=0.11)
    assert math.hypot(first["x_m"] - last.x_m, first["y_m"] - last.y_m) < 1.0  # from where the old one left it
    assert first["position_std_m"] > 10.0  # its sigma grown by the coast it did not see
    assert summary["final_modes"] == {"1": "RECOVERY", "2": "RECOVERY", "3": "RECOVERY"}
    assert sum(len(_messages(out / name, ("/command",))) for name in effect["log_files"]) > 0


@pytest.mark.xdist_group("flight-stuck-rudder")
@pytest.mark.slow
def test_a_stuck_rudder_shows_as_actual_against_commanded_in_the_log(tmp_path_factory: pytest.TempPathFactory) -> None:
    out = _flown("stuck-rudder", tmp_path_factory)
    summary = _summary(out)
    (fault,) = summary["faults"]
    assert fault["effect"]["commands_overridden"] > 0
    stuck = math.radians(fault["scheduled"]["angle_deg"])
    settled_s = fault["active_from_s"] + 2.0  # the servo's travel to the stuck angle, at 30 deg/s
    log = _messages(out / "vehicle-3.mcap", ("/actuators", "/command"))
    actual = [p["rudder_rad"] for topic, t, p in log if topic == "/actuators" and t > settled_s]
    commanded = [p["rudder_rad"] for topic, t, p in log if topic == "/command" and t > settled_s]
    assert actual and all(a == pytest.approx(stuck, abs=1e-3) for a in actual)  # 1e-3 rad: the wire's resolution
    assert max(abs(c - stuck) for c in commanded) > math.radians(5.0)  # the autonomy asked for something else
    others = [p["rudder_rad"] for _, t, p in _messages(out / "vehicle-2.mcap", ("/actuators",)) if t > settled_s]
    assert max(others) - min(others) > math.radians(1.0)  # the other vehicles' rudders still move
    # The failsafe: actual against commanded for 5 s on end -> vehicle 3 aborts; the others fly on.
    (trip,) = [a for a in summary["failsafe_actions"] if a["failsafe"] == "rudder_stuck"]
    assert trip["vehicle"] == 3 and trip["response"] == "abort"
    assert fault["active_from_s"] + 5.0 <= trip["t_s"] <= settled_s + 6.0
    assert summary["final_modes"] == {"1": "RECOVERY", "2": "RECOVERY", "3": "ABORT"}
    assert summary["collisions"] == 0
    for vid in (1, 2):  # the others heard its fault and closed the formation up without it
        texts = [p["message"] for _, _, p in _messages(out / f"vehicle-{vid}.mcap", ("/log",))]
        assert "formation closed up without vehicle(s) [3]" in texts


@pytest.mark.slow
@pytest.mark.parametrize(
    "name", _one_worker(["dvl-dropout", "gps-jump-surfacing", "acoustic-loss", "malformed-frames"])
)
def test_a_fault_the_vehicle_can_fly_through_trips_no_abort(
    name: str, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """A DVL gap, a GPS jump, a lossy minute, garbage on the wires: recorded at most, never an abort."""
    summary = _summary(_flown(name, tmp_path_factory))
    assert [a for a in summary["failsafe_actions"] if a["response"] == "abort"] == []
    assert set(summary["final_modes"].values()) == {"RECOVERY"}


@pytest.mark.xdist_group("flight-malformed-frames")
@pytest.mark.slow
def test_garbage_on_every_wire_trips_no_failsafe_at_all(tmp_path_factory: pytest.TempPathFactory) -> None:
    assert _summary(_flown("malformed-frames", tmp_path_factory))["failsafe_actions"] == []


@pytest.mark.xdist_group("flight-dvl-dropout-long")
@pytest.mark.slow
def test_an_estimator_degraded_too_long_surfaces_that_vehicle_for_a_fix_and_it_rejoins(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    out = _flown("dvl-dropout-long", tmp_path_factory)
    summary = _summary(out)
    (trip,) = summary["failsafe_actions"]
    assert (trip["vehicle"], trip["failsafe"], trip["response"]) == (2, "estimator_degraded", "surface_for_fix")
    dropout = summary["faults"][0]
    assert dropout["active_from_s"] + 60.0 < trip["t_s"] < dropout["active_from_s"] + 70.0
    modes = [(t, p["mode"]) for _, t, p in _messages(out / "vehicle-2.mcap", ("/mode",))]
    after = [m for t, m in modes if t >= trip["t_s"]]
    assert after[:2] == ["D", "A"]  # up for the fix, then back to the formation
    assert summary["reached_goal"] is True
    assert summary["final_modes"] == {"1": "RECOVERY", "2": "RECOVERY", "3": "RECOVERY"}


@pytest.mark.xdist_group("flight-acoustic-silence")
@pytest.mark.slow
def test_a_lost_link_holds_the_fleet_and_it_flies_on_once_it_hears_again(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    summary = _summary(_flown("acoustic-silence", tmp_path_factory))
    loss = summary["faults"][0]
    trips = summary["failsafe_actions"]
    assert {a["vehicle"] for a in trips} == {1, 2, 3}
    assert all(a["failsafe"] == "acoustic_silent" and a["response"] == "loiter" for a in trips)
    modes = [(m["t"], m["mode"]) for m in summary["mode_trace"]]
    held = [t for t, m in modes if m == "LOITER" and t > 100.0]
    resumed = [t for t, m in modes if m == "A" and held and t > held[0]]
    # 120 s after the last frame heard, at most a TDMA cycle (14 s) before the loss began
    assert held and loss["active_from_s"] + 120.0 - 15.0 < held[0] < loss["active_until_s"]
    assert resumed and loss["active_until_s"] <= resumed[0] < loss["active_until_s"] + 30.0
    assert summary["reached_goal"] is True and summary["collisions"] == 0


def _modes_after(out: Path, vid: int, t_s: float) -> list[tuple[float, str]]:
    """That vehicle's own mode changes (its /mode topic) from ``t_s`` on."""
    return [(t, p["mode"]) for _, t, p in _messages(out / f"vehicle-{vid}.mcap", ("/mode",)) if t >= t_s]


@pytest.mark.xdist_group("flight-acoustic-silence-long")
@pytest.mark.slow
def test_a_link_lost_for_good_trips_the_hold_at_120_s_and_the_recovery_at_600_s_of_silence_on_every_vehicle(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    summary = _summary(_flown("acoustic-silence-long", tmp_path_factory))
    loss = summary["faults"][0]
    for vid in (1, 2, 3):
        trips = [a for a in summary["failsafe_actions"] if a["vehicle"] == vid]
        assert [(a["failsafe"], a["response"]) for a in trips] == [
            ("acoustic_silent", "loiter"),
            ("acoustic_silent_long", "recover"),
        ], vid
        hold, recover = trips[0]["t_s"], trips[1]["t_s"]
        # both counted from the last frame heard, at most a TDMA cycle (14 s) before the loss began
        assert loss["active_from_s"] + 120.0 - 15.0 < hold <= loss["active_from_s"] + 120.0 + 0.1, vid
        assert recover - hold == pytest.approx(600.0 - 120.0, abs=0.15), vid


@pytest.mark.xdist_group("flight-acoustic-silence-long")
@pytest.mark.slow
def test_a_link_lost_for_good_holds_each_vehicle_in_loiter_then_ends_its_mission_in_recovery(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    out = _flown("acoustic-silence-long", tmp_path_factory)
    summary = _summary(out)
    assert [m["mode"] for m in summary["mode_trace"]] == ["LOITER", "A", "LOITER", "RECOVERY"]
    assert summary["expect_ok"] is True, summary["expect_failures"]
    for vid in (1, 2, 3):
        hold, recover = (a["t_s"] for a in summary["failsafe_actions"] if a["vehicle"] == vid)
        # nothing heard again: no LINK_REGAINED, so the hold is never left for the path
        assert _modes_after(out, vid, hold) == [(hold, "LOITER"), (recover, "RECOVERY")], vid
    assert summary["final_modes"] == {"1": "RECOVERY", "2": "RECOVERY", "3": "RECOVERY"}
    assert summary["reached_goal"] is False  # the mission ended short of the last waypoint


@pytest.mark.xdist_group("flight-acoustic-silence-long")
@pytest.mark.slow
def test_a_link_lost_for_good_surfaces_every_vehicle_in_recovery_and_the_run_ends_once_all_are_up(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    out = _flown("acoustic-silence-long", tmp_path_factory)
    summary = _summary(out)
    surfaced_at = []
    for vid in (1, 2, 3):
        (recover,) = (
            a["t_s"]
            for a in summary["failsafe_actions"]
            if a["failsafe"] == "acoustic_silent_long" and a["vehicle"] == vid
        )
        log = _messages(out / f"vehicle-{vid}.mcap", ("/sensor/depth_state",))
        states = [(t, p["state"]) for _, t, p in log if t >= recover]  # the board reports it once a second
        changes = [st for i, (_, st) in enumerate(states) if i == 0 or st != states[i - 1][1]]
        assert changes in (["surfacing", "surfaced"], ["submerged", "surfacing", "surfaced"]), vid
        surfaced_at.append(next(t for t, st in states if st == "surfaced"))
    # RECOVERY is entered at depth here: the run goes on until every vehicle waits at the surface
    assert summary["sim_time_s"] == pytest.approx(max(surfaced_at), abs=0.11)
    assert summary["collisions"] == 0
