"""Estimation benchmark (issue 11, Remark 3): the closed loop with and without the Kalman estimate.

For Scenarios II and III (the closed loop, its defaults) it runs ``optnav.simulate`` on seeds
``SEED_START ..`` (disjoint from the tests, the report and the closed-loop benchmark) twice:
the USV knowing the AUV's position (``estimation=False``, the default) and knowing it only from
the received messages and the modem's range through the Kalman filter
(``ClosedLoopConfig(estimation=True)``), same seeds, same disturbances.

Rows of ``estimation.csv`` (one per scenario and setting): runs, mean expected messages
(NL1+NL2 and NL1), runs with ``min d < D1`` and the worst ``min d``, windows over the eps they
committed to (realised risk recomputed from the true distance) and the worst ratio, windows
over what the USV steered to (``eps_target``, estimation only) and the mean estimation reserve,
mean filter updates, median seconds per run. ``estimation_runs.csv`` has one row per run,
``estimation.png`` the minimum distance and the messages per run.

Runs are serial (one process: the machine is shared). ``--quick``: 2 seeds, one window each.

Usage: ``python -m benchmarks.estimation [--quick | --runs N] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks import DEFAULT_OUT, write_rows

#: First seed (tests and the report use seeds below 100, the closed-loop benchmark 100000-).
SEED_START = 300_000
#: Seeds per configuration of the full run.
RUNS = 100
QUICK_RUNS = 2


def _one(k: int, estimation: bool, seed: int, quick: bool) -> dict[str, Any]:
    """One run's numbers."""
    import optnav
    from optnav.simulation.feedback import ClosedLoopConfig

    over: dict[str, Any] = {"closed_loop": ClosedLoopConfig(estimation=estimation)}
    if quick:
        over["K"] = 1
    cfg = optnav.scenario(k, **over)
    t0 = time.perf_counter()
    s = optnav.simulate(cfg, seed).summary()
    seconds = time.perf_counter() - t0
    planned = [w for w in s["windows"] if w["status"] != "retreat"]
    target = [w["risk_realised"] / w["eps_target"] for w in planned if "eps_target" in w]
    return {
        "scenario": k,
        "estimation": estimation,
        "seed": seed,
        "messages_expected_nl1_nl2": s["messages_expected_nl1_nl2"],
        "messages_expected_nl1": s["messages_expected_nl1"],
        "min_distance": s["min_distance"],
        "windows_over_eps": s["windows_over_eps"],
        "risk_ratio_max": s["risk_ratio_max"],
        "windows_over_target": int(sum(r > 1.0 for r in target)),
        "target_ratio_max": max(target) if target else np.nan,
        "reserve_estimation_mean": float(np.mean([w.get("reserve_estimation", 0.0) for w in planned]))
        if planned else np.nan,
        "eps_used_mean": float(np.mean([w["eps_used"] for w in planned])) if planned else np.nan,
        "retreat_windows": len(s["windows"]) - len(planned),
        "estimator_updates": s["estimator_updates"],
        "d_safe": s["d_safe"],
        "seconds": seconds,
    }


def _row(runs: pd.DataFrame, D1: float) -> dict[str, Any]:
    """One configuration's summary."""
    return {
        "scenario": int(runs["scenario"].iloc[0]),
        "estimation": bool(runs["estimation"].iloc[0]),
        "runs": len(runs),
        "messages_mean": float(runs["messages_expected_nl1_nl2"].mean()),
        "messages_nl1_mean": float(runs["messages_expected_nl1"].mean()),
        "runs_below_D1": int((runs["min_distance"] < D1).sum()),
        "worst_min_distance": float(runs["min_distance"].min()),
        "windows_over_eps": int(runs["windows_over_eps"].sum()),
        "runs_over_eps": int((runs["windows_over_eps"] > 0).sum()),
        "risk_ratio_max": float(runs["risk_ratio_max"].max()),
        "windows_over_target": int(runs["windows_over_target"].sum()),
        "target_ratio_max": float(runs["target_ratio_max"].max()),
        "reserve_estimation_mean": float(runs["reserve_estimation_mean"].mean()),
        "eps_used_mean": float(runs["eps_used_mean"].mean()),
        "retreat_windows": int(runs["retreat_windows"].sum()),
        "estimator_updates_mean": float(runs["estimator_updates"].mean()),
        "seconds_per_run_median": float(statistics.median(runs["seconds"])),
    }


def run(out: Path, quick: bool = False, runs: int | None = None) -> list[dict[str, Any]]:
    """Run both scenarios with the estimate off and on; write the tables and the plot.

    Results go to ``out / "estimation"`` (``out / "estimation_quick"`` with ``quick``).
    """
    n = runs if runs is not None else (QUICK_RUNS if quick else RUNS)
    folder = out / ("estimation_quick" if quick else "estimation")
    per_run: list[dict[str, Any]] = []
    rows: list[dict[str, Any]] = []
    wall0 = time.perf_counter()
    for k in (2, 3):
        for estimation in (False, True):
            got = [_one(k, estimation, SEED_START + i, quick) for i in range(n)]
            per_run += got
            rows.append(_row(pd.DataFrame(got), 10.0))
            print(rows[-1], file=sys.stderr)
    folder.mkdir(parents=True, exist_ok=True)
    meta = {"seed_start": SEED_START, "runs": n, "quick": quick, "wall_seconds": time.perf_counter() - wall0}
    write_rows(folder, "estimation", rows, meta=meta)
    table = pd.DataFrame(per_run)
    table.to_csv(folder / "estimation_runs.csv", index=False)
    _plot(table, folder / "estimation.png")
    return rows


def _plot(table: pd.DataFrame, path: Path) -> None:
    """Min distance and expected messages per run, estimate off against on, for both scenarios."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 4.2), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    ax_d, ax_m = fig.subplots(1, 2)
    for j, k in enumerate((2, 3)):
        for off, est, colour in ((-0.15, False, "C0"), (0.15, True, "C1")):
            sel = table[(table["scenario"] == k) & (table["estimation"] == est)]
            x = j + off + 0.08 * (np.random.default_rng(j).random(len(sel)) - 0.5)
            label = ("Kalman estimate" if est else "true position") if j == 0 else None
            ax_d.scatter(x, sel["min_distance"], s=5, color=colour, alpha=0.6, label=label)
            ax_m.scatter(x, sel["messages_expected_nl1_nl2"], s=5, color=colour, alpha=0.6, label=label)
    ax_d.axhline(10.0, color="r", lw=0.8, ls="--", label="$D_1$")
    for ax, what in ((ax_d, "min d over the run (m)"), (ax_m, "expected messages NL1+NL2")):
        ax.set_xticks([0, 1], ["Scenario II", "Scenario III"])
        ax.set_ylabel(what)
        ax.legend(fontsize=8)
    fig.suptitle(f"Closed loop with the USV's Kalman estimate of the AUV, {table['seed'].nunique()} seeds")
    with path.open("wb") as fh:
        fig.savefig(fh, format="png")


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m benchmarks.estimation [--quick | --runs N] [--out DIR]``."""
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--quick", action="store_true", help="2 seeds, one window (seconds)")
    p.add_argument("--runs", type=int, default=None, help="seeds per configuration (default 100)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = p.parse_args(argv)
    for r in run(args.out, quick=args.quick, runs=args.runs):
        print(r)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
