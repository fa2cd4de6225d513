"""One vehicle's loop, tick by tick: the one place where its data flow is visible.

::

    board frames -> EKF -> obstacle map -> mission automaton -> formation reference
        -> RAS-MPC -> actuator command out;   log records and acoustic messages out

:class:`VehicleLoop` is driven by a clock it does not own: the lockstep
simulator calls :meth:`VehicleLoop.tick` on simulated time with in-memory
transports, the daemon on the real clock with UDP, CAN and Zenoh.  The loop
sees the world only through its ports: the board wire (sensor frames in,
commands out), the acoustic modem (what its neighbours said, never their
truth), and optionally a flight log.

Each tick:

1. frames from the board -> the EKF (and the range pings -> the obstacle map);
2. what the modem delivered: neighbours' NAV (progress, position), MODE
   decisions, OBSTACLE and SURFACE messages;
3. the events this tick raises -> the automaton / coordinator -> actions;
4. the virtual point's progress, coordinated with the neighbours;
5. this vehicle's slot reference and the neighbours' predictions;
6. the controller's step -> the actuator command to the board;
7. what to tell the fleet (NAV each TDMA cycle, MODE when the coordinator
   decides), and the log.

Steps 1 and 6 are :mod:`autonomy.vehicle.stages`' (``take_frames``,
``steer``): the benchmarks that fly one vehicle without a mission run the
same two.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from autonomy.control import ControlContext, Controller, make_controller
from autonomy.control.coast import COAST_LOOKAHEAD_S, clear_coast_heading_rad, coast_margins_m, coast_rudder_rad
from autonomy.control.config import DEFAULT_SETTINGS, ControllerSettings
from autonomy.control.cost import circles_ne_m, coast_tail_ne_m, obstacle_clearance_m
from autonomy.control.mpc import RECOVERY_TOLERANCE_M
from autonomy.control.path import Path, corner_radius_m
from autonomy.control.types import ControlDecision, ControlStatus, LegReference, Relaxation
from autonomy.estimation.ekf import Health, NavigationEkf
from autonomy.flightlog.topics import LogLevel, VehicleLog
from autonomy.formation import (
    CoordinationConfig,
    FormationState,
    NeighbourReport,
    Pattern,
    ProgressReport,
    ProgressState,
    SlotReference,
    dead_reckon_ne_m,
    predict_neighbours,
    slot_leg_index,
    slot_leg_reference,
    slot_reference,
    step_progress,
)
from autonomy.formation.contacts import (
    HULL_EXTENT_MAX_M,
    ContactTrack,
    contact_predictions,
    continues_run,
    echo_point_ne_m,
    live_tracks,
    nearest_neighbour,
    nearest_track,
    on_mapped_obstacle,
    run_extent_m,
    start_track,
    update_track,
)
from autonomy.formation.patterns import slot_offsets
from autonomy.formation.reference import (
    end_shortfall_m,
    formation_corner_radius_m,
    measured_progress_m,
    path_heading_rad,
    path_point_ne_m,
)
from autonomy.lookup.tables import LookupTables
from autonomy.mission import (
    ANTICIPATED_EVENTS,
    Action,
    ActionKind,
    CoordinatorConfig,
    MissionContext,
    MissionEvent,
    Outcome,
    VehicleMission,
    decision_from_message,
    decision_to_message,
    live_ids,
    on_decision,
    on_event,
    on_heard,
    on_tick,
    start_mission,
    unwrap_seq,
)
from autonomy.mission.automaton import assembling
from autonomy.mission.coordinator import MODE_SEQ_MODULO
from autonomy.obstacles.corridor import LateralShift
from autonomy.records import Estimate
from autonomy.vehicle.avoidance import Avoidance, AvoidanceConfig
from autonomy.vehicle.board_contacts import ContactReports
from autonomy.vehicle.failsafe import (
    FailsafeAction,
    FailsafeKind,
    FailsafeLimits,
    FailsafeMonitor,
    FailsafeResponse,
    TickObservation,
)
from autonomy.vehicle.stages import launch_ekf, log_step, steer, take_frames
from autonomy.vehicle.timing import StageTimes
from bridge.acoustic.mac import SOUND_SPEED_MPS, air_time_s
from bridge.acoustic.messages import (
    FormationPattern,
    ModeMessage,
    NavHealth,
    NavMessage,
    ObstacleMessage,
    SurfaceEvent,
    SurfaceMessage,
)
from bridge.acoustic.modem import AcousticModem
from bridge.angles import wrap_pi
from bridge.board import BoardWire
from bridge.records import (
    ActuatorCommand,
    ActuatorFrame,
    ContactFrame,
    DepthRequest,
    DepthState,
    DepthStateFrame,
    GpsFrame,
    MissionMode,
    RangeFrame,
    SensorFrame,
)
from vehicle_model import VehicleParams

__all__ = ["VehicleLoop", "VehicleSetup", "VehicleTick"]

_SUBMERGED_MODES = frozenset({MissionMode.LOITER, MissionMode.A, MissionMode.B, MissionMode.C})
_STOPPED_MODES = frozenset({MissionMode.IDLE, MissionMode.RECOVERY, MissionMode.ABORT})
_PATH_MODES = frozenset({MissionMode.A, MissionMode.B, MissionMode.C})
"""Modes in which the formation follows the path, and so shifts round obstacles as one."""
_RUNNING_MPS = 0.1
"""A neighbour's virtual point slower than this (m/s) between its NAVs is held: it does not fly to its slot."""
HOLD_SPEED_MPS = 0.3
"""Below this the slot reference counts as still."""
HOLD_RADIUS_M = 5.0
"""Within this of a still slot (or past it) the vehicle coasts."""
SURFACE_DRIFT_S = 120.0
"""How long a surfacing leaves a vehicle adrift: down to the surface, the fix and the data, back down."""
ARRIVAL_SLACK_M = 15.0
"""At the path's end a vehicle whose position puts it within this of its slot there has arrived."""
END_RUN_M = 40.0
"""How far past the last waypoint the virtual point runs before it stops."""
END_DECELERATION_MPS2 = 0.03
"""Its deceleration there: from 1.5 m/s over the last 37 m, so the vehicles are slow when their slots stop."""
LOITER_RADIUS_M = 10.0
LOITER_SPEED_MPS = 1.0
_FLEET_ACTIONS = frozenset(
    {ActionKind.SET_PATTERN, ActionKind.RESTORE_PATTERN, ActionKind.LOITER_HERE, ActionKind.RESUME_PATH}
)
"""What the whole formation must do at once: a coordinator holds these back until the fleet hears its decision."""
_PASSAGE_DECISIONS = frozenset({MissionEvent.PASSAGE_WIDE, MissionEvent.PASSAGE_THIN, MissionEvent.PASSAGE_BLOCKED})
_NO_WAY_ON = frozenset({ControlStatus.SAFE_STOP, ControlStatus.INFEASIBLE})
"""A lookup's safe stop, a baseline's least-bad command: no way on that keeps what is never given up."""
_LEVEL_FAILSAFES = (
    (FailsafeKind.ESTIMATOR_DEGRADED, MissionEvent.FIX_NEEDED),
    (FailsafeKind.ACOUSTIC_SILENT, MissionEvent.LINK_LOST),
    (FailsafeKind.ACOUSTIC_SILENT_LONG, MissionEvent.LINK_LOST_LONG),
)
"""The failsafes whose response is a mode of the automaton's, and the event that asks for it."""


def _extent_m(pattern: Pattern, n: int, spacing_m: float) -> tuple[float, float]:
    """(length, half width) of a pattern of n slots: their largest along and cross extents (m)."""
    offsets = slot_offsets(pattern, n, spacing_m)
    return float(np.ptp(offsets[:, 0])), float(np.max(np.abs(offsets[:, 1])))


