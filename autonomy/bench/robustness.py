"""``rasauv bench robustness``: generated missions flown end to end, each judged on its own summary.

Scenario ``i`` is ``rasauv scenario generate --seed S+i --kind KIND`` (kind
``any`` by default: each seed draws its kind), flown by
:func:`autonomy.sim.run_scenario` exactly as ``rasauv sim`` flies it, in
``jobs`` worker processes that each open the vehicle file and the tables
once.  Each run writes into its own directory: a temporary one, removed
afterwards, unless ``keep_dir`` is given (then ``keep_dir/<name>/`` keeps
``scenario.toml`` and the run's summary, logs and picture; only then is the
picture drawn).

A run passes when (:func:`failures` says why not):

- no contact: ``collisions == 0`` (a summary without the figure fails: no
  contact cannot be shown);
- the vehicles kept apart: ``min_separation_m >= 3.0`` (no figure passes
  only with one vehicle);
- the mission ended as it should: ``reached_goal``, or at least one declared
  stop in ``stops`` (each ``{"vehicle", "t_s", "reason"}``: a safe stop the
  autonomy declared, ending the mission short on purpose).

Besides those, each record carries what explains a run: the clearance, the
final modes, the failsafes, the tail of the mode trace, and the figures the
loop reports: ``relaxations`` (spells by kind: ``cohesion``, ``speed``,
``safety_margin``), ``safe_stops`` (spells that reached the safe stop),
``aborts`` (vehicles that went to ABORT) and ``stops``.  These are read
with defaults: a summary without them reads as "not reported" (None, shown
``-``), never as zero, and without ``stops`` as no declared stop.  The bench
measures: it never fails; a run that fails is shown as such, with why.
:data:`CI_SET` is the fixed set ``tests/test_robustness.py`` flies.
"""

from __future__ import annotations

import functools
import shutil
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from autonomy.lookup.tables import LookupTables, ensure_tables
from autonomy.scenario import load_scenario
from autonomy.scenario_gen import GeneratedScenario, GenerationError, Kind, generate_scenario, scenario_toml
from autonomy.sim import run_scenario
from bridge.errors import ConfigError
from vehicle_model import VehicleParams, load_vehicle_params

__all__ = [
    "CI_SET",
    "MIN_SEPARATION_M",
    "RELAXATION_KINDS",
    "RunRecord",
    "RunSpec",
    "failures",
    "fly",
    "fly_all",
    "fly_ci_set",
    "format_robustness",
    "record_from_summary",
    "run_robustness_bench",
    "totals",
]

MIN_SEPARATION_M = 3.0
RELAXATION_KINDS = ("cohesion", "speed", "safety_margin")
"""The kinds of ``relaxations`` in a summary, in the order the controller gives way."""
MODE_TRACE_TAIL = 6
"""How many of the last mode changes a record keeps."""


@dataclass(frozen=True)
class RunSpec:
    """Which generated scenario to fly: ``kind`` None is ``any``."""

    seed: int
    kind: Kind | None = None
    short: bool = False


CI_SET: tuple[RunSpec, ...] = (
    RunSpec(17, Kind.BLOCKED_GAP, short=True),
    RunSpec(46, Kind.LEGS, short=True),
    RunSpec(48, Kind.PAPER, short=True),
    RunSpec(10, Kind.ROCK_FIELD, short=True),
    RunSpec(31, Kind.ROCK_FIELD, short=True),
    RunSpec(79, Kind.WALL_GAP, short=True),
    RunSpec(37, Kind.POLYGONS, short=True),
    RunSpec(60, Kind.WALL_GAP, short=True),
    RunSpec(35, Kind.POLYGONS, short=True),
    RunSpec(58, Kind.CIRCLES, short=True),
    RunSpec(70, Kind.CIRCLES, short=True),
    RunSpec(66, Kind.LEGS, short=True),
)
"""Twelve short missions, every kind at least once, chosen for CI's budget (about 90 s on two cores).

Chosen without flying them: among seeds 1-80 of each kind, the ones with the
shortest path time (length / speed) that between them hold a turn (legs 66:
+56 deg) and a surfacing (legs 46, with a -76 deg turn), a convex (polygons
35) and a non-convex rock (37), a thin (wall_gap 79) and a wide gap (60), and
the paper's thin passage mirrored (paper 48).  In order of their duration_s,
longest first, so that pytest-xdist, handing them out in this order, ends
both workers closer together.  A run that ends at its goal flies 220-350 s
of simulated time (12-17 s on a quiet core); one that declares a stop flies
on until the stall watchdog moves its mission on (500-700 s), and that is
what keeps the set over the budget while some of them do."""


