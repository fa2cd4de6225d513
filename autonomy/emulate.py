"""``rasauv emulate --config FILE``: one emulated vehicle, in real time, as its own process.

The emulator (:mod:`vehicle_model.emulator`) behind the board's wires
(:class:`vehicle_model.board.EmulatedBoard`), on the real clock: it answers on
the same MAVLink (UDP) and CAN endpoints a real board would, so a daemon, a
test or a person with a MAVLink tool can drive it.  Its sea (obstacles,
current, geodetic origin) and start pose come from a scenario file.

The config file (paths in it are relative to the file)::

    vehicle_id = 1
    scenario = "../scenarios/paper-fig6.toml"
    # vehicle_file = "../vehicles/remus100.toml"   # default: the project's REMUS 100
    # seed = 101                                    # default: scenario seed * 100 + vehicle id
    command_timeout_s = 1.0                         # the board's fail-safe
    time_factor = 1.0                               # > 1 runs faster than real time

    [board.mavlink]
    bind = "127.0.0.1:14601"                        # the board listens; the autonomy connects

    # [board.can]
    # interface = "socketcan"
    # channel = "can0"

    # [gcs]                                         # optional: a ground station can connect
    # bind = "127.0.0.1:14550"
    # state_dir = "state"                           # where the parameter file lives

    # contacts_file = "contacts.jsonl"              # every contact, one JSON line each (the ground truth)
    # truth_log = "truth.mcap"                      # where the vehicle really was, 10 Hz (fleet report)

    # [truth]                                       # optional: the true state for `rasauv channel`
    # fleet = "loopback"
    # connect = ["tcp/127.0.0.1:7447"]              # the channel process listens there
    # rate_hz = 5.0

With ``[gcs]`` the process also serves the vehicle's ground-station link
(:class:`bridge.mavlink.gcs.GroundStationLink`) from the emulator's *true*
state: a bench tool, so that an operator can check a ground station's setup
(heartbeat, mission upload, arming, parameters, signing) against a vehicle
before any autonomy runs.  Arming and modes are only recorded; nothing steers,
and an abort asks the board to surface.  The daemon serves the same link from
its estimate.

With ``[truth]`` (:class:`vehicle_model.truth_feed.TruthFeedConfig`) the
process also publishes its vehicle's true state on the simulation-only Zenoh
key ``rasauv/<fleet>/truth/<id>`` at ``rate_hz``, stamped with UTC: what the
real-time acoustic channel (``rasauv channel``) needs to decide who hears
whom, and when.  It is the emulator's, as the water is: no daemon reads it.
It needs ``time_factor = 1`` (the channel runs on the real clock).  On the
same session it reads the other emulators' true states: its range finder sees
their hulls (:mod:`vehicle_model.hulls`), as the lockstep simulator's does.

Contacts (:mod:`vehicle_model.contacts`: the hull on an obstacle, or another
hull nearer than 1 m) are the emulation layer's ground truth, and never
silent: the board reports each on its wire (the daemon tells the ground
station), the process announces it on stderr (``CONTACT ...``, the journal)
and appends it to ``contacts_file`` (one JSON object per line: ``utc``,
``t_s``, ``vehicle``, ``with_vehicle`` (null: an obstacle), ``penetration_m``),
which ``rasauv fleet status`` reads.
"""

from __future__ import annotations

import json
import math
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from types import FrameType
from typing import Annotated, Self

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from autonomy.daemon.systemd import SystemdNotifier
from autonomy.parameters import VEHICLE_PARAMETERS
from autonomy.scenario import load_scenario
from bridge.acoustic.transport import open_zenoh_session
from bridge.board import BoardSideWire, CanBusConfig, MavlinkWireConfig
from bridge.errors import ConfigError, RasauvError
from bridge.mavlink.board import MavlinkBoardSide, udp_transport
from bridge.mavlink.dialect import mavlink
from bridge.mavlink.gcs import (
    AbortRequested,
    ArmChanged,
    GcsEvent,
    GcsLinkConfig,
    GroundStationLink,
    MissionStartRequested,
    ModeRequested,
    VehicleStatus,
)
from bridge.mavlink.params import ParameterStore
from bridge.records import ContactFrame, MissionMode
from bridge.shipped import shipped_file
from bridge.tomlconfig import FileSection, load_toml
from bridge.transport import UdpTransport
from vehicle_model import EmulatedVehicle, EmulatorConfig, RangeFinderConfig, load_vehicle_params
from vehicle_model.board import EmulatedBoard, actuator_limits
from vehicle_model.hulls import HullsNow
from vehicle_model.params import DEFAULT_VEHICLE_FILE
from vehicle_model.truth_feed import TruthFeedConfig, TruthPublisher, TruthSample, TruthSubscriber, TruthTable
from vehicle_model.truth_log import TruthLog

