"""The passage criterion on the paper's Fig. 6 obstacles (config/scenarios/paper-fig6.toml) by hand; degenerates."""

from __future__ import annotations

import math

import pytest

from autonomy.obstacles.passage import (
    PassageWidth,
    PathRelation,
    classify_passage,
    passage_between,
    passage_criterion_m,
    passages_along,
)
from autonomy.records import CircleObstacle
from bridge.errors import InputError

D_S = 4.0  # safety_distance_m
TRIANGLE_WIDTH_M = 12.0  # spacing 12: the rear pair 12 m apart
MARGIN_M = 1.0
O1 = CircleObstacle((150.0, -8.0), 18.0, D_S)
O2 = CircleObstacle((300.0, 38.0), 25.0, D_S)
O3 = CircleObstacle((320.0, -22.0), 24.0, D_S)
PATH = ((0.0, 0.0), (700.0, 0.0))


def test_criterion_is_the_papers_sum() -> None:
    assert passage_criterion_m(27.0, 130.0, 18.0, 25.0, 4.0) == 27.0 + 130.0 - 18.0 - 25.0 - 8.0


def test_o1_o2_is_wide_and_the_path_goes_through_it() -> None:
    # Line of centres (150, -8) -> (300, 38) crosses east = 0 at s = 8 / 46.
    span = math.hypot(150.0, 46.0)
    s = 8.0 / 46.0
    g, through = passage_between(O1, O2, *PATH)
    assert through
    assert g.a_ne_m == pytest.approx((150.0 + 150.0 * s, 0.0))
    assert g.h1_m == pytest.approx(s * span)
    assert g.h2_m == pytest.approx((1.0 - s) * span)
    assert (g.l1_m, g.l2_m) == pytest.approx((150.0, 300.0))
    assert g.gap_m == pytest.approx(span - 43.0)
    assert g.criterion_m == pytest.approx(span - 43.0 - 8.0)  # 105.89 m
    assert classify_passage(g.criterion_m, TRIANGLE_WIDTH_M, MARGIN_M) is PassageWidth.WIDE


def test_o2_o3_is_thin_and_beside_the_path() -> None:
    # |C2 C3| = sqrt(20^2 + 60^2); the gap is the file's "14 m".
    span = math.sqrt(4000.0)
    g, through = passage_between(O2, O3, *PATH)
    assert g.gap_m == pytest.approx(span - 49.0)  # 14.25 m
    assert g.criterion_m == pytest.approx(span - 49.0 - 8.0)  # 6.25 m: > margin, < 12 + margin
    assert classify_passage(g.criterion_m, TRIANGLE_WIDTH_M, MARGIN_M) is PassageWidth.THIN
    # O3 reaches 2 m over the path line (east = -22 + 24), so the path crosses
    # the line of centres inside O3: the free gate ends 0.77 m east of the path.
    assert not through
    u = (20.0 / span, -60.0 / span)
    gate_end = (320.0 - 24.0 * u[0], -22.0 - 24.0 * u[1])
    assert g.a_ne_m == pytest.approx(gate_end)
    assert g.lateral_m == pytest.approx(gate_end[1])
    assert g.h1_m + g.h2_m == pytest.approx(span)


def test_o2_o3_shifted_path_goes_through() -> None:
    g, through = passage_between(O2, O3, (0.0, 5.0), (700.0, 5.0))
    assert through and g.lateral_m == 0.0
    assert g.a_ne_m[1] == pytest.approx(5.0)
    assert g.criterion_m == pytest.approx(math.sqrt(4000.0) - 57.0)


def test_passages_along_the_papers_path_nearest_first() -> None:
    found = passages_along(
        *PATH, (O1, O2, O3), pattern_width_m=TRIANGLE_WIDTH_M, vehicle_margin_m=MARGIN_M, reach_m=5.0
    )
    assert [(p.first, p.second, p.relation, p.width) for p in found] == [
        (0, 1, PathRelation.THROUGH, PassageWidth.WIDE),
        (1, 2, PathRelation.BESIDE, PassageWidth.THIN),
    ]
    # O1-O3 lies 9.5 m west of the path: next to it with a longer reach.
    wider = passages_along(*PATH, (O1, O2, O3), pattern_width_m=12.0, vehicle_margin_m=1.0, reach_m=30.0)
    assert [(p.first, p.second) for p in wider] == [(0, 2), (0, 1), (1, 2)]
    assert wider[0].relation is PathRelation.BESIDE and wider[0].geometry.lateral_m == pytest.approx(9.48, abs=0.01)


def test_transversal_line_does_not_fit_the_thin_passage_but_a_longitudinal_line_does() -> None:
    g, _ = passage_between(O2, O3, *PATH)
    assert classify_passage(g.criterion_m, 24.0, MARGIN_M) is PassageWidth.THIN
    # Once in a longitudinal line (width 0) the current pattern fits as it is.
    assert classify_passage(g.criterion_m, 0.0, MARGIN_M) is PassageWidth.WIDE
    assert classify_passage(g.criterion_m, 0.0, 7.0) is PassageWidth.BLOCKED


