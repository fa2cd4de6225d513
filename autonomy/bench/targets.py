"""A benchmark's targets: figure -> (comparison, bound), and whether a run meets them."""

from __future__ import annotations

import operator
from collections.abc import Mapping
from typing import Any

__all__ = ["Targets", "meets_targets"]

Targets = Mapping[str, tuple[str, float]]
"""figure -> (comparison, bound), e.g. {"build_s": ("<", 60.0)}."""

_COMPARE = {"<": operator.lt, "<=": operator.le, ">=": operator.ge, ">": operator.gt}


def meets_targets(figures: Mapping[str, Any], targets: Targets) -> dict[str, bool]:
    """For each target, whether the figure meets it."""
    return {key: bool(_COMPARE[cmp](figures[key], bound)) for key, (cmp, bound) in targets.items()}
