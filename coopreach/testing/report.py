"""The report of :func:`check_term` and the function itself (see :mod:`coopreach.testing`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .contract import (
    check_dissipation,
    check_gradient,
    check_power_balance,
    check_samples,
    check_split,
)

if TYPE_CHECKING:
    from ..terms import Term

CHECKS = (("split", check_split), ("gradient", check_gradient),
          ("dissipation", check_dissipation), ("samples", check_samples),
          ("power_balance", check_power_balance))
"""The contract's checks, in order, by name."""
DEFAULT_SYSTEMS = ("planar2-shared-base", "planar4-shoulders", "panda-pair")
"""The planar pair on one base (seed 000), the redundant planar pair (seed 001's 4-link arms)
and the Panda pair under gravity: the systems the project's own tests check every term on
(1.4 s for an energy spring here, caches warm). Pass ``systems=("planar2-shared-base",)``
for a check of a fraction of that."""


@dataclass
class TermReport:
    """What :func:`check_term` found.

    Attributes
    ----------
    term : str
        The term checked (its :meth:`~coopreach.terms.Term.describe`).
    failures : dict of (str, str) to str
        ``{(system, check): message}`` of the checks that failed.
    residuals : dict of str to dict of str to float
        ``{system: {backend: power-balance residual / max(1, max abs(V))}}`` of the runs.
    checked : list of (str, str)
        Every ``(system, check)`` run.
    """

    term: str
    failures: dict[tuple[str, str], str] = field(default_factory=dict)
    residuals: dict[str, dict[str, float]] = field(default_factory=dict)
    checked: list[tuple[str, str]] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        """True when every check passed."""
        return not self.failures

    def raise_if_failed(self) -> None:
        """Raise :class:`AssertionError` listing the failed checks, if any."""
        if self.failures:
            raise AssertionError(str(self))

    def __str__(self) -> str:
        """One line per system and check."""
        lines = [f"term contract of {self.term}: "
                 f"{'passed' if self.passed else f'{len(self.failures)} failed'}"]
        for system, check in self.checked:
            msg = self.failures.get((system, check))
            extra = ""
            if check == "power_balance" and msg is None:
                extra = " (residual/V: " + ", ".join(
                    f"{b} {r:.1e}" for b, r in self.residuals.get(system, {}).items()) + ")"
            lines.append(f"  {system:22s} {check:14s} "
                         + ("ok" + extra if msg is None else f"FAILED: {msg}"))
        return "\n".join(lines)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"


def check_term(term_or_class: Term | type[Term], systems: Sequence[Any] = DEFAULT_SYSTEMS,
               seed: int = 0) -> TermReport:
    """Run the term contract on each system and report.

    Parameters
    ----------
    term_or_class : Term or Term subclass
        An instance, or a class built on each system by its ``example(system)``.
    systems : sequence of str or DualArm
        Scenario names (their systems) or :class:`~coopreach.DualArm` objects.
    seed : int
        Seed of the random states.

    Returns
    -------
    TermReport
        Failures by system and check (an exception a check raised counts as its failure),
        and the power-balance residuals.
    """
    from .. import scenarios

    report: TermReport | None = None
    for entry in systems:
        system = scenarios.get(entry).system if isinstance(entry, str) else entry
        name = entry if isinstance(entry, str) else type(entry).__name__
        term = term_or_class.example(system) if isinstance(term_or_class, type) else (
            term_or_class)
        if report is None:
            report = TermReport(term.describe())
        rng = np.random.default_rng(seed)
        for check, run in CHECKS:
            report.checked.append((name, check))
            try:
                out = run(system, term, rng)
            except Exception as exc:  # a failed assertion, or the term raising
                report.failures[(name, check)] = _first_line(exc)
                continue
            if check == "power_balance":
                report.residuals[name] = dict(out)
    return report if report is not None else TermReport(str(term_or_class))
