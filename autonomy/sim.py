"""``rasauv sim``: a whole mission in lockstep, every vehicle's loop on one simulated clock.

Each vehicle is the same :class:`~autonomy.vehicle.VehicleLoop` the daemon
runs, wired to in-memory transports: MAVLink bytes to its emulated board,
acoustic frames through the channel model, an MCAP log of its own.  The
simulator alone sees the truth (the emulators' state), to score the run.

Order within one physics step (0.05 s): every board advances its emulator
and publishes; the channel moves the frames in the water; on a control tick
(0.1 s) every vehicle's loop runs.  The look-up tables are opened once and
shared (read-only memory maps), so memory does not grow with tables x
vehicles.

The scenario's ``[[faults]]`` (:mod:`autonomy.sim_faults`) are declared to the
emulators, the channel and the wires when the fleet is built.  A
``daemon_crash`` is the simulator's own doing: at the first control tick at or
after its time the vehicle's loop stops (no more ticks, its flight log left as
a killed process leaves it) while its board and modem hardware carry on; what
reaches the dead daemon's ports is lost.  With ``restart_after_s`` a new
daemon starts (:func:`_restarted_loop`) on the same ports, with a new log.
"""

from __future__ import annotations

import contextlib
import gc
import json
import math
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from autonomy.control.types import Relaxation
from autonomy.daemon.resume import resume_loop, take_snapshot
from autonomy.daemon.state import MissionSnapshot, load_snapshot, save_snapshot
from autonomy.estimation.process import BIAS, CE, CN, N_STATES, PSI, R, U, V, X, Y, propagate
from autonomy.flightlog.topics import ESTIMATE, LogLevel, VehicleLog
from autonomy.formation import Pattern
from autonomy.lookup.tables import LookupTables
from autonomy.metrics import (
    closest_pair,
    contact_count,
    contact_entry,
    expect_failures,
    nearest_rock,
    percentile_or_none,
    reached_on_path,
    rms_or_none,
    truth_figures,
)
from autonomy.records import CircleObstacle, Estimate
from autonomy.scenario import CircleObstacleSection, DaemonCrashFault, PolygonObstacleSection, Scenario
from autonomy.sim_faults import FaultPlan
from autonomy.vehicle import VehicleLoop, VehicleSetup, VehicleTick
from autonomy.vehicle.failsafe import FailsafeAction, FailsafeResponse
from bridge.acoustic.codec import FrameCodec
from bridge.acoustic.mac import TdmaSchedule
from bridge.acoustic.messages import FormationPattern
from bridge.acoustic.modem import AcousticModem
from bridge.acoustic.transport import MemoryAcousticTransport
from bridge.board import BoardWire
from bridge.errors import ConfigError
from bridge.flightlog import FlightLogReader
from bridge.mavlink.board import MavlinkBoardSide, MavlinkBoardWire
from bridge.records import ActuatorLimits, DepthState, MissionMode
from bridge.transport import DatagramTransport, memory_pair
from vehicle_model import (
    DvlConfig,
    EmulatedVehicle,
    EmulatorConfig,
    GpsConfig,
    ModelCoefficients,
    RangeFinderConfig,
    VehicleParams,
)
from vehicle_model import state as plant
from vehicle_model.acoustic_channel import ChannelConfig, MemoryAcousticChannel, Reception, VehicleTruth
from vehicle_model.board import EmulatedBoard, actuator_limits
from vehicle_model.contacts import VERTICAL_CLEAR_M
from vehicle_model.hulls import HullsNow
from vehicle_model.wire_noise import MalformedFrames, NoisyTransport

__all__ = ["SimResult", "run_scenario"]

PHYSICS_DT_S = 0.05
CONTROL_EVERY = 2  # physics steps per control tick: 10 Hz


@dataclass
class _Vehicle:
    """One vehicle: its plant and board (always running) and its daemon (``loop``; None while it is down).

    ``port`` and ``acoustic`` are the daemon's ends of the board's wire and of
    the channel, which outlive a daemon; ``ticks`` has None for every control
    tick the daemon was down, aligned with ``truth`` (recorded every tick).
    """

    vid: int
    emulator: EmulatedVehicle
    board: EmulatedBoard
    board_side: MavlinkBoardSide
    port: DatagramTransport
    acoustic: MemoryAcousticTransport
    wire: MavlinkBoardWire
    modem: AcousticModem
    loop: VehicleLoop | None
    log: VehicleLog
    log_path: Path
    log_paths: list[Path] = field(default_factory=list)
    ticks: list[VehicleTick | None] = field(default_factory=list)
    truth: list[tuple[float, float, float]] = field(default_factory=list)  # (t, north, east)
    depth_m: list[float] = field(default_factory=list)
    """The emulator's nominal depth at each tick (the mission depth, 0 at the surface, linear between)."""
    mode_changes: list[tuple[float, MissionMode, FormationPattern]] = field(default_factory=list)
    """The mode changes of its earlier daemons (the running one's are its loop's)."""
    failsafe_actions: list[FailsafeAction] = field(default_factory=list)
    """The failsafes its earlier daemons tripped (the running one's are its loop's)."""
    retired: Counter[str] = field(default_factory=Counter)
    """Wire and modem counters of the daemons it replaced, as ``mavlink.<counter>`` and ``acoustic.<counter>``
    (a dead daemon's own stay on ``wire`` and ``modem`` until a new one replaces them)."""
    unheard: Counter[str] = field(default_factory=Counter)
    """What reached its ports while its daemon was down: ``mavlink`` datagrams, ``acoustic`` frames."""
    restart_at_s: float | None = None
    went_down: bool = False

    @property
    def running(self) -> bool:
        return self.loop is not None

    def all_mode_changes(self) -> list[tuple[float, MissionMode, FormationPattern]]:
        return self.mode_changes + ([] if self.loop is None else list(self.loop.mode_changes))

    def counters(self, prefix: str) -> Counter[str]:
        """This vehicle's daemon-side counters of one wire (``mavlink`` or ``acoustic``), every daemon's."""
        now = self.wire.counters if prefix == "mavlink" else self.modem.counters
        out = Counter({k.split(".", 1)[1]: n for k, n in self.retired.items() if k.startswith(prefix + ".")})
        out.update(now)
        return out

    def drain(self) -> None:
        """A dead daemon's ports: whatever arrives is lost (a closed socket; a modem nobody reads)."""
        self.unheard["mavlink"] += len(self.port.receive())
        self.unheard["acoustic"] += len(self.acoustic.receive())


