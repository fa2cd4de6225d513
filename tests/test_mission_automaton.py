"""The mission automaton's table: complete, without dead ends, safe on faults, and the paper's mission."""

from __future__ import annotations

from collections import deque
from dataclasses import replace
from itertools import product
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autonomy.mission.automaton import (
    ENTRY_ACTIONS,
    IGNORED,
    INITIAL_STATE,
    TRANSITIONS,
    Action,
    ActionKind,
    MissionContext,
    MissionEvent,
    MissionState,
    always,
    follow,
    formation_view,
    ignored_markdown,
    rows_for,
    step,
    table_markdown,
)
from bridge.acoustic.messages import FormationPattern
from bridge.errors import InputError
from bridge.records import MissionMode

M = MissionMode
E = MissionEvent
P = FormationPattern
K = ActionKind

OPERATOR = frozenset({E.FAULT, E.OPERATOR_ABORT, E.OPERATOR_LOITER, E.OPERATOR_RESUME, E.OPERATOR_RECOVERY})
NOMINAL = frozenset(MissionEvent) - OPERATOR - {E.OPERATOR_RESET}
"""What a mission sees when nothing goes wrong and nobody intervenes."""

CTX = MissionContext(self_id=1, live_ids=frozenset({1, 2, 3}))


def contexts() -> list[MissionContext]:
    """A small set of contexts that exercises every guard both ways."""
    out = []
    for subject, surfaced, fault in product((0, 1, 2), (frozenset(), frozenset({1, 2})), (False, True)):
        out.append(MissionContext(1, P.TRIANGLE, subject, frozenset({1, 2}), surfaced, fault))
    return out


def reachable(start: MissionState, events: frozenset[MissionEvent]) -> set[MissionState]:
    """Every state step() reaches from ``start`` with these events over :func:`contexts`."""
    seen = {start}
    todo = deque([start])
    ctxs = contexts()
    while todo:
        state = todo.popleft()
        for event, ctx in product(events, ctxs):
            nxt, _ = step(state, event, ctx)
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


def run(events: list[MissionEvent], ctx: MissionContext = CTX) -> list[MissionMode]:
    """The modes a vehicle passes through (changes only), from IDLE."""
    state = INITIAL_STATE
    modes: list[MissionMode] = []
    for event in events:
        state, _ = step(state, event, ctx)
        if not modes or modes[-1] is not state.mode:
            modes.append(state.mode)
    return modes


# The table itself


@pytest.mark.parametrize(("mode", "event"), list(product(MissionMode, MissionEvent)))
def test_every_event_is_handled_or_declared_ignored_in_every_mode(mode: MissionMode, event: MissionEvent) -> None:
    handled = bool(rows_for(mode, event))
    ignored = event in IGNORED[mode]
    assert handled != ignored, f"{mode.name} x {event.name}: handled={handled}, ignored={ignored}"


def test_every_pair_ends_in_an_unguarded_row_and_none_is_unreachable() -> None:
    for mode, event in product(MissionMode, MissionEvent):
        rows = rows_for(mode, event)
        if rows:
            assert rows[-1].guard is always, f"{mode.name} x {event.name}: the last row must be the fallback"
            assert all(r.guard is not always for r in rows[:-1]), f"{mode.name} x {event.name}: row after fallback"


def test_ignored_events_change_nothing() -> None:
    for mode in MissionMode:
        for event in IGNORED[mode]:
            for ctx in contexts():
                state = MissionState(mode)
                assert step(state, event, ctx) == (state, ())


def test_mode_graph_has_no_dead_ends() -> None:
    edges: dict[MissionMode, set[MissionMode]] = {m: set() for m in MissionMode}
    for row in TRANSITIONS:
        edges[row.mode].add(row.target)
    for start in MissionMode:
        seen, todo = {start}, [start]
        while todo:
            for nxt in edges[todo.pop()] - seen:
                seen.add(nxt)
                todo.append(nxt)
        assert seen & {M.RECOVERY, M.ABORT}, f"{start.name} reaches neither RECOVERY nor ABORT"


def test_every_reachable_state_can_finish_the_mission_without_help() -> None:
    # Stronger than the mode graph: states, guards and all, and only the nominal events.
    states = reachable(INITIAL_STATE, frozenset(MissionEvent))
    assert {s.mode for s in states} == set(MissionMode)
    for state in states:
        if state.mode in (M.IDLE, M.ABORT, M.RECOVERY):
            continue
        after = reachable(state, NOMINAL | {E.OPERATOR_RESUME})
        assert any(s.mode is M.RECOVERY for s in after), f"{state} cannot reach RECOVERY"


