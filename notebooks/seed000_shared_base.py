# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Seed 000: cooperative reaching of two 2-link arms on one base
#
# Two copies of arm A (L = 0.2, 0.2 m; m = 12.27, 2.083 kg) share a base at the origin and
# reach x_d = (0.3, 0) m with Arimoto's law u = −K_d q̇ − Jᵀ K_p (x − x_d), coupled by the
# mirror spring τ̄_L = −K_c (q_L + q_R), τ̄_R = −K_c (q_L + q_R) (000-eq12), K_c = K_p λ = 20 I.
# The deck claims both arms reach the target and end mirror-symmetric (q_L = −q_R), with a
# storage function that never increases. We check each claim in numbers.

# %%
import os

import numpy as np

from coopreach import DualArm, load_arm, reaching_loop, simulate
from coopreach.plotting import plot_paths, plot_reach_errors, plot_storage, plot_sync_errors

T_FINAL = float(os.environ.get("COOPREACH_T_FINAL", "60"))  # the tests shorten the run

# %% [markdown]
# ## The arms: Pinocchio model, checked against the closed form (000-eq14, eq15)

# %%
left = load_arm("planar_2link_a", "end_point", name="left")
right = load_arm("planar_2link_a", "end_point", name="right")
pair = DualArm.from_arms(left, right)
q = np.radians([30.0, 45.0])
L1 = L2 = 0.2
x_closed = np.array([L1 * np.cos(q[0]) + L2 * np.cos(q.sum()), L1 * np.sin(q[0]) + L2 * np.sin(q.sum())])
print("x(q) Pinocchio :", left.end_point(q))
print("x(q) eq 14     :", x_closed)
print("M(q) =\n", left.mass_matrix(q))
assert np.allclose(left.end_point(q), x_closed, atol=1e-12)

# %% [markdown]
# ## Mirror spring coupling, joint spring and no coupling

# %%
q0 = pair.join(np.radians([-90.0, 0.0]), np.radians([80.0, 0.0]), "q")
runs = {}
for label, kind, S in (("mirror", "spring", -1.0), ("joint", "spring", 1.0), ("none", "none", -1.0)):
    loop = reaching_loop(pair, x_d=[0.3, 0.0], Kp=[40, 40], Kd=[4, 1], coupling=kind, lam=0.5, sign_map=S)
    runs[label] = simulate(loop, q0, np.zeros(4), t_final=T_FINAL,
                           info={"scenario": "seed 000", "coupling_label": label},
                           sign_map=-np.ones(2))
for label, traj in runs.items():
    m = traj.metrics()
    print(f"{label:7s} final errors {m['final_error_left_m']:.1e} / {m['final_error_right_m']:.1e} m, "
          f"|q_L + q_R| final {np.linalg.norm(traj.q_left[-1] + traj.q_right[-1]):.1e} rad, "
          f"max storage increase {m['storage_max_increase_J']:.1e} J")

# %% [markdown]
# ## The deck's claims, in numbers

# %%
mirror = runs["mirror"]
print("both arms at the target:", mirror.final_reach_error("left"), mirror.final_reach_error("right"))
print("mirror-symmetric end, |q_L + q_R|:", np.linalg.norm(mirror.q_left[-1] + mirror.q_right[-1]))
print("storage never increases: largest step", np.diff(mirror.storage).max())
print("power balance V + ∫diss − V(0), max |.|:", np.abs(mirror.power_balance_residual()).max(), "J")

# %%
plot_paths(runs, system=pair)

# %%
plot_reach_errors(runs)

# %%
plot_sync_errors(runs)

# %%
plot_storage(runs)
