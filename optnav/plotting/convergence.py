"""Figures of the Theorem 1 study: log-log gap against ``n_e`` and ``N_e``, and a heat map.

Imports matplotlib (kept out of :mod:`optnav.studies.convergence`). Each function takes the table of
:func:`optnav.studies.convergence.convergence_study` (one instance) and returns a matplotlib Figure;
:func:`save_convergence_figures` writes both as PNG files atomically.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from optnav.io import atomic_write
from optnav.studies.convergence import fit_rates

__all__ = ["plot_gap_heatmap", "plot_gap_loglog", "save_convergence_figures"]


def _figure(**kwargs: Any) -> Any:
    """A new Figure without pyplot's global state (no backend is selected or changed)."""
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def _gap_for_plot(table: pd.DataFrame) -> pd.Series:
    """The point gap where it is resolved, ``nan`` elsewhere."""
    return table["gap"].where(table["gap_resolved"].astype(bool))


def plot_gap_loglog(table: pd.DataFrame, *, title: str | None = None) -> Any:
    """Two log-log panels: gap against ``n_e`` (one line per ``N_e``) and against ``N_e``.

    Points are the resolved gaps ``V* - V`` of exact cells; dashed lines are the least-squares
    fits of :func:`optnav.studies.convergence.fit_rates`, with their slopes in the legend.

    Parameters
    ----------
    table : DataFrame
        One instance's output of ``convergence_study``.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    rates = fit_rates(table)
    gap = _gap_for_plot(table)
    fig = _figure(figsize=(10, 4), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, along, fixed in ((axes[0], "n_e", "N_e"), (axes[1], "N_e", "n_e")):
        plotted = False
        for value, line in table.assign(_gap=gap).groupby(fixed):
            line = line[np.isfinite(line["_gap"]) & (line["_gap"] > 0)].sort_values(along)
            if line.empty:
                continue
            fit = rates[(rates["along"] == along) & (rates["fixed_value"] == value)]
            label = f"{fixed}={value}"
            (pts,) = ax.loglog(line[along], line["_gap"], "o-", label=label)
            plotted = True
            if not fit.empty:
                f = fit.iloc[0]
                xs = np.array([f["x_min"], f["x_max"]], dtype=float)
                ax.loglog(xs, np.exp(f["intercept"]) * xs ** f["slope"], "--",
                          color=pts.get_color(), alpha=0.6,
                          label=f"  fit slope {f['slope']:.2f}")
        ax.set_xlabel(along)
        ax.set_ylabel("gap V* − V")
        ax.set_title(f"gap against {along}")
        ax.grid(True, which="both", alpha=0.3)
        if plotted:
            ax.legend(fontsize=7, ncol=2)
        else:
            ax.text(0.5, 0.5, "no resolved gap\n(continuous bound missing?)",
                    ha="center", va="center", transform=ax.transAxes)
    if title:
        fig.suptitle(title)
    return fig


def plot_gap_heatmap(table: pd.DataFrame, *, title: str | None = None) -> Any:
    """Heat map of ``log10`` of the gap over the ``(n_e, N_e)`` grid.

    Cells show the point gap when it is resolved; otherwise the rigorous lower end of the gap
    interval (marked ``>=``), or the cell's status when neither is known.

    Parameters
    ----------
    table : DataFrame
        One instance's output of ``convergence_study``.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    n_vals = sorted(table["n_e"].unique())
    m_vals = sorted(table["N_e"].unique())
    grid = np.full((len(n_vals), len(m_vals)), np.nan)
    notes = [["" for _ in m_vals] for _ in n_vals]
    for _, r in table.iterrows():
        i, j = n_vals.index(r["n_e"]), m_vals.index(r["N_e"])
        if bool(r["gap_resolved"]):
            grid[i, j] = r["gap"]
            notes[i][j] = f"{r['gap']:.2g}"
        elif np.isfinite(r["gap_lower"]) and r["gap_lower"] > 0:
            grid[i, j] = r["gap_lower"]
            notes[i][j] = f"≥{r['gap_lower']:.2g}"
        else:
            notes[i][j] = "≈0" if r["status"] == "optimal" else str(r["status"])
    fig = _figure(figsize=(1.1 * len(m_vals) + 3, 0.8 * len(n_vals) + 2), layout="constrained")
    ax = fig.subplots()
    with np.errstate(divide="ignore", invalid="ignore"):
        img = ax.imshow(np.log10(grid), origin="lower", cmap="viridis_r", aspect="auto")
    fig.colorbar(img, ax=ax, label="log10 gap V* − V")
    ax.set_xticks(range(len(m_vals)), [str(v) for v in m_vals])
    ax.set_yticks(range(len(n_vals)), [str(v) for v in n_vals])
    ax.set_xlabel("N_e (intervals)")
    ax.set_ylabel("n_e (rate resolution)")
    for i in range(len(n_vals)):
        for j in range(len(m_vals)):
            ax.text(j, i, notes[i][j], ha="center", va="center", fontsize=7, color="black",
                    bbox={"facecolor": "white", "alpha": 0.6, "lw": 0, "pad": 1})
    if title:
        ax.set_title(title)
    return fig


def save_convergence_figures(
    table: pd.DataFrame, out: str | os.PathLike[str], *, prefix: str = "convergence",
    title: str | None = None,
) -> list[Path]:
    """Write ``<prefix>_loglog.png`` and ``<prefix>_heatmap.png`` into ``out``.

    ``out`` and ``prefix`` are checked before any figure is drawn: ``out`` must be a usable
    folder and ``prefix`` a plain name (no separators or ``..``), so the files stay in ``out``.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    InvalidParameterError
        For a prefix that is not a plain name.
    OutputError
        If ``out`` cannot be a writable folder.
    """
    from optnav.io import check_output_folder, safe_name

    folder = check_output_folder(out, "out")
    safe_name(prefix, "prefix")
    written: list[Path] = []
    for name, fn in (("loglog", plot_gap_loglog), ("heatmap", plot_gap_heatmap)):
        fig = fn(table, title=title)
        path = folder / f"{prefix}_{name}.png"
        with atomic_write(path, "wb") as fh:
            fig.savefig(fh, format="png", dpi=110)
        written.append(path)
    return written
