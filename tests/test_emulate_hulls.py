"""The real-time emulator's range finder sees the other hulls where their true-state feed puts them."""

from __future__ import annotations

import math
import time

import pytest

from autonomy.emulate import _hulls_now
from vehicle_model.truth_feed import TruthSample, TruthTable


def _table(*samples: TruthSample) -> TruthTable:
    table = TruthTable([2, 3])
    for s in samples:
        table.update(s)
    return table


def test_a_submerged_neighbour_is_a_hull_where_its_sample_runs_to_now_pointing_along_its_track() -> None:
    t = time.time()
    hulls = _hulls_now(_table(TruthSample(2, t, 10.0, 5.0, 0.0, 0.0, 1.5)), lambda: True)()
    assert hulls.shape == (1, 4)
    assert hulls[0, 0] == pytest.approx(10.0) and hulls[0, 1] == pytest.approx(5.0, abs=0.1)
    assert hulls[0, 2] == pytest.approx(math.pi / 2)
    assert hulls[0, 3] == 2, "the hull carries its vehicle's id, for the board's contact watch"


def test_a_neighbour_at_the_surface_or_unheard_is_no_hull() -> None:
    hulls = _hulls_now(_table(TruthSample(2, time.time(), 10.0, 5.0, surfaced=True)), lambda: True)()
    assert hulls.shape == (0, 4)


def test_a_vehicle_at_the_surface_sees_no_hull() -> None:
    assert _hulls_now(_table(TruthSample(2, time.time(), 10.0, 5.0)), lambda: False)().shape == (0, 4)
