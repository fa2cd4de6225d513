"""The mission automaton of DESIGN 5.8 as an explicit transition table.

One vehicle's automaton: its :class:`MissionState` (the wire mode of
:class:`~bridge.records.MissionMode` plus what a mode must remember), the
:class:`MissionEvent` the vehicle loop raises, guards over a frozen
:class:`MissionContext`, and the :class:`Action` records the loop carries out.
The table :data:`TRANSITIONS` is plain data, one :class:`Transition` per row
``(mode, event, guard) -> (next mode, actions, effect)``; the events a mode
does not react to are listed in :data:`IGNORED`.  For each (mode, event)
pair the rows are tried in order and the first whose guard holds fires; the
last row of every pair is unguarded (:func:`always`), so :func:`step` always
has an answer (a test checks this, and that every pair is covered exactly
once: by rows or by :data:`IGNORED`).

Two ways in:

- :func:`step` applies an event (the table).
- :func:`follow` adopts a coordinator's decision (the newest MODE message the
  vehicle has heard, :mod:`autonomy.mission.coordinator`): the decision
  carries the target, not an event, because a follower on a lossy link may
  have missed the decisions in between, and replaying events it never saw
  would be wrong.  Its actions are the target mode's entry actions
  (:data:`ENTRY_ACTIONS`), which every mode-changing row of the table also
  performs (a test checks they agree).

Which events only the coordinator acts on is data too (:data:`FLEET_EVENTS`);
the others are the vehicle's own (its faults, its depth, its operator).

Mode D remembers where it returns (``MissionState.resume``): A after one
vehicle's surfacing, RECOVERY at the end of the path.  While one vehicle is
in D, the others are in LOITER with ``resume = A`` and ``subject`` naming the
surfaced vehicle; REJOINED brings them back to A.

Two holds keep a vehicle in LOITER, and each has its own release: the
operator's (``operator_hold``: DO_SET_MODE LOITER, released by
OPERATOR_RESUME) and the lost link's (``link_hold``: LINK_LOST, released by
LINK_REGAINED).  Either may come first, both may be on at once, and the
vehicle leaves LOITER only once both are off: a link that comes back does not
end an operator's hold, and an operator's resume while every neighbour is
still silent lifts the operator's hold only (the failsafe would put a vehicle
sent on along the path straight back into its hold, LINK_LOST being a level
event); the vehicle then goes on when the link returns.

ABORT is absorbing except for OPERATOR_RESET (the operator, with no fault
active, sends the vehicle to IDLE, from where START begins a new mission).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from enum import Enum, auto

from bridge.acoustic.messages import FormationPattern
from bridge.errors import InputError
from bridge.records import MissionMode

__all__ = [
    "ANTICIPATED_EVENTS",
    "ENTRY_ACTIONS",
    "FLEET_EVENTS",
    "IGNORED",
    "INITIAL_STATE",
    "TRANSITIONS",
    "Action",
    "ActionKind",
    "Effect",
    "Guard",
    "MissionContext",
    "MissionEvent",
    "MissionState",
    "Transition",
    "follow",
    "formation_view",
    "ignored_markdown",
    "rows_for",
    "step",
    "table_markdown",
]


class MissionEvent(Enum):
    """What the vehicle loop raises; each member's docstring says who raises it and when.

    The "level" events (SURFACE_DUE, PATH_END, FORMATION_READY) may be raised
    on every tick while their condition holds: a mode that cannot act on one
    yet ignores it, and it fires again once the automaton can (a surfacing
    that falls due in B waits for A).
    """

    START = auto()
    """The operator started the mission (MAVLink MISSION_START): IDLE -> LOITER, assemble the formation."""
    FORMATION_READY = auto()
    """Assembling at the start, this vehicle is at speed within tolerance of its slot (level)."""
    OBSTACLE_IN_RANGE = auto()
    """The obstacle map holds an obstacle, not yet decided on, within range-finder range ahead of the formation."""
    PASSAGE_WIDE = auto()
    """Characterisation done: the mission's pattern fits through with d_s on both sides."""
    PASSAGE_THIN = auto()
    """Characterisation done: only a longitudinal line fits through the passage."""
    PASSAGE_BLOCKED = auto()
    """Characterisation done: nothing fits; the path is detoured round the obstacles (obstacle layer)."""
    PASSAGE_CLEARED = auto()
    """Every vehicle is past the thin passage (C: time to restore the mission's pattern)."""
    FORMATION_RESTORED = auto()
    """The blend back to the mission's pattern has finished and every vehicle, as last heard, is near its slot."""
    SURFACE_DUE = auto()
    """A scheduled (``[[surfacing]]``) or commanded surfacing of ``MissionContext.surfacing_vehicle`` is due (level)."""
    SURFACED = auto()
    """This vehicle's board reports DepthState SURFACED."""
    TRANSMIT_DONE = auto()
    """This vehicle has its GPS fix and has sent its data over the surface link."""
    DIVED = auto()
    """This vehicle's board reports DepthState SUBMERGED again after a surfacing."""
    REJOINED = auto()
    """The surfacing vehicle's SURFACE DONE message was heard: it is back under water and on the acoustic link."""
    PATH_END = auto()
    """The formation's virtual point reached the last waypoint: mission accomplished (level)."""
    ALL_SURFACED = auto()
    """Every live vehicle has reported itself surfaced (end of mission)."""
    FAULT = auto()
    """This vehicle has a fault it cannot fly with: actuator fault bits, a lost board, a diverged estimator."""
    OPERATOR_ABORT = auto()
    """The ground station commanded an abort (or DO_SET_MODE ABORT)."""
    OPERATOR_LOITER = auto()
    """The ground station commanded DO_SET_MODE LOITER: hold here until OPERATOR_RESUME."""
    OPERATOR_RESUME = auto()
    """The ground station commanded MISSION_START while the mission runs: leave an operator's LOITER."""
    OPERATOR_RECOVERY = auto()
    """The ground station commanded DO_SET_MODE RECOVERY: end the mission now, surface and wait for pick-up."""
    OPERATOR_RESET = auto()
    """The ground station commanded DO_SET_MODE IDLE: leave ABORT or RECOVERY (only with no fault active)."""
    FIX_NEEDED = auto()
    """The estimator has been DEGRADED for longer than its limit: surface for a GPS fix, then rejoin (level)."""
    LINK_LOST = auto()
    """No neighbour heard for the failsafe's first limit: hold here, on dead-reckoned neighbours (level)."""
    LINK_LOST_LONG = auto()
    """No neighbour heard for the failsafe's second limit: end the mission at the surface (level)."""
    LINK_REGAINED = auto()
    """A neighbour is heard again after LINK_LOST: leave the hold it put this vehicle in."""
    STALLED = auto()
    """The formation's virtual point has not advanced for the loop's ``stall_max_s`` in LOITER, A, B or C (level).

    The mission's dead-end watchdog: a wait whose release never came (the
    surfaced vehicle's SURFACE DONE lost, an assembly that never forms, a
    decision that never lands) or a pattern that cannot get on.  Not raised
    in a hold the operator or a lost link put on: those have their own release.
    """


