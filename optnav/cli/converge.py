"""``optnav converge PROBLEM.toml``: the Theorem 1 study on one problem (CSV, Markdown, plots)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from optnav._validate import real
from optnav.cli.plan import add_problem_arguments, problem_from_args
from optnav.solvers.registry import METHODS

if TYPE_CHECKING:
    import pandas as pd


def int_list(text: str) -> tuple[int, ...]:
    """Parse ``"1,2,4,8"`` into a tuple of positive integers (argparse type)."""
    try:
        values = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from exc
    if not values or any(v < 1 for v in values):
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Add the ``converge`` sub-command to ``sub``."""
    p = sub.add_parser("converge", help="Theorem 1 study: V(n_e, N_e) against the continuous optimum")
    add_problem_arguments(p)
    p.add_argument("--n-e", dest="n_e", type=int_list, default=(1, 2, 4, 8),
                   help="rate resolutions, comma-separated (default 1,2,4,8)")
    p.add_argument("--N-e", dest="N_e", type=int_list, default=(1, 2, 5, 10, 25, 50),
                   help="interval counts, comma-separated (default 1,2,5,10,25,50)")
    discrete = [name for name, entry in METHODS.items() if entry.family == "discrete"]
    p.add_argument("--method", default="auto",
                   help=f"auto | {' | '.join(discrete)} (default auto: exact)")
    p.add_argument("--time-limit", type=float, default=30.0,
                   help="exact solver's seconds per cell before it brackets (default 30; inf: none)")
    p.add_argument("--max-labels", type=int, default=None,
                   help="exact solver's label cap per cell before it brackets")
    p.add_argument("--max-candidates", type=int, default=2 * 10**6,
                   help="complete search refuses larger classes (default 2e6)")
    p.add_argument("--tol", type=float, default=1e-6, help="continuous solver's relative gap target")
    p.add_argument("--name", default=None, help="instance label (default: the file's stem)")
    p.add_argument("--out", default=None, help="folder for CSV, Markdown, JSON and PNG files")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--progress", action="store_true", help="progress bar on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the study on the problem file; print the tables, write the files with ``--out``."""
    from optnav.studies.convergence import convergence_study

    problem = problem_from_args(args)
    name = args.name or Path(args.problem).stem
    time_limit = args.time_limit
    if time_limit is not None and time_limit != math.inf:
        time_limit = real("--time-limit", time_limit, lo=0.0, lo_open=True)
    table = convergence_study(
        problem, args.n_e, args.N_e, instance=name, method=args.method,
        time_limit_per_cell=time_limit, max_candidates=args.max_candidates,
        continuous_tol=args.tol, progress=args.progress, max_labels_per_cell=args.max_labels,
    )
    _print_tables(table)
    if args.out:
        _write_outputs(table, Path(args.out), name, plots=not args.no_plots)
    return 0


def _print_tables(table: pd.DataFrame) -> None:
    """The cell table and the fitted slopes on stdout."""
    from optnav.studies.convergence import fit_rates, to_markdown

    rates = fit_rates(table)
    sys.stdout.write(to_markdown(table))
    if not rates.empty:
        sys.stdout.write("\nfitted log-log slopes of the gap:\n")
        sys.stdout.write(rates.to_string(index=False) + "\n")


def _write_outputs(table: pd.DataFrame, out: Path, name: str, *, plots: bool) -> None:
    """CSV, Markdown and JSON files of the study (and its PNG figures) into ``out``."""
    from optnav.io import atomic_write, write_json
    from optnav.studies.convergence import fit_rates, to_markdown

    with atomic_write(out / f"{name}_convergence.csv") as fh:
        table.to_csv(fh, index=False)
    with atomic_write(out / f"{name}_rates.csv") as fh:
        fit_rates(table).to_csv(fh, index=False)
    with atomic_write(out / f"{name}_convergence.md") as fh:
        fh.write(to_markdown(table))
    cont = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in table.attrs["continuous"].items()}
    write_json(out / f"{name}_continuous.json", cont)
    if plots:
        from optnav.plotting.convergence import save_convergence_figures

        save_convergence_figures(table, out, prefix=f"{name}_convergence", title=name)
