"""Where built tables go by default, and the builder's fingerprint that marks them stale."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import pytest

import autonomy.lookup.store as store
from autonomy.lookup.spec import DEFAULT_SPEC_FILE, TableSpec, load_spec
from autonomy.lookup.store import TABLES_ENV, builder_sha256, default_table_dir, source_fingerprint

SMALL = DEFAULT_SPEC_FILE.parent / "remus100-small.toml"

MODULE = '''"""A module docstring."""

RATE = 0.5  # a comment


class Grid:
    """A class docstring."""

    size: int = 3
    """An attribute docstring."""

    def scale(self, x: float) -> float:
        """A method docstring."""
        return RATE * x * self.size
'''


@pytest.fixture(scope="module")
def small() -> TableSpec:
    return load_spec(SMALL)


# ------------------------------------------------------------------ fingerprint


@pytest.mark.parametrize(
    ("what", "old", "new"),
    [
        ("a comment", "# a comment", "# another comment, longer"),
        ("a comment line", "RATE = 0.5", "# why the rate is 0.5\nRATE = 0.5"),
        ("blank lines", "\n\nclass Grid", "\n\n\n\nclass Grid"),
        ("formatting", "return RATE * x * self.size", "return (RATE*x\n                * self.size)"),
        ("the module docstring", '"""A module docstring."""', '"""Another docstring,\n\nof two paragraphs."""'),
        ("a class docstring", '"""A class docstring."""', "'''Reworded.'''"),
        ("an attribute docstring", '    """An attribute docstring."""\n', ""),
        ("a method docstring", '        """A method docstring."""\n', ""),
    ],
)
def test_a_harmless_edit_keeps_the_fingerprint(what: str, old: str, new: str) -> None:
    edited = MODULE.replace(old, new)
    assert edited != MODULE, what
    assert source_fingerprint(edited) == source_fingerprint(MODULE), what


@pytest.mark.parametrize(
    ("what", "old", "new"),
    [
        ("a constant", "RATE = 0.5", "RATE = 0.6"),
        ("a default", "size: int = 3", "size: int = 4"),
        ("an operator", "RATE * x * self.size", "RATE * x + self.size"),
        ("a name", "def scale(self, x", "def scaled(self, x"),
        ("an annotation", "x: float", "x: int"),
        ("a string that is not a docstring", "RATE = 0.5", 'RATE = 0.5\nUNIT = "m/s"'),
    ],
)
def test_a_code_change_changes_the_fingerprint(what: str, old: str, new: str) -> None:
    edited = MODULE.replace(old, new)
    assert edited != MODULE, what
    assert source_fingerprint(edited) != source_fingerprint(MODULE), what


def test_a_builder_module_keeps_its_fingerprint_through_a_comment_and_not_through_a_constant() -> None:
    source = resources.files("autonomy.lookup").joinpath("value.py").read_text(encoding="utf-8")
    commented = source.replace("\ndef ", "\n# a reviewer's note\ndef ", 1)
    assert commented != source
    assert source_fingerprint(commented) == source_fingerprint(source)
    changed = source.replace("1e-", "2e-", 1)
    assert changed != source
    assert source_fingerprint(changed) != source_fingerprint(source)


def test_the_builder_fingerprint_follows_the_code_of_its_modules(monkeypatch: pytest.MonkeyPatch) -> None:
    before = builder_sha256()
    real = store.source_fingerprint
    monkeypatch.setattr(
        store, "source_fingerprint", lambda text: real(text + "\nX = 1") if "def solve_value" in text else real(text)
    )
    assert builder_sha256() != before


# ------------------------------------------------------------------ default table directory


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
