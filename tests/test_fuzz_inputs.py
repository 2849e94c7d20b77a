"""Fuzzing the inputs: every ``--set`` name × hostile values, sweep files, trajectory files.

Property: each input is either accepted or refused with a
:class:`~coopreach.exceptions.CoopreachError` whose message is one line, and no
RuntimeWarning is printed on the way; any other exception (OverflowError, RecursionError,
TypeError, IsADirectoryError, ...) fails. Hostile values: huge, tiny, subnormal and
non-finite floats, integers of 20 to 5 000 digits, lists nested up to 3 000 deep, wrong
types (strings, tables, booleans, lists of strings), empty values and random text.

Two runs:

* the CI slice (a few seconds): the parsing and validation layer in process, the layer the
  command line runs before it simulates (``cli._configure`` and the size checks for
  ``--set``, :meth:`SweepSpec.from_dict` and :func:`load_spec` for sweep files,
  :func:`load_trajectory` and ``settings.check_recorded`` for trajectory files), on a fixed
  grid of every name × :data:`HOSTILE` plus :data:`FAST_EXAMPLES` Hypothesis examples each;
* the long run, ``COOPREACH_FUZZ_LONG=1 python -m pytest -m slow tests/test_fuzz_inputs.py``
  (minutes): :data:`LONG_EXAMPLES` examples each, and the command line itself, in process,
  running every name × :data:`HOSTILE` for 0.05 s (exit 0, or exit 1 or 2 with one line).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
import warnings
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given
from hypothesis import settings as hsettings
from hypothesis import strategies as st

from coopreach import scenarios
from coopreach.cli import commands as cli
from coopreach.exceptions import CoopreachError
from coopreach.scenarios import settings
from coopreach.sweep import SweepSpec, load_spec
from coopreach.trajectory import load_trajectory

SCENARIO = "planar2-shared-base"
"""The smallest scenario (two 2-link arms, continuous control)."""
CAMERA_SCENARIO = "planar2-shoulders"
"""A planar scenario that takes camera=top (for the camera_* names)."""
NAMES = [*settings.PARAMETERS, *settings.RUN_SETTINGS]
"""Every name ``--set`` takes."""
HOSTILE = ("1e308", "-1e308", "1e-308", "-1e-308", "5e-324", "1e-300", "inf", "-inf", "nan",
           "0", "-0.0", "-1", "1e12", "1e13", "1" + "0" * 20, "18446744073709551617",
           "1" + "0" * 400, "-1" + "0" * 400, "1" + "0" * 5000, "[]", "[[1]]",
           "[1e308, 1e308]", "[1, \"a\"]", "[" * 50 + "]" * 50, "[" * 3000 + "1" + "]" * 3000,
           "\"x\"", "x", "true", "{a = 1}", "", " ", "=", "\"\"", "[nan]", "0x7fffffffffffffff")
"""Values of the fixed grid, as typed after ``NAME=``."""
FAST_EXAMPLES = 60
"""Hypothesis examples per property in CI (each a few ms: under 1 s per property)."""
LONG_EXAMPLES = 3000
"""Hypothesis examples per property in the long run."""
LONG = pytest.mark.skipif(os.environ.get("COOPREACH_FUZZ_LONG") != "1",
                          reason="the long fuzz run: set COOPREACH_FUZZ_LONG=1")
HANGS = ("left_mass_scale", "right_mass_scale", "Kd_scale", "rate_hz")
"""Names left out of the long command-line grid only: 1e308 and 1e-308 there loop without end
(NaN right-hand side, issue 25 D1) or ignore the budgets (D2) -- fixed outside these files; the
CI slice checks their values' parsing like every other name's."""


def one_line(exc: BaseException) -> None:
    """A refusal's message is one line of reasonable length (no 5 000 digits repeated)."""
    text = str(exc)
    assert "\n" not in text, text[:300]
    assert len(text) < 2000, text[:300]


@contextlib.contextmanager
def no_warnings() -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        yield


# ---- --set -------------------------------------------------------------------------------
def set_texts(name: str, text: str) -> list[str]:
    """The ``--set`` texts for ``name=text``, with what the name needs to apply."""
    out = [f"{name}={text}"]
    if name in settings.SAMPLED:
        out.append("rate_hz=1000")
    if name.startswith("camera_") and name != "camera":
        out.append("camera=top")
    return out


def check_set(name: str, text: str) -> None:
    """What ``coopreach run`` does with ``--set name=text`` before it simulates."""
    scenario = CAMERA_SCENARIO if name.startswith("camera") else SCENARIO
    args = SimpleNamespace(settings=set_texts(name, text), coupling=None, t_final=None,
                           dt_out=None)
    with no_warnings():
        try:
            run = cli._configure(scenarios.get(scenario), args)
            cli._check_run(run.scenario, run.t_final, run.dt_out)
            run.scenario.camera_rig()
        except CoopreachError as exc:
            one_line(exc)


