# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.7
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Long-horizon planning with optnav as a library
#
# The paper plans 50 s windows by complete search. optnav's solvers reach much further: this
# notebook walks through the API on a horizon far beyond the enumerator's reach.
#
# 1. a problem from a TOML file, with the horizon changed;
# 2. the certified continuous optimum (`optnav.solve_continuous`: a plan, a rigorous upper
#    bound, the gap);
# 3. the exact discrete solver on the same horizon, with a time limit (an exact value, or a
#    bracket stated as such);
# 4. checking a plan independently, sampling its path, exporting it;
# 5. what an infeasible budget tells you.
#
# `OPTNAV_NOTEBOOK_SMALL=1` uses a shorter horizon (what CI does).

# %%
# %matplotlib inline
import os
from pathlib import Path

import numpy as np
import pandas as pd

import optnav
from optnav.io import load_problem

SMALL = os.environ.get("OPTNAV_NOTEBOOK_SMALL") == "1"
T = 500.0 if SMALL else 2000.0  # seconds
N = int(T)  # one message a second, as in the paper
examples = Path.cwd().parent / "examples"

# %% [markdown]
# ## 1. The problem
# The paper's window from `examples/paper.toml`, stretched to `T` seconds, with the risk
# budget scaled with the horizon. Over a long horizon the USV could open the distance well past
# the paper's safe distance `D2 = 110 m`; here `D2` is placed beyond reach (`d0 + h*T`), so that
# the budget, not the cut-off, shapes the plan (profiles crossing `D2` need the continuous
# solver's slower general method).

# %%
base = load_problem(examples / "paper.toml")
problem = base.replace(T=T, N=N, eps=base.eps * T / base.T, D2=base.d0 + base.h * T + 10.0)
problem

# %% [markdown]
# ## 2. The certified continuous optimum
# `solve_continuous` returns a `Plan` whose `upper_bound` is rigorous: no admissible profile,
# however fine, does better.

# %%
plan = optnav.solve_continuous(problem, tol=1e-6)
plan, plan.gap

# %% [markdown]
# ## 3. The exact discrete solver on the same horizon
# The paper's rate resolution `n_e = 5` on `N_e` equal intervals: far beyond complete search
# (`11 ** N_e` profiles). With a time limit the solver returns either the exact optimum or a
# bracket with a rigorous upper bound (status `bracketed`).

# %%
N_e = 10 if SMALL else 40
discrete = optnav.solve_discrete(problem, n_e=5, N_e=N_e, method="exact", time_limit=10.0)
print(f"{11.0 ** N_e:.3g} profiles in the class")
discrete, discrete.status, discrete.upper_bound

# %% [markdown]
# Every discrete class is admissible, so its optimum can never beat the continuous bound:

# %%
pd.DataFrame({
    "plan": ["continuous", f"discrete n_e=5, N_e={N_e}"],
    "value": [plan.value, discrete.value],
    "upper_bound": [plan.upper_bound, discrete.upper_bound],
    "status": [str(plan.status), str(discrete.status)],
    "seconds": [plan.seconds, discrete.seconds],
})

# %% [markdown]
# ## 4. Checking, sampling and exporting a plan
# `verify()` recomputes value, risk, the distance and rate constraints with the independent
# evaluator; `path(t)` samples the profile anywhere; `to_dict()` is JSON-ready.

# %%
ev = plan.verify()
print(ev.feasible, ev.value, ev.risk, ev.min_distance, ev.max_abs_rate)
t = np.linspace(0.0, problem.T, 6)
pd.DataFrame({"t (s)": t, "continuous D (m)": plan.path(t), "discrete D (m)": discrete.path(t)})

# %%
{k: v for k, v in plan.to_dict().items() if k not in ("distance", "knot_times", "knot_values")}

# %% [markdown]
# ## 5. An infeasible budget says which budget would work

# %%
try:
    optnav.solve_discrete(problem.replace(eps=0.1), n_e=2, N_e=5, method="exact")
except optnav.InfeasibleError as err:
    print(err)
    print("smallest feasible eps:", err.min_risk)
