"""The user guide (docs/guide/): its pages are linked, its examples print what it says, and its
results tables list exactly the keys a run writes.

The built-site checks (every guide page built and linked from the index) are in
tests/test_docs.py, which builds the site once; these tests read the sources and run the code.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest
from printed import assert_prints

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
GUIDE = DOCS / "guide"
GUIDE_PAGES = sorted(p.stem for p in GUIDE.glob("*.rst"))
MIN_GUIDE_PAGES = 12
"""The guide's size the project set itself (issue 26): 12 pages besides notebooks and API."""
SIDES = ("left", "right")


def _toctree_entries(page: Path) -> list[str]:
    """Every document listed in the toctrees of ``page``."""
    entries: list[str] = []
    for block in re.findall(r"^\.\. toctree::\n((?:[ \t]+.*\n|\n)+)", page.read_text(), re.M):
        entries += [line.strip() for line in block.splitlines()
                    if line.strip() and not line.strip().startswith(":")]
    return entries


def test_the_guide_has_its_pages_and_the_index_links_each() -> None:
    assert len(GUIDE_PAGES) >= MIN_GUIDE_PAGES, GUIDE_PAGES
    linked = _toctree_entries(DOCS / "index.rst")
    missing = [p for p in GUIDE_PAGES if f"guide/{p}" not in linked]
    assert not missing, f"docs/index.rst does not list {missing}"
    assert "adding_a_term" in linked  # the tutorial sits in the guide's toctree


def test_the_tutorial_shows_the_example_file_whole() -> None:
    """The "Adding a term" tutorial includes examples/custom_coupling.py with no line selection
    (what it prints is checked by tests/test_docs.py::test_tutorial_output_is_what_the_example
    _prints)."""
    page = (DOCS / "adding_a_term.rst").read_text()
    include = re.search(r"^\.\. literalinclude:: \.\./examples/custom_coupling\.py\n"
                        r"((?:   :.*\n)*)", page, re.M)
    assert include, "the tutorial must include examples/custom_coupling.py"
    options = re.findall(r":(\w[\w-]*):", include.group(1))
    assert not set(options) & {"lines", "start-after", "start-at", "end-before", "end-at",
                               "pyobject"}, options


def _named_block(page: Path, name: str) -> str:
    """The body of the ``code-block`` with ``:name: NAME`` in ``page``, dedented."""
    text = page.read_text()
    block = re.search(rf"^\.\. code-block:: \w+\n   :name: {re.escape(name)}\n\n"
                      r"((?:   .*\n|\n)+)", text, re.M)
    assert block, f"{page.name} has no code-block named {name}"
    return "\n".join(line[3:] for line in block.group(1).splitlines()).strip() + "\n"


def test_carrying_example_prints_what_the_guide_says() -> None:
    """docs/guide/carrying.rst's example (a 10 s closed-chain run on the compiled engine,
    about 1 s here) prints its output block (residuals below ROUND_OFF may differ)."""
    page = GUIDE / "carrying.rst"
    code, expected = _named_block(page, "carrying-example"), _named_block(
        page, "carrying-example-output")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(compile(code, "guide-carrying", "exec"), {})
    assert_prints(buf.getvalue(), expected)


# ---- the results tables ----------------------------------------------------------------------
def _documented(section: str) -> set[str]:
    """The keys of the tables under ``section`` in results.rst (``{side}`` expanded)."""
    text = (GUIDE / "results.rst").read_text()
    found = re.search(rf"^{re.escape(section)}\n-+\n(.*?)(?=^\S[^\n]*\n-+\n|\Z)", text,
                      re.M | re.S)
    assert found, f"results.rst has no section {section!r}"
    keys: set[str] = set()
    for cell in re.findall(r"^   \* - (.*)$", found.group(1), re.M):
        for key in re.findall(r"``([^`]+)``", cell):
            keys |= {key.replace("{side}", s) for s in SIDES} if "{side}" in key else {key}
    keys.discard("key")
    return keys


