"""Reception probability ``P(d)`` and collision-risk rate ``C(d)`` models.

Each model owns what is known of it: value, derivatives, integral (closed form where one
exists), shape and curvature flags, and breakpoints. Solvers read these capabilities; they
never switch on a model's class.

- :mod:`~optnav.models.base`: the :class:`Model` protocol, the registry and TOML construction;
- :mod:`~optnav.models.paper`: the paper's ``1/(offset + d)`` and ``scale/d``;
- :mod:`~optnav.models.exponential`: ``p0 * exp(-d/L)``;
- :mod:`~optnav.models.logistic`: ``p0 / (1 + exp((d - midpoint)/width))``;
- :mod:`~optnav.models.power`: ``scale / d**power`` (the 1/d^2 risk);
- :mod:`~optnav.models.callable`: user functions;
- :mod:`~optnav.models.acoustic`: a physical acoustic link with modem presets;
- :mod:`~optnav.models.tabulated`: monotone fits to sea-trial tables.
"""

from __future__ import annotations

from optnav.models.acoustic import AcousticReception
from optnav.models.base import Model, ReceptionModel, RiskModel, model_from_dict, register_model
from optnav.models.callable import CallableReception, CallableRisk
from optnav.models.exponential import ExponentialReception
from optnav.models.logistic import LogisticReception
from optnav.models.paper import ReciprocalReception, ReciprocalRisk
from optnav.models.power import PowerRisk
from optnav.models.tabulated import TableReception, TableRisk

__all__ = [
    "AcousticReception",
    "CallableReception",
    "CallableRisk",
    "ExponentialReception",
    "LogisticReception",
    "Model",
    "PowerRisk",
    "ReceptionModel",
    "ReciprocalReception",
    "ReciprocalRisk",
    "RiskModel",
    "TableReception",
    "TableRisk",
    "model_from_dict",
    "register_model",
]
