"""The closed loop over consecutive planning windows (section 5 of the paper).

- :mod:`~optnav.simulation.scenarios`: the paper's Scenarios I-III as :class:`ScenarioConfig`;
- :mod:`~optnav.simulation.budget`: per-window risk budgets (eps policies);
- :mod:`~optnav.simulation.closed_loop`: :func:`simulate` and its :class:`SimulationResult`.
"""

from __future__ import annotations

from optnav.simulation.budget import FixedEps, FractionEps, MissionBudget
from optnav.simulation.closed_loop import SimulationResult, simulate
from optnav.simulation.scenarios import ScenarioConfig, scenario

__all__ = ["FixedEps", "FractionEps", "MissionBudget", "ScenarioConfig", "SimulationResult", "scenario",
           "simulate"]
