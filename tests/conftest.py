from __future__ import annotations

import pytest

from vehicle_model import ModelCoefficients, VehicleParams, load_vehicle_params


@pytest.fixture(scope="session")
def params() -> VehicleParams:
    return load_vehicle_params()


@pytest.fixture(scope="session")
def k(params: VehicleParams) -> ModelCoefficients:
    return params.coefficients


# Tests that run processes on the wall clock (daemons, emulators, MAVProxy, Zenoh peers, the fleet):
# under `pytest -n 2` they all go to one worker, one at a time, so two of them never compete for the
# same two cores while their deadlines run (the simulator's tests take the other worker).
_WALL_CLOCK_MODULES = frozenset(
    {
        "test_fleet",
        "test_daemon_run",
        "test_daemon_mavproxy",
        "test_mavproxy_interop",
        "test_emulate",
        "test_channel",
        "test_acoustic_zenoh",
        "test_bench_daemon",
        "test_truth_feed",
    }
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.module is not None and item.module.__name__.rsplit(".", 1)[-1] in _WALL_CLOCK_MODULES:
            item.add_marker(pytest.mark.xdist_group("wall-clock"))
