"""The daemon in this process on a simulated clock: the ground station's commands, the failsafes, a CAN board.

:class:`VehicleDaemon` is driven tick by tick (its wall and monotonic clocks
injected) against the emulator's board in the same process
(:class:`autonomy.emulate.EmulatedProcess`), over real wires: UDP MAVLink for
the sensors, python-can's virtual bus for the actuators (a bus only connects
the endpoints of one process), a real Zenoh session, and a pymavlink ground
station on UDP.  A minute of mission takes a second or two.
"""

from __future__ import annotations

import itertools
import select
import socket
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from autonomy.daemon.config import load_daemon_config
from autonomy.daemon.run import VehicleDaemon
from autonomy.emulate import EmulatedProcess, load_emulate_config
from autonomy.vehicle.timing import STAGES
from bridge.mavlink.dialect import AUTONOMY_COMPONENT_ID, GCS_COMPONENT_ID, mavlink, new_codec
from bridge.records import ActuatorCommand, ContactFrame, DepthState, MissionMode
from bridge.transport import UdpAddress, UdpTransport

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "config" / "scenarios" / "paper-fig6.toml"
WALL0 = 1.8e9
_channels = itertools.count()


def _free(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Harness:
    daemon: VehicleDaemon
    emulated: EmulatedProcess
    gcs_port: int
    lines: list[str]
    commands: list[ActuatorCommand]
    t: list[float] = field(default_factory=lambda: [0.0])
    board_alive: bool = True

    def run(self, seconds: float) -> None:
        """Advance both by ``seconds`` in 0.05 s steps: the board, then the daemon's tick."""
        for _ in range(round(seconds / 0.05)):
            self.t[0] = round(self.t[0] + 0.05, 9)
            if self.board_alive:
                self.emulated.step(self.t[0])
            self.daemon.tick()

    def mode(self) -> MissionMode:
        assert self.daemon.loop is not None
        return self.daemon.loop.mode

    def said(self, text: str) -> bool:
        return any(text in line for line in self.lines)


@pytest.fixture
def scenario(tmp_path: Path, request: pytest.FixtureRequest) -> Path:
    """The mission both fly: paper-fig6, or (indirect ``"inside a rock"``) paper-fig6 with vehicle 1 launched
    inside a rock 1 m across."""
    if getattr(request, "param", None) != "inside a rock":
        return SCENARIO
    rock = '[[obstacles]]\nkind = "circle"\ncenter = [-5.0, 0.0]\nradius_m = 1.0\n\n[[obstacles]]   # O1'
    path = tmp_path / "inside-a-rock.toml"
    path.write_text(SCENARIO.read_text().replace("[[obstacles]]   # O1", rock, 1))
    return path


@pytest.fixture
def harness(tmp_path: Path, request: pytest.FixtureRequest, scenario: Path) -> Iterator[Harness]:
    """A daemon (sensors on UDP MAVLink, actuators on a virtual CAN bus) and its board, the mission started."""
    extra: str = getattr(request, "param", "")
    board, gcs, zenoh = _free(socket.SOCK_DGRAM), _free(socket.SOCK_DGRAM), _free(socket.SOCK_STREAM)
    channel = f"daemon-test-{next(_channels)}"
    (tmp_path / "emulate.toml").write_text(
        f'vehicle_id = 1\nscenario = "{scenario}"\n[board.mavlink]\nbind = "127.0.0.1:{board}"\n'
        f'[board.can]\ninterface = "virtual"\nchannel = "{channel}"\n'
    )
    (tmp_path / "daemon.toml").write_text(
        f"""vehicle_id = 1
fleet = "inprocess"
fleet_ids = [1, 2, 3]
table_dir = "{ROOT / "tables" / "remus100"}"
[board]
sensors = "mavlink"
actuators = "can"
[board.mavlink]
peer = "127.0.0.1:{board}"
[board.can]
interface = "virtual"
channel = "{channel}"
[gcs]
bind = "127.0.0.1:{gcs}"
[acoustic.zenoh]
listen = ["tcp/127.0.0.1:{zenoh}"]
[mission]
file = "{scenario}"
epoch_utc = 2027-01-15T08:00:00Z
autostart = true
[log]
directory = "log"
[state]
directory = "state"
{extra}"""
    )
    config = load_daemon_config(tmp_path / "daemon.toml")
    assert config.mission.epoch_utc is not None
    t = [0.0]
    epoch = config.mission.epoch_utc.timestamp()
    emulate_config, base = load_emulate_config(tmp_path / "emulate.toml")
    emulated = EmulatedProcess.from_config(emulate_config, base, lambda: t[0])
    commands: list[ActuatorCommand] = []
    apply = emulated.board.emulator.apply

    def recording(command: ActuatorCommand) -> bool:
        commands.append(command)
        return apply(command)

    emulated.board.emulator.apply = recording  # type: ignore[method-assign]
    lines: list[str] = []
    daemon = VehicleDaemon(
        config, say=lines.append, environ={}, wall_s=lambda: epoch - 1.0 + t[0], monotonic_s=lambda: 500.0 + t[0]
    )
    h = Harness(daemon, emulated, gcs, lines, commands, t, board_alive=not extra.startswith("# silent board"))
    try:
        daemon.open()
        h.run(2.0)  # the board is heard, the epoch passes: the mission starts
        assert (daemon.loop is not None) == h.board_alive, lines
        yield h
    finally:
        daemon.shutdown("end of test")
        emulated.close()


class Gcs:
    def __init__(self, port: int) -> None:
        self.udp = UdpTransport(bind=UdpAddress("127.0.0.1", 0), peer=UdpAddress("127.0.0.1", port))
        self.codec = new_codec(255, GCS_COMPONENT_ID)

    def command(self, command: int, *params: float) -> None:
        p = [*params, *([0.0] * (7 - len(params)))]
        msg = mavlink.MAVLink_command_long_message(1, AUTONOMY_COMPONENT_ID, command, 0, *p)
        self.udp.send(msg.pack(self.codec))
        self.codec.seq = (self.codec.seq + 1) % 256

    def hello(self) -> None:
        msg = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)
        self.udp.send(msg.pack(self.codec))

    def received(self, kind: str) -> list[Any]:
        out = []
        while select.select([self.udp.fileno()], [], [], 0.05)[0]:
            for datagram in self.udp.receive():
                out += [m for m in self.codec.parse_buffer(datagram) or [] if m.get_type() == kind]
        return out

    def acks(self) -> list[tuple[int, int]]:
        return [(int(m.command), int(m.result)) for m in self.received("COMMAND_ACK")]


