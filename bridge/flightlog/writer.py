"""Write a flight log: one MCAP file per vehicle per run, JSON messages in ZSTD chunks.

Crash safety.  The mcap library keeps the open chunk in memory and writes it
out when it reaches ``chunk_size`` bytes; at the vehicle's few kB/s that would
be many minutes, all lost when the process is killed.  So the chunk is also
closed on *time*: after every message whose log time is ``chunk_interval_s``
or more past the chunk's first message (``Writer.flush()`` finishes the open
chunk and flushes the file to the operating system, where a SIGKILL cannot
reach it).  A kill loses at most the open chunk, about ``chunk_interval_s`` of
log, plus whatever still waits in the queue (one ``poll_s``).  A power cut can
lose more: the file is not fsync'ed (on a vehicle's flash that costs more than
it saves).  A file cut short has no summary or footer; :mod:`.reader` reads
it to the last whole chunk.

The control loop does not wait for the log.  Writing inline (the default)
costs the loop about 0.1 ms per control step of ten messages, the step that
closes a chunk about 0.7 ms: under 0.2 % of the 0.5 s step budget
(``rasauv bench logging``), with nothing queued to lose or drop, and the
same file on every run of the lockstep simulator.  ``threaded=True`` moves
encoding, compression and file writes to a writer thread draining a bounded
deque every ``poll_s``, for storage whose writes can stall: ``write`` then
only appends, and a full queue drops the message and counts it rather than
block the caller.  The thread shares the interpreter (and its lock) with the
loop, so it saves no CPU, and a loop running faster than real time (the
lockstep simulator) can fill the queue: there, write inline.

Times: ``t_s`` is the vehicle's clock (injected, seconds since its epoch); the
MCAP log time is the same instant in integer nanoseconds.  The writer reads no
clock: the chunk timer runs on log time, and the idle flush (a vehicle that
stops logging still gets its last chunk out) counts the thread's polls.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import struct
import threading
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import CompressionType, IndexType, Writer

from bridge.errors import ConfigError, InputError
from bridge.flightlog.schemas import JsonSchema

__all__ = ["FlightLogWriter", "LogFileError", "WriterStats"]

MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
PROFILE = ""  # no ROS profile: plain JSON channels
NS_PER_S = 1_000_000_000


class LogFileError(ConfigError):
    """A flight log that cannot be opened, written or read (the message names the file)."""


@dataclass(frozen=True)
class WriterStats:
    """What the writer has done so far: messages written, dropped (queue full or after an error), chunks closed."""

    written: int
    dropped: int
    chunks: int
    queued: int
    error: str | None


def _finite(value: Any) -> Any:
    """``value`` with every NaN and infinity replaced by None: JSON has neither, and Foxglove refuses them."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def _json_default(value: Any) -> Any:
    # numpy scalars (np.int64 is no int) and enums that are not str/int subclasses
    item = getattr(value, "item", None)
    if callable(item):
        return item()
    raw = getattr(value, "value", None)
    if isinstance(raw, str | int | float):
        return raw
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _compact_json_encoder() -> Callable[[Any], str]:
    """``json.dumps(obj, separators=(",", ":"), allow_nan=False, default=_json_default)``, built once.

    ``json.dumps`` with any argument builds a JSONEncoder and then the C
    encoder under it on every call: a third of what encoding a small payload
    cost.  The C encoder is made once here, without the circular-reference
    check (our payloads are trees; a cyclic one still ends in RecursionError,
    as it did); where CPython's ``_json`` is missing, one JSONEncoder is reused.
    """
    try:
        from _json import make_encoder
    except ImportError:  # pragma: no cover (CPython always has it)
        return json.JSONEncoder(separators=(",", ":"), allow_nan=False, default=_json_default).encode
    encoder = make_encoder(
        None, _json_default, json.encoder.encode_basestring_ascii, None, ":", ",", False, False, False
    )
    return lambda obj: "".join(encoder(obj, 0))


_to_json = _compact_json_encoder()


def encode_payload(payload: Mapping[str, Any]) -> bytes:
    """The payload as compact JSON, non-finite numbers as null."""
    try:
        text = _to_json(payload)
    except ValueError:  # a NaN or inf somewhere: rare, so the common path pays nothing for it
        text = _to_json(_finite(payload))
    return text.encode()


_MESSAGE_RECORD = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log time, publish time
_MESSAGE_FIELDS_LEN = _MESSAGE_RECORD.size - 9  # the record length counts what follows opcode and length


