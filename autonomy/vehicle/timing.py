"""Where a vehicle's tick goes: compute time per stage, and which stage made a late tick late.

ArduPilot's scheduler keeps a budget per task and counts the ones that run
over; a vehicle loop here is one sequence of stages per tick, so each stage's
time is measured on a monotonic clock (``time.perf_counter``: the lockstep
simulator's ticks are timed on the wall too, where they say what a vehicle
computer would spend, not when anything happens), and a tick that ends past
its deadline (the daemon knows its period; :func:`charge_overrun`)
counts one overrun against the stage that took longest in it.

Stages (:data:`STAGES`), in the order a tick runs them:

- ``wires``: the board's frames in, the acoustic frames in and out;
- ``ekf``: the frames into the estimator and the obstacle map (with their log lines);
- ``avoidance``: the map's tick, what it tells the fleet, its log lines;
- ``automaton``: the mission's events, the failsafes, the formation's reference;
- ``controller``: the RAS-MPC lookup and the command to the board;
- ``log``: the tick's estimate, decision and command in the flight log;

and the daemon's own, around the loop's (its own :class:`StageTimes`):

- ``gcs``: the ground-station link, its telemetry and the heartbeats;
- ``persist``: the mission snapshot and the estimate written to disk.

Percentiles are over the last :data:`WINDOW` ticks of each stage (ten
minutes at 10 Hz); counts, means and maxima over the whole run.
"""

from __future__ import annotations

import time
from collections import Counter, deque
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

__all__ = ["STAGES", "WINDOW", "StageTimes", "charge_overrun", "merged_figures", "stage_cell", "stages_line"]

STAGES = ("wires", "ekf", "avoidance", "automaton", "controller", "log", "gcs", "persist")
WINDOW = 6000


class StageTimes:
    """Per-stage compute time of a loop's ticks (s); see the module docstring."""

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self._clock = clock
        self.count: Counter[str] = Counter()
        self.total_s: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        self.max_s: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        self.overruns: Counter[str] = Counter()
        self._recent: dict[str, deque[float]] = {s: deque(maxlen=WINDOW) for s in STAGES}
        self._tick: dict[str, float] = {}

    def begin(self) -> float:
        """Start a tick; the time its first stage starts from."""
        self._tick = {}
        return self._clock()

    def lap(self, stage: str, since_s: float) -> float:
        """``stage`` ran from ``since_s`` to now (added to what it ran before in this tick); now."""
        now = self._clock()
        self._tick[stage] = self._tick.get(stage, 0.0) + (now - since_s)
        return now

    def end(self) -> None:
        """The tick is over: each stage's time of it joins the figures."""
        for stage, seconds in self._tick.items():
            self.count[stage] += 1
            self.total_s[stage] += seconds
            self.max_s[stage] = max(self.max_s[stage], seconds)
            self._recent[stage].append(seconds)

    @property
    def last_tick_s(self) -> dict[str, float]:
        """Each stage's time in the last tick (s)."""
        return dict(self._tick)

    def figures(self) -> dict[str, dict[str, Any]]:
        """Per stage it timed: ``ticks``, ``mean_ms``, ``p99_ms`` (recent), ``max_ms``, ``overruns``."""
        out: dict[str, dict[str, Any]] = {}
        for stage in STAGES:
            n = self.count[stage]
            if not n:
                continue
            recent = self._recent[stage]
            out[stage] = {
                "ticks": n,
                "mean_ms": 1e3 * self.total_s[stage] / n,
                "p99_ms": 1e3 * float(np.percentile(np.fromiter(recent, float), 99)),
                "max_ms": 1e3 * self.max_s[stage],
                "overruns": self.overruns[stage],
            }
        return out


def charge_overrun(*timers: StageTimes) -> str | None:
    """A tick ended past its deadline: the stage that took longest in it, over every timer of the tick,
    gets the overrun; that stage (None: nothing was timed)."""
    last = [(seconds, stage, timer) for timer in timers for stage, seconds in timer.last_tick_s.items()]
    if not last:
        return None
    _, stage, timer = max(last, key=lambda x: x[0])
    timer.overruns[stage] += 1
    return stage


def merged_figures(*timers: StageTimes) -> dict[str, dict[str, Any]]:
    """The figures of timers that time different stages, in STAGES order."""
    merged: dict[str, dict[str, Any]] = {}
    for timer in timers:
        merged.update(timer.figures())
    return {stage: merged[stage] for stage in STAGES if stage in merged}


def stage_cell(stage: str, figures: Mapping[str, Any]) -> str:
    """``controller 2.4/89.8``: a stage's p99 and max (ms; ``-`` for a figure a flight log did not have)."""

    def ms(x: object) -> str:
        return f"{x:.1f}" if isinstance(x, int | float) else "-"

    return f"{stage} {ms(figures.get('p99_ms'))}/{ms(figures.get('max_ms'))}"


def stages_line(figures: Mapping[str, Mapping[str, Any]]) -> str:
    """``stages p99/max ms: wires 0.3/2.1, ekf ...``, with each stage's overruns where it had any."""
    parts = []
    for stage, f in figures.items():
        late = f" ({f['overruns']} overruns)" if f.get("overruns") else ""
        parts.append(stage_cell(stage, f) + late)
    return "stages p99/max ms: " + ", ".join(parts)
