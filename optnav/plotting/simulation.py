"""Every figure type of the paper's section 5, one PNG each (matplotlib is imported only here).

Figures are drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas chosen inside
each function, so no global backend or pyplot state is touched, and written atomically
(:func:`optnav.io.atomic_write`).

========================  ===============================================  =================
file                      content                                          paper figures
========================  ===============================================  =================
``headings.png``          headings of the AUV and of the USV               1-2, 11-12, 22-23
``speeds.png``            speeds of the AUV and the USV                    4, 10, 17
``e.png``                 the planned rate ``e(t)``                        3, 13, 20
``distance.png``          ``d(t)`` with the plan ``D(t)``, ``D1``, ``D2``  5, 9, 18
``eps.png``               ``eps`` per window                               6, 14, 19
``messages.png``          cumulative messages, NL1 vs NL1+NL2              7, 16, 21
``trajectories.png``      3-D trajectories                                 8, 15, 24
========================  ===============================================  =================
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from optnav.io import atomic_write

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from optnav.simulation.closed_loop import SimulationResult

__all__ = [
    "FIGURES",
    "plot_all",
    "plot_distance",
    "plot_eps",
    "plot_headings",
    "plot_messages",
    "plot_rate",
    "plot_speeds",
    "plot_trajectories",
    "save_figure",
]


def _figure(width: float = 7.0, height: float = 4.0) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` as PNG to ``path`` atomically; return the path."""
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png")
    return Path(path)


def _title(result: SimulationResult, what: str) -> str:
    return f"{result.config.name}: {what}"


def plot_headings(result: SimulationResult) -> Figure:
    """Headings of both vehicles (degrees) with ``theta0``; right: zoom on the sign law's chattering.

    Drawn from the full-resolution traces (every integrator step), so the two-step chattering
    of the discrete sign law (amplitude ``W_max dt``) is visible in the zoom.
    """
    tr = result.traces or {
        "t": result.columns["t"],
        "theta_auv": result.columns["theta_auv"],
        "theta_usv": result.columns["theta_usv"],
    }
    t = tr["t"]
    cfg = result.config
    fig = _figure(10.0, 5.5)
    axes = fig.subplots(2, 2, sharex="col", width_ratios=(2.2, 1.0))
    zoom = (t >= cfg.t0 - 0.5) & (t <= cfg.t0 + 0.5)
    for row, (key, label) in enumerate((("theta_auv", "AUV"), ("theta_usv", "USV"))):
        deg = np.degrees(tr[key])
        ax = axes[row, 0]
        ax.plot(t, deg, lw=0.8, label=f"{label} heading")
        ax.axhline(cfg.theta0_deg, color="k", ls="--", lw=0.7, label=r"$\theta_0$")
        ax.axvline(cfg.t0, color="0.6", ls=":", lw=0.7)
        ax.set_ylabel("heading (deg)")
        ax.legend(loc="lower right", fontsize=8)
        az = axes[row, 1]
        az.plot(t[zoom], deg[zoom] - cfg.theta0_deg, lw=0.6)
        band = math.degrees((cfg.auv.W_max if row == 0 else cfg.usv.W_max) * cfg.dt)
        az.set_ylim(-3 * band, 3 * band)
        az.set_ylabel(r"$\theta - \theta_0$ (deg)")
        az.set_title(f"{label}: chattering, dt = {cfg.dt:g} s", fontsize=9)
    axes[0, 0].set_title(_title(result, "heading angles"))
    axes[1, 0].set_xlabel("t (s)")
    axes[1, 1].set_xlabel("t (s)")
    return fig


def plot_speeds(result: SimulationResult) -> Figure:
    """Speeds of the AUV and of the USV (NL1+NL2, and the NL1-only baseline)."""
    c = result.columns
    fig = _figure()
    ax = fig.subplots()
    ax.plot(c["t"], c["v_usv"], lw=0.8, label="USV (NL1+NL2)")
    ax.plot(c["t"], c["v_auv"], lw=1.2, label="AUV")
    ax.plot(c["t"], c["v_usv_nl1"], lw=0.6, alpha=0.6, label="USV (NL1 only)")
    lo, hi = result.config.usv.speed_range
    ax.axhline(hi, color="r", ls="--", lw=0.7, label=r"$V_s^{max}$")
    ax.set_ylim(max(lo, min(0.0, float(np.nanmin(c["v_usv"])) - 0.2)), hi + 0.3)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("speed (m/s)")
    ax.set_title(_title(result, "speeds"))
    ax.legend(fontsize=8)
    return fig


def plot_rate(result: SimulationResult) -> Figure:
    """The planned rate ``e(t) = dD/dt`` (m/s)."""
    c = result.columns
    fig = _figure()
    ax = fig.subplots()
    ax.step(c["t"], c["e"], where="post", lw=0.9)
    h = result.config.h
    for y in (h, -h):
        ax.axhline(y, color="0.5", ls="--", lw=0.7)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("e(t) (m/s)")
    ax.set_title(_title(result, "planned rate e(t)"))
    return fig


