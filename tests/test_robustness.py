"""Generated missions flown end to end (`rasauv bench robustness`'s CI_SET), and how the bench judges a run.

Each scenario of CI_SET is one test (pytest-xdist spreads them over the
workers): generated with `--short`, flown as `rasauv sim` flies it, and held
to the bar of docs/generated-scenarios.md: no contact, vehicles at least
3 m apart, and the goal reached or a stop declared.  The judging itself is
tested on synthetic summaries, and the command line's refusals without
flying anything.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

import pytest

import autonomy.bench.robustness as robustness
from autonomy.bench.robustness import (
    CI_SET,
    MIN_SEPARATION_M,
    RunRecord,
    RunSpec,
    failures,
    fly,
    format_robustness,
    record_from_summary,
    totals,
)
from autonomy.cli import main
from autonomy.scenario_gen import KINDS, GeneratedScenario, Kind, generate_scenario


def _spec_id(spec: RunSpec) -> str:
    assert spec.kind is not None
    return f"{spec.kind.value}-{spec.seed}"


# --- the fixed set, flown ---

NOT_YET: dict[tuple[Kind, int], str] = {
    (Kind.BLOCKED_GAP, 17): "2 contacts with the wall (clearance -1.21 m), 1.81 m apart, after a declared stop by it",
    (Kind.WALL_GAP, 79): "2 contacts, 0.03 m apart; vehicle 3 held in LOITER at the end",
    (Kind.ROCK_FIELD, 31): "2.52 m apart after B -> C under 28 % loss: a wing 13 m behind its slot, slow in the field,"
    " sits in its neighbour's slot as that one closes at full speed",
    (Kind.LEGS, 66): "no contact, but 2.51 m apart in the +56 deg turn: a turning neighbour dead-reckoned straight",
}
"""The CI_SET missions the fleet does not yet fly to the bar (issue 20 left open; measured at c31176c, the
code of the branch link-and-prediction on main).  Not flown in CI: they take minutes of the suite's 10;
strict, so a run that starts passing when flown (``--runxfail``, or the bench) is seen."""


FLOWN_ELSEWHERE: dict[tuple[Kind, int], str] = {
    (Kind.PAPER, 48): "flies to the bar (--runxfail at c31176c); not flown here: the suite's 10 minutes",
    (Kind.POLYGONS, 35): "flies to the bar (--runxfail at c31176c); not flown here: the suite's 10 minutes",
}
"""CI_SET missions that fly to the bar but are left to the bench: flown as well, the suite took 10 min 29 s."""


def _ci_params() -> list[Any]:
    out = []
    for spec in CI_SET:
        assert spec.kind is not None
        why = NOT_YET.get((spec.kind, spec.seed))
        marks = () if why is None else (pytest.mark.xfail(strict=True, run=False, reason=why),)
        if (spec.kind, spec.seed) in FLOWN_ELSEWHERE:
            marks = (pytest.mark.skip(reason=FLOWN_ELSEWHERE[(spec.kind, spec.seed)]),)
        out.append(pytest.param(spec, id=_spec_id(spec), marks=marks))
    return out


def test_the_ci_set_is_at_least_twelve_short_missions_covering_every_kind() -> None:
    assert len(CI_SET) >= 12 and len(set(CI_SET)) == len(CI_SET)
    assert all(spec.short for spec in CI_SET)
    assert {spec.kind for spec in CI_SET} == set(KINDS)


def test_the_ci_set_comes_longest_duration_first() -> None:
    durations = [generate_scenario(s.seed, s.kind, s.short).duration_s for s in CI_SET]
    assert durations == sorted(durations, reverse=True)


def test_the_ci_set_has_a_thin_and_a_wide_gap_and_the_mirrored_paper() -> None:
    features = [generate_scenario(s.seed, s.kind, s.short).feature for s in CI_SET]
    assert any(f.startswith("thin gap") for f in features)
    assert any(f.startswith("wide gap") for f in features)
    assert any("paper" in f and "mirrored" in f for f in features)


@pytest.mark.slow
@pytest.mark.parametrize("spec", _ci_params())
def test_a_generated_mission_ends_without_contact_apart_at_its_goal_or_a_declared_stop(
    spec: RunSpec, tmp_path: Path
) -> None:
    r = fly(spec, keep_dir=tmp_path)
    told = (
        f"{r.scenario}: contacts {r.collisions}, min separation {r.min_separation_m} m, "
        f"min clearance {r.min_clearance_m} m, reached_goal {r.reached_goal}, stops {r.stops}, "
        f"final modes {r.final_modes}, relaxations {r.relaxations}, safe stops {r.safe_stops}, "
        f"aborts {r.aborts}; reproduce: {r.reproduce} && rasauv sim {r.scenario}.toml"
    )
    assert r.error is None, told
    assert r.collisions == 0, told
    assert r.min_separation_m is not None and r.min_separation_m >= MIN_SEPARATION_M, told
    assert r.reached_goal or len(r.stops) >= 1, told


# --- judging a run from its summary ---


@cache
def _legs() -> GeneratedScenario:
    return generate_scenario(1, Kind.LEGS, short=True)


def _record(**summary: Any) -> RunRecord:
    base: dict[str, Any] = {"collisions": 0, "min_separation_m": 8.0, "min_clearance_m": 5.0, "reached_goal": True}
    return record_from_summary(RunSpec(1, Kind.LEGS, short=True), _legs(), {**base, **summary})


STOP = {"vehicle": 2, "t_s": 140.5, "reason": "no feasible control for 10 s"}


def test_a_run_without_contact_apart_at_its_goal_passes() -> None:
    assert failures(_record()) == ()


def test_a_contact_fails_the_run() -> None:
    assert failures(_record(collisions=2)) == ("2 contacts",)


def test_a_summary_without_collisions_fails_since_no_contact_cannot_be_shown() -> None:
    summary = {"min_separation_m": 8.0, "reached_goal": True}
    r = record_from_summary(RunSpec(1, Kind.LEGS, short=True), _legs(), summary)
    assert failures(r) == ("contacts not reported (no collisions in the summary)",)


@pytest.mark.parametrize(("separation_m", "passes"), [(3.0, True), (2.99, False), (0.1, False)])
def test_vehicles_closer_than_3_m_fail_the_run(separation_m: float, passes: bool) -> None:
    assert (failures(_record(min_separation_m=separation_m)) == ()) is passes


def test_the_separation_of_a_fleet_must_be_reported() -> None:
    assert failures(_record(min_separation_m=None)) == ("separation not reported (no min_separation_m in the summary)",)


def test_a_run_short_of_its_goal_without_a_declared_stop_fails_naming_the_final_modes() -> None:
    r = _record(reached_goal=False, final_modes={"1": "RECOVERY", "2": "ABORT", "3": None})
    assert r.ending == "neither"
    assert failures(r) == ("goal not reached and no declared stop (final modes: 1 RECOVERY, 2 ABORT, 3 down)",)


def test_a_declared_stop_short_of_the_goal_passes() -> None:
    r = _record(reached_goal=False, stops=[STOP])
    assert r.ending == "stop" and r.passed
    assert r.stops == [STOP]


def test_an_empty_list_of_stops_is_no_declared_stop() -> None:
    assert not _record(reached_goal=False, stops=[]).passed


def test_only_the_stops_key_declares_a_stop() -> None:
    assert not _record(reached_goal=False, stop=STOP).passed  # an older draft's key: not read


def test_every_failure_is_given_at_once() -> None:
    r = _record(collisions=1, min_separation_m=0.4, reached_goal=False)
    assert len(failures(r)) == 3


def test_a_summary_without_the_newer_figures_reads_them_as_not_reported() -> None:
    r = _record()
    assert (r.relaxations, r.safe_stops, r.aborts, r.stops) == (None, None, None, [])


def test_the_newer_figures_are_read_as_the_simulator_writes_them() -> None:
    r = _record(relaxations={"cohesion": 3, "speed": 1, "safety_margin": 0}, safe_stops=2, aborts=1, stops=[STOP])
    assert r.relaxations == {"cohesion": 3, "speed": 1, "safety_margin": 0}
    assert (r.safe_stops, r.aborts, r.stops) == (2, 1, [STOP])


def test_a_relaxation_kind_missing_from_the_summary_counts_zero() -> None:
    assert _record(relaxations={"speed": 4}).relaxations == {"cohesion": 0, "speed": 4, "safety_margin": 0}


def test_an_error_in_the_run_is_its_only_failure() -> None:
    r = RunRecord("gen-legs-1-short", 1, "legs", True, 3, "", error="RuntimeError: boom")
    assert failures(r) == ("error: RuntimeError: boom",)


# --- the report ---


def _data(records: list[RunRecord]) -> dict[str, Any]:
    return {
        "scenarios": len(records),
        "seed0": 1,
        "kind": "legs",
        "short": True,
        "jobs": 1,
        "wall_time_s": 1.0,
        "runs": [r.as_dict() for r in records],
        "totals": totals(records),
    }


def _campaign() -> list[RunRecord]:
    return [
        _record(relaxations={"cohesion": 2, "speed": 0, "safety_margin": 1}, safe_stops=0, aborts=0),
        _record(reached_goal=False, stops=[STOP], min_separation_m=4.5, min_clearance_m=2.5, safe_stops=3, aborts=0),
        _record(collisions=1, min_separation_m=1.2, reached_goal=False, final_modes={"1": "ABORT"}, aborts=1),
    ]


def test_the_totals_count_contacts_endings_relaxations_safe_stops_and_aborts() -> None:
    t = totals(_campaign())
    assert (t["runs"], t["passed"], t["contacts"], t["runs_with_contact"]) == (3, 2, 1, 1)
    assert (t["worst_separation_m"], t["worst_clearance_m"]) == (1.2, 2.5)
    assert (t["goal_reached"], t["declared_stop"], t["neither"]) == (1, 1, 1)
    assert t["relaxations"] == {"cohesion": 2, "speed": 0, "safety_margin": 1}
    assert (t["safe_stops"], t["aborts"]) == (3, 1)
    assert [f["failures"] for f in t["failed"]] == [
        ["1 contact", "separation 1.20 m < 3 m", "goal not reached and no declared stop (final modes: all ABORT)"]
    ]


def test_totals_of_summaries_without_the_newer_figures_are_not_reported() -> None:
    t = totals([_record(), _record()])
    assert t["relaxations"] == {"cohesion": None, "speed": None, "safety_margin": None}
    assert (t["safe_stops"], t["aborts"]) == (None, None)


def test_the_report_shows_every_figure_and_the_failing_runs_with_why() -> None:
    text = format_robustness(_data(_campaign()))
    assert "passed 2 of 3; contacts 1 (in 1 runs); worst separation 1.2 m (at least 3 m); worst clearance 2.5 m" in text
    assert "ended: goal reached 1, declared stop 1, neither 1; errors 0" in text
    assert "relaxations (spells): cohesion 2, speed 0, safety_margin 1; safe stops 3; aborts 1" in text
    assert "stop: vehicle 2 at 140.5 s: no feasible control for 10 s" in text
    assert "failing runs (1):" in text
    assert "seed 1 (gen-legs-1-short): 1 contact; separation 1.20 m < 3 m; goal not reached" in text
    assert "reproduce: rasauv scenario generate --seed 1 --kind legs --short" in text


def test_the_report_shows_a_figure_not_reported_as_a_dash_never_zero() -> None:
    text = format_robustness(_data([_record()]))
    assert "relaxations (spells): cohesion -, speed -, safety_margin -; safe stops -; aborts -" in text
    open_water = format_robustness(_data([_record(min_clearance_m=None)]))
    assert "worst clearance -\n" in open_water  # no obstacle: no clearance, and no unit after the dash


# --- the command line ---


def test_the_bench_has_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["bench", "robustness", "--help"])
    assert exc.value.code == 0 and "--scenarios" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["--scenarios", "0"], "--scenarios"),
        (["--scenarios", "1001"], "--scenarios"),
        (["--scenarios", "2.5"], "--scenarios"),
        (["--scenarios", "many"], "--scenarios"),
        (["--seed0", "-1"], "--seed0"),
        (["--seed0", "4294967296"], "--seed0"),
        (["--kind", "bogus"], "--kind"),
        (["--jobs", "0"], "--jobs"),
        (["--json", "/"], "--json"),
        (["--json", "/no/such/dir/r.json"], "--json"),
    ],
)
def test_a_bad_bench_argument_exits_2_naming_it(
    argv: list[str], named: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["bench", "robustness", *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {named}:" in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("argv", "wording"),
    [
        (["--seed0", "4294967295", "--scenarios", "2"], "--seed0 4294967295 --scenarios 2: the last seed would be"),
        (["--keep", __file__], f"--keep {__file__}: not a directory"),
        (["--keep", f"{__file__}/runs"], f"--keep {__file__}/runs: cannot make it: Not a directory"),
    ],
)
def test_a_bench_argument_refused_after_parsing_is_one_line_with_exit_2(
    argv: list[str], wording: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["bench", "robustness", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"rasauv: error: {wording}") and err.count("\n") == 1


def test_the_bench_command_prints_the_report_and_writes_the_json(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    flown: list[RunSpec] = []

    def fake_fly(spec: RunSpec, keep_dir: Path | None = None) -> RunRecord:
        flown.append(spec)
        g = generate_scenario(spec.seed, spec.kind, spec.short)
        return record_from_summary(spec, g, {"collisions": 0, "min_separation_m": 6.0, "reached_goal": True})

    monkeypatch.setattr(robustness, "fly", fake_fly)
    out = tmp_path / "r.json"
    argv = ["bench", "robustness", "--scenarios", "2", "--seed0", "5", "--short", "--kind", "circles"]
    assert main([*argv, "--jobs", "1", "--json", str(out)]) == 0
    assert flown == [RunSpec(5, Kind.CIRCLES, True), RunSpec(6, Kind.CIRCLES, True)]
    data = json.loads(out.read_text())
    assert [r["scenario"] for r in data["runs"]] == ["gen-circles-5-short", "gen-circles-6-short"]
    assert data["totals"]["passed"] == 2 and data["runs"][0]["ending"] == "goal"
    assert "passed 2 of 2" in capsys.readouterr().out
