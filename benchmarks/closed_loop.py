"""Closed-loop benchmark (issue 11): safety, budget and messages over >= 1000 seeds, on Dask.

Every configuration runs through :func:`optnav.studies.sweeps.sweep` (``kind="scenario"``, the
engine of ``optnav sweep``) on a local Dask cluster of two workers, on seeds
``SEED_START ..`` (disjoint from the seeds 0-99 the tests and the report use). For Scenarios
II and III under both noise readings (drawn every step, ``noise_period=None``; held 1 s,
``noise_period=1.0``) it runs the closed loop (the default) and the paper's open loop
(``closed_loop=None``, which picks the paper's fraction budget) on the same seeds, and Scenario I
with the closed loop on. Under the every-step reading it also runs the closed loop with a
mission budget equal to the open loop's mean realised risk (``mission:<that>``): the messages
at equal risk, since the closed loop's default budget (the paper's total, 27.485) lets it spend
more risk than the open loop realises.

Rows of ``closed_loop.csv`` (one per configuration): runs, runs with ``min d < D1``, worst
``min d``, windows over their eps and the largest ``risk_realised / eps_used``, mean expected
messages (closed and open loop on the same seeds), runs where NL1+NL2 is not ahead of NL1,
median seconds per run and the sweep's wall time, and the targets met.

``--quick`` (what the harness runs in CI): 2 seeds per configuration, one window each, on the
serial scheduler: seconds, a smoke test of the pipeline, not a measurement. The published
numbers come from ``--runs N`` (default 1000) and go to ``benchmarks/results/closed_loop/``
(``closed_loop.csv``/``.json``, the per-run table ``closed_loop_runs.csv`` and ``closed_loop.png``).

Usage: ``python -m benchmarks.closed_loop [--quick | --full | --runs N] [--out DIR]
[--journal DIR [--resume]]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks import DEFAULT_OUT, write_rows

#: First seed of the benchmark (the tests and the report use seeds below 100).
SEED_START = 100_000
#: Seeds per configuration of the full run.
RUNS = 1000
#: Seeds per configuration and the scenario fields of ``--quick`` (one window: seconds).
QUICK_RUNS = 2
QUICK_OVERRIDES: dict[str, Any] = {"K": 1}
#: The noise readings: drawn every step, held one second.
READINGS: dict[str, float | None] = {"step": None, "hold_1s": 1.0}


def _sweep(scenarios: tuple[int, ...], runs: int, overrides: dict[str, Any], quick: bool,
           journal: Path | None = None, resume: bool = False) -> pd.DataFrame:
    """One configuration's sweep; with ``journal`` (a CSV path) finished batches are journalled
    beside it, so that ``resume`` after an interruption reruns only the missing ones."""
    from optnav.studies.sweeps import sweep

    seeds = range(SEED_START, SEED_START + runs)
    if quick:
        return sweep("scenario", scenarios=scenarios, seeds=seeds, batch_size=2,
                     overrides={**overrides, **QUICK_OVERRIDES}, scheduler="serial", progress=False)
    out: dict[str, Any] = {} if journal is None else {"out": journal, "resume": resume}
    return sweep("scenario", scenarios=scenarios, seeds=seeds, batch_size=25,
                 overrides=overrides, n_workers=2, progress=False, **out)


def _row(name: str, closed: pd.DataFrame, open_: pd.DataFrame | None, wall: float) -> dict[str, Any]:
    """One configuration's numbers from the sweep tables (closed loop, and open loop if run)."""
    above = closed["messages_expected_nl1"] > closed["messages_tube_bound"]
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
        # runs where NL1 alone expects more than any USV kept at d >= D_safe can (the tube's bound)
        "runs_nl1_above_tube_bound": int(above.sum()),
        "runs_nl2_not_ahead_nl1_above_tube_bound": int(((~closed["nl2_ahead"].astype(bool)) & above).sum()),
        "runs_nl1_below_D1": int((closed["min_distance_nl1"] < 10.0).sum()),
        "risk_total_mean": float(closed["risk_realised_total"].mean()),
        # how far the barrier let d go below D_safe (the margin the run actually needed: D_safe - min d)
        "deepest_dip_below_d_safe": float((closed["d_safe"] - closed["min_distance"]).max()),
        "d_safe": float(closed["d_safe"].median()),
        "rho_max": float(closed["rho_max"].max()),
        "time_saturated_median": float(closed["time_saturated"].median()),
        "replan_solves_median": float(closed["replan_solves"].median()),
        "seconds_per_run_median": float(statistics.median(closed["seconds"])),
        "cpu_seconds_per_run_median": (float(statistics.median(closed["cpu_seconds"]))
                                       if "cpu_seconds" in closed else float("nan")),
        "sweep_wall_seconds": wall,
    }
    if open_ is not None:
        common = closed[closed["seed"].isin(open_["seed"])]
        row.update(
            open_runs=len(open_),
            messages_common_mean=float(common["messages_expected_nl1_nl2"].mean()),
            open_messages_mean=float(open_["messages_expected_nl1_nl2"].mean()),
            open_runs_below_D1=int((open_["min_distance"] < 10.0).sum()),
            open_worst_min_distance=float(open_["min_distance"].min()),
            open_risk_ratio_max=float(open_["risk_ratio_max"].max()),
            open_windows_over_eps=int(open_["windows_over_eps"].sum()),
            open_risk_total_mean=float(open_["risk_realised_total"].mean()),
        )
        row["messages_at_least_open"] = row["messages_common_mean"] >= row["open_messages_mean"]
    row["safe"] = row["runs_below_D1"] == 0 and row["windows_over_eps"] == 0
    return row


