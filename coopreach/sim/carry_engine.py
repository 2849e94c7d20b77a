r"""The closed chain on the compiled engine: ``CarryChain`` (coopreach/_native/carry.cpp).

:func:`compile_chain` rebuilds the chain of a :class:`~coopreach.carry.chain.ClosedChain` in
C++ (the arms' revolute joints, the object's planar or free-flyer joint, the two grasp
constraints with the same Baumgarte gains and proximal settings) and gives it the
controller as the sum of its terms' primitives (:mod:`coopreach.carry.primitives` for the
carrying terms, :mod:`coopreach.terms.primitives` for the arms' own). :func:`run_chain` is
:func:`~coopreach.sim.carry.simulate_carry`'s loop in one C++ call: the same Lie-group RK4
stages (:func:`~coopreach.carry.lie_rk4.lie_rk4_step`, q moved by ``pinocchio::integrate``
and ``pinocchio::dDifference``), and at each sample the constraint forces, hand
points, object centre, drift, constraint power, mechanical energy and the arms' gravity
potentials. The terms' storages are added in Python from the samples (their
``storage_samples``), as for the free arms' engine.

A loop compiles when every term gives primitives the chain engine runs and the arms turn
about x, y or z; otherwise :func:`why_not_chain_compiled` says why, and the run takes the
Python path with that reason in its info.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..carry.primitives import CHAIN_ENGINE_RUNS, combine_chain
from ..exceptions import DimensionError
from . import compiled as _engine

_fastloop = _engine._fastloop  # coopreach.sim.compiled is the one module importing it
AXES = _engine.AXES
CHAIN_ARRAYS = ("Q", "V", "D", "lam", "F", "X", "Xo", "potential", "drift", "E", "power")
"""The arrays of the engine's ``CarryRun`` (one row per sample) that :func:`run_chain`
returns."""


def why_not_chain_compiled(chain: Any, loop: Any) -> str | None:
    """Why the closed chain ``chain`` under ``loop`` cannot run compiled, or ``None``."""
    if _fastloop is None:
        return "the compiled engine was not built (no C++ compiler at install)"
    if not hasattr(_fastloop, "CarryChain"):
        return "this build of the engine has no closed chain (rebuild the extension)"
    if not hasattr(_fastloop, "ChainSpec"):
        return "this build of the engine predates its named spec (rebuild the extension)"
    slow = loop.python_only_terms()
    if slow:
        return f"the terms {slow} have no compiled form"
    system = loop.system
    other = sorted({f"{t.describe()}: {type(p).__name__}" for t in loop.terms
                    for p in t.primitives(system) if not isinstance(p, CHAIN_ENGINE_RUNS)})
    if other:
        return (f"the terms {other} have primitives the closed-chain engine does not run "
                f"(it runs {[c.__name__ for c in CHAIN_ENGINE_RUNS]})")
    if system.nq != chain.nq_arms or system.nv != chain.nv_arms:
        return "the controller's arms are not the chain's"
    model = chain.model
    bad = sorted({model.joints[j].shortname() for j in range(1, chain.object_joint)
                  if model.joints[j].shortname() not in AXES})
    if bad:
        return f"it runs arms of revolute joints about x, y or z only, and these have {bad}"
    return None


def chain_fields(chain: Any, system: Any) -> dict[str, Any]:
    """The fields of the engine's ``ChainSpec`` for ``chain`` held by the arms of ``system``."""
    model = chain.model
    obj = model.inertias[chain.object_joint]
    hands = [model.frames[f] for f in system.ee_frame_ids]
    prox = chain.prox
    return dict(
        arms=_engine.joint_specs(model, chain.object_joint),  # the arms' joints
        object_joint="planar" if chain.planar else "free_flyer",
        object_placement=model.jointPlacements[chain.object_joint].homogeneous,
        object_mass=float(obj.mass), object_lever=np.array(obj.lever),
        object_inertia=np.array(obj.inertia), gravity=np.array(model.gravity.linear),
        armature=np.array(model.armature), hand_parents=[int(f.parentJoint) for f in hands],
        hand_placements=[f.placement.homogeneous for f in hands],
        grasp_placements=[M.homogeneous for M in chain.grasp_placements],
        arm_roots=[int(r) for r in system._arm_roots], baumgarte_Kp=float(chain.gains.Kp),
        baumgarte_Kd=float(chain.gains.Kd), accuracy=float(prox.absolute_accuracy),
        mu=float(prox.mu), max_iter=int(prox.max_iter),
        v_starts=[sl.start for sl in system.v_slices],
        v_sizes=[sl.stop - sl.start for sl in system.v_slices],
        task_dim=int(system.task_dim))