def test_actuator_commands_go_out_on_can_and_sensors_come_in_on_mavlink(harness: Harness) -> None:
    harness.run(3.0)
    can_side = next(w for w in harness.emulated.wires if type(w).__name__ == "CanBoardSide")
    assert harness.emulated.board.counters["commands"] > 40  # 20 Hz for the mission's seconds
    assert any(k.startswith("rx.") for k in can_side.counters), can_side.counters
    assert harness.commands[-1].rpm > 0.0  # assembling the formation: under way
    assert harness.daemon.last_tick is not None and harness.daemon.last_tick.health.value == "ok"


def test_a_stop_commands_the_safe_state_on_the_actuator_wire_and_surfaces(harness: Harness) -> None:
    harness.run(2.0)
    harness.daemon.shutdown("SIGTERM")
    harness.emulated.step(harness.t[0] + 0.05)
    assert (harness.commands[-1].rpm, harness.commands[-1].rudder_rad) == (0.0, 0.0)
    assert harness.emulated.board.emulator.depth_state in (DepthState.SURFACING, DepthState.SURFACED)


def test_the_ground_stations_modes_reach_the_automaton(harness: Harness) -> None:
    gcs = Gcs(harness.gcs_port)
    custom = float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    gcs.command(mavlink.MAV_CMD_DO_SET_MODE, custom, float(MissionMode.RECOVERY))
    harness.run(0.1)
    assert harness.mode() is MissionMode.RECOVERY and harness.said("operator RECOVERY: LOITER -> RECOVERY")
    assert (mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_RESULT_ACCEPTED) in gcs.acks()
    gcs.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    harness.run(1.0)
    assert harness.mode() is MissionMode.ABORT and harness.said("operator ABORT: RECOVERY -> ABORT")
    # The loop tells the fleet before it goes up (a surfaced modem is off the link): its slot comes within a
    # TDMA cycle (14.1 s at 80 bps for three vehicles), and then the board is asked to surface.
    harness.run(15.0)
    assert harness.emulated.board.emulator.depth_state is not DepthState.SUBMERGED


def test_the_ground_station_releases_its_hold_with_mission_start(harness: Harness) -> None:
    gcs = Gcs(harness.gcs_port)
    custom = float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    gcs.command(mavlink.MAV_CMD_DO_SET_MODE, custom, float(MissionMode.LOITER))
    harness.run(0.1)
    assert harness.daemon.vehicle_status(harness.daemon.clock()).operator_hold
    gcs.command(mavlink.MAV_CMD_MISSION_START)
    harness.run(0.1)
    assert harness.mode() is MissionMode.A and harness.said("operator resume: LOITER -> A")
    assert gcs.acks() == [
        (mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_RESULT_ACCEPTED),
        (mavlink.MAV_CMD_MISSION_START, mavlink.MAV_RESULT_ACCEPTED),
    ]


