"""The emulated board behind its MAVLink wire: commands reach the plant, frames return at their rates, it fails safe."""

from __future__ import annotations

import itertools
import math
import time
from collections import Counter
from collections.abc import Sequence

import pytest

from bridge.mavlink import MavlinkBoardSide, MavlinkBoardWire
from bridge.records import (
    ActuatorCommand,
    ActuatorFault,
    ActuatorFrame,
    AhrsFrame,
    AutonomyHeartbeat,
    BoardInput,
    DepthRequest,
    DepthState,
    DepthStateFrame,
    DvlFrame,
    GpsFrame,
    MissionMode,
    RangeFrame,
    SensorFrame,
)
from bridge.transport import UdpAddress, UdpTransport, memory_pair
from vehicle_model import Circle, CurrentField, EmulatedVehicle, EmulatorConfig, VehicleParams, VehicleState, World
from vehicle_model.board import EmulatedBoard, actuator_limits

ORIGIN = (41.185, -8.706)
VEHICLE = 2
DT = 0.05


class Clock:
    """One simulated clock for both ends (the wire stamps with it; no wall clock)."""

    def __init__(self) -> None:
        self.t_s = 0.0

    def __call__(self) -> float:
        return self.t_s


def _emulator(params: VehicleParams, **kw: float) -> EmulatedVehicle:
    cfg = EmulatorConfig(*ORIGIN, **kw)  # type: ignore[arg-type]
    world = World((Circle((40.0, 5.0), 8.0),))
    return EmulatedVehicle(params, cfg, world, CurrentField(0.1, 0.05), VehicleState(), 1)


class Rig:
    """An emulated board and the autonomy's wire to it, over a memory pair."""

    def __init__(self, params: VehicleParams, **kw: float) -> None:
        self.clock = Clock()
        self.emu = _emulator(params, **kw)
        scale = actuator_limits(params.coefficients)
        a, b = memory_pair()
        self.wire = MavlinkBoardWire(a, VEHICLE, scale, self.clock)
        self.side = MavlinkBoardSide(b, VEHICLE, scale, self.clock)
        self.board = EmulatedBoard(self.emu, [self.side])
        self.applied: list[ActuatorCommand] = []
        self.frames: list[tuple[float, SensorFrame]] = []

    def run(self, until_s: float, command: tuple[float, float] | None = None, every_s: float = 0.1) -> None:
        """Step the board to until_s, the autonomy sending ``command`` every ``every_s`` if given."""
        next_cmd = self.clock.t_s
        while self.clock.t_s < until_s - 1e-9:
            if command is not None and self.clock.t_s >= next_cmd - 1e-9:
                self.wire.send(ActuatorCommand(self.clock.t_s, *command))
                next_cmd += every_s
            self.clock.t_s = round(self.clock.t_s + DT, 9)
            self.board.step(self.clock.t_s)
            self.frames += [(self.clock.t_s, f) for f in self.wire.poll()]

    def actuator_frames(self, after_s: float = 0.0) -> list[ActuatorFrame]:
        return [f for t, f in self.frames if isinstance(f, ActuatorFrame) and t > after_s]


@pytest.fixture
def rig(params: VehicleParams, monkeypatch: pytest.MonkeyPatch) -> Rig:
    r = Rig(params)
    real_apply = r.emu.apply

    def recording_apply(command: ActuatorCommand) -> bool:
        r.applied.append(command)
        return real_apply(command)

    monkeypatch.setattr(r.emu, "apply", recording_apply)
    return r


def test_a_command_over_the_wire_reaches_the_emulator(rig: Rig) -> None:
    rig.run(3.0, command=(1500.0, math.radians(5.0)))
    assert rig.emu.state.rpm > 1400.0
    assert rig.emu.state.rudder_rad == pytest.approx(math.radians(5.0), rel=1e-3)
    assert rig.applied[-1].rpm == pytest.approx(1500.0) and rig.board.counters["commands"] == 30
    assert rig.board.counters["command_timeouts"] == 0 and not rig.board.timed_out
    actual = rig.actuator_frames(after_s=2.5)
    assert actual and all(f.faults == ActuatorFault.NONE for f in actual)
    assert actual[-1].rpm == pytest.approx(rig.emu.state.rpm, rel=0.05)


