"""A researcher's own terms: loading ``FILE.py:CLASS``, building, typing fields, adding them.

What ``coopreach run --term`` (:mod:`coopreach.cli.user_terms`) and sweep descriptions
(``[sweep] terms``, :mod:`coopreach.sweep`) share. :func:`load_term_class` imports ``CLASS``
from a Python file (or ``module:CLASS`` from an installed module); :func:`default_term`
builds it for a system by its ``example(system)`` classmethod when it defines one, else
``CLASS()``; :func:`typed_field` types a value (as TOML read it) like the field's current
value; :func:`replace_fields` replaces fields; :func:`with_terms` adds the terms to a
scenario's loop (:class:`ScenarioWithTerms`).

Every mistake raises the exception class given as ``error`` (the command line's
:class:`~coopreach.exceptions.UsageError` by default, a sweep's
:class:`~coopreach.exceptions.SweepError`), its message prefixed by ``where`` (``--term``,
``[sweep] terms``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.util
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import CoopreachError, UsageError
from ..files.strict_json import shown
from ..terms import Term
from .registry import Scenario
from .settings import check_number

if TYPE_CHECKING:
    from ..closed_loop import ClosedLoop
    from ..system.dual_arm import DualArm

__all__ = ["ScenarioWithTerms", "default_term", "is_file_spec", "jsonable", "load_term_class",
           "replace_fields", "term_fields", "term_fields_of_class", "typed_field",
           "with_terms"]


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def is_file_spec(where: str) -> bool:
    """Whether the part before ``:CLASS`` names a file (``.py`` or a path), not a module."""
    return where.endswith(".py") or "/" in where or "\\" in where


def _import_file(path: Path, where: str, error: type[CoopreachError]) -> Any:
    """The module of the Python file ``path`` (imported once per path and process)."""
    digest = hashlib.sha256(str(path).encode()).hexdigest()[:12]
    name = f"coopreach_user_terms.{path.stem}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise error(f"{where}: cannot import {str(path)!r} as Python; give a .py file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses resolve the module's annotations through it
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise error(f"{where}: importing {str(path)!r} raised {_first_line(exc)}; fix "
                    "the file (run it with python to see the traceback)") from None
    return module


def load_term_class(spec: str, where: str = "--term", error: type[CoopreachError] = UsageError,
                    root: Path | None = None) -> type[Term]:
    """The class of ``"FILE.py:CLASS"`` or ``"module:CLASS"``.

    Parameters
    ----------
    spec : str
        ``FILE.py:CLASS`` (a path, relative to ``root`` or else the working folder) or
        ``module:CLASS``.
    where : str
        Where it was given, the messages' prefix (``--term``, ``[sweep] terms``).
    error : type
        The exception raised on a mistake.
    root : Path, optional
        Folder a relative file path is read from (a sweep description's own folder).

    Raises
    ------
    error
        Not of the form ``FILE.py:CLASS``; no such file; the import raises; no such class;
        the class is not a subclass of :class:`~coopreach.terms.Term`.
    """
    module_of, colon, cls_name = str(spec).rpartition(":")
    if not colon or not module_of or not cls_name.isidentifier():
        raise error(f"{where} {shown(spec)} is not of the form FILE.py:CLASS or "
                    "module:CLASS, e.g. my_terms.py:HardeningSpring")
    if is_file_spec(module_of):
        path = Path(module_of).expanduser()
        if root is not None and not path.is_absolute():
            path = root / path
        path = path.resolve()
        if not path.is_file():
            raise error(f"{where}: no file {module_of!r} (from {shown(spec)}); give the path "
                        "of the Python file that defines the term")
        module = _import_file(path, where, error)
    else:
        try:
            module = importlib.import_module(module_of)
        except Exception as exc:
            raise error(f"{where}: importing module {module_of!r} raised {_first_line(exc)}; "
                        "give FILE.py:CLASS or an installed module") from None
    found = getattr(module, cls_name, None)
    terms = sorted(n for n, v in vars(module).items() if isinstance(v, type)
                   and issubclass(v, Term) and v.__module__ == module.__name__)
    if found is None:
        raise error(f"{where}: {module_of!r} defines no {cls_name!r}; its terms: "
                    f"{', '.join(terms) or 'none'}")
    if not (isinstance(found, type) and issubclass(found, Term)):
        raise error(f"{where}: {module_of}:{cls_name} is a {type(found).__name__}, not a "
                    "subclass of coopreach.terms.Term; its terms: "
                    f"{', '.join(terms) or 'none'}")
    return found


def term_fields(term: Any) -> dict[str, Any]:
    """``{field: value}`` of a term instance (a dataclass), or ``{}``."""
    if not dataclasses.is_dataclass(term):
        return {}
    return {f.name: getattr(term, f.name) for f in dataclasses.fields(term) if f.init}


def typed_field(current: Any, value: Any, where: str,
                error: type[CoopreachError] = UsageError) -> Any:
    """``value`` (as TOML read it) typed like the field's ``current`` value.

    A bool, an integer, a number, a string, or an array, tuple or list of numbers (one number
    fills every entry); a square matrix field (n, n) follows the gains' convention of
    ``--set Kp=…``: a number k is k I, n numbers are the diagonal, n² numbers the whole
    matrix. Any other field takes ``value`` as it is. ``where`` names the setting in the
    message (``--set K.k=x``, ``[grid] K.k``).
    """
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise error(f"{where} must be true or false; received {shown(value)}")
        return value
    if isinstance(current, int | np.integer):
        if isinstance(value, bool) or not isinstance(value, int):
            raise error(f"{where} must be an integer; received {shown(value)}")
        return value
    if isinstance(current, float | np.floating):
        return _number(value, where, error)
    if isinstance(current, str):
        if not isinstance(value, str):
            raise error(f"{where} must be a string; received {shown(value)}")
        return value
    shape = np.shape(current) if isinstance(current, np.ndarray | tuple | list) else ()
    if len(shape) == 2 and shape[0] == shape[1] > 1:  # a gain matrix: k I, a diagonal, or all
        flat = value if isinstance(value, list) else [value]
        numbers = np.array([_number(v, where, error)
                            for v in np.ravel(np.array(flat, dtype=object))])
        n = shape[0]
        if numbers.size == 1:
            matrix = numbers[0] * np.eye(n)
        elif numbers.size == n:
            matrix = np.diag(numbers)
        elif numbers.size == n * n:
            matrix = numbers.reshape(n, n)
        else:
            raise error(f"{where} is an ({n}, {n}) matrix: give a number k (k I), {n} numbers "
                        f"(the diagonal) or {n * n} (the matrix); received {numbers.size}")
        if isinstance(current, np.ndarray):
            return matrix
        return type(current)(matrix.tolist())
    if isinstance(current, np.ndarray | tuple | list):
        size = int(np.size(current))
        flat = value if isinstance(value, list) else [value]
        numbers = np.array([_number(v, where, error)
                            for v in np.ravel(np.array(flat, dtype=object))])
        if numbers.size != size and not (numbers.size == 1 and size > 0):
            raise error(f"{where} needs {size} numbers (shape {np.shape(current)}); "
                        f"received {numbers.size}")
        if numbers.size == 1 and size > 1:
            numbers = np.full(size, numbers[0])
        if isinstance(current, np.ndarray):
            return numbers.reshape(current.shape)
        return type(current)(numbers.tolist())
    return value


def _number(value: Any, where: str, error: type[CoopreachError]) -> float:
    try:
        return check_number(where.split("=")[0], value, where)
    except CoopreachError as exc:
        raise error(str(exc)) from None


def default_term(cls: type[Term], system: DualArm, where: str = "--term",
                 error: type[CoopreachError] = UsageError) -> Term:
    """``cls`` built for ``system``: ``cls.example(system)`` if it defines one, else ``cls()``."""
    name = cls.__name__
    try:
        if cls.example.__func__ is not Term.example.__func__:  # type: ignore[attr-defined]
            return cls.example(system)
        return cls()
    except (CoopreachError, TypeError, ValueError) as exc:
        how = "example(system)" if "example" in vars(cls) else f"{name}()"
        raise error(f"{where} {name}: building it by {how} raised {_first_line(exc)}; "
                    "give the class defaults or an example(system) classmethod") from None


def check_field(term: Term, field: str, where: str,
                error: type[CoopreachError] = UsageError) -> Any:
    """The current value of ``term``'s field ``field``; ``error`` listing the fields if none."""
    fields = term_fields(term)
    if field not in fields:
        name = type(term).__name__
        raise error(f"{name} has no field {field!r} ({where}); its fields: "
                    f"{', '.join(fields) or 'none'}")
    return fields[field]


def replace_fields(term: Term, replaced: dict[str, Any], where: str = "--term",
                   error: type[CoopreachError] = UsageError) -> Term:
    """``term`` with the fields of ``replaced`` (already typed) replaced."""
    if not replaced:
        return term
    try:
        return dataclasses.replace(term, **replaced)  # type: ignore[type-var]
    except (CoopreachError, TypeError, ValueError) as exc:
        raise error(f"{where} {type(term).__name__} with {', '.join(replaced)} replaced: "
                    f"{_first_line(exc)}") from None


@dataclass(frozen=True, eq=False)
class ScenarioWithTerms(Scenario):
    """A scenario whose loop has the user's terms added after its own.

    Attributes
    ----------
    extra_terms : tuple of Term
        Added by :meth:`ClosedLoop.with_terms <coopreach.ClosedLoop.with_terms>`.
    """

    extra_terms: tuple[Term, ...] = ()

    def closed_loop(self, coupling: str | None = None, enforce_theorem: bool = True
                    ) -> ClosedLoop:
        """The scenario's loop with :attr:`extra_terms` added."""
        loop = super().closed_loop(coupling, enforce_theorem)
        if not self.extra_terms:
            return loop
        return loop.with_terms(*self.extra_terms, enforce_theorem=enforce_theorem)

    def label(self, coupling: str | None = None) -> str:
        """The run's coupling label with the user's terms (``none+spring_damper_coupling``).

        Reports, plots and the run folder name them as they name a built-in coupling.
        """
        base = coupling or self.default_coupling
        return "+".join([base, *(t.kind or type(t).__name__ for t in self.extra_terms)])

    def run_info(self, coupling: str | None = None) -> dict[str, Any]:
        """:meth:`Scenario.run_info` with the label naming the user's terms."""
        return {**super().run_info(coupling), "coupling_label": self.label(coupling)}


def with_terms(sc: Scenario, terms: Sequence[Term]) -> ScenarioWithTerms:
    """``sc`` with ``terms`` added to its loop."""
    values = {f.name: getattr(sc, f.name) for f in dataclasses.fields(sc) if f.init}
    values["extra_terms"] = tuple(terms)
    return ScenarioWithTerms(**values)


def jsonable(value: Any) -> Any:
    """A field's value for ``Trajectory.info`` or a sweep file (arrays and tuples as lists)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple | list):
        return [jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value if isinstance(value, int | float | str | bool) or value is None else repr(value)


def term_fields_of_class(cls: type) -> list[str]:
    """The init fields of a term class with their units and defaults, in order.

    ``Kd [N·m·s/rad]``, ``k1 [N·m/rad]=20.0``: the unit is the ``[…]`` of the field's entry
    in the class's (or a base class's) numpy docstring, where it states exactly one.
    """
    if not dataclasses.is_dataclass(cls):
        return []
    units = field_units(cls)
    out = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        name = f"{f.name} [{units[f.name]}]" if f.name in units else f.name
        default = f.default if f.default is not dataclasses.MISSING else None
        out.append(name if default is None else f"{name}={default!r}")
    return out


_ENTRY = re.compile(r"^(\s*)([A-Za-z_][\w, ]*?)\s:\s.*$")
_UNIT = re.compile(r"\[([^\]]+)\]")


def field_units(cls: type) -> dict[str, str]:
    """Field name -> unit, read from the numpy docstrings of ``cls`` and its bases.

    An entry ``K_left, K_right : ndarray`` followed by its indented description; the unit
    is its one bracketed text (an entry stating two units, or none, gives none).
    """
    units: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        lines = (klass.__doc__ or "").splitlines()
        for k, line in enumerate(lines):
            m = _ENTRY.match(line)
            if not m:
                continue
            indent = len(m.group(1))
            text = [line]
            for nxt in lines[k + 1:]:
                if nxt.strip() and len(nxt) - len(nxt.lstrip()) <= indent:
                    break
                text.append(nxt)
            found = set(_UNIT.findall(" ".join(text)))
            if len(found) == 1:  # two units in one entry ("[N·m/rad] or [N·m·s/rad]"): none
                unit = found.pop()
                for name in m.group(2).split(","):
                    units[name.strip()] = unit
    return units
