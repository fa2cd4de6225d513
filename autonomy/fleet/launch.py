"""``rasauv fleet up`` and ``rasauv fleet down``: a loopback fleet of processes, started and stopped by pid.

``up`` (:func:`start_fleet`) writes the fleet directory (:mod:`autonomy.fleet.plan`),
then starts, each as its own process in its own session (a Ctrl-C in the
terminal does not reach them; ``down`` stops them), with its stdout and
stderr appended to ``logs/<name>.log``:

1. the acoustic channel (``rasauv channel``), listening where the others connect;
2. one emulator per vehicle (``rasauv emulate``), publishing its true state to the channel;
3. one daemon per vehicle (``rasauv daemon``), which connect to their emulator and to the channel.

Each kind starts once the one before has said ``READY=1`` on its notify
socket (:mod:`autonomy.fleet.notify`).  A process that exits or stays
silent past its timeout fails the start: ``up`` stops what it started, says
which process failed with the end of its log, and exits 2.  Once every
daemon is READY the fleet is ``up`` in ``fleet.json`` and ``up`` returns,
leaving it running; with ``--foreground`` it stays, prints each daemon's
mode changes and any process that exits, and stops the fleet on Ctrl-C or
SIGTERM (as pAntler does).

``down`` (:func:`stop_fleet`) stops the daemons first (each commands its
board's safe state and surfacing, saves its snapshot and closes its log),
then the emulators, then the channel: SIGTERM, SIGKILL after the timeout,
each signal only to a pid that still runs its recorded command line
(:mod:`autonomy.fleet.procs`).
"""

from __future__ import annotations

import os
import select
import subprocess
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import IO

from autonomy.fleet.notify import NotifySocket
from autonomy.fleet.plan import FleetPlan, ProcessSpec, Role, write_fleet
from autonomy.fleet.procs import stop_processes, view
from autonomy.fleet.state import FleetPhase, FleetState, ProcessRecord, load_fleet_state, save_fleet_state
from bridge.errors import RasauvError

__all__ = [
    "READY_TIMEOUT_S",
    "STOP_TIMEOUT_S",
    "FleetError",
    "RunningFleet",
    "child_environment",
    "default_fleet_dir",
    "start_fleet",
    "stop_fleet",
]

READY_TIMEOUT_S = {Role.CHANNEL: 30.0, Role.EMULATOR: 60.0, Role.DAEMON: 120.0}
"""How long each kind may take to say READY=1 (a daemon loads its tables; all start at once on 2 cores)."""
BOARD_HEARD_S = 5.0
"""After READY, how long ``up`` waits for each daemon's STATUS to say its board answered (a wiring check)."""
_WAITING_FOR_BOARD = "waiting for the board"
STOP_TIMEOUT_S = 15.0
_LOG_TAIL_LINES = 12

Say = Callable[[str], None]


class FleetError(RasauvError, RuntimeError):
    """A process of the fleet did not start, or the fleet cannot be stopped; the message names it and its log."""


def default_fleet_dir(root: Path = Path("runs"), now: datetime | None = None) -> Path:
    """``runs/fleet-<local time>``, with ``-2``, ``-3`` ... if taken."""
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    path = root / f"fleet-{stamp}"
    n = 2
    while path.exists():
        path = root / f"fleet-{stamp}-{n}"
        n += 1
    return path


def child_environment(
    extra: dict[str, str], environ: dict[str, str] | None = None
) -> tuple[dict[str, str], dict[str, str]]:
    """The environment of a fleet process, and what of it ``up`` set (recorded in ``fleet.json``).

    ``PYTHONPATH`` made absolute (the children run in the fleet directory),
    unbuffered output (the logs are read while the processes run), and no
    notify socket or watchdog of the caller's own systemd.
    """
    env = dict(os.environ if environ is None else environ)
    for key in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID"):
        env.pop(key, None)
    added = {"PYTHONUNBUFFERED": "1", **extra}
    if env.get("PYTHONPATH"):
        added["PYTHONPATH"] = os.pathsep.join(
            str(Path(p).resolve()) if p else p for p in env["PYTHONPATH"].split(os.pathsep)
        )
    env.update(added)
    return env, added


