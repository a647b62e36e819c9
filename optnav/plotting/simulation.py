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

import itertools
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
    "plot_compare",
    "plot_distance",
    "plot_eps",
    "plot_headings",
    "plot_messages",
    "plot_rate",
    "plot_speeds",
    "plot_trajectories",
    "save_figure",
]


#: Length of the heading zoom after ``t0``, seconds: under noise, and without (the chattering).
ZOOM_SECONDS = 10.0
ZOOM_SECONDS_CHATTER = 0.5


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
    """Headings of both vehicles (degrees) with ``theta0``; right: ``theta - theta0`` just after ``t0``.

    Drawn from the full-resolution traces (every integrator step), so the two-step chattering
    of the discrete sign law (amplitude ``W_max dt``) is visible in the zoom; the zoom's scale
    is the largest error in the zoom: :data:`ZOOM_SECONDS_CHATTER` after ``t0`` without noise (the
    chattering), :data:`ZOOM_SECONDS` with it (the noise's wander and the LOS correction).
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
    zoom = ZOOM_SECONDS if cfg.noisy else ZOOM_SECONDS_CHATTER
    after = (t >= cfg.t0) & (t <= cfg.t0 + zoom)
    for row, (key, label) in enumerate((("theta_auv", "AUV"), ("theta_usv", "USV"))):
        deg = np.degrees(tr[key])
        ax = axes[row, 0]
        ax.plot(t, deg, lw=0.8, label=f"{label} heading")
        ax.axhline(cfg.theta0_deg, color="k", ls="--", lw=0.7, label=r"$\theta_0$")
        ax.axvline(cfg.t0, color="0.6", ls=":", lw=0.7, label="$t_0$")
        ax.set_ylabel("heading (deg)")
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7, frameon=False)
        az = axes[row, 1]
        err = np.degrees(np.angle(np.exp(1j * (tr[key][after] - math.radians(cfg.theta0_deg)))))
        az.plot(t[after], err, lw=0.4)
        band = math.degrees((cfg.auv.W_max if row == 0 else cfg.usv.W_max) * cfg.dt)
        lim = max(3 * band, 1.1 * float(np.nanmax(np.abs(err)))) if err.size else 3 * band
        az.set_ylim(-lim, lim)
        az.axhline(0.0, color="k", lw=0.4)
        az.set_ylabel(r"$\theta - \theta_0$ (deg)")
        az.set_title(f"{label}: {zoom:g} s after $t_0$ (sign-law step {band:.2g} deg)", fontsize=8)
    axes[0, 0].set_title(_title(result, "heading angles"))
    axes[1, 0].set_xlabel("t (s)")
    axes[1, 1].set_xlabel("t (s)")
    return fig


def _smooth(t: np.ndarray, x: np.ndarray, width: float) -> np.ndarray:
    """Centred moving average of ``x`` over ``width`` seconds (NaN-free input)."""
    if t.size < 2:
        return x
    n = max(1, round(width / float(t[1] - t[0])))
    if n <= 1:
        return x
    kernel = np.ones(n) / n
    pad = np.pad(x, (n // 2, n - 1 - n // 2), mode="edge")
    return np.convolve(pad, kernel, mode="valid")


def plot_speeds(result: SimulationResult) -> Figure:
    """Speeds of the AUV and of the USV (raw and smoothed over 5 s), both speed limits.

    The axes span every sample and both limits ``V_min``, ``V_max``; the 5 s moving average
    shows the sea-wave sinusoid of Scenario III under the noise.
    """
    c = result.columns
    cfg = result.config
    fig = _figure(8.5, 4.2)
    ax = fig.subplots()
    t, vu = c["t"], c["v_usv"]
    ok = np.isfinite(vu)
    noisy = cfg.noisy or cfg.wave_amplitude > 0
    if noisy:
        ax.plot(t, vu, lw=0.4, alpha=0.45, color="C0", label="USV (NL1+NL2), raw")
        ax.plot(t[ok], _smooth(t[ok], vu[ok], 5.0), lw=1.3, color="C0", label="USV (NL1+NL2), 5 s average")
    else:
        ax.plot(t, vu, lw=1.0, color="C0", label="USV (NL1+NL2)")
    ax.plot(t, c["v_usv_nl1"], lw=0.6 if noisy else 1.0, ls="-" if noisy else "--",
            alpha=0.35 if noisy else 0.9, color="C2", label="USV (NL1 only)" + (", raw" if noisy else ""))
    ax.plot(t, c["v_auv"], lw=1.2, color="C1", label="AUV")
    if cfg.wave_amplitude > 0:
        wave = cfg.auv_speed + cfg.wave_amplitude * np.sin(cfg.wave_frequency * t + cfg.wave_phase)
        ax.plot(t, wave, lw=0.8, ls=":", color="k", label="v + sea-wave sinusoid")
    lo, hi = cfg.usv.speed_range
    ax.axhline(hi, color="r", ls="--", lw=0.8, label=r"$V_s^{max}$")
    ax.axhline(lo, color="m", ls="--", lw=0.8, label=r"$V_s^{min}$")
    data = np.concatenate([vu[ok], c["v_usv_nl1"][np.isfinite(c["v_usv_nl1"])], [lo, hi]])
    pad = 0.05 * (float(data.max()) - float(data.min()))
    ax.set_ylim(float(data.min()) - pad, float(data.max()) + pad)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("speed (m/s)")
    ax.set_title(_title(result, "speeds"))
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7, frameon=False)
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
    d_safe = result.stats.get("d_safe", result.config.D1)
    if d_safe is not None and d_safe > result.config.D1 + 1e-9:
        ax.axhline(d_safe, color="r", ls=":", lw=0.8, label=r"$D_{safe}$ (barrier)")
    ax.set_ylabel("distance (m)")
    ax.set_title(_title(result, "distance between the vehicles"))
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7, frameon=False)
    tr = result.traces or {"t": c["t"], "d": c["d"], "D_plan": c["D_plan"]}
    err.plot(tr["t"], tr["d"] - tr["D_plan"], lw=0.6)
    err.axhline(0.0, color="k", lw=0.5)
    err.set_ylabel("d - D (m)")
    err.set_xlabel("t (s)")
    return fig


def _ratio(real: float, eps: float | None) -> float:
    """``real / eps``, NaN without a finite positive budget."""
    if eps is None or not math.isfinite(eps) or eps <= 0:
        return math.nan
    return real / eps


def plot_eps(result: SimulationResult) -> Figure:
    """``eps`` of each window with its achievable risk range and the realised risk; below, realised / eps.

    The realised risk is ``integral C(d) dt`` along the true distance; the lower panel marks
    every window whose realised risk exceeds its budget (ratio above 1).
    """
    cfg = result.config
    fig = _figure(8.5, 5.0)
    ax, rat = fig.subplots(2, 1, sharex=True, height_ratios=(2.5, 1.2))
    wins = result.windows
    t = [w["t_start"] for w in wins] + [wins[-1]["t_start"] + cfg.T]
    eps = [w["eps_used"] for w in wins]
    real = [w.get("risk_realised", math.nan) for w in wins]
    ax.stairs(eps, t, lw=1.4, baseline=None, label=r"$\epsilon$ used (budget)")
    ax.stairs([w["r_min"] for w in wins], t, ls=":", lw=0.8, baseline=None, label="min risk (retreat)")
    ax.stairs([w["r_max"] for w in wins], t, ls="--", lw=0.8, baseline=None, label="risk of best profile")
    ax.stairs(real, t, lw=1.0, baseline=None, color="k", label="risk realised (true d)")
    ax.set_ylabel(r"risk $\int C(d)\,dt$")
    ax.set_title(_title(result, "risk budget and realised risk per window"))
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7, frameon=False)
    mids = [0.5 * (a + b) for a, b in itertools.pairwise(t)]
    ratio = [_ratio(r, e) for r, e in zip(real, eps, strict=True)]
    colours = ["C3" if r > 1.0 else "C0" for r in ratio]
    rat.bar(mids, [0.0 if not math.isfinite(r) else r for r in ratio], width=0.8 * cfg.T, color=colours)
    rat.axhline(1.0, color="r", lw=0.8, ls="--")
    finite = [r for r in ratio if math.isfinite(r)]
    lo = min(0.8, 0.95 * min(finite)) if finite else 0.0
    rat.set_ylim(lo, max(1.1, 1.03 * max(finite)) if finite else 1.1)
    rat.set_ylabel("realised / eps")
    rat.set_xlabel("t (s) (windows without a bar: retreat, no budget)")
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
    ax.legend(loc="upper left", fontsize=8)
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


def plot_compare(closed: SimulationResult, open_: SimulationResult) -> Figure:
    """The closed loop beside the paper's open loop (same scenario and seed): distance and risk.

    Top: ``d(t)`` with ``D1`` (and the barrier ``D_safe`` of the closed loop); bottom: the
    realised risk of each window over its budget. Shared axes, so the two are comparable.
    """
    fig = _figure(11.0, 5.5)
    axes = fig.subplots(2, 2, sharex=True, sharey="row", height_ratios=(2.5, 1.2))
    for col, (res, label) in enumerate(((closed, "closed loop (optnav)"), (open_, "open loop (paper)"))):
        c, cfg = res.columns, res.config
        ax, rat = axes[0, col], axes[1, col]
        ax.plot(c["t"], c["d"], lw=0.8, label="d(t)")
        ax.plot(c["t"], c["D_plan"], lw=0.7, ls="--", label="D(t), plan")
        ax.axhline(cfg.D1, color="r", lw=0.8, label="$D_1$")
        d_safe = res.stats.get("d_safe", cfg.D1)
        if d_safe is not None and d_safe > cfg.D1 + 1e-9:
            ax.axhline(d_safe, color="r", ls=":", lw=0.8, label=r"$D_{safe}$")
        s = res.stats
        ax.set_title(
            f"{label}: min d {s['min_distance']:.2f} m, messages {s['messages_expected_nl1_nl2']:.2f}",
            fontsize=9,
        )
        ax.legend(loc="upper right", fontsize=7)
        ratio, mids = [], []
        for w in res.windows:
            e = w.get("eps_used", math.nan)
            if e is not None and math.isfinite(e) and e > 0:
                ratio.append(w.get("risk_realised", math.nan) / e)
                mids.append(w["t_start"] + 0.5 * cfg.T)
        rat.bar(mids, ratio, width=0.8 * cfg.T, color=["C3" if r > 1.0 else "C0" for r in ratio])
        rat.axhline(1.0, color="r", lw=0.8, ls="--")
        rat.set_xlabel("t (s)")
    axes[0, 0].set_ylabel("distance (m)")
    axes[1, 0].set_ylabel("realised / eps")
    fig.suptitle(f"{closed.config.name.split(',')[0]}, seed {closed.seed}: closed against open loop")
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
