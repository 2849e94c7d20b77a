"""``coopreach run|view NAME --term FILE.py:CLASS --set CLASS.FIELD=VALUE`` and ``list --terms``.

The user's term (an energy term in a file of its own) runs on a scenario, alone with
``--coupling none``; every mistake is one line, exit 2, nothing written; installed packages
offer terms through the ``coopreach.terms`` entry points.
"""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import pytest

from coopreach import load_trajectory
from coopreach.cli import main

TERM_FILE = textwrap.dedent('''
    from dataclasses import dataclass

    import numpy as np

    from coopreach import sym
    from coopreach.terms import EnergyTerm


    @dataclass(frozen=True)
    class CliHardening(EnergyTerm):
        """V = 1/2 k1 |e|^2 + 1/4 k3 |e|^4, e = q_L - S q_R."""

        sign_map: tuple = (1.0, 1.0)
        k1: float = 20.0
        k3: float = 50.0

        def potential(self, a):
            e = a.q_left - np.array(self.sign_map) * a.q_right
            r2 = sym.dot(e, e)
            return 0.5 * self.k1 * r2 + 0.25 * self.k3 * r2 ** 2

        @classmethod
        def example(cls, system):
            return cls(tuple(-np.ones(system.left.nv)))


    class NotATerm:
        pass
''')
SCENARIO = "planar2-shared-base"
QUICK = ["--t-final", "0.3", "--no-plots"]


@pytest.fixture
def term_file(tmp_path):
    path = tmp_path / "my_terms.py"
    path.write_text(TERM_FILE)
    return path


def _info(folder):
    (run,) = [p for p in folder.iterdir() if p.is_dir()]
    return load_trajectory(run / "trajectory.npz").info


def test_run_with_a_term_from_a_file_alone(term_file, tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["run", SCENARIO, "--coupling", "none", "--term", f"{term_file}:CliHardening",
               "--set", "CliHardening.k3=10", "--set", "CliHardening.sign_map=[-1, -1]",
               "--set", "lam=0.3", "--out", str(out), *QUICK])
    assert rc == 0, capsys.readouterr().err
    info = _info(out)
    assert info["terms"][-1].startswith("cli_hardening(coupling; energy term")
    assert info["coupling"] == "none+cli_hardening"
    assert info["settings"] == {"lam": 0.3}
    fields = info["user_terms"][f"{term_file}:CliHardening"]
    assert fields == {"sign_map": [-1.0, -1.0], "k1": 20.0, "k3": 10.0}


@pytest.mark.parametrize("spec, sets, match", [
    ("{dir}/missing.py:CliHardening", [], r"--term: no file '.*missing.py'"),
    ("{dir}/broken.py:CliHardening", [], r"importing '.*broken.py' raised ZeroDivisionError"),
    ("{file}:NotATerm", [], r"is a type, not a subclass of coopreach.terms.Term; its terms: "
                            r"CliHardening"),
    ("{file}:Nope", [], r"defines no 'Nope'; its terms: CliHardening"),
    ("{file}", [], r"is not of the form FILE.py:CLASS"),
    ("{file}:CliHardening", ["CliHardening.k9=1"],
     r"CliHardening has no field 'k9' .*; its fields: sign_map, k1, k3"),
    ("{file}:CliHardening", ["CliHardening.k3=true"], r"k3=true must be a number"),
    ("{file}:CliHardening", ["CliHardening.sign_map=[1, 1, 1]"], r"needs 2 numbers"),
    ("{file}:CliHardening", ["Other.k3=1"], r"'Other' is not a --term class"),
])
def test_bad_terms_exit_2_in_one_line_and_write_nothing(term_file, tmp_path, capsys, spec,
                                                        sets, match):
    (tmp_path / "broken.py").write_text("x = 1 / 0\n")
    out = tmp_path / "out"
    args = ["run", SCENARIO, "--term", spec.format(dir=tmp_path, file=term_file),
            "--out", str(out), *QUICK]
    for s in sets:
        args += ["--set", s]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert re.search(match, err), err
    assert not out.exists()


