r"""Lane versions of the generated dynamics: L runs per call, for batches of one model.

The engine's batched adaptive runner (``_fastloop.run_lanes_adaptive``, ``lanes.cpp``)
evaluates the right-hand sides of :data:`WIDTH` runs at once: the kinematics, gravity and ABA
of :mod:`.symbolic` for the ``WIDTH`` states in one call, each input and output interleaved
by lane (entry ``e`` of lane ``l`` at ``[e * WIDTH + l]``), then each run's controller in its
own scalar code. This module writes those functions as C from the CasADi SX functions'
instruction lists (:func:`emit`): one C statement per instruction, in CasADi's order, over an
element type ``cr_t`` that is ``double`` for the scalar version and a GCC vector of
``WIDTH`` doubles for the lane version (constants splatted). Each lane's arithmetic is then
the scalar function's operation for operation, and ``-ffp-contract=off`` (no fused
multiply-add) keeps each operation the IEEE one: a lane gives the same bits as CasADi's own
compiled C (``tests/test_lanes_emit.py`` checks it).

The library is compiled at first use and cached on disk beside the generated dynamics
(``$XDG_CACHE_HOME/coopreach/dynamics/crl_<hash>.so``, the hash of the expressions, the
compiler command and the flags). On a CPU with AVX2 (``/proc/cpuinfo``) it is compiled with
``-mavx2 -mno-fma``; elsewhere (or with ``COOPREACH_LANES_SIMD=0``) without, and GCC lowers
the vectors to SSE2 pairs or scalars: the same numbers, silently. ``COOPREACH_LANES=0`` (or
:func:`use_lanes` ``(False)``) turns the lanes off: batches run one run per call
(``run_many_adaptive``), as before.
"""

from __future__ import annotations

import contextlib
import contextvars
import ctypes
import hashlib
import logging
import os
import platform
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

WIDTH = 4
"""Runs per call: four doubles, one AVX2 register."""
NAMES = ("kinematics", "gravity", "aba")
"""The functions the lane runner calls (:mod:`.symbolic`'s, by these names)."""
VERSION = "lanes1"
"""Part of the cache hash: the emitter's C and the functions' signature."""
BASE_FLAGS = ("-O3", "-shared", "-fPIC", "-ffp-contract=off", "-fno-fast-math")
"""Every build: no contraction into fused multiply-adds (each operation the scalar IEEE one)."""
SIMD_FLAGS = ("-mavx2", "-mno-fma")
"""Added on a CPU with AVX2 (``-mno-fma``: AVX2 CPUs have FMA, which would fuse)."""
FOLDER = "dynamics"
"""The cache's sub-folder (the generated dynamics')."""
COMPILE_TIMEOUT_S = 300.0
"""Longest compilation before the batch runs one run per call [s]."""

_CHOICE: contextvars.ContextVar[bool | None] = contextvars.ContextVar("lanes", default=None)
_BUILT: dict[str, LaneDynamics | None] = {}
_NOTED: set[str] = set()
_KEYS: dict[tuple[int, str, bool], tuple[dict[str, Any], str]] = {}
"""Each functions dict's :func:`lane_key` by identity (the dict is kept, so its id is not
reused): serializing the Panda pair's expressions costs 2.5 ms, once per sweep chunk."""

_BINARY = {"OP_ADD": "{0} + {1}", "OP_SUB": "{0} - {1}", "OP_MUL": "{0} * {1}",
           "OP_DIV": "{0} / {1}"}
"""Operations of two arguments, as C (CasADi's code generator writes the same)."""
_UNARY = {"OP_NEG": "-{0}", "OP_SQ": "{0} * {0}", "OP_TWICE": "CR_K(2.0) * {0}",
          "OP_INV": "CR_K(1.0) / {0}", "OP_ASSIGN": "{0}"}
"""Operations of one argument that are arithmetic (lane by lane in the vector type)."""
_LANEWISE1 = {"OP_SQRT": "sqrt", "OP_SIN": "sin", "OP_COS": "cos", "OP_TAN": "tan",
              "OP_EXP": "exp", "OP_LOG": "log", "OP_FABS": "fabs", "OP_TANH": "tanh",
              "OP_ATAN": "atan", "OP_ASIN": "asin", "OP_ACOS": "acos", "OP_SINH": "sinh",
              "OP_COSH": "cosh", "OP_FLOOR": "floor", "OP_CEIL": "ceil"}
