r"""CasADi functions as compiled C: generated once, compiled at first use, cached on disk.

:func:`evaluator` takes named CasADi functions and returns an :class:`Evaluator` holding
the same functions loaded from a shared library built from their generated C
(``Function.generate`` through a :class:`casadi.CodeGenerator`, then the system C compiler,
``cc -O3 -shared -fPIC``, then :func:`casadi.external`). The library is kept at
``$XDG_CACHE_HOME/coopreach/energy/cr_<hash>.so`` (``~/.cache/coopreach`` when
``XDG_CACHE_HOME`` is unset), the hash being that of the expressions, CasADi's version and the
compiler command: a second process, or a second term with the same expressions, loads it
without compiling.

Without a compiler (none on ``PATH``, ``CC`` naming none, a failed compilation, or
``COOPREACH_ENERGY_C=0``) the evaluator keeps CasADi's interpreted functions and says why in
:attr:`Evaluator.note`; the values are the same to round-off.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca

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
    except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
        detail = getattr(exc, "stderr", b"") or str(exc).encode()
        first = detail.decode(errors="replace").strip().splitlines()[:1]
        out = Evaluator(dict(functions), "interpreter",
                        f"CasADi interpreter: compiling with {cc} failed ({' '.join(first)})")
        _LOADED[key] = out
        return out
    spent = time.perf_counter() - t0 if compiled_now else 0.0
    out = Evaluator(loaded, "C", f"compiled C {path}", spent, path)
    _LOADED[key] = out
    return out