@pytest.mark.parametrize("mode", list(MissionMode))
def test_fault_reaches_abort_from_every_mode(mode: MissionMode) -> None:
    for ctx in contexts():
        for event in (E.FAULT, E.OPERATOR_ABORT):
            state, actions = step(MissionState(mode, resume=M.A, subject=2), event, ctx)
            assert state.mode is M.ABORT
            if mode is not M.ABORT:
                kinds = {a.kind for a in actions}
                assert {K.ZERO_THRUST, K.FINS_NEUTRAL, K.SURFACE} <= kinds
                assert (state.resume, state.subject) == (None, 0)


def test_mode_changing_rows_perform_the_entry_actions_follow_uses() -> None:
    for row in TRANSITIONS:
        if row.target is not row.mode:
            assert set(ENTRY_ACTIONS[row.target]) <= set(row.actions), f"{row.mode.name} x {row.event.name}"


def test_d_returns_to_the_mode_it_remembered() -> None:
    for resume in (M.A, M.RECOVERY):
        for event, ctx in product(NOMINAL, contexts()):
            state, _ = step(MissionState(M.D, resume=resume), event, ctx)
            if state.mode is not M.D:
                assert state.mode is resume, f"D(resume={resume.name}) x {event.name} -> {state.mode.name}"


def test_abort_leaves_only_on_an_operator_reset_with_no_fault() -> None:
    abort = MissionState(M.ABORT)
    for event in MissionEvent:
        if event is not E.OPERATOR_RESET:
            assert step(abort, event, CTX) == (abort, ())
    assert step(abort, E.OPERATOR_RESET, replace(CTX, fault_active=True))[0] == abort
    assert step(abort, E.OPERATOR_RESET, CTX)[0] == MissionState(M.IDLE)


def test_docs_show_the_table_as_it_is() -> None:
    doc = (Path(__file__).parents[1] / "docs" / "automaton.md").read_text(encoding="utf-8")
    begin, end = "<!-- table:begin -->\n", "<!-- table:end -->"
    assert doc[doc.index(begin) + len(begin) : doc.index(end)] == table_markdown()


def test_docs_show_the_ignored_events_as_they_are() -> None:
    doc = (Path(__file__).parents[1] / "docs" / "automaton.md").read_text(encoding="utf-8")
    begin, end = "<!-- ignored:begin -->\n", "<!-- ignored:end -->"
    assert doc[doc.index(begin) + len(begin) : doc.index(end)] == ignored_markdown()


# Missions


def test_paper_scenario_gives_exactly_the_expected_mode_subsequence() -> None:
    events = [
        E.START,
        E.FORMATION_READY,
        E.OBSTACLE_IN_RANGE,  # O1 on the path
        E.PASSAGE_BLOCKED,  # alone: round it on the right, in the triangle
        E.OBSTACLE_IN_RANGE,  # O2 and O3
        E.PASSAGE_THIN,  # between O2 and O3
        E.PASSAGE_CLEARED,
        E.FORMATION_RESTORED,
        E.PATH_END,
        E.SURFACED,
        E.TRANSMIT_DONE,
        E.ALL_SURFACED,
    ]
    assert [m.name for m in run(events)] == ["LOITER", "A", "B", "A", "B", "C", "A", "D", "RECOVERY"]


def test_patterns_along_the_paper_scenario() -> None:
    state = INITIAL_STATE
    seen = []
    for event in (E.START, E.FORMATION_READY, E.OBSTACLE_IN_RANGE, E.PASSAGE_THIN, E.PASSAGE_CLEARED):
        state, actions = step(state, event, CTX)
        seen.append(state.pattern)
    assert seen == [P.TRIANGLE, P.TRIANGLE, P.TRANSVERSAL_LINE, P.LONGITUDINAL_LINE, P.TRIANGLE]
    assert actions == (Action(K.RESTORE_PATTERN),)


def test_formation_restored_before_the_passage_is_cleared_is_ignored() -> None:
    state = MissionState(M.C, P.LONGITUDINAL_LINE)
    assert step(state, E.FORMATION_RESTORED, CTX) == (state, ())


