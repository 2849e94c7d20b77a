"""coopreach.testing.check_term: the term contract in the library, for a user's own term."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
from test_energy_terms import HardeningSpring

from coopreach.terms import CouplingSpring, Term
from coopreach.testing import check_term


@dataclass(frozen=True, eq=False)
class WrongGradient(Term):
    """A spring whose torque is twice minus the gradient of the storage it reports."""

    k: float = 20.0
    kind: ClassVar[str] = "wrong_gradient"

    def conservative(self, s):
        L, R = s.system.q_slices
        e = s.q[L] + s.q[R]
        tau = np.zeros(s.system.nv)
        tau[L], tau[R] = -2 * self.k * e, -2 * self.k * e
        return tau

    def storage(self, s):
        L, R = s.system.q_slices
        e = s.q[L] + s.q[R]
        return 0.5 * self.k * float(e @ e)

    @classmethod
    def example(cls, system):
        return cls()


def test_an_energy_term_class_passes_the_contract():
    report = check_term(HardeningSpring)  # the default: the three systems of the issue
    assert report.passed, str(report)
    checks = ["split", "gradient", "dissipation", "samples", "power_balance"]
    assert report.checked == [(s, c) for s in ("planar2-shared-base", "planar4-shoulders",
                                                "panda-pair") for c in checks]
    # compiled C makes it an engine block (tests/test_energy_engine.py): both backends
    assert set(report.residuals["planar2-shared-base"]) >= {"python"}
    assert "power_balance  ok (residual/V: python" in str(report)
    report.raise_if_failed()


def test_a_built_in_instance_passes_on_both_backends():
    from coopreach import scenarios

    system = scenarios.get("planar2-shared-base").system
    report = check_term(CouplingSpring.example(system), systems=[system])
    assert report.passed, str(report)
    assert set(report.residuals["DualArm"]) >= {"python"}


def test_a_wrong_gradient_is_reported_by_name():
    report = check_term(WrongGradient)
    assert not report.passed
    failed = {check for _, check in report.failures}
    assert "gradient" in failed and "split" not in failed
    assert "FAILED: AssertionError" in str(report)
    with pytest.raises(AssertionError, match="gradient"):
        report.raise_if_failed()
