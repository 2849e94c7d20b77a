"""The generated dynamics' expressions (coopreach.codegen.symbolic) against native Pinocchio.

Each robot's ``kinematics``, ``gravity`` and ``aba`` (CasADi SX functions, evaluated here by
CasADi's interpreter: the compiled C is the same expressions) agree with ``pin.aba``, the
end frames' placements and ``LOCAL_WORLD_ALIGNED`` Jacobians (``updateFramePlacements``,
``getFrameJacobian``) and ``pin.computeGeneralizedGravity``, and each arm's energies with
CRBA's block of M and the bodies' potential (as the engine's diagnostics take them), at
random states to 1e-12 relative: the two evaluate the same algorithms in a different order
of floating-point operations (and the generated code snaps placements' round-off, ≤ 1e-15),
and on these models the round-off measured is ~1e-15 relative; 1e-12 leaves three decades
for other machines and still fails on any wrong term (a missing armature, a
mis-transformed inertia are errors of 1e-3 or more).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from coopreach import scenarios
from coopreach.codegen import dynamics_functions
from coopreach.exceptions import ModelError
from coopreach.robots.catalogue import build_dual_arm

REL = 1e-12
"""Relative agreement with native Pinocchio (module docstring)."""
ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def _energies(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
              arms: list[tuple[int, int]]) -> np.ndarray:
    """Each arm's ½ v_iᵀ M_ii v_i (CRBA) and −Σ m g·c, as the engine's diagnostics."""
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    pin.forwardKinematics(model, data, q)
    K = [0.5 * v[a:a + n] @ M[a:a + n, a:a + n] @ v[a:a + n] for a, n in arms]
    P = [0.0] * len(arms)
    for j in range(1, model.njoints):
        for i, (a, n) in enumerate(arms):
            if a <= model.joints[j].idx_v < a + n:
                Ij = model.inertias[j]
                P[i] -= Ij.mass * model.gravity.linear @ data.oMi[j].act(Ij.lever)
    return np.array(K + P)


def _agree(model: pin.Model, frames: list[int], n_states: int = 4,
           arms: list[tuple[int, int]] | None = None) -> float:
    """The worst relative disagreement over random states (accelerations, x, J, g, K, P)."""
    arms = [(0, model.nv)] if arms is None else arms
    F = dynamics_functions(model, frames, arms)
    data = model.createData()
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(n_states):
        q = rng.uniform(-2.0, 2.0, model.nq)
        v = rng.uniform(-2.0, 2.0, model.nv)
        tau = rng.uniform(-5.0, 5.0, model.nv)
        a = pin.aba(model, data, q, v, tau)
        cs = np.r_[np.cos(q), np.sin(q)]
        x, J = (np.asarray(o) for o in F["kinematics"](q, cs))
        a_gen = np.asarray(F["aba"](q, v, tau, cs)).ravel()
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        x_ref = np.concatenate([data.oMf[f].translation for f in frames])
        J_ref = np.hstack([pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)[:3]
                           for f in frames])
        g = pin.computeGeneralizedGravity(model, data, q)
        g_gen = np.asarray(F["gravity"](q, cs)).ravel()
        KP = np.concatenate([np.asarray(o).ravel() for o in F["energies"](q, v, cs)])
        KP_ref = _energies(model, data, q, v, arms)
        for mine, theirs in ((a_gen, a), (x.ravel(), x_ref), (J, J_ref), (g_gen, g),
                             (KP, KP_ref)):
            scale = max(1.0, float(np.abs(theirs).max()))
            worst = max(worst, float(np.abs(mine - theirs).max()) / scale)
    return worst


def _pair(system: object) -> dict:
    model = system.model  # type: ignore[attr-defined]
    return dict(model=model, frames=[int(f) for f in system.ee_frame_ids],  # type: ignore
                arms=[(sl.start, sl.stop - sl.start)
                      for sl in system.v_slices])  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", ["planar2-shared-base", "planar2-shoulders"])
def test_planar_pairs_agree_with_pinocchio(name: str) -> None:
    assert _agree(**_pair(scenarios.get(name).system)) < REL


@pytest.mark.parametrize("robot", ["panda_pair", "talos", "baxter"])
def test_catalogue_robots_agree_with_pinocchio(robot: str) -> None:
    assert _agree(**_pair(build_dual_arm(robot)), n_states=2) < REL


def test_a_users_urdf_agrees_with_pinocchio() -> None:
    model = pin.buildModelFromUrdf(str(ROOT / "urdf" / "planar_4link.urdf"))
    model.armature[:] = 0.01
    assert _agree(model, [model.getFrameId("end_point"), model.getFrameId("link2")]) < REL


def _tree() -> pin.Model:
    """A branching tree of prismatic and revolute joints, about unit axes and others."""
    rng = np.random.default_rng(3)
    model = pin.Model()
    joints = [pin.JointModelRZ(), pin.JointModelPX(),
              pin.JointModelRevoluteUnaligned(np.array([0.6, 0.0, 0.8])),
              pin.JointModelPrismaticUnaligned(np.array([0.0, 0.6, -0.8])),
              pin.JointModelRY(), pin.JointModelPZ()]
    parents = [0, 1, 2, 1, 4, 0]  # joint 4 branches off joint 1; joint 6 off the universe
    for i, (jm, parent) in enumerate(zip(joints, parents, strict=True)):
        M = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.3)
        jid = model.addJoint(parent, jm, M, f"j{i}")
        A = rng.normal(size=(3, 3))
        model.appendBodyToJoint(jid, pin.Inertia(float(rng.uniform(0.5, 2.0)),
                                                 rng.normal(size=3) * 0.1,
                                                 A @ A.T + np.eye(3) * 0.1), pin.SE3.Identity())
    model.armature[:] = rng.uniform(0.0, 0.2, model.nv)
    for j in (3, 5, 6):  # frames at a random placement on three of the joints
        M = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.2)
        model.addFrame(pin.Frame(f"tip{j}", j, M, pin.FrameType.OP_FRAME))
    return model


def test_prismatic_and_unaligned_joints_on_a_tree_agree_with_pinocchio() -> None:
    model = _tree()
    tips = [model.getFrameId(f"tip{j}") for j in (3, 5, 6)]
    assert _agree(model, tips, arms=[(0, 2), (2, 4)]) < REL


def test_the_check_fails_on_a_wrong_model() -> None:
    """The comparison can fail: the expressions of one model against another's numbers."""
    model = _tree()
    other = _tree()
    other.armature[:] += 0.05
    F = dynamics_functions(other, [other.getFrameId("tip3")])
    q, v, tau = np.full(model.nq, 0.3), np.full(model.nv, 0.2), np.ones(model.nv)
    a = pin.aba(model, model.createData(), q, v, tau)
    cs = np.r_[np.cos(q), np.sin(q)]
    assert np.abs(np.asarray(F["aba"](q, v, tau, cs)).ravel() - a).max() > 1e3 * REL


def test_an_unsupported_joint_is_a_model_error() -> None:
    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    with pytest.raises(ModelError, match="JointModelSpherical.*dynamics='pinocchio'"):
        dynamics_functions(model, [0])