@dataclass(frozen=True)
class _Fleet:
    """What every daemon of the run is built from (a restarted one too)."""

    scenario: Scenario
    params: VehicleParams
    tables: LookupTables
    limits: ActuatorLimits
    schedule: TdmaSchedule
    clock: Callable[[], float]
    out_dir: Path


@dataclass(frozen=True)
class SimResult:
    summary: dict[str, Any]
    out_dir: Path


def _setup(scenario: Scenario, vid: int, params: VehicleParams, tables: LookupTables) -> VehicleSetup:
    v = scenario.vehicle(vid)
    x, y, heading_deg = v.start
    return VehicleSetup(
        vehicle_id=vid,
        fleet_ids=tuple(sorted(s.id for s in scenario.vehicles)),
        params=params,
        tables=tables,
        origin_lat_deg=scenario.origin.lat_deg,
        origin_lon_deg=scenario.origin.lon_deg,
        waypoints_ne_m=tuple((float(w[0]), float(w[1])) for w in scenario.path.waypoints),
        speed_mps=scenario.path.speed_mps,
        pattern=Pattern(scenario.formation.pattern),
        spacing_m=scenario.formation.spacing_m,
        safety_distance_m=scenario.formation.safety_distance_m,
        start=(x, y, math.radians(heading_deg)),
        surfacings=tuple((s.at_s, s.vehicle) for s in scenario.surfacing),
        acoustic_bitrate_bps=scenario.comms.bitrate_bps,
        range_finder_m=scenario.range_finder.range_m,
    )


def _emulator_config(scenario: Scenario, plan: FaultPlan, vid: int) -> EmulatorConfig:
    rf = RangeFinderConfig(
        range_m=scenario.range_finder.range_m, sweep_max_rad=math.radians(scenario.range_finder.sweep_deg)
    )
    return EmulatorConfig(
        scenario.origin.lat_deg,
        scenario.origin.lon_deg,
        dvl=DvlConfig(faults=plan.dvl_faults(vid)),
        gps=GpsConfig(faults=plan.gps_faults(vid)),
        range_finder=rf,
        stuck_rudder=plan.stuck_rudder(vid),
    )


def _noisy(transport: DatagramTransport, noise: list[MalformedFrames], clock: Callable[[], float]) -> DatagramTransport:
    for frames in noise:
        transport = NoisyTransport(transport, frames, clock)
    return transport


def _stuck_rudder_in_travel(scenario: Scenario, params: VehicleParams) -> None:
    travel_deg = math.degrees(params.coefficients.rudder_max_rad)
    for i, f in enumerate(scenario.faults):
        if f.kind == "stuck_rudder" and abs(f.angle_deg) > travel_deg + 1e-9:
            raise ConfigError(
                f"scenario {scenario.name}: [faults.{i}.angle_deg] {f.angle_deg} deg is beyond the rudder's travel "
                f"(+-{travel_deg:g} deg for this vehicle)"
            )


