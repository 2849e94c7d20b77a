"""The report's "Humanlike motion" section: every coupling measured, a table, a figure."""

from __future__ import annotations

import math

import pytest

from coopreach import scenarios
from coopreach.studies import natural_motion as natural_motion_study

T_FINAL = 2.0
"""Seed 001's equal pair settles below 5 % of its peak speed by 0.73 s in every coupling."""


def test_section_measures_every_coupling_and_writes_its_figure(tmp_path):
    pytest.importorskip("matplotlib")
    lines, summary = natural_motion_study.report_section(
        tmp_path, ["planar2-shoulders", "planar2-shoulders"], t_final=T_FINAL)
    text = "\n".join(lines)
    assert lines[0] == "## Humanlike motion (SPEC §6.5)"
    rows = [ln for ln in text.splitlines() if ln.startswith("| `planar2-shoulders` |")]
    assert [r.split(" | ")[1] for r in rows] == list(scenarios.COUPLINGS)  # each once
    assert set(summary) == {f"planar2-shoulders [{c}]" for c in scenarios.COUPLINGS}
    for m in summary.values():
        assert all(math.isfinite(m[f"{k}_{s}"]) for k in ("straightness", "speed_symmetry",
                                                         "min_jerk_distance")
                   for s in ("left", "right"))
    png = tmp_path / "figures" / "planar2-shoulders" / natural_motion_study.FIGURE
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"]({png.relative_to(tmp_path).as_posix()})" in text


def test_robot_scenarios_are_left_out():
    robots = [n for n in scenarios.names() if scenarios.get(n).robot]
    assert natural_motion_study.deck_scenarios([*robots, "planar2-shoulders"]) == [
        "planar2-shoulders"]
