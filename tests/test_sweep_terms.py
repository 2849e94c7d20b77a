"""A user's own term in a sweep: ``[sweep] terms = ["FILE.py:CLASS"]``, ``CLASS.FIELD`` names.

A 4-run grid over two fields of a small numpy term written in the test's folder, coupling
none: the rows carry the fields' columns, each row equals the same run through ``coopreach
run --term FILE.py:CLASS --set CLASS.FIELD=VALUE``, a resume recomputes nothing, the real
local pool imports the class in its worker from the recorded path; every bad input is one
line and exit 2 with nothing written.
"""

from __future__ import annotations

import json
import math
import re
import textwrap

import pytest

from coopreach.cli import main
from coopreach.sweep import engines, load_results, run_sweep, save_heatmap
from tests.sweep_helpers import RTOL, T_SHORT, InlineExecutor, assert_same_rows

TERM_FILE = textwrap.dedent('''
    from dataclasses import dataclass
    from typing import ClassVar

    import numpy as np

    from coopreach.terms import LinearJointBlock, Term, coupling_pattern


    @dataclass(frozen=True, eq=False)
    class GainSpring(Term):
        """tau_L = -(k e + d de), tau_R = +S (k e + d de), e = q_L - S q_R."""

        sign_map: tuple = (-1.0, -1.0)
        k: float = 20.0
        d: float = 0.5
        kind: ClassVar[str] = "gain_spring_sweep_test"
        part: ClassVar[str] = "coupling"

        def _e(self, s):
            (L, R), S = s.system.v_slices, np.asarray(self.sign_map)
            return s.q[L] - S * s.q[R], s.v[L] - S * s.v[R]

        def _pair(self, s, f):
            tau = np.zeros(s.system.nv)
            tau[s.system.v_slices[0]] = -f
            tau[s.system.v_slices[1]] = np.asarray(self.sign_map) * f
            return tau

        def conservative(self, s):
            return self._pair(s, self.k * self._e(s)[0])

        def dissipative(self, s):
            return self._pair(s, self.d * self._e(s)[1])

        def storage(self, s):
            e = self._e(s)[0]
            return 0.5 * self.k * float(e @ e)

        def dissipation(self, s):
            de = self._e(s)[1]
            return self.d * float(de @ de)

        def primitives(self, system):
            nv, sl, S = system.nv, system.v_slices, np.asarray(self.sign_map)
            I = np.eye(system.left.nv)
            A = coupling_pattern(nv, sl, S, self.k * I, self.k * I)
            B = coupling_pattern(nv, sl, S, self.d * I, self.d * I)
            return (LinearJointBlock(A, B, np.zeros(nv), B),)

        @classmethod
        def example(cls, system):
            return cls(tuple(-np.ones(system.left.nv)))


    class NotATerm:
        pass
''')
SCENARIO = "planar2-shared-base"
SPEC = textwrap.dedent(f'''
    [sweep]
    scenario = "{SCENARIO}"
    terms = ["my_terms.py:GainSpring"]

    [grid]
    "GainSpring.k" = [5.0, 40.0]
    "GainSpring.d" = [0.0, 1.0]

    [fixed]
    coupling = "none"

    [run]
    t_final = {T_SHORT}
    chunk_size = 2
''')
NOT_METRICS = {"run_id", "sample", "error", "error_type", "elapsed_s", "coupling",
               "GainSpring.k", "GainSpring.d"}


@pytest.fixture
def spec_file(tmp_path):
    """The term file and the sweep description, side by side (the path in it is relative)."""
    (tmp_path / "my_terms.py").write_text(TERM_FILE)
    path = tmp_path / "sweep.in.toml"
    path.write_text(SPEC)
    return path


def _cli_metrics(tmp_path, k, d):
    """The metrics of ``coopreach run --term my_terms.py:GainSpring --set ...`` (summary.json)."""
    out = tmp_path / f"cli-{k}-{d}"
    assert main(["run", SCENARIO, "--coupling", "none", "--term",
                 f"{tmp_path / 'my_terms.py'}:GainSpring", "--set", f"GainSpring.k={k}",
                 "--set", f"GainSpring.d={d}", "--t-final", str(T_SHORT), "--no-plots",
                 "--quiet", "--out", str(out)]) == 0
    (run,) = [p for p in out.iterdir() if p.is_dir()]
    return json.loads((run / "summary.json").read_text())


def test_a_grid_over_a_user_terms_fields_equals_coopreach_run_and_resumes(spec_file,
                                                                          tmp_path):
    out = tmp_path / "out"
    res = run_sweep(spec_file, out, executor=InlineExecutor(), progress=False)
    assert len(res) == 4 and not res.failed.any(), res["error"]
    assert res.parameter_names == ["GainSpring.k", "GainSpring.d", "coupling"]
    assert list(res["GainSpring.k"]) == [5.0, 5.0, 40.0, 40.0]
    assert list(res["GainSpring.d"]) == [0.0, 1.0, 0.0, 1.0]
    assert "GainSpring.k" not in res.metric_names
    # the field reaches the run: the stiffer spring synchronises the arms more
    sync = res["sync_error_integral_rad_s"]
    assert sync[2] < sync[0] and sync[3] < sync[1], sync
    # each row is the same run as `coopreach run --term ... --set GainSpring.k=...`: the same
    # arithmetic (the batch engine and the single run agree to round-off), so rtol RTOL = 1e-12
    for row in res.rows():
        cli = _cli_metrics(tmp_path, row["GainSpring.k"], row["GainSpring.d"])
        compared = 0
        for key, value in row.items():
            if key in NOT_METRICS or not isinstance(cli.get(key, ""), float | None):
                continue  # summary.json's peak torques are per joint, its notes text
            if cli[key] is None:  # summary.json writes NaN and inf as null
                assert not math.isfinite(value), key
            else:
                assert value == pytest.approx(cli[key], rel=RTOL, abs=0), key
            compared += 1
        assert compared >= 20, sorted(cli)
    # the stored description names the file by its absolute path; resuming from it or from
    # the original description recomputes nothing
    stored = (out / "sweep.toml").read_text()
    assert f'terms = ["{tmp_path / "my_terms.py"}:GainSpring"]' in stored
    assert '"GainSpring.k" = [5.0, 40.0]' in stored
    for again in (out / "sweep.toml", spec_file):
        ex = InlineExecutor()
        assert_same_rows(run_sweep(again, out, executor=ex, progress=False).rows(), res.rows())
        assert ex.calls == 0
    # a heat map over the two fields, as over built-in parameters
    png = save_heatmap(out, "sync_error_integral_rad_s", "GainSpring.k", "GainSpring.d")
    assert png.stat().st_size > 1000