def _other_info_keys() -> set[str]:
    """The keys listed after the info_json tables as "where they apply"."""
    text = (GUIDE / "results.rst").read_text()
    para = re.search(r"^and, where they apply: (.*?)\n\n", text, re.M | re.S)
    assert para
    return set(re.findall(r"``([a-z_]+)``", para.group(1))) - {"saturate"}


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> dict[str, dict]:
    """A short run of each kind, written as the command line writes it (no plots)."""
    from coopreach import scenarios
    from coopreach.carry.results import write_carry_run
    from coopreach.results.run_folder import write_run

    out = tmp_path_factory.mktemp("runs")
    sc = scenarios.get("planar2-shared-base")
    write_run(out / "run", sc.simulate("mirror", t_final=1.0), sc.system, plots=False)
    carry = scenarios.get("planar2-shoulders-carry")
    write_carry_run(out / "carry", carry.simulate(t_final=0.05), carry.name, plots=False)
    delayed = scenarios.get("planar2-shared-base", delay_left=0.02, delay_right=0.02)
    sampled = scenarios.get("planar2-shared-base", rate_hz=1000.0)
    found = {}
    for kind in ("run", "carry"):
        npz = np.load(out / kind / "trajectory.npz")
        found[kind] = {"summary": json.loads((out / kind / "summary.json").read_text()),
                       "npz": set(npz.files),
                       "info": json.loads(str(npz["info_json"])) if "info_json" in npz else {}}
    found["delayed"] = {"info": delayed.simulate("mirror", t_final=0.2).info}
    found["sampled"] = {"info": sampled.simulate("mirror", t_final=0.2).info}
    return found


def test_summary_keys_are_documented_and_written(written) -> None:
    documented = _documented("summary.json of a run")
    got = set(written["run"]["summary"])
    assert (sorted(got - documented), sorted(documented - got)) == ([], [])


def test_trajectory_keys_are_documented_and_written(written) -> None:
    documented = _documented("trajectory.npz of a run")
    got = written["run"]["npz"]
    assert (sorted(got - documented), sorted(documented - got)) == ([], [])


def test_carrying_keys_are_documented_and_written(written) -> None:
    for section, got in (("summary.json of a carrying run", set(written["carry"]["summary"])),
                         ("trajectory.npz of a carrying run", written["carry"]["npz"])):
        documented = _documented(section)
        assert (sorted(got - documented), sorted(documented - got)) == ([], []), section


def test_info_keys_are_documented(written) -> None:
    """A continuous run's record is the table exactly; delayed and sampled runs add only keys
    the page lists (each documented key is written by one of the three)."""
    tables = _documented("The run's record: info_json")
    continuous = set(written["run"]["info"])
    delayed, sampled = set(written["delayed"]["info"]), set(written["sampled"]["info"])
    extra = _other_info_keys()
    assert not (continuous | delayed | sampled) - tables - extra, sorted(
        (continuous | delayed | sampled) - tables - extra)
    assert not tables - (continuous | delayed | sampled), sorted(
        tables - (continuous | delayed | sampled))
    assert {"rtol", "atol", "n_evaluations"} <= continuous - sampled  # as the page says


# ---- the performance page's tables come from benchmarks/ -------------------------------------
def _guide_tables():
    spec = importlib.util.spec_from_file_location("guide_tables",
                                                  DOCS / "_ext" / "guide_tables.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_performance_tables_are_read_from_the_benchmark_files() -> None:
    """Every table directive names a file in benchmarks/, and the rows it draws hold that
    file's numbers (printed to 3 significant digits)."""
    tables = _guide_tables()
    page = (GUIDE / "performance.rst").read_text()
    uses = re.findall(r"^\.\. benchmark-table:: (\S+)\n((?:   :.*\n)*)", page, re.M)
    assert len(uses) >= 6, "the performance page draws its tables from benchmarks/"
    for name, options in uses:
        assert (ROOT / "benchmarks" / name).is_file(), name
        opts = dict(re.findall(r"   :(\w+): (.*)", options))
        workloads = [w.strip() for w in opts.get("workloads", "").split(",") if w.strip()]
        columns = [c.strip() for c in opts["columns"].split(",")]
        lines = "\n".join(tables.table_lines(name, workloads or None, columns))
        records = json.loads((ROOT / "benchmarks" / name).read_text())
        chosen = [r for r in records if not workloads or r["workload"] in workloads]
        assert lines.count("   * -") == len(chosen) + 1  # a header and a row per record
        for record in chosen:
            if "us_per_step" in columns:
                assert f"- {record['us_per_step']:.3g}\n" in lines + "\n"