FLEET_EVENTS: frozenset[MissionEvent] = frozenset(
    {
        MissionEvent.FORMATION_READY,
        MissionEvent.OBSTACLE_IN_RANGE,
        MissionEvent.PASSAGE_WIDE,
        MissionEvent.PASSAGE_THIN,
        MissionEvent.PASSAGE_BLOCKED,
        MissionEvent.PASSAGE_CLEARED,
        MissionEvent.FORMATION_RESTORED,
        MissionEvent.SURFACE_DUE,
        MissionEvent.REJOINED,
        MissionEvent.PATH_END,
        MissionEvent.ALL_SURFACED,
    }
)
"""Events about the formation: only the coordinator acts on them, and broadcasts the outcome.

A follower that perceives one (it sees the obstacle first) tells the
coordinator through its OBSTACLE or SURFACE frames and waits for the
decision.  The rest (faults, the vehicle's own depth, its operator) are
acted on at once by the vehicle concerned.
"""

ANTICIPATED_EVENTS: frozenset[MissionEvent] = frozenset(
    {
        MissionEvent.PASSAGE_WIDE,
        MissionEvent.PASSAGE_THIN,
        MissionEvent.PASSAGE_BLOCKED,
        MissionEvent.SURFACE_DUE,
        MissionEvent.REJOINED,
        MissionEvent.PATH_END,
    }
)
"""Fleet events every vehicle raises from the same data at the same time, and acts on without waiting.

The passage decision: the fleet entered B together (the coordinator holds
its own entry until its MODE frame is out), characterises for the same
time, and decides on a map whose circles are shared; each vehicle takes
its own decision at once, and the coordinator's, when it arrives up to a
TDMA cycle later, confirms it (or overrides it, should the maps have
differed).  Waiting for it cost the re-forming before a thin passage
17 s, 25 m, of the 60 m the range finder sees ahead.

A scheduled surfacing: every vehicle holds the same schedule and the same
clock, so each stops for it (or goes up) on time.  Waiting for the
coordinator's MODE frame under 30 % loss left a vehicle flying on in A for
half a minute into a fleet that had stopped in LOITER, and into one of it.
A rejoin likewise: each vehicle that hears the surfaced one's SURFACE DONE
goes on at once, and one that missed it follows the coordinator's MODE.

The path's end: every vehicle's virtual point stops at the same place
(END_RUN_M past the last waypoint), and each judges the arrival from what
it heard.  The coordinator's MODE D is repeated only until it is up, and
then the surface cuts it off the link: a vehicle that missed it coasted at
its stopped slot until the silence held it in LOITER, submerged, for the
rest of the mission (5 of 145 generated missions).
"""


