"""``rasauv bench acoustic``: what the acoustic link costs in bits, CPU, time and frames.

- **Bits per message type**: ours (the 2-bit type tag and the schema's
  fields, in a shared frame) against the same fields packed DCCL-style by
  hand (a 1-byte DCCL id, the same bounded fields, each message padded to
  whole bytes, as DCCL encodes one message per call) and against plain
  structs (4-byte floats, 1-byte enums and counters, a 1-byte id), and the
  state values carried per byte.  The anchor to beat is the 13-byte
  position report that LSTS DUNE's swarm sends every 5 s; what it holds is
  taken as ``DUNE_REPORT_FIELDS`` values (an assumption: see the docs).
- **Codec cost per frame** (us, median of batches): encode and decode of a
  full frame (NAV + OBSTACLE + MODE), unsigned and with the HMAC tag.
- **TDMA cycle** for 3, 5 and 12 vehicles at rate 0 (80 bps, 32-byte frames,
  1500 m, 0.5 s guard): how often each vehicle is heard.
- **Delivered fraction**: a lockstep 3-vehicle run (the paper-fig6 start
  positions, the formation moving along the path at 1.5 m/s) over the
  in-memory channel, under the default loss (0) and a stressed one; with the
  age of the NAVs heard.
- **Zenoh's added latency on loopback**: a frame published by one session
  to a subscriber in a second session (peer to peer over TCP), p50 and p99.
"""

from __future__ import annotations

import math
import socket
import statistics
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import zenoh

from autonomy.metrics import nearest_rank_percentile
from bridge.acoustic.codec import SCHEMAS, FrameCodec, frame_size_bytes
from bridge.acoustic.mac import DEFAULT_GUARD_S, TdmaSchedule
from bridge.acoustic.messages import (
    AcousticMessage,
    FormationPattern,
    MessageType,
    ModeMessage,
    NavMessage,
    ObstacleMessage,
)
from bridge.acoustic.modem import AcousticModem
from bridge.acoustic.transport import ZenohAcousticTransport, open_zenoh_session, tx_key, zenoh_config
from bridge.records import MissionMode
from vehicle_model.acoustic_channel import ChannelConfig, MemoryAcousticChannel, VehicleTruth

__all__ = ["AcousticBenchResult", "run_acoustic_bench"]

RATE_0_BITRATE_BPS = 80.0
RATE_0_FRAME_BYTES = 32
MAX_RANGE_M = 1500.0
DUNE_REPORT_BYTES = 13
DUNE_REPORT_PERIOD_S = 5.0
DUNE_REPORT_FIELDS = 4
"""Taken as time, latitude, longitude and depth: an assumption, not read from DUNE's source."""
STRESSED_LOSS = 0.2
_KEY = bytes(range(32))
_START_NE = {1: (-5.0, 0.0), 2: (-15.0, -6.0), 3: (-15.0, 6.0)}  # config/scenarios/paper-fig6.toml
_SPEED_MPS = 1.5


@dataclass(frozen=True)
class MessageBits:
    message: str
    fields: int
    bits: int
    """Ours: the type tag and the fields, inside a shared frame."""
    dccl_style_bits: int
    struct_bits: int
    values_per_byte: float


@dataclass(frozen=True)
class CodecCost:
    frame: str
    bytes: int
    encode_us: float
    decode_us: float


@dataclass(frozen=True)
class TdmaCycle:
    vehicles: int
    slot_s: float
    cycle_s: float
    nav_bits_per_s_per_vehicle: float
    """NAV state each vehicle gets through: one NAV per cycle."""


@dataclass(frozen=True)
class DeliveryRun:
    loss_probability: float
    sim_s: float
    frames_sent: int
    receptions: int
    delivered: int
    delivered_fraction: float
    lost: dict[str, int]
    nav_age_s_mean: float
    """Age of the newest NAV of each neighbour, averaged over the run's ticks."""


@dataclass(frozen=True)
class AcousticBenchResult:
    messages: tuple[MessageBits, ...]
    dune_report_bits: int
    dune_report_period_s: float
    dune_values_per_byte: float
    nav_frame_bytes: int
    """One NAV alone in a frame: header, NAV, padding, CRC."""
    full_frame_bytes: int
    """NAV + OBSTACLE + MODE + SURFACE with the HMAC tag: the worst case at rate 0."""
    hmac_cost_bits: int
    codecs: tuple[CodecCost, ...]
    tdma: tuple[TdmaCycle, ...]
    delivery: tuple[DeliveryRun, ...]
    default_loss_delivered_fraction: float
    zenoh_latency_us_p50: float
    zenoh_latency_us_p99: float
    zenoh_samples: int

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


