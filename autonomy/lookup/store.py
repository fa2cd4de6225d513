"""A built table on disk: a directory of plain ``.npy`` arrays and a manifest.

``manifest.json`` records what the arrays were built from (the spec, the
SHA-256 of the spec file and of the vehicle parameter file), the table-format
and package versions, the build time, the sizes, the build's figures and the
SHA-256 of every array file; ``manifest_sha256`` covers the manifest itself
(its canonical JSON without that key), so no figure in it can be edited
unseen either.  :func:`open_table_dir` checks all of it before
it memory-maps a single array, and refuses, naming the file and saying how to
rebuild, a table that is missing, truncated, altered, newer than this code, or
built from another spec, another vehicle or another version of the builder's
code.  Never a silent wrong answer.
"""

from __future__ import annotations

import ast
import datetime as _dt
import hashlib
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import metadata, resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from autonomy.lookup.spec import TableSpec, file_sha256
from bridge.errors import RasauvError
from bridge.shipped import in_installed_package
from bridge.tomlconfig import format_validation_error

__all__ = [
    "FORMAT_VERSION",
    "MANIFEST",
    "TABLES_ENV",
    "StaleTableError",
    "StoredTable",
    "TableError",
    "builder_sha256",
    "canonical_sha256",
    "check_output_dir",
    "default_table_dir",
    "open_table_dir",
    "read_manifest",
    "source_fingerprint",
    "write_table_dir",
]

FORMAT_VERSION = 3  # 3: the manifest's own checksum
MANIFEST = "manifest.json"
TABLES_ENV = "RASAUV_TABLES"
"""The environment variable naming the folder of built tables (one ``<name>/`` per spec) of an install."""


class TableError(RasauvError, ValueError):
    """A built table that must not be used; the message says why and how to rebuild."""


class StaleTableError(TableError):
    """An intact table built from another spec, vehicle file or builder: rebuilding fixes it."""


# The code whose numerics the arrays depend on: a change to any of these changes the
# tables' bits even when the spec and the vehicle file do not change.
_BUILDER_MODULES = (
    "bridge.angles",
    "vehicle_model.current",
    "vehicle_model.dynamics",
    "vehicle_model.integrate",
    "vehicle_model.manoeuvres",
    "vehicle_model.params",
    "vehicle_model.state",
    "vehicle_model.trim",
    "autonomy.lookup.attainable",
    "autonomy.lookup.bins",
    "autonomy.lookup.build",
    "autonomy.lookup.interpolate",
    "autonomy.lookup.near_field",
    "autonomy.lookup.proposition2",
    "autonomy.lookup.spec",
    "autonomy.lookup.value",
)


def _canonical(node: object) -> object:
    """A syntax tree as nested tuples: node type and fields, no positions, empty fields left out.

    Left out rather than kept empty, so that a field a later Python adds to a
    node (``type_params`` in 3.12) changes nothing for code that does not use
    it: the builder's modules give the same fingerprint on 3.11, 3.12 and 3.13,
    so tables built with one Python open with another.
    """
    if isinstance(node, ast.AST):
        fields = ((name, _canonical(getattr(node, name, None))) for name in node._fields)
        return (type(node).__name__, tuple((name, value) for name, value in fields if value not in (None, ())))
    if isinstance(node, list):
        return tuple(_canonical(item) for item in node if not _is_bare_string(item))
    return node  # a constant, an identifier or an operator's name


def _is_bare_string(statement: object) -> bool:
    """A statement that is only a string literal: a docstring (of a module, class, function or attribute)."""
    return (
        isinstance(statement, ast.Expr)
        and isinstance(statement.value, ast.Constant)
        and isinstance(statement.value.value, str)
    )


def source_fingerprint(source: str) -> str:
    """SHA-256 of a module's code as Python parses it: comments, layout and docstrings do not count.

    A table depends on what the builder computes, not on how its source is
    written: hashing the raw bytes made a comment edit mark every vehicle's
    tables stale.  The hash is of the syntax tree (:func:`_canonical`), without
    line numbers and without the statements that are bare strings, which do
    nothing; any change of a name, a constant or an operator changes it.
    """
    return hashlib.sha256(repr(_canonical(ast.parse(source))).encode("utf-8")).hexdigest()


