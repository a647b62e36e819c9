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
# # The paper's three scenarios and their figures
#
# Savkin, Verma and Anstee (*Drones* 6(1):27, 2022), section 5: an AUV runs the sliding-mode
# heading law and NL1; the USV aligns its heading with the AUV's, then, in each window of
# 50 s, plans the distance profile `D(t)` (the discrete class `n_e = N_e = 5`, solved exactly)
# and follows it with the speed law NL2. Scenario I is noise-free; Scenario II adds white noise
# to both motion models; Scenario III adds speed noise and a sea-wave sinusoid to the USV speed.
#
# Scenarios II and III run optnav's closed loop by default (replanning every second, LOS
# guidance, a barrier filter at `D_safe = D1 + margin`, a risk reserve and governor;
# docs/simulation.md section 11); `closed_loop=None` gives the paper's open-loop law.
#
# Everything below calls optnav: `optnav.scenario`, `optnav.simulate`, `optnav.plotting`.
# Set `OPTNAV_NOTEBOOK_SMALL=1` to run two windows only (what CI does).

# %%
# %matplotlib inline
import os

import pandas as pd

import optnav
from optnav import plotting
from optnav.plotting.simulation import plot_compare

SMALL = os.environ.get("OPTNAV_NOTEBOOK_SMALL") == "1"
size = {"K": 2} if SMALL else {}
SEED = 0

# %% [markdown]
# ## Simulate the three scenarios
# One seeded run each (the seed fixes the disturbances and the message realisation).

# %%
results = {k: optnav.simulate(optnav.scenario(k, **size), seed=SEED) for k in (1, 2, 3)}
keys = ["messages_expected_nl1_nl2", "messages_expected_nl1", "message_gain", "min_distance",
        "time_saturated", "tracking_error_rms", "seconds"]
pd.DataFrame({results[k].config.name: {key: results[k].summary()[key] for key in keys}
              for k in results})

# %% [markdown]
# ## Scenario I: every figure type of the paper
# Headings (figs. 1-2), speeds (4), the planned rate `e(t)` (3), the distance with its plan
# (5), the per-window budget (6), the cumulative messages with and without NL2 (7), and the
# 3-D trajectories (8).

# %%
for figure in plotting.FIGURES.values():
    display(figure(results[1]))  # noqa: F821 - IPython's display

# %% [markdown]
# ## Scenarios II and III: distance and messages under disturbances

# %%
for k in (2, 3):
    display(plotting.plot_distance(results[k]))  # noqa: F821
    display(plotting.plot_messages(results[k]))  # noqa: F821

# %% [markdown]
# ## The closed loop against the paper's open loop
# Same scenario, same seed: distance with `D1` and the barrier `D_safe`, and each window's
# realised risk (from the true distance) over its budget `eps` (red: over budget).

# %%
open_loop = {k: optnav.simulate(optnav.scenario(k, closed_loop=None, **size), seed=SEED) for k in (2, 3)}
for k in (2, 3):
    display(plot_compare(results[k], open_loop[k]))  # noqa: F821
keys = ["min_distance", "d_safe", "risk_ratio_max", "windows_over_eps", "messages_expected_nl1_nl2"]
pd.DataFrame({f"{r.config.name}{label}": {key: r.summary()[key] for key in keys}
              for label, runs in ((" closed", results), (" open", open_loop))
              for k, r in runs.items() if k > 1})

# %% [markdown]
# ## The other reading of the noise: each sample held 1 s
# The USV's opening authority (`V_max - v = 1.04` m/s) is then below the noise's range-rate
# std (about 2 m/s): the barrier needs a tube of tens of metres, and the messages fall.

# %%
held = {k: optnav.simulate(optnav.scenario(k, noise_period=1.0, **size), seed=SEED) for k in (2, 3)}
pd.DataFrame({r.config.name: {key: r.summary()[key] for key in keys} for r in held.values()})

# %% [markdown]
# ## The plan of each window
# The per-window table: measured start distance, budget, the exact planner's value and risk,
# and the risk actually incurred.

# %%
pd.DataFrame(results[3].summary()["windows"])[
    ["window", "t_start", "d0", "eps", "plan_value", "plan_risk", "risk_realised", "status"]
]
