"""``rasauv tables build``: every table of a spec, computed once, offline.

Stages: the attainable-set entries of every velocity bin (in parallel over
bins with ``jobs`` processes; each bin is independent, so the arrays are
byte-identical whatever ``jobs`` is), the Proposition 2 figures, the
straight-leg and loiter value functions, and a check of the velocity-bin
interpolation against direct integration.  Then the directory is written,
manifest last.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from autonomy.lookup.attainable import bin_initial_state, build_bin, steady_turn_sideslip_per_yaw_rate_m
from autonomy.lookup.near_field import discount_rate_per_s, tracking_cost_to_go
from autonomy.lookup.proposition2 import (
    control_grids,
    estimate_constants,
    measured_hausdorff,
    sample_admissible_states,
)
from autonomy.lookup.spec import TableSpec, load_spec
from autonomy.lookup.store import check_output_dir, default_table_dir, write_table_dir
from autonomy.lookup.value import (
    ValueSolution,
    loiter_grid,
    loiter_relative,
    solve_value,
    straight_grid,
    straight_relative,
)
from vehicle_model import ModelCoefficients, integrate, load_vehicle_params, trim_thrust_n

__all__ = ["build_tables"]

_SEED = 20260101  # the build's only randomness: where Proposition 2 and the bin check sample


def _bin_values(spec: TableSpec) -> list[tuple[float, ...]]:
    return list(itertools.product(*(a.tolist() for a in spec.bin_axes)))


def _bin_job(args: tuple[str, float, list[tuple[float, ...]]]) -> list[tuple[NDArray[np.float64], ...]]:
    """Worker: table entries and measured d_H of some bins (a top-level function, for pickling)."""
    spec = load_spec(args[0])
    shear = args[1]
    k = load_vehicle_params(spec.vehicle_path).coefficients
    h = spec.horizon
    tau_trim = trim_thrust_n(spec.cost.nominal_speed_mps, k)
    scale = np.array(spec.proposition2.state_scale)
    out: list[tuple[NDArray[np.float64], ...]] = []
    for u, w, r, d in args[2]:
        x0 = bin_initial_state(u, w, r, d, k, shear)
        base = spec.base_rpm(u, k)
        coarse, fine = control_grids(
            np.array(spec.controls.rpm_factor) * base,
            np.radians(spec.controls.rudder_deg),
            spec.proposition2.refine,
            k,
        )
        b = build_bin(
            x0,
            [spec.absolute_controls(base, k, g) for g in spec.segment_grids()],
            h.segments,
            h.steps_per_segment,
            h.samples_per_segment,
            h.dt_s,
            k,
            tau_trim,
            (spec.cost.r[0], spec.cost.r[1]),
        )
        dh = measured_hausdorff(x0, coarse, fine, h.delta_s, h.dt_s, k, scale)
        out.append((b.pose, b.velocity, b.control_cost, b.thrust_integral, np.array(dh), np.array([base])))
    return out


def _chunks(items: list[tuple[float, ...]], size: int) -> Iterator[list[tuple[float, ...]]]:
    for i in range(0, len(items), size):
        yield items[i : i + size]


def _dp_transitions(spec: TableSpec, k: ModelCoefficients, speed: float) -> tuple[Any, NDArray[np.float64]]:
    """One-segment transitions of the constant controls from the straight run at ``speed``, priced at its trim."""
    h = spec.horizon
    x0 = bin_initial_state(speed, 0.0, 0.0, 0.0, k, 0.0)
    b = build_bin(
        x0,
        spec.absolute_controls(spec.base_rpm(speed, k), k),
        1,
        h.steps_per_segment,
        h.samples_per_segment,
        h.dt_s,
        k,
        trim_thrust_n(speed, k),
        (spec.cost.r[0], spec.cost.r[1]),
    )
    times = h.delta_s * np.arange(1, h.samples_per_segment + 1) / h.samples_per_segment
    return b, times


def _vi_figures(sol: ValueSolution, seconds: float) -> dict[str, Any]:
    return {
        "iterations": sol.iterations,
        "bellman_residual": sol.bellman_residual,
        "relative_residual": sol.relative_residual,
        "converged": sol.converged,
        "seconds": seconds,
    }


def _straight_value(spec: TableSpec, k: ModelCoefficients, speed: float) -> ValueSolution:
    """V(e, s, chi) for the reference moving at ``speed``, from that straight run's own transitions."""
    b, times = _dp_transitions(spec, k, speed)
    q_along, q_cross, q_heading = spec.cost.q
    sv = spec.value.straight
    g = straight_grid(sv.cross_track_m, sv.along_track_m, sv.heading_bins)
    pts = g.points()
    path = straight_relative(pts[:, 0], pts[:, 1], pts[:, 2], b.pose, times, speed)
    return solve_value(
        g,
        pts,
        path,
        np.array([q_cross, q_along, q_heading]),
        b.control_cost,
        times,
        sv.discount,
        sv.tolerance,
        sv.max_iterations,
    )


