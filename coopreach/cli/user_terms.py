"""A researcher's own terms on the command line: ``--term FILE.py:CLASS`` and ``list --terms``.

``coopreach run|view NAME --term FILE.py:CLASS [--term ...] [--set CLASS.FIELD=VALUE]``
imports ``CLASS`` from the file (or ``module:CLASS`` from an installed module), builds it for
the run's system by its ``example(system)`` classmethod when it defines one, else ``CLASS()``,
replaces the fields ``--set`` names (each value read as TOML and typed as the field's current
value), and adds it to the scenario's loop (:meth:`ClosedLoop.with_terms
<coopreach.ClosedLoop.with_terms>`: a coupling term crosses the scenario's delayed channel).
``--coupling none`` with ``--term`` runs the user's coupling alone.

Every mistake (a missing file, an import that raises, a class that is not a
:class:`~coopreach.terms.Term`, an unknown field, a value of the wrong type) is a
:class:`~coopreach.exceptions.UsageError`: one line, exit 2, nothing written.

Installed packages offer terms through the entry-point group :data:`ENTRY_POINT_GROUP`
(``name = "package.module:Class"``); ``coopreach list --terms`` lists them with the built-in
ones and their fields.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.util
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import CoopreachError, UsageError
from ..files.strict_json import cut, shown
from ..scenarios import Scenario
from ..scenarios.settings import check_number, parse_value
from ..terms import Term

if TYPE_CHECKING:
    from ..closed_loop import ClosedLoop
    from ..system.dual_arm import DualArm

ENTRY_POINT_GROUP = "coopreach.terms"
"""The entry-point group under which installed packages offer terms."""


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def _import_file(path: Path) -> Any:
    """The module of the Python file ``path`` (imported once per path and process)."""
    digest = hashlib.sha256(str(path).encode()).hexdigest()[:12]
    name = f"coopreach_user_terms.{path.stem}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise UsageError(f"--term: cannot import {str(path)!r} as Python; give a .py file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses resolve the module's annotations through it
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise UsageError(f"--term: importing {str(path)!r} raised {_first_line(exc)}; fix "
                         "the file (run it with python to see the traceback)") from None
    return module


def load_term_class(spec: str) -> type[Term]:
    """The class of ``"FILE.py:CLASS"`` or ``"module:CLASS"``; :class:`UsageError` if bad."""
    where, colon, cls_name = spec.rpartition(":")
    if not colon or not where or not cls_name.isidentifier():
        raise UsageError(f"--term {shown(spec)} is not of the form FILE.py:CLASS or "
                         "module:CLASS, e.g. --term my_terms.py:HardeningSpring")
    if where.endswith(".py") or "/" in where or "\\" in where:
        path = Path(where).expanduser().resolve()
        if not path.is_file():
            raise UsageError(f"--term: no file {where!r} (from {shown(spec)}); give the path "
                             "of the Python file that defines the term")
        module = _import_file(path)
    else:
        try:
            module = importlib.import_module(where)
        except Exception as exc:
            raise UsageError(f"--term: importing module {where!r} raised {_first_line(exc)}; "
                             "give FILE.py:CLASS or an installed module") from None
    found = getattr(module, cls_name, None)
    terms = sorted(n for n, v in vars(module).items() if isinstance(v, type)
                   and issubclass(v, Term) and v.__module__ == module.__name__)
    if found is None:
        raise UsageError(f"--term: {where!r} defines no {cls_name!r}; its terms: "
                         f"{', '.join(terms) or 'none'}")
    if not (isinstance(found, type) and issubclass(found, Term)):
        raise UsageError(f"--term: {where}:{cls_name} is a {type(found).__name__}, not a "
                         "subclass of coopreach.terms.Term; its terms: "
                         f"{', '.join(terms) or 'none'}")
    return found


def term_fields(term: Any) -> dict[str, Any]:
    """``{field: value}`` of a term instance (a dataclass), or ``{}``."""
    if not dataclasses.is_dataclass(term):
        return {}
    return {f.name: getattr(term, f.name) for f in dataclasses.fields(term) if f.init}


def _typed(current: Any, value: Any, where: str) -> Any:
    """``value`` (as TOML read it) typed like the field's ``current`` value."""
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise UsageError(f"{where} must be true or false; received {shown(value)}")
        return value
    if isinstance(current, int | np.integer):
        if isinstance(value, bool) or not isinstance(value, int):
            raise UsageError(f"{where} must be an integer; received {shown(value)}")
        return value
    if isinstance(current, float | np.floating):
        return _number(value, where)
    if isinstance(current, str):
        if not isinstance(value, str):
            raise UsageError(f"{where} must be a string; received {shown(value)}")
        return value
    if isinstance(current, np.ndarray | tuple | list):
        size = int(np.size(current))
        flat = value if isinstance(value, list) else [value]
        numbers = np.array([_number(v, where) for v in np.ravel(np.array(flat, dtype=object))])
        if numbers.size != size and not (numbers.size == 1 and size > 0):
            raise UsageError(f"{where} needs {size} numbers (shape {np.shape(current)}); "
                             f"received {numbers.size}")
        if numbers.size == 1 and size > 1:
            numbers = np.full(size, numbers[0])
        if isinstance(current, np.ndarray):
            return numbers.reshape(current.shape)
        return type(current)(numbers.tolist())
    return value