@dataclass(frozen=True)
class RunRecord:
    """One flown scenario, as its summary tells it (None: the summary has no such figure)."""

    scenario: str
    seed: int
    kind: str
    short: bool
    vehicles: int
    reproduce: str
    """The command that writes the scenario file (then ``rasauv sim FILE``)."""
    collisions: int | None = None
    min_separation_m: float | None = None
    min_clearance_m: float | None = None
    reached_goal: bool = False
    final_modes: dict[str, str | None] = field(default_factory=dict)
    relaxations: dict[str, int] | None = None
    """Spells by kind (:data:`RELAXATION_KINDS`); None: not reported."""
    safe_stops: int | None = None
    aborts: int | None = None
    stops: list[dict[str, Any]] = field(default_factory=list)
    """The declared stops, each ``{"vehicle", "t_s", "reason"}``; empty when none (or none reported)."""
    failsafe_actions: list[dict[str, Any]] = field(default_factory=list)
    mode_trace_tail: list[dict[str, Any]] = field(default_factory=list)
    sim_time_s: float | None = None
    wall_time_s: float | None = None
    error: str | None = None
    """The exception that ended the run (a bug to report), if one did."""

    @property
    def failures(self) -> tuple[str, ...]:
        return failures(self)

    @property
    def passed(self) -> bool:
        return not self.failures

    @property
    def ending(self) -> str:
        """How the mission ended: ``goal``, ``stop`` (declared, goal not reached) or ``neither``."""
        if self.reached_goal:
            return "goal"
        return "stop" if self.stops else "neither"

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "ending": self.ending, "passed": self.passed, "failures": list(self.failures)}


def failures(r: RunRecord) -> tuple[str, ...]:
    """Why the run fails the acceptance (the module's three conditions), empty when it passes."""
    if r.error is not None:
        return (f"error: {r.error}",)
    reasons: list[str] = []
    if r.collisions is None:
        reasons.append("contacts not reported (no collisions in the summary)")
    elif r.collisions > 0:
        reasons.append(f"{r.collisions} contact{'' if r.collisions == 1 else 's'}")
    if r.min_separation_m is None:
        if r.vehicles > 1:
            reasons.append("separation not reported (no min_separation_m in the summary)")
    elif r.min_separation_m < MIN_SEPARATION_M:
        reasons.append(f"separation {r.min_separation_m:.2f} m < {MIN_SEPARATION_M:g} m")
    if r.ending == "neither":
        reasons.append(f"goal not reached and no declared stop (final modes: {_modes(r.final_modes)})")
    return tuple(reasons)


def _optional_int(value: object) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def _optional_float(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value)


def _relaxations(value: object) -> dict[str, int] | None:
    """``{"cohesion": n, "speed": n, "safety_margin": n}`` (a kind missing is 0), or None when not reported."""
    if not isinstance(value, Mapping):
        return None
    counts = {str(k): _optional_int(v) or 0 for k, v in value.items()}
    return {**{k: counts.pop(k, 0) for k in RELAXATION_KINDS}, **counts}


def _stops(value: object) -> list[dict[str, Any]]:
    if not isinstance(value, list):
        return []
    return [
        {"vehicle": s.get("vehicle"), "t_s": _optional_float(s.get("t_s")), "reason": str(s.get("reason", ""))}
        for s in value
        if isinstance(s, Mapping)
    ]


