"""One tagged registry for every scenario (issue 24; issue 25 D12).

The carrying scenarios are registered with the others, tagged ``"carry"``; every command
checks ``--set`` for them as for any scenario: an unknown name exits 2 naming the valid ones,
and a known parameter a closed chain does not take exits 2 naming the ones it takes (before,
``run planar2-shoulders-carry --set nonsense=banana`` exited 0 and ran without it).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from coopreach import scenarios
from coopreach.cli import main
from coopreach.exceptions import ScenarioError
from coopreach.scenarios.carry import CarryScenario

CARRY = "planar2-shoulders-carry"
"""The smallest carrying scenario (two planar 2-link arms and a bar)."""


def test_one_registry_holds_every_scenario_with_its_tag() -> None:
    every = scenarios.names(None)
    assert scenarios.names() == scenarios.names("free")  # names() lists what it always did
    assert set(every) == (set(scenarios.names("free")) | set(scenarios.names("carry"))
                          | set(scenarios.names("team")))
    assert not set(scenarios.names("free")) & set(scenarios.names("carry"))
    assert CARRY in scenarios.names("carry")
    assert scenarios.tags(CARRY) == ("carry",)
    assert scenarios.tags("planar2-shared-base") == ("free",)
    assert isinstance(scenarios.get(CARRY), CarryScenario)
    assert isinstance(scenarios.get("planar2-shared-base"), scenarios.Scenario)


def test_bad_names_and_tags_are_lookup_errors() -> None:
    with pytest.raises(ScenarioError, match="no scenario tag 'boxes'; tags: free, carry"):
        scenarios.names("boxes")
    with pytest.raises(ScenarioError, match="no scenario 'nope'"):
        scenarios.tags("nope")
    with pytest.raises(ScenarioError, match="each must be one of free, carry"):
        scenarios.register("x-test", tags=("boxes",))
    with pytest.raises(ScenarioError, match="registered twice"):
        scenarios.register(CARRY, tags=("carry",))(lambda: None)
    with pytest.raises(TypeError, match="a scenario name is a str"):
        scenarios.get(["x"])  # not a name at all: a type error of coopreach's (issue 25 D23)


def test_the_old_carry_registry_still_answers() -> None:
    from coopreach import carry

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert carry.names() == scenarios.names("carry")
        assert carry.get(CARRY).name == CARRY
        with pytest.raises(ScenarioError, match="no carry scenario 'planar2-shared-base'"):
            carry.get("planar2-shared-base")  # a free-arm scenario is not a carrying one
    assert caught and all(w.category is DeprecationWarning for w in caught)


@pytest.mark.parametrize("command", ["run", "view"])
@pytest.mark.parametrize("setting, expected", [
    ("nonsense=banana", "unknown parameter 'nonsense'"),
    ("lam=5", "lam does not apply to the carrying scenario 'planar2-shoulders-carry'"),
    ("Kp=[1,2]", "it takes --set t_final, dt_out"),
    ("t_final=-1", "t_final must be > 0"),
])
def test_carry_set_is_checked_like_every_scenario(tmp_path: Path, capsys, command: str,
                                                  setting: str, expected: str) -> None:
    where = (["--out", str(tmp_path)] if command == "run"
             else ["--html", str(tmp_path / "v.html")])
    assert main([command, CARRY, "--set", setting, *where]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0], err
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_carry_takes_t_final_from_set(tmp_path: Path, capsys) -> None:
    assert main(["run", CARRY, "--set", "t_final=0.05", "--set", "dt_out=0.01", "--no-plots",
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "0.05 s:" in out
    assert (tmp_path / CARRY / "summary.json").is_file()
    assert main(["run", CARRY, "--set", "t_final=0.05", "--t-final", "0.05", "--out",
                 str(tmp_path / "b")]) == 2
    assert "--t-final and --set t_final both set t_final" in capsys.readouterr().err


def test_every_scenario_field_is_declared_once() -> None:
    """A Scenario field is a settable parameter of the one table (copied or translated) or a
    structural field; nothing is declared twice, nothing is left out of ``--set``."""
    from dataclasses import fields

    from coopreach.scenarios import settings

    names = [f.name for f in fields(scenarios.Scenario)]
    params = set(settings.SPECS)
    structural, translated = set(settings.STRUCTURAL), set(settings.TRANSLATED)
    assert sorted(n for n in names if n not in params | structural) == []
    assert structural.isdisjoint(params) and translated <= params & set(names)
    copied = [n for n in names if n in params and n not in translated]
    assert list(settings._FIELDS) == [n for n in settings.SPECS if n in copied]
    assert set(settings.PARAMETERS) == params  # list --parameters shows the same table


def test_list_parameters_shows_every_declared_parameter(capsys) -> None:
    from coopreach.scenarios import settings

    assert main(["list", "--parameters"]) == 0
    out = capsys.readouterr().out
    assert all(f"  {name} " in out for name in settings.SPECS)