def _number(value: Any, where: str) -> float:
    try:
        return check_number(where.split("=")[0], value, where)
    except CoopreachError as exc:
        raise UsageError(str(exc)) from None


def build_term(cls: type[Term], system: DualArm, assignments: dict[str, str]) -> Term:
    """``cls`` built for ``system`` (``example(system)`` or ``cls()``), fields replaced.

    ``assignments`` maps field names to their ``--set`` texts.
    """
    name = cls.__name__
    try:
        if cls.example.__func__ is not Term.example.__func__:  # type: ignore[attr-defined]
            term = cls.example(system)
        else:
            term = cls()
    except (CoopreachError, TypeError, ValueError) as exc:
        how = "example(system)" if "example" in vars(cls) else f"{name}()"
        raise UsageError(f"--term {name}: building it by {how} raised {_first_line(exc)}; "
                         "give the class defaults or an example(system) classmethod") from None
    fields = term_fields(term)
    replaced: dict[str, Any] = {}
    for field, text in assignments.items():
        where = f"--set {name}.{field}={cut(text)}"
        if field not in fields:
            raise UsageError(f"{name} has no field {field!r} ({where}); its fields: "
                             f"{', '.join(fields) or 'none'}")
        replaced[field] = _typed(fields[field], parse_value(text, where), where)
    if replaced:
        try:
            term = dataclasses.replace(term, **replaced)  # type: ignore[type-var]
        except (CoopreachError, TypeError, ValueError) as exc:
            raise UsageError(f"--term {name} with {', '.join(replaced)} replaced: "
                             f"{_first_line(exc)}") from None
    return term


def split_settings(texts: Sequence[str], classes: Sequence[type[Term]]
                   ) -> tuple[list[str], dict[str, dict[str, str]]]:
    """The ``--set`` texts of the scenario, and ``{class: {field: text}}`` of the terms.

    A name ``A.B`` is a term's field; ``A`` must be the name of a ``--term`` class.
    """
    names = {c.__name__ for c in classes}
    scenario: list[str] = []
    fields: dict[str, dict[str, str]] = {n: {} for n in names}
    for text in texts:
        name, eq, raw = text.partition("=")
        owner, dot, field = name.strip().partition(".")
        if not (eq and dot):
            scenario.append(text)
            continue
        if owner not in names:
            raise UsageError(f"--set {cut(text)}: {owner!r} is not a --term class"
                             f" (given: {', '.join(sorted(names)) or 'none'}); add "
                             f"--term FILE.py:{owner}")
        if field in fields[owner]:
            raise UsageError(f"{owner}.{field} is set twice; give it once")
        fields[owner][field] = raw.strip()
    return scenario, fields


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


def with_terms(sc: Scenario, terms: Sequence[Term]) -> ScenarioWithTerms:
    """``sc`` with ``terms`` added to its loop."""
    values = {f.name: getattr(sc, f.name) for f in dataclasses.fields(sc) if f.init}
    values["extra_terms"] = tuple(terms)
    return ScenarioWithTerms(**values)


def jsonable(value: Any) -> Any:
    """A field's value for ``Trajectory.info`` (arrays and tuples as lists)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple | list):
        return [jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value if isinstance(value, int | float | str | bool) or value is None else repr(value)


def installed_terms() -> list[tuple[str, str]]:
    """``(name, "module:Class")`` of the terms installed packages offer."""
    from importlib.metadata import entry_points

    return sorted((ep.name, ep.value) for ep in entry_points(group=ENTRY_POINT_GROUP))


def term_lines() -> list[str]:
    """The lines of ``coopreach list --terms``: built-in kinds, then installed terms."""
    from ..terms import term_class, term_kinds

    lines = ["built-in terms (kind: class(fields)):"]
    for kind in term_kinds():
        cls = term_class(kind)
        fields = term_fields_of_class(cls)
        lines.append(f"  {kind:28s} {cls.__name__}({', '.join(fields)})")
    installed = installed_terms()
    lines.append(f"installed terms (entry points {ENTRY_POINT_GROUP!r}; use --term "
                 "module:Class):" + ("" if installed else " none"))
    for name, value in installed:
        try:
            cls = load_term_class(value)
            fields = term_fields_of_class(cls)
            lines.append(f"  {name:28s} {value} ({', '.join(fields)})")
        except UsageError as exc:
            lines.append(f"  {name:28s} {value} (cannot load: {exc})")
    return lines


def term_fields_of_class(cls: type) -> list[str]:
    """The init fields of a term class with their defaults (``k1=20.0``), in order."""
    if not dataclasses.is_dataclass(cls):
        return []
    out = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        default = f.default if f.default is not dataclasses.MISSING else None
        out.append(f.name if default is None else f"{f.name}={default!r}")
    return out
