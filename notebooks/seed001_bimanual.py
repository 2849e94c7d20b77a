# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Seed 001: cooperative reaching for a bimanual robotic system
#
# Humanlike shoulders at y = ∓0.15 m. Each arm runs Arimoto's reaching law; the deck's
# coupling is the velocity interconnection τ̄_L = −D_c ė, τ̄_R = −D_c ė with ė = q̇_L + q̇_R
# and D_c = K_d λ (sign corrected, SPEC §3.2). The output coupling y = q̇ + Λq also
# synchronises positions. The deck claims coupling helps when the arms differ ("M_L, I_L =
# 5 M_L, 5 I_L") and studies a redundant 4-link pair. We measure both.

# %%
import os

import numpy as np

from coopreach import scenarios
from coopreach.plotting import plot_joints, plot_paths, plot_sync_errors

T_FINAL = float(os.environ.get("COOPREACH_T_FINAL", "20"))
for name in scenarios.names():
    sc = scenarios.get(name)
    if sc.source.startswith("seed 001"):
        print(f"{name:30s} {sc.description}")

# %% [markdown]
# ## Non-redundant pair, left arm five times heavier: with and without information sharing

# %%
heavy = scenarios.get("planar2-shoulders-heavy-left")
runs = {c: heavy.simulate(c, t_final=T_FINAL) for c in ("none", "velocity", "output")}
for c, traj in runs.items():
    m = traj.metrics()
    print(f"{c:9s} sync integral {m['sync_error_integral_rad_s']:.4f} rad s, max {m['sync_error_max_rad']:.4f} rad, "
          f"final errors {m['final_error_left_m']:.1e} / {m['final_error_right_m']:.1e} m, "
          f"settle 1 mm {m['settle_time_1mm_left_s']:.2f} / {m['settle_time_1mm_right_s']:.2f} s")
gain = 1 - runs["velocity"].metrics()["sync_error_integral_rad_s"] / runs["none"].metrics()["sync_error_integral_rad_s"]
print(f"velocity coupling lowers the synchronisation-error integral by {100 * gain:.0f} %")

# %%
plot_sync_errors(runs)

# %%
plot_paths(runs, system=heavy.system)

# %% [markdown]
# ## Redundant pair (4 links), left arm twice as heavy: does it end mirror-symmetric?

# %%
red = scenarios.get("planar4-shoulders-heavy-left")
runs4 = {c: red.simulate(c, t_final=T_FINAL) for c in ("none", "velocity", "output")}
for c, traj in runs4.items():
    e = traj.sync_error()[-1]
    print(f"{c:9s} final |q_L + q_R| = {e:.2e} rad -> {'mirror-symmetric' if e < 1e-6 else 'not symmetric'}; "
          f"final postures L {np.round(np.degrees(traj.q_left[-1]), 1)} deg, R {np.round(np.degrees(traj.q_right[-1]), 1)} deg")

# %%
plot_joints(runs4)
