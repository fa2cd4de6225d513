"""``rasauv daemon --config FILE``: one vehicle's autonomy on the real clock, as systemd runs it.

The vehicle loop (:class:`~autonomy.vehicle.VehicleLoop`, the one the lockstep
simulator runs) with real transports: the board on MAVLink over UDP and/or
CAN (:func:`bridge.board.open_board_link`), the acoustic modem on Zenoh
(:class:`~bridge.acoustic.ZenohAcousticTransport` under an
:class:`~bridge.acoustic.modem.AcousticModem` on the fleet's TDMA schedule),
the ground station on MAVLink (:class:`~bridge.mavlink.gcs.GroundStationLink`,
served from the EKF's estimate), an MCAP log per run.  One tick per
estimator period (``[rates] estimator_hz``): the loop's tick (the controller
re-plans on its own period inside it), the ground station, the board's
heartbeat, systemd; then sleep to the next deadline on the monotonic clock
(a tick that ends past it is an overrun, counted; the next deadline is not
made up twice).

Time.  Mission time is UTC (``time.time()``: GPS-disciplined on a vehicle)
less the mission epoch (``[mission] epoch_utc``), the same on every vehicle;
it is the loop's clock and the flight log's time, and never goes back within
a run (a clock stepped back holds it).  A fleet must configure the epoch (the
times its vehicles exchange are mission times); a lone vehicle without one
takes the instant its mission starts (and a restart takes it from the
snapshot).  The TDMA slots are counted from the Unix epoch, not the mission's,
so the slots do not depend on the epoch at all.

Start.  The daemon is READY once its tables are loaded and its links open;
it then holds the safe state (zero thrust, fins neutral, sent every tick so
the board knows where to answer) and runs its estimator on the board's frames
for the ground station, until the mission starts: at the epoch with
``autostart`` (at once without an epoch), or at the ground station's
MISSION_START once armed (not before the epoch, if one is set), and only with
the board heard.  Before the start the ground station may upload another path
(kept over restarts, :mod:`autonomy.daemon.mission`).

During the mission: the ground station's DO_SET_MODE LOITER, RECOVERY, ABORT
and IDLE, NAV_RETURN_TO_LAUNCH and a forced disarm are the automaton's
operator events.  The failsafes (``[failsafe]``, :mod:`autonomy.vehicle.failsafe`)
act inside the vehicle loop, as in the simulator: board silent, actuator
status stale, rudder stuck, estimator failed, geofence, mission time and no
feasible control abort (surface, zero thrust, fins neutral); the daemon
reports each trip on stderr and to the ground station.

Restarts.  After every tick the mission snapshot is saved (written only on a
change, :mod:`autonomy.daemon.state`) and once a second the estimate; a daemon
that finds a snapshot of this mission resumes from it
(:mod:`autonomy.daemon.resume`) instead of starting afresh, asks the board to
dive again (or to surface, as the mode needs) and is back on the acoustic link
with its next NAV frame.  A damaged snapshot, or one of another mission, is
reported and the daemon starts fresh.  The flight log closes a chunk every
:data:`LOG_CHUNK_S` of log time, so a SIGKILL loses at most that much of it.

Stop (SIGTERM, SIGINT): STOPPING=1, the safe state and a surface request to
the board, the snapshot, the log closed, exit 0.  A config or table error at
start is a :class:`~bridge.errors.RasauvError` (exit 2: the unit does not
restart it); an unexpected exception in a tick stops the vehicle the same way
and exits 1 (the unit restarts it, and it resumes).  Lines for people go to
stderr (the journal); the systemd STATUS line says mode, position and health.
Every acoustic frame sent and heard is in the flight log (``/acoustic/tx``,
``/acoustic/rx``, :mod:`autonomy.daemon.acoustic_log`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import signal
import sys
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from types import FrameType
from typing import Any

from autonomy.control.config import DEFAULT_SETTINGS, ControllerSettings
from autonomy.daemon.acoustic_log import LoggedAcousticTransport
from autonomy.daemon.config import DaemonConfig, load_daemon_config
from autonomy.daemon.mission import DaemonMission, clear_upload, load_mission, load_upload, save_upload
from autonomy.daemon.resume import (
    load_estimate,
    resume_loop,
    save_estimate,
    snapshot_epoch_utc_s,
    take_snapshot,
)
from autonomy.daemon.state import MissionSnapshot, load_snapshot, save_snapshot
from autonomy.daemon.systemd import SystemdNotifier
from autonomy.estimation.ekf import EkfConfig, Health, NavigationEkf
from autonomy.flightlog.topics import LogLevel, VehicleLog
from autonomy.lookup.spec import DEFAULT_SPEC_FILE, TableSpec, file_sha256, load_spec
from autonomy.lookup.tables import LookupTables
from autonomy.mission import MissionEvent
from autonomy.parameters import VEHICLE_PARAMETERS, mpc_config
from autonomy.records import Estimate
from autonomy.vehicle import VehicleLoop, VehicleTick
from autonomy.vehicle.board_contacts import ContactReports
from autonomy.vehicle.timing import StageTimes, charge_overrun, merged_figures, stages_line
from bridge.acoustic.codec import FrameCodec
from bridge.acoustic.mac import TdmaSchedule
from bridge.acoustic.modem import AcousticModem
from bridge.acoustic.transport import ZenohAcousticTransport, open_zenoh_session
from bridge.board import BoardLink, open_board_link
from bridge.errors import ConfigError, InputError, RasauvError
from bridge.mavlink.dialect import mavlink
from bridge.mavlink.gcs import (
    AbortRequested,
    ArmChanged,
    GcsEvent,
    GroundStationLink,
    MissionCleared,
    MissionReplaced,
    MissionStartRequested,
    ModeRequested,
    ParameterChanged,
    ResumeRequested,
    VehicleStatus,
)
from bridge.mavlink.mission import waypoint_mission
from bridge.mavlink.params import ParameterStore
from bridge.records import ActuatorCommand, AutonomyHeartbeat, ContactFrame, DepthRequest, MissionMode
from bridge.transport import UdpTransport
from vehicle_model import VehicleParams, load_vehicle_params
from vehicle_model.board import actuator_limits
from vehicle_model.params import DEFAULT_VEHICLE_FILE

__all__ = [
    "LOG_CHUNK_S",
    "MissionClock",
    "TickStats",
    "VehicleDaemon",
    "log_file_path",
    "open_tables",
    "run_daemon",
    "table_directory",
    "vehicle_file",
]

LOG_CHUNK_S = 0.5
"""The flight log closes a chunk every 0.5 s of log time: a SIGKILL loses at most about that (under 1 s)."""
SUMMARY_EVERY_S = 60.0
"""A line for the journal this often (mode changes and events are logged as they happen)."""
BOARD_HEARTBEAT_S = 1.0
ESTIMATE_EVERY_S = 1.0
TABLE_BUILD_S = 1800.0
"""How long building absent tables may take before systemd gives up on the start (EXTEND_TIMEOUT_USEC)."""
_RUNNING = frozenset({MissionMode.LOITER, MissionMode.A, MissionMode.B, MissionMode.C, MissionMode.D})
_SUBMERGED = frozenset({MissionMode.LOITER, MissionMode.A, MissionMode.B, MissionMode.C})
_OPERATOR_EVENTS: Mapping[MissionMode, MissionEvent] = {
    MissionMode.LOITER: MissionEvent.OPERATOR_LOITER,
    MissionMode.RECOVERY: MissionEvent.OPERATOR_RECOVERY,
    MissionMode.ABORT: MissionEvent.OPERATOR_ABORT,
    MissionMode.IDLE: MissionEvent.OPERATOR_RESET,
}

Say = Callable[[str], None]


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


# ------------------------------------------------------------------ small parts


class MissionClock:
    """The loop's clock: mission time (UTC less the epoch), or seconds since the daemon started before one is set.

    Never goes back within one base: a wall clock stepped back (NTP, a GPS
    fix after a drift) holds the time until it catches up.
    """

    def __init__(self, wall_s: Callable[[], float], monotonic_s: Callable[[], float], epoch_utc_s: float | None):
        self._wall = wall_s
        self._mono = monotonic_s
        self._mono0 = monotonic_s()
        self.epoch_utc_s = epoch_utc_s
        self._last = -math.inf

    def set_epoch(self, epoch_utc_s: float) -> None:
        """From now on, mission time since ``epoch_utc_s``."""
        self.epoch_utc_s = epoch_utc_s
        self._last = -math.inf

    def __call__(self) -> float:
        t = self._mono() - self._mono0 if self.epoch_utc_s is None else self._wall() - self.epoch_utc_s
        self._last = max(self._last, t)
        return self._last


@dataclass
class TickStats:
    """How the ticks went: how many, how many ended past their next deadline, their compute time (s)."""

    ticks: int = 0
    overruns: int = 0
    total_s: float = 0.0
    max_s: float = 0.0

    def add(self, seconds: float) -> None:
        self.ticks += 1
        self.total_s += seconds
        self.max_s = max(self.max_s, seconds)

    def line(self) -> str:
        mean_ms = 1e3 * self.total_s / self.ticks if self.ticks else 0.0
        return f"{self.ticks} ticks, {self.overruns} overruns, tick mean {mean_ms:.2f} ms max {1e3 * self.max_s:.1f} ms"


def log_file_path(directory: Path, vehicle_id: int, started: datetime) -> Path:
    """``vehicle-<id>-<UTC start>.mcap`` in ``directory``, with ``-2``, ``-3`` ... if taken: never overwrites."""
    stem = f"vehicle-{vehicle_id}-{started.astimezone(UTC):%Y%m%dT%H%M%SZ}"
    path = directory / f"{stem}.mcap"
    n = 2
    while path.exists():
        path = directory / f"{stem}-{n}.mcap"
        n += 1
    return path


def vehicle_file(config: DaemonConfig) -> Path:
    return config.vehicle_path if config.vehicle_path is not None else DEFAULT_VEHICLE_FILE


def table_directory(config: DaemonConfig, spec: TableSpec, environ: Mapping[str, str]) -> Path:
    """``table_dir``, else ``$RASAUV_TABLES/<spec name>`` (the unit sets it), else the package's tables."""
    if config.table_path is not None:
        return config.table_path
    root = environ.get("RASAUV_TABLES")
    if root:
        return Path(root) / spec.name
    return spec.path.parent / spec.name


