"""optnav: optimal USV navigation for acoustic data offload from an AUV.

Plans the distance profile ``D(t)`` between an unmanned surface vehicle and a submerged
autonomous underwater vehicle so that as many acoustic messages as possible are received while
the collision-risk integral stays within a budget (Savkin, Verma and Anstee, *Drones* 6(1):27,
2022), three ways that agree: the paper's complete enumeration, an exact discrete solver, and
a continuous trajectory optimisation with a certified global optimality gap.
"""

from __future__ import annotations

from .acoustic import AcousticReception
from .budget import FixedEps, FractionEps, MissionBudget
from .continuous import solve_continuous
from .discrete import DISCRETE_METHODS, solve_discrete
from .errors import (
    InfeasibleError,
    InvalidParameterError,
    MissingDependencyError,
    OptnavError,
    ProblemTooLargeError,
    SolverError,
    VerificationError,
)
from .evaluate import Evaluation, evaluate_path, evaluate_rates, piece_risk
from .models import (
    CallableReception,
    CallableRisk,
    ExponentialReception,
    Model,
    ReceptionModel,
    ReciprocalReception,
    ReciprocalRisk,
    RiskModel,
    model_from_dict,
    register_model,
)
from .plan import Plan, Status
from .problem import DistanceProblem, RateBound, paper_problem
from .ratebound import SpeedRateBound
from .scenarios import ScenarioConfig, scenario
from .simulate import SimulationResult, simulate
from .tabulated import TableReception, TableRisk
from .tracking import TrackingConfig
from .vehicles import AUV, USV

__version__ = "0.1.0"

__all__ = [
    "AUV",
    "DISCRETE_METHODS",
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
    "MissingDependencyError",
    "MissionBudget",
    "Model",
    "OptnavError",
    "Plan",
    "ProblemTooLargeError",
    "RateBound",
    "ReceptionModel",
    "ReciprocalReception",
    "ReciprocalRisk",
    "RiskModel",
    "ScenarioConfig",
    "SimulationResult",
    "SolverError",
    "SpeedRateBound",
    "Status",
    "TableReception",
    "TableRisk",
    "TrackingConfig",
    "VerificationError",
    "__version__",
    "evaluate_path",
    "evaluate_rates",
    "model_from_dict",
    "paper_problem",
    "piece_risk",
    "register_model",
    "scenario",
    "simulate",
    "solve_continuous",
    "solve_discrete",
]