def test_the_local_pool_imports_the_term_in_its_worker(spec_file, tmp_path, monkeypatch):
    """The class is loaded in the worker process from the recorded path, not pickled.

    The worker starts from a fresh interpreter (``forkserver``, as under Jupyter or Dask),
    so it has not inherited the module this process imported.
    """
    monkeypatch.setattr(engines, "_start_method", lambda: "forkserver")
    spec_file.write_text(SPEC.replace('"GainSpring.d" = [0.0, 1.0]\n', "")
                         .replace('coupling = "none"', 'coupling = "none"\n"GainSpring.d" = 0.5'))
    pooled = run_sweep(spec_file, tmp_path / "pool", workers=1, progress=False)
    inline = run_sweep(spec_file, tmp_path / "inline", executor=InlineExecutor(),
                       progress=False)
    assert len(pooled) == 2 and not pooled.failed.any(), pooled["error"]
    assert list(pooled["GainSpring.k"]) == [5.0, 40.0]
    assert list(pooled["GainSpring.d"]) == [0.5, 0.5]
    assert_same_rows(pooled.rows(), inline.rows())  # the same arithmetic: rtol 1e-12
    assert load_results(tmp_path / "pool").parameter_names == ["GainSpring.k", "coupling",
                                                               "GainSpring.d"]


@pytest.mark.parametrize("terms, grid, match", [
    ('["missing.py:GainSpring"]', "", r"\[sweep\] terms: no file 'missing.py'"),
    ('["broken.py:GainSpring"]', "", r"importing '.*broken.py' raised ZeroDivisionError"),
    ('["my_terms.py:NotATerm"]', "",
     r"is a type, not a subclass of coopreach.terms.Term; its terms: GainSpring"),
    ('["no_such_module_h27:GainSpring"]', "",
     r"importing module 'no_such_module_h27' raised ModuleNotFoundError"),
    ('"my_terms.py:GainSpring"', "", r"\[sweep\] terms must be a list"),
    ('["my_terms.py:GainSpring"]', '"GainSpring.kk" = [1.0]',
     r"GainSpring has no field 'kk' \(\[grid\] GainSpring.kk\); its fields: sign_map, k, d"),
    ('["my_terms.py:GainSpring"]', '"Other.k" = [1.0]',
     r"\[grid\] Other.k: 'Other' is not a class of \[sweep\] terms \(given: GainSpring\)"),
    ('["my_terms.py:GainSpring"]', '"GainSpring.k" = [true]', r"must be a number"),
    ('["my_terms.py:GainSpring"]', '"GainSpring.sign_map" = [[1.0, 1.0, 1.0]]',
     r"needs 2 numbers"),
])
def test_bad_terms_in_a_sweep_exit_2_in_one_line_and_write_nothing(tmp_path, capsys, terms,
                                                                   grid, match):
    (tmp_path / "my_terms.py").write_text(TERM_FILE)
    (tmp_path / "broken.py").write_text("x = 1 / 0\n")
    spec = tmp_path / "bad.toml"
    spec.write_text(f'[sweep]\nscenario = "{SCENARIO}"\nterms = {terms}\n\n[grid]\n'
                    f'lam = [0.0]\n{grid}\n\n[run]\nt_final = {T_SHORT}\n')
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert re.search(match, err), err
    assert not out.exists()


def test_a_random_draw_of_a_user_terms_field_and_its_bad_distribution(spec_file, tmp_path,
                                                                      capsys):
    spec_file.write_text(SPEC.replace('[grid]\n"GainSpring.k" = [5.0, 40.0]\n'
                                      '"GainSpring.d" = [0.0, 1.0]',
                                      '[random]\n"GainSpring.k" = {low = 5.0, high = 40.0}')
                         .replace('terms =', 'mode = "random"\nsamples = 2\nterms ='))
    res = run_sweep(spec_file, tmp_path / "out", executor=InlineExecutor(), progress=False)
    assert len(res) == 2 and not res.failed.any(), res["error"]
    drawn = res["GainSpring.k"]
    assert all(5.0 <= k <= 40.0 for k in drawn) and len(set(drawn)) == 2, drawn
    spec_file.write_text(spec_file.read_text().replace(
        '"GainSpring.k" = {low = 5.0, high = 40.0}',
        '"GainSpring.sign_map" = {low = 0, high = 1}'))
    assert main(["sweep", str(spec_file), "--out", str(tmp_path / "bad"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "[random] GainSpring.sign_map: GainSpring.sign_map takes {choices = [...]} only" \
        in err and err.count("\n") == 1, err
