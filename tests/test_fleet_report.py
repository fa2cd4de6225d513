"""`rasauv fleet report` scores a real-clock run from the files it left, with the simulator's own scoring."""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime
from pathlib import Path

import pytest

from autonomy.cli import main
from autonomy.daemon.config import load_daemon_config
from autonomy.estimation.ekf import Health
from autonomy.fleet.plan import FleetPlan, plan_fleet, write_fleet
from autonomy.fleet.report import fleet_report
from autonomy.fleet.state import FleetState, ProcessRecord, save_fleet_state
from autonomy.flightlog.topics import LogLevel, VehicleLog
from autonomy.records import Estimate
from bridge.records import ContactFrame, DepthState, MissionMode
from vehicle_model.truth_log import TruthLog

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "config" / "scenarios" / "paper-fig6.toml"
EPOCH = datetime(2027, 1, 15, 8, 0, 0, tzinfo=UTC)
SPEED_MPS = 1.5


def _planned(tmp_path: Path) -> FleetPlan:
    """The paper's fleet planned and written, as `fleet up` leaves it, but nothing started."""
    plan = plan_fleet(PAPER, tmp_path / "fleet", ROOT / "tables" / "remus100", start_in_s=20.0, now_utc=EPOCH)
    write_fleet(plan)
    records = [
        ProcessRecord(
            name=spec.name,
            role=spec.role,
            vehicle_id=spec.vehicle_id,
            pid=2**22 + i,
            argv=list(spec.argv),
            env={},
            cwd=str(plan.directory),
            log=str(spec.log),
            config=None if spec.config is None else str(spec.config),
            started_utc=EPOCH,
        )
        for i, spec in enumerate(plan.processes())
    ]
    state = FleetState(
        fleet=plan.fleet, directory=str(plan.directory), scenario=str(plan.scenario_file),
        scenario_source=str(PAPER), epoch_utc=plan.epoch_utc, created_utc=EPOCH, phase="down",
        channel_endpoint=plan.channel_endpoint, ground_stations={}, processes=records,
    )  # fmt: skip
    save_fleet_state(state, plan.directory)
    return plan


def _fly(
    plan: FleetPlan,
    seconds: float,
    east_m: dict[int, float],
    estimate_off_m: float = 1.0,
    contact_at_s: dict[int, float] | None = None,
) -> None:
    """Every vehicle straight north at SPEED_MPS from the epoch, ``east_m`` across: its truth log and its
    flight log (its estimate ``estimate_off_m`` north of the truth), in LOITER then A from 10 s."""
    epoch = plan.epoch_utc.timestamp()
    for vid in plan.vehicle_ids:
        truth = TruthLog(plan.vehicle_dir(vid) / "truth.mcap", vid)
        log_dir = load_daemon_config(plan.daemon_config(vid)).log_dir
        log_dir.mkdir(parents=True, exist_ok=True)
        with VehicleLog.open(log_dir / f"vehicle-{vid}-a.mcap", vehicle_id=vid) as log:
            log.log_mode(0.0, MissionMode.LOITER, "TRIANGLE")
            for i in range(round(seconds * 10) + 1):
                t = i / 10
                north = SPEED_MPS * t
                truth.state(epoch + t, t + 3.0, (north, east_m[vid], 0.0), 10.0, DepthState.SUBMERGED)
                log.log_estimate(Estimate(t, north + estimate_off_m, east_m[vid], 0.0, SPEED_MPS, 0.0, 0.0), Health.OK)
                if i == 100:
                    log.log_mode(t, MissionMode.A, "TRIANGLE")
            if vid == 1:
                stage = {"ticks": 600, "mean_ms": 1.2, "p99_ms": 3.4, "max_ms": 9.9, "overruns": 2}
                log.log_timing(seconds, {"controller": stage}, 2)
            if vid == 2:
                log.log_event(20.0, LogLevel.WARNING, "failsafe acoustic_silent: no frame for 60 s -> hold")
                log.writer.write(
                    "/timing", seconds, {"t_s": seconds, "stages": {"controller": "fast"}, "overruns": "x"}
                )
        at = (contact_at_s or {3: 25.0}).get(vid)
        if at is not None:
            truth.contact(epoch + at, ContactFrame(at + 3.0, None, 0.2))
        truth.close()


