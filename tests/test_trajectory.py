"""Trajectory: the metrics of SPEC §5 on synthetic signals, and atomic save/load."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from coopreach import Trajectory, load_trajectory, scenarios
from coopreach.exceptions import BudgetExceeded
from coopreach.trajectory import SETTLING_TOLERANCES_M, atomic_write


@pytest.fixture(scope="module")
def short_run():
    """Seed 000's loop for 0.5 s (51 samples), mirror spring."""
    return scenarios.get("planar2-shared-base").simulate(t_final=0.5)


def synthetic(t, err_left, err_right=None, q_left=None, q_right=None, storage=None,
              dissipation=None, S=-1.0, info=None):
    """A Trajectory whose left (right) end point misses x_d = (0.3, 0) by err along y (so
    that ‖x − x_d‖ equals err exactly, with no round-off from 0.3 + err − 0.3)."""
    t = np.asarray(t, float)
    N = len(t)
    err_right = err_left if err_right is None else err_right
    x_d = np.array([0.3, 0.0])
    xl = x_d + np.c_[np.zeros(N), np.asarray(err_left, float)]
    xr = x_d + np.c_[np.zeros(N), np.asarray(err_right, float)]
    q_left = np.zeros((N, 2)) if q_left is None else np.asarray(q_left, float)
    q_right = np.zeros((N, 2)) if q_right is None else np.asarray(q_right, float)
    z = np.zeros((N, 2))
    storage = np.ones(N) if storage is None else np.asarray(storage, float)
    dissipation = np.zeros(N) if dissipation is None else np.asarray(dissipation, float)
    return Trajectory(t=t, q_left=q_left, q_right=q_right, v_left=z, v_right=z.copy(),
                      tau_left=z.copy(), tau_right=z.copy(), x_left=xl, x_right=xr, x_d=x_d,
                      storage=storage, storage_left=storage / 2, storage_right=storage / 2,
                      storage_coupling=np.zeros(N), dissipation=dissipation,
                      sign_map=np.full(2, S), q=np.c_[q_left, q_right], info=info or {})


# ---- metrics --------------------------------------------------------------------------------
METRIC_KEYS = {
    "final_error_left_m", "final_error_right_m",
    "settle_time_1mm_left_s", "settle_time_0p1mm_left_s",
    "settle_time_1mm_right_s", "settle_time_0p1mm_right_s",
    "sync_error_max_rad", "sync_error_integral_rad_s", "sync_error_final_rad",
    "storage_max_increase_J", "power_balance_residual_max_J",
}
"""The figures SPEC §5 asks of every run."""


def test_metrics_keys(short_run):
    """metrics() has every SPEC §5 figure, with its unit in the key, all finite floats."""
    m = short_run.metrics()
    assert METRIC_KEYS <= set(m)
    assert SETTLING_TOLERANCES_M == (1e-3, 1e-4)
    for key in METRIC_KEYS - {k for k in m if k.startswith("settle_time")}:
        assert isinstance(m[key], float) and math.isfinite(m[key]), key


def test_settling_time_of_an_exponential():
    """err = 10 mm · e^{−t} on a 1 ms grid: below 1 mm from the first sample after ln 10 s,
    below 0.1 mm from the first after ln 100 s."""
    t = np.arange(0, 8001) * 1e-3
    traj = synthetic(t, 1e-2 * np.exp(-t))
    for tol, crossing in ((1e-3, math.log(10)), (1e-4, math.log(100))):
        expected = math.ceil(crossing / 1e-3) * 1e-3  # the first grid time with err < tol
        assert traj.settling_time("left", tol) == pytest.approx(expected, abs=1e-12)
    m = traj.metrics()
    assert m["settle_time_1mm_left_s"] == pytest.approx(2.303, abs=1e-12)
    assert m["settle_time_0p1mm_right_s"] == pytest.approx(4.606, abs=1e-12)
    assert m["final_error_left_m"] == pytest.approx(1e-2 * math.exp(-8.0), rel=1e-12)


def test_settling_time_counts_the_last_exit():
    """A dip below the tolerance that is left again does not count; never settling is inf;
    starting inside is t[0]; touching the tolerance exactly counts as outside."""
    t = np.arange(6.0)
    assert synthetic(t, [5e-3, 5e-4, 2e-3, 5e-4, 1e-4, 1e-5]).settling_time("left", 1e-3) == 3.0
    assert synthetic(t, [5e-3, 5e-4, 2e-3, 5e-4, 1e-4, 2e-3]).settling_time("left", 1e-3) \
        == math.inf
    assert synthetic(t, np.full(6, 1e-4)).settling_time("left", 1e-3) == 0.0
    assert synthetic(t, [5e-3, 1e-3, 1e-3, 5e-4, 0, 0]).settling_time("left", 1e-3) == 3.0
    m = synthetic(t, [5e-3, 5e-4, 2e-3, 5e-4, 1e-4, 1e-5],
                  err_right=[5e-3, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7]).metrics()
    assert (m["settle_time_1mm_left_s"], m["settle_time_1mm_right_s"]) == (3.0, 2.0)
    assert (m["settle_time_0p1mm_left_s"], m["settle_time_0p1mm_right_s"]) == (5.0, 3.0)


