"""Who decides the formation's mode, and how every vehicle comes to follow it (DESIGN 5.8).

Rules (docs/automaton.md repeats them):

1. Liveness.  A neighbour is live while the time since it was last heard (any
   frame from it) is at most ``liveness_timeout_s``; a vehicle is always live
   to itself.  A vehicle in IDLE or ABORT is not *eligible* to coordinate;
   it says so in its NAV health (the loop passes ``eligible`` to
   :func:`heard`).
2. The coordinator is the lowest live eligible id.  It alone acts on the
   :data:`~autonomy.mission.automaton.FLEET_EVENTS` and broadcasts the
   outcome as a :class:`ModeDecision`.
3. Decisions are numbered.  A new decision takes the sequence number one
   above the highest this vehicle has heard anywhere: in decisions, and in the
   ``mode_seq`` its neighbours report in their NAV messages (the sequence of
   the decision each follows).  So a vehicle that takes over after the
   coordinator's silence continues the sequence.
4. Every vehicle follows the newest decision it has heard: the higher
   sequence number; on equal numbers (two vehicles that each thought itself
   coordinator during a handover) the lower issuer id, the one rule 2 names.
   An older or equal decision is ignored, so repeats and stale frames are
   harmless.
5. The coordinator re-broadcasts its latest decision every ``rebroadcast_s``
   while a live neighbour reports a lower ``mode_seq`` (it has not heard it:
   the acoustic link loses frames).

Sequence numbers are unbounded integers here (1 is the first decision, 0
"none heard"); the MODE message carries them modulo 256, and
:func:`decision_from_message` recovers the full number as the one nearest the
highest heard (RFC 1982 serial-number arithmetic: correct while fewer than
128 decisions go unheard).

All functions are pure; time is passed in (``t_s`` on the vehicle's clock).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from autonomy.mission.automaton import (
    ANTICIPATED_EVENTS,
    FLEET_EVENTS,
    INITIAL_STATE,
    Action,
    MissionContext,
    MissionEvent,
    MissionState,
    follow,
    formation_view,
    step,
)
from bridge.acoustic.messages import FormationPattern, ModeMessage
from bridge.errors import InputError
from bridge.records import MissionMode

__all__ = [
    "MODE_SEQ_MODULO",
    "CoordinatorConfig",
    "CoordinatorState",
    "ModeDecision",
    "ModeParameters",
    "Neighbour",
    "Outcome",
    "VehicleMission",
    "coordinator_id",
    "decision_from_message",
    "decision_to_message",
    "heard",
    "is_coordinator",
    "issue",
    "live_ids",
    "newer",
    "on_decision",
    "on_event",
    "on_heard",
    "on_tick",
    "receive",
    "start_mission",
    "unwrap_seq",
]

MODE_SEQ_MODULO = 256
"""The MODE message's ``seq`` and the NAV message's ``mode_seq`` are 8 bits."""

_INELIGIBLE = frozenset({MissionMode.IDLE, MissionMode.ABORT})


def _check_id(name: str, vehicle_id: int, allow_zero: bool = False) -> None:
    low = 0 if allow_zero else 1
    if not low <= vehicle_id <= 15:
        raise InputError(f"{name}: expected a vehicle id in {low}..15, got {vehicle_id}")


def _check_time(name: str, t_s: float) -> None:
    if not math.isfinite(t_s):
        raise InputError(f"{name}: expected a finite time in seconds, got {t_s}")


@dataclass(frozen=True)
class ModeParameters:
    """What a mode needs beyond its name: the pattern's spacing and the vehicle it concerns (D)."""

    spacing_m: float
    subject_vehicle: int = 0
    """The vehicle that surfaces in D; 0: none, or every vehicle at the end of the path."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.spacing_m) and self.spacing_m > 0.0):
            raise InputError(f"ModeParameters.spacing_m: expected a positive distance in metres, got {self.spacing_m}")
        _check_id("ModeParameters.subject_vehicle", self.subject_vehicle, allow_zero=True)


@dataclass(frozen=True)
class ModeDecision:
    """A coordinator's decision: the formation's mode and pattern from ``seq`` on."""

    seq: int
    mode: MissionMode
    pattern: FormationPattern
    parameters: ModeParameters
    issuer_id: int
    t_s: float

    def __post_init__(self) -> None:
        if self.seq < 1:
            raise InputError(f"ModeDecision.seq: expected a sequence number >= 1, got {self.seq}")
        _check_id("ModeDecision.issuer_id", self.issuer_id)
        _check_time("ModeDecision.t_s", self.t_s)

    @property
    def view(self) -> tuple[MissionMode, FormationPattern, int]:
        """(mode, pattern, subject): what :func:`~autonomy.mission.automaton.formation_view` compares with."""
        return self.mode, self.pattern, self.parameters.subject_vehicle


def newer(candidate: ModeDecision, current: ModeDecision | None) -> bool:
    """Whether ``candidate`` replaces ``current``: a higher seq, or the same seq from a lower issuer id."""
    if current is None:
        return True
    return (candidate.seq, -candidate.issuer_id) > (current.seq, -current.issuer_id)


def unwrap_seq(wire_seq: int, reference: int) -> int:
    """The full sequence number whose value modulo 256 is ``wire_seq``, nearest ``reference``.

    Ties and results below 1 resolve upwards: a sequence never goes back
    below the first decision.
    """
    if not 0 <= wire_seq < MODE_SEQ_MODULO:
        raise InputError(f"unwrap_seq: expected a wire sequence in 0..{MODE_SEQ_MODULO - 1}, got {wire_seq}")
    # The offset from the reference in (-128, 128]: a frame is more likely ahead than behind.
    offset = (wire_seq - reference) % MODE_SEQ_MODULO
    if offset > MODE_SEQ_MODULO // 2:
        offset -= MODE_SEQ_MODULO
    seq = reference + offset
    while seq < 1:
        seq += MODE_SEQ_MODULO
    return seq


@dataclass(frozen=True)
class CoordinatorConfig:
    """This vehicle's id, the fleet's and the timing of the rules.

    At 80 bps each vehicle gets a NAV frame out every 10-30 s, so the default
    timeout of 90 s is three to nine missed frames: a lossy link does not
    hand the coordination over, a surfaced or failed vehicle does.
    """

    self_id: int
    fleet_ids: frozenset[int]
    spacing_m: float
    liveness_timeout_s: float = 90.0
    rebroadcast_s: float = 20.0

    def __post_init__(self) -> None:
        _check_id("CoordinatorConfig.self_id", self.self_id)
        for vid in self.fleet_ids:
            _check_id("CoordinatorConfig.fleet_ids", vid)
        if self.self_id not in self.fleet_ids:
            raise InputError(
                f"CoordinatorConfig.fleet_ids: expected it to include self_id {self.self_id}, "
                f"got {sorted(self.fleet_ids)}"
            )
        for name in ("spacing_m", "liveness_timeout_s", "rebroadcast_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"CoordinatorConfig.{name}: expected a positive finite number, got {value}")


@dataclass(frozen=True)
class Neighbour:
    """What is known of another vehicle: when it was last heard, the mode seq it reported, eligibility."""

    last_heard_s: float
    mode_seq: int = 0
    eligible: bool = True


@dataclass(frozen=True)
class CoordinatorState:
    """The coordinator's memory on one vehicle (every vehicle keeps one)."""

    config: CoordinatorConfig
    neighbours: tuple[tuple[int, Neighbour], ...] = ()
    """(id, record) sorted by id; a tuple, not a dict, so the state stays immutable and hashable."""
    latest: ModeDecision | None = None
    """The newest decision heard or issued: the one this vehicle follows."""
    highest_seq: int = 0
    """The highest sequence number heard anywhere (decisions and NAV ``mode_seq``)."""
    last_sent_s: float | None = None
    """When this vehicle last broadcast a decision."""

    def neighbour(self, vehicle_id: int) -> Neighbour | None:
        """The record of one neighbour, None if never heard."""
        for vid, record in self.neighbours:
            if vid == vehicle_id:
                return record
        return None