def test_mission_start_during_the_mission_without_a_hold_is_temporarily_rejected(harness: Harness) -> None:
    gcs = Gcs(harness.gcs_port)
    gcs.command(mavlink.MAV_CMD_MISSION_START)  # the start's LOITER, assembling: not the operator's
    harness.run(0.1)
    assert harness.mode() is MissionMode.LOITER and not harness.said("operator resume")
    assert gcs.acks() == [(mavlink.MAV_CMD_MISSION_START, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)]


@pytest.mark.parametrize(
    "harness", ["[failsafe]\nacoustic_silent_loiter_s = 1.0\nacoustic_silent_surface_s = 600.0\n"], indirect=True
)
def test_a_lost_links_hold_is_not_released_by_mission_start(harness: Harness) -> None:
    # Alone on the link, vehicle 1 hears no neighbour: once assembled (A) the failsafe holds it (LOITER),
    # and while the silence lasts would hold it again at once; that hold is not the operator's to release.
    loop = harness.daemon.loop
    assert loop is not None
    for _ in range(60):
        harness.run(2.0)
        if MissionMode.A in [mode for _, mode, _ in loop.mode_changes] and loop.mode is MissionMode.LOITER:
            break
    assert [mode for _, mode, _ in loop.mode_changes][-2:] == [MissionMode.A, MissionMode.LOITER], loop.mode_changes
    assert harness.said("failsafe acoustic_silent")
    assert not harness.daemon.vehicle_status(harness.daemon.clock()).operator_hold
    gcs = Gcs(harness.gcs_port)
    gcs.command(mavlink.MAV_CMD_MISSION_START)
    harness.run(0.1)
    assert harness.mode() is MissionMode.LOITER
    assert gcs.acks() == [(mavlink.MAV_CMD_MISSION_START, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)]


def test_a_forced_disarm_during_the_mission_aborts(harness: Harness) -> None:
    gcs = Gcs(harness.gcs_port)
    gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)  # not forced: refused while the mission runs
    harness.run(0.1)
    assert harness.mode() is MissionMode.LOITER
    gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0)
    harness.run(0.1)
    assert harness.mode() is MissionMode.ABORT and not harness.daemon.armed
    acks = gcs.acks()
    assert (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_TEMPORARILY_REJECTED) in acks
    assert acks.count((mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_ACCEPTED)) == 1


def test_a_contact_the_board_reports_is_critical_at_the_ground_station_and_counted(harness: Harness) -> None:
    gcs = Gcs(harness.gcs_port)
    gcs.hello()
    harness.run(0.2)
    gcs.received("STATUSTEXT")  # what came before
    board_mavlink = next(w for w in harness.emulated.wires if type(w).__name__ == "MavlinkBoardSide")
    board_mavlink.publish([ContactFrame(harness.t[0], 2, 0.3)])  # the board's COLLISION, on its real wire
    harness.run(0.2)
    texts = [(int(m.severity), m.text) for m in gcs.received("STATUSTEXT")]
    assert (mavlink.MAV_SEVERITY_CRITICAL, "CONTACT with vehicle 2, 0.30 m in") in texts, texts
    assert harness.said("CONTACT with vehicle 2, 0.30 m in at ")
    assert harness.daemon.counters["contacts"] == 1
    status = harness.daemon.vehicle_status(harness.daemon.clock())
    assert dict(status.figures)["CONTACTS"] == 1.0 and status.system_status == mavlink.MAV_STATE_CRITICAL
    assert harness.mode() is MissionMode.LOITER, "a contact is told, not a fault the mission stops for"


@pytest.mark.parametrize("scenario", ["inside a rock"], indirect=True)
def test_a_contact_at_launch_before_the_autonomy_listens_is_told_from_the_boards_repeat(harness: Harness) -> None:
    # The board's first report (at its first step) went to nobody: it sends to the autonomy it last heard.
    harness.run(2.0)
    assert harness.said("CONTACT with an obstacle"), harness.lines
    assert harness.daemon.counters["contacts"] == 1, "the repeats while it lasts are the same contact"


def test_every_stage_of_the_tick_is_timed_and_a_late_tick_is_charged_to_one(harness: Harness) -> None:
    harness.run(2.0)
    daemon = harness.daemon
    figures = daemon.stage_figures()
    assert list(figures) == list(STAGES), "the loop's stages and the daemon's own, in the order a tick runs them"
    assert all(f["ticks"] >= 40 and f["max_ms"] >= f["p99_ms"] >= 0.0 for f in figures.values()), figures
    daemon.overran()
    assert daemon.stats.overruns == 1 and sum(f["overruns"] for f in daemon.stage_figures().values()) == 1
    assert dict(daemon.vehicle_status(daemon.clock()).figures)["CTRL_MAX"] == figures["controller"]["max_ms"]


