r"""CasADi functions as compiled C: generated once, compiled at first use, cached on disk.

:func:`evaluator` takes named CasADi functions and returns an :class:`Evaluator` holding
the same functions loaded from a shared library built from their generated C
(``Function.generate`` through a :class:`casadi.CodeGenerator`, then the system C compiler,
``cc -O3 -shared -fPIC``, then :func:`casadi.external`), and each function also as a
:class:`DirectCall` (ctypes, no conversions) for the hot path. The library is kept at
``$XDG_CACHE_HOME/coopreach/energy/cr_<hash>.so`` (``~/.cache/coopreach`` when
``XDG_CACHE_HOME`` is unset), the hash being that of the expressions, CasADi's version and the
compiler command: a second process, or a second term with the same expressions, loads it
without compiling. Each function ``f`` also gets ``f_rows`` in the library (:data:`ROWS_C`):
``f`` over many rows in one call (:meth:`DirectCall.rows`, a run's storage at its samples),
and its address and work sizes (:attr:`DirectCall.address`, :attr:`DirectCall.work`) let
the compiled engine call it (:class:`~coopreach.terms.primitives.EnergyBlock`).

Without a compiler (none on ``PATH``, ``CC`` naming none, a failed compilation, or
``COOPREACH_ENERGY_C=0``) the evaluator keeps CasADi's interpreted functions and says why in
:attr:`Evaluator.note`; the values are the same to round-off.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import shutil
import stat
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

log = logging.getLogger(__name__)

CFLAGS = ("-O3", "-shared", "-fPIC")
"""How the generated C is compiled."""
COMPILE_TIMEOUT_S = 120.0
"""Longest compilation before falling back to the interpreter [s]."""
_LOADED: dict[str, Evaluator] = {}
ROWS_C = """
#include <stdlib.h>
/* coopreach: {f} over n rows; input i of row j at arg[i] + j * (its size), outputs alike */
int {f}_rows(casadi_int n, const casadi_real** arg, casadi_real** res) {{
  const casadi_real* a[{sz_arg}];
  casadi_real* r[{sz_res}];
  casadi_int* iw = (casadi_int*)malloc(sizeof(casadi_int) * {sz_iw});
  casadi_real* w = (casadi_real*)malloc(sizeof(casadi_real) * {sz_w});
  casadi_int j;
  int flag = iw == 0 || w == 0;
  for (j = 0; j < n && !flag; ++j) {{
{point}    flag = {f}(a, r, iw, w, 0);
  }}
  free(iw);
  free(w);
  return flag;
}}
"""
"""The C appended to the generated file for each function (``f_rows``)."""
ROWS_VERSION = "rows1"
"""Part of the hash: a library without the ``f_rows`` functions is never reused."""


def cache_root() -> Path:
    """``$XDG_CACHE_HOME/coopreach``, or ``~/.cache/coopreach`` when it is unset or empty."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "coopreach"


def compiler() -> str | None:
    """The C compiler's path (``$CC``, default ``cc``), or ``None`` if there is none."""
    if os.environ.get("COOPREACH_ENERGY_C", "1") == "0":
        return None
    return shutil.which(os.environ.get("CC") or "cc")


@dataclass
class Evaluator:
    """Named CasADi functions, compiled or interpreted.

    Attributes
    ----------
    functions : dict of str to casadi.Function
        The functions, under the names they were given.
    backend : str
        ``"C"`` (loaded from the compiled library) or ``"interpreter"`` (CasADi's virtual
        machine).
    note : str
        Where the library is, or why the functions are interpreted.
    compile_s : float
        Wall time of generating and compiling the C in this process [s] (0 when the library
        was cached on disk or in memory, or when interpreted).
    """

    functions: dict[str, ca.Function]
    backend: str
    note: str
    compile_s: float = 0.0
    path: Path | None = field(default=None)
    direct: dict[str, DirectCall] = field(default_factory=dict)


