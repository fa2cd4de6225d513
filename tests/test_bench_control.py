"""``rasauv bench control``: every figure exists, is JSON, and says what flew."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from autonomy.bench.control import CASES, _selected, run_control_bench
from autonomy.cli import main

FIGURES = {
    "step_ms_p50",
    "step_ms_p99",
    "step_ms_max",
    "cost_J",
    "cross_track_rms_m",
    "along_track_rms_m",
    "cross_track_est_rms_m",
    "min_clearance_m",
    "effort",
    "finish_s",
    "speed_clamps",
}


def test_the_cases_include_the_speed_cases() -> None:
    assert {"straight", "turns", "current", "obstacle", "speed_1", "speed_1.25", "speed_1.75", "speed_2"} <= set(CASES)
    change = CASES["speed_change"].schedule
    assert [v for _, v in change.steps] == [1.5, 1.1, 1.9] and [t for t, _ in change.steps] == [0.0, 200.0, 400.0]


def test_the_nmpcs_fly_the_cost_target_cases_unless_named() -> None:
    pairs = _selected(False, None, None)
    assert ("straight", "nmpc_long") in pairs and ("speed_1", "nmpc_long") not in pairs
    assert ("speed_1", "nmpc") in _selected(False, ["speed_1"], ["nmpc"])


@pytest.mark.slow
def test_quick_bench_writes_every_figure_as_json(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    argv = ["bench", "control", "--quick", "--json", str(out), "--case", "straight", "--case", "obstacle"]
    argv += ["--controller", "ras_mpc", "--controller", "los_pid"]
    assert main(argv) == 0
    text = out.read_text()
    assert "NaN" not in text and "Infinity" not in text  # figures that cannot be computed are null
    data = json.loads(text)
    assert data["estimator"] == "truth"
    for case in ("straight", "obstacle"):
        for cname in ("ras_mpc", "los_pid"):
            m = data["cases"][case][cname]
            assert m.keys() >= FIGURES, (case, cname)
            assert m["cross_track_rms_m"] is not None and m["along_track_rms_m"] is not None
    assert data["cases"]["obstacle"]["ras_mpc"]["min_clearance_m"] >= 4.0  # d_s


@pytest.mark.slow
def test_the_ekf_estimator_flies_on_the_estimate_and_reports_both_cross_tracks() -> None:
    data = run_control_bench(quick=True, cases=["straight"], controllers=["ras_mpc"], estimator="ekf")
    assert data["estimator"] == "ekf"
    m = data["cases"]["straight"]["ras_mpc"]
    assert m["cross_track_est_rms_m"] is not None and m["cross_track_rms_m"] is not None
    assert m["cross_track_est_rms_m"] != m["cross_track_rms_m"]  # the estimate is not the truth
    assert 0.0 < m["position_error_max_m"] < 5.0  # dead reckoning over three minutes
