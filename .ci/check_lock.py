"""Fail when the running venv is not the locked tree, or the lock breaks pyproject's bounds.

Main went red on a fresh clone because nothing was pinned: a new numpy's
stubs broke mypy before any test ran, on a machine that had changed nothing.
`make` installs with ``pip install -c lock.txt``; this check is what makes
that hold.  It fails, naming each package, when

- a distribution in the venv is not in ``lock.txt`` (something was installed
  unpinned: a new dependency that was not locked, or a hand install);
- a distribution's version is not the locked one (an install that bypassed
  the constraints);
- a locked version does not satisfy a requirement of ``pyproject.toml`` (a
  bound was added or tightened and the lock was not re-made).

A locked package that is not installed is fine: ``make run`` installs fewer
extras than ``make test``.  Run with the venv's python: ``python
.ci/check_lock.py [lock.txt] [pyproject.toml]``; exit 0 when all holds, 1
with one line per fault otherwise.
"""

from __future__ import annotations

import sys
import tomllib
from collections.abc import Iterable, Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

PROJECT = "rasauv"


def parse_lock(text: str) -> dict[str, str]:
    """``name==version`` lines (comments and blanks skipped) as {canonical name: version}."""
    pins: dict[str, str] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition("==")
        if not sep or not name.strip() or not version.strip():
            raise ValueError(f"lock line {number}: expected 'name==version', got {raw!r}")
        pins[canonicalize_name(name.strip())] = version.strip()
    return pins


def installed_faults(installed: Mapping[str, str], pins: Mapping[str, str]) -> list[str]:
    """What in the venv is unlocked or at another version than the lock's."""
    faults = []
    for name, version in sorted(installed.items()):
        if name == PROJECT:
            continue
        locked = pins.get(name)
        if locked is None:
            faults.append(f"{name}=={version} is installed but not in the lock")
        elif locked != version:
            faults.append(f"{name} is {version} in the venv, {locked} in the lock")
    return faults


def requirement_faults(requirements: Iterable[str], pins: Mapping[str, str]) -> list[str]:
    """Each of pyproject's requirements that the locked version does not satisfy."""
    faults = []
    for text in requirements:
        req = Requirement(text)
        name = canonicalize_name(req.name)
        if name == PROJECT:  # the dev extra names the test extra
            continue
        locked = pins.get(name)
        if locked is None:
            faults.append(f"{req.name} is required ({text!r}) but not in the lock")
        elif req.specifier and not req.specifier.contains(locked, prereleases=True):
            faults.append(f"{req.name}=={locked} in the lock does not satisfy pyproject's {text!r}")
    return faults


def pyproject_requirements(pyproject: Mapping[str, Any]) -> list[str]:
    """The dependencies and every extra's, as written in ``[project]`` and ``[build-system]``."""
    project = pyproject["project"]
    reqs = [*project.get("dependencies", []), *pyproject.get("build-system", {}).get("requires", [])]
    for extra in project.get("optional-dependencies", {}).values():
        reqs.extend(extra)
    return reqs


def _installed() -> dict[str, str]:
    return {canonicalize_name(d.metadata["Name"]): d.version for d in metadata.distributions()}


def main(argv: list[str]) -> int:
    root = Path(__file__).resolve().parents[1]
    lock = Path(argv[0]) if argv else root / "lock.txt"
    pyproject = Path(argv[1]) if len(argv) > 1 else root / "pyproject.toml"
    pins = parse_lock(lock.read_text(encoding="utf-8"))
    faults = installed_faults(_installed(), pins)
    faults += requirement_faults(pyproject_requirements(tomllib.loads(pyproject.read_text("utf-8"))), pins)
    for fault in faults:
        print(f"{lock.name}: {fault}", file=sys.stderr)
    if faults:
        print("fix: `make lock` re-resolves and re-freezes the lock (then `make test`)", file=sys.stderr)
        return 1
    print(f"{lock.name}: the venv is the locked tree ({len(pins)} pins)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
