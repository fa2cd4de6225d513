"""``rasauv bench ekf``: Monte Carlo of the navigation EKF on the emulated vehicle.

Each trial: a 10-minute submerged leg (1500 rpm, heading held at 0 deg by a
PID on the *estimated* heading, as on the vehicle) in a 0.2 m/s current,
with the emulated sensors at their default noise, then a surfacing and GPS.
The filter starts from the launch pose with an error drawn from its own
initial covariance, so its NEES is meaningful from the first step.

Figures (keys kept): ``nees_in_bounds_fraction`` (the fraction of 1 s steps
at which the trial-averaged NEES of the pose (x, y, psi) lies inside the
two-sided 95 % chi-square interval; the same over all nine states is
``nees_full_state_in_bounds_fraction``: the water velocities and the current
are estimated better than their covariance says, which pulls it low),
``current_error_mps_after_120s`` (RMS), ``dr_error_percent_of_distance``
(at the surfacing), ``gps_fix_error_m`` (10 s after the first fix),
``step_us_p50``/``step_us_p99`` (one predict + update) and
``rejected_outliers`` (with 1 % of DVL and GPS samples replaced by gross
outliers: how many of them, and how many good samples, were rejected).

The trial is flown as the vehicle flies: the emulated board
(:mod:`autonomy.bench.plant`) and the vehicle loop's own stages
(:mod:`autonomy.vehicle.stages`); the heading hold is a :class:`HeadingHold`
steered like any controller, and the outliers, the timing and the
rejections are taken at the estimator's input (:class:`_Instrumented`).

The targets are set for the full run (TRIALS trials of the 10-minute leg);
a quick run or another number of trials is not judged (no ``meets_target``).
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from autonomy.bench.plant import emulated_plant
from autonomy.bench.targets import Targets, meets_targets
from autonomy.control.types import (
    NO_CONTEXT,
    ContextSource,
    ControlDecision,
    ControlStatus,
    DecisionReason,
    LegReference,
    Reference,
)
from autonomy.estimation import Health, NavigationEkf
from autonomy.estimation.process import BIAS, CE, CN, PSI, X, Y
from autonomy.records import Estimate
from autonomy.vehicle.stages import launch_ekf, steer, take_frames
from bridge.angles import wrap_pi
from bridge.errors import ConfigError
from bridge.records import DepthRequest, DvlFrame, GpsFrame, SensorFrame
from vehicle_model import CurrentField, EmulatedVehicle, EmulatorConfig, VehicleState, World, load_vehicle_params

__all__ = ["QUICK_TRIALS", "TARGETS", "TRIALS", "HeadingHold", "run_ekf_bench", "run_trial"]

ORIGIN = (41.1850, -8.7060)
CURRENT_NE = (0.0, 0.2)
LEG_S = 600.0
QUICK_LEG_S = 120.0
TRIALS = 50
QUICK_TRIALS = 4
AFTER_FIX_S = 10.0
TICK_S = 0.1  # the vehicle loop's rate: 10 Hz
NORTH: Final = LegReference((0.0, 0.0), (1.0e4, 0.0), along_m=0.0, t_s=0.0, speed_mps=1.5)
"""The leg the trial holds the heading of: due north (0 rad)."""

TARGETS: Targets = {
    "nees_in_bounds_fraction": (">=", 0.9),
    "current_error_mps_after_120s": ("<=", 0.05),
    "dr_error_percent_of_distance": ("<=", 1.0),
    "gps_fix_error_m": ("<=", 3.0),
}
"""What the full run must show: figure -> (comparison, bound)."""


@dataclass(frozen=True)
class Trial:
    nees: NDArray[np.float64]  # per 1 s step, pose (x, y, psi)
    nees_full: NDArray[np.float64]  # per 1 s step, all nine states
    current_error: NDArray[np.float64]  # |c_hat - c| per 1 s step
    times: NDArray[np.float64]
    dr_error_m: float
    distance_m: float
    gps_fix_error_m: float
    step_us: NDArray[np.float64]
    outliers_rejected: int
    outliers_total: int
    good_rejected: int


def _corrupt(f: SensorFrame, rng: np.random.Generator, p: float) -> tuple[SensorFrame, bool]:
    """Replace a DVL or GPS frame by a gross outlier with probability p."""
    if isinstance(f, DvlFrame) and rng.random() < p:
        du, dv = rng.choice([-1.0, 1.0], 2) * rng.uniform(1.0, 3.0, 2)
        return replace(f, u_ground_mps=f.u_ground_mps + du, v_ground_mps=f.v_ground_mps + dv), True
    if isinstance(f, GpsFrame) and rng.random() < p:
        d, a = rng.uniform(50.0, 100.0), rng.uniform(-math.pi, math.pi)
        return replace(
            f,
            lat_deg=f.lat_deg + d * math.cos(a) / 111_000.0,
            lon_deg=f.lon_deg + d * math.sin(a) / (111_000.0 * math.cos(math.radians(f.lat_deg))),
        ), True
    return f, False


class HeadingHold:
    """A PID on the estimated heading at a fixed propeller speed: steers the reference leg's heading.

    delta = sat(k_p e + k_i integral(e) - k_d r, +-rudder_max), e = wrap(psi_leg - psi) (rad),
    integrated over the loop's tick; a :class:`~autonomy.vehicle.stages.Steering`, so the trial
    steers it as the vehicle loop steers its controller.
    """

    def __init__(
        self,
        rpm: float = 1500.0,
        k_p: float = 1.0,
        k_d_s: float = 2.0,
        k_i_per_s: float = 0.02,
        rudder_max_rad: float = 0.2,
        dt_s: float = TICK_S,
    ) -> None:
        self.rpm, self.k_p, self.k_d_s, self.k_i_per_s = rpm, k_p, k_d_s, k_i_per_s
        self.rudder_max_rad, self.dt_s = rudder_max_rad, dt_s
        self.integral_rad_s = 0.0

    def step(self, est: Estimate, reference: Reference, context: ContextSource = NO_CONTEXT) -> ControlDecision:
        heading = reference.heading_rad if isinstance(reference, LegReference) else est.psi_rad
        err = float(wrap_pi(heading - est.psi_rad))
        self.integral_rad_s += err * self.dt_s
        delta = self.k_p * err - self.k_d_s * est.r_radps + self.k_i_per_s * self.integral_rad_s
        rudder = max(-self.rudder_max_rad, min(self.rudder_max_rad, delta))
        return ControlDecision(est.t_s, self.rpm, rudder, ControlStatus.OK, True, DecisionReason.PERIOD)


class _Instrumented:
    """The EKF as the trial's estimator: each frame maybe corrupted first, its update timed, its rejection counted."""

    def __init__(self, ekf: NavigationEkf, rng: np.random.Generator, outlier_probability: float) -> None:
        self.ekf, self.rng, self.p = ekf, rng, outlier_probability
        self.step_us: list[float] = []
        self.good_rejected = self.outliers_rejected = self.outliers_total = 0
        self.first_fix_s: float | None = None

    def process(self, frame: SensorFrame) -> bool:
        f, bad = _corrupt(frame, self.rng, self.p)
        before = sum(self.ekf.rejected.values())
        t0 = time.perf_counter_ns()
        used = self.ekf.process(f)
        self.step_us.append((time.perf_counter_ns() - t0) / 1e3)
        rejected = sum(self.ekf.rejected.values()) > before
        if bad:
            self.outliers_total += 1
            self.outliers_rejected += rejected
        elif rejected and isinstance(f, (DvlFrame, GpsFrame)):
            self.good_rejected += 1
        if isinstance(f, GpsFrame) and self.first_fix_s is None and not bad:
            self.first_fix_s = f.t_s
        return used

    def estimate(self) -> Estimate:
        return self.ekf.estimate()

    def health(self) -> Health:
        return self.ekf.health()