def test_scheduled_surfacing_one_vehicle_goes_d_the_others_loiter_then_all_back_to_a() -> None:
    fleet = {vid: MissionState(M.A) for vid in (1, 2, 3)}
    ctxs = {vid: MissionContext(vid, surfacing_vehicle=2, live_ids=frozenset({1, 2, 3})) for vid in fleet}
    for vid in fleet:
        fleet[vid], actions = step(fleet[vid], E.SURFACE_DUE, ctxs[vid])
        assert actions == ((Action(K.SURFACE),) if vid == 2 else (Action(K.LOITER_HERE),))
    assert {vid: s.mode for vid, s in fleet.items()} == {1: M.LOITER, 2: M.D, 3: M.LOITER}
    assert all(s.resume is M.A and s.subject == 2 for s in fleet.values())
    trace = []
    for event in (E.SURFACED, E.TRANSMIT_DONE, E.DIVED):
        fleet[2], actions = step(fleet[2], event, ctxs[2])
        trace.append((fleet[2].mode, actions))
    assert trace == [
        (M.D, (Action(K.TRANSMIT),)),
        (M.D, (Action(K.DIVE),)),
        (M.A, (Action(K.ANNOUNCE_REJOIN), Action(K.RESUME_PATH))),
    ]
    for vid in (1, 3):
        fleet[vid], actions = step(fleet[vid], E.REJOINED, ctxs[vid])
        assert actions == (Action(K.RESUME_PATH),)
    assert all(s == MissionState(M.A) for s in fleet.values())


def test_a_surfacing_due_in_b_waits_for_a() -> None:
    ctx = MissionContext(1, surfacing_vehicle=1)
    state = MissionState(M.B, P.TRANSVERSAL_LINE)
    assert step(state, E.SURFACE_DUE, ctx) == (state, ())
    state, _ = step(state, E.PASSAGE_WIDE, ctx)
    assert step(state, E.SURFACE_DUE, ctx)[0].mode is M.D


def test_end_of_path_all_surface_the_last_to_surface_goes_to_recovery() -> None:
    state, actions = step(MissionState(M.A), E.PATH_END, CTX)
    assert (state.mode, state.resume, actions) == (M.D, M.RECOVERY, (Action(K.SURFACE),))
    state, _ = step(state, E.TRANSMIT_DONE, CTX)
    assert state.mode is M.D  # stays up: nothing to dive for
    not_all = replace(CTX, surfaced_ids=frozenset({1}))
    assert step(state, E.SURFACED, not_all)[0].mode is M.D
    last = replace(CTX, surfaced_ids=frozenset({2, 3}))
    done, actions = step(state, E.SURFACED, last)
    assert done.mode is M.RECOVERY
    assert Action(K.BEACON) in actions


def test_the_path_ending_before_a_passage_is_decided_or_cleared_ends_the_mission_as_in_a() -> None:
    # a thin passage beside the path's end: C waited for a gate past the stopped virtual point
    for waiting in (MissionState(M.B, P.TRANSVERSAL_LINE), MissionState(M.C, P.LONGITUDINAL_LINE)):
        state, actions = step(waiting, E.PATH_END, CTX)
        assert (state.mode, state.resume, actions) == (M.D, M.RECOVERY, (Action(K.SURFACE),))


def test_operator_loiter_holds_until_resumed() -> None:
    state, _ = step(MissionState(M.B, P.TRANSVERSAL_LINE), E.OPERATOR_LOITER, CTX)
    assert state.mode is M.LOITER and state.operator_hold
    assert step(state, E.FORMATION_READY, CTX)[0] == state
    state, actions = step(state, E.OPERATOR_RESUME, CTX)
    assert state == MissionState(M.A)
    assert actions == (Action(K.RESTORE_PATTERN), Action(K.RESUME_PATH))


def test_operator_resume_while_a_neighbour_is_up_keeps_waiting_for_it() -> None:
    unheld = MissionState(M.LOITER, resume=M.A, subject=2)
    assert step(unheld, E.OPERATOR_RESUME, CTX) == (unheld, ())
    waiting = MissionState(M.LOITER, resume=M.A, subject=2, operator_hold=True)
    state, _ = step(waiting, E.OPERATOR_RESUME, CTX)
    assert state == replace(waiting, operator_hold=False)
    assert step(state, E.REJOINED, CTX)[0] == MissionState(M.A)
    held, _ = step(waiting, E.REJOINED, CTX)
    assert held == MissionState(M.LOITER, operator_hold=True)


