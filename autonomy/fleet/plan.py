"""What ``rasauv fleet up`` starts, and the config files it writes for it, before anything runs.

A fleet directory (``runs/fleet-<UTC time>/`` by default) holds everything
of one loopback fleet, relative paths inside it, so it can be kept or
archived as a whole::

    fleet.json              the processes, their pids and command lines (autonomy.fleet.state)
    scenario.toml           the scenario flown (a copy, less the vehicles --vehicles leaves out)
    logs/<process>.log      each process's stderr (and stdout): channel, emulator-<id>, daemon-<id>
    vehicle-<id>/emulate.toml   the emulated vehicle: board on UDP, true state for the channel ([truth])
    vehicle-<id>/truth.mcap     where the vehicle really was, and its contacts (the emulator's truth log)
    vehicle-<id>/contacts.jsonl every contact the emulator saw (written on the first)
    vehicle-<id>/daemon.toml    the vehicle's daemon: board, ground station, acoustic link, mission
    vehicle-<id>/log/       the daemon's MCAP flight logs
    vehicle-<id>/state/     the daemon's mission snapshot (a restarted daemon resumes from it)

Every port is the system's choice of a free one on 127.0.0.1, all of them
held at once while they are chosen so that no two are the same (a port
could still be taken by another program between the choice and the
start: the process that cannot bind it says so, and ``up`` stops the rest).
The vehicles share one mission epoch, ``start_in_s`` after now (whole
seconds, UTC), and start the mission on their own at it (``autostart``).
"""

from __future__ import annotations

import json
import math
import re
import socket
import sys
import tomllib
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from enum import StrEnum
from pathlib import Path

from pydantic import ValidationError

from autonomy.scenario import Scenario, load_scenario
from bridge.acoustic.transport import DEFAULT_ZENOH_CONFIG
from bridge.errors import ConfigError
from bridge.tomlconfig import format_validation_error
from vehicle_model.truth_feed import DEFAULT_TRUTH_RATE_HZ

__all__ = [
    "HOST",
    "FleetPlan",
    "ProcessSpec",
    "Role",
    "VehiclePorts",
    "daemon_config_text",
    "emulator_config_text",
    "free_ports",
    "plan_fleet",
    "scenario_with_vehicles",
    "write_fleet",
]

HOST = "127.0.0.1"
STATE_FILE = "fleet.json"
_FLEET_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}")


class Role(StrEnum):
    """What a process of the fleet is; also the order ``up`` starts them in and ``down`` stops them in reverse."""

    CHANNEL = "channel"
    EMULATOR = "emulator"
    DAEMON = "daemon"


@dataclass(frozen=True)
class ProcessSpec:
    """One process ``up`` starts: its name in the fleet, what it is, its command line and its log file."""

    name: str
    role: Role
    vehicle_id: int | None
    argv: tuple[str, ...]
    log: Path
    config: Path | None


@dataclass(frozen=True)
class VehiclePorts:
    """One vehicle's ports on 127.0.0.1.

    ``board_udp``: the emulated board binds it, the daemon's board link
    talks to it; ``gcs_udp``: the daemon's ground-station link binds it
    (MAVProxy ``--master=udpout:127.0.0.1:<gcs_udp>``); ``daemon_zenoh_tcp``
    and ``emulator_zenoh_tcp``: where each one's Zenoh session listens (each
    also connects to the channel's).
    """

    board_udp: int
    gcs_udp: int
    daemon_zenoh_tcp: int
    emulator_zenoh_tcp: int

    def all(self) -> tuple[int, ...]:
        return (self.board_udp, self.gcs_udp, self.daemon_zenoh_tcp, self.emulator_zenoh_tcp)


