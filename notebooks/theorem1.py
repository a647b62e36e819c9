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
# # Theorem 1, measured
#
# Theorem 1 of the paper: the optimum `V(n_e, N_e)` of the enumerator's class (rates
# `j*h/n_e` constant on `N_e` equal intervals) converges to the supremum `V*` over all
# admissible distance profiles as `n_e` and `N_e` grow. The paper asserts it; here we measure
# it on the paper's window with certified numbers: each cell's optimum is exact (or a stated
# bracket), `V*` comes with a rigorous upper bound from the continuous solver, and `V` must
# increase along nested classes (`n_e` doubling; `N_e` multiplying).
#
# All numbers come from `optnav.studies.convergence.convergence_study`; figures from
# `optnav.plotting.convergence`. `OPTNAV_NOTEBOOK_SMALL=1` runs a small grid (what CI does).

# %%
# %matplotlib inline
import os

import optnav
from optnav.plotting.convergence import plot_gap_heatmap, plot_gap_loglog
from optnav.studies.convergence import convergence_study, fit_rates, to_markdown

SMALL = os.environ.get("OPTNAV_NOTEBOOK_SMALL") == "1"
n_e_values = (1, 2, 4) if SMALL else (1, 2, 4, 8)
N_e_values = (1, 2, 5) if SMALL else (1, 2, 5, 10, 25, 50)
problem = optnav.paper_problem()
problem

# %% [markdown]
# ## The study
# One row per class. `V` is exact where `status == "optimal"`; `[V_lower, V_upper]` is a
# bracket otherwise. `[V_star_lower, V_star_upper]` brackets the supremum, and
# `[gap_lower, gap_upper]` is the rigorous interval of `V* - V`.

# %%
table = convergence_study(problem, n_e_values, N_e_values, instance="paper",
                          time_limit_per_cell=5.0 if SMALL else 20.0)
table[["n_e", "N_e", "status", "V", "V_lower", "V_upper", "V_star_lower", "V_star_upper",
       "gap", "gap_lower", "gap_upper", "monotone_n_e", "monotone_N_e", "seconds"]]

# %% [markdown]
# The continuous solver's certificate:

# %%
table.attrs["continuous"]

# %% [markdown]
# ## Monotonicity along nested classes
# `"ok"`: proven from the brackets against every nested sub-class in the grid.

# %%
table[["monotone_n_e", "monotone_N_e"]].apply(lambda c: c.value_counts()).fillna(0)

# %% [markdown]
# ## The empirical rate
# Least-squares slopes of `log(gap)` against `log(n_e)` (at fixed `N_e`) and against
# `log(N_e)` (at fixed `n_e`), over exact cells whose gap is resolved above the uncertainty
# of `V*`.

# %%
fit_rates(table)

# %%
plot_gap_loglog(table, title="paper window")

# %%
plot_gap_heatmap(table, title="paper window")

# %% [markdown]
# The same table in Markdown (as `optnav converge` writes it):

# %%
print(to_markdown(table))