class ActionKind(Enum):
    """What the vehicle loop must do; each acts on this vehicle only."""

    SET_PATTERN = auto()
    """Blend the formation to ``Action.pattern`` (the formation layer assigns slots)."""
    RESTORE_PATTERN = auto()
    """Blend the formation back to the mission's pattern (``MissionContext.mission_pattern``)."""
    LOITER_HERE = auto()
    """Freeze the virtual point's progress and hold the slot about it."""
    RESUME_PATH = auto()
    """Advance the virtual point along the path again (detoured by the obstacle layer where a leg is blocked)."""
    CHARACTERISE = auto()
    """Sweep the range finder and build the obstacles' circles; classify the passage when done."""
    SURFACE = auto()
    """Ask the board to surface (DepthRequest surface)."""
    TRANSMIT = auto()
    """At the surface: take a GPS fix (reset the EKF) and send the data."""
    DIVE = auto()
    """Ask the board to dive back to the mission depth."""
    ANNOUNCE_REJOIN = auto()
    """Send SURFACE DONE on the acoustic link so the coordinator ends the others' LOITER."""
    BEACON = auto()
    """At the surface, waiting for pick-up: report the position to the ground station."""
    ZERO_THRUST = auto()
    """Command zero rpm."""
    FINS_NEUTRAL = auto()
    """Command the rudder to neutral."""


@dataclass(frozen=True)
class Action:
    """One thing to do; only SET_PATTERN carries an argument."""

    kind: ActionKind
    pattern: FormationPattern | None = None

    def __post_init__(self) -> None:
        if (self.kind is ActionKind.SET_PATTERN) != (self.pattern is not None):
            raise InputError(f"Action {self.kind.name}: expected a pattern with SET_PATTERN only, got {self.pattern!r}")


@dataclass(frozen=True)
class MissionState:
    """One vehicle's automaton state.

    ``pattern`` is the formation pattern the vehicle flies (what a MODE
    message broadcasts).  ``resume`` is where D (or a LOITER during another
    vehicle's surfacing) returns: A or RECOVERY, None otherwise.  ``subject``
    is the surfacing vehicle (0: none, or all at the end of the path).
    ``operator_hold`` marks a LOITER the operator asked for: only
    OPERATOR_RESUME ends it.  ``link_hold`` marks the lost link's LOITER (the
    failsafe's): only LINK_REGAINED ends it.  Both are only ever on in LOITER.
    """

    mode: MissionMode = MissionMode.IDLE
    pattern: FormationPattern = FormationPattern.TRIANGLE
    resume: MissionMode | None = None
    subject: int = 0
    operator_hold: bool = False
    link_hold: bool = False


INITIAL_STATE = MissionState()


@dataclass(frozen=True)
class MissionContext:
    """What the guards may look at, built by the vehicle loop for each event.

    ``live_ids`` are the vehicles the coordinator counts as live (this one
    included); ``surfaced_ids`` those known to be at the surface.
    """

    self_id: int
    mission_pattern: FormationPattern = FormationPattern.TRIANGLE
    surfacing_vehicle: int = 0
    live_ids: frozenset[int] = frozenset()
    surfaced_ids: frozenset[int] = frozenset()
    fault_active: bool = False

    def __post_init__(self) -> None:
        if not 1 <= self.self_id <= 15:
            raise InputError(f"MissionContext.self_id: expected a vehicle id in 1..15, got {self.self_id}")
        if not 0 <= self.surfacing_vehicle <= 15:
            raise InputError(
                f"MissionContext.surfacing_vehicle: expected 0 (none) or a vehicle id in 1..15, "
                f"got {self.surfacing_vehicle}"
            )


Guard = Callable[[MissionState, MissionContext], bool]


# Guards: small pure predicates; their names are what docs/automaton.md shows.
def always(state: MissionState, ctx: MissionContext) -> bool:
    """The fallback: the last row of every (mode, event) pair."""
    return True


def _held(state: MissionState) -> bool:
    return state.operator_hold or state.link_hold


def assembling(state: MissionState, ctx: MissionContext) -> bool:
    """The LOITER at the start: not a hold (the operator's or a lost link's), not waiting for a surfaced vehicle."""
    return not _held(state) and state.resume is None


def is_subject(state: MissionState, ctx: MissionContext) -> bool:
    """This vehicle is the one whose surfacing is due."""
    return ctx.surfacing_vehicle == ctx.self_id


def another_is_subject(state: MissionState, ctx: MissionContext) -> bool:
    """Another (named) vehicle's surfacing is due: this one loiters."""
    return ctx.surfacing_vehicle not in (0, ctx.self_id)


def waiting_for_surfacing(state: MissionState, ctx: MissionContext) -> bool:
    """Loitering while another vehicle is up, and no hold (the operator's or a lost link's) besides."""
    return state.subject != 0 and state.resume is MissionMode.A and not _held(state)


