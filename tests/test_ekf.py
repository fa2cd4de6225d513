"""The navigation EKF: models, gating, health, recovery, determinism."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest

from autonomy.bench.ekf import ORIGIN, run_trial
from autonomy.bench.plant import emulated_plant
from autonomy.estimation import EkfConfig, Health, NavigationEkf, Sensor
from autonomy.estimation.measurements import ahrs_H, ahrs_h, dvl_H, dvl_h, range_H, range_h
from autonomy.estimation.process import CE, CN, PSI, X, Y, jacobian, propagate, state_rate
from autonomy.vehicle.stages import launch_ekf, take_frames
from bridge.records import ActuatorCommand, ActuatorFrame, AhrsFrame, DepthState, DepthStateFrame, DvlFrame, GpsFrame
from vehicle_model import (
    CurrentField,
    EmulatedVehicle,
    EmulatorConfig,
    ModelCoefficients,
    VehicleParams,
    VehicleState,
    World,
    load_vehicle_params,
)


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture(scope="module")
def k() -> ModelCoefficients:
    return load_vehicle_params().coefficients


def _ekf(k: ModelCoefficients, clock: Clock | None = None) -> tuple[NavigationEkf, Clock]:
    clock = clock or Clock()
    ekf = NavigationEkf(k, EkfConfig(origin_lat_deg=ORIGIN[0], origin_lon_deg=ORIGIN[1]), clock)
    ekf.initialise(0.0, 0.0, 0.0, 0.0, 1.5)
    return ekf, clock


def _numeric_jacobian(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:  # type: ignore[no-untyped-def]
    cols = []
    for i in range(len(x)):
        d = np.zeros_like(x)
        d[i] = h
        cols.append((f(x + d) - f(x - d)) / (2 * h))
    return np.stack(cols, axis=1)


STATE = np.array([10.0, -4.0, 0.7, 1.4, 0.05, 0.08, 0.1, -0.2, 0.01])


def test_process_jacobian_matches_finite_differences(k: ModelCoefficients) -> None:
    A = jacobian(STATE, 0.1, k, 600.0)
    num = _numeric_jacobian(lambda x: state_rate(x, 1600.0, 0.1, k, 600.0), STATE)
    np.testing.assert_allclose(A, num, atol=1e-6, rtol=1e-5)


@pytest.mark.parametrize(
    ("h", "H"),
    [(dvl_h, dvl_H), (ahrs_h, ahrs_H), (lambda x: range_h(x, (50.0, 20.0)), lambda x: range_H(x, (50.0, 20.0)))],
    ids=["dvl", "ahrs", "range"],
)
def test_measurement_jacobians_match_finite_differences(h, H) -> None:  # type: ignore[no-untyped-def]
    np.testing.assert_allclose(H(STATE), _numeric_jacobian(h, STATE), atol=1e-8)


def test_propagation_follows_the_vehicle_model(k: ModelCoefficients) -> None:
    from vehicle_model import integrate

    x = STATE.copy()
    for _ in range(20):
        x = propagate(x, 1600.0, 0.1, 0.05, k, 600.0)
    plant = np.array([*STATE[:6], 1600.0, 0.1])
    ref = integrate(plant, [1600.0, 0.1], 20, 0.05, k, CurrentField(STATE[6], STATE[7])).final
    np.testing.assert_allclose(x[:6], ref[:6], atol=1e-9)


def test_heading_residual_wraps_at_plus_minus_pi(k: ModelCoefficients) -> None:
    ekf, clock = _ekf(k)
    ekf.initialise(0.0, 0.0, 0.0, math.pi - 0.01, 0.0)
    clock.t = 0.1
    assert ekf.process(AhrsFrame(0.1, -math.pi + 0.01, 0.0))  # 0.02 rad away, across the seam
    assert ekf.last_nis[Sensor.AHRS] < 1.0
    assert abs(abs(ekf.x[PSI]) - math.pi) < 0.02


def test_gating_rejects_a_50_m_gps_jump_and_counts_it(k: ModelCoefficients) -> None:
    log: list[dict[str, object]] = []
    clock = Clock()
    ekf = NavigationEkf(k, EkfConfig(origin_lat_deg=ORIGIN[0], origin_lon_deg=ORIGIN[1]), clock, log=log.append)
    ekf.initialise(0.0, 0.0, 0.0, 0.0, 1.5)
    ekf.process(DepthStateFrame(0.0, DepthState.SURFACED))
    clock.t = 1.0
    lat, lon, _ = pymap3d.ned2geodetic(1.5, 0.0, 0.0, *ORIGIN, 0.0)
    assert ekf.process(GpsFrame(1.0, lat, lon, 2.0))
    clock.t = 2.0
    lat, lon, _ = pymap3d.ned2geodetic(3.0 + 50.0, 0.0, 0.0, *ORIGIN, 0.0)
    before = ekf.x
    assert not ekf.process(GpsFrame(2.0, lat, lon, 2.0))
    assert ekf.rejected[(Sensor.GPS, "gate")] == 1
    assert log[-1]["reason"] == "gate" and log[-1]["sensor"] == "gps"
    assert abs(ekf.x[X] - before[X]) < 5.0  # predicted forward, not pulled 50 m


def test_an_ahrs_gated_out_for_the_lockout_re_anchors_the_heading(k: ModelCoefficients) -> None:
    log: list[dict[str, object]] = []
    clock = Clock()
    config = EkfConfig(origin_lat_deg=ORIGIN[0], origin_lon_deg=ORIGIN[1])
    ekf = NavigationEkf(k, config, clock, log=log.append)
    ekf.initialise(0.0, 0.0, 0.0, 0.0, 0.0)  # the filter holds north; the vehicle heads 0.6 rad
    used = []
    for i in range(1, 51):  # 5 s of AHRS at 10 Hz
        clock.t = 0.1 * i
        used.append(ekf.process(AhrsFrame(clock.t, 0.6, 0.0)))
    first = used.index(True)
    assert not any(used[:first]) and 0.1 * (first + 1) >= config.lockout_s
    assert ekf.reanchored[Sensor.AHRS] == 1 and abs(ekf.x[PSI] - 0.6) < 0.01
    assert all(used[first:])  # anchored again, it follows the AHRS
    assert any(r.get("event") == "reanchored" and r.get("sensor") == "ahrs" for r in log)


def test_two_gated_frames_either_side_of_a_silence_are_no_lockout(k: ModelCoefficients) -> None:
    ekf, clock = _ekf(k)
    ekf.initialise(0.0, 0.0, 0.0, 0.0, 0.0)
    clock.t = 0.1
    assert not ekf.process(AhrsFrame(0.1, 0.6, 0.0))
    clock.t = 5.0  # no AHRS frame for 4.9 s, then one more outlier
    assert not ekf.process(AhrsFrame(5.0, 0.6, 0.0))
    assert ekf.reanchored[Sensor.AHRS] == 0 and abs(ekf.x[PSI]) < 0.1


def test_a_dvl_gated_out_for_the_lockout_re_anchors_the_current_it_reads(k: ModelCoefficients) -> None:
    ekf, clock = _ekf(k)
    ekf.initialise(0.0, 0.0, 0.0, 0.0, 0.0)  # at rest, heading north
    for i in range(1, 201):  # 20 s of still water: the filter is sure there is no current
        clock.t = 0.1 * i
        ekf.process(DvlFrame(clock.t, 0.0, 0.0))
        ekf.process(AhrsFrame(clock.t, 0.0, 0.0))
    used = []
    for i in range(201, 251):  # then a 0.8 m/s current setting east: the DVL reads it to starboard
        clock.t = 0.1 * i
        used.append(ekf.process(DvlFrame(clock.t, 0.0, 0.8)))
        ekf.process(AhrsFrame(clock.t, 0.0, 0.0))
    assert not used[0] and used[-1] and ekf.reanchored[Sensor.DVL] >= 1
    assert abs(ekf.x[CE] - 0.8) < 0.1 and abs(ekf.x[CN]) < 0.1


def _fixes_60_m_east(ekf: NavigationEkf, clock: Clock, heading_too: bool) -> list[bool]:
    ekf.initialise(0.0, 0.0, 0.0, 0.0, 0.0)
    ekf.process(DepthStateFrame(0.0, DepthState.SURFACED))
    lat, lon, _ = pymap3d.ned2geodetic(0.0, 60.0, 0.0, *ORIGIN, 0.0)
    used = []
    for i in range(1, 81):  # 8 s at the surface: AHRS at 10 Hz (or none), a fix a second
        clock.t = 0.1 * i
        if heading_too:
            ekf.process(AhrsFrame(clock.t, 0.0, 0.0))
        if i % 10 == 0:
            used.append(ekf.process(GpsFrame(clock.t, lat, lon, 2.0)))
    return used


def test_gps_fixes_gated_out_for_the_lockout_re_anchor_a_filter_that_has_lost_its_way(k: ModelCoefficients) -> None:
    ekf, clock = _ekf(k)
    used = _fixes_60_m_east(ekf, clock, heading_too=False)  # no AHRS: DEGRADED, it knows it is lost
    assert used[:2] == [False, False] and used[-1]
    assert ekf.reanchored[Sensor.GPS] == 1
    assert abs(ekf.x[Y] - 60.0) < 3.0


def test_a_healthy_filter_holds_out_against_fixes_that_all_jump(k: ModelCoefficients) -> None:
    ekf, clock = _ekf(k)
    used = _fixes_60_m_east(ekf, clock, heading_too=True)
    assert not any(used) and ekf.reanchored[Sensor.GPS] == 0
    assert abs(ekf.x[Y]) < 3.0


@pytest.mark.parametrize(
    "frame",
    [DvlFrame(0.5, math.nan, 0.0), AhrsFrame(0.5, math.inf, 0.0), GpsFrame(0.5, math.nan, 0.0, 2.0)],
    ids=["dvl", "ahrs", "gps"],
)
def test_non_finite_measurements_are_rejected(frame: object, k: ModelCoefficients) -> None:
    ekf, clock = _ekf(k)
    clock.t = 1.0
    x = ekf.x
    assert not ekf.process(frame)  # type: ignore[arg-type]
    assert sum(n for (s, why), n in ekf.rejected.items() if why == "non_finite") == 1
    np.testing.assert_array_equal(ekf.x, x)


def test_out_of_order_and_future_measurements_are_rejected_and_time_never_goes_back(k: ModelCoefficients) -> None:
    ekf, clock = _ekf(k)
    clock.t = 2.0
    assert ekf.process(DvlFrame(2.0, 1.5, 0.0))
    assert not ekf.process(DvlFrame(1.0, 1.5, 0.0))
    assert not ekf.process(DvlFrame(9.0, 1.5, 0.0))  # 7 s in the future of the clock
    assert ekf.rejected[(Sensor.DVL, "out_of_order")] == 1
    assert ekf.rejected[(Sensor.DVL, "future")] == 1
    assert ekf.t_s == 2.0
    ekf.predict_to(1.5)
    assert ekf.t_s == 2.0


def test_stale_dvl_drives_degraded_and_fresh_data_restores_ok(k: ModelCoefficients) -> None:
    ekf, clock = _ekf(k)
    for i in range(1, 11):
        clock.t = i * 0.5
        ekf.process(AhrsFrame(clock.t, 0.0, 0.0))
        ekf.process(DvlFrame(clock.t, 1.5, 0.0))
    assert ekf.health() is Health.OK
    for i in range(11, 30):  # the DVL goes quiet for 9.5 s
        clock.t = i * 0.5
        ekf.process(AhrsFrame(clock.t, 0.0, 0.0))
    assert ekf.health() is Health.DEGRADED
    ekf.process(DvlFrame(clock.t, 1.5, 0.0))
    assert ekf.health() is Health.OK


def test_large_position_uncertainty_drives_degraded(k: ModelCoefficients) -> None:
    ekf, clock = _ekf(k)
    ekf.initialise(0.0, 0.0, 0.0, 0.0, position_std_m=40.0)
    clock.t = 0.1
    ekf.process(AhrsFrame(0.1, 0.0, 0.0))
    ekf.process(DvlFrame(0.1, 0.0, 0.0))
    assert ekf.health() is Health.DEGRADED


def test_non_finite_covariance_drives_failed_and_a_gps_fix_recovers(k: ModelCoefficients) -> None:
    ekf, clock = _ekf(k)
    P = ekf.P
    P[3, 3] = math.nan
    ekf.restore(0.0, ekf.x, P)
    assert ekf.health() is Health.FAILED
    clock.t = 1.0
    assert not ekf.process(DvlFrame(1.0, 1.5, 0.0))  # ignored while failed
    ekf.process(AhrsFrame(1.0, 0.3, 0.0))
    lat, lon, _ = pymap3d.ned2geodetic(100.0, 40.0, 0.0, *ORIGIN, 0.0)
    assert ekf.process(GpsFrame(1.0, lat, lon, 2.0))
    assert ekf.health() is not Health.FAILED
    np.testing.assert_allclose(ekf.x[[X, Y]], [100.0, 40.0], atol=1e-6)
    assert ekf.x[PSI] == pytest.approx(0.3)


def test_estimate_and_position_sigma_follow_every_change_of_state(k: ModelCoefficients) -> None:
    """They are derived once per state (not per query): check they never go stale."""
    ekf, clock = _ekf(k)

    def sigma_of_P() -> float:
        P = ekf.P
        return math.sqrt((P[X, X] + P[Y, Y]) / 2.0)

    first = ekf.estimate()
    assert ekf.estimate() is first  # nothing changed: the same estimate
    assert first.position_std_m == ekf.position_std_m == pytest.approx(sigma_of_P(), rel=1e-15)
    clock.t = 0.1
    ekf.process(ActuatorFrame(0.1, 1500.0, 0.05))  # a prediction, then a new rudder angle
    moved = ekf.estimate()
    assert moved.t_s == 0.1 and moved.rudder_rad == 0.05 and moved.x_m > first.x_m
    assert moved.position_std_m == ekf.position_std_m == pytest.approx(sigma_of_P(), rel=1e-15)
    assert moved.position_std_m > first.position_std_m
    assert ekf.process(AhrsFrame(0.1, 0.01, 0.0))  # an update at the same time
    updated = ekf.estimate()
    assert updated is not moved and updated.psi_rad != moved.psi_rad
    x = ekf.x
    assert (updated.x_m, updated.y_m, updated.u_mps) == (x[X], x[Y], x[3])
    ekf.rudder_rad = -0.1  # set from outside: still seen
    assert ekf.estimate().rudder_rad == -0.1
    P = ekf.P
    P[X, X] = 1e4
    ekf.restore(0.1, ekf.x, P)
    assert ekf.estimate().position_std_m == ekf.position_std_m == pytest.approx(sigma_of_P(), rel=1e-15)


def test_an_indefinite_covariance_drives_failed(k: ModelCoefficients) -> None:
    ekf, _ = _ekf(k)
    P = ekf.P
    P[3, 4] = P[4, 3] = 10.0 * math.sqrt(P[3, 3] * P[4, 4])  # finite, symmetric, not positive definite
    ekf.restore(0.0, ekf.x, P)
    assert ekf.health() is Health.FAILED
    ekf.restore(0.0, ekf.x, np.eye(9))
    assert ekf.health() is not Health.FAILED


def test_initialises_from_the_first_gps_fix_and_heading(k: ModelCoefficients) -> None:
    clock = Clock()
    ekf = NavigationEkf(k, EkfConfig(origin_lat_deg=ORIGIN[0], origin_lon_deg=ORIGIN[1]), clock)
    assert ekf.health() is Health.UNINITIALISED
    assert not ekf.process(DvlFrame(0.0, 1.0, 0.0))
    ekf.process(AhrsFrame(0.0, 1.2, 0.0))
    lat, lon, _ = pymap3d.ned2geodetic(-20.0, 7.0, 0.0, *ORIGIN, 0.0)
    assert ekf.process(GpsFrame(0.0, lat, lon, 2.5))
    np.testing.assert_allclose(ekf.x[[X, Y, PSI]], [-20.0, 7.0, 1.2], atol=1e-6)


def _run(
    params_plant: VehicleParams,
    k_filter: ModelCoefficients,
    seconds: float,
    seed: int = 5,
) -> tuple[NavigationEkf, EmulatedVehicle, list[float]]:
    emu = EmulatedVehicle(
        params_plant,
        EmulatorConfig(*ORIGIN),
        World.empty(),
        CurrentField(0.15, -0.1),
        VehicleState(u_mps=1.5, rpm=1457.0),
        seed,
    )
    plant = emulated_plant(emu)
    ekf = launch_ekf(k_filter, *ORIGIN, (0.0, 0.0, 0.0), lambda: emu.t_s, speed_mps=1.5)
    nees = []
    for i in range(1, int(seconds * 10) + 1):
        t = i * 0.1
        rudder = 0.1 * math.sin(t / 20.0)  # a gentle weave: the current is seen from several headings
        plant.wire.send(ActuatorCommand(t, 1500.0, rudder))  # the board takes it before it advances to t
        take_frames(ekf, plant.step(t))
        if i % 10 == 0:
            s, x, P = emu.state, ekf.x, ekf.P
            e = np.array([s.x_m - x[0], s.y_m - x[1]])
            nees.append(float(e @ np.linalg.solve(P[:2, :2], e)))
    return ekf, emu, nees


def test_current_converges_on_a_run_with_known_current(k: ModelCoefficients) -> None:
    ekf, _, _ = _run(load_vehicle_params(), k, 180.0)
    c = ekf.x[6:8]
    assert math.hypot(c[0] - 0.15, c[1] + 0.1) < 0.03, f"current estimate {c}"


def test_filter_stays_consistent_when_the_plant_differs_by_10_percent(k: ModelCoefficients) -> None:
    nominal = load_vehicle_params()
    h = nominal.hydrodynamics
    changed = {name: 1.1 * getattr(h, name) for name in ("X_uu", "Y_vv", "N_rr", "Y_uv", "N_uv", "N_uu_delta")}
    plant = nominal.model_copy(update={"hydrodynamics": h.model_copy(update=changed)})
    _, _, nees = _run(plant, k, 300.0)
    # 2-D position NEES: its 99.9 % quantile is 13.8; allow the odd excursion, not a drift
    assert np.mean(np.array(nees) > 13.8) < 0.05, f"max NEES {max(nees):.1f}"


def test_same_seed_gives_the_same_trial() -> None:
    a = run_trial(7, leg_s=20.0)
    b = run_trial(7, leg_s=20.0)
    np.testing.assert_array_equal(a.nees, b.nees)
    assert a.gps_fix_error_m == b.gps_fix_error_m


def test_bench_ekf_quick_produces_every_key(tmp_path: object) -> None:
    import json

    from autonomy.cli import main

    out = f"{tmp_path}/ekf.json"
    assert main(["bench", "ekf", "--quick", "--json", out]) == 0
    with open(out, encoding="utf-8") as fh:
        data = json.load(fh)
    for key in (
        "nees_in_bounds_fraction",
        "current_error_mps_after_120s",
        "dr_error_percent_of_distance",
        "gps_fix_error_m",
        "step_us_p50",
        "step_us_p99",
        "rejected_outliers",
    ):
        assert key in data
    assert data["rejected_outliers"]["outliers"] == data["rejected_outliers"]["outliers_rejected"]


def test_discretised_process_noise_stays_positive_definite_for_stiff_dynamics(k: ModelCoefficients) -> None:
    from autonomy.estimation.process import discretise

    Qc = EkfConfig(origin_lat_deg=ORIGIN[0], origin_lon_deg=ORIGIN[1]).process_noise()
    for u in (0.2, 1.5, 2.5):
        x = STATE.copy()
        x[3] = u
        _, Qd = discretise(jacobian(x, 0.2, k, 600.0), Qc, 0.1)
        assert np.linalg.eigvalsh(Qd).min() > 0.0


def test_a_beacon_range_shrinks_the_uncertainty_along_its_line_of_sight(k: ModelCoefficients) -> None:
    ekf, clock = _ekf(k)
    ekf.initialise(0.0, 0.0, 0.0, 0.0, position_std_m=10.0)
    clock.t = 0.1
    before = ekf.P
    assert ekf.update_range(0.1, (100.0, 0.0), 100.0 + 0.15, 0.5)  # beacon due north
    after = ekf.P
    assert after[X, X] < 0.1 * before[X, X]  # north: along the line of sight
    assert after[Y, Y] > 0.9 * before[Y, Y]  # east: across it, barely touched
    assert not ekf.update_range(0.2, (100.0, 0.0), 160.0, 0.5)  # 60 m off: gated


def test_the_update_is_filterpys_bit_for_bit() -> None:
    """_kalman_update does ExtendedKalmanFilter.update's arithmetic: the same posterior, to the last bit."""
    from filterpy.kalman import ExtendedKalmanFilter

    from autonomy.estimation.ekf import _kalman_update

    rng = np.random.default_rng(5)
    for trial in range(200):
        m = 1 + trial % 2
        A = rng.normal(size=(9, 9))
        P = A @ A.T + np.eye(9)
        H = rng.normal(size=(m, 9))
        R = np.diag(rng.uniform(0.01, 1.0, m))
        y = rng.normal(size=(m, 1))
        x = rng.normal(size=(9, 1))
        f = ExtendedKalmanFilter(dim_x=9, dim_z=m)
        f.x, f.P = x.copy(), P.copy()
        f.update(y, lambda _x, H=H: H, lambda _x, m=m: np.zeros((m, 1)), R=R, residual=np.subtract)
        x_post, P_post = _kalman_update(x, P, H, y, R)
        assert np.array_equal(x_post, f.x) and np.array_equal(P_post, f.P)