"""C library functions of one argument, applied lane by lane."""
_LANEWISE2 = {"OP_POW": "pow", "OP_CONSTPOW": "pow", "OP_ATAN2": "atan2", "OP_FMIN": "fmin",
              "OP_FMAX": "fmax"}
"""C library functions of two arguments, applied lane by lane."""

PRELUDE = """\
#define _GNU_SOURCE /* sincos */
#include <math.h>
#include <string.h>
/* coopreach/codegen/lanes.py: CasADi SX instruction lists as C over cr_t (double, or a
   vector of CR_L doubles: lane l of every value is run l's) */
typedef double cr_v __attribute__((vector_size({bytes})));
#define CR_L {width}
static inline cr_v cr_vld(const double* p) {{ cr_v x; memcpy(&x, p, sizeof x); return x; }}
static inline void cr_vst(double* p, cr_v x) {{ memcpy(p, &x, sizeof x); }}
static inline cr_v cr_vmap1(double (*f)(double), cr_v x) {{
  cr_v r; for (int l = 0; l < CR_L; ++l) r[l] = f(x[l]); return r; }}
static inline cr_v cr_vmap2(double (*f)(double, double), cr_v x, cr_v y) {{
  cr_v r; for (int l = 0; l < CR_L; ++l) r[l] = f(x[l], y[l]); return r; }}
"""
"""The C before the functions (format with ``bytes`` and ``width``)."""


TRIG_C = """\
/* cos q and sin q of CR_L runs: the engine's sin_cos (coopreach/_native/generated.cpp),
   operation for operation (a three-part Cody-Waite reduction, fdlibm's kernels), lane by
   lane; |q| >= 1e6: the C library's sincos, as the engine does */
static inline cr_v cr_k(double c) {{ cr_v r; for (int l = 0; l < CR_L; ++l) r[l] = c; return r; }}
void {symbol}(const double** arg, double** res) {{
  for (int e = 0; e < {nv}; ++e) {{
    const cr_v x = cr_vld(arg[0] + e * CR_L);
    const cr_v n = (x * cr_k(0.63661977236758134308) + cr_k(6755399441055744.0)) -
                   cr_k(6755399441055744.0);
    const cr_v r = ((x - n * cr_k(1.5707963267341256)) - n * cr_k(6.077100506303966e-11)) -
                   n * cr_k(2.0222662487959506e-21);
    const cr_v z = r * r;
    const cr_v sr =
        r + r * z * (cr_k(-1.66666666666666324348e-01) +
                     z * (cr_k(8.33333333332248946124e-03) +
                          z * (cr_k(-1.98412698298579493134e-04) +
                               z * (cr_k(2.75573137070700676789e-06) +
                                    z * (cr_k(-2.50507602534068634195e-08) +
                                         z * cr_k(1.58969099521155010221e-10))))));
    const cr_v cr =
        cr_k(1.0) - cr_k(0.5) * z +
        z * z * (cr_k(4.16666666666666019037e-02) +
                 z * (cr_k(-1.38888888888741095749e-03) +
                      z * (cr_k(2.48015872894767294178e-05) +
                           z * (cr_k(-2.75573143513906633035e-07) +
                                z * (cr_k(2.08757232129817482790e-09) +
                                     z * cr_k(-1.13596475577881948265e-11))))));
    double* c = res[0] + e * CR_L;
    double* s = res[0] + ({nv} + e) * CR_L;
    for (int l = 0; l < CR_L; ++l) {{
      if (!(fabs(x[l]) < 1e6)) {{
        sincos(x[l], s + l, c + l);
        continue;
      }}
      switch ((long long)n[l] & 3) {{
        case 0: s[l] = sr[l]; c[l] = cr[l]; break;
        case 1: s[l] = cr[l]; c[l] = -sr[l]; break;
        case 2: s[l] = -sr[l]; c[l] = -cr[l]; break;
        default: s[l] = -cr[l]; c[l] = sr[l]; break;
      }}
    }}
  }}
}}
"""
"""``<stem>_trig_l(arg, res)``: ``cs = [cos q; sin q]`` of the lanes (format with ``symbol``
and ``nv``); the engine's own ``sin_cos`` written over the vectors."""


