"""Sphinx directives for tables the guide reads from the project, not copied by hand.

``benchmark-table`` draws a table from a benchmark record file in ``benchmarks/``;
``settings-table`` lists the names ``--set`` and sweep files take
(:data:`coopreach.scenarios.settings.PARAMETERS` and ``RUN_SETTINGS``).

``benchmarks/run.py --json FILE`` writes a list of records, one per measured option
(``workload``, ``option``, ``integrator``, ``us_per_step``, ``ratio_to_baseline``, ...). The
performance page shows them through this directive, so its numbers are the files' numbers,
never copied by hand::

    .. benchmark-table:: results-2026-12-16-late.json
       :workloads: W1, W2
       :columns: workload, option, integrator, us_per_step, ratio_to_baseline

``:workloads:`` keeps the records of those workloads (in the file's order; default: all);
``:columns:`` names the record keys to show (a record without a key shows an empty cell).
Numbers print with 3 significant digits. A file or a key that does not
exist is a build error, and the build runs with warnings as errors (``tests/test_docs.py``).
"""

from __future__ import annotations

import json
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import Directive, directives
from docutils.statemachine import StringList

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
"""Where the record files are."""

HEADERS = {
    "workload": "workload", "option": "option", "integrator": "integrator",
    "us_per_step": "µs / step", "whole_run_s": "whole run [s]", "peak_mib": "peak [MiB]",
    "ratio_to_baseline": "ratio to baseline", "compiled_over_floor": "over the C++ floor",
    "compiled_over_python": "compiled / Python", "runs_per_s": "runs / s", "notes": "notes",
    "worker_s_per_run": "worker s / run", "backend": "backend",
}
"""Column titles of the record keys (a key not listed is shown as it is)."""


def escape(text: str) -> str:
    """``text`` as plain reStructuredText: the markup characters backslash-escaped."""
    return "".join("\\" + c if c in "\\|*`_<>[]" else c for c in text)


def records(name: str) -> list[dict]:
    """The records of ``benchmarks/NAME`` (a JSON list of objects)."""
    path = BENCHMARKS / name
    if not path.is_file():
        raise FileNotFoundError(f"benchmark-table: no file {path}")
    data = json.loads(path.read_text())
    if not isinstance(data, list) or not all(isinstance(r, dict) for r in data):
        raise ValueError(f"benchmark-table: {path} is not a list of records")
    return data


def cell(value: object) -> str:
    """One table cell: numbers to 3 significant digits, anything else as text."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.3g}"
    if isinstance(value, list):
        return ", ".join(map(str, value)) or "none"
    return str(value)


def table_lines(name: str, workloads: list[str] | None, columns: list[str]) -> list[str]:
    """The reStructuredText lines of a list-table of ``name``'s records."""
    rows = [r for r in records(name) if workloads is None or r.get("workload") in workloads]
    if not rows:
        raise ValueError(f"benchmark-table: {name} has no record of workloads {workloads}")
    unknown = [c for c in columns if not any(c in r for r in rows)]
    if unknown:
        raise KeyError(f"benchmark-table: {name} has no key {unknown} in the chosen records")
    lines = [f".. list-table:: ``benchmarks/{name}`` ({len(rows)} records)",
             "   :header-rows: 1", ""]
    for row in [None, *rows]:
        for j, col in enumerate(columns):
            text = HEADERS.get(col, col) if row is None else cell(row.get(col))
            lines.append(f"   {'* -' if j == 0 else '  -'} {text.replace('*', '×')}")
    return lines


class BenchmarkTable(Directive):
    """``.. benchmark-table:: FILE.json`` with ``:workloads:`` and ``:columns:``."""

    required_arguments = 1
    option_spec = {"workloads": directives.unchanged, "columns": directives.unchanged_required}

    def run(self) -> list[nodes.Node]:
        """Parse the generated list-table in place."""
        split = [s.strip() for s in self.options.get("workloads", "").split(",") if s.strip()]
        columns = [s.strip() for s in self.options["columns"].split(",") if s.strip()]
        try:
            lines = table_lines(self.arguments[0], split or None, columns)
        except (OSError, ValueError, KeyError) as exc:
            raise self.error(str(exc)) from None
        env = self.state.document.settings.env
        env.note_dependency(str(BENCHMARKS / self.arguments[0]))
        node = nodes.container()
        self.state.nested_parse(StringList(lines, source=self.arguments[0]), self.content_offset,
                                node)
        return node.children


class SettingsTable(Directive):
    """``.. settings-table:: parameters`` (or ``run``): the settable names and their meaning."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        """Parse a list-table of the names and meanings, in their documented order."""
        from coopreach.scenarios import settings

        tables = {"parameters": settings.PARAMETERS, "run": settings.RUN_SETTINGS}
        if self.arguments[0] not in tables:
            raise self.error(f"settings-table: {self.arguments[0]!r} is not one of "
                             f"{sorted(tables)}")
        lines = [".. list-table::", "   :header-rows: 1", "   :widths: 1 4", "",
                 "   * - name", "     - sets"]
        for name, meaning in tables[self.arguments[0]].items():
            lines += [f"   * - ``{name}``", f"     - {escape(meaning)}"]
        node = nodes.container()
        self.state.nested_parse(StringList(lines, source="settings"), self.content_offset,
                                node)
        return node.children


def setup(app):
    """Register the directives."""
    app.add_directive("benchmark-table", BenchmarkTable)
    app.add_directive("settings-table", SettingsTable)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
