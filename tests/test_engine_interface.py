"""The compiled engine's interface: a spec by name, results with an enum status, and no use of
Pinocchio's internal ``pinocchio::impl`` (the ABA passes the engine needs are vendored in
coopreach/_native/aba_world.hpp and compared here with Pinocchio's public pin.aba and
pin.computeFrameJacobian)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from coopreach import scenarios
from coopreach.exceptions import DimensionError, UnknownNameError
from coopreach.sim import compiled
from coopreach.sim.compiled import available, compile_loop, engine_spec, new_engine, spec_fields
from coopreach.terms import combine

NATIVE = Path(compiled.__file__).resolve().parents[1] / "_native"
INTERNAL = re.compile(r"\b(pin|pinocchio)\s*::\s*impl\b|\bnamespace\s+impl\b")
"""Pinocchio's internal namespace, spelt as C++ code would reach it."""


def _code(text: str) -> str:
    """C++ source without its ``//`` comments (the vendored header cites where it comes from)."""
    return "\n".join(line.split("//", 1)[0] for line in text.splitlines())


def test_the_engine_uses_no_pinocchio_internals():
    """No ``pin::impl`` / ``pinocchio::impl`` in coopreach/_native: Pinocchio's internal
    namespace may change in a minor release, so the engine uses only its public API."""
    sources = sorted(p for p in NATIVE.iterdir() if p.suffix in (".cpp", ".hpp", ".h"))
    assert len(sources) > 10, sources  # the grep looks at the right folder
    found = [f"{p.name}:{n}: {line.strip()}" for p in sources
             for n, line in enumerate(_code(p.read_text()).splitlines(), 1)
             if INTERNAL.search(line)]
    assert not found, found


def test_the_grep_sees_internal_uses():
    """The check above catches the spellings that the engine used before (so it can fail)."""
    for line in ("typedef pin::impl::AbaWorldConventionBackwardStep<double> P;",
                 "x = pinocchio::impl::abaWorldConvention(model, data, q, v, tau);",
                 "using pin :: impl::Foo;"):
        assert INTERNAL.search(_code(line)), line
    assert not INTERNAL.search(_code("// pinocchio::impl::abaWorldConvention, vendored"))


if not available():
    if os.environ.get("COOPREACH_REQUIRE_NATIVE") == "1":
        raise RuntimeError("the compiled loop coopreach._fastloop was not built")
    pytest.skip("the compiled loop was not built (no C++ compiler at install)",
                allow_module_level=True)

from coopreach import _fastloop  # noqa: E402  (only with the engine)

VENDORED_TOL = 1e-12
"""The vendored passes against Pinocchio's Python build (the same templates, other compiler
flags, and for Convention.LOCAL another summation order): measured at 50 random states on
the planar, Panda and Talos pairs up to 3.5e-14 (WORLD) and 1.6e-13 (LOCAL) relative for the
acceleration, 3.3e-16 for the Jacobians; 1e-12 relative to the largest entry."""
SCENARIOS = ("planar2-shared-base", "planar4-shoulders-heavy-left", "panda-pair")


def _loop_and_fields(name="planar2-shared-base"):
    loop = scenarios.get(name).closed_loop()
    system = loop.system
    form = combine([p for t in loop.terms for p in t.primitives(system)], system.nv)
    return loop, spec_fields(system, form)


@pytest.mark.parametrize("name", SCENARIOS)
def test_the_vendored_aba_is_pinocchios(name):
    """ABA and the end frames' Jacobians from the vendored passes equal pin.aba and
    pin.computeFrameJacobian (LOCAL_WORLD_ALIGNED) at random states and torques."""
    loop = scenarios.get(name).closed_loop()
    system = loop.system
    fast = compile_loop(loop)
    model = system.model
    data = model.createData()
    rng = np.random.default_rng(24)
    for _ in range(20):
        q = rng.uniform(-2.0, 2.0, system.nq)
        v = rng.uniform(-3.0, 3.0, system.nv)
        tau = rng.uniform(-20.0, 20.0, system.nv)
        for convention in (pin.Convention.WORLD, pin.Convention.LOCAL):
            a = pin.aba(model, data, q, v, tau, convention)
            np.testing.assert_allclose(fast.aba(q, v, tau), a, rtol=0,
                                       atol=VENDORED_TOL * max(1.0, np.abs(a).max()))
        for i, frame in enumerate(system.ee_frame_ids):
            J = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(fast.end_jacobian(i, q, v), J, rtol=0,
                                       atol=VENDORED_TOL * max(1.0, np.abs(J).max()))