def test_operator_hold_survives_link_lost_and_link_regained() -> None:
    held, _ = step(MissionState(M.A), E.OPERATOR_LOITER, CTX)
    state, actions = step(held, E.LINK_LOST, CTX)
    assert state == replace(held, link_hold=True) and actions == ()
    state, actions = step(state, E.LINK_REGAINED, CTX)
    assert state == held and actions == ()
    assert step(state, E.OPERATOR_RESUME, CTX)[0] == MissionState(M.A)


def test_a_link_hold_is_released_by_link_regained() -> None:
    state, actions = step(MissionState(M.B, P.TRANSVERSAL_LINE), E.LINK_LOST, CTX)
    assert state == MissionState(M.LOITER, P.TRANSVERSAL_LINE, link_hold=True)
    assert actions == (Action(K.LOITER_HERE),)
    state, actions = step(state, E.LINK_REGAINED, CTX)
    assert state == MissionState(M.A)
    assert actions == (Action(K.RESTORE_PATTERN), Action(K.RESUME_PATH))


def test_a_link_hold_is_not_released_by_operator_resume() -> None:
    link_held = MissionState(M.LOITER, link_hold=True)
    assert step(link_held, E.OPERATOR_RESUME, CTX) == (link_held, ())
    assert step(link_held, E.FORMATION_READY, CTX) == (link_held, ())


def test_operator_resume_during_a_link_hold_lifts_the_operators_hold_and_waits_for_the_link() -> None:
    state, _ = step(MissionState(M.A), E.LINK_LOST, CTX)
    state, _ = step(state, E.OPERATOR_LOITER, CTX)
    assert state.operator_hold and state.link_hold
    state, actions = step(state, E.OPERATOR_RESUME, CTX)
    assert state == MissionState(M.LOITER, link_hold=True) and actions == ()
    assert step(state, E.LINK_REGAINED, CTX)[0] == MissionState(M.A)


def test_a_link_lost_in_the_starts_assembly_is_no_hold() -> None:
    assembling = MissionState(M.LOITER)
    assert step(assembling, E.LINK_LOST, CTX) == (assembling, ())
    assert step(assembling, E.FORMATION_READY, CTX)[0] == MissionState(M.A)


def test_holds_are_only_ever_on_in_loiter() -> None:
    for state in reachable(INITIAL_STATE, frozenset(MissionEvent)):
        assert state.mode is M.LOITER or not (state.operator_hold or state.link_hold), state


# Following a decision


def test_follow_maps_d_to_the_subject_and_loiter_to_the_others() -> None:
    a = MissionState(M.A)
    assert follow(a, M.D, P.TRIANGLE, 2, MissionContext(2)) == (
        MissionState(M.D, resume=M.A, subject=2),
        (Action(K.SURFACE),),
    )
    assert follow(a, M.D, P.TRIANGLE, 2, MissionContext(3)) == (
        MissionState(M.LOITER, resume=M.A, subject=2),
        (Action(K.LOITER_HERE),),
    )
    assert follow(a, M.D, P.TRIANGLE, 0, MissionContext(3))[0] == MissionState(M.D, resume=M.RECOVERY)


def test_follow_sets_the_pattern_and_is_idempotent() -> None:
    state, actions = follow(MissionState(M.A), M.B, P.TRANSVERSAL_LINE, 0, CTX)
    assert actions == (Action(K.SET_PATTERN, P.TRANSVERSAL_LINE), Action(K.CHARACTERISE))
    assert follow(state, M.B, P.TRANSVERSAL_LINE, 0, CTX) == (state, ())
    state, actions = follow(MissionState(M.C, P.LONGITUDINAL_LINE), M.C, P.TRIANGLE, 0, CTX)
    assert actions == (Action(K.SET_PATTERN, P.TRIANGLE),)


@pytest.mark.parametrize("mode", [M.IDLE, M.RECOVERY, M.ABORT])
def test_idle_recovery_and_abort_do_not_follow(mode: MissionMode) -> None:
    state = MissionState(mode)
    assert follow(state, M.A, P.TRIANGLE, 0, CTX) == (state, ())


def test_a_vehicle_called_out_of_d_dives_first() -> None:
    up = MissionState(M.D, resume=M.A, subject=1)
    assert follow(up, M.A, P.TRIANGLE, 0, CTX) == (MissionState(M.A), (Action(K.DIVE), Action(K.RESUME_PATH)))
    assert Action(K.DIVE) not in follow(up, M.RECOVERY, P.TRIANGLE, 0, CTX)[1]


def test_formation_view_of_a_vehicle_waiting_for_a_surfacing_is_d() -> None:
    assert formation_view(MissionState(M.LOITER, resume=M.A, subject=3)) == (M.D, P.TRIANGLE, 3)
    assert formation_view(MissionState(M.LOITER)) == (M.LOITER, P.TRIANGLE, 0)


