"""The coordinator: lowest live id decides, newest sequence wins, a silent coordinator is replaced."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autonomy.mission.automaton import Action, ActionKind, MissionContext, MissionEvent, MissionState
from autonomy.mission.coordinator import (
    MODE_SEQ_MODULO,
    CoordinatorConfig,
    CoordinatorState,
    ModeDecision,
    ModeParameters,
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
from bridge.acoustic.messages import FormationPattern
from bridge.errors import InputError
from bridge.records import MissionMode

M = MissionMode
E = MissionEvent
P = FormationPattern
FLEET = frozenset({1, 2, 3})


def config(self_id: int, timeout_s: float = 90.0) -> CoordinatorConfig:
    return CoordinatorConfig(self_id, FLEET, spacing_m=12.0, liveness_timeout_s=timeout_s)


def decision(seq: int, issuer: int, mode: MissionMode = M.A, subject: int = 0) -> ModeDecision:
    return ModeDecision(seq, mode, P.TRIANGLE, ModeParameters(12.0, subject), issuer, 0.0)


@dataclass
class Fleet:
    """Three vehicles on a perfect acoustic link (or with some silenced), on one clock."""

    t_s: float = 0.0
    vehicles: dict[int, VehicleMission] = field(default_factory=lambda: {v: start_mission(config(v)) for v in FLEET})
    silent: set[int] = field(default_factory=set)
    surfacing_vehicle: int = 0
    trace: dict[int, list[MissionMode]] = field(default_factory=lambda: {v: [] for v in FLEET})

    def ctx(self, vid: int) -> MissionContext:
        return MissionContext(vid, surfacing_vehicle=self.surfacing_vehicle, live_ids=FLEET)

    def _note(self, vid: int, vm: VehicleMission) -> None:
        self.vehicles[vid] = vm
        modes = self.trace[vid]
        if not modes or modes[-1] is not vm.automaton.mode:
            modes.append(vm.automaton.mode)

    def _send(self, sender: int, d: ModeDecision | None) -> None:
        if d is None or sender in self.silent:
            return
        for vid in FLEET - {sender}:
            out = on_decision(self.vehicles[vid], d, self.ctx(vid), self.t_s)
            self._note(vid, out.mission)

    def advance(self, dt_s: float) -> None:
        """Time passes; every non-silent vehicle is heard by the others (a NAV with its mode seq), then ticks."""
        self.t_s += dt_s
        for sender in sorted(FLEET - self.silent):
            latest = self.vehicles[sender].coordinator.latest
            seq = 0 if latest is None else latest.seq
            for vid in FLEET - {sender}:
                self.vehicles[vid] = on_heard(self.vehicles[vid], sender, self.t_s, seq)
        for vid in sorted(FLEET):
            out = on_tick(self.vehicles[vid], self.t_s)
            self._note(vid, out.mission)
            self._send(vid, out.broadcast)

    def event(self, vid: int, event: MissionEvent) -> tuple[Action, ...]:
        out = on_event(self.vehicles[vid], event, self.ctx(vid), self.t_s)
        self._note(vid, out.mission)
        self._send(vid, out.broadcast)
        return out.actions

    def fleet_event(self, event: MissionEvent) -> None:
        """A formation event: every vehicle's loop raises it; only the coordinator acts."""
        for vid in sorted(FLEET):
            self.event(vid, event)

    def modes(self) -> dict[int, MissionMode]:
        return {vid: vm.automaton.mode for vid, vm in self.vehicles.items()}


def started() -> Fleet:
    fleet = Fleet()
    fleet.advance(1.0)
    for vid in sorted(FLEET):
        fleet.event(vid, E.START)
    fleet.fleet_event(E.FORMATION_READY)
    return fleet


# Liveness and who decides


def test_lowest_live_id_decides() -> None:
    state = CoordinatorState(config(2))
    state = heard(heard(state, 1, 0.0), 3, 0.0)
    assert coordinator_id(state, 10.0) == 1
    assert not is_coordinator(state, 10.0)
    assert live_ids(state, 10.0) == FLEET
    assert coordinator_id(state, 91.0) == 2  # 1 and 3 silent for longer than the timeout
    assert live_ids(state, 91.0) == {2}


def test_an_ineligible_neighbour_is_skipped_and_an_aborted_vehicle_never_coordinates() -> None:
    state = heard(CoordinatorState(config(2)), 1, 0.0, eligible=False)
    assert coordinator_id(state, 1.0) == 2
    assert not is_coordinator(state, 1.0, self_eligible=False)
    assert coordinator_id(CoordinatorState(config(2)), 1.0, self_eligible=False) is None