@pytest.mark.parametrize("name", NAMES)
def test_every_set_name_with_every_hostile_value(name: str) -> None:
    for text in HOSTILE:
        check_set(name, text)


def toml_float(x: float) -> str:
    return {"inf": "inf", "-inf": "-inf", "nan": "nan"}.get(repr(x), repr(x))


VALUE_TEXTS = st.one_of(
    st.sampled_from(HOSTILE),
    st.floats(width=64).map(toml_float),
    st.integers(-10**30, 10**30).map(str),
    st.integers(1, 6000).map(lambda d: "9" * d),
    st.integers(1, 3000).map(lambda d: "[" * d + "0.5" + "]" * d),
    st.lists(st.floats(width=64).map(toml_float), max_size=6).map(
        lambda xs: "[" + ", ".join(xs) + "]"),
    st.text(max_size=12),
)
"""Texts after ``NAME=``: the grid's values, any float, integers up to 6 000 digits,
nesting up to 3 000 deep, lists of floats, random text."""


def _fuzz_set(name: str, text: str) -> None:
    check_set(name, text)


test_fuzz_set = hsettings(max_examples=FAST_EXAMPLES, deadline=None)(
    given(st.sampled_from(NAMES), VALUE_TEXTS)(_fuzz_set))


@pytest.mark.slow
@LONG
@hsettings(max_examples=LONG_EXAMPLES, deadline=None)
@given(st.sampled_from(NAMES), VALUE_TEXTS)
def test_fuzz_set_long(name: str, text: str) -> None:
    check_set(name, text)


# ---- sweep descriptions ------------------------------------------------------------------
def deep_value(depth: int) -> Any:
    value: Any = 0.5
    for _ in range(depth):
        value = [value]
    return value


def json_values(deepest: int) -> st.SearchStrategy[Any]:
    """Values a TOML or JSON file (or a caller of from_dict) can give, and a few it cannot.

    Lists nest up to ``deepest`` levels at a leaf (json.dumps itself recurses: keep it below
    ~900 where the value is written to a file).
    """
    return st.recursive(
        st.one_of(st.none(), st.booleans(), st.floats(width=64),
                  st.integers(-10**400, 10**400), st.text(max_size=8),
                  st.integers(1, deepest).map(deep_value)),
        lambda inner: st.one_of(st.lists(inner, max_size=4),
                                st.dictionaries(st.text(max_size=8), inner, max_size=4)),
        max_leaves=12)


JSON_VALUES = json_values(5000)
BASE_SPEC = {"sweep": {"scenario": SCENARIO}, "run": {"t_final": 0.05},
             "grid": {"lam": [0.0, 0.5]}}
KEYS = st.one_of(st.sampled_from([*settings.PARAMETERS, "scenario", "mode", "seed",
                                  "samples", "chunk_size", "dt_out", "method", "rtol", "atol",
                                  "enforce_theorem"]), st.text(max_size=8))
TABLES = st.sampled_from(["sweep", "grid", "random", "fixed", "run"])


def check_spec(raw: Any) -> None:
    """A description is refused with one line, or it gives its runs and its TOML back."""
    with no_warnings():
        try:
            spec = SweepSpec.from_dict(raw)
        except CoopreachError as exc:
            one_line(exc)
            return
        assert SweepSpec.from_dict(spec.to_dict()).sha256 == spec.sha256
        try:
            spec.setup(0)
        except CoopreachError as exc:
            one_line(exc)


def altered_spec(table: str, key: str, value: Any) -> dict[str, Any]:
    raw = json.loads(json.dumps(BASE_SPEC))
    raw.setdefault(table, {})[key] = value
    return raw


def _fuzz_spec(table: str, key: str, value: Any) -> None:
    check_spec(altered_spec(table, key, value))


test_fuzz_sweep_description = hsettings(max_examples=FAST_EXAMPLES, deadline=None)(
    given(TABLES, KEYS, JSON_VALUES)(_fuzz_spec))


@pytest.mark.slow
@LONG
@hsettings(max_examples=LONG_EXAMPLES, deadline=None)
@given(TABLES, KEYS, JSON_VALUES)
def test_fuzz_sweep_description_long(table: str, key: str, value: Any) -> None:
    _fuzz_spec(table, key, value)


def check_spec_file(suffix: str, text: str) -> None:
    with tempfile.TemporaryDirectory() as tmp, no_warnings():
        path = Path(tmp) / f"sweep{suffix}"
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        try:
            load_spec(path)
        except CoopreachError as exc:
            one_line(exc)


ONE_OF_EACH_KIND = list({p.kind: name for name, p in reversed(settings.SPECS.items())}
                        .values())