def test_tangent_circles_are_blocked_even_without_margins() -> None:
    a = CircleObstacle((50.0, -10.0), 10.0, 0.0)
    b = CircleObstacle((50.0, 10.0), 10.0, 0.0)
    g, through = passage_between(a, b, (0.0, 0.0), (100.0, 0.0))
    assert through and g.a_ne_m == pytest.approx((50.0, 0.0))
    assert g.gap_m == 0.0 and g.criterion_m == 0.0
    assert classify_passage(g.criterion_m, 0.0, 0.0) is PassageWidth.BLOCKED


def test_overlapping_circles_are_blocked() -> None:
    a = CircleObstacle((50.0, -8.0), 10.0, D_S)
    b = CircleObstacle((50.0, 8.0), 10.0, D_S)
    (p,) = passages_along((0.0, 0.0), (100.0, 0.0), (a, b), pattern_width_m=0.0, vehicle_margin_m=0.0, reach_m=1.0)
    assert p.width is PassageWidth.BLOCKED and p.relation is PathRelation.THROUGH
    assert p.geometry.gap_m == pytest.approx(-4.0)
    assert p.geometry.a_ne_m == pytest.approx((50.0, 0.0))  # the middle of the overlap


def test_concentric_circles_are_blocked_not_an_error() -> None:
    a = CircleObstacle((50.0, 0.0), 10.0, D_S)
    b = CircleObstacle((50.0, 0.0), 4.0, D_S)
    g, _ = passage_between(a, b, (0.0, 0.0), (100.0, 0.0))
    assert g.gap_m == -14.0
    assert classify_passage(g.criterion_m, 0.0, 0.0) is PassageWidth.BLOCKED


def test_a_segment_that_stops_short_of_the_gate_does_not_go_through() -> None:
    g, through = passage_between(O1, O2, (0.0, 0.0), (100.0, 0.0))
    assert not through
    assert g.lateral_m > 0.0
    assert (
        passages_along((0.0, 0.0), (100.0, 0.0), (O1, O2), pattern_width_m=12.0, vehicle_margin_m=1.0, reach_m=5.0)
        == ()
    )


def test_a_segment_parallel_to_the_line_of_centres_does_not_go_through() -> None:
    a = CircleObstacle((100.0, 30.0), 10.0, D_S)
    b = CircleObstacle((200.0, 30.0), 10.0, D_S)
    g, through = passage_between(a, b, (0.0, 0.0), (300.0, 0.0))
    assert not through and g.lateral_m == pytest.approx(30.0)


def test_a_pair_behind_the_vehicle_is_not_a_passage_ahead() -> None:
    a = CircleObstacle((-50.0, -20.0), 10.0, D_S)
    b = CircleObstacle((-50.0, 20.0), 10.0, D_S)
    g, through = passage_between(a, b, (0.0, 0.0), (100.0, 0.0))
    assert not through and g.l1_m == -50.0 and g.l2_m == -50.0 and g.along_m < 0.0
    assert (
        passages_along((0.0, 0.0), (100.0, 0.0), (a, b), pattern_width_m=0.0, vehicle_margin_m=0.0, reach_m=100.0) == ()
    )


def test_bad_inputs_are_input_errors() -> None:
    with pytest.raises(InputError, match="non-zero length"):
        passage_between(O1, O2, (1.0, 1.0), (1.0, 1.0))
    with pytest.raises(InputError, match="pattern_width_m >= 0"):
        classify_passage(1.0, -1.0, 0.0)
    with pytest.raises(InputError, match="reach_m >= 0"):
        passages_along(*PATH, (O1, O2), pattern_width_m=0.0, vehicle_margin_m=0.0, reach_m=-1.0)


def test_two_circles_of_one_obstacle_are_not_a_passage() -> None:
    # A wall's parts across the path, 10 m apart: the water between them is the wall's, not a gate.
    a = CircleObstacle((100.0, -5.0), 4.0, D_S, obstacle_id=7)
    b = CircleObstacle((100.0, 5.0), 4.0, D_S, obstacle_id=7)
    assert passages_along(*PATH, (a, b), pattern_width_m=0.0, vehicle_margin_m=MARGIN_M, reach_m=5.0) == ()
    apart = (a, CircleObstacle((100.0, 5.0), 4.0, D_S, obstacle_id=8))
    (p,) = passages_along(*PATH, apart, pattern_width_m=0.0, vehicle_margin_m=MARGIN_M, reach_m=5.0)
    assert p.width is PassageWidth.BLOCKED


def test_a_gate_that_crosses_a_third_circle_is_not_a_passage() -> None:
    # Two walls' ends 40 m apart across the path with a rock between: the passages are either side of the rock.
    left, right = CircleObstacle((100.0, -20.0), 4.0, D_S), CircleObstacle((100.0, 20.0), 4.0, D_S)
    rock = CircleObstacle((100.0, 3.0), 6.0, D_S)
    found = passages_along(*PATH, (left, right, rock), pattern_width_m=0.0, vehicle_margin_m=MARGIN_M, reach_m=30.0)
    assert {frozenset((p.first, p.second)) for p in found} == {frozenset((0, 2)), frozenset((1, 2))}
