"""The fleet's processes by pid, on Linux's ``/proc``: alive, still ours, stopped.

A pid is a number the kernel hands out again once its process has gone, so
a pid in ``fleet.json`` is trusted only while ``/proc/<pid>/cmdline`` is
exactly the command line recorded with it; a process whose command line is
another is not the fleet's, and is never signalled.  The fleet's command
lines name config files inside the fleet directory, so the same command
line running under another pid is this fleet's process too: one restarted
by hand or by a supervisor, as systemd restarts a daemon (``down`` stops it
as well, and ``status`` shows it).

A zombie (exited, not yet reaped by its parent) counts as gone.
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "PROC",
    "ProcessView",
    "StopOutcome",
    "command_line",
    "instances",
    "stop_processes",
    "view",
]

PROC = Path("/proc")


def command_line(pid: int, proc: Path = PROC) -> tuple[str, ...] | None:
    """The command line of a running process, or None: no such process, a zombie, or not readable."""
    try:
        stat = (proc / str(pid) / "stat").read_text()
        raw = (proc / str(pid) / "cmdline").read_bytes()
    except (FileNotFoundError, ProcessLookupError, PermissionError, NotADirectoryError):
        return None
    except OSError:
        return None
    # stat is "pid (comm) S ...": the state follows the last ')' (comm may hold anything, parentheses too).
    state = stat[stat.rfind(")") + 2 :][:1]
    if state in ("Z", "X") or not raw:
        return None
    return tuple(part.decode(errors="surrogateescape") for part in raw.rstrip(b"\0").split(b"\0"))


def instances(argv: Sequence[str], proc: Path = PROC) -> list[int]:
    """Every running process whose command line is exactly ``argv``, by pid."""
    want = tuple(argv)
    found = []
    for entry in proc.iterdir():
        if entry.name.isdigit() and command_line(int(entry.name), proc) == want:
            found.append(int(entry.name))
    return sorted(found)


@dataclass(frozen=True)
class ProcessView:
    """One recorded process as it is now.

    ``recorded_alive``: the recorded pid runs the recorded command line;
    ``foreign``: the recorded pid runs something else (the pid was reused:
    not ours); ``others``: other pids running the recorded command line
    (restarted since ``up``).
    """

    pid: int
    recorded_alive: bool
    foreign: tuple[str, ...] | None
    others: tuple[int, ...]

    @property
    def pids(self) -> tuple[int, ...]:
        """The pids that are this process now (the recorded one first, if it still is)."""
        return ((self.pid,) if self.recorded_alive else ()) + self.others

    @property
    def running(self) -> bool:
        return bool(self.pids)


def view(pid: int, argv: Sequence[str], proc: Path = PROC) -> ProcessView:
    now = command_line(pid, proc)
    alive = now == tuple(argv)
    others = tuple(p for p in instances(argv, proc) if p != pid)
    return ProcessView(pid, alive, None if alive or now is None else now, others)


@dataclass(frozen=True)
class StopOutcome:
    """What happened to one pid: ``how`` is ``SIGTERM``, ``SIGKILL``, ``gone`` (before any signal) or ``survived``."""

    pid: int
    how: str
    seconds: float


def _signal(pid: int, argv: tuple[str, ...], sig: signal.Signals, proc: Path) -> bool:
    """Send ``sig`` to ``pid`` only if it still runs ``argv``; False if it does not (gone, or not ours)."""
    if command_line(pid, proc) != argv:
        return False
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        return False
    return True


def stop_processes(
    targets: Sequence[tuple[int, Sequence[str]]],
    timeout_s: float,
    proc: Path = PROC,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> list[StopOutcome]:
    """SIGTERM each (pid, command line) that still runs it, wait up to ``timeout_s`` for all, SIGKILL the rest.

    Every signal is sent only after checking ``/proc/<pid>/cmdline`` is the
    command line given: a pid that now runs anything else is left alone
    (``gone``).  The outcomes, one per target, in the targets' order.
    """
    start = clock()
    wanted = [(pid, tuple(argv)) for pid, argv in targets]
    termed = {pid: _signal(pid, argv, signal.SIGTERM, proc) for pid, argv in wanted}
    ended: dict[int, float] = {pid: 0.0 for pid, ok in termed.items() if not ok}
    while len(ended) < len(wanted) and clock() - start < timeout_s:
        for pid, argv in wanted:
            if pid not in ended and command_line(pid, proc) != argv:
                ended[pid] = clock() - start
        if len(ended) < len(wanted):
            sleep(0.05)
    outcomes = {}
    for pid, argv in wanted:
        if pid in ended:
            outcomes[pid] = StopOutcome(pid, "SIGTERM" if termed[pid] else "gone", ended[pid])
            continue
        if command_line(pid, proc) != argv:
            outcomes[pid] = StopOutcome(pid, "SIGTERM", clock() - start)
            continue
        _signal(pid, argv, signal.SIGKILL, proc)
        deadline = clock() + 5.0
        while command_line(pid, proc) == argv and clock() < deadline:
            sleep(0.05)
        how = "survived" if command_line(pid, proc) == argv else "SIGKILL"
        outcomes[pid] = StopOutcome(pid, how, clock() - start)
    return [outcomes[pid] for pid, _ in wanted]
