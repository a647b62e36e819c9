"""optnav: optimal USV navigation for acoustic data offload from an AUV.

Plans the distance profile ``D(t)`` between an unmanned surface vehicle and a submerged
autonomous underwater vehicle so that as many acoustic messages as possible are received while
the collision-risk integral stays within a budget (Savkin, Verma and Anstee, *Drones* 6(1):27,
2022), three ways that agree: the paper's complete enumeration, an exact discrete solver, and
a continuous trajectory optimisation with a certified global optimality gap.
"""

from __future__ import annotations

from typing import Any

from optnav.errors import (
    InfeasibleError,
    InvalidParameterError,
    MissingDependencyError,
    OptnavError,
    ProblemTooLargeError,
    ScaleError,
    SolverError,
    TimeLimitError,
    VerificationError,
)
from optnav.evaluate import Evaluation, evaluate_path, evaluate_rates, piece_risk
from optnav.models import (
    AcousticReception,
    CallableReception,
    CallableRisk,
    ExponentialReception,
    LogisticReception,
    Model,
    PowerRisk,
    ReceptionModel,
    ReciprocalReception,
    ReciprocalRisk,
    RiskModel,
    TableReception,
    TableRisk,
    model_from_dict,
    register_model,
)
from optnav.navigation.kinematics import AUV, USV
from optnav.navigation.ratebound import SpeedRateBound
from optnav.navigation.tracking import TrackingConfig
from optnav.plan import Plan, Status
from optnav.problem import DistanceProblem, RateBound, paper_problem
from optnav.simulation.budget import FixedEps, FractionEps, MissionBudget
from optnav.simulation.closed_loop import SimulationResult, simulate
from optnav.simulation.scenarios import ScenarioConfig, scenario
from optnav.solvers import (
    DISCRETE_METHODS,
    METHODS,
    Method,
    register_method,
    solve,
    solve_continuous,
    solve_discrete,
)

__version__ = "0.1.0"

#: Names whose modules import pandas or Dask: loaded on first use, so ``import optnav`` stays light.
_LAZY = {"convergence_study": "optnav.studies.convergence", "sweep": "optnav.studies.sweeps"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'optnav' has no attribute {name!r}")

__all__ = [
    "AUV",
    "DISCRETE_METHODS",
    "METHODS",
    "USV",
    "AcousticReception",
    "CallableReception",
    "CallableRisk",
    "DistanceProblem",
    "Evaluation",
    "ExponentialReception",
    "FixedEps",
    "FractionEps",
    "InfeasibleError",
    "InvalidParameterError",
    "LogisticReception",
    "Method",
    "MissingDependencyError",
    "MissionBudget",
    "Model",
    "OptnavError",
    "Plan",
    "PowerRisk",
    "ProblemTooLargeError",
    "RateBound",
    "ReceptionModel",
    "ReciprocalReception",
    "ReciprocalRisk",
    "RiskModel",
    "ScaleError",
    "ScenarioConfig",
    "SimulationResult",
    "SolverError",
    "SpeedRateBound",
    "Status",
    "TableReception",
    "TableRisk",
    "TimeLimitError",
    "TrackingConfig",
    "VerificationError",
    "__version__",
    "convergence_study",
    "evaluate_path",
    "evaluate_rates",
    "model_from_dict",
    "paper_problem",
    "piece_risk",
    "register_method",
    "register_model",
    "scenario",
    "simulate",
    "solve",
    "solve_continuous",
    "solve_discrete",
    "sweep",
]
