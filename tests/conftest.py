from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from autonomy.control.config import DEFAULT_SETTINGS
from autonomy.daemon.config import load_daemon_config
from autonomy.daemon.mission import load_mission
from autonomy.lookup.tables import LookupTables
from autonomy.vehicle import VehicleLoop
from bridge.acoustic.codec import FrameCodec
from bridge.acoustic.mac import TdmaSchedule
from bridge.acoustic.modem import AcousticModem
from bridge.acoustic.transport import MemoryAcousticTransport
from bridge.mavlink.board import MavlinkBoardWire
from bridge.transport import memory_pair
from vehicle_model import ModelCoefficients, VehicleParams, load_vehicle_params
from vehicle_model.board import actuator_limits

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def params() -> VehicleParams:
    return load_vehicle_params()


@pytest.fixture(scope="session")
def k(params: VehicleParams) -> ModelCoefficients:
    return params.coefficients


@pytest.fixture(scope="session")
def remus_tables() -> LookupTables:
    return LookupTables.open(ROOT / "tables" / "remus100")


@pytest.fixture
def make_loop(remus_tables: LookupTables, params: VehicleParams) -> Callable[..., VehicleLoop]:
    """Vehicle 2 of the shipped daemon config, in a fleet of three, on memory wires; ``VehicleSetup`` fields by keyword.

    For the tests of one of the loop's rules by itself, without a whole tick round it, and of a
    restart (``epoch_s``: the TDMA epoch on the loop's clock).
    """

    def make(epoch_s: float = 0.0, **setup_fields: Any) -> VehicleLoop:
        mission = load_mission(load_daemon_config(ROOT / "config" / "daemon" / "vehicle-2.toml"))
        setup = mission.setup(2, (1, 2, 3), params, remus_tables, DEFAULT_SETTINGS, 80.0)
        setup = dataclasses.replace(setup, **setup_fields)
        board = MavlinkBoardWire(memory_pair()[0], 2, actuator_limits(params.coefficients), lambda: 0.0)
        schedule = TdmaSchedule.for_fleet((1, 2, 3), epoch_s=epoch_s)
        return VehicleLoop(setup, board, AcousticModem(2, MemoryAcousticTransport(2), schedule, FrameCodec(32)))

    return make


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
