"""Generated scenarios: what `rasauv scenario generate` promises (docs/generated-scenarios.md).

Nothing here flies: the files are loaded through the scenario loader and
measured (tests/test_robustness.py flies them).  The draws are seeded, so
every test sees the same scenarios every time.
"""

from __future__ import annotations

import itertools
import math
import re
import tempfile
import tomllib
from functools import cache
from pathlib import Path
from typing import Any

import pytest
import shapely
from shapely.geometry import Point

from autonomy.cli import main
from autonomy.scenario import DEFAULT_SCENARIO_FILE, Scenario, load_scenario
from autonomy.scenario_gen import (
    KINDS,
    MAX_DRAWS,
    FlyabilityRules,
    GeneratedScenario,
    GenerationError,
    Kind,
    flyability_problem,
    generate_scenario,
    generate_toml,
)
from autonomy.scenario_gen.generate import draw, problem_of
from autonomy.scenario_gen.geometry import obstacle_shape
from autonomy.scenario_gen.tomlwriter import TomlTable, toml_document, toml_value
from bridge.errors import InputError
from vehicle_model import Circle, Polygon

ROOT = Path(__file__).resolve().parents[1]
SEEDS = range(50)
CASES = [(kind, short) for kind in KINDS for short in (False, True)]


def _id(case: tuple[Kind, bool]) -> str:
    return f"{case[0].value}{'-short' if case[1] else ''}"


@cache
def _generated(kind: Kind, short: bool) -> tuple[tuple[GeneratedScenario, Scenario], ...]:
    """50 seeds of one kind, each generated, written and loaded back (once per test session)."""
    out = []
    for seed in SEEDS:
        g = generate_scenario(seed, kind, short)
        out.append((g, _loaded(generate_toml(seed, kind, short))))
    return tuple(out)


def _loaded(text: str) -> Scenario:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "generated.toml"
        path.write_text(text)
        return load_scenario(path)


def _all_loaded() -> list[tuple[GeneratedScenario, Scenario]]:
    return [pair for kind, short in CASES for pair in _generated(kind, short)]


# --- determinism ---


@pytest.mark.parametrize("case", CASES, ids=_id)
def test_the_same_seed_writes_the_same_bytes(case: tuple[Kind, bool]) -> None:
    kind, short = case
    assert all(generate_toml(seed, kind, short) == generate_toml(seed, kind, short) for seed in range(5))


def test_another_seed_writes_another_scenario() -> None:
    texts = {generate_toml(seed, Kind.CIRCLES) for seed in range(20)}
    assert len(texts) == 20


def test_kind_any_writes_what_the_kind_it_draws_writes() -> None:
    for seed in range(20):
        g = generate_scenario(seed)
        assert generate_toml(seed) == generate_toml(seed, g.kind)


def test_kind_any_draws_every_kind() -> None:
    assert {generate_scenario(seed).kind for seed in range(100)} == set(KINDS)


def test_the_command_writes_the_generators_bytes(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["scenario", "generate", "--seed", "11", "--kind", "wall_gap"]) == 0
    assert capsys.readouterr().out == generate_toml(11, Kind.WALL_GAP)
    out = tmp_path / "s.toml"
    assert main(["scenario", "generate", "--seed", "11", "--kind", "wall_gap", "--out", str(out)]) == 0
    assert out.read_text() == generate_toml(11, Kind.WALL_GAP)


# --- every kind loads, and its figures are in the documented ranges ---


@pytest.mark.parametrize("case", CASES, ids=_id)
def test_every_kind_writes_files_the_loader_accepts(case: tuple[Kind, bool]) -> None:
    for g, s in _generated(*case):
        assert s.name == g.name
        assert len(s.world().obstacles) == len(g.obstacles)  # the plant builds its world from them


def test_the_fleet_has_3_to_8_vehicles_with_ids_1_to_n() -> None:
    counts = set()
    for g, s in _all_loaded():
        low, high = (3, 3) if g.short else (3, 8)
        assert low <= len(s.vehicles) <= high
        assert [v.id for v in s.vehicles] == list(range(1, len(s.vehicles) + 1))
        counts.add(len(s.vehicles))
    assert counts == set(range(3, 9))


