"""``rasauv channel --scenario FILE --fleet NAME``: the water between a real-time fleet's modems, as a process.

The emulation layer's acoustic channel (:class:`vehicle_model.acoustic_channel.ZenohAcousticChannel`)
on the real clock: it subscribes what every vehicle's modem transmits
(``rasauv/<fleet>/acoustic/tx/*``), decides each frame's fate at every other
vehicle from their true positions (delay ``range / c``, range, half duplex,
collisions, surfaced vehicles, random loss: the scenario's ``[comms]``), and
publishes what arrives on ``rasauv/<fleet>/acoustic/rx/<id>`` when its last
bit would.  The true positions come from the emulators' simulation-only
feed (``rasauv/<fleet>/truth/<id>``, :mod:`vehicle_model.truth_feed`: each
``rasauv emulate`` with a ``[truth]`` section), dead-reckoned between
samples; a vehicle not heard for ``stale_after_s`` has no known position
and is off the link (``lost.no_truth``).

The process listens where the vehicles connect (``--listen``, default
``tcp/127.0.0.1:7447``, the shipped ``config/daemon/vehicle-*.toml``'s
``connect``): one Zenoh peer in the middle of a star, no router.  Its clock
is UTC (``time.time``), the one the emulators stamp their samples with.

Output, on stderr for the journal: a ``ready`` line once the session is
open (and ``READY=1`` to ``$NOTIFY_SOCKET``, as the daemon does), one line
per reception decided (``frame 3 -> 1: delivered, 14 m, 9 ms`` or
``lost (surfaced)``; ``--quiet`` leaves them out), a summary every
``report_every_s`` and at the stop (SIGTERM or SIGINT, exit 0).  The
scenario's ``[[faults]]`` are ``rasauv sim``'s and not applied here.
"""

from __future__ import annotations

import math
import signal
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from types import FrameType

import numpy as np

from autonomy.daemon.systemd import SystemdNotifier
from autonomy.scenario import Scenario, load_scenario
from bridge.acoustic.transport import DEFAULT_ZENOH_CONFIG, ZenohLinkConfig, open_zenoh_session, tx_key, tx_wildcard
from bridge.errors import ConfigError
from vehicle_model.acoustic_channel import ChannelConfig, Reception, ZenohAcousticChannel
from vehicle_model.truth_feed import DEFAULT_STALE_AFTER_S, TruthSubscriber, TruthTable, truth_wildcard

__all__ = ["DEFAULT_LISTEN", "ChannelSettings", "reception_line", "run_channel", "serve_channel"]

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
"""Where the shipped vehicle configs connect (``config/daemon/vehicle-*.toml``)."""
ADVANCE_PERIOD_S = 0.005
"""How often the channel decides and delivers: 5 ms, 7.5 m of sound travel."""


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


@dataclass(frozen=True)
class ChannelSettings:
    """What ``rasauv channel`` runs: the scenario (vehicles and ``[comms]``), the fleet, its Zenoh endpoints."""

    scenario: Path
    fleet: str
    listen: tuple[str, ...] = (DEFAULT_LISTEN,)
    connect: tuple[str, ...] = ()
    zenoh_config: Path = DEFAULT_ZENOH_CONFIG
    seed: int | None = None
    """The random losses' seed; None: the scenario's."""
    stale_after_s: float = DEFAULT_STALE_AFTER_S
    report_every_s: float = 60.0
    quiet: bool = False

    def link(self) -> ZenohLinkConfig:
        return ZenohLinkConfig(
            fleet=self.fleet, listen=list(self.listen), connect=list(self.connect), config_file=str(self.zenoh_config)
        )


def _channel_config(scenario: Scenario) -> ChannelConfig:
    comms = scenario.comms
    return ChannelConfig(comms.bitrate_bps, comms.max_range_m, comms.loss_probability)


def _utc(t_s: float) -> str:
    return datetime.fromtimestamp(t_s, UTC).strftime("%H:%M:%S.%f")[:-5]


def reception_line(r: Reception) -> str:
    """One decided reception for the journal: when it started, who to whom, its fate, range and delay."""
    who = f"{_utc(r.transmission.start_s)} frame {r.transmission.source_id} -> {r.receiver_id}"
    if r.loss is None:
        delay_ms = 1e3 * (r.arrival_s - r.transmission.start_s)
        return f"{who}: delivered, {r.range_m:.0f} m, {delay_ms:.0f} ms"
    where = "" if math.isnan(r.range_m) else f", {r.range_m:.0f} m"
    return f"{who}: lost ({r.loss.value}{where})"


class _Tally:
    """What the channel did, per link: ``delivered.<s>-<r>`` and ``lost.<cause>.<s>-<r>``."""

    def __init__(self) -> None:
        self.links: Counter[str] = Counter()

    def add(self, r: Reception) -> None:
        pair = f"{r.transmission.source_id}-{r.receiver_id}"
        self.links["delivered." + pair if r.loss is None else f"lost.{r.loss.value}.{pair}"] += 1


