"""The shipped files in a checkout: the repository's own, under their user-facing paths.

The installed package is tested in ``tests/test_install.py``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from autonomy.control.config import DEFAULT_CONTROLLERS_FILE
from autonomy.emulate import EXAMPLE_EMULATE_CONFIG
from autonomy.lookup.spec import DEFAULT_SPEC_FILE
from autonomy.scenario import DEFAULT_SCENARIO_FILE
from bridge.acoustic.transport import DEFAULT_ZENOH_CONFIG
from bridge.can.codec import DEFAULT_DBC
from bridge.shipped import in_installed_package, shipped_file, shipped_root
from vehicle_model.params import DEFAULT_VEHICLE_FILE

ROOT = Path(__file__).resolve().parents[1]


def test_a_checkout_ships_its_root_folders() -> None:
    assert shipped_root() == ROOT
    assert shipped_file("config", "vehicles", "remus100.toml") == ROOT / "config/vehicles/remus100.toml"


@pytest.mark.parametrize(
    ("default", "relative"),
    [
        (DEFAULT_VEHICLE_FILE, "config/vehicles/remus100.toml"),
        (DEFAULT_SPEC_FILE, "tables/remus100.toml"),
        (DEFAULT_SCENARIO_FILE, "config/scenarios/paper-fig6.toml"),
        (DEFAULT_DBC, "config/can/rasauv.dbc"),
        (DEFAULT_CONTROLLERS_FILE, "config/controllers.toml"),
        (DEFAULT_ZENOH_CONFIG, "config/zenoh/peer.json5"),
        (EXAMPLE_EMULATE_CONFIG, "config/emulate/vehicle-1.toml"),
    ],
)
def test_every_default_file_is_the_checkouts_own(default: Path, relative: str) -> None:
    assert default == ROOT / relative
    assert default.is_file()


def test_a_checkouts_files_are_not_an_installed_package() -> None:
    assert not in_installed_package(DEFAULT_SPEC_FILE)
