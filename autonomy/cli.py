"""The ``rasauv`` command line.

Each subcommand is a small function over the library; output for people by
default, ``--json`` where a script or a later check reads it (those keys are a
contract).  Degrees appear here and in config files only.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from autonomy.lookup.spec import DEFAULT_SPEC_FILE
from vehicle_model import RasauvError, load_vehicle_params, speed_step, steady_turn
from vehicle_model.params import DEFAULT_VEHICLE_FILE

__all__ = ["main"]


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


def _cmd_model_turn(args: argparse.Namespace) -> int:
    k = load_vehicle_params(args.vehicle).coefficients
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
    from autonomy.bench.model import run_model_bench

    r = run_model_bench(trajectories=args.trajectories, horizon_s=args.horizon, repeats=args.repeats)
    data: dict[str, object] = dict(r.as_dict())
    if args.json_file:
        Path(args.json_file).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    _emit(data, False, f"batch RK4: {r.trajectories} trajectories x {r.horizon_s:g} s at {r.dt_s:g} s")
    return 0


def _cmd_tables_build(args: argparse.Namespace) -> int:
    from autonomy.lookup.build import build_tables, default_table_dir
    from autonomy.lookup.spec import load_spec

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
    from autonomy.lookup.store import read_manifest

    m = read_manifest(Path(args.directory))
    _emit(_table_info(m, args.directory), args.json, f"tables in {args.directory}")
    return 0


def _cmd_tables_verify(args: argparse.Namespace) -> int:
    from autonomy.lookup.spec import load_spec
    from autonomy.lookup.store import open_table_dir, read_manifest

    directory = Path(args.directory)
    spec_path = args.spec or read_manifest(directory).get("spec_file")
    spec = load_spec(spec_path) if spec_path and Path(spec_path).is_file() else None
    open_table_dir(directory, spec)
    against = f" against {spec.path}" if spec else " (the spec it was built from is gone: checksums only)"
    print(f"{directory}: intact{against}")
    return 0


def _cmd_bench_tables(args: argparse.Namespace) -> int:
    if args.study:
        from autonomy.bench.table_study import format_study, run_table_study

        print(format_study(run_table_study()))
        return 0
    from autonomy.bench.tables import run_tables_bench

    data = run_tables_bench(quick=args.quick)
    if args.json_file:
        Path(args.json_file).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    _emit(data, False, "look-up tables: build, interpolation, one candidate evaluation")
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
    if args.json_file:
        Path(args.json_file).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    print(format_control_bench(data))
    return 0


def _cmd_bench_ekf(args: argparse.Namespace) -> int:
    from autonomy.bench.ekf import run_ekf_bench

    data = run_ekf_bench(trials=args.trials, quick=args.quick, jobs=args.jobs)
    if args.json_file:
        Path(args.json_file).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    _emit(data, False, f"navigation EKF: {data['trials']} Monte Carlo trials of a {data['leg_s']:g} s leg")
    return 0


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rasauv", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    model = sub.add_parser("model", help="manoeuvres of the vehicle model, to compare with sea trials")
    msub = model.add_subparsers(dest="manoeuvre", required=True, metavar="MANOEUVRE")
    vehicle_help = "vehicle parameter file (TOML)"
    turn = msub.add_parser("turn", help="steady turn at a constant rpm and rudder angle")
    turn.add_argument("--rpm", type=float, default=1500.0, help="propeller rate, rpm (default 1500)")
    turn.add_argument(
        "--rudder",
        type=float,
        default=13.6,
        help="rudder angle, degrees, positive to starboard (default 13.6)",
    )
    turn.add_argument("--vehicle", default=str(DEFAULT_VEHICLE_FILE), help=vehicle_help)
    turn.add_argument("--json", action="store_true", help="print JSON instead of a table")
    turn.set_defaults(func=_cmd_model_turn)
    step = msub.add_parser("step", help="speed response to an rpm step (time to 90 %% of the change)")
    step.add_argument("--rpm", type=float, required=True, help="propeller rate after the step, rpm")
    step.add_argument(
        "--from-rpm",
        type=float,
        default=0.0,
        help="steady propeller rate before the step, rpm (default 0: from rest)",
    )
    step.add_argument("--vehicle", default=str(DEFAULT_VEHICLE_FILE), help=vehicle_help)
    step.add_argument("--json", action="store_true", help="print JSON instead of a table")
    step.set_defaults(func=_cmd_model_step)

    bench = sub.add_parser("bench", help="benchmarks that print figures")
    bsub = bench.add_subparsers(dest="bench", required=True, metavar="BENCH")
    bm = bsub.add_parser("model", help="batch integration of the vehicle model (one core)")
    bm.add_argument("--trajectories", type=int, default=10_000, help="batch size (default 10000)")
    bm.add_argument("--horizon", type=float, default=10.0, help="seconds per trajectory (default 10)")
    bm.add_argument("--repeats", type=int, default=5, help="runs; the median is reported (default 5)")
    bm.add_argument("--json", dest="json_file", metavar="FILE", help="also write the figures as JSON")
    bm.set_defaults(func=_cmd_bench_model)
    bt = bsub.add_parser("tables", help="table build time and size, interpolation rate, candidate evaluation")
    bt.add_argument("--quick", action="store_true", help="small sizes, for a smoke test")
    bt.add_argument("--study", action="store_true", help="build variants of the default spec side by side")
    bt.add_argument("--json", dest="json_file", metavar="FILE", help="also write the figures as JSON")
    bt.set_defaults(func=_cmd_bench_tables)

    from autonomy.bench.control import CASES, ESTIMATORS
    from autonomy.control import CONTROLLERS

    bc = bsub.add_parser("control", help="RAS-MPC, AS-MPC, both NMPCs and LOS+PID flown side by side")
    bc.add_argument("--quick", action="store_true", help="short legs, for a smoke test")
    bc.add_argument("--json", dest="json_file", metavar="FILE", help="also write the figures as JSON")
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
        type=int,
        default=1,
        help="fly each case with this many emulator seeds and report the means (default 1)",
    )
    bc.set_defaults(func=_cmd_bench_control)

    be = bsub.add_parser("ekf", help="Monte Carlo of the navigation EKF on the emulated vehicle")
    be.add_argument("--quick", action="store_true", help="4 short trials, for a smoke test")
    be.add_argument("--trials", type=int, default=50, help="Monte Carlo trials (default 50)")
    be.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    be.add_argument("--json", dest="json_file", metavar="FILE", help="also write the figures as JSON")
    be.set_defaults(func=_cmd_bench_ekf)

    tables = sub.add_parser("tables", help="build, inspect and verify the look-up tables")
    tsub = tables.add_subparsers(dest="tables", required=True, metavar="ACTION")
    tb = tsub.add_parser("build", help="build the tables of a spec (default: tables/remus100.toml)")
    tb.add_argument("spec", nargs="?", default=str(DEFAULT_SPEC_FILE), help="table build spec (TOML)")
    tb.add_argument("--out", help="output directory (default: tables/<name>/ beside the spec)")
    tb.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    tb.add_argument("--quiet", action="store_true", help="no progress bar")
    tb.set_defaults(func=_cmd_tables_build)
    ti = tsub.add_parser("info", help="what a built table holds")
    ti.add_argument("directory", help="a built table directory")
    ti.add_argument("--json", action="store_true", help="print JSON instead of a table")
    ti.set_defaults(func=_cmd_tables_info)
    tv = tsub.add_parser("verify", help="exit 0 when a built table is intact and current, else say why")
    tv.add_argument("directory", help="a built table directory")
    tv.add_argument("--spec", help="check against this spec (default: the one recorded in the manifest)")
    tv.set_defaults(func=_cmd_tables_verify)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args))
    except RasauvError as exc:
        print(f"rasauv: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
