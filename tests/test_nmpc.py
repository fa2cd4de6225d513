"""The CasADi/IPOPT baseline: tracking, its terminal cost, its input handling and its clock."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

pytest.importorskip("casadi")

from autonomy.bench.tables import SMALL_SPEC_FILE
from autonomy.control.baselines.nmpc import Nmpc
from autonomy.control.config import DEFAULT_SETTINGS, NmpcConfig
from autonomy.control.types import ControllerName, ControlStatus, DecisionReason, LegReference, LoiterReference
from autonomy.lookup.near_field import discount_rate_per_s, tracking_cost_to_go
from autonomy.lookup.tables import LookupTables, ensure_tables
from autonomy.records import Estimate
from vehicle_model import ModelCoefficients, integrate
from vehicle_model.state import PSI, RUDDER, R, U, V, X, Y

SHORT_QUADRATIC = NmpcConfig(segments=2, terminal="quadratic")
"""A 4 s horizon with the quadratic terminal: the cheapest solver to build, for the tests of the step's plumbing."""


@pytest.fixture(scope="module")
def tables(tmp_path_factory: pytest.TempPathFactory) -> LookupTables:
    return ensure_tables(SMALL_SPEC_FILE, tmp_path_factory.mktemp("t") / "t", jobs=1, progress=False)


def _leg(t_s: float) -> LegReference:
    """Due north from the origin, the reference point at 1.5 m/s from the origin at t = 0."""
    return LegReference((0.0, 0.0), (2000.0, 0.0), along_m=1.5 * t_s, t_s=t_s, speed_mps=1.5)


def _est(t_s: float = 0.0, y_m: float = 3.0, current_ne_mps: tuple[float, float] = (0.0, 0.0)) -> Estimate:
    return Estimate(t_s, 1.5 * t_s, y_m, 0.0, 1.5, 0.0, 0.0, 0.0, current_ne_mps)


def _fly(ctl: Nmpc, k: ModelCoefficients, seconds: float, start_y_m: float = 10.0) -> np.ndarray:
    """Cross-track error (m) every 0.1 s: the plant at 0.05 s, the controller at 10 Hz."""
    x = np.zeros(8)
    x[Y], x[U], x[6] = start_y_m, 1.5, 1457.0
    ys = []
    for i in range(round(seconds / 0.1)):
        t = i * 0.1
        est = Estimate(t, x[X], x[Y], x[PSI], x[U], x[V], x[R], x[RUDDER])
        d = ctl.step(est, _leg(t))
        x = integrate(x, [d.rpm, d.rudder_rad], 2, 0.05, k, t0_s=t).final
        ys.append(x[Y])
    return np.array(ys)


@pytest.mark.slow
@pytest.mark.parametrize("name", [ControllerName.NMPC, ControllerName.NMPC_LONG])
def test_nmpc_converges_onto_the_line_from_10_m_off(
    name: ControllerName, tables: LookupTables, k: ModelCoefficients
) -> None:
    ctl = Nmpc(tables, k, getattr(DEFAULT_SETTINGS, name.value), name=name)
    ys = _fly(ctl, k, 40.0)
    assert np.abs(ys[-100:]).max() < 0.5, f"still {np.abs(ys[-100:]).max():.2f} m off in the last 10 s"


def test_solves_first_then_every_segment_and_holds_in_between(tables: LookupTables, k: ModelCoefficients) -> None:
    ctl = Nmpc(tables, k, SHORT_QUADRATIC)
    reasons = [ctl.step(_est(t), _leg(t)).reason for t in (0.0, 0.1, 1.9, 2.0, 2.1)]
    assert reasons == [
        DecisionReason.FIRST,
        DecisionReason.HELD,
        DecisionReason.HELD,
        DecisionReason.PERIOD,
        DecisionReason.HELD,
    ]


class _NoTables:
    """Stands in for the value tables: any read of them fails the test."""

    def __getattr__(self, name: str) -> Any:
        raise AssertionError(f"the quadratic terminal read the tables ({name})")


def test_quadratic_terminal_is_the_models_cost_to_go_at_the_water_speed(
    tables: LookupTables, k: ModelCoefficients, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(tables, "straight_values", _NoTables())
    ctl = Nmpc(tables, k, SHORT_QUADRATIC)
    # 1.5 m/s north over ground against 0.3 m/s north and 0.5 m/s east: U_w = |(1.2, 0.5)| = 1.3 m/s
    d = ctl.step(_est(current_ne_mps=(0.3, 0.5)), _leg(0.0))
    assert d.status is ControlStatus.OK
    assert d.speed_mps == pytest.approx(1.3) and not d.speed_clamped
    spec = tables.spec
    q_along, q_cross, q_heading = spec.cost.q
    expected = tracking_cost_to_go(
        k,
        1.3,
        (q_along, q_cross, q_heading),
        (spec.cost.r[0], spec.cost.r[1]),
        discount_rate_per_s(spec.value.straight.discount, spec.horizon.delta_s),
    )
    np.testing.assert_allclose(ctl.quadratic_terminal(d.speed_mps), expected, rtol=1e-12)


def test_loiter_reference_is_bad_input_and_holds_the_previous_command(
    tables: LookupTables, k: ModelCoefficients
) -> None:
    ctl = Nmpc(tables, k, SHORT_QUADRATIC)
    solved = ctl.step(_est(0.0), _leg(0.0))
    loiter = ctl.step(_est(2.0), LoiterReference((0.0, 0.0)))
    assert loiter.status is ControlStatus.BAD_INPUT and not loiter.relooked
    assert (loiter.rpm, loiter.rudder_rad) == (solved.rpm, solved.rudder_rad)


class _FakeClock:
    """A timer that returns the given readings in turn (s)."""

    def __init__(self, readings: list[float]) -> None:
        self._readings: Iterator[float] = iter(readings)

    def __call__(self) -> float:
        return next(self._readings)


def test_compute_ms_is_measured_by_the_injected_timer(tables: LookupTables, k: ModelCoefficients) -> None:
    ctl = Nmpc(tables, k, SHORT_QUADRATIC, timer=_FakeClock([10.0, 10.25, 11.0, 11.125]))
    solved = ctl.step(_est(0.0), _leg(0.0))
    held = ctl.step(_est(0.1), _leg(0.1))
    assert solved.relooked and solved.compute_ms == 250.0
    assert not held.relooked and held.compute_ms == 125.0