class _McapWriter(Writer):
    """mcap's Writer whose ``add_message`` writes the Message record with one ``struct.pack``.

    mcap 1.x writes a message in a dozen Python calls (a record object, then
    one ``struct.pack`` and buffer write per field, and a seek back to patch
    the length): more than encoding the JSON.  This does what its
    ``add_message`` does (file statistics, the open chunk's times and message
    index, closing a full chunk) and writes the same bytes, which the tests
    check against mcap's own.  It reaches into mcap's private state, so it
    is used only where that state is as expected; otherwise mcap's method runs.
    """

    def __init__(self, output: IO[bytes], **kwargs: Any) -> None:
        super().__init__(output, **kwargs)
        state = ("_Writer__statistics", "_Writer__chunk_builder", "_Writer__chunk_size")
        builder = getattr(self, "_Writer__chunk_builder", None)
        self._fast = all(hasattr(self, a) for a in state) and hasattr(builder, "record_writer")

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        if not self._fast:
            super().add_message(channel_id, log_time, data, publish_time, sequence)
            return
        stats = self._Writer__statistics  # type: ignore[attr-defined]
        if stats.message_count == 0 or log_time < stats.message_start_time:
            stats.message_start_time = log_time
        if log_time > stats.message_end_time:
            stats.message_end_time = log_time
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1
        chunk = self._Writer__chunk_builder  # type: ignore[attr-defined]
        if chunk.num_messages == 0 or log_time < chunk.message_start_time:
            chunk.message_start_time = log_time
        if log_time > chunk.message_end_time:
            chunk.message_end_time = log_time
        index = chunk.message_indices.get(channel_id)
        if not index:
            index = chunk.message_indices[channel_id] = MessageIndex(channel_id=channel_id, records=[])
        records = chunk.record_writer
        offset = records.count
        index.records.append((log_time, offset))
        chunk.num_messages += 1
        record = _MESSAGE_RECORD.pack(
            Opcode.MESSAGE, _MESSAGE_FIELDS_LEN + len(data), channel_id, sequence, log_time, publish_time
        )
        records.write(record + data)
        if offset + len(record) + len(data) > self._Writer__chunk_size:  # type: ignore[attr-defined]
            self._Writer__finalize_chunk()  # type: ignore[attr-defined]