def test_fleet_events_on_a_follower_are_left_to_the_coordinator() -> None:
    fleet = started()
    before = fleet.vehicles[2]
    out = on_event(before, E.OBSTACLE_IN_RANGE, fleet.ctx(2), fleet.t_s)
    assert out.mission == before and out.actions == () and out.broadcast is None


def test_a_follower_acts_on_its_own_passage_decision_without_broadcasting_it() -> None:
    fleet = started()
    fleet.fleet_event(E.OBSTACLE_IN_RANGE)
    assert fleet.modes()[2] is MissionMode.B
    out = on_event(fleet.vehicles[2], E.PASSAGE_THIN, fleet.ctx(2), fleet.t_s)
    assert out.mission.automaton.mode is MissionMode.C
    assert any(a.kind is ActionKind.SET_PATTERN for a in out.actions)
    assert out.broadcast is None


def test_a_follower_at_the_paths_end_surfaces_without_waiting_for_the_coordinator() -> None:
    # the coordinator's MODE D stops once it is up: one that missed it was left loitering submerged
    fleet = started()
    assert fleet.modes()[2] is MissionMode.A
    out = on_event(fleet.vehicles[2], E.PATH_END, fleet.ctx(2), fleet.t_s)
    assert out.mission.automaton.mode is MissionMode.D and out.broadcast is None
    assert any(a.kind is ActionKind.SURFACE for a in out.actions)


def test_the_coordinators_passage_decision_confirms_the_anticipated_one_without_actions() -> None:
    fleet = started()
    fleet.fleet_event(E.OBSTACLE_IN_RANGE)
    follower = on_event(fleet.vehicles[2], E.PASSAGE_THIN, fleet.ctx(2), fleet.t_s).mission
    coordinator = on_event(fleet.vehicles[1], E.PASSAGE_THIN, fleet.ctx(1), fleet.t_s)
    assert coordinator.broadcast is not None
    confirmed = on_decision(follower, coordinator.broadcast, fleet.ctx(2), fleet.t_s)
    assert confirmed.mission.automaton == follower.automaton and confirmed.actions == ()


def test_a_follower_that_starts_late_adopts_the_newest_decision() -> None:
    fleet = Fleet()
    fleet.advance(1.0)
    fleet.event(1, E.START)
    fleet.event(1, E.FORMATION_READY)
    assert fleet.modes() == {1: M.A, 2: M.IDLE, 3: M.IDLE}
    actions = fleet.event(2, E.START)
    assert fleet.modes()[2] is M.A
    assert actions[-1] == Action(ActionKind.RESUME_PATH)


# Sequence numbers


def test_newest_sequence_wins_ties_to_the_lower_issuer_and_stale_is_ignored() -> None:
    state = CoordinatorState(config(3))
    state, new = receive(state, decision(5, 2), 0.0)
    assert new and state.latest == decision(5, 2)
    state, new = receive(state, decision(4, 1), 1.0)  # stale, even from a lower id
    assert not new and state.latest == decision(5, 2)
    state, new = receive(state, decision(5, 1), 1.0)  # same seq: the lower issuer wins
    assert new and state.latest == decision(5, 1)
    state, new = receive(state, decision(5, 2), 2.0)
    assert not new
    state, new = receive(state, decision(5, 1), 2.0)  # a repeat
    assert not new
    assert newer(decision(6, 3), state.latest)


def test_a_stale_decision_does_not_move_a_follower() -> None:
    fleet = started()
    vm = fleet.vehicles[3]
    latest = vm.coordinator.latest
    assert latest is not None
    stale = ModeDecision(latest.seq - 1, M.LOITER, P.TRIANGLE, ModeParameters(12.0), 1, fleet.t_s)
    out = on_decision(vm, stale, fleet.ctx(3), fleet.t_s)
    assert out.mission.automaton == vm.automaton and out.actions == ()


def test_issue_continues_from_the_highest_seq_heard_anywhere() -> None:
    state = CoordinatorState(config(2))
    state, _ = receive(state, decision(5, 1), 0.0)
    state = heard(state, 3, 1.0, mode_seq=7)  # 3 heard a decision 2 missed
    state, d = issue(state, M.B, P.TRANSVERSAL_LINE, 0, 2.0)
    assert (d.seq, d.issuer_id, d.mode) == (8, 2, M.B)
    assert state.latest == d


