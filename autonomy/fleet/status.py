"""``rasauv fleet status``: every process alive or not, and each vehicle as its ground station sees it.

Each daemon is asked over its own ground-station link, as a ground station
would ask it: a GCS HEARTBEAT from system 255 and REQUEST_MESSAGE for each
message below not heard yet, again every half second until all have come
or the timeout.  The daemon sends to whoever spoke last, so a ground station
already connected (MAVProxy) loses the stream until its own next heartbeat,
at most a second, and a reply may go to it instead: hence the repeats.
What comes back:

- HEARTBEAT: the mission mode (``custom_mode``, :class:`~bridge.records.MissionMode`),
  armed (``MAV_MODE_FLAG_SAFETY_ARMED``), the MAV_STATE (STANDBY, ACTIVE, CRITICAL);
- GLOBAL_POSITION_INT: latitude and longitude of the estimate;
- LOCAL_POSITION_NED: north and east of the mission origin;
- SYS_STATUS: the estimator's health (the AHRS bit of ``onboard_control_sensors_health``);
- NAMED_VALUE_FLOAT ``EKF_SIG``: the estimate's position sigma, if it comes in time.

Every daemon is asked at once; one that does not answer within the
timeout is reported so.

Contacts come from the emulators, not the daemons: each emulator appends
every contact of its vehicle to its ``contacts_file`` (``rasauv emulate``),
the ground truth, which a daemon that was down or a link that was lost
cannot hide.  A line that is not a contact record is counted, never fatal.
"""

from __future__ import annotations

import json
import math
import select
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from autonomy.fleet.plan import Role
from autonomy.fleet.procs import view
from autonomy.fleet.state import FleetState
from autonomy.metrics import is_finite_number
from bridge.errors import ConfigError
from bridge.mavlink.dialect import AUTONOMY_COMPONENT_ID, GCS_COMPONENT_ID, mavlink, new_codec
from bridge.records import MissionMode, contact_subject
from bridge.transport import UdpAddress, UdpTransport, parse_udp_address

__all__ = [
    "FleetContacts",
    "ProcessStatus",
    "VehicleReport",
    "fleet_contacts",
    "fleet_processes",
    "format_status",
    "query_vehicles",
    "status_dict",
]

_WANTED = ("HEARTBEAT", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "SYS_STATUS", "NAMED_VALUE_FLOAT")
_STATES = {
    mavlink.MAV_STATE_STANDBY: "STANDBY",
    mavlink.MAV_STATE_ACTIVE: "ACTIVE",
    mavlink.MAV_STATE_CRITICAL: "CRITICAL",
    mavlink.MAV_STATE_EMERGENCY: "EMERGENCY",
    mavlink.MAV_STATE_BOOT: "BOOT",
}


@dataclass
class VehicleReport:
    """What one daemon's ground-station link said (None: not heard within the timeout)."""

    vehicle_id: int
    address: str
    mode: MissionMode | None = None
    armed: bool | None = None
    system_state: str | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    north_m: float | None = None
    east_m: float | None = None
    estimator_healthy: bool | None = None
    position_sigma_m: float | None = None
    messages: set[str] = field(default_factory=set)

    @property
    def answered(self) -> bool:
        return "HEARTBEAT" in self.messages

    @property
    def complete(self) -> bool:
        return not self.missing()

    def missing(self) -> list[str]:
        return [kind for kind in _WANTED if kind not in self.messages]

    def take(self, m: Any) -> None:
        kind = m.get_type()
        if m.get_srcSystem() != self.vehicle_id or m.get_srcComponent() != AUTONOMY_COMPONENT_ID:
            return
        if kind == "HEARTBEAT":
            try:
                self.mode = MissionMode(m.custom_mode)
            except ValueError:  # a mode this rasauv does not know (a newer vehicle)
                self.mode = None
            self.armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.system_state = _STATES.get(m.system_status, str(m.system_status))
        elif kind == "GLOBAL_POSITION_INT":
            self.lat_deg, self.lon_deg = m.lat / 1e7, m.lon / 1e7
        elif kind == "LOCAL_POSITION_NED":
            self.north_m, self.east_m = float(m.x), float(m.y)
        elif kind == "SYS_STATUS":
            self.estimator_healthy = bool(m.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_AHRS)
        elif kind == "NAMED_VALUE_FLOAT" and m.name.rstrip("\0") == "EKF_SIG":
            self.position_sigma_m = float(m.value)
        else:
            return
        self.messages.add(kind)


