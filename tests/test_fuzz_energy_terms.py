"""Fuzz the newest surface: a user's energy term given hostile field values (issue 25,
"run it on the new surfaces of the other open issues as they land").

A ``--set CLASS.FIELD=TEXT`` text is read, typed like the field, the term built, its loop
checked (V and R sampled on 25 states) and a short run simulated: each step either succeeds
or raises one of coopreach's own errors (a :class:`CoopreachError`), never anything else.
The generated C of one expression is compiled once and cached, so most examples only
evaluate it.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import HealthCheck, given
from hypothesis import settings as hsettings
from hypothesis import strategies as st

from coopreach import scenarios, sym
from coopreach.cli.user_terms import build_term
from coopreach.exceptions import CoopreachError
from coopreach.terms import EnergyTerm


@dataclass(frozen=True)
class FuzzSpring(EnergyTerm):
    """V = ½ k1 ‖e‖² + ¼ k3 ‖e‖⁴ + c log cosh(‖e‖), e = q_L − S q_R [J]."""

    kind = "fuzz_spring_test"
    sign_map: tuple[float, ...] = (-1.0, -1.0)
    k1: float = 20.0
    k3: float = 50.0
    c: float = 0.0

    def potential(self, a):
        e = a.q_left - np.array(self.sign_map) * a.q_right
        r2 = sym.dot(e, e)
        return 0.5 * self.k1 * r2 + 0.25 * self.k3 * r2**2 + self.c * sym.log(
            sym.cosh(sym.sqrt(r2 + 1e-12)))

    @classmethod
    def example(cls, system):
        return cls(tuple(-np.ones(system.left.nv)))


HOSTILE = ["nan", "inf", "-inf", "1e308", "-1e308", "1e-308", "0", "-0.0", "-20",
           "1" + "0" * 400, "9" * 5000, "[1, 2]", "[[1]]", '"x"', "true", "", "1e12",
           "1e13", "[" * 40 + "]" * 40]
"""Values no physics needs: non-finite, huge, tiny, negative, wrong types, deep lists."""

FIELDS = ["k1", "k3", "c", "sign_map"]


@pytest.fixture(scope="module")
def seed000():
    return scenarios.get("planar2-shared-base")


def attempt(sc, field: str, text: str) -> str:
    """Build, check and run; the outcome's kind ("ran" or the coopreach error's class)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)  # a warning is not an outcome
            term = build_term(FuzzSpring, sc.system, {field: text})
            loop = sc.closed_loop("none").with_terms(term)
            k = [getattr(term, n) for n in ("k1", "k3", "c")]
            if all(math.isfinite(x) and abs(x) < 1e6 for x in k):
                q0 = sc.q0()
                from coopreach import simulate

                simulate(loop, q0, np.zeros(len(q0)), 0.05, max_wall_s=20.0)
        return "ran"
    except CoopreachError as exc:
        assert "\n" not in str(exc).strip(), str(exc)  # one line
        return type(exc).__name__


@pytest.mark.parametrize("field", FIELDS)
@pytest.mark.parametrize("text", HOSTILE)
def test_hostile_field_values_give_one_of_our_errors(seed000, field, text):
    attempt(seed000, field, text)


@hsettings(max_examples=30, deadline=None,
           suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(field=st.sampled_from(FIELDS),
       value=st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                       st.integers(min_value=-(10**30), max_value=10**30),
                       st.text(max_size=20)))
def test_any_field_value_gives_a_run_or_one_of_our_errors(seed000, field, value):
    text = repr(value) if isinstance(value, str) else str(value)
    attempt(seed000, field, text)