"""A parameter of each kind (number, gain, choice, int, bool, friction, joints): a file's
values go through the checks of ``--set``, which the grid above runs for every name."""


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_a_parameter_of_each_kind_with_every_hostile_value_in_a_sweep_file(suffix: str
                                                                           ) -> None:
    for name in ONE_OF_EACH_KIND:
        for text in HOSTILE:
            if suffix == ".toml":
                check_spec_file(suffix, f'[sweep]\nscenario = "{SCENARIO}"\n[run]\n'
                                        f"t_final = 0.05\n[grid]\n{name} = {text}\n")
            else:
                check_spec_file(suffix, f'{{"sweep": {{"scenario": "{SCENARIO}"}}, '
                                        f'"grid": {{"{name}": {text}}}}}')


def _fuzz_spec_file(suffix: str, head: str, text: str) -> None:
    check_spec_file(suffix, head + text)


SPEC_HEADS = st.sampled_from([f'[sweep]\nscenario = "{SCENARIO}"\n[grid]\nlam = ',
                              f'{{"sweep": {{"scenario": "{SCENARIO}"}}, "grid": {{"lam": ',
                              "", "[grid]\n", '{"grid": '])
test_fuzz_sweep_file = hsettings(max_examples=FAST_EXAMPLES, deadline=None)(
    given(st.sampled_from([".toml", ".json"]), SPEC_HEADS,
          st.one_of(VALUE_TEXTS, st.text(max_size=40)))(_fuzz_spec_file))


# ---- trajectory files --------------------------------------------------------------------
@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> dict[str, np.ndarray]:
    path = tmp_path_factory.mktemp("traj") / "trajectory.npz"
    scenarios.get(SCENARIO).simulate(t_final=0.05).save(path)
    with np.load(path, allow_pickle=False) as npz:
        return dict(npz)


def check_trajectory(saved: dict[str, np.ndarray], info_json: str) -> None:
    """A file with this ``info_json`` loads, or is refused with one line; so its settings."""
    with tempfile.TemporaryDirectory() as tmp, no_warnings():
        path = Path(tmp) / "t.npz"
        np.savez(path, **{**saved, "info_json": np.array(info_json)})
        try:
            traj = load_trajectory(path)
        except CoopreachError as exc:
            one_line(exc)
            return
        try:
            recorded = settings.check_recorded(traj.info.get("settings") or {}, "file")
            settings.check_together(list(recorded), scenarios.get(SCENARIO))
            settings.configure(scenarios.get(SCENARIO), recorded)
        except CoopreachError as exc:
            one_line(exc)


def info_texts(saved_info: str, deepest: int) -> st.SearchStrategy[str]:
    """info_json texts: the file's own with its settings replaced, raw hostile texts.

    Raw texts nest up to ``deepest`` levels (3 000 in CI: the 100 000 levels of issue 25 D4
    take 40 ms of text alone each; tests/test_hardening_inputs.py checks them once).
    """
    info = json.loads(saved_info)
    values = json_values(500)

    def with_settings(value: Any) -> str:
        return json.dumps({**info, "settings": value})

    return st.one_of(
        values.map(with_settings),
        st.dictionaries(st.sampled_from(list(settings.PARAMETERS)), values,
                        max_size=3).map(with_settings),
        st.sampled_from(HOSTILE).map(lambda t: '{"settings": {"lam": ' + t + "}}"),
        st.integers(1, deepest).map(lambda d: '{"a": ' + "[" * d + "]" * d + "}"),
        st.text(max_size=30),
    )


@hsettings(max_examples=FAST_EXAMPLES, deadline=None,
           suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_trajectory_info(saved: dict[str, np.ndarray], data: st.DataObject) -> None:
    check_trajectory(saved, data.draw(info_texts(str(saved["info_json"]), 3000)))


@pytest.mark.slow
@LONG
@hsettings(max_examples=LONG_EXAMPLES, deadline=None,
           suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_trajectory_info_long(saved: dict[str, np.ndarray], data: st.DataObject) -> None:
    check_trajectory(saved, data.draw(info_texts(str(saved["info_json"]), 100_000)))


# ---- the long run: the command line itself -----------------------------------------------
@pytest.mark.slow
@LONG
@pytest.mark.parametrize("name", [n for n in NAMES if n not in HANGS])
def test_the_command_line_runs_or_refuses_every_hostile_value(
        name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # A stiff run (Kd = 1e12) would take minutes to end in BudgetExceeded (issue 25); 10 s
    # of wall time ends it with one line, as the budget promises.
    monkeypatch.setenv("COOPREACH_MAX_WALL_S", "10")
    scenario = CAMERA_SCENARIO if name.startswith("camera") else SCENARIO
    failures = []
    for text in HOSTILE:
        argv = ["run", scenario, "--no-plots", "--t-final", "0.05", "--out",
                str(tmp_path / "out")]
        for s in set_texts(name, text):
            argv += ["--set", s]
        err = io.StringIO()
        with no_warnings(), contextlib.redirect_stderr(err), \
                contextlib.redirect_stdout(io.StringIO()):
            code = cli.main(argv)
        lines = err.getvalue().strip().splitlines()
        if not (code == 0 or (code in (1, 2) and len(lines) == 1)):
            failures.append(f"{name}={text[:30]}: exit {code}, {lines[-3:]}")
    assert failures == []