def plot_distance(result: SimulationResult) -> Figure:
    """``d(t)`` with the plan ``D(t)``, ``D1``, ``D2`` (and the NL1-only distance); below, ``d - D``."""
    c = result.columns
    fig = _figure(7.0, 5.5)
    ax, err = fig.subplots(2, 1, sharex=True, height_ratios=(3.0, 1.2))
    ax.plot(c["t"], c["d"], lw=1.0, label="d(t), NL1+NL2")
    ax.plot(c["t"], c["D_plan"], lw=0.8, ls="--", label="D(t), plan")
    ax.plot(c["t"], c["d_nl1"], lw=0.7, alpha=0.7, label="d(t), NL1 only")
    ax.axhline(result.config.D1, color="r", lw=0.8, label="$D_1$")
    ax.axhline(result.config.D2, color="g", lw=0.8, label="$D_2$")
    for w in result.windows:
        ax.axvline(w["t_start"], color="0.85", lw=0.5)
        err.axvline(w["t_start"], color="0.85", lw=0.5)
    if result.windows:
        edges = [w["t_start"] for w in result.windows] + [result.windows[-1]["t_start"] + result.config.T]
        ax.stairs(
            [w["rho"] for w in result.windows],
            edges,
            color="0.4",
            ls=":",
            lw=0.9,
            baseline=None,
            label=r"$\rho$ (cross-track offset)",
        )
    ax.set_ylabel("distance (m)")
    ax.set_title(_title(result, "distance between the vehicles"))
    ax.legend(fontsize=8, ncols=2)
    tr = result.traces or {"t": c["t"], "d": c["d"], "D_plan": c["D_plan"]}
    err.plot(tr["t"], tr["d"] - tr["D_plan"], lw=0.6)
    err.axhline(0.0, color="k", lw=0.5)
    err.set_ylabel("d - D (m)")
    err.set_xlabel("t (s)")
    return fig


def plot_eps(result: SimulationResult) -> Figure:
    """``eps`` of each window (piecewise constant), with the window's achievable risk range."""
    cfg = result.config
    fig = _figure()
    ax = fig.subplots()
    t = [w["t_start"] for w in result.windows] + [result.windows[-1]["t_start"] + cfg.T]
    eps = [w["eps_used"] for w in result.windows]
    ax.stairs(eps, t, lw=1.2, baseline=None, label=r"$\epsilon$ used")
    ax.stairs(
        [w["r_min"] for w in result.windows], t, ls=":", lw=0.8, baseline=None, label="min risk (retreat)"
    )
    ax.stairs(
        [w["r_max"] for w in result.windows], t, ls="--", lw=0.8, baseline=None, label="risk of best profile"
    )
    ax.stairs(
        [w.get("risk_realised", math.nan) for w in result.windows],
        t,
        lw=0.6,
        baseline=None,
        label="risk realised",
    )
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r"$\epsilon$")
    ax.set_title(_title(result, "risk budget per window"))
    ax.legend(fontsize=8)
    return fig


def plot_messages(result: SimulationResult) -> Figure:
    """Cumulative received messages, NL1 vs NL1+NL2: expectation and the seeded realisation."""
    c = result.columns
    fig = _figure()
    ax = fig.subplots()
    ax.plot(c["t"], c["expected_received"], lw=1.2, label="NL1+NL2, expected")
    ax.plot(c["t"], c["expected_received_nl1"], lw=1.2, label="NL1 only, expected")
    ax.step(c["t"], c["received"], where="post", lw=0.7, ls="--", label="NL1+NL2, realisation")
    ax.step(c["t"], c["received_nl1"], where="post", lw=0.7, ls="--", label="NL1 only, realisation")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("cumulative messages received")
    ax.set_title(_title(result, f"messages received (seed {result.seed})"))
    ax.legend(fontsize=8)
    return fig


def plot_trajectories(result: SimulationResult) -> Figure:
    """3-D trajectories of the AUV and the USV (``z`` up, metres)."""
    c = result.columns
    fig = _figure(6.5, 5.5)
    ax: Any = fig.add_subplot(projection="3d")
    ax.plot(c["x_auv"], c["y_auv"], c["z_auv"], lw=1.0, label="AUV")
    ax.plot(
        c["x_usv"],
        c["y_usv"],
        np.full_like(c["x_usv"], result.config.usv_position[2]),
        lw=1.0,
        label="USV (NL1+NL2)",
    )
    ax.scatter([c["x_auv"][0]], [c["y_auv"][0]], [c["z_auv"][0]], marker="o", s=12)
    ax.scatter([c["x_usv"][0]], [c["y_usv"][0]], [result.config.usv_position[2]], marker="o", s=12)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(_title(result, "trajectories"))
    ax.legend(fontsize=8)
    return fig


#: File stem -> figure function.
FIGURES: dict[str, Callable[[SimulationResult], Figure]] = {
    "headings": plot_headings,
    "speeds": plot_speeds,
    "e": plot_rate,
    "distance": plot_distance,
    "eps": plot_eps,
    "messages": plot_messages,
    "trajectories": plot_trajectories,
}


def plot_all(result: SimulationResult, out_dir: str | os.PathLike[str], prefix: str = "") -> dict[str, Path]:
    """Write every figure of :data:`FIGURES` to ``out_dir/<prefix><name>.png``.

    Returns
    -------
    dict of str to Path
        Figure name -> file written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return {name: save_figure(func(result), out / f"{prefix}{name}.png") for name, func in FIGURES.items()}