def another_is_up(state: MissionState, ctx: MissionContext) -> bool:
    """Loitering while another vehicle is up, with or without an operator's hold."""
    return state.subject != 0 and state.resume is MissionMode.A


def held_while_surfacing(state: MissionState, ctx: MissionContext) -> bool:
    """Loitering while another vehicle is up, and held besides (by the operator or a lost link)."""
    return state.subject != 0 and state.resume is MissionMode.A and _held(state)


def surfacing_one(state: MissionState, ctx: MissionContext) -> bool:
    """D for one vehicle's surfacing: it dives again and returns to A."""
    return state.resume is MissionMode.A


def end_of_mission(state: MissionState, ctx: MissionContext) -> bool:
    """D at the end of the path: every vehicle stays up, then RECOVERY."""
    return state.resume is MissionMode.RECOVERY


def end_and_everyone_surfaced(state: MissionState, ctx: MissionContext) -> bool:
    """End of the mission and this vehicle is the last live one to surface."""
    return end_of_mission(state, ctx) and (ctx.live_ids | {ctx.self_id}) <= (ctx.surfaced_ids | {ctx.self_id})


def operator_held(state: MissionState, ctx: MissionContext) -> bool:
    """The operator holds this vehicle (DO_SET_MODE LOITER), whatever else it waits for."""
    return state.operator_hold


def link_held(state: MissionState, ctx: MissionContext) -> bool:
    """A lost link holds this vehicle, whatever else it waits for."""
    return state.link_hold


def link_held_alone(state: MissionState, ctx: MissionContext) -> bool:
    """Only a lost link holds this vehicle: no operator's hold, no other vehicle up."""
    return state.link_hold and not state.operator_hold and state.subject == 0


def pattern_restored(state: MissionState, ctx: MissionContext) -> bool:
    """The pattern has been set back to the mission's (PASSAGE_CLEARED has come)."""
    return state.pattern is ctx.mission_pattern


def no_fault(state: MissionState, ctx: MissionContext) -> bool:
    """No fault is active any more (a reset must not fly a broken vehicle)."""
    return not ctx.fault_active


class Effect(Enum):
    """How a row changes the state beyond its mode (and the pattern its actions set)."""

    KEEP = auto()
    """Nothing else changes."""
    CLEAR = auto()
    """Forget resume, subject and both holds."""
    BEGIN_SURFACING = auto()
    """Remember A as the return and ``surfacing_vehicle`` as the subject (no hold)."""
    BEGIN_END = auto()
    """Remember RECOVERY as the return; every vehicle is a subject (0) (no hold)."""
    OPERATOR_HOLD = auto()
    """Mark the operator's hold (keeps a surfacing in progress and a lost link's hold remembered)."""
    OPERATOR_RELEASE = auto()
    """Lift the operator's hold (keeps a surfacing in progress and a lost link's hold remembered)."""
    LINK_HOLD = auto()
    """Mark the lost link's hold (keeps an operator's hold remembered)."""
    LINK_RELEASE = auto()
    """Lift the lost link's hold (keeps an operator's hold and a surfacing in progress remembered)."""
    END_SURFACING = auto()
    """The surfaced vehicle is back: forget it, keep any hold."""
    BEGIN_FIX = auto()
    """Remember A as the return and this vehicle as the subject: its own surfacing for a fix (no hold)."""


@dataclass(frozen=True)
class Transition:
    """One row of the table."""

    mode: MissionMode
    event: MissionEvent
    guard: Guard
    target: MissionMode
    actions: tuple[Action, ...] = ()
    effect: Effect = Effect.KEEP


M = MissionMode
E = MissionEvent
P = FormationPattern


def _a(kind: ActionKind, pattern: FormationPattern | None = None) -> Action:
    return Action(kind, pattern)


_SAFE = (_a(ActionKind.ZERO_THRUST), _a(ActionKind.FINS_NEUTRAL), _a(ActionKind.SURFACE))
_RECOVER = (_a(ActionKind.SURFACE), _a(ActionKind.ZERO_THRUST), _a(ActionKind.BEACON))

ENTRY_ACTIONS: Mapping[MissionMode, tuple[Action, ...]] = {
    M.IDLE: (),
    M.LOITER: (_a(ActionKind.LOITER_HERE),),
    M.A: (_a(ActionKind.RESUME_PATH),),
    M.B: (_a(ActionKind.CHARACTERISE),),
    M.C: (),
    M.D: (_a(ActionKind.SURFACE),),
    M.RECOVERY: _RECOVER,
    M.ABORT: _SAFE,
}
"""What entering each mode does (the pattern is set separately); every mode-changing row includes it."""

_RUNNING = (M.LOITER, M.A, M.B, M.C, M.D)


