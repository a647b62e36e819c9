"""Discrete benchmark: the paper's complete search against the exact solver over (n_e, N_e).

Both methods solve the same class (rates ``j*h/n_e`` on ``N_e`` intervals, eqs. 11-14 of the
paper) in the same process; complete search (``brute``) only where it fits (at most
``--brute-max`` candidate profiles), the exact solver everywhere, with a time limit beyond which it
returns a bracketed plan (``--full`` only: ``--quick`` has no time limit). Times are medians
of repeats; speed-ups are ratios of medians measured in the same run.

Instances (changes to the paper's window): ``paper`` (d0 = 50 m, eps = 0.95: the budget
binds), ``d1_binds`` (d0 = 20 m, eps = 6: the profile runs down to D1) and ``d2_matters``
(d0 = 115 m, eps = 0.2: the window starts beyond the safe distance D2).

Writes into ``--out`` (default ``benchmarks/results/discrete``):
``discrete.csv/.json`` (one row per instance, size and method: ``instance, n_e, N_e,
candidates, method, seconds, value, status, upper_bound, gap, labels, repeats``),
``discrete_ratios.csv/.json`` (brute/exact per size), ``discrete.md`` (the tables) and
``discrete_time.png`` (time against ``(2 n_e + 1) ** N_e``, log-log).

``--targets`` runs only the issue's large targets (no time limit, one solve each: the paper's
window at (50, 50) and (100, 100), ``d2_matters`` at (50, 50)) and writes
``discrete_targets.csv/.json/.md`` with wall and CPU seconds, labels, the dual gap and the
machine's load average.

``--speedup`` measures the issue's two exact targets, the paper's window at (100, 100) and
``d2_matters`` at (50, 50), as the median of ``--repeats`` (default 3) fresh processes each,
wall and CPU seconds with the solver's phase breakdown (``plan.info["phase_seconds"]``), against
the code at commit :data:`BASELINE_COMMIT` run from a ``git worktree`` in /tmp in the same run
(its runs interleaved with the current code's, so both see the same load). It writes
``discrete_speedup.csv/.json`` (one row per run), ``discrete_speedup_summary.csv/.json``
(medians, speed-up ratios baseline/current, value agreement), ``discrete_speedup.md`` and
``discrete_speedup.png`` (the phases of the current code beside the baseline's total).

Usage: ``python -m benchmarks.discrete [--quick | --full | --targets | --speedup] [--out DIR]
[--time-limit S] [--repeats R] [--baseline COMMIT]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd

import optnav
from benchmarks import markdown_table, write_rows

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "discrete"

INSTANCES: dict[str, dict[str, Any]] = {
    "paper": {},
    "d1_binds": {"d0": 20.0, "eps": 6.0},
    "d2_matters": {"d0": 115.0, "eps": 0.2},
}

#: Sizes where both methods run (complete search only up to ``brute_max`` candidates).
FULL_BOTH = [(2, 2), (2, 4), (3, 3), (2, 6), (3, 4), (4, 4), (3, 5), (5, 4), (4, 5), (5, 5),
             (3, 7), (6, 5), (4, 6), (5, 6)]
#: Sizes for the exact solver alone (the minute reach on the paper's window).
FULL_EXACT = [(6, 6), (8, 8), (10, 10), (12, 12), (15, 10), (10, 15), (10, 20), (15, 15),
              (20, 10), (20, 20), (25, 25), (30, 30), (40, 40), (25, 50), (50, 50), (100, 50),
              (50, 100), (60, 60), (75, 75), (100, 100)]
#: Exact-only sizes on the other two instances.
OTHER_EXACT = [(6, 6), (8, 8), (10, 10), (15, 15), (20, 20), (30, 30)]
QUICK_BOTH = [(2, 2), (3, 3), (4, 4)]
QUICK_EXACT = [(6, 6)]


def _timed(func: Any, repeats: int) -> tuple[float, Any]:
    """Median seconds of ``repeats`` calls and the last result (or the exception raised)."""
    times, result = [], None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        try:
            result = func()
        except optnav.InfeasibleError as exc:
            result = exc
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def _row(instance: str, n_e: int, N_e: int, method: str, seconds: float, result: Any,
         repeats: int) -> dict[str, Any]:
    row: dict[str, Any] = {
        "instance": instance, "n_e": n_e, "N_e": N_e, "candidates": (2 * n_e + 1) ** N_e,
        "method": method, "seconds": seconds, "repeats": repeats,
    }
    if isinstance(result, optnav.InfeasibleError):
        row.update(value=math.nan, status="infeasible", upper_bound=math.nan, gap=math.nan,
                   labels=0, min_risk=result.min_risk)
        return row
    plan: optnav.Plan = result
    plan.verify()  # every plan the benchmark reports passed the independent evaluator
    row.update(value=plan.value, status=str(plan.status), upper_bound=plan.upper_bound,
               gap=plan.gap, labels=int(plan.info.get("labels", 0)),
               min_risk=math.nan)
    return row


def _repeats(seconds_once: float, quick: bool) -> int:
    """More repeats for fast cases (medians), one for slow ones."""
    if quick:
        return 1 if seconds_once > 0.2 else 3
    return 1 if seconds_once > 5 else (3 if seconds_once > 0.5 else 7)


def run(
    out: Path,
    quick: bool,
    *,
    time_limit: float | None = None,
    brute_max: int | None = None,
    instances: tuple[str, ...] | None = None,
) -> pd.DataFrame:
    """Run the grid, write the tables and the figure into ``out``, return the rows.

    Parameters
    ----------
    out : Path
        Results folder (created if missing).
    quick : bool
        A few small sizes on the paper's window (seconds, for CI), else the full grid.
    time_limit : float, optional
        Seconds for each exact solve (default 60): beyond it the plan is bracketed. Quick mode
        sets no time limit (only the solver's label cap), so its results do not depend on the
        machine's speed.
    brute_max : int, optional
        Largest class searched completely (default 2e6 candidates, quick 1e4).
    instances : tuple of str, optional
        A subset of :data:`INSTANCES` (default all; quick: the paper's window only).

    Returns
    -------
    DataFrame
        One row per (instance, size, method).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    limit = time_limit if time_limit is not None else (None if quick else 60.0)
    bmax = brute_max if brute_max is not None else (10**4 if quick else 2 * 10**6)
    names = instances or (("paper",) if quick else tuple(INSTANCES))
    both = QUICK_BOTH if quick else FULL_BOTH
    exact_only = QUICK_EXACT if quick else FULL_EXACT
    rows: list[dict[str, Any]] = []
    t_start = time.perf_counter()
    for name in names:
        problem = optnav.paper_problem(**INSTANCES[name])
        sizes = list(both) + (list(exact_only) if name == "paper" or quick else OTHER_EXACT)
        for n_e, N_e in sizes:
            count = (2 * n_e + 1) ** N_e

            def exact(n_e: int = n_e, N_e: int = N_e, p: optnav.DistanceProblem = problem) -> optnav.Plan:
                return optnav.solve(p, method="exact", n_e=n_e, N_e=N_e, time_limit=limit)

            first, _ = _timed(exact, 1)  # also warms caches
            reps = _repeats(first, quick)
            sec, res = _timed(exact, reps)
            rows.append(_row(name, n_e, N_e, "exact", sec, res, reps))
            if count <= bmax:

                def brute(n_e: int = n_e, N_e: int = N_e,
                          p: optnav.DistanceProblem = problem) -> optnav.Plan:
                    return optnav.solve(p, method="brute", n_e=n_e, N_e=N_e, max_candidates=bmax)

                first, _ = _timed(brute, 1)
                reps = _repeats(first, quick)
                sec, res = _timed(brute, reps)
                rows.append(_row(name, n_e, N_e, "brute", sec, res, reps))
            print(_progress_line(rows), file=sys.stderr, flush=True)
    frame = pd.DataFrame(rows)
    ratios = ratio_table(frame)
    meta = {"quick": quick, "time_limit": limit, "brute_max": bmax,
            "instances": {n: INSTANCES[n] for n in names},
            "seconds_total": time.perf_counter() - t_start}
    write_rows(out, "discrete", frame, meta=meta)
    write_rows(out, "discrete_ratios", ratios, meta=meta)
    from optnav.io import atomic_write

    with atomic_write(out / "discrete.md") as fh:
        fh.write(markdown(frame, ratios, meta))
    plot(frame, out / "discrete_time.png")
    return frame


def _progress_line(rows: list[dict[str, Any]]) -> str:
    r = rows[-1]
    return (f"discrete: {r['instance']} ({r['n_e']}, {r['N_e']}) {r['method']}: "
            f"{r['seconds']:.4g} s, {r['status']}")


def ratio_table(frame: pd.DataFrame) -> pd.DataFrame:
    """Per instance and size solved by both: medians, speed-up brute/exact, value agreement."""
    keys = ["instance", "n_e", "N_e", "candidates"]
    ex = frame[frame.method == "exact"].set_index(keys)
    br = frame[frame.method == "brute"].set_index(keys)
    common = ex.index.intersection(br.index)
    out = pd.DataFrame({
        "brute_s": br.loc[common, "seconds"],
        "exact_s": ex.loc[common, "seconds"],
    })
    out["speedup"] = out.brute_s / out.exact_s
    diff = (ex.loc[common, "value"] - br.loc[common, "value"]).abs() / br.loc[common, "value"].abs()
    out["value_rel_diff"] = diff.fillna(0.0)  # both infeasible: nothing to compare
    out["status"] = ex.loc[common, "status"]
    return out.reset_index()


def _seconds(limit: float | None) -> str:
    return "none (label cap only)" if limit is None else f"{limit:g} s"


def markdown(frame: pd.DataFrame, ratios: pd.DataFrame, meta: dict[str, Any]) -> str:
    """The benchmark's tables as Markdown (also the README block)."""
    ex = frame[frame.method == "exact"]
    alone = ex[~ex.set_index(["instance", "n_e", "N_e"]).index.isin(
        frame[frame.method == "brute"].set_index(["instance", "n_e", "N_e"]).index)]
    cols = ["instance", "n_e", "N_e", "candidates", "seconds", "status", "value", "upper_bound",
            "labels"]
    mode = "--quick" if meta["quick"] else "--full"
    ratios = ratios.assign(candidates=[f"{float(c):.4g}" for c in ratios.candidates])
    alone = alone.assign(candidates=[f"{float(c):.3g}" for c in alone.candidates],
                         seconds=[f"{x:.4g}" for x in alone.seconds])
    text = [
        f"_`python -m benchmarks.discrete {mode}`: exact time limit {_seconds(meta['time_limit'])}, "
        f"complete search up to {meta['brute_max']:.3g} candidates; medians of repeats in one "
        f"process._", "",
        "Complete search (brute) against the exact solver, same classes, same run:", "",
        markdown_table(ratios, digits=4), "",
        "Exact solver beyond complete search (labels = labels kept over all layers):", "",
        markdown_table(alone[cols], digits=10) if len(alone) else "_none_", "",
    ]
    return "\n".join(text)


def plot(frame: pd.DataFrame, path: Path) -> None:
    """Seconds against the number of candidate profiles, log-log, one series per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from optnav.io import atomic_write

    fig, ax = plt.subplots(figsize=(7, 4.5))
    markers = {"paper": "o", "d1_binds": "s", "d2_matters": "^"}
    colors = {"brute": "tab:red", "exact": "tab:blue"}
    for (method, inst), grp in frame.groupby(["method", "instance"]):
        grp = grp.sort_values("candidates")
        ax.loglog(grp.candidates, grp.seconds, marker=markers.get(inst, "x"), linestyle="-",
                  color=colors.get(method, "k"), alpha=0.8, label=f"{method}, {inst}")
    brk = frame[frame.status == "bracketed"]
    if len(brk):
        ax.scatter(brk.candidates, brk.seconds, facecolors="none", edgecolors="k", s=90,
                   label="bracketed (limit hit)")
    ax.set_xlabel("candidate profiles $(2n_e+1)^{N_e}$")
    ax.set_ylabel("seconds (median)")
    ax.set_title("Discrete class: complete search vs exact solver")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)


#: The large targets of ``--targets``: (instance, n_e, N_e).
TARGETS = [("paper", 50, 50), ("paper", 100, 100), ("d2_matters", 50, 50)]


def run_targets(out: Path) -> pd.DataFrame:
    """Solve each of :data:`TARGETS` once without a time limit; write and return the rows."""
    from optnav.io import atomic_write

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    optnav.solve(optnav.paper_problem(), method="exact", n_e=4, N_e=4)  # JIT caches
    rows = []
    for name, n_e, N_e in TARGETS:
        problem = optnav.paper_problem(**INSTANCES[name])
        load0 = os.getloadavg()[0]
        t0, c0 = time.perf_counter(), time.process_time()
        plan = optnav.solve(problem, method="exact", n_e=n_e, N_e=N_e)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        plan.verify()
        info = plan.info
        rows.append({
            "instance": name, "n_e": n_e, "N_e": N_e, "seconds": wall, "cpu_seconds": cpu,
            "status": str(plan.status), "value": plan.value, "upper_bound": plan.upper_bound,
            "labels": int(info.get("labels", 0)), "peak_labels": int(info.get("peak_labels", 0)),
            "dual_gap": (info["dual_bound"] - plan.value) / plan.value,
            "dual_steps": int(info.get("dual_steps", 0)), "levels": int(info.get("levels", 0)),
            "load_average": 0.5 * (load0 + os.getloadavg()[0]),
        })
        print(_progress_line([{**rows[-1], "method": "exact", "candidates": 0,
                               "gap": plan.gap}]), file=sys.stderr, flush=True)
    frame = pd.DataFrame(rows)
    write_rows(out, "discrete_targets", frame, meta={"targets": TARGETS})
    with atomic_write(out / "discrete_targets.md") as fh:
        fh.write(markdown_table(frame, digits=4) + "\n")
    return frame


#: The commit the ``--speedup`` mode measures against (the code before the session's changes).
BASELINE_COMMIT = "37fd30e"
#: The exact targets of ``--speedup``: (instance, n_e, N_e).
SPEEDUP_TARGETS = [("paper", 100, 100), ("d2_matters", 50, 50)]
REPO = Path(__file__).resolve().parent.parent

#: What a fresh process runs: warm the numba caches on a small class, then one timed solve;
#: prints one JSON line. ``{root}`` is the code tree imported (cwd and PYTHONPATH).
_CHILD = r"""
import json, os, sys, time
import optnav
assert os.path.realpath(optnav.__file__).startswith(os.path.realpath({root!r})), optnav.__file__
optnav.solve(optnav.paper_problem(), method="exact", n_e=4, N_e=4)
p = optnav.paper_problem(**{kwargs!r})
load0 = os.getloadavg()[0]
t0, c0 = time.perf_counter(), time.process_time()
plan = optnav.solve(p, method="exact", n_e={n_e}, N_e={N_e})
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
plan.verify()
print(json.dumps(dict(wall=wall, cpu=cpu, status=str(plan.status), value=plan.value,
                      labels=int(plan.info.get("labels", 0)),
                      phases=plan.info.get("phase_seconds", {{}}),
                      phases_cpu=plan.info.get("phase_cpu_seconds", {{}}),
                      load=0.5 * (load0 + os.getloadavg()[0]))))
"""


def baseline_tree(commit: str = BASELINE_COMMIT, path: Path | None = None) -> Path:
    """A ``git worktree`` of ``commit`` in /tmp (created, detached, if missing)."""
    path = Path(path or f"/tmp/optnav-discrete-baseline-{commit}")
    if not (path / "optnav" / "__init__.py").exists():
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(path), commit],
                       check=True, capture_output=True)
    return path


def _fresh_run(root: Path, instance: str, n_e: int, N_e: int) -> dict[str, Any]:
    """One solve in a fresh process importing the code under ``root``."""
    code = _CHILD.format(root=str(root), kwargs=INSTANCES[instance], n_e=n_e, N_e=N_e)
    env = dict(os.environ, PYTHONPATH=str(root))
    proc = subprocess.run([sys.executable, "-c", code], cwd=root, env=env, check=True,
                          capture_output=True, text=True)
    return dict(json.loads(proc.stdout.strip().splitlines()[-1]))


def run_speedup(out: Path, repeats: int = 3, baseline: str = BASELINE_COMMIT,
                tree: Path | None = None,
                targets: list[tuple[str, int, int]] | None = None) -> pd.DataFrame:
    """Medians of ``repeats`` fresh runs of each target, current code against ``baseline``.

    Parameters
    ----------
    out : Path
        Results folder.
    repeats : int
        Fresh processes per target and code.
    baseline : str
        The commit to compare with (its label in the tables).
    tree : Path, optional
        The baseline's code tree (default: a worktree of ``baseline`` in /tmp, created if
        missing; an existing tree is used as it is).
    targets : list of (instance, n_e, N_e), optional
        Default :data:`SPEEDUP_TARGETS`.

    Returns
    -------
    DataFrame
        The summary, one row per target; the files listed in the module text are written.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    base = baseline_tree(baseline, tree)
    rows: list[dict[str, Any]] = []
    targets = list(targets or SPEEDUP_TARGETS)
    for name, n_e, N_e in targets:
        for rep in range(repeats):  # interleaved: both versions under the same load
            for code, root in (("current", REPO), (baseline, base)):
                r = _fresh_run(root, name, n_e, N_e)
                row = {"instance": name, "n_e": n_e, "N_e": N_e, "code": code, "run": rep,
                       **{k: r[k] for k in ("wall", "cpu", "status", "value", "labels", "load")}}
                for key, prefix in (("phases", "wall "), ("phases_cpu", "cpu ")):
                    row.update({prefix + k: v for k, v in r[key].items()})
                rows.append(row)
                print(f"discrete speedup: {name} ({n_e}, {N_e}) {code} run {rep}: "
                      f"{r['wall']:.3g} s wall, {r['cpu']:.3g} s CPU, {r['status']}, "
                      f"load {r['load']:.2f}", file=sys.stderr, flush=True)
    frame = pd.DataFrame(rows)
    summary = speedup_summary(frame, baseline)
    meta = {"baseline": baseline, "baseline_tree": str(base), "repeats": repeats,
            "targets": targets}
    write_rows(out, "discrete_speedup", frame, meta=meta)
    write_rows(out, "discrete_speedup_summary", summary, meta=meta)
    from optnav.io import atomic_write

    with atomic_write(out / "discrete_speedup.md") as fh:
        fh.write(speedup_markdown(frame, summary, baseline, repeats))
    plot_speedup(frame, summary, baseline, out / "discrete_speedup.png")
    return summary


def speedup_summary(frame: pd.DataFrame, baseline: str) -> pd.DataFrame:
    """Per target: medians of wall and CPU seconds per code, ratios baseline/current, the
    largest relative value difference and the statuses."""
    out = []
    for (name, n_e, N_e), grp in frame.groupby(["instance", "n_e", "N_e"], sort=False):
        cur, old = grp[grp.code == "current"], grp[grp.code == baseline]
        row: dict[str, Any] = {"instance": name, "n_e": n_e, "N_e": N_e}
        for label, part in (("current", cur), ("baseline", old)):
            row[f"{label}_wall_s"] = float(part.wall.median())
            row[f"{label}_cpu_s"] = float(part.cpu.median())
            row[f"{label}_status"] = "/".join(sorted(set(part.status)))
        row["speedup_wall"] = row["baseline_wall_s"] / row["current_wall_s"]
        row["speedup_cpu"] = row["baseline_cpu_s"] / row["current_cpu_s"]
        ref = float(old.value.iloc[0])
        row["value"] = float(cur.value.iloc[0])
        row["value_rel_diff"] = float(((grp.value - ref).abs() / abs(ref)).max())
        row["labels_current"] = int(cur.labels.median())
        row["labels_baseline"] = int(old.labels.median())
        row["load_median"] = float(grp.load.median())
        out.append(row)
    return pd.DataFrame(out)


def _phase_names(frame: pd.DataFrame) -> list[str]:
    return [c[len("wall "):] for c in frame.columns if c.startswith("wall ")]


def speedup_markdown(frame: pd.DataFrame, summary: pd.DataFrame, baseline: str,
                     repeats: int) -> str:
    """The ``--speedup`` tables as Markdown."""
    cur = frame[frame.code == "current"]
    phases = _phase_names(frame)
    med = cur.groupby(["instance", "n_e", "N_e"], sort=False)[
        [f"wall {p}" for p in phases] + [f"cpu {p}" for p in phases]].median().reset_index()
    text = [
        f"_`python -m benchmarks.discrete --speedup`: medians of {repeats} fresh processes per "
        f"target and code, current code against commit {baseline} (a git worktree in /tmp), "
        "runs interleaved; load = 1-minute load average during the runs (2 shared cores)._", "",
        markdown_table(summary, digits=4), "",
        "Phases of the current code (median seconds, wall then CPU):", "",
        markdown_table(med, digits=3), "",
    ]
    return "\n".join(text)


def plot_speedup(frame: pd.DataFrame, summary: pd.DataFrame, baseline: str, path: Path) -> None:
    """Stacked median phase seconds (wall) of the current code beside the baseline's total."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from optnav.io import atomic_write

    phases = _phase_names(frame)
    fig, ax = plt.subplots(figsize=(7, 4.2))
    labels = []
    for x, row in enumerate(summary.itertuples(index=False)):
        grp = frame[(frame.instance == row.instance) & (frame.code == "current")]
        bottom = 0.0
        for j, ph in enumerate(phases):
            h = float(grp[f"wall {ph}"].median())
            ax.bar(x - 0.2, h, 0.38, bottom=bottom, color=f"C{j}", label=ph if x == 0 else None)
            bottom += h
        ax.bar(x - 0.2, max(0.0, row.current_wall_s - bottom), 0.38, bottom=bottom,
               color="0.8", label="other (verification, set-up)" if x == 0 else None)
        ax.bar(x + 0.2, row.baseline_wall_s, 0.38, color="k", alpha=0.6,
               label=f"{baseline} total" if x == 0 else None)
        labels.append(f"{row.instance} ({row.n_e},{row.N_e})\nx{row.speedup_wall:.2f} wall, "
                      f"x{row.speedup_cpu:.2f} CPU")
    ax.set_xticks(range(len(labels)), labels)
    ax.set_ylabel("wall seconds (median)")
    ax.set_title("Exact discrete targets: current code against the baseline")
    ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)


def readme_block(out: Path) -> str:
    """The ``discrete`` block of benchmarks/README.md: the tables and the figures (the
    ``--speedup`` section when its results exist)."""
    here = Path(__file__).resolve().parent
    rel = os.path.relpath(Path(out).resolve(), here)
    text = (Path(out) / "discrete.md").read_text(encoding="utf-8")
    text += f"\n![time against candidates]({rel}/discrete_time.png)\n"
    speed = Path(out) / "discrete_speedup.md"
    if speed.exists():
        text += "\nThe exact targets against the baseline code:\n\n"
        text += speed.read_text(encoding="utf-8")
        text += f"\n![phases of the exact targets]({rel}/discrete_speedup.png)\n"
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="a few small sizes (seconds)")
    size.add_argument("--full", action="store_true", help="the published grid (default)")
    size.add_argument("--targets", action="store_true", help="only the large targets, no limit")
    size.add_argument("--speedup", action="store_true",
                      help="the exact targets against the baseline commit (fresh processes)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="results folder")
    parser.add_argument("--time-limit", type=float, default=None, help="seconds per exact solve")
    parser.add_argument("--brute-max", type=int, default=None, help="largest complete search")
    parser.add_argument("--instance", action="append", choices=sorted(INSTANCES), default=None)
    parser.add_argument("--repeats", type=int, default=3, help="fresh runs per code (--speedup)")
    parser.add_argument("--baseline", default=BASELINE_COMMIT, help="baseline commit (--speedup)")
    args = parser.parse_args(argv)
    if args.speedup:
        print(markdown_table(run_speedup(args.out, args.repeats, args.baseline), digits=4))
        return 0
    if args.targets:
        print(markdown_table(run_targets(args.out), digits=4))
        return 0
    run(args.out, args.quick, time_limit=args.time_limit, brute_max=args.brute_max,
        instances=tuple(args.instance) if args.instance else None)
    print((args.out / "discrete.md").read_text(encoding="utf-8"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
