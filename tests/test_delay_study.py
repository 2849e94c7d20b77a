"""coopreach.studies.delay: simulated verdicts of seed 000's delayed spring on either side of
the exact damping boundary s*(T), and the map's PNG."""

from __future__ import annotations

import numpy as np
import pytest

from coopreach.delays import boundary as delay_boundary
from coopreach.studies import delay as delay_study

pytest.importorskip("matplotlib")

DELAYS = (0.05, 0.1)
"""Delays each way [s]; s* = 0.67 and 0.87. At 0.02 s the unstable mode (34.7 rad/s) makes
the diverging run slow to integrate (~5 s), so it is left to the map."""
BELOW, ABOVE = 0.8, 1.2
"""Scales s = 0.8 s* and 1.2 s*: 20 % either side puts the rightmost root at Re λ of order
±0.1 to ±1 1/s, a trend visible within a 10 s run (a few time constants)."""
T_FINAL = 10.0
"""Run length [s]: its last two quarters (2.5 s each) are compared by ``classify``."""


@pytest.fixture(scope="module")
def pair():
    return delay_study.seed000_pair()[1]


@pytest.fixture(scope="module")
def record(pair):
    s_star = [delay_boundary.exact_damping_boundary(*pair.matrices, T, T).critical
              for T in DELAYS]
    maps = [delay_study.stability_map([T], [BELOW * s, ABOVE * s], t_final=T_FINAL, pair=pair)
            for T, s in zip(DELAYS, s_star, strict=True)]
    return maps


@pytest.mark.parametrize("i", range(len(DELAYS)))
def test_verdicts_agree_with_the_exact_boundary(record, i):
    rec = record[i]
    below, above = rec.verdicts[0]
    assert below in ("growing", "diverged"), rec.rows()
    assert above == "converged", rec.rows()
    assert rec.agrees_with_exact().all()
    assert rec.rate[0, 0] > 0 > rec.rate[0, 1]  # the linear prediction, same sides
    assert np.all(rec.exact < rec.sufficient)  # the sufficient bound is conservative


def test_plot_writes_a_png(record, tmp_path):
    out = delay_study.plot_stability_map(record[0], tmp_path / "map.png")
    data = out.read_bytes()
    assert len(data) > 1000 and data[:8] == b"\x89PNG\r\n\x1a\n"


SWEEP_CONVERGED_RAD = 1e-3
"""Final ‖q_L + q_R‖ of a converged 10 s cell [rad] (measured ≤ 1e-5 above s*)."""


def test_the_stability_map_runs_as_a_sweep_with_the_boundaries_drawn(tmp_path):
    from coopreach.sweep import load_results

    png = delay_study.sweep_stability_map(tmp_path / "map", (0.05, 0.1), (0.3, 1.2),
                                          t_final=10.0, workers=1)
    assert png.is_file() and png.stat().st_size > 10_000
    rows = load_results(tmp_path / "map").rows()
    assert len(rows) == 4
    above = [r for r in rows if r["Kd_scale"] == 1.2]
    assert all(r["sync_error_final_rad"] < SWEEP_CONVERGED_RAD for r in above)
    # below s*(T) (0.67 and 0.87) the cells diverge, or end far from synchronised
    below = [r for r in rows if r["Kd_scale"] == 0.3]
    assert all(r.get("error") or r["sync_error_final_rad"] > SWEEP_CONVERGED_RAD
               for r in below)


def test_the_example_sweep_file_is_the_study_s_sweep():
    from pathlib import Path

    from coopreach.sweep import load_spec
    from coopreach.sweep.spec import SweepSpec

    example = load_spec(Path(__file__).parents[1] / "examples" / "delay_map.toml").to_dict()
    study = SweepSpec.from_dict(delay_study.sweep_spec(
        (0.02, 0.05, 0.1, 0.2), (0.2, 0.4, 0.6, 0.75, 0.9, 1.2))).to_dict()
    for table in ("sweep", "grid", "fixed"):
        assert example[table] == study[table]
    assert example["run"]["enforce_theorem"] is False
