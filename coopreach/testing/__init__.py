"""Check a term of your own against the term contract: :func:`check_term`.

.. code-block:: python

    from coopreach.testing import check_term

    report = check_term(HardeningSpring)          # a class (built by example) or an instance
    print(report)                                 # one line per system and check
    report.raise_if_failed()                      # AssertionError naming what fails

The checks are those the project runs over every built-in term (:mod:`.contract`): the torque
is the sum of its parts, the conservative part is minus the gradient of the storage, the
dissipation is non-negative and balances, the vectorised storage equals the pointwise one, a
compiled form agrees with the Python path, and along a short run V(t) + ∫ dissipation = V(0).
"""

from .report import TermReport, check_term

__all__ = ["TermReport", "check_term"]