# Inputs


def test_bad_inputs_raise_input_error_saying_what_was_expected() -> None:
    with pytest.raises(InputError, match="SET_PATTERN"):
        Action(K.SET_PATTERN)
    with pytest.raises(InputError, match="SET_PATTERN"):
        Action(K.SURFACE, P.TRIANGLE)
    with pytest.raises(InputError, match=r"1\.\.15"):
        MissionContext(self_id=0)
    with pytest.raises(InputError, match="MissionEvent"):
        step(INITIAL_STATE, "START", CTX)  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"0\.\.15"):
        follow(INITIAL_STATE, M.A, P.TRIANGLE, 16, CTX)


# Properties

_contexts = st.builds(
    MissionContext,
    self_id=st.integers(1, 4),
    mission_pattern=st.sampled_from(FormationPattern),
    surfacing_vehicle=st.integers(0, 4),
    live_ids=st.frozensets(st.integers(1, 4)),
    surfaced_ids=st.frozensets(st.integers(1, 4)),
    fault_active=st.booleans(),
)
_inputs = st.lists(
    st.one_of(
        st.tuples(st.sampled_from(MissionEvent), _contexts),
        st.tuples(
            st.tuples(st.sampled_from(MissionMode), st.sampled_from(FormationPattern), st.integers(0, 4)), _contexts
        ),
    ),
    max_size=60,
)


@settings(max_examples=300, deadline=None)
@given(_inputs)
def test_random_events_and_decisions_never_raise_nor_leave_the_modes(
    inputs: list[tuple[MissionEvent | tuple[MissionMode, FormationPattern, int], MissionContext]],
) -> None:
    state = INITIAL_STATE
    for item, ctx in inputs:
        before = state
        if isinstance(item, MissionEvent):
            state, actions = step(state, item, ctx)
        else:
            state, actions = follow(state, *item, ctx)
        assert state.mode in MissionMode
        assert state.resume in (None, M.A, M.RECOVERY)
        assert state.mode is not M.D or state.resume is not None
        assert state.mode is M.LOITER or not (state.operator_hold or state.link_hold)
        assert all(isinstance(a, Action) for a in actions)
        if before.mode is M.ABORT and state.mode is not M.ABORT:
            assert item is E.OPERATOR_RESET and not ctx.fault_active and state.mode is M.IDLE


# The dead-end watchdog (STALLED)


def test_a_stalled_wait_for_a_surfaced_neighbour_goes_on_without_it() -> None:
    waiting = MissionState(M.LOITER, resume=M.A, subject=2)
    state, actions = step(waiting, E.STALLED, CTX)
    assert state == MissionState(M.A) and Action(K.RESUME_PATH) in actions


def test_a_stalled_assembly_sets_off_along_the_path() -> None:
    state, actions = step(MissionState(M.LOITER), E.STALLED, CTX)
    assert state == MissionState(M.A) and Action(K.RESUME_PATH) in actions


def test_a_stall_never_lifts_an_operators_or_a_lost_links_hold() -> None:
    for hold in (MissionState(M.LOITER, operator_hold=True), MissionState(M.LOITER, link_hold=True)):
        assert step(hold, E.STALLED, CTX) == (hold, ())


def test_a_stalled_pattern_changes_to_the_longitudinal_line() -> None:
    for mode in (M.A, M.B):
        state, actions = step(MissionState(mode), E.STALLED, CTX)
        assert state.mode is M.C and state.pattern is P.LONGITUDINAL_LINE
        assert Action(K.SET_PATTERN, P.LONGITUDINAL_LINE) in actions


def test_a_line_that_still_cannot_get_on_restores_the_missions_pattern() -> None:
    state, actions = step(MissionState(M.C, P.LONGITUDINAL_LINE), E.STALLED, CTX)
    assert state.mode is M.A and Action(K.RESTORE_PATTERN) in actions


def test_no_running_mode_is_a_dead_end_for_the_watchdog() -> None:
    """From every unheld running state the watchdog leads somewhere else: nothing waits silently to the end."""
    for state in (MissionState(M.LOITER), MissionState(M.LOITER, resume=M.A, subject=2)):
        assert step(state, E.STALLED, CTX)[0] != state
    for mode in (M.A, M.B, M.C):
        assert step(MissionState(mode), E.STALLED, CTX)[0].mode is not mode