@dataclass(frozen=True)
class FleetPlan:
    """Everything of a fleet decided before it starts (see the module docstring for the layout)."""

    directory: Path
    fleet: str
    scenario_source: Path
    scenario_text: str
    scenario: Scenario
    epoch_utc: datetime
    channel_zenoh_tcp: int
    ports: Mapping[int, VehiclePorts]
    table_dir: Path
    python: str = sys.executable
    created_utc: datetime | None = None

    @property
    def vehicle_ids(self) -> tuple[int, ...]:
        return tuple(v.id for v in self.scenario.vehicles)

    @property
    def state_file(self) -> Path:
        return self.directory / STATE_FILE

    @property
    def scenario_file(self) -> Path:
        return self.directory / "scenario.toml"

    @property
    def logs_dir(self) -> Path:
        return self.directory / "logs"

    def vehicle_dir(self, vehicle_id: int) -> Path:
        return self.directory / f"vehicle-{vehicle_id}"

    def daemon_config(self, vehicle_id: int) -> Path:
        return self.vehicle_dir(vehicle_id) / "daemon.toml"

    def emulator_config(self, vehicle_id: int) -> Path:
        return self.vehicle_dir(vehicle_id) / "emulate.toml"

    @property
    def channel_endpoint(self) -> str:
        return f"tcp/{HOST}:{self.channel_zenoh_tcp}"

    def gcs_address(self, vehicle_id: int) -> str:
        return f"{HOST}:{self.ports[vehicle_id].gcs_udp}"

    def all_ports(self) -> list[int]:
        return [self.channel_zenoh_tcp, *(p for ports in self.ports.values() for p in ports.all())]

    def processes(self) -> list[ProcessSpec]:
        """Channel, emulators, daemons: the order they start in (each kind once the one before is ready)."""
        cli = (self.python, "-m", "autonomy.cli")
        out = [
            ProcessSpec(
                "channel",
                Role.CHANNEL,
                None,
                (
                    *cli,
                    "channel",
                    "--scenario",
                    str(self.scenario_file),
                    "--fleet",
                    self.fleet,
                    "--listen",
                    self.channel_endpoint,
                    "--zenoh-config",
                    str(DEFAULT_ZENOH_CONFIG),
                ),
                self.logs_dir / "channel.log",
                None,
            )
        ]
        for role, command, config in (
            (Role.EMULATOR, "emulate", self.emulator_config),
            (Role.DAEMON, "daemon", self.daemon_config),
        ):
            for vid in self.vehicle_ids:
                out.append(
                    ProcessSpec(
                        f"{role.value}-{vid}",
                        role,
                        vid,
                        (*cli, command, "--config", str(config(vid))),
                        self.logs_dir / f"{role.value}-{vid}.log",
                        config(vid),
                    )
                )
        return out


# ------------------------------------------------------------------ ports


def free_ports(udp: int, tcp: int, host: str = HOST) -> tuple[list[int], list[int]]:
    """``udp`` free UDP and ``tcp`` free TCP ports on ``host``, no two the same number.

    Every socket stays bound until all are chosen, so the system cannot hand
    out one port twice; a number already taken in the other protocol is skipped.
    """
    chosen: set[int] = set()
    with ExitStack() as held:

        def take(kind: socket.SocketKind) -> int:
            for _ in range(100):
                s = held.enter_context(socket.socket(socket.AF_INET, kind))
                s.bind((host, 0))
                port = int(s.getsockname()[1])
                if port not in chosen:
                    chosen.add(port)
                    return port
            raise ConfigError(f"no free {kind.name} port on {host} after 100 tries")

        udp_ports = [take(socket.SOCK_DGRAM) for _ in range(udp)]
        tcp_ports = [take(socket.SOCK_STREAM) for _ in range(tcp)]
    return udp_ports, tcp_ports


# ------------------------------------------------------------------ the scenario


def _blocks(text: str) -> Iterator[tuple[str, str]]:
    """The TOML text cut at its table headers: (header, text from it to the next one); the first header is ''."""
    header, start = "", 0
    for m in re.finditer(r"(?m)^[ \t]*(\[\[?[^\]\n]+\]\]?)[ \t]*(?:#.*)?$", text):
        yield header, text[start : m.start()]
        header, start = m.group(1).replace(" ", ""), m.start()
    yield header, text[start:]


