"""``rasauv fleet report``: score a fleet run on the real clock as ``rasauv sim`` scores a lockstep one.

From what the run left in its directory, never from a running process:

- each emulator's truth log (``truth_log`` of its config,
  :mod:`vehicle_model.truth_log`): where the vehicle really was, 10 Hz, and
  every contact its board reported;
- each daemon's flight logs (``[log] directory`` of its config, every file
  of a restarted daemon in time order): its modes, estimates, decisions and
  failsafes, on the mission clock.

The truth logs are on UTC; the fleet's epoch (``fleet.json``) puts them on
the mission clock the flight logs use.  Separation is measured on a common
10 Hz grid over the span every truth log covers, each track interpolated
onto it; clearance, the goal and the EKF's error on each truth log's own
samples.  The scoring itself is :mod:`autonomy.metrics`, the simulator's.

The summary has ``rasauv sim``'s fields where a fleet has them (the
simulator's formation and slot errors need each tick's slot, which the
flight log does not keep), plus ``aborts``, ``contacts`` and each vehicle's
controller timing and log figures (:mod:`autonomy.flightlog.summary`) and
its tick's time per stage with the overruns each caused (the daemon's last
``/timing``, :mod:`autonomy.vehicle.timing`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from autonomy.fleet.plan import Role
from autonomy.fleet.state import FleetState, load_fleet_state
from autonomy.flightlog.summary import summarise_file
from autonomy.flightlog.topics import ESTIMATE, LOG, MODE, TIMING
from autonomy.metrics import (
    closest_pair,
    contact_count,
    contact_entry,
    expect_failures,
    is_finite_number,
    nearest_rock,
    reached_on_path,
    rms_or_none,
    truth_figures,
)
from autonomy.scenario import load_scenario
from autonomy.vehicle.timing import stage_cell
from bridge.errors import ConfigError, RasauvError
from bridge.flightlog.reader import read_log
from bridge.records import contact_subject
from vehicle_model.truth_log import TruthTrack, read_truth_log
from vehicle_model.world import World

__all__ = ["GRID_S", "VehicleRun", "fleet_report", "format_report"]

GRID_S = 0.1
"""The common time base separation is measured on (s): the simulator's control tick."""
_PATH_MODES = ("A", "B", "C")


@dataclass
class VehicleRun:
    """One vehicle's run as its files tell it, on the mission clock."""

    vehicle_id: int
    truth: TruthTrack | None = None
    t_s: NDArray[np.float64] = field(default_factory=lambda: np.empty(0))
    """Truth sample times, mission clock (s)."""
    modes: list[tuple[float, str, str]] = field(default_factory=list)
    """(mission time s, mode, pattern) at each change of mode."""
    estimates: list[tuple[float, float, float]] = field(default_factory=list)
    failsafes: list[dict[str, Any]] = field(default_factory=list)
    logs: list[Path] = field(default_factory=list)
    timing: list[dict[str, Any]] = field(default_factory=list)
    """The last /timing of each flight log (a restarted daemon's runs each have their own)."""
    problems: list[str] = field(default_factory=list)

    def mode_at(self, t_s: NDArray[np.float64]) -> NDArray[np.str_]:
        """The mode in force at each time ("" before the first)."""
        times = np.array([t for t, _, _ in self.modes], dtype=np.float64)
        names = np.array(["", *(m for _, m, _ in self.modes)], dtype=np.str_)
        out: NDArray[np.str_] = names[np.searchsorted(times, t_s, side="right")]
        return out

    @property
    def final_mode(self) -> str | None:
        return self.modes[-1][1] if self.modes else None  # (t, mode, pattern)


