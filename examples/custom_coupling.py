"""Two couplings of your own, defined outside coopreach, run on a scenario and audited.

- ``SpringDamperCoupling``: τ̄_L = −(K_c e + D_c ė), τ̄_R = +S (K_c e + D_c ė). Both parts are
  linear in q and v, so it compiles from the engine's primitives with no C++ change.
- ``SaturatedSpringCoupling``: a spring whose force k e is capped in norm at F_max (a drive
  limit), storage ½ k ‖e‖² inside the cap and F_max ‖e‖ − F_max²/(2k) outside. It is not linear,
  so it runs on the Python reference path, and the run's info says so.

Run it: ``python examples/custom_coupling.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from coopreach import scenarios, simulate
from coopreach.terms import (
    Condition,
    LinearJointBlock,
    LoopState,
    Term,
    coupling_pattern,
    register_term,
)


@register_term
@dataclass(frozen=True, eq=False)
class SpringDamperCoupling(Term):
    """τ̄_L = −(K_c e + D_c ė), τ̄_R = +S (K_c e + D_c ė), e = q_L − S q_R.

    Parameters
    ----------
    sign_map : ndarray, shape (n,)
        Diagonal of S (±1).
    K_c : ndarray, shape (n, n)
        Stiffness [N·m/rad], symmetric positive semi-definite.
    D_c : ndarray, shape (n, n)
        Damping [N·m·s/rad], symmetric positive semi-definite.
    """

    sign_map: np.ndarray
    K_c: np.ndarray
    D_c: np.ndarray
    kind: ClassVar[str] = "spring_damper_coupling"   # its name in the registry
    part: ClassVar[str] = "coupling"                  # its storage is the coupling's

    def _e(self, s: LoopState) -> tuple[np.ndarray, np.ndarray]:
        (L, R), S = s.system.v_slices, self.sign_map
        return s.q[L] - S * s.q[R], s.v[L] - S * s.v[R]

    def _pair(self, s: LoopState, f: np.ndarray) -> np.ndarray:
        tau = np.zeros(s.system.nv)
        tau[s.system.v_slices[0]] = -f
        tau[s.system.v_slices[1]] = self.sign_map * f
        return tau

    def conservative(self, s: LoopState) -> np.ndarray:
        """(−K_c e, +S K_c e): minus the gradient of the storage."""
        return self._pair(s, self.K_c @ self._e(s)[0])

    def dissipative(self, s: LoopState) -> np.ndarray:
        """(−D_c ė, +S D_c ė): its power is minus the dissipation."""
        return self._pair(s, self.D_c @ self._e(s)[1])

    def storage(self, s: LoopState) -> float:
        """½ eᵀ K_c e [J]."""
        e = self._e(s)[0]
        return 0.5 * float(e @ self.K_c @ e)

    def dissipation(self, s: LoopState) -> float:
        """ėᵀ D_c ė [W]."""
        de = self._e(s)[1]
        return float(de @ self.D_c @ de)

    def conditions(self, terms=(), system=None) -> tuple[Condition, ...]:
        """K_c ⪰ 0 and D_c ⪰ 0 (the storage is then ≥ 0 and the damper dissipates)."""
        out = []
        for name, K in (("K_c", self.K_c), ("D_c", self.D_c)):
            ok = bool(np.allclose(K, K.T) and np.linalg.eigvalsh(K).min() >= 0)
            out.append(Condition(f"{name} ⪰ 0", ok, "" if ok else f"{name} is not PSD",
                                 f"use a symmetric non-negative {name}"))
        return tuple(out)

    def primitives(self, system) -> tuple[LinearJointBlock, ...]:
        """One linear block: A from K_c, B and the dissipation form D from D_c."""
        nv, sl, S = system.nv, system.v_slices, self.sign_map
        A = coupling_pattern(nv, sl, S, self.K_c, self.K_c)
        B = coupling_pattern(nv, sl, S, self.D_c, self.D_c)
        return (LinearJointBlock(A, B, np.zeros(nv), B),)   # D = B: it dissipates ėᵀ D_c ė

    @classmethod
    def example(cls, system) -> SpringDamperCoupling:
        """A mirror spring-damper (for the contract tests)."""
        n = system.left.nv
        return cls(-np.ones(n), 20.0 * np.eye(n), 0.5 * np.eye(n))


@register_term
@dataclass(frozen=True, eq=False)
class SaturatedSpringCoupling(Term):
    """A spring k e whose force is capped at ‖k e‖ ≤ F_max [N·m]; storage its integral.

    Parameters
    ----------
    sign_map : ndarray, shape (n,)
    k : float
        Stiffness [N·m/rad].
    F_max : float
        Largest coupling torque norm [N·m].
    """

    sign_map: np.ndarray
    k: float
    F_max: float
    kind: ClassVar[str] = "saturated_spring_coupling"
    part: ClassVar[str] = "coupling"

    def _e(self, s: LoopState) -> np.ndarray:
        (L, R) = s.system.q_slices
        return s.q[L] - self.sign_map * s.q[R]

    def conservative(self, s: LoopState) -> np.ndarray:
        """(−σ(k e), +S σ(k e)), σ the norm cap at F_max."""
        f = self.k * self._e(s)
        norm = float(np.linalg.norm(f))
        if norm > self.F_max:
            f = f * (self.F_max / norm)
        tau = np.zeros(s.system.nv)
        tau[s.system.v_slices[0]] = -f
        tau[s.system.v_slices[1]] = self.sign_map * f
        return tau

    def storage(self, s: LoopState) -> float:
        """The integral of the capped force along e [J]."""
        r = float(np.linalg.norm(self._e(s)))
        r_cap = self.F_max / self.k
        if r <= r_cap:
            return 0.5 * self.k * r * r
        return self.F_max * r - 0.5 * self.F_max * r_cap

    # primitives() is not overridden: None, so runs with this term take the Python path.

    @classmethod
    def example(cls, system) -> SaturatedSpringCoupling:
        """A mirror spring capped at 2 N·m (for the contract tests)."""
        return cls(-np.ones(system.left.nv), 20.0, 2.0)


def audit(name: str, traj) -> None:
    """Print what the theorem promises and what the run measured."""
    m = traj.metrics()
    V0 = float(traj.storage[0])
    print(f"{name}: backend {traj.info['backend']}"
          + (f" (Python-only terms: {traj.info['python_only_terms']})"
             if "python_only_terms" in traj.info else ""))
    print(f"  final reach error L/R {m['final_error_left_m']:.1e} / "
          f"{m['final_error_right_m']:.1e} m, sync error at the end "
          f"{m['sync_error_final_rad']:.1e} rad")
    print(f"  storage: largest rise {m['storage_max_increase_J']:.1e} J of V(0) = {V0:.3g} J; "
          f"power balance |V + ∫diss − V(0)| ≤ {m['power_balance_residual_max_J']:.1e} J")


def main(t_final: float = 30.0) -> dict:
    """Run both couplings on seed 000's pair (shared base, mirror S = −I)."""
    sc = scenarios.get("planar2-shared-base")
    base = sc.closed_loop("none")              # reaching on both arms, no coupling yet
    n = sc.system.left.nv
    S = sc.checked_sign_map
    runs = {}
    for name, term in (
        ("spring-damper", SpringDamperCoupling(S, 20.0 * np.eye(n), 0.5 * np.eye(n))),
        ("saturated spring", SaturatedSpringCoupling(S, 20.0, 2.0)),
    ):
        loop = base.with_terms(term)
        traj = simulate(loop, sc.q0(), np.zeros(sc.system.nv), t_final, sign_map=S)
        audit(name, traj)
        runs[name] = traj
    return runs


if __name__ == "__main__":
    main()