def new_chain(spec: Any) -> Any:
    """The engine's ``CarryChain`` of a ``ChainSpec`` (:func:`~coopreach.sim.compiled.fill_spec`).

    Raises
    ------
    DimensionError
        If a field of ``spec`` is missing or out of range (the engine's own check: the
        message names the field, what it received and what it expected).
    """
    try:
        return _fastloop.CarryChain(spec)
    except ValueError as exc:
        raise DimensionError(f"the compiled engine's chain spec: {exc}") from None


def compile_chain(chain: Any, loop: Any) -> Any:
    """The compiled twin of ``chain`` under ``loop`` (a ``CarryChain``), or ``None``.

    See :func:`why_not_chain_compiled` for the reason when it is ``None``.
    """
    if why_not_chain_compiled(chain, loop) is not None:
        return None
    system = loop.system
    fast = new_chain(_engine.fill_spec(_fastloop.ChainSpec, chain_fields(chain, system)))
    form = combine_chain([p for t in loop.terms for p in t.primitives(system)], system.nv,
                         system.task_dim)
    fast.set_linear(form.A, form.B, form.c, form.D)
    if form.hands:
        fast.set_hands(form.K_hands, form.D_hands, form.c_hands)
    fast.set_squeeze(form.squeeze)
    for s in form.springs:
        fast.add_spring(int(s.side), np.asarray(s.Kp, dtype=float),
                        np.asarray(s.x_d, dtype=float), float(s.r0))
    for side, on in enumerate(form.gravity):
        if on:
            fast.set_gravity(side)
    for o in form.orientations:
        fast.add_orientation(int(o.side), o.Ko, o.Do, np.asarray(o.R_d, dtype=float))
    return fast


def run_chain(fast: Any, q: Any, v: Any, dt: float, every: int, n_out: int,
              progress: Any = None) -> dict[str, Any]:
    """simulate_carry's samples from the engine, in chunks when ``progress`` is given.

    Returns the engine's arrays (``Q``, ``V``, ``D``, ``lam``, ``F``, ``X``, ``Xo``,
    ``potential``, ``drift``, ``E``, ``power``; N rows each), their sample times ``t`` and
    ``filled``, the samples filled before a non-finite state.
    """
    chunk = max(1, (n_out - 1) // 50) if progress is not None else max(1, n_out - 1)
    parts: list[dict[str, Any]] = []
    i0, d0, filled = 0, 0.0, 1
    while True:
        n = min(chunk, n_out - 1 - i0) + 1
        run = fast.run(np.asarray(q, dtype=float), np.asarray(v, dtype=float), dt, every, n)
        arrays = {k: getattr(run, k) for k in CHAIN_ARRAYS}
        arrays["D"] = arrays["D"] + d0
        parts.append({k: (val if i0 == 0 else val[1:]) for k, val in arrays.items()})
        if run.filled < n:
            filled = i0 + run.filled
            break
        filled = i0 + n
        i0 += n - 1
        if progress is not None:
            progress(i0 * every * dt)
        if i0 >= n_out - 1:
            break
        q, v, d0 = arrays["Q"][-1], arrays["V"][-1], float(arrays["D"][-1])
    out = {k: np.concatenate([p[k] for p in parts])[:filled] for k in parts[0]}
    out["filled"] = filled
    out["t"] = np.arange(filled) * (every * dt)
    return out