def _build(
    scenario: Scenario, params: VehicleParams, tables: LookupTables, out_dir: Path, seed: int, plan: FaultPlan
) -> tuple[list[_Vehicle], MemoryAcousticChannel, list[float], _Fleet]:
    """The fleet, the channel between them, the simulated clock they all read (one mutable cell), and what a
    daemon is built from."""
    _stuck_rudder_in_travel(scenario, params)
    ids = sorted(s.id for s in scenario.vehicles)
    world = scenario.world()
    current = scenario.current_field()
    limits = actuator_limits(params.coefficients)
    emulators: dict[int, EmulatedVehicle] = {}

    def hulls_seen_by(vid: int) -> HullsNow:
        def hulls() -> NDArray[np.float64]:
            me = emulators[vid]
            # The same water column as the scorer's (VERTICAL_CLEAR_M): a hull at the surface passes above.
            seen = [
                (*e.state_array[[plant.X, plant.Y, plant.PSI]], other)
                for other, e in emulators.items()
                if other != vid and abs(e.nominal_depth_m - me.nominal_depth_m) < VERTICAL_CLEAR_M
            ]
            return np.array(seen, dtype=np.float64).reshape(-1, 4)

        return hulls

    for vid in ids:
        start = scenario.vehicle(vid).initial_state()
        emulators[vid] = EmulatedVehicle(
            params,
            _emulator_config(scenario, plan, vid),
            world,
            current,
            start,
            np.random.SeedSequence([seed, vid]),
            hulls=hulls_seen_by(vid),
        )

    def truth_at(vid: int, t_s: float) -> VehicleTruth:
        e = emulators[vid]
        s = e.state
        return VehicleTruth((s.x_m, s.y_m, 0.0), surfaced=e.depth_state is not DepthState.SUBMERGED)

    comms = scenario.comms
    channel = MemoryAcousticChannel(
        ids,
        truth_at,
        ChannelConfig(comms.bitrate_bps, comms.max_range_m, comms.loss_probability, loss_windows=plan.loss_windows()),
        np.random.default_rng([seed, 9999]),
    )
    schedule = TdmaSchedule.for_fleet(ids, comms.bitrate_bps, comms.frame_bytes, comms.max_range_m)
    vehicles = []
    clock_t = [0.0]

    def clock() -> float:
        return clock_t[0]

    fleet = _Fleet(scenario, params, tables, limits, schedule, clock, out_dir)
    for vid in ids:
        a, b = memory_pair()
        port = _noisy(a, plan.noise(vid, "mavlink.autonomy"), clock)
        side = MavlinkBoardSide(_noisy(b, plan.noise(vid, "mavlink.board"), clock), vid, limits, clock)
        board = EmulatedBoard(emulators[vid], [side])
        acoustic = channel.transport(vid)
        wire, modem = _daemon_ports(fleet, vid, port, acoustic)
        log_path = out_dir / f"vehicle-{vid}.mcap"
        log = VehicleLog.open(log_path, vehicle_id=vid, name=f"auv{vid}", fleet=scenario.name)
        loop = VehicleLoop(_setup(scenario, vid, params, tables), wire, modem, log)
        vehicles.append(
            _Vehicle(vid, emulators[vid], board, side, port, acoustic, wire, modem, loop, log, log_path, [log_path])
        )
    return vehicles, channel, clock_t, fleet


def _daemon_ports(
    fleet: _Fleet, vid: int, port: DatagramTransport, acoustic: MemoryAcousticTransport
) -> tuple[MavlinkBoardWire, AcousticModem]:
    """A daemon's own ends of its wires: its MAVLink endpoint on the board's port, its modem driver."""
    wire = MavlinkBoardWire(port, vid, fleet.limits, fleet.clock)
    modem = AcousticModem(vid, acoustic, fleet.schedule, FrameCodec(fleet.scenario.comms.frame_bytes))
    return wire, modem


# ------------------------------------------------------------------ daemon crashes and restarts


def _crash(v: _Vehicle, t_s: float) -> None:
    """The vehicle's daemon dies at ``t_s``: no more ticks, its log as a kill leaves it, its ports unread."""
    if v.loop is None:
        return
    v.mode_changes.extend(v.loop.mode_changes)
    v.failsafe_actions.extend(v.loop.failsafe_actions)
    # What the daemon had persisted: it writes its mission snapshot at every change, so at the crash the
    # file holds the state as of the last change (the daemon's own code, into the run's directory).
    save_snapshot(_state_dir(v), take_snapshot(v.loop, 0.0, t_s, armed=True))
    v.log.kill()
    v.loop = None
    v.went_down = True


def _state_dir(v: _Vehicle) -> Path:
    """The vehicle's state directory (its daemon's mission snapshot), beside its logs in the run's directory."""
    return v.log_paths[0].parent / f"state-{v.vid}"


def last_logged_estimate(path: Path) -> Estimate | None:
    """The last /estimate a flight log holds (to its last whole chunk, for a killed daemon's), None if none."""
    last: dict[str, Any] | None = None
    with FlightLogReader(path) as reader:
        for _, _, payload in reader.messages((ESTIMATE,)):
            last = payload
    if last is None:
        return None
    return Estimate(
        t_s=float(last["t_s"]),
        x_m=float(last["x_m"]),
        y_m=float(last["y_m"]),
        psi_rad=float(last["psi_rad"]),
        u_mps=float(last["u_mps"]),
        v_mps=float(last["v_mps"]),
        r_radps=float(last["r_radps"]),
        rudder_rad=float(last["rudder_rad"]),
        current_ne_mps=(float(last["current_n_mps"]), float(last["current_e_mps"])),
        position_std_m=float(last["position_std_m"]),
    )


def coast(k: ModelCoefficients, speed_mps: float, duration_s: float) -> tuple[float, float]:
    """(distance m, speed m/s) of a vehicle coasting from ``speed_mps`` for ``duration_s``, propeller stopped.

    The EKF's own process model (:func:`autonomy.estimation.process.propagate`) run straight with zero
    thrust and the rudder centred, in 0.1 s steps: the board's safe state once commands stop.
    """
    x = np.zeros(N_STATES)
    x[U] = speed_mps
    steps = max(0, math.ceil(duration_s / _COAST_STEP_S - 1e-9))
    dt = duration_s / steps if steps else 0.0
    for _ in range(steps):
        x = propagate(x, 0.0, 0.0, dt, k, _BIAS_TIME_CONSTANT_S)
    return float(math.hypot(x[X], x[Y])), float(x[U])


