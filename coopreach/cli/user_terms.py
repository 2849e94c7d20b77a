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
ones and their fields. Loading, building and typing are
:mod:`coopreach.scenarios.user_terms`, which sweep descriptions use too.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from ..exceptions import UsageError
from ..files.strict_json import cut
from ..scenarios.settings import parse_value
from ..scenarios.user_terms import (  # noqa: F401  (the names the command line has used)
    ScenarioWithTerms,
    check_field,
    default_term,
    jsonable,
    load_term_class,
    replace_fields,
    term_fields,
    term_fields_of_class,
    typed_field,
    with_terms,
)
from ..terms import Term

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm

ENTRY_POINT_GROUP = "coopreach.terms"
"""The entry-point group under which installed packages offer terms."""


def build_term(cls: type[Term], system: DualArm, assignments: dict[str, str]) -> Term:
    """``cls`` built for ``system`` (``example(system)`` or ``cls()``), fields replaced.

    ``assignments`` maps field names to their ``--set`` texts (read as TOML, typed like the
    field's current value: :func:`~coopreach.scenarios.user_terms.typed_field`).
    """
    term = default_term(cls, system)
    replaced: dict[str, Any] = {}
    for field, text in assignments.items():
        where = f"--set {cls.__name__}.{field}={cut(text)}"
        current = check_field(term, field, where)
        replaced[field] = typed_field(current, parse_value(text, where), where)
    return replace_fields(term, replaced)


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
