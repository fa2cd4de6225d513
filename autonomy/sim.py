"""``rasauv sim``: a whole mission in lockstep, every vehicle's loop on one simulated clock.

Each vehicle is the same :class:`~autonomy.vehicle.VehicleLoop` the daemon
runs, wired to in-memory transports: MAVLink bytes to its emulated board,
acoustic frames through the channel model, an MCAP log of its own.  The
simulator alone sees the truth (the emulators' state), to score the run.

Order within one physics step (0.05 s): every board advances its emulator
and publishes; the channel moves the frames in the water; on a control tick
(0.1 s) every vehicle's loop runs.  The look-up tables are opened once and
shared (read-only memory maps), so memory does not grow with tables x
vehicles.
"""

from __future__ import annotations

import json
import math
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from autonomy.bench.stats import percentile_or_none, rms_or_none
from autonomy.flightlog.topics import VehicleLog
from autonomy.formation import Pattern
from autonomy.lookup.tables import LookupTables
from autonomy.records import CircleObstacle
from autonomy.scenario import CircleObstacleSection, Scenario
from autonomy.vehicle import VehicleLoop, VehicleSetup, VehicleTick
from bridge.acoustic.codec import FrameCodec
from bridge.acoustic.mac import TdmaSchedule
from bridge.acoustic.modem import AcousticModem
from bridge.mavlink.board import MavlinkBoardSide, MavlinkBoardWire
from bridge.records import DepthState, MissionMode
from bridge.transport import memory_pair
from vehicle_model import EmulatedVehicle, EmulatorConfig, RangeFinderConfig, VehicleParams
from vehicle_model.acoustic_channel import ChannelConfig, MemoryAcousticChannel, VehicleTruth
from vehicle_model.board import EmulatedBoard, actuator_limits

__all__ = ["SimResult", "run_scenario"]

PHYSICS_DT_S = 0.05
CONTROL_EVERY = 2  # physics steps per control tick: 10 Hz
GOAL_RADIUS_M = 50.0
"""'Near the last waypoint', for the track's nearest point on the path: the formation's extent, with room."""
CONTACT_M = 1.0
"""Two vehicles at the same depth closer than this (a REMUS 100 is 1.6 m long, 0.19 m across) collide."""


@dataclass
class _Vehicle:
    vid: int
    emulator: EmulatedVehicle
    board: EmulatedBoard
    loop: VehicleLoop
    log: VehicleLog
    log_path: Path
    ticks: list[VehicleTick] = field(default_factory=list)
    truth: list[tuple[float, float, float]] = field(default_factory=list)  # (t, north, east)
    submerged: list[bool] = field(default_factory=list)


@dataclass(frozen=True)
class SimResult:
    summary: dict[str, Any]
    out_dir: Path


def _setup(scenario: Scenario, vid: int, params: VehicleParams, tables: LookupTables) -> VehicleSetup:
    v = scenario.vehicle(vid)
    x, y, heading_deg = v.start
    return VehicleSetup(
        vehicle_id=vid,
        fleet_ids=tuple(sorted(s.id for s in scenario.vehicles)),
        params=params,
        tables=tables,
        origin_lat_deg=scenario.origin.lat_deg,
        origin_lon_deg=scenario.origin.lon_deg,
        waypoints_ne_m=tuple((float(w[0]), float(w[1])) for w in scenario.path.waypoints),
        speed_mps=scenario.path.speed_mps,
        pattern=Pattern(scenario.formation.pattern),
        spacing_m=scenario.formation.spacing_m,
        safety_distance_m=scenario.formation.safety_distance_m,
        start=(x, y, math.radians(heading_deg)),
        surfacings=tuple((s.at_s, s.vehicle) for s in scenario.surfacing),
        acoustic_bitrate_bps=scenario.comms.bitrate_bps,
        range_finder_m=scenario.range_finder.range_m,
    )


def _build(
    scenario: Scenario, params: VehicleParams, tables: LookupTables, out_dir: Path, seed: int
) -> tuple[list[_Vehicle], MemoryAcousticChannel, list[float]]:
    """The fleet, the channel between them, and the simulated clock they all read (one mutable cell)."""
    ids = sorted(s.id for s in scenario.vehicles)
    world = scenario.world()
    current = scenario.current_field()
    limits = actuator_limits(params.coefficients)
    emulators: dict[int, EmulatedVehicle] = {}
    rf = RangeFinderConfig(
        range_m=scenario.range_finder.range_m, sweep_max_rad=math.radians(scenario.range_finder.sweep_deg)
    )
    for vid in ids:
        start = scenario.vehicle(vid).initial_state()
        emulators[vid] = EmulatedVehicle(
            params,
            EmulatorConfig(scenario.origin.lat_deg, scenario.origin.lon_deg, range_finder=rf),
            world,
            current,
            start,
            np.random.SeedSequence([seed, vid]),
        )

    def truth_at(vid: int, t_s: float) -> VehicleTruth:
        e = emulators[vid]
        s = e.state
        return VehicleTruth((s.x_m, s.y_m, 0.0), surfaced=e.depth_state is not DepthState.SUBMERGED)

    comms = scenario.comms
    channel = MemoryAcousticChannel(
        ids,
        truth_at,
        ChannelConfig(comms.bitrate_bps, comms.max_range_m, comms.loss_probability),
        np.random.default_rng([seed, 9999]),
    )
    schedule = TdmaSchedule.for_fleet(ids, comms.bitrate_bps, comms.frame_bytes, comms.max_range_m)
    vehicles = []
    clock_t = [0.0]
    for vid in ids:
        a, b = memory_pair()
        wire = MavlinkBoardWire(a, vid, limits, lambda: clock_t[0])
        side = MavlinkBoardSide(b, vid, limits, lambda: clock_t[0])
        board = EmulatedBoard(emulators[vid], [side])
        modem = AcousticModem(vid, channel.transport(vid), schedule, FrameCodec(comms.frame_bytes))
        log_path = out_dir / f"vehicle-{vid}.mcap"
        log = VehicleLog.open(log_path, vehicle_id=vid, name=f"auv{vid}", fleet=scenario.name)
        loop = VehicleLoop(_setup(scenario, vid, params, tables), wire, modem, log)
        vehicles.append(_Vehicle(vid, emulators[vid], board, loop, log, log_path))
    return vehicles, channel, clock_t