def test_the_formation_is_drawn_in_its_ranges() -> None:
    patterns = set()
    for _, s in _all_loaded():
        patterns.add(s.formation.pattern)
        assert 10.0 <= s.formation.spacing_m <= 15.0
        assert 3.0 <= s.formation.safety_distance_m <= 5.0
    assert patterns == {"triangle", "transversal_line", "longitudinal_line"}


def test_the_path_speed_is_1_2_to_1_8_mps() -> None:
    assert all(1.2 <= s.path.speed_mps <= 1.8 for _, s in _all_loaded())


def test_the_current_is_at_most_0_3_mps_and_reaches_near_it() -> None:
    speeds = [math.hypot(s.current.north_mps, s.current.east_mps) for _, s in _all_loaded()]
    assert max(speeds) <= 0.3 and max(speeds) > 0.28 and min(speeds) < 0.02


def test_every_number_is_written_at_its_decimals() -> None:
    decimals = {
        "duration_s": 0,
        "speed_mps": 2,
        "spacing_m": 1,
        "safety_distance_m": 1,
        "north_mps": 3,
        "east_mps": 3,
        "loss_probability": 2,
        "at_s": 0,
        "radius_m": 1,
        "waypoints": 1,
        "center": 1,
        "vertices": 1,
        "start": 1,
    }
    for kind, short in CASES:
        for seed in range(10):
            text = generate_toml(seed, kind, short)
            for key, value in _numbers(tomllib.loads(text)):
                if key in decimals:
                    assert round(value, decimals[key]) == value, (kind, seed, key, value)
            body = "\n".join(line for line in text.splitlines() if not line.startswith("#"))
            fractions = re.findall(r"\.(\d+)", body)
            assert max(len(f) for f in fractions) <= 3, (kind, seed)  # the current: 1 mm/s


def _numbers(node: object, key: str = "") -> list[tuple[str, float]]:
    """Every float in a loaded TOML document with the key it sits under (array elements: the array's key)."""
    if isinstance(node, dict):
        return [pair for k, v in node.items() for pair in _numbers(v, k)]
    if isinstance(node, list):
        return [pair for v in node for pair in _numbers(v, key)]
    return [(key, node)] if isinstance(node, float) else []


def test_the_acoustic_loss_is_at_most_0_4() -> None:
    losses = [s.comms.loss_probability for _, s in _all_loaded()]
    assert all(0.0 <= p <= 0.4 for p in losses)
    assert max(losses) > 0.3


def test_a_surfacing_comes_mid_mission_before_the_end() -> None:
    surfacings = [(f, s) for _, s in _all_loaded() for f in s.surfacing]
    assert surfacings
    assert all(60.0 < f.at_s < s.duration_s / 2 for f, s in surfacings)


def test_a_mission_has_none_one_or_two_surfacings_two_by_different_vehicles_150_s_apart() -> None:
    counts = {len(s.surfacing) for _, s in _all_loaded()}
    assert counts == {0, 1, 2}
    for _, s in _all_loaded():
        if len(s.surfacing) == 2:
            first, second = s.surfacing
            assert second.at_s - first.at_s >= 150.0 and first.vehicle != second.vehicle


def test_the_legs_have_2_to_5_waypoints_and_turn_at_most_120_deg() -> None:
    for g, s in _generated(Kind.LEGS, False):
        w = s.path.waypoints
        assert 2 <= len(w) <= 5
        headings = [math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in itertools.pairwise(w)]
        turns = [abs(math.remainder(b - a, 2 * math.pi)) for a, b in itertools.pairwise(headings)]
        assert all(math.degrees(t) <= 120.1 for t in turns), g.name


def test_a_short_mission_is_150_to_300_m() -> None:
    lengths = [g.path_length_m for kind in KINDS for g, _ in _generated(kind, True)]
    assert min(lengths) >= 150.0 and max(lengths) <= 300.0


def test_the_duration_leaves_twice_the_paths_time() -> None:
    assert all(s.duration_s >= 2.0 * g.path_length_m / s.path.speed_mps for g, s in _all_loaded())


