"""What a user can type: every bad value is refused with exit 2 and a message, never a traceback.

What needs the real process (the exit status through sys.exit, the absence of
a traceback on the terminal, the console script's --version) runs the command
in a subprocess; the value sweeps run in-process through main(), where an
escaping exception would fail the test just as surely and costs no start-up.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

import pytest

import autonomy.bench.ekf
import autonomy.bench.tables
import autonomy.cli
from autonomy.bench.model import QUICK
from autonomy.bench.tables import SMALL_SPEC_FILE
from autonomy.cli import main

# --- helpers ---


def run_rasauv(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "autonomy.cli", *argv], capture_output=True, text=True, check=False, timeout=120
    )


def assert_refused(done: subprocess.CompletedProcess[str], *named: str) -> None:
    """Exit 2, a message naming each of ``named``, and no traceback anywhere."""
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stdout + done.stderr
    for text in named:
        assert text in done.stderr


def argparse_refusal(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """argparse's own refusal: SystemExit(2); the message on stderr."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


def run_json(argv: list[str], capsys: pytest.CaptureFixture[str]) -> dict[str, Any]:
    assert main([*argv, "--json"]) == 0
    data: dict[str, Any] = json.loads(capsys.readouterr().out)
    return data


@pytest.fixture(scope="module")
def built_table(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small spec's tables, built once for the module; tests damage copies of it."""
    out = tmp_path_factory.mktemp("tables") / "small"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["tables", "build", str(SMALL_SPEC_FILE), "--out", str(out), "--jobs", "2", "--quiet"]) == 0
    return out