CASADI_SIGNATURE_C = """\
int {symbol}_c(const double** arg, double** res, long long* iw, double* w, int mem) {{
  (void)iw; (void)w; (void)mem;
  {symbol}_s(arg, res);
  return 0;
}}
"""
"""``<symbol>_c``: the scalar version under CasADi's signature (``casadi_int`` = long long),
the one the engine's one-run path calls (``FastLoop.set_generated``)."""


class LanesUnsupported(ValueError):
    """A function has an operation or a sparsity the emitter does not write."""


def emit(f: Any, symbol: str, width: int) -> str:
    """The C of ``void symbol(const double** arg, double** res)`` evaluating ``f``.

    Parameters
    ----------
    f : casadi.Function
        An SX function with dense inputs and outputs.
    symbol : str
        The C function's name.
    width : int
        1: the scalar function (``arg[i][e]``); more: ``width`` lanes interleaved
        (``arg[i][e * width + l]``), over the vector type of :data:`PRELUDE`.

    Raises
    ------
    LanesUnsupported
        When ``f`` has a sparse input or output, or an operation the emitter has no C for.
    """
    import casadi as ca

    names = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}
    for kind, n, sp in (("input", f.n_in(), f.sparsity_in), ("output", f.n_out(),
                                                               f.sparsity_out)):
        for i in range(n):
            if not sp(i).is_dense():
                raise LanesUnsupported(f"{f.name()}'s {kind} {i} is sparse; the lanes take "
                                       "dense inputs and outputs")
    vec = width > 1
    T = "cr_v" if vec else "double"

    def const(c: float) -> str:
        text = repr(float(c)) if c == c and abs(c) != float("inf") else (
            "NAN" if c != c else ("INFINITY" if c > 0 else "-INFINITY"))
        return "(cr_v){" + ", ".join([text] * width) + "}" if vec else text

    body: list[str] = []
    for k in range(f.n_instructions()):
        op = names.get(f.instruction_id(k), str(f.instruction_id(k)))
        ins, outs = f.instruction_input(k), f.instruction_output(k)
        if op == "OP_INPUT":
            at = f"arg[{ins[0]}] + {ins[1] * width}"
            body.append(f"w{outs[0]} = " + (f"cr_vld({at});" if vec else f"*({at});"))
        elif op == "OP_OUTPUT":
            at = f"res[{outs[0]}] + {outs[1] * width}"
            body.append(f"if (res[{outs[0]}]) " + (f"cr_vst({at}, w{ins[0]});" if vec
                                                   else f"*({at}) = w{ins[0]};"))
        elif op == "OP_CONST":
            body.append(f"w{outs[0]} = {const(f.instruction_constant(k))};")
        elif op in _BINARY:
            body.append(f"w{outs[0]} = " + _BINARY[op].format(f"w{ins[0]}", f"w{ins[1]}") + ";")
        elif op in _UNARY:
            expr = _UNARY[op].format(f"w{ins[0]}")
            expr = expr.replace("CR_K(2.0)", const(2.0)).replace("CR_K(1.0)", const(1.0))
            body.append(f"w{outs[0]} = {expr};")
        elif op in _LANEWISE1:
            fn = _LANEWISE1[op]
            body.append(f"w{outs[0]} = " + (f"cr_vmap1({fn}, w{ins[0]});" if vec
                                            else f"{fn}(w{ins[0]});"))
        elif op in _LANEWISE2:
            fn = _LANEWISE2[op]
            body.append(f"w{outs[0]} = " + (f"cr_vmap2({fn}, w{ins[0]}, w{ins[1]});" if vec
                                            else f"{fn}(w{ins[0]}, w{ins[1]});"))
        else:
            raise LanesUnsupported(f"{f.name()} has the operation {op}, which the lane "
                                   "emitter does not write")
    work = max(1, f.sz_w())
    decl = f"  {T} " + ", ".join(f"w{j}" for j in range(work)) + ";\n"
    return (f"void {symbol}(const double** arg, double** res) {{\n{decl}"
            + "".join(f"  {line}\n" for line in body) + "}\n")