def test_the_fleet_starts_in_formation_behind_the_first_waypoint_heading_along_the_first_leg() -> None:
    for g, s in _all_loaded():
        (n0, e0), (n1, e1) = s.path.waypoints[0], s.path.waypoints[1]
        leg = math.atan2(e1 - e0, n1 - n0)
        for v in s.vehicles:
            n, e, heading_deg = v.start
            assert abs(math.remainder(math.radians(heading_deg) - leg, 2 * math.pi)) < math.radians(1.0), g.name
            assert (n - n0) * math.cos(leg) + (e - e0) * math.sin(leg) < -4.0, g.name
        starts = [v.start[:2] for v in s.vehicles]
        nearest = min(math.dist(a, b) for i, a in enumerate(starts) for b in starts[i + 1 :])
        assert nearest >= s.formation.spacing_m - 0.2, g.name


def test_no_obstacle_is_near_a_start_or_the_goal() -> None:
    for g, s in _all_loaded():
        shapes = [obstacle_shape(o) for o in s.world().obstacles]
        for shape in shapes:
            assert all(shape.distance(Point(v.start[:2])) >= 40.0 for v in s.vehicles), g.name
            assert shape.distance(Point(s.path.waypoints[-1])) >= 60.0, g.name


def test_every_generated_scenario_passes_the_flyability_check() -> None:
    assert all(problem_of(g) is None for g, _ in _all_loaded())


# --- what each kind draws ---


def test_polygon_rocks_come_convex_and_non_convex() -> None:
    convex = non_convex = 0
    for g, _ in _generated(Kind.POLYGONS, False):
        told = g.feature.split("(")[1].split(")")[0].split(", ")
        for o, what in zip(g.obstacles, told, strict=True):
            shape = obstacle_shape(o)
            hull_excess = shape.convex_hull.area / shape.area - 1.0
            if what.startswith("convex"):
                convex += 1
                assert hull_excess < 1e-3, g.name
            else:
                non_convex += 1
                assert hull_excess > 0.01, g.name
    assert convex > 10 and non_convex > 10


def _wall_parts(g: GeneratedScenario) -> tuple[Any, Any]:
    return obstacle_shape(g.obstacles[0]), obstacle_shape(g.obstacles[1])


def test_a_thin_gap_fits_one_vehicle_with_d_s_either_side() -> None:
    thin = [g for g, _ in _generated(Kind.WALL_GAP, False) if g.feature.startswith("thin")]
    assert thin
    for g in thin:
        port, starboard = _wall_parts(g)
        free = port.distance(starboard) - 2.0 * g.fleet.safety_distance_m
        assert 5.0 - 0.3 <= free <= 8.0 + 0.3, g.name


def test_a_wide_gap_fits_the_whole_pattern() -> None:
    wide = [g for g, _ in _generated(Kind.WALL_GAP, False) if g.feature.startswith("wide")]
    assert wide
    for g in wide:
        port, starboard = _wall_parts(g)
        free = port.distance(starboard) - 2.0 * g.fleet.safety_distance_m
        assert free >= g.fleet.width_m + 2.0 + 5.0 - 0.3, g.name


def test_a_blocked_gap_is_closed_by_a_rock_touching_both_parts_of_the_wall() -> None:
    for g, _ in _generated(Kind.BLOCKED_GAP, False):
        port, starboard = _wall_parts(g)
        plug = obstacle_shape(g.obstacles[2])
        assert isinstance(g.obstacles[2], Circle)
        assert plug.intersects(port) and plug.intersects(starboard), g.name


def test_a_blocked_gap_leaves_a_way_round_an_end_of_the_wall() -> None:
    for g, _ in _generated(Kind.BLOCKED_GAP, True):
        port, starboard = _wall_parts(g)
        wall = shapely.union_all([port, starboard, obstacle_shape(g.obstacles[2])])
        assert wall.buffer(g.fleet.safety_distance_m + 2.0).geom_type == "Polygon"  # one piece: no gap in it
        assert problem_of(g) is None