# ------------------------------------------------------------------ bits

_NAV = NavMessage(1234.5, 150.0, -12.0, 0.3, 1.5, 160.0, 4)
_OBSTACLE = ObstacleMessage(150.0, -8.0, 18.0, 0.8)
_MODE = ModeMessage(4, MissionMode.B, FormationPattern.TRANSVERSAL_LINE, 12.0)


def _message_bits() -> list[MessageBits]:
    out = []
    for t, schema in SCHEMAS.items():
        field_bits = sum(f.bits for f in schema.fields)
        # DCCL: a 1-byte id (ids < 128), the bounded fields, the message padded to whole bytes.
        dccl = 8 * math.ceil((8 + field_bits) / 8)
        # A plain struct: 4-byte floats, 1-byte counters and enums (resolution 1), a 1-byte id.
        struct = 8 + sum(8 if f.resolution == 1 else 32 for f in schema.fields)
        out.append(
            MessageBits(t.name, len(schema.fields), schema.bits, dccl, struct, len(schema.fields) / (schema.bits / 8))
        )
    return out


# ------------------------------------------------------------------ codec cost


def _median_us(batch: Callable[[], None], n: int, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        batch()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) / n * 1e6


def _codec_costs(n: int, repeats: int) -> list[CodecCost]:
    messages: list[AcousticMessage] = [_NAV, _OBSTACLE, _MODE]
    out = []
    for name, key in (("nav+obstacle+mode", None), ("nav+obstacle+mode, hmac", _KEY)):
        tx = FrameCodec(RATE_0_FRAME_BYTES, key=key)
        frames = [tx.encode(1, k, messages) for k in range(n)]

        def encode(tx: FrameCodec = tx) -> None:
            for k in range(n):
                tx.encode(1, k, messages)

        def decode(key: bytes | None = key, frames: list[bytes] = frames) -> None:
            # A fresh codec per batch: the replay window must not refuse the second batch.
            rx = FrameCodec(RATE_0_FRAME_BYTES, key=key, replay_window=1)
            for f in frames:
                rx.decode(f, 1300.0)

        out.append(CodecCost(name, len(frames[0]), _median_us(encode, n, repeats), _median_us(decode, n, repeats)))
    return out


# ------------------------------------------------------------------ TDMA


def _tdma(n: int) -> TdmaCycle:
    s = TdmaSchedule.for_fleet(range(1, n + 1), RATE_0_BITRATE_BPS, RATE_0_FRAME_BYTES, MAX_RANGE_M, DEFAULT_GUARD_S)
    return TdmaCycle(n, s.slot_s, s.cycle_s, SCHEMAS[MessageType.NAV].bits / s.cycle_s)


# ------------------------------------------------------------------ delivery


def _position(vehicle_id: int, t_s: float) -> tuple[float, float]:
    n0, e0 = _START_NE[vehicle_id]
    return n0 + _SPEED_MPS * t_s, e0


def _truth(vehicle_id: int, t_s: float) -> VehicleTruth:
    n, e = _position(vehicle_id, t_s)
    return VehicleTruth((n, e, 0.0))


