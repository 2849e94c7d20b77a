"""Errors that help (issue 26): the Python API takes the ``--set`` names, a sweep prints the
first message of each kind of failure, and a delayed run prints the supply beside the
power-balance residual it accounts for."""

from __future__ import annotations

import re

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.cli import main
from coopreach.exceptions import OptionError, UnknownNameError
from coopreach.scenarios import settings


def test_get_takes_the_set_names_as_run_set_does():
    """``delay`` (not a field) sets both delays, as ``--set delay=0.05``; before: TypeError."""
    api = scenarios.get("panda-pair", delay=0.05)
    cli, _, _ = settings.configure(scenarios.get("panda-pair"), {"delay": 0.05})
    assert (api.delay_left, api.delay_right) == (cli.delay_left, cli.delay_right) == (0.05, 0.05)
    sc = scenarios.get("planar2-shared-base", Kd_scale=2.0, coupling="velocity", x_d_y=0.1)
    base = scenarios.get("planar2-shared-base")
    np.testing.assert_array_equal(sc.Kd, 2.0 * np.asarray(base.Kd))
    assert sc.default_coupling == "velocity" and sc.x_d[1] == 0.1
    assert scenarios.get("panda-pair", lam=0.3).lam == 0.3  # a field, as before


@pytest.mark.parametrize("kw, error, pattern", [
    ({"dela": 0.05}, UnknownNameError,
     r"scenario 'panda-pair' has no field or --set name 'dela' \(did you mean 'delay'\?\); "
     r"--set names: Kd_scale, coupling, .*delay; fields: name, .*lam"),
    ({"delay": -1.0}, OptionError, r"delay must be >= 0 .*received -1\.0 in "
                                   r"scenarios.get\('panda-pair'\) delay"),
    ({"delay": 0.05, "delay_left": 0.1}, OptionError, r"give delay or delay_left, not both"),
    ({"coupling": "bogus"}, OptionError, r"coupling 'bogus' .* couplings: none, joint"),
])
def test_get_refuses_unknown_names_and_bad_values(kw, error, pattern):
    with pytest.raises(error, match=pattern):
        scenarios.get("panda-pair", **kw)


SWEEP = """
[sweep]
scenario = "planar2-shoulders"
mode = "grid"
[grid]
Kp = [0.0, 40.0, 0.0]
[run]
t_final = 0.2
chunk_size = 1
"""


def test_a_sweep_prints_the_first_message_of_each_failure(tmp_path, capsys, monkeypatch):
    """Before: ``2 failed: GainError x2``, the message only in the table's error column."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(SWEEP)
    assert main(["sweep", "s.toml", "--out", "out", "--workers", "1", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "2 failed: GainError x2" in out
    assert re.search(r"^  GainError \(first of 2\): Kp \(task stiffness\) must be positive "
                     r"definite; its smallest eigenvalue is 0", out, re.M), out


def test_a_delayed_run_prints_the_supply_beside_the_residual(tmp_path, capsys):
    assert main(["run", "planar2-shared-base", "--set", "delay=0.05", "--set", "Kd_scale=2",
                 "--t-final", "2", "--no-plots", "--quiet", "--out", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    at = next(i for i, line in enumerate(lines) if "power_balance_residual_max_J" in line)
    shown = {line.split()[0]: float(line.split()[1]) for line in lines[at + 2: at + 5]}
    assert list(shown) == ["supply_work_J", "supply_work_max_abs_J",
                           "power_balance_with_supply_max_J"]
    residual = float(lines[at].split()[1])
    # The supply accounts for the residual: what is left is integration error (4e-5 J of a
    # 2 J residual here, DOP853 at rtol 1e-10 with the supply integrated by the trapezoid
    # rule over 10 ms samples); 1 % of the residual is far above that and far below a
    # supply that would not account for it.
    assert shown["power_balance_with_supply_max_J"] < 1e-2 * residual
    assert shown["supply_work_max_abs_J"] == pytest.approx(residual, rel=1e-2)
