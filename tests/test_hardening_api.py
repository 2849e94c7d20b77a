"""Hardening III (issue 25), the public API: a user term of the wrong shape is named (D22),
and wrong types raise coopreach's own errors, never a built-in one from deep inside (D23)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.carry.control import CarryGains
from coopreach.closed_loop import ClosedLoop, reaching_loop
from coopreach.exceptions import (
    CoopreachError,
    DimensionError,
    OptionError,
    WrongTypeError,
)
from coopreach.sim import simulate
from coopreach.sweep import run_sweep
from coopreach.system.dual_arm import DualArm
from coopreach.terms import LoopState, Term
from coopreach.trajectory import load_trajectory

T_RUN = 0.05
"""Length of the runs below [s]: the checks fire before or at the first evaluation."""


@pytest.fixture(scope="module")
def base() -> scenarios.Scenario:
    return scenarios.get("planar2-shared-base")


@pytest.fixture(scope="module")
def loop(base: scenarios.Scenario) -> ClosedLoop:
    return base.closed_loop()


# --------------------------------------------------------------------------------------
# D22: a user term whose torque has the wrong shape
# --------------------------------------------------------------------------------------
class WrongShape(Term):
    """A user's term whose conservative torque is ``value`` (nv = 4 in the tests)."""

    kind = "my_spring"

    def __init__(self, value: Any) -> None:
        self.value = value

    def conservative(self, s: LoopState) -> Any:
        return self.value


class OwnAddTorque(Term):
    """A user's term with its own ``add_torque`` that adds 3 torques to the 4 joints."""

    def add_torque(self, s: LoopState, tau: np.ndarray) -> None:
        tau += np.ones(3)


@pytest.mark.parametrize("value, shape", [
    (np.zeros(3), r"\(3,\)"), (np.zeros(1), r"\(1,\)"), (0.0, r"\(\)"),
    (np.zeros((4, 1)), r"\(4, 1\)"), (None, r"\(\)"),
], ids=["short", "one", "scalar", "column", "none"])
@pytest.mark.parametrize("backend, method", [("auto", "DOP853"), ("python", "rk4")])
def test_a_term_of_the_wrong_shape_is_named(loop: ClosedLoop, base: scenarios.Scenario,
                                            value: Any, shape: str, backend: str,
                                            method: str) -> None:
    """Before: a raw numpy broadcast error, or (a scalar, a (1,)) a silent broadcast."""
    bad = loop.with_terms(WrongShape(value), enforce_theorem=False)
    with pytest.raises(DimensionError, match=rf"term 'my_spring' \(WrongShape\): conservative\(\) "
                                             rf"returned \w+ of shape {shape}; expected an array "
                                             r"of shape \(4,\)"):
        simulate(bad, base.q0(), np.zeros(4), T_RUN, backend=backend, method=method)


def test_a_term_with_its_own_add_torque_is_named(loop: ClosedLoop,
                                                 base: scenarios.Scenario) -> None:
    bad = loop.with_terms(OwnAddTorque(), enforce_theorem=False)
    with pytest.raises(DimensionError, match=r"term 'OwnAddTorque' \(OwnAddTorque\): "
                                             r"add_torque\(\) failed on the stacked torque of "
                                             r"shape \(4,\): operands could not be broadcast"):
        simulate(bad, base.q0(), np.zeros(4), T_RUN)


def test_a_term_of_the_right_shape_runs_as_before(loop: ClosedLoop,
                                                  base: scenarios.Scenario) -> None:
    """The check changes nothing for a correct term: a zero torque leaves the run as it was
    (the same arithmetic on the Python path: equal to the last bit)."""
    q0, v0 = base.q0(), np.zeros(4)
    plain = simulate(loop, q0, v0, T_RUN, backend="python")
    extra = simulate(loop.with_terms(WrongShape(np.zeros(4)), enforce_theorem=False), q0, v0,
                     T_RUN, backend="python")
    np.testing.assert_array_equal(plain.q, extra.q)


# --------------------------------------------------------------------------------------
# D23: wrong types at the public API
# --------------------------------------------------------------------------------------
def _scenario_run(**overrides: Any) -> Callable[[], Any]:
    return lambda: scenarios.get("planar2-shared-base", **overrides).simulate("none", T_RUN)


SWEEP = {"sweep": {"scenario": "planar2-shoulders"}, "grid": {"lam": [0.1]},
         "run": {"t_final": T_RUN}}