class DirectCall:
    """One function of the compiled library, called through ctypes with no conversions.

    ``call(*inputs)`` takes C-contiguous float64 arrays, the inputs' dense column-major data
    (a matrix input is passed as its transpose's C-order data), and returns the outputs'
    preallocated dense buffers, overwritten by the next call: copy what must outlive it. About
    a microsecond of overhead against tens for a :class:`casadi.Function` call. Not
    thread-safe (its buffers are shared): coopreach runs one simulation per process.
    """

    def __init__(self, lib: ctypes.CDLL, symbol: str, f: ca.Function) -> None:
        fn = getattr(lib, symbol)
        sizes = [ctypes.c_longlong() for _ in range(4)]
        getattr(lib, f"{symbol}_work")(*(ctypes.byref(c) for c in sizes))
        n_arg, n_res, n_iw, n_w = (max(int(c.value), 1) for c in sizes)
        self._arg = (ctypes.c_void_p * max(n_arg, f.n_in()))()
        self._res = (ctypes.c_void_p * max(n_res, f.n_out()))()
        self._iw = np.zeros(n_iw, dtype=np.int64)
        self._w = np.zeros(n_w)
        self.outputs = [np.zeros(f.numel_out(i)) for i in range(f.n_out())]
        for i, o in enumerate(self.outputs):
            self._res[i] = o.ctypes.data
        fn.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
        fn.restype = ctypes.c_int
        self._fn, self._lib = fn, lib
        self.address = int(ctypes.cast(fn, ctypes.c_void_p).value or 0)
        """The function's address (what the compiled engine calls)."""
        self.work = (n_arg, n_res, n_iw, n_w)
        """``(sz_arg, sz_res, sz_iw, sz_w)`` of the generated ``f_work`` (each ≥ 1)."""
        rows = getattr(lib, f"{symbol}_rows")
        rows.argtypes = [ctypes.c_longlong, ctypes.c_void_p, ctypes.c_void_p]
        rows.restype = ctypes.c_int
        self._rows = rows
        self._sizes_in = [f.numel_in(i) for i in range(f.n_in())]
        self._sizes_out = [f.numel_out(i) for i in range(f.n_out())]
        self._iw_p, self._w_p = self._iw.ctypes.data, self._w.ctypes.data

    def __call__(self, *inputs: np.ndarray) -> list[np.ndarray]:
        """The outputs (shared buffers) at ``inputs`` (each a contiguous float64 array)."""
        arg = self._arg
        for i, x in enumerate(inputs):
            arg[i] = x.ctypes.data
        if self._fn(arg, self._res, self._iw_p, self._w_p, 0):
            raise RuntimeError("a compiled energy function reported an error")
        return self.outputs

    def rows(self, *inputs: np.ndarray) -> list[np.ndarray]:
        """The outputs (new arrays, (N, size_i)) at N rows of inputs, in one C call.

        Each input is an (N, size_i) array (converted to C-contiguous float64): row j holds
        that input's dense column-major data at point j.
        """
        X = [np.ascontiguousarray(np.reshape(x, (len(x), -1)), dtype=float) for x in inputs]
        N = len(X[0]) if X else 0
        if [x.shape for x in X] != [(N, s) for s in self._sizes_in]:
            raise ValueError(f"rows: inputs of shapes {[x.shape for x in X]}; expected "
                             f"(N, size) with sizes {self._sizes_in}")
        out = [np.zeros((N, s)) for s in self._sizes_out]
        arg = (ctypes.c_void_p * max(1, len(X)))(*(x.ctypes.data for x in X))
        res = (ctypes.c_void_p * max(1, len(out)))(*(o.ctypes.data for o in out))
        if N and self._rows(N, arg, res):
            raise RuntimeError("a compiled energy function reported an error")
        return out


def expression_hash(functions: dict[str, ca.Function], cc: str | None) -> str:
    """A hash of the functions' expressions, CasADi's version and the compiler command."""
    h = hashlib.sha256(f"{ca.__version__}|{cc}|{' '.join(CFLAGS)}|{ROWS_VERSION}".encode())
    for name in sorted(functions):
        h.update(name.encode())
        h.update(functions[name].serialize().encode())
    return h.hexdigest()[:20]


def _renamed(f: ca.Function, name: str) -> ca.Function:
    """``f`` (an SX function) under another name: the symbol its C gets."""
    args = f.sx_in()
    return ca.Function(name, args, f.call(args), f.name_in(), f.name_out())


def _rows_c(symbol: str, f: ca.Function) -> str:
    """The C of ``symbol_rows`` (:data:`ROWS_C`) for the generated ``symbol`` of ``f``."""
    point = "".join(f"    a[{i}] = arg[{i}] + j * {f.numel_in(i)};\n" for i in range(f.n_in()))
    point += "".join(f"    r[{i}] = res[{i}] + j * {f.numel_out(i)};\n"
                     for i in range(f.n_out()))
    return ROWS_C.format(f=symbol, sz_arg=max(1, f.sz_arg(), f.n_in()),
                         sz_res=max(1, f.sz_res(), f.n_out()), sz_iw=max(1, f.sz_iw()),
                         sz_w=max(1, f.sz_w()), point=point)


def _build(functions: dict[str, ca.Function], stem: str, cc: str, folder: Path) -> Path:
    """Generate and compile the C of ``functions`` into ``folder/stem.so`` (atomically)."""
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{stem}.so"
    with tempfile.TemporaryDirectory(dir=folder, prefix=f".{stem}-") as tmp:
        gen = ca.CodeGenerator(f"{stem}.c", {"with_header": False})
        for name, f in functions.items():
            gen.add(_renamed(f, f"{stem}_{name}"))
        gen.generate(tmp + os.sep)
        with open(Path(tmp) / f"{stem}.c", "a") as c_file:
            for name, f in functions.items():
                c_file.write(_rows_c(f"{stem}_{name}", f))
        so = Path(tmp) / f"{stem}.so"
        subprocess.run([cc, *CFLAGS, "-o", str(so), str(Path(tmp) / f"{stem}.c")],
                       check=True, capture_output=True, timeout=COMPILE_TIMEOUT_S)
        os.replace(so, target)
    return target


