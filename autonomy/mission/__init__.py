"""The mission layer (DESIGN 5.8): the mission automaton and the fleet's coordinator.

:mod:`autonomy.mission.automaton` is one vehicle's automaton as an explicit
table of ``(mode, event, guard) -> (next mode, actions)``;
:mod:`autonomy.mission.coordinator` decides who changes the formation's mode
(the lowest live id), numbers its decisions and makes every vehicle follow the
newest it has heard.  Pure functions over frozen records, time injected: the
vehicle loop calls them each tick and on each event (docs/automaton.md).
"""

from autonomy.mission.automaton import (
    ANTICIPATED_EVENTS,
    ENTRY_ACTIONS,
    FLEET_EVENTS,
    IGNORED,
    INITIAL_STATE,
    TRANSITIONS,
    Action,
    ActionKind,
    MissionContext,
    MissionEvent,
    MissionState,
    Transition,
    follow,
    formation_view,
    step,
)
from autonomy.mission.coordinator import (
    CoordinatorConfig,
    CoordinatorState,
    ModeDecision,
    ModeParameters,
    Outcome,
    VehicleMission,
    coordinator_id,
    decision_from_message,
    decision_to_message,
    heard,
    is_coordinator,
    issue,
    live_ids,
    newer,
    on_decision,
    on_event,
    on_heard,
    on_tick,
    receive,
    start_mission,
    unwrap_seq,
)

__all__ = [
    "ANTICIPATED_EVENTS",
    "ENTRY_ACTIONS",
    "FLEET_EVENTS",
    "IGNORED",
    "INITIAL_STATE",
    "TRANSITIONS",
    "Action",
    "ActionKind",
    "CoordinatorConfig",
    "CoordinatorState",
    "MissionContext",
    "MissionEvent",
    "MissionState",
    "ModeDecision",
    "ModeParameters",
    "Outcome",
    "Transition",
    "VehicleMission",
    "coordinator_id",
    "decision_from_message",
    "decision_to_message",
    "follow",
    "formation_view",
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
    "step",
    "unwrap_seq",
]