def _rows() -> tuple[Transition, ...]:
    T = Transition
    K = ActionKind
    rows: list[Transition] = [
        T(M.IDLE, E.START, always, M.LOITER, (_a(K.RESTORE_PATTERN), _a(K.LOITER_HERE)), Effect.CLEAR),
        # LOITER: the start's assembly, an operator's hold, or waiting for a surfaced neighbour.
        T(M.LOITER, E.FORMATION_READY, assembling, M.A, (_a(K.RESUME_PATH),)),
        T(M.LOITER, E.FORMATION_READY, always, M.LOITER),
        T(M.LOITER, E.REJOINED, waiting_for_surfacing, M.A, (_a(K.RESUME_PATH),), Effect.END_SURFACING),
        T(M.LOITER, E.REJOINED, held_while_surfacing, M.LOITER, (), Effect.END_SURFACING),
        T(M.LOITER, E.REJOINED, always, M.LOITER),
        T(M.LOITER, E.OPERATOR_LOITER, always, M.LOITER, (_a(K.LOITER_HERE),), Effect.OPERATOR_HOLD),
        # A resume while a neighbour is up only lifts the hold: leaving it behind would split the fleet.
        T(M.LOITER, E.OPERATOR_RESUME, another_is_up, M.LOITER, (), Effect.OPERATOR_RELEASE),
        # Nor while the link is lost: the failsafe would hold the vehicle again at once; LINK_REGAINED goes on.
        T(M.LOITER, E.OPERATOR_RESUME, link_held, M.LOITER, (), Effect.OPERATOR_RELEASE),
        T(M.LOITER, E.OPERATOR_RESUME, always, M.A, (_a(K.RESTORE_PATTERN), _a(K.RESUME_PATH)), Effect.CLEAR),
        # A: data gathering along the path in the mission's pattern.
        T(M.A, E.OBSTACLE_IN_RANGE, always, M.B, (_a(K.SET_PATTERN, P.TRANSVERSAL_LINE), _a(K.CHARACTERISE))),
        T(M.A, E.SURFACE_DUE, is_subject, M.D, (_a(K.SURFACE),), Effect.BEGIN_SURFACING),
        T(M.A, E.SURFACE_DUE, another_is_subject, M.LOITER, (_a(K.LOITER_HERE),), Effect.BEGIN_SURFACING),
        T(M.A, E.SURFACE_DUE, always, M.A),
        # The failsafes (autonomy/vehicle/failsafe.py): a fix on the estimator's behalf, a lost link.
        T(M.A, E.FIX_NEEDED, always, M.D, (_a(K.SURFACE),), Effect.BEGIN_FIX),
        # The lost link's hold is the link's to end, the operator's the operator's: each release lifts its own.
        # A link lost in the operator's hold is remembered, so that the operator's resume waits for the link.
        T(M.LOITER, E.LINK_LOST, operator_held, M.LOITER, (), Effect.LINK_HOLD),
        T(M.LOITER, E.LINK_LOST, always, M.LOITER),
        T(M.LOITER, E.LINK_REGAINED, link_held_alone, M.A, (_a(K.RESTORE_PATTERN), _a(K.RESUME_PATH)), Effect.CLEAR),
        T(M.LOITER, E.LINK_REGAINED, link_held, M.LOITER, (), Effect.LINK_RELEASE),
        T(M.LOITER, E.LINK_REGAINED, always, M.LOITER),
        # The dead-end watchdog: a wait whose release never came goes on without it, a pattern that cannot
        # get on changes to the narrowest (the longitudinal line passes where the others cannot), and one
        # that still cannot goes back to the mission's and tries again.
        T(M.LOITER, E.STALLED, waiting_for_surfacing, M.A, (_a(K.RESUME_PATH),), Effect.END_SURFACING),
        T(M.LOITER, E.STALLED, assembling, M.A, (_a(K.RESUME_PATH),)),
        T(M.LOITER, E.STALLED, always, M.LOITER),
        T(M.A, E.STALLED, always, M.C, (_a(K.SET_PATTERN, P.LONGITUDINAL_LINE), _a(K.RESUME_PATH))),
        T(M.B, E.STALLED, always, M.C, (_a(K.SET_PATTERN, P.LONGITUDINAL_LINE), _a(K.RESUME_PATH))),
        T(M.C, E.STALLED, always, M.A, (_a(K.RESTORE_PATTERN), _a(K.RESUME_PATH))),
        # B: characterise in a transversal line, then decide.
        T(M.B, E.PASSAGE_WIDE, always, M.A, (_a(K.RESTORE_PATTERN), _a(K.RESUME_PATH))),
        T(M.B, E.PASSAGE_BLOCKED, always, M.A, (_a(K.RESTORE_PATTERN), _a(K.RESUME_PATH))),
        T(M.B, E.PASSAGE_THIN, always, M.C, (_a(K.SET_PATTERN, P.LONGITUDINAL_LINE), _a(K.RESUME_PATH))),
        # C: pass in a longitudinal line, restore, back to A.
        T(M.C, E.PASSAGE_CLEARED, always, M.C, (_a(K.RESTORE_PATTERN),)),
        T(M.C, E.FORMATION_RESTORED, pattern_restored, M.A, (_a(K.RESUME_PATH),)),
        T(M.C, E.FORMATION_RESTORED, always, M.C),
        # D: surfaced for communication.
        T(M.D, E.SURFACED, end_and_everyone_surfaced, M.RECOVERY, (_a(K.TRANSMIT), *_RECOVER)),
        T(M.D, E.SURFACED, always, M.D, (_a(K.TRANSMIT),)),
        T(M.D, E.TRANSMIT_DONE, surfacing_one, M.D, (_a(K.DIVE),)),
        T(M.D, E.TRANSMIT_DONE, always, M.D),
        T(M.D, E.DIVED, surfacing_one, M.A, (_a(K.ANNOUNCE_REJOIN), _a(K.RESUME_PATH)), Effect.CLEAR),
        T(M.D, E.DIVED, always, M.D),
        T(M.D, E.ALL_SURFACED, end_of_mission, M.RECOVERY, _RECOVER, Effect.CLEAR),
        T(M.D, E.ALL_SURFACED, always, M.D),
        # Leaving ABORT or RECOVERY needs the operator, and no fault.
        T(M.ABORT, E.OPERATOR_RESET, no_fault, M.IDLE, (), Effect.CLEAR),
        T(M.ABORT, E.OPERATOR_RESET, always, M.ABORT),
        T(M.RECOVERY, E.OPERATOR_RESET, no_fault, M.IDLE, (), Effect.CLEAR),
        T(M.RECOVERY, E.OPERATOR_RESET, always, M.RECOVERY),
    ]
    for mode in (M.A, M.B, M.C):
        # The path's end ends the mission in B and C as in A: the path can end before B decides or C's passage
        # is cleared (a passage found beside the path's end, or beyond it).  C waited for a gate 40 m past the
        # stopped virtual point until the stall watchdog, while the current drifted the coasting fleet 170 m
        # off the path.
        rows.append(T(mode, E.PATH_END, always, M.D, (_a(K.SURFACE),), Effect.BEGIN_END))
        rows.append(T(mode, E.OPERATOR_LOITER, always, M.LOITER, (_a(K.LOITER_HERE),), Effect.OPERATOR_HOLD))
        rows.append(T(mode, E.LINK_LOST, always, M.LOITER, (_a(K.LOITER_HERE),), Effect.LINK_HOLD))
    for mode in (M.LOITER, M.A, M.B, M.C):
        rows.append(T(mode, E.LINK_LOST_LONG, always, M.RECOVERY, _RECOVER, Effect.CLEAR))
    for mode in _RUNNING:
        rows.append(T(mode, E.OPERATOR_RECOVERY, always, M.RECOVERY, _RECOVER, Effect.CLEAR))
    # A fault or an operator's abort wins in every mode but ABORT itself (already safe).
    for mode in MissionMode:
        if mode is not M.ABORT:
            rows.append(T(mode, E.FAULT, always, M.ABORT, _SAFE, Effect.CLEAR))
            rows.append(T(mode, E.OPERATOR_ABORT, always, M.ABORT, _SAFE, Effect.CLEAR))
    # Grouped by mode for reading (the sort is stable: the order within a (mode, event) pair stays).
    return tuple(sorted(rows, key=lambda r: r.mode))