class _Asker:
    """One daemon's link, from the ground station's side."""

    def __init__(self, vehicle_id: int, address: str) -> None:
        self.report = VehicleReport(vehicle_id, address)
        peer = parse_udp_address(address, f"ground station of vehicle {vehicle_id}")
        self.udp = UdpTransport(bind=UdpAddress("127.0.0.1", 0), peer=peer)
        self.codec = new_codec(255, GCS_COMPONENT_ID)

    def send(self, msg: Any) -> None:
        self.udp.send(msg.pack(self.codec))
        self.codec.seq = (self.codec.seq + 1) % 256

    def hello(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))

    def ask(self) -> None:
        """Hello, and a REQUEST_MESSAGE for each message not heard yet."""
        self.hello()
        for kind in self.report.missing():
            msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{kind}")
            self.send(
                mavlink.MAVLink_command_long_message(
                    self.report.vehicle_id, AUTONOMY_COMPONENT_ID, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                    float(msg_id), 0, 0, 0, 0, 0, 0,
                )
            )  # fmt: skip

    def receive(self) -> None:
        for datagram in self.udp.receive():
            try:
                messages = self.codec.parse_buffer(datagram) or []
            except Exception:  # pymavlink's parser raises on some garbage: a status query shrugs it off
                continue
            for m in messages:
                self.report.take(m)


def query_vehicles(addresses: Mapping[int, str], timeout_s: float = 3.0) -> dict[int, VehicleReport]:
    """Ask every daemon at once (vehicle id -> its ground-station HOST:PORT); each one's report by id."""
    askers = {vid: _Asker(vid, address) for vid, address in addresses.items()}
    try:
        deadline = time.monotonic() + timeout_s
        next_hello = 0.0
        while time.monotonic() < deadline and not all(a.report.complete for a in askers.values()):
            if time.monotonic() >= next_hello:
                for a in askers.values():
                    a.ask()
                next_hello = time.monotonic() + 0.5
            select.select([a.udp.fileno() for a in askers.values()], [], [], 0.05)
            for a in askers.values():
                a.receive()
        return {vid: a.report for vid, a in askers.items()}
    finally:
        for a in askers.values():
            a.udp.close()


@dataclass(frozen=True)
class ProcessStatus:
    """One recorded process now: running under which pids, or why not."""

    name: str
    role: Role
    vehicle_id: int | None
    pid: int
    pids: tuple[int, ...]
    note: str


def fleet_processes(state: FleetState) -> list[ProcessStatus]:
    out = []
    for rec in state.processes:
        now = view(rec.pid, rec.argv)
        if now.recorded_alive and not now.others:
            note = "running"
        elif now.recorded_alive:
            note = f"running, and also as pid {', '.join(map(str, now.others))}"
        elif now.others:
            note = f"restarted since up: running as pid {', '.join(map(str, now.others))}"
        elif now.foreign is not None:
            note = "not running (its pid now runs another program)"
        else:
            note = "not running"
        out.append(ProcessStatus(rec.name, rec.role, rec.vehicle_id, rec.pid, now.pids, note))
    return out


@dataclass(frozen=True)
class FleetContacts:
    """Every contact the emulators recorded, by vehicle, and the lines that were not contact records."""

    by_vehicle: Mapping[int, tuple[Mapping[str, Any], ...]] = field(default_factory=dict)
    unreadable: int = 0

    @property
    def total(self) -> int:
        return sum(len(c) for c in self.by_vehicle.values())


def _contact_line(line: str, vehicle_id: int) -> dict[str, Any] | None:
    """One ``contacts_file`` line as a record, or None if it is not one (of this vehicle)."""
    try:
        rec = json.loads(line)
    except ValueError:
        return None
    if not isinstance(rec, dict) or rec.get("vehicle") != vehicle_id:
        return None
    t, depth, other = rec.get("t_s"), rec.get("penetration_m"), rec.get("with_vehicle")
    if not (is_finite_number(t) and is_finite_number(depth)):
        return None
    if not (other is None or (isinstance(other, int) and not isinstance(other, bool))):
        return None
    return {"t_s": float(t), "with_vehicle": other, "penetration_m": float(depth), "utc": str(rec.get("utc", ""))}


def fleet_contacts(state: FleetState) -> FleetContacts:
    """Read each emulator's ``contacts_file`` (named by its config); a file not there yet holds none."""
    from autonomy.emulate import load_emulate_config  # the emulator's schema says where its file is

    by_vehicle: dict[int, tuple[Mapping[str, Any], ...]] = {}
    unreadable = 0
    for rec in state.processes:
        if rec.role is not Role.EMULATOR or rec.vehicle_id is None or rec.config is None:
            continue
        try:
            config, base = load_emulate_config(rec.config)
            text = (base / config.contacts_file).read_text(encoding="utf-8", errors="replace")
        except FileNotFoundError:
            text = ""
        except (OSError, ConfigError):
            unreadable += 1
            continue
        lines = [ln for ln in text.splitlines() if ln.strip()]
        found = [c for c in (_contact_line(ln, rec.vehicle_id) for ln in lines) if c is not None]
        unreadable += len(lines) - len(found)
        by_vehicle[rec.vehicle_id] = tuple(found)
    return FleetContacts(by_vehicle, unreadable)