def test_the_flight_log_ends_with_the_stage_timing(harness: Harness) -> None:
    from bridge.flightlog.reader import read_log

    harness.run(1.0)
    harness.daemon.shutdown("end of test")
    path = harness.daemon.log.writer.path
    (timing,) = [m.payload for m in read_log(path, ["/timing"])]
    assert set(timing["stages"]) == set(STAGES) and timing["overruns"] == 0
    assert any("stages p99/max ms: wires " in line for line in harness.lines)


def test_a_silent_board_is_a_fault(harness: Harness) -> None:
    harness.board_alive = False
    harness.run(1.5)
    assert harness.mode() is MissionMode.LOITER  # 2 s of silence are allowed
    harness.run(1.0)
    assert harness.mode() is MissionMode.ABORT and harness.said("failsafe board_silent: no board frame for 2.")


@pytest.mark.parametrize("harness", ["# silent board\n"], indirect=True)
def test_the_mission_waits_for_the_board(harness: Harness) -> None:
    assert harness.daemon.loop is None and harness.said("ready: IDLE: waiting for the board")
    assert not harness.said("board heard")
    harness.board_alive = True
    harness.run(0.2)
    assert harness.daemon.loop is not None and harness.said("board heard") and harness.said("mission started")


@pytest.mark.parametrize(
    "harness",
    ["[failsafe]\ngeofence_lat_lon_deg = [[41.1851, -8.707], [41.186, -8.707], [41.186, -8.705], [41.1851, -8.705]]\n"],
    indirect=True,
)
def test_leaving_the_geofence_is_a_fault(harness: Harness) -> None:
    # the fence starts 11 m north of the origin; vehicle 1 is launched 5 m south of it
    assert harness.mode() is MissionMode.ABORT, harness.lines
    assert any("failsafe geofence: outside the geofence at (-5, " in line for line in harness.lines), harness.lines


@pytest.mark.parametrize("harness", ["[failsafe]\nmission_max_s = 3.0\n"], indirect=True)
def test_a_mission_over_its_time_aborts(harness: Harness) -> None:
    harness.run(3.0)
    assert harness.mode() is MissionMode.ABORT and harness.said("failsafe mission_time: mission time 3 s: abort")


def test_the_status_the_ground_station_sees_is_the_estimate(harness: Harness) -> None:
    harness.run(1.0)
    status = harness.daemon.vehicle_status(harness.daemon.clock())
    tick = harness.daemon.last_tick
    assert tick is not None
    assert (status.x_m, status.y_m, status.mode, status.armed) == (
        tick.estimate.x_m,
        tick.estimate.y_m,
        MissionMode.LOITER,
        True,
    )
    assert status.system_status == mavlink.MAV_STATE_ACTIVE and dict(status.figures)["EKF_SIG"] > 0.0


def test_malformed_frames_on_every_wire_are_counted_and_dropped(harness: Harness) -> None:
    from bridge.acoustic.transport import ZenohLinkConfig, open_zenoh_session, rx_key

    daemon = harness.daemon
    zenoh_port = int(daemon.config.acoustic.zenoh.listen[0].rsplit(":", 1)[1])
    session = open_zenoh_session(ZenohLinkConfig(fleet="inprocess", connect=[f"tcp/127.0.0.1:{zenoh_port}"]))
    board_wire = daemon.board.sensors
    board_address = board_wire.transport.local_address  # type: ignore[attr-defined]
    noise = [b"", b"\xfd", b"\xfe\x09garbage", bytes(range(256)), b"\xfd" + bytes(40)]
    try:
        harness.run(0.5)  # the session has connected
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp:
            for _ in range(5):
                for data in noise:
                    udp.sendto(data, ("127.0.0.1", harness.gcs_port))
                    udp.sendto(data, ("127.0.0.1", board_address.port))
                    session.put(rx_key("inprocess", 1), data or b"\x00")
                harness.run(0.2)
    finally:
        session.close()  # type: ignore[no-untyped-call]
    assert harness.mode() is MissionMode.LOITER  # flying on
    assert daemon.loop is not None
    drops = {
        "board": sum(n for k, n in daemon.board.counters.items() if k.startswith("drop.")),
        "gcs": sum(n for k, n in daemon.gcs.counters.items() if k.startswith("drop.")),
        "acoustic": sum(
            n for k, n in daemon.loop.modem.counters.items() if k.startswith("drop.") and k != "drop.stale"
        ),
    }
    assert all(n > 0 for n in drops.values()), drops