def test_every_spec_field_states_its_shape_and_unit():
    """Each field of EngineSpec is bound by name with a docstring giving its shape."""
    spec = _fastloop.EngineSpec
    assert len(spec.FIELDS) == 16
    for name in spec.FIELDS:
        doc = getattr(spec, name).__doc__ or ""
        assert re.search(r"\(|int|list", doc), (name, doc)


def test_the_spec_by_name_builds_the_engine():
    loop, fields = _loop_and_fields()
    fast = new_engine(engine_spec(**fields))
    q, v = np.full(4, 0.3), np.full(4, -0.2)
    # the native path on both sides: compile_loop would attach the generated dynamics
    native = compile_loop(loop, dynamics="pinocchio")
    np.testing.assert_array_equal(fast.acceleration(q, v), native.acceleration(q, v))


def test_a_missing_field_is_named():
    _, fields = _loop_and_fields()
    del fields["armature"]
    with pytest.raises(DimensionError, match=r"the fields \['armature'\] are missing"):
        engine_spec(**fields)


def test_an_unknown_field_is_named():
    _, fields = _loop_and_fields()
    with pytest.raises(UnknownNameError, match=r"no field \['stiffness'\].*'A'"):
        engine_spec(stiffness=np.eye(4), **fields)


@pytest.mark.parametrize("name, value, message", [
    ("A", np.eye(3), r"EngineSpec\.A: received shape \(3, 3\), expected \(nv, nv\) = \(4, 4\)"),
    ("c", np.zeros(5), r"EngineSpec\.c: received 5 entries, expected \(nv,\) = \(4,\)"),
    ("task_dim", 4, r"EngineSpec\.task_dim: received 4, expected 2 \(planar\) or 3"),
    ("gravity_arms", [0], r"EngineSpec\.gravity_arms: received 1 entries, expected one per"),
    ("spring_xd", [np.zeros(3)], r"EngineSpec\.spring_Kp, spring_xd: received 1, 1 entries"),
])
def test_a_field_of_the_wrong_shape_is_named(name, value, message):
    """The engine's own check names the field, what it received and what it expected."""
    _, fields = _loop_and_fields()
    fields[name] = value
    if name == "spring_xd":  # one spring where there are none
        fields["spring_Kp"] = [np.eye(2)]
    with pytest.raises(DimensionError, match=message):
        new_engine(engine_spec(**fields))


def test_a_value_that_does_not_convert_is_named():
    _, fields = _loop_and_fields()
    fields["gravity"] = np.zeros(2)
    with pytest.raises(DimensionError, match=r"EngineSpec\.gravity: received shape \(2,\), "
                                             r"expected \(3,\)"):
        engine_spec(**fields)


def test_an_empty_spec_is_refused_by_the_engine_itself():
    with pytest.raises(ValueError, match=r"EngineSpec\.joints: received no joints"):
        _fastloop.FastLoop(_fastloop.EngineSpec())
    spec = engine_spec(**_loop_and_fields()[1])
    spec.gravity = np.full(3, np.nan)
    with pytest.raises(ValueError, match=r"EngineSpec\.gravity: received a non-finite"):
        _fastloop.FastLoop(spec)


def test_the_status_keeps_the_former_codes():
    """The enum's values are the integer codes the engine returned before."""
    S = compiled.Status
    assert [(m.name, m.value) for m in S] == [
        ("ok", 0), ("diverged", 1), ("over_evaluations", 2), ("over_wall_time", 3),
        ("interrupted", 4), ("stiff", 5), ("invisible", 6)]
    assert S.ok != 0  # an enum, not an integer