def _check_whole(path: Path) -> None:
    """Raise OSError unless ``path`` is a whole 64-bit ELF file (not truncated, not garbage).

    dlopen maps a truncated library's segments past the end of the file and the process dies
    of SIGBUS when they are touched, so a cut cache file must be caught before it is loaded:
    its headers name where its program segments and section table end. A fifo or a device
    in its place is refused too (opening a fifo blocks until someone writes to it).
    """
    if not stat.S_ISREG(os.stat(path).st_mode):  # a fifo would block open() (and dlopen)
        raise OSError(f"{path} is not a regular file")
    with open(path, "rb") as f:
        head = f.read(64)
        size = os.fstat(f.fileno()).st_size
        if len(head) < 64 or head[:4] != b"\x7fELF" or head[4] != 2 or head[5] not in (1, 2):
            raise OSError(f"{path} is not a 64-bit ELF shared library")
        order = "little" if head[5] == 1 else "big"

        def num(a: int, n: int) -> int:
            return int.from_bytes(head[a:a + n], order)

        phoff, shoff = num(32, 8), num(40, 8)
        phentsize, phnum, shentsize, shnum = num(54, 2), num(56, 2), num(58, 2), num(60, 2)
        end = max(phoff + phnum * phentsize, shoff + shnum * shentsize)
        if end <= size and phentsize >= 56:
            f.seek(phoff)
            table = f.read(phnum * phentsize)
            for k in range(phnum):
                ph = table[k * phentsize:(k + 1) * phentsize]
                offset = int.from_bytes(ph[8:16], order)
                filesz = int.from_bytes(ph[32:40], order)
                end = max(end, offset + filesz)
    if end > size:
        raise OSError(f"{path} is cut short: {size} bytes, its headers need {end}")


def _load(functions: dict[str, ca.Function], stem: str, path: Path
          ) -> tuple[dict[str, Any], ctypes.CDLL]:
    """The compiled functions of the library at ``path`` (CasADi's and ctypes' handles)."""
    _check_whole(path)
    loaded = {name: ca.external(f"{stem}_{name}", str(path)) for name in functions}
    lib = ctypes.CDLL(str(path))
    if lib[f"{stem}_casadi_int_size"]() != 8:  # DirectCall passes 64-bit work sizes
        raise OSError(f"{path} was built with a casadi_int of another size")
    return loaded, lib


def evaluator(functions: dict[str, ca.Function], folder: str = "energy") -> Evaluator:
    """The ``functions`` compiled to C (cached by the hash of their expressions), or interpreted.

    Parameters
    ----------
    functions : dict of str to casadi.Function
        SX functions (names: identifiers).
    folder : str, optional
        The cache's sub-folder under :func:`cache_root` (``"energy"``: the energy terms';
        ``"dynamics"``: :mod:`coopreach.codegen`'s).

    Returns
    -------
    Evaluator
        Same names; its ``backend`` and ``note`` say which evaluation it is and why.
    """
    cc = compiler()
    key = expression_hash(functions, cc)
    if key in _LOADED:
        return _LOADED[key]
    if cc is None:
        why = ("COOPREACH_ENERGY_C=0" if os.environ.get("COOPREACH_ENERGY_C") == "0"
               else f"no C compiler ({os.environ.get('CC') or 'cc'} is not on PATH)")
        out = Evaluator(dict(functions), "interpreter", f"CasADi interpreter: {why}")
        _LOADED[key] = out
        return out
    stem = f"cr_{key}"
    where = cache_root() / folder
    path = where / f"{stem}.so"
    t0 = time.perf_counter()
    compiled_now = False
    try:
        try:
            if not path.exists():
                _build(functions, stem, cc, where)
                compiled_now = True
            loaded, lib = _load(functions, stem, path)
        except (OSError, RuntimeError) as exc:
            if compiled_now:
                raise
            # a cached library that does not load (truncated, damaged, another build):
            # set it aside and build it again, once
            log.warning("compiled cache %s does not load (%s); rebuilding it", path,
                        str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
            path.unlink(missing_ok=True)
            _build(functions, stem, cc, where)
            compiled_now = True
            loaded, lib = _load(functions, stem, path)
        direct = {name: DirectCall(lib, f"{stem}_{name}", f) for name, f in functions.items()}
    except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
        detail = getattr(exc, "stderr", b"") or str(exc).encode()
        first = detail.decode(errors="replace").strip().splitlines()[:1]
        out = Evaluator(dict(functions), "interpreter",
                        f"CasADi interpreter: compiling with {cc} failed ({' '.join(first)})")
        _LOADED[key] = out
        return out
    spent = time.perf_counter() - t0 if compiled_now else 0.0
    out = Evaluator(loaded, "C", f"compiled C {path}", spent, path, direct)
    _LOADED[key] = out
    return out