__all__ = ["EXAMPLE_EMULATE_CONFIG", "EmulateConfig", "EmulatedProcess", "load_emulate_config", "run_realtime"]

EXAMPLE_EMULATE_CONFIG = shipped_file("config", "emulate", "vehicle-1.toml")
"""The shipped example (``config/emulate/vehicle-1.toml``): vehicle 1 of the paper's scenario, MAVLink on loopback."""


class BoardSideConfig(FileSection):
    mavlink: MavlinkWireConfig | None = None
    can: CanBusConfig | None = None

    @model_validator(mode="after")
    def _some_wire(self) -> BoardSideConfig:
        if self.mavlink is None and self.can is None:
            raise ValueError("give at least one of [board.mavlink] and [board.can]")
        return self


class EmulatorGcsConfig(GcsLinkConfig):
    state_dir: str = "state"
    """The parameter file (``parameters.json``) lives here; relative to the config file."""


class EmulateConfig(FileSection):
    vehicle_id: Annotated[int, Field(ge=1, le=255)]
    scenario: str
    vehicle_file: str | None = None
    seed: int | None = None
    command_timeout_s: Annotated[float, Field(gt=0.0, le=60.0)] = 1.0
    time_factor: Annotated[float, Field(gt=0.0, le=1000.0)] = 1.0
    board: BoardSideConfig
    gcs: EmulatorGcsConfig | None = None
    truth: TruthFeedConfig | None = None
    contacts_file: str = "contacts.jsonl"
    """Every contact, one JSON line each; relative to the config file."""
    truth_log: str | None = None
    """Where to write the truth log (vehicle_model/truth_log.py; relative to the config file); None: none."""

    @model_validator(mode="after")
    def _truth_in_real_time(self) -> EmulateConfig:
        if self.truth is not None and self.time_factor != 1.0:
            raise ValueError(
                f"[truth] needs time_factor = 1 (got {self.time_factor:g}): the acoustic channel it feeds runs on "
                "the real clock; remove [truth] to run faster than real time"
            )
        return self


def load_emulate_config(path: Path | str) -> tuple[EmulateConfig, Path]:
    """The validated config and the directory its relative paths start from."""
    path = Path(path)
    return load_toml(path, EmulateConfig, "emulator config"), path.resolve().parent


class TruthReporter:
    """The ground-station link served from the emulator's true state (see the module docstring)."""

    def __init__(self, link: GroundStationLink, emulator: EmulatedVehicle) -> None:
        self.link = link
        self.emulator = emulator
        self.armed = False
        self.mode = MissionMode.IDLE

    def step(self, t_s: float) -> None:
        state = self.emulator.state
        vn, ve = _ground_velocity_ne(self.emulator, t_s)
        status = VehicleStatus(
            t_s=t_s,
            mode=self.mode,
            armed=self.armed,
            system_status=mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY,
            x_m=state.x_m,
            y_m=state.y_m,
            psi_rad=state.psi_rad,
            vn_mps=vn,
            ve_mps=ve,
            yaw_rate_radps=state.r_radps,
        )
        for event in self.link.update(status):
            self._take(event)

    def _take(self, event: GcsEvent) -> None:
        if isinstance(event, ArmChanged):
            self.armed = event.armed
        elif isinstance(event, ModeRequested):
            self.mode = event.mode
        elif isinstance(event, MissionStartRequested):
            self.mode = MissionMode.LOITER
        elif isinstance(event, AbortRequested):
            self.mode = MissionMode.ABORT
            self.emulator.request_surface()
        else:
            return
        self.link.say(mavlink.MAV_SEVERITY_INFO, f"{type(event).__name__}: mode {self.mode.name}, armed {self.armed}")


