"""End to end: each shipped scenario flown by `rasauv sim` (shortened where a full run is long), judged on summary.json.

The issue's bar for every shipped scenario: the fleet reaches the goal with no
collision, every vehicle ends in RECOVERY; the paper's mission also meets its
own ``[expect]`` table (modes, clearance) and the formation targets in A.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from autonomy.cli import main

ROOT = Path(__file__).resolve().parents[1]

# (scenario, text replacements that shorten it); each replacement must apply.
CASES: dict[str, tuple[tuple[str, str], ...]] = {
    "turns": (),
    "cross-current": (("[[0.0, 0.0], [400.0, 0.0]]", "[[0.0, 0.0], [250.0, 0.0]]"),),
    "survey-surfacing": (("[[0.0, 0.0], [500.0, 0.0]]", "[[0.0, 0.0], [350.0, 0.0]]"),),
    "twelve": (("[[0.0, 0.0], [500.0, 0.0]]", "[[0.0, 0.0], [200.0, 0.0]]"),),
}


def _fly(tmp_path: Path, name: str, replacements: tuple[tuple[str, str], ...] = ()) -> dict[str, Any]:
    text = (ROOT / "config" / "scenarios" / f"{name}.toml").read_text()
    for old, new in replacements:
        assert old in text, f"{name}: {old!r} not in the scenario"
        text = text.replace(old, new)
    scenario = tmp_path / f"{name}.toml"
    scenario.write_text(text)
    out = tmp_path / "out"
    assert main(["sim", str(scenario), "--out", str(out), "--quiet", "--no-plot"]) == 0
    summary: dict[str, Any] = json.loads((out / "summary.json").read_text())
    return summary


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CASES))
def test_the_shipped_scenario_reaches_its_goal_without_a_collision(tmp_path: Path, name: str) -> None:
    s = _fly(tmp_path, name, CASES[name])
    assert s["reached_goal"] is True
    assert s["collisions"] == 0
    assert set(s["final_modes"].values()) == {"RECOVERY"}
    assert s["expect_ok"] is True, s["expect_failures"]


@pytest.mark.slow
def test_the_papers_mission_flies_as_the_paper_tells_it(tmp_path: Path) -> None:
    s = _fly(tmp_path, "paper-fig6")
    assert s["expect_ok"] is True, s["expect_failures"]
    assert [m["mode"] for m in s["mode_trace"]] == ["LOITER", "A", "B", "A", "B", "C", "A", "D", "RECOVERY"]
    assert s["collisions"] == 0 and s["min_clearance_m"] >= 4.0
    assert s["formation_error_rms_m"] <= 2.0 and s["cross_track_rms_m"] <= 2.0
    assert set(s["final_modes"].values()) == {"RECOVERY"}