def cases(loop: ClosedLoop, base: scenarios.Scenario, tmp_path: Path
          ) -> dict[str, tuple[Callable[[], Any], type, str]]:
    """Each wrong call of the issue: (call, error class, message pattern)."""
    system, q0, v0 = base.system, base.q0(), np.zeros(4)
    return {
        "simulate(pair)": (lambda: simulate(system, q0, v0, T_RUN), WrongTypeError,
                           r"simulate needs a ClosedLoop .* received DualArm\(.*\(DualArm\) "
                           r"\(the arms alone\): build the loop with coopreach.reaching_loop"),
        "simulate(None)": (lambda: simulate(None, q0, v0, T_RUN), WrongTypeError,
                           r"simulate needs a ClosedLoop .*; received None \(NoneType\)"),
        "sign_map": (lambda: simulate(loop, q0, v0, T_RUN, sign_map="x"), DimensionError,
                     r"sign_map must be numbers .*; received 'x' \(str\)"),
        "progress": (lambda: simulate(loop, q0, v0, T_RUN, progress=5), WrongTypeError,
                     r"progress must be a function or None; received 5 \(int\)"),
        "callback": (lambda: simulate(loop, q0, v0, T_RUN, callback="x"), WrongTypeError,
                     r"callback must be a function or None; received 'x' \(str\)"),
        "info": (lambda: simulate(loop, q0, v0, T_RUN, info=[1]), WrongTypeError,
                 r"info must be a dict of metadata or None; received \[1\] \(list\)"),
        "reaching_loop": (lambda: reaching_loop("pair", [0.3, 0.3], 50.0, 5.0), WrongTypeError,
                          r"reaching_loop needs the two arms as a DualArm .*; received 'pair' "
                          r"\(str\)"),
        "from_arms": (lambda: DualArm.from_arms(system.left, "x"), WrongTypeError,
                      r"DualArm.from_arms needs two Arm objects .*; the right arm is 'x' "
                      r"\(str\)"),
        "scenarios.get": (lambda: scenarios.get(["x"]), WrongTypeError,
                          r"a scenario name is a str; received \['x'\] \(list\); registered: "),
        "rate_hz": (_scenario_run(rate_hz="1000"), WrongTypeError,
                    r"Scenario field rate_hz must be a number; received '1000' \(str\)"),
        "encoder_seed": (_scenario_run(rate_hz=1000.0, encoder_noise_rad=1e-3,
                                       encoder_seed=-1), OptionError,
                         r"Scenario field encoder_seed must be an integer >= 0 .*received -1"),
        "CarryGains": (lambda: CarryGains(1.0, 1.0, 1.0, 1.0, 0.0, "x"), WrongTypeError,
                       r"CarryGains.Kd must be a sequence of numbers .*; received 'x' \(str\)"),
        "load_trajectory": (lambda: load_trajectory(5), WrongTypeError,
                            r"load_trajectory takes the path of a .npz file .*; received 5 "
                            r"\(int\)"),
        "run_sweep(5)": (lambda: run_sweep(5, tmp_path / "s"), WrongTypeError,
                         r"run_sweep's spec is a SweepSpec, a dict or the path .*; received 5 "
                         r"\(int\)"),
        "run_sweep(out=None)": (lambda: run_sweep(SWEEP, None), WrongTypeError,
                                r"run_sweep's out is the path of the results folder .*; "
                                r"received None \(NoneType\)"),
    }


CASE_NAMES = ["simulate(pair)", "simulate(None)", "sign_map", "progress", "callback", "info",
              "reaching_loop", "from_arms", "scenarios.get", "rate_hz", "encoder_seed",
              "CarryGains", "load_trajectory", "run_sweep(5)", "run_sweep(out=None)"]

BUILTIN = {WrongTypeError: TypeError, DimensionError: ValueError, OptionError: ValueError}
"""The built-in kind each error must also be."""


@pytest.mark.parametrize("name", CASE_NAMES)
def test_a_wrong_type_raises_coopreachs_own_error(name: str, loop: ClosedLoop,
                                                  base: scenarios.Scenario,
                                                  tmp_path: Path) -> None:
    call, kind, message = cases(loop, base, tmp_path)[name]
    with pytest.raises(CoopreachError, match=message) as exc:
        call()
    assert type(exc.value) is kind and isinstance(exc.value, BUILTIN[kind])
    assert "\n" not in str(exc.value)
    assert not list(tmp_path.iterdir()), "nothing is written"


def test_the_right_types_still_work() -> None:
    """The checks accept what the package itself passes: numpy numbers, ints for floats."""
    sc = scenarios.get("planar2-shared-base", lam=np.float64(0.2), rate_hz=1000,
                       encoder_seed=np.int64(3))
    assert sc.rate_hz == 1000 and sc.encoder_seed == 3
    gains = CarryGains(1.0, 2, np.float64(3.0), 4.0, -1.0, np.array([0.5, 0.2]))
    assert gains.Kr == 3.0
    with pytest.raises(DimensionError, match=r"CarryGains.Ka must be finite; received nan"):
        CarryGains(np.nan, 1.0, 1.0, 1.0, 0.0, (0.5, 0.2))