def _ground_velocity_ne(emulator: EmulatedVehicle, t_s: float) -> tuple[float, float]:
    """Velocity over ground, north and east: the body velocity rotated, plus the current."""
    s = emulator.state
    c, si = math.cos(s.psi_rad), math.sin(s.psi_rad)
    cn, ce = emulator.current.velocity_ne(s.x_m, s.y_m, t_s)
    return c * s.u_mps - si * s.v_mps + float(cn), si * s.u_mps + c * s.v_mps + float(ce)


@dataclass
class EmulatedProcess:
    """The emulated vehicle and its board-side wires (and, with ``[gcs]``, its ground-station link)."""

    board: EmulatedBoard
    wires: tuple[BoardSideWire, ...]
    time_factor: float
    reporter: TruthReporter | None = None
    truth: TruthPublisher | None = None
    hulls: TruthSubscriber | None = None
    """The other emulators' true states, for the range finder (on ``truth``'s session)."""
    truth_log: TruthLog | None = None
    wall_s: Callable[[], float] = time.time
    """UTC, for the truth log (the fleet's processes share no other clock)."""
    _logged_contacts: int = 0

    def step(self, t_s: float) -> None:
        self.board.step(t_s)
        if self.reporter is not None:
            self.reporter.step(t_s)
        if self.truth is not None:
            self.truth.step(t_s)
        if self.truth_log is not None:
            emulator, utc = self.board.emulator, self.wall_s()
            s = emulator.state
            pose = (s.x_m, s.y_m, s.psi_rad)
            self.truth_log.state(utc, t_s, pose, emulator.nominal_depth_m, emulator.depth_state)
            for frame in emulator.contacts[self._logged_contacts :]:
                self.truth_log.contact(utc, frame)
            self._logged_contacts = len(emulator.contacts)

    def close(self) -> None:
        if self.truth_log is not None:
            self.truth_log.close()
        self.board.close()
        if self.reporter is not None:
            self.reporter.link.close()
        if self.hulls is not None:
            self.hulls.close()
        if self.truth is not None:
            self.truth.close()

    @classmethod
    def from_config(cls, config: EmulateConfig, base: Path, clock: Callable[[], float]) -> Self:
        scenario = load_scenario(base / config.scenario)
        vehicle_file = base / config.vehicle_file if config.vehicle_file is not None else DEFAULT_VEHICLE_FILE
        params = load_vehicle_params(vehicle_file)
        start = scenario.vehicle(config.vehicle_id).initial_state()
        seed = config.seed if config.seed is not None else scenario.seed * 100 + config.vehicle_id
        others = [v.id for v in scenario.vehicles if v.id != config.vehicle_id]
        # The other hulls the range finder sees, from the same simulation-only feed the channel reads.
        hulls = None if config.truth is None or not others else TruthTable(others)
        emulator = EmulatedVehicle(
            params,
            EmulatorConfig(
                origin_lat_deg=scenario.origin.lat_deg,
                origin_lon_deg=scenario.origin.lon_deg,
                range_finder=RangeFinderConfig(
                    range_m=scenario.range_finder.range_m,
                    sweep_max_rad=math.radians(scenario.range_finder.sweep_deg),
                ),
            ),
            scenario.world(),
            scenario.current_field(),
            start,
            seed,
            hulls=None if hulls is None else _hulls_now(hulls, lambda: emulator.acoustic_available),
        )
        scale = actuator_limits(params.coefficients)
        wires: list[BoardSideWire] = []
        if config.board.mavlink is not None:
            wires.append(MavlinkBoardSide(udp_transport(config.board.mavlink), config.vehicle_id, scale, clock))
        if config.board.can is not None:
            from bridge.can.link import CanBoardSide  # python-can opens the bus; only when configured

            wires.append(CanBoardSide(config.board.can, clock))
        board = EmulatedBoard(emulator, wires, config.command_timeout_s)
        reporter = None
        if config.gcs is not None:
            state_dir = base / config.gcs.state_dir
            state_dir.mkdir(parents=True, exist_ok=True)
            link = GroundStationLink.from_config(
                config.gcs,
                vehicle_id=config.vehicle_id,
                origin_lat_deg=scenario.origin.lat_deg,
                origin_lon_deg=scenario.origin.lon_deg,
                params=ParameterStore(VEHICLE_PARAMETERS, state_dir / "parameters.json"),
                clock=clock,
                wall_clock_s=time.time,
                base_dir=base,
            )
            reporter = TruthReporter(link, emulator)
        truth = seen = None
        if config.truth is not None:
            truth = _truth_publisher(config.truth, base, config.vehicle_id, emulator)
            if hulls is not None:
                seen = TruthSubscriber(truth.session, config.truth.fleet, hulls)
        truth_log = None if config.truth_log is None else _open_truth_log(base / config.truth_log, config.vehicle_id)
        return cls(board, tuple(wires), config.time_factor, reporter, truth, seen, truth_log)

    def endpoints(self) -> list[str]:
        """Where each wire listens, for the people and the tests that connect to it."""
        out = []
        for wire in self.wires:
            if isinstance(wire, MavlinkBoardSide) and isinstance(wire.transport, UdpTransport):
                out.append(f"board MAVLink on udp {wire.transport.local_address}")
            else:
                out.append(f"board {type(wire).__name__}")
        if self.reporter is not None and isinstance(self.reporter.link.transport, UdpTransport):
            signed = "signed" if self.reporter.link.signed else "unsigned"
            out.append(f"ground station MAVLink on udp {self.reporter.link.transport.local_address} ({signed})")
        if self.truth is not None:
            out.append(f"true state on Zenoh {self.truth.key} at {1.0 / self.truth.period_s:g} Hz (for the channel)")
        return out


