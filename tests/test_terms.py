"""Every registered term keeps the contract of tests/term_contract.py, on a planar pair on one
base, a redundant planar pair at the shoulders, and two Pandas in 3-D under gravity. A term
registered later is tested for free (as the scenario registry's contract tests do)."""

from __future__ import annotations

import pytest
from term_contract import check_term

from coopreach import scenarios
from coopreach.exceptions import CoopreachError, UnknownNameError
from coopreach.terms import Term, register_term, term_class, term_kinds

SYSTEMS = ("planar2-shared-base", "planar4-shoulders", "panda-pair")
BUILTIN = ("gravity_compensation", "joint_damping", "task_spring", "joint_spring",
           "joint_tracking", "coupling_spring", "coupling_damper", "output_coupling")


def test_builtin_terms_are_registered():
    assert set(BUILTIN) <= set(term_kinds())


@pytest.mark.parametrize("name", SYSTEMS)
@pytest.mark.parametrize("kind", term_kinds())
def test_term_contract(kind, name, record_property):
    system = scenarios.get(name).system
    term = term_class(kind).example(system)
    residuals = check_term(system, term)
    for backend, r in residuals.items():
        record_property(f"residual_over_V_{backend}", r)


def test_registry_refuses_duplicates_and_lists_kinds():
    class Impostor(Term):
        kind = "task_spring"

    with pytest.raises(CoopreachError, match=r"term kind 'task_spring' is registered twice"):
        register_term(Impostor)
    with pytest.raises(UnknownNameError, match=r"no term kind 'magnet'; registered: \["):
        term_class("magnet")

    class Nameless(Term):
        pass

    with pytest.raises(CoopreachError, match="has no kind"):
        register_term(Nameless)