def test_the_paper_kind_flies_the_papers_rocks_in_a_cross_current() -> None:
    paper = [o.radius_m for o in load_scenario(DEFAULT_SCENARIO_FILE).world().obstacles if isinstance(o, Circle)]
    for g, s in _generated(Kind.PAPER, False) + _generated(Kind.PAPER, True):
        radii = sorted(o.radius_m for o in g.obstacles if isinstance(o, Circle))
        assert radii == sorted(paper[-2:] if g.short else paper), g.name  # short: the thin passage's two
        (n0, e0), (n1, e1) = s.path.waypoints[0], s.path.waypoints[1]
        leg = (n1 - n0, e1 - e0)
        along = (s.current.north_mps * leg[0] + s.current.east_mps * leg[1]) / math.hypot(*leg)
        assert abs(along) < 0.01 and math.hypot(s.current.north_mps, s.current.east_mps) >= 0.09, g.name


def test_a_rock_field_keeps_two_d_s_and_5_m_between_rocks() -> None:
    for g, _ in _generated(Kind.ROCK_FIELD, False):
        rocks = [o for o in g.obstacles if isinstance(o, Circle)]
        assert len(rocks) >= 5
        gaps = [
            math.dist(a.center_ne_m, b.center_ne_m) - a.radius_m - b.radius_m
            for i, a in enumerate(rocks)
            for b in rocks[i + 1 :]
        ]
        assert min(gaps) >= 2.0 * g.fleet.safety_distance_m + 5.0 - 0.3, g.name


# --- the flyability check ---

LINE = [(0.0, 0.0), (400.0, 0.0)]
STARTS = [(-5.0, 0.0), (-15.0, -6.0), (-15.0, 6.0)]


def _wall_across(gap_m: float) -> list[Circle | Polygon]:
    """A 3 m wall across LINE at 200 m, 2 km long either side (beyond any area), with a gap on the path."""
    h = gap_m / 2.0
    return [
        Polygon(((198.5, -2000.0), (198.5, -h), (201.5, -h), (201.5, -2000.0))),
        Polygon(((198.5, h), (198.5, 2000.0), (201.5, 2000.0), (201.5, h))),
    ]


def test_a_corridor_with_a_gap_for_one_vehicle_is_accepted() -> None:
    assert flyability_problem(_wall_across(2 * 4.0 + 6.0), LINE, STARTS, 4.0) is None


def test_a_blocked_corridor_is_refused() -> None:
    problem = flyability_problem(_wall_across(0.5), LINE, STARTS, 4.0)
    assert problem is not None and "no way from start 0 to the goal" in problem


def test_a_gap_narrower_than_one_vehicle_with_d_s_either_side_is_refused() -> None:
    # 2 d_s + 2 x 1 m margin + a 2 m vehicle = 12 m: 11 m does not do
    assert flyability_problem(_wall_across(2 * 4.0 + 3.0), LINE, STARTS, 4.0) is not None


def test_a_way_round_the_end_of_a_wall_inside_the_area_is_accepted() -> None:
    wall = [Polygon(((198.5, -80.0), (198.5, 80.0), (201.5, 80.0), (201.5, -80.0)))]
    assert flyability_problem(wall, LINE, STARTS, 4.0) is None


def test_a_way_round_only_outside_the_area_is_refused() -> None:
    wall = [Polygon(((198.5, -80.0), (198.5, 80.0), (201.5, 80.0), (201.5, -80.0)))]
    assert flyability_problem(wall, LINE, STARTS, 4.0, FlyabilityRules(area_margin_m=60.0)) is not None


def test_an_obstacle_near_a_start_is_refused_naming_the_start() -> None:
    problem = flyability_problem([Circle((-15.0, 40.0), 10.0)], LINE, STARTS, 4.0)
    assert problem == "obstacle 0 is 24.0 m from start 2 (40 m needed)"  # the nearest start, not the first


def test_an_obstacle_near_the_goal_is_refused() -> None:
    problem = flyability_problem([Circle((430.0, 0.0), 10.0)], LINE, STARTS, 4.0)
    assert problem is not None and "from the goal" in problem


def test_a_self_intersecting_polygon_is_refused() -> None:
    bow_tie = Polygon(((200.0, 0.0), (230.0, 20.0), (230.0, 0.0), (200.0, 10.0)))  # lopsided: a non-zero area
    problem = flyability_problem([bow_tie], LINE, STARTS, 4.0)
    assert problem is not None and "not a simple polygon" in problem