def _open_truth_log(path: Path, vehicle_id: int) -> TruthLog:
    try:
        return TruthLog(path, vehicle_id)
    except RasauvError as exc:  # a directory that is not there, a disk that is full: said at start, not later
        raise ConfigError(f"truth_log: {exc}") from None


def _truth_publisher(config: TruthFeedConfig, base: Path, vehicle_id: int, emulator: EmulatedVehicle) -> TruthPublisher:
    """The ``[truth]`` feed: a Zenoh session of its own, the state stamped with UTC at each publication."""
    if config.config_file is not None and not Path(config.config_file).is_absolute():
        config = config.model_copy(update={"config_file": str(base / config.config_file)})
    try:
        session = open_zenoh_session(config)
    except ConfigError as exc:
        raise ConfigError(f"[truth] {exc}") from None

    def state(t_s: float) -> TruthSample:
        s = emulator.state
        vn, ve = _ground_velocity_ne(emulator, t_s)
        return TruthSample(vehicle_id, time.time(), s.x_m, s.y_m, 0.0, vn, ve, surfaced=not emulator.acoustic_available)

    return TruthPublisher(session, config.fleet, vehicle_id, config.rate_hz, state, owns_session=True)


def _hulls_now(table: TruthTable, submerged: Callable[[], bool]) -> HullsNow:
    """The other vehicles' hulls now, from their latest true states (:data:`vehicle_model.hulls.HullsNow`).

    A sample carries the velocity over ground, not the heading: the hull is
    taken to point along it (the crab angle in a 0.3 m/s cross current is
    ~10 deg, which turns a 1.6 m hull by a few centimetres at its ends).
    Vehicles at the surface, stale or never heard are not seen, nor any
    when this one is at the surface: the sonar looks along the water column.
    """

    def hulls() -> NDArray[np.float64]:
        if not submerged():
            return np.empty((0, 4))
        now = time.time()
        seen = []
        for vid in sorted(table.vehicle_ids):
            truth = table.truth_at(vid, now)
            sample = table.latest(vid)
            if truth.known and not truth.surfaced and sample is not None:
                n, e, _ = truth.position_ned_m
                seen.append((n, e, math.atan2(sample.ve_mps, sample.vn_mps), vid))
        return np.array(seen, dtype=np.float64).reshape(-1, 4)

    return hulls


def run_realtime(
    step: Callable[[float], object],
    period_s: float,
    clock: Callable[[], float],
    sleep: Callable[[float], None],
    running: Callable[[], bool],
    time_factor: float = 1.0,
) -> int:
    """Call ``step(t_s)`` every ``period_s`` of emulated time until ``running()`` is False; the ticks run.

    Emulated time is the clock's time since start times ``time_factor``.  A
    late tick is not made up twice: the next one is scheduled from now, and
    the step receives the true elapsed time, so the physics never falls behind.
    """
    start = clock()
    ticks = 0
    next_s = 0.0
    while running():
        now = (clock() - start) * time_factor
        if now >= next_s:
            step(now)
            ticks += 1
            next_s = max(next_s + period_s, now)
            continue
        sleep((next_s - now) / time_factor)
    return ticks


