"""`rasauv bench profile`: every component's share of a short profiled run, and shares that add up."""

from __future__ import annotations

import pytest

from autonomy.bench.profile import COMPONENTS, run_profile


@pytest.mark.slow
def test_the_profile_attributes_the_run_to_its_components_and_the_shares_add_up() -> None:
    r = run_profile(duration_s=10.0)
    data = r.as_dict()
    names = {c["component"] for c in data["components"]}
    assert set(COMPONENTS) <= names
    assert {"ekf", "mavlink codec (both ends)", "controller (RAS-MPC)"} <= {n for n in names if r.by_component_s[n] > 0}
    assert sum(c["share"] for c in data["components"]) == pytest.approx(1.0, abs=0.01)
    assert r.sim_time_s == pytest.approx(10.0) and r.vehicles == 3