def loiter_leg(slot_ne_m: tuple[float, float], t_s: float) -> LegReference:
    """Circle the slot: the reference point slot + R (cos wt, sin wt), flown along its tangent.

    Every vehicle uses the same phase w t on the fleet's clock, so the whole
    formation translates round a circle of radius R: the vehicles' relative
    positions never change, and loitering neighbours cannot collide.
    R = 10 m, R w = 1.0 m/s (the REMUS 100 turns on 6 m at full rudder).
    """
    w = LOITER_SPEED_MPS / LOITER_RADIUS_M
    theta = w * t_s
    point = (slot_ne_m[0] + LOITER_RADIUS_M * math.cos(theta), slot_ne_m[1] + LOITER_RADIUS_M * math.sin(theta))
    heading = theta + math.pi / 2.0  # counter-clockwise in (north, east): the tangent
    end = (point[0] + 100.0 * math.cos(heading), point[1] + 100.0 * math.sin(heading))
    return LegReference(start_ne_m=point, end_ne_m=end, along_m=0.0, t_s=t_s, speed_mps=LOITER_SPEED_MPS)


@dataclass(frozen=True)
class VehicleSetup:
    """What one vehicle knows before the mission: itself, its fleet, the mission.

    Positions NED metres from the mission origin; ``start`` is the launch pose
    (north m, east m, heading rad) the EKF starts from, as an operator enters
    it; ``surfacings`` the scheduled (time s, vehicle id) surfacings.
    """

    vehicle_id: int
    fleet_ids: tuple[int, ...]
    params: VehicleParams
    tables: LookupTables
    origin_lat_deg: float
    origin_lon_deg: float
    waypoints_ne_m: tuple[tuple[float, float], ...]
    speed_mps: float
    pattern: Pattern
    spacing_m: float
    safety_distance_m: float
    start: tuple[float, float, float]
    surfacings: tuple[tuple[float, int], ...] = ()
    controller: str = "ras_mpc"
    controller_settings: ControllerSettings = DEFAULT_SETTINGS
    coordination: CoordinationConfig = field(default_factory=lambda: CoordinationConfig(leash_m=5.0))
    """A short leash: the virtual point waits for a vehicle that is slow to start or held back."""
    ready_tolerance_m: float = 3.0
    """FORMATION_READY: this vehicle within this distance of its slot."""
    start_ramp_s: float = 40.0
    """The virtual point's speed ramps up over this after the start: vehicles start from rest."""
    ready_speed_fraction: float = 0.9
    """FORMATION_READY also needs the vehicle at this fraction of the path speed: the formation is
    assembled once it flies, not while the vehicles still spin up from rest (about a minute)."""
    acoustic_bitrate_bps: float = 80.0
    ranging_std_m: float | None = 2.0
    """1-sigma of a range to a neighbour from its frame's one-way travel time, the neighbour's own
    navigation error included (it is where its NAV says it was); None: do not range."""
    sound_speed_mps: float = SOUND_SPEED_MPS
    transmit_s: float = 20.0
    failsafe: FailsafeLimits = field(default_factory=FailsafeLimits)
    range_finder_m: float = 60.0
    """At the surface: time to take a fix and send the data before diving."""
    stall_max_s: float = 300.0
    """The dead-end watchdog (MissionEvent.STALLED): the virtual point advanced less than
    ``stall_progress_m`` for this long in LOITER, A, B or C with no operator's or lost link's hold on.
    Five minutes: a surfacing (down, fix, data, up) takes about two, an assembly one."""
    stall_progress_m: float = 5.0
    arrival_wait_s: float = 120.0
    """At the path's end, how long the fleet waits for a vehicle still short of it before D (the
    surfacing) goes on without it, saying which; a vehicle is short while its position is more than
    ARRIVAL_SLACK_M from its slot at the path's end, short of it along the path or off to one side."""


@dataclass(frozen=True)
class VehicleTick:
    """What one tick did, for the simulator's scoring and the daemon's status."""

    t_s: float
    mode: MissionMode
    pattern: FormationPattern
    estimate: Estimate
    health: Health
    slot_ne_m: tuple[float, float]
    sigma_m: float
    decision: ControlDecision | None
    command: ActuatorCommand


