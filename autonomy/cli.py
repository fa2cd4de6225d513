"""The rasauv command line.

Each subcommand is a small function over the library; output for people by
default, --json where a script or a later check reads it (those keys are a
contract).  Degrees appear here and in config files only.

Nothing a user types ends in a traceback.  argparse refuses a value of the
wrong syntax, not finite or out of range (exit 2, naming the option); an
actuator value is checked against the vehicle file once it is loaded; a
RasauvError from the library is the user's to fix (exit 2, its message).
Anything else is a bug: one line and exit 1, or the traceback with --debug.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from autonomy.lookup.spec import DEFAULT_SPEC_FILE
from bridge.errors import RasauvError
from bridge.shipped import shipped_file
from vehicle_model import ModelCoefficients, load_vehicle_params, speed_step, steady_turn
from vehicle_model.params import DEFAULT_VEHICLE_FILE

__all__ = ["CommandLineError", "main"]

# Upper bounds of the sizes, so that a slip of the keyboard is refused instead of
# running out of memory or for days: the largest batch takes 0.65 GB.
MAX_TRAJECTORIES = 1_000_000
MAX_HORIZON_S = 3600.0
MAX_REPEATS = 1000
MAX_TRIALS = 10_000
MAX_JOBS = 64
MAX_SEEDS = 100
MAX_SCENARIOS = 1000
MAX_SCENARIO_SEED = 2**32 - 1


class CommandLineError(RasauvError, ValueError):
    """A command-line value that the loaded files refuse; reported like any RasauvError."""


# --- argparse types: syntax and finiteness, with messages that say what was expected ---


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _positive(requirement: str) -> Callable[[str], float]:
    """A finite number > 0; ``requirement`` says why, as the message."""

    def parse(text: str) -> float:
        value = _number(text)
        if value <= 0.0:
            raise argparse.ArgumentTypeError(f"{requirement}, got {text}")
        return value

    return parse


def _non_negative(requirement: str) -> Callable[[str], float]:
    def parse(text: str) -> float:
        value = _number(text)
        if value < 0.0:
            raise argparse.ArgumentTypeError(f"{requirement}, got {text}")
        return value

    return parse


def _number_in(low: float, high: float, unit: str) -> Callable[[str], float]:
    def parse(text: str) -> float:
        value = _number(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected {low:g} to {high:g} {unit}, got {text}")
        return value

    return parse


def _whole(low: int, high: int) -> Callable[[str], int]:
    """A whole number in [low, high]; 2.5 or 1e4 is refused, not rounded."""

    def parse(text: str) -> int:
        expected = f"expected a whole number from {low} to {high}"
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{expected}, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{expected}, got {value}")
        return value

    return parse


def _writable_file(what: str) -> Callable[[str], str]:
    """A file ``what`` can be written to: checked before a run of minutes, not after it.

    Every refusal is one line naming the path; an OS error while looking
    (a name too long, a loop of links) is a refusal too, never a traceback.
    """

    def parse(text: str) -> str:
        expected = f"expected a file to write {what} to"
        if not text:
            raise argparse.ArgumentTypeError(f"{expected}, got an empty name")
        if "\0" in text:
            raise argparse.ArgumentTypeError(f"{expected}, got a name with a NUL character: {text!r}")
        path = Path(text)
        try:
            if path.is_dir():
                raise argparse.ArgumentTypeError(f"{text} is a directory; {expected}")
            if not path.parent.is_dir():
                raise argparse.ArgumentTypeError(
                    f"{path.parent} is not a directory; expected FILE in an existing directory"
                )
        except OSError as exc:
            raise argparse.ArgumentTypeError(f"{text}: {exc.strerror}; {expected}") from None
        if not os.access(path.parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
            raise argparse.ArgumentTypeError(f"{text}: permission denied; {expected}")
        return text

    return parse


_output_file = _writable_file("the figures")
_scenario_out_file = _writable_file("the scenario")


# --- checks against the vehicle file, once it is loaded ---


def _check_rpm(option: str, rpm: float, k: ModelCoefficients, vehicle: str) -> None:
    """Refuse, not clamp: a figure for a rate the propeller cannot turn is not the one asked for."""
    if not k.rpm_min <= rpm <= k.rpm_max:
        raise CommandLineError(
            f"{option} {rpm:g} is beyond the propeller's limits: expected {k.rpm_min:g} to {k.rpm_max:g} rpm "
            f"([propeller] rpm_min and rpm_max in {vehicle})"
        )


def _check_rudder(rudder_deg: float, k: ModelCoefficients, vehicle: str) -> None:
    # compared in radians: the limit is stored in radians, and 13.6 deg must pass at 13.6
    if abs(math.radians(rudder_deg)) > k.rudder_max_rad:
        limit = math.degrees(k.rudder_max_rad)
        raise CommandLineError(
            f"--rudder {rudder_deg:g} is beyond the rudder's limit: expected -{limit:g} to {limit:g} deg "
            f"([rudder] max_deg in {vehicle})"
        )


# --- output ---


def _emit(data: dict[str, object], as_json: bool, title: str) -> None:
    if as_json:
        print(json.dumps(data, indent=2, allow_nan=False))
        return
    print(title)
    width = max(len(k) for k in data)
    for key, value in data.items():
        shown = f"{value:.6g}" if isinstance(value, float) else ("-" if value is None else value)
        print(f"  {key:<{width}}  {shown}")


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _write_json(path: str | None, data: Mapping[str, object]) -> None:
    if not path:
        return
    try:
        Path(path).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    except OSError as exc:
        raise CommandLineError(f"--json {path}: cannot write the figures: {exc.strerror}") from None


def _cell(value: object) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        # a rate of millions reads better as 3,912,346 than as 3.912e+06
        return f"{value:,.0f}" if abs(value) >= 1e5 else f"{value:.4g}"
    if isinstance(value, list):
        return ", ".join(_cell(v) for v in value)
    return "-" if value is None else str(value)


def _flat(data: Mapping[str, Any], prefix: str = "") -> dict[str, object]:
    """Nested figures (rejected_outliers: {...}) as rows of their own: rejected_outliers.outliers."""
    rows: dict[str, object] = {}
    for key, value in data.items():
        if isinstance(value, Mapping):
            rows.update(_flat(value, f"{prefix}{key}."))
        else:
            rows[f"{prefix}{key}"] = value
    return rows


def _judged(targets: Mapping[str, tuple[str, float]], verdicts: Mapping[str, bool] | None) -> dict[str, list[str]]:
    """figure -> [target, met] for a run the targets are set for; nothing for any other run."""
    if verdicts is None:
        return {}
    return {key: [f"{comparison} {_cell(bound)}", _cell(verdicts[key])] for key, (comparison, bound) in targets.items()}


def _print_figures(title: str, figures: Mapping[str, Any], judged: Mapping[str, list[str]], targets_for: str) -> None:
    """A table, one figure a row; the target and whether it is met in columns, when the run is the target's."""
    rows = [[key, _cell(value), *judged.get(key, ["", ""])] for key, value in _flat(figures).items()]
    header = ["figure", "measured", "target", "met"]
    if not judged:
        rows = [row[:2] for row in rows]
        header = header[:2]
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]
    print(title)
    for row in [header, *rows]:
        print("  " + "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())
    if not judged and targets_for:
        print(f"  (not judged against the targets: they are set for {targets_for})")


def _print_rows(title: str, rows: Sequence[Mapping[str, Any]]) -> None:
    """Records of one kind (a benchmark's per-message figures) as a table with a column per field."""
    if not rows:
        return
    header = list(rows[0])
    cells = [header] + [[_cell(row[key]) for key in header] for row in rows]
    widths = [max(len(line[i]) for line in cells) for i in range(len(header))]
    print(title)
    for line in cells:
        print("  " + "  ".join(cell.ljust(w) for cell, w in zip(line, widths, strict=True)).rstrip())


def _without(data: Mapping[str, Any], *keys: str) -> dict[str, Any]:
    return {key: value for key, value in data.items() if key not in keys}


# --- the commands ---


def _cmd_model_turn(args: argparse.Namespace) -> int:
    k = load_vehicle_params(args.vehicle).coefficients
    _check_rpm("--rpm", args.rpm, k, args.vehicle)
    _check_rudder(args.rudder, k, args.vehicle)
    t = steady_turn(k, args.rpm, math.radians(args.rudder))
    data: dict[str, object] = {
        "rpm": t.rpm,
        "rudder_deg": math.degrees(t.rudder_rad),
        "u_mps": t.u_mps,
        "v_mps": t.v_mps,
        "r_radps": t.r_radps,
        "speed_mps": t.speed_mps,
        "diameter_m": _finite_or_none(t.diameter_m),
    }
    _emit(data, args.json, f"steady turn of {Path(args.vehicle).stem} (positive rudder = starboard)")
    return 0


def _cmd_model_step(args: argparse.Namespace) -> int:
    k = load_vehicle_params(args.vehicle).coefficients
    _check_rpm("--rpm", args.rpm, k, args.vehicle)
    _check_rpm("--from-rpm", args.from_rpm, k, args.vehicle)
    s = speed_step(k, args.rpm, args.from_rpm)
    data: dict[str, object] = {
        "from_rpm": s.from_rpm,
        "to_rpm": s.to_rpm,
        "initial_speed_mps": s.initial_speed_mps,
        "steady_speed_mps": s.steady_speed_mps,
        "rise_time_90_s": s.rise_time_90_s,
    }
    _emit(data, args.json, f"speed step of {Path(args.vehicle).stem}")
    return 0


def _cmd_bench_model(args: argparse.Namespace) -> int:
    from autonomy.bench.model import DEFAULT, run_model_bench

    r = run_model_bench(trajectories=args.trajectories, horizon_s=args.horizon, repeats=args.repeats, quick=args.quick)
    data = r.as_dict()
    _write_json(args.json_file, data)
    judged: dict[str, list[str]] = {}
    if r.target_batch_s is not None:
        judged["batch_s_median"] = [f"< {r.target_batch_s:g}", _cell(r.meets_target)]
    title = f"batch RK4: {r.trajectories} trajectories x {r.horizon_s:g} s at {r.dt_s:g} s, median of {r.repeats} runs"
    figures = _without(data, "trajectories", "horizon_s", "dt_s", "repeats", "target_batch_s", "meets_target")
    _print_figures(title, figures, judged, f"{DEFAULT.trajectories} trajectories x {DEFAULT.horizon_s:g} s")
    return 0


def _cmd_tables_build(args: argparse.Namespace) -> int:
    from autonomy.lookup.build import build_tables
    from autonomy.lookup.spec import load_spec
    from autonomy.lookup.store import default_table_dir

    spec = load_spec(args.spec)
    out = Path(args.out) if args.out else default_table_dir(spec)
    m = build_tables(spec, out, jobs=args.jobs, progress=not args.quiet)
    p2 = m["proposition2"]
    print(
        f"built {out}: {m['sizes']['bins']} bins x {m['sizes']['candidates']} candidates, "
        f"{m['total_bytes'] / 1e6:.1f} MB in {m['build_seconds']:.1f} s; "
        f"Proposition 2 measured {p2['measured_max']:.3g} <= bound {p2['bound']:.3g}"
    )
    return 0


def _table_info(m: dict[str, Any], directory: str) -> dict[str, object]:
    vi = m["value_iteration"]
    return {
        "directory": directory,
        "name": m["spec"]["name"],
        "format_version": m["format_version"],
        "package_version": m["package_version"],
        "build_time_utc": m["build_time_utc"],
        "bins": m["sizes"]["bins"],
        "bin_shape": m["sizes"]["bin_shape"],
        "controls": m["sizes"]["controls"],
        "candidates": m["sizes"]["candidates"],
        "samples": m["sizes"]["samples"],
        "delta_s": m["horizon"]["delta_s"],
        "segments": m["horizon"]["segments"],
        "horizon_s": m["horizon"]["horizon_s"],
        "total_bytes": m["total_bytes"],
        "build_seconds": m["build_seconds"],
        "proposition2_measured": m["proposition2"]["measured_max"],
        "proposition2_bound": m["proposition2"]["bound"],
        "straight_value_speeds_mps": [float(v) for v in vi["straight"]],
        "straight_value_iterations": max(f["iterations"] for f in vi["straight"].values()),
        "straight_value_residual": max(f["relative_residual"] for f in vi["straight"].values()),
        "loiter_value_iterations": vi["loiter"]["iterations"],
        "loiter_value_residual": vi["loiter"]["relative_residual"],
        "bin_interpolation_rms_m": m["bin_interpolation"]["end_position_error_m_rms"],
    }


def _cmd_tables_info(args: argparse.Namespace) -> int:
    from autonomy.lookup.store import MANIFEST, TableError, open_table_dir

    # opened, not just read: every array is re-hashed, so a damaged table says so here too
    stored = open_table_dir(args.directory)
    try:
        info = _table_info(stored.manifest, args.directory)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        # the arrays are intact, but the manifest lacks a figure an intact build records
        raise TableError(
            f"{Path(args.directory) / MANIFEST}: damaged or written by another rasauv: "
            f"its build figures are incomplete ({type(exc).__name__}: {exc})"
        ) from None
    _emit(info, args.json, f"tables in {args.directory}")
    return 0


def _cmd_tables_verify(args: argparse.Namespace) -> int:
    from autonomy.lookup.spec import TableSpec, load_spec
    from autonomy.lookup.store import open_table_dir, read_manifest

    directory = Path(args.directory)
    spec: TableSpec | None
    if args.spec:
        spec = load_spec(args.spec)  # a spec asked for by name must exist: no silent checksums-only
    else:
        recorded = read_manifest(directory).get("spec_file")
        spec = load_spec(recorded) if isinstance(recorded, str) and Path(recorded).is_file() else None
    open_table_dir(directory, spec)
    against = f" against {spec.path}" if spec else " (the spec it was built from is gone: checksums only)"
    print(f"{directory}: intact{against}")
    return 0


def _cmd_bench_tables(args: argparse.Namespace) -> int:
    if args.study:
        from autonomy.bench.table_study import format_study, run_table_study

        print(format_study(run_table_study()))
        return 0
    from autonomy.bench.tables import TARGETS, run_tables_bench

    data = run_tables_bench(quick=args.quick)
    _write_json(args.json_file, data)
    title = f"look-up tables of {data['spec']}: build, interpolation, one candidate evaluation"
    figures = _without(data, "spec", "quick", "targets", "meets_target")
    _print_figures(title, figures, _judged(TARGETS, data.get("meets_target")), "the default spec")
    return 0


def _cmd_bench_control(args: argparse.Namespace) -> int:
    from autonomy.bench.control import format_control_bench, run_control_bench

    data = run_control_bench(
        quick=args.quick,
        cases=args.case,
        controllers=args.controller,
        estimator=args.estimator,
        seeds=args.seeds,
        progress=lambda line: print(line, file=sys.stderr, flush=True),
    )
    _write_json(args.json_file, data)
    print(format_control_bench(data))
    return 0


def _cmd_bench_ekf(args: argparse.Namespace) -> int:
    from autonomy.bench.ekf import LEG_S, TARGETS, TRIALS, run_ekf_bench

    data = run_ekf_bench(trials=args.trials, quick=args.quick, jobs=args.jobs)
    _write_json(args.json_file, data)
    title = f"navigation EKF: {data['trials']} Monte Carlo trials of a {data['leg_s']:g} s leg"
    figures = _without(data, "trials", "leg_s", "quick", "targets", "meets_target")
    _print_figures(
        title, figures, _judged(TARGETS, data.get("meets_target")), f"{TRIALS} trials of the {LEG_S:g} s leg"
    )
    return 0


def _keep_dir(text: str | None) -> Path | None:
    """``--keep DIR``: made now (with its parents), so that a bad one is refused before the first run."""
    if text is None:
        return None
    expected = "expected a directory to keep the runs in"
    if not text or "\0" in text:
        raise CommandLineError(f"--keep {text!r}: {expected}, got {'an empty name' if not text else 'a NUL character'}")
    keep = Path(text)
    try:
        if keep.exists() and not keep.is_dir():
            raise CommandLineError(f"--keep {keep}: not a directory; {expected}")
        keep.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CommandLineError(f"--keep {keep}: cannot make it: {exc.strerror}; {expected}") from None
    if not os.access(keep, os.W_OK):
        raise CommandLineError(f"--keep {keep}: permission denied; {expected}")
    return keep


def _cmd_bench_robustness(args: argparse.Namespace) -> int:
    from autonomy.bench.robustness import RunRecord, format_robustness, run_robustness_bench
    from autonomy.scenario_gen import Kind

    def progress(r: RunRecord) -> None:
        print(f"  seed {r.seed} {r.scenario}: {'pass' if r.passed else 'FAIL'}", file=sys.stderr, flush=True)

    last = args.seed0 + args.scenarios - 1
    if last > MAX_SCENARIO_SEED:
        raise CommandLineError(
            f"--seed0 {args.seed0} --scenarios {args.scenarios}: the last seed would be {last}; expected seeds up to "
            f"{MAX_SCENARIO_SEED} (a smaller --seed0 or fewer --scenarios)"
        )
    keep = _keep_dir(args.keep)
    data = run_robustness_bench(
        scenarios=args.scenarios,
        seed0=args.seed0,
        short=args.short,
        kind=None if args.kind == "any" else Kind(args.kind),
        jobs=args.jobs,
        keep_dir=keep,
        progress=progress,
    )
    _write_json(args.json_file, data)
    print(format_robustness(data))
    return 0


# --- the parser ---

if TYPE_CHECKING:  # the type add_subparsers returns: private, and generic only in the stubs
    _Subparsers = argparse._SubParsersAction[argparse.ArgumentParser]


def _package_version() -> str:
    try:
        return metadata.version("rasauv")
    except metadata.PackageNotFoundError:
        return "unknown"


def _add_json_file(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", dest="json_file", metavar="FILE", type=_output_file, help="also write the figures as JSON")


def _add_jobs(p: argparse.ArgumentParser) -> None:
    p.add_argument("--jobs", type=_whole(1, MAX_JOBS), default=2, help=f"worker processes, 1 to {MAX_JOBS} (default 2)")


def _add_model_parsers(sub: _Subparsers) -> None:
    model = sub.add_parser("model", help="manoeuvres of the vehicle model, to compare with sea trials")
    msub = model.add_subparsers(dest="manoeuvre", required=True, metavar="MANOEUVRE")
    turn = msub.add_parser("turn", help="steady turn at a constant rpm and rudder angle")
    turn.add_argument(
        "--rpm",
        type=_positive("a steady turn needs thrust: rpm > 0"),
        default=1500.0,
        help="propeller rate, rpm, up to the vehicle's rpm_max (default 1500)",
    )
    turn.add_argument(
        "--rudder",
        type=_number,
        default=13.6,
        help="rudder angle, degrees, positive to starboard, within the vehicle's max_deg (default 13.6)",
    )
    turn.add_argument(
        "--vehicle",
        default=str(DEFAULT_VEHICLE_FILE),
        help="vehicle parameter file (TOML); its limits bound --rpm and --rudder",
    )
    turn.add_argument("--json", action="store_true", help="print JSON instead of a table")
    turn.set_defaults(func=_cmd_model_turn)
    step = msub.add_parser("step", help="speed response to an rpm step (time to 90 %% of the change)")
    step.add_argument(
        "--rpm",
        type=_positive("a speed step needs rpm > 0"),
        default=1500.0,
        help="propeller rate after the step, rpm, up to the vehicle's rpm_max (default 1500)",
    )
    step.add_argument(
        "--from-rpm",
        type=_non_negative("the rate before the step needs rpm >= 0 (0: from rest)"),
        default=0.0,
        help="steady propeller rate before the step, rpm (default 0: from rest)",
    )
    step.add_argument(
        "--vehicle", default=str(DEFAULT_VEHICLE_FILE), help="vehicle parameter file (TOML); its limits bound the rates"
    )
    step.add_argument("--json", action="store_true", help="print JSON instead of a table")
    step.set_defaults(func=_cmd_model_step)


def _add_bench_parsers(sub: _Subparsers) -> None:
    from autonomy.bench.control import CASES, ESTIMATORS
    from autonomy.bench.ekf import QUICK_TRIALS, TRIALS
    from autonomy.bench.model import DEFAULT, DT_S, QUICK
    from autonomy.control import CONTROLLERS
    from autonomy.scenario_gen import KINDS as GENERATED_KINDS

    bench = sub.add_parser("bench", help="benchmarks that print figures")
    bsub = bench.add_subparsers(dest="bench", required=True, metavar="BENCH")
    bm = bsub.add_parser("model", help="batch integration of the vehicle model (one core)")
    bm.add_argument(
        "--quick",
        action="store_true",
        help=f"{QUICK.trajectories} trajectories, {QUICK.repeats} runs: about a second, for a smoke test",
    )
    bm.add_argument(
        "--trajectories",
        type=_whole(1, MAX_TRAJECTORIES),
        help=f"batch size, 1 to {MAX_TRAJECTORIES} (default {DEFAULT.trajectories}; {QUICK.trajectories} with --quick)",
    )
    bm.add_argument(
        "--horizon",
        type=_number_in(DT_S, MAX_HORIZON_S, "s"),
        help=f"seconds per trajectory, {DT_S:g} (one step) to {MAX_HORIZON_S:g} (default {DEFAULT.horizon_s:g})",
    )
    bm.add_argument(
        "--repeats",
        type=_whole(1, MAX_REPEATS),
        help=f"runs, 1 to {MAX_REPEATS}, of which the median is reported "
        f"(default {DEFAULT.repeats}; {QUICK.repeats} with --quick)",
    )
    _add_json_file(bm)
    bm.set_defaults(func=_cmd_bench_model)

    bt = bsub.add_parser("tables", help="table build time and size, interpolation rate, candidate evaluation")
    runs = bt.add_mutually_exclusive_group()
    runs.add_argument("--quick", action="store_true", help="the small spec, for a smoke test")
    runs.add_argument("--study", action="store_true", help="build variants of the default spec side by side")
    _add_json_file(bt)
    bt.set_defaults(func=_cmd_bench_tables)

    bc = bsub.add_parser("control", help="RAS-MPC, AS-MPC, both NMPCs and LOS+PID flown side by side")
    bc.add_argument("--quick", action="store_true", help="short legs, for a smoke test")
    _add_json_file(bc)
    bc.add_argument("--case", action="append", choices=list(CASES), help="only this case (repeatable; default all)")
    bc.add_argument(
        "--controller",
        action="append",
        choices=[c.value for c in CONTROLLERS],
        help="only this controller (repeatable; default all; the NMPCs fly the first four cases unless named)",
    )
    bc.add_argument(
        "--estimator",
        choices=ESTIMATORS,
        default="truth",
        help="what the controllers act on: the true state or the navigation EKF's estimate (default truth)",
    )
    bc.add_argument(
        "--seeds",
        type=_whole(1, MAX_SEEDS),
        default=1,
        help=f"fly each case with this many emulator seeds, 1 to {MAX_SEEDS}, and report the means (default 1)",
    )
    bc.set_defaults(func=_cmd_bench_control)

    be = bsub.add_parser("ekf", help="Monte Carlo of the navigation EKF on the emulated vehicle")
    be.add_argument("--quick", action="store_true", help=f"{QUICK_TRIALS} short trials, for a smoke test")
    be.add_argument(
        "--trials",
        type=_whole(1, MAX_TRIALS),
        help=f"Monte Carlo trials, 1 to {MAX_TRIALS} (default {TRIALS}; {QUICK_TRIALS} with --quick)",
    )
    _add_jobs(be)
    _add_json_file(be)
    be.set_defaults(func=_cmd_bench_ekf)
    br = bsub.add_parser(
        "robustness", help="generated scenarios flown end to end: contacts, separations, goals, stops (never fails)"
    )
    br.add_argument(
        "--scenarios", type=_whole(1, MAX_SCENARIOS), default=20, help=f"how many, 1 to {MAX_SCENARIOS} (default 20)"
    )
    br.add_argument(
        "--seed0",
        type=_whole(0, MAX_SCENARIO_SEED),
        default=1,
        help=f"the first seed; the others follow it, up to {MAX_SCENARIO_SEED} (default 1)",
    )
    br.add_argument("--short", action="store_true", help="short missions (one feature, three vehicles): seconds each")
    br.add_argument(
        "--kind",
        choices=["any", *(k.value for k in GENERATED_KINDS)],
        default="any",
        help="one kind only (default any)",
    )
    br.add_argument("--keep", metavar="DIR", help="keep each run (scenario.toml, summary, logs) in DIR/<name>/")
    _add_jobs(br)
    _add_json_file(br)
    br.set_defaults(func=_cmd_bench_robustness)
    bw = bsub.add_parser(
        "wires", help="MAVLink and CAN codec cost, the vehicle's traffic as a share of a core, command round trip"
    )
    bw.add_argument("--quick", action="store_true", help="smaller batches and a 20 s run: a smoke test")
    _add_json_file(bw)
    bw.set_defaults(func=_cmd_bench_wires)
    ba = bsub.add_parser(
        "acoustic", help="acoustic frame bits against DCCL and DUNE, codec cost, TDMA cycles, delivery, Zenoh latency"
    )
    ba.add_argument("--quick", action="store_true", help="fewer repeats and a shorter delivery run: a smoke test")
    _add_json_file(ba)
    ba.set_defaults(func=_cmd_bench_acoustic)
    bl = bsub.add_parser("logging", help="MCAP logging cost per control step, file size, what a kill loses")
    bl.add_argument("--quick", action="store_true", help="5 simulated minutes and one kill: a smoke test")
    _add_json_file(bl)
    bl.set_defaults(func=_cmd_bench_logging)
    bd = bsub.add_parser(
        "daemon", help="one daemon flying a mission against an emulator in real time: CPU share of a core, memory"
    )
    bd.add_argument("--quick", action="store_true", help="10 s measured instead of 40 s: a smoke test")
    bd.add_argument(
        "--duration",
        type=_number_in(5.0, 3600.0, "s"),
        help="seconds of wall time measured, 5 to 3600 (default 40; 10 with --quick)",
    )
    bd.add_argument("--profile", action="store_true", help="run the daemon under cProfile and list its hot spots")
    _add_json_file(bd)
    bd.set_defaults(func=_cmd_bench_daemon)
    bp = bsub.add_parser("profile", help="where one simulated vehicle-second goes, by component (cProfile)")
    bp.add_argument("scenario", nargs="?", help="scenario file (default: the paper's)")
    bp.add_argument(
        "--duration", type=_positive("the duration must be > 0"), default=300.0, help="simulated seconds (300)"
    )
    _add_json_file(bp)
    bp.set_defaults(func=_cmd_bench_profile)


def _add_tables_parsers(sub: _Subparsers) -> None:
    tables = sub.add_parser("tables", help="build, inspect and verify the look-up tables")
    tsub = tables.add_subparsers(dest="tables", required=True, metavar="ACTION")
    tb = tsub.add_parser("build", help="build the tables of a spec (default: the shipped tables/remus100.toml)")
    tb.add_argument("spec", nargs="?", default=str(DEFAULT_SPEC_FILE), help="table build spec (TOML; %(default)s)")
    tb.add_argument(
        "--out",
        help="output directory (default: $RASAUV_TABLES/<name>/ if set, else <name>/ beside the spec; "
        "for an installed spec ~/.local/share/rasauv/tables/<name>/, under $XDG_DATA_HOME if set)",
    )
    _add_jobs(tb)
    tb.add_argument("--quiet", action="store_true", help="no progress bar")
    tb.set_defaults(func=_cmd_tables_build)
    ti = tsub.add_parser("info", help="what a built table holds (after checking it is intact)")
    ti.add_argument("directory", help="a built table directory")
    ti.add_argument("--json", action="store_true", help="print JSON instead of a table")
    ti.set_defaults(func=_cmd_tables_info)
    tv = tsub.add_parser("verify", help="exit 0 when a built table is intact and current, else say why")
    tv.add_argument("directory", help="a built table directory")
    tv.add_argument("--spec", help="check against this spec (default: the one recorded in the manifest)")
    tv.set_defaults(func=_cmd_tables_verify)


def _cmd_bench_wires(args: argparse.Namespace) -> int:
    from autonomy.bench.wires import run_wires_bench

    r = run_wires_bench(quick=args.quick)
    data = r.as_dict()
    _write_json(args.json_file, data)
    _print_rows(
        "codec cost per message (median; encode: record -> bytes, decode: bytes -> record, every check)", data["codecs"]
    )
    print()
    judged = {
        f"traffic.{t.board_wire}.core_fraction": [
            f"< {r.target_core_fraction:g}",
            _cell(t.core_fraction < r.target_core_fraction),
        ]
        for t in r.traffic
    }
    figures: dict[str, Any] = {"traffic": {t.board_wire: _without(asdict(t), "board_wire") for t in r.traffic}}
    figures.update(_without(data, "codecs", "traffic", "target_core_fraction", "meets_target"))
    _print_figures("one vehicle's board and ground-station traffic, vehicle side", figures, judged, "")
    return 0


def _cmd_bench_acoustic(args: argparse.Namespace) -> int:
    from autonomy.bench.acoustic import run_acoustic_bench

    data = run_acoustic_bench(quick=args.quick).as_dict()
    _write_json(args.json_file, data)
    tables = {key: value for key, value in data.items() if isinstance(value, list | tuple)}
    for key, rows in tables.items():
        _print_rows(key, rows)
        print()
    _print_figures("acoustic link at rate 0", _without(data, *tables), {}, "")
    return 0


def _cmd_bench_logging(args: argparse.Namespace) -> int:
    from autonomy.bench.logging import run_log_bench

    r = run_log_bench(quick=args.quick)
    data = r.as_dict()
    _write_json(args.json_file, data)
    judged = {"fraction_of_step_budget": ["< 0.05", _cell(r.fraction_of_step_budget < 0.05)]}
    figures = _without(data, "kills")
    _print_figures(f"MCAP logging, {r.steps} control steps of {r.messages_per_step} messages", figures, judged, "")
    return 0


def _cmd_bench_profile(args: argparse.Namespace) -> int:
    from autonomy.bench.profile import run_profile

    r = run_profile(Path(args.scenario) if args.scenario else None, duration_s=args.duration)
    data = r.as_dict()
    _write_json(args.json_file, data)
    _print_rows(
        f"{r.scenario}: {r.sim_time_s:.0f} simulated s x {r.vehicles} vehicles under cProfile "
        f"({r.profiled_wall_s:.1f} s wall); time per simulated vehicle-second",
        data["components"],
    )
    return 0


def _cmd_bench_daemon(args: argparse.Namespace) -> int:
    from autonomy.bench.daemon import TARGET_PERCENT, run_daemon_bench

    duration = args.duration if args.duration is not None else (10.0 if args.quick else 40.0)
    print(
        f"flying the paper's mission: one emulator and one daemon on loopback, {duration:g} s measured",
        file=sys.stderr,
        flush=True,
    )
    r = run_daemon_bench(duration_s=duration, warmup_s=2.0 if args.quick else 5.0, profile=args.profile)
    data = r.as_dict()
    _write_json(args.json_file, data)
    judged = {"cpu_percent_of_core": [f"<= {TARGET_PERCENT:g}", _cell(r.meets_target)]}
    figures = _without(data, "hot_spots", "target_percent", "meets_target", "profiled")
    figures["modes"] = " ".join(r.modes)
    note = " under cProfile (inflated)" if r.profiled else ""
    _print_figures(f"rasauv daemon at {r.estimator_hz:g} Hz{note}: one process's CPU and memory", figures, judged, "")
    if r.hot_spots:
        print()
        _print_rows("where a tick goes (cProfile: compare the shares, not the times)", r.hot_spots)
    return 0


def _cmd_log_summary(args: argparse.Namespace) -> int:
    from autonomy.flightlog.summary import format_summary, summarise

    summary = summarise(args.files)
    if args.json:
        print(json.dumps(summary.as_dict(), indent=2))
    else:
        print(format_summary(summary))
    return 0


def _cmd_log_plot(args: argparse.Namespace) -> int:
    from autonomy.flightlog.plot import plot

    out = plot(args.files, args.out)
    print(f"wrote {out}")
    return 0


def _cmd_log_export(args: argparse.Namespace) -> int:
    from autonomy.flightlog.export import export_csv

    rows = export_csv(args.file, args.topic, args.out)
    if args.out is not None:
        print(f"wrote {rows} rows of {args.topic} to {args.out}", file=sys.stderr)
    return 0


def _add_log_parsers(sub: _Subparsers) -> None:
    log = sub.add_parser("log", help="summarise, plot and export MCAP flight logs")
    lsub = log.add_subparsers(dest="log", required=True, metavar="ACTION")
    ls = lsub.add_parser("summary", help="duration, distance, modes, estimator, controller, acoustic, faults")
    ls.add_argument("files", nargs="+", help="MCAP logs (one per vehicle)")
    ls.add_argument("--json", action="store_true", help="print JSON instead of text")
    ls.set_defaults(func=_cmd_log_summary)
    lp = lsub.add_parser("plot", help="tracks, obstacles, formation snapshots, mode timeline, errors over time")
    lp.add_argument("files", nargs="+", help="MCAP logs (one per vehicle)")
    lp.add_argument("--out", required=True, help="PNG file to write")
    lp.set_defaults(func=_cmd_log_plot)
    le = lsub.add_parser("export", help="one topic as CSV (nested fields flattened with dots)")
    le.add_argument("file", help="an MCAP log")
    le.add_argument("--topic", required=True, help="e.g. /estimate")
    le.add_argument("--csv", action="store_true", help="CSV (the only format; accepted for clarity)")
    le.add_argument("--out", help="file to write (default: standard output)")
    le.set_defaults(func=_cmd_log_export)


def _cmd_sim(args: argparse.Namespace) -> int:
    import time as _time

    from tqdm import tqdm

    from autonomy.lookup.tables import ensure_tables
    from autonomy.scenario import DEFAULT_SCENARIO_FILE, load_scenario
    from autonomy.sim import run_scenario
    from bridge.records import contact_subject

    path = Path(args.scenario) if args.scenario else DEFAULT_SCENARIO_FILE
    scenario = load_scenario(path)
    out = Path(args.out) if args.out else Path("runs") / f"{scenario.name}-{_time.strftime('%Y%m%d-%H%M%S')}"
    tables = ensure_tables(progress=True)
    bar = tqdm(total=round(scenario.duration_s), unit="sim s", desc=scenario.name, disable=args.quiet)

    def progress(t_s: float, duration_s: float) -> None:
        bar.update(round(t_s) - bar.n)

    result = run_scenario(
        scenario,
        load_vehicle_params(),
        tables,
        out,
        seed=args.seed,
        speedup=args.speedup,
        progress=progress,
        plot=not args.no_plot,
    )
    bar.close()
    s = result.summary
    figures = {
        key: s[key]
        for key in (
            "sim_time_s", "wall_time_s", "speedup", "reached_goal", "collisions", "min_clearance_m",
            "min_separation_m", "cross_track_rms_m", "formation_error_rms_m", "ekf_position_rms_m", "expect_ok",
        )
    }  # fmt: skip
    figures["modes"] = " ".join(m["mode"] for m in s["mode_trace"])
    figures["relaxations"] = s["relaxations"]
    figures["safe_stops"] = s["safe_stops"]
    figures["aborts"] = s["aborts"]
    figures["mpc_step_ms"] = s["mpc_step_ms"]
    figures["acoustic"] = _without(s["acoustic"], "lost")
    _print_figures(f"{scenario.name}, seed {s['seed']}: {result.out_dir}", figures, {}, "")
    for line in _fault_lines(s["faults"]):
        print(f"  fault: {line}")
    for stop in s["stops"]:
        print(f"  stop: vehicle {stop['vehicle']} at {stop['t_s']:g} s: {stop['reason']}")
    for stall in s["stalls"]:
        print(f"  stall: vehicle {stall['vehicle']} at {stall['t_s']:g} s in {stall['mode']}: the mission went on")
    for c in s["contacts"]:
        what = contact_subject(c["with_vehicle"])
        print(f"  CONTACT: vehicle {c['vehicle']} at {c['t_s']:.2f} s with {what}, {c['penetration_m']:.2f} m in")
    for failure in s["expect_failures"]:
        print(f"  expect: {failure}")
    return 0 if s["expect_ok"] else 1


def _fault_lines(records: Sequence[Mapping[str, Any]]) -> list[str]:
    """One line per injected fault: what, on whom, when it was active, and its effect's top-level counts."""
    lines = []
    for r in records:
        who = f" vehicle {r['scheduled']['vehicle']}" if "vehicle" in r["scheduled"] else ""
        if r["active_from_s"] is None:
            lines.append(f"{r['kind']}{who}: not reached (the run ended first)")
            continue
        counts = ", ".join(f"{k} {_cell(v)}" for k, v in r["effect"].items() if isinstance(v, int | float))
        when = f"{r['active_from_s']:g}-{r['active_until_s']:g} s"
        lines.append(f"{r['kind']}{who}, {when}" + (f": {counts}" if counts else ""))
    return lines


def _add_sim_parser(sub: _Subparsers) -> None:
    sim = sub.add_parser(
        "sim", help="fly a scenario with emulated vehicles, faster than real time; exit 1 when its [expect] fails"
    )
    sim.add_argument(
        "scenario", nargs="?", help="scenario file (default: the paper's, config/scenarios/paper-fig6.toml)"
    )
    sim.add_argument("--out", help="output directory (default: runs/<scenario>-<time>)")
    sim.add_argument("--seed", type=int, help="seed every random source (default: the scenario's)")
    sim.add_argument(
        "--speedup", type=_positive("the speed-up must be > 0"), help="pace against the wall clock (default: flat out)"
    )
    sim.add_argument("--quiet", action="store_true", help="no progress bar")
    sim.add_argument("--no-plot", action="store_true", help="no tracks.png (the summary and the logs only)")
    sim.set_defaults(func=_cmd_sim)


def _cmd_scenario_generate(args: argparse.Namespace) -> int:
    from autonomy.scenario_gen import Kind, generate_scenario, scenario_toml

    g = generate_scenario(args.seed, None if args.kind == "any" else Kind(args.kind), short=args.short)
    text = scenario_toml(g)
    if args.out is None:
        sys.stdout.write(text)
        return 0
    try:
        Path(args.out).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise CommandLineError(f"--out {args.out}: cannot write the scenario: {exc.strerror or exc}") from None
    print(f"wrote {args.out}: {g.name} ({g.kind.value}: {g.feature})", file=sys.stderr)
    return 0


def _add_scenario_parsers(sub: _Subparsers) -> None:
    from autonomy.scenario_gen import KINDS

    sc = sub.add_parser("scenario", help="scenario files: generate one from a seed (docs/generated-scenarios.md)")
    ssub = sc.add_subparsers(dest="scenario_action", required=True, metavar="ACTION")
    gen = ssub.add_parser("generate", help="a flyable schema-1 scenario drawn from a seed: same seed, same bytes")
    gen.add_argument(
        "--seed", type=_whole(0, MAX_SCENARIO_SEED), required=True, help=f"the draw, 0 to {MAX_SCENARIO_SEED}"
    )
    gen.add_argument(
        "--kind",
        choices=["any", *(k.value for k in KINDS)],
        default="any",
        help="what the mission is about (default any: drawn)",
    )
    gen.add_argument("--short", action="store_true", help="a short mission (one feature, three vehicles), for CI")
    gen.add_argument("--out", type=_scenario_out_file, help="file to write (default: standard output)")
    gen.set_defaults(func=_cmd_scenario_generate)


def _cmd_emulate(args: argparse.Namespace) -> int:
    from autonomy.emulate import serve

    ticks = serve(
        args.config,
        duration_s=args.duration,
        announce=lambda line: print(f"rasauv emulate: {line}", file=sys.stderr, flush=True),
    )
    print(f"rasauv emulate: stopped after {ticks} physics steps", file=sys.stderr)
    return 0


def _add_emulate_parser(sub: _Subparsers) -> None:
    em = sub.add_parser("emulate", help="one emulated vehicle in real time, answering on the board's MAVLink/CAN wires")
    example = shipped_file("config", "emulate", "vehicle-1.toml")
    em.add_argument("--config", required=True, help=f"emulator config (TOML), e.g. the shipped {example}")
    em.add_argument(
        "--duration",
        type=_positive("the duration must be > 0 s"),
        help="stop after this many seconds of wall time (default: until SIGTERM or Ctrl-C)",
    )
    em.set_defaults(func=_cmd_emulate)


def _cmd_channel(args: argparse.Namespace) -> int:
    from autonomy.channel import DEFAULT_LISTEN, ChannelSettings, run_channel
    from autonomy.scenario import DEFAULT_SCENARIO_FILE

    settings = ChannelSettings(
        scenario=Path(args.scenario) if args.scenario else DEFAULT_SCENARIO_FILE,
        fleet=args.fleet,
        listen=tuple(args.listen or [DEFAULT_LISTEN]),
        connect=tuple(args.connect or []),
        zenoh_config=Path(args.zenoh_config) if args.zenoh_config else shipped_file("config", "zenoh", "peer.json5"),
        seed=args.seed,
        report_every_s=args.report_every,
        quiet=args.quiet,
    )
    run_channel(settings, duration_s=args.duration)
    return 0


def _add_channel_parser(sub: _Subparsers) -> None:
    c = sub.add_parser(
        "channel",
        help="the acoustic channel of a real-time fleet: frames between the vehicles' Zenoh keys, "
        "from the emulators' true positions",
    )
    c.add_argument("--scenario", help="scenario file: the vehicles and [comms] (default: the paper's)")
    c.add_argument("--fleet", required=True, help="the fleet's name, the prefix of its Zenoh keys (rasauv/<fleet>/...)")
    c.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help="Zenoh endpoint to listen on, repeatable (default tcp/127.0.0.1:7447, where the shipped vehicles connect)",
    )
    c.add_argument("--connect", action="append", metavar="ENDPOINT", help="Zenoh endpoint to connect to, repeatable")
    c.add_argument("--zenoh-config", help="Zenoh JSON5 config (default: the shipped config/zenoh/peer.json5)")
    c.add_argument("--seed", type=int, help="seed of the random losses (default: the scenario's)")
    c.add_argument(
        "--report-every",
        type=_number_in(1.0, 86400.0, "s"),
        default=60.0,
        help="a summary line this often, 1 to 86400 s (default 60)",
    )
    c.add_argument("--quiet", action="store_true", help="no line per reception, only the summaries")
    c.add_argument(
        "--duration",
        type=_positive("the duration must be > 0 s"),
        help="stop after this many seconds of wall time (default: until SIGTERM or Ctrl-C)",
    )
    c.set_defaults(func=_cmd_channel)


def _say(line: str) -> None:
    print(line, flush=True)


def _cmd_fleet_up(args: argparse.Namespace) -> int:
    import signal

    from autonomy.fleet.launch import default_fleet_dir, start_fleet, stop_fleet, up_report, watch_fleet
    from autonomy.fleet.plan import plan_fleet
    from autonomy.lookup.spec import load_spec
    from autonomy.lookup.store import default_table_dir
    from autonomy.lookup.tables import ensure_tables
    from autonomy.scenario import DEFAULT_SCENARIO_FILE

    table_dir = default_table_dir(load_spec(DEFAULT_SPEC_FILE))
    ensure_tables(DEFAULT_SPEC_FILE, table_dir, progress=True)  # once, here: not three daemons building at once
    plan = plan_fleet(
        Path(args.scenario) if args.scenario else DEFAULT_SCENARIO_FILE,
        Path(args.dir) if args.dir else default_fleet_dir(),
        table_dir,
        vehicles=args.vehicles,
        fleet=args.fleet,
        start_in_s=args.start_in,
    )
    _say(f"fleet {plan.fleet}: {len(plan.vehicle_ids)} vehicles of {plan.scenario_source}, in {plan.directory}")
    fleet = start_fleet(plan, _say, ready_timeout_s=args.ready_timeout)
    for line in up_report(fleet):
        _say(line)
    if not args.foreground:
        fleet.release()
        return 0
    stop: list[int] = []
    previous = {s: signal.signal(s, lambda signum, frame: stop.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        _say("--foreground: Ctrl-C stops the fleet")
        watch_fleet(fleet, lambda: bool(stop), _say)
        code = stop_fleet(plan.directory, _say)
        for child in fleet.children:
            child.popen.wait()
        return code
    finally:
        fleet.release()
        for s, handler in previous.items():
            signal.signal(s, handler)


def _fleet_dir(args: argparse.Namespace) -> Path:
    from autonomy.fleet.state import latest_fleet_dir

    return Path(args.dir) if args.dir else latest_fleet_dir()


def _cmd_fleet_down(args: argparse.Namespace) -> int:
    from autonomy.fleet.launch import stop_fleet

    return stop_fleet(_fleet_dir(args), _say, timeout_s=args.timeout)


def _cmd_fleet_status(args: argparse.Namespace) -> int:
    from datetime import UTC, datetime

    from autonomy.fleet.state import load_fleet_state
    from autonomy.fleet.status import fleet_contacts, fleet_processes, format_status, query_vehicles, status_dict

    state = load_fleet_state(_fleet_dir(args))
    processes = fleet_processes(state)
    reports = query_vehicles(state.ground_stations, timeout_s=args.timeout)
    contacts = fleet_contacts(state)
    now = datetime.now(UTC)
    if args.json:
        print(json.dumps(status_dict(state, processes, reports, now, contacts), indent=2))
    else:
        for line in format_status(state, processes, reports, now, contacts):
            print(line)
    healthy = all(p.pids for p in processes) and all(r.answered for r in reports.values()) and not contacts.total
    return 0 if healthy else 1


def _cmd_fleet_report(args: argparse.Namespace) -> int:
    from autonomy.fleet.report import fleet_report, format_report

    summary = fleet_report(_fleet_dir(args))
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        for line in format_report(summary):
            print(line)
    return 0 if summary["expect_ok"] else 1


_LATEST_FLEET_DIR = "fleet directory (default: the latest runs/fleet-*)"


def _add_fleet_parsers(sub: _Subparsers) -> None:
    fleet = sub.add_parser(
        "fleet", help="a fleet on this machine: channel, emulators and daemons as processes on loopback"
    )
    fsub = fleet.add_subparsers(dest="fleet_action", required=True, metavar="ACTION")
    up = fsub.add_parser(
        "up",
        help="start the channel, an emulator and a daemon per vehicle of a scenario; print where ground stations "
        "connect; leave them running",
    )
    up.add_argument(
        "scenario", nargs="?", help="scenario file (default: the paper's, config/scenarios/paper-fig6.toml)"
    )
    up.add_argument("--dir", help="fleet directory: configs, logs, flight logs, fleet.json (default runs/fleet-<time>)")
    up.add_argument("--vehicles", type=_whole(1, 15), help="only the scenario's first N vehicles (default: all)")
    up.add_argument("--fleet", help="the fleet's name, the prefix of its Zenoh keys (default: the scenario's name)")
    up.add_argument(
        "--start-in",
        type=_number_in(0.0, 3600.0, "s"),
        default=20.0,
        help="the shared mission epoch, seconds from now, 0 to 3600: the vehicles start on their own then (default 20)",
    )
    up.add_argument(
        "--ready-timeout",
        type=_number_in(1.0, 3600.0, "s"),
        help="how long the daemons may take to be READY, 1 to 3600 s (default 120)",
    )
    up.add_argument("--foreground", action="store_true", help="stay, report mode changes, stop the fleet on Ctrl-C")
    up.set_defaults(func=_cmd_fleet_up)
    down = fsub.add_parser("down", help="stop what `fleet up` started, by pid: daemons, emulators, then the channel")
    down.add_argument("--dir", help=_LATEST_FLEET_DIR)
    down.add_argument(
        "--timeout",
        type=_number_in(0.0, 600.0, "s"),
        default=15.0,
        help="seconds to wait after SIGTERM before SIGKILL, 0 to 600 (default 15)",
    )
    down.set_defaults(func=_cmd_fleet_down)
    status = fsub.add_parser(
        "status",
        help="each process alive or not; each vehicle's mode, position and health over MAVLink, and its contacts; "
        "exit 1 unless every process runs, every vehicle answers and none has touched anything",
    )
    status.add_argument("--dir", help=_LATEST_FLEET_DIR)
    status.add_argument("--json", action="store_true", help="print JSON instead of a table")
    status.add_argument(
        "--timeout",
        type=_number_in(0.5, 60.0, "s"),
        default=3.0,
        help="how long to wait for the vehicles' answers, 0.5 to 60 s (default 3)",
    )
    status.set_defaults(func=_cmd_fleet_status)
    report = fsub.add_parser(
        "report",
        help="score a fleet run from its files as `rasauv sim` scores one: the emulators' truth logs and the "
        "vehicles' flight logs; exit 1 when the scenario's [expect] fails, a vehicle aborted or touched anything",
    )
    report.add_argument("--dir", help=_LATEST_FLEET_DIR)
    report.add_argument("--json", action="store_true", help="print the summary as JSON")
    report.set_defaults(func=_cmd_fleet_report)


def _cmd_daemon(args: argparse.Namespace) -> int:
    if args.check:
        from autonomy.daemon.check import check_daemon

        return check_daemon(args.config, out=lambda line: print(line, flush=True))
    from autonomy.daemon.run import run_daemon

    return run_daemon(args.config)


def _add_daemon_parser(sub: _Subparsers) -> None:
    d = sub.add_parser(
        "daemon",
        help="one vehicle's autonomy in real time: board, acoustic link, ground station, flight log (systemd)",
    )
    d.add_argument("--config", required=True, help="daemon config (TOML; see config/daemon/ and DESIGN)")
    d.add_argument(
        "--check",
        action="store_true",
        help="check the config, tables, vehicle and mission files and the links' addresses, one line each; exit 0 or 2",
    )
    d.set_defaults(func=_cmd_daemon)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rasauv",
        description="Autonomy for REMUS 100 AUVs: the vehicle model, the look-up tables and their benchmarks.",
    )
    p.add_argument(
        "--version", action="version", version=f"rasauv {_package_version()}", help="print the version and exit"
    )
    p.add_argument(
        "--debug", action="store_true", help="on an internal error (a bug), show the traceback instead of one line"
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_model_parsers(sub)
    _add_bench_parsers(sub)
    _add_tables_parsers(sub)
    _add_emulate_parser(sub)
    _add_channel_parser(sub)
    _add_daemon_parser(sub)
    _add_fleet_parsers(sub)
    _add_log_parsers(sub)
    _add_sim_parser(sub)
    _add_scenario_parsers(sub)
    return p


def _internal_error_line(exc: Exception) -> str:
    message = " ".join(str(exc).split())  # one line, whatever the exception's text holds
    return f"rasauv: internal error: {type(exc).__name__}: {message} (rerun with --debug for the traceback)"


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args))
    except RasauvError as exc:
        print(f"rasauv: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rasauv: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # anything that is not a RasauvError is a bug: say so in one line
        if args.debug:
            raise
        print(_internal_error_line(exc), file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