def builder_sha256() -> str:
    """One fingerprint over the table builder's modules, in a fixed order.

    The sources are read through :mod:`importlib.resources`, from wherever the
    modules are imported from: a checkout or an installed wheel.
    """
    h = hashlib.sha256()
    for module in _BUILDER_MODULES:
        package, _, name = module.rpartition(".")
        source = resources.files(package).joinpath(f"{name}.py").read_text(encoding="utf-8")
        h.update(f"{module}:{source_fingerprint(source)}\n".encode())
    return h.hexdigest()


def _package_version() -> str:
    try:
        return metadata.version("rasauv")
    except metadata.PackageNotFoundError:
        return "unknown"


def _rebuild_hint(spec_path: Path | str, directory: Path) -> str:
    return f"rebuild it with: rasauv tables build {spec_path} --out {directory}"


def default_table_dir(spec: TableSpec, environ: Mapping[str, str] | None = None) -> Path:
    """Where the tables of ``spec`` are built, and looked for, when no directory is given.

    The first that applies (``environ`` defaults to the process's):

    1. ``$RASAUV_TABLES/<name>`` when RASAUV_TABLES is set: a vehicle's
       ``/var/lib/rasauv/tables``, or any folder the tables were copied to;
    2. ``<name>/`` beside the spec: a checkout's ``tables/remus100/``, or
       beside a spec file of one's own;
    3. for a spec shipped inside an installed rasauv (site-packages is not
       written to): ``$XDG_DATA_HOME/rasauv/tables/<name>``, by default
       ``~/.local/share/rasauv/tables/<name>``.
    """
    env = os.environ if environ is None else environ
    if env.get(TABLES_ENV):
        return Path(env[TABLES_ENV]).expanduser() / spec.name
    if not in_installed_package(spec.path):
        return spec.path.parent / spec.name
    data_home = (
        Path(env["XDG_DATA_HOME"])
        if env.get("XDG_DATA_HOME")
        else Path(env.get("HOME") or Path.home()) / ".local" / "share"
    )
    return data_home / "rasauv" / "tables" / spec.name