def open_tables(config: DaemonConfig, environ: Mapping[str, str], notifier: SystemdNotifier, say: Say) -> LookupTables:
    """The tables for this vehicle, built first when absent (the deploy's ``--no-tables``); RasauvError otherwise.

    A stale or damaged table is refused with the rebuild command (exit 2): a
    vehicle must not fly tables other than the ones its operator built.
    """
    spec = load_spec(DEFAULT_SPEC_FILE)
    vehicle = vehicle_file(config)
    if file_sha256(vehicle) != file_sha256(spec.vehicle_path):
        raise ConfigError(
            f"{config.path}: [vehicle_file] {vehicle} is not the vehicle the tables are built for "
            f"({spec.vehicle_path}, named by {spec.path}): the controller would plan with another model"
        )
    directory = table_directory(config, spec, environ)
    if not (directory / "manifest.json").is_file():
        from autonomy.lookup.build import build_tables

        say(f"no tables in {directory}: building them from {spec.path} (this takes about a minute)")
        notifier.extend_timeout(TABLE_BUILD_S)
        build_tables(spec, directory, jobs=2, progress=False)
    return LookupTables.open(directory, spec)


def _controller_settings(config: DaemonConfig, params: ParameterStore) -> ControllerSettings:
    """The defaults, the ground station's MPC_ parameters applied, ``[rates] controller_period_s`` over them."""
    ras = mpc_config(params.values())
    if config.rates.controller_period_s is not None:
        ras = ras.model_copy(update={"replan_period_s": config.rates.controller_period_s})
    return DEFAULT_SETTINGS.model_copy(update={"ras_mpc": ras})