def run_trial(seed: int, outlier_probability: float = 0.0, leg_s: float = LEG_S) -> Trial:
    params = load_vehicle_params()
    k = params.coefficients
    emu = EmulatedVehicle(
        params,
        EmulatorConfig(*ORIGIN),
        World.empty(),
        CurrentField(*CURRENT_NE),
        VehicleState(u_mps=1.5, rpm=1457.0),
        seed=seed,
    )
    plant = emulated_plant(emu)
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[1])
    ekf = launch_ekf(k, *ORIGIN, (0.0, 0.0, 0.0), lambda: emu.t_s, speed_mps=1.5)
    # start with an error drawn from P0, but for the compass bias: its estimate starts at 0 and the
    # truth (the emulated AHRS's own draw) already supplies that error
    error = rng.multivariate_normal(np.zeros(9), ekf.P)
    error[BIAS] = 0.0
    ekf.restore(0.0, ekf.x + error, ekf.P)
    nav = _Instrumented(ekf, rng, outlier_probability)
    hold = HeadingHold()
    nees, nees_full, c_err, times = [], [], [], []
    distance = 0.0
    prev = emu.state
    dr_error = math.nan
    fix_error = math.nan
    t = 0.0
    est = ekf.estimate()
    while True:
        # The command of the estimate so far, for the tick to come: the board takes it before it advances.
        steer(hold, t, est, NORTH, NO_CONTEXT, plant.wire)
        t = round(t + TICK_S, 10)
        est = take_frames(nav, plant.step(t))
        first_fix = nav.first_fix_s
        s = emu.state
        distance += math.hypot(s.x_m - prev.x_m, s.y_m - prev.y_m)
        prev = s
        if abs(t - leg_s) < 1e-9:
            x = ekf.x
            dr_error = math.hypot(s.x_m - x[X], s.y_m - x[Y])
            dr_distance = distance
            plant.wire.send(DepthRequest(t, surface=True))
        if abs(t - round(t)) < 1e-9:
            x, P = ekf.x, ekf.P
            truth = np.array([s.x_m, s.y_m, s.psi_rad, s.u_mps, s.v_mps, s.r_radps, *CURRENT_NE, emu.ahrs.bias_rad])
            e = truth - x
            e[PSI] = float(wrap_pi(e[PSI]))
            nees_full.append(float(e @ np.linalg.solve(P, e)))
            pose = [X, Y, PSI]
            nees.append(float(e[pose] @ np.linalg.solve(P[np.ix_(pose, pose)], e[pose])))
            c_err.append(math.hypot(e[CN], e[CE]))
            times.append(t)
        if first_fix is not None and t >= first_fix + AFTER_FIX_S - 1e-9:
            x = ekf.x
            fix_error = math.hypot(s.x_m - x[X], s.y_m - x[Y])
            break
        if t > leg_s + 120.0:
            break
    return Trial(
        np.array(nees),
        np.array(nees_full),
        np.array(c_err),
        np.array(times),
        dr_error,
        dr_distance,
        fix_error,
        np.array(nav.step_us),
        nav.outliers_rejected,
        nav.outliers_total,
        nav.good_rejected,
    )