def _with_neighbour(state: CoordinatorState, vehicle_id: int, record: Neighbour) -> CoordinatorState:
    others = tuple((vid, r) for vid, r in state.neighbours if vid != vehicle_id)
    return replace(state, neighbours=tuple(sorted((*others, (vehicle_id, record)), key=lambda p: p[0])))


def heard(
    state: CoordinatorState, vehicle_id: int, t_s: float, mode_seq: int | None = None, eligible: bool = True
) -> CoordinatorState:
    """Record a frame heard from ``vehicle_id`` at ``t_s``.

    ``mode_seq`` is the (full) sequence number its NAV reports, None when
    the frame carried none; ``eligible`` is False when its NAV health says it
    is in IDLE or ABORT.  A vehicle's own frames are not neighbours' and are
    ignored.  An earlier time than already recorded keeps the later one
    (frames may be handed over out of order).
    """
    _check_id("heard: vehicle_id", vehicle_id)
    _check_time("heard: t_s", t_s)
    if vehicle_id == state.config.self_id:
        return state
    old = state.neighbour(vehicle_id)
    last = t_s if old is None else max(old.last_heard_s, t_s)
    # A neighbour's mode_seq never goes back (it follows the newest): keep the highest, frames may be reordered.
    seq = max(0 if old is None else old.mode_seq, 0 if mode_seq is None else mode_seq)
    new = _with_neighbour(state, vehicle_id, Neighbour(last, seq, eligible))
    return replace(new, highest_seq=max(state.highest_seq, seq))


