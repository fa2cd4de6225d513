"""``rasauv bench profile``: where one simulated vehicle-second goes, by component.

Runs a scenario (default the paper's, cut to ``duration_s``) through
:func:`autonomy.sim.run_scenario` under cProfile and attributes the time to
the components of the vehicle loop and the plant by their entry points:
each component's figure is the cumulative time of the functions listed for
it in :data:`COMPONENTS` (which call each other only within a component).
"other" is the rest: the loop's own glue, the simulator's scoring, Python.

cProfile's overhead falls on Python calls, so it inflates call-heavy parts
(the pure-Python MAVLink parser) more than numpy-heavy ones: read the
shares, not the absolute microseconds, and take the speed from
``rasauv sim``'s own ``sim_time_s / wall_time_s``, which runs unprofiled.
"""

from __future__ import annotations

import cProfile
import pstats
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from autonomy.lookup.tables import ensure_tables
from autonomy.scenario import DEFAULT_SCENARIO_FILE, load_scenario
from autonomy.sim import run_scenario
from vehicle_model import load_vehicle_params

__all__ = ["COMPONENTS", "ProfileResult", "run_profile"]

COMPONENTS: dict[str, tuple[tuple[str, str], ...]] = {
    "ekf": (("autonomy/estimation/ekf.py", "process"), ("autonomy/estimation/ekf.py", "estimate"),
            ("autonomy/estimation/ekf.py", "health")),
    "mavlink codec (both ends)": (("bridge/mavlink/board.py", "poll"), ("bridge/mavlink/board.py", "send"),
                                  ("bridge/mavlink/board.py", "publish")),
    "emulator (physics, sensors)": (("vehicle_model/emulator.py", "advance_to"),),
    "obstacle map": (("autonomy/obstacles/map.py", "tick"), ("autonomy/obstacles/map.py", "add_sighting"),
                     ("autonomy/vehicle/avoidance.py", "events")),
    "formation shift, detour field": (("autonomy/vehicle/avoidance.py", "shift"),
                                      ("autonomy/vehicle/avoidance.py", "field")),
    "formation reference, neighbours": (("autonomy/formation/reference.py", "slot_reference"),
                                        ("autonomy/formation/reference.py", "slot_leg_reference"),
                                        ("autonomy/formation/reference.py", "step_progress"),
                                        ("autonomy/formation/reference.py", "measured_progress_m"),
                                        ("autonomy/formation/neighbours.py", "predict_neighbours")),
    "controller (RAS-MPC)": (("autonomy/control/mpc.py", "step"),),
    "mcap log": (("autonomy/flightlog/topics.py", "log_frames"), ("autonomy/flightlog/topics.py", "log_estimate"),
                 ("autonomy/flightlog/topics.py", "log_decision"), ("autonomy/flightlog/topics.py", "log_command"),
                 ("autonomy/flightlog/topics.py", "log_mode"), ("autonomy/flightlog/topics.py", "log_obstacles")),
    "acoustic (modem, channel)": (("bridge/acoustic/modem.py", "poll"), ("bridge/acoustic/modem.py", "tick"),
                                  ("vehicle_model/acoustic_channel.py", "advance")),
    "mission (automaton, coordinator)": (("autonomy/mission/coordinator.py", "on_tick"),
                                         ("autonomy/mission/coordinator.py", "on_event"),
                                         ("autonomy/mission/coordinator.py", "on_decision")),
    "once a run: build, scoring, tracks.png": (("autonomy/sim.py", "_build"), ("autonomy/sim.py", "_summary"),
                                               ("autonomy/flightlog/plot.py", "plot")),
}  # fmt: skip


@dataclass(frozen=True)
class ProfileResult:
    scenario: str
    vehicles: int
    sim_time_s: float
    profiled_wall_s: float
    total_s: float
    by_component_s: dict[str, float]

    @property
    def per_vehicle_second_us(self) -> dict[str, float]:
        scale = 1e6 / (self.sim_time_s * self.vehicles)
        return {name: s * scale for name, s in self.by_component_s.items()}

    def as_dict(self) -> dict[str, Any]:
        per = self.per_vehicle_second_us
        return {
            "scenario": self.scenario,
            "vehicles": self.vehicles,
            "sim_time_s": self.sim_time_s,
            "profiled_wall_s": self.profiled_wall_s,
            "components": [
                {
                    "component": name,
                    "us_per_vehicle_s": round(per[name], 1),
                    "share": round(s / self.total_s, 3),
                }
                for name, s in sorted(self.by_component_s.items(), key=lambda kv: -kv[1])
            ],
        }


def _cumulative(stats: pstats.Stats, entries: tuple[tuple[str, str], ...]) -> float:
    raw: dict[tuple[str, int, str], tuple[Any, ...]] = stats.stats  # type: ignore[attr-defined]
    total = 0.0
    for (path, _, name), (_, _, _, cumulative, _) in raw.items():
        if any(path.endswith(file) and name == func for file, func in entries):
            total += cumulative
    return total


def run_profile(scenario_file: Path | None = None, duration_s: float = 300.0) -> ProfileResult:
    """Profile ``duration_s`` of a scenario (default the paper's) and attribute the time by component."""
    scenario = load_scenario(scenario_file or DEFAULT_SCENARIO_FILE)
    scenario = scenario.model_copy(update={"duration_s": min(duration_s, scenario.duration_s)})
    tables = ensure_tables(progress=False)
    params = load_vehicle_params()
    profiler = cProfile.Profile()
    with tempfile.TemporaryDirectory() as tmp:
        wall0 = time.perf_counter()
        profiler.enable()
        result = run_scenario(scenario, params, tables, Path(tmp), plot=False)
        profiler.disable()
        wall = time.perf_counter() - wall0
    stats = pstats.Stats(profiler)
    total = _cumulative(stats, (("autonomy/sim.py", "run_scenario"),))
    parts = {name: _cumulative(stats, entries) for name, entries in COMPONENTS.items()}
    parts["other (loop glue, scoring, plot)"] = max(total - sum(parts.values()), 0.0)
    return ProfileResult(scenario.name, len(scenario.vehicles), float(result.summary["sim_time_s"]), wall, total, parts)