def _delivery_run(loss_probability: float, sim_s: float, seed: int = 1) -> DeliveryRun:
    ids = sorted(_START_NE)
    config = ChannelConfig(RATE_0_BITRATE_BPS, MAX_RANGE_M, loss_probability)
    channel = MemoryAcousticChannel(ids, _truth, config, np.random.default_rng(seed))
    schedule = TdmaSchedule.for_fleet(ids, RATE_0_BITRATE_BPS, RATE_0_FRAME_BYTES, MAX_RANGE_M)
    modems = [AcousticModem(v, channel.transport(v), schedule) for v in ids]
    newest: dict[tuple[int, int], float] = {}
    ages: list[float] = []
    dt_s = 0.1
    for k in range(round(sim_s / dt_s)):
        t = k * dt_s
        for m in modems:
            n, e = _position(m.vehicle_id, t)
            m.send(NavMessage(t, n, e, 0.0, _SPEED_MPS, n + 5.0, 0))
            m.tick(t)
        channel.advance(t)
        for m in modems:
            for r in m.poll(t):
                if isinstance(r.message, NavMessage):
                    newest[(m.vehicle_id, r.source_id)] = r.message.t_s
        if t >= schedule.cycle_s * 2:  # once every vehicle has been heard: the steady state
            ages.extend(t - t_nav for t_nav in newest.values())
    c = channel.counters
    lost = {k.removeprefix("lost."): v for k, v in sorted(c.items()) if k.startswith("lost.")}
    receptions = c["delivered"] + sum(lost.values())
    return DeliveryRun(
        loss_probability,
        sim_s,
        c["tx.frame"],
        receptions,
        c["delivered"],
        c["delivered"] / receptions if receptions else math.nan,
        lost,
        statistics.fmean(ages) if ages else math.nan,
    )


# ------------------------------------------------------------------ Zenoh latency


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _zenoh_latencies_us(n: int) -> list[float]:
    """Publish on one session, hear on another: perf_counter at ``send`` to the subscriber's callback."""
    port = _free_port()
    listener = open_zenoh_session(zenoh_config("peer", listen=[f"tcp/127.0.0.1:{port}"]))
    try:
        talker = open_zenoh_session(zenoh_config("peer", connect=[f"tcp/127.0.0.1:{port}"]))
        try:
            return _measure(listener, talker, n)
        finally:
            talker.close()  # type: ignore[no-untyped-call]
    finally:
        listener.close()  # type: ignore[no-untyped-call]


def _measure(listener: zenoh.Session, talker: zenoh.Session, n: int) -> list[float]:
    heard = threading.Event()
    arrival: list[float] = []

    def on_sample(sample: zenoh.Sample) -> None:
        arrival.append(time.perf_counter())
        heard.set()

    subscriber = listener.declare_subscriber(tx_key("bench", 1), on_sample)
    frame = FrameCodec().encode(1, 0, [_NAV, _OBSTACLE, _MODE])
    out: list[float] = []
    with ZenohAcousticTransport(talker, "bench", 1) as transport:
        # Routes take a moment to form: wait until a frame gets through before timing.
        deadline = time.monotonic() + 5.0
        while not heard.wait(0.05) and time.monotonic() < deadline:
            transport.send(frame, 0.0)
        time.sleep(0.05)
        for _ in range(n):
            heard.clear()
            arrival.clear()
            t0 = time.perf_counter()
            transport.send(frame, 0.0)
            if heard.wait(1.0) and arrival:
                out.append((arrival[0] - t0) * 1e6)
            time.sleep(0.002)
    subscriber.undeclare()  # type: ignore[no-untyped-call]
    return out


def run_acoustic_bench(quick: bool = False) -> AcousticBenchResult:
    n, repeats = (300, 3) if quick else (3000, 5)
    sim_s = 300.0 if quick else 1200.0
    all_four: list[MessageType] = list(MessageType)
    delivery = (_delivery_run(0.0, sim_s), _delivery_run(STRESSED_LOSS, sim_s))
    latencies = _zenoh_latencies_us(100 if quick else 1000)
    return AcousticBenchResult(
        messages=tuple(_message_bits()),
        dune_report_bits=8 * DUNE_REPORT_BYTES,
        dune_report_period_s=DUNE_REPORT_PERIOD_S,
        dune_values_per_byte=DUNE_REPORT_FIELDS / DUNE_REPORT_BYTES,
        nav_frame_bytes=frame_size_bytes([MessageType.NAV]),
        full_frame_bytes=frame_size_bytes(all_four, authenticated=True),
        hmac_cost_bits=8 * (frame_size_bytes(all_four, True) - frame_size_bytes(all_four, False)),
        codecs=tuple(_codec_costs(n, repeats)),
        tdma=tuple(_tdma(k) for k in (3, 5, 12)),
        delivery=delivery,
        default_loss_delivered_fraction=delivery[0].delivered_fraction,
        zenoh_latency_us_p50=nearest_rank_percentile(latencies, 0.5),
        zenoh_latency_us_p99=nearest_rank_percentile(latencies, 0.99),
        zenoh_samples=len(latencies),
    )
