"""One flyable scenario from a seed: draw, check, and draw again (deterministically) if it cannot be flown.

Draw ``a`` of (seed, kind, short) takes its numbers from
``numpy.random.default_rng(SeedSequence([SALT, seed, code(kind), short, a]))``:
the first draw that :func:`~autonomy.scenario_gen.geometry.flyability_problem`
passes is the scenario, so the same arguments give the same file, and a
redraw never depends on anything but them.  After ``MAX_DRAWS`` refusals it
is a :class:`GenerationError` quoting the last reason.

``kind = None`` (the command line's ``any``) draws the kind first, uniformly
over :data:`KINDS`, from ``SeedSequence([SALT, seed, ANY_CODE])``; the
scenario is then the one that kind gives for the seed, so ``--kind any``
and ``--kind <the drawn kind>`` write the same bytes.
"""

from __future__ import annotations

import numpy as np

from autonomy.scenario_gen.document import scenario_toml
from autonomy.scenario_gen.draw import GeneratedScenario, Kind, draw_scenario
from autonomy.scenario_gen.geometry import DEFAULT_RULES, FlyabilityRules, flyability_problem
from bridge.errors import RasauvError

__all__ = [
    "KINDS",
    "MAX_DRAWS",
    "GenerationError",
    "draw",
    "generate_scenario",
    "generate_toml",
    "problem_of",
    "resolve_kind",
]

KINDS: tuple[Kind, ...] = tuple(Kind)
"""``any`` draws among these, uniformly."""
MAX_DRAWS = 50
SALT = 0x5CE9A
"""Keeps the generator's streams apart from the run's own (seeded by the same seed)."""
ANY_CODE = 0
_CODES = {
    Kind.LEGS: 1,
    Kind.CIRCLES: 2,
    Kind.POLYGONS: 3,
    Kind.WALL_GAP: 4,
    Kind.BLOCKED_GAP: 5,
    Kind.ROCK_FIELD: 6,
    Kind.PAPER: 7,
}
"""Fixed per kind (not the enum's order), so a kind added later changes no other kind's scenarios."""


class GenerationError(RasauvError, RuntimeError):
    """No flyable scenario in ``MAX_DRAWS`` draws (the message names the seed, the kind and the last reason)."""


def resolve_kind(seed: int, kind: Kind | None) -> Kind:
    """``kind``, or for None the kind ``any`` draws for ``seed``."""
    if kind is not None:
        return kind
    rng = np.random.default_rng(np.random.SeedSequence([SALT, seed, ANY_CODE]))
    return KINDS[int(rng.integers(len(KINDS)))]


def draw(seed: int, kind: Kind, short: bool, attempt: int) -> GeneratedScenario:
    """Draw ``attempt`` of (seed, kind, short), flyable or not."""
    rng = np.random.default_rng(np.random.SeedSequence([SALT, seed, _CODES[kind], int(short), attempt]))
    return draw_scenario(rng, kind, seed, short, attempt)


def problem_of(g: GeneratedScenario, rules: FlyabilityRules = DEFAULT_RULES) -> str | None:
    """Why ``g`` cannot be flown, or None (:func:`~autonomy.scenario_gen.geometry.flyability_problem`)."""
    starts = [(s[0], s[1]) for s in g.starts]
    return flyability_problem(g.obstacles, g.waypoints_ne_m, starts, g.fleet.safety_distance_m, rules)


def generate_scenario(
    seed: int, kind: Kind | None = None, short: bool = False, rules: FlyabilityRules = DEFAULT_RULES
) -> GeneratedScenario:
    """The first flyable draw of (seed, kind, short); ``seed`` >= 0."""
    resolved = resolve_kind(seed, kind)
    last = ""
    for attempt in range(MAX_DRAWS):
        g = draw(seed, resolved, short, attempt)
        problem = problem_of(g, rules)
        if problem is None:
            return g
        last = problem
    raise GenerationError(
        f"seed {seed}, kind {resolved.value}{' (short)' if short else ''}: no flyable scenario in {MAX_DRAWS} draws; "
        f"the last: {last}. Try another seed, or looser FlyabilityRules"
    )


def generate_toml(seed: int, kind: Kind | None = None, short: bool = False) -> str:
    """The scenario file's text for (seed, kind, short): what ``rasauv scenario generate`` writes."""
    return scenario_toml(generate_scenario(seed, kind, short))
