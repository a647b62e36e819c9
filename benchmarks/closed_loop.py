"""Closed-loop benchmark (issue 11): safety, budget and messages over >= 1000 seeds, on Dask.

Every configuration runs through :func:`optnav.studies.sweeps.sweep` (``kind="scenario"``, the
engine of ``optnav sweep``) on a local Dask cluster of two workers, on seeds
``SEED_START ..`` (disjoint from the seeds 0-99 the tests and the report use). For Scenarios
II and III under both noise readings (drawn every step, ``noise_period=None``; held 1 s,
``noise_period=1.0``) it runs the closed loop (the default) and the paper's open loop
(``closed_loop=None``) on the same seeds, and Scenario I with the closed loop on.

Rows of ``closed_loop.csv`` (one per configuration): runs, runs with ``min d < D1``, worst
``min d``, windows over their eps and the largest ``risk_realised / eps_used``, mean expected
messages (closed and open loop on the same seeds), runs where NL1+NL2 is not ahead of NL1,
median seconds per run and the sweep's wall time, and the targets met.

Usage: ``python -m benchmarks.closed_loop [--quick | --runs N] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks import DEFAULT_OUT, write_rows

#: First seed of the benchmark (the tests and the report use seeds below 100).
SEED_START = 100_000
#: Seeds per configuration of the full run.
RUNS = 1000
#: The noise readings: drawn every step, held one second.
READINGS: dict[str, float | None] = {"step": None, "hold_1s": 1.0}


def _sweep(scenarios: tuple[int, ...], runs: int, overrides: dict[str, Any], quick: bool) -> pd.DataFrame:
    from optnav.studies.sweeps import sweep

    seeds = range(SEED_START, SEED_START + runs)
    return sweep("scenario", scenarios=scenarios, seeds=seeds, batch_size=10 if quick else 25,
                 overrides=overrides, n_workers=2, progress=False)


def _row(name: str, closed: pd.DataFrame, open_: pd.DataFrame | None, wall: float) -> dict[str, Any]:
    """One configuration's numbers from the sweep tables (closed loop, and open loop if run)."""
    row: dict[str, Any] = {
        "config": name,
        "runs": len(closed),
        "runs_below_D1": int((closed["min_distance"] < 10.0).sum()),
        "worst_min_distance": float(closed["min_distance"].min()),
        "runs_over_eps": int((closed["windows_over_eps"] > 0).sum()),
        "windows_over_eps": int(closed["windows_over_eps"].sum()),
        "risk_ratio_max": float(closed["risk_ratio_max"].max()),
        "messages_mean": float(closed["messages_expected_nl1_nl2"].mean()),
        "messages_nl1_mean": float(closed["messages_expected_nl1"].mean()),
        "runs_nl2_not_ahead": int((~closed["nl2_ahead"].astype(bool)).sum()),
        "d_safe": float(closed["d_safe"].median()),
        "rho_max": float(closed["rho_max"].max()),
        "time_saturated_median": float(closed["time_saturated"].median()),
        "replan_solves_median": float(closed["replan_solves"].median()),
        "seconds_per_run_median": float(statistics.median(closed["seconds"])),
        "sweep_wall_seconds": wall,
    }
    if open_ is not None:
        row.update(
            open_messages_mean=float(open_["messages_expected_nl1_nl2"].mean()),
            open_runs_below_D1=int((open_["min_distance"] < 10.0).sum()),
            open_worst_min_distance=float(open_["min_distance"].min()),
            open_risk_ratio_max=float(open_["risk_ratio_max"].max()),
        )
        row["messages_at_least_open"] = row["messages_mean"] >= row["open_messages_mean"]
    row["safe"] = row["runs_below_D1"] == 0 and row["windows_over_eps"] == 0
    return row


def run(out: Path, quick: bool = False, runs: int | None = None) -> list[dict[str, Any]]:
    """Run every configuration and write ``closed_loop.csv``/``.json`` into ``out``."""
    n = runs if runs is not None else (20 if quick else RUNS)
    rows: list[dict[str, Any]] = []
    for reading, period in READINGS.items():
        for k in (2, 3):
            closed = _sweep((k,), n, {"noise_period": period}, quick)
            open_ = _sweep((k,), n, {"noise_period": period, "closed_loop": None}, quick)
            wall = closed.attrs.get("seconds", 0.0)
            rows.append(_row(f"scenario {k}, noise {reading}", closed, open_, wall))
            print(rows[-1], file=sys.stderr)
    from optnav.simulation.feedback import ClosedLoopConfig

    s1 = _sweep((1,), 1, {"closed_loop": ClosedLoopConfig()}, quick)
    row = _row("scenario 1, closed loop", s1, None, s1.attrs.get("seconds", 0.0))
    row["scenario_1_target_25_5"] = row["messages_mean"] >= 25.5
    rows.append(row)
    write_rows(out, "closed_loop", rows, meta={"seed_start": SEED_START, "runs": n})
    return rows


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m benchmarks.closed_loop [--quick | --runs N] [--out DIR]``."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="20 seeds per configuration")
    p.add_argument("--runs", type=int, default=None, help="seeds per configuration (default 1000)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = p.parse_args(argv)
    for r in run(args.out, quick=args.quick, runs=args.runs):
        print(r)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
