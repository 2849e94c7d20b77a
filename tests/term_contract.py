"""The term contract's checks, now in the library (coopreach.testing.contract): re-exported.

Used over every registered term kind (tests/test_terms.py) and over the user's own terms of
examples/custom_coupling.py (tests/test_examples.py).
"""

from coopreach.testing.contract import *  # noqa: F403 (the checks, their constants)
from coopreach.testing.contract import check_term_on as check_term  # noqa: F401
