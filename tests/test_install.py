"""An installed rasauv, not the checkout: a wheel in a fresh venv finds every file it ships.

How it is installed, offline and without the checkout leaking in:

- The wheel is built from a copy of the checkout (the build writes ``build/``
  and ``*.egg-info`` into its source tree) by ``pip wheel --no-deps
  --no-build-isolation``: the running venv's setuptools and ``wheel`` (the dev
  extra) build it, and nothing is downloaded.
- The venv is new (``python -m venv --without-pip``) and the wheel goes into it
  with the running venv's pip (``pip --python``), ``--no-deps --no-index``.
- Its dependencies (numpy, pydantic, zenoh, ...) are the running venv's: a
  ``.pth`` file appends that venv's site-packages to the new venv's path,
  after its own.  Python does not run the ``.pth`` files of an appended folder,
  so the running venv's editable install of a checkout stays off: the tests
  check that ``autonomy`` and every shipped file come from the new venv.
- Every command runs in ``tmp_path``, without PYTHONPATH, with HOME and
  XDG_DATA_HOME inside ``tmp_path``.

Building and installing take about 3 s, each command 1-2 s of imports, the
small table build 5 s: about 17 s in all.  :meth:`Installed.run` runs any
command of the venv, so the daemon's ``rasauv daemon --check CONFIG`` can be
tested here once it exists (``check=False`` to see it refuse a bad config).
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import textwrap
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from autonomy.lookup.store import builder_sha256

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
_NOT_SOURCE = shutil.ignore_patterns(".git", ".venv", "build", "dist", "runs", "*.egg-info", "__pycache__", ".*_cache")


def _source_only(directory: str, names: list[str]) -> set[str]:
    """What a wheel is not built from: VCS, venvs, caches, outputs, and the built tables beside the specs."""
    skipped = set(_NOT_SOURCE(directory, names))
    if Path(directory) == ROOT / "tables":
        skipped |= {name for name in names if (ROOT / "tables" / name).is_dir()}
    return skipped


@dataclass(frozen=True)
class Installed:
    """A venv with rasauv's wheel in it, and a place outside the checkout to run its commands."""

    venv: Path
    site_packages: Path
    home: Path

    def run(
        self, command: str, *args: str, env: Mapping[str, str] | None = None, check: bool = True
    ) -> subprocess.CompletedProcess[str]:
        """``command`` of the venv's ``bin/`` (``rasauv``, ``python``) in ``home``; ``check``: it must succeed."""
        environ = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON") and k != "RASAUV_TABLES"}
        environ |= {"HOME": str(self.home), "XDG_DATA_HOME": str(self.home / "xdg"), **(env or {})}
        done = subprocess.run(
            [str(self.venv / "bin" / command), *args],
            cwd=self.home,
            env=environ,
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )
        assert not check or done.returncode == 0, f"{command} {' '.join(args)} exited {done.returncode}:\n{done.stderr}"
        return done

    def python(self, script: str, env: Mapping[str, str] | None = None) -> Any:
        """Run a script with the venv's python; it prints one JSON value, returned here."""
        path = self.home / "script.py"
        path.write_text(textwrap.dedent(script), encoding="utf-8")
        return json.loads(self.run("python", str(path), env=env).stdout)

    @property
    def shipped(self) -> Path:
        return self.site_packages / "bridge" / "_shipped"


def _can_build_a_wheel_offline() -> bool:
    """setuptools and a bdist_wheel command (setuptools >= 70.1 has its own; older ones need ``wheel``)."""
    if importlib.util.find_spec("setuptools") is None:
        return False
    return importlib.util.find_spec("setuptools.command.bdist_wheel") is not None or (
        importlib.util.find_spec("wheel") is not None
    )


