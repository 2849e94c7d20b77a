r"""CasADi functions as compiled C: generated once, compiled at first use, cached on disk.

:func:`evaluator` takes named CasADi functions and returns an :class:`Evaluator` holding
the same functions loaded from a shared library built from their generated C
(``Function.generate`` through a :class:`casadi.CodeGenerator`, then the system C compiler,
``cc -O3 -shared -fPIC``, then :func:`casadi.external`), and each function also as a
:class:`DirectCall` (ctypes, no conversions) for the hot path. The library is kept at
``$XDG_CACHE_HOME/coopreach/energy/cr_<hash>.so`` (``~/.cache/coopreach`` when
``XDG_CACHE_HOME`` is unset), the hash being that of the expressions, CasADi's version and the
compiler command: a second process, or a second term with the same expressions, loads it
without compiling.

Without a compiler (none on ``PATH``, ``CC`` naming none, a failed compilation, or
``COOPREACH_ENERGY_C=0``) the evaluator keeps CasADi's interpreted functions and says why in
:attr:`Evaluator.note`; the values are the same to round-off.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

CFLAGS = ("-O3", "-shared", "-fPIC")
"""How the generated C is compiled."""
COMPILE_TIMEOUT_S = 120.0
"""Longest compilation before falling back to the interpreter [s]."""
_LOADED: dict[str, Evaluator] = {}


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
        self._iw_p, self._w_p = self._iw.ctypes.data, self._w.ctypes.data

    def __call__(self, *inputs: np.ndarray) -> list[np.ndarray]:
        """The outputs (shared buffers) at ``inputs`` (each a contiguous float64 array)."""
        arg = self._arg
        for i, x in enumerate(inputs):
            arg[i] = x.ctypes.data
        if self._fn(arg, self._res, self._iw_p, self._w_p, 0):
            raise RuntimeError("a compiled energy function reported an error")
        return self.outputs


def expression_hash(functions: dict[str, ca.Function], cc: str | None) -> str:
    """A hash of the functions' expressions, CasADi's version and the compiler command."""
    h = hashlib.sha256(f"{ca.__version__}|{cc}|{' '.join(CFLAGS)}".encode())
    for name in sorted(functions):
        h.update(name.encode())
        h.update(functions[name].serialize().encode())
    return h.hexdigest()[:20]


def _renamed(f: ca.Function, name: str) -> ca.Function:
    """``f`` (an SX function) under another name: the symbol its C gets."""
    args = f.sx_in()
    return ca.Function(name, args, f.call(args), f.name_in(), f.name_out())


def _build(functions: dict[str, ca.Function], stem: str, cc: str, folder: Path) -> Path:
    """Generate and compile the C of ``functions`` into ``folder/stem.so`` (atomically)."""
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{stem}.so"
    with tempfile.TemporaryDirectory(dir=folder, prefix=f".{stem}-") as tmp:
        gen = ca.CodeGenerator(f"{stem}.c", {"with_header": False})
        for name, f in functions.items():
            gen.add(_renamed(f, f"{stem}_{name}"))
        gen.generate(tmp + os.sep)
        so = Path(tmp) / f"{stem}.so"
        subprocess.run([cc, *CFLAGS, "-o", str(so), str(Path(tmp) / f"{stem}.c")],
                       check=True, capture_output=True, timeout=COMPILE_TIMEOUT_S)
        os.replace(so, target)
    return target


def evaluator(functions: dict[str, ca.Function]) -> Evaluator:
    """The ``functions`` compiled to C (cached by the hash of their expressions), or interpreted.

    Parameters
    ----------
    functions : dict of str to casadi.Function
        SX functions (names: identifiers).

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
    folder = cache_root() / "energy"
    path = folder / f"{stem}.so"
    t0 = time.perf_counter()
    compiled_now = False
    try:
        if not path.exists():
            _build(functions, stem, cc, folder)
            compiled_now = True
        loaded = {name: ca.external(f"{stem}_{name}", str(path)) for name in functions}
        lib = ctypes.CDLL(str(path))
        if lib[f"{stem}_casadi_int_size"]() != 8:  # DirectCall passes 64-bit work sizes
            raise OSError(f"{path} was built with a casadi_int of another size")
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
