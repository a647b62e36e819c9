"""``optnav sweep``: Monte Carlo over noise seeds, or a grid of (n_e, N_e, eps), on Dask.

Flags belong to one kind (``--runs`` to scenario, ``--eps`` to grid, ...) and are refused with
the other; ``--out`` is checked before any task runs. Finished tasks are journalled beside the
table, so ``--resume`` continues a sweep that failed. stdout gets one summary line, or with
``--json`` one JSON object (schema in docs/cli.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from optnav._validate import real
from optnav.cli import add_method_argument, check_method, progress_enabled, provenance, reject_flags
from optnav.cli.converge import int_list
from optnav.solvers.registry import METHODS

__all__ = ["float_list", "register", "run"]

#: Flags of one kind only (dest -> spelling), refused with the other kind.
SCENARIO_FLAGS = {"scenarios": "--scenarios", "runs": "--runs", "seed_start": "--seed-start",
                  "batch_size": "--batch-size"}
GRID_FLAGS = {"problem": "--problem", "n_e": "--n-e", "N_e": "--N-e", "eps": "--eps",
              "method": "--method", "time_limit": "--time-limit", "max_labels": "--max-labels"}
#: Defaults of the kind-specific flags.
DEFAULTS: dict[str, Any] = {"scenarios": (2, 3), "runs": 100, "seed_start": 0, "batch_size": 25,
                            "n_e": (1, 2, 4), "N_e": (1, 2, 5), "method": "exact"}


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
    p.add_argument("--scenarios", type=int_list, default=None, help="scenario: numbers (default 2,3)")
    p.add_argument("--runs", type=int, default=None, help="scenario: seeds per scenario (default 100)")
    p.add_argument("--seed-start", type=int, default=None, help="scenario: first seed (default 0)")
    p.add_argument("--batch-size", type=int, default=None, help="scenario: runs per task (default 25)")
    p.add_argument("--problem", default=None, help="grid: TOML problem file (default: the paper's window)")
    p.add_argument("--n-e", dest="n_e", type=int_list, default=None, help="grid: n_e values (default 1,2,4)")
    p.add_argument("--N-e", dest="N_e", type=int_list, default=None, help="grid: N_e values (default 1,2,5)")
    p.add_argument("--eps", type=float_list, default=None, help="grid: budgets (default: the problem's)")
    discrete = [name for name, entry in METHODS.items() if entry.family == "discrete"]
    add_method_argument(p, default=None,
                        help=f"grid: discrete method, {' | '.join(discrete)} (default exact)")
    p.add_argument("--time-limit", type=float, default=None, help="grid: solver seconds per cell")
    p.add_argument("--max-labels", type=int, default=None, help="grid: solver label cap per cell")
    p.add_argument("--scheduler", default=None,
                   help="tcp://host:8786 for an existing Dask scheduler, 'serial', or a local cluster")
    p.add_argument("--workers", type=int, default=None, help="local cluster worker processes (default 2)")
    p.add_argument("--out", default="sweep_results",
                   help="output file (.csv, or .parquet with the parquet extra) or folder "
                        "(default sweep_results/, then sweep_KIND.csv)")
    p.add_argument("--resume", action="store_true", help="skip the tasks a failed earlier run finished")
    p.add_argument("--retries", type=int, default=0, help="further attempts of a failed task (default 0)")
    p.add_argument("--task-timeout", type=float, default=None, help="seconds a task may run (default: none)")
    p.add_argument("--no-worker-timeout", type=float, default=60.0,
                   help="seconds without any Dask worker before the sweep stops (default 60)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (also off when stderr "
                                                                 "is not a terminal)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary line")
    p.set_defaults(func=run)


def _check_flags(args: argparse.Namespace) -> None:
    """Refuse flags of the other kind, of another method, or of no local cluster."""
    if args.kind == "grid":
        reject_flags(args, SCENARIO_FLAGS, "to sweep grid")
    else:
        reject_flags(args, GRID_FLAGS, "to sweep scenario")
    if args.scheduler is not None:
        reject_flags(args, {"workers": "--workers"}, "with --scheduler (it sizes a new local cluster)")
    for key, value in DEFAULTS.items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    if args.kind == "grid":
        method = check_method(args.method, "discrete")
        accepted = METHODS[method].options
        for dest in ("time_limit", "max_labels"):
            if getattr(args, dest) is not None and dest not in accepted:
                reject_flags(args, {dest: GRID_FLAGS[dest]}, f"to --method {method}")


def run(args: argparse.Namespace) -> int:
    """Run the sweep and print where its table went."""
    from optnav.errors import InvalidParameterError
    from optnav.io import load_problem
    from optnav.studies.sweeps import sweep

    _check_flags(args)
    if args.runs < 1:
        raise InvalidParameterError("--runs", args.runs, "must be >= 1")
    if args.seed_start < 0:
        raise InvalidParameterError("--seed-start", args.seed_start, "must be >= 0")
    if args.workers is not None and args.workers < 1:
        raise InvalidParameterError("--workers", args.workers, "must be >= 1")
    if args.time_limit is not None:
        real("--time-limit", args.time_limit, lo=0.0, lo_open=True)
    options = {k: getattr(args, k) for k in ("time_limit", "max_labels") if getattr(args, k) is not None}
    meta = provenance(args)
    frame = sweep(
        args.kind,
        scenarios=args.scenarios,
        seeds=range(args.seed_start, args.seed_start + args.runs),
        batch_size=args.batch_size,
        problem=load_problem(args.problem) if args.problem else None,
        n_e_values=args.n_e, N_e_values=args.N_e, eps_values=args.eps,
        method=args.method, options=options,
        scheduler=args.scheduler, n_workers=args.workers or 2,
        progress=progress_enabled(args), out=args.out, resume=args.resume, retries=args.retries,
        task_timeout=args.task_timeout, no_worker_timeout=args.no_worker_timeout,
        inputs=meta["inputs"],
    )
    a = frame.attrs
    if args.json:
        out = {**meta, "kind": args.kind, "rows": len(frame), "tasks": a["tasks"], "resumed": a["resumed"],
               "how": a["how"], "seconds": a["seconds"], "path": a["path"], "columns": list(frame.columns)}
        json.dump(out, sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        resumed = f", {a['resumed']} resumed" if a["resumed"] else ""
        print(f"{len(frame)} rows in {a['seconds']:.1f} s ({a['how']}, {a['tasks']} tasks{resumed}), "
              f"{a['seconds'] / max(1, len(frame)):.3f} s per row wall clock; written to {a['path']}")
    return 0