def test_sync_error_and_storage_figures():
    """Sync error ‖q_L − S q_R‖ (max, trapezoid integral, final), largest storage rise and
    the power-balance residual on hand-made signals."""
    t = np.array([0.0, 1.0, 2.0, 3.0])
    q_left = np.array([[0.3, 0.4], [0.0, 0.2], [0.0, 0.0], [0.0, 0.0]])
    traj = synthetic(t, np.zeros(4), q_left=q_left, q_right=np.zeros((4, 2)),
                     storage=[4.0, 3.0, 3.5, 1.0], dissipation=[0.0, 1.0, 0.5, 3.25])
    np.testing.assert_allclose(traj.sync_error(), [0.5, 0.2, 0.0, 0.0], rtol=1e-15)
    m = traj.metrics()
    assert m["sync_error_max_rad"] == pytest.approx(0.5, rel=1e-15)
    assert m["sync_error_integral_rad_s"] == pytest.approx(0.35 + 0.1, rel=1e-15)
    assert m["sync_error_final_rad"] == 0.0
    assert m["storage_max_increase_J"] == pytest.approx(0.5, rel=1e-15)
    np.testing.assert_allclose(traj.power_balance_residual(), [0.0, 0.0, 0.0, 0.25], atol=1e-15)
    assert m["power_balance_residual_max_J"] == pytest.approx(0.25, rel=1e-15)
    # with S = −I the mirror error is q_L + q_R
    mirrored = synthetic(t, np.zeros(4), q_left=q_left, q_right=-q_left)
    np.testing.assert_array_equal(mirrored.sync_error(), np.zeros(4))
    assert synthetic(t, np.zeros(4), storage=[3.0, 2.0, 1.0, 0.5]).metrics()[
        "storage_max_increase_J"] == 0.0  # never rises: 0, not the largest (negative) change


def test_simulated_trajectory_shapes(short_run):
    """Shapes (N, n) / (N, k) / (k,), the target, and repr."""
    N = 51
    assert len(short_run) == N
    for name in ("q_left", "q_right", "v_left", "v_right", "tau_left", "tau_right"):
        assert getattr(short_run, name).shape == (N, 2), name
    assert short_run.x_left.shape == short_run.x_right.shape == (N, 2)
    assert short_run.q.shape == (N, 4)
    np.testing.assert_array_equal(short_run.x_d, [0.3, 0.0])
    np.testing.assert_array_equal(short_run.sign_map, [-1.0, -1.0])
    np.testing.assert_allclose(short_run.storage, short_run.storage_left
                               + short_run.storage_right + short_run.storage_coupling,
                               rtol=1e-15)  # stored as the sum of the parts
    assert repr(short_run) == "Trajectory(N=51, t=[0, 0.5] s, n=2, k=2)"


# ---- files ----------------------------------------------------------------------------------
def test_save_load_round_trip(short_run, tmp_path):
    """Every array and the info survive save -> load_trajectory bit for bit."""
    path = short_run.save(tmp_path / "run.npz")
    assert path == tmp_path / "run.npz" and path.is_file()
    back = load_trajectory(path)
    arrays = short_run.arrays()
    assert set(back.arrays()) == set(arrays)
    for name, arr in arrays.items():
        got = getattr(back, name)
        assert got.dtype == arr.dtype and got.shape == arr.shape, name
        np.testing.assert_array_equal(got, arr, err_msg=name)
    assert back.info == short_run.info
    assert back.info["scenario"] == "planar2-shared-base"
    assert back.metrics() == short_run.metrics()
    with np.load(path) as data:
        assert str(data["scenario"]) == "planar2-shared-base"
        assert json.loads(str(data["info_json"])) == short_run.info


def test_round_trip_of_nan_target_and_numpy_info(tmp_path):
    """A NaN target (joint-space laws) survives; numpy values in info load as plain values."""
    traj = synthetic(np.arange(3.0), np.zeros(3),
                     info={"n": np.int64(3), "gain": np.float64(0.5), "S": np.array([-1, 1])})
    traj.x_d = np.full(2, np.nan)
    back = load_trajectory(traj.save(tmp_path / "sub" / "dir" / "nan.npz"))
    assert np.all(np.isnan(back.x_d))
    assert back.info == {"n": 3, "gain": 0.5, "S": [-1, 1]}