def test_fixed_and_adaptive_results_have_named_fields_and_a_status():
    loop, _ = _loop_and_fields()
    fast = compile_loop(loop)
    q, v = loop.system.check_q(scenarios.get("planar2-shared-base").q0()), np.zeros(4)
    S = compiled.Status
    ok = fast.run_fixed(q, v, 1e-3, 10, 5, 1e-3, 10, True, 1e4)
    assert (ok.status, ok.filled, ok.Q.shape, ok.V.shape, ok.D.shape) == (S.ok, 5, (5, 4),
                                                                          (5, 4), (5,))
    bad = fast.run_fixed(q, v, 1e-3, 10, 5, 1e-3, 10, True, 1e-9)  # any state "blows up"
    assert (bad.status, bad.filled) == (S.diverged, 1)
    t_out = np.linspace(0.0, 0.1, 5)
    run = fast.run_adaptive(q, v, t_out, "DOP853", 1e-8, 1e-10, np.inf, np.zeros(0), 1e4,
                            10**9, 60.0, None)
    assert (run.status, run.filled) == (S.ok, 5) and run.evaluations > 0
    assert run.Q.shape == (5, 4) and np.isnan(run.t_bad)
    over = fast.run_adaptive(q, v, t_out, "DOP853", 1e-8, 1e-10, np.inf, np.zeros(0), 1e4,
                             20, 60.0, None)
    assert over.status is S.over_evaluations and over.filled < 5
    many = compiled.run_many([fast], [q], [v], 1e-3, 10, 5, 1e-3, 10, True, 1e4, 1)
    assert many[0].status is S.ok
    np.testing.assert_array_equal(many[0].Q, ok.Q)


def test_a_sampled_advance_has_a_status():
    """SampledRun.advance returns a SampledAdvance (status, sample); its state has names."""
    from dataclasses import replace

    sc = replace(scenarios.get("planar2-shared-base"), rate_hz=1000.0)
    traj = sc.simulate(t_final=0.01)  # the compiled sampled run: advance and state by name
    assert traj.info["backend"] == "compiled"
    S = compiled.Status
    fields = {n for n in dir(_fastloop.SampledAdvance) if not n.startswith("_")}
    assert fields == {"status", "sample"}
    assert {"held", "pending", "v_estimate", "q_prev", "has_prev", "steps", "clipped",
            "clipped_samples", "frames", "invisible_at"} <= set(dir(_fastloop.SampledState))
    assert S.invisible.value == 6


def _chain_fields():
    from coopreach.sim.carry_engine import chain_fields

    sc = scenarios.get("planar2-shoulders-carry")
    chain, q0 = sc.chain_and_start
    loop = sc.closed_loop()
    return chain, q0, loop, chain_fields(chain, loop.system)


def test_the_chain_is_built_from_a_spec_by_name_and_runs_with_a_status():
    from coopreach.sim.carry_engine import compile_chain, new_chain

    chain, q0, loop, fields = _chain_fields()
    bare = new_chain(compiled.fill_spec(_fastloop.ChainSpec, fields))
    assert (bare.nq, bare.nv) == (chain.nq, chain.nv)
    run = compile_chain(chain, loop).run(q0, np.zeros(chain.nv), 1e-3, 2, 3)
    assert (run.status, run.filled) == (compiled.Status.ok, 3)
    assert run.Q.shape == (3, chain.nq) and run.lam.shape[0] == 3 and run.power.shape == (3,)
    bad = compile_chain(chain, loop).run(np.full(chain.nq, np.nan), np.zeros(chain.nv),
                                         1e-3, 2, 3)
    assert (bad.status, bad.filled) == (compiled.Status.diverged, 1)


def test_a_chain_spec_field_missing_or_out_of_range_is_named():
    from coopreach.sim.carry_engine import new_chain

    fields = _chain_fields()[3]
    assert len(_fastloop.ChainSpec.FIELDS) == 20
    with pytest.raises(DimensionError, match=r"ChainSpec: the fields \['mu'\] are missing"):
        compiled.fill_spec(_fastloop.ChainSpec, {k: v for k, v in fields.items() if k != "mu"})
    for name, value, message in (
            ("object_joint", "prismatic", r"ChainSpec\.object_joint: received 'prismatic', "
                                          r"expected 'planar' or 'free_flyer'"),
            ("arm_roots", [1], r"ChainSpec\.arm_roots: received 1 entries, expected 2"),
            ("armature", np.zeros(2), r"ChainSpec\.armature: received 2 entries, expected "
                                      r"\(nv,\) = \(7,\)")):
        with pytest.raises(DimensionError, match=message):
            new_chain(compiled.fill_spec(_fastloop.ChainSpec, {**fields, name: value}))


def test_a_build_from_before_the_spec_falls_back_to_python(monkeypatch):
    """A stale extension without EngineSpec is not used: the run says to rebuild it."""
    import types

    stale = types.SimpleNamespace(FastLoop=_fastloop.FastLoop)
    monkeypatch.setattr(compiled, "_fastloop", stale)
    loop = scenarios.get("planar2-shared-base").closed_loop()
    assert "predates its named spec" in compiled.why_not_compiled(loop)
    assert compile_loop(loop) is None
