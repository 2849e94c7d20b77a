"""What a sweep's runs keep between runs on one model (issue 28, per-run overhead).

An :class:`~coopreach.system.Arm` keeps its reach bound, and the engine's joint check and
joint specs are kept per model object (``coopreach.sim.compiled._per_model``): each must be
the model's own, and a kept value must not leak to a caller that changes what it got.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from coopreach import scenarios
from coopreach._checks import row_norms
from coopreach.sim import available, compiled
from coopreach.sweep import SweepSpec
from coopreach.sweep.chunk import run_chunk
from coopreach.system.arm import _reach_bound, reach_bound

needs_engine = pytest.mark.skipif(not available(), reason="the compiled engine is not built")


def test_reach_bound_is_kept_and_handed_out_as_a_copy() -> None:
    arm = scenarios.get("planar2-shared-base").system.left
    reach_bound(arm)  # computed and kept (if no earlier test did)
    origin, reach = reach_bound(arm)  # the kept one
    origin[:] = 99.0  # the caller's copy: the kept bound must not change
    again, reach_again = reach_bound(arm)
    fresh, reach_fresh = _reach_bound(arm)
    np.testing.assert_array_equal(again, fresh)  # exact: the same arithmetic, kept
    assert reach_again == reach_fresh == reach


@needs_engine
def test_joint_specs_are_each_models_own() -> None:
    sc = scenarios.get("planar2-shared-base")
    heavy = replace(sc, left_mass_scale=1.5)
    for model in (sc.system.model, heavy.system.model, sc.system.model):
        specs = compiled._per_model(model)[1]
        assert [s.mass for s in specs] == [float(model.inertias[j].mass)
                                           for j in range(1, model.njoints)]


@needs_engine
def test_a_kept_entry_of_another_model_at_the_same_id_is_not_used() -> None:
    model = scenarios.get("planar2-shared-base").system.model
    other = replace(scenarios.get("planar2-shared-base"), left_mass_scale=2.0).system.model
    compiled._RECENT[id(model)] = (other, [], compiled.joint_specs(other, other.njoints))
    specs = compiled._per_model(model)[1]  # `other` is not `model`: recomputed
    assert specs[0].mass == float(model.inertias[1].mass) != float(other.inertias[1].mass)


@needs_engine
def test_sweep_rows_on_two_models_equal_single_runs() -> None:
    """A chunk that alternates two mass scales gives each run the rows of its own run."""
    spec = SweepSpec.from_dict({
        "sweep": {"scenario": "planar2-shared-base", "mode": "grid"},
        "grid": {"lam": [0.5, 1.0], "left_mass_scale": [1.0, 1.5]},
        "run": {"t_final": 1.0, "dt_out": 0.01, "chunk_size": 4}})
    together = run_chunk(spec.to_dict(), [0, 1, 2, 3])
    for r, row in enumerate(together):
        alone = run_chunk(spec.to_dict(), [r])[0]
        for key in row:
            if key != "elapsed_s":  # exact: the same engine code on the same numbers
                np.testing.assert_equal(row[key], alone[key], err_msg=key)


@pytest.mark.parametrize("k", [1, 2, 3, 7, 8, 12])
def test_row_norms_equal_numpys_bit_for_bit(k: int) -> None:
    rng = np.random.default_rng(k)
    a = rng.normal(size=(1001, k)) * 10.0 ** rng.integers(-100, 100, size=(1001, 1))
    a[3, 0], a[5, -1], a[7] = np.inf, np.nan, -0.0  # a row of -0: norm +0
    got, want = row_norms(a), np.linalg.norm(a, axis=1)
    np.testing.assert_array_equal(got, want)  # exact: the same sums in the same order
    assert got.tobytes() == want.tobytes()  # also the sign of zero and the NaN's bits


def test_row_norms_of_other_arrays_are_numpys() -> None:
    ints = np.arange(12).reshape(6, 2)
    np.testing.assert_array_equal(row_norms(ints), np.linalg.norm(ints, axis=1))
    strided = np.arange(40.0).reshape(10, 4)[:, ::2]  # a column-strided view
    assert row_norms(strided).tobytes() == np.linalg.norm(strided, axis=1).tobytes()