def record_from_summary(spec: RunSpec, g: GeneratedScenario, summary: Mapping[str, Any]) -> RunRecord:
    """The figures of one run's ``summary.json``: exactly the keys the module names, each with its default."""
    return RunRecord(
        scenario=g.name,
        seed=spec.seed,
        kind=g.kind.value,
        short=spec.short,
        vehicles=g.fleet.count,
        reproduce=_reproduce(g),
        collisions=_optional_int(summary.get("collisions")),
        min_separation_m=_optional_float(summary.get("min_separation_m")),
        min_clearance_m=_optional_float(summary.get("min_clearance_m")),
        reached_goal=summary.get("reached_goal") is True,
        final_modes=dict(summary.get("final_modes") or {}),
        relaxations=_relaxations(summary.get("relaxations")),
        safe_stops=_optional_int(summary.get("safe_stops")),
        aborts=_optional_int(summary.get("aborts")),
        stops=_stops(summary.get("stops")),
        failsafe_actions=list(summary.get("failsafe_actions") or []),
        mode_trace_tail=list(summary.get("mode_trace") or [])[-MODE_TRACE_TAIL:],
        sim_time_s=_optional_float(summary.get("sim_time_s")),
        wall_time_s=_optional_float(summary.get("wall_time_s")),
    )


def _reproduce(g: GeneratedScenario) -> str:
    short = " --short" if g.short else ""
    return f"rasauv scenario generate --seed {g.seed} --kind {g.kind.value}{short} --out {g.name}.toml"


# --- flying ---


@functools.cache
def _fleet_inputs() -> tuple[VehicleParams, LookupTables]:
    """The vehicle file and the tables, opened once per process (read-only memory maps, shared by every run)."""
    return load_vehicle_params(), ensure_tables(progress=False)


@contextmanager
def _run_dir(keep_dir: Path | None, name: str) -> Iterator[Path]:
    if keep_dir is not None:
        out = keep_dir / name
        if out.exists():
            shutil.rmtree(out)
        out.mkdir(parents=True)
        yield out
        return
    with tempfile.TemporaryDirectory(prefix=f"rasauv-robustness-{name}-") as tmp:
        yield Path(tmp)


def _errored(spec: RunSpec, g: GeneratedScenario | None, exc: Exception) -> RunRecord:
    kind = g.kind.value if g is not None else ("any" if spec.kind is None else spec.kind.value)
    return RunRecord(
        scenario=g.name if g is not None else f"seed {spec.seed}",
        seed=spec.seed,
        kind=kind,
        short=spec.short,
        vehicles=g.fleet.count if g is not None else 0,
        reproduce=_reproduce(g) if g is not None else "",
        error=f"{type(exc).__name__}: {exc}",
    )


def fly(spec: RunSpec, keep_dir: Path | None = None) -> RunRecord:
    """Generate and fly one scenario; an exception in the run is recorded (``error``), not raised."""
    try:
        g = generate_scenario(spec.seed, spec.kind, spec.short)
    except GenerationError as exc:
        return _errored(spec, None, exc)
    params, tables = _fleet_inputs()
    with _run_dir(keep_dir, g.name) as out:
        path = out / "scenario.toml"
        path.write_text(scenario_toml(g), encoding="utf-8")
        try:
            # The picture only where the runs are kept to be looked at.
            result = run_scenario(load_scenario(path), params, tables, out / "run", plot=keep_dir is not None)
        except Exception as exc:  # a bug in the stack is a figure of the bench, reported with the seed that shows it
            return _errored(spec, g, exc)
    return record_from_summary(spec, g, result.summary)


def fly_all(
    specs: Sequence[RunSpec],
    jobs: int = 2,
    keep_dir: Path | None = None,
    progress: Callable[[RunRecord], None] | None = None,
) -> list[RunRecord]:
    """Fly ``specs`` on ``jobs`` processes (1: in this one); the records in the order of ``specs``."""
    if jobs < 1:
        raise ConfigError(f"bench robustness: jobs must be >= 1, got {jobs}")
    ensure_tables(progress=True)  # built here, once, if missing: not by every worker at once
    if jobs == 1:
        records = []
        for spec in specs:
            records.append(fly(spec, keep_dir))
            if progress is not None:
                progress(records[-1])
        return records
    done: dict[int, RunRecord] = {}
    with ProcessPoolExecutor(max_workers=min(jobs, len(specs))) as pool:
        futures = {pool.submit(fly, spec, keep_dir): i for i, spec in enumerate(specs)}
        for future in as_completed(futures):
            done[futures[future]] = future.result()
            if progress is not None:
                progress(done[futures[future]])
    return [done[i] for i in range(len(specs))]