def run_scenario(
    scenario: Scenario,
    params: VehicleParams,
    tables: LookupTables,
    out_dir: Path,
    seed: int | None = None,
    speedup: float | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> SimResult:
    """Fly ``scenario``; write summary.json, one MCAP per vehicle and tracks.png into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    seed = scenario.seed if seed is None else seed
    vehicles, channel, clock_t = _build(scenario, params, tables, out_dir, seed)
    wall0 = time.perf_counter()
    steps = math.floor(scenario.duration_s / PHYSICS_DT_S + 1e-9)
    t = 0.0
    for k in range(1, steps + 1):
        t = round(k * PHYSICS_DT_S, 9)
        clock_t[0] = t
        for v in vehicles:
            v.board.step(t)
        channel.advance(t)
        if k % CONTROL_EVERY == 0:
            for v in vehicles:
                v.ticks.append(v.loop.tick(t))
                s = v.emulator.state
                v.truth.append((t, s.x_m, s.y_m))
                v.submerged.append(v.emulator.depth_state is DepthState.SUBMERGED)
            if all(v.loop.mode is MissionMode.RECOVERY for v in vehicles):
                break
        if speedup is not None:
            ahead = t / speedup - (time.perf_counter() - wall0)
            if ahead > 0:
                time.sleep(ahead)
        if progress is not None and k % 200 == 0:
            progress(t, scenario.duration_s)
    wall = time.perf_counter() - wall0
    for v in vehicles:
        v.log.close()
        v.board.close()
    summary = _summary(scenario, vehicles, channel.counters, t, wall, seed)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    try:
        from autonomy.flightlog.plot import plot

        waypoints = [(float(w[0]), float(w[1])) for w in scenario.path.waypoints]
        truth = [
            CircleObstacle((o.center[0], o.center[1]), o.radius_m, scenario.formation.safety_distance_m)
            for o in scenario.obstacles
            if isinstance(o, CircleObstacleSection)
        ]
        plot([v.log_path for v in vehicles], out_dir / "tracks.png", waypoints, truth)
    except Exception as exc:  # the picture is a convenience: a plotting failure must not lose the summary
        (out_dir / "tracks.error.txt").write_text(f"{type(exc).__name__}: {exc}\n")
    return SimResult(summary, out_dir)


# ------------------------------------------------------------------ scoring (the truth)


def _mode_trace(vehicles: list[_Vehicle]) -> list[dict[str, Any]]:
    """The formation's mode: the lowest id's, which follows every decision the fleet takes."""
    lead = vehicles[0].loop
    trace: list[dict[str, Any]] = []
    for t, mode, pattern in lead.mode_changes:
        if trace and trace[-1]["mode"] == mode.name:
            continue
        trace.append({"t": t, "mode": mode.name, "pattern": pattern.name.lower()})
    return trace


def _reached(v: _Vehicle, goal: Sequence[float]) -> bool:
    """In RECOVERY, and its track on the path (A-C) came within the goal radius of the last waypoint.

    Judged on the path, not at the end of the run: a vehicle surfacing and
    waiting for pick-up drifts with the current, which is no fault of the
    mission.  Nor only at its last tick on the path: the formation flies on
    past the last waypoint until the coordinator's D reaches each vehicle, a
    TDMA cycle later or, with frames lost, several (30 % loss on
    `lossy-link` put one 60 m past it).
    """
    if v.loop.mode is not MissionMode.RECOVERY:
        return False
    on_path = [i for i, tick in enumerate(v.ticks) if tick.mode in (MissionMode.A, MissionMode.B, MissionMode.C)]
    if not on_path:
        return False
    return min(math.hypot(v.truth[i][1] - goal[0], v.truth[i][2] - goal[1]) for i in on_path) < GOAL_RADIUS_M


def _is_subsequence(wanted: Sequence[str], seen: Sequence[str]) -> bool:
    it = iter(seen)
    return all(any(m == w for m in it) for w in wanted)


def _summary(
    scenario: Scenario, vehicles: list[_Vehicle], acoustic: Counter[str], sim_t: float, wall_s: float, seed: int
) -> dict[str, Any]:
    world = scenario.world()
    goal = scenario.path.waypoints[-1]
    clearance = math.inf
    collisions = 0
    ekf_err: list[float] = []
    slot_err: list[float] = []
    steps_ms: list[float] = []
    for v in vehicles:
        pts = np.array([(x, y) for _, x, y in v.truth])
        if len(world) and pts.size:
            c = world.clearance_m(pts)
            clearance = min(clearance, float(np.min(c)))
            collisions += int(np.sum((c[1:] <= 0.0) & (c[:-1] > 0.0)) + (c[0] <= 0.0))
        for tick, (_, x, y) in zip(v.ticks, v.truth, strict=True):
            ekf_err.append(math.hypot(tick.estimate.x_m - x, tick.estimate.y_m - y))
            if tick.mode is MissionMode.A:
                slot_err.append(math.hypot(tick.slot_ne_m[0] - x, tick.slot_ne_m[1] - y))
            if tick.decision is not None and tick.decision.relooked:
                steps_ms.append(tick.decision.compute_ms)
    separation = math.inf
    formation_err: list[float] = []
    touching: set[tuple[int, int]] = set()
    n = min(len(v.truth) for v in vehicles)
    for i in range(n):
        for a in range(len(vehicles)):
            for b in range(a + 1, len(vehicles)):
                va, vb = vehicles[a], vehicles[b]
                _, xa, ya = va.truth[i]
                _, xb, yb = vb.truth[i]
                if va.submerged[i] != vb.submerged[i]:
                    continue  # one at (or on its way to) the surface, one at depth: they pass one above the other
                d = math.hypot(xa - xb, ya - yb)
                separation = min(separation, d)
                if d < CONTACT_M and (a, b) not in touching:
                    touching.add((a, b))
                    collisions += 1
                elif d >= CONTACT_M:
                    touching.discard((a, b))
                ta, tb = va.ticks[i], vb.ticks[i]
                if ta.mode is MissionMode.A and tb.mode is MissionMode.A:
                    dx = (xa - xb) - (ta.slot_ne_m[0] - tb.slot_ne_m[0])
                    dy = (ya - yb) - (ta.slot_ne_m[1] - tb.slot_ne_m[1])
                    formation_err.append(math.hypot(dx, dy))
    reached = all(_reached(v, goal) for v in vehicles)
    trace = _mode_trace(vehicles)
    sent = acoustic.get("tx.frame", 0)
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "seed": seed,
        "sim_time_s": sim_t,
        "wall_time_s": wall_s,
        "speedup": sim_t / wall_s if wall_s > 0 else None,
        "reached_goal": reached,
        "collisions": collisions,
        "min_clearance_m": clearance if math.isfinite(clearance) else None,
        "min_separation_m": separation if math.isfinite(separation) else None,
        "cross_track_rms_m": rms_or_none(slot_err),
        "formation_error_rms_m": rms_or_none(formation_err),
        "ekf_position_rms_m": rms_or_none(ekf_err),
        "mode_trace": trace,
        "failsafe_actions": [
            {
                "t_s": a.t_s,
                "vehicle": a.vehicle_id,
                "failsafe": a.failsafe.value,
                "response": a.response.value,
                "detail": a.detail,
            }
            for v in vehicles
            for a in v.loop.failsafe_actions
        ],
        "final_modes": {str(v.vid): v.loop.mode.name for v in vehicles},
        "mpc_step_ms": {
            "p50": percentile_or_none(steps_ms, 50),
            "p99": percentile_or_none(steps_ms, 99),
            "max": max(steps_ms) if steps_ms else None,
        },
        "acoustic": {
            "frames_sent": sent,
            "frames_delivered": acoustic.get("delivered", 0),
            "bytes_sent": acoustic.get("tx.bytes", 0),
            "mean_bps_per_vehicle": 8.0 * acoustic.get("tx.bytes", 0) / max(sim_t, 1e-9) / len(vehicles),
            "lost": {k.split(".", 1)[1]: c for k, c in acoustic.items() if k.startswith("lost.")},
        },
    }
    failures = []
    expect = scenario.expect
    if expect.reach_goal is not None and expect.reach_goal != reached:
        failures.append(f"reach_goal: expected {expect.reach_goal}, got {reached}")
    if expect.mode_subsequence is not None and not _is_subsequence(expect.mode_subsequence, [m["mode"] for m in trace]):
        failures.append(f"mode_subsequence: expected {expect.mode_subsequence} in {[m['mode'] for m in trace]}")
    clearance_m = summary["min_clearance_m"]
    if expect.min_clearance_m is not None and clearance_m is not None and clearance_m < expect.min_clearance_m:
        failures.append(f"min_clearance_m: expected >= {expect.min_clearance_m}, got {clearance_m:.2f}")
    if collisions:
        failures.append(f"collisions: {collisions}")
    summary["expect_ok"] = not failures
    summary["expect_failures"] = failures
    return summary