def run(out: Path, quick: bool = False, runs: int | None = None, journal: Path | None = None,
        resume: bool = False, open_runs: int | None = None) -> list[dict[str, Any]]:
    """Run every configuration; write ``closed_loop.csv``/``.json``, the per-run table and the plot.

    Results go to ``out / "closed_loop"`` (``out / "closed_loop_quick"`` with ``quick``). With
    ``journal`` (a folder) each sweep keeps its table and journal there (``resume`` continues).
    ``open_runs`` runs the open loop on the first that many seeds only (messages then compared on
    those common seeds).
    """
    n = runs if runs is not None else (QUICK_RUNS if quick else RUNS)
    folder = out / ("closed_loop_quick" if quick else "closed_loop")
    rows: list[dict[str, Any]] = []
    tables: list[pd.DataFrame] = []

    def where(name: str) -> Path | None:
        return None if journal is None else journal / f"{name}.csv"

    configs = [(reading, period, k) for reading, period in READINGS.items() for k in (2, 3)]
    closed_t = {  # every closed loop first: if the session runs out, the open loops are what is missing
        (reading, k): _sweep((k,), n, {"noise_period": period}, quick, where(f"s{k}_{reading}_closed"),
                             resume)
        for reading, period, k in configs
    }
    m = n if open_runs is None else min(n, open_runs)
    for reading, period, k in configs:
        closed = closed_t[(reading, k)]
        open_ = _sweep((k,), m, {"noise_period": period, "closed_loop": None}, quick,
                       where(f"s{k}_{reading}_open" + ("" if m == n else f"_{m}")), resume)
        wall = closed.attrs.get("seconds", 0.0)
        rows.append(_row(f"scenario {k}, noise {reading}", closed, open_, wall))
        tables += [closed.assign(config=f"{k} {reading}", loop="closed"),
                   open_.assign(config=f"{k} {reading}", loop="open")]
        print(rows[-1], file=sys.stderr)
        if period is None:  # the closed loop at the open loop's own realised risk: equal risk
            total = round(float(open_["risk_realised_total"].mean()), 3)
            same = _sweep((k,), m, {"noise_period": period, "eps_policy": f"mission:{total}"}, quick,
                          where(f"s{k}_{reading}_closed_mission{total:g}_{m}"), resume)
            row = _row(f"scenario {k}, noise {reading}, closed at the open loop's risk (mission:{total:g})",
                       same, open_, same.attrs.get("seconds", 0.0))
            rows.append(row)
            print(row, file=sys.stderr)
    from optnav.simulation.feedback import ClosedLoopConfig

    s1 = _sweep((1,), 1, {"closed_loop": ClosedLoopConfig()}, quick, where("s1_closed"), resume)
    row = _row("scenario 1, closed loop", s1, None, s1.attrs.get("seconds", 0.0))
    row["scenario_1_target_25_5"] = row["messages_mean"] >= 25.5
    rows.append(row)
    folder.mkdir(parents=True, exist_ok=True)
    write_rows(folder, "closed_loop", rows, meta={"seed_start": SEED_START, "runs": n, "quick": quick})
    keep = ["config", "loop", "seed", "min_distance", "risk_ratio_max", "windows_over_eps",
            "messages_expected_nl1_nl2", "messages_expected_nl1", "nl2_ahead", "d_safe", "seconds",
            "cpu_seconds", "risk_realised_total", "messages_tube_bound", "min_distance_nl1"]
    per_run = pd.concat(tables, ignore_index=True)
    per_run[[c for c in keep if c in per_run.columns]].to_csv(folder / "closed_loop_runs.csv", index=False)
    _plot(per_run, folder / "closed_loop.png")
    tube_table(per_run, QUICK_OVERRIDES if quick else {}).to_csv(folder / "closed_loop_tube.csv", index=False)
    return rows