_COAST_STEP_S = 0.1
_BIAS_TIME_CONSTANT_S = 600.0  # the coast starts with no heading bias, so any positive time constant will do


def _restarted_loop(
    setup: VehicleSetup,
    board: BoardWire,
    modem: AcousticModem,
    log: VehicleLog,
    t_s: float,
    last: Estimate | None,
    snapshot: MissionSnapshot | None = None,
) -> VehicleLoop:
    """The daemon systemd starts after a crash, at ``t_s``: a fresh process, with what such a process knows.

    It knows its configuration (``setup``: the mission, the fleet, the launch
    pose) and what its predecessor left on disk: its flight log, read to the
    last whole chunk (``last``: the last estimate logged, at most a chunk
    interval, 1 s, before the crash).  Nothing of the predecessor's memory.

    - The EKF restarts at ``t_s`` from the logged position, its sigma grown by
      how far the vehicle can have gone unobserved since: its coast from the
      logged speed with the propeller stopped (:func:`coast`: what the board
      does once commands stop) plus the logged current's drift over the gap.
      Not dead-reckoned across the gap: the REMUS 100 is directionally
      unstable with its rudder centred, so where the coast took it is not
      known (the model turns one way, the vehicle another).  The heading is
      unknown (sigma pi) until the AHRS's first frame, a tick later; that
      first update leaves the position alone (the prior has no correlation
      between them).  Velocity is the coast's end speed along the logged
      heading, for the DVL to correct.  The neighbours' ranges then tie the
      position in (cooperative navigation), as they would after a dive.
      Without a logged estimate (a crash before the first chunk was written)
      it starts from the launch pose, its sigma as far as the vehicle could
      have gone since (path speed x time).
    - The mission starts fresh: START at its first tick (having heard no one
      yet, it takes itself for the coordinator and broadcasts its LOITER as
      decision 1, which the fleet ignores as old), the automaton in its
      initial state, progress re-measured from its position.  Its NAV reports
      mode_seq 0, but the coordinator keeps each neighbour's highest reported
      sequence, so it does not re-send its current decision: the restarted
      vehicle follows the fleet's next new one.  Scheduled surfacings already
      past at ``t_s`` are dropped (a fresh daemon cannot tell whether they
      were flown).
    - Acoustic sequence numbers start at 0 again (a fresh modem driver).  The
      depth state is the board's: it reports it once a second, and by then
      it has given the stopped vehicle up to its buoyancy, so the loop finds
      it rising (or up, after a long gap) and dives back to fly its mission.

    With the mission snapshot its predecessor persisted (``snapshot``, as the
    daemon's :func:`autonomy.daemon.resume.resume_loop` takes it) the mission
    is resumed instead: the automaton, the followed decision, the virtual
    point's progress, the leg, the mapped obstacles and the surfacings still
    due; no START.  The EKF is then set from the log as above.  Without one
    (or one that does not load) the mission starts fresh as described.
    """
    x0, y0, psi0 = setup.start
    if last is None:
        last = Estimate(t_s, x0, y0, psi0, 0.0, 0.0, 0.0, position_std_m=max(2.0, setup.speed_mps * t_s))
    gap_s = max(0.0, t_s - last.t_s)
    coast_m, speed_mps = coast(setup.params.coefficients, math.hypot(last.u_mps, last.v_mps), gap_s)
    drift_m = math.hypot(*last.current_ne_mps) * gap_s
    fresh = replace(
        setup,
        start=(last.x_m, last.y_m, last.psi_rad),
        surfacings=tuple((at, vid) for at, vid in setup.surfacings if at >= t_s),
    )
    loop = VehicleLoop(fresh, board, modem, log)
    if snapshot is not None:
        resume_loop(loop, snapshot, t_s, None)
    c = loop.ekf.config
    x = np.zeros(N_STATES)
    x[X], x[Y], x[PSI], x[U] = last.x_m, last.y_m, last.psi_rad, speed_mps
    x[CN], x[CE] = last.current_ne_mps
    std = np.zeros(N_STATES)
    std[[X, Y]] = math.hypot(last.position_std_m, coast_m + drift_m)
    std[PSI] = math.pi
    std[[U, V]] = c.init_velocity_std_mps
    std[R] = 0.05
    std[[CN, CE]] = c.init_current_std_mps
    std[BIAS] = c.bias_std_rad
    loop.ekf.restore(t_s, x, np.diag(std**2))
    return loop


def _restart(v: _Vehicle, fleet: _Fleet, t_s: float) -> None:
    """A new daemon for ``v`` at ``t_s``: a new log, new endpoints on the same ports, :func:`_restarted_loop`."""
    last = last_logged_estimate(v.log_paths[-1])
    log_path = fleet.out_dir / f"vehicle-{v.vid}-restart-{len(v.log_paths)}.mcap"
    sc = fleet.scenario
    v.log = VehicleLog.open(log_path, vehicle_id=v.vid, name=f"auv{v.vid}", fleet=sc.name)
    v.log_paths.append(log_path)
    v.retired.update({f"mavlink.{key}": count for key, count in v.wire.counters.items()})
    v.retired.update({f"acoustic.{key}": count for key, count in v.modem.counters.items()})
    v.wire, v.modem = _daemon_ports(fleet, v.vid, v.port, v.acoustic)
    setup = _setup(sc, v.vid, fleet.params, fleet.tables)
    try:
        snapshot = load_snapshot(_state_dir(v), v.vid)
    except ConfigError as exc:
        v.log.log_event(t_s, LogLevel.WARNING, f"mission snapshot not used: {exc}")
        snapshot = None
    v.loop = _restarted_loop(setup, v.wire, v.modem, v.log, t_s, last, snapshot)
    v.restart_at_s = None


