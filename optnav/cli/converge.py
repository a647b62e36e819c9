"""``optnav converge PROBLEM.toml``: the Theorem 1 study on one problem (CSV, Markdown, plots)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from optnav.cli.plan import add_problem_arguments, problem_from_args
from optnav.errors import InvalidParameterError


def int_list(text: str) -> tuple[int, ...]:
    """Parse ``"1,2,4,8"`` into a tuple of positive integers (argparse type)."""
    try:
        values = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from exc
    if not values or any(v < 1 for v in values):
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("converge", help="Theorem 1 study: V(n_e, N_e) against the continuous optimum")
    add_problem_arguments(p)
    p.add_argument("--n-e", dest="n_e", type=int_list, default=(1, 2, 4, 8),
                   help="rate resolutions, comma-separated (default 1,2,4,8)")
    p.add_argument("--N-e", dest="N_e", type=int_list, default=(1, 2, 5, 10, 25, 50),
                   help="interval counts, comma-separated (default 1,2,5,10,25,50)")
    p.add_argument("--method", default="auto", help="auto | exact | brute (default auto)")
    p.add_argument("--time-limit", type=float, default=30.0,
                   help="exact solver's seconds per cell before it brackets (default 30)")
    p.add_argument("--max-candidates", type=int, default=2 * 10**6,
                   help="complete search refuses larger classes (default 2e6)")
    p.add_argument("--tol", type=float, default=1e-6, help="continuous solver's relative gap target")
    p.add_argument("--name", default=None, help="instance label (default: the file's stem)")
    p.add_argument("--out", default=None, help="folder for CSV, Markdown, JSON and PNG files")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--progress", action="store_true", help="progress bar on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from optnav.io import atomic_write, write_json
    from optnav.studies.convergence import convergence_study, fit_rates, to_markdown

    problem = problem_from_args(args)
    name = args.name or Path(args.problem).stem
    if args.time_limit is not None and not args.time_limit > 0:
        raise InvalidParameterError("--time-limit", args.time_limit, "must be > 0")
    table = convergence_study(
        problem, args.n_e, args.N_e, instance=name, method=args.method,
        time_limit_per_cell=args.time_limit, max_candidates=args.max_candidates,
        continuous_tol=args.tol, progress=args.progress,
    )
    rates = fit_rates(table)
    markdown = to_markdown(table)
    sys.stdout.write(markdown)
    if not rates.empty:
        sys.stdout.write("\nfitted log-log slopes of the gap:\n")
        sys.stdout.write(rates.to_string(index=False) + "\n")
    if args.out:
        out = Path(args.out)
        with atomic_write(out / f"{name}_convergence.csv") as fh:
            table.to_csv(fh, index=False)
        with atomic_write(out / f"{name}_rates.csv") as fh:
            rates.to_csv(fh, index=False)
        with atomic_write(out / f"{name}_convergence.md") as fh:
            fh.write(markdown)
        cont = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in table.attrs["continuous"].items()}
        write_json(out / f"{name}_continuous.json", cont)
        if not args.no_plots:
            from optnav.plotting.convergence import save_convergence_figures

            save_convergence_figures(table, out, prefix=f"{name}_convergence", title=name)
    return 0