#: Tube margins ``D_safe - D1`` (m) of :func:`tube_table`.
TUBE_MARGINS = (0.0, 2.5, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0)


def tube_table(per_run: pd.DataFrame, overrides: dict[str, Any] | None = None) -> pd.DataFrame:
    """Runs that no controller keeping ``d >= D1 + margin`` can put NL1+NL2 ahead of NL1 in.

    For each configuration's closed-loop runs and each margin of :data:`TUBE_MARGINS`: the runs
    whose NL1 baseline expects more messages than ``p P(D1 + margin)`` at every sample instant,
    the most a USV kept in that tube can expect (the reception ``P`` decreases). The NL1
    baseline does not depend on the USV's controller, only on the seed's noise. ``overrides``:
    the scenario fields the runs used (e.g. ``K``).
    """
    import optnav

    rows = []
    for cfg_name in dict.fromkeys(per_run["config"]):
        sel = per_run[(per_run["config"] == cfg_name) & (per_run["loop"] == "closed")]
        k, reading = cfg_name.split(" ", 1)
        cfg = optnav.scenario(int(k), **{**(overrides or {}), "noise_period": READINGS.get(reading)})
        n_samples = cfg.K * cfg.N + 1
        for margin in TUBE_MARGINS:
            bound = cfg.p * float(cfg.reception(cfg.D1 + margin)) * n_samples
            rows.append({"config": cfg_name, "margin": margin, "bound": bound, "runs": len(sel),
                         "runs_nl1_above_bound": int((sel["messages_expected_nl1"] > bound).sum())})
    return pd.DataFrame(rows)


#: Risk ratios above this are drawn at it (an open-loop window whose budget is ~0 has a huge ratio).
RATIO_CLIP = 3.0


def _short(config: str) -> str:
    """``"2 step"`` -> ``"II, every step"``."""
    k, reading = config.split(" ", 1)
    return f"{'I' * int(k)}, {'every step' if reading == 'step' else 'held 1 s'}"