class _Crashes:
    """When each vehicle's daemon goes down and comes back, and the record of what happened meanwhile."""

    def __init__(self, plan: FaultPlan) -> None:
        self.pending: list[tuple[int, DaemonCrashFault]] = sorted(plan.crashes(), key=lambda p: p[1].at_s)
        self.records: dict[int, dict[str, Any]] = {}
        self._open: dict[int, tuple[int, Counter[str], dict[int, int]]] = {}  # vid -> (fault, at crash)

    def step(self, t_s: float, vehicles: Sequence[_Vehicle], fleet: _Fleet) -> None:
        """At a control tick: the crashes and restarts due by ``t_s``."""
        by_id = {v.vid: v for v in vehicles}
        for v in vehicles:
            if v.restart_at_s is not None and t_s >= v.restart_at_s - 1e-9:
                _restart(v, fleet, t_s)
                self._close(v, t_s, vehicles, restarted=True)
        while self.pending and self.pending[0][1].at_s <= t_s + 1e-9:
            i, f = self.pending.pop(0)
            v = by_id[f.vehicle]
            if not v.running:
                continue  # the schema refuses overlapping crashes of one vehicle; nothing to stop
            _crash(v, t_s)
            if f.restart_after_s is not None:
                v.restart_at_s = f.at_s + f.restart_after_s
            mode_tx = {o.vid: o.counters("acoustic").get("tx.mode", 0) for o in vehicles}
            at_crash = Counter(
                command_timeouts=v.board.counters["command_timeouts"],
                mavlink=v.unheard["mavlink"],
                acoustic=v.unheard["acoustic"],
            )
            self._open[v.vid] = (i, at_crash, mode_tx)
            self.records[i] = {"active_from_s": t_s, "active_until_s": None, "effect": {}}

    def pending_restart(self, vehicles: Sequence[_Vehicle]) -> bool:
        return any(v.restart_at_s is not None for v in vehicles)

    def finish(self, t_s: float, vehicles: Sequence[_Vehicle]) -> None:
        for v in vehicles:
            if v.vid in self._open:
                self._close(v, t_s, vehicles, restarted=False)

    def _close(self, v: _Vehicle, t_s: float, vehicles: Sequence[_Vehicle], restarted: bool) -> None:
        i, at_crash, mode_tx = self._open.pop(v.vid)
        record = self.records[i]
        record["active_until_s"] = t_s
        board = Counter(v.board.counters)
        record["effect"] = {
            "restarted_at_s": t_s if restarted else None,
            "board_command_timeouts": board["command_timeouts"] - at_crash["command_timeouts"],
            "unheard": {
                "mavlink": v.unheard["mavlink"] - at_crash["mavlink"],
                "acoustic": v.unheard["acoustic"] - at_crash["acoustic"],
            },
            "mode_frames_sent_while_down": {
                str(o.vid): o.counters("acoustic").get("tx.mode", 0) - mode_tx[o.vid] for o in vehicles if o is not v
            },
            "log_files": [p.name for p in v.log_paths],
            "surfaced_at_s": _surfaced_between(v, record["active_from_s"], t_s),
        }


def _surfaced_between(v: _Vehicle, from_s: float, to_s: float) -> float | None:
    """The first tick in [from_s, to_s] at which the vehicle was at the surface (its board let it rise)."""
    for (t, _, _), depth in zip(v.truth, v.depth_m, strict=True):
        if from_s <= t <= to_s and depth == 0.0:
            return t
    return None


def _acoustic_noise(plan: FaultPlan, channel: MemoryAcousticChannel, decided: list[Reception], t_s: float) -> None:
    """Malformed frames due at each modem, handed up as its demodulator would (not in the water)."""
    for vid in channel.runner.vehicle_ids:
        for frames in plan.noise(vid, "acoustic"):
            for r in decided:
                frames.observe(r.transmission.frame)
            for frame in frames.due(t_s):
                channel.transport(vid).deliver(frame)


def _waiting_for_pick_up(v: _Vehicle) -> bool:
    """In RECOVERY and at the surface: that vehicle's mission is over.

    RECOVERY from D (the end of the path) is entered at the surface, but a failsafe's or an operator's
    RECOVERY is entered at depth and surfaces after it (once its SURFACE frame is on air): a run that
    stopped at the mode change would never show the surfacing it prescribes.
    """
    return v.loop is not None and v.loop.mode is MissionMode.RECOVERY and v.emulator.depth_state is DepthState.SURFACED


