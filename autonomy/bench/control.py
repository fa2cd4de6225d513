"""``rasauv bench control``: the same missions flown by every controller, side by side.

The plant is the emulated vehicle (:class:`vehicle_model.EmulatedVehicle`:
RK4 at 0.05 s, the board's actuators and sensors) behind the simulator's
emulated board (:mod:`autonomy.bench.plant`); the vehicle loop's own stages
(:mod:`autonomy.vehicle.stages`: frames -> estimator, estimate + reference ->
controller -> command to the board) fly it.  The controller runs at 10 Hz on
either the true state (``--estimator truth``, which compares the
controllers and nothing else) or the navigation EKF's estimate from the
emulated sensors (``--estimator ekf``: DVL, AHRS, no GPS while submerged,
default noise), with the estimate's covariance sizing the RAS-MPC tube.
The path is followed through :class:`autonomy.control.path.PathFollower`:
corners rounded to the vehicle's turning radius, the next leg handed over
before the corner.

Cases:

1. ``straight``: a 600 m leg, starting 20 m off the line, 45 deg off its heading (turned away);
2. ``turns``: a leg with two 90 deg turns;
3. ``current``: case 1 with a 0.3 m/s current across the leg;
4. ``obstacle``: case 1 with a 20 m-radius circle on the line, d_s = 4 m;
5. ``speed_1.0`` .. ``speed_2.0``: case 1 with the reference point at that speed;
6. ``speed_change``: an 800 m leg whose reference speed steps 1.5 -> 1.1 -> 1.9 m/s every 200 s.

Figures per case and controller: the compute time of the steps that ran the
lookup (or the solve, or the PID), the closed-loop cost J (the paper's stage
cost integrated along the flown trajectory, in the frame of the path's
nearest leg), cross-track RMS (the distance to the nearest point of the
path polyline, true positions) and along-track RMS (the path arc length
of that point minus the reference point's) after 60 s, the minimum
clearance to the obstacle's surface, the control effort and the time to
finish the path.  With the EKF, also the cross-track RMS of the estimate.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from autonomy.bench.plant import emulated_plant
from autonomy.control import (
    CONTROLLERS,
    ControlContext,
    Controller,
    ControllerName,
    DecisionReason,
    make_controller,
)
from autonomy.control.config import DEFAULT_SETTINGS, ControllerSettings
from autonomy.control.path import Path, PathFollower, SpeedSchedule, corner_radius_m
from autonomy.flightlog.topics import VehicleLog
from autonomy.lookup.attainable import control_cost_rate
from autonomy.lookup.obstacle_field import TravelTimeField
from autonomy.lookup.tables import LookupTables, ensure_tables
from autonomy.metrics import percentile_or_none, rms_or_none
from autonomy.obstacles.detour import detour_field, leg_blocked
from autonomy.records import CircleObstacle, Estimate
from autonomy.vehicle.stages import Estimator, launch_ekf, log_step, steer, take_frames
from bridge.angles import wrap_pi
from bridge.errors import ConfigError
from bridge.records import SensorFrame
from vehicle_model import (
    CurrentField,
    EmulatedVehicle,
    EmulatorConfig,
    ModelCoefficients,
    VehicleParams,
    VehicleState,
    World,
    load_vehicle_params,
    straight_run_rpm,
    trim_thrust_n,
)
from vehicle_model.state import PSI, X, Y

__all__ = [
    "CASES",
    "ESTIMATORS",
    "BenchCase",
    "FlightRecord",
    "flight_metrics",
    "fly",
    "format_control_bench",
    "run_control_bench",
]

PLANT_DT_S = 0.05
UPDATE_DT_S = 0.1  # the controller's rate: 10 Hz
AFTER_S = 60.0  # tracking figures are taken after the approach
ORIGIN = (41.1850, -8.7060)  # any: the EKF needs a geodetic origin for GPS, which the dives never see
ESTIMATORS = ("truth", "ekf")
NMPC_CASES = ("straight", "turns", "current", "obstacle")
"""The cases the (slow) NMPC baselines fly by default: where the cost targets are."""


@dataclass(frozen=True)
class BenchCase:
    name: str
    waypoints: tuple[tuple[float, float], ...]
    start_pose: tuple[float, float, float]  # x, y, heading rad
    schedule: SpeedSchedule = field(default_factory=lambda: SpeedSchedule.constant(1.5))
    current_ne_mps: tuple[float, float] = (0.0, 0.0)
    obstacles: tuple[CircleObstacle, ...] = ()
    timeout_margin_s: float = 120.0

    @property
    def start_speed_mps(self) -> float:
        return self.schedule.speed_at(0.0)


def _duration_s(case: BenchCase, length_m: float) -> float:
    """When the reference point reaches the end, plus the margin."""
    return case.schedule.time_at_distance(length_m) + case.timeout_margin_s


def _cases(scale: float) -> dict[str, BenchCase]:
    L = 600.0 * scale
    margin = 120.0 if scale == 1.0 else 40.0
    start = (0.0, 20.0, math.radians(45.0))
    straight = BenchCase("straight", ((0.0, 0.0), (L, 0.0)), start, timeout_margin_s=margin)
    cases = {
        "straight": straight,
        "turns": replace(
            straight, name="turns", waypoints=((0.0, 0.0), (L / 3, 0.0), (L / 3, L / 3), (2 * L / 3, L / 3))
        ),
        "current": replace(straight, name="current", current_ne_mps=(0.0, 0.3)),
        "obstacle": replace(
            straight,
            name="obstacle",
            obstacles=(CircleObstacle((max(L / 4 + 50.0 * scale, 60.0), 0.0), 20.0, 4.0),),
        ),
    }
    for v in (1.0, 1.25, 1.75, 2.0):
        cases[f"speed_{v:g}"] = replace(straight, name=f"speed_{v:g}", schedule=SpeedSchedule.constant(v))
    step_s = 200.0 * scale if scale < 1.0 else 200.0
    cases["speed_change"] = BenchCase(
        "speed_change",
        ((0.0, 0.0), (800.0 * scale, 0.0)),
        start,
        SpeedSchedule(((0.0, 1.5), (step_s, 1.1), (2 * step_s, 1.9))),
        timeout_margin_s=margin,
    )
    return cases


CASES = _cases(1.0)
QUICK_SCALE = 0.3  # 180 m legs: long enough that every figure after 60 s exists


@dataclass(frozen=True)
class FlightRecord:
    """One flight at the controller's rate: times (T,), true states (8, T), estimates (3, T) x, y, psi,
    commands (2, T), the compute times of the steps that ran the lookup/solve, and when it finished."""

    t_s: NDArray[np.float64]
    states: NDArray[np.float64]
    estimates: NDArray[np.float64]
    commands: NDArray[np.float64]
    step_ms: NDArray[np.float64]
    decisions: int
    speed_clamps: int
    finish_s: float | None


class _Truth:
    """The true state as the estimate (the controllers compared, not the estimator): takes no frames."""

    def __init__(self, emu: EmulatedVehicle, current_ne_mps: tuple[float, float]) -> None:
        self.emu, self.current = emu, current_ne_mps

    def process(self, frame: SensorFrame) -> None:
        pass

    def estimate(self) -> Estimate:
        s = self.emu.state
        return Estimate(self.emu.t_s, s.x_m, s.y_m, s.psi_rad, s.u_mps, s.v_mps, s.r_radps, s.rudder_rad, self.current)

    def health(self) -> None:
        return None  # no filter: the log says nothing of one


def fly(
    case: BenchCase,
    controller: Controller,
    params: VehicleParams,
    estimator: str = "truth",
    seed: int = 1,
    log: VehicleLog | None = None,
) -> FlightRecord:
    """Fly one case: emulated plant, the estimator's estimate, the controller at 10 Hz.

    With ``log``, each step's sensor frames, estimate, decision and command are written to it.
    """
    if estimator not in ESTIMATORS:
        raise ConfigError(f"unknown estimator {estimator!r}; expected one of {', '.join(ESTIMATORS)}")
    k = params.coefficients
    x0, y0, psi0 = case.start_pose
    u0 = case.start_speed_mps
    emu = EmulatedVehicle(
        params,
        EmulatorConfig(*ORIGIN),
        World.empty(),
        CurrentField(*case.current_ne_mps),
        VehicleState(x0, y0, psi0, u0, rpm=straight_run_rpm(u0, k)),
        seed=seed,
    )
    plant = emulated_plant(emu)
    est_source: Estimator = (
        _Truth(emu, case.current_ne_mps)
        if estimator == "truth"
        else launch_ekf(k, *ORIGIN, case.start_pose, lambda: emu.t_s, speed_mps=u0)
    )
    path = Path(case.waypoints, corner_radius_m(k, u0))
    follower = PathFollower(path, case.schedule)
    duration = _duration_s(case, path.length_m)
    n = int(duration / UPDATE_DT_S)
    times, states, ests, commands, step_ms = [], [], [], [], []
    field: TravelTimeField | None = None
    field_leg: int | None = None
    last = case.waypoints[-1]
    finish = None
    lookahead_m = DEFAULT_SETTINGS.ras_mpc.leg_clear_lookahead_m
    clamps_before = getattr(controller, "speed_clamps", 0)
    for i in range(n):
        t = round(i * UPDATE_DT_S, 9)
        frames = plant.step(t)
        est = take_frames(est_source, frames)
        ref = follower.reference(t, est.x_m, est.y_m, est.u_mps)
        if case.obstacles and field_leg != follower.leg_index:
            field, field_leg = detour_field(ref, case.obstacles), follower.leg_index
        blocked = field is not None and leg_blocked(est, ref, case.obstacles, lookahead_m)
        context = ControlContext(case.obstacles, (), field if blocked else None)
        d, command = steer(controller, t, est, ref, context, plant.wire)
        if log is not None:
            log.log_frames(frames)
            log_step(log, est, est_source.health(), d, command)
        if d.relooked and d.reason is not DecisionReason.FIRST:  # the first builds solvers and warms caches
            step_ms.append(d.compute_ms)
        truth = emu.state_array
        times.append(t)
        states.append(truth)
        ests.append((est.x_m, est.y_m, est.psi_rad))
        commands.append((d.rpm, d.rudder_rad))
        final = path.n_legs - 1
        if t > 10.0 and follower.leg_index == final:
            past_end = path.point_along_m(final, truth[X], truth[Y]) >= path.leg_length_m(final)
            if past_end and math.hypot(truth[X] - last[0], truth[Y] - last[1]) < 25.0:
                finish = t
                break
    return FlightRecord(
        np.array(times),
        np.array(states).T,
        np.array(ests).T,
        np.array(commands).T,
        np.array(step_ms),
        len(times),
        getattr(controller, "speed_clamps", 0) - clamps_before,
        finish,
    )


def flight_metrics(case: BenchCase, rec: FlightRecord, tables: LookupTables, k: ModelCoefficients) -> dict[str, Any]:
    """The benchmark's figures of one flight (see the module docstring); None where one cannot be computed."""
    path = Path(case.waypoints)
    spec = tables.spec
    q_along, q_cross, q_heading = spec.cost.q
    xs = rec.states
    sigma, e, heading = path.project(xs[[X, Y]].T)
    sigma_ref = np.array([min(case.schedule.distance_at(float(t)), path.length_m) for t in rec.t_s])
    s = sigma - sigma_ref
    chi = wrap_pi(xs[PSI] - heading)
    speeds = np.array([case.schedule.speed_at(float(t)) for t in rec.t_s])
    tau_trim = np.array([trim_thrust_n(v, k) for v in speeds])
    control = control_cost_rate(xs, k, tau_trim, (spec.cost.r[0], spec.cost.r[1]))  # each moment's trim
    stage = q_cross * e**2 + q_along * s**2 + q_heading * chi**2 + control
    J = float(np.sum(stage) * UPDATE_DT_S)
    after = rec.t_s >= AFTER_S
    clearance = None
    if case.obstacles:
        clearance = float(
            min(
                np.min(np.hypot(xs[X] - o.center_ne_m[0], xs[Y] - o.center_ne_m[1]) - o.radius_m)
                for o in case.obstacles
            )
        )
    rpm_trim = np.array([straight_run_rpm(v, k) for v in speeds])
    effort = float(
        np.mean(
            (rec.commands[1] / k.rudder_max_rad) ** 2 + ((rec.commands[0] - rpm_trim) / (k.rpm_max - k.rpm_min)) ** 2
        )
    )
    _, e_est, _ = path.project(rec.estimates[:2].T)
    return {
        "step_ms_p50": percentile_or_none(rec.step_ms, 50),
        "step_ms_p99": percentile_or_none(rec.step_ms, 99),
        "step_ms_max": float(np.max(rec.step_ms)) if rec.step_ms.size else None,
        "cost_J": J,
        "cross_track_rms_m": rms_or_none(e[after]),
        "along_track_rms_m": rms_or_none(s[after]),
        "cross_track_est_rms_m": rms_or_none(e_est[after]),
        "position_error_max_m": float(np.max(np.hypot(*(rec.estimates[:2] - xs[[X, Y]])))),
        "min_clearance_m": clearance,
        "effort": effort,
        "finish_s": rec.finish_s,
        "steps_timed": len(rec.step_ms),
        "speed_clamps": rec.speed_clamps,
    }


