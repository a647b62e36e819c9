"""Figures (matplotlib is imported here only, never by the core).

- :mod:`~optnav.plotting.simulation`: the paper's figures of a closed-loop run;
- :mod:`~optnav.plotting.convergence`: Theorem 1 heat maps and log-log gap plots.
"""

from __future__ import annotations

from optnav.plotting.convergence import plot_gap_heatmap, plot_gap_loglog, save_convergence_figures
from optnav.plotting.simulation import (
    FIGURES,
    plot_all,
    plot_distance,
    plot_eps,
    plot_headings,
    plot_messages,
    plot_rate,
    plot_speeds,
    plot_trajectories,
    save_figure,
)

__all__ = [
    "FIGURES",
    "plot_all",
    "plot_distance",
    "plot_eps",
    "plot_gap_heatmap",
    "plot_gap_loglog",
    "plot_headings",
    "plot_messages",
    "plot_rate",
    "plot_speeds",
    "plot_trajectories",
    "save_convergence_figures",
    "save_figure",
]
