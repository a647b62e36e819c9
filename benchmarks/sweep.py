"""Sweep benchmark: Monte Carlo runs of Scenario III, serially and on a 2-worker Dask cluster.

Both executions run the same seeded tasks in the same process (the serial one is the
baseline), so the table reports the wall clock of each, the per-run cost and the speed-up
ratio, and checks that both gave the same rows. ``--full`` is the issue's target size: 1000
runs of Scenario III (target: at most 5 minutes on the 2-core machine). The serial baseline is
timed on a subset (``baseline_runs``) and its per-run cost compared with the cluster's.

A third row runs the serial baseline in two parts, half its tasks journalled and the rest
with ``resume=True`` (what ``optnav sweep --resume`` does after a failure), and checks that the
resumed table is the one-piece table.

Usage: ``python -m benchmarks.sweep [--quick | --full] [--out DIR] [--runs N]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks import DEFAULT_OUT, write_rows
from optnav.studies.sweeps import sweep, write_table

VOLATILE = ("seconds", "planning_seconds", "cpu_seconds")


def _timeless(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` without its timing columns (every name ending in ``seconds``)."""
    return frame.drop(columns=[c for c in frame.columns if str(c).endswith("seconds")])


def run(out: Path, quick: bool, *, runs: int | None = None, baseline_runs: int | None = None,
        batch_size: int = 50, n_workers: int = 2) -> list[dict[str, Any]]:
    """Time ``runs`` Scenario III runs on a local cluster against a serial baseline.

    Returns
    -------
    list of dict
        One row per execution: ``how, runs, seconds, seconds_per_run, speedup_vs_serial``.
    """
    n = runs if runs is not None else (8 if quick else 1000)
    # quick: two windows at a coarser step, so that CI spends its seconds on the machinery
    overrides = {"K": 2, "dt": 0.05, "record_dt": 0.5} if quick else {}
    base_n = baseline_runs if baseline_runs is not None else (n if quick else 50)
    batch = min(batch_size, max(1, n // (2 * n_workers))) if quick else batch_size
    t0 = time.perf_counter()
    serial = sweep("scenario", scenarios=(3,), seeds=base_n, batch_size=batch, scheduler="serial",
                   overrides=overrides, progress=False)
    serial_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    dask = sweep("scenario", scenarios=(3,), seeds=n, batch_size=batch, n_workers=n_workers,
                 overrides=overrides, progress=not quick)
    dask_s = time.perf_counter() - t0
    same = _timeless(dask.head(base_n)).equals(_timeless(serial))
    write_table(dask, Path(out) / ("sweep_scenario3.csv"))
    per_serial = serial_s / base_n
    per_dask = dask_s / n
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    rows = [
        {"how": "serial", "runs": base_n, "seconds": serial_s, "seconds_per_run": per_serial,
         "speedup_vs_serial": 1.0, "identical_rows": True, "batch_size": batch,
         "cpu_seconds_per_run_median": float(serial["cpu_seconds"].median()),
         "cpu_seconds_total": float(serial["cpu_seconds"].sum()), "load_1min_after": load},
        {"how": dask.attrs["how"], "runs": n, "seconds": dask_s, "seconds_per_run": per_dask,
         "speedup_vs_serial": per_serial / per_dask, "identical_rows": bool(same),
         "batch_size": batch,
         "cpu_seconds_per_run_median": float(dask["cpu_seconds"].median()),
         "cpu_seconds_total": float(dask["cpu_seconds"].sum()), "load_1min_after": load},
    ]
    rows.append(_resume_row(Path(out), serial, overrides, base_n, batch, load))
    write_rows(out, "sweep", rows, meta={"scenario": 3, "quick": quick, "n_workers": n_workers,
                                          "overrides": overrides, "includes_cluster_start": True})
    _plot(pd.DataFrame(rows), Path(out) / "sweep.png")
    return rows


def _resume_row(out: Path, serial: pd.DataFrame, overrides: dict[str, Any], runs: int, batch: int,
                load: float) -> dict[str, Any]:
    """The serial sweep run in two parts: half the tasks journalled, then ``resume=True``.

    The resumed table must equal the one-piece serial table (the timing columns aside).
    """
    from optnav.studies.sweeps import Journal, _fingerprint, run_tasks, scenario_tasks

    target = out / "sweep_resume_check.csv"
    tasks = scenario_tasks((3,), runs, batch_size=batch, overrides=overrides)
    t0 = time.perf_counter()
    journal = Journal(target.with_name(target.name + ".partial.jsonl"), _fingerprint("scenario", tasks),
                      resume=False)
    run_tasks(tasks[: max(1, len(tasks) // 2)], scheduler="serial", progress=False, journal=journal)
    journal.close(remove=False)
    resumed = sweep("scenario", scenarios=(3,), seeds=runs, batch_size=batch, scheduler="serial",
                    overrides=overrides, progress=False, out=target, resume=True)
    seconds = time.perf_counter() - t0
    same = _timeless(resumed).equals(_timeless(serial))
    return {"how": f"serial, resumed after {resumed.attrs['resumed']} of {len(tasks)} tasks", "runs": runs,
            "seconds": seconds, "seconds_per_run": seconds / runs,
            "speedup_vs_serial": (serial["seconds"].sum() / runs) / (seconds / runs),
            "identical_rows": bool(same), "batch_size": batch,
            "cpu_seconds_per_run_median": float(resumed["cpu_seconds"].median()),
            "cpu_seconds_total": float(resumed["cpu_seconds"].sum()), "load_1min_after": load}


def _plot(frame: pd.DataFrame, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from optnav.io import atomic_write

    fig = Figure(figsize=(5, 3.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.bar(frame["how"].str.split(",").str[0] + "\n(" + frame["runs"].astype(str) + " runs)",
           frame["seconds_per_run"])
    ax.set_ylabel("wall-clock seconds per run")
    ax.set_title("Scenario III Monte Carlo: per-run cost")
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)


def readme_block(out: Path) -> str:
    """The block of benchmarks/README.md: the timing table and the per-run cost figure."""
    import json

    from benchmarks import markdown_table

    payload = json.loads((Path(out) / "sweep.json").read_text(encoding="utf-8"))
    env = payload["environment"]
    frame = pd.DataFrame(payload["rows"])
    rel = os.path.relpath(Path(out).resolve(), Path(__file__).resolve().parent)
    return (f"_Scenario III Monte Carlo, {env['date_utc']}, {env['cpu_count']} cores, load "
            f"{env['load_1min']:.1f} when written; seconds include the cluster start._\n\n"
            + markdown_table(frame) + f"\n![per-run cost]({rel}/sweep.png)\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true")
    size.add_argument("--full", action="store_true")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--runs", type=int, default=None)
    parser.add_argument("--baseline-runs", type=int, default=None)
    args = parser.parse_args(argv)
    rows = run(args.out, args.quick, runs=args.runs, baseline_runs=args.baseline_runs)
    for r in rows:
        print(f"{r['how']:<10} {r['runs']:5d} runs {r['seconds']:8.1f} s "
              f"{r['seconds_per_run']:.3f} s/run  x{r['speedup_vs_serial']:.2f}  "
              f"identical={r['identical_rows']}  cpu {r['cpu_seconds_per_run_median']:.3f} s/run "
              f"(load {r['load_1min_after']:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