def canonical_sha256(manifest: Mapping[str, Any]) -> str:
    """SHA-256 of a manifest's canonical JSON (sorted keys, no spaces), ``manifest_sha256`` left out.

    Canonical, so an edit that changes no value (indentation, key order) changes nothing.
    """
    body = {k: v for k, v in manifest.items() if k != "manifest_sha256"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def check_output_dir(directory: Path) -> None:
    """Refuse to build into a path that is not a directory we may fill."""
    if directory.exists() and not directory.is_dir():
        raise TableError(f"{directory}: exists and is not a directory; give --out a directory to write the tables to")


def write_table_dir(
    directory: Path, spec: TableSpec, arrays: Mapping[str, NDArray[Any]], figures: Mapping[str, Any]
) -> dict[str, Any]:
    """Write arrays and manifest; the manifest goes last, so a half-written table has none."""
    check_output_dir(directory)
    directory.mkdir(parents=True, exist_ok=True)
    (directory / MANIFEST).unlink(missing_ok=True)
    entries: dict[str, Any] = {}
    for name, arr in arrays.items():
        path = directory / f"{name}.npy"
        np.save(path, np.ascontiguousarray(arr), allow_pickle=False)
        entries[name] = {
            "file": path.name,
            "shape": list(arr.shape),
            "dtype": str(arr.dtype),
            "bytes": path.stat().st_size,
            "sha256": file_sha256(path),
        }
    manifest = {
        "format_version": FORMAT_VERSION,
        "package_version": _package_version(),
        "build_time_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "spec_file": str(spec.path),
        "spec_sha256": file_sha256(spec.path),
        "vehicle_file": str(spec.vehicle_path),
        "vehicle_sha256": file_sha256(spec.vehicle_path),
        "builder_sha256": builder_sha256(),
        "spec": spec.as_dict(),
        "arrays": entries,
        "total_bytes": sum(e["bytes"] for e in entries.values()),
        **figures,
    }
    manifest["manifest_sha256"] = canonical_sha256(manifest)
    tmp = directory / (MANIFEST + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    tmp.replace(directory / MANIFEST)
    return manifest


@dataclass(frozen=True)
class StoredTable:
    """A verified table directory: its manifest and its arrays, memory-mapped read-only."""

    directory: Path
    manifest: dict[str, Any]
    arrays: dict[str, NDArray[Any]]


class _ArrayEntry(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    file: str = Field(pattern=r"^[A-Za-z0-9_]+\.npy$")
    shape: list[int]
    dtype: str
    bytes: int
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")


class _ManifestHead(BaseModel):
    """The part of a manifest that opening a table relies on; the figures are free-form."""

    model_config = ConfigDict(extra="allow", strict=True)
    format_version: int
    arrays: dict[str, _ArrayEntry]
    manifest_sha256: str = Field(pattern=r"^[0-9a-f]{64}$")


def read_manifest(directory: Path, spec_path: Path | str = "SPEC") -> dict[str, Any]:
    """The verified manifest of a table directory: well-formed, of a format we read, unaltered.

    A table of an older format is stale (:class:`StaleTableError`: rebuilding fixes it).
    ``spec_path`` is the spec that a missing table is to be built from, for the message.
    """
    path = directory / MANIFEST
    if not path.is_file():
        raise TableError(
            f"{path}: no table manifest here (not built, or the build did not finish); "
            f"build the tables with: rasauv tables build {spec_path} --out {directory}"
        )
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise TableError(f"{path}: manifest is not valid JSON ({exc})") from None
    if not isinstance(manifest, dict) or "format_version" not in manifest or "arrays" not in manifest:
        raise TableError(f"{path}: not a table manifest (no format_version or arrays)")
    version = manifest["format_version"]
    if isinstance(version, bool) or not isinstance(version, int):
        raise TableError(f"{path}: [format_version] must be an integer, got {version!r} (a damaged manifest)")
    spec_path = manifest.get("spec_file", "SPEC")
    hint = _rebuild_hint(spec_path, directory)
    if version > FORMAT_VERSION:
        raise TableError(
            f"{path}: table format {version} is newer than this rasauv reads ({FORMAT_VERSION}); "
            f"upgrade rasauv or {hint}"
        )
    if version < FORMAT_VERSION:
        raise StaleTableError(f"{path}: table format {version} is older than this rasauv's ({FORMAT_VERSION}); {hint}")
    try:
        _ManifestHead.model_validate(manifest)
    except ValidationError as exc:
        raise TableError(f"{format_validation_error(path, 'table manifest', exc)}\n  {hint}") from None
    if canonical_sha256(manifest) != manifest["manifest_sha256"]:
        raise TableError(f"{path}: contents differ from its manifest_sha256 (altered); {hint}")
    return manifest


def open_table_dir(directory: Path | str, spec: TableSpec | None = None, check_sums: bool = True) -> StoredTable:
    """Verify and open a built table.

    With ``spec``, the table must have been built from that very spec file
    and from the vehicle file it names, as they are now.  ``check_sums``
    re-hashes every array (tens of milliseconds for the default tables);
    sizes and shapes are always checked.
    """
    directory = Path(directory)
    manifest = read_manifest(directory, spec.path if spec is not None else "SPEC")
    spec_path = spec.path if spec is not None else manifest.get("spec_file", "SPEC")
    hint = _rebuild_hint(spec_path, directory)
    if spec is not None:
        for key, path in (("spec_sha256", spec.path), ("vehicle_sha256", spec.vehicle_path)):
            if manifest.get(key) != file_sha256(path):
                what = "table spec" if key == "spec_sha256" else "vehicle parameter file"
                raise StaleTableError(
                    f"{directory}: built from another {what} than {path} "
                    f"(SHA-256 {str(manifest.get(key))[:12]}... recorded); {hint}"
                )
        if manifest.get("builder_sha256") != builder_sha256():
            raise StaleTableError(
                f"{directory}: built from another table builder than this rasauv's "
                f"(its numerics may differ in the last bits); {hint}"
            )
    arrays: dict[str, NDArray[Any]] = {}
    for name, entry in manifest["arrays"].items():
        path = directory / entry["file"]
        if not path.is_file():
            raise TableError(f"{path}: array file missing; {hint}")
        size = path.stat().st_size
        if size != entry["bytes"]:
            raise TableError(f"{path}: {size} bytes, the manifest says {entry['bytes']} (truncated?); {hint}")
        if check_sums and file_sha256(path) != entry["sha256"]:
            raise TableError(f"{path}: contents differ from the manifest's SHA-256 (altered); {hint}")
        try:
            arr = np.load(path, mmap_mode="r", allow_pickle=False)
        except ValueError as exc:
            raise TableError(f"{path}: not a readable .npy array ({exc}); {hint}") from None
        if list(arr.shape) != entry["shape"] or str(arr.dtype) != entry["dtype"]:
            raise TableError(
                f"{path}: array is {arr.dtype}{list(arr.shape)}, the manifest says "
                f"{entry['dtype']}{entry['shape']}; {hint}"
            )
        arrays[name] = arr
    return StoredTable(directory=directory, manifest=manifest, arrays=arrays)
