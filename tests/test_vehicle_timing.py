"""Where a tick goes: each stage's time, and which stage a late tick is charged to."""

from __future__ import annotations

import pytest

from autonomy.vehicle.timing import STAGES, StageTimes, charge_overrun, merged_figures


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _tick(timer: StageTimes, clock: Clock, **ms: float) -> None:
    lap = timer.begin()
    for stage, took in ms.items():
        clock.t += took / 1e3
        lap = timer.lap(stage, lap)
    timer.end()


def test_a_stage_run_twice_in_a_tick_is_one_sample_of_their_sum() -> None:
    clock = Clock()
    timer = StageTimes(clock)
    lap = timer.begin()
    clock.t += 0.002
    lap = timer.lap("wires", lap)
    clock.t += 0.010
    lap = timer.lap("controller", lap)
    clock.t += 0.001
    timer.lap("wires", lap)
    timer.end()
    f = timer.figures()
    assert f["wires"]["ticks"] == 1 and f["wires"]["max_ms"] == pytest.approx(3.0)
    assert f["controller"]["mean_ms"] == pytest.approx(10.0)


def test_the_figures_are_mean_p99_and_max_over_the_ticks_of_each_stage_it_timed() -> None:
    clock = Clock()
    timer = StageTimes(clock)
    for i in range(100):
        _tick(timer, clock, ekf=1.0, controller=50.0 if i == 99 else 2.0)
    f = timer.figures()
    assert set(f) == {"ekf", "controller"}, "stages never timed are left out"
    assert f["controller"]["ticks"] == 100 and f["controller"]["max_ms"] == pytest.approx(50.0)
    assert f["controller"]["mean_ms"] == pytest.approx(2.48)
    assert 2.0 < f["controller"]["p99_ms"] < 50.0


def test_a_late_tick_is_charged_to_the_stage_that_took_longest_in_it_over_every_timer() -> None:
    clock = Clock()
    loop, daemon = StageTimes(clock), StageTimes(clock)
    _tick(loop, clock, ekf=3.0, controller=12.0)
    _tick(daemon, clock, gcs=30.0, persist=1.0)
    assert charge_overrun(loop, daemon) == "gcs"
    _tick(loop, clock, controller=40.0)
    _tick(daemon, clock, gcs=1.0)
    assert charge_overrun(loop, daemon) == "controller"
    merged = merged_figures(loop, daemon)
    assert list(merged) == [s for s in STAGES if s in merged]
    assert merged["gcs"]["overruns"] == 1 and merged["controller"]["overruns"] == 1 and merged["ekf"]["overruns"] == 0


def test_nothing_timed_charges_nothing() -> None:
    assert charge_overrun(StageTimes()) is None
