"""What carries a modem's frames to the channel and back: Zenoh between processes, memory in lockstep.

The water is not a wire: the channel model (``vehicle_model.acoustic_channel``)
sits between the modems and decides who hears what, when.  A modem only
publishes what it transmits and takes what the channel delivers to it:

- Zenoh: vehicle ``<id>`` of fleet ``<fleet>`` publishes each frame on
  ``rasauv/<fleet>/acoustic/tx/<id>`` and hears on
  ``rasauv/<fleet>/acoustic/rx/<id>``; the channel's bridge subscribes
  ``rasauv/<fleet>/acoustic/tx/*`` and publishes on every ``rx/<id>``.  The
  payload is the frame's bytes, nothing else: what a real modem would put in
  the water.  A delivery carries, as its Zenoh attachment, the one-way travel
  time the receiving modem would measure on a synchronised clock
  (:func:`encode_travel_time`: 8 bytes, little-endian float64 seconds).
  Sessions are peers with explicit loopback endpoints and multicast
  scouting off (``config/zenoh/peer.json5``).
- Memory (:class:`MemoryAcousticTransport`): the same interface for the
  lockstep simulator, whose channel runner takes the sent frames with their
  times and delivers into the inbox.

Zenoh calls subscribers on its own threads: frames go through a thread-safe
queue and :meth:`receive` drains it, so the modem runs on the caller's thread.
"""

from __future__ import annotations

import math
import queue
import re
import struct
from collections import deque
from pathlib import Path
from typing import Literal, NamedTuple, Protocol, Self

import zenoh
from pydantic import Field

from bridge.errors import ConfigError
from bridge.shipped import shipped_file
from bridge.tomlconfig import FileSection

__all__ = [
    "DEFAULT_ZENOH_CONFIG",
    "AcousticTransport",
    "Arrival",
    "MemoryAcousticTransport",
    "ZenohAcousticTransport",
    "ZenohLinkConfig",
    "decode_travel_time",
    "encode_travel_time",
    "open_zenoh_session",
    "rx_key",
    "tx_key",
    "tx_wildcard",
    "vehicle_of_tx_key",
    "zenoh_config",
]

DEFAULT_ZENOH_CONFIG = shipped_file("config", "zenoh", "peer.json5")
"""The shipped Zenoh session config (``config/zenoh/peer.json5``): a peer, multicast scouting off."""

_FLEET_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}")


class Arrival(NamedTuple):
    """A frame as the modem hands it up, with the one-way travel time it measured, if it did.

    Modems on synchronised clocks (a PPS-disciplined clock, as WHOI's
    Micro-Modem uses for one-way travel-time navigation) time each frame's
    arrival against its known transmission start: range = c x travel time.
    None where the modem did not measure it (a delivery without the channel's
    attachment, or with one that is not a finite time >= 0).
    """

    frame: bytes
    travel_time_s: float | None = None


class AcousticTransport(Protocol):
    def send(self, frame: bytes, t_s: float) -> None:
        """Put one frame in the water, starting at ``t_s`` on the sender's clock."""

    def receive(self) -> list[Arrival]:
        """Every frame the channel has delivered since the last call, oldest first; never blocks."""

    def close(self) -> None: ...


def _checked_fleet(fleet: str) -> str:
    # A key expression's special characters (/ * $ ? #) in a fleet name would widen or break the keys.
    if not _FLEET_NAME.fullmatch(fleet):
        raise ConfigError(f"fleet name {fleet!r}: expected 1..64 of A-Z a-z 0-9 _ -")
    return fleet


def tx_key(fleet: str, vehicle_id: int) -> str:
    return f"rasauv/{_checked_fleet(fleet)}/acoustic/tx/{vehicle_id}"


def rx_key(fleet: str, vehicle_id: int) -> str:
    return f"rasauv/{_checked_fleet(fleet)}/acoustic/rx/{vehicle_id}"


def tx_wildcard(fleet: str) -> str:
    return f"rasauv/{_checked_fleet(fleet)}/acoustic/tx/*"


_TRAVEL_TIME = struct.Struct("<d")


def encode_travel_time(travel_time_s: float) -> bytes:
    """A delivery's attachment: the one-way travel time, s, as a little-endian float64."""
    return _TRAVEL_TIME.pack(travel_time_s)


def decode_travel_time(data: bytes | None) -> float | None:
    """The travel time of an attachment, or None: none, not 8 bytes, or not a finite time >= 0 (then unused)."""
    if data is None or len(data) != _TRAVEL_TIME.size:
        return None
    (value,) = _TRAVEL_TIME.unpack(data)
    return value if math.isfinite(value) and value >= 0.0 else None


def vehicle_of_tx_key(key: str) -> int | None:
    """The vehicle id at the end of a ``.../acoustic/tx/<id>`` key, or None if it is not one."""
    head, _, tail = key.rpartition("/")
    if not head.endswith("/acoustic/tx") or not tail.isdigit():
        return None
    return int(tail)


