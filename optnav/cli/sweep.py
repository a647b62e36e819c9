"""``optnav sweep``: Monte Carlo over noise seeds, or a grid of (n_e, N_e, eps), on Dask."""

from __future__ import annotations

import argparse
import sys

from optnav.cli.converge import int_list
from optnav.solvers.registry import METHODS


def float_list(text: str) -> tuple[float, ...]:
    """Parse ``"0.8,0.95"`` into a tuple of floats (argparse type)."""
    try:
        values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from exc
    if not values:
        raise argparse.ArgumentTypeError(f"expected at least one number, got {text!r}")
    return values


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Add the ``sweep`` sub-command to ``sub``."""
    p = sub.add_parser("sweep", help="parallel sweeps on Dask: scenario seeds or (n_e, N_e, eps) grids")
    p.add_argument("kind", choices=("scenario", "grid"), help="what to sweep")
    p.add_argument("--scenarios", type=int_list, default=(2, 3), help="scenario numbers (default 2,3)")
    p.add_argument("--runs", type=int, default=100, help="seeds 0..runs-1 per scenario (default 100)")
    p.add_argument("--seed-start", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--batch-size", type=int, default=25, help="runs per task (default 25)")
    p.add_argument("--problem", default=None, help="grid: TOML problem file (default: the paper's window)")
    p.add_argument("--n-e", dest="n_e", type=int_list, default=(1, 2, 4), help="grid: n_e values")
    p.add_argument("--N-e", dest="N_e", type=int_list, default=(1, 2, 5), help="grid: N_e values")
    p.add_argument("--eps", type=float_list, default=None, help="grid: budgets (default: the problem's)")
    discrete = [name for name, entry in METHODS.items() if entry.family == "discrete"]
    p.add_argument("--method", default="exact",
                   help=f"grid: discrete method, {' | '.join(discrete)} (default exact)")
    p.add_argument("--time-limit", type=float, default=None, help="grid: exact solver seconds per cell")
    p.add_argument("--scheduler", default=None,
                   help="tcp://host:8786 for an existing Dask scheduler, 'serial', or a local cluster")
    p.add_argument("--workers", type=int, default=2, help="local cluster worker processes (default 2)")
    p.add_argument("--out", default="sweep_results",
                   help="output file (.parquet/.csv) or folder (default sweep_results/)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the sweep and print where its table went."""
    from optnav.errors import InvalidParameterError
    from optnav.io import load_problem
    from optnav.studies.sweeps import sweep

    if args.runs < 1:
        raise InvalidParameterError("--runs", args.runs, "must be >= 1")
    if args.seed_start < 0:
        raise InvalidParameterError("--seed-start", args.seed_start, "must be >= 0")
    options = {} if args.time_limit is None else {"time_limit": args.time_limit}
    frame = sweep(
        args.kind,
        scenarios=args.scenarios,
        seeds=range(args.seed_start, args.seed_start + args.runs),
        batch_size=args.batch_size,
        problem=load_problem(args.problem) if args.problem else None,
        n_e_values=args.n_e, N_e_values=args.N_e, eps_values=args.eps,
        method=args.method, options=options,
        scheduler=args.scheduler, n_workers=args.workers,
        progress=not args.no_progress, out=args.out,
    )
    seconds = frame.attrs["seconds"]
    print(f"{len(frame)} rows in {seconds:.1f} s ({frame.attrs['how']}, {frame.attrs['tasks']} tasks), "
          f"{seconds / max(1, len(frame)):.3f} s per row wall clock; written to {frame.attrs['path']}",
          file=sys.stdout)
    return 0
