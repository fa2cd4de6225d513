"""The emulators' true positions for the real-time acoustic channel: a simulation-only Zenoh feed.

Part of the emulation layer (DESIGN section 3), like the channel it feeds.
In the lockstep simulator the channel asks the emulators for their true state
directly (``autonomy.sim``); in the real-time fleet each emulator is its own
process, so each one publishes its vehicle's true state and the channel
process (``rasauv channel``) keeps the latest of each::

    rasauv/<fleet>/truth/<id>    one TruthSample per publication, a few Hz (5 by default)

Nothing on a vehicle publishes or reads these keys: a daemon subscribes only
``rasauv/<fleet>/acoustic/rx/<id>`` (``bridge.acoustic.transport``) and never
imports this module.  The key is outside the ``acoustic/`` subtree, so no
acoustic wildcard matches it.

The payload is a fixed 44-byte little-endian record (:class:`TruthSample`):
magic ``RT``, version, vehicle id, flags (bit 0: off the acoustic link,
i.e. not fully submerged), three pad bytes, then the UTC time of the state
(s, f64), north and east (m, f64), depth (m, f32) and the velocity over
ground north and east (m/s, f32).  A sample that is short, of another
version, not finite or of another vehicle than its key names is counted and
dropped, never applied.

Between samples the channel dead-reckons each vehicle at its last velocity
(:func:`dead_reckon`: ``p(t) = p0 + v0 (t - t0)``); a vehicle whose last
sample is older than ``stale_after_s`` (or never heard) has no known
position, and the channel delivers none of its frames nor any to it
(:attr:`~vehicle_model.acoustic_channel.LossCause.NO_TRUTH`): an emulator
that stopped is a vehicle that left the water.
"""

from __future__ import annotations

import math
import struct
import threading
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Annotated, Self

import zenoh
from pydantic import Field, field_validator

from bridge.acoustic.transport import ZenohLinkConfig, tx_key
from bridge.errors import DecodeError, InputError
from vehicle_model.acoustic_channel import VehicleTruth

__all__ = [
    "DEFAULT_STALE_AFTER_S",
    "DEFAULT_TRUTH_RATE_HZ",
    "TRUTH_SAMPLE_BYTES",
    "TruthFeedConfig",
    "TruthPublisher",
    "TruthSample",
    "TruthSubscriber",
    "TruthTable",
    "dead_reckon",
    "truth_key",
    "truth_wildcard",
    "vehicle_of_truth_key",
]

DEFAULT_TRUTH_RATE_HZ = 5.0
"""Samples per second per emulator: at 2 m/s a vehicle moves 0.4 m between two, 0.3 ms of sound travel."""
DEFAULT_STALE_AFTER_S = 2.0
"""No sample this long (ten missed at 5 Hz): the channel no longer knows where the vehicle is."""

_MAGIC = b"RT"
_VERSION = 1
_SURFACED = 0x01
_RECORD = struct.Struct("<2sBBB3xdddfff")
TRUTH_SAMPLE_BYTES = _RECORD.size
"""44: the size of every truth sample on the wire."""


def truth_key(fleet: str, vehicle_id: int) -> str:
    """``rasauv/<fleet>/truth/<id>``: where vehicle ``vehicle_id``'s emulator publishes its true state."""
    tx_key(fleet, vehicle_id)  # the one rule for a fleet name in a key expression (a ConfigError if broken)
    return f"rasauv/{fleet}/truth/{vehicle_id}"


def truth_wildcard(fleet: str) -> str:
    tx_key(fleet, 1)
    return f"rasauv/{fleet}/truth/*"


def vehicle_of_truth_key(key: str) -> int | None:
    """The vehicle id at the end of a ``rasauv/<fleet>/truth/<id>`` key, or None if it is not one."""
    head, _, tail = key.rpartition("/")
    if not head.endswith("/truth") or not tail.isdigit():
        return None
    return int(tail)