def _plot(per_run: pd.DataFrame, path: Path) -> None:
    """Min distance and worst risk/eps per run, closed against open loop, for every configuration."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.0, 4.5), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    ax_d, ax_r = fig.subplots(1, 2)
    configs = list(dict.fromkeys(per_run["config"]))
    for j, cfg in enumerate(configs):
        for off, loop, colour in ((-0.15, "closed", "C0"), (0.15, "open", "C3")):
            sel = per_run[(per_run["config"] == cfg) & (per_run["loop"] == loop)]
            x = j + off + 0.08 * (np.random.default_rng(j).random(len(sel)) - 0.5)
            label = f"{loop} loop" if j == 0 else None
            ax_d.scatter(x, sel["min_distance"], s=4, color=colour, alpha=0.5, label=label)
            ax_r.scatter(x, sel["risk_ratio_max"].clip(upper=RATIO_CLIP), s=4, color=colour, alpha=0.5,
                         label=label)
    ax_d.axhline(10.0, color="r", lw=0.8, ls="--", label="$D_1$")
    ax_r.axhline(1.0, color="r", lw=0.8, ls="--", label="budget")
    for ax, what in ((ax_d, "min d over the run (m)"),
                     (ax_r, f"worst realised risk / eps of a window (clipped at {RATIO_CLIP:g})")):
        ax.set_xticks(range(len(configs)), [_short(c) for c in configs], fontsize=8)
        ax.set_ylabel(what)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    ax_d.set_yscale("log")
    ax_r.set_yscale("log")
    n_c = per_run[per_run["loop"] == "closed"]["seed"].nunique()
    n_o = per_run[per_run["loop"] == "open"]["seed"].nunique()
    fig.suptitle(f"Closed loop ({n_c} seeds) against the paper's open loop ({n_o} seeds) per configuration")
    with path.open("wb") as fh:
        fig.savefig(fh, format="png")


def readme_block(out: Path) -> str:
    """The README block from ``out / "closed_loop" / "closed_loop.csv"`` and ``.json`` (harness hook)."""
    import json

    folder = out / "closed_loop"
    rows = pd.read_csv(folder / "closed_loop.csv")
    meta_path = folder / "closed_loop.json"
    meta = json.loads(meta_path.read_text(encoding="utf-8")).get("meta", {}) if meta_path.exists() else {}
    n, first = meta.get("runs", int(rows["runs"].max())), meta.get("seed_start", SEED_START)
    wall = float(rows["sweep_wall_seconds"].sum())
    lines = [
        f"_Last run: `python -m benchmarks.closed_loop --runs {n}` (seeds {first}-{first + n - 1}, through "
        "`optnav.studies.sweeps.sweep` on a 2-worker local Dask cluster; the closed-loop sweeps "
        f"{wall / 60:.0f} min in all, the open-loop sweeps not counted, "
        "on the shared 2-core machine). CPU s/run: the worker thread's CPU time (load-robust)._",
        "",
        "| config | runs | below D1 | worst min d (m) | windows over eps | worst risk/eps "
        "| messages closed / open (common seeds) | risk realised closed / open (s) | open below D1 "
        "| open worst min d (m) | NL2 not ahead of NL1 (NL1 above the tube's bound) | median s/run "
        "| median CPU s/run | sweep wall (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def num(x: Any, fmt: str) -> str:
        return "n/a" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, fmt)

    for r in rows.to_dict("records"):
        open_m = r.get("open_messages_mean", float("nan"))
        has_open = isinstance(open_m, float) and np.isfinite(open_m)
        mc = r.get("messages_common_mean", r["messages_mean"]) if has_open else r["messages_mean"]
        n_open = int(r.get("open_runs", r["runs"])) if has_open else 0
        msgs = f"{mc:.2f} / " + (
            f"{open_m:.2f} ({100 * (mc / open_m - 1):+.1f} %, {n_open} seeds)" if has_open else "n/a")
        below_open = f"{int(r['open_runs_below_D1'])}/{n_open}" if has_open else "n/a"
        risk = f"{num(r.get('risk_total_mean'), '.2f')} / " + (
            num(r.get("open_risk_total_mean"), ".2f") if has_open else "n/a")
        tube = r.get("runs_nl2_not_ahead_nl1_above_tube_bound")
        tube_s = "" if tube is None or not np.isfinite(tube) else f" ({int(tube)})"
        lines.append(
            f"| {r['config']} | {int(r['runs'])} | {int(r['runs_below_D1'])} | {r['worst_min_distance']:.2f} "
            f"| {int(r['windows_over_eps'])} | {r['risk_ratio_max']:.3f} | {msgs} | {risk} | {below_open} "
            f"| {num(r.get('open_worst_min_distance') if has_open else None, '.2f')} "
            f"| {int(r['runs_nl2_not_ahead'])}{tube_s} | {r['seconds_per_run_median']:.2f} "
            f"| {num(r.get('cpu_seconds_per_run_median', float('nan')), '.3f')} "
            f"| {r['sweep_wall_seconds']:.0f} |"
        )
    tube_path = folder / "closed_loop_tube.csv"
    if tube_path.exists():
        tube = pd.read_csv(tube_path)
        lines += ["", "Runs in which NL1 alone expects more messages than any USV kept at "
                  "`d >= D1 + margin` can (`closed_loop_tube.csv`; no controller in that tube can be "
                  "ahead of NL1 there):", ""]
        for cfg_name in dict.fromkeys(tube["config"]):
            sel = tube[tube["config"] == cfg_name]
            pairs = zip(sel["margin"], sel["runs_nl1_above_bound"], strict=True)
            counts = ", ".join(f"{m:g} m: {int(c)}" for m, c in pairs)
            lines.append(f"* {_short(str(cfg_name))} ({int(sel['runs'].iloc[0])} runs): {counts}")
    lines += ["", "![closed_loop.png](results/closed_loop/closed_loop.png)"]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m benchmarks.closed_loop [--quick | --runs N] [--out DIR]``."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="2 seeds per configuration, one window (seconds)")
    p.add_argument("--full", action="store_true", help="the published run (default)")
    p.add_argument("--runs", type=int, default=None, help="seeds per configuration (default 1000)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    p.add_argument("--journal", type=Path, default=None,
                   help="folder for each sweep's table and journal (with --resume: continue)")
    p.add_argument("--resume", action="store_true", help="skip the batches the journals hold")
    p.add_argument("--open-runs", type=int, default=None,
                   help="open loop on the first N seeds only (default: all)")
    args = p.parse_args(argv)
    for r in run(args.out, quick=args.quick, runs=args.runs, journal=args.journal, resume=args.resume,
                 open_runs=args.open_runs):
        print(r)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