def contact_record(vehicle_id: int, frame: ContactFrame, utc_s: float) -> dict[str, object]:
    """One line of ``contacts_file``."""
    return {
        "utc": datetime.fromtimestamp(utc_s, UTC).isoformat(timespec="milliseconds"),
        "t_s": round(frame.t_s, 3),
        "vehicle": vehicle_id,
        "with_vehicle": frame.other_vehicle_id,
        "penetration_m": round(frame.penetration_m, 3),
    }


def _announcing(
    process: EmulatedProcess, announce: Callable[[str], None], vehicle_id: int, contacts_file: Path | None = None
) -> Callable[[float], None]:
    """``process.step`` that also tells ``announce`` what an operator watches the board for: depth-state
    changes (a surface or dive request taken), the board's command timeout holding the safe state, and
    every contact (also a line of ``contacts_file``: a file that cannot be written is said once, and the
    run goes on)."""
    board = process.board
    emulator = board.emulator
    last = [emulator.depth_state, board.timed_out]
    told = [len(emulator.contacts), False]

    def step(t_s: float) -> None:
        process.step(t_s)
        depth, timed_out = emulator.depth_state, board.timed_out
        if depth is not last[0]:
            announce(f"depth {depth.name} at {t_s:.1f} s")
        if timed_out != last[1]:
            announce(f"command timeout at {t_s:.1f} s: thrust 0, rudder neutral" if timed_out else "commanded again")
        last[:] = [depth, timed_out]
        for frame in emulator.contacts[told[0] :]:
            announce(f"{frame.describe()} at {frame.t_s:.1f} s")
            if contacts_file is None:
                continue
            try:
                with contacts_file.open("a", encoding="utf-8") as f:
                    f.write(json.dumps(contact_record(vehicle_id, frame, process.wall_s())) + "\n")
            except OSError as exc:
                if not told[1]:
                    announce(f"cannot record contacts in {contacts_file}: {exc}")
                told[1] = True
        told[0] = len(emulator.contacts)

    return step


def serve(
    config_path: Path | str, duration_s: float | None = None, announce: Callable[[str], None] = lambda line: None
) -> int:
    """Run one emulated vehicle until SIGTERM/SIGINT (or ``duration_s`` of wall time); the ticks run.

    ``announce`` gets one line per endpoint once they are open (with the port
    the system chose, for a bind to port 0); then ``READY=1`` goes to
    ``$NOTIFY_SOCKET`` if set (systemd, or ``rasauv fleet up``).
    """
    config, base = load_emulate_config(config_path)
    clock = time.monotonic
    started = clock()
    try:
        process = EmulatedProcess.from_config(config, base, lambda: (clock() - started) * config.time_factor)
    except ConfigError as exc:  # a port taken, a Zenoh endpoint refused: name the file whose section it is
        raise ConfigError(f"{Path(config_path)}: {exc}") from None
    for line in process.endpoints():
        announce(f"vehicle {config.vehicle_id}: {line}")
    stop = False

    def _stop(signum: int, frame: FrameType | None) -> None:
        nonlocal stop
        stop = True

    previous = {s: signal.signal(s, _stop) for s in (signal.SIGTERM, signal.SIGINT)}
    notifier = SystemdNotifier.from_environ(log=lambda line: announce(f"vehicle {config.vehicle_id}: {line}"))
    notifier.ready(f"vehicle {config.vehicle_id}: " + "; ".join(process.endpoints()))
    try:
        return run_realtime(
            _announcing(
                process,
                lambda line: announce(f"vehicle {config.vehicle_id}: {line}"),
                config.vehicle_id,
                base / config.contacts_file,
            ),
            process.board.emulator.config.dt_s,
            clock,
            time.sleep,
            lambda: not stop and (duration_s is None or clock() - started < duration_s),
            config.time_factor,
        )
    finally:
        notifier.stopping()
        for s, handler in previous.items():
            signal.signal(s, handler)
        process.close()
        notifier.close()