def test_the_report_scores_separation_clearance_and_the_estimate_against_the_truth(tmp_path: Path) -> None:
    plan = _planned(tmp_path)
    _fly(plan, 60.0, {1: 0.0, 2: -6.0, 3: 6.0})
    summary = fleet_report(plan.directory)
    assert summary["problems"] == []
    assert summary["min_separation_m"] == pytest.approx(6.0)
    assert summary["ekf_position_rms_m"] == pytest.approx(1.0, abs=1e-6)
    assert summary["sim_time_s"] == pytest.approx(60.0)
    assert [m["mode"] for m in summary["mode_trace"]] == ["LOITER", "A"]
    assert summary["final_modes"] == {"1": "A", "2": "A", "3": "A"}
    assert "center = [150.0, -8.0]\nradius_m = 18.0" in PAPER.read_text()  # O1: vehicle 2 ends 60 m short of it
    assert summary["min_clearance_m"] == pytest.approx(math.hypot(150.0 - 90.0, 2.0) - 18.0)
    assert summary["min_clearance_at"]["vehicle"] == 2 and summary["min_clearance_at"]["t_s"] == pytest.approx(60.0)


def test_a_contact_in_a_truth_log_is_counted_in_mission_time_and_fails_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan = _planned(tmp_path)
    _fly(plan, 60.0, {1: 0.0, 2: -6.0, 3: 6.0})
    assert main(["fleet", "report", "--dir", str(plan.directory)]) == 1
    out = capsys.readouterr().out
    assert "CONTACT: vehicle 3 at 25.0 s with an obstacle, 0.20 m in as it began" in out, out
    assert "failsafe: vehicle 2 at 20.0 s: failsafe acoustic_silent" in out
    assert main(["fleet", "report", "--dir", str(plan.directory), "--json"]) == 1
    summary = json.loads(capsys.readouterr().out)
    assert summary["collisions"] == 1 and "collisions: 1" in summary["expect_failures"]


def test_the_report_has_each_vehicles_stage_timing_from_its_log_and_shrugs_off_a_garbled_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan = _planned(tmp_path)
    _fly(plan, 30.0, {1: 0.0, 2: -6.0, 3: 6.0})
    main(["fleet", "report", "--dir", str(plan.directory)])
    assert "vehicle 1 stages p99/max ms (2 overruns): controller 3.4/9.9" in capsys.readouterr().out
    summary = fleet_report(plan.directory)
    assert summary["vehicles"]["1"]["stages"]["controller"]["p99_ms"] == 3.4
    assert summary["vehicles"]["2"]["stages"] == {} and summary["vehicles"]["2"]["overruns"] == 0


def test_a_run_with_no_truth_says_so_and_fails(tmp_path: Path) -> None:
    plan = _planned(tmp_path)
    summary = fleet_report(plan.directory)
    assert any("truth" in p for p in summary["problems"]), summary["problems"]
    assert summary["expect_ok"] is False and summary["min_separation_m"] is None


def test_the_closest_pair_is_named(tmp_path: Path) -> None:
    plan = _planned(tmp_path)
    _fly(plan, 30.0, {1: 0.0, 2: -2.5, 3: 6.0})
    summary = fleet_report(plan.directory)
    assert summary["min_separation_m"] == pytest.approx(2.5) and summary["min_separation_at"]["vehicles"] == [1, 2]


def test_a_contact_with_a_rock_says_how_deep_the_vehicle_then_went(tmp_path: Path) -> None:
    plan = _planned(tmp_path)
    # Vehicle 1 runs north along east 0 through O1 (centre (150, -8), 18 m): in from 133.9 m to 166.1 m,
    # 10 m in at the deepest; its board reported the contact as it began.
    _fly(plan, 120.0, {1: 0.0, 2: -60.0, 3: 60.0}, contact_at_s={1: 133.9 / SPEED_MPS})
    (contact,) = fleet_report(plan.directory)["contacts"]
    assert contact["vehicle"] == 1 and contact["deepest_m"] == pytest.approx(10.0, abs=0.05)
