"""Build the optional compiled closed loop (coopreach._fastloop) against Pinocchio's headers.

Everything else is in pyproject.toml. The extension is header-only Pinocchio + pybind11: it
links to nothing but Python. If it cannot be built (no C++ compiler), coopreach installs
without it and falls back to the pure-Python loop; set COOPREACH_REQUIRE_NATIVE=1 to make a
failed build an error (CI does).
"""

import os
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_ext import build_ext


def _extensions():
    try:
        import pinocchio
        from pybind11.setup_helpers import Pybind11Extension
    except ImportError as exc:  # pragma: no cover - build requirements missing
        print(f"coopreach: not building the compiled loop ({exc})", file=sys.stderr)
        return []
    prefix = Path(pinocchio.__file__).resolve().parents[4]  # .../cmeel.prefix
    include = prefix / "include"
    return [
        Pybind11Extension(
            "coopreach._fastloop",
            ["coopreach/_native/fastloop.cpp"],
            include_dirs=[str(include), str(include / "eigen3"),
                          str(include / "pinocchio" / "deprecated")],
            define_macros=[("BOOST_MPL_LIMIT_LIST_SIZE", "30"),
                           ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
                           ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
                           ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
                           ("NDEBUG", None)],
            extra_compile_args=["-O3", "-fvisibility=hidden"],
            cxx_std=17,
        )
    ]


class OptionalBuildExt(build_ext):
    """Build the extension, but let the install succeed without it unless required."""

    def run(self):
        try:
            super().run()
        except Exception as exc:  # noqa: BLE001 - any compiler failure
            self._skip(exc)

    def build_extension(self, ext):
        try:
            super().build_extension(ext)
        except Exception as exc:  # noqa: BLE001
            self._skip(exc)

    @staticmethod
    def _skip(exc):
        if os.environ.get("COOPREACH_REQUIRE_NATIVE") == "1":
            raise exc
        print(f"coopreach: compiled loop not built ({exc}); using the Python loop",
              file=sys.stderr)


setup(ext_modules=_extensions(), cmdclass={"build_ext": OptionalBuildExt})
