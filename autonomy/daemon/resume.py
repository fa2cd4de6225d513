"""A restarted daemon carries on its mission: the snapshot of a running loop, and a loop rebuilt from one.

The glue between :class:`~autonomy.vehicle.VehicleLoop` and the snapshot of
:mod:`autonomy.daemon.state`, kept out of the loop (which knows nothing of
restarts beyond :meth:`~autonomy.vehicle.VehicleLoop.resume`):

- :func:`take_snapshot`: what the loop would not get back after a restart
  (mode, pattern, the decision followed, progress, leg, obstacles, surfacings
  due, armed), stamped so that ``written_utc - mission_t_s`` is the mission
  epoch: a daemon without a configured epoch finds its mission's clock again
  (:func:`snapshot_epoch_utc_s`);
- :func:`resume_loop`: a freshly built loop put back where the snapshot left
  it: the automaton and the coordinator's latest decision, the formation in
  the snapshot's pattern (reached the way the automaton does: B's transversal
  line before C's longitudinal one, so the slots are the ones the fleet
  assigned), the obstacle map's circles (as this vehicle's own earlier
  sightings; its new pings refine them), the virtual point's progress, the
  leg, the surfacings still due;
- the estimator: the last estimate saved (:func:`save_estimate`, once a
  second, in ``estimate.json`` beside the snapshot) when it is at most
  :data:`ESTIMATE_MAX_AGE_S` old, propagated from its time by the EKF;
  otherwise the slot the snapshot's progress puts the vehicle in, with a
  position sigma of :data:`SLOT_PRIOR_STD_M` (a vehicle in formation is
  within a few metres of its slot).

What a restart does not bring back, and why that is safe: the neighbours'
reports (their next NAV frames, one TDMA cycle), which obstacles were
already decided on (one still ahead of the formation is characterised again:
B once more, never a missed obstacle), the gate of a thin passage being
passed in C (a coordinator restarted inside one waits for the passage's
clearance from its successor's decision: not raised by itself) and the depth
state (the board reports it on its next change; the daemon asks it to dive
or surface as the mode needs).
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from autonomy.daemon.files import read_state_file, replace_file
from autonomy.daemon.state import MissionSnapshot
from autonomy.estimation.ekf import NavigationEkf
from autonomy.estimation.process import N_STATES
from autonomy.formation import FormationState, Pattern, slot_reference
from autonomy.mission import CoordinatorState, MissionState, ModeDecision, ModeParameters, VehicleMission
from autonomy.mission.automaton import formation_view
from autonomy.obstacles import ObstacleSighting
from autonomy.vehicle import VehicleLoop
from bridge.acoustic.messages import FormationPattern
from bridge.errors import ConfigError
from bridge.records import MissionMode
from bridge.tomlconfig import Finite, format_validation_error

__all__ = [
    "ESTIMATE_FILE",
    "ESTIMATE_MAX_AGE_S",
    "SLOT_PRIOR_STD_M",
    "SavedEstimate",
    "load_estimate",
    "resume_loop",
    "save_estimate",
    "snapshot_epoch_utc_s",
    "take_snapshot",
]

ESTIMATE_FILE = "estimate.json"
ESTIMATE_MAX_AGE_S = 120.0
"""A saved estimate older than this is not used: dead reckoning over it with the actuators at rest
(the board's command timeout) is worth less than the slot the progress gives."""
SLOT_PRIOR_STD_M = 10.0
_SCHEMA_VERSION = 1


def snapshot_epoch_utc_s(snap: MissionSnapshot) -> float:
    """The mission epoch (UTC s) of a snapshot this module wrote: its ``written_utc`` less its ``mission_t_s``."""
    return snap.written_utc.timestamp() - snap.mission_t_s


def take_snapshot(loop: VehicleLoop, epoch_utc_s: float, t_s: float, armed: bool) -> MissionSnapshot:
    """What ``loop`` must resume from, at mission time ``t_s`` (>= 0) of the mission of epoch ``epoch_utc_s``."""
    setup = loop.setup
    automaton = loop.mission.automaton
    coordinator = loop.mission.coordinator
    leg, surfacings = loop.resume_point()
    return MissionSnapshot(
        vehicle_id=setup.vehicle_id,
        written_utc=datetime.fromtimestamp(epoch_utc_s + t_s, UTC),
        mission_t_s=t_s,
        mode=automaton.mode,
        pattern=automaton.pattern,
        decision_seq=0 if coordinator.latest is None else coordinator.latest.seq,
        origin_lat_deg=setup.origin_lat_deg,
        origin_lon_deg=setup.origin_lon_deg,
        waypoints_ne_m=setup.waypoints_ne_m,
        speed_mps=setup.speed_mps,
        progress_m=loop.progress.sigma_m,
        mission_pattern=FormationPattern[setup.pattern.name],
        resume=automaton.resume,
        subject_vehicle=automaton.subject,
        operator_hold=automaton.operator_hold,
        link_hold=automaton.link_hold,
        highest_seq=coordinator.highest_seq,
        leg_index=leg,
        started_t_s=loop.mission_started_s,
        armed=armed,
        surfacings=surfacings,
        obstacles=loop.avoid.map.records(),
    )


def _mission_of(loop: VehicleLoop, snap: MissionSnapshot, t_s: float) -> VehicleMission:
    automaton = MissionState(
        snap.mode, snap.pattern, snap.resume, snap.subject_vehicle, snap.operator_hold, snap.link_hold
    )
    config = loop.mission.coordinator.config
    latest = None
    if snap.decision_seq >= 1:
        # The issuer is not kept: this vehicle's id.  The coordinator's own repeat of the same seq then
        # changes nothing (the same view), and its next decision is newer whoever issued this one.
        mode, pattern, subject = formation_view(automaton)
        parameters = ModeParameters(config.spacing_m, subject)
        latest = ModeDecision(snap.decision_seq, mode, pattern, parameters, config.self_id, t_s)
    highest = max(snap.highest_seq, snap.decision_seq)
    return VehicleMission(automaton, CoordinatorState(config, latest=latest, highest_seq=highest))


def _formation(loop: VehicleLoop, pattern: FormationPattern, t_s: float) -> FormationState:
    """The formation in ``pattern``, reached from the mission's as the automaton reaches it (at once)."""
    setup = loop.setup
    state = FormationState.initial(setup.pattern, setup.spacing_m, setup.fleet_ids)
    target = Pattern[pattern.name]
    steps: list[Pattern] = []
    if target is not setup.pattern:
        # C's longitudinal line comes from B's transversal one: the slots are assigned in that order.
        if target is Pattern.LONGITUDINAL_LINE and setup.pattern is not Pattern.TRANSVERSAL_LINE:
            steps.append(Pattern.TRANSVERSAL_LINE)
        steps.append(target)
    for step in steps:
        state = state.reassigned(step, t_s, transition_s=0.0)
    return state


def resume_loop(loop: VehicleLoop, snap: MissionSnapshot, t_s: float, estimate: SavedEstimate | None) -> str:
    """Put a freshly built ``loop`` back where ``snap`` left it, at mission time ``t_s``; what was done, for the log.

    ``estimate``: the last one saved (see :func:`load_estimate`), or None for the slot prior.
    """
    loop.mission = _mission_of(loop, snap, t_s)
    loop.formation = _formation(loop, snap.pattern, t_s)
    # Each circle as its own sighting: a wall's parts under ids of their own (64 on, beside the obstacles'
    # ids modulo 64), so they stay parts here and are not joined into the wall's one circle again.
    part_ids = itertools.count(64)
    for o in snap.obstacles:
        for n, circle in enumerate(o.keep_clear_circles):
            loop.avoid.map.add_sighting(
                ObstacleSighting(
                    min(o.last_seen_t_s, t_s),
                    loop.id,
                    circle.center_ne_m,
                    circle.radius_m,
                    min(max(o.confidence, 0.0), 1.0),
                    obstacle_id=o.obstacle_id % 64 if n == 0 else next(part_ids),
                )
            )
    # The mission time limit counts from the first start, not from each restart.
    loop.resume(t_s, loop.mission, snap.progress_m, snap.leg_index, snap.surfacings, mission_start_s=snap.started_t_s)
    if estimate is not None:
        loop.ekf.restore(estimate.t_s, np.array(estimate.x), np.array(estimate.p).reshape(N_STATES, N_STATES))
        pose = f"the estimate saved {t_s - estimate.t_s:.1f} s before"
    else:
        slot = slot_reference(loop.path, loop.formation, loop.id, loop.progress, t_s)
        north, east = slot.point_ne_m
        moving = snap.mode in (MissionMode.A, MissionMode.B, MissionMode.C, MissionMode.LOITER)
        loop.ekf.initialise(
            t_s,
            north,
            east,
            slot.heading_rad,
            loop.setup.speed_mps if moving else 0.0,
            position_std_m=SLOT_PRIOR_STD_M,
        )
        pose = f"its slot at N {north:.1f} m E {east:.1f} m (sigma {SLOT_PRIOR_STD_M:g} m)"
    return (
        f"resumed mode {snap.mode.name} ({snap.pattern.name.lower()}), progress {snap.progress_m:.1f} m, "
        f"decision seq {snap.decision_seq}, leg {snap.leg_index}, {len(snap.obstacles)} obstacles, "
        f"{len(snap.surfacings)} surfacings due; position from {pose}"
    )


# ------------------------------------------------------------------ the estimate, once a second


@dataclass(frozen=True)
class SavedEstimate:
    """The EKF's state ``x`` (N_STATES) and covariance ``p`` (row-major N_STATES^2) at mission time ``t_s``."""

    vehicle_id: int
    epoch_utc_s: float
    t_s: float
    x: tuple[float, ...]
    p: tuple[float, ...]


class _EstimateFile(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False)

    schema_version: int
    vehicle_id: Annotated[int, Field(ge=1, le=15)]
    epoch_utc_s: Finite
    t_s: Finite
    x: Annotated[tuple[Finite, ...], Field(min_length=N_STATES, max_length=N_STATES)]
    p: Annotated[tuple[Finite, ...], Field(min_length=N_STATES**2, max_length=N_STATES**2)]


def save_estimate(state_dir: Path, vehicle_id: int, epoch_utc_s: float, ekf: NavigationEkf) -> bool:
    """Write the EKF's state (not fsync'ed: it is for a restart, not a power cut); False if it is not finite."""
    x, p = ekf.x, ekf.P
    if not (math.isfinite(ekf.t_s) and np.all(np.isfinite(x)) and np.all(np.isfinite(p))):
        return False
    record = {
        "schema_version": _SCHEMA_VERSION,
        "vehicle_id": vehicle_id,
        "epoch_utc_s": epoch_utc_s,
        "t_s": ekf.t_s,
        "x": x.tolist(),
        "p": p.ravel().tolist(),
    }
    replace_file(state_dir / ESTIMATE_FILE, json.dumps(record).encode(), durable=False)
    return True


def load_estimate(state_dir: Path, vehicle_id: int, epoch_utc_s: float, t_s: float) -> SavedEstimate | None:
    """The estimate saved for this vehicle and mission at most ESTIMATE_MAX_AGE_S before ``t_s``, else None.

    A damaged file is a ConfigError (the caller reports it and uses the slot prior).
    """
    path = state_dir / ESTIMATE_FILE
    data = read_state_file(path, "the saved estimate")
    if data is None:
        return None
    try:
        saved = _EstimateFile.model_validate_json(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(path, "saved estimate", exc)) from None
    if saved.schema_version != _SCHEMA_VERSION or saved.vehicle_id != vehicle_id:
        return None
    if abs(saved.epoch_utc_s - epoch_utc_s) > 1e-3 or not 0.0 <= t_s - saved.t_s <= ESTIMATE_MAX_AGE_S:
        return None
    return SavedEstimate(saved.vehicle_id, saved.epoch_utc_s, saved.t_s, saved.x, saved.p)