def run_scenario(
    scenario: Scenario,
    params: VehicleParams,
    tables: LookupTables,
    out_dir: Path,
    seed: int | None = None,
    speedup: float | None = None,
    progress: Callable[[float, float], None] | None = None,
    plot: bool = True,
) -> SimResult:
    """Fly ``scenario``; write summary.json, one MCAP per vehicle (and per restart) and tracks.png into ``out_dir``.

    ``plot``: False leaves tracks.png out (a campaign of runs nobody looks at: reading every log back to
    draw it is 5 % of a run, shipped twelve's 7 s of 140).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    seed = scenario.seed if seed is None else seed
    plan = FaultPlan(scenario, seed)
    vehicles, channel, clock_t, fleet = _build(scenario, params, tables, out_dir, seed, plan)
    crashes = _Crashes(plan)
    wall0 = time.perf_counter()
    steps = math.floor(scenario.duration_s / PHYSICS_DT_S + 1e-9)
    t = 0.0
    with _frozen_heap():
        for k in range(1, steps + 1):
            t = round(k * PHYSICS_DT_S, 9)
            clock_t[0] = t
            for v in vehicles:
                v.board.step(t)
            decided = channel.advance(t)
            _acoustic_noise(plan, channel, decided, t)
            if k % CONTROL_EVERY == 0:
                crashes.step(t, vehicles, fleet)
                for v in vehicles:
                    if v.loop is None:
                        v.drain()
                        v.ticks.append(None)
                    else:
                        v.ticks.append(v.loop.tick(t))
                    s = v.emulator.state
                    v.truth.append((t, s.x_m, s.y_m))
                    v.depth_m.append(v.emulator.nominal_depth_m)
                running = [v for v in vehicles if v.loop is not None]
                if all(_waiting_for_pick_up(v) for v in running) and not crashes.pending_restart(vehicles):
                    break
            if speedup is not None:
                ahead = t / speedup - (time.perf_counter() - wall0)
                if ahead > 0:
                    time.sleep(ahead)
            if progress is not None and k % 200 == 0:
                progress(t, scenario.duration_s)
    wall = time.perf_counter() - wall0
    crashes.finish(t, vehicles)
    for v in vehicles:
        if v.running:
            v.log.close()
        v.board.close()
    summary = _summary(scenario, vehicles, channel.counters, t, wall, seed)
    summary["faults"] = plan.records(
        t,
        {v.vid: {**v.emulator.dvl.fault_counts, **v.emulator.gps.fault_counts} for v in vehicles},
        channel.runner.window_counters,
        crashes.records,
        {v.vid: v.emulator.commands_overridden for v in vehicles},
    )
    summary["wires"] = {str(v.vid): _wire_counters(v) for v in vehicles}
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if not plot:
        return SimResult(summary, out_dir)
    try:
        from autonomy.flightlog.plot import plot as draw_tracks

        waypoints = [(float(w[0]), float(w[1])) for w in scenario.path.waypoints]
        truth = [
            CircleObstacle((o.center[0], o.center[1]), o.radius_m, scenario.formation.safety_distance_m)
            for o in scenario.obstacles
            if isinstance(o, CircleObstacleSection)
        ]
        polygons = [
            [(float(n), float(e)) for n, e in o.vertices]
            for o in scenario.obstacles
            if isinstance(o, PolygonObstacleSection)
        ]
        draw_tracks([p for v in vehicles for p in v.log_paths], out_dir / "tracks.png", waypoints, truth, polygons)
    except Exception as exc:  # the picture is a convenience: a plotting failure must not lose the summary
        (out_dir / "tracks.error.txt").write_text(f"{type(exc).__name__}: {exc}\n")
    return SimResult(summary, out_dir)


@contextlib.contextmanager
def _frozen_heap() -> Iterator[None]:
    """The objects alive when the run starts left out of the garbage collector's scans until it ends.

    A full collection walks every tracked object, and at the start of a run
    those are about 140 000 (mostly the imported libraries' and the fleet's),
    none of which becomes garbage while the fleet flies: frozen
    (``gc.freeze``), they are not walked, and the full collections of a
    paper-fig6 run cost a third as much.  They go back to the collector
    afterwards, so a process that runs many scenarios (the tests) frees them
    as before.
    """
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


_SEND_SIDE_DROPS = frozenset({"non_finite_command", "stale", "queue_full", "invalid"})
"""Drop counters of what an end refused to send, not of what it received."""


def _wire_counters(v: _Vehicle) -> dict[str, Any]:
    """Each receiving end's traffic and refusals as its own counters say (every daemon's, at the vehicle's end).

    ``tx`` and ``rx``: messages (MAVLink) or frames (acoustic) sent and taken; ``drop``: what it received
    and refused, by cause (its ``drop.<cause>`` counters less the send side's); ``unheard``: what reached
    the daemon's end while it was down.
    """

    def end(counters: Counter[str], tx: str, rx: str, unheard: int | None = None) -> dict[str, Any]:
        out: dict[str, Any] = {
            "tx": sum(n for key, n in counters.items() if key.startswith(tx)),
            "rx": sum(n for key, n in counters.items() if key.startswith(rx)),
            "drop": {
                cause: n
                for key, n in sorted(counters.items())
                if key.startswith("drop.") and (cause := key.split(".", 1)[1]) not in _SEND_SIDE_DROPS
            },
        }
        if unheard is not None:
            out["unheard"] = unheard
        return out

    return {
        "mavlink.autonomy": end(v.counters("mavlink"), "tx.", "rx.", v.unheard["mavlink"]),
        "mavlink.board": end(v.board_side.counters, "tx.", "rx."),
        "acoustic": end(v.counters("acoustic"), "tx.frame", "rx.frame", v.unheard["acoustic"]),
    }


# ------------------------------------------------------------------ scoring (the truth)


def _trace_vehicle(vehicles: list[_Vehicle]) -> _Vehicle:
    """Whose modes are the formation's: the lowest id whose daemon never went down (it followed every decision
    the fleet took; the lowest id of all when every daemon went down)."""
    return next((v for v in vehicles if not v.went_down), vehicles[0])


def _mode_trace(vehicles: list[_Vehicle]) -> list[dict[str, Any]]:
    """The formation's mode: the changes of :func:`_trace_vehicle`."""
    trace: list[dict[str, Any]] = []
    for t, mode, pattern in _trace_vehicle(vehicles).all_mode_changes():
        if trace and trace[-1]["mode"] == mode.name:
            continue
        trace.append({"t": t, "mode": mode.name, "pattern": pattern.name.lower()})
    return trace