def _board_rx(board: BoardLink) -> int:
    return sum(n for key, n in board.counters.items() if key.startswith("rx."))


@contextlib.contextmanager
def _naming(config: DaemonConfig, section: str) -> Iterator[None]:
    """A link that cannot open names the config file and its section (a port taken, a bus missing)."""
    try:
        yield
    except ConfigError as exc:
        raise ConfigError(f"{config.path}: [{section}] {exc}") from None


def _ne(north_m: float, east_m: float) -> str:
    """``N 12 m E -3 m`` (whole metres, no ``-0``)."""
    return f"N {round(north_m)} m E {round(east_m)} m"


def _ground_velocity_ne(est: Estimate) -> tuple[float, float]:
    c, s = math.cos(est.psi_rad), math.sin(est.psi_rad)
    return (
        c * est.u_mps - s * est.v_mps + est.current_ne_mps[0],
        s * est.u_mps + c * est.v_mps + est.current_ne_mps[1],
    )


# ------------------------------------------------------------------ the daemon


class VehicleDaemon:
    """One vehicle's daemon: :meth:`open`, then :meth:`tick` every period (:meth:`run`), then :meth:`shutdown`."""

    def __init__(
        self,
        config: DaemonConfig,
        *,
        say: Say = _stderr,
        environ: Mapping[str, str] | None = None,
        wall_s: Callable[[], float] = time.time,
        monotonic_s: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config
        self.id = config.vehicle_id
        self._say_sink = say
        self._environ = os.environ if environ is None else environ
        self._wall = wall_s
        self._mono = monotonic_s
        self.notifier = SystemdNotifier.from_environ(self._environ, log=self.say)
        self.stats = TickStats()
        self.counters: Counter[str] = Counter()
        self.clock = MissionClock(wall_s, monotonic_s, None)
        self.armed = False
        self.loop: VehicleLoop | None = None
        self.last_tick: VehicleTick | None = None
        self._start_wanted = config.mission.autostart
        self._mission_start_s = 0.0
        self._mode_changes_seen = 0
        self._last_board_rx = 0
        self._board_heard_mono: float | None = None
        self._opened_mono = monotonic_s()
        self._next_heartbeat = 0.0
        self._next_status = 0.0
        self._next_summary = 0.0
        self._next_estimate = 0.0
        self._failsafes_seen = 0
        self._contacts_seen = 0
        self.contact_reports = ContactReports()
        """The board's contacts: taken here before the mission's loop exists, by the loop (given it) after."""
        self.stage_times = StageTimes()
        """The daemon's own stages (gcs, persist); the loop times its own."""
        self._persist_failing = False
        self._saved_key: tuple[object, ...] | None = None
        self._stopped = False
        self._opened: list[Callable[[], None]] = []
        self._parts: set[str] = set()
        """What :meth:`open` got to ("links", "log"): a stop after a failed start undoes only that."""

    # -------------------------------------------------------------- start-up

    def say(self, line: str) -> None:
        self._say_sink(f"rasauv daemon[{self.id}]: {line}")

    def open(self) -> None:
        """Load everything and open every link; READY=1 when done.  RasauvError (exit 2) for what the operator fixes."""
        config = self.config
        for key, directory in (("log", config.log_dir), ("state", config.state_dir)):
            try:
                directory.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise ConfigError(
                    f"{config.path}: [{key}] directory {directory}: cannot create it: {exc.strerror}"
                ) from None
        self.params: VehicleParams = load_vehicle_params(vehicle_file(config))
        self.tables = open_tables(config, self._environ, self.notifier, self.say)
        self.file_mission = load_mission(config)
        self.mission = self._with_kept_upload(self.file_mission)
        snapshot = self._usable_snapshot()
        epoch = config.mission.epoch_utc.timestamp() if config.mission.epoch_utc is not None else None
        if epoch is None and snapshot is not None:
            epoch = snapshot_epoch_utc_s(snapshot)
        if epoch is not None:
            self.clock.set_epoch(epoch)
        self.parameters = ParameterStore(VEHICLE_PARAMETERS, config.state_dir / "parameters.json")
        self._open_links()
        self._open_log()
        self._pre_ekf = self._new_estimator()
        if snapshot is not None:
            self._resume(snapshot)
        self._opened_mono = self._mono()
        self.notifier.ready(self._status_text())
        self.say(f"ready: {self._status_text()}")

    def _with_kept_upload(self, mission: DaemonMission) -> DaemonMission:
        try:
            uploaded = load_upload(self.config.state_dir, self.id, mission)
        except ConfigError as exc:
            self.say(f"uploaded path ignored, flying the mission file's: {exc}")
            return mission
        if uploaded is None:
            return mission
        self.say(f"path {uploaded.source} ({len(uploaded.waypoints_ne_m)} waypoints), kept over the restart")
        return uploaded

    def _usable_snapshot(self) -> MissionSnapshot | None:
        try:
            snapshot = load_snapshot(self.config.state_dir, self.id)
        except ConfigError as exc:
            self.say(f"mission snapshot ignored, starting fresh: {exc}")
            return None
        if snapshot is None:
            return None
        why = self.mission.mismatch(snapshot)
        epoch = self.config.mission.epoch_utc
        if why is None and epoch is not None and abs(snapshot_epoch_utc_s(snapshot) - epoch.timestamp()) > 1.0:
            shown = datetime.fromtimestamp(snapshot_epoch_utc_s(snapshot), UTC).isoformat(timespec="seconds")
            why = f"its epoch {shown} is not the configured {epoch.isoformat()}"
        if why is not None:
            self.say(f"mission snapshot of another mission ({why}): starting fresh")
            return None
        return snapshot

    def _open_links(self) -> None:
        config = self.config
        limits = actuator_limits(self.params.coefficients)
        with _naming(config, "board"):
            self.board = open_board_link(config.board_link(), self.id, limits, self.clock)
        self._opened.append(self.board.close)
        with _naming(config, "gcs"):
            self.gcs = GroundStationLink.from_config(
                config.gcs_link(),
                vehicle_id=self.id,
                origin_lat_deg=self.mission.origin_lat_deg,
                origin_lon_deg=self.mission.origin_lon_deg,
                params=self.parameters,
                clock=self._mono,
                wall_clock_s=self._wall,
            )
        self._opened.append(self.gcs.close)
        self.gcs.load_mission(waypoint_mission(self.gcs.geometry, self.mission.waypoints_ne_m, self.mission.depths_m))
        with _naming(config, "acoustic.zenoh"):
            session = open_zenoh_session(config.zenoh_link())
        self.acoustic = ZenohAcousticTransport(session, config.fleet, self.id, owns_session=True)
        self._opened.append(self.acoustic.close)
        self._parts.add("links")
        for line in self._endpoints():
            self.say(line)

    def _endpoints(self) -> list[str]:
        lines = []
        mav = self.config.board.mavlink
        for wire in {id(w): w for w in (self.board.sensors, self.board.actuators)}.values():
            transport = getattr(wire, "transport", None)
            if isinstance(transport, UdpTransport):
                local = transport.local_address
                here = "an ephemeral port" if local.port == 0 else str(local)
                lines.append(f"board MAVLink on udp from {here} to {mav.peer if mav else '(whoever speaks)'}")
            else:
                lines.append(f"board {type(wire).__name__}")
        if isinstance(self.gcs.transport, UdpTransport):
            signed = "signed" if self.gcs.signed else "unsigned"
            lines.append(f"ground station MAVLink on udp {self.gcs.transport.local_address} ({signed})")
        zenoh = self.config.zenoh_link()
        lines.append(f"acoustic link on Zenoh, fleet {zenoh.fleet}: listen {zenoh.listen}, connect {zenoh.connect}")
        return lines

    def _open_log(self) -> None:
        path = log_file_path(self.config.log_dir, self.id, datetime.fromtimestamp(self._wall(), UTC))
        self.log = VehicleLog.open(
            path, vehicle_id=self.id, name=f"auv{self.id}", fleet=self.config.fleet, chunk_interval_s=LOG_CHUNK_S
        )
        self._opened.append(self.log.close)
        self._parts.add("log")
        self.say(f"flight log {path}")
        epoch = self.clock.epoch_utc_s
        when = "set at the start" if epoch is None else datetime.fromtimestamp(epoch, UTC).isoformat()
        self._event(LogLevel.INFO, f"rasauv daemon, vehicle {self.id}: {self.mission.describe()}; epoch {when}")

    def _new_estimator(self) -> NavigationEkf:
        """The estimator before the start: the ground station sees the vehicle, and the loop starts from it."""
        ekf = NavigationEkf(
            self.params.coefficients,
            EkfConfig(origin_lat_deg=self.mission.origin_lat_deg, origin_lon_deg=self.mission.origin_lon_deg),
            clock=self.clock,
        )
        north, east, heading = self.mission.start
        ekf.initialise(self.clock(), north, east, heading)
        return ekf

    # -------------------------------------------------------------- the mission's start (or resumption)

    def _build_loop(self) -> VehicleLoop:
        epoch = self.clock.epoch_utc_s
        assert epoch is not None  # the caller set it
        acoustic = self.config.acoustic
        # Slots counted from the Unix epoch: the same on every vehicle, whatever its mission epoch.
        schedule = TdmaSchedule.for_fleet(
            self.config.fleet_ids, acoustic.bitrate_bps, acoustic.frame_bytes, acoustic.max_range_m, epoch_s=-epoch
        )
        logged = LoggedAcousticTransport(
            self.acoustic, self.log, self.id, FrameCodec(acoustic.frame_bytes), self._log_t
        )  # every frame in and out in the flight log
        modem = AcousticModem(self.id, logged, schedule, FrameCodec(acoustic.frame_bytes))
        setup = self.mission.setup(
            self.id,
            tuple(self.config.fleet_ids),
            self.params,
            self.tables,
            _controller_settings(self.config, self.parameters),
            acoustic.bitrate_bps,
        )
        limits = self.config.failsafe.limits(self.mission.origin_lat_deg, self.mission.origin_lon_deg)
        self._failsafes_seen = 0
        return VehicleLoop(
            dataclasses.replace(setup, failsafe=limits), self.board, modem, self.log, self.contact_reports
        )

    def _resume(self, snapshot: MissionSnapshot) -> None:
        t = self.clock()
        epoch = self.clock.epoch_utc_s
        assert epoch is not None
        self.loop = self._build_loop()
        try:
            estimate = load_estimate(self.config.state_dir, self.id, epoch, t)
        except ConfigError as exc:
            self.say(f"saved estimate ignored: {exc}")
            estimate = None
        what = resume_loop(self.loop, snapshot, t, estimate)
        self.armed = snapshot.armed
        self._mission_start_s = min(t, snapshot.mission_t_s)
        self._mode_changes_seen = len(self.loop.mode_changes)
        mode = snapshot.mode
        # Rejoin: back under water in a submerged mode (a stop asked the board to surface), up otherwise.
        self.board.send(DepthRequest(t, surface=mode not in _SUBMERGED))
        self.say(f"mission snapshot at {t:.1f} s of the mission: {what}")
        self._event(LogLevel.WARNING, f"restarted: {what}")
        self.gcs.say(mavlink.MAV_SEVERITY_WARNING, f"autonomy restarted: resumed {mode.name}")

    def _may_start(self, t: float) -> str | None:
        """Why the mission does not start now (None: it does)."""
        if not self._start_wanted:
            return "waiting for the ground station: ARM, then MISSION_START"
        if self._board_heard_mono is None or self._board_silent():
            return "waiting for the board"
        if self.clock.epoch_utc_s is not None and t < 0.0:
            return f"starting at the epoch, in {-t:.0f} s"
        return None

    def _start(self) -> None:
        if self.clock.epoch_utc_s is None:
            self.clock.set_epoch(self._wall())
        t = self.clock()
        loop = self._build_loop()
        pre = self._pre_ekf
        if pre.health() is not Health.FAILED:
            loop.ekf.restore(min(pre.t_s, t), pre.x, pre.P)
        else:
            north, east, heading = self.mission.start
            loop.ekf.initialise(t, north, east, heading)
        self.loop = loop
        self.armed = True
        self._mission_start_s = t
        epoch = self.clock.epoch_utc_s
        assert epoch is not None
        when = datetime.fromtimestamp(epoch, UTC).isoformat(timespec="seconds")
        self.say(f"mission started at {t:.1f} s after the epoch {when}: {self.mission.describe()}")
        self._event(LogLevel.INFO, f"mission started (epoch {when})")
        self.gcs.say(mavlink.MAV_SEVERITY_INFO, "mission started")

    # -------------------------------------------------------------- one tick

    def tick(self) -> None:
        """Everything one estimator period does; never sleeps."""
        started = self._mono()
        t = self.clock()
        if self.loop is None:
            self._wait(t)
        else:
            self._fly(self.loop, t)
        lap = self.stage_times.begin()
        if self.loop is not None:
            self._persist(self.loop, t)
        lap = self.stage_times.lap("persist", lap)
        self._tell_contacts()
        self._note_board()
        self._ground_station(t)
        self._heartbeat(t)
        self.stage_times.lap("gcs", lap)
        self.stage_times.end()
        self._systemd(started)
        self.stats.add(self._mono() - started)

    def overran(self) -> None:
        """The tick just run ended past its deadline: counted, and charged to the stage that took longest."""
        self.stats.overruns += 1
        charge_overrun(*self._stage_timers())

    def _stage_timers(self) -> tuple[StageTimes, ...]:
        return (self.stage_times,) if self.loop is None else (self.loop.stage_times, self.stage_times)

    def stage_figures(self) -> dict[str, dict[str, Any]]:
        """Each stage's compute time and overruns so far, the loop's and the daemon's own."""
        return merged_figures(*self._stage_timers())

    def _wait(self, t: float) -> None:
        for frame in self.board.poll():
            self._pre_ekf.process(frame)
            if isinstance(frame, ContactFrame) and self.contact_reports.take(frame):  # in flight, the loop's
                self.log.log_frame(frame)
                self._event(LogLevel.ERROR, f"the board reports a {frame.describe()}")
        self.board.send(ActuatorCommand(t, 0.0, 0.0))
        if self._may_start(t) is None:
            self._start()

    def _fly(self, loop: VehicleLoop, t: float) -> None:
        self.last_tick = loop.tick(t)
        self._announce_modes(loop)
        self._failsafes(loop)

    def _note_board(self) -> None:
        rx = _board_rx(self.board)
        if rx != self._last_board_rx:
            if self._board_heard_mono is None:
                self.say("board heard")
            self._last_board_rx = rx
            self._board_heard_mono = self._mono()

    def _announce_modes(self, loop: VehicleLoop) -> None:
        for t_s, mode, pattern in loop.mode_changes[self._mode_changes_seen :]:
            self.say(f"mode {mode.name} ({pattern.name.lower()}) at {t_s:.1f} s")
        self._mode_changes_seen = len(loop.mode_changes)

    def _failsafes(self, loop: VehicleLoop) -> None:
        """Report what the loop's failsafes did (they act in the loop, the simulator's and the daemon's alike)."""
        for action in loop.failsafe_actions[self._failsafes_seen :]:
            self.counters[f"failsafe.{action.failsafe}"] += 1
            self.say(f"failsafe {action.failsafe}: {action.detail}: {action.response} -> {loop.mode.name}")
            severity = mavlink.MAV_SEVERITY_CRITICAL if action.response == "abort" else mavlink.MAV_SEVERITY_WARNING
            self.gcs.say(severity, f"failsafe {action.failsafe}: {action.detail}")
        self._failsafes_seen = len(loop.failsafe_actions)

    def _tell_contacts(self) -> None:
        """A contact is never silent: the journal, the ground station (CRITICAL) and the count in the status
        (the flight log has it from whoever took the report: the loop, or the wait before it)."""
        for frame in self.contact_reports.contacts[self._contacts_seen :]:
            self.counters["contacts"] += 1
            text = frame.describe()
            self.say(f"{text} at {frame.t_s:.1f} s")
            self.gcs.say(mavlink.MAV_SEVERITY_CRITICAL, text)
        self._contacts_seen = len(self.contact_reports.contacts)

    def _board_silent(self) -> bool:
        """No frame from the board for ``board_silent_s``, counted from the start of this run at the latest:
        a daemon restarted mid-mission gives the board that long to be heard before it aborts."""
        heard = self._board_heard_mono if self._board_heard_mono is not None else self._opened_mono
        return self._mono() - heard > self.config.failsafe.board_silent_s

    def _snapshot_key(self, loop: VehicleLoop) -> tuple[object, ...]:
        """What the snapshot holds, coarsely: unchanged, save_snapshot would find the file the same."""
        automaton, coordinator = loop.mission.automaton, loop.mission.coordinator
        return (
            automaton,
            None if coordinator.latest is None else coordinator.latest.seq,
            coordinator.highest_seq,
            loop.resume_point(),
            loop.avoid.map.version,
            math.floor(loop.progress.sigma_m),
            self.armed,
        )

    def _persist(self, loop: VehicleLoop, t: float, force: bool = False) -> None:
        epoch = self.clock.epoch_utc_s
        assert epoch is not None
        key = self._snapshot_key(loop)
        try:
            # Only when something it holds moved: reading back and comparing the file every tick was a
            # fifth of the tick's time (save_snapshot still decides whether to write).
            if (force or key != self._saved_key) and save_snapshot(
                self.config.state_dir, take_snapshot(loop, epoch, t, self.armed)
            ):
                self.counters["snapshot.written"] += 1
            self._saved_key = key
            if force or self._mono() >= self._next_estimate:
                self._next_estimate = self._mono() + ESTIMATE_EVERY_S
                save_estimate(self.config.state_dir, self.id, epoch, loop.ekf)
        except (OSError, InputError) as exc:
            self.counters["snapshot.failed"] += 1
            if not self._persist_failing:
                self.say(f"cannot save the mission snapshot in {self.config.state_dir}: {exc}")
            self._persist_failing = True
            return
        if self._persist_failing:
            self.say("mission snapshot saved again")
        self._persist_failing = False

    # -------------------------------------------------------------- the ground station

    def vehicle_status(self, t: float) -> VehicleStatus:
        """What the ground station is told at mission time ``t``: the estimate, the mode, armed, health."""
        if self.loop is not None and self.last_tick is not None:
            est, health, mode = self.last_tick.estimate, self.last_tick.health, self.last_tick.mode
            seq = self.loop.resume_point()[0] + 1
        else:
            est, health, mode, seq = self._pre_ekf.estimate(), self._pre_ekf.health(), MissionMode.IDLE, 0
        if mode is MissionMode.ABORT or health is Health.FAILED or self.counters["contacts"]:
            # After a contact the hull may be damaged: the state every ground station shows says so for good,
            # to one that connects later too (the STATUSTEXT went to whoever listened then).
            system_status = mavlink.MAV_STATE_CRITICAL
        elif self.armed and mode in _RUNNING:
            system_status = mavlink.MAV_STATE_ACTIVE
        else:
            system_status = mavlink.MAV_STATE_STANDBY
        vn, ve = _ground_velocity_ne(est)
        figures: list[tuple[str, float]] = [
            ("EKF_SIG", est.position_std_m),
            ("OVERRUNS", float(self.stats.overruns)),
            ("CONTACTS", float(self.counters["contacts"])),
        ]
        controller = self.loop.stage_times.figures().get("controller") if self.loop is not None else None
        if controller is not None:  # the budgeted stage (p99 <= 5 ms, max <= 20 ms): every stage is in the log
            figures += [("CTRL_P99", controller["p99_ms"]), ("CTRL_MAX", controller["max_ms"])]
        if self.last_tick is not None:
            slot = self.last_tick.slot_ne_m
            figures += [("PROGRESS", self.last_tick.sigma_m), ("SLOT_ERR", math.dist(slot, (est.x_m, est.y_m)))]
        return VehicleStatus(
            t_s=t,
            mode=mode,
            armed=self.armed,
            system_status=system_status,
            x_m=est.x_m,
            y_m=est.y_m,
            psi_rad=est.psi_rad,
            vn_mps=vn,
            ve_mps=ve,
            yaw_rate_radps=est.r_radps,
            position_sigma_m=est.position_std_m,
            mission_seq=seq,
            figures=tuple(figures),
            home_ned_m=(self.mission.start[0], self.mission.start[1]),
            estimator_healthy=health is Health.OK,
            # The automaton keeps the operator's hold apart from a lost link's: MISSION_START lifts it.
            operator_hold=self.loop is not None and self.loop.mission.automaton.operator_hold,
        )

    def _ground_station(self, t: float) -> None:
        for event in self.gcs.update(self.vehicle_status(t)):
            self._take(event, t)

    def _take(self, event: GcsEvent, t: float) -> None:
        name = type(event).__name__
        self.log.log_gcs_command(self._log_t(), "gcs", name, _event_parameters(event))
        if isinstance(event, ArmChanged):
            self._on_arm(event.armed, t)
        elif isinstance(event, MissionStartRequested):
            self._on_mission_start(t)
        elif isinstance(event, ResumeRequested):
            self._on_resume(t)
        elif isinstance(event, ModeRequested | AbortRequested):
            self._on_mode(MissionMode.ABORT if isinstance(event, AbortRequested) else event.mode, t)
        elif isinstance(event, MissionReplaced):
            self._on_upload(event, t)
        elif isinstance(event, MissionCleared):
            self._on_clear()
        elif isinstance(event, ParameterChanged):
            self._tell(f"parameter {event.name} = {event.value}: applies at the next mission start")

    def _tell(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        """Say it to the journal, the ground station and the flight log."""
        self.say(text)
        self.gcs.say(severity, text)
        self._event(LogLevel.INFO if severity >= mavlink.MAV_SEVERITY_NOTICE else LogLevel.WARNING, text)

    def _on_arm(self, armed: bool, t: float) -> None:
        self.armed = armed
        if not armed and self.loop is not None and self.loop.mode in _RUNNING:
            self.loop.raise_event(MissionEvent.OPERATOR_ABORT, t)
            self._tell("disarmed (forced) during the mission: ABORT", mavlink.MAV_SEVERITY_WARNING)
            return
        if not armed:
            self._start_wanted = self.config.mission.autostart and self.loop is None
        self.say("armed" if armed else "disarmed")

    def _on_mission_start(self, t: float) -> None:
        if self.loop is None:
            self._start_wanted = True
            self._tell(f"mission start requested: {self._may_start(self.clock()) or 'starting'}")
            return
        mode = self.loop.mode
        if mode not in (MissionMode.IDLE, MissionMode.RECOVERY):
            self._tell(f"mission start refused in {mode.name}: DO_SET_MODE IDLE first", mavlink.MAV_SEVERITY_WARNING)
        elif self.config.mission.epoch_utc is not None:
            self._tell(
                "mission start refused: the mission of the configured epoch is over; set a new [mission] epoch_utc",
                mavlink.MAV_SEVERITY_WARNING,
            )
        else:  # a new mission on this vehicle's own clock, from where the last one left the vehicle
            old = self.loop.ekf
            self.loop, self.last_tick = None, None
            self.clock.set_epoch(self._wall())
            self._pre_ekf = self._new_estimator()
            if old.health() is not Health.FAILED:
                self._pre_ekf.restore(self.clock(), old.x, old.P)
            self._start_wanted = True
            self._tell("new mission requested: starting")

    def _on_resume(self, t: float) -> None:
        if self.loop is None:  # the link grants it only on a status that showed the hold, which needs a loop
            self._tell("resume ignored: the mission has not started", mavlink.MAV_SEVERITY_WARNING)
            return
        before = self.loop.mode
        self.loop.raise_event(MissionEvent.OPERATOR_RESUME, t)
        self._tell(f"operator resume: {before.name} -> {self.loop.mode.name}")

    def _on_mode(self, mode: MissionMode, t: float) -> None:
        if self.loop is None:
            if mode is MissionMode.ABORT:
                self._start_wanted = False
                self.board.send(DepthRequest(t, surface=True))
                self._tell("abort before the start: start cancelled, surfacing", mavlink.MAV_SEVERITY_WARNING)
            else:
                self._tell(f"mode {mode.name} ignored: the mission has not started", mavlink.MAV_SEVERITY_WARNING)
            return
        before = self.loop.mode
        self.loop.raise_event(_OPERATOR_EVENTS[mode], t)
        self._tell(f"operator {mode.name}: {before.name} -> {self.loop.mode.name}")

    def _on_upload(self, event: MissionReplaced, t: float) -> None:
        try:
            mission = save_upload(self.config.state_dir, self.id, self.mission, event.mission)
        except OSError as exc:
            self._tell(f"uploaded path not kept ({exc.strerror}): lost on a restart", mavlink.MAV_SEVERITY_WARNING)
            mission = self.mission.with_path(event.mission.waypoints_ned_m, event.mission.depths_m, "upload (not kept)")
        self.mission = mission
        when = "flown from the start" if self.loop is None else "flown at the next mission start"
        self._tell(f"path uploaded: {len(mission.waypoints_ne_m)} waypoints, {mission.length_m:.0f} m, {when}")

    def _on_clear(self) -> None:
        clear_upload(self.config.state_dir)
        self.mission = self.file_mission
        m = self.mission
        self.gcs.load_mission(waypoint_mission(self.gcs.geometry, m.waypoints_ne_m, m.depths_m))
        self._tell(f"mission cleared: back to the mission file's path ({len(m.waypoints_ne_m)} waypoints)")

    # -------------------------------------------------------------- board heartbeat, systemd, journal

    def _heartbeat(self, t: float) -> None:
        now = self._mono()
        if now < self._next_heartbeat:
            return
        self._next_heartbeat = now + BOARD_HEARTBEAT_S
        mode = self.loop.mode if self.loop is not None else MissionMode.IDLE
        self.board.send(AutonomyHeartbeat(t, mode, self.armed))

    def _systemd(self, now: float) -> None:
        self.notifier.watchdog_tick(now)
        if now >= self._next_status:
            self._next_status = now + 1.0 / self.config.rates.telemetry_hz
            self.notifier.status(self._status_text())
        if now >= self._next_summary:
            if self._next_summary > 0.0:
                stages = self.stage_figures()
                self.say(f"{self._status_text()}; {self.stats.line()}; {stages_line(stages)}")
                self.log.log_timing(self._log_t(), stages, self.stats.overruns)
            self._next_summary = now + SUMMARY_EVERY_S

    def _status_text(self) -> str:
        if self.loop is not None and self.last_tick is None:
            return f"{self.loop.mode.name}: resuming the mission at {self.clock():.0f} s"
        if self.loop is None or self.last_tick is None:
            est = self._pre_ekf.estimate()
            why = self._may_start(self.clock())
            return f"IDLE: {why}; at {_ne(est.x_m, est.y_m)}, estimator {self._pre_ekf.health()}"
        tick = self.last_tick
        est = tick.estimate
        lat, lon = self.gcs.geometry.to_geodetic(est.x_m, est.y_m)
        return (
            f"{tick.mode.name} {tick.pattern.name.lower()} progress {round(tick.sigma_m)} m; at {lat:.5f}, {lon:.5f} "
            f"({_ne(est.x_m, est.y_m)}, sigma {est.position_std_m:.1f} m); estimator {tick.health}; "
            f"{self.stats.overruns} overruns"
        )

    def _link_line(self) -> str:
        """What went over the wires, for the journal: frames in and out, and those dropped."""
        parts = []
        if "links" in self._parts:
            board = self.board.counters
            rx = sum(n for k, n in board.items() if k.startswith("rx."))
            tx = sum(n for k, n in board.items() if k.startswith("tx."))
            drop = sum(n for k, n in board.items() if k.startswith("drop."))
            parts.append(f"board {rx} in, {tx} out, {drop} dropped")
        if self.loop is not None:
            modem = self.loop.modem.counters
            dropped = sum(n for k, n in modem.items() if k.startswith("drop.") and k != "drop.stale")
            parts.append(f"acoustic {modem['tx.frame']} frames out, {modem['rx.frame']} in, {dropped} dropped")
        return "; ".join(parts) or "no links"

    def _log_t(self) -> float:
        """The flight log's time now: mission time, 0 before the epoch (and before it is known: the log's
        times are the mission's, and a mission starting later must not put its first seconds before them)."""
        return max(self.clock(), 0.0) if self.clock.epoch_utc_s is not None else 0.0

    def _event(self, level: LogLevel, text: str) -> None:
        self.log.log_event(self._log_t(), level, text)

    # -------------------------------------------------------------- the stop

    def shutdown(self, why: str) -> None:
        """Safe state and surface, snapshot, log closed, links closed (idempotent; never raises)."""
        if self._stopped:
            return
        self._stopped = True
        self.notifier.stopping(f"stopping ({why}): safe state, snapshot, log")
        t = self.clock()
        safe = ActuatorCommand(t, 0.0, 0.0)
        if "links" in self._parts:
            try:
                for _ in range(2):  # a datagram may be lost on a real network; the board takes either
                    self.board.send(safe)
                    self.board.send(DepthRequest(t, surface=True))
                self.gcs.say(mavlink.MAV_SEVERITY_WARNING, f"autonomy stopping ({why}): thrust off, surfacing")
            except (OSError, RasauvError) as exc:
                self.say(f"cannot command the safe state: {exc}")
        loop = self.loop
        if loop is not None:
            self.log.log_command(safe)  # the flight log ends with the safe command the board got
            self._persist(loop, t, force=True)
        stages = self.stage_figures()
        summary = f"{self.stats.line()}; {stages_line(stages)}; {self._link_line()}"
        if "log" in self._parts:
            self.log.log_timing(self._log_t(), stages, self.stats.overruns)
            self._event(LogLevel.WARNING, f"stopped ({why}): {summary}")
        self.say(f"stopped ({why}): {summary}")
        for close in reversed(self._opened):
            try:
                close()
            except (OSError, RasauvError) as exc:
                self.say(f"while closing: {exc}")
        self.notifier.close()


def _event_parameters(event: GcsEvent) -> dict[str, object]:
    if isinstance(event, ArmChanged):
        return {"armed": event.armed}
    if isinstance(event, ModeRequested):
        return {"mode": event.mode.name}
    if isinstance(event, MissionReplaced):
        return {"waypoints": len(event.mission.waypoints_ned_m)}
    if isinstance(event, ParameterChanged):
        return {"name": event.name, "value": event.value}
    return {}


# ------------------------------------------------------------------ the process


def run_daemon(config_path: Path | str, say: Say = _stderr, sleep: Callable[[float], None] = time.sleep) -> int:
    """Load, open, tick until SIGTERM/SIGINT, stop; the exit status (RasauvError at start-up propagates: exit 2)."""
    config = load_daemon_config(config_path)
    daemon = VehicleDaemon(config, say=say)
    stop: list[str] = []

    def _on_signal(signum: int, frame: FrameType | None) -> None:
        stop.append(signal.Signals(signum).name)

    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        try:
            daemon.open()
        except BaseException:
            daemon.shutdown("start-up failed")
            raise
        if stop:  # a stop that came while the tables loaded
            daemon.shutdown(stop[0])
            return 0
        try:
            _run(daemon, lambda: bool(stop), sleep)
        except Exception:
            say(f"rasauv daemon[{config.vehicle_id}]: internal error in the loop:\n{traceback.format_exc()}")
            daemon.shutdown("internal error")
            return 1
        daemon.shutdown(stop[0])
        return 0
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _run(daemon: VehicleDaemon, stopping: Callable[[], bool], sleep: Callable[[float], None]) -> None:
    period = 1.0 / daemon.config.rates.estimator_hz
    clock = time.monotonic
    deadline = clock()
    while not stopping():
        daemon.tick()
        deadline += period
        now = clock()
        if now > deadline:
            daemon.overran()
            if now - deadline > period:  # far behind: start afresh from now rather than burst to catch up
                deadline = now
            continue
        sleep(deadline - now)
