"""The navigation EKF: dead reckoning on DVL and heading, fixes at the surface, the water current.

filterpy's ``ExtendedKalmanFilter`` holds x and P, and the update is its
arithmetic (:func:`_kalman_update`, the same operations without its
bookkeeping); its predict is linear, so the nonlinear propagation and its
Jacobian are ours (:mod:`autonomy.estimation.process`), written into the
filterpy object's x and P.  Every measurement is asynchronous: the filter
predicts to its time stamp, then updates.

Every update is gated: the normalised innovation squared y' S^-1 y is
compared with the chi-square quantile of ``gate_probability`` for the
measurement's dimension; rejected measurements are counted per sensor and
reason, reported to the injected log sink, and never applied.  NaN, infinite,
out-of-order and future-stamped measurements are rejected the same way.  Time
never goes backwards in the filter.

Health: OK; DEGRADED when a sensor the vehicle needs is stale (DVL or AHRS
beyond its timeout) or the position uncertainty exceeds its bound; FAILED when
the covariance is not finite or not positive definite.  A FAILED filter
ignores everything but a GPS fix, from which it reinitialises.

x and P change only in ``_set`` (every prediction and update ends there), so
what is derived from them (positive definiteness, the position sigma, the
estimate) is computed there or once after it, not at every query: the vehicle
loop asks for the estimate after every frame and for the health every tick.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from enum import StrEnum
from typing import Annotated, Any

import numpy as np
import pymap3d
import scipy.linalg
from filterpy.kalman import ExtendedKalmanFilter
from numpy.typing import NDArray
from pydantic import Field
from scipy.linalg.lapack import dgesv, dpotrf
from scipy.stats import chi2

from autonomy.estimation.measurements import ahrs_H, ahrs_h, dvl_H, dvl_h, position_H, position_h, range_H, range_h
from autonomy.estimation.process import (
    BIAS,
    CE,
    CN,
    N_STATES,
    PSI,
    R,
    U,
    V,
    X,
    Y,
    discretise,
    identity,
    jacobian,
    propagate,
)
from autonomy.records import Estimate
from bridge.records import (
    ActuatorFrame,
    AhrsFrame,
    ContactFrame,
    DepthState,
    DepthStateFrame,
    DvlFrame,
    GpsFrame,
    RangeFrame,
    SensorFrame,
)
from bridge.tomlconfig import Settings
from vehicle_model import ModelCoefficients

Positive = Annotated[float, Field(gt=0.0)]
NonNegative = Annotated[float, Field(ge=0.0)]

__all__ = ["EkfConfig", "Health", "NavigationEkf", "Sensor"]


class Health(StrEnum):
    OK = "ok"
    DEGRADED = "degraded"
    FAILED = "failed"
    UNINITIALISED = "uninitialised"


class Sensor(StrEnum):
    DVL = "dvl"
    AHRS = "ahrs"
    GPS = "gps"
    RANGE = "range"


class EkfConfig(Settings):
    """Noise figures, gates and timeouts; defaults match the emulated sensors' defaults.

    Process noise spectral densities (q_*) are per second; they cover the
    model error of a plant whose coefficients differ from the filter's by
    10 % (tested).  ``gate_probability`` is the chi-square quantile of the
    innovation gate: 1 would admit everything, so it must be below 1.
    ``lockout_s``: how long the AHRS, the DVL or (while DEGRADED) the GPS may
    be gated out, every frame of it, before the filter takes it that it is
    the one that has gone wrong, and re-anchors what that sensor measures
    (:meth:`NavigationEkf._reanchor`); a silence of the sensor longer than
    half of it breaks the run (two outliers either side of a dropout are not
    a sensor the filter has left).
    """

    origin_lat_deg: Annotated[float, Field(ge=-90.0, le=90.0)]
    origin_lon_deg: Annotated[float, Field(ge=-180.0, le=180.0)]
    dvl_std_mps: Positive = 0.01
    heading_std_rad: Positive = math.radians(0.5)
    yaw_rate_std_radps: Positive = math.radians(0.2)
    gps_std_m: Positive = 2.0
    # the AHRS's own figure is 0.25 deg; 0.3 covers the heading error's correlation over a
    # dive, which the linearised filter underestimates (cross-track NEES 1.7 -> 1.3, bench ekf)
    bias_std_rad: Positive = math.radians(0.3)
    bias_time_constant_s: Positive = 600.0
    q_position_m2ps: NonNegative = 1e-3
    q_heading_rad2ps: NonNegative = 1e-7
    q_surge_m2ps3: NonNegative = 2e-4
    q_sway_m2ps3: NonNegative = 2e-4
    q_yaw_rate_rad2ps3: NonNegative = 2e-5
    q_current_m2ps3: NonNegative = 4e-6
    gate_probability: Annotated[float, Field(gt=0.5, lt=1.0)] = 1.0 - 1e-7
    lockout_s: Positive = 3.0
    max_step_s: Positive = 0.1
    future_tolerance_s: NonNegative = 0.5
    dvl_timeout_s: Positive = 5.0
    ahrs_timeout_s: Positive = 2.0
    position_std_bound_m: Positive = 25.0
    init_position_std_m: Positive = 2.0
    init_heading_std_rad: Positive = math.radians(2.0)
    init_velocity_std_mps: Positive = 0.2
    init_current_std_mps: Positive = 0.3

    def process_noise(self) -> NDArray[np.float64]:
        q = np.zeros(N_STATES)
        q[[X, Y]] = self.q_position_m2ps
        q[PSI] = self.q_heading_rad2ps
        q[U], q[V], q[R] = self.q_surge_m2ps3, self.q_sway_m2ps3, self.q_yaw_rate_rad2ps3
        q[[CN, CE]] = self.q_current_m2ps3
        q[BIAS] = 2.0 * self.bias_std_rad**2 / self.bias_time_constant_s
        return np.diag(q)


_TWO_PI = 2.0 * math.pi
_ANCHORS = {Sensor.AHRS: (PSI, R), Sensor.GPS: (X, Y), Sensor.DVL: (CN, CE)}
"""The states a sensor gated out for the lockout re-anchors: the AHRS's heading and rate, the GPS's position, and
for the DVL the current (what the way over ground it reads leaves once the way through the water is taken)."""


def _wrap_pi(angle_rad: float) -> float:
    """bridge.angles.wrap_pi on one float: the same formula (so the same result) without numpy's
    per-call overhead, which is most of its cost on a scalar; a non-finite angle gives NaN as there."""
    if not math.isfinite(angle_rad):
        return math.nan
    return angle_rad - _TWO_PI * math.ceil((angle_rad - math.pi) * (1.0 / _TWO_PI))


def _all_finite(a: NDArray[np.float64]) -> bool:
    """np.all(np.isfinite(a)), quicker on small arrays: a sum is finite only if every term is,
    and only a sum that overflows (or meets inf/NaN) needs the element-wise test."""
    return math.isfinite(float(a.sum())) or bool(np.all(np.isfinite(a)))


def _is_pd(P: NDArray[np.float64]) -> bool:
    """Finite and positive definite, for a symmetric P: a Cholesky factorisation exists.

    LAPACK's dpotrf is what numpy.linalg.cholesky calls; called directly it costs
    a sixth as much (no gufunc set-up, no exception on failure: info > 0 says it).
    """
    if not _all_finite(P):
        return False
    _, info = dpotrf(P, lower=1, clean=0)
    return bool(info == 0)


def _kalman_update(
    x: NDArray[np.float64],
    P: NDArray[np.float64],
    H: NDArray[np.float64],
    y: NDArray[np.float64],
    R_: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The posterior (x (9, 1), P) of an innovation ``y`` (m, 1): filterpy's EKF update, operation for operation.

    ``ExtendedKalmanFilter.update`` computes exactly this (Joseph form, its
    ``np.dot`` calls in its order, so the same bits), and then deep-copies z
    and copies the posterior into attributes nothing here reads: at a 2-vector
    that bookkeeping, with the calls to the h and H we pass it, cost as much
    as the arithmetic.  test_ekf holds the two to the same bits.
    """
    PHT = np.dot(P, H.T)
    S = np.dot(H, PHT) + R_
    K = PHT.dot(scipy.linalg.inv(S, check_finite=False))  # S is finite: P is (checked in _set), so are H, R
    x_post = x + np.dot(K, np.subtract(y, 0.0))  # filterpy's residual(z, h(x)), our h(x) being 0 (y is z - h)
    I_KH = identity(N_STATES) - np.dot(K, H)
    P_post = np.dot(I_KH, P).dot(I_KH.T) + np.dot(K, R_).dot(K.T)
    return x_post, P_post


