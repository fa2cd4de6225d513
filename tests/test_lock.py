"""The locked tree: what `.ci/check_lock.py` refuses before lint runs (the step that keeps a fresh clone green)."""

from __future__ import annotations

import importlib.util
import sys
import tomllib
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _checker() -> ModuleType:
    spec = importlib.util.spec_from_file_location("check_lock", ROOT / ".ci" / "check_lock.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["check_lock"] = module
    spec.loader.exec_module(module)
    return module


check = _checker()


def test_a_package_installed_but_not_locked_is_a_fault() -> None:
    faults = check.installed_faults({"numpy": "2.4.6", "rogue": "1.0"}, {"numpy": "2.4.6"})
    assert faults == ["rogue==1.0 is installed but not in the lock"]


def test_a_package_at_another_version_than_the_lock_is_a_fault() -> None:
    faults = check.installed_faults({"numpy": "2.4.6"}, {"numpy": "2.3.0"})
    assert faults == ["numpy is 2.4.6 in the venv, 2.3.0 in the lock"]


def test_the_project_itself_is_not_expected_in_the_lock() -> None:
    assert check.installed_faults({"rasauv": "0.1.0"}, {}) == []


def test_a_lock_that_breaks_a_pyproject_bound_is_a_fault() -> None:
    faults = check.requirement_faults(["mcap>=1.1,<1.7", "numpy>=1.26"], {"mcap": "1.7.0", "numpy": "2.4.6"})
    assert faults == ["mcap==1.7.0 in the lock does not satisfy pyproject's 'mcap>=1.1,<1.7'"]


def test_names_are_compared_canonically() -> None:
    pins = check.parse_lock("# a comment\nMAVProxy==1.8.75\npython_can==4.6.1\n")
    assert pins == {"mavproxy": "1.8.75", "python-can": "4.6.1"}


def test_a_lock_line_that_is_not_a_pin_is_refused_naming_it() -> None:
    with pytest.raises(ValueError, match=r"lock line 2: expected 'name==version', got 'numpy>=2'"):
        check.parse_lock("pip==26.3.1\nnumpy>=2\n")


def test_the_shipped_lock_satisfies_every_requirement_of_pyproject() -> None:
    pins = check.parse_lock((ROOT / "lock.txt").read_text("utf-8"))
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text("utf-8"))
    assert check.requirement_faults(check.pyproject_requirements(pyproject), pins) == []


@pytest.mark.parametrize("package", ["mcap", "pymavlink"])
def test_every_library_whose_internals_we_touch_has_an_upper_bound(package: str) -> None:
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text("utf-8"))
    (spec,) = [r for r in pyproject["project"]["dependencies"] if r.startswith(package)]
    assert "<" in spec, f"{package} is read through private state: bound it above ({spec!r})"


def test_python_is_bounded_above_for_the_json_encoder_we_build() -> None:
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text("utf-8"))
    assert "<" in pyproject["project"]["requires-python"]