def test_sensor_frames_arrive_at_their_rates(rig: Rig) -> None:
    rig.run(10.0, command=(1500.0, 0.0))
    kinds = Counter(type(f) for _, f in rig.frames)
    assert kinds[AhrsFrame] == 100  # 10 Hz
    assert kinds[DvlFrame] == 20  # 2 Hz
    assert kinds[ActuatorFrame] == 100  # 10 Hz
    assert kinds[RangeFrame] == 200  # 20 Hz
    assert kinds[GpsFrame] == 0  # submerged
    assert rig.wire.counters["rx.HEARTBEAT"] == 10  # 1 Hz
    ahrs_t = [t for t, f in rig.frames if isinstance(f, AhrsFrame)]
    assert max(b - a for a, b in itertools.pairwise(ahrs_t)) == pytest.approx(0.1)
    assert not any(k.startswith("drop.") for k in rig.wire.counters + rig.side.counters)


def test_the_command_timeout_drives_the_board_to_the_safe_state_and_commands_resume(rig: Rig) -> None:
    rig.run(3.0, command=(1800.0, math.radians(8.0)))
    last_command_t = 2.95  # sent at 2.9, taken by the board's step at 2.95
    rig.run(3.85)  # the autonomy falls silent
    assert not rig.board.timed_out
    rig.run(4.0)
    assert rig.board.timed_out and rig.board.counters["command_timeouts"] == 1
    safe = rig.applied[-1]
    assert (safe.rpm, safe.rudder_rad) == (0.0, 0.0)
    assert safe.t_s == pytest.approx(last_command_t + 1.05)  # the first step past the 1 s timeout
    rig.run(8.0)
    assert rig.board.counters["command_timeouts"] == 1  # once per timeout, not once per step
    assert rig.emu.state.rpm < 10.0 and abs(rig.emu.state.rudder_rad) < 1e-3
    during = rig.actuator_frames(after_s=4.0)
    assert during and all(ActuatorFault.COMMAND_TIMEOUT in f.faults for f in during)
    assert all(ActuatorFault.COMMAND_TIMEOUT not in f.faults for f in rig.actuator_frames()[:25])

    rig.run(11.0, command=(1500.0, 0.0))
    assert not rig.board.timed_out and rig.emu.state.rpm > 1400.0
    after = rig.actuator_frames(after_s=8.05)
    assert after and all(ActuatorFault.COMMAND_TIMEOUT not in f.faults for f in after)


def test_a_silent_autonomy_from_power_up_still_gets_the_safe_state(rig: Rig) -> None:
    rig.run(1.5)
    assert rig.board.timed_out
    assert all(ActuatorFault.COMMAND_TIMEOUT in f.faults for f in rig.actuator_frames(after_s=1.05))


def _changes(states: list[DepthState]) -> list[DepthState]:
    """The depth states as they changed, without the once-a-second repeats."""
    return [s for i, s in enumerate(states) if i == 0 or s is not states[i - 1]]


def test_a_board_that_loses_its_autonomy_gives_the_vehicle_up_to_its_buoyancy(params: VehicleParams) -> None:
    rig = Rig(params, buoyant_ascent_time_s=20.0)
    rig.run(3.0, command=(1500.0, 0.0))
    rig.run(30.0)  # the autonomy falls silent at 3 s; the board times out at 4 s
    changes = [(t, f.state) for t, f in rig.frames if isinstance(f, DepthStateFrame)]
    assert _changes([s for _, s in changes]) == [DepthState.SUBMERGED, DepthState.SURFACING, DepthState.SURFACED]
    surfaced_t = next(t for t, s in changes if s is DepthState.SURFACED)
    assert surfaced_t == pytest.approx(4.0 + 20.0, abs=0.1)
    assert rig.board.counters["depth_requests"] == 0  # nobody asked: the board did it


def test_a_board_never_commanded_holds_the_vehicle_where_it_was_launched(params: VehicleParams) -> None:
    rig = Rig(params, buoyant_ascent_time_s=5.0)
    rig.run(20.0)
    assert rig.board.timed_out and rig.emu.depth_state is DepthState.SUBMERGED


def test_a_restarted_autonomy_learns_the_depth_state_within_a_second(params: VehicleParams) -> None:
    rig = Rig(params, surfacing_time_s=2.0)
    rig.wire.send(DepthRequest(0.0, surface=True))
    rig.run(10.0, command=(1000.0, 0.0))
    rig.frames.clear()
    rig.run(11.0, command=(1000.0, 0.0))
    assert [f.state for _, f in rig.frames if isinstance(f, DepthStateFrame)] == [DepthState.SURFACED]


