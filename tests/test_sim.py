"""`rasauv sim`: a whole mission in lockstep, scored on the truth, with its summary, logs and picture."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from autonomy.cli import main
from bridge.flightlog.reader import read_log

ROOT = Path(__file__).resolve().parents[1]


def _short_survey(tmp_path: Path) -> Path:
    """The shipped survey line cut to 150 m, so that the test flies it in seconds."""
    text = (ROOT / "config" / "scenarios" / "survey-line.toml").read_text()
    text = text.replace("[[0.0, 0.0], [400.0, 0.0]]", "[[0.0, 0.0], [150.0, 0.0]]").replace(
        "duration_s = 600.0", "duration_s = 400.0"
    )
    path = tmp_path / "short.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("sim")
    out = tmp / "out"
    assert main(["sim", str(_short_survey(tmp)), "--out", str(out), "--quiet"]) == 0
    return out


@pytest.mark.slow
def test_the_formation_flies_the_line_and_every_vehicle_ends_in_recovery_at_the_goal(run: Path) -> None:
    summary = json.loads((run / "summary.json").read_text())
    assert summary["reached_goal"] is True
    assert summary["collisions"] == 0
    assert [m["mode"] for m in summary["mode_trace"]] == ["LOITER", "A", "D", "RECOVERY"]
    assert summary["expect_ok"] is True, summary["expect_failures"]


@pytest.mark.slow
def test_the_summary_has_the_schema_fields(run: Path) -> None:
    summary = json.loads((run / "summary.json").read_text())
    fields = {
        "scenario", "seed", "sim_time_s", "wall_time_s", "reached_goal", "collisions", "min_clearance_m",
        "min_separation_m", "cross_track_rms_m", "formation_error_rms_m", "ekf_position_rms_m", "mode_trace",
        "mpc_step_ms", "acoustic", "expect_ok", "failsafe_actions",
    }  # fmt: skip
    assert fields <= summary.keys()
    assert summary["failsafe_actions"] == []  # a healthy mission trips nothing
    assert summary["acoustic"]["frames_delivered"] > 0  # the neighbours were heard, not read from the truth
    assert summary["min_separation_m"] > 3.0


@pytest.mark.slow
def test_the_summary_times_every_stage_of_the_loops_tick(run: Path) -> None:
    stages = json.loads((run / "summary.json").read_text())["stage_ms"]
    assert list(stages) == ["wires", "ekf", "avoidance", "automaton", "controller", "log"]
    assert all(0.0 < s["p99"] <= s["max"] for s in stages.values()), stages


@pytest.mark.slow
def test_the_summary_says_where_and_when_the_closest_approach_was(run: Path) -> None:
    summary = json.loads((run / "summary.json").read_text())
    at = summary["min_separation_at"]
    (xa, ya), (xb, yb) = at["at_ne_m"]
    assert sorted(at["vehicles"]) in ([1, 2], [1, 3], [2, 3])
    assert 0.0 <= at["t_s"] <= summary["sim_time_s"]
    assert ((xa - xb) ** 2 + (ya - yb) ** 2) ** 0.5 == pytest.approx(summary["min_separation_m"])


def test_no_plot_leaves_the_picture_out_and_the_summary_and_logs_in(tmp_path: Path) -> None:
    text = _short_survey(tmp_path).read_text().replace("duration_s = 400.0", "duration_s = 5.0")
    scenario = tmp_path / "five-seconds.toml"
    scenario.write_text(text)
    out = tmp_path / "out"
    assert main(["sim", str(scenario), "--out", str(out), "--quiet", "--no-plot"]) == 1, "5 s reach no goal"
    assert (out / "summary.json").exists() and (out / "vehicle-1.mcap").exists()
    assert not (out / "tracks.png").exists()


@pytest.mark.slow
def test_each_vehicle_leaves_an_mcap_log_and_the_run_a_picture(run: Path) -> None:
    for vid in (1, 2, 3):
        topics = {m.topic for m in read_log(run / f"vehicle-{vid}.mcap")}
        assert {"/estimate", "/decision", "/command", "/mode"} <= topics
    assert (run / "tracks.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_over_a_lossy_link_every_vehicle_gets_every_decision_and_flies_the_mission(tmp_path: Path) -> None:
    """30 % of frames lost: a vehicle that misses a MODE frame is re-told until its NAV says it follows it."""
    text = (ROOT / "config" / "scenarios" / "lossy-link.toml").read_text()
    short = text.replace("[[0.0, 0.0], [400.0, 0.0]]", "[[0.0, 0.0], [200.0, 0.0]]")
    assert short != text
    (tmp_path / "lossy.toml").write_text(short)
    assert main(["sim", str(tmp_path / "lossy.toml"), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["acoustic"]["lost"].get("random", 0) > 0
    assert summary["final_modes"] == {"1": "RECOVERY", "2": "RECOVERY", "3": "RECOVERY"}
    assert summary["reached_goal"] is True and summary["collisions"] == 0


def test_an_invalid_scenario_is_refused_naming_the_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "config" / "scenarios" / "survey-line.toml").read_text() + "\n[wind]\nspeed = 1\n")
    assert main(["sim", str(bad), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert "[wind] unknown key" in capsys.readouterr().err


def test_an_estimator_put_back_on_its_sensors_says_so_in_the_flight_log(tmp_path: Path) -> None:
    # gen-rock_field-16-short: vehicle 2, launched at rest in a 0.29 m/s current, takes the current for its
    # own way backwards and its DVL is gated out until the filter re-anchors the current to it (at 20 s).
    generated = tmp_path / "g16.toml"
    assert (
        main(["scenario", "generate", "--seed", "16", "--kind", "rock_field", "--short", "--out", str(generated)]) == 0
    )
    text = generated.read_text()
    assert "duration_s = 670.0" in text
    scenario = tmp_path / "first-40-s.toml"
    scenario.write_text(text.replace("duration_s = 670.0", "duration_s = 40.0"))
    out = tmp_path / "out"
    assert main(["sim", str(scenario), "--out", str(out), "--quiet", "--no-plot"]) == 1, "40 s reach no goal"
    lines = [m.payload["message"] for m in read_log(out / "vehicle-2.mcap", ["/log"])]
    lines = [line for line in lines if "re-anchored" in line]
    assert lines and "dvl" in lines[0]


def test_a_contact_is_reported_by_both_boards_counted_once_logged_and_fails_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = _short_survey(tmp_path).read_text().replace("duration_s = 400.0", "duration_s = 3.0")
    text = text.replace("start = [-15.0, -6.0, 0.0]", "start = [-5.0, 0.6, 0.0]", 1)  # vehicle 2 on vehicle 1
    scenario = tmp_path / "touching.toml"
    scenario.write_text(text)
    out = tmp_path / "out"
    assert main(["sim", str(scenario), "--out", str(out), "--quiet", "--no-plot"]) == 1, "expect_ok is false"
    assert "CONTACT: vehicle 1 at 0.05 s with vehicle 2" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["collisions"] == 1, "a pair's contact is one contact, though both boards report it"
    assert [(c["vehicle"], c["with_vehicle"]) for c in summary["contacts"]] == [(1, 2), (2, 1)]
    assert "collisions: 1" in summary["expect_failures"]
    messages = list(read_log(out / "vehicle-1.mcap"))
    contact = next(m.payload for m in messages if m.topic == "/sensor/contact")
    assert contact["other_vehicle_id"] == 2 and contact["penetration_m"] == pytest.approx(0.4, abs=0.05)
    told = [m for m in messages if m.topic == "/log" and "the board reports a CONTACT" in m.payload["message"]]
    assert len(told) == 1 and "with vehicle 2" in told[0].payload["message"], "the board's repeats are one contact"


def test_sim_exits_0_when_the_scenario_meets_its_expectations(tmp_path: Path) -> None:
    text = _short_survey(tmp_path).read_text().replace("duration_s = 400.0", "duration_s = 5.0")
    assert text.rstrip().endswith('"RECOVERY"]'), "the survey's [expect] is its last section"
    scenario = tmp_path / "expects-no-contact.toml"
    scenario.write_text(text.split("[expect]")[0] + "[expect]\nmin_clearance_m = 1.0\n")
    assert main(["sim", str(scenario), "--out", str(tmp_path / "out"), "--quiet", "--no-plot"]) == 0