def test_save_is_atomic(short_run, tmp_path):
    """No temporary file is left behind, and overwriting replaces the file whole."""
    target = tmp_path / "run.npz"
    short_run.save(target)
    short_run.save(target)  # overwrite
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]
    np.testing.assert_array_equal(load_trajectory(target).q, short_run.q)


def test_failed_save_leaves_no_file(short_run, tmp_path, monkeypatch):
    """An exception while writing leaves neither the target nor a temporary file, and an
    existing file at the target is left untouched."""

    def broken(fh, **arrays):
        fh.write(b"PK\x03\x04 half a zip")  # a partial write before the failure
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", broken)
    with pytest.raises(OSError, match="disk full"):
        short_run.save(tmp_path / "run.npz")
    assert list(tmp_path.iterdir()) == []

    monkeypatch.undo()
    old = short_run.save(tmp_path / "old.npz")
    before = old.read_bytes()
    monkeypatch.setattr(np, "savez_compressed", broken)
    with pytest.raises(OSError, match="disk full"):
        short_run.save(old)
    assert old.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.npz"]


def test_atomic_write_on_interrupt(tmp_path):
    """Even a KeyboardInterrupt during writing leaves no temporary file."""

    def interrupted(fh):
        fh.write(b"abc")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(tmp_path / "x.bin", interrupted)
    assert list(tmp_path.iterdir()) == []
    atomic_write(tmp_path / "x.bin", lambda fh: fh.write(b"done"))
    assert (tmp_path / "x.bin").read_bytes() == b"done"
    assert not any(name.endswith(".tmp") for name in os.listdir(tmp_path))


# ---- reading files, checked ----------------------------------------------------------------
def test_load_refuses_a_bad_file_with_a_data_file_error(short_run, tmp_path):
    """Truncated, misshapen or incomplete files raise DataFileError (a ValueError) naming
    what was found and what is expected; today: BadZipFile, or a Trajectory of wrong shapes,
    or a TypeError from the constructor. (More cases: tests/test_cli_bad_input.py.)"""
    from coopreach.exceptions import DataFileError

    assert issubclass(DataFileError, ValueError)
    data = short_run.save(tmp_path / "run.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(DataFileError, match=r"'.*cut\.npz' is truncated or corrupted: not a "
                                            r"readable zip archive"):
        load_trajectory(tmp_path / "cut.npz")
    arrays = {k: v for k, v in np.load(tmp_path / "run.npz").items()}
    np.savez(tmp_path / "shape.npz", **{**arrays, "q_right": arrays["q_right"][:, :1]})
    with pytest.raises(DataFileError, match=r"has 'q_right' of shape \(51, 1\), expected "
                                            r"\(51, 2\) \(N = 51 samples"):
        load_trajectory(tmp_path / "shape.npz")
    np.savez(tmp_path / "part.npz", **{k: v for k, v in arrays.items() if k != "storage"})
    with pytest.raises(DataFileError, match=r"lacks \['storage'\]; it holds \['dissipation'"):
        load_trajectory(tmp_path / "part.npz")


def test_load_keeps_to_the_sample_and_byte_budgets(short_run, tmp_path, monkeypatch):
    """Sizes are read from the array headers and refused before any data is read."""
    path = short_run.save(tmp_path / "run.npz")
    with pytest.raises(BudgetExceeded, match=r"holds 51 samples, above the budget of 50; "
                       r"raise it with max_samples= or the environment variable "
                       r"COOPREACH_MAX_SAMPLES"):
        load_trajectory(path, max_samples=50)
    assert len(load_trajectory(path, max_samples=51)) == 51
    monkeypatch.setenv("COOPREACH_MAX_BYTES", "1000")
    with pytest.raises(BudgetExceeded, match=r"holds [\d,]+ bytes of arrays, above the budget "
                                             r"of 1,000; .*COOPREACH_MAX_BYTES"):
        load_trajectory(path)


def test_a_file_without_the_stacked_q_still_loads(short_run, tmp_path):
    """``q`` is optional, as in the class (an empty (0, 0) array)."""
    path = short_run.save(tmp_path / "run.npz")
    arrays = {k: v for k, v in np.load(path).items() if k != "q"}
    np.savez(tmp_path / "old.npz", **arrays)
    back = load_trajectory(tmp_path / "old.npz")
    assert back.q.shape == (0, 0) and back.metrics() == short_run.metrics()