def test_takeover_after_the_coordinators_silence_continues_the_sequence() -> None:
    fleet = started()
    fleet.advance(5.0)
    seq_before = fleet.vehicles[2].coordinator.latest.seq  # type: ignore[union-attr]
    fleet.silent.add(1)
    fleet.advance(60.0)
    fleet.fleet_event(E.OBSTACLE_IN_RANGE)
    assert fleet.modes()[2] is M.A  # 1 is silent but not yet timed out: still 1's call
    fleet.advance(40.0)  # 105 s since 1 was last heard
    assert is_coordinator(fleet.vehicles[2].coordinator, fleet.t_s)
    fleet.fleet_event(E.OBSTACLE_IN_RANGE)
    assert fleet.modes()[2] is M.B and fleet.modes()[3] is M.B
    d = fleet.vehicles[3].coordinator.latest
    assert d is not None and (d.seq, d.issuer_id, d.mode) == (seq_before + 1, 2, M.B)


def test_the_returning_coordinator_resumes_and_the_fleet_converges() -> None:
    fleet = started()
    fleet.silent.add(1)
    fleet.advance(100.0)
    fleet.fleet_event(E.OBSTACLE_IN_RANGE)  # 2 decides B
    fleet.silent.clear()
    assert fleet.modes() == {1: M.B, 2: M.B, 3: M.B}  # 1 was silent, not deaf: it followed 2
    fleet.advance(1.0)  # 1 heard again: the lowest live id decides once more
    assert coordinator_id(fleet.vehicles[3].coordinator, fleet.t_s) == 1
    fleet.fleet_event(E.PASSAGE_WIDE)
    assert fleet.modes() == {1: M.A, 2: M.A, 3: M.A}
    assert fleet.vehicles[2].coordinator.latest.issuer_id == 1  # type: ignore[union-attr]


def test_rebroadcast_while_a_neighbour_is_behind() -> None:
    vm = start_mission(config(1))
    vm = on_event(vm, E.START, MissionContext(1), 0.0).mission
    latest = vm.coordinator.latest
    assert latest is not None and latest.seq == 1
    vm = on_heard(vm, 2, 1.0, mode_seq=0)
    out = on_tick(vm, 30.0)
    assert out.broadcast == latest
    assert on_tick(out.mission, 35.0).broadcast is None  # not again before rebroadcast_s
    assert on_tick(on_heard(out.mission, 2, 36.0, mode_seq=1), 60.0).broadcast is None  # caught up


# The missions through the coordinator


def test_paper_scenario_through_the_coordinator() -> None:
    fleet = started()
    for event in (
        E.OBSTACLE_IN_RANGE,
        E.PASSAGE_BLOCKED,
        E.OBSTACLE_IN_RANGE,
        E.PASSAGE_THIN,
        E.PASSAGE_CLEARED,
        E.FORMATION_RESTORED,
        E.PATH_END,
    ):
        fleet.advance(10.0)
        fleet.fleet_event(event)
    for vid in sorted(FLEET):
        fleet.event(vid, E.SURFACED)
    fleet.fleet_event(E.ALL_SURFACED)
    expected = [M.IDLE, M.LOITER, M.A, M.B, M.A, M.B, M.C, M.A, M.D, M.RECOVERY]
    assert fleet.trace == {1: expected, 2: expected, 3: expected}


def test_scheduled_surfacing_through_the_coordinator() -> None:
    fleet = started()
    fleet.surfacing_vehicle = 2
    fleet.fleet_event(E.SURFACE_DUE)
    assert fleet.modes() == {1: M.LOITER, 2: M.D, 3: M.LOITER}
    fleet.silent.add(2)  # at the surface: off the acoustic link
    fleet.advance(30.0)
    assert fleet.event(2, E.SURFACED) == (Action(ActionKind.TRANSMIT),)
    assert fleet.event(2, E.TRANSMIT_DONE) == (Action(ActionKind.DIVE),)
    assert fleet.event(2, E.DIVED) == (Action(ActionKind.ANNOUNCE_REJOIN), Action(ActionKind.RESUME_PATH))
    fleet.silent.clear()
    fleet.surfacing_vehicle = 0
    fleet.advance(1.0)
    fleet.fleet_event(E.REJOINED)  # 2's SURFACE DONE heard
    assert fleet.modes() == {1: M.A, 2: M.A, 3: M.A}
    assert all(vm.automaton == MissionState(M.A) for vm in fleet.vehicles.values())


