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
# # Carrying together: two planar arms hold one bar
#
# Seed 001's 2-link arms B stand at shoulders y = ∓0.15 m in the vertical frontal plane and
# hold a 0.30 m, 0.5 kg bar pinned at its ends. Arms and bar form one closed kinematic
# chain: Pinocchio's constraint dynamics with Baumgarte correction, integrated with RK4 at
# 1 ms (`coopreach.carry`). The cooperative controller acts in the task space of the two
# hands: a spring-damper on their midpoint (the bar's centre of mass) towards the target,
# a spring-damper holding their distance, a 5 N squeeze along the bar, and each hand
# carrying half the bar's weight. The run starts grasped at rest, lifts the bar by 0.10 m
# and shifts it 0.05 m sideways. We check that the constraints hold, that the energy
# balances, that the hands' forces match the statics and that the squeeze is the one
# commanded.

# %%
import os

import numpy as np
from IPython.display import display

from coopreach import scenarios
from coopreach.carry import (
    BaumgarteGains,
    CarriedObject,
    CarryGains,
    ClosedChain,
    carry_loop,
)
from coopreach.plotting import new_figure  # a Figure that shows itself, no pyplot
from coopreach.sim import simulate_carry

T_FINAL = float(os.environ.get("COOPREACH_T_FINAL", "10"))
sc = scenarios.get("planar2-shoulders-carry")  # the arms, their plane and the grasp posture
arms = sc.system
bar = CarriedObject.bar(0.30, 0.5, radius=0.015)
chain, q0 = ClosedChain.grasp(arms, bar, sc.q0_arms(arms), plane=sc.plane,
                              gains=BaumgarteGains.critical(20.0))
print(chain)
print(f"bar: {bar.mass} kg, grasp points {bar.grasp_left} and {bar.grasp_right} m")

# %% [markdown]
# ## The controller and the run
#
# The target is the bar's centre 0.10 m higher and 0.05 m to the side; the hands' relative
# position is held as it is at the grasp.

# %%
x_left, x_right = arms.end_points(q0[: chain.nq_arms])
x_start = chain.object_placement(q0).translation
x_d = x_start + np.array([0.0, 0.05, 0.10])
gains = CarryGains(Ka=200.0, Da=30.0, Kr=200.0, Dr=20.0, squeeze=5.0, Kd=(0.5, 0.2))
loop = carry_loop(arms, gains, x_d, x_right - x_left, bar.mass, chain.gravity)
traj = simulate_carry(chain, loop, q0, np.zeros(chain.nv), T_FINAL)
m = traj.metrics()
print(f"{T_FINAL:g} s, {len(traj.t)} samples, {m['n_evaluations']:.0f} constraint-dynamics calls")

# %% [markdown]
# ## The bar's path and the internal force

# %%
fig, axes = new_figure(1, 2, width=10, height=4)
ax = axes[0]
ax[0].plot(traj.x_object[:, 1], traj.x_object[:, 2], label="bar centre")
ax[0].plot(*x_start[1:], "ko", label="start")
ax[0].plot(*x_d[1:], "r+", markersize=12, label="target")
ax[0].set(xlabel="y [m]", ylabel="z [m]", title="the bar's centre in the frontal plane",
          aspect="equal")
ax[0].legend()
ax[1].plot(traj.t, traj.squeeze, label="measured")
ax[1].axhline(traj.squeeze_command, ls=":", color="k", label="command")
ax[1].set(xlabel="t [s]", ylabel="internal force [N]", title="squeeze along the bar")
ax[1].legend()
display(fig)

# %% [markdown]
# ## The checks
#
# The constraint drift (hand to grasp point) and the energy balance V(t) + D(t) − V(0) are
# integration error; the statics compare the hands' forces at a hold with half the weight
# on each hand ± the squeeze along the bar.

# %%
hold = sc.hold_statics_error()
full = T_FINAL >= 10.0  # the tracking bounds are the 10 s run's; shortened runs skip them
checks = [
    ("constraint drift max [m]", m["constraint_drift_max_m"], 1e-6),
    ("energy balance residual [J]", m["energy_balance_residual_J"], 1e-7),
    ("statics at the hold [N]", hold, 1e-9),
    ("object error at the end [m]", m["object_final_error_m"], 1e-4 if full else None),
    ("internal-force error at the end [N]", m["internal_force_error_final_N"],
     1e-4 if full else None),
]
for label, value, bound in checks:
    verdict = "(shortened run)" if bound is None else (
        f"(bound {bound:g}) {'ok' if value <= bound else 'FAILED'}")
    print(f"{label:38s} {value:9.2e}  {verdict}")
print(f"settles within 1 mm of the target after {m['object_settle_time_1mm_s']:.2f} s")
assert all(bound is None or value <= bound for _, value, bound in checks)
