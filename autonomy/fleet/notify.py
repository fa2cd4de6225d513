"""systemd's side of ``sd_notify``, for ``rasauv fleet up``: one socket per process it starts.

``up`` gives each process ``NOTIFY_SOCKET=@<name>``, an ``AF_UNIX`` datagram
socket in Linux's abstract namespace (no file to leave behind, no path
length limit), and reads ``READY=1`` and ``STATUS=...`` from it as systemd
would (sd_notify(3)): the daemon sends READY once its tables are loaded and
its links open, the emulator and the channel once theirs are.  Once ``up``
has returned (without ``--foreground``) nobody reads the sockets any more;
each process notes the first failed send in its log and carries on.
"""

from __future__ import annotations

import secrets
import socket
from typing import Self

__all__ = ["NotifySocket"]

_MAX_DATAGRAM = 4096


class NotifySocket:
    """A bound abstract ``AF_UNIX`` datagram socket; :meth:`read` drains it into ``messages`` (one dict each)."""

    def __init__(self, label: str) -> None:
        self.name = f"rasauv-fleet-{secrets.token_hex(4)}-{label}"
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._sock.bind(b"\0" + self.name.encode())
        self._sock.setblocking(False)
        self.messages: list[dict[str, str]] = []

    @property
    def address(self) -> str:
        """The ``NOTIFY_SOCKET`` value: ``@`` then the name (sd_notify's spelling of the abstract namespace)."""
        return "@" + self.name

    def fileno(self) -> int:
        return self._sock.fileno()

    def read(self) -> list[dict[str, str]]:
        """Every datagram that arrived since the last call, as KEY -> VALUE; never blocks."""
        new: list[dict[str, str]] = []
        while True:
            try:
                data = self._sock.recv(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            text = data.decode("utf-8", errors="replace")
            new.append(dict(line.split("=", 1) for line in text.splitlines() if "=" in line))
        self.messages.extend(new)
        return new

    @property
    def ready(self) -> bool:
        return any(m.get("READY") == "1" for m in self.messages)

    def last_status(self) -> str | None:
        for m in reversed(self.messages):
            if "STATUS" in m:
                return m["STATUS"]
        return None

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