def _robustness(vehicles: list[_Vehicle]) -> dict[str, Any]:
    """How hard the run was on the controller and the mission: relaxations, safe stops, aborts, declared stops.

    ``relaxations``: spells of the controller giving way, by the furthest level (every vehicle's live loop);
    ``safe_stops``: the spells that reached the safe stop; ``aborts``: vehicles that went to ABORT (a fault);
    ``stops``: each declared stop (a safe stop held past its limit), with its reason; ``stalls``: each time
    the dead-end watchdog moved the mission on (MissionEvent.STALLED), with the mode it found stuck;
    ``hull_echoes``: range-finder returns the vehicles took as a neighbour's hull (a contact, not a rock);
    ``obstacles_cleared``: obstacles gone from a vehicle's map because its range finder looked through them;
    ``obstacles_trimmed``: obstacles that lost only the points it looked through (a hull's echoes that had
    joined a rock).
    """
    spells: Counter[str] = Counter()
    for v in vehicles:
        if v.loop is not None:
            spells.update({str(k): n for k, n in v.loop.relaxation_spells.items()})
    safe_stops = spells.pop(str(Relaxation.SAFE_STOP), 0)
    stops = [
        {"vehicle": a.vehicle_id, "t_s": a.t_s, "reason": a.detail}
        for v in vehicles
        if v.loop is not None
        for a in v.loop.failsafe_actions
        if a.response is FailsafeResponse.SAFE_STOP
    ]
    aborts = sum(any(mode is MissionMode.ABORT for _, mode, _ in v.all_mode_changes()) for v in vehicles)
    return {
        "relaxations": {str(r): spells.get(str(r), 0) for r in RELAXATION_LEVELS},
        "safe_stops": safe_stops,
        "aborts": aborts,
        "hull_echoes": sum(sum(v.loop.hull_echoes.values()) for v in vehicles if v.loop is not None),
        "obstacles_cleared": sum(v.loop.avoid.map.cleared for v in vehicles if v.loop is not None),
        "obstacles_trimmed": sum(v.loop.avoid.map.trimmed for v in vehicles if v.loop is not None),
        "stops": sorted(stops, key=lambda s: (s["t_s"], s["vehicle"])),
        "stalls": sorted(
            (
                {"vehicle": v.vid, "t_s": t, "mode": m.name}
                for v in vehicles
                if v.loop is not None
                for t, m in v.loop.stalls
            ),
            key=lambda s: (s["t_s"], s["vehicle"]),
        ),
    }


RELAXATION_LEVELS = (Relaxation.COHESION, Relaxation.SPEED, Relaxation.SAFETY_MARGIN)
"""The levels a relaxation spell is counted at in the summary (the safe stop is counted on its own)."""


def _contacts(vehicles: list[_Vehicle]) -> list[dict[str, Any]]:
    """Every contact the boards reported (each vehicle of a pair reports its own), in time order."""
    out = [contact_entry(c.t_s, v.vid, c) for v in vehicles for c in v.emulator.contacts]
    return sorted(out, key=lambda c: (c["t_s"], c["vehicle"]))


def _stage_ms(vehicles: list[_Vehicle]) -> dict[str, dict[str, float | None]]:
    """Each stage of the loop's tick (autonomy/vehicle/timing.py), the worst vehicle's p99 and max (ms of this
    machine's wall clock: what a vehicle computer would spend, not when anything happened)."""
    out: dict[str, dict[str, float | None]] = {}
    for v in vehicles:
        if v.loop is None:
            continue
        for stage, f in v.loop.stage_times.figures().items():
            cell = out.setdefault(stage, {"p99": None, "max": None})
            for key, figure in (("p99", f["p99_ms"]), ("max", f["max_ms"])):
                held = cell[key]
                if figure is not None:
                    cell[key] = figure if held is None else max(held, figure)
    return out