def table_copy(built: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "copy"
    shutil.copytree(built, copy)
    return copy


def edit_manifest(directory: Path, key: str, value: object) -> None:
    path = directory / "manifest.json"
    manifest = json.loads(path.read_text(encoding="utf-8"))
    manifest[key] = value(manifest[key]) if callable(value) else value
    path.write_text(json.dumps(manifest), encoding="utf-8")


# --- sizes and counts: whole numbers in range ---

SIZE_OPTIONS = [
    (["bench", "model"], "--trajectories"),
    (["bench", "model"], "--repeats"),
    (["bench", "ekf"], "--trials"),
    (["bench", "ekf"], "--jobs"),
    (["bench", "control"], "--seeds"),
    (["tables", "build"], "--jobs"),
]


@pytest.mark.parametrize(("command", "option"), SIZE_OPTIONS)
@pytest.mark.parametrize("value", ["0", "-1", "2.5", "1e4", "nan", "inf", "ten", "99999999"])
def test_a_count_that_is_not_a_whole_number_in_range_is_refused(
    command: list[str], option: str, value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    err = argparse_refusal([*command, f"{option}={value}"], capsys)
    assert f"argument {option}: expected a whole number from 1 to" in err
    assert value in err


@pytest.mark.parametrize("value", ["0", "-1", "0.01", "nan", "inf", "-inf", "1e9", "long"])
def test_a_horizon_outside_one_step_to_an_hour_is_refused(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    err = argparse_refusal(["bench", "model", f"--horizon={value}"], capsys)
    assert "argument --horizon:" in err and value in err


# --- manoeuvre values: finite numbers, within the vehicle file's limits ---

MANOEUVRE_OPTIONS = [["model", "turn", "--rpm"], ["model", "turn", "--rudder"], ["model", "step", "--rpm"]]
MANOEUVRE_OPTIONS += [["model", "step", "--from-rpm"]]


@pytest.mark.parametrize("command", MANOEUVRE_OPTIONS, ids=" ".join)
@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e999", "fast", ""])
def test_a_manoeuvre_value_that_is_not_a_finite_number_is_refused(
    command: list[str], value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    *prefix, option = command
    err = argparse_refusal([*prefix, f"{option}={value}"], capsys)
    assert f"argument {option}: expected a" in err and repr(value) in err


@pytest.mark.parametrize("rpm", ["0", "-100", "-0.001"])
def test_a_speed_step_needs_a_positive_rpm(rpm: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert "a speed step needs rpm > 0" in argparse_refusal(["model", "step", f"--rpm={rpm}"], capsys)


@pytest.mark.parametrize("rpm", ["0", "-1500"])
def test_a_steady_turn_needs_a_positive_rpm(rpm: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert "a steady turn needs thrust: rpm > 0" in argparse_refusal(["model", "turn", f"--rpm={rpm}"], capsys)


def test_a_negative_rate_before_the_step_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert "argument --from-rpm" in argparse_refusal(["model", "step", "--from-rpm=-1"], capsys)


def test_a_step_from_rest_is_fine(capsys: pytest.CaptureFixture[str]) -> None:
    data = run_json(["model", "step", "--rpm", "1000", "--from-rpm", "0"], capsys)
    assert data["from_rpm"] == 0.0 and data["initial_speed_mps"] == 0.0


@pytest.mark.parametrize(
    "argv",
    [
        ["model", "turn", "--rpm", "2401"],
        ["model", "step", "--rpm", "3000"],
        ["model", "step", "--rpm", "1500", "--from-rpm", "2500"],
    ],
    ids=" ".join,
)
def test_an_rpm_beyond_the_propeller_is_refused_naming_the_limit_and_the_file(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"{argv[-2]} {argv[-1]} is beyond the propeller's limits: expected 0 to 2400 rpm" in err
    assert "rpm_max" in err and "remus100.toml" in err


@pytest.mark.parametrize("rudder", ["13.7", "-20", "90"])
def test_a_rudder_beyond_its_limit_is_refused_naming_the_limit_and_the_file(
    rudder: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["model", "turn", "--rudder", rudder]) == 2
    err = capsys.readouterr().err
    assert f"--rudder {rudder} is beyond the rudder's limit: expected -13.6 to 13.6 deg" in err
    assert "max_deg" in err and "remus100.toml" in err


@pytest.mark.parametrize("rudder", ["13.6", "-13.6"])
def test_full_rudder_is_within_the_limit(rudder: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert run_json(["model", "turn", "--rudder", rudder], capsys)["rudder_deg"] == pytest.approx(float(rudder))


@pytest.mark.parametrize(("rpm", "rudder"), [("700", "13.6"), ("800", "9"), ("900", "4.5")])
def test_a_slow_turn_prints_its_figures(rpm: str, rudder: str, capsys: pytest.CaptureFixture[str]) -> None:
    data = run_json(["model", "turn", "--rpm", rpm, "--rudder", rudder], capsys)
    assert data["rpm"] == float(rpm) and data["u_mps"] > 0.0
    assert data["diameter_m"] is not None and math.isfinite(data["diameter_m"])


@pytest.mark.parametrize(("to_rpm", "from_rpm"), [("1000", "0"), ("2000", "1000")])
def test_a_speed_step_from_any_rate_prints_its_figures(
    to_rpm: str, from_rpm: str, capsys: pytest.CaptureFixture[str]
) -> None:
    data = run_json(["model", "step", "--rpm", to_rpm, "--from-rpm", from_rpm], capsys)
    assert data["steady_speed_mps"] > data["initial_speed_mps"] and data["rise_time_90_s"] > 0.0


def test_a_speed_step_defaults_to_1500_rpm(capsys: pytest.CaptureFixture[str]) -> None:
    assert run_json(["model", "step"], capsys)["to_rpm"] == 1500.0


# --- files named on the command line ---


def test_a_json_file_in_a_missing_directory_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = argparse_refusal(["bench", "model", "--json", str(tmp_path / "no" / "bench.json")], capsys)
    assert "argument --json:" in err and "is not a directory" in err


def test_a_json_file_that_is_a_directory_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert "is a directory" in argparse_refusal(["bench", "ekf", "--json", str(tmp_path)], capsys)


@pytest.mark.parametrize(
    ("name", "wording"),
    [("", "got an empty name"), ("x" * 300, "File name too long"), ("a\0b", "NUL character")],
    ids=["empty", "too-long", "nul"],
)
def test_a_json_file_name_that_cannot_be_looked_at_is_refused_in_one_line(
    name: str, wording: str, capsys: pytest.CaptureFixture[str]
) -> None:
    err = argparse_refusal(["bench", "model", "--json", name], capsys)
    last = err.splitlines()[-1]
    assert last.startswith("rasauv bench model: error: argument --json:") and wording in last


def test_verify_against_a_spec_that_does_not_exist_names_the_file(
    built_table: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["tables", "verify", str(built_table), "--spec", str(tmp_path / "typo.toml")]) == 2
    assert "typo.toml: table spec not found" in capsys.readouterr().err


def test_info_on_a_damaged_table_says_so(built_table: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    damaged = table_copy(built_table, tmp_path)
    with open(damaged / "control_cost.npy", "r+b") as fh:
        fh.seek(-1, 2)
        fh.write(b"\x7f")
    assert main(["tables", "info", str(damaged)]) == 2
    captured = capsys.readouterr()
    assert "control_cost.npy: contents differ" in captured.err and captured.out == ""


def test_info_on_an_intact_table_prints_it(built_table: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run_json(["tables", "info", str(built_table)], capsys)["name"] == "remus100-small"


@pytest.mark.parametrize("kind", ["not-utf8", "directory"])
def test_a_bad_vehicle_file_is_a_one_line_error(kind: str, tmp_path: Path) -> None:
    vehicle = tmp_path / "vehicle.toml"
    if kind == "directory":
        vehicle.mkdir()
    else:
        vehicle.write_bytes(b'name = "caf\xe9"\n')  # Latin-1, not UTF-8
    why = "is a directory" if kind == "directory" else "not a text file in UTF-8"
    assert_refused(run_rasauv("model", "turn", "--vehicle", str(vehicle)), f"{vehicle}: {why}")


MALFORMED_MANIFESTS = pytest.mark.parametrize(
    ("key", "value"),
    [("arrays", lambda arrays: list(arrays.values())), ("format_version", "2")],
    ids=["arrays-a-list", "format-version-a-string"],
)


@MALFORMED_MANIFESTS
def test_info_on_a_malformed_manifest_is_a_one_line_error(
    built_table: Path, tmp_path: Path, key: str, value: object
) -> None:
    table = table_copy(built_table, tmp_path)
    edit_manifest(table, key, value)
    assert_refused(run_rasauv("tables", "info", str(table)), "manifest.json", key)


@MALFORMED_MANIFESTS
def test_verify_on_a_malformed_manifest_is_an_error(
    built_table: Path, tmp_path: Path, key: str, value: object, capsys: pytest.CaptureFixture[str]
) -> None:
    table = table_copy(built_table, tmp_path)
    edit_manifest(table, key, value)
    assert main(["tables", "verify", str(table)]) == 2
    err = capsys.readouterr().err
    assert "manifest.json" in err and key in err


def test_building_over_an_existing_file_is_a_one_line_error(tmp_path: Path) -> None:
    existing = tmp_path / "a-file"
    existing.write_text("not a table\n", encoding="utf-8")
    done = run_rasauv("tables", "build", str(SMALL_SPEC_FILE), "--out", str(existing), "--quiet")
    assert_refused(done, str(existing), "not a directory")


# --- the console script end to end ---


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["bench", "model", "--horizon", "nan"], ["--horizon", "'nan'"]),
        (["model", "turn", "--rpm", "3000"], ["--rpm 3000", "2400", "remus100.toml"]),
    ],
    ids=["argparse", "vehicle-limit"],
)
def test_the_console_script_refuses_without_a_traceback(argv: list[str], named: list[str]) -> None:
    assert_refused(run_rasauv(*argv), *named)


def test_the_console_script_prints_the_package_version() -> None:
    done = run_rasauv("--version")
    assert done.returncode == 0 and done.stdout == f"rasauv {metadata.version('rasauv')}\n"


def test_the_console_script_reports_a_bug_in_one_line_with_exit_1() -> None:
    # a command that raises what no user input can: a bug, as the real process reports it
    script = (
        "import sys, autonomy.cli as cli\n"
        "def boom(*args): raise ZeroDivisionError('float division by zero')\n"
        "cli.steady_turn = boom\n"
        "sys.exit(cli.main(['model', 'turn']))\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=False, timeout=120)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert done.stderr == (
        "rasauv: internal error: ZeroDivisionError: float division by zero (rerun with --debug for the traceback)\n"
    )


# --- the single handler, in-process ---


def _raise(exc: BaseException) -> Any:
    def command(*args: object) -> None:
        raise exc

    return command


def test_an_internal_error_is_one_line_and_exit_1(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(autonomy.cli, "steady_turn", _raise(RuntimeError("no root\n  after 40 iterations")))
    assert main(["model", "turn"]) == 1
    err = capsys.readouterr().err
    assert err == (
        "rasauv: internal error: RuntimeError: no root after 40 iterations (rerun with --debug for the traceback)\n"
    )


def test_debug_reraises_an_internal_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(autonomy.cli, "steady_turn", _raise(ZeroDivisionError("boom")))
    with pytest.raises(ZeroDivisionError, match="boom"):
        main(["--debug", "model", "turn"])


def test_debug_leaves_a_user_error_a_message(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--debug", "model", "turn", "--vehicle", "/nonexistent/v.toml"]) == 2
    assert "rasauv: error: /nonexistent/v.toml: vehicle parameter file not found" in capsys.readouterr().err


def test_an_interrupt_is_one_line_and_exit_130(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(autonomy.cli, "speed_step", _raise(KeyboardInterrupt()))
    assert main(["model", "step"]) == 130
    assert capsys.readouterr().err == "rasauv: interrupted\n"


def test_version_is_the_package_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out == f"rasauv {metadata.version('rasauv')}\n"


# --- help and benchmark output ---

ALL_COMMANDS = [
    [],
    ["model"],
    ["model", "turn"],
    ["model", "step"],
    ["bench"],
    ["bench", "model"],
    ["bench", "tables"],
    ["bench", "control"],
    ["bench", "ekf"],
    ["tables"],
    ["tables", "build"],
    ["tables", "info"],
    ["tables", "verify"],
    ["channel"],
    ["fleet"],
    ["fleet", "up"],
    ["fleet", "down"],
    ["fleet", "status"],
]


def help_text(command: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main([*command, "--help"])
    assert exc.value.code == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("command", ALL_COMMANDS, ids=lambda c: " ".join(c) or "rasauv")
def test_help_has_no_restructuredtext_markup(command: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    text = help_text(command, capsys)
    assert "``" not in text and ":func:" not in text and ":class:" not in text


@pytest.mark.parametrize("bench", ["model", "tables", "control", "ekf"])
def test_every_benchmark_takes_quick(bench: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert "--quick" in help_text(["bench", bench], capsys)


def test_bench_model_quick_is_a_small_batch_not_judged(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_file = tmp_path / "bench.json"
    assert main(["bench", "model", "--quick", "--json", str(out_file)]) == 0
    data = json.loads(out_file.read_text(encoding="utf-8"))
    assert (data["trajectories"], data["repeats"]) == (QUICK.trajectories, QUICK.repeats)
    assert "meets_target" not in data and "met" not in capsys.readouterr().out.split()


def test_bench_model_at_the_default_batch_is_judged(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_file = tmp_path / "bench.json"
    assert main(["bench", "model", "--repeats", "1", "--json", str(out_file)]) == 0
    assert isinstance(json.loads(out_file.read_text(encoding="utf-8"))["meets_target"], bool)
    row = next(line for line in capsys.readouterr().out.splitlines() if "batch_s_median" in line)
    assert "< 1" in row and row.split()[-1] in ("yes", "no")


def test_bench_model_with_another_batch_is_not_judged(tmp_path: Path) -> None:
    out_file = tmp_path / "bench.json"
    argv = ["--trajectories", "200", "--horizon", "1", "--repeats", "1", "--json", str(out_file)]
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["bench", "model", *argv]) == 0
    assert {"meets_target", "target_batch_s"}.isdisjoint(json.loads(out_file.read_text(encoding="utf-8")))


def ekf_figures(quick: bool) -> dict[str, Any]:
    """The shape of run_ekf_bench's answer (the Monte Carlo itself takes minutes)."""
    data: dict[str, Any] = {
        "trials": 4 if quick else 50,
        "leg_s": 120.0 if quick else 600.0,
        "quick": quick,
        "nees_in_bounds_fraction": 0.98,
        "nees_states": "x, y, psi (the pose the controller uses)",
        "nees_bounds": [2.36, 3.72],
        "current_error_mps_after_120s": 0.004,
        "dr_error_percent_of_distance": 1.25,
        "gps_fix_error_m": 0.74,
        "rejected_outliers": {"outliers": 632, "outliers_rejected": 632, "good_rejected": 0},
        "targets": {key: bound for key, (_, bound) in autonomy.bench.ekf.TARGETS.items()},
    }
    if not quick:
        data["meets_target"] = {key: key != "dr_error_percent_of_distance" for key in autonomy.bench.ekf.TARGETS}
    return data


def test_bench_ekf_prints_figures_against_their_targets_in_columns(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(autonomy.bench.ekf, "run_ekf_bench", lambda **_: ekf_figures(quick=False))
    assert main(["bench", "ekf"]) == 0
    out = capsys.readouterr().out
    assert "{" not in out and "[" not in out
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines()[1:]}
    assert rows["nees_in_bounds_fraction"] == ["0.98", ">=", "0.9", "yes"]
    assert rows["dr_error_percent_of_distance"] == ["1.25", "<=", "1", "no"]
    assert rows["rejected_outliers.outliers_rejected"] == ["632"]


def test_bench_ekf_quick_is_not_judged(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(autonomy.bench.ekf, "run_ekf_bench", lambda **_: ekf_figures(quick=True))
    assert main(["bench", "ekf", "--quick"]) == 0
    out = capsys.readouterr().out
    assert "met" not in out.split() and "not judged against the targets" in out


def test_bench_tables_prints_figures_against_their_targets_in_columns(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    figures: dict[str, Any] = {
        "spec": "remus100",
        "quick": False,
        "build_s": 39.0,
        "size_mb": 10.5,
        "interp_kuhn_3d_qps": 3.9e6,
    }
    figures |= {"obstacle_field_300m_ms": 150.0, "candidate_eval_ms_p50": 0.5}
    figures["targets"] = {key: bound for key, (_, bound) in autonomy.bench.tables.TARGETS.items()}
    figures["meets_target"] = {"build_s": True, "size_mb": True, "interp_kuhn_3d_qps": True}
    figures["meets_target"]["obstacle_field_300m_ms"] = False
    monkeypatch.setattr(autonomy.bench.tables, "run_tables_bench", lambda **_: figures)
    assert main(["bench", "tables"]) == 0
    rows = {line.split()[0]: line.split()[1:] for line in capsys.readouterr().out.splitlines()[1:]}
    assert rows["interp_kuhn_3d_qps"] == ["3,900,000", ">=", "2,000,000", "yes"]
    assert rows["obstacle_field_300m_ms"] == ["150", "<", "100", "no"]
    assert rows["candidate_eval_ms_p50"] == ["0.5"]