def fly_ci_set(jobs: int = 2, progress: Callable[[RunRecord], None] | None = None) -> list[RunRecord]:
    """:data:`CI_SET`, flown."""
    return fly_all(CI_SET, jobs=jobs, progress=progress)


# --- figures ---


def _min_or_none(values: Sequence[float | None]) -> float | None:
    present = [v for v in values if v is not None]
    return min(present) if present else None


def _sum_or_none(values: Sequence[int | None]) -> int | None:
    present = [v for v in values if v is not None]
    return sum(present) if present else None


def totals(records: Sequence[RunRecord]) -> dict[str, Any]:
    """The campaign in a few figures; a figure no summary reported is None."""
    reported = [r.relaxations for r in records if r.relaxations is not None]
    relaxations: dict[str, int | None] = dict.fromkeys(RELAXATION_KINDS, None if not reported else 0)
    for counts in reported:
        for kind, n in counts.items():
            relaxations[kind] = (relaxations.get(kind) or 0) + n
    return {
        "runs": len(records),
        "passed": sum(r.passed for r in records),
        "contacts": _sum_or_none([r.collisions for r in records]),
        "runs_with_contact": sum((r.collisions or 0) > 0 for r in records),
        "worst_separation_m": _min_or_none([r.min_separation_m for r in records]),
        "worst_clearance_m": _min_or_none([r.min_clearance_m for r in records]),
        "goal_reached": sum(r.ending == "goal" for r in records),
        "declared_stop": sum(r.ending == "stop" for r in records),
        "neither": sum(r.ending == "neither" for r in records),
        "declared_stops": sum(len(r.stops) for r in records),
        "relaxations": relaxations,
        "safe_stops": _sum_or_none([r.safe_stops for r in records]),
        "aborts": _sum_or_none([r.aborts for r in records]),
        "errors": sum(r.error is not None for r in records),
        "failed": [
            {"seed": r.seed, "scenario": r.scenario, "failures": list(r.failures), "reproduce": r.reproduce}
            for r in records
            if not r.passed
        ],
    }


def run_robustness_bench(
    scenarios: int = 20,
    seed0: int = 1,
    short: bool = False,
    kind: Kind | None = None,
    jobs: int = 2,
    keep_dir: Path | None = None,
    progress: Callable[[RunRecord], None] | None = None,
) -> dict[str, Any]:
    """Fly seeds ``seed0 .. seed0 + scenarios - 1``; the figures as a dict (the ``--json`` keys)."""
    if scenarios < 1:
        raise ConfigError(f"bench robustness: scenarios must be >= 1, got {scenarios}")
    specs = [RunSpec(seed0 + i, kind, short) for i in range(scenarios)]
    t0 = time.perf_counter()
    records = fly_all(specs, jobs=jobs, keep_dir=keep_dir, progress=progress)
    return {
        "scenarios": scenarios,
        "seed0": seed0,
        "kind": "any" if kind is None else kind.value,
        "short": short,
        "jobs": jobs,
        "wall_time_s": time.perf_counter() - t0,
        "runs": [r.as_dict() for r in records],
        "totals": totals(records),
    }


# --- for people ---


def _modes(final_modes: Mapping[str, str | None]) -> str:
    """``all RECOVERY``, or each vehicle's: ``1 RECOVERY, 2 ABORT, 3 down``."""
    values = set(final_modes.values())
    if len(values) == 1 and None not in values:
        return f"all {next(iter(values))}"
    return ", ".join(f"{v} {m or 'down'}" for v, m in final_modes.items()) or "-"