def test_the_coordinator_surfacing_hands_over_and_takes_back() -> None:
    fleet = started()
    fleet.surfacing_vehicle = 1
    fleet.fleet_event(E.SURFACE_DUE)
    assert fleet.modes() == {1: M.D, 2: M.LOITER, 3: M.LOITER}
    seq = fleet.vehicles[3].coordinator.latest.seq  # type: ignore[union-attr]
    fleet.silent.add(1)
    fleet.advance(100.0)
    assert is_coordinator(fleet.vehicles[2].coordinator, fleet.t_s)
    assert fleet.modes() == {1: M.D, 2: M.LOITER, 3: M.LOITER}  # 2 agrees with the decision: nothing new
    for event in (E.SURFACED, E.TRANSMIT_DONE, E.DIVED):
        fleet.event(1, event)  # 1 decides A as it dives, but that frame is lost
    fleet.silent.clear()
    fleet.advance(1.0)  # 1 is back, the lowest id again; 2 and 3 report the older seq
    assert fleet.modes() == {1: M.A, 2: M.LOITER, 3: M.LOITER}
    fleet.advance(25.0)  # past rebroadcast_s: 1 repeats its decision
    assert fleet.modes() == {1: M.A, 2: M.A, 3: M.A}
    d = fleet.vehicles[3].coordinator.latest
    assert d is not None and (d.seq, d.issuer_id, d.mode) == (seq + 1, 1, M.A)


_steps = st.lists(
    st.one_of(
        st.tuples(st.just("heard"), st.integers(1, 3), st.floats(0.0, 200.0), st.integers(0, 20)),
        st.tuples(st.just("decision"), st.integers(1, 3), st.floats(0.0, 200.0), st.integers(1, 20)),
        st.tuples(st.just("event"), st.sampled_from(MissionEvent), st.floats(0.0, 200.0), st.integers(0, 3)),
        st.tuples(st.just("tick"), st.just(0), st.floats(0.0, 200.0), st.just(0)),
    ),
    max_size=50,
)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 3), _steps)
def test_random_traffic_never_raises_and_the_followed_sequence_never_goes_back(
    self_id: int, steps: list[tuple[str, object, float, int]]
) -> None:
    vm = start_mission(config(self_id))
    t_s = 0.0
    for kind, arg, dt_s, n in steps:
        t_s += dt_s
        before = vm.coordinator.latest
        if kind == "heard":
            vm = on_heard(vm, int(arg), t_s, n)  # type: ignore[call-overload]
        elif kind == "decision":
            d = ModeDecision(n, M.D if n % 3 == 0 else M.A, P.TRIANGLE, ModeParameters(12.0, n % 4), int(arg), t_s)  # type: ignore[call-overload]
            vm = on_decision(vm, d, MissionContext(self_id), t_s).mission
        elif kind == "event":
            ctx = MissionContext(self_id, surfacing_vehicle=n, live_ids=FLEET)
            out = on_event(vm, arg, ctx, t_s)  # type: ignore[arg-type]
            vm = out.mission
            if out.broadcast is not None:
                assert out.broadcast.issuer_id == self_id
        else:
            vm = on_tick(vm, t_s).mission
        assert vm.automaton.mode in MissionMode
        after = vm.coordinator.latest
        assert before is None or (after is not None and not newer(before, after))


# The wire


def test_decisions_round_trip_through_mode_messages_across_the_wrap() -> None:
    state = CoordinatorState(config(2))
    for seq in (1, 100, 200, 255, 256, 257, 300, 420):
        d = ModeDecision(seq, M.D, P.LONGITUDINAL_LINE, ModeParameters(8.0, 3), 1, 5.0)
        msg = decision_to_message(d)
        assert 0 <= msg.seq < MODE_SEQ_MODULO and msg.subject_vehicle == 3
        back = decision_from_message(state, msg, issuer_id=1, t_s=5.0)
        assert back == d
        state, _ = receive(state, back, 5.0)


@given(st.integers(0, 100_000), st.integers(-127, 128))
def test_unwrap_recovers_every_sequence_within_half_the_modulo(reference: int, offset: int) -> None:
    seq = reference + offset
    if seq >= 1:
        assert unwrap_seq(seq % MODE_SEQ_MODULO, reference) == seq


def test_bad_inputs_raise_input_error_saying_what_was_expected() -> None:
    with pytest.raises(InputError, match="include self_id"):
        CoordinatorConfig(4, FLEET, 12.0)
    with pytest.raises(InputError, match="liveness_timeout_s"):
        CoordinatorConfig(1, FLEET, 12.0, liveness_timeout_s=0.0)
    with pytest.raises(InputError, match=">= 1"):
        decision(0, 1)
    with pytest.raises(InputError, match=r"1\.\.15"):
        decision(1, 16)
    with pytest.raises(InputError, match=r"0\.\.255"):
        unwrap_seq(256, 0)
    with pytest.raises(InputError, match="finite"):
        heard(CoordinatorState(config(1)), 2, float("nan"))
