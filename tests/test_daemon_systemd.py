"""sd_notify by hand: what arrives on a real notify socket, the watchdog's timing, and never raising."""

from __future__ import annotations

import os
import socket
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from autonomy.daemon.systemd import (
    SystemdNotifier,
    Watchdog,
    notify_address,
    notify_message,
    ping_due,
    watchdog_from_environ,
)


def _received(server: socket.socket) -> list[str]:
    """Every datagram waiting on the fake NOTIFY_SOCKET, decoded."""
    out = []
    while True:
        try:
            out.append(server.recv(4096).decode())
        except BlockingIOError:
            return out


@pytest.fixture
def path_socket(tmp_path: Path) -> Iterator[tuple[socket.socket, str]]:
    """A bound AF_UNIX datagram socket in tmp_path, as systemd's notify socket is (a path)."""
    path = tmp_path / "notify"
    if len(str(path)) > 100:  # sun_path holds 108 bytes
        path = Path("/tmp") / f"rasauv-notify-{uuid.uuid4().hex[:8]}"
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind(str(path))
    server.setblocking(False)
    try:
        yield server, str(path)
    finally:
        server.close()
        path.unlink(missing_ok=True)


@pytest.fixture
def abstract_socket() -> Iterator[tuple[socket.socket, str]]:
    """A bound socket in Linux's abstract namespace, named as ``$NOTIFY_SOCKET`` names it (``@name``)."""
    name = f"rasauv-test-{uuid.uuid4().hex}"
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind(b"\0" + name.encode())
    server.setblocking(False)
    try:
        yield server, "@" + name
    finally:
        server.close()


@pytest.mark.parametrize("which", ["path_socket", "abstract_socket"])
def test_ready_then_status_lines_arrive_in_order(which: str, request: pytest.FixtureRequest) -> None:
    server, address = request.getfixturevalue(which)
    with SystemdNotifier.from_environ({"NOTIFY_SOCKET": address}, pid=1234) as notifier:
        assert notifier.enabled
        assert notifier.ready("tables loaded")
        assert notifier.status("mode A, 3 of 3 vehicles heard")
        assert notifier.stopping()
    assert _received(server) == ["READY=1\nSTATUS=tables loaded", "STATUS=mode A, 3 of 3 vehicles heard", "STOPPING=1"]
    assert notifier.counters["sent"] == 3
    assert notifier.counters["failed"] == 0


def test_a_status_is_one_line_and_the_same_status_is_not_resent(path_socket: tuple[socket.socket, str]) -> None:
    server, address = path_socket
    with SystemdNotifier(notify_address(address)) as notifier:
        assert notifier.status("two\nlines")
        assert not notifier.status("two\nlines")  # the loop calls it every tick
        assert notifier.status("changed")
    assert _received(server) == ["STATUS=two lines", "STATUS=changed"]


def test_extend_timeout_is_in_microseconds(path_socket: tuple[socket.socket, str]) -> None:
    server, address = path_socket
    with SystemdNotifier(notify_address(address)) as notifier:
        assert notifier.extend_timeout(90.0)
        assert not notifier.extend_timeout(-1.0)
    assert _received(server) == ["EXTEND_TIMEOUT_USEC=90000000"]


def test_without_notify_socket_every_call_is_a_noop() -> None:
    notifier = SystemdNotifier.from_environ({}, pid=1234)
    assert not notifier.enabled
    assert not notifier.ready("x")
    assert not notifier.status("x")
    assert not notifier.watchdog_tick(0.0)
    assert not notifier.stopping()
    assert notifier.counters == {}
    notifier.close()


@pytest.mark.parametrize("value", ["", "relative/path", "vsock:2:1234"])
def test_an_address_this_module_does_not_speak_turns_the_notifier_off(value: str) -> None:
    assert notify_address(value) is None


def test_a_vanished_socket_is_counted_and_logged_once_never_raised(path_socket: tuple[socket.socket, str]) -> None:
    server, address = path_socket
    lines: list[str] = []
    notifier = SystemdNotifier(notify_address(address), Watchdog(1.0), log=lines.append)
    assert notifier.ready()
    server.close()
    os.unlink(address)  # systemd gone (or restarted with a new socket)
    assert not notifier.status("after")
    assert not notifier.watchdog_tick(10.0)
    assert not notifier.watchdog_tick(20.0)
    assert notifier.counters["failed"] == 3
    assert len(lines) == 1
    assert address in lines[0]
    notifier.close()


