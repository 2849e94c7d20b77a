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
# # Sweep: coupling gain λ against the left-arm mass on the seed 001 pair
#
# The seed 001 deck claims that information sharing (the velocity coupling
# τ̄ = −D_c ė, ė = q̇_L + q̇_R, D_c = K_d λ) helps when the two arms differ. One sweep
# answers where it helps and where it hurts: the non-redundant pair with humanlike shoulders
# (2-link arms B), the left arm's masses and inertias scaled by 0.5 … 10, λ from 0 to 2, each
# run once with the velocity coupling and once without coupling (`none`, the reference).
# The same sweep is `examples/sweep_lambda_mass.toml`, for `coopreach sweep`.

# %%
import os
import tempfile

import numpy as np
from IPython.display import display

from coopreach.plotting import new_figure  # a Figure that shows itself, no pyplot
from coopreach.sweep import SweepSpec, plot_heatmap, run_sweep

T_FINAL = float(os.environ.get("COOPREACH_T_FINAL", "10"))
OUT = os.environ.get("COOPREACH_SWEEP_OUT") or tempfile.mkdtemp(prefix="coopreach-sweep-")
LAMS = [0.0, 0.1, 0.25, 0.5, 1.0, 2.0]
MASS_SCALES = [0.5, 1.0, 2.0, 5.0, 10.0]

spec = SweepSpec.from_dict({
    "sweep": {"scenario": "planar2-shoulders", "mode": "grid",
              "description": "coupling gain against the left-arm mass scale"},
    "grid": {"lam": LAMS, "left_mass_scale": MASS_SCALES, "coupling": ["none", "velocity"]},
    "run": {"t_final": T_FINAL, "dt_out": 0.01, "chunk_size": 8},
})
print(spec.summary())
print(spec.to_toml())

# %% [markdown]
# Runs go to a local process pool (one worker per core); pass `scheduler="tcp://…"` to use
# a Dask cluster instead. The results folder holds the description, one table per chunk and
# the merged table; running the cell again reuses every finished chunk.

# %%
res = run_sweep(spec, OUT, progress=False)
print(res, f"in {res.timing['elapsed_s']:.1f} s -> {res.path}")
assert not res.failed.any(), res["error"][res.failed]

# %% [markdown]
# ## Where coupling helps: the synchronisation error
#
# The synchronisation error ‖q_L + q_R‖ (the arms start mirror-symmetric) integrated over the
# run, with the velocity coupling, and its change against the uncoupled run with the same
# masses. λ = 0 is the uncoupled loop itself (0 %); equal arms (mass scale 1) stay exactly
# symmetric with or without coupling, so both integrals are 0.

# %%
fig, axes = new_figure(1, 2, width=14, height=4.8)
axes = axes[0]
plot_heatmap(res, "sync_error_integral_rad_s", "lam", "left_mass_scale",
             where={"coupling": "velocity"}, ax=axes[0])
plot_heatmap(res, "sync_error_integral_rad_s", "lam", "left_mass_scale",
             where={"coupling": "velocity"}, baseline={"coupling": "none"}, ax=axes[1])
display(fig)

# %% [markdown]
# ## Where coupling hurts: the lighter arm waits for the heavier one
#
# The coupling damps the velocity difference, so it pulls the faster arm back towards the
# slower one. The 1 mm settling time of each arm, against the uncoupled run:

# %%
fig, axes = new_figure(1, 2, width=14, height=4.8)
axes = axes[0]
for ax, side in zip(axes, ("left", "right"), strict=True):
    plot_heatmap(res, f"settle_time_1mm_{side}_s", "lam", "left_mass_scale",
                 where={"coupling": "velocity"}, baseline={"coupling": "none"}, ax=ax)
display(fig)

# %%
fig, axes = new_figure(width=7, height=4.8)
plot_heatmap(res, "peak_torque_left_Nm", "lam", "left_mass_scale",
             where={"coupling": "velocity"}, baseline={"coupling": "none"}, ax=axes[0, 0])
display(fig)


# %% [markdown]
# ## The verdict, cell by cell
#
# For each left-arm mass scale: the change of the synchronisation-error integral and of both
# settling times at every λ > 0, against no coupling (negative = lower = better).

# %%
def change(metric: str) -> np.ndarray:
    """metric(velocity) / metric(none) − 1 [%] on the (mass scale, λ) grid."""
    with np.errstate(divide="ignore", invalid="ignore"):
        coupled = res.pivot(metric, "lam", "left_mass_scale", {"coupling": "velocity"}).Z
        alone = res.pivot(metric, "lam", "left_mass_scale", {"coupling": "none"}).Z
        return np.where((coupled == alone), 0.0, 100.0 * (coupled / alone - 1.0))


sync, settle_l, settle_r = (change(m) for m in ("sync_error_integral_rad_s",
                                                "settle_time_1mm_left_s",
                                                "settle_time_1mm_right_s"))
lam_pos = np.array(LAMS) > 0
for j, m in enumerate(MASS_SCALES):
    s, tl, tr = sync[j, lam_pos], settle_l[j, lam_pos], settle_r[j, lam_pos]
    print(f"left mass x{m:<4g}: sync-error integral {np.nanmin(s):+6.0f} .. "
          f"{np.nanmax(s):+5.0f} %, settling left {np.nanmin(tl):+5.0f} .. "
          f"{np.nanmax(tl):+5.0f} %, right {np.nanmin(tr):+5.0f} .. {np.nanmax(tr):+5.0f} %")

helps = np.nanmax(sync[:, lam_pos]) <= 0
mismatched = np.array(MASS_SCALES) != 1.0
print(f"\ncoupling {'never raises' if helps else 'sometimes raises'} the synchronisation error; "
      f"at the largest λ = {LAMS[-1]:g} it lowers it by {-np.nanmax(sync[mismatched, -1]):.0f} .. "
      f"{-np.nanmin(sync[mismatched, -1]):.0f} % for mismatched arms")
worst = np.unravel_index(np.nanargmax(settle_r), settle_r.shape)
where = f"at left mass x{MASS_SCALES[worst[0]]:g}, λ = {LAMS[worst[1]]:g}"
if np.isinf(settle_r[worst]):
    print(f"it hurts most the lighter right arm: no 1 mm settling within {T_FINAL:g} s {where}")
else:
    print(f"it hurts most the lighter right arm's settling: {settle_r[worst]:+.0f} % {where}")

# %% [markdown]
# What the 10 s runs show:
#
# - **Coupling helps synchronisation everywhere the arms differ**, and the more so the larger λ:
#   the synchronisation-error integral falls by about 12 % at λ = 0.1 and by about 70 % at
#   λ = 2, for a left arm twice as light as for one ten times as heavy. With equal arms the
#   loop stays mirror-symmetric without any coupling; there is nothing to gain.
# - **It speeds up the heavy arm** (left settling 10–35 % sooner from mass ×5 up, λ ≥ 0.5) but
#   **slows the light one**: the right arm's 1 mm settling time grows by 40–100 % at mass ×5
#   and by up to about +190 % at mass ×10 and λ = 2. The coupling synchronises by making the
#   faster arm wait. For a lighter left arm (×0.5) all settling times stay within a few percent.
# - It costs torque: the heavy arm's peak torque rises by up to about 35 % (mass ×10, λ = 2).
#
# So information sharing is worth it when the task needs the arms to move together (a shared
# load, a mirrored gesture); when only each arm's own reaching time matters, the lighter arm
# pays for it.