def _pip(*args: str, cwd: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, f"pip {' '.join(args)} exited {done.returncode}:\n{done.stdout}\n{done.stderr}"


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Installed:
    if not _can_build_a_wheel_offline():
        pytest.skip("building the wheel offline needs setuptools and wheel in this venv: pip install -e '.[dev]'")
    work = tmp_path_factory.mktemp("install")
    source = work / "source"
    shutil.copytree(ROOT, source, ignore=_source_only)
    _pip("wheel", "--no-deps", "--no-build-isolation", "--no-index", "--wheel-dir", str(work / "dist"), ".", cwd=source)
    (wheel,) = (work / "dist").glob("rasauv-*.whl")
    venv = work / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    _pip("--python", str(python), "install", "--no-deps", "--no-index", str(wheel), cwd=work)
    ours = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    Path(site, "_dependencies_of_the_test_venv.pth").write_text("\n".join(sorted(ours)) + "\n", encoding="utf-8")
    home = work / "home"
    home.mkdir()
    return Installed(venv, Path(site), home)


def test_the_installed_package_is_imported_not_the_checkout(installed: Installed) -> None:
    seen = installed.python(
        """
        import json, sys
        import autonomy, bridge, vehicle_model
        from bridge.shipped import shipped_root
        print(json.dumps({"modules": [autonomy.__file__, bridge.__file__, vehicle_model.__file__],
                          "root": str(shipped_root()), "path": sys.path}))
        """
    )
    for module in seen["modules"]:
        assert Path(module).is_relative_to(installed.site_packages), module
    assert Path(seen["root"]) == installed.shipped
    assert not any(Path(p).resolve() == ROOT for p in seen["path"] if p), "the checkout is on the installed sys.path"


def test_the_wheel_ships_every_config_file_and_table_spec(installed: Installed) -> None:
    in_checkout = {p.relative_to(ROOT) for p in ROOT.joinpath("config").rglob("*") if p.is_file()}
    in_checkout |= {p.relative_to(ROOT) for p in (*ROOT.glob("tables/*.toml"), ROOT / "tables" / "README.md")}
    shipped = {p.relative_to(installed.shipped) for p in installed.shipped.rglob("*") if p.is_file()}
    assert shipped == in_checkout


def test_the_installed_defaults_load_from_anywhere(installed: Installed) -> None:
    loaded = installed.python(
        """
        import json
        from autonomy.control.config import DEFAULT_CONTROLLERS_FILE, DEFAULT_SETTINGS, load_controller_settings
        from autonomy.emulate import EXAMPLE_EMULATE_CONFIG, load_emulate_config
        from autonomy.lookup.spec import DEFAULT_SPEC_FILE, load_spec
        from autonomy.lookup.store import builder_sha256
        from autonomy.scenario import DEFAULT_SCENARIO_FILE, load_scenario
        from bridge.acoustic.transport import DEFAULT_ZENOH_CONFIG, zenoh_config
        from bridge.can.codec import DEFAULT_DBC, CanCodec
        from vehicle_model.params import DEFAULT_VEHICLE_FILE, load_vehicle_params

        spec = load_spec()
        emulate, base = load_emulate_config(EXAMPLE_EMULATE_CONFIG)
        zenoh_config(config_file=DEFAULT_ZENOH_CONFIG)
        print(json.dumps({
            "files": [str(p) for p in (DEFAULT_VEHICLE_FILE, DEFAULT_SPEC_FILE, spec.vehicle_path,
                       DEFAULT_SCENARIO_FILE, DEFAULT_DBC, DEFAULT_CONTROLLERS_FILE, DEFAULT_ZENOH_CONFIG,
                       EXAMPLE_EMULATE_CONFIG)],
            "mass_kg": load_vehicle_params().rigid_body.mass_kg,
            "spec": spec.name,
            "scenario": load_scenario().name,
            "emulated_scenario": load_scenario(base / emulate.scenario).name,
            "can_messages": len(CanCodec.load().message_names),
            "controllers_are_the_defaults": load_controller_settings() == DEFAULT_SETTINGS,
            "builder_sha256": builder_sha256(),
        }))
        """
    )
    for file in loaded["files"]:
        assert Path(file).is_relative_to(installed.shipped), file
    assert loaded["mass_kg"] > 0
    assert loaded["spec"] == "remus100"
    assert loaded["scenario"] == loaded["emulated_scenario"] == "paper-fig6"
    assert loaded["can_messages"] > 0
    assert loaded["controllers_are_the_defaults"]
    # the installed builder is the checkout's: tables built in one open in the other
    assert loaded["builder_sha256"] == builder_sha256()


@pytest.mark.parametrize("command", [("tables", "--help"), ("tables", "build", "--help"), ("sim", "--help")])
def test_the_installed_command_answers(installed: Installed, command: tuple[str, ...]) -> None:
    assert "usage: rasauv" in installed.run("rasauv", *command).stdout


def test_missing_installed_tables_say_which_command_builds_them_where(installed: Installed) -> None:
    message = installed.python(
        """
        import json
        from autonomy.bench.tables import SMALL_SPEC_FILE
        from autonomy.lookup.store import TableError
        from autonomy.lookup.tables import LookupTables
        try:
            LookupTables.open(spec=SMALL_SPEC_FILE)
        except TableError as exc:
            print(json.dumps(str(exc)))
        """
    )
    spec = installed.shipped / "tables" / "remus100-small.toml"
    out = installed.home / "xdg" / "rasauv" / "tables" / "remus100-small"
    assert f"build the tables with: rasauv tables build {spec} --out {out}" in message


def test_tables_built_into_rasauv_tables_open_through_the_normal_path(installed: Installed) -> None:
    env = {"RASAUV_TABLES": str(installed.home / "tables")}
    spec = installed.shipped / "tables" / "remus100-small.toml"
    built = installed.run("rasauv", "tables", "build", str(spec), "--jobs", "1", "--quiet", env=env)
    assert f"built {installed.home / 'tables' / 'remus100-small'}" in built.stdout
    opened = installed.python(
        """
        import json
        from autonomy.bench.tables import SMALL_SPEC_FILE
        from autonomy.lookup.tables import LookupTables
        tables = LookupTables.open(spec=SMALL_SPEC_FILE)
        print(json.dumps({"directory": str(tables.directory), "candidates": tables.n_candidates}))
        """,
        env=env,
    )
    assert Path(opened["directory"]) == installed.home / "tables" / "remus100-small"
    assert opened["candidates"] == 81
