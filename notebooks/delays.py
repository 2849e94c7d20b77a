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
# # Delayed couplings (issue 13): where seed 000's delayed spring is stable
#
# Seed 000's mirror spring (P+d) runs across a constant delay T each way, with the joint
# damping scaled, K_d = s·diag(4, 1) N·m·s/rad. Each run is classified converged, growing or
# diverged and set beside the exact boundary s*(T) of the linearised pair
# (`coopreach.delays.boundary`) and the sufficient bound of SPEC §6.1, s > 20 T.

# %%
import os
import tempfile
from pathlib import Path

from IPython.display import Image, display

from coopreach.studies import delay as delay_study

T_FINAL = float(os.environ.get("COOPREACH_T_FINAL", "20"))  # the tests shorten the runs
sc, pair = delay_study.seed000_pair()

# %% [markdown]
# ## The map: simulated verdicts against both boundaries

# %%
record = delay_study.stability_map([0.05, 0.2], [0.5, 0.8, 1.0, 1.2], t_final=T_FINAL, pair=pair)
for T, s, verdict, s_star, s_suff in record.rows():
    print(f"T = {T:4.2f} s  s = {s:4.2f}  {verdict:10s}  s* = {s_star:.3f}  sufficient s = {s_suff:.2f}")
print("agrees with the exact boundary everywhere:", bool(record.agrees_with_exact().all()))
display(Image(filename=str(delay_study.plot_stability_map(record, Path(tempfile.mkdtemp()) / "delay_map.png", pair=pair))))

# %% [markdown]
# ## The largest delay the deck's gains (s = 1) tolerate

# %%
table = delay_study.tolerated_delay_table(delays=(0.05, 0.2, 1.0), t_final=3 * T_FINAL, pair=pair)
print(f"sufficient (SPEC §6.1): T < {table['sufficient_s']:.3f} s")
print(f"exact:                  T < {table['exact_s']} s  (sup_T s*(T) = {table['max_exact_scale']:.4f} < 1)")
for T, verdict in table["simulated"]:
    print(f"simulated at T = {T:4.2f} s: {verdict}")

# %% [markdown]
# ## Velocity coupling on seed 001's heavy-left pair across a delay

# %%
for row in delay_study.velocity_delay_table(t_final=T_FINAL):
    print("  ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in row.items()))