@dataclass
class _Child:
    spec: ProcessSpec
    popen: subprocess.Popen[bytes]
    notify: NotifySocket
    record: ProcessRecord
    log_file: IO[bytes]
    exit_reported: bool = False

    @property
    def exited(self) -> int | None:
        return self.popen.poll()


def _log_tail(path: Path, lines: int = _LOG_TAIL_LINES) -> str:
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        return f"(cannot read {path}: {exc.strerror})"
    tail = text.splitlines()[-lines:]
    return "\n".join(f"  | {line}" for line in tail) if tail else "  | (empty)"


@dataclass
class RunningFleet:
    """A fleet ``up`` has started and still holds: its state, its children, their notify sockets."""

    plan: FleetPlan
    state: FleetState
    children: list[_Child] = field(default_factory=list)

    def save(self, phase: FleetPhase) -> None:
        self.state = self.state.model_copy(update={"phase": phase, "processes": [c.record for c in self.children]})
        save_fleet_state(self.state, self.plan.directory)

    def child(self, name: str) -> _Child:
        return next(c for c in self.children if c.spec.name == name)

    def start(self, spec: ProcessSpec) -> _Child:
        notify = NotifySocket(spec.name)
        env, added = child_environment({"NOTIFY_SOCKET": notify.address})
        spec.log.parent.mkdir(parents=True, exist_ok=True)
        log = open(spec.log, "ab")  # noqa: SIM115 (closed by release())
        log.write(f"--- rasauv fleet up: starting {spec.name}: {' '.join(spec.argv)}\n".encode())
        log.flush()
        popen = subprocess.Popen(
            list(spec.argv),
            cwd=self.plan.directory,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            close_fds=True,
        )
        record = ProcessRecord(
            name=spec.name,
            role=spec.role,
            vehicle_id=spec.vehicle_id,
            pid=popen.pid,
            argv=list(spec.argv),
            env=added,
            cwd=str(self.plan.directory),
            log=str(spec.log),
            config=None if spec.config is None else str(spec.config),
            started_utc=datetime.now(UTC),
        )
        child = _Child(spec, popen, notify, record, log)
        self.children.append(child)
        self.save("starting")
        return child

    def wait_ready(self, group: Sequence[_Child], timeout_s: float) -> None:
        """Until every one of ``group`` said READY=1; FleetError naming the first that exited or the late ones."""
        deadline = time.monotonic() + timeout_s
        while True:
            for c in group:
                c.notify.read()
                code = c.exited
                if code is not None and not c.notify.ready:
                    raise FleetError(
                        f"{c.spec.name} exited with {code} before it was ready; its log {c.spec.log} ends:\n"
                        f"{_log_tail(c.spec.log)}"
                    )
            waiting = [c for c in group if not c.notify.ready]
            if not waiting:
                return
            left = deadline - time.monotonic()
            if left <= 0.0:
                names = ", ".join(c.spec.name for c in waiting)
                tails = "\n".join(f"{c.spec.log}:\n{_log_tail(c.spec.log)}" for c in waiting)
                raise FleetError(f"not ready within {timeout_s:g} s: {names}; their logs end:\n{tails}")
            select.select([c.notify for c in waiting], [], [], min(left, 0.2))

    def board_silent(self, timeout_s: float = BOARD_HEARD_S) -> list[str]:
        """The daemons whose STATUS still says they wait for their board after ``timeout_s`` (none, normally)."""
        deadline = time.monotonic() + timeout_s
        daemons = [c for c in self.children if c.spec.role is Role.DAEMON]
        while True:
            for c in daemons:
                c.notify.read()
            silent = [c for c in daemons if _WAITING_FOR_BOARD in (c.notify.last_status() or _WAITING_FOR_BOARD)]
            left = deadline - time.monotonic()
            if not silent or left <= 0.0:
                return [c.spec.name for c in silent]
            select.select([c.notify for c in silent], [], [], min(left, 0.2))

    def release(self) -> None:
        """Let go of the children (they keep running): close their notify sockets and our ends of their logs."""
        for c in self.children:
            c.notify.close()
            c.log_file.close()

    def stop_all(self, say: Say, timeout_s: float = STOP_TIMEOUT_S) -> None:
        """Stop every child (daemons, emulators, channel), reap them, close everything (a failed start)."""
        for role in (Role.DAEMON, Role.EMULATOR, Role.CHANNEL):
            group = [c for c in self.children if c.spec.role is role and c.exited is None]
            for c, outcome in zip(
                group, stop_processes([(c.popen.pid, c.spec.argv) for c in group], timeout_s), strict=True
            ):
                say(f"{c.spec.name} (pid {c.popen.pid}): {_outcome_text(outcome.how, outcome.seconds)}")
        for c in self.children:
            if c.exited is None:
                c.popen.wait()
        self.release()


