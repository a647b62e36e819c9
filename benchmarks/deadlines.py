"""Deadline benchmark: how far past ``time_limit`` does each solver return?

Every method (``brute``, ``exact``, ``continuous``) runs with a ``time_limit`` on

* the reproducers of issue 12 (``benchmarks/results/fuzz_wide``: the deadline overruns and hangs
  of the wide fuzz, the long-T table case ``continuous_hang_uninterruptible``, the paper's
  window at N = 5e4 for brute, finding B1 of the fuzz engineer's report and the continuous hangs
  of the fuzz's journals kept in ``results/deadlines/fuzz_cases.json``), at 2 s;
* a sweep of sizes: the paper's window at N = 1e3 .. 1e5 samples, class (5, 5), at 0.5 s and
  2 s; and of classes on the paper's window: exact at (20, 20) .. (100, 100), brute at (5, 5) ..
  (7, 7),

and the overrun ``elapsed / time_limit`` is recorded (wall clock, and CPU seconds to tell the
machine's load apart), with the outcome (status, or the typed error). The target of the issue:
every call returns within ``1.1 * time_limit + 1 s``. Calls that finish before the limit have
a ratio below 1. numba compiles every kernel once before the timings (a warm-up solve per
method), since first-call compilation is not covered by the deadlines.

Writes into ``--out`` (default ``benchmarks/results/deadlines``): ``deadlines.csv/.json`` (one
row per call: ``suite, case, N, method, time_limit, seconds, cpu_seconds, ratio, within,
outcome``), ``deadlines_summary.csv/.json`` (median and max ratio per suite and method, count of
calls past the target) and ``deadlines.png`` (ratio against N).

Usage: ``python -m benchmarks.deadlines [--quick] [--out DIR] [--repeats R]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import optnav
from benchmarks import write_rows

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "deadlines"
FUZZ = Path(__file__).resolve().parent / "results" / "fuzz_wide"
METHODS = ("brute", "exact", "continuous")
#: The issue's allowance: 10 % of the limit plus one second.
ALLOWANCE = (1.1, 1.0)
FINDING_B1 = {
    "fields": {"d0": 246.87152829663512, "T": 76996.01581698628, "N": 12, "D1": 110.33102227430616,
               "D2": 544.644077100991, "h": 0.19980953489358022, "eps": 19200.145480928237},
    "reception": {"kind": "reciprocal", "offset": 3.366603171216715},
    "risk": {"kind": "table", "distance": [47.349995388074305, 245.74925065464404,
                                           315.92792997263825, 597.1782362348782],
             "value": [0.8726839411268908, 0.5690940401932268, 0.5067379444764359,
                       0.3521166630963692]},
}


def _options(method: str, n_e: int = 4, N_e: int = 4) -> dict[str, Any]:
    if method == "continuous":
        return {"tol": 1e-4}
    return {"n_e": n_e, "N_e": N_e, **({"max_candidates": 10**9} if method == "brute" else {})}


def reproducers() -> Iterator[tuple[str, Callable[[], optnav.DistanceProblem], int, int, tuple[str, ...]]]:
    """``(name, build, n_e, N_e, methods)`` for every reproducer of the issue."""
    from benchmarks.fuzz import build_model
    from benchmarks.fuzz_wide_cases import build_problem

    def from_fuzz(case: dict[str, Any]) -> Callable[[], optnav.DistanceProblem]:
        def build() -> optnav.DistanceProblem:
            fields = dict(case["fields"])
            fields["reception"] = build_model("reception", case["reception"])
            fields["risk"] = build_model("risk", case["risk"])
            return optnav.DistanceProblem.from_dict(fields)
        return build

    seen: set[str] = set()
    for path in sorted(FUZZ.glob("fuzz_wide_*_seed*.json")):
        examples = json.loads(path.read_text())["meta"]["examples"]
        for key in ("deadline_overruns", "hangs"):
            for ex in examples.get(key, []):
                name = f"{path.stem.removeprefix('fuzz_wide_')}#{ex['case_index']}"
                if name in seen:
                    continue
                seen.add(name)
                case = ex["case"]
                yield name, from_fuzz(case), case["n_e"], case["N_e"], METHODS
    repro = json.loads((FUZZ / "reproducers.json").read_text())
    hang = repro.get("previous", repro)["continuous_hang_uninterruptible"]["case"]
    yield ("continuous_hang_uninterruptible", lambda: optnav.DistanceProblem.from_dict(hang), 5, 5,
           ("continuous",))
    kept = json.loads((DEFAULT_OUT / "fuzz_cases.json").read_text())["cases"]
    for name, case in kept.items():  # the wide fuzz's continuous hangs, from its journals
        yield name, (lambda c=case: build_problem(c)), case["n_e"], case["N_e"], METHODS
    yield "brute_paper_N5e4", lambda: optnav.paper_problem(N=50_000), 4, 4, ("brute",)
    yield "finding_B1", lambda: build_problem(FINDING_B1), 5, 5, ("continuous",)


def run_one(problem: optnav.DistanceProblem, method: str, limit: float, n_e: int,
            N_e: int) -> dict[str, Any]:
    """One call with ``time_limit=limit``: wall and CPU seconds, ratio, outcome."""
    t, c = time.perf_counter(), time.process_time()
    try:
        plan = optnav.solve(problem, method=method, time_limit=limit, **_options(method, n_e, N_e))
        outcome = str(plan.status)
    except optnav.OptnavError as exc:
        outcome = type(exc).__name__
    seconds, cpu = time.perf_counter() - t, time.process_time() - c
    return {"method": method, "time_limit": limit, "seconds": seconds, "cpu_seconds": cpu,
            "ratio": seconds / limit, "within": seconds <= ALLOWANCE[0] * limit + ALLOWANCE[1],
            "outcome": outcome}


def _warm_up() -> None:
    """Compile every kernel once (first-call compilation is outside the deadlines)."""
    p = optnav.paper_problem(N=200)
    for method in METHODS:
        optnav.solve(p, method=method, **_options(method, 3, 3))


def campaign(quick: bool, repeats: int) -> list[dict[str, Any]]:
    """Every row of the benchmark."""
    rows: list[dict[str, Any]] = []
    sizes = (1000, 10_000) if quick else (1000, 10_000, 50_000, 100_000)
    limits = (0.5,) if quick else (0.5, 2.0)
    for N in sizes:
        problem = optnav.paper_problem(N=N)
        for method in METHODS:
            for limit in limits:
                for r in range(repeats):
                    rows.append({"suite": "sizes", "case": f"paper_N{N}", "N": N, "repeat": r,
                                 **run_one(problem, method, limit, 5, 5)})
                    print(_line(rows[-1]), file=sys.stderr, flush=True)
    if quick:
        return rows
    window = optnav.paper_problem()
    for method, classes in (("exact", ((20, 20), (50, 50), (100, 100))),
                            ("brute", ((5, 5), (6, 6), (7, 7)))):
        for n_e, N_e in classes:
            for limit in limits:
                rows.append({"suite": "classes", "case": f"paper_{n_e}x{N_e}", "N": window.N,
                             "repeat": 0, **run_one(window, method, limit, n_e, N_e)})
                print(_line(rows[-1]), file=sys.stderr, flush=True)
    for name, build, n_e, N_e, methods in reproducers():
        try:
            problem = build()
        except optnav.OptnavError:
            continue
        for method in methods:
            rows.append({"suite": "reproducers", "case": name, "N": problem.N, "repeat": 0,
                         **run_one(problem, method, 2.0, n_e, N_e)})
            print(_line(rows[-1]), file=sys.stderr, flush=True)
    return rows


def _line(row: dict[str, Any]) -> str:
    return (f"{row['suite']:11s} {row['case']:38s} {row['method']:10s} limit {row['time_limit']:g} s:"
            f" {row['seconds']:.2f} s (cpu {row['cpu_seconds']:.2f}) ratio {row['ratio']:.2f}"
            f" {row['outcome']}")


def summary(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Median and max ratio per suite and method; calls past the allowance."""
    out = []
    for suite in sorted({r["suite"] for r in rows}):
        for method in METHODS:
            sel = [r for r in rows if r["suite"] == suite and r["method"] == method]
            if not sel:
                continue
            # calls that end before the limit say nothing about the deadline: report both
            hit = [r for r in sel if r["seconds"] >= r["time_limit"]]
            out.append({
                "suite": suite, "method": method, "calls": len(sel), "reached_limit": len(hit),
                "median_ratio": statistics.median(r["ratio"] for r in sel),
                "median_ratio_at_limit": statistics.median(r["ratio"] for r in hit) if hit else None,
                "max_ratio": max(r["ratio"] for r in sel),
                "max_seconds_over": max(r["seconds"] - r["time_limit"] for r in sel),
                "past_allowance": sum(not r["within"] for r in sel),
            })
    return out


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for method, marker in zip(METHODS, "os^", strict=True):
        sel = [r for r in rows if r["method"] == method]
        ax.scatter([r["N"] for r in sel], [r["ratio"] for r in sel], marker=marker, label=method,
                   alpha=0.7)
    for limit, style in ((0.5, ":"), (2.0, "--")):
        ax.axhline(ALLOWANCE[0] + ALLOWANCE[1] / limit, color="grey", ls=style,
                   label=f"allowance at {limit:g} s")
    ax.set_xscale("log")
    ax.set_xlabel("N (samples)")
    ax.set_ylabel("elapsed / time_limit")
    ax.legend(fontsize=8)
    ax.set_title("Deadline overrun per call")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="two sizes, one limit, no reproducers")
    mode.add_argument("--full", action="store_true", help="every size, limit and reproducer (default)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore", RuntimeWarning)  # overflow warnings of the acoustic presets
    _warm_up()
    rows = campaign(args.quick, args.repeats)
    args.out.mkdir(parents=True, exist_ok=True)
    meta = {"allowance": {"factor": ALLOWANCE[0], "seconds": ALLOWANCE[1]}, "quick": args.quick,
            "repeats": args.repeats}
    write_rows(args.out, "deadlines", rows, meta=meta)
    summ = summary(rows)
    write_rows(args.out, "deadlines_summary", summ, meta=meta)
    _plot(rows, args.out / "deadlines.png")
    for s in summ:
        print(s)
    return 0


if __name__ == "__main__":
    sys.exit(main())
