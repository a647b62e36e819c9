"""Theorem 1 benchmark: V(n_e, N_e) against the certified continuous optimum on three instances.

Instances
---------
``paper``
    The section 5 window (d0 = 50 m, eps = 0.95): the risk budget binds.
``d1_binds``
    d0 = 20 m, eps = 6: the budget is slack and the optimum runs down to the collision
    distance D1 = 10 m and stays there, so D1 is the binding constraint.
``d2_matters``
    d0 = 115 m, eps = 0.2: the window starts beyond the safe distance D2 = 110 m; the optimum
    dips below D2 for as long as the budget allows, so the risk cut-off at D2 shapes it.

Writes ``convergence.csv/.json`` (every cell), ``convergence_rates.csv/.json`` (fitted
log-log slopes), ``convergence.md`` (Markdown tables) and per instance
``convergence_<instance>_loglog.png`` and ``..._heatmap.png`` into ``--out``.

Usage: ``python -m benchmarks.convergence [--quick | --full] [--out DIR] [--time-limit S]``;
``--jump-study`` writes ``jump_certificate.csv/.json`` (how the d2_matters ``V*`` is certified,
and an ablation of the jump-class bound) instead.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd

import optnav
from benchmarks import DEFAULT_OUT, markdown_table, write_rows
from optnav.studies.convergence import convergence_study, fit_rates, to_markdown

#: The three instances (DistanceProblem changes to the paper's window).
INSTANCES: dict[str, dict[str, Any]] = {
    "paper": {},
    "d1_binds": {"d0": 20.0, "eps": 6.0},
    "d2_matters": {"d0": 115.0, "eps": 0.2},
}

QUICK_GRID = {"n_e": (1, 2, 4), "N_e": (1, 2, 5)}
FULL_GRID = {"n_e": (1, 2, 4, 8, 16), "N_e": (1, 2, 5, 10, 25, 50, 100, 200)}


def run(
    out: Path, quick: bool, *, time_limit: float | None = None, progress: bool = False,
    instances: tuple[str, ...] | None = None,
) -> pd.DataFrame:
    """Run the study on every instance; write the tables and figures into ``out``.

    Parameters
    ----------
    out : Path
        Results folder.
    quick : bool
        Small grid (n_e in 1, 2, 4; N_e in 1, 2, 5) for CI, without the jump-class bound
        (so d2_matters' V* stays the solver's bracket); else the full grid, with it.
    time_limit : float, optional
        Seconds per cell for the exact solver (default 20). Quick mode sets no time limit
        (only the solver's label cap), so its cells do not depend on the machine's speed.
    progress : bool
        Progress bars over the cells.
    instances : tuple of str, optional
        A subset of :data:`INSTANCES`.

    Returns
    -------
    DataFrame
        Every cell of every instance (columns of ``optnav.studies.convergence.CELL_COLUMNS``).
    """
    from optnav.plotting.convergence import save_convergence_figures

    grid = QUICK_GRID if quick else FULL_GRID
    limit = time_limit if time_limit is not None else (None if quick else 20.0)
    names = instances or tuple(INSTANCES)
    tables: list[pd.DataFrame] = []
    continuous: dict[str, Any] = {}
    md = ["# Theorem 1 study", ""]
    t0 = time.perf_counter()
    for name in names:
        problem = optnav.paper_problem(**INSTANCES[name])
        table = convergence_study(
            problem, grid["n_e"], grid["N_e"], instance=name, time_limit_per_cell=limit,
            progress=progress, jump_time_limit=0.0 if quick else 600.0,
        )
        continuous[name] = table.attrs["continuous"]
        save_convergence_figures(table, out, prefix=f"convergence_{name}", title=name)
        rates = fit_rates(table)
        md += [f"## {name} ({INSTANCES[name] or 'paper window'})", "",
               _vstar_line(table.attrs["continuous"]), "", to_markdown(table)]
        if not rates.empty:
            md += ["Fitted log-log slopes of the gap:", "", markdown_table(rates), ""]
        tables.append(table)
    cells = pd.concat(tables, ignore_index=True)
    rates = fit_rates(cells)
    meta = {"quick": quick, "grid": grid, "time_limit_per_cell": limit,
            "instances": {n: INSTANCES[n] for n in names}, "continuous": continuous,
            "seconds_total": time.perf_counter() - t0}
    write_rows(out, "convergence", cells, meta=meta)
    write_rows(out, "convergence_rates", rates, meta=meta)
    from optnav.io import atomic_write

    with atomic_write(Path(out) / "convergence.md") as fh:
        fh.write("\n".join(md) + "\n")
    return cells


def jump_study(out: Path, instance: str = "d2_matters",
               ablation_K: tuple[int, ...] = (8, 16, 32)) -> pd.DataFrame:
    """How the jump-class bound certifies ``V*`` on one instance, with an ablation.

    Writes ``jump_certificate.csv/.json`` into ``out``: one row per measurement

    * ``solver``: ``optnav.solve(method="continuous", tol=1e-6)`` alone (value, bound, s);
    * ``lagrangian``: the Lagrangian grid bound alone, minimised over a multiplier scan
      (the duality gap of the jump);
    * ``jump``: :func:`jump_certify` (value, bound, gap, s, programmes) and, per class, its
      bound (``class_<n>`` rows);
    * ``ablation``: the bound of the optimum's class at the polished multiplier for each
      cell count ``K`` with and without the quadratic potentials.

    Returns the rows as a DataFrame.
    """
    import numpy as np

    from optnav.solvers.continuous.certificate import jump
    from optnav.solvers.continuous.certificate.grid import grid_bound

    p = optnav.paper_problem(**INSTANCES[instance])
    rows: list[dict[str, Any]] = []
    t = time.perf_counter()
    plan = optnav.solve(p, method="continuous", tol=1e-6)
    rows.append({"kind": "solver", "K": math.nan, "quadratic": "", "value": plan.value,
                 "bound": plan.upper_bound, "seconds": time.perf_counter() - t,
                 "detail": plan.message})
    t = time.perf_counter()
    lag = min(grid_bound(p, lam, work=4e7).value for lam in np.geomspace(1e-3, 1.0, 31))
    rows.append({"kind": "lagrangian", "K": math.nan, "quadratic": "", "value": math.nan,
                 "bound": lag, "seconds": time.perf_counter() - t,
                 "detail": "grid_bound minimised over 31 multipliers in [1e-3, 1]"})
    t = time.perf_counter()
    cert = jump.jump_certify(p, [np.asarray(plan.distance, dtype=float)])
    rows.append({"kind": "jump", "K": 16, "quadratic": "yes", "value": cert.value,
                 "bound": cert.bound, "seconds": time.perf_counter() - t, "detail": cert.detail})
    for n, b in enumerate(cert.classes):
        rows.append({"kind": f"class_{n}", "K": 16, "quadratic": "yes", "value": cert.value,
                     "bound": float(b), "seconds": math.nan, "detail": ""})
    assert cert.x is not None
    x = cert.x
    deep = jump._pattern(p, x)
    _, _, lam = jump.polish(p, x, deep)
    n_star = int(deep.sum())
    s = jump.potentials(p, x, deep, lam)
    rho = np.cumsum(p.reception.second_derivative(x)[::-1])[::-1]
    for K in ablation_K:
        for quad in (False, True):
            t = time.perf_counter()
            b = jump.class_bounds(p, K, lam, s, rho=rho if quad else None, centre=x)
            rows.append({"kind": "ablation", "K": K, "quadratic": "yes" if quad else "no",
                         "value": cert.value, "bound": float(b[n_star]),
                         "seconds": time.perf_counter() - t,
                         "detail": f"class {n_star} at lam = {lam:.6g} (one programme)"})
    table = pd.DataFrame(rows)
    table["rel_gap"] = (table["bound"] - table["value"]) / table["value"]
    write_rows(out, "jump_certificate", table,
               meta={"instance": instance, "problem": INSTANCES[instance]})
    return table


def _vstar_line(cont: dict[str, Any]) -> str:
    """One line on how ``V*`` was certified: bracket, relative gap, seconds, method."""
    v, ub = float(cont["value"]), float(cont["upper_bound"])
    gap = (ub - v) / abs(v) if v and math.isfinite(ub) else math.inf
    return (f"V* in [{v:.10g}, {ub:.10g}] (relative gap {gap:.2g}, status {cont['status']}, "
            f"{float(cont['seconds']):.3g} s): {cont['message']}")


def readme_block(out: Path) -> str:
    """The block of benchmarks/README.md: rates, the cell tables, and the figures."""
    import os

    here = Path(__file__).resolve().parent
    rel = os.path.relpath(Path(out).resolve(), here)
    rates = pd.read_csv(Path(out) / "convergence_rates.csv")
    text = (Path(out) / "convergence.md").read_text(encoding="utf-8").split("\n", 2)[2]
    text = "\n".join("#### " + line[3:] if line.startswith("## ") else line
                     for line in text.splitlines())
    lines = ["Fitted log-log slopes of the gap V* − V (all instances):", "",
             markdown_table(rates) if not rates.empty else "_no resolved gaps_", "", text, ""]
    jump_csv = Path(out) / "jump_certificate.csv"
    if jump_csv.exists():  # how the d2_matters V* is certified (--jump-study)
        jt = pd.read_csv(jump_csv)
        keep = jt[~jt["kind"].astype(str).str.startswith("class_")].copy()
        for col in ("value", "bound"):
            keep[col] = keep[col].map(lambda v: f"{v:.10g}")
        keep["quadratic"] = keep["quadratic"].fillna("")
        lines += ["#### How V* of d2_matters is certified (`--jump-study`)", "",
                  markdown_table(keep[["kind", "K", "quadratic", "value", "bound", "rel_gap",
                                       "seconds"]]), ""]
    for name in INSTANCES:
        for kind in ("loglog", "heatmap"):
            png = Path(out) / f"convergence_{name}_{kind}.png"
            if png.exists():
                lines.append(f"![{name} {kind}]({rel}/{png.name})")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="small grid (seconds)")
    size.add_argument("--full", action="store_true", help="published grid (default)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--time-limit", type=float, default=None, help="exact solver seconds per cell")
    parser.add_argument("--instance", action="append", choices=sorted(INSTANCES), default=None)
    parser.add_argument("--jump-study", action="store_true",
                        help="only the jump-class certificate study of d2_matters")
    args = parser.parse_args(argv)
    if args.jump_study:
        print(markdown_table(jump_study(args.out)))
        return 0
    cells = run(args.out, args.quick, time_limit=args.time_limit, progress=True,
                instances=tuple(args.instance) if args.instance else None)
    print((args.out / "convergence.md").read_text())
    print(f"{len(cells)} cells written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