def _summary(channel: ZenohAcousticChannel, table: TruthTable, tally: _Tally, vehicle_ids: Sequence[int]) -> str:
    c = channel.counters
    lost = {k.removeprefix("lost."): n for k, n in sorted(c.items()) if k.startswith("lost.")}
    lost_text = ", ".join(f"{k} {n}" for k, n in lost.items()) or "none"
    delivered = ", ".join(
        f"{k.removeprefix('delivered.').replace('-', '->')} {n}"
        for k, n in sorted(tally.links.items())
        if k.startswith("delivered.")
    )
    now = time.time()
    truth = []
    for vid in vehicle_ids:
        s = table.latest(vid)
        if s is None:
            truth.append(f"{vid} never heard")
            continue
        up = " surfaced" if s.surfaced else ""
        truth.append(f"{vid} N {round(s.north_m)} E {round(s.east_m)}{up} {now - s.t_utc_s:.1f} s ago")
    return (
        f"{c['tx.frame']} frames transmitted, {c['delivered']} receptions delivered ({delivered or 'none'}), "
        f"lost: {lost_text}; truth: {'; '.join(truth)}"
    )


def run_channel(settings: ChannelSettings, duration_s: float | None = None) -> Counter[str]:
    """``rasauv channel``: :func:`serve_channel` until SIGTERM or SIGINT (or ``duration_s``), lines on stderr."""
    stop: list[str] = []

    def _on_signal(signum: int, frame: FrameType | None) -> None:
        stop.append(signal.Signals(signum).name)

    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        return serve_channel(settings, stopping=lambda: stop[0] if stop else None, duration_s=duration_s)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def serve_channel(
    settings: ChannelSettings,
    say: Callable[[str], None] = _stderr,
    stopping: Callable[[], str | None] = lambda: None,
    duration_s: float | None = None,
) -> Counter[str]:
    """Run the channel until ``stopping()`` names a reason (or ``duration_s`` of wall time); its counters.

    A scenario or Zenoh problem at the start is a ConfigError naming the
    scenario file or the endpoint.  The counters are the channel's
    (``tx.frame``, ``delivered``, ``lost.<cause>``), per link
    (``link.delivered.<s>-<r>``, ``link.lost.<cause>.<s>-<r>``) and the truth
    table's (``truth.applied``, ``truth.query.stale`` ...).
    """
    tx_key(settings.fleet, 1)  # a fleet name that is no key is refused before the scenario or the network
    scenario = load_scenario(settings.scenario)
    ids = [v.id for v in scenario.vehicles]
    if not (math.isfinite(settings.report_every_s) and settings.report_every_s > 0.0):
        raise ConfigError(f"report_every_s: expected seconds > 0, got {settings.report_every_s}")
    config = _channel_config(scenario)
    seed = scenario.seed if settings.seed is None else settings.seed
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7447]))
    notifier = SystemdNotifier.from_environ(log=lambda line: say(f"rasauv channel: {line}"))
    try:
        session = open_zenoh_session(settings.link())
    except ConfigError as exc:
        raise ConfigError(
            f"listen {list(settings.listen)}, connect {list(settings.connect)} ({settings.zenoh_config}): {exc}"
        ) from None
    table = TruthTable(ids, settings.stale_after_s)
    tally = _Tally()
    try:
        with (
            TruthSubscriber(session, settings.fleet, table) as truth,
            ZenohAcousticChannel(session, settings.fleet, ids, table.truth_at, config, rng, time.time) as channel,
        ):
            ready = (
                f"ready: fleet {settings.fleet}, vehicles {', '.join(map(str, ids))}; listening on "
                f"{', '.join(settings.listen) or '(none)'}"
                + (f", connecting to {', '.join(settings.connect)}" if settings.connect else "")
                + f"; {config.bitrate_bps:g} bps, max range {config.max_range_m:g} m, loss {config.loss_probability:g}"
                f"; frames from {tx_wildcard(settings.fleet)}, true positions from {truth_wildcard(settings.fleet)}"
            )
            say(f"rasauv channel: {ready}")
            notifier.ready(ready)
            started = time.monotonic()
            next_report = started + settings.report_every_s
            why = stopping()
            while why is None:
                for r in channel.advance():
                    tally.add(r)
                    if not settings.quiet:
                        say(f"rasauv channel: {reception_line(r)}")
                if time.monotonic() >= next_report:
                    next_report += settings.report_every_s
                    line = _summary(channel, table, tally, ids)
                    say(f"rasauv channel: {line}")
                    notifier.status(line)
                time.sleep(ADVANCE_PERIOD_S)
                why = stopping()
                if why is None and duration_s is not None and time.monotonic() - started >= duration_s:
                    why = "duration"
            notifier.stopping(f"stopping ({why})")
            say(f"rasauv channel: stopped ({why}): {_summary(channel, table, tally, ids)}")
            drops = {**truth.counters, **{k: v for k, v in table.counters.items() if k != "applied"}}
            if any(k.startswith("drop.") for k in drops):
                say(f"rasauv channel: truth samples dropped: {dict(sorted(drops.items()))}")
            counters = Counter(channel.counters)
            counters.update({f"link.{k}": v for k, v in tally.links.items()})
            counters.update({f"truth.{k}": v for k, v in table.counters.items()})
            return counters
    finally:
        session.close()  # type: ignore[no-untyped-call]
        notifier.close()