def _value_functions(spec: TableSpec, k: ModelCoefficients) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
    q_along, q_cross, q_heading = spec.cost.q
    sv, lv = spec.value.straight, spec.value.loiter
    straight: list[NDArray[np.float64]] = []
    figures: dict[str, Any] = {"straight": {}}
    for speed in sv.speeds_mps:
        t0 = time.perf_counter()
        sol = _straight_value(spec, k, speed)
        straight.append(sol.values)
        figures["straight"][f"{speed:g}"] = _vi_figures(sol, time.perf_counter() - t0)
    t1 = time.perf_counter()
    b, times = _dp_transitions(spec, k, spec.cost.nominal_speed_mps)
    g = loiter_grid(lv.radial_m, lv.heading_bins)
    pts = g.points()
    path = loiter_relative(pts[:, 0], pts[:, 1], lv.radius_m, b.pose)
    loiter = solve_value(
        g,
        pts,
        path,
        np.array([q_cross, q_heading]),
        b.control_cost,
        times,
        lv.discount,
        lv.tolerance,
        lv.max_iterations,
    )
    figures["loiter"] = _vi_figures(loiter, time.perf_counter() - t1)
    alpha = discount_rate_per_s(sv.discount, spec.horizon.delta_s)
    near = np.stack(
        [
            tracking_cost_to_go(k, speed, (q_along, q_cross, q_heading), (spec.cost.r[0], spec.cost.r[1]), alpha)
            for speed in sv.speeds_mps
        ]
    )
    arrays = {
        "v_straight": np.stack(straight),
        "v_loiter": loiter.values,
        "straight_speeds": np.array(sv.speeds_mps),
        "near_field": near,
    }
    return arrays, figures


