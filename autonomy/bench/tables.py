"""``rasauv bench tables``: what the look-up tables cost to build and to read.

- build: wall time and size of the default tables (2 worker processes);
- interpolation: Kuhn-simplex queries per second on a 3-D value table;
- one candidate evaluation: read the table at a state (velocity-bin
  interpolation, rotation, translation, current drift of every candidate),
  put every end point in the leg frame and interpolate V there: the table
  work of one AS-MPC step, p50/p99/max over many random states.

``--quick`` uses the small spec so the suite can run it in seconds; the
targets are set for the default spec, so a quick run is not judged against
them (no ``meets_target``).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from autonomy.bench.lookup_interp import run_interp_bench
from autonomy.bench.targets import Targets, meets_targets
from autonomy.lookup.build import build_tables
from autonomy.lookup.frames import leg_frame
from autonomy.lookup.spec import DEFAULT_SPEC_FILE, load_spec
from autonomy.lookup.tables import LookupTables

__all__ = ["TARGETS", "evaluation_times_ms", "run_tables_bench"]

SMALL_SPEC_FILE = DEFAULT_SPEC_FILE.parent / "remus100-small.toml"

TARGETS: Targets = {
    "build_s": ("<", 60.0),
    "size_mb": ("<=", 50.0),
    "interp_kuhn_3d_qps": (">=", 2e6),
    "obstacle_field_300m_ms": ("<", 100.0),
}
"""What the default spec's run must show: figure -> (comparison, bound)."""


def evaluation_times_ms(tables: LookupTables, n: int, rng: np.random.Generator) -> np.ndarray:
    times = np.empty(n)
    for i in range(n):
        x, y = rng.uniform(-30, 30, 2)
        psi = rng.uniform(-np.pi, np.pi)
        u, v, r, d = (
            rng.uniform(1.0, 2.0),
            rng.uniform(-0.1, 0.1),
            rng.uniform(-0.2, 0.2),
            rng.uniform(-0.2, 0.2),
        )
        t0 = time.perf_counter()
        c = tables.candidates(x, y, psi, u, v, r, d, (0.1, -0.2))
        z = leg_frame(c.pose[-1, 0], c.pose[-1, 1], c.pose[-1, 2], (0.0, 0.0), 0.3, 5.0)
        tables.straight_value(z)
        times[i] = (time.perf_counter() - t0) * 1e3
    return times


def run_tables_bench(quick: bool = False) -> dict[str, Any]:
    spec = load_spec(SMALL_SPEC_FILE if quick else DEFAULT_SPEC_FILE)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        manifest = build_tables(spec, Path(tmp) / spec.name, jobs=2, progress=False)
        build_s = time.perf_counter() - t0
        tables = LookupTables.open(Path(tmp) / spec.name, spec)
        evals = evaluation_times_ms(tables, 200 if quick else 3000, np.random.default_rng(0))
        del tables
    interp = run_interp_bench(n_queries=100_000 if quick else 1_000_000, repeats=3 if quick else 5)
    figures: dict[str, Any] = {
        "spec": spec.name,
        "quick": quick,
        "build_s": build_s,
        "size_mb": manifest["total_bytes"] / 1e6,
        "candidates": manifest["sizes"]["candidates"],
        "bins": manifest["sizes"]["bins"],
        "interp_kuhn_3d_qps": interp["kuhn_3d_fast_qps"],
        "interp_multilinear_3d_qps": interp["multilinear_3d_qps"],
        "obstacle_field_300m_ms": interp["obstacle_field_300m_ms"],
        "candidate_eval_ms_p50": float(np.percentile(evals, 50)),
        "candidate_eval_ms_p99": float(np.percentile(evals, 99)),
        "candidate_eval_ms_max": float(evals.max()),
        "targets": {key: bound for key, (_, bound) in TARGETS.items()},
    }
    if not quick:
        figures["meets_target"] = meets_targets(figures, TARGETS)
    return figures