def live_ids(state: CoordinatorState, t_s: float) -> frozenset[int]:
    """This vehicle and every neighbour heard within the liveness timeout."""
    timeout = state.config.liveness_timeout_s
    live = {vid for vid, r in state.neighbours if t_s - r.last_heard_s <= timeout}
    return frozenset(live | {state.config.self_id})


def coordinator_id(state: CoordinatorState, t_s: float, self_eligible: bool = True) -> int | None:
    """The lowest live eligible id, None when none is (this vehicle in ABORT and alone)."""
    timeout = state.config.liveness_timeout_s
    ids = {vid for vid, r in state.neighbours if r.eligible and t_s - r.last_heard_s <= timeout}
    if self_eligible:
        ids.add(state.config.self_id)
    return min(ids) if ids else None


def is_coordinator(state: CoordinatorState, t_s: float, self_eligible: bool = True) -> bool:
    """Whether this vehicle is the coordinator at ``t_s``."""
    return self_eligible and coordinator_id(state, t_s, self_eligible) == state.config.self_id


def receive(state: CoordinatorState, decision: ModeDecision, t_s: float) -> tuple[CoordinatorState, bool]:
    """Take a decision heard on the link: the new state, and whether it is the newest (to follow).

    Hearing it also counts as hearing its issuer (live, and eligible: it is
    coordinating).  An older or equal decision changes nothing else.
    """
    state = heard(state, decision.issuer_id, t_s)
    state = replace(state, highest_seq=max(state.highest_seq, decision.seq))
    if not newer(decision, state.latest):
        return state, False
    return replace(state, latest=decision), True


def issue(
    state: CoordinatorState, mode: MissionMode, pattern: FormationPattern, subject: int, t_s: float
) -> tuple[CoordinatorState, ModeDecision]:
    """A new decision from this vehicle, numbered one above the highest heard; it becomes ``latest``."""
    _check_time("issue: t_s", t_s)
    seq = max(state.highest_seq, 0 if state.latest is None else state.latest.seq) + 1
    decision = ModeDecision(
        seq, mode, pattern, ModeParameters(state.config.spacing_m, subject), state.config.self_id, t_s
    )
    return replace(state, latest=decision, highest_seq=seq, last_sent_s=t_s), decision


def decision_to_message(decision: ModeDecision) -> ModeMessage:
    """The MODE message that carries a decision (the issuer is the frame's source id)."""
    p = decision.parameters
    return ModeMessage(decision.seq % MODE_SEQ_MODULO, decision.mode, decision.pattern, p.spacing_m, p.subject_vehicle)


def decision_from_message(state: CoordinatorState, message: ModeMessage, issuer_id: int, t_s: float) -> ModeDecision:
    """The decision a received MODE message carries, its sequence unwrapped against the highest heard."""
    seq = unwrap_seq(message.seq, max(state.highest_seq, 0 if state.latest is None else state.latest.seq))
    return ModeDecision(
        seq,
        message.mode,
        message.pattern,
        ModeParameters(message.spacing_m, message.subject_vehicle),
        issuer_id,
        t_s,
    )


# The per-vehicle composition the vehicle loop calls: the automaton plus the coordinator.


@dataclass(frozen=True)
class VehicleMission:
    """One vehicle's whole mission state."""

    automaton: MissionState
    coordinator: CoordinatorState

    @property
    def self_eligible(self) -> bool:
        """Whether this vehicle may coordinate (not IDLE, not ABORT)."""
        return self.automaton.mode not in _INELIGIBLE