def _outcome_text(how: str, seconds: float) -> str:
    if how == "gone":
        return "not running any more"
    if how == "survived":
        return f"still running {seconds:.1f} s after SIGKILL"
    return f"stopped by {how} in {seconds:.1f} s"


def start_fleet(plan: FleetPlan, say: Say, ready_timeout_s: float | None = None) -> RunningFleet:
    """Write ``plan``'s files and start its processes, kind by kind, each kind once the one before is READY.

    The fleet is left running; the caller :meth:`RunningFleet.release`\\ s it
    (``up``) or watches it (``--foreground``).  On a failed start every
    process started is stopped and FleetError says which one failed.
    """
    write_fleet(plan)
    state = FleetState(
        fleet=plan.fleet,
        directory=str(plan.directory),
        scenario=str(plan.scenario_file),
        scenario_source=str(plan.scenario_source),
        epoch_utc=plan.epoch_utc,
        created_utc=plan.created_utc or datetime.now(UTC),
        phase="starting",
        channel_endpoint=plan.channel_endpoint,
        ground_stations={vid: plan.gcs_address(vid) for vid in plan.vehicle_ids},
        processes=[],
    )
    fleet = RunningFleet(plan, state)
    fleet.save("starting")
    specs = plan.processes()
    try:
        for role in (Role.CHANNEL, Role.EMULATOR, Role.DAEMON):
            group = [fleet.start(spec) for spec in specs if spec.role is role]
            timeout = ready_timeout_s if role is Role.DAEMON and ready_timeout_s is not None else READY_TIMEOUT_S[role]
            say(f"started {', '.join(f'{c.spec.name} (pid {c.popen.pid})' for c in group)}; waiting for READY")
            fleet.wait_ready(group, timeout)
        for name in fleet.board_silent():
            vid = name.removeprefix("daemon-")
            say(f"warning: {name} has not heard its board within {BOARD_HEARD_S:g} s (see logs/emulator-{vid}.log)")
    except BaseException as exc:
        say(f"the fleet did not start ({type(exc).__name__}): stopping what was started")
        fleet.stop_all(say)
        fleet.save("failed")
        raise
    fleet.save("up")
    return fleet