class FlightLogWriter:
    """A context manager that writes one flight log.

    ``topics`` maps each topic to its schema; all are registered when the file
    opens, so a reader sees every topic the vehicle can log even if some never
    carried a message.  ``metadata`` becomes MCAP metadata records (written at
    once, outside any chunk), e.g. ``{"rasauv.vehicle": {"vehicle_id": "1"}}``.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        topics: Mapping[str, JsonSchema],
        *,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        chunk_interval_s: float = 1.0,
        chunk_size_bytes: int = 4 * 1024 * 1024,
        message_index: bool = False,
        threaded: bool = False,
        queue_size: int = 20_000,
        poll_s: float = 0.05,
    ) -> None:
        if not (chunk_interval_s > 0.0 and math.isfinite(chunk_interval_s)):
            raise InputError(f"chunk_interval_s: expected a finite time > 0 s, got {chunk_interval_s}")
        if queue_size < 1 or not poll_s > 0.0:
            raise InputError(f"expected queue_size >= 1 and poll_s > 0, got {queue_size}, {poll_s}")
        self.path = Path(path)
        self._interval_ns = round(chunk_interval_s * NS_PER_S)
        try:
            self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 (closed by close())
        except OSError as exc:
            raise LogFileError(f"{self.path}: cannot create the flight log: {exc.strerror or exc}") from exc
        self._mcap = _McapWriter(
            self._file,
            chunk_size=chunk_size_bytes,
            compression=CompressionType.ZSTD,
            # message indexes are optional in MCAP (readers fall back to the chunk indexes and scan the
            # chunk); at one-second chunks they are 16 B per message, about a quarter of the file
            index_types=IndexType.ALL if message_index else IndexType.ALL & ~IndexType.MESSAGE,
        )
        self._channels: dict[str, int] = {}
        self._written = 0
        self._dropped = 0
        self._chunks = 0
        self._chunk_start_ns: int | None = None  # log time of the open chunk's first message
        self._error: BaseException | None = None
        self._closed = False
        try:
            self._mcap.start(profile=PROFILE, library="rasauv")
            schema_ids: dict[str, int] = {}
            for topic, schema in topics.items():
                if schema.name not in schema_ids:
                    schema_ids[schema.name] = self._mcap.register_schema(
                        name=schema.name, encoding=SCHEMA_ENCODING, data=schema.encoded()
                    )
                self._channels[topic] = self._mcap.register_channel(
                    topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=schema_ids[schema.name]
                )
            for name, data in (metadata or {}).items():
                self._mcap.add_metadata(name, dict(data))
            self._file.flush()
        except OSError as exc:
            self._file.close()
            raise LogFileError(f"{self.path}: cannot write the flight log: {exc.strerror or exc}") from exc
        self._threaded = threaded
        self._queue: deque[tuple[int, int, Mapping[str, Any]]] = deque()
        self._queue_size = queue_size
        self._poll_s = poll_s
        self._idle_polls_to_flush = max(1, math.ceil(chunk_interval_s / poll_s))
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if threaded:
            self._thread = threading.Thread(target=self._run, name=f"flightlog:{self.path.name}", daemon=True)
            self._thread.start()

    # ------------------------------------------------------------------ caller side

    @property
    def topics(self) -> tuple[str, ...]:
        return tuple(self._channels)

    def write(self, topic: str, t_s: float, payload: Mapping[str, Any]) -> bool:
        """Log ``payload`` on ``topic`` at ``t_s`` (the vehicle's clock); False if it had to be dropped.

        The writer owns ``payload`` from here on (threaded, it is encoded
        later): pass a fresh dict, do not mutate it afterwards.
        """
        channel = self._channels.get(topic)
        if channel is None:
            raise InputError(
                f"flight log {self.path.name}: unknown topic {topic!r}; registered: {', '.join(self._channels)}"
            )
        if not t_s >= 0.0 or t_s == math.inf:
            raise InputError(f"flight log {self.path.name}: log time must be finite and >= 0 s, got {t_s} on {topic}")
        if self._closed or self._error is not None:
            self._dropped += 1
            return False
        t_ns = round(t_s * NS_PER_S)
        if not self._threaded:
            self._add(channel, t_ns, payload)
            return self._error is None
        if len(self._queue) >= self._queue_size:
            self._dropped += 1  # never block the control loop: the newest message is the one lost
            return False
        self._queue.append((channel, t_ns, payload))
        return True

    def stats(self) -> WriterStats:
        return WriterStats(
            self._written,
            self._dropped,
            self._chunks,
            len(self._queue),
            None if self._error is None else f"{type(self._error).__name__}: {self._error}",
        )

    def close(self) -> None:
        """Write what is queued, the last chunk, the summary and the footer; then close the file.

        Raises :class:`LogFileError` if writing failed at any point (the file
        then holds what was written before the failure).
        """
        if self._closed:
            return
        self._closed = True
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
        else:
            self._drain()
        try:
            if self._error is None:
                self._mcap.finish()  # type: ignore[no-untyped-call]  # mcap leaves it unannotated
        except OSError as exc:
            self._error = exc
        finally:
            self._file.close()
        if self._error is not None:
            raise LogFileError(f"{self.path}: writing the flight log failed: {self._error}") from self._error

    def kill(self) -> None:
        """Stop as a killed process stops: keep what is on disk, lose the rest, write no summary or footer.

        The open chunk and anything queued are lost and the file is closed as
        it stands, ending after its last whole chunk: what a SIGKILL leaves
        (the lockstep simulator's daemon crash).  :mod:`.reader` reads it to
        there.  Later writes are dropped and counted, as after :meth:`close`.
        """
        if self._closed:
            return
        self._closed = True
        self._queue.clear()
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
        self._file.close()

    def __enter__(self) -> FlightLogWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc is None:
            self.close()
            return
        with contextlib.suppress(LogFileError):  # already failing: keep the caller's exception, still finish the file
            self.close()

    # ------------------------------------------------------------------ writer side

    def _add(self, channel: int, t_ns: int, payload: Mapping[str, Any]) -> None:
        try:
            data = encode_payload(payload)
        except (TypeError, ValueError):
            self._dropped += 1  # a payload JSON cannot carry is the caller's bug, not a reason to stop logging
            return
        try:
            self._mcap.add_message(channel_id=channel, log_time=t_ns, data=data, publish_time=t_ns)
            self._written += 1
            if self._chunk_start_ns is None:
                self._chunk_start_ns = t_ns
            elif t_ns - self._chunk_start_ns >= self._interval_ns:
                self._close_chunk()
        except OSError as exc:
            self._error = exc
            self._dropped += 1

    def _close_chunk(self) -> None:
        self._mcap.flush()  # type: ignore[no-untyped-call]  # finishes the chunk and flushes the file: from here a kill cannot lose it
        self._chunks += 1
        self._chunk_start_ns = None

    def _drain(self) -> int:
        n = 0
        while self._error is None:
            try:
                channel, t_ns, payload = self._queue.popleft()
            except IndexError:
                break
            self._add(channel, t_ns, payload)
            n += 1
        return n

    def _run(self) -> None:
        idle_polls = 0
        while True:
            stopping = self._stop.wait(self._poll_s)
            if self._drain():
                idle_polls = 0
            else:
                idle_polls += 1
            if self._error is None and self._chunk_start_ns is not None and idle_polls >= self._idle_polls_to_flush:
                try:  # the vehicle stopped logging: get the open chunk out rather than hold it indefinitely
                    self._close_chunk()
                except OSError as exc:
                    self._error = exc
            if stopping:
                self._drain()
                return
            if self._error is not None:
                self._dropped += len(self._queue)
                self._queue.clear()
