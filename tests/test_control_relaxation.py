"""When nothing meets every constraint: the lookup gives way in a fixed order, and a safe stop keeps clear."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autonomy.bench.tables import SMALL_SPEC_FILE
from autonomy.control import ControlContext, ControlStatus, LegReference, MpcConfig, RasMpc, Relaxation
from autonomy.control.cost import coast_distance_m, coast_tail_ne_m, required_separation_m
from autonomy.control.mpc import (
    RECOVERY_TOLERANCE_M,
    STOP_NOW,
    Constraints,
    evaluate_candidates,
    relax,
    safe_stop_margins_m,
    stop_now_margins_m,
)
from autonomy.lookup.tables import LookupTables, ensure_tables
from autonomy.records import CircleObstacle, Estimate, NeighbourPrediction
from autonomy.sim import coast
from vehicle_model import load_vehicle_params

LEG = LegReference((0.0, 0.0), (500.0, 0.0), along_m=10.0, t_s=0.0, speed_mps=1.5)


@pytest.fixture(scope="module")
def tables(tmp_path_factory: pytest.TempPathFactory) -> LookupTables:
    return ensure_tables(SMALL_SPEC_FILE, tmp_path_factory.mktemp("relax") / "t", jobs=1, progress=False)


def _est(x: float = 8.0, y: float = 3.0, psi: float = 0.0, current: tuple[float, float] = (0.0, 0.0)) -> Estimate:
    return Estimate(0.0, x, y, psi, 1.5, 0.0, 0.0, 0.0, current, 0.0)


def _constraints(
    clearance: list[float],
    separation: list[float] | None = None,
    cohesion: list[bool] | None = None,
    lag: list[bool] | None = None,
) -> Constraints:
    """Four candidates by one obstacle with d_s 4 m (floor 1.5 m, scales 0.75, 0.5, 0.25)."""
    k = len(clearance)
    return Constraints(
        clearance_m=np.array([clearance]),
        safety_m=np.array([4.0]),
        centers_ne_m=np.zeros((1, 2)),
        radii_m=np.array([1.0]),
        separation_margin_m=np.array(separation if separation is not None else [np.inf] * k),
        cohesion_ok=np.array(cohesion if cohesion is not None else [True] * k),
        lag_ok=np.array(lag if lag is not None else [True] * k),
        floor_m=1.5,
        safety_scales=(0.75, 0.5, 0.25),
    )


ALL = np.ones(4, dtype=bool)


def test_nothing_is_given_up_while_some_candidate_meets_every_constraint() -> None:
    r = relax(_constraints([5.0, 4.5, 1.0, 0.5], cohesion=[True, False, True, True]), ALL)
    assert r.relaxation is Relaxation.NONE and r.feasible.tolist() == [True, False, False, False]


def test_cohesion_is_given_up_first() -> None:
    r = relax(
        _constraints([5.0, 5.0, 1.0, 0.5], cohesion=[False, False, True, True], lag=[True, False, True, True]), ALL
    )
    assert r.relaxation is Relaxation.COHESION and r.feasible.tolist() == [True, False, False, False]


def test_the_reference_speed_is_given_up_after_cohesion() -> None:
    r = relax(
        _constraints([5.0, 5.0, 1.0, 0.5], cohesion=[True, False, True, True], lag=[False, False, True, True]), ALL
    )
    assert r.relaxation is Relaxation.SPEED and r.feasible.tolist() == [True, True, False, False]


def test_d_s_steps_down_to_the_first_fraction_some_candidate_keeps() -> None:
    r = relax(_constraints([2.1, 1.9, 1.0, 0.5]), ALL)  # 0.5 d_s = 2.0 m: only the first keeps it
    assert r.relaxation is Relaxation.SAFETY_MARGIN and r.safety_scale == 0.5
    assert r.feasible.tolist() == [True, False, False, False]


def test_d_s_is_never_relaxed_below_the_floor() -> None:
    c = _constraints([1.6, 1.4, 1.0, 0.5])
    r = relax(c, ALL)
    assert r.relaxation is Relaxation.SAFETY_MARGIN and c.applied_safety_m(r.safety_scale) == 1.5
    assert r.feasible.tolist() == [True, False, False, False]
    assert relax(_constraints([1.4, 1.0, 0.5, 0.0]), ALL).relaxation is Relaxation.SAFE_STOP


def test_the_separation_tube_is_never_given_up() -> None:
    r = relax(_constraints([5.0, 5.0, 1.6, 1.6], separation=[-0.1, -2.0, 0.5, -0.1]), ALL)
    assert r.relaxation is Relaxation.SAFETY_MARGIN and r.feasible.tolist() == [False, False, True, False]
    assert relax(_constraints([5.0] * 4, separation=[-0.1] * 4), ALL).relaxation is Relaxation.SAFE_STOP


def test_a_candidate_without_a_finite_cost_is_never_chosen() -> None:
    r = relax(_constraints([5.0, 5.0, 5.0, 5.0]), np.array([False, True, False, False]))
    assert r.feasible.tolist() == [False, True, False, False]


def test_the_tube_round_a_neighbour_widens_with_its_reports_age() -> None:
    ages = np.array([[0.0, 10.0, 40.0]])
    assert required_separation_m(4.0, 0.05, ages).tolist() == [[4.0, 4.5, 6.0]]


def test_a_stale_neighbour_rules_out_more_candidates_than_a_fresh_one(tables: LookupTables) -> None:
    est = _est(x=0.0, y=0.0)
    ahead = np.array([[1.5 * t + 5.5, 2.0] for t in tables.sample_times_s])
    fresh = ControlContext(neighbours=(NeighbourPrediction(2, 0.0, ahead, reported_t_s=0.0),))
    stale = ControlContext(neighbours=(NeighbourPrediction(2, 0.0, ahead, reported_t_s=-50.0),))
    a = evaluate_candidates(tables, est, LEG, MpcConfig(), (0.0, 0.0), fresh)
    b = evaluate_candidates(tables, est, LEG, MpcConfig(), (0.0, 0.0), stale)
    ok_fresh = a.constraints.separation_margin_m >= 0.0
    ok_stale = b.constraints.separation_margin_m >= 0.0
    assert ok_stale.sum() < ok_fresh.sum() and not (ok_stale & ~ok_fresh).any()


def test_inside_d_s_the_lookup_relaxes_the_margin_and_heads_out(tables: LookupTables) -> None:
    rock = ControlContext(
        (CircleObstacle((8.0, 8.5), 3.0, 4.0),)
    )  # 2.5 m from its surface: inside d_s, above the floor
    ctl = RasMpc(tables)
    d = ctl.step(_est(), LEG, rock)
    assert d.status is ControlStatus.OK and d.relaxation is Relaxation.SAFETY_MARGIN
    assert 1.5 <= d.safety_m < 4.0
    assert ctl.relaxations[Relaxation.SAFETY_MARGIN] == 1
    costs = evaluate_candidates(tables, _est(), LEG, MpcConfig(), (0.0, 0.0), rock)
    end = costs.path_ne_m[-1, :, d.chosen_index]
    assert math.hypot(end[0] - 8.0, end[1] - 8.5) - 3.0 > 2.5  # further out than it started


def test_inside_the_floor_a_safe_stop_takes_the_clearest_coast(tables: LookupTables) -> None:
    wall = ControlContext((CircleObstacle((12.0, 3.0), 30.0, 4.0),))  # the vehicle is inside the disc
    d = RasMpc(tables).step(_est(), LEG, wall)
    assert d.status is ControlStatus.SAFE_STOP and d.relaxation is Relaxation.SAFE_STOP and d.n_feasible == 0
    costs = evaluate_candidates(tables, _est(), LEG, MpcConfig(), (0.0, 0.0), wall)
    k = tables.coefficients
    margin, end = safe_stop_margins_m(costs, k.coast_drag_per_m, MpcConfig().safe_stop_tail_s)
    as_safe = margin >= margin.max() - RECOVERY_TOLERANCE_M
    assert as_safe[d.chosen_index] and end[d.chosen_index] == end[as_safe].max()


def test_inside_a_rock_a_safe_stop_ends_out_of_it_not_deeper_nor_through(tables: LookupTables) -> None:
    rock = ControlContext((CircleObstacle((12.0, 3.0), 5.0, 4.0),))  # 1 m inside it, heading for its centre
    d = RasMpc(tables).step(_est(), LEG, rock)
    costs = evaluate_candidates(tables, _est(), LEG, MpcConfig(), (0.0, 0.0), rock)
    k = tables.coefficients
    margin, end = safe_stop_margins_m(costs, k.coast_drag_per_m, MpcConfig().safe_stop_tail_s)
    start = -1.0 - 1.5  # clearance less the floor
    assert end[d.chosen_index] > start  # out, not deeper
    assert margin[d.chosen_index] >= margin.max() - RECOVERY_TOLERANCE_M  # not through the middle


def test_a_safe_stop_prices_the_current_setting_onto_the_rock(tables: LookupTables) -> None:
    rock = ControlContext((CircleObstacle((8.0, 5.0), 1.0, 4.0),))  # 1 m off its surface, to starboard
    k = tables.coefficients
    drag = k.coast_drag_per_m
    still = evaluate_candidates(tables, _est(), LEG, MpcConfig(), (0.0, 0.0), rock)
    onto = evaluate_candidates(tables, _est(current=(0.0, 0.3)), LEG, MpcConfig(), (0.0, 0.3), rock)
    # the same candidates, drifting east onto the rock for 30 s after the horizon: no stop is as safe
    assert safe_stop_margins_m(onto, drag, 30.0)[0].max() < safe_stop_margins_m(still, drag, 30.0)[0].max()


def _behind_a_stopped_neighbour(tables: LookupTables, ahead_m: float) -> ControlContext:
    still = np.tile([ahead_m, 0.0], (tables.sample_times_s.size, 1))
    return ControlContext(neighbours=(NeighbourPrediction(2, 0.0, still, reported_t_s=0.0),))


def test_slow_behind_a_neighbour_that_stopped_a_safe_stop_stops_the_propeller(tables: LookupTables) -> None:
    # every candidate keeps half the reference's rpm at least: each would creep on into it
    est = Estimate(0.0, 0.0, 0.0, 0.0, 0.4, 0.0, 0.0, 0.0, (0.0, 0.0), 0.0)
    ahead = _behind_a_stopped_neighbour(tables, 5.5)
    d = RasMpc(tables).step(est, LEG, ahead)
    assert d.status is ControlStatus.SAFE_STOP and d.chosen_index == STOP_NOW and d.rpm == 0.0
    costs = evaluate_candidates(tables, est, LEG, MpcConfig(), (0.0, 0.0), ahead)
    drag = tables.coefficients.coast_drag_per_m
    now, _ = stop_now_margins_m(costs, drag, 30.0)
    assert now > safe_stop_margins_m(costs, drag, 30.0)[0].max() + RECOVERY_TOLERANCE_M


def test_at_speed_behind_a_neighbour_that_stopped_a_safe_stop_turns_away_rather_than_coast_on(
    tables: LookupTables,
) -> None:
    # coasting from 1.5 m/s runs 5 m on in the horizon: swerving keeps more room
    d = RasMpc(tables).step(_est(x=0.0, y=0.0), LEG, _behind_a_stopped_neighbour(tables, 6.0))
    assert d.status is ControlStatus.SAFE_STOP and d.chosen_index != STOP_NOW and d.rpm > 0.0


def test_the_coast_after_a_stop_follows_the_vehicle_model() -> None:
    c = load_vehicle_params().coefficients
    drag = c.coast_drag_per_m
    for seconds in (10.0, 30.0):
        modelled, _ = coast(c, 1.5, seconds)
        closed = float(coast_distance_m(np.array(1.5), np.array(seconds), drag))
        assert closed == pytest.approx(modelled, rel=0.1), (
            f"{seconds} s: {closed:.2f} m vs the model's {modelled:.2f} m"
        )


def test_the_coast_tail_drifts_with_the_current() -> None:
    tail = coast_tail_ne_m(
        np.array([[0.0], [0.0]]), np.array([0.0]), np.array([0.0]), (0.1, -0.2), np.array([10.0]), 0.1
    )
    assert tail[0, :, 0].tolist() == pytest.approx([1.0, -2.0])