def scenario_with_vehicles(text: str, keep: int, source: Path) -> str:
    """The scenario ``text`` with only its first ``keep`` ``[[vehicles]]`` entries (file order), comments kept.

    The result is checked as a scenario by the caller: a ``[[surfacing]]`` or
    ``[[faults]]`` entry of a vehicle left out is an error naming it.
    """
    out, kept = [], 0
    for header, block in _blocks(text):
        if header == "[[vehicles]]":
            if kept >= keep:
                continue
            kept += 1
        out.append(block)
    if kept < keep:
        raise ConfigError(f"--vehicles {keep}: the scenario {source} has only {kept} [[vehicles]]")
    return "".join(out)


def _fleet_name(name: str) -> str:
    """A scenario's name as a Zenoh-key-safe fleet name: other characters become '-'."""
    safe = re.sub(r"[^A-Za-z0-9_-]", "-", name)[:64]
    return safe or "fleet"


# ------------------------------------------------------------------ the plan


def plan_fleet(
    scenario_path: Path,
    directory: Path,
    table_dir: Path,
    *,
    vehicles: int | None = None,
    fleet: str | None = None,
    start_in_s: float = 20.0,
    now_utc: datetime | None = None,
    ports: Callable[[int, int], tuple[list[int], list[int]]] = free_ports,
) -> FleetPlan:
    """Decide the fleet of ``scenario_path`` (its first ``vehicles`` vehicles, or all) in ``directory``.

    Nothing is written; ConfigError for a scenario that does not load, a
    ``vehicles`` the scenario does not have, a directory that already holds a
    fleet, or a bad fleet name.
    """
    directory = directory.resolve()
    if (directory / STATE_FILE).exists():
        raise ConfigError(
            f"{directory}: already holds a fleet ({STATE_FILE}); `rasauv fleet down --dir {directory}` stops it, "
            "and a new fleet needs a new --dir"
        )
    if not (math.isfinite(start_in_s) and 0.0 <= start_in_s <= 3600.0):
        raise ConfigError(f"--start-in: expected 0 to 3600 s, got {start_in_s}")
    source = scenario_path.resolve()
    scenario = load_scenario(source)
    text = source.read_text(encoding="utf-8")
    if vehicles is not None:
        if not 1 <= vehicles <= len(scenario.vehicles):
            raise ConfigError(
                f"--vehicles {vehicles}: expected 1 to {len(scenario.vehicles)}, the [[vehicles]] of {source}"
            )
        text = scenario_with_vehicles(text, vehicles, source)
        scenario = _reloaded(text, source, vehicles)
    name = fleet if fleet is not None else _fleet_name(scenario.name)
    if not _FLEET_NAME.fullmatch(name):
        raise ConfigError(f"--fleet {name!r}: expected 1..64 of A-Z a-z 0-9 _ - (it prefixes the Zenoh keys)")
    n = len(scenario.vehicles)
    udp, tcp = ports(2 * n, 2 * n + 1)
    now = datetime.now(UTC) if now_utc is None else now_utc
    epoch = (now + timedelta(seconds=start_in_s)).replace(microsecond=0) + timedelta(seconds=1)
    return FleetPlan(
        directory=directory,
        fleet=name,
        scenario_source=source,
        scenario_text=text,
        scenario=scenario,
        epoch_utc=epoch,
        channel_zenoh_tcp=tcp[0],
        ports={
            v.id: VehiclePorts(udp[2 * i], udp[2 * i + 1], tcp[1 + 2 * i], tcp[2 + 2 * i])
            for i, v in enumerate(scenario.vehicles)
        },
        table_dir=table_dir.resolve(),
        created_utc=now,
    )


def _reloaded(text: str, source: Path, vehicles: int) -> Scenario:
    """The reduced scenario, validated as its own file would be."""
    try:
        return Scenario.model_validate(tomllib.loads(text))
    except ValidationError as exc:
        raise ConfigError(format_validation_error(f"{source} with --vehicles {vehicles}", "scenario", exc)) from None


# ------------------------------------------------------------------ the files


def _q(text: str | Path) -> str:
    """A TOML basic string (JSON's escapes are TOML's)."""
    return json.dumps(str(text))


def _list(items: Sequence[str]) -> str:
    return "[" + ", ".join(_q(i) for i in items) + "]"


def _epoch_text(plan: FleetPlan) -> str:
    return plan.epoch_utc.astimezone(UTC).isoformat().replace("+00:00", "Z")