def test_sends_resume_and_say_so_when_the_socket_is_back() -> None:
    path = Path("/tmp") / f"rasauv-notify-{uuid.uuid4().hex[:8]}"
    lines: list[str] = []
    notifier = SystemdNotifier(str(path), log=lines.append)
    assert not notifier.status("nobody listens yet")
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind(str(path))
    server.setblocking(False)
    try:
        assert notifier.status("now someone does")
        assert _received(server) == ["STATUS=now someone does"]
    finally:
        server.close()
        path.unlink()
        notifier.close()
    assert len(lines) == 2
    assert "again" in lines[1]


def test_a_full_socket_queue_does_not_block_the_loop(path_socket: tuple[socket.socket, str]) -> None:
    _server, address = path_socket  # never read: its queue fills up
    with SystemdNotifier(notify_address(address)) as notifier:
        results = [notifier.notify({"STATUS": "x" * 400 + str(i)}) for i in range(2000)]
    assert not all(results)
    assert notifier.counters["failed"] == results.count(False)


def test_a_message_is_key_value_lines() -> None:
    assert notify_message({"READY": "1", "STATUS": "a\nb"}) == b"READY=1\nSTATUS=a b"


# ------------------------------------------------------------------ the watchdog


@pytest.mark.parametrize(
    ("environ", "expected"),
    [
        ({"WATCHDOG_USEC": "5000000"}, Watchdog(5.0)),
        ({"WATCHDOG_USEC": "5000000", "WATCHDOG_PID": "1234"}, Watchdog(5.0)),
        ({"WATCHDOG_USEC": "5000000", "WATCHDOG_PID": "999"}, None),  # armed for another process
        ({"WATCHDOG_USEC": "5000000", "WATCHDOG_PID": "x"}, None),
        ({"WATCHDOG_USEC": "0"}, None),
        ({"WATCHDOG_USEC": "soon"}, None),
        ({}, None),
    ],
)
def test_the_watchdog_is_ours_only_for_our_pid(environ: dict[str, str], expected: Watchdog | None) -> None:
    assert watchdog_from_environ(environ, 1234) == expected


def test_a_ping_is_due_at_half_the_interval() -> None:
    wd = Watchdog(4.0)
    assert wd.ping_period_s == 2.0
    assert ping_due(None, 0.0, wd.ping_period_s)
    assert not ping_due(10.0, 11.999, wd.ping_period_s)
    assert ping_due(10.0, 12.0, wd.ping_period_s)
    assert ping_due(10.0, 9.0, wd.ping_period_s)  # a clock that went back pings rather than falls silent


def test_the_loop_pings_from_its_ticks_at_half_the_interval(path_socket: tuple[socket.socket, str]) -> None:
    server, address = path_socket
    environ = {"NOTIFY_SOCKET": address, "WATCHDOG_USEC": "1000000", "WATCHDOG_PID": "1234"}
    with SystemdNotifier.from_environ(environ, pid=1234) as notifier:
        pinged = [t / 20 for t in range(61) if notifier.watchdog_tick(t / 20)]  # 3 s of 20 Hz ticks
    assert pinged == [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
    assert _received(server) == ["WATCHDOG=1"] * 7
    assert notifier.counters["watchdog"] == 7


def test_a_watchdog_for_another_pid_never_pings(path_socket: tuple[socket.socket, str]) -> None:
    server, address = path_socket
    environ = {"NOTIFY_SOCKET": address, "WATCHDOG_USEC": "1000000", "WATCHDOG_PID": "999"}
    with SystemdNotifier.from_environ(environ, pid=1234) as notifier:
        assert not any(notifier.watchdog_tick(t / 20) for t in range(61))
    assert _received(server) == []


def test_a_failed_ping_is_retried_at_the_next_tick(path_socket: tuple[socket.socket, str]) -> None:
    server, address = path_socket
    notifier = SystemdNotifier("/nonexistent/notify", Watchdog(1.0))
    assert not notifier.watchdog_tick(0.0)
    notifier.address = address  # the socket is reachable again
    assert notifier.watchdog_tick(0.05)
    assert not notifier.watchdog_tick(0.1)
    notifier.close()
    assert _received(server) == ["WATCHDOG=1"]