def _track(v: _Vehicle) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(T,) times and (T, 2) true north-east positions of every tick."""
    a = np.array(v.truth, dtype=np.float64).reshape(-1, 3)
    return a[:, 0], a[:, 1:]


def _reached(v: _Vehicle, goal: Sequence[float]) -> bool:
    """In RECOVERY, and its track on the path (A-C) came within the goal radius of the last waypoint.

    Judged on the path, not at the end of the run: a vehicle surfacing and
    waiting for pick-up drifts with the current, which is no fault of the
    mission.  Nor only at its last tick on the path: the formation flies on
    past the last waypoint until the coordinator's D reaches each vehicle, a
    TDMA cycle later or, with frames lost, several (30 % loss on
    `lossy-link` put one 60 m past it).
    """
    if v.loop is None or v.loop.mode is not MissionMode.RECOVERY:
        return False
    path_modes = (MissionMode.A, MissionMode.B, MissionMode.C)
    on_path = [v.truth[i][1:] for i, tick in enumerate(v.ticks) if tick is not None and tick.mode in path_modes]
    return reached_on_path(np.array(on_path, dtype=np.float64).reshape(-1, 2), goal)


def _summary(
    scenario: Scenario, vehicles: list[_Vehicle], acoustic: Counter[str], sim_t: float, wall_s: float, seed: int
) -> dict[str, Any]:
    world = scenario.world()
    goal = scenario.path.waypoints[-1]
    contacts = _contacts(vehicles)
    collisions = contact_count({v.vid: v.emulator.contacts for v in vehicles})
    tracks = {v.vid: _track(v) for v in vehicles}
    clearance, rock_at = nearest_rock(world, tracks)
    n = min(len(v.truth) for v in vehicles)
    separation, nearest_pair = closest_pair(
        tracks[vehicles[0].vid][0][:n],
        [v.vid for v in vehicles],
        np.stack([tracks[v.vid][1][:n] for v in vehicles]),
        np.array([v.depth_m[:n] for v in vehicles], dtype=np.float64),
    )
    ekf_err: list[float] = []
    slot_err: list[float] = []
    steps_ms: list[float] = []
    for v in vehicles:
        for tick, (_, x, y) in zip(v.ticks, v.truth, strict=True):
            if tick is None:
                continue  # its daemon was down: no estimate, no slot, no decision
            ekf_err.append(math.hypot(tick.estimate.x_m - x, tick.estimate.y_m - y))
            if tick.mode is MissionMode.A:
                slot_err.append(math.hypot(tick.slot_ne_m[0] - x, tick.slot_ne_m[1] - y))
            if tick.decision is not None and tick.decision.relooked:
                steps_ms.append(tick.decision.compute_ms)
    formation_err: list[float] = []
    for i in range(n):
        for a in range(len(vehicles)):
            for b in range(a + 1, len(vehicles)):
                va, vb = vehicles[a], vehicles[b]
                ta, tb = va.ticks[i], vb.ticks[i]
                if abs(va.depth_m[i] - vb.depth_m[i]) >= VERTICAL_CLEAR_M:
                    continue  # one above the other: no formation to keep
                if ta is not None and tb is not None and ta.mode is MissionMode.A and tb.mode is MissionMode.A:
                    _, xa, ya = va.truth[i]
                    _, xb, yb = vb.truth[i]
                    dx = (xa - xb) - (ta.slot_ne_m[0] - tb.slot_ne_m[0])
                    dy = (ya - yb) - (ta.slot_ne_m[1] - tb.slot_ne_m[1])
                    formation_err.append(math.hypot(dx, dy))
    reached = all(_reached(v, goal) for v in vehicles)
    trace = _mode_trace(vehicles)
    sent = acoustic.get("tx.frame", 0)
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "seed": seed,
        "sim_time_s": sim_t,
        "wall_time_s": wall_s,
        "speedup": sim_t / wall_s if wall_s > 0 else None,
        **truth_figures(reached, collisions, contacts, (clearance, rock_at), (separation, nearest_pair)),
        "cross_track_rms_m": rms_or_none(slot_err),
        "formation_error_rms_m": rms_or_none(formation_err),
        "ekf_position_rms_m": rms_or_none(ekf_err),
        "mode_trace": trace,
        "failsafe_actions": [
            {
                "t_s": a.t_s,
                "vehicle": a.vehicle_id,
                "failsafe": a.failsafe.value,
                "response": a.response.value,
                "detail": a.detail,
            }
            for a in sorted(
                (a for v in vehicles for a in v.failsafe_actions + ([] if v.loop is None else v.loop.failsafe_actions)),
                key=lambda a: (a.t_s, a.vehicle_id),
            )
        ],
        "final_modes": {str(v.vid): None if v.loop is None else v.loop.mode.name for v in vehicles},
        **_robustness(vehicles),
        "stage_ms": _stage_ms(vehicles),
        "mpc_step_ms": {
            "p50": percentile_or_none(steps_ms, 50),
            "p99": percentile_or_none(steps_ms, 99),
            "max": max(steps_ms) if steps_ms else None,
        },
        "acoustic": {
            "frames_sent": sent,
            "frames_delivered": acoustic.get("delivered", 0),
            "bytes_sent": acoustic.get("tx.bytes", 0),
            "mean_bps_per_vehicle": 8.0 * acoustic.get("tx.bytes", 0) / max(sim_t, 1e-9) / len(vehicles),
            "lost": {k.split(".", 1)[1]: c for k, c in acoustic.items() if k.startswith("lost.")},
        },
    }
    failures = expect_failures(
        scenario.expect, reached, [m["mode"] for m in trace], summary["min_clearance_m"], collisions
    )
    summary["expect_ok"] = not failures
    summary["expect_failures"] = failures
    return summary
