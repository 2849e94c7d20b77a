"""The Term contract declares what a run reads of a term (issue 24; STYLE §11).

``Term.signals_size``, ``Term.live_storage``, :meth:`Term.coupling_sign_map`,
:meth:`Term.target` and :meth:`Term.camera_rig` are what the loop, the drivers and the engine
read; their defaults read the dataclass fields a term declares (``sign_map``, ``side`` with
``x_d`` or ``q_d``, ``rig``), so a term written against the earlier API keeps its meaning.
``tests/test_architecture.py`` checks that nothing probes a term with getattr/hasattr.
"""

from __future__ import annotations

import importlib.util
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.carry import primitives as carry_primitives
from coopreach.delays import DelayProfile
from coopreach.terms import (
    CouplingSpring,
    ImageSpaceSpring,
    JointSpring,
    TaskSpring,
    Term,
    WaveChannel,
)
from coopreach.terms import primitives as term_primitives
from coopreach.terms.channel_delay import ChannelDelayed

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "custom_coupling.py"


@pytest.fixture(scope="module")
def pair():
    return scenarios.get("planar2-shared-base").system


def test_built_in_terms_declare_their_targets_and_sign_maps(pair) -> None:
    spring = TaskSpring.example(pair)
    assert spring.target()[:2] == (spring.side, "x_d")
    assert np.array_equal(spring.target()[2], spring.x_d)
    joint = JointSpring.example(pair)
    assert joint.target()[:2] == (joint.side, "q_d")
    coupling = CouplingSpring.example(pair)
    assert np.array_equal(coupling.coupling_sign_map(), coupling.sign_map)
    assert coupling.target() is None and spring.coupling_sign_map() is None
    image = ImageSpaceSpring.example(pair)
    assert image.camera_rig() is image.rig and spring.camera_rig() is None
    assert WaveChannel.example(pair).signals_size > 0 and spring.signals_size == 0
    assert WaveChannel.live_storage and not TaskSpring.live_storage


def test_a_term_of_the_earlier_api_keeps_its_sign_map(pair) -> None:
    """examples/custom_coupling.py declares ``sign_map`` as a field and nothing else."""
    module = sys.modules.get("custom_coupling")  # loaded once per process (its kinds
    if module is None:                          # register, and twice is an error)
        spec = importlib.util.spec_from_file_location("custom_coupling", EXAMPLE)
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # dataclasses look their module up there
        spec.loader.exec_module(module)
    term = module.SpringDamperCoupling.example(pair)
    assert "coupling_sign_map" not in type(term).__dict__
    assert np.array_equal(term.coupling_sign_map(), term.sign_map)
    loop = scenarios.get("planar2-shared-base").closed_loop("none").with_terms(term)
    assert np.array_equal(loop.sign_map, np.asarray(term.sign_map, dtype=float))


def test_a_term_that_declares_nothing_has_nothing() -> None:
    class Plain(Term):
        kind = "plain-test"
        sign_map = np.array([1.0, -1.0])  # a class attribute, not a declared field

    @dataclass(frozen=True)
    class Field(Term):
        side: int = 0

    assert Plain().coupling_sign_map() is None and Plain().target() is None
    assert Field().target() is None  # a side without a target


def test_the_channel_wrapper_answers_for_its_inner_term(pair) -> None:
    inner = CouplingSpring.example(pair)
    wrapped = ChannelDelayed(inner, DelayProfile.constant(0.01), DelayProfile.constant(0.02))
    assert np.array_equal(wrapped.coupling_sign_map(), inner.sign_map)
    assert wrapped.target() is None and wrapped.camera_rig() is None


def test_every_engine_block_declares_whether_it_needs_the_closed_chain() -> None:
    free = [term_primitives.LinearJointBlock, term_primitives.TaskSpringBlock,
            term_primitives.JointTanhBlock, term_primitives.JointBarrierBlock,
            term_primitives.ImageSpringBlock, term_primitives.GravityBlock,
            term_primitives.DelayedJointBlock, term_primitives.WaveBlock]
    chain = [carry_primitives.HandForceBlock, carry_primitives.HandSqueezeBlock,
             carry_primitives.HandOrientationBlock]
    assert all(issubclass(c, term_primitives.Block) for c in free + chain)
    assert [c.closed_chain_only for c in free] == [False] * len(free)
    assert [c.closed_chain_only for c in chain] == [True] * len(chain)


def test_the_same_file_imported_twice_registers_its_kinds_once(tmp_path) -> None:
    """A user's file imported by ``--term`` and by their own script (two module names, one
    file) is one definition; another class under a taken kind is still refused."""
    from coopreach.exceptions import CoopreachError
    from coopreach.terms import term_class

    path = tmp_path / "twice.py"
    path.write_text("from dataclasses import dataclass\nfrom coopreach.terms import Term, "
                    "register_term\n\n@register_term\n@dataclass(frozen=True)\nclass Twice(Term):"
                    "\n    kind = 'twice_test'\n")
    classes = []
    for name in ("twice_a", "twice_b"):
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        classes.append(module.Twice)
    assert term_class("twice_test") is classes[1]
    other = tmp_path / "other.py"
    other.write_text(path.read_text())
    spec = importlib.util.spec_from_file_location("twice_c", other)
    module = importlib.util.module_from_spec(spec)
    sys.modules["twice_c"] = module
    with pytest.raises(CoopreachError, match="registered twice"):
        spec.loader.exec_module(module)