@dataclass(frozen=True)
class TruthSample:
    """One emulator's true state at ``t_utc_s`` (UTC s since the Unix epoch), in the mission's local NED frame.

    ``north_m``/``east_m`` from the scenario's origin, ``depth_m`` positive
    down, ``vn_mps``/``ve_mps`` the velocity over ground (water-relative
    velocity rotated, plus the current); ``surfaced``: off the acoustic link
    (at the surface, or surfacing or diving).
    """

    vehicle_id: int
    t_utc_s: float
    north_m: float
    east_m: float
    depth_m: float = 0.0
    vn_mps: float = 0.0
    ve_mps: float = 0.0
    surfaced: bool = False

    def __post_init__(self) -> None:
        if not 1 <= self.vehicle_id <= 255:
            raise InputError(f"truth sample: vehicle_id must be 1..255, got {self.vehicle_id}")
        values = (self.t_utc_s, self.north_m, self.east_m, self.depth_m, self.vn_mps, self.ve_mps)
        if not all(math.isfinite(v) for v in values):
            raise InputError(f"truth sample of vehicle {self.vehicle_id}: every figure must be finite, got {values}")

    def encode(self) -> bytes:
        flags = _SURFACED if self.surfaced else 0
        return _RECORD.pack(
            _MAGIC, _VERSION, self.vehicle_id, flags, self.t_utc_s, self.north_m, self.east_m,
            self.depth_m, self.vn_mps, self.ve_mps,
        )  # fmt: skip

    @classmethod
    def decode(cls, data: bytes) -> Self:
        """The sample in ``data``; DecodeError for a wrong length, magic, version, flags or a non-finite figure."""
        if len(data) != TRUTH_SAMPLE_BYTES:
            raise DecodeError(f"truth sample: expected {TRUTH_SAMPLE_BYTES} bytes, got {len(data)}")
        magic, version, vid, flags, t, north, east, depth, vn, ve = _RECORD.unpack(data)
        if magic != _MAGIC:
            raise DecodeError(f"truth sample: expected the magic {_MAGIC!r}, got {magic!r}")
        if version != _VERSION:
            raise DecodeError(f"truth sample: expected version {_VERSION}, got {version} (another rasauv?)")
        if flags & ~_SURFACED:
            raise DecodeError(f"truth sample: unknown flag bits {flags & ~_SURFACED:#04x}")
        try:
            return cls(vid, t, north, east, depth, vn, ve, bool(flags & _SURFACED))
        except InputError as exc:
            raise DecodeError(str(exc)) from None


def dead_reckon(sample: TruthSample, t_utc_s: float) -> tuple[float, float, float]:
    """The position (north, east, depth) m at ``t_utc_s`` at the sample's velocity: p0 + v0 (t - t0)."""
    dt = t_utc_s - sample.t_utc_s
    return (sample.north_m + sample.vn_mps * dt, sample.east_m + sample.ve_mps * dt, sample.depth_m)


class TruthTable:
    """The latest sample of each vehicle, and the channel's :data:`~vehicle_model.acoustic_channel.TruthAt` on it.

    Thread-safe: :meth:`update` runs on Zenoh's threads, :meth:`truth_at` on
    the channel's.  ``counters``: ``applied``, ``drop.unknown_vehicle``,
    ``drop.old`` (a sample older than the one held), and per query
    ``query.unknown`` (never heard) and ``query.stale`` (not heard for
    ``stale_after_s``).
    """

    def __init__(self, vehicle_ids: Sequence[int], stale_after_s: float = DEFAULT_STALE_AFTER_S) -> None:
        if not (math.isfinite(stale_after_s) and stale_after_s > 0.0):
            raise InputError(f"truth table: stale_after_s must be > 0, got {stale_after_s}")
        self.vehicle_ids = frozenset(vehicle_ids)
        self.stale_after_s = stale_after_s
        self.counters: Counter[str] = Counter()
        self._latest: dict[int, TruthSample] = {}
        self._lock = threading.Lock()

    def update(self, sample: TruthSample) -> bool:
        """Hold ``sample`` as its vehicle's latest; False (counted) for a vehicle not in the fleet or an older one."""
        with self._lock:
            if sample.vehicle_id not in self.vehicle_ids:
                self.counters["drop.unknown_vehicle"] += 1
                return False
            held = self._latest.get(sample.vehicle_id)
            if held is not None and sample.t_utc_s < held.t_utc_s:
                self.counters["drop.old"] += 1
                return False
            self._latest[sample.vehicle_id] = sample
            self.counters["applied"] += 1
            return True

    def latest(self, vehicle_id: int) -> TruthSample | None:
        with self._lock:
            return self._latest.get(vehicle_id)

    def truth_at(self, vehicle_id: int, t_utc_s: float) -> VehicleTruth:
        """Where the vehicle is at ``t_utc_s``: dead-reckoned from its latest sample; unknown if none or stale."""
        sample = self.latest(vehicle_id)
        if sample is None or abs(t_utc_s - sample.t_utc_s) > self.stale_after_s:
            with self._lock:
                self.counters["query.unknown" if sample is None else "query.stale"] += 1
            return VehicleTruth((math.nan, math.nan, math.nan), surfaced=False, known=False)
        return VehicleTruth(dead_reckon(sample, t_utc_s), surfaced=sample.surfaced)


