"""Simulation benchmark: run time of Scenario I, integrator accuracy, speed feasibility, tracking cost.

Rows of ``simulation.csv`` (one ``study`` per block):

``scenario_I_seconds``
    Wall time of ``optnav.simulate(optnav.scenario(1))`` measured around the call, median of
    ``SCENARIO_I_REPEATS`` runs after one warm-up run (the regression guard of the closed loop).
``timing``
    Wall time of the whole 520 s of Scenario I (both closed loops, ten plans, ``dt = 0.01``),
    median of repeats, split into planning and the rest, and the ratio to the 2 s target.
``dt``
    Integrator step against the tracking error ``max |d - D|`` and ``max |dd/dt|``.
``offset``
    Cross-track offset of the USV's start against the NL2 saturation time and the tracking
    error, plain NL2 vs the speed-feasible rate bound (:mod:`optnav.navigation.ratebound`).
``tracking``
    Acceleration bound of the OSQP tracking layer against tracking error, messages, and the
    QP cost (solves, iterations, microseconds per solve).
``noise``
    Scenarios II and III over several seeds: message gain of NL2, minimum distance,
    saturation time (plain and with the rate bound).

Writes ``simulation.csv``/``.json`` and ``simulation.png`` into ``--out``.
Usage: ``python -m benchmarks.simulation [--quick | --full] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import optnav
from benchmarks import DEFAULT_OUT, write_rows
from optnav.report import offset_position

#: The target of issue 4 for the whole of Scenario I, seconds.
TARGET_SECONDS = 2.0
#: Timed runs of Scenario I in the ``scenario_I_seconds`` row.
SCENARIO_I_REPEATS = 5


def _summary(cfg: optnav.ScenarioConfig, seed: int = 0, planner: str = "exact") -> dict[str, Any]:
    return optnav.simulate(cfg, seed, planner=planner).summary()


def _scenario_i_seconds(quick: bool) -> list[dict[str, Any]]:
    """One row: median wall time (s) of ``optnav.simulate(optnav.scenario(1))`` over repeats."""
    cfg = optnav.scenario(1)
    optnav.simulate(cfg)  # warm-up: imports, caches
    times = []
    for _ in range(SCENARIO_I_REPEATS):
        start = time.perf_counter()
        summary = optnav.simulate(cfg).summary()
        times.append(time.perf_counter() - start)
    return [
        {
            "study": "scenario_I_seconds",
            "planner": "exact",
            "dt": cfg.dt,
            "repeats": len(times),
            "seconds": statistics.median(times),
            "seconds_min": min(times),
            "seconds_max": max(times),
            "planning_seconds": summary["planning_seconds"],
            "messages_nl1_nl2": summary["messages_expected_nl1_nl2"],
        }
    ]


def _timing(quick: bool) -> list[dict[str, Any]]:
    rows = []
    repeats = 1 if quick else 5
    for planner in ("exact",) if quick else ("exact", "brute", "continuous"):
        runs = [
            _summary(optnav.scenario(1), planner=planner) for _ in range(repeats if planner == "exact" else 1)
        ]
        total = statistics.median(r["seconds"] for r in runs)
        plan = statistics.median(r["planning_seconds"] for r in runs)
        rows.append(
            {
                "study": "timing",
                "planner": planner,
                "dt": 0.01,
                "repeats": len(runs),
                "seconds": total,
                "planning_seconds": plan,
                "loop_seconds": total - plan,
                "target_seconds": TARGET_SECONDS,
                "ratio_to_target": total / TARGET_SECONDS,
                "tracking_error_max": runs[0]["tracking_error_max"],
                "messages_nl1_nl2": runs[0]["messages_expected_nl1_nl2"],
            }
        )
    return rows


def _dt(quick: bool) -> list[dict[str, Any]]:
    rows = []
    for dt in (0.05, 0.01) if quick else (0.1, 0.05, 0.02, 0.01, 0.005):
        s = _summary(optnav.scenario(1, dt=dt, record_dt=max(dt, 0.1) if dt <= 0.1 else dt))
        rows.append(
            {
                "study": "dt",
                "dt": dt,
                "seconds": s["seconds"],
                "tracking_error_max": s["tracking_error_max"],
                "tracking_error_rms": s["tracking_error_rms"],
                "max_abs_rate": s["max_abs_rate"],
                "min_distance": s["min_distance"],
                "messages_nl1_nl2": s["messages_expected_nl1_nl2"],
            }
        )
    return rows


def _offset(quick: bool) -> list[dict[str, Any]]:
    rows = []
    for offset in (15.0,) if quick else (0.0, 5.0, 10.0, 15.0, 20.0, 30.0):
        pos = offset_position(1, offset)
        for feasible in (False, True):
            s = _summary(optnav.scenario(1, usv_position=pos, speed_feasible=feasible, dt=0.02))
            rows.append(
                {
                    "study": "offset",
                    "offset": offset,
                    "speed_feasible": feasible,
                    "rho_t0": s["windows"][0]["rho"],
                    "time_saturated": s["time_saturated"],
                    "tracking_error_max": s["tracking_error_max"],
                    "tracking_error_rms": s["tracking_error_rms"],
                    "min_distance": s["min_distance"],
                    "messages_nl1_nl2": s["messages_expected_nl1_nl2"],
                    "messages_nl1": s["messages_expected_nl1"],
                    "seconds": s["seconds"],
                }
            )
    return rows


def _tracking(quick: bool) -> list[dict[str, Any]]:
    rows = []
    grid: list[tuple[float | None, bool]] = [(None, False)]
    for bound in (0.05,) if quick else (0.02, 0.05, 0.1, 0.2, 0.5):
        grid += [(bound, False), (bound, True)]
    for a_max, limits in grid:
        tr = None if a_max is None else optnav.TrackingConfig(a_max=a_max, enforce_limits=limits)
        s = _summary(optnav.scenario(1, tracking=tr))
        qp = s.get("tracking_qp", {})
        solves = qp.get("solves", 0)
        rows.append(
            {
                "study": "tracking",
                "a_max": a_max if a_max is not None else float("inf"),
                "enforce_limits": limits,
                "tracking_error_max": s["tracking_error_max"],
                "tracking_error_rms": s["tracking_error_rms"],
                "messages_nl1_nl2": s["messages_expected_nl1_nl2"],
                "min_distance": s["min_distance"],
                "max_abs_rate": s["max_abs_rate"],
                "qp_solves": solves,
                "qp_soft_solves": qp.get("soft_solves", 0),
                "qp_inaccurate": qp.get("inaccurate", 0),
                "qp_mean_iterations": qp.get("mean_iterations", float("nan")),
                "qp_us_per_solve": 1e6 * qp.get("seconds", 0.0) / solves if solves else float("nan"),
                "seconds": s["seconds"],
            }
        )
    return rows


def _noise(quick: bool) -> list[dict[str, Any]]:
    rows = []
    seeds = range(1) if quick else range(10)
    for k in (2, 3):
        for feasible in (False, True):
            for seed in seeds:
                cfg = optnav.scenario(
                    k, speed_feasible=feasible, rate_margin=0.3 if feasible else 0.0, K=3 if quick else 10
                )
                s = _summary(cfg, seed)
                rows.append(
                    {
                        "study": "noise",
                        "scenario": k,
                        "speed_feasible": feasible,
                        "seed": seed,
                        "messages_nl1_nl2": s["messages_expected_nl1_nl2"],
                        "messages_nl1": s["messages_expected_nl1"],
                        "message_gain": s["message_gain"],
                        "min_distance": s["min_distance"],
                        "time_saturated": s["time_saturated"],
                        "finite": s["finite"],
                        "seconds": s["seconds"],
                    }
                )
    return rows


def _plot(rows: list[dict[str, Any]], out: Path) -> None:
    import pandas as pd
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from optnav.plotting.simulation import save_figure

    frame = pd.DataFrame(rows)
    fig = Figure(figsize=(11, 8), layout="constrained")
    FigureCanvasAgg(fig)
    (a, b), (c, d) = fig.subplots(2, 2)
    dt = frame[frame.study == "dt"]
    a.loglog(dt["dt"], dt["tracking_error_max"], "o-", label="max |d - D|")
    a.loglog(dt["dt"], dt["tracking_error_rms"], "s--", label="RMS |d - D|")
    a.set_xlabel("integrator step dt (s)")
    a.set_ylabel("tracking error (m)")
    a.set_title("Scenario I: integrator step vs tracking error")
    a.legend()
    off = frame[frame.study == "offset"]
    for feasible, label in ((False, "plain NL2"), (True, "rate bound")):
        sub = off[off.speed_feasible == feasible]
        b.plot(sub["offset"], sub["time_saturated"], "o-", label=f"{label}: saturated (s)")
        b.plot(sub["offset"], 100 * sub["tracking_error_max"], "x--", label=f"{label}: 100 x max |d-D| (m)")
    b.set_xlabel("cross-track offset of the USV start (m)")
    b.set_title("Speed-feasible planning")
    b.legend(fontsize=8)
    trk = frame[(frame.study == "tracking") & (frame.a_max < 1e9)]
    for limits, style in ((False, "-"), (True, "--")):
        sub = trk[trk.enforce_limits == limits]
        tag = "with D1/h limits" if limits else "no limits"
        c.semilogx(sub["a_max"], sub["tracking_error_max"], "o" + style, label=f"max |d - D| (m), {tag}")
        c.semilogx(sub["a_max"], sub["tracking_error_rms"], "s" + style, label=f"RMS |d - D| (m), {tag}")
    from matplotlib.ticker import NullFormatter

    c.xaxis.set_minor_formatter(NullFormatter())
    c.set_xlabel("acceleration bound a_max (m/s^2)")
    c.set_title("Acceleration-limited tracking (OSQP)")
    c.legend()
    tim = frame[frame.study == "timing"]
    d.bar(tim["planner"], tim["planning_seconds"], label="planning")
    d.bar(tim["planner"], tim["loop_seconds"], bottom=tim["planning_seconds"], label="integration, messages")
    d.axhline(TARGET_SECONDS, color="r", ls="--", label="2 s target")
    d.set_ylabel("seconds (median)")
    d.set_title("Scenario I, 520 s, dt = 0.01 s")
    d.legend()
    save_figure(fig, out / "simulation.png")


def run(out: Path, quick: bool) -> list[dict[str, Any]]:
    """Run every study; write ``simulation.csv``/``.json``/``.png`` into ``out``; return the rows."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    rows: list[dict[str, Any]] = []
    for study in (_scenario_i_seconds, _timing, _dt, _offset, _tracking, _noise):
        rows += study(quick)
    write_rows(out, "simulation", rows, meta={"quick": quick, "seconds": time.perf_counter() - start})
    _plot(rows, out)
    return rows