def up_report(fleet: RunningFleet, now_utc: datetime | None = None) -> list[str]:
    """What ``up`` prints once the fleet is ready: the processes, the epoch, where ground stations connect."""
    plan, state = fleet.plan, fleet.state
    now = now_utc or datetime.now(UTC)
    lead = (plan.epoch_utc - now).total_seconds()
    epoch = plan.epoch_utc.isoformat().replace("+00:00", "Z")
    when = f"in {lead:.0f} s" if lead > 0 else f"{-lead:.0f} s ago: the vehicles started as each became ready"
    lines = [
        f"fleet {plan.fleet} up in {plan.directory}: {len(plan.vehicle_ids)} vehicles of {plan.scenario.name}, "
        f"mission epoch {epoch} ({when}, autostart)",
        f"  channel     pid {fleet.child('channel').popen.pid:<7}  Zenoh {state.channel_endpoint}",
    ]
    for vid in plan.vehicle_ids:
        emulator, daemon = fleet.child(f"emulator-{vid}"), fleet.child(f"daemon-{vid}")
        status = daemon.notify.last_status() or "ready"
        lines.append(f"  vehicle {vid:<3} emulator pid {emulator.popen.pid}, daemon pid {daemon.popen.pid}: {status}")
    lines.append("ground stations (MAVLink 2 over UDP, unsigned; each vehicle is system <id>, a MAV_TYPE_SUBMARINE):")
    for vid in plan.vehicle_ids:
        lines.append(f"  vehicle {vid:<3} mavproxy.py --master=udpout:{plan.gcs_address(vid)}")
    masters = " ".join(f"--master=udpout:{plan.gcs_address(vid)}" for vid in plan.vehicle_ids)
    lines.append(f"  all in one: mavproxy.py {masters}   (then `vehicle <id>` picks one)")
    lines.append(
        "  QGroundControl: Application Settings > Comm Links > Add, type UDP, a server address per vehicle "
        f"({', '.join(plan.gcs_address(vid) for vid in plan.vehicle_ids)})"
    )
    d = plan.directory
    lines.append(f"logs: {d}/logs/<process>.log; flight logs: {d}/vehicle-<id>/log/*.mcap; state: {d}/fleet.json")
    lines.append(f"then: rasauv fleet status --dir {d}   rasauv fleet down --dir {d}")
    return lines


def watch_fleet(fleet: RunningFleet, stopping: Callable[[], bool], say: Say) -> None:
    """``--foreground``: report each daemon's mode changes and any process that exits, until ``stopping()``."""
    modes: dict[str, str] = {}
    while not stopping():
        for c in fleet.children:
            for message in c.notify.read():
                status = message.get("STATUS")
                if c.spec.role is Role.DAEMON and status:
                    mode = status.split(":", 1)[0].split(" ", 1)[0]
                    if modes.get(c.spec.name) != mode:
                        modes[c.spec.name] = mode
                        say(f"{c.spec.name}: {status}")
            code = c.exited
            if code is not None and not c.exit_reported:
                c.exit_reported = True
                tail = _log_tail(c.spec.log)
                say(f"{c.spec.name} (pid {c.popen.pid}) exited with {code}; its log {c.spec.log} ends:\n{tail}")
        select.select([c.notify for c in fleet.children], [], [], 0.5)


def stop_fleet(directory: Path, say: Say, timeout_s: float = STOP_TIMEOUT_S) -> int:
    """``fleet down``: stop the fleet of ``directory`` by pid, daemons first; 0 once none of it runs, else 1."""
    state = load_fleet_state(directory)
    survivors = 0
    for role in (Role.DAEMON, Role.EMULATOR, Role.CHANNEL):
        targets: list[tuple[int, Sequence[str]]] = []
        names: list[str] = []
        for rec in (p for p in state.processes if p.role is role):
            now = view(rec.pid, rec.argv)
            if now.foreign is not None:
                shown = " ".join(now.foreign)
                say(
                    f"{rec.name}: pid {rec.pid} now runs `{shown[:100]}`, not the fleet's {rec.name}: left alone "
                    "(the fleet's process has exited)"
                )
            elif not now.recorded_alive:
                say(f"{rec.name} (pid {rec.pid}): not running (it had exited)")
            for pid in now.pids:
                targets.append((pid, rec.argv))
                names.append(rec.name if pid == rec.pid else f"{rec.name} (restarted since up)")
        for name, outcome in zip(names, stop_processes(targets, timeout_s), strict=True):
            survivors += outcome.how == "survived"
            say(f"{name} (pid {outcome.pid}): {_outcome_text(outcome.how, outcome.seconds)}")
    d = Path(state.directory)
    if survivors:
        say(f"fleet {state.fleet}: {survivors} process(es) still running after SIGKILL (see above)")
        return 1
    save_fleet_state(state.model_copy(update={"phase": "down"}), directory)
    say(f"fleet {state.fleet} down; logs in {d}/logs/, flight logs in {d}/vehicle-<id>/log/")
    return 0