@dataclass(frozen=True)
class Outcome:
    """What one call gives the loop: the new state, the actions to carry out, a decision to broadcast."""

    mission: VehicleMission
    actions: tuple[Action, ...] = ()
    broadcast: ModeDecision | None = None


def start_mission(config: CoordinatorConfig) -> VehicleMission:
    """A vehicle before the operator's START: IDLE, nothing heard."""
    return VehicleMission(INITIAL_STATE, CoordinatorState(config))


def on_heard(
    vm: VehicleMission, vehicle_id: int, t_s: float, mode_seq: int | None = None, eligible: bool = True
) -> VehicleMission:
    """Any frame from a neighbour (NAV: with its ``mode_seq``, unwrapped with :func:`unwrap_seq`)."""
    return replace(vm, coordinator=heard(vm.coordinator, vehicle_id, t_s, mode_seq, eligible))


def _publish(vm: VehicleMission, t_s: float) -> tuple[VehicleMission, ModeDecision | None]:
    """As coordinator, issue a decision when this vehicle's view of the formation differs from the latest."""
    coord = vm.coordinator
    if not vm.self_eligible or not is_coordinator(coord, t_s):
        return vm, None
    view = formation_view(vm.automaton)
    if coord.latest is not None and coord.latest.view == view:
        return vm, None
    coord, decision = issue(coord, *view, t_s)
    return replace(vm, coordinator=coord), decision


def on_event(vm: VehicleMission, event: MissionEvent, ctx: MissionContext, t_s: float) -> Outcome:
    """Apply an event the loop raised; the coordinator broadcasts what changed.

    A fleet event on a vehicle that is not the coordinator is left to the
    coordinator (no change), except the passage decisions every vehicle
    anticipates (:data:`ANTICIPATED_EVENTS`: acted on, not broadcast).  After START a follower at once adopts the
    newest decision it heard while it waited in IDLE.
    """
    _check_time("on_event: t_s", t_s)
    if event in FLEET_EVENTS and not (vm.self_eligible and is_coordinator(vm.coordinator, t_s)):
        if event not in ANTICIPATED_EVENTS:
            return Outcome(vm)
        automaton, actions = step(vm.automaton, event, ctx)
        return Outcome(replace(vm, automaton=automaton), actions)
    automaton, actions = step(vm.automaton, event, ctx)
    vm = replace(vm, automaton=automaton)
    latest = vm.coordinator.latest
    if event is MissionEvent.START and latest is not None and not is_coordinator(vm.coordinator, t_s):
        automaton, more = follow(automaton, latest.mode, latest.pattern, latest.parameters.subject_vehicle, ctx)
        vm, actions = replace(vm, automaton=automaton), actions + more
    vm, decision = _publish(vm, t_s)
    return Outcome(vm, actions, decision)


def on_decision(vm: VehicleMission, decision: ModeDecision, ctx: MissionContext, t_s: float) -> Outcome:
    """A decision heard on the link: followed when it is the newest heard, else ignored."""
    coord, newest = receive(vm.coordinator, decision, t_s)
    vm = replace(vm, coordinator=coord)
    if not newest:
        return Outcome(vm)
    automaton, actions = follow(vm.automaton, decision.mode, decision.pattern, decision.parameters.subject_vehicle, ctx)
    return Outcome(replace(vm, automaton=automaton), actions)


def on_tick(vm: VehicleMission, t_s: float) -> Outcome:
    """Every tick: a coordinator (perhaps just taken over) publishes a changed view, or re-broadcasts.

    The re-broadcast repeats the latest decision unchanged (same seq) every
    ``rebroadcast_s`` while a live neighbour reports an older ``mode_seq``.
    """
    _check_time("on_tick: t_s", t_s)
    vm, decision = _publish(vm, t_s)
    if decision is not None:
        return Outcome(vm, (), decision)
    coord = vm.coordinator
    latest = coord.latest
    if latest is None or not vm.self_eligible or not is_coordinator(coord, t_s):
        return Outcome(vm)
    live = live_ids(coord, t_s)
    behind = any(vid in live and r.mode_seq < latest.seq for vid, r in coord.neighbours)
    if behind and (coord.last_sent_s is None or t_s - coord.last_sent_s >= coord.config.rebroadcast_s):
        return Outcome(replace(vm, coordinator=replace(coord, last_sent_s=t_s)), (), latest)
    return Outcome(vm)
