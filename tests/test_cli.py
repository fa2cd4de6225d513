"""The command line's contract: subcommands, help, and the JSON keys later checks read."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys

import pytest

from autonomy.cli import main


def test_help_lists_the_subcommands(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "model" in out and "bench" in out


@pytest.mark.parametrize(
    "argv",
    [
        ["model", "--help"],
        ["model", "turn", "--help"],
        ["model", "step", "--help"],
        ["bench", "--help"],
        ["bench", "model", "--help"],
        ["bench", "tables", "--help"],
        ["bench", "control", "--help"],
        ["bench", "ekf", "--help"],
        ["tables", "--help"],
        ["tables", "build", "--help"],
        ["tables", "info", "--help"],
        ["tables", "verify", "--help"],
        ["channel", "--help"],
        ["fleet", "--help"],
        ["fleet", "up", "--help"],
        ["fleet", "down", "--help"],
        ["fleet", "status", "--help"],
    ],
)
def test_every_subcommand_has_help(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 0
    assert "usage: rasauv" in capsys.readouterr().out


def test_model_turn_json_keeps_its_keys(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["model", "turn", "--rpm", "1500", "--rudder", "13.6", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {"u_mps", "v_mps", "r_radps", "speed_mps", "diameter_m"} <= data.keys()
    assert data["diameter_m"] == pytest.approx(12.1, rel=0.02)


def test_model_turn_with_no_rudder_reports_no_diameter(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["model", "turn", "--rudder", "0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["diameter_m"] is None


def test_model_step_json_reports_the_rise_time(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["model", "step", "--rpm", "1500", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["steady_speed_mps"] == pytest.approx(1.54, rel=0.02)
    assert data["rise_time_90_s"] > 0.0


def test_bad_vehicle_file_is_a_clear_error_not_a_traceback(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["model", "turn", "--vehicle", "/nonexistent/v.toml"]) == 2
    assert "v.toml: vehicle parameter file not found" in capsys.readouterr().err


def test_bench_model_runs_and_writes_its_figures(tmp_path: object) -> None:
    out = f"{tmp_path}/bench.json"
    assert main(["bench", "model", "--trajectories", "200", "--horizon", "1", "--repeats", "1", "--json", out]) == 0
    with open(out, encoding="utf-8") as fh:
        data = json.load(fh)
    # no meets_target: the target is set for the default batch (tests/test_cli_input.py)
    assert {
        "batch_s_median",
        "ns_per_trajectory_step",
        "single_step_us_median",
    } <= data.keys()


def test_console_script_is_installed() -> None:
    done = subprocess.run([sys.executable, "-m", "autonomy.cli", "--help"], capture_output=True, text=True, check=False)
    assert done.returncode == 0 and "model" in done.stdout


def test_tables_build_info_verify_round_trip(tmp_path: object, capsys: pytest.CaptureFixture[str]) -> None:
    from autonomy.bench.tables import SMALL_SPEC_FILE

    out = f"{tmp_path}/t"
    assert main(["tables", "build", str(SMALL_SPEC_FILE), "--out", out, "--jobs", "1", "--quiet"]) == 0
    assert "Proposition 2 measured" in capsys.readouterr().out
    assert main(["tables", "info", out, "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert {
        "bins",
        "candidates",
        "total_bytes",
        "horizon_s",
        "proposition2_measured",
        "proposition2_bound",
        "straight_value_residual",
        "loiter_value_residual",
    } <= info.keys()
    assert main(["tables", "verify", out]) == 0
    assert "intact" in capsys.readouterr().out


def test_tables_verify_fails_with_the_reason(tmp_path: object, capsys: pytest.CaptureFixture[str]) -> None:
    from autonomy.bench.tables import SMALL_SPEC_FILE

    out = f"{tmp_path}/t"
    assert main(["tables", "build", str(SMALL_SPEC_FILE), "--out", out, "--jobs", "1", "--quiet"]) == 0
    with open(f"{out}/control_cost.npy", "r+b") as fh:
        fh.seek(-1, 2)
        fh.write(b"\x7f")
    assert main(["tables", "verify", out]) == 2
    assert "control_cost.npy: contents differ" in capsys.readouterr().err


@pytest.fixture(scope="module")
def bench_tables_quick_output() -> str:
    """`bench tables --quick`, run once for the tests that read what it prints."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["bench", "tables", "--quick"]) == 0
    return out.getvalue()


def test_bench_tables_quick_produces_every_figure(bench_tables_quick_output: str) -> None:
    out = bench_tables_quick_output
    for key in (
        "build_s",
        "size_mb",
        "interp_kuhn_3d_qps",
        "candidate_eval_ms_p50",
        "obstacle_field_300m_ms",
    ):
        assert key in out


def test_bench_tables_quick_prints_a_table_not_a_dict(bench_tables_quick_output: str) -> None:
    lines = bench_tables_quick_output.splitlines()
    assert "{" not in bench_tables_quick_output and "targets" not in lines[1]
    assert lines[1].split() == ["figure", "measured"]
    assert all(len(line.split()) == 2 for line in lines[2:-1])  # a figure and its value, no verdict


def test_bench_tables_quick_is_not_judged_against_the_targets(bench_tables_quick_output: str) -> None:
    assert "meets_target" not in bench_tables_quick_output
    assert "not judged against the targets" in bench_tables_quick_output.splitlines()[-1]
