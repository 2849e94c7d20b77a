"""Build the optional compiled closed loop (coopreach._fastloop) against Pinocchio's headers.

Everything else is in pyproject.toml. The extension is header-only Pinocchio + pybind11: it
links to nothing but Python. Its C++ is split into translation units (``UNITS``) that compile
in parallel, one job per CPU (``COOPREACH_BUILD_JOBS`` overrides), each logged with its time
as it finishes (``pip install -v`` shows the lines). If it cannot be built (no C++ compiler),
coopreach installs without it and falls back to the pure-Python loop; set
COOPREACH_REQUIRE_NATIVE=1 to make a failed build an error (CI does).
"""

import os
import sys
import time
from pathlib import Path

from setuptools import setup
from setuptools.command.build_ext import build_ext


NATIVE = Path("coopreach") / "_native"
UNITS = ["carry.cpp", "dynamics.cpp", "diagnostics.cpp", "bindings.cpp", "model.cpp",
         "integration.cpp"]
"""The translation units, slowest first (the parallel build starts them in this order), CPU
seconds each on 2026-12-16: the closed chain (its own joint collection with Pinocchio's
constraint dynamics; 44), the Pinocchio algorithms (ABA, Jacobians, gravity; 19), the
diagnostics (kinematics, CRBA; 12), the pybind11 bindings (12) and the model builder (9),
then ``integration.cpp``, which compiles the Eigen-only sources (``EIGEN_ONLY``) as one
unit (10 against 14.8 for the five apart: Eigen and loop.hpp are parsed once)."""
EIGEN_ONLY = ["stepper.cpp", "adaptive.cpp", "integrators.cpp", "wave.cpp", "sampled.cpp",
              "camera.cpp", "generated.cpp", "lanes.cpp"]
HEADERS = ["loop.hpp", "pin_model.hpp", "aba_world.hpp", "dop853.hpp", "rk45.hpp", "camera.hpp",
           "carry.hpp", "carry_bindings.hpp", "generated.hpp", "lanes.hpp", "stepper.hpp"]
GLUE_OPT = {"bindings.cpp": "-O1", "model.cpp": "-O1"}
"""Units that run no per-step arithmetic (the pybind11 glue, the model builder, once per
loop) build at -O1 when the others build at -O3: 5 s of CPU less to install (bindings 15.0
against 12.3 s, model 11.2 against 8.7 s, measured one at a time on 2026-12-16)."""
OPT = os.environ.get("COOPREACH_OPT", "-O3")
"""-O3: -O2 built no quicker here (the split units took the same ±10 %, the old single unit
8 % less CPU) and ran 10-12 % slower per step (docs/guide/performance.rst)."""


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
            [str(NATIVE / u) for u in UNITS],
            depends=[str(NATIVE / h) for h in [*HEADERS, *EIGEN_ONLY]],
            include_dirs=[str(include), str(_eigen(prefix)),
                          str(include / "pinocchio" / "deprecated")],
            define_macros=[("BOOST_MPL_LIMIT_LIST_SIZE", "30"),
                           ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
                           ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
                           ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
                           ("NDEBUG", None)],
            extra_compile_args=[OPT, "-fvisibility=hidden"],
            cxx_std=17,
        )
    ]


def _eigen(prefix):
    """Eigen's include folder: beside Pinocchio's headers, or in another cmeel prefix.

    The other prefixes are those on ``sys.path``. A second ``pip install -e .`` into an
    environment that already has ``pin`` imports that environment's pinocchio, not the isolated
    build's: the environment's ``cmeel.pth`` put its prefix on ``sys.path`` before pip's build
    isolation took the environment's site-packages off, and ``cmeel-eigen`` (a build
    requirement only) is not installed there. Without this search that build failed on
    ``Eigen/Core`` and left the previous ``_fastloop`` in place.
    """
    found = [p / "include" / "eigen3" for p in
             [prefix, *(Path(e) / "cmeel.prefix" for e in sys.path if e)]]
    return next((d for d in found if (d / "Eigen" / "Core").is_file()), found[0])


class OptionalBuildExt(build_ext):
    """Build the extension, but let the install succeed without it unless required."""

    def run(self):
        try:
            super().run()
        except Exception as exc:  # noqa: BLE001 - any compiler failure
            self._skip(exc)

    def build_extension(self, ext):
        compile_one, compile_all = self.compiler._compile, self.compiler.compile
        rank = {str(NATIVE / u): k for k, u in enumerate(UNITS)}

        def slowest_first(sources, *args, **kwargs):  # distutils sorts them by name
            return compile_all(sorted(sources, key=lambda s: rank.get(s, len(rank))),
                               *args, **kwargs)

        jobs = int(os.environ.get(JOBS_ENV, 0)) or os.cpu_count() or 1
        _log(f"coopreach: compiling {len(ext.sources)} C++ units of {ext.name} "
             f"({min(jobs, len(ext.sources))} at a time)")
        started = time.perf_counter()

        def logged(obj, src, ext_, cc_args, extra_postargs, pp_opts):
            t0 = time.perf_counter()
            glue = GLUE_OPT.get(Path(src).name) if OPT == "-O3" else None
            if glue:
                extra_postargs = [glue if a == OPT else a for a in extra_postargs]
            compile_one(obj, src, ext_, cc_args, extra_postargs, pp_opts)
            _log(f"coopreach:   {Path(src).name:16s} {time.perf_counter() - t0:6.1f} s")

        self.compiler._compile, self.compiler.compile = logged, slowest_first
        try:
            super().build_extension(ext)
            _log(f"coopreach: built {ext.name} in {time.perf_counter() - started:.1f} s")
        except Exception as exc:  # noqa: BLE001
            self._skip(exc)
        finally:
            self.compiler._compile, self.compiler.compile = compile_one, compile_all

    @staticmethod
    def _skip(exc):
        if os.environ.get("COOPREACH_REQUIRE_NATIVE") == "1":
            raise exc
        print(f"coopreach: compiled loop not built ({exc}); using the Python loop",
              file=sys.stderr)


def _log(line):
    print(line, file=sys.stderr, flush=True)


JOBS_ENV = "COOPREACH_BUILD_JOBS"


def _stale(obj, src):
    """Recompile when the source or a header it includes is newer than the object.

    The headers: the shared ones, and for ``integration.cpp`` the sources it includes.
    """
    built = os.path.getmtime(obj)
    deps = [*HEADERS, *(EIGEN_ONLY if Path(src).name == "integration.cpp" else [])]
    return any(os.path.getmtime(p) > built for p in [src, *(NATIVE / h for h in deps)])


if __name__ == "__main__":  # how builds run this file (setuptools.build_meta, setup.py build_ext)
    try:
        from pybind11.setup_helpers import ParallelCompile
    except ImportError:  # pragma: no cover - the build requirements are missing
        pass
    else:
        ParallelCompile(JOBS_ENV, default=0, needs_recompile=_stale).install()  # 0: one per CPU

    setup(ext_modules=_extensions(), cmdclass={"build_ext": OptionalBuildExt})