def build_tables(
    spec: TableSpec,
    out: Path | None = None,
    jobs: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """Build every table of ``spec`` into ``out`` (default: ``default_table_dir(spec)``); returns the manifest."""
    started = time.perf_counter()
    out = out if out is not None else default_table_dir(spec)
    check_output_dir(out)  # before minutes of work, not after
    k = load_vehicle_params(spec.vehicle_path).coefficients
    bins = _bin_values(spec)
    shear = steady_turn_sideslip_per_yaw_rate_m(k, spec.cost.nominal_speed_mps)
    chunk = max(1, math.ceil(len(bins) / (8 * max(jobs, 1))))
    jobs_args = [(str(spec.path), shear, c) for c in _chunks(bins, chunk)]
    results: list[tuple[NDArray[np.float64], ...]] = []
    bar = tqdm(total=len(bins) + 3, desc=f"tables {spec.name}", unit="bin", disable=not progress)
    with bar:
        if jobs > 1:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                for part in pool.map(_bin_job, jobs_args):
                    results += part
                    bar.update(len(part))
        else:
            for a in jobs_args:
                part = _bin_job(a)
                results += part
                bar.update(len(part))
        shape = spec.bin_shape
        pose = np.stack([r[0] for r in results]).astype(np.float32).reshape(*shape, *results[0][0].shape)
        velocity = np.stack([r[1] for r in results]).astype(np.float32).reshape(*shape, *results[0][1].shape)
        cost = np.stack([r[2] for r in results]).astype(np.float32).reshape(*shape, -1)
        thrust = np.stack([r[3] for r in results]).astype(np.float32).reshape(*shape, -1)
        measured = np.array([float(r[4][0]) for r in results]).reshape(shape)
        measured_pos = np.array([float(r[4][1]) for r in results])
        rpm_base = np.array([float(r[5][0]) for r in results]).reshape(shape)

        bar.set_postfix_str("Proposition 2")
        prop2 = _proposition2_figures(spec, k, measured)
        prop2["measured_position_m_max"] = float(measured_pos.max())
        prop2["measured_position_m_mean"] = float(measured_pos.mean())
        bar.update(1)
        bar.set_postfix_str("value iteration")
        values, vi = _value_functions(spec, k)
        bar.update(1)
        h = spec.horizon
        n_c = len(spec.control_grid)
        sequences = np.array(list(itertools.product(*(range(len(g)) for g in spec.segment_grids()))), dtype=np.int32)
        per_seg = np.arange(1, h.samples_per_segment + 1) * (h.delta_s / h.samples_per_segment)
        sample_times = np.concatenate([i * h.delta_s + per_seg for i in range(h.segments)])
        arrays: dict[str, NDArray[Any]] = {
            "controls": spec.control_grid,
            "later_controls": spec.later_control_grid,
            "sequences": sequences,
            "sample_times": sample_times,
            "pose": pose,
            "velocity": velocity,
            "control_cost": cost,
            "thrust_integral": thrust,
            "rpm_base": rpm_base,
            "prop2_measured": measured,
            "sideslip_per_yaw_rate": np.array([shear]),
            **values,
        }
        bar.set_postfix_str("bin interpolation check")
        bin_check = _bin_interpolation_check(spec, k, arrays)
        # what the RAS-MPC tube starts from, as an array so that its checksum covers it
        arrays["position_error_m"] = np.array(
            [prop2["measured_position_m_max"] + bin_check["end_position_error_m_rms"]]
        )
        bar.update(1)
    figures = {
        "sizes": {
            "bins": len(bins),
            "bin_shape": list(spec.bin_shape),
            "controls": n_c,
            "candidates": spec.n_candidates,
            "samples": len(sample_times),
        },
        "horizon": {"delta_s": h.delta_s, "segments": h.segments, "horizon_s": h.horizon_s},
        "proposition2": prop2,
        "value_iteration": vi,
        "bin_interpolation": bin_check,
        "build_seconds": time.perf_counter() - started,
    }
    return write_table_dir(out, spec, arrays, figures)


def _proposition2_figures(spec: TableSpec, k: ModelCoefficients, measured: NDArray[np.float64]) -> dict[str, Any]:
    p = spec.proposition2
    base = spec.base_rpm(spec.cost.nominal_speed_mps, k)
    coarse, fine = control_grids(
        np.array(spec.controls.rpm_factor) * base, np.radians(spec.controls.rudder_deg), p.refine, k
    )
    xs = sample_admissible_states(spec.bin_axes, p.samples, k, np.random.default_rng(_SEED))
    c = estimate_constants(xs, coarse, fine, k, np.array(p.state_scale))
    bound = c.bound(spec.horizon.delta_s)
    return {
        "eps": c.eps,
        "K": c.K,
        "K_f": c.K_f,
        "bound": bound,
        "measured_max": float(measured.max()),
        "measured_mean": float(measured.mean()),
        "holds": bool(measured.max() <= bound),
        "refine": p.refine,
        "state_scale": p.state_scale,
        "norm": "|z / state_scale|_2, full state",
    }


def _bin_interpolation_check(
    spec: TableSpec, k: ModelCoefficients, arrays: dict[str, NDArray[Any]], n: int = 24
) -> dict[str, Any]:
    """Interpolated table end points against direct integration, at random velocities inside the bins."""
    from autonomy.lookup.bins import bin_simplex

    rng = np.random.default_rng(_SEED + 1)
    axes = spec.bin_axes
    h = spec.horizon
    seq = arrays["sequences"]
    rpm_base = arrays["rpm_base"].reshape(-1)
    pose = arrays["pose"].reshape(-1, *arrays["pose"].shape[len(axes) :])
    pos_err, head_err = [], []
    for _ in range(n):
        q = [float(rng.uniform(a[0], a[-1])) for a in axes]
        simplex = bin_simplex(axes, q)
        table_end = np.tensordot(simplex.weight, pose[simplex.flat_index, -1], axes=1)  # (3, K)
        x0 = bin_initial_state(q[0], q[1], q[2], q[3], k, float(arrays["sideslip_per_yaw_rate"][0]))
        x = np.repeat(x0[:, None], len(seq), axis=1)
        base = float(simplex.weight @ rpm_base[simplex.flat_index])  # as online
        for j, grid in enumerate(spec.segment_grids()):
            x = integrate(x, spec.absolute_controls(base, k, grid)[seq[:, j]].T, h.steps_per_segment, h.dt_s, k).final
        pos_err.append(np.hypot(table_end[0] - x[0], table_end[1] - x[1]))
        head_err.append(np.abs(table_end[2] - x[2]))
    pe, he = np.concatenate(pos_err), np.concatenate(head_err)
    return {
        "samples": n,
        "candidates_each": len(seq),
        "end_position_error_m_rms": float(np.sqrt(np.mean(pe**2))),
        "end_position_error_m_max": float(pe.max()),
        "end_heading_error_rad_rms": float(np.sqrt(np.mean(he**2))),
        "end_heading_error_rad_max": float(he.max()),
    }
