"""``rasauv log plot``: the fleet's tracks, modes and errors from their flight logs, as one PNG.

Left, the map (east to the right, north up, equal scale): each vehicle's
estimated track, the path, the obstacles (given, or the last set a log
characterised) and formation snapshots, lines joining the vehicles at a few
common times (the picture of the paper's Fig. 6).  Right, the mode timeline
of each vehicle, and errors over time: the cross-track distance to the path
when the path is given, and the EKF's position sigma.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, never a window: the CLI runs headless
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle, Polygon
from numpy.typing import NDArray

from autonomy.flightlog.topics import ESTIMATE, MODE, OBSTACLES, VEHICLE_METADATA, obstacles_from_payload
from autonomy.records import CircleObstacle
from bridge.errors import InputError
from bridge.flightlog import FlightLogReader
from bridge.records import MissionMode

__all__ = ["cross_track_m", "plot"]

SNAPSHOTS = 5


@dataclass
class _Track:
    label: str
    t_s: list[float] = field(default_factory=list)
    x_m: list[float] = field(default_factory=list)
    y_m: list[float] = field(default_factory=list)
    sigma_m: list[float] = field(default_factory=list)
    modes: list[tuple[float, str]] = field(default_factory=list)
    obstacles: list[CircleObstacle] = field(default_factory=list)


def _nan(v: object) -> float:
    return float(v) if isinstance(v, int | float) else float("nan")


def _read(path: str | os.PathLike[str]) -> _Track:
    with FlightLogReader(path) as reader:
        track = _Track(Path(path).stem)
        for topic, t_s, p in reader.messages((ESTIMATE, MODE, OBSTACLES)):
            if topic == ESTIMATE:
                track.t_s.append(t_s)
                track.x_m.append(_nan(p.get("x_m")))
                track.y_m.append(_nan(p.get("y_m")))
                track.sigma_m.append(_nan(p.get("position_std_m")))
            elif topic == MODE:
                track.modes.append((t_s, str(p.get("mode"))))
            else:
                track.obstacles = obstacles_from_payload(p)
        vid = reader.metadata.get(VEHICLE_METADATA, {}).get("vehicle_id")
        if vid is not None:
            track.label = f"vehicle {vid}"
    return track


def cross_track_m(xy_ne_m: NDArray[np.float64], waypoints: Sequence[tuple[float, float]]) -> NDArray[np.float64]:
    """Distance (m) of each point (N, 2) to the polyline through ``waypoints`` (north, east)."""
    w = np.asarray(waypoints, dtype=np.float64)
    if w.ndim != 2 or w.shape[0] < 2 or w.shape[1] != 2:
        raise InputError(f"path waypoints: expected at least two (north, east) pairs, got shape {w.shape}")
    a, b = w[:-1], w[1:]
    ab = b - a
    length2 = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    p = xy_ne_m[:, None, :]
    s = np.clip(np.sum((p - a) * ab, axis=2) / length2, 0.0, 1.0)
    nearest = a + s[..., None] * ab
    d: NDArray[np.float64] = np.min(np.linalg.norm(p - nearest, axis=2), axis=1)
    return d


def plot(
    paths: Sequence[str | os.PathLike[str]],
    out_png: str | os.PathLike[str],
    path_waypoints: Sequence[tuple[float, float]] | None = None,
    obstacles: Sequence[CircleObstacle] | None = None,
    polygons: Sequence[Sequence[tuple[float, float]]] = (),
) -> Path:
    """Draw the logs at ``paths`` (one per vehicle) into ``out_png``; returns its path.

    ``obstacles`` and ``polygons`` (vertices, north and east, m) are the
    true ones where known (``rasauv sim`` passes its scenario's); without
    ``obstacles`` the circles a log last characterised are drawn.
    """
    if not paths:
        raise InputError("log plot: expected at least one flight log")
    tracks = [_read(p) for p in paths]
    fig = plt.figure(figsize=(15, 8.5), dpi=100)
    grid = fig.add_gridspec(2, 2, width_ratios=(1.25, 1.0), height_ratios=(1.0, 1.6))
    ax_map = fig.add_subplot(grid[:, 0])
    ax_mode = fig.add_subplot(grid[0, 1])
    ax_err = fig.add_subplot(grid[1, 1], sharex=ax_mode)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]

    # the map: east horizontal, north vertical
    if path_waypoints is not None:
        w = np.asarray(path_waypoints, dtype=np.float64)
        ax_map.plot(w[:, 1], w[:, 0], "k--", lw=1.0, label="path")
    shown = list(obstacles) if obstacles is not None else next((t.obstacles for t in tracks if t.obstacles), [])
    for o in shown:
        ax_map.add_patch(Circle((o.center_ne_m[1], o.center_ne_m[0]), o.radius_m, color="tab:red", alpha=0.35))
        if o.safety_m > 0:
            r = o.radius_m + o.safety_m
            ax_map.add_patch(Circle((o.center_ne_m[1], o.center_ne_m[0]), r, fill=False, ls=":", color="tab:red"))
    for vertices in polygons:
        v = np.asarray(vertices, dtype=np.float64)
        ax_map.add_patch(Polygon(v[:, ::-1], closed=True, color="tab:red", alpha=0.35))
    for i, tr in enumerate(tracks):
        c = colors[i % len(colors)]
        ax_map.plot(tr.y_m, tr.x_m, color=c, lw=1.4, label=tr.label)
        if tr.t_s:
            ax_map.plot(tr.y_m[0], tr.x_m[0], "o", color=c, ms=5)
            ax_map.plot(tr.y_m[-1], tr.x_m[-1], "s", color=c, ms=5)
    live = [t for t in tracks if len(t.t_s) >= 2]
    if len(live) >= 2:
        t0 = max(t.t_s[0] for t in live)
        t1 = min(t.t_s[-1] for t in live)
        if t1 > t0:
            for ts in np.linspace(t0, t1, SNAPSHOTS):
                xs = [np.interp(ts, t.t_s, t.x_m) for t in live]
                ys = [np.interp(ts, t.t_s, t.y_m) for t in live]
                ax_map.plot(ys, xs, "-", color="0.35", lw=0.8, marker="^", ms=6)
                ax_map.annotate(f"{ts:.0f} s", (ys[0], xs[0]), fontsize=7, xytext=(4, 4), textcoords="offset points")
    ax_map.set_aspect("equal", adjustable="datalim")
    ax_map.set_xlabel("east (m)")
    ax_map.set_ylabel("north (m)")
    ax_map.set_title("tracks (estimates), path, obstacles and formation snapshots")
    ax_map.grid(True, lw=0.3)
    ax_map.legend(loc="best", fontsize=8)

    # the mode timeline: one bar per vehicle, a colour per mode
    mode_colors = {m.name: plt.get_cmap("tab10")(int(m) % 10) for m in MissionMode}
    seen: set[str] = set()
    for i, tr in enumerate(tracks):
        end = tr.t_s[-1] if tr.t_s else (tr.modes[-1][0] if tr.modes else 0.0)
        for j, (ts, m) in enumerate(tr.modes):
            te = tr.modes[j + 1][0] if j + 1 < len(tr.modes) else max(end, ts)
            ax_mode.broken_barh(
                [(ts, te - ts)], (i - 0.4, 0.8), color=mode_colors.get(m, "0.5"), label=None if m in seen else m
            )
            seen.add(m)
    ax_mode.set_yticks(range(len(tracks)), [t.label for t in tracks])
    ax_mode.set_ylim(-0.6, len(tracks) - 0.4)
    ax_mode.set_title("mission mode")
    if seen:
        ax_mode.legend(loc="upper right", fontsize=7, ncols=min(len(seen), 4))

    # errors over time
    for i, tr in enumerate(tracks):
        c = colors[i % len(colors)]
        if not tr.t_s:
            continue
        t = np.asarray(tr.t_s)
        if path_waypoints is not None:
            xy = np.column_stack((tr.x_m, tr.y_m))
            ax_err.plot(t, cross_track_m(xy, path_waypoints), color=c, lw=1.0, label=f"{tr.label} cross-track")
        ax_err.plot(t, tr.sigma_m, color=c, lw=1.0, ls="--", label=f"{tr.label} EKF sigma")
    ax_err.set_xlabel("time (s)")
    ax_err.set_ylabel("m")
    ax_err.set_title("errors: cross-track to the path (solid), EKF position sigma (dashed)")
    ax_err.grid(True, lw=0.3)
    ax_err.legend(loc="upper right", fontsize=7)

    fig.tight_layout()
    out = Path(out_png)
    try:
        fig.savefig(out)
    except OSError as exc:
        raise InputError(f"{out}: cannot write the plot: {exc.strerror or exc}") from exc
    finally:
        plt.close(fig)
    return out
