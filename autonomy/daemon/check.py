"""``rasauv daemon --config FILE --check``: would the daemon start?  One line per check, exit 0 or 2.

What the daemon needs before it can fly, checked without flying: the config
(every key), the vehicle file and the tables (present, intact and built from
the package's spec and this vehicle: the check ``rasauv tables verify``
makes), the mission file against the config, the mission snapshot (what a
start would resume), and every link's addresses: a bind address is bound and
closed at once (so a port another process holds is found), a peer's or a
Zenoh connect endpoint's host must resolve, a CAN bus must open.  The state
and log directories must be writable (or creatable).  Nothing is written.

Each line is ``ok``, ``warn`` (the daemon starts, but says something) or
``FAIL`` (it would not start: exit 2), the check's name and what was found
or what is wrong, with the file and key.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Callable, Iterator
from datetime import UTC, datetime
from pathlib import Path

from autonomy.daemon.config import DaemonConfig, load_daemon_config
from autonomy.daemon.mission import load_mission, load_upload
from autonomy.daemon.resume import snapshot_epoch_utc_s
from autonomy.daemon.run import table_directory, vehicle_file
from autonomy.daemon.state import load_snapshot
from autonomy.lookup.spec import DEFAULT_SPEC_FILE, file_sha256, load_spec
from autonomy.lookup.store import open_table_dir
from bridge.acoustic.transport import zenoh_config
from bridge.errors import RasauvError
from bridge.transport import parse_udp_address
from vehicle_model import load_vehicle_params

__all__ = ["check_daemon", "endpoint_problem"]

Line = tuple[str, str, str]
"""(status: ok, warn or FAIL; the check's name; what was found)."""


def check_daemon(config_path: Path | str, out: Callable[[str], None] = print) -> int:
    """Run every check, print one line each; 0 when none failed, 2 otherwise."""
    failed = False
    for status, name, text in _checks(Path(config_path)):
        failed |= status == "FAIL"
        out(f"{status:<4}  {name:<8}  {' '.join(text.split())}")
    return 2 if failed else 0


def _checks(path: Path) -> Iterator[Line]:
    try:
        config = load_daemon_config(path)
    except RasauvError as exc:
        yield "FAIL", "config", str(exc)
        return
    yield "ok", "config", f"{config.path}: vehicle {config.vehicle_id} of fleet {config.fleet} {config.fleet_ids}"
    yield _vehicle(config)
    yield _tables(config)
    yield from _mission(config)
    yield from _links(config)
    for key, directory in (("log", config.log_dir), ("state", config.state_dir)):
        yield _directory(config, key, directory)


def _vehicle(config: DaemonConfig) -> Line:
    path = vehicle_file(config)
    try:
        params = load_vehicle_params(path)
    except RasauvError as exc:
        return "FAIL", "vehicle", str(exc)
    return "ok", "vehicle", f"{path}: {params.name}"


def _tables(config: DaemonConfig) -> Line:
    try:
        spec = load_spec(DEFAULT_SPEC_FILE)
        directory = table_directory(config, spec, os.environ)
        if file_sha256(vehicle_file(config)) != file_sha256(spec.vehicle_path):
            return (
                "FAIL",
                "tables",
                (
                    f"{config.path}: [vehicle_file] {vehicle_file(config)} is not the vehicle the tables are built for "
                    f"({spec.vehicle_path})"
                ),
            )
        if not (directory / "manifest.json").is_file():
            return (
                "FAIL",
                "tables",
                (
                    f"{directory}: not built (the daemon would build them at its start, a minute or more): "
                    f"rasauv tables build {spec.path} --out {directory}"
                ),
            )
        open_table_dir(directory, spec, check_sums=True)
    except (RasauvError, OSError) as exc:
        return "FAIL", "tables", str(exc)
    return "ok", "tables", f"{directory}: intact and current against {spec.path}"


def _mission(config: DaemonConfig) -> Iterator[Line]:
    try:
        mission = load_mission(config)
    except RasauvError as exc:
        yield "FAIL", "mission", str(exc)
        return
    epoch = config.mission.epoch_utc
    start = "at the epoch" if config.mission.autostart else "on the ground station's ARM and MISSION_START"
    when = f"epoch {epoch.isoformat()}" if epoch is not None else "epoch: the start"
    yield "ok", "mission", f"{mission.describe()}; {when}, starts {start}"
    try:
        uploaded = load_upload(config.state_dir, config.vehicle_id, mission)
    except RasauvError as exc:
        yield "warn", "mission", f"uploaded path ignored: {exc}"
        uploaded = None
    if uploaded is not None:
        yield "ok", "mission", f"flies the path {uploaded.source} ({len(uploaded.waypoints_ne_m)} waypoints)"
        mission = uploaded
    try:
        snapshot = load_snapshot(config.state_dir, config.vehicle_id)
    except RasauvError as exc:
        yield "warn", "snapshot", f"ignored (the daemon starts fresh): {exc}"
        return
    if snapshot is None:
        yield "ok", "snapshot", f"none in {config.state_dir}: the mission starts fresh"
        return
    why = mission.mismatch(snapshot)
    shown = datetime.fromtimestamp(snapshot_epoch_utc_s(snapshot), UTC).isoformat(timespec="seconds")
    if why is None and epoch is not None and abs(snapshot_epoch_utc_s(snapshot) - epoch.timestamp()) > 1.0:
        why = f"its epoch {shown} is not the configured one"
    if why is not None:
        yield "warn", "snapshot", f"of another mission ({why}): the mission starts fresh"
        return
    yield (
        "ok",
        "snapshot",
        (
            f"resumes mode {snapshot.mode.name} at progress {snapshot.progress_m:.0f} m (epoch {shown}, "
            f"decision seq {snapshot.decision_seq})"
        ),
    )


# ------------------------------------------------------------------ the links


def _links(config: DaemonConfig) -> Iterator[Line]:
    board = config.board
    if board.mavlink is not None:
        yield _udp("board", "board.mavlink", board.mavlink.bind, board.mavlink.peer)
    if board.can is not None:
        yield _can(config)
    yield _udp("gcs", "gcs", config.gcs.bind, config.gcs.peer)
    yield _zenoh(config)


def _udp(name: str, section: str, bind: str | None, peer: str | None) -> Line:
    found = []
    for key, text, listen in (("bind", bind, True), ("peer", peer, False)):
        if text is None:
            continue
        problem = endpoint_problem("udp", text, listen)
        if problem is not None:
            return "FAIL", name, f"[{section}.{key}] {problem}"
        found.append(f"{key} {text} {'free' if listen else 'resolves'}")
    return "ok", name, "udp " + ", ".join(found)


def _can(config: DaemonConfig) -> Line:
    can = config.board.can
    assert can is not None
    try:
        import can as python_can

        bus = python_can.Bus(interface=can.interface, channel=can.channel)
    except Exception as exc:  # python-can raises its own errors and OSError for a missing interface
        return "FAIL", "board", f"[board.can] cannot open {can.interface} bus {can.channel!r}: {exc}"
    bus.shutdown()
    return "ok", "board", f"can {can.interface} {can.channel} opens"


def _zenoh(config: DaemonConfig) -> Line:
    link = config.zenoh_link()
    try:
        zenoh_config(link.mode, link.listen, link.connect, link.config_file)
    except RasauvError as exc:
        return "FAIL", "zenoh", f"[acoustic.zenoh.config_file] {exc}"
    found = []
    for key, endpoints, listen in (("listen", link.listen, True), ("connect", link.connect, False)):
        for endpoint in endpoints:
            proto, _, address = endpoint.partition("/")
            address = address.split("#", 1)[0].split("?", 1)[0]
            if proto not in ("tcp", "udp"):
                found.append(f"{key} {endpoint} (not checked)")
                continue
            problem = endpoint_problem(proto, address, listen)
            if problem is not None:
                return "FAIL", "zenoh", f"[acoustic.zenoh.{key}] {proto}/{problem}"
            found.append(f"{key} {endpoint} {'free' if listen else 'resolves'}")
    return "ok", "zenoh", f"fleet {link.fleet}: " + (", ".join(found) or "no endpoints (the config file's)")


def endpoint_problem(proto: str, address: str, listen: bool) -> str | None:
    """What is wrong with ``HOST:PORT`` for a ``proto`` ("udp", "tcp") socket (None: nothing).

    ``listen``: bind it and close at once (taken, or not an address of this
    machine); otherwise the host must resolve.
    """
    try:
        parsed = parse_udp_address(address.replace("[", "").replace("]", ""), address)
    except RasauvError as exc:
        return str(exc)
    kind = socket.SOCK_DGRAM if proto == "udp" else socket.SOCK_STREAM
    try:
        infos = socket.getaddrinfo(parsed.host, parsed.port, type=kind)
    except socket.gaierror as exc:
        return f"{address}: the host does not resolve ({exc.strerror})"
    if not listen:
        return None
    family, _, _, _, sockaddr = infos[0]
    with socket.socket(family, kind) as sock:
        if kind == socket.SOCK_STREAM:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as a listener does
        try:
            sock.bind(sockaddr)
        except OSError as exc:
            return f"{address}: cannot bind ({exc.strerror}): another process holds it, or not this machine's"
    return None


def _directory(config: DaemonConfig, key: str, directory: Path) -> Line:
    existing = directory
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        return "FAIL", key, f"{config.path}: [{key}] directory {directory}: {existing} is not a directory"
    if not os.access(existing, os.W_OK | os.X_OK):
        return "FAIL", key, f"{config.path}: [{key}] directory {directory}: {existing} is not writable by this user"
    what = "writable" if existing == directory else f"can be created (in {existing})"
    return "ok", key, f"{directory}: {what}"