def test_depth_requests_and_heartbeats_over_the_wire(params: VehicleParams) -> None:
    rig = Rig(params, surfacing_time_s=2.0, diving_time_s=1.0)
    rig.wire.send(AutonomyHeartbeat(0.0, MissionMode.LOITER, armed=True))
    rig.wire.send(DepthRequest(0.0, surface=True))
    rig.run(4.0, command=(1000.0, 0.0))
    assert rig.board.last_heartbeat is not None and rig.board.last_heartbeat.mode is MissionMode.LOITER
    states = [f.state for _, f in rig.frames if isinstance(f, DepthStateFrame)]
    assert _changes(states) == [DepthState.SURFACING, DepthState.SURFACED]
    assert any(isinstance(f, GpsFrame) for _, f in rig.frames)
    assert rig.wire.last_ack is not None and rig.wire.last_ack.result == 0
    rig.wire.send(DepthRequest(rig.clock.t_s, surface=False))
    rig.run(6.0, command=(1000.0, 0.0))
    assert rig.emu.depth_state is DepthState.SUBMERGED
    assert rig.board.counters["depth_requests"] == 2 and rig.board.counters["heartbeats"] == 1


class ListWire:
    """A board-side wire with no bytes: what any BoardSideWire (CAN, say) looks like to the board."""

    def __init__(self, inputs: Sequence[BoardInput] = ()) -> None:
        self.counters: Counter[str] = Counter()
        self.inbox = list(inputs)
        self.published: list[SensorFrame] = []

    def poll(self) -> list[BoardInput]:
        out, self.inbox = self.inbox, []
        return out

    def publish(self, frames: Sequence[SensorFrame]) -> None:
        self.published += [f for f in frames if isinstance(f, ActuatorFrame)]  # carries actuators only

    def close(self) -> None:
        self.counters["closed"] += 1


def test_the_board_takes_commands_from_any_wire_and_publishes_on_every_wire(params: VehicleParams) -> None:
    emu = _emulator(params)
    can = ListWire([ActuatorCommand(0.0, 1200.0, 0.0)])
    a, b = memory_pair()
    scale = actuator_limits(params.coefficients)
    clock = Clock()
    wire = MavlinkBoardWire(a, VEHICLE, scale, clock)
    board = EmulatedBoard(emu, [MavlinkBoardSide(b, VEHICLE, scale, clock), can])
    board.step(0.5)
    assert emu.state.rpm > 0.0
    assert len(can.published) == 5
    assert sum(isinstance(f, ActuatorFrame) for f in wire.poll()) == 5
    board.close()
    assert can.counters["closed"] == 1


def test_refused_commands_do_not_hold_off_the_timeout(params: VehicleParams) -> None:
    emu = _emulator(params)
    wire = ListWire()
    board = EmulatedBoard(emu, [wire])
    for k in range(1, 31):
        wire.inbox.append(ActuatorCommand(k * DT, math.nan, 0.0))
        board.step(k * DT)
    assert board.timed_out and board.counters["commands_refused"] == 30


def test_the_board_over_real_udp(params: VehicleParams) -> None:
    clock = Clock()
    emu = _emulator(params)
    scale = actuator_limits(params.coefficients)
    board_t = UdpTransport(bind=UdpAddress("127.0.0.1", 0))
    autonomy_t = UdpTransport(bind=UdpAddress("127.0.0.1", 0), peer=board_t.local_address)
    wire = MavlinkBoardWire(autonomy_t, VEHICLE, scale, clock)
    board = EmulatedBoard(emu, [MavlinkBoardSide(board_t, VEHICLE, scale, clock)])
    frames: list[SensorFrame] = []
    try:
        for k in range(1, 41):
            wire.send(ActuatorCommand(clock.t_s, 1500.0, 0.05))
            time.sleep(0.0005)  # loopback is fast, but not synchronous
            clock.t_s = k * DT
            board.step(clock.t_s)
            frames += wire.poll()
        deadline = time.monotonic() + 2.0
        while sum(isinstance(f, AhrsFrame) for f in frames) < 20 and time.monotonic() < deadline:
            time.sleep(0.001)
            frames += wire.poll()
    finally:
        board.close()
        wire.close()
    assert board.counters["commands"] >= 35
    assert emu.state.rpm > 1000.0
    assert sum(isinstance(f, AhrsFrame) for f in frames) == 20
    assert wire.counters["rx.HEARTBEAT"] == 2
