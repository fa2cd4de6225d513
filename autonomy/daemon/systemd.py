"""Telling systemd how the daemon is doing: ``sd_notify`` and the watchdog, by hand.

The unit (``deploy/systemd/rasauv@.service``) is ``Type=notify`` with a
``WatchdogSec=``: systemd starts the daemon, waits for ``READY=1`` (tables
loaded, links open), shows its ``STATUS=`` line in ``systemctl status``, and
kills and restarts it when the ``WATCHDOG=1`` pings stop, so a control loop
that hangs (a blocked socket, a deadlock in a library thread) is restarted
instead of leaving the vehicle without commands.  The board's own command
timeout holds the actuators at zero meanwhile.

Why by hand.  The protocol is one datagram of ``KEY=VALUE`` lines sent to
the AF_UNIX socket named by ``$NOTIFY_SOCKET`` (a path, or ``@name`` for
Linux's abstract namespace), see sd_notify(3).  python-systemd (or
sdnotify) would be a C extension or a dependency for fifteen lines; it is
not among ours, and a vehicle image should not need libsystemd headers to
install the daemon.

Rules this module keeps:

- No ``$NOTIFY_SOCKET``: every call is a no-op (run from a shell, a test, or
  a unit that is not ``Type=notify``).
- Nothing raises into the control loop.  The socket is non-blocking (a
  datagram socket whose reader is slow would block ``sendto``); a failed send
  (socket gone, queue full) is counted in ``counters`` and logged through
  the injected sink once per outage, not once per tick.
- The watchdog interval is ``$WATCHDOG_USEC``, for this process only when
  ``$WATCHDOG_PID`` is unset or is our pid (a child that inherited the
  environment must not ping for its parent).  The loop pings from its own
  tick at half the interval, sd_watchdog_enabled(3)'s advice: one late tick
  is tolerated, a stopped loop is not.  :func:`ping_due` is the pure rule;
  :meth:`SystemdNotifier.watchdog_tick` applies it on the caller's monotonic
  clock, so nothing here reads a clock of its own.
"""

from __future__ import annotations

import math
import os
import socket
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Self

__all__ = [
    "SystemdNotifier",
    "Watchdog",
    "notify_address",
    "notify_message",
    "ping_due",
    "watchdog_from_environ",
]

_MAX_STATUS_CHARS = 512
"""A STATUS line longer than this is cut: systemctl shows one line, and the datagram stays small."""


def notify_address(value: str | None) -> str | bytes | None:
    """``$NOTIFY_SOCKET`` as a ``sendto`` address: a filesystem path, or bytes for an abstract ``@name``.

    None for unset, empty or a kind of address this module does not speak
    (``vsock:``, a relative path): the notifier is then off.
    """
    if not value:
        return None
    if value.startswith("@"):
        # Linux's abstract namespace: the name starts with a NUL byte instead of '@'.
        return b"\0" + value[1:].encode()
    if value.startswith("/"):
        return value
    return None


def notify_message(fields: Mapping[str, str]) -> bytes:
    """The datagram: one ``KEY=VALUE`` per line; newlines in a value become spaces (a value is one line)."""
    lines = []
    for key, value in fields.items():
        one_line = " ".join(str(value).splitlines())
        lines.append(f"{key}={one_line}")
    return "\n".join(lines).encode("utf-8", errors="replace")


@dataclass(frozen=True)
class Watchdog:
    """systemd's watchdog for this process: it must hear WATCHDOG=1 within ``interval_s``."""

    interval_s: float

    @property
    def ping_period_s(self) -> float:
        """Half the interval: a ping is due this long after the last one."""
        return self.interval_s / 2.0


def watchdog_from_environ(environ: Mapping[str, str], pid: int) -> Watchdog | None:
    """The watchdog systemd armed for process ``pid``, or None (none armed, another pid's, or unreadable).

    ``$WATCHDOG_USEC`` is a positive integer of microseconds; ``$WATCHDOG_PID``,
    when set, the pid the watchdog is for.
    """
    usec_text = environ.get("WATCHDOG_USEC", "")
    try:
        usec = int(usec_text)
    except ValueError:
        return None
    if usec <= 0:
        return None
    pid_text = environ.get("WATCHDOG_PID")
    if pid_text is not None and pid_text != "":
        try:
            if int(pid_text) != pid:
                return None
        except ValueError:
            return None
    return Watchdog(usec / 1e6)


def ping_due(last_ping_s: float | None, now_s: float, period_s: float) -> bool:
    """Whether a watchdog ping is due at ``now_s`` (monotonic s) after one at ``last_ping_s`` (None: never).

    A clock that reads earlier than the last ping (it should not: monotonic)
    makes a ping due rather than silence the watchdog.
    """
    if last_ping_s is None or now_s < last_ping_s:
        return True
    return now_s - last_ping_s >= period_s


