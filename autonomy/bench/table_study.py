"""How the default table spec was chosen: variants of it built and measured side by side.

Each variant changes one thing of ``tables/remus100.toml`` (Delta, m, the
rudder levels, the yaw-rate bins, the reference speeds) and reports what it
costs (candidates, size, build time, the online evaluation time), what it
buys in the tables (the velocity-bin interpolation error of the end points,
Proposition 2's measured distance to a 4x finer grid) and in closed loop:
RAS-MPC flying the control benchmark's ``straight`` and ``current`` cases
on it (cross-track and along-track RMS after 60 s, effort).
``rasauv bench tables --study`` prints it; the numbers and the choice are
written down in ``tables/README.md``.
"""

from __future__ import annotations

import re
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from autonomy.bench.tables import evaluation_times_ms
from autonomy.lookup.build import build_tables
from autonomy.lookup.spec import DEFAULT_SPEC_FILE, load_spec
from autonomy.lookup.tables import LookupTables

__all__ = ["VARIANTS", "run_table_study"]

# name -> (TOML key regex, replacement) applied to the default spec's text
_RUDDER = r"rudder_deg = \[-13\.6, -6\.0, -1\.5, 0\.0, 1\.5, 6\.0, 13\.6\]"
_YAW = r"r_radps = \[-0\.4, -0\.2, -0\.1, -0\.05, 0\.0, 0\.05, 0\.1, 0\.2, 0\.4\]"
VARIANTS: dict[str, list[tuple[str, str]]] = {
    "default": [],
    "Delta 1 s": [(r"delta_s = 2\.0", "delta_s = 1.0")],
    "Delta 3 s": [(r"delta_s = 2\.0", "delta_s = 3.0")],
    "m 1 (one segment)": [(r"segments = 2", "segments = 1")],
    "second segment may change speed": [
        (r"later_rpm_factor = \[1\.0\]", "later_rpm_factor = [0.5, 0.9, 1.0, 1.1, 1.5]")
    ],
    "rudder in 4.5 deg steps": [(_RUDDER, "rudder_deg = [-13.6, -9.0, -4.5, 0.0, 4.5, 9.0, 13.6]")],
    "9 rudder levels": [(_RUDDER, "rudder_deg = [-13.6, -9.0, -4.5, -1.5, 0.0, 1.5, 4.5, 9.0, 13.6]")],
    "yaw-rate bins every 0.2 rad/s": [(_YAW, "r_radps = [-0.4, -0.2, 0.0, 0.2, 0.4]")],
    "3 rpm levels": [(r"rpm_factor = \[0\.5, 0\.9, 1\.0, 1\.1, 1\.5\]", "rpm_factor = [0.5, 1.0, 1.5]")],
    "3 reference speeds": [(r"speeds_mps = \[0\.8, 1\.1, 1\.5, 1\.9, 2\.2\]", "speeds_mps = [0.8, 1.5, 2.2]")],
}


def _variant_text(text: str, edits: list[tuple[str, str]]) -> str:
    for pattern, repl in edits:
        text, n = re.subn(pattern, repl, text, count=1)
        if n != 1:
            raise ValueError(f"table study: pattern {pattern!r} not found in the default spec")
    return text.replace(
        '"../config/vehicles/remus100.toml"',
        f'"{DEFAULT_SPEC_FILE.parent.parent}/config/vehicles/remus100.toml"',
    )


def run_table_study(variants: dict[str, list[tuple[str, str]]] = VARIANTS) -> list[dict[str, Any]]:
    rows = []
    base = DEFAULT_SPEC_FILE.read_text(encoding="utf-8")
    with tempfile.TemporaryDirectory() as tmp:
        for i, (name, edits) in enumerate(variants.items()):
            spec_path = Path(tmp) / f"v{i}.toml"
            spec_path.write_text(_variant_text(base, edits), encoding="utf-8")
            spec = load_spec(spec_path)
            t0 = time.perf_counter()
            m = build_tables(spec, Path(tmp) / f"v{i}", jobs=2, progress=False)
            build_s = time.perf_counter() - t0
            tables = LookupTables.open(Path(tmp) / f"v{i}", spec)
            evals = evaluation_times_ms(tables, 500, np.random.default_rng(0))
            flown = {case: _closed_loop(tables, case) for case in ("straight", "current")}
            rows.append(
                {
                    "variant": name,
                    "candidates": m["sizes"]["candidates"],
                    "horizon_s": m["horizon"]["horizon_s"],
                    "size_mb": m["total_bytes"] / 1e6,
                    "build_s": build_s,
                    "eval_ms_p50": float(np.percentile(evals, 50)),
                    "bin_interp_rms_m": m["bin_interpolation"]["end_position_error_m_rms"],
                    "bin_interp_max_m": m["bin_interpolation"]["end_position_error_m_max"],
                    "prop2_measured_mean": m["proposition2"]["measured_mean"],
                    "straight_vi_s": sum(f["seconds"] for f in m["value_iteration"]["straight"].values()),
                    **{f"{case}_{key}": value for case, figs in flown.items() for key, value in figs.items()},
                }
            )
            del tables
    return rows


def _closed_loop(tables: LookupTables, case: str) -> dict[str, Any]:
    """RAS-MPC on these tables, one benchmark case on the true state: xtrack, along, effort."""
    from autonomy.bench.control import CASES, flight_metrics, fly
    from autonomy.control import RasMpc
    from vehicle_model import load_vehicle_params

    params = load_vehicle_params(tables.spec.vehicle_path)
    m = flight_metrics(CASES[case], fly(CASES[case], RasMpc(tables), params), tables, params.coefficients)
    return {"xtrack_m": m["cross_track_rms_m"], "along_m": m["along_track_rms_m"], "effort": m["effort"]}


def format_study(rows: list[dict[str, Any]]) -> str:
    keys = list(rows[0])
    widths = [max(len(k), *(len(_fmt(r[k])) for r in rows)) for k in keys]
    lines = ["  ".join(k.ljust(w) for k, w in zip(keys, widths, strict=True))]
    lines += ["  ".join(_fmt(r[k]).ljust(w) for k, w in zip(keys, widths, strict=True)) for r in rows]
    return "\n".join(lines)


def _fmt(v: Any) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)