def _header(plan: FleetPlan, vehicle_id: int) -> str:
    return (
        f"# Written by `rasauv fleet up`: vehicle {vehicle_id} of fleet {plan.fleet} ({plan.scenario.name}), loopback."
    )


def daemon_config_text(plan: FleetPlan, vehicle_id: int) -> str:
    """``vehicle-<id>/daemon.toml``: the schema of ``autonomy/daemon/config.py``, paths relative to the file."""
    p = plan.ports[vehicle_id]
    comms = plan.scenario.comms
    ids = ", ".join(map(str, plan.vehicle_ids))
    return f"""{_header(plan, vehicle_id)}
# `rasauv daemon --config {plan.daemon_config(vehicle_id)}`; schema: autonomy/daemon/config.py.
vehicle_id = {vehicle_id}
fleet = {_q(plan.fleet)}
fleet_ids = [{ids}]
table_dir = {_q(plan.table_dir)}

# The emulated board (emulate.toml binds it).
[board.mavlink]
peer = "{HOST}:{p.board_udp}"

# The ground station: mavproxy.py --master=udpout:{HOST}:{p.gcs_udp}
[gcs]
bind = "{HOST}:{p.gcs_udp}"

# The scenario's [comms]; the channel process is where every vehicle connects.
[acoustic]
bitrate_bps = {comms.bitrate_bps!r}
frame_bytes = {comms.frame_bytes}
max_range_m = {comms.max_range_m!r}

[acoustic.zenoh]
config_file = {_q(DEFAULT_ZENOH_CONFIG)}
listen = ["tcp/{HOST}:{p.daemon_zenoh_tcp}"]
connect = [{_q(plan.channel_endpoint)}]

# The fleet's shared epoch: every vehicle starts the mission on its own then.
[mission]
file = "../scenario.toml"
epoch_utc = {_epoch_text(plan)}
autostart = true

[log]
directory = "log"

[state]
directory = "state"
"""


def emulator_config_text(plan: FleetPlan, vehicle_id: int) -> str:
    """``vehicle-<id>/emulate.toml``: the schema of ``autonomy/emulate.py``, with ``[truth]`` for the channel."""
    p = plan.ports[vehicle_id]
    return f"""{_header(plan, vehicle_id)}
# `rasauv emulate --config {plan.emulator_config(vehicle_id)}`; schema: autonomy/emulate.py.
vehicle_id = {vehicle_id}
scenario = "../scenario.toml"
# The emulation layer's ground truth, for `fleet status` and `fleet report` (no daemon reads them).
contacts_file = "contacts.jsonl"
truth_log = "truth.mcap"

# The daemon's board link talks to it.
[board.mavlink]
bind = "{HOST}:{p.board_udp}"

# The true state, for the channel only (simulation; no daemon reads it): rasauv/{plan.fleet}/truth/{vehicle_id}
[truth]
fleet = {_q(plan.fleet)}
config_file = {_q(DEFAULT_ZENOH_CONFIG)}
listen = ["tcp/{HOST}:{p.emulator_zenoh_tcp}"]
connect = [{_q(plan.channel_endpoint)}]
rate_hz = {DEFAULT_TRUTH_RATE_HZ!r}
"""


def write_fleet(plan: FleetPlan) -> None:
    """Create the fleet directory and write the scenario copy and every config; each is loaded back to check it."""
    from autonomy.daemon.config import load_daemon_config
    from autonomy.daemon.mission import load_mission
    from autonomy.emulate import load_emulate_config

    plan.logs_dir.mkdir(parents=True, exist_ok=True)
    plan.scenario_file.write_text(plan.scenario_text, encoding="utf-8")
    for vid in plan.vehicle_ids:
        plan.vehicle_dir(vid).mkdir(exist_ok=True)
        plan.daemon_config(vid).write_text(daemon_config_text(plan, vid), encoding="utf-8")
        plan.emulator_config(vid).write_text(emulator_config_text(plan, vid), encoding="utf-8")
        load_mission(load_daemon_config(plan.daemon_config(vid)))
        load_emulate_config(plan.emulator_config(vid))