def _read_vehicle(state: FleetState, vehicle_id: int, epoch_s: float) -> VehicleRun:
    from autonomy.daemon.config import load_daemon_config
    from autonomy.emulate import load_emulate_config

    run = VehicleRun(vehicle_id)
    for rec in state.processes:
        if rec.vehicle_id != vehicle_id or rec.config is None:
            continue
        try:
            if rec.role is Role.EMULATOR:
                config, base = load_emulate_config(rec.config)
                if config.truth_log is None:
                    run.problems.append(f"{rec.config}: no truth_log: the emulator kept no truth")
                    continue
                run.truth = read_truth_log(base / config.truth_log)
                run.t_s = run.truth.utc_s - epoch_s
            elif rec.role is Role.DAEMON:
                run.logs = sorted(load_daemon_config(rec.config).log_dir.glob("*.mcap"))
        except (OSError, RasauvError) as exc:
            run.problems.append(f"{rec.name}: {exc}")
    for path in run.logs:
        try:
            _read_flight_log(run, path)
        except (OSError, RasauvError) as exc:
            run.problems.append(f"{path}: {exc}")
    run.modes.sort()
    run.estimates.sort()
    return run


def _read_flight_log(run: VehicleRun, path: Path) -> None:
    timing = None
    for m in read_log(path, (MODE, ESTIMATE, LOG, TIMING)):
        p = m.payload
        if m.topic == TIMING and isinstance(p.get("stages"), dict):
            stages = {str(k): v for k, v in p["stages"].items() if isinstance(v, dict)}  # a log is input too
            overruns = p.get("overruns")
            timing = {"t_s": m.t_s, "stages": stages, "overruns": overruns if isinstance(overruns, int) else 0}
        elif m.topic == MODE and isinstance(p.get("mode"), str):
            if not run.modes or run.modes[-1][1] != p["mode"]:
                run.modes.append((m.t_s, p["mode"], str(p.get("pattern", ""))))
        elif m.topic == ESTIMATE and is_finite_number(p.get("x_m")) and is_finite_number(p.get("y_m")):
            run.estimates.append((m.t_s, float(p["x_m"]), float(p["y_m"])))
        elif m.topic == LOG and str(p.get("message", "")).startswith("failsafe "):
            run.failsafes.append({"t_s": m.t_s, "vehicle": run.vehicle_id, "detail": p["message"]})
    if timing is not None:
        run.timing.append(timing)


def _grid(with_truth: list[VehicleRun], fleet_size: int) -> NDArray[np.float64]:
    """GRID_S steps over the span every truth log covers (empty if a vehicle of the fleet has none)."""
    if not with_truth or len(with_truth) < fleet_size:
        return np.empty(0)
    t0, t1 = max(r.t_s[0] for r in with_truth), min(r.t_s[-1] for r in with_truth)
    return np.arange(t0, t1 + 1e-9, GRID_S) if t1 >= t0 else np.empty(0)