class TruthPublisher:
    """An emulator's end of the feed: :meth:`step` publishes the state every ``period_s`` of its own time.

    ``state(t_s)`` builds the sample of the emulator's time ``t_s`` (its state
    after the physics step to ``t_s``, stamped with UTC now).
    ``owns_session``: close the session with the publisher.
    """

    def __init__(
        self,
        session: zenoh.Session,
        fleet: str,
        vehicle_id: int,
        rate_hz: float,
        state: Callable[[float], TruthSample],
        owns_session: bool = False,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise InputError(f"truth feed: rate_hz must be > 0, got {rate_hz}")
        self.key = truth_key(fleet, vehicle_id)
        self.period_s = 1.0 / rate_hz
        self._state = state
        self._session = session
        self._owns_session = owns_session
        self._publisher = session.declare_publisher(self.key)
        self._next_s = -math.inf
        self._closed = False
        self.published = 0

    @property
    def session(self) -> zenoh.Session:
        """The Zenoh session it publishes on (the emulator also reads the other vehicles' states on it)."""
        return self._session

    def step(self, t_s: float) -> bool:
        """Publish if one is due at ``t_s`` (the emulator's time, s); True if a sample went out."""
        if self._closed or t_s < self._next_s:
            return False
        self._next_s = max(self._next_s + self.period_s, t_s)
        self._publisher.put(self._state(t_s).encode())
        self.published += 1
        return True

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._publisher.undeclare()  # type: ignore[no-untyped-call]
        if self._owns_session:
            self._session.close()  # type: ignore[no-untyped-call]

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class TruthSubscriber:
    """The channel's end: every sample on ``rasauv/<fleet>/truth/*`` decoded into a :class:`TruthTable`.

    ``counters``: ``rx``, ``drop.decode`` (not a valid sample),
    ``drop.key`` (a key without a vehicle id, or a sample of another vehicle
    than its key names); the table counts the rest.
    """

    def __init__(self, session: zenoh.Session, fleet: str, table: TruthTable) -> None:
        self.table = table
        self.counters: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._subscriber = session.declare_subscriber(truth_wildcard(fleet), self._on_sample)
        self._closed = False

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self.take(str(sample.key_expr), sample.payload.to_bytes())

    def take(self, key: str, data: bytes) -> bool:
        """One publication (on Zenoh's thread); True if it was applied."""
        with self._lock:
            self.counters["rx"] += 1
        try:
            truth = TruthSample.decode(data)
        except DecodeError:
            with self._lock:
                self.counters["drop.decode"] += 1
            return False
        if vehicle_of_truth_key(key) != truth.vehicle_id:
            with self._lock:
                self.counters["drop.key"] += 1
            return False
        return self.table.update(truth)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._subscriber.undeclare()  # type: ignore[no-untyped-call]

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


Rate = Annotated[float, Field(gt=0.0, le=50.0, allow_inf_nan=False)]


class TruthFeedConfig(ZenohLinkConfig):
    """``[truth]`` of an emulator config: publish the true state for the fleet's channel process.

    The Zenoh session's fields are ``[acoustic.zenoh]``'s (mode,
    ``config_file``, ``listen``, ``connect``); ``fleet`` is required (the
    channel's ``--fleet``), ``rate_hz`` how often (default 5).
    """

    fleet: str
    rate_hz: Rate = DEFAULT_TRUTH_RATE_HZ

    @field_validator("fleet")
    @classmethod
    def _a_key_safe_name(cls, value: str) -> str:
        tx_key(value, 1)  # a ConfigError is a ValueError: reported under [truth.fleet]
        return value
