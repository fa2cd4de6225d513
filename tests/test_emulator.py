"""The emulated vehicle board: commands in, time-stamped frames out, deterministically."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bridge.errors import ConfigError
from bridge.records import (
    ActuatorCommand,
    ActuatorFrame,
    AhrsFrame,
    DepthState,
    DepthStateFrame,
    DvlFrame,
    GpsFrame,
    RangeFrame,
)
from vehicle_model import Circle, CurrentField, EmulatedVehicle, EmulatorConfig, VehicleParams, VehicleState, World

ORIGIN = (41.185, -8.706)


def _emulator(params: VehicleParams, seed: int = 1, **kw: float) -> EmulatedVehicle:
    cfg = EmulatorConfig(*ORIGIN, **kw)  # type: ignore[arg-type]
    world = World((Circle((40.0, 5.0), 8.0),))
    return EmulatedVehicle(params, cfg, world, CurrentField(0.1, 0.05), VehicleState(), seed)


def _drive(emu: EmulatedVehicle, until_s: float, rudder_rad: float = 0.05) -> list[object]:
    frames: list[object] = []
    t = 0.0
    while t < until_s:
        emu.apply(ActuatorCommand(t, 1500.0, rudder_rad))
        t += 0.25
        frames += emu.advance_to(t)
    return frames


def _changes(states: list[DepthState]) -> list[DepthState]:
    """The depth states as they changed, without the once-a-second repeats."""
    return [s for i, s in enumerate(states) if i == 0 or s is not states[i - 1]]


def test_same_seed_and_inputs_give_identical_frames(params: VehicleParams) -> None:
    a = _drive(_emulator(params, seed=3), 30.0)
    b = _drive(_emulator(params, seed=3), 30.0)
    assert a == b  # dataclass equality compares every float exactly


def test_another_seed_gives_other_noise(params: VehicleParams) -> None:
    a = _drive(_emulator(params, seed=3), 5.0)
    b = _drive(_emulator(params, seed=4), 5.0)
    assert a != b


def test_clock_granularity_does_not_change_the_run(params: VehicleParams) -> None:
    fine, coarse = _emulator(params), _emulator(params)
    fine.apply(ActuatorCommand(0.0, 1500.0, 0.1))
    coarse.apply(ActuatorCommand(0.0, 1500.0, 0.1))
    frames_fine = [f for i in range(1, 201) for f in fine.advance_to(i * 0.05)]
    frames_coarse = coarse.advance_to(10.0)
    assert frames_fine == frames_coarse


def test_frames_are_stamped_on_their_sensor_rates(params: VehicleParams) -> None:
    frames = _drive(_emulator(params), 10.0)
    dvl_t = [f.t_s for f in frames if isinstance(f, DvlFrame)]
    ahrs_t = [f.t_s for f in frames if isinstance(f, AhrsFrame)]
    np.testing.assert_allclose(np.diff(dvl_t), 0.5)
    np.testing.assert_allclose(np.diff(ahrs_t), 0.1)
    assert all(isinstance(f, (DvlFrame, AhrsFrame, ActuatorFrame, RangeFrame, DepthStateFrame)) for f in frames)


def test_the_depth_state_is_reported_once_a_second_unchanged(params: VehicleParams) -> None:
    frames = [f for f in _drive(_emulator(params), 10.0) if isinstance(f, DepthStateFrame)]
    np.testing.assert_allclose(np.diff([f.t_s for f in frames]), 1.0)
    assert {f.state for f in frames} == {DepthState.SUBMERGED}


@pytest.mark.parametrize("rate_hz", [0.0, -1.0, math.inf, math.nan])
def test_a_report_rate_that_is_no_rate_is_refused_naming_it(params: VehicleParams, rate_hz: float) -> None:
    with pytest.raises(ConfigError, match="depth_state rate"):
        _emulator(params, depth_report_hz=rate_hz)


def test_drifting_up_on_buoyancy_takes_the_slower_ascent_time(params: VehicleParams) -> None:
    emu = _emulator(params, surfacing_time_s=10.0, buoyant_ascent_time_s=40.0)
    emu.drift_up()
    frames = [f for f in emu.advance_to(50.0) if isinstance(f, DepthStateFrame)]
    surfaced = next(f for f in frames if f.state is DepthState.SURFACED)
    assert surfaced.t_s == pytest.approx(40.0)
    assert _changes([f.state for f in frames]) == [DepthState.SURFACING, DepthState.SURFACED]


def test_actuator_frames_report_actual_values_not_commands(params: VehicleParams) -> None:
    emu = _emulator(params)
    emu.apply(ActuatorCommand(0.0, 2000.0, math.radians(10.0)))
    frames = [f for f in emu.advance_to(0.5) if isinstance(f, ActuatorFrame)]
    assert 0.0 < frames[0].rpm < frames[-1].rpm < 2000.0
    assert 0.0 < frames[-1].rudder_rad < math.radians(10.0)


def test_gps_is_absent_while_submerged(params: VehicleParams) -> None:
    frames = _drive(_emulator(params), 20.0)
    assert not any(isinstance(f, GpsFrame) for f in frames)


def test_gps_appears_only_once_surfaced_after_the_surfacing_time(params: VehicleParams) -> None:
    emu = _emulator(params, surfacing_time_s=10.0)
    emu.request_surface()
    frames = emu.advance_to(30.0)
    states = [f for f in frames if isinstance(f, DepthStateFrame)]
    assert _changes([s.state for s in states]) == [DepthState.SURFACING, DepthState.SURFACED]
    assert next(s for s in states if s.state is DepthState.SURFACED).t_s == pytest.approx(10.0)
    gps_t = [f.t_s for f in frames if isinstance(f, GpsFrame)]
    assert gps_t[0] == pytest.approx(10.0) and len(gps_t) == 21


def test_diving_stops_gps_and_gates_the_acoustic_modem(params: VehicleParams) -> None:
    emu = _emulator(params, surfacing_time_s=0.0, diving_time_s=5.0)
    emu.request_surface()
    emu.advance_to(1.0)
    assert emu.gps_available and not emu.acoustic_available
    emu.request_dive()
    frames = emu.advance_to(10.0)
    assert not any(isinstance(f, GpsFrame) for f in frames)
    assert emu.depth_state is DepthState.SUBMERGED and emu.acoustic_available


def test_board_stops_the_propeller_when_commands_stop(params: VehicleParams) -> None:
    emu = _emulator(params, command_timeout_s=2.0)
    emu.apply(ActuatorCommand(0.0, 1500.0, 0.1))
    emu.advance_to(1.9)
    assert emu.state.rpm > 1000.0
    emu.advance_to(8.0)
    assert emu.state.rpm < 10.0 and abs(emu.state.rudder_rad) < 1e-3


def test_non_finite_commands_are_refused_and_counted(params: VehicleParams) -> None:
    emu = _emulator(params)
    assert emu.apply(ActuatorCommand(0.0, 1200.0, 0.0))
    assert not emu.apply(ActuatorCommand(0.1, math.nan, 0.0))
    emu.advance_to(5.0)
    assert emu.commands_rejected == 1
    assert emu.state.rpm == pytest.approx(1200.0, rel=1e-3)


def test_range_finder_sees_the_obstacle_ahead(params: VehicleParams) -> None:
    frames = _drive(_emulator(params), 4.0, rudder_rad=0.0)
    hits = [f for f in frames if isinstance(f, RangeFrame) and f.range_m is not None]
    assert hits, "the circle 32 m ahead was never seen"
    assert min(h.range_m for h in hits if h.range_m is not None) < 32.0


def test_sensor_rate_must_fit_the_physics_step(params: VehicleParams) -> None:
    from vehicle_model import DvlConfig

    with pytest.raises(ConfigError, match=r"dvl rate 3\.0 Hz is not a whole number of physics steps"):
        EmulatedVehicle(
            params,
            EmulatorConfig(*ORIGIN, dvl=DvlConfig(rate_hz=3.0)),
            World.empty(),
            CurrentField(),
            VehicleState(),
            0,
        )


def test_true_state_follows_the_integrator(params: VehicleParams) -> None:
    from vehicle_model import integrate

    emu = _emulator(params)
    emu.apply(ActuatorCommand(0.0, 1500.0, 0.1))
    emu.advance_to(5.0)
    ref = integrate(np.zeros(8), [1500.0, 0.1], 100, 0.05, params.coefficients, CurrentField(0.1, 0.05))
    np.testing.assert_array_equal(emu.state_array, ref.final)
