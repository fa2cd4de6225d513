"""``fleet.json``: what ``rasauv fleet up`` started, for ``fleet down`` and ``fleet status`` to find again.

One JSON file in the fleet directory, rewritten whole (write, then rename)
at each change of the fleet's state (``starting``, ``up``, ``failed``,
``down``).  Each process is recorded with its pid, its exact command line,
what ``up`` added to its environment and its log file: ``down`` signals a
pid only while ``/proc/<pid>/cmdline`` is still that command line
(:mod:`autonomy.fleet.procs`), and a person restarting one process by hand
(as systemd would) finds there how it was started.
"""

from __future__ import annotations

import os
from datetime import datetime
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, ValidationError

from autonomy.fleet.plan import STATE_FILE, Role
from bridge.errors import ConfigError
from bridge.tomlconfig import format_validation_error

__all__ = [
    "FLEET_GLOB",
    "FleetPhase",
    "FleetState",
    "ProcessRecord",
    "latest_fleet_dir",
    "load_fleet_state",
    "save_fleet_state",
]

FLEET_GLOB = "fleet-*"
"""The fleets ``up`` makes under ``runs/`` without ``--dir``; ``down`` and ``status`` default to the latest."""

FleetPhase = Literal["starting", "up", "failed", "down"]


class _Record(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ProcessRecord(_Record):
    """One process of the fleet as ``up`` started it."""

    name: str
    """``channel``, ``emulator-<id>`` or ``daemon-<id>``."""
    role: Role
    vehicle_id: int | None
    pid: int
    argv: list[str]
    """The exact command line (``/proc/<pid>/cmdline``); ``down`` signals the pid only while it is this."""
    env: dict[str, str]
    """What ``up`` set in its environment on top of its own (``NOTIFY_SOCKET``, ``PYTHONPATH`` ...)."""
    cwd: str
    log: str
    config: str | None
    started_utc: datetime


class FleetState(_Record):
    """The fleet: what it flies, from when, its processes and where its ground stations connect."""

    schema_version: Literal[1] = 1
    fleet: str
    directory: str
    scenario: str
    scenario_source: str
    epoch_utc: datetime
    created_utc: datetime
    phase: FleetPhase
    channel_endpoint: str
    ground_stations: dict[int, str]
    """Vehicle id -> the daemon's ground-station UDP address (HOST:PORT, MAVProxy ``--master=udpout:...``)."""
    processes: list[ProcessRecord]

    def record(self, name: str) -> ProcessRecord:
        for p in self.processes:
            if p.name == name:
                return p
        raise ConfigError(f"{self.directory}/{STATE_FILE}: no process named {name!r} (have {self.names()})")

    def names(self) -> list[str]:
        return [p.name for p in self.processes]


def save_fleet_state(state: FleetState, directory: Path) -> Path:
    """Write ``directory/fleet.json`` atomically (a reader sees the old file or the new one, never half)."""
    path = directory / STATE_FILE
    tmp = path.with_name(f".{STATE_FILE}.{os.getpid()}.tmp")
    tmp.write_text(state.model_dump_json(indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path


def load_fleet_state(directory: Path) -> FleetState:
    """Read ``directory/fleet.json``; a ConfigError names the file and the key, or says there is no fleet there."""
    path = directory / STATE_FILE
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(
            f"{path}: no fleet here (no {STATE_FILE}); `rasauv fleet up --dir {directory}` makes one"
        ) from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the fleet's state: {exc.strerror}") from None
    try:
        return FleetState.model_validate_json(text)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(path, "fleet state (written by rasauv fleet up)", exc)) from None


def latest_fleet_dir(root: Path = Path("runs")) -> Path:
    """The most recent ``root/fleet-*`` holding a ``fleet.json`` (by the UTC time in its name, then by mtime)."""
    found = [d for d in root.glob(FLEET_GLOB) if (d / STATE_FILE).is_file()]
    if not found:
        raise ConfigError(
            f"no fleet in {root}/ (no {root}/{FLEET_GLOB}/{STATE_FILE}): give --dir DIR, or start one with "
            "`rasauv fleet up`"
        )
    return max(found, key=lambda d: (d.name, (d / STATE_FILE).stat().st_mtime))