def _on(
    t_s: NDArray[np.float64], truth: TruthTrack, grid: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A truth track interpolated onto ``grid``: (T, 2) north-east m, (T,) depth m."""
    ne = np.column_stack([np.interp(grid, t_s, truth.north_m), np.interp(grid, t_s, truth.east_m)])
    return ne, np.interp(grid, t_s, truth.depth_m)


def _ekf_rms_m(runs: Iterable[VehicleRun]) -> float | None:
    errors: list[NDArray[np.float64]] = []
    for r in runs:
        if r.truth is None or r.t_s.size < 2 or not r.estimates:
            continue
        e = np.array(r.estimates)
        inside = (e[:, 0] >= r.t_s[0]) & (e[:, 0] <= r.t_s[-1])
        e = e[inside]
        n = np.interp(e[:, 0], r.t_s, r.truth.north_m)
        east = np.interp(e[:, 0], r.t_s, r.truth.east_m)
        errors.append(np.hypot(e[:, 1] - n, e[:, 2] - east))
    return rms_or_none(np.concatenate(errors) if errors else np.empty(0))


def fleet_report(directory: Path) -> dict[str, Any]:
    """The summary of the fleet run in ``directory`` (see the module docstring)."""
    state = load_fleet_state(directory)
    scenario_path = Path(state.scenario)
    scenario = load_scenario(scenario_path if scenario_path.is_absolute() else directory / scenario_path)
    epoch_s = state.epoch_utc.timestamp()
    ids = sorted({p.vehicle_id for p in state.processes if p.vehicle_id is not None})
    if not ids:
        raise ConfigError(f"{directory}: the fleet has no vehicles to report on")
    runs = {vid: _read_vehicle(state, vid, epoch_s) for vid in ids}
    truths = {vid: r.truth for vid, r in runs.items() if r.truth is not None and r.t_s.size}
    world = scenario.world()
    tracks = {vid: (runs[vid].t_s, truth.ne_m) for vid, truth in truths.items()}
    clearance, rock_at = nearest_rock(world, tracks)
    grid = _grid([runs[vid] for vid in truths], len(runs))
    separation, pair_at = math.inf, None
    if grid.size and len(truths) > 1:
        on = [_on(runs[vid].t_s, truth, grid) for vid, truth in truths.items()]
        separation, pair_at = closest_pair(
            grid, list(truths), np.stack([ne for ne, _ in on]), np.stack([d for _, d in on])
        )
    contacts_by = {vid: [c for _, c in truth.contacts] for vid, truth in truths.items()}
    contacts = sorted(
        (
            {
                **contact_entry(utc - epoch_s, vid, c),
                "deepest_m": _deepest_m(world, tracks[vid], utc - epoch_s) if c.other_vehicle_id is None else None,
            }
            for vid, truth in truths.items()
            for utc, c in truth.contacts
        ),
        key=lambda c: (c["t_s"], c["vehicle"]),
    )
    collisions = contact_count(contacts_by)
    goal = scenario.path.waypoints[-1]
    reached = all(_reached(runs[vid], goal) for vid in ids)
    trace = _mode_trace(runs[ids[0]])
    aborts = sum(any(m == "ABORT" for _, m, _ in r.modes) for r in runs.values())
    vehicles = {str(vid): _vehicle_figures(r) for vid, r in runs.items()}
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "fleet": state.fleet,
        "directory": str(directory),
        "epoch_utc": state.epoch_utc.isoformat(),
        "sim_time_s": float(grid[-1]) if grid.size else None,
        **truth_figures(reached, collisions, contacts, (clearance, rock_at), (separation, pair_at)),
        "ekf_position_rms_m": _ekf_rms_m(runs.values()),
        "mode_trace": trace,
        "failsafe_actions": sorted((f for r in runs.values() for f in r.failsafes), key=lambda f: f["t_s"]),
        "final_modes": {str(vid): r.final_mode for vid, r in runs.items()},
        "aborts": aborts,
        "vehicles": vehicles,
        "problems": [p for r in runs.values() for p in r.problems],
    }
    failures = expect_failures(
        scenario.expect, reached, [m["mode"] for m in trace], summary["min_clearance_m"], collisions
    )
    if aborts:
        failures.append(f"aborts: {aborts}")
    if summary["problems"]:
        failures.append(f"the run's files are incomplete: {len(summary['problems'])} problem(s)")
    summary["expect_ok"] = not failures
    summary["expect_failures"] = failures
    return summary


def _deepest_m(world: World, track: tuple[NDArray[np.float64], NDArray[np.float64]], from_t_s: float) -> float:
    """How far into an obstacle (m, >= 0) the track went in the contact that began at ``from_t_s``: a contact
    is reported as it begins, when it is a graze; what matters is how deep it then went."""
    t, pts = track
    clearance = world.clearance_m(pts[t >= from_t_s - GRID_S])
    inside = np.flatnonzero(clearance <= 0.0)
    if not inside.size:
        return 0.0
    clear_again = np.flatnonzero(clearance[inside[0] :] > 0.0)
    spell = clearance[inside[0] :] if not clear_again.size else clearance[inside[0] : inside[0] + clear_again[0]]
    return float(-spell.min())


def _reached(run: VehicleRun, goal: tuple[float, float] | list[float]) -> bool:
    """In RECOVERY at the end, and its true track while on the path came within the goal radius."""
    if run.truth is None or run.final_mode != "RECOVERY":
        return False
    on_path = np.isin(run.mode_at(run.t_s), _PATH_MODES)
    return reached_on_path(run.truth.ne_m[on_path], goal)


def _mode_trace(run: VehicleRun) -> list[dict[str, Any]]:
    """The formation's modes as the coordinator (the lowest id) went through them."""
    return [{"t": t, "mode": m, "pattern": pattern.lower()} for t, m, pattern in run.modes]


def _vehicle_figures(run: VehicleRun) -> dict[str, Any]:
    """Per vehicle: its logs' controller timing and counts (``rasauv log summary``'s), and its contacts."""
    out: dict[str, Any] = {"logs": [str(p) for p in run.logs], "final_mode": run.final_mode}
    summaries = []
    for path in run.logs:
        try:
            summaries.append(summarise_file(path))
        except (OSError, RasauvError):
            continue  # said in problems already
    if summaries:
        last = summaries[-1]
        out["controller"] = {
            "steps": sum(s.controller.steps for s in summaries),
            "step_ms_p99": max((s.controller.step_ms_p99 or 0.0) for s in summaries),
            "step_ms_max": max((s.controller.step_ms_max or 0.0) for s in summaries),
            "infeasible_steps": sum(s.controller.infeasible_steps for s in summaries),
        }
        out["events"] = {k: sum(s.events.get(k, 0) for s in summaries) for k in last.events}
        out["truncated_logs"] = sum(s.truncated for s in summaries)
    if run.timing:
        out["stages"] = run.timing[-1]["stages"]  # the last run's (a restart starts the figures afresh)
        out["overruns"] = sum(t["overruns"] or 0 for t in run.timing)
    if run.truth is not None:
        out["contacts"] = len(run.truth.contacts)
    return out


def format_report(summary: Mapping[str, Any]) -> list[str]:
    """The lines ``fleet report`` prints."""

    def m(x: float | None) -> str:
        return "-" if x is None else f"{x:.2f} m"

    lines = [
        f"fleet {summary['fleet']} ({summary['scenario']}) in {summary['directory']}",
        f"  modes              {' '.join(t['mode'] for t in summary['mode_trace'])}",
        f"  final modes        {', '.join(f'{k} {v}' for k, v in summary['final_modes'].items())}",
        f"  reached goal       {'yes' if summary['reached_goal'] else 'no'}",
        f"  contacts           {summary['collisions']}",
        f"  min clearance      {m(summary['min_clearance_m'])}",
        f"  min separation     {m(summary['min_separation_m'])}",
        f"  EKF position RMS   {m(summary['ekf_position_rms_m'])}",
        f"  aborts             {summary['aborts']}",
    ]
    for vid, v in summary["vehicles"].items():
        c = v.get("controller")
        if c:
            lines.append(
                f"  vehicle {vid}: {c['steps']} control steps, p99 {c['step_ms_p99']:.1f} ms, "
                f"max {c['step_ms_max']:.1f} ms, {c['infeasible_steps']} infeasible"
            )
        stages = v.get("stages")
        if stages:
            cells = [stage_cell(k, s) for k, s in stages.items()]
            lines.append(f"  vehicle {vid} stages p99/max ms ({v['overruns']} overruns): {', '.join(cells)}")
    lines += [f"  CONTACT: vehicle {c['vehicle']} at {c['t_s']:.1f} s with {_what(c)}" for c in summary["contacts"]]
    lines += [
        f"  failsafe: vehicle {f['vehicle']} at {f['t_s']:.1f} s: {f['detail']}" for f in summary["failsafe_actions"]
    ]
    lines += [f"  problem: {p}" for p in summary["problems"]]
    lines += [f"  expect: {f}" for f in summary["expect_failures"]]
    lines.append(f"  expect_ok          {'yes' if summary['expect_ok'] else 'no'}")
    return lines


def _what(c: Mapping[str, Any]) -> str:
    what = contact_subject(c["with_vehicle"])
    deepest = c.get("deepest_m")
    depth = f", {deepest:.2f} m in at the deepest" if isinstance(deepest, int | float) else ""
    return f"{what}, {c['penetration_m']:.2f} m in as it began{depth}"
