"""The files rasauv ships (``config/`` and the table specs ``tables/*.toml``), wherever it runs from.

A person edits and names them at the repository root (``rasauv sim
config/scenarios/turns.toml``), so that is where they live in the source tree.
A wheel carries the same two folders as package data inside this package,
``bridge/_shipped/config`` and ``bridge/_shipped/tables`` (``setup.py`` maps
them there), so the relative paths between them (a table spec's
``vehicle = "../config/vehicles/remus100.toml"``, an emulator config's
``scenario = "../scenarios/paper-fig6.toml"``) hold in both layouts.

Which layout is found through :func:`importlib.resources.files` of this
package: installed, the folder ``_shipped`` is in it; in a source checkout
(``pip install -e .`` or the tree on ``PYTHONPATH``) it is not, and the files
are the checkout's own, beside the package.  Either way the caller gets a
plain :class:`~pathlib.Path`, so the loaders, the checksums and a table
manifest's ``spec_file`` work unchanged.  A missing file is reported by the
loader that reads it, naming this path.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from bridge.errors import ConfigError

__all__ = ["in_installed_package", "shipped_file", "shipped_root"]

_INSTALLED_DIR = "_shipped"


def _package_dir() -> Path:
    here = resources.files(__package__ or "bridge")
    if not isinstance(here, Path):
        raise ConfigError(
            f"rasauv's package {here}: not a folder on the file system (imported from a zip?); "
            "its shipped config files need a normal install (pip install rasauv)"
        )
    return here


def shipped_root() -> Path:
    """The folder that holds ``config/`` and ``tables/``: the installed package's, else the checkout's root."""
    package = _package_dir()
    installed = package / _INSTALLED_DIR
    return installed if installed.is_dir() else package.parent


def shipped_file(*parts: str) -> Path:
    """A shipped file by its path from the repository root, e.g. ``shipped_file("config", "can", "rasauv.dbc")``."""
    return shipped_root().joinpath(*parts)


def in_installed_package(path: Path) -> bool:
    """True for a file inside an installed rasauv (site-packages): data to read, never a place to write."""
    installed = _package_dir() / _INSTALLED_DIR
    return installed.is_dir() and path.resolve().is_relative_to(installed.resolve())