def _contacts_cell(contacts: tuple[Mapping[str, Any], ...], epoch_utc: datetime) -> str:
    """``2 (last: vehicle 3, 0.12 m in, at 230 s)``: when, in mission time (from the record's UTC; the
    emulator's own clock started with its process, the mission's at the epoch)."""
    if not contacts:
        return "0"
    last = contacts[-1]
    what = contact_subject(last["with_vehicle"])
    try:
        when = f"{(datetime.fromisoformat(last['utc']) - epoch_utc).total_seconds():.0f} s"
    except (TypeError, ValueError):
        when = f"{last['t_s']:.0f} s of its emulator"
    return f"{len(contacts)} (last: {what}, {last['penetration_m']:.2f} m in, at {when})"


def _cell(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return str(value)


def _position(r: VehicleReport) -> str:
    if r.lat_deg is None or r.lon_deg is None:
        return "-"
    ne = "" if r.north_m is None or r.east_m is None else f" (N {round(r.north_m)} m E {round(r.east_m)} m)"
    return f"{r.lat_deg:.5f}, {r.lon_deg:.5f}{ne}"


def _health(r: VehicleReport) -> str:
    if not r.answered:
        return "no answer"
    estimator = {True: "estimator ok", False: "estimator NOT ok", None: "estimator ?"}[r.estimator_healthy]
    sigma = "" if r.position_sigma_m is None else f", sigma {r.position_sigma_m:.1f} m"
    return f"{r.system_state}, {estimator}{sigma}"


def format_status(
    state: FleetState,
    processes: list[ProcessStatus],
    reports: Mapping[int, VehicleReport],
    now_utc: datetime,
    contacts: FleetContacts | None = None,
) -> list[str]:
    """The table ``fleet status`` prints: processes, then one line per vehicle, then any contacts."""
    contacts = contacts or FleetContacts()
    t = (now_utc - state.epoch_utc).total_seconds()
    when = f"mission time {t:.0f} s" if t >= 0 else f"mission starts in {-t:.0f} s"
    epoch = state.epoch_utc.astimezone(UTC).isoformat().replace("+00:00", "Z")
    lines = [f"fleet {state.fleet} in {state.directory} ({state.phase}): {when} (epoch {epoch})"]
    width = max(len(p.name) for p in processes) if processes else 7
    lines.append(f"  {'process':<{width}}  {'pid':>7}  state")
    for p in processes:
        lines.append(f"  {p.name:<{width}}  {p.pid:>7}  {p.note}")
    rows = [["vehicle", "mode", "armed", "position (estimate)", "health", "ground station", "contacts"]]
    for vid, r in sorted(reports.items()):
        mode = None if r.mode is None else r.mode.name
        touched = _contacts_cell(contacts.by_vehicle[vid], state.epoch_utc) if vid in contacts.by_vehicle else "-"
        rows.append([str(vid), _cell(mode), _cell(r.armed), _position(r), _health(r), r.address, touched])
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    for row in rows:
        lines.append("  " + "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())
    if contacts.total:
        lines.append(f"  CONTACTS: {contacts.total} (the emulators' ground truth)")
    if contacts.unreadable:
        lines.append(f"  {contacts.unreadable} line(s) of the emulators' contact files were not contact records")
    return lines


def status_dict(
    state: FleetState,
    processes: list[ProcessStatus],
    reports: Mapping[int, VehicleReport],
    now_utc: datetime,
    contacts: FleetContacts | None = None,
) -> dict[str, Any]:
    """``fleet status --json`` (the keys are a contract)."""
    contacts = contacts or FleetContacts()

    def finite(x: float | None) -> float | None:
        return x if x is not None and math.isfinite(x) else None

    return {
        "fleet": state.fleet,
        "directory": state.directory,
        "phase": state.phase,
        "epoch_utc": state.epoch_utc.isoformat(),
        "mission_time_s": (now_utc - state.epoch_utc).total_seconds(),
        "processes": [
            {
                "name": p.name,
                "role": p.role.value,
                "vehicle_id": p.vehicle_id,
                "pid": p.pid,
                "pids": list(p.pids),
                "running": bool(p.pids),
                "state": p.note,
            }
            for p in processes
        ],
        "vehicles": [
            {
                "vehicle_id": vid,
                "ground_station": r.address,
                "answered": r.answered,
                "mode": None if r.mode is None else r.mode.name,
                "armed": r.armed,
                "system_state": r.system_state,
                "lat_deg": finite(r.lat_deg),
                "lon_deg": finite(r.lon_deg),
                "north_m": finite(r.north_m),
                "east_m": finite(r.east_m),
                "estimator_healthy": r.estimator_healthy,
                "position_sigma_m": finite(r.position_sigma_m),
                "contacts": [dict(c) for c in contacts.by_vehicle.get(vid, ())],
            }
            for vid, r in sorted(reports.items())
        ],
        "contacts": contacts.total,
        "contact_lines_unreadable": contacts.unreadable,
    }
