"""Where built tables go by default."""

from __future__ import annotations

from pathlib import Path

import pytest

import autonomy.lookup.store as store
from autonomy.lookup.spec import DEFAULT_SPEC_FILE, TableSpec, load_spec
from autonomy.lookup.store import TABLES_ENV, default_table_dir

SMALL = DEFAULT_SPEC_FILE.parent / "remus100-small.toml"


@pytest.fixture(scope="module")
def small() -> TableSpec:
    return load_spec(SMALL)


def test_rasauv_tables_names_the_folder_of_every_specs_tables(small: TableSpec, tmp_path: Path) -> None:
    assert default_table_dir(small, {TABLES_ENV: str(tmp_path)}) == tmp_path / "remus100-small"


def test_a_checkout_builds_its_tables_beside_the_spec(small: TableSpec) -> None:
    assert default_table_dir(small, {}) == SMALL.parent / "remus100-small"


def test_an_installed_spec_builds_into_the_users_data_folder(
    small: TableSpec, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setattr(store, "in_installed_package", lambda path: True)  # as if SMALL were in site-packages
    assert default_table_dir(small, {"HOME": str(tmp_path)}) == tmp_path / ".local/share/rasauv/tables/remus100-small"
    assert default_table_dir(small, {"XDG_DATA_HOME": str(tmp_path)}) == tmp_path / "rasauv/tables/remus100-small"
    assert default_table_dir(small, {TABLES_ENV: "/var/lib/rasauv/tables"}) == Path(
        "/var/lib/rasauv/tables/remus100-small"
    )