TRANSITIONS: tuple[Transition, ...] = _rows()
"""The table: for a (mode, event) pair, the first row whose guard holds fires."""


def _all_but(*handled: MissionEvent) -> frozenset[MissionEvent]:
    return frozenset(MissionEvent) - frozenset(handled)


IGNORED: Mapping[MissionMode, frozenset[MissionEvent]] = {
    # Not started, finished or aborted: only the operator (and a fault) moves them.
    M.IDLE: _all_but(E.START, E.FAULT, E.OPERATOR_ABORT),
    M.RECOVERY: _all_but(E.OPERATOR_RESET, E.FAULT, E.OPERATOR_ABORT),
    M.ABORT: _all_but(E.OPERATOR_RESET),
    # Obstacles, surfacings and the path end wait until the formation moves again (A).
    M.LOITER: frozenset(
        {
            E.START,
            E.OBSTACLE_IN_RANGE,
            E.PASSAGE_WIDE,
            E.PASSAGE_THIN,
            E.PASSAGE_BLOCKED,
            E.PASSAGE_CLEARED,
            E.FORMATION_RESTORED,
            E.SURFACE_DUE,
            E.SURFACED,
            E.TRANSMIT_DONE,
            E.DIVED,
            E.PATH_END,
            E.ALL_SURFACED,
            E.OPERATOR_RESET,
            E.FIX_NEEDED,
        }
    ),
    # A passage decided outside B is stale; the depth events belong to D.
    M.A: frozenset(
        {
            E.START,
            E.FORMATION_READY,
            E.PASSAGE_WIDE,
            E.PASSAGE_THIN,
            E.PASSAGE_BLOCKED,
            E.PASSAGE_CLEARED,
            E.FORMATION_RESTORED,
            E.SURFACED,
            E.TRANSMIT_DONE,
            E.DIVED,
            E.REJOINED,
            E.ALL_SURFACED,
            E.OPERATOR_RESUME,
            E.OPERATOR_RESET,
            E.LINK_REGAINED,
        }
    ),
    # While characterising, more obstacles in range join the same decision; a surfacing or the
    # path end waits for A (a vehicle must not surface beside an obstacle it is still measuring).
    M.B: frozenset(
        {
            E.START,
            E.FORMATION_READY,
            E.OBSTACLE_IN_RANGE,
            E.PASSAGE_CLEARED,
            E.FORMATION_RESTORED,
            E.SURFACE_DUE,
            E.SURFACED,
            E.TRANSMIT_DONE,
            E.DIVED,
            E.REJOINED,
            E.ALL_SURFACED,
            E.OPERATOR_RESUME,
            E.OPERATOR_RESET,
            E.FIX_NEEDED,
            E.LINK_REGAINED,
        }
    ),
    # In the passage the decision stands (the controller's obstacle field keeps the clearance);
    # an obstacle beyond it is met again in A.
    M.C: frozenset(
        {
            E.START,
            E.FORMATION_READY,
            E.OBSTACLE_IN_RANGE,
            E.PASSAGE_WIDE,
            E.PASSAGE_THIN,
            E.PASSAGE_BLOCKED,
            E.SURFACE_DUE,
            E.SURFACED,
            E.TRANSMIT_DONE,
            E.DIVED,
            E.REJOINED,
            E.ALL_SURFACED,
            E.OPERATOR_RESUME,
            E.OPERATOR_RESET,
            E.FIX_NEEDED,
            E.LINK_REGAINED,
        }
    ),
    # At the surface: one surfacing at a time, and an operator's LOITER waits until it is back.
    M.D: frozenset(
        {
            E.START,
            E.FORMATION_READY,
            E.OBSTACLE_IN_RANGE,
            E.PASSAGE_WIDE,
            E.PASSAGE_THIN,
            E.PASSAGE_BLOCKED,
            E.PASSAGE_CLEARED,
            E.FORMATION_RESTORED,
            E.SURFACE_DUE,
            E.REJOINED,
            E.PATH_END,
            E.OPERATOR_LOITER,
            E.OPERATOR_RESUME,
            E.OPERATOR_RESET,
            E.FIX_NEEDED,
            E.LINK_LOST,
            E.LINK_LOST_LONG,
            E.LINK_REGAINED,
            E.STALLED,
        }
    ),
}
"""The events each mode declares it does not react to: stale, premature (the level events fire
again later) or not its business.  Disjoint from the table's (mode, event) pairs, and with them
covering every pair (a test checks both)."""