def test_a_bad_energy_term_in_a_file_exits_2(tmp_path, capsys):
    path = tmp_path / "vector.py"
    path.write_text(TERM_FILE.replace("return 0.5 * self.k1 * r2 + 0.25 * self.k3 * r2 ** 2",
                                      "return e"))
    out = tmp_path / "out"
    assert main(["run", SCENARIO, "--term", f"{path}:CliHardening", "--out", str(out),
                 *QUICK]) == 2
    err = capsys.readouterr().err
    assert "returned an expression of shape (2, 1)" in err and err.count("\n") == 1
    assert not out.exists()


def test_list_terms_shows_built_in_and_installed_terms(term_file, tmp_path, monkeypatch,
                                                      capsys):
    site = tmp_path / "site"
    (site / "fakepkg-0.1.dist-info").mkdir(parents=True)
    (site / "fakepkg_terms.py").write_text(TERM_FILE)
    (site / "fakepkg-0.1.dist-info" / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: fakepkg\nVersion: 0.1\n")
    (site / "fakepkg-0.1.dist-info" / "entry_points.txt").write_text(
        "[coopreach.terms]\nhardening = fakepkg_terms:CliHardening\n")
    monkeypatch.syspath_prepend(str(site))
    assert main(["list", "--terms"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert any(line.split()[:2] == ["coupling_spring", "CouplingSpring(sign_map,"]
               for line in lines), lines
    assert any("hardening" in line and "fakepkg_terms:CliHardening" in line
               and "k3=50.0" in line for line in lines), lines
    # and an installed term runs by its module name
    out = tmp_path / "out"
    assert main(["run", SCENARIO, "--term", "fakepkg_terms:CliHardening", "--out", str(out),
                 *QUICK]) == 0


def test_view_takes_a_term(term_file, tmp_path, capsys):
    pytest.importorskip("meshcat")
    html = tmp_path / "run.html"
    rc = main(["view", SCENARIO, "--coupling", "none", "--term", f"{term_file}:CliHardening",
               "--t-final", "0.2", "--html", str(html)])
    assert rc == 0, capsys.readouterr().err
    assert html.stat().st_size > 0


def test_a_gain_matrix_field_follows_the_set_convention() -> None:
    """``--set CLASS.K_c=5`` on an (n, n) field is 5 I, as ``--set Kp=40`` is 40 I (a number
    filling every entry would couple every joint with every other: a different law)."""
    import numpy as np

    from coopreach.exceptions import UsageError
    from coopreach.scenarios.user_terms import typed_field

    current = np.eye(2)
    assert np.array_equal(typed_field(current, 5.0, "--set K.K_c=5"), 5.0 * np.eye(2))
    assert np.array_equal(typed_field(current, [1.0, 2.0], "w"), np.diag([1.0, 2.0]))
    assert np.array_equal(typed_field(current, [[1, 2], [3, 4]], "w"),
                          np.array([[1.0, 2.0], [3.0, 4.0]]))
    with pytest.raises(UsageError, match=r"is an \(2, 2\) matrix: give a number k"):
        typed_field(current, [1.0, 2.0, 3.0], "--set K.K_c=[1,2,3]")
    assert np.array_equal(typed_field(np.ones(2), -1.0, "w"), -np.ones(2))  # a vector: filled


def test_a_run_with_a_users_term_is_named_by_it(tmp_path: Path) -> None:
    """Reports, plots and the folder name a user's coupling as they name a built-in one (and
    a run with a term no longer writes over the same run without it)."""
    import json

    from coopreach.cli import main

    example = Path(__file__).resolve().parent.parent / "examples" / "custom_coupling.py"
    assert main(["run", "planar2-shared-base", "--coupling", "none", "--term",
                 f"{example}:SpringDamperCoupling", "--t-final", "0.2", "--no-plots",
                 "--quiet", "--out", str(tmp_path)]) == 0
    folder = tmp_path / "planar2-shared-base-none+spring_damper_coupling"
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["coupling"] == "none+spring_damper_coupling"


def test_list_terms_shows_each_fields_unit(capsys) -> None:
    """Units come from the term's numpy docstring; an entry stating two units gives none."""
    from coopreach.cli import main

    assert main(["list", "--terms"]) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()[1:]
             if line.startswith("  ")}
    assert "JointDamping(side, Kd [N·m·s/rad])" in lines["joint_damping"]
    assert "TaskSpring(side, Kp [N/m], x_d [m])" in lines["task_spring"]
    assert "CouplingDamper(sign_map, K_left, K_right" in lines["coupling_damper"]