def _trial_job(args: tuple[int, float, float]) -> Trial:
    return run_trial(*args)


def run_ekf_bench(trials: int | None = None, quick: bool = False, jobs: int = 2) -> dict[str, Any]:
    """The Monte Carlo; ``trials`` not given is TRIALS, or QUICK_TRIALS short ones with ``quick``."""
    leg = QUICK_LEG_S if quick else LEG_S
    n = (QUICK_TRIALS if quick else TRIALS) if trials is None else trials
    if n < 1 or jobs < 1:
        raise ConfigError(f"bench ekf: trials and jobs must be >= 1, got {n} and {jobs}")
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        clean = list(pool.map(_trial_job, [(1000 + i, 0.0, leg) for i in range(n)]))
        dirty = list(pool.map(_trial_job, [(2000 + i, 0.01, leg) for i in range(n)]))
    steps = min(len(tr.nees) for tr in clean)
    nees = np.mean([tr.nees[:steps] for tr in clean], axis=0)
    nees_full = np.mean([tr.nees_full[:steps] for tr in clean], axis=0)
    lo, hi = chi2.ppf(0.025, n * 3) / n, chi2.ppf(0.975, n * 3) / n
    lo9, hi9 = chi2.ppf(0.025, n * 9) / n, chi2.ppf(0.975, n * 9) / n
    times = clean[0].times[:steps]
    after = times >= min(120.0, leg / 2)
    c_err = np.concatenate([tr.current_error[:steps][after] for tr in clean])
    step_us = np.concatenate([tr.step_us for tr in clean])
    figures: dict[str, Any] = {
        "trials": n,
        "leg_s": leg,
        "quick": quick,
        "nees_in_bounds_fraction": float(np.mean((nees >= lo) & (nees <= hi))),
        "nees_states": "x, y, psi (the pose the controller uses)",
        "nees_mean": float(np.mean(nees)),
        "nees_bounds": [float(lo), float(hi)],
        "nees_full_state_in_bounds_fraction": float(np.mean((nees_full >= lo9) & (nees_full <= hi9))),
        "nees_full_state_mean": float(np.mean(nees_full)),
        "nees_full_state_bounds": [float(lo9), float(hi9)],
        "current_error_mps_after_120s": float(np.sqrt(np.mean(c_err**2))),
        "dr_error_percent_of_distance": float(np.mean([100.0 * tr.dr_error_m / tr.distance_m for tr in clean])),
        "dr_error_percent_of_distance_max": float(np.max([100.0 * tr.dr_error_m / tr.distance_m for tr in clean])),
        "gps_fix_error_m": float(np.mean([tr.gps_fix_error_m for tr in clean])),
        "step_us_p50": float(np.percentile(step_us, 50)),
        "step_us_p99": float(np.percentile(step_us, 99)),
        "rejected_outliers": {
            "outliers": int(sum(tr.outliers_total for tr in dirty)),
            "outliers_rejected": int(sum(tr.outliers_rejected for tr in dirty)),
            "good_rejected": int(sum(tr.good_rejected for tr in dirty)),
        },
        "wall_s": time.perf_counter() - t0,
        "targets": {key: bound for key, (_, bound) in TARGETS.items()},
    }
    if not quick and n == TRIALS:
        figures["meets_target"] = meets_targets(figures, TARGETS)
    return figures
