"""Long horizons with D2 out of the optimum's reach: ``optnav.solve`` timed per size.

The long-T family (``benchmarks.continuous_longt.longt_problem``: paper models, T = N,
1-second sampling, eps halfway) on the two geometries whose optimum keeps away from ``D2``
(``D2=1000`` and ``exp-reception``), ``optnav.solve(p, method="continuous", tol=1e-6)``
in a fresh process per run (numba's kernels warmed on N = 50 first; run a cell once
beforehand when a tree's kernels are not yet in numba's cache), ``--repeats`` runs per
cell, the median reported. ``--tree
DIR`` runs the code of another source tree (``PYTHONPATH=DIR``), e.g. a worktree of an
earlier commit for the "before" column, and ``--label`` names it in the table.

Usage: ``python -m benchmarks.longt_fast [--sizes 100,1e6] [--geometries D2=1000]
[--repeats 3] [--tree DIR --label before] [--time-limit 900] [--out DIR]``; rows are
merged into ``longt_fast.csv/.json/.md`` in ``--out`` (default
``benchmarks/results/continuous``) by (label, geometry, N).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from benchmarks import markdown_table, write_rows
from benchmarks.continuous import DEFAULT_OUT

GEOMETRIES = ("D2=1000", "exp-reception")
#: What the labels of the recorded rows ran (the trees are not kept in the repository).
LABELS = {
    "before": "a5e6606 (the code just before engineer A's first commit), `git archive` tree",
    "after-lead-route": "10b67e3 (engineer A's backends/ and certificate/band.py, the lead's "
                        "solve.py as committed)",
    "after+route": "10b67e3 plus /tmp/work/A_route.patch (Newton first at every N with the "
                   "surrogate and the long-horizon band bound, before the phase route)",
}
SIZES = [100, 1000, 10_000, 100_000, 1_000_000]

_WORKER = r"""
import json, resource, sys, time
import optnav
from benchmarks.continuous_longt import longt_problem
g, N = sys.argv[1], int(float(sys.argv[2]))
optnav.solve(longt_problem(g, 50), method="continuous")
p = longt_problem(g, N)
t = time.perf_counter()
plan = optnav.solve(p, method="continuous", tol=1e-6)
dt = time.perf_counter() - t
print(json.dumps({"seconds": dt, "status": str(plan.status.value), "gap": plan.gap,
                  "value": plan.value, "upper_bound": plan.upper_bound,
                  "rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
                  "route": str(plan.info.get("start", ""))}))
"""


def _one(geometry: str, N: int, tree: str | None, time_limit: float) -> dict[str, Any]:
    """One fresh-process run; a row with ``status = "timeout"`` past ``time_limit`` s."""
    env = dict(os.environ)
    repo = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join([tree, repo] if tree else [repo])
    try:
        out = subprocess.run([sys.executable, "-c", _WORKER, geometry, str(N)], env=env,
                             capture_output=True, text=True, timeout=time_limit, check=True,
                             cwd=tempfile.gettempdir())  # not the repository: PYTHONPATH rules
    except subprocess.TimeoutExpired:
        return {"seconds": float("nan"), "status": "timeout", "gap": float("nan"),
                "value": float("nan"), "upper_bound": float("nan"), "rss_mib": float("nan"),
                "route": f"no answer within {time_limit:g} s"}
    except subprocess.CalledProcessError as exc:
        return {"seconds": float("nan"), "status": "error", "gap": float("nan"),
                "value": float("nan"), "upper_bound": float("nan"), "rss_mib": float("nan"),
                "route": exc.stderr.strip().splitlines()[-1][:200] if exc.stderr else "error"}
    row: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return row


def run(out: Path, sizes: list[int], geometries: list[str], repeats: int, tree: str | None,
        label: str, time_limit: float) -> list[dict[str, Any]]:
    """Measure every (geometry, N) ``repeats`` times; merge the median rows into the tables."""
    rows: list[dict[str, Any]] = []
    for N in sizes:
        for g in geometries:
            runs = []
            for _ in range(repeats):
                load = os.getloadavg()[0]
                r = _one(g, N, tree, time_limit)
                r["load"] = load
                runs.append(r)
                print(f"{label} {g} N={N}: {r['seconds']:.3f} s {r['status']} gap {r['gap']:.3g}"
                      f" load {load:.2f}", flush=True)
                if r["status"] in ("timeout", "error"):
                    break
            secs = [r["seconds"] for r in runs]
            last = runs[-1]
            rows.append({"label": label, "geometry": g, "N": N,
                         "seconds_median": statistics.median(secs), "runs": len(runs),
                         "seconds_all": " ".join(f"{s:.3f}" for s in secs),
                         "status": last["status"], "gap": last["gap"], "value": last["value"],
                         "upper_bound": last["upper_bound"], "rss_mib": last["rss_mib"],
                         "load_min": min(r["load"] for r in runs),
                         "load_max": max(r["load"] for r in runs), "route": last["route"]})
    _merge(out, rows)
    return rows


def _merge(out: Path, rows: list[dict[str, Any]]) -> None:
    """Merge ``rows`` into ``longt_fast.csv/.json`` (same label, geometry and N replaced) and
    re-render ``longt_fast.md``."""
    import pandas as pd

    out.mkdir(parents=True, exist_ok=True)
    path = out / "longt_fast.json"
    old: list[dict[str, Any]] = []
    if path.exists():
        old = json.loads(path.read_text()).get("rows", [])
    keys = {(r["label"], r["geometry"], r["N"]) for r in rows}
    merged = [r for r in old if (r["label"], r["geometry"], r["N"]) not in keys] + rows
    merged.sort(key=lambda r: (r["geometry"], r["N"], r["label"]))
    write_rows(out, "longt_fast", merged,
               meta={"command": "python -m benchmarks.longt_fast " + " ".join(sys.argv[1:])})
    frame = pd.DataFrame(merged)[["geometry", "N", "label", "seconds_median", "seconds_all",
                                  "status", "gap", "rss_mib", "load_min", "load_max", "route"]]
    legend = "".join(f"- `{k}`: {v}\n" for k, v in LABELS.items())
    text = ("# Long-T, D2 out of the optimum's reach: optnav.solve(tol=1e-6)\n\n"
            "Fresh process per run, numba warmed on N = 50, median of the runs; `timeout`: no "
            "answer within the run's limit (`route`). Regenerate: `python -m "
            "benchmarks.longt_fast` (see its docstring).\n\n" + legend + "\n"
            + markdown_table(frame) + "\n")
    (out / "longt_fast.md").write_text(text)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default=",".join(str(n) for n in SIZES))
    ap.add_argument("--geometries", default=",".join(GEOMETRIES))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tree", default=None)
    ap.add_argument("--label", default="after")
    ap.add_argument("--time-limit", type=float, default=900.0)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    a = ap.parse_args(argv)
    sizes = [int(float(s)) for s in a.sizes.split(",")]
    run(a.out, sizes, a.geometries.split(","), a.repeats, a.tree, a.label, a.time_limit)


if __name__ == "__main__":
    main()