def _selected(quick: bool, cases: list[str] | None, controllers: list[str] | None) -> list[tuple[str, str]]:
    names = cases or list(CASES)
    unknown = [c for c in names if c not in CASES]
    if unknown:
        raise ConfigError(f"unknown case {unknown[0]!r}; expected one of {', '.join(CASES)}")
    chosen = controllers or [n.value for n in CONTROLLERS]
    for c in chosen:
        ControllerName(c)  # a bad name is refused by the CLI's choices; here for library callers
    nmpc = {ControllerName.NMPC.value, ControllerName.NMPC_LONG.value}
    pairs = []
    for case in names:
        for c in chosen:
            if c in nmpc and controllers is None and case not in NMPC_CASES:
                continue  # the NMPCs fly the four cases of the cost targets unless asked for more
            pairs.append((case, c))
    return pairs


def _settings(quick: bool) -> ControllerSettings:
    if not quick:
        return DEFAULT_SETTINGS
    return DEFAULT_SETTINGS.model_copy(
        update={
            "nmpc": DEFAULT_SETTINGS.nmpc.model_copy(update={"max_iterations": 30}),
            "nmpc_long": DEFAULT_SETTINGS.nmpc_long.model_copy(update={"max_iterations": 30}),
        }
    )


def _mean_figures(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The figures of several seeds: the mean of each (None if any run has none), and the per-seed cross-tracks."""
    out: dict[str, Any] = {}
    for key in runs[0]:
        values = [r[key] for r in runs]
        out[key] = None if any(v is None for v in values) else float(np.mean(values))
    out["cross_track_rms_m_seeds"] = [r["cross_track_rms_m"] for r in runs]
    return out


def run_control_bench(
    quick: bool = False,
    cases: list[str] | None = None,
    controllers: list[str] | None = None,
    estimator: str = "truth",
    progress: Callable[[str], None] | None = None,
    seeds: int = 1,
) -> dict[str, Any]:
    """Fly the cases; with ``seeds`` > 1 each flight is repeated with the emulator's seeds 1..n
    (its sensor noise: what the EKF's drift depends on) and the figures are their means."""
    if seeds < 1:
        raise ConfigError(f"bench control: seeds must be >= 1, got {seeds}")
    tables = ensure_tables()
    params = load_vehicle_params(tables.spec.vehicle_path)
    k = params.coefficients
    all_cases = _cases(QUICK_SCALE if quick else 1.0)
    settings = _settings(quick)
    out: dict[str, Any] = {
        "cases": {},
        "ratios": {},
        "quick": quick,
        "estimator": estimator,
        "seeds": seeds,
        "plant_dt_s": PLANT_DT_S,
        "update_hz": 1.0 / UPDATE_DT_S,
    }
    for name, cname in _selected(quick, cases, controllers):
        case = all_cases[name]
        res = out["cases"].setdefault(name, {})
        try:
            ctl = make_controller(cname, tables, k, settings)
        except ConfigError as exc:  # casadi missing: the baseline is reported as absent, not an error
            res[cname] = None
            if progress:
                progress(f"{name:<12} {cname:<9} skipped: {exc}")
            continue
        t0 = time.perf_counter()
        runs = []
        for seed in range(1, seeds + 1):
            ctl.reset()
            runs.append(flight_metrics(case, fly(case, ctl, params, estimator, seed), tables, k))
        res[cname] = runs[0] if seeds == 1 else _mean_figures(runs)
        if progress:
            progress(f"{name:<12} {cname:<9} {time.perf_counter() - t0:6.1f} s wall")
    for name, res in out["cases"].items():
        out["ratios"][name] = _ratios(res)
    return out


def _ratios(res: dict[str, Any]) -> dict[str, Any]:
    """RAS-MPC against the better of the two NMPCs (lower J), where they flew."""
    ras = res.get("ras_mpc")
    nmpcs = [(n, res[n]) for n in ("nmpc", "nmpc_long") if res.get(n)]
    if not ras or not nmpcs:
        return {}
    best_name, best = min(nmpcs, key=lambda p: p[1]["cost_J"])
    out: dict[str, Any] = {
        "better_nmpc": best_name,
        "rasmpc_over_nmpc_cost": ras["cost_J"] / best["cost_J"],
    }
    for n, m in nmpcs:
        if m["step_ms_p50"] and ras["step_ms_p50"]:
            out[f"{n}_over_rasmpc_step_p50"] = m["step_ms_p50"] / ras["step_ms_p50"]
    los = res.get("los_pid")
    if los and los["effort"]:
        out["rasmpc_over_lospid_effort"] = ras["effort"] / los["effort"]
    return out


_COLUMNS = (
    ("step_ms_p50", "step p50 ms"),
    ("step_ms_p99", "p99 ms"),
    ("cost_J", "cost J"),
    ("cross_track_rms_m", "xtrack m"),
    ("along_track_rms_m", "along m"),
    ("cross_track_est_rms_m", "xtrack(est) m"),
    ("min_clearance_m", "clearance m"),
    ("effort", "effort"),
    ("finish_s", "finish s"),
)


def format_control_bench(data: dict[str, Any]) -> str:
    """The figures as a table per case, for people; a figure that does not exist is '-'."""
    lines = [f"estimator: {data['estimator']}"]
    for case, res in data["cases"].items():
        lines.append(f"{case}:")
        lines.append("  " + f"{'controller':<10}" + "".join(f"{h:>14}" for _, h in _COLUMNS))
        for cname, m in res.items():
            if m is None:
                lines.append(f"  {cname:<10} (not available)")
                continue
            cells = ["-" if m[key] is None else f"{m[key]:.4g}" for key, _ in _COLUMNS]
            lines.append(f"  {cname:<10}" + "".join(f"{c:>14}" for c in cells))
        r = data["ratios"].get(case)
        if r:
            parts = [f"RAS-MPC/{r['better_nmpc']} cost {r['rasmpc_over_nmpc_cost']:.3f}"]
            parts += [
                f"{n.split('_over')[0]}/RAS-MPC step p50 {v:.0f}x" for n, v in r.items() if n.endswith("step_p50")
            ]
            if "rasmpc_over_lospid_effort" in r:
                parts.append(f"RAS-MPC/LOS+PID effort {r['rasmpc_over_lospid_effort']:.2f}")
            lines.append("  " + "; ".join(parts))
    return "\n".join(lines)