def readme_block(out: Path) -> str:
    """Compact Markdown of ``out/simulation.csv`` for the harness's README block."""
    import pandas as pd

    from benchmarks import markdown_table

    frame = pd.read_csv(Path(out) / "simulation.csv")
    parts = []
    views = {
        "scenario_I_seconds": ["repeats", "seconds", "seconds_min", "seconds_max", "planning_seconds"],
        "timing": [
            "planner",
            "dt",
            "repeats",
            "seconds",
            "planning_seconds",
            "ratio_to_target",
            "messages_nl1_nl2",
        ],
        "dt": ["dt", "tracking_error_max", "tracking_error_rms", "max_abs_rate", "seconds"],
        "offset": [
            "offset",
            "speed_feasible",
            "rho_t0",
            "time_saturated",
            "tracking_error_max",
            "messages_nl1_nl2",
        ],
        "tracking": [
            "a_max",
            "enforce_limits",
            "tracking_error_max",
            "tracking_error_rms",
            "messages_nl1_nl2",
            "min_distance",
            "max_abs_rate",
            "qp_mean_iterations",
            "qp_us_per_solve",
        ],
    }
    for study, cols in views.items():
        sub = frame[frame.study == study][cols]
        if len(sub):
            parts += [f"**{study}**", "", markdown_table(sub)]
    noise = frame[frame.study == "noise"]
    if len(noise):
        agg = (
            noise.groupby(["scenario", "speed_feasible"])
            .agg(
                seeds=("seed", "count"),
                message_gain=("message_gain", "mean"),
                min_distance=("min_distance", "min"),
                time_saturated=("time_saturated", "mean"),
            )
            .reset_index()
        )
        parts += ["**noise** (mean over seeds; min distance is the minimum)", "", markdown_table(agg)]
    import os

    rel = os.path.relpath(Path(out).resolve(), Path(__file__).resolve().parent)
    parts.append(f"![simulation.png]({rel}/simulation.png)")
    return "\n".join(parts) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="small version (seconds)")
    mode.add_argument("--full", action="store_true", help="the published tables (default)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="results folder")
    args = parser.parse_args(argv)
    rows = run(args.out, args.quick)
    print(f"wrote {len(rows)} rows to {args.out / 'simulation.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