# --- redraws ---

STRICT = FlyabilityRules(goal_clearance_m=150.0)
"""Refuses the draws whose rock comes within 150 m of the goal: some, not all."""


def test_a_refused_draw_is_redrawn_from_the_next_sub_seed() -> None:
    seed = next(s for s in range(50) if problem_of(draw(s, Kind.CIRCLES, False, 0), STRICT) is not None)
    g = generate_scenario(seed, Kind.CIRCLES, rules=STRICT)
    assert g.attempt >= 1
    assert g == draw(seed, Kind.CIRCLES, False, g.attempt)
    assert all(problem_of(draw(seed, Kind.CIRCLES, False, a), STRICT) is not None for a in range(g.attempt))
    assert generate_scenario(seed, Kind.CIRCLES, rules=STRICT) == g


def test_no_flyable_draw_in_the_bound_is_an_error_naming_the_seed_and_the_kind() -> None:
    with pytest.raises(GenerationError, match=f"seed 4, kind circles: no flyable scenario in {MAX_DRAWS} draws"):
        generate_scenario(4, Kind.CIRCLES, rules=FlyabilityRules(goal_clearance_m=10_000.0))


# --- the TOML writer ---


def test_the_writer_round_trips_through_tomllib() -> None:
    items = (
        ("text", 'a "quoted" \\ back\tslash\nand ü'),
        ("whole", -3),
        ("real", 0.1),
        ("tiny", 1e-300),
        ("flag", False),
        ("nested", [[1.0, -2.5], [3.0, 4.0]]),
    )
    text = toml_document([TomlTable(None, items), TomlTable("v", (("id", 1),), array=True)])
    assert tomllib.loads(text) == {**{k: v for k, v in items}, "v": [{"id": 1}]}


def test_the_writer_writes_no_negative_zero() -> None:
    assert toml_value(-0.0) == "0.0"


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_the_writer_refuses_what_toml_cannot_hold(value: float) -> None:
    with pytest.raises(InputError, match="expected a finite float"):
        toml_value(value)


def test_the_writer_refuses_a_key_that_is_not_bare() -> None:
    with pytest.raises(InputError, match="expected a bare key"):
        toml_document([TomlTable(None, (("a key", 1),))])


# --- the command line ---


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        ([], "--seed"),
        (["--seed", "-1"], "--seed"),
        (["--seed", "1.5"], "--seed"),
        (["--seed", "x"], "--seed"),
        (["--seed", "1", "--kind", "bogus"], "--kind"),
        (["--seed", "1", "--out", "/"], "--out"),
        (["--seed", "1", "--out", "/no/such/dir/s.toml"], "--out"),
        (["--seed", "1", "--out", ""], "--out"),
        (["--seed", "1", "--out", "x" * 300], "--out"),
        (["--seed", "1", "--out", f"{__file__}/s.toml"], "--out"),  # a file as the directory
        (["--seed", "4294967296"], "--seed"),
    ],
)
def test_a_bad_argument_exits_2_naming_it(argv: list[str], named: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["scenario", "generate", *argv])
    assert exc.value.code == 2
    assert named in capsys.readouterr().err


def test_the_command_has_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["scenario", "generate", "--help"])
    assert exc.value.code == 0 and "--seed" in capsys.readouterr().out


def test_a_file_that_cannot_be_written_is_one_line_naming_it(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenario", "generate", "--seed", "1", "--out", "/dev/full"]) == 2
    err = capsys.readouterr().err
    assert err == "rasauv: error: --out /dev/full: cannot write the scenario: No space left on device\n"


def test_the_paper_kind_comes_mirrored_and_as_drawn() -> None:
    features = {g.feature for g, _ in _generated(Kind.PAPER, False) + _generated(Kind.PAPER, True)}
    assert any("mirrored" in f for f in features) and any("as drawn" in f for f in features)


def test_every_kind_is_documented() -> None:
    text = (ROOT / "docs" / "generated-scenarios.md").read_text()
    assert all(f"`{kind.value}`" in text for kind in KINDS)