_INDEX: Mapping[tuple[MissionMode, MissionEvent], tuple[Transition, ...]] = {
    (m, e): tuple(r for r in TRANSITIONS if r.mode is m and r.event is e) for m in MissionMode for e in MissionEvent
}


def rows_for(mode: MissionMode, event: MissionEvent) -> tuple[Transition, ...]:
    """The rows of the table for one (mode, event) pair, in the order they are tried."""
    return _INDEX[(mode, event)]


def _apply_effect(state: MissionState, effect: Effect, ctx: MissionContext) -> MissionState:
    if effect is Effect.KEEP:
        return state
    if effect is Effect.CLEAR:
        return replace(state, resume=None, subject=0, operator_hold=False, link_hold=False)
    if effect is Effect.BEGIN_SURFACING:
        return replace(state, resume=MissionMode.A, subject=ctx.surfacing_vehicle, operator_hold=False, link_hold=False)
    if effect is Effect.BEGIN_FIX:
        return replace(state, resume=MissionMode.A, subject=ctx.self_id, operator_hold=False, link_hold=False)
    if effect is Effect.BEGIN_END:
        return replace(state, resume=MissionMode.RECOVERY, subject=0, operator_hold=False, link_hold=False)
    if effect is Effect.OPERATOR_HOLD:
        return replace(state, operator_hold=True)
    if effect is Effect.OPERATOR_RELEASE:
        return replace(state, operator_hold=False)
    if effect is Effect.LINK_HOLD:
        return replace(state, link_hold=True)
    if effect is Effect.LINK_RELEASE:
        return replace(state, link_hold=False)
    # END_SURFACING
    return replace(state, resume=None, subject=0)


def _pattern_after(pattern: FormationPattern, actions: tuple[Action, ...], ctx: MissionContext) -> FormationPattern:
    for action in actions:
        if action.kind is ActionKind.SET_PATTERN and action.pattern is not None:
            pattern = action.pattern
        elif action.kind is ActionKind.RESTORE_PATTERN:
            pattern = ctx.mission_pattern
    return pattern