class VehicleLoop:
    """One vehicle: its estimator, mission, formation and controller over its ports."""

    def __init__(
        self,
        setup: VehicleSetup,
        board: BoardWire,
        modem: AcousticModem,
        log: VehicleLog | None = None,
        contact_reports: ContactReports | None = None,
    ) -> None:
        """``contact_reports``: what the board has reported touched so far (a daemon's, heard before the
        mission started); None: a fresh record."""
        self.setup = setup
        self.board = board
        self.modem = modem
        self.log = log
        self.id = setup.vehicle_id
        k = setup.params.coefficients
        self._k = k
        self.ekf: NavigationEkf = launch_ekf(k, setup.origin_lat_deg, setup.origin_lon_deg, setup.start, self._now)
        self.controller: Controller = make_controller(setup.controller, setup.tables, k, setup.controller_settings)
        self.formation = FormationState.initial(setup.pattern, setup.spacing_m, setup.fleet_ids)
        offsets = [self.formation.offset_at(i, 0.0) for i in setup.fleet_ids]
        radius = formation_corner_radius_m(corner_radius_m(k, setup.speed_mps), offsets)
        self.path = Path(setup.waypoints_ne_m, radius)
        self.progress = ProgressState(0.0, 0.0, 0.0)
        # The coordinator repeats its latest MODE in each of its slots while a vehicle is behind: once
        # every 20 s (every second cycle) a wing that missed one stayed in LOITER for 50 s while the
        # others flew B, then crossed them to its slot (gen-paper-63-short).  MODE is 27 bits; NAV, MODE
        # and an obstacle still fit a frame.
        schedule = modem.schedule
        rebroadcast_s = max(schedule.cycle_s - schedule.slot_s, schedule.slot_s)
        self.mission: VehicleMission = start_mission(
            CoordinatorConfig(self.id, frozenset(setup.fleet_ids), setup.spacing_m, rebroadcast_s=rebroadcast_s)
        )
        self._mission_pattern = FormationPattern[setup.pattern.name]
        self._t = 0.0
        self._leg = 0
        self._started = False
        self._running = False  # the virtual point advances
        self._depth = DepthState.SUBMERGED
        self._dove_back_from: DepthState | None = None
        self._surface_pending = False
        self._running_since: float | None = None
        self._on_air_until = -math.inf
        self._surfaced_ids: set[int] = set()
        self._surface_at: float | None = None
        self._surfacings = sorted(setup.surfacings)
        self._surfacing_vehicle = 0
        self._last_fix_t: float | None = None
        self._progress_reports: dict[int, ProgressReport] = {}
        # Each neighbour's progress report before its last: how fast its virtual point runs.
        self._progress_before: dict[int, ProgressReport] = {}
        self._neighbour_reports: dict[int, NeighbourReport] = {}
        self._contacts: dict[int, ContactTrack] = {}  # each hull the range finder tracks, by track number
        self._next_contact = 1
        self._sweep_max_rad = 0.0  # the widest bearing off the bow a range frame has come from (rad)
        self._range_max_m = 0.0
        # A coast's headings (control/coast.py): the one it began on, and the one it turned to, off that,
        # to keep clear (None: none).
        self._coast_from: float | None = None
        self._coast_held: float | None = None
        # The sweep's current run of returns on one surface: those not yet known to be a rock's, the last
        # return (point, world bearing of its beam), and whether the run has grown wider than a hull.
        self._run: list[tuple[tuple[float, float], RangeFrame, Estimate]] = []
        self._run_last: tuple[tuple[float, float], float] | None = None
        self._run_is_rock = False
        self.hull_echoes: Counter[int] = Counter()  # range-finder returns taken as each neighbour's hull
        self.echoes_unheard = 0  # narrow returns dropped before any neighbour was heard (hulls, most likely)
        self._end_wait_since: float | None = None
        self._surface_put_off: tuple[float, int] | None = None
        self._end_wait_over = False
        self._command = ActuatorCommand(0.0, 0.0, 0.0)
        # A coordinator's own share of its decision, held until the MODE frame has reached the fleet.
        self._held: list[Action] = []
        self._held_due: float | None = None
        self._held_deadline = math.inf
        self.mode_changes: list[tuple[float, MissionMode, FormationPattern]] = []
        self._logged_map_version = 0
        self._logged_cleared = 0  # the map's count of obstacles it looked through, as last logged
        self._logged_trimmed = 0  # ... and of those it looked partly through
        self._health = Health.OK
        # (length, half width) of each pattern for this fleet: fixed by its size and spacing.
        self._extents = {p: _extent_m(p, len(setup.fleet_ids), setup.spacing_m) for p in Pattern}
        self.avoid = Avoidance(self.id, AvoidanceConfig(safety_m=setup.safety_distance_m, range_m=setup.range_finder_m))
        self.failsafe = FailsafeMonitor(self.id, setup.failsafe)
        self.failsafe_actions: list[FailsafeAction] = []
        self.contact_reports = ContactReports() if contact_reports is None else contact_reports
        self.stage_times = StageTimes()
        """Each stage's compute time, per tick (autonomy/vehicle/timing.py)."""
        self._board_last_s: float | None = None
        self._actuator: ActuatorFrame | None = None
        self._acoustic_last_s: float | None = None
        self._degraded_since: float | None = None
        self._infeasible_since: float | None = None
        self._relaxation = Relaxation.NONE
        self._stall_mark: tuple[float, float, MissionMode] | None = None  # (since, sigma, mode)
        self.stalls: list[tuple[float, MissionMode]] = []
        """Each time the dead-end watchdog fired: when, and in which mode."""
        self.relaxation_spells: Counter[Relaxation] = Counter()
        """Spells of the controller giving way, by the furthest it went (SAFE_STOP: the safe stops)."""
        self._mission_start_s: float | None = None
        self._aborting = False
        self._faulted: set[int] = set()

    # ------------------------------------------------------------ the tick

    def _now(self) -> float:
        return self._t

    @property
    def mode(self) -> MissionMode:
        return self.mission.automaton.mode

    def tick(self, t_s: float) -> VehicleTick:
        self._t = t_s
        timer = self.stage_times
        lap = timer.begin()
        frames = self.board.poll()
        lap = timer.lap("wires", lap)
        est = self._take_frames(frames)
        self._health = self.ekf.health()
        self._degraded_since = (
            (t_s if self._degraded_since is None else self._degraded_since) if self._health is Health.DEGRADED else None
        )
        lap = timer.lap("ekf", lap)
        self._take_acoustic(t_s)
        lap = timer.lap("wires", lap)
        self._close_up(t_s)
        lap = timer.lap("automaton", lap)
        for message in self.avoid.tick(t_s, obstacle_waiting=self.modem.waiting(ObstacleMessage) > 0):
            self.modem.send(message)
        if self.log is not None and self.avoid.map.version != self._logged_map_version:
            self._logged_map_version = self.avoid.map.version
            self.log.log_obstacles(t_s, self.avoid.obstacles)
            if self.avoid.map.cleared != self._logged_cleared:
                n, self._logged_cleared = self.avoid.map.cleared - self._logged_cleared, self.avoid.map.cleared
                self.log.log_event(t_s, LogLevel.INFO, f"obstacle map: {n} obstacle(s) looked through, cleared")
            if self.avoid.map.trimmed != self._logged_trimmed:
                n, self._logged_trimmed = self.avoid.map.trimmed - self._logged_trimmed, self.avoid.map.trimmed
                self.log.log_event(
                    t_s, LogLevel.INFO, f"obstacle map: {n} obstacle(s) looked partly through, kept what was met"
                )
        lap = timer.lap("avoidance", lap)
        if not self._started:
            self._started = True
            # The formation starts where the vehicles are: the virtual point's progress is the one this
            # vehicle's launch position implies, not the path's start.  Launched in formation a few metres
            # short of it, the slots would otherwise sit that far ahead, held there by the leash for the
            # whole spin-up (5 m of slot error over paper-fig6's first minute).
            along = self.formation.offset_at(self.id, t_s)[0]
            self.progress = ProgressState(t_s, measured_progress_m(self.path, est.x_m, est.y_m, along), 0.0)
            self._raise(MissionEvent.START, t_s)
        for event in self._events(t_s, est):
            self._raise(event, t_s)
        self._check_failsafes(t_s, est)
        self._apply(on_tick(self.mission, t_s), t_s)
        self._act_held(t_s)
        lap = timer.lap("automaton", lap)
        slot, decision = self._steer(t_s, est)
        lap = timer.lap("controller", lap)
        # No decision (stopped, at the surface, coasting to a still slot): no control was asked for, so none
        # was infeasible. A timer left running over it tripped the failsafe on a vehicle already surfaced.
        infeasible = decision is not None and decision.status in _NO_WAY_ON
        self._infeasible_since = (
            (t_s if self._infeasible_since is None else self._infeasible_since) if infeasible else None
        )
        self._note_relaxation(t_s, decision)
        self._tell_fleet(t_s, est)
        lap = timer.lap("automaton", lap)
        frame = self.modem.tick(t_s)
        lap = timer.lap("wires", lap)
        if frame is not None:
            self._on_air_until = t_s + air_time_s(len(frame), self.setup.acoustic_bitrate_bps)
            if self._held and self._held_due is None and not self._telling_fleet():
                self._held_due = self._on_air_until
        if self._surface_pending and t_s >= self._on_air_until and not self._telling_fleet():
            self._surface_pending = False
            self.board.send(DepthRequest(t_s, surface=True))
        self._dive_back(t_s)
        lap = timer.lap("automaton", lap)
        if self.log is not None:
            log_step(self.log, est, self._health, decision, self._command)
        timer.lap("log", lap)
        timer.end()
        return VehicleTick(
            t_s,
            self.mode,
            self.mission.automaton.pattern,
            est,
            self._health,
            slot,
            self.progress.sigma_m,
            decision,
            self._command,
        )

    def _note_relaxation(self, t_s: float, decision: ControlDecision | None) -> None:
        """Count and log each spell of the controller giving way, by the furthest level it reached.

        A spell starts at the first lookup that gave way and ends at the first that did not (or when no
        control is asked for); within it only a step further down the ladder is a new entry.
        """
        level = Relaxation.NONE if decision is None else decision.relaxation
        if level is self._relaxation:
            return
        order = list(Relaxation)
        deeper = order.index(level) > order.index(self._relaxation)
        if level is not Relaxation.NONE and deeper:
            self.relaxation_spells[level] += 1
            if self.log is not None:
                kept = "" if decision is None or math.isnan(decision.safety_m) else f", d_s {decision.safety_m:.1f} m"
                severity = LogLevel.ERROR if level is Relaxation.SAFE_STOP else LogLevel.WARNING
                self.log.log_event(t_s, severity, f"controller gave way: {level.value}{kept}")
        elif level is Relaxation.NONE and self.log is not None:
            self.log.log_event(
                t_s, LogLevel.INFO, f"controller back to every constraint (from {self._relaxation.value})"
            )
        self._relaxation = level if (deeper or level is Relaxation.NONE) else self._relaxation

    # ------------------------------------------------------------ 1: frames

    def _take_frames(self, frames: Sequence[SensorFrame]) -> Estimate:
        before = sum(self.ekf.reanchored.values())
        est = take_frames(self.ekf, frames, self._on_frame)
        if self.log is not None:
            self.log.log_frames(frames)
            if sum(self.ekf.reanchored.values()) > before:
                # The filter had left its sensors: an operator should know it was put back, and on what.
                told = ", ".join(f"{sensor} {n}" for sensor, n in sorted(self.ekf.reanchored.items()))
                self.log.log_event(
                    self._t,
                    LogLevel.WARNING,
                    f"estimator re-anchored: a sensor gated out for {self.ekf.config.lockout_s:g} s on end "
                    f"(re-anchors so far: {told})",
                )
        return est

    def _on_frame(self, frame: SensorFrame) -> None:
        """What one frame means besides the EKF's update (which it has had): board alive, map, depth, fix, contact."""
        self._board_last_s = self._t
        if isinstance(frame, ActuatorFrame):
            self._actuator = frame
        if isinstance(frame, RangeFrame):
            self._on_return(frame)
        elif isinstance(frame, DepthStateFrame):
            self._on_depth(frame)
        elif isinstance(frame, GpsFrame):
            self._last_fix_t = frame.t_s
        elif isinstance(frame, ContactFrame) and self.contact_reports.take(frame) and self.log is not None:
            self.log.log_event(frame.t_s, LogLevel.ERROR, f"the board reports a {frame.describe()}")

    @property
    def contacts(self) -> list[ContactFrame]:
        """Every contact the board reported, once each (stamped on this loop's clock)."""
        return self.contact_reports.contacts

    def _on_return(self, frame: RangeFrame) -> None:
        """One ping: a return joins the sweep's run it continues; a run that closes goes to the map or a track.

        A run wider than a hull is a rock's and is mapped as it comes; a narrow one waits for its end (the
        next ping, 50 ms on) to know it stayed narrow (autonomy/formation/contacts.py).
        """
        # What the sweep covers, as its own frames show it: where a hull it is not fixing again may be unseen.
        self._sweep_max_rad = max(self._sweep_max_rad, abs(frame.bearing_rel_rad))
        self._range_max_m = frame.max_range_m
        self.avoid.look(frame, self.ekf.estimate())  # every beam shows water up to its return, whatever it met
        if frame.range_m is None:
            self._close_run()
            return  # no return: nothing to map (and most pings in open water)
        # The map lives in this vehicle's own navigation frame: its position error moves the
        # vehicle and what it sees together, and the RAS-MPC tube already widens by it, so the
        # points carry only the sensor's own errors (range noise, heading).
        est = dataclasses.replace(self.ekf.estimate(), position_std_m=0.0)
        point = echo_point_ne_m(est, frame)
        last = self._run_last
        if last is not None:
            step_m = frame.range_m * abs(float(wrap_pi(est.psi_rad + frame.bearing_rel_rad - last[1])))
            if not continues_run(last[0], point, step_m):
                self._close_run()
        self._run_last = (point, est.psi_rad + frame.bearing_rel_rad)
        if self._run_is_rock:
            self.avoid.ping(frame, est)
            return
        self._run.append((point, frame, est))
        if run_extent_m(p for p, _, _ in self._run) > HULL_EXTENT_MAX_M:
            self._run_is_rock = True
            for _, f, e in self._run:
                self.avoid.ping(f, e)
            self._run.clear()

    def _close_run(self) -> None:
        for point, frame, est in self._run:
            if not self._hull_echo(point, frame.t_s, est):
                self.avoid.ping(frame, est)
        self._run.clear()
        self._run_last, self._run_is_rock = None, False

    def _hull_echo(self, point: tuple[float, float], t: float, est: Estimate) -> bool:
        """Take a narrow run's return as a fix of a neighbour's hull (formation/contacts.py); False: a rock's."""
        current = est.current_ne_mps
        if on_mapped_obstacle(point, self.avoid.obstacles):
            return False
        self._contacts = live_tracks(self._contacts, est, self._sweep_max_rad, self._range_max_m)
        nearest = nearest_neighbour(point, t, self._neighbour_reports.values(), current)
        if nearest is None:
            # No neighbour heard yet, at launch: a pack's hulls mapped then were rocks to fly round for
            # good (shipped `twelve` never formed), so a narrow return is dropped, and counted, while a
            # fleet is unheard; alone, there are no hulls to see.
            if len(self.setup.fleet_ids) > 1:
                self.echoes_unheard += 1
                return True
            return False
        key = nearest_track(point, t, self._contacts, current)
        if key is not None:
            track = self._contacts[key] = update_track(self._contacts[key], point, t)
        else:
            key, self._next_contact = self._next_contact, self._next_contact + 1
            track = self._contacts[key] = start_track(self._neighbour_reports[nearest[0]], point, t, current)
        self.hull_echoes[track.vehicle_id] += 1
        return True

    def _on_depth(self, frame: DepthStateFrame) -> None:
        if frame.state is self._depth:
            return  # the board's once-a-second report: no change
        self._depth = frame.state
        if frame.state is DepthState.SURFACED:
            self._raise(MissionEvent.SURFACED, frame.t_s)
            self._surface_at = frame.t_s
            self._surfaced_ids.add(self.id)
        elif frame.state is DepthState.SUBMERGED and self._surface_at is not None:
            self._surface_at = None
            self._surfaced_ids.discard(self.id)
            self._raise(MissionEvent.DIVED, frame.t_s)

    # ------------------------------------------------------------ 2: the fleet

    def _take_acoustic(self, t_s: float) -> None:
        for rx in self.modem.poll(t_s):
            src, msg = rx.source_id, rx.message
            self._acoustic_last_s = t_s
            if isinstance(msg, NavMessage):
                report = NeighbourReport(src, msg.t_s, (msg.x_m, msg.y_m), msg.heading_rad, msg.speed_mps)
                self._range_to(t_s, report, rx.travel_time_s)
                seq = unwrap_seq(msg.mode_seq, self.mission.coordinator.highest_seq)
                eligible = not msg.health & (NavHealth.ACTUATOR_FAULT | NavHealth.SENSOR_FAULT)
                self.mission = on_heard(self.mission, src, t_s, seq, eligible)
                if eligible:
                    if src in self._progress_reports:
                        self._progress_before[src] = self._progress_reports[src]
                    self._progress_reports[src] = ProgressReport(src, msg.t_s, msg.progress_m, msg.speed_mps)
                else:
                    # Aborted or failed: out of the formation, and its progress no longer pulls the fleet's.
                    self._faulted.add(src)
                    self._progress_reports.pop(src, None)
                self._neighbour_reports[src] = report
            elif isinstance(msg, ModeMessage):
                self.mission = on_heard(self.mission, src, t_s)
                decision = decision_from_message(self.mission.coordinator, msg, src, t_s)
                self._apply(on_decision(self.mission, decision, self._context(), t_s), t_s)
            elif isinstance(msg, ObstacleMessage):
                self.mission = on_heard(self.mission, src, t_s)
                self.avoid.heard(msg, src, t_s)
            elif isinstance(msg, SurfaceMessage):
                self.mission = on_heard(self.mission, src, t_s)
                if msg.event is SurfaceEvent.REQUEST:
                    self._surfaced_ids.add(msg.vehicle)
                else:
                    self._surfaced_ids.discard(msg.vehicle)
                    self._raise(MissionEvent.REJOINED, t_s)

    # ------------------------------------------------------------ 3: events and actions

    def _live_ids(self, t_s: float) -> frozenset[int]:
        return live_ids(self.mission.coordinator, t_s)  # this vehicle and every neighbour heard lately

    def _range_to(self, t_s: float, neighbour: NeighbourReport, travel_time_s: float | None) -> None:
        """Fuse the range to a neighbour that its frame's travel time gives, against where its NAV puts it.

        Cooperative navigation (one-way travel time): each vehicle dead-reckons
        on DVL and compass, and their drifts differ (a 0.25 deg compass bias is
        2 m over 500 m), so two slots 12 m apart could be 6 m apart in the
        water.  A range to where the neighbour says it was ties the two
        estimates together: it is their relative position that the formation,
        and the separation between vehicles, depend on.  The NAV's position is
        the sender's at its ``t_s``, the frame's start (the NAV is built as the
        sender's slot opens).
        """
        std = self.setup.ranging_std_m
        if std is None or travel_time_s is None or self._depth is not DepthState.SUBMERGED:
            return
        # The range is from the neighbour at the frame's start (where its NAV, built then, puts it) to this
        # vehicle at the first bit's arrival; the frame is taken a whole air time later (1.6-2.7 s at
        # 80 bps).  Both have moved on since, by much the same in formation: the neighbour is
        # dead-reckoned to now, so their relative position, which the range measures, is kept.
        at = dead_reckon_ne_m(neighbour, max(t_s, neighbour.t_s))[0]
        self.ekf.update_range(t_s, (float(at[0]), float(at[1])), travel_time_s * self.setup.sound_speed_mps, std)

    def _stalled(self, t_s: float, mode: MissionMode) -> bool:
        """The dead-end watchdog: no progress of the virtual point for ``stall_max_s`` in one mode, unheld.

        The mark moves on with every ``stall_progress_m`` of progress and every change of mode, so the
        automaton's answer to a stall (going on, another pattern) starts a fresh wait of its own.
        """
        sigma = self.progress.sigma_m
        state = self.mission.automaton
        held = state.operator_hold or state.link_hold
        mark = self._stall_mark
        if mark is None or mark[2] is not mode or sigma >= mark[1] + self.setup.stall_progress_m or held:
            self._stall_mark = (t_s, sigma, mode)
            return False
        if mode not in _SUBMERGED_MODES or t_s - mark[0] < self.setup.stall_max_s:
            return False
        self.stalls.append((t_s, mode))
        if self.log is not None:
            self.log.log_event(
                t_s,
                LogLevel.WARNING,
                f"no progress for {t_s - mark[0]:.0f} s in {mode.name} (virtual point at {sigma:.0f} m):"
                " the mission goes on another way",
            )
        self._stall_mark = (t_s, sigma, mode)
        return True

    def _context(self) -> MissionContext:
        live = self._live_ids(self._t)
        return MissionContext(
            self.id,
            self._mission_pattern,
            self._surfacing_vehicle,
            live,
            frozenset(self._surfaced_ids),
            self._health is Health.FAILED or self._aborting,
        )

    def _events(self, t_s: float, est: Estimate) -> list[MissionEvent]:
        events: list[MissionEvent] = []
        mode = self.mode
        if self._health is Health.FAILED:
            events.append(MissionEvent.FAULT)
        if mode is MissionMode.LOITER and self._ready(t_s, est):
            events.append(MissionEvent.FORMATION_READY)
        if self._surfacings and t_s >= self._surfacings[0][0] and self._surface_clear(t_s, est, self._surfacings[0][1]):
            self._surfacing_vehicle = self._surfacings[0][1]
            events.append(MissionEvent.SURFACE_DUE)
        if mode is MissionMode.C and not self.formation.in_transition(t_s) and self._formed(t_s, est):
            events.append(MissionEvent.FORMATION_RESTORED)
        if self._stalled(t_s, mode):
            events.append(MissionEvent.STALLED)
        sigma = self.progress.sigma_m
        now = self._extents[self.formation.pattern]
        mission = self._extents[self.setup.pattern]
        # A coordinator holding its share of a decision is not yet in the new mode as the fleet sees it:
        # B's characterisation, whose end every vehicle anticipates, starts with theirs.
        if not self._held:
            point = path_point_ne_m(self.path, sigma)
            seen = self.avoid.events(
                mode, t_s, point, path_heading_rad(self.path, sigma), now[1], 2.0 * mission[1], now[0]
            )
            decided = [e for e in seen if e in _PASSAGE_DECISIONS]
            if decided and self.log is not None:
                # Each vehicle decides on its own map; when they differ, this line says why they parted.
                self.log.log_event(
                    t_s,
                    LogLevel.INFO,
                    f"passage decision {decided[0].name} from ({point[0]:.0f}, {point[1]:.0f}) m: "
                    f"{self.avoid.decision_reason}",
                )
            events.extend(seen)
        if mode in _PATH_MODES and self.progress.sigma_m >= self.path.length_m - 1e-6 and self._arrived(t_s, est):
            events.append(MissionEvent.PATH_END)
        transmitted = self._surface_at is not None and t_s - self._surface_at >= self.setup.transmit_s
        if mode is MissionMode.D and transmitted and self._last_fix_t is not None:
            events.append(MissionEvent.TRANSMIT_DONE)
        # At the end of the path every vehicle surfaces; one at the surface is off the acoustic link
        # and hears no more, so once its own fix and data are sent it counts the fleet as surfaced
        # (the others were told before it went up) rather than wait for their silence to time out.
        end_of_mission = mode is MissionMode.D and self.mission.automaton.resume is MissionMode.RECOVERY
        if end_of_mission and (transmitted or self._live_ids(t_s) <= self._surfaced_ids):
            events.append(MissionEvent.ALL_SURFACED)
        return events

    def _close_up(self, t_s: float) -> None:
        """Take the vehicles that reported a fault out of the formation: the others close up its slots.

        On its last NAV before it surfaces an aborted vehicle says it is not fit
        (ACTUATOR_FAULT); each vehicle reassigns the pattern among the rest, by
        least travel, blended over the usual transition (a triangle of three
        closed to two moves no one: the rear slot left is on the port side).
        """
        members = tuple(v for v in self.formation.vehicle_ids if v not in self._faulted)
        if len(members) == len(self.formation.vehicle_ids) or self.id not in members:
            return
        gone = sorted(set(self.formation.vehicle_ids) - set(members))
        self.formation = self.formation.reassigned(self.formation.pattern, t_s, 30.0, vehicle_ids=members)
        if self.log is not None:
            self.log.log_event(t_s, LogLevel.WARNING, f"formation closed up without vehicle(s) {gone}")

    def _check_failsafes(self, t_s: float, est: Estimate) -> None:
        """Feed the failsafe monitor; an abort-class trip raises FAULT (ABORT: surface, thrust zero)."""
        if self.mode is MissionMode.IDLE:
            return
        if self._mission_start_s is None:
            self._mission_start_s = t_s
        if self.failsafe.started_s is None:
            self.failsafe.started_s = t_s  # silences count from this loop's first tick (a restart's too)
        underway = self.mode not in _STOPPED_MODES and self._depth is DepthState.SUBMERGED
        if not (self.mode in _SUBMERGED_MODES and self._depth is DepthState.SUBMERGED):
            # Off the acoustic link by design (at or on the way to the surface, stopped): not a silence.
            self._acoustic_last_s = t_s
        obs = TickObservation(
            t_s,
            self._mission_start_s,
            self._board_last_s,
            None if self._actuator is None else self._actuator.t_s,
            self._command.rudder_rad if underway else None,
            None if self._actuator is None or not underway else self._actuator.rudder_rad,
            self._health is Health.FAILED,
            self._degraded_since,
            self._acoustic_last_s if len(self.setup.fleet_ids) > 1 else t_s,
            (est.x_m, est.y_m),
            self._infeasible_since,
        )
        was_silent = FailsafeKind.ACOUSTIC_SILENT in self.failsafe.active
        for action in self.failsafe.update(obs):
            self.failsafe_actions.append(action)
            if self.log is not None:
                level = LogLevel.ERROR if action.response is FailsafeResponse.ABORT else LogLevel.WARNING
                self.log.log_event(t_s, level, f"failsafe {action.failsafe}: {action.detail} -> {action.response}")
            if action.response is FailsafeResponse.ABORT:
                self._aborting = True
                self._raise(MissionEvent.FAULT, t_s)
        # The other responses are level events, raised while their condition holds: a fix waits for A.
        active = self.failsafe.active
        for kind, event in _LEVEL_FAILSAFES:
            if kind in active:
                self._raise(event, t_s)
        if was_silent and FailsafeKind.ACOUSTIC_SILENT not in active:
            self._raise(MissionEvent.LINK_REGAINED, t_s)

    def _raise(self, event: MissionEvent, t_s: float) -> None:
        # The fleet takes a passage decision together, each vehicle its own (ANTICIPATED_EVENTS):
        # nothing to hold back for.
        out = on_event(self.mission, event, self._context(), t_s)
        self._apply(out, t_s, hold=event not in ANTICIPATED_EVENTS)

    def _apply(self, out: Outcome, t_s: float, hold: bool = True) -> None:
        before = (self.mode, self.mission.automaton.pattern)
        self.mission = out.mission
        hold = (
            hold
            and out.broadcast is not None
            and out.broadcast.mode is not MissionMode.ABORT
            and self._has_listeners(t_s)
        )
        for action in out.actions:
            if hold and action.kind in _FLEET_ACTIONS:
                self._held.append(action)
            else:
                self._act(action, t_s)
        if out.broadcast is not None:
            self.modem.send(decision_to_message(out.broadcast))
            if hold and self._held:
                self._held_due = None  # dated when the frame that carries it goes out
                schedule = self.modem.schedule
                self._held_deadline = schedule.cycle_s + schedule.slot_s + t_s
        after = (self.mode, self.mission.automaton.pattern)
        # A scheduled surfacing is done with once the fleet has taken it up (on every vehicle, leader or not).
        if (
            self._surfacings
            and self.mission.automaton.subject == self._surfacings[0][1]
            and after[0]
            in (
                MissionMode.D,
                MissionMode.LOITER,
            )
        ):
            self._surfacings.pop(0)
        if after != before:
            self.mode_changes.append((t_s, *after))
            if self.log is not None:
                self.log.log_mode(t_s, after[0], after[1].name.lower(), self.mission.coordinator.highest_seq)

    def _has_listeners(self, t_s: float) -> bool:
        return bool(self._live_ids(t_s) - {self.id})

    def _act_held(self, t_s: float) -> None:
        """Carry out the coordinator's held share of its decision once the fleet has heard it.

        Followers act on a decision as its MODE frame arrives, up to a TDMA
        cycle plus an air time after the coordinator took it (14 + 3 s on
        paper-fig6).  A coordinator acting at once would start the pattern's
        blend that much ahead of the others: the reassignment keeps vehicles
        apart only when they all blend on the same clock, and on paper-fig6
        the lead vehicle re-formed for the thin passage 16 s ahead of its
        neighbours and met them (0.1 and 0.7 m).  So the coordinator's
        pattern change, and its virtual point's stop or start, wait for the
        end of the frame that carries the decision (or a cycle and a slot,
        should that frame be lost from the queue).
        """
        if not self._held:
            return
        due = self._held_deadline if self._held_due is None else min(self._held_due, self._held_deadline)
        if t_s < due:
            return
        held, self._held = self._held, []
        for action in held:
            self._act(action, t_s)

    def _act(self, action: Action, t_s: float) -> None:
        kind = action.kind
        if kind is ActionKind.SET_PATTERN and action.pattern is not None:
            self._set_pattern(Pattern[action.pattern.name], t_s)
        elif kind is ActionKind.RESTORE_PATTERN:
            self._set_pattern(self.setup.pattern, t_s)
        elif kind is ActionKind.LOITER_HERE:
            # The start's LOITER assembles the formation on the move: vehicles launched at rest cannot
            # circle a slot, so their slots set off along the path and they spin up into them.
            self._running = self._assembling()
        elif kind is ActionKind.RESUME_PATH:
            self._running = True
        elif kind is ActionKind.SURFACE:
            # Tell the fleet first, and go up only once that (and any MODE decision) is on air:
            # a surfaced modem is off the acoustic link.
            self._surface_pending = True
            self.modem.send(SurfaceMessage(SurfaceEvent.REQUEST, self.id))
        elif kind is ActionKind.DIVE:
            self._surface_pending = False
            self.board.send(DepthRequest(t_s, surface=False))
        elif kind is ActionKind.ANNOUNCE_REJOIN:
            self.modem.send(SurfaceMessage(SurfaceEvent.DONE, self.id))
        # CHARACTERISE, TRANSMIT, BEACON, ZERO_THRUST, FINS_NEUTRAL: carried by the mode itself below

    def _dive_back(self, t_s: float) -> None:
        """Back down, once, when the vehicle is found at or rising to the surface in a mode flown at depth.

        Nothing this loop asked for: its board gave the vehicle up to its buoyancy while no autonomy
        commanded it (a restarted daemon finds it so), so the mission it resumes needs it back at depth.
        """
        up = self._depth in (DepthState.SURFACED, DepthState.SURFACING)
        if not (up and self.mode in _SUBMERGED_MODES and not self._surface_pending):
            self._dove_back_from = None
            return
        if self._dove_back_from is not self._depth:
            self._dove_back_from = self._depth
            self.board.send(DepthRequest(t_s, surface=False))

    def _set_pattern(self, pattern: Pattern, t_s: float) -> None:
        if pattern is self.formation.pattern:
            return
        self.formation = self.formation.reassigned(pattern, t_s, transition_s=30.0)

    # ------------------------------------------------------------ 4-6: steer

    def _shift(self, t_s: float) -> LateralShift | None:
        """The formation's shift round the mapped obstacles, for the width of the pattern it is becoming.

        Not the wider of that and the blend's: in C the triangle (or the transversal line of B) narrows
        into the longitudinal line before the thin passage (the decision comes a pattern transition's
        travel ahead of it), and sized for the wider pattern the shift would take the whole formation
        round the outside instead.
        """
        return self.avoid.shift(self.path, self._extents[self.formation.pattern][1])

    def _ready(self, t_s: float, est: Estimate) -> bool:
        """In LOITER: near its slot, and when assembling at the start also at speed."""
        at_speed = est.u_mps >= self.setup.ready_speed_fraction * self.setup.speed_mps
        if self._assembling() and not at_speed:
            return False
        return self._slot_error_m(t_s, est) < self.setup.ready_tolerance_m

    def _formed(self, t_s: float, est: Estimate) -> bool:
        """This vehicle, and every neighbour as last heard (dead-reckoned), near its slot in the pattern.

        The blend of the offsets ending is not the pattern restored: the last vehicle of the
        longitudinal line still has 14 m to make up to its triangle slot (paper-fig6: 18 m of slot
        error in A).  A neighbour's position is up to a TDMA cycle old, hence twice the tolerance.
        """
        if self._slot_error_m(t_s, est) >= self.setup.ready_tolerance_m:
            return False
        for report in self._neighbour_reports.values():
            stale = t_s - report.t_s > self.setup.coordination.max_age_s
            if stale or self.formation.index_of(report.vehicle_id) is None:
                continue
            x, y = dead_reckon_ne_m(report, t_s, est.current_ne_mps)[0]
            slot = self._slot(report.vehicle_id, t_s).point_ne_m
            if math.hypot(x - slot[0], y - slot[1]) >= 2.0 * self.setup.ready_tolerance_m:
                return False
        return True

    def _followed_seq(self) -> int:
        latest = self.mission.coordinator.latest
        return 0 if latest is None else latest.seq

    def _assembling(self) -> bool:
        """In the LOITER that assembles the formation at the start (not an operator's hold or a wait)."""
        return self.mode is MissionMode.LOITER and assembling(self.mission.automaton, self._context())

    def _surface_clear(self, t_s: float, est: Estimate, vehicle_id: int) -> bool:
        """Whether ``vehicle_id`` may surface where it is: its coast and drift there keep clear of the map.

        Surfaced, a vehicle has no way on and the current carries it: one that surfaced where it was held
        up beside a rock drifted onto it at 0.24 m/s for a minute (gen-paper-1007-short, 8 m inside).
        So a surfacing waits, said once, until its coast and SURFACE_DRIFT_S of drift (down to the
        surface, the fix and the data, back down) keep the obstacles' floor.  A neighbour not heard
        from is not held up: there is nothing to judge by.
        """
        if vehicle_id == self.id:
            start, speed, age = (est.x_m, est.y_m), max(est.u_mps, 0.0), 0.0
        elif (r := self._neighbour_reports.get(vehicle_id)) is not None:
            start, speed, age = r.position_ne_m, r.speed_mps, max(t_s - r.t_s, 0.0)
        else:
            return True
        obstacles = self.avoid.obstacles
        if not obstacles:
            return True
        # Coasting up from a path mode, the rudder holds the path's heading (_steer); or, with no way on, the
        # water alone.
        heading = path_heading_rad(self.path, self.path.project_sigma_m(*start))
        times = age + np.linspace(0.0, SURFACE_DRIFT_S, 25)
        drift = coast_tail_ne_m(
            np.array([[start[0], start[0]], [start[1], start[1]]]),
            np.array([heading, heading]),
            np.array([speed, 0.0]),
            est.current_ne_mps,
            times,
            self._k.coast_drag_per_m,
        )
        clearance = float(obstacle_clearance_m(drift, *circles_ne_m(obstacles)).min())
        clear = clearance >= self.setup.controller_settings.ras_mpc.safety_floor_m
        if not clear and self._surface_put_off != self._surfacings[0] and self.log is not None:
            self.log.log_event(
                t_s,
                LogLevel.WARNING,
                f"surfacing of vehicle {vehicle_id} put off: adrift there it would come within "
                f"{clearance:.1f} m of a mapped obstacle",
            )
        if not clear:
            self._surface_put_off = self._surfacings[0]
        return clear

    def _short_of_end_m(self, t_s: float, est: Estimate) -> dict[int, float]:
        """How far from its slot at the path's end (m) each vehicle is that is more than ARRIVAL_SLACK_M from it.

        Judged on each one's position (this vehicle's estimate, a neighbour's last NAV dead-reckoned to
        now), every vehicle heard lately: short along the path, or off to one side of it
        (:func:`end_shortfall_m`).
        """
        live = self._live_ids(t_s)
        short: dict[int, float] = {}
        positions = {self.id: (est.x_m, est.y_m)}
        for vid, r in self._neighbour_reports.items():
            if vid != self.id and vid in live and self.formation.index_of(vid) is not None:
                x, y = dead_reckon_ne_m(r, max(t_s, r.t_s), est.current_ne_mps)[0]
                positions[vid] = (float(x), float(y))
        for vid, (x, y) in positions.items():
            d = end_shortfall_m(self.path, x, y, self.formation.offset_at(vid, t_s))
            if d > ARRIVAL_SLACK_M:
                short[vid] = d
        return short

    def _arrived(self, t_s: float, est: Estimate) -> bool:
        """Whether the fleet is at the path's end (PATH_END may be raised), or has waited long enough.

        A formation that surfaced when its virtual point reached the end left a vehicle that had fallen
        behind round a rock 50 m short, surfacing there (gen-paper-1006-short): the point is where the
        fleet should be, not where it is.  So the end waits, up to ``arrival_wait_s``, and says so.
        """
        short = self._short_of_end_m(t_s, est)
        if not short:
            return True
        if self._end_wait_since is None:
            self._end_wait_since = t_s
            if self.log is not None:
                who = ", ".join(f"{vid} ({d:.0f} m short)" for vid, d in sorted(short.items()))
                self.log.log_event(t_s, LogLevel.INFO, f"at the path's end: waiting for vehicle(s) {who}")
        if t_s - self._end_wait_since < self.setup.arrival_wait_s:
            return False
        if self.log is not None and not self._end_wait_over:
            who = ", ".join(str(vid) for vid in sorted(short))
            self.log.log_event(
                t_s,
                LogLevel.WARNING,
                f"at the path's end: vehicle(s) {who} not there after "
                f"{self.setup.arrival_wait_s:.0f} s; the fleet goes on without them",
            )
        self._end_wait_over = True
        return True

    def _slot(self, vehicle_id: int, t_s: float) -> SlotReference:
        """A vehicle's slot now, shifted round the mapped obstacles in the modes that follow the path."""
        shift = self._shift(t_s) if self.mode in _PATH_MODES else None
        return slot_reference(
            self.path, self.formation, vehicle_id, self.progress, t_s, shift=None if shift is None else shift.at
        )

    def _slot_error_m(self, t_s: float, est: Estimate) -> float:
        ref = self._slot(self.id, t_s)
        return math.hypot(est.x_m - ref.point_ne_m[0], est.y_m - ref.point_ne_m[1])

    def _steer(self, t_s: float, est: Estimate) -> tuple[tuple[float, float], ControlDecision | None]:
        mode = self.mode
        self._contacts = live_tracks(self._contacts, est, self._sweep_max_rad, self._range_max_m)
        # At the end of the path each vehicle surfaces when D reaches it, up to a TDMA cycle after the
        # coordinator's: one that stopped its propeller at once would be run into by the others, still
        # flying their slots in A.  So it keeps flying its slot on the way up and stops once surfaced.
        flying_up = (
            mode is MissionMode.D
            and self.mission.automaton.resume is MissionMode.RECOVERY
            and self._depth is not DepthState.SURFACED
        )
        nominal = self.setup.speed_mps if self._running and (mode in _SUBMERGED_MODES or flying_up) else 0.0
        to_stop_m = self.path.length_m + END_RUN_M - self.progress.sigma_m
        nominal = min(nominal, math.sqrt(2.0 * END_DECELERATION_MPS2 * max(to_stop_m, 0.0)))
        if nominal > 0.0:
            if self._running_since is None:
                self._running_since = t_s
            nominal *= min(1.0, max(0.05, (t_s - self._running_since) / self.setup.start_ramp_s))
        along_offset = self.formation.offset_at(self.id, t_s)[0]
        measured = measured_progress_m(self.path, est.x_m, est.y_m, along_offset)
        self.progress = step_progress(
            self.progress,
            t_s,
            nominal,
            self._progress_reports.values() if nominal > 0.0 else (),
            self.setup.coordination,
            own_id=self.id,
            measured_m=measured if nominal > 0.0 else None,
            # Past the last waypoint the virtual point runs on END_RUN_M and stops, slowing on the way,
            # on every vehicle alike without a word on the link: the coordinator's D reaches the others
            # up to a TDMA cycle late (56 s for 12), and a formation that flew on until it heard D had
            # the first to surface and stop run into by those still flying behind it.
            path_length_m=self.path.length_m + END_RUN_M,
        )
        if nominal == 0.0:
            self.progress = ProgressState(t_s, self.progress.sigma_m, 0.0)
        slot = self._slot(self.id, t_s)
        # Diving back into a mission flown at depth (_dive_back) is under power, as any AUV's dive is:
        # its fins need the flow, and the fleet has flown on meanwhile.
        diving_back = mode in _SUBMERGED_MODES and self._depth is DepthState.DIVING
        stopped = (
            mode in _STOPPED_MODES
            or mode is MissionMode.D
            or (self._depth is not DepthState.SUBMERGED and not diving_back)
        )
        if stopped and not flying_up:
            # Coasting to a stop (D, RECOVERY) the rudder holds a heading: centred, the REMUS 100
            # is directionally unstable and curls off into a neighbour's lane (at the end of
            # fault-dvl-dropout-long, the first up curled 7 m across into the slot of the last one,
            # arriving).  Only IDLE and ABORT (FINS_NEUTRAL) centre the fins.
            neutral = mode in (MissionMode.IDLE, MissionMode.ABORT)
            rudder = 0.0 if neutral else self._coast_rudder_rad(t_s, est, slot.heading_rad)
            self._command = ActuatorCommand(t_s, 0.0, rudder)
            self.board.send(self._command)
            return slot.point_ne_m, None
        self._leg = slot_leg_index(self.path, self._leg, est.x_m, est.y_m, est.u_mps)
        leg = slot_leg_reference(self.path, self._leg, slot)
        if mode is MissionMode.LOITER and not self._assembling():
            leg = loiter_leg(slot.point_ne_m, t_s)
        elif leg.speed_mps < HOLD_SPEED_MPS:
            # The slot is (nearly) still: at the end of the path, or held. An AUV cannot hover, so it
            # coasts once at or past its slot rather than fly on into the vehicle ahead; short of
            # it, it closes at the tables' lowest speed.
            h = leg.heading_rad
            short_m = (slot.point_ne_m[0] - est.x_m) * math.cos(h) + (slot.point_ne_m[1] - est.y_m) * math.sin(h)
            if short_m < HOLD_RADIUS_M:
                self._command = ActuatorCommand(t_s, 0.0, self._coast_rudder_rad(t_s, est, h))
                self.board.send(self._command)
                return slot.point_ne_m, None
            leg = LegReference(leg.start_ne_m, leg.end_ne_m, leg.along_m, leg.t_s, 0.8)
        self._coast_from = self._coast_held = None  # under power again: the next coast starts afresh
        tables = self.setup.tables

        def context() -> ControlContext:
            # Built only when the controller re-plans (every 0.5 s, or on leaving its tube), not every tick.
            horizon_end = t_s + float(tables.sample_times_s[-1])
            shift = self._shift(t_s) if mode in _PATH_MODES else None
            neighbours = predict_neighbours(
                self._neighbour_reports.values(),
                t_s,
                tables.sample_times_s,
                self.id,
                self.path,
                self.formation,
                self.progress.sigma_at(horizon_end),
                current_ne_mps=est.current_ne_mps,  # a NAV's speed and heading are through the water
                # Toward their slots only in the modes that follow the path: the slot of LOITER or of the
                # surfacing is not where a vehicle flies.
                progress=self._neighbour_progress() if mode in _PATH_MODES else None,
                shift=None if shift is None else shift.at,
            )
            neighbours += contact_predictions(self._contacts, t_s, tables.sample_times_s)
            return ControlContext(self.avoid.obstacles, neighbours, self.avoid.field(est, leg, t_s))

        decision, self._command = steer(self.controller, t_s, est, leg, context, self.board)
        return slot.point_ne_m, decision

    def _coast_rudder_rad(self, t_s: float, est: Estimate, heading_on_path_rad: float) -> float:
        """The rudder of a coast: on the heading it began on, or off it to keep clear (control/coast.py)."""
        mpc = self.setup.controller_settings.ras_mpc
        if self._coast_from is None:
            # Flying the path, the fleet shares its heading and coasts on it side by side (one that held
            # its own, mid-correction, crossed into its wing at the end of gen-legs-46-short); circling
            # its own slot (a hold, or the RECOVERY it ended it in) a vehicle shares none, and holds its own.
            circling = self.mode is MissionMode.RECOVERY or (self.mode is MissionMode.LOITER and not self._assembling())
            self._coast_from = est.psi_rad if circling else heading_on_path_rad
        began_on = self._coast_from
        times = np.linspace(1.0, COAST_LOOKAHEAD_S, int(COAST_LOOKAHEAD_S))
        hulls = contact_predictions(self._contacts, t_s, times)
        hulls_ne_m = np.array([h.positions_ne_m for h in hulls]).reshape(-1, times.size, 2)
        centers, radii = circles_ne_m(self.avoid.obstacles)

        def margin_of(headings_rad: np.ndarray) -> np.ndarray:
            return coast_margins_m(
                (est.x_m, est.y_m),
                est.u_mps,
                headings_rad,
                est.current_ne_mps,
                times,
                self._k.coast_drag_per_m,
                hulls_ne_m,
                mpc.separation_min_m,
                centers,
                radii,
                mpc.safety_floor_m,
            )

        heading = clear_coast_heading_rad(began_on, self._coast_held, margin_of, RECOVERY_TOLERANCE_M)
        self._coast_held = None if heading == began_on else heading
        return coast_rudder_rad(est, heading, self._k.rudder_max_rad)

    def _neighbour_progress(self) -> dict[int, ProgressState]:
        """Each neighbour's virtual point, at the rate its last two NAVs show, of those that fly to their slots.

        Left out: one that follows another decision (another mode or pattern, so another slot), and one
        whose virtual point stood still, or whose NAV before its last is too old to tell.  A vehicle held by
        a lost link keeps the MODE number it follows and circles where it is while its virtual point stands
        still; taken to fly to that slot, 11 m behind it, it was a phantom that stopped its wing
        (acoustic-silence)."""
        # The coordinator's record keeps the MODE number each neighbour's NAVs said it follows; compared
        # as the wire carries it (a NAV's 0, no decision yet, unwraps to 256).
        mine, out = self._followed_seq() % MODE_SEQ_MODULO, {}
        for vid, r in self._progress_reports.items():
            before = self._progress_before.get(vid)
            theirs = self.mission.coordinator.neighbour(vid)
            if before is None or theirs is None or theirs.mode_seq % MODE_SEQ_MODULO != mine:
                continue
            dt = r.t_s - before.t_s
            if not 0.0 < dt <= self.setup.coordination.max_age_s:
                continue
            rate = (r.progress_m - before.progress_m) / dt
            if rate >= _RUNNING_MPS:
                out[vid] = ProgressState(r.t_s, r.progress_m, min(rate, self.setup.coordination.speed_max_mps))
        return out

    # ------------------------------------------------------------ 7: tell the fleet

    def _telling_fleet(self) -> bool:
        """A MODE or SURFACE message still waits for this vehicle's slot."""
        return any(isinstance(m, ModeMessage | SurfaceMessage) for m in self.modem.queue.pending())

    def _tell_fleet(self, t_s: float, est: Estimate) -> None:
        # The NAV is built as this vehicle's slot opens, so it says where the vehicle is when the frame
        # starts: queued a TDMA cycle early it was up to 14 s (20 m) old on arrival, too old to range against.
        if not self.modem.slot_open(t_s):
            return
        health = NavHealth.OK if self._health is Health.OK else NavHealth.ESTIMATOR_DEGRADED
        if self._health is Health.FAILED:
            health |= NavHealth.SENSOR_FAULT
        if self.mode in (MissionMode.ABORT, MissionMode.IDLE):
            health |= NavHealth.ACTUATOR_FAULT  # not fit to coordinate: the others pass over this vehicle
        speed = math.hypot(est.u_mps, est.v_mps)
        self.modem.send(
            NavMessage(
                t_s,
                est.x_m,
                est.y_m,
                est.psi_rad,
                min(speed, 3.0),
                self.progress.sigma_m,
                # The decision this vehicle follows, not the highest number it has heard of: a vehicle
                # that learnt a newer number from a neighbour's NAV but never got that MODE frame must
                # still look behind to the coordinator, who re-broadcasts (lossy-link: one stayed in the
                # start's LOITER all mission).
                self._followed_seq() % 256,
                health,
            )
        )

    # ------------------------------------------------------------ for the daemon: the operator, a restart

    def raise_event(self, event: MissionEvent, t_s: float) -> None:
        """Act now on an event from outside the loop: the operator's (the ground station), a daemon's failsafe."""
        self._t = t_s
        self._raise(event, t_s)

    @property
    def mission_started_s(self) -> float | None:
        """When this loop's mission started (its first tick out of IDLE, or as resumed), on the mission clock."""
        return self._mission_start_s

    def resume_point(self) -> tuple[int, tuple[tuple[float, int], ...]]:
        """(the path leg tracked, the scheduled surfacings not yet taken up): what a restart needs besides the
        public state (mission, formation, progress, obstacle map)."""
        return self._leg, tuple(self._surfacings)

    def resume(
        self,
        t_s: float,
        mission: VehicleMission,
        progress_m: float,
        leg_index: int,
        surfacings: Sequence[tuple[float, int]],
        mission_start_s: float | None = None,
    ) -> None:
        """Carry on, from ``t_s``, a mission this vehicle flew before a restart, instead of starting one.

        ``mission_start_s``: when the mission started on the mission clock, for the mission-time
        failsafe (None: now).

        The caller restores what is public (the EKF, the formation, the obstacle map); this sets what only
        the loop holds: the mission started (no START is raised), the automaton and coordinator, the
        virtual point at ``progress_m`` (the neighbours' reports pull it back in line), the leg, the
        surfacings still due, whether the virtual point runs (as the mode's entry left it), and no start
        ramp (the fleet is under way).
        """
        self._t = t_s
        self._started = True
        self.mission = mission
        self.progress = ProgressState(t_s, progress_m, 0.0)
        self._leg = leg_index
        self._surfacings = sorted(surfacings)
        self._running = self.mode in _PATH_MODES or self.mode is MissionMode.D or self._assembling()
        self._running_since = t_s - self.setup.start_ramp_s
        self._mission_start_s = t_s if mission_start_s is None else min(mission_start_s, t_s)
        after = (self.mode, self.mission.automaton.pattern)
        self.mode_changes.append((t_s, *after))
        if self.log is not None:
            self.log.log_mode(t_s, after[0], after[1].name.lower(), self.mission.coordinator.highest_seq)
