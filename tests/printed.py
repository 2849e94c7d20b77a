"""Comparing what an example prints with what a document says it prints.

The words and the physical figures (reach errors, V(0), forces) must print the same. The
residuals an example prints (a synchronisation error of a mirror pair, a power balance, a
largest storage rise) are round-off and integration error: they differ between CPUs, since
numpy's OpenBLAS and the compiler pick different kernels (an AVX-512 machine printed a
power balance of 6.8e-11 J where an AVX2 one printed 1.0e-10 J, and sync errors of 1.9e-15
against 2.4e-15 rad). Such a figure is compared only as "below ROUND_OFF".
"""

from __future__ import annotations

import re

ROUND_OFF = 1e-9
"""A printed residual [m, rad, J, N] below this is round-off or integration error. The
examples integrate at rtol 1e-10; 1e-9 is 1e-10 of their largest storage (V(0) ≈ 9.5 J) and
far below their smallest physical figure (reach errors of 4.3e-06 m), which must print the
same."""

NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def assert_prints(got: str, expected: str) -> None:
    """Assert that ``got`` is ``expected`` but for residuals below :data:`ROUND_OFF`.

    The texts with their numbers taken out must be equal; then each number must print the
    same, unless both are below ROUND_OFF in magnitude.
    """
    got, expected = got.strip(), expected.strip()
    words_got, words_expected = NUMBER.sub("#", got), NUMBER.sub("#", expected)
    assert words_got == words_expected, f"printed\n{got}\nexpected\n{expected}"
    for a, b in zip(NUMBER.findall(got), NUMBER.findall(expected), strict=True):
        if abs(float(a)) < ROUND_OFF and abs(float(b)) < ROUND_OFF:
            continue
        assert a == b, (f"printed {a} where the document says {b} (residuals below "
                        f"{ROUND_OFF:g} may differ)\nprinted\n{got}\nexpected\n{expected}")