class MemoryAcousticTransport:
    """One modem's end in the lockstep simulator: the channel runner takes ``sent`` and calls ``deliver``."""

    def __init__(self, vehicle_id: int) -> None:
        self.vehicle_id = vehicle_id
        self._sent: list[tuple[float, bytes]] = []
        self._inbox: deque[Arrival] = deque()
        self.closed = False

    def send(self, frame: bytes, t_s: float) -> None:
        if not self.closed:
            self._sent.append((t_s, bytes(frame)))

    def receive(self) -> list[Arrival]:
        out = list(self._inbox)
        self._inbox.clear()
        return out

    def take_sent(self) -> list[tuple[float, bytes]]:
        """What the modem transmitted since the last call, as (start time, frame)."""
        out, self._sent = self._sent, []
        return out

    def deliver(self, frame: bytes, travel_time_s: float | None = None) -> None:
        if not self.closed:
            self._inbox.append(Arrival(frame, travel_time_s))

    def close(self) -> None:
        self.closed = True

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ------------------------------------------------------------------ Zenoh

ZenohMode = Literal["peer", "client", "router"]


class ZenohLinkConfig(FileSection):
    """How a process joins the fleet's Zenoh network (``[acoustic.zenoh]`` of a vehicle or fleet config)."""

    fleet: str = "default"
    mode: ZenohMode = "peer"
    config_file: str | None = None
    """A Zenoh JSON5 config (``config/zenoh/peer.json5``); the fields below override it."""
    listen: list[str] = Field(default_factory=list)
    """Endpoints this session listens on, e.g. ``tcp/127.0.0.1:7447``."""
    connect: list[str] = Field(default_factory=list)
    """Endpoints of the sessions to connect to."""


def zenoh_config(
    mode: ZenohMode = "peer",
    listen: list[str] | tuple[str, ...] = (),
    connect: list[str] | tuple[str, ...] = (),
    config_file: str | Path | None = None,
) -> zenoh.Config:
    """A Zenoh config: ``config_file`` if given, then mode and endpoints, multicast scouting always off.

    Multicast scouting does not work on this machine's loopback, and a fleet
    on a vehicle network should connect where it is told, not to whatever
    answers: peers find each other through the explicit endpoints only.
    """
    try:
        config = zenoh.Config.from_file(str(config_file)) if config_file is not None else zenoh.Config()
    except Exception as exc:  # zenoh raises its own ZError for a missing or invalid file
        raise ConfigError(f"{config_file}: not a valid Zenoh config: {exc}") from None
    config.insert_json5("mode", f'"{mode}"')
    config.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        config.insert_json5("listen/endpoints", _json_list(listen))
    if connect:
        config.insert_json5("connect/endpoints", _json_list(connect))
    return config


def _json_list(items: list[str] | tuple[str, ...]) -> str:
    return "[" + ", ".join(f'"{item}"' for item in items) + "]"


def open_zenoh_session(config: ZenohLinkConfig | zenoh.Config) -> zenoh.Session:
    """Open a session; a ConfigError says which endpoint could not be used."""
    if isinstance(config, ZenohLinkConfig):
        _checked_fleet(config.fleet)
        config = zenoh_config(config.mode, config.listen, config.connect, config.config_file)
    try:
        return zenoh.open(config)
    except Exception as exc:  # a port in use, a malformed endpoint: zenoh's ZError
        raise ConfigError(f"cannot open the Zenoh session: {exc}") from None


class ZenohAcousticTransport:
    """One vehicle's modem on Zenoh: publishes ``tx/<id>``, hears ``rx/<id>``.

    ``owns_session``: close the session with the transport (a vehicle
    process); False when several transports share one (the benchmark, tests).
    The ``t_s`` of :meth:`send` does not travel: the channel's bridge stamps
    each frame with its own clock on arrival, as the water would.
    """

    def __init__(self, session: zenoh.Session, fleet: str, vehicle_id: int, owns_session: bool = False) -> None:
        self.vehicle_id = vehicle_id
        self._session = session
        self._owns_session = owns_session
        self._frames: queue.SimpleQueue[Arrival] = queue.SimpleQueue()
        self._publisher = session.declare_publisher(tx_key(fleet, vehicle_id))
        self._subscriber = session.declare_subscriber(rx_key(fleet, vehicle_id), self._on_sample)
        self._closed = False
        self.frames_sent = 0
        self.frames_received = 0

    def _on_sample(self, sample: zenoh.Sample) -> None:
        # On a Zenoh thread: hand the bytes over, nothing else.
        attachment = sample.attachment
        travel = decode_travel_time(None if attachment is None else attachment.to_bytes())
        self._frames.put(Arrival(sample.payload.to_bytes(), travel))

    def send(self, frame: bytes, t_s: float) -> None:
        if not self._closed:
            self._publisher.put(frame)
            self.frames_sent += 1

    def receive(self) -> list[Arrival]:
        out: list[Arrival] = []
        while True:
            try:
                out.append(self._frames.get_nowait())
            except queue.Empty:
                self.frames_received += len(out)
                return out

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        # zenoh's stubs leave undeclare and close unannotated (they return None).
        self._subscriber.undeclare()  # type: ignore[no-untyped-call]
        self._publisher.undeclare()  # type: ignore[no-untyped-call]
        if self._owns_session:
            self._session.close()  # type: ignore[no-untyped-call]

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