def _metres(x: float | None) -> str:
    return "-" if x is None else f"{x:.1f}"


def _with_m(x: float | None) -> str:
    """``1.2 m``, or ``-`` (no obstacle, or not reported)."""
    return "-" if x is None else f"{x:.1f} m"


def _count_or_dash(x: int | None) -> str:
    return "-" if x is None else str(x)


_HEADER = ("seed", "scenario", "n", "contacts", "sep m", "clear m", "end", "relax c/s/m", "safe", "aborts", "result")


def _relax_cell(relaxations: Mapping[str, int] | None) -> str:
    """``cohesion/speed/safety_margin`` spells, ``-`` when not reported (another kind is added after a +)."""
    if relaxations is None:
        return "-"
    cell = "/".join(str(relaxations.get(k, 0)) for k in RELAXATION_KINDS)
    others = ", ".join(f"{k} {v}" for k, v in relaxations.items() if k not in RELAXATION_KINDS and v)
    return cell + (f" + {others}" if others else "")


def _end_cell(r: Mapping[str, Any]) -> str:
    if r["ending"] == "stop":
        first = r["stops"][0]
        more = f" (+{len(r['stops']) - 1})" if len(r["stops"]) > 1 else ""
        return f"stop: vehicle {first['vehicle']} at {_seconds(first['t_s'])}: {first['reason']}{more}"
    return str(r["ending"])


def _seconds(t: float | None) -> str:
    return "-" if t is None else f"{t:g} s"


def _row(r: Mapping[str, Any]) -> tuple[str, ...]:
    result = "pass" if r["passed"] else "FAIL: " + "; ".join(r["failures"])
    return (
        str(r["seed"]),
        r["scenario"],
        str(r["vehicles"]),
        _count_or_dash(r["collisions"]),
        _metres(r["min_separation_m"]),
        _metres(r["min_clearance_m"]),
        _end_cell(r),
        _relax_cell(r["relaxations"]),
        _count_or_dash(r["safe_stops"]),
        _count_or_dash(r["aborts"]),
        result,
    )


def format_robustness(data: Mapping[str, Any]) -> str:
    """The runs as a table and the totals under it ('-': a figure the summaries do not report)."""
    rows = [_HEADER, *(_row(r) for r in data["runs"])]
    widths = [max(len(row[i]) for row in rows) for i in range(len(_HEADER) - 1)]
    lines = [
        f"robustness: {data['scenarios']} generated scenarios (kind {data['kind']}"
        f"{', short' if data['short'] else ''}) from seed {data['seed0']}, {data['jobs']} processes, "
        f"{data['wall_time_s']:.0f} s"
    ]
    for row in rows:
        lines.append("  " + "  ".join(c.ljust(w) for c, w in zip(row[:-1], widths, strict=True)) + "  " + row[-1])
    t = data["totals"]
    relax = ", ".join(f"{k} {_count_or_dash(v)}" for k, v in t["relaxations"].items())
    lines += [
        f"passed {t['passed']} of {t['runs']}; contacts {_count_or_dash(t['contacts'])} "
        f"(in {t['runs_with_contact']} runs); worst separation {_with_m(t['worst_separation_m'])} "
        f"(at least {MIN_SEPARATION_M:g} m); worst clearance {_with_m(t['worst_clearance_m'])}",
        f"ended: goal reached {t['goal_reached']}, declared stop {t['declared_stop']}, neither {t['neither']}; "
        f"errors {t['errors']}",
        f"relaxations (spells): {relax}; safe stops {_count_or_dash(t['safe_stops'])}; "
        f"aborts {_count_or_dash(t['aborts'])}",
    ]
    if t["failed"]:
        lines.append(f"failing runs ({len(t['failed'])}):")
    for f in t["failed"]:
        lines.append(f"  seed {f['seed']} ({f['scenario']}): {'; '.join(f['failures'])}")
        if f["reproduce"]:
            lines.append(f"    reproduce: {f['reproduce']} && rasauv sim {f['scenario']}.toml")
    return "\n".join(lines)