def simd_available() -> bool:
    """Whether the lanes are compiled for AVX2: an x86-64 CPU that has it.

    ``COOPREACH_LANES_SIMD=0`` says no (the portable build, for the tests of the fallback).
    """
    if os.environ.get("COOPREACH_LANES_SIMD", "1") == "0":
        return False
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                if line.startswith("flags"):
                    return "avx2" in line.split()
    except OSError:
        return False
    return False


def lanes_enabled() -> bool:
    """Whether batches use the lanes: :func:`use_lanes`, else ``COOPREACH_LANES`` != ``0``."""
    chosen = _CHOICE.get()
    if chosen is not None:
        return chosen
    return os.environ.get("COOPREACH_LANES", "1") != "0"


@contextlib.contextmanager
def use_lanes(on: bool) -> Iterator[None]:
    """Within the block, batches use the lanes (``True``) or run one run per call.

    Examples
    --------
    >>> from coopreach.codegen.lanes import use_lanes
    >>> with use_lanes(False):
    ...     pass  # simulate_batch(...) here calls the dynamics once per run
    """
    token = _CHOICE.set(bool(on))
    try:
        yield
    finally:
        _CHOICE.reset(token)


@dataclass
class LaneDynamics:
    """A model's lane library (:func:`lane_dynamics`).

    Attributes
    ----------
    width : int
        Lanes per call (:data:`WIDTH`).
    simd : bool
        Compiled for AVX2 (else the portable build).
    path : pathlib.Path
        The library.
    lib : ctypes.CDLL
        It, loaded (kept alive as long as this object).
    symbols : dict of str to str
        Each function's stem: ``<stem>_l`` the lane version, ``<stem>_s`` the scalar one.
    """

    width: int
    simd: bool
    path: Path
    lib: ctypes.CDLL
    symbols: dict[str, str]

    def casadi_address(self, name: str) -> int:
        """The address of the scalar version of ``name`` under CasADi's signature."""
        fn = getattr(self.lib, self.symbols[name] + "_c")
        return int(ctypes.cast(fn, ctypes.c_void_p).value or 0)

    def address(self, name: str, lanes: bool = True) -> int:
        """The address of the function ``name``'s lane (or scalar) version.

        ``"trig"``: the lanes' ``cs`` (:data:`TRIG_C`; lanes only).
        """
        fn = getattr(self.lib, self.symbols[name] + ("_l" if lanes else "_s"))
        return int(ctypes.cast(fn, ctypes.c_void_p).value or 0)

    def call(self, name: str, inputs: list[Any], n_out: list[int], lanes: bool = True
             ) -> list[Any]:
        """Call ``name`` from Python (the tests): interleaved float64 inputs, new outputs."""
        import numpy as np

        width = self.width if lanes else 1
        X = [np.ascontiguousarray(x, dtype=float) for x in inputs]
        out = [np.zeros(n * width) for n in n_out]
        fn = getattr(self.lib, self.symbols[name] + ("_l" if lanes else "_s"))
        fn.restype = None
        fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        arg = (ctypes.c_void_p * max(1, len(X)))(*(x.ctypes.data for x in X))
        res = (ctypes.c_void_p * max(1, len(out)))(*(o.ctypes.data for o in out))
        fn(arg, res)
        return out


def _flags(simd: bool) -> tuple[str, ...]:
    return BASE_FLAGS + (SIMD_FLAGS if simd else ())


def lane_key(functions: dict[str, Any], cc: str, simd: bool) -> str:
    """The cache hash: the expressions, CasADi's version, the compiler, flags and width.

    And the emitter's C templates (a changed template is never served from the cache).
    """
    import casadi as ca

    h = hashlib.sha256(f"{VERSION}|{ca.__version__}|{cc}|{' '.join(_flags(simd))}|"
                       f"{WIDTH}|{PRELUDE}|{TRIG_C}|{CASADI_SIGNATURE_C}|{_BINARY}|{_UNARY}|{_LANEWISE1}|{_LANEWISE2}"
                       .encode())
    for name in NAMES:
        h.update(name.encode())
        h.update(functions[name].serialize().encode())
    return h.hexdigest()[:20]