class NavigationEkf:
    """One vehicle's estimator; feed it the board's frames, read :meth:`estimate`."""

    def __init__(
        self,
        k: ModelCoefficients,
        config: EkfConfig,
        clock: Callable[[], float],
        log: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        self.k = k
        self.config = config
        self._clock = clock
        self._log = log
        self._ekf = ExtendedKalmanFilter(dim_x=N_STATES, dim_z=2)
        self._Qc = config.process_noise()
        self._R_dvl = np.diag([config.dvl_std_mps**2] * 2)
        self._R_ahrs = np.diag([config.heading_std_rad**2, config.yaw_rate_std_radps**2])
        self._gate = {m: float(chi2.ppf(config.gate_probability, m)) for m in (1, 2)}
        self.t_s = -math.inf
        self.initialised = False
        self.failed = False
        self.rpm = 0.0
        self.rudder_rad = 0.0
        self.depth_state = DepthState.SUBMERGED
        self.rejected: Counter[tuple[Sensor, str]] = Counter()
        self.accepted: Counter[Sensor] = Counter()
        self.last_seen: dict[Sensor, float] = {}
        self._last_heading: float | None = None
        self.last_nis: dict[Sensor, float] = {}
        self._gated: dict[Sensor, tuple[float, float]] = {}  # the run of gated frames: (first, last) t_s
        self.reanchored: Counter[Sensor] = Counter()
        # derived from x and P, refreshed by _set (filterpy's initial P until the first one)
        self._P_is_pd = True
        self._position_std_m = self._position_std_of(self._ekf.P)
        self._estimate: Estimate | None = None
        self._estimate_key: tuple[float, float] = (math.nan, math.nan)

    # ---------------------------------------------------------------- state

    @property
    def x(self) -> NDArray[np.float64]:
        return np.asarray(self._ekf.x, dtype=np.float64).ravel().copy()

    @property
    def P(self) -> NDArray[np.float64]:
        return np.asarray(self._ekf.P, dtype=np.float64).copy()

    def _set(self, x: NDArray[np.float64], P: NDArray[np.float64]) -> None:
        x = x.copy()
        x[PSI] = _wrap_pi(float(x[PSI]))
        self._ekf.x = x.reshape(N_STATES, 1)
        self._ekf.P = 0.5 * (P + P.T)
        self._P_is_pd = _is_pd(self._ekf.P)
        self._position_std_m = self._position_std_of(self._ekf.P)
        self._estimate = None
        if not self._P_is_pd or not _all_finite(x):
            self._fail("covariance not finite or not positive definite")

    @staticmethod
    def _position_std_of(P: NDArray[np.float64]) -> float:
        """1-sigma horizontal position uncertainty (m): the RMS of the north and east variances."""
        (pxx, pxy), (pyx, pyy) = P[:2, :2].tolist()
        if not (math.isfinite(pxx) and math.isfinite(pxy) and math.isfinite(pyx) and math.isfinite(pyy)):
            return math.inf
        return math.sqrt(max(pxx + pyy, 0.0) / 2.0)

    def _fail(self, why: str) -> None:
        if not self.failed:
            self.failed = True
            self._emit({"event": "failed", "why": why})

    def initialise(
        self,
        t_s: float,
        x_m: float,
        y_m: float,
        psi_rad: float,
        u_mps: float = 0.0,
        v_mps: float = 0.0,
        r_radps: float = 0.0,
        current_ne_mps: tuple[float, float] = (0.0, 0.0),
        position_std_m: float | None = None,
    ) -> None:
        """Start (or restart) from a known pose, e.g. the launch position or a GPS fix."""
        c = self.config
        x = np.array([x_m, y_m, psi_rad, u_mps, v_mps, r_radps, *current_ne_mps, 0.0])
        std = np.array(
            [position_std_m if position_std_m is not None else c.init_position_std_m] * 2
            + [c.init_heading_std_rad]
            + [c.init_velocity_std_mps] * 2
            + [0.05]
            + [c.init_current_std_mps] * 2
            + [c.bias_std_rad]
        )
        self.failed = False
        self.initialised = True
        self.t_s = t_s
        self._gated.clear()  # a run of rejections by the filter that was is no evidence against this one
        self._set(x, np.diag(std**2))
        self._emit({"event": "initialised", "t_s": t_s})

    def restore(self, t_s: float, x: NDArray[np.float64], P: NDArray[np.float64]) -> None:
        """Take a whole state and covariance (a daemon restarting from its last saved estimate).

        A covariance that is not finite and positive definite leaves the filter FAILED,
        to be reinitialised by the next GPS fix.
        """
        self.initialised = True
        self.failed = False
        self.t_s = t_s
        self._set(np.asarray(x, dtype=np.float64), np.asarray(P, dtype=np.float64))

    # ---------------------------------------------------------------- time

    def predict_to(self, t_s: float) -> None:
        """Propagate to t_s in sub-steps of at most ``max_step_s``; never backwards."""
        if not self.initialised or self.failed or t_s <= self.t_s:
            return
        # read-only views: propagate and the covariance product make new arrays, and _set copies
        x, P = self._ekf.x.ravel(), self._ekf.P
        while self.t_s < t_s - 1e-12:
            dt = min(self.config.max_step_s, t_s - self.t_s)
            A = jacobian(x, self.rudder_rad, self.k, self.config.bias_time_constant_s)
            F, Qd = discretise(A, self._Qc, dt)
            x = propagate(x, self.rpm, self.rudder_rad, dt, self.k, self.config.bias_time_constant_s)
            P = F @ P @ F.T + Qd
            self.t_s += dt
        self.t_s = t_s
        self._set(x, P)

    # ---------------------------------------------------------------- frames

    def process(self, frame: SensorFrame) -> bool:
        """Take one frame from the board; True if it was used."""
        if isinstance(frame, ActuatorFrame):
            if not (math.isfinite(frame.rpm) and math.isfinite(frame.rudder_rad)):
                return False
            self.predict_to(frame.t_s)  # the old inputs acted until now
            self.rpm, self.rudder_rad = frame.rpm, frame.rudder_rad
            return True
        if isinstance(frame, DepthStateFrame):
            self.depth_state = frame.state
            return True
        if isinstance(frame, DvlFrame):
            return self._measure(
                Sensor.DVL,
                frame.t_s,
                np.array([frame.u_ground_mps, frame.v_ground_mps]),
                dvl_h,
                dvl_H,
                self._R_dvl,
            )
        if isinstance(frame, AhrsFrame):
            z = np.array([frame.heading_rad, frame.yaw_rate_radps])
            if math.isfinite(frame.heading_rad) and math.isfinite(frame.yaw_rate_radps):
                self._last_heading = frame.heading_rad
            return self._measure(Sensor.AHRS, frame.t_s, z, ahrs_h, ahrs_H, self._R_ahrs, angle_index=0)
        if isinstance(frame, GpsFrame):
            return self._gps(frame)
        if isinstance(frame, RangeFrame | ContactFrame):
            return False  # range-finder returns are the obstacle mapper's, contacts the operator's
        raise TypeError(f"unknown frame type {type(frame).__name__}")

    def update_range(self, t_s: float, beacon_ne_m: tuple[float, float], range_m: float, std_m: float) -> bool:
        """A range to a known beacon or to a neighbour's reported position."""
        return self._measure(
            Sensor.RANGE,
            t_s,
            np.array([range_m]),
            lambda x: range_h(x, beacon_ne_m),
            lambda x: range_H(x, beacon_ne_m),
            np.array([[std_m**2]]),
        )

    def _gps(self, frame: GpsFrame) -> bool:
        values = (frame.t_s, frame.lat_deg, frame.lon_deg, frame.horizontal_std_m)
        if not all(math.isfinite(v) for v in values):
            return self._reject(Sensor.GPS, "non_finite", frame.t_s)
        n, e, _ = pymap3d.geodetic2ned(
            frame.lat_deg, frame.lon_deg, 0.0, self.config.origin_lat_deg, self.config.origin_lon_deg, 0.0
        )
        if not self.initialised or self.failed:  # (re)initialise from the fix
            if frame.t_s > self._clock() + self.config.future_tolerance_s:
                return self._reject(Sensor.GPS, "future", frame.t_s)
            heading = self._last_heading if self._last_heading is not None else 0.0
            self.initialise(frame.t_s, float(n), float(e), heading, position_std_m=frame.horizontal_std_m)
            return self._took(Sensor.GPS, frame.t_s)
        std = max(frame.horizontal_std_m, self.config.gps_std_m)
        return self._measure(
            Sensor.GPS, frame.t_s, np.array([float(n), float(e)]), position_h, position_H, np.diag([std**2] * 2)
        )

    def _reject(self, sensor: Sensor, reason: str, t_s: float, nis: float | None = None) -> bool:
        self.rejected[(sensor, reason)] += 1
        self._emit({"event": "rejected", "sensor": str(sensor), "reason": reason, "t_s": t_s, "nis": nis})
        return False

    def _emit(self, record: dict[str, Any]) -> None:
        if self._log is not None:
            self._log(record)

    def _measure(
        self,
        sensor: Sensor,
        t_s: float,
        z: NDArray[np.float64],
        h: Callable[[NDArray[np.float64]], NDArray[np.float64]],
        H_of: Callable[[NDArray[np.float64]], NDArray[np.float64]],
        R_: NDArray[np.float64],
        angle_index: int | None = None,
    ) -> bool:
        if not (math.isfinite(t_s) and _all_finite(z)):
            return self._reject(sensor, "non_finite", t_s)
        if not self.initialised:
            return self._reject(sensor, "not_initialised", t_s)
        if self.failed:
            return self._reject(sensor, "filter_failed", t_s)
        if t_s < self.t_s:
            return self._reject(sensor, "out_of_order", t_s)
        if t_s > self._clock() + self.config.future_tolerance_s:
            return self._reject(sensor, "future", t_s)
        self.predict_to(t_s)
        if self.failed:
            return self._reject(sensor, "filter_failed", t_s)
        x, P = self._ekf.x.ravel(), self._ekf.P  # read-only views: h, H and the products make new arrays
        H = H_of(x)
        y = z - h(x)
        if angle_index is not None:
            y[angle_index] = _wrap_pi(float(y[angle_index]))
        S = H @ P @ H.T + R_
        # y' S^-1 y by LAPACK's dgesv, the routine numpy.linalg.solve calls, without its
        # wrapper's overhead (5x the solve of a 2x2); info > 0 is numpy's LinAlgError
        _, _, S_inv_y, info = dgesv(S, y)
        if info != 0:
            self._fail("singular innovation covariance")
            return self._reject(sensor, "filter_failed", t_s)
        nis = float(y @ S_inv_y)
        self.last_nis[sensor] = nis
        if not nis <= self._gate[len(z)]:
            if self._gated_out_s(sensor, t_s) >= self.config.lockout_s and self._may_reanchor(sensor):
                return self._reanchor(sensor, t_s, z, R_, nis)
            return self._reject(sensor, "gate", t_s, nis)
        x_post, P_post = _kalman_update(self._ekf.x, P, H, y.reshape(-1, 1), R_)
        self._set(x_post.ravel(), P_post)
        return self._took(sensor, t_s)

    def _took(self, sensor: Sensor, t_s: float) -> bool:
        """A frame of ``sensor`` used: counted, its time the sensor's last, any run of its rejections ended."""
        self.accepted[sensor] += 1
        self.last_seen[sensor] = t_s
        self._gated.pop(sensor, None)
        return True

    def _gated_out_s(self, sensor: Sensor, t_s: float) -> float:
        """How long (s) ``sensor`` has been gated out, this frame included, with no silence over half the lockout."""
        first, last = self._gated.get(sensor, (t_s, t_s))
        if t_s - last > 0.5 * self.config.lockout_s:
            first = t_s
        self._gated[sensor] = (first, t_s)
        return t_s - first

    def _may_reanchor(self, sensor: Sensor) -> bool:
        """The AHRS and the DVL always; the GPS only while the filter knows it has lost its way (DEGRADED);
        no other sensor (none of them measures a state the filter can be put back on alone).

        A filter at one with its heading and its way over ground is right to hold out against fixes that
        all jump 50 m (fault gps-jump, the whole of a surfacing): that is a receiver's fault.  One that has
        gone DEGRADED under water has nothing better than the fix.
        """
        return sensor in _ANCHORS and (sensor is not Sensor.GPS or self.health() is Health.DEGRADED)

    def _reanchor(
        self, sensor: Sensor, t_s: float, z: NDArray[np.float64], R_: NDArray[np.float64], nis: float
    ) -> bool:
        """Put the states ``sensor`` measures where it says, with its own variance, and forget their correlations.

        A gate keeps one bad frame out; a sensor gated out frame after frame for ``lockout_s`` is one the
        filter has left.  In gen-rock_field-16-short a vehicle launched at rest in a 0.29 m/s current took
        the current for its own way backwards, so turned the rudder's yaw the wrong way; its heading left the
        AHRS's by 0.6 rad, the gate shut on every AHRS frame after, and then on every GPS fix at the surface:
        67 m out and growing to the end of the mission.  The AHRS's heading and rate, the DVL's way over
        ground and the GPS's position are what the vehicle navigates by, so after that long it is the filter
        that is wrong.
        """
        x, P = self.x, self.P
        states = _ANCHORS[sensor]
        values = z.copy()
        variances = np.diag(R_).copy()
        if sensor is Sensor.AHRS:
            values[0] = _wrap_pi(float(z[0] - x[BIAS]))  # the heading the AHRS reads, less the bias held
        elif sensor is Sensor.DVL:
            # The DVL reads the way over ground, u + R(psi)' c: the speed through the water follows the
            # propeller, so what is left over is the current's, c = R(psi) (dvl - (u, v)).
            bu, bv = z[0] - x[U], z[1] - x[V]
            c, s_ = math.cos(x[PSI]), math.sin(x[PSI])
            values = np.array([c * bu - s_ * bv, s_ * bu + c * bv])
            variances = np.full(2, self.config.init_current_std_mps**2)
        x[list(states)] = values
        for state, variance in zip(states, variances, strict=True):
            P[state, :], P[:, state] = 0.0, 0.0
            P[state, state] = variance
        self._set(x, P)
        self.reanchored[sensor] += 1
        self._emit({"event": "reanchored", "sensor": str(sensor), "t_s": t_s, "nis": nis})
        return self._took(sensor, t_s)

    # ---------------------------------------------------------------- outputs

    @property
    def position_std_m(self) -> float:
        """1-sigma horizontal position uncertainty (m); inf when that block of P is not finite."""
        return self._position_std_m

    def health(self) -> Health:
        if not self.initialised:
            return Health.UNINITIALISED
        if self.failed or not self._P_is_pd:  # factorised once, when P was last set
            return Health.FAILED
        now = self._clock()
        needed = [(Sensor.AHRS, self.config.ahrs_timeout_s)]
        if self.depth_state is DepthState.SUBMERGED:
            needed.append((Sensor.DVL, self.config.dvl_timeout_s))
        for sensor, timeout in needed:
            if now - self.last_seen.get(sensor, -math.inf) > timeout:
                return Health.DEGRADED
        if self.position_std_m > self.config.position_std_bound_m:
            return Health.DEGRADED
        return Health.OK

    def estimate(self) -> Estimate:
        """What the controller acts on: the heading is the true-heading estimate (bias removed).

        Made once per state: the same (immutable) Estimate until x, P, the time or
        the rudder angle change.
        """
        key = (self.t_s, self.rudder_rad)
        if self._estimate is None or key != self._estimate_key:
            x = self._ekf.x.ravel().tolist()
            self._estimate = Estimate(
                t_s=self.t_s,
                x_m=x[X],
                y_m=x[Y],
                psi_rad=_wrap_pi(x[PSI]),
                u_mps=x[U],
                v_mps=x[V],
                r_radps=x[R],
                rudder_rad=self.rudder_rad,
                current_ne_mps=(x[CN], x[CE]),
                position_std_m=self._position_std_m,
            )
            self._estimate_key = key
        return self._estimate