class SystemdNotifier:
    """One process's link to systemd's notify socket (a no-op without one).

    ``counters``: ``sent``, ``failed``, ``sent.<KEY>`` per first field, and
    ``watchdog`` (pings sent).  ``log`` gets one line when sends start
    failing and one when they work again.
    """

    def __init__(
        self,
        address: str | bytes | None,
        watchdog: Watchdog | None = None,
        log: Callable[[str], None] = lambda line: None,
    ) -> None:
        self.address = address
        self.watchdog = watchdog
        self.counters: Counter[str] = Counter()
        self._log = log
        self._sock: socket.socket | None = None
        self._failing = False
        self._last_ping_s: float | None = None
        self._last_status: str | None = None

    @classmethod
    def from_environ(
        cls,
        environ: Mapping[str, str] | None = None,
        pid: int | None = None,
        log: Callable[[str], None] = lambda line: None,
    ) -> Self:
        """The notifier systemd's environment describes (``os.environ`` and this process's pid by default)."""
        env = os.environ if environ is None else environ
        own_pid = os.getpid() if pid is None else pid
        return cls(notify_address(env.get("NOTIFY_SOCKET")), watchdog_from_environ(env, own_pid), log)

    @property
    def enabled(self) -> bool:
        """Whether there is a socket to tell (under systemd with ``Type=notify``)."""
        return self.address is not None

    def notify(self, fields: Mapping[str, str]) -> bool:
        """Send one datagram of ``fields``; True if it went out (False when disabled or failed, never raises)."""
        if self.address is None or not fields:
            return False
        data = notify_message(fields)
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)  # close-on-exec: Python's default
                self._sock.setblocking(False)
            self._sock.sendto(data, self.address)
        except OSError as exc:
            self.counters["failed"] += 1
            if not self._failing:
                self._failing = True
                self._log(f"systemd notify: cannot send to {self._shown_address()}: {exc.strerror or exc}")
            return False
        if self._failing:
            self._failing = False
            self._log(f"systemd notify: sending again after {self.counters['failed']} failed sends in all")
        self.counters["sent"] += 1
        self.counters[f"sent.{next(iter(fields))}"] += 1
        return True

    def ready(self, status: str | None = None) -> bool:
        """READY=1: start-up is done (systemd's start job completes; the watchdog is armed from now)."""
        fields = {"READY": "1"}
        if status is not None:
            fields["STATUS"] = status[:_MAX_STATUS_CHARS]
        sent = self.notify(fields)
        if sent and status is not None:
            self._last_status = fields["STATUS"]
        return sent

    def status(self, text: str) -> bool:
        """STATUS=text, the line ``systemctl status`` shows; the same text as last sent is not resent."""
        text = " ".join(text.splitlines())[:_MAX_STATUS_CHARS]
        if text == self._last_status:
            return False
        sent = self.notify({"STATUS": text})
        if sent:
            self._last_status = text
        return sent

    def stopping(self, status: str | None = None) -> bool:
        """STOPPING=1: shutting down on purpose (a SIGTERM), so systemd does not count it as a failure."""
        fields = {"STOPPING": "1"}
        if status is not None:
            fields["STATUS"] = status[:_MAX_STATUS_CHARS]
        return self.notify(fields)

    def extend_timeout(self, seconds: float) -> bool:
        """EXTEND_TIMEOUT_USEC: the start (building absent tables) or stop needs ``seconds`` more from now."""
        if not (math.isfinite(seconds) and seconds > 0.0):
            return False
        return self.notify({"EXTEND_TIMEOUT_USEC": str(round(seconds * 1e6))})

    def watchdog_ping(self) -> bool:
        """WATCHDOG=1 now (normally through :meth:`watchdog_tick`)."""
        sent = self.notify({"WATCHDOG": "1"})
        if sent:
            self.counters["watchdog"] += 1
        return sent

    def watchdog_tick(self, now_s: float) -> bool:
        """Ping if one is due at ``now_s`` (the loop's monotonic time, s); True if a ping went out.

        Called from every tick of the control loop: a loop that stops
        ticking stops pinging, and systemd restarts the daemon.  A failed
        send is retried at the next tick (the last ping time moves only on
        success).
        """
        if self.watchdog is None or self.address is None:
            return False
        if not ping_due(self._last_ping_s, now_s, self.watchdog.ping_period_s):
            return False
        sent = self.watchdog_ping()
        if sent:
            self._last_ping_s = now_s
        return sent

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _shown_address(self) -> str:
        if isinstance(self.address, bytes):
            return "@" + self.address[1:].decode(errors="replace")
        return str(self.address)
