"""The vehicle loop's obstacle side round a thin passage (autonomy/vehicle/avoidance.py), on paper-fig6's O2 and O3."""

from __future__ import annotations

import numpy as np
import pytest

from autonomy.control.path import Path
from autonomy.control.types import LegReference
from autonomy.mission import MissionEvent
from autonomy.obstacles.points import WorldPoints
from autonomy.records import Estimate
from autonomy.vehicle.avoidance import Avoidance, AvoidanceConfig, describe_passages, settled_class
from bridge.acoustic.messages import ObstacleMessage
from bridge.records import MissionMode

PATH = Path(((0.0, 0.0), (700.0, 0.0)), 20.0)
TRANSVERSAL_HALF_WIDTH_M = 12.0
TRIANGLE_WIDTH_M = 12.0


def heard_o2_o3() -> Avoidance:
    """A follower that knows O2 and O3 from a neighbour's OBSTACLE frames (keep-clear radii a little over the truth)."""
    avoid = Avoidance(1, AvoidanceConfig(safety_m=4.0))
    avoid.heard(ObstacleMessage(300.0, 38.0, 25.5, 0.9, obstacle_id=1), 2, 100.0)
    avoid.heard(ObstacleMessage(320.0, -22.0, 24.5, 0.9, obstacle_id=2), 2, 100.0)
    avoid.tick(100.0)
    return avoid


def characterise(avoid: Avoidance, until_s: float) -> list[object]:
    events: list[object] = []
    t = 102.0
    while t <= until_s:
        events += avoid.events(MissionMode.B, t, (230.0 + 1.5 * (t - 102.0), 0.0), 0.0, 12.0, TRIANGLE_WIDTH_M, 0.0)
        t += 1.0
    return events


def test_in_b_the_transversal_line_aims_at_the_thin_passage_not_round_the_far_side() -> None:
    avoid = heard_o2_o3()
    assert characterise(avoid, 110.0) == []
    shift = avoid.shift(PATH, TRANSVERSAL_HALF_WIDTH_M)
    assert shift is not None
    # The gap's middle is 7.5 m to starboard; the line's nearest free place for its 24 m is round O3, 60 m to port.
    assert abs(shift.at(310.0) - 7.5) < 0.5


def test_outside_b_the_shift_is_sized_for_the_pattern_flown() -> None:
    avoid = heard_o2_o3()
    shift = avoid.shift(PATH, TRANSVERSAL_HALF_WIDTH_M)
    assert shift is not None
    assert abs(shift.at(310.0)) > 30.0


def test_in_c_the_detour_field_leaves_out_the_passages_sides() -> None:
    avoid = heard_o2_o3()
    assert "PASSAGE_THIN" in [getattr(e, "name", "") for e in characterise(avoid, 125.0)]
    # In the gap's mouth, a leg along the gate's line that grazes O3's keep-clear circle.
    estimate = Estimate(t_s=125.0, x_m=290.0, y_m=5.0, psi_rad=0.0, u_mps=1.5, v_mps=0.0, r_radps=0.0)
    leg = LegReference(start_ne_m=(290.0, 5.0), end_ne_m=(400.0, 5.0), along_m=0.0, t_s=125.0, speed_mps=1.5)
    assert avoid.field(estimate, leg, 125.0) is None


def a_wall_seen(avoid: Avoidance) -> None:
    """Feed the map a 60 m wall's face (north = 100), as one sweep, for its next tick."""
    east = np.linspace(-30.0, 30.0, 300)
    points = np.column_stack((np.full(east.size, 100.0), east))
    avoid.map.add_points(WorldPoints(np.zeros(east.size), points, np.full(east.size, 0.3)))


def test_a_walls_parts_go_to_the_link_one_at_a_time_and_only_when_no_obstacle_waits() -> None:
    avoid = Avoidance(1, AvoidanceConfig(safety_m=4.7))
    a_wall_seen(avoid)
    first = avoid.tick(1.0)
    parts = len(avoid.obstacles)
    assert parts > 5 and len(first) == 1
    assert avoid.tick(2.0, obstacle_waiting=True) == []
    sent = [first, *(avoid.tick(float(t)) for t in range(3, 3 + 2 * parts))]
    # One OBSTACLE fits a frame beside a NAV: never two from one tick; every part once, then quiet.
    assert max(len(m) for m in sent) == 1
    assert len({m[0].obstacle_id for m in sent if m}) == parts == sum(len(m) for m in sent)
    # The stalest is sent again after share_every_s.
    assert len(avoid.tick(3.0 + 60.0)) == 1


def test_a_passage_decision_says_what_it_saw_each_passage_its_class_and_free_width() -> None:
    avoid = heard_o2_o3()
    events = characterise(avoid, 140.0)
    assert MissionEvent.PASSAGE_THIN in events
    assert avoid.decision_reason.startswith("obstacles ") and " thin: " in avoid.decision_reason
    assert "m free beyond 2 d_s" in avoid.decision_reason and "m ahead" in avoid.decision_reason


def test_a_decision_with_no_passage_ahead_says_so() -> None:
    assert describe_passages((), 120.0) == "no passage within 120 m ahead"


def test_the_decision_passes_over_a_class_the_map_took_a_moment_ago() -> None:
    thin, blocked = MissionEvent.PASSAGE_THIN, MissionEvent.PASSAGE_BLOCKED
    held = [(0.0, thin, ()), (5.0, thin, ()), (19.2, blocked, ())]
    assert settled_class(held, 20.0, 3.0) == (thin, (), pytest.approx(19.2))


def test_the_decision_is_the_latest_settled_class_not_the_longest_held() -> None:
    wide, thin = MissionEvent.PASSAGE_WIDE, MissionEvent.PASSAGE_THIN  # early in B the gap is not yet seen
    assert settled_class([(0.0, wide, ()), (11.0, thin, ())], 20.0, 3.0) == (thin, (), 9.0)


def test_with_no_class_settled_the_latest_stands() -> None:
    wide, thin = MissionEvent.PASSAGE_WIDE, MissionEvent.PASSAGE_THIN
    assert settled_class([(0.0, wide, ()), (1.0, thin, ())], 2.0, 3.0) == (thin, (), 1.0)
    assert settled_class([], 20.0, 3.0) is None
