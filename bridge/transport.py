"""Datagram transports: the bytes under a MAVLink link, on UDP or in memory.

A transport moves whole datagrams and knows nothing of what is in them.  The
real-time processes use :class:`UdpTransport` on loopback or the vehicle's
network; the lockstep simulator uses :func:`memory_pair`, so the same codecs
run over both (DESIGN section 6).  Nothing here blocks: ``receive`` returns
what has arrived, and a real-time loop may wait on ``fileno()``.
"""

from __future__ import annotations

import socket
from collections import deque
from dataclasses import dataclass
from typing import Protocol, Self

from bridge.errors import ConfigError

__all__ = ["DatagramTransport", "MemoryTransport", "UdpAddress", "UdpTransport", "memory_pair", "parse_udp_address"]

_MAX_DATAGRAM = 65535


class DatagramTransport(Protocol):
    def send(self, data: bytes) -> None:
        """Send one datagram (dropped silently if there is nobody to send it to yet)."""

    def receive(self) -> list[bytes]:
        """Every datagram that has arrived since the last call, oldest first; never blocks."""

    def close(self) -> None: ...


@dataclass(frozen=True)
class UdpAddress:
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.host}:{self.port}"


def parse_udp_address(text: str, what: str = "address") -> UdpAddress:
    """``"127.0.0.1:14550"`` -> UdpAddress; a ConfigError names ``what`` otherwise."""
    host, sep, port_text = text.rpartition(":")
    if not sep or not host:
        raise ConfigError(f"{what}: expected HOST:PORT, got {text!r}")
    try:
        port = int(port_text)
    except ValueError:
        raise ConfigError(f"{what}: port must be an integer in 0..65535, got {port_text!r}") from None
    if not 0 <= port <= 65535:
        raise ConfigError(f"{what}: port must be in 0..65535, got {port}")
    return UdpAddress(host, port)


class UdpTransport:
    """A non-blocking UDP socket.

    ``bind`` listens on an address (a board or vehicle that waits to be
    talked to); ``peer`` fixes where datagrams go.  Without a peer it answers
    whoever spoke last, as MAVLink ``udpin`` links do, so a ground station
    that connects later is served without configuration.
    """

    def __init__(self, bind: UdpAddress | None = None, peer: UdpAddress | None = None) -> None:
        if bind is None and peer is None:
            raise ConfigError("udp transport: give a bind address, a peer address, or both")
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        try:
            # No SO_REUSEADDR: on Linux it lets two UDP sockets share a port, and two
            # daemons silently splitting one vehicle's traffic is worse than a refusal.
            if bind is not None:
                self._sock.bind((bind.host, bind.port))
        except OSError as exc:
            self._sock.close()
            raise ConfigError(f"udp transport: cannot bind {bind}: {exc.strerror}") from None
        self._peer: tuple[str, int] | None = (peer.host, peer.port) if peer is not None else None
        self._fixed_peer = peer is not None
        self.bytes_sent = 0
        self.bytes_received = 0
        self.send_errors = 0

    @property
    def local_address(self) -> UdpAddress:
        host, port = self._sock.getsockname()[:2]
        return UdpAddress(str(host), int(port))

    @property
    def peer(self) -> UdpAddress | None:
        return UdpAddress(*self._peer) if self._peer is not None else None

    def fileno(self) -> int:
        return self._sock.fileno()

    def send(self, data: bytes) -> None:
        if self._peer is None:
            return
        try:
            self._sock.sendto(data, self._peer)
            self.bytes_sent += len(data)
        except OSError:
            # A peer that went away (ICMP port unreachable) must not stop the loop.
            self.send_errors += 1

    def receive(self) -> list[bytes]:
        out: list[bytes] = []
        while True:
            try:
                data, addr = self._sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                # Linux reports an earlier send's ICMP error here; the next datagram is still good.
                self.send_errors += 1
                continue
            if not self._fixed_peer:
                self._peer = (addr[0], addr[1])
            self.bytes_received += len(data)
            out.append(data)

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class MemoryTransport:
    """One end of an in-memory datagram pipe (see :func:`memory_pair`)."""

    def __init__(self, inbox: deque[bytes], outbox: deque[bytes]) -> None:
        self._inbox = inbox
        self._outbox = outbox
        self.bytes_sent = 0
        self.bytes_received = 0
        self.closed = False

    def send(self, data: bytes) -> None:
        if not self.closed:
            self._outbox.append(bytes(data))
            self.bytes_sent += len(data)

    def receive(self) -> list[bytes]:
        out = list(self._inbox)
        self._inbox.clear()
        self.bytes_received += sum(map(len, out))
        return out

    def close(self) -> None:
        self.closed = True

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def memory_pair() -> tuple[MemoryTransport, MemoryTransport]:
    """Two connected ends: what one sends, the other receives, in order, losslessly."""
    a_to_b: deque[bytes] = deque()
    b_to_a: deque[bytes] = deque()
    return MemoryTransport(b_to_a, a_to_b), MemoryTransport(a_to_b, b_to_a)