def source(functions: dict[str, Any], stem: str) -> str:
    """The library's C: each of :data:`NAMES` as ``<stem>_<name>_l`` and ``_s``.

    And ``<stem>_trig_l`` (:data:`TRIG_C`), the lanes' ``cs`` input from their ``q``.
    """
    parts = [PRELUDE.format(bytes=8 * WIDTH, width=WIDTH),
             TRIG_C.format(symbol=f"{stem}_trig_l", nv=functions["aba"].numel_in(0))]
    for name in NAMES:
        parts.append(emit(functions[name], f"{stem}_{name}_l", WIDTH))
        parts.append(emit(functions[name], f"{stem}_{name}_s", 1))
        parts.append(CASADI_SIGNATURE_C.format(symbol=f"{stem}_{name}"))
    return "\n".join(parts)


def _build(functions: dict[str, Any], stem: str, cc: str, simd: bool, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{stem}.so"
    with tempfile.TemporaryDirectory(dir=folder, prefix=f".{stem}-") as tmp:
        c_file, so = Path(tmp) / f"{stem}.c", Path(tmp) / f"{stem}.so"
        c_file.write_text(source(functions, stem))
        subprocess.run([cc, *_flags(simd), "-o", str(so), str(c_file), "-lm"], check=True,
                       capture_output=True, timeout=COMPILE_TIMEOUT_S)
        os.replace(so, target)
    return target


def _notice(why: str) -> None:
    if why not in _NOTED:
        _NOTED.add(why)
        log.warning("coopreach: no emitted dynamics (one run on CasADi's C, batches one run per "
                    "call, not in SIMD lanes): %s", why)


def lane_dynamics(functions: dict[str, Any], nv: int) -> LaneDynamics | None:
    """The lane library of the SX ``functions`` (:mod:`.symbolic`'s), built or cached.

    ``None`` (with one notice per reason) when there is no compiler, the emitter does not
    write an operation, or the compilation fails. The first build prints one progress line
    to stderr.
    """
    from ..sym import codegen

    cc = codegen.compiler()
    if cc is None:
        return None
    simd = simd_available()
    memo = _KEYS.get((id(functions), cc, simd))
    if memo is not None and memo[0] is functions:
        key = memo[1]
    else:
        try:
            key = lane_key(functions, cc, simd)
        except KeyError as exc:
            _notice(f"the generated dynamics have no function {exc}")
            return None
        _KEYS[(id(functions), cc, simd)] = (functions, key)
    if key in _BUILT:
        return _BUILT[key]
    stem = f"crl_{key}"
    folder = codegen.cache_root() / FOLDER
    path = folder / f"{stem}.so"
    out: LaneDynamics | None = None
    try:
        for attempt in range(2):
            if not path.exists():
                print(f"coopreach: compiling the one-run and {WIDTH}-lane dynamics of a "
                      f"{nv}-joint model (once; cached in {folder})", file=sys.stderr,
                      flush=True)
                _build(functions, stem, cc, simd, folder)
            try:
                codegen._check_whole(path)
                lib = ctypes.CDLL(str(path))
                break
            except OSError:
                if attempt:
                    raise
                path.unlink(missing_ok=True)  # a damaged cache file: build it again, once
        out = LaneDynamics(WIDTH, simd, path, lib,
                           {n: f"{stem}_{n}" for n in (*NAMES, "trig")})
    except LanesUnsupported as exc:
        _notice(str(exc))
    except (OSError, subprocess.SubprocessError) as exc:
        detail = getattr(exc, "stderr", b"") or str(exc).encode()
        first = detail.decode(errors="replace").strip().splitlines()[:1]
        _notice(f"compiling them with {cc} failed ({' '.join(first)})")
    _BUILT[key] = out
    return out
