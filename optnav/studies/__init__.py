"""Studies built on the solvers and the simulation.

- :mod:`~optnav.studies.convergence`: Theorem 1 measured (``V(n_e, N_e)`` against ``V*``);
- :mod:`~optnav.studies.sweeps`: parameter and seed sweeps, serial or on Dask.
"""

from __future__ import annotations

from optnav.studies.convergence import convergence_study
from optnav.studies.sweeps import sweep

__all__ = ["convergence_study", "sweep"]