def _check(state: MissionState, event: object) -> None:
    if not isinstance(state, MissionState):
        raise InputError(f"step: expected a MissionState, got {type(state).__name__}")
    if not isinstance(event, MissionEvent):
        raise InputError(f"step: expected a MissionEvent, got {event!r}")


def step(state: MissionState, event: MissionEvent, ctx: MissionContext) -> tuple[MissionState, tuple[Action, ...]]:
    """Apply one event: the next state and the actions to carry out, in order.

    An event ignored in this mode (or whose fallback row is a self-loop)
    returns the same state and no actions.  The caller decides whether the
    event is its to apply (:data:`FLEET_EVENTS` are the coordinator's).
    """
    _check(state, event)
    for row in rows_for(state.mode, event):
        if row.guard(state, ctx):
            nxt = _apply_effect(replace(state, mode=row.target), row.effect, ctx)
            return replace(nxt, pattern=_pattern_after(state.pattern, row.actions, ctx)), row.actions
    return state, ()


_FOLLOWABLE = frozenset({M.LOITER, M.A, M.B, M.C, M.D, M.RECOVERY})
_FOLLOWERS = frozenset({M.LOITER, M.A, M.B, M.C, M.D})


def formation_view(state: MissionState) -> tuple[MissionMode, FormationPattern, int]:
    """The formation's (mode, pattern, subject) as this vehicle sees it: what a MODE message says.

    A vehicle loitering while another is up reports the formation in D with
    that vehicle as the subject; otherwise the mode is the vehicle's own.
    """
    if state.mode is M.LOITER and state.subject != 0 and state.resume is M.A:
        return M.D, state.pattern, state.subject
    if state.mode is M.D:
        return M.D, state.pattern, state.subject
    return state.mode, state.pattern, 0


def follow(
    state: MissionState, mode: MissionMode, pattern: FormationPattern, subject: int, ctx: MissionContext
) -> tuple[MissionState, tuple[Action, ...]]:
    """Adopt a coordinator's decision (its mode, pattern and subject vehicle).

    A vehicle in IDLE (not started by its operator), RECOVERY or ABORT does
    not follow; nor is a decision for IDLE or ABORT followed (the
    coordinator never sends one: faults and aborts are each vehicle's own).
    In D the subject goes D (subject 0: everyone, at the end of the path)
    and the others LOITER until the subject has rejoined.  The actions are
    SET_PATTERN when the pattern changes, then the entry actions of the mode
    when this vehicle's mode or surfacing changes; a decision equal to what
    the vehicle already does returns no actions.  A vehicle taken out of D
    to anything but RECOVERY dives first.
    """
    if not 0 <= subject <= 15:
        raise InputError(f"follow: expected a subject vehicle 0..15, got {subject}")
    if state.mode not in _FOLLOWERS or mode not in _FOLLOWABLE:
        return state, ()
    if mode is M.D and subject not in (0, ctx.self_id):
        target = MissionState(M.LOITER, pattern, M.A, subject)
    elif mode is M.D:
        target = MissionState(M.D, pattern, M.RECOVERY if subject == 0 else M.A, subject)
    else:
        target = MissionState(mode, pattern)
    actions: tuple[Action, ...] = ()
    if state.mode is M.D and target.mode not in (M.D, M.RECOVERY):
        # Called back before its own DIVED (an operator's order through the coordinator): dive first.
        actions += (Action(ActionKind.DIVE),)
    if pattern is not state.pattern:
        actions += (Action(ActionKind.SET_PATTERN, pattern),)
    if (target.mode, target.subject, target.resume) != (state.mode, state.subject, state.resume):
        actions += ENTRY_ACTIONS[target.mode]
    return target, actions


def _action_text(action: Action) -> str:
    return action.kind.name if action.pattern is None else f"{action.kind.name}({action.pattern.name.lower()})"


def ignored_markdown() -> str:
    """:data:`IGNORED` as Markdown, one line per mode, events in declaration order (docs/automaton.md)."""
    lines = ["| mode | ignored events |", "|---|---|"]
    for mode in MissionMode:
        names = ", ".join(e.name for e in MissionEvent if e in IGNORED[mode]) or "-"
        lines.append(f"| {mode.name} | {names} |")
    return "\n".join(lines) + "\n"


def table_markdown() -> str:
    """The table as Markdown, one line per row (docs/automaton.md holds it; a test keeps them equal)."""
    lines = ["| mode | event | guard | next | actions | effect |", "|---|---|---|---|---|---|"]
    for r in TRANSITIONS:
        actions = ", ".join(_action_text(a) for a in r.actions) or "-"
        effect = "-" if r.effect is Effect.KEEP else r.effect.name
        lines.append(
            f"| {r.mode.name} | {r.event.name} | {r.guard.__name__} | {r.target.name} | {actions} | {effect} |"
        )
    return "\n".join(lines) + "\n"
