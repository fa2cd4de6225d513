"""Generated scenarios (``rasauv scenario generate``): missions as users write them, drawn from a seed, always flyable.

::

    seed, kind, short
       -> generate.py   SeedSequence per draw; the first draw that passes the check
            -> draw.py      the fleet, the kind's scene (shapes.py builds and places it), the sea, the events
            -> geometry.py  shapely: free water from every start to the goal, one vehicle wide; clear ends
       -> document.py   schema-1 TOML (tomlwriter.py), byte for byte the same for the same arguments

The kinds and every distribution: ``docs/generated-scenarios.md``.
"""

from autonomy.scenario_gen.document import command_line, scenario_toml
from autonomy.scenario_gen.draw import Fleet, GeneratedScenario, Kind
from autonomy.scenario_gen.generate import KINDS, MAX_DRAWS, GenerationError, generate_scenario, generate_toml
from autonomy.scenario_gen.geometry import DEFAULT_RULES, FlyabilityRules, flyability_problem

__all__ = [
    "DEFAULT_RULES",
    "KINDS",
    "MAX_DRAWS",
    "Fleet",
    "FlyabilityRules",
    "GeneratedScenario",
    "GenerationError",
    "Kind",
    "command_line",
    "flyability_problem",
    "generate_scenario",
    "generate_toml",
    "scenario_toml",
]
