"""``optnav converge PROBLEM.toml``: the Theorem 1 study on one problem (CSV, Markdown, plots).

stdout gets the cell table and the fitted slopes as text, or with ``--json`` one JSON object
(schema in docs/cli.md). With ``--out`` the files ``NAME_*`` are built in a staging folder and
published together with ``NAME_manifest.json`` (:func:`optnav.io.results_folder`); ``--out``
and ``--name`` are checked before anything is computed.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from optnav._validate import real
from optnav.cli import add_method_argument, check_method, progress_enabled, provenance
from optnav.cli.plan import add_problem_arguments, problem_from_args
from optnav.errors import InvalidParameterError
from optnav.solvers.registry import METHODS

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["int_list", "register", "run"]

#: Per-cell limit flags (dest -> solver option): refused when the method does not take them.
LIMIT_FLAGS = {"time_limit": "time_limit", "max_labels": "max_labels", "max_candidates": "max_candidates"}
#: Defaults of the limits, for the methods that take them.
LIMIT_DEFAULTS: dict[str, Any] = {"time_limit": 30.0, "max_labels": None, "max_candidates": 2 * 10**6}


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
    add_method_argument(p, default="auto", help=f"auto | {' | '.join(discrete)} (default auto: exact)")
    p.add_argument("--time-limit", type=float, default=None,
                   help="seconds per cell before the solver brackets (methods with a time limit; "
                        "default 30; inf: none)")
    p.add_argument("--max-labels", type=int, default=None,
                   help="label cap per cell before the solver brackets (methods with a label cap)")
    p.add_argument("--max-candidates", type=int, default=None,
                   help="complete search refuses larger classes (default 2e6)")
    p.add_argument("--tol", type=float, default=1e-6, help="continuous solver's relative gap target")
    p.add_argument("--name", default=None, help="instance label and file prefix (default: the file's stem)")
    p.add_argument("--out", default=None, help="folder for CSV, Markdown, JSON and PNG files")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (also off when stderr "
                                                                 "is not a terminal)")
    p.add_argument("--progress", action="store_true", help=argparse.SUPPRESS)  # the old opt-in
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the tables")
    p.set_defaults(func=run)


def _limits(args: argparse.Namespace, method: str) -> dict[str, Any]:
    """The per-cell limits for ``method``: given flags it does not take are refused."""
    accepted = METHODS[method].options
    limits: dict[str, Any] = {}
    for dest, option in LIMIT_FLAGS.items():
        value = getattr(args, dest)
        if value is not None and option not in accepted:
            raise InvalidParameterError(f"--{dest.replace('_', '-')}", value,
                                        f"does not apply to --method {args.method}")
        limits[dest] = LIMIT_DEFAULTS[dest] if value is None else value
    if limits["time_limit"] is not None and limits["time_limit"] != math.inf:
        limits["time_limit"] = real("--time-limit", limits["time_limit"], lo=0.0, lo_open=True)
    return limits


def run(args: argparse.Namespace) -> int:
    """Run the study on the problem file; print the tables, write the files with ``--out``."""
    from optnav.io import check_input_file, results_folder, safe_name
    from optnav.studies.convergence import convergence_study

    check_input_file(args.problem)
    name = safe_name(args.name if args.name is not None else Path(args.problem).stem, "--name")
    method = check_method(args.method, "discrete", extra=("auto",))
    limits = _limits(args, "exact" if method == "auto" else method)
    problem = problem_from_args(args)
    meta = provenance(args)
    folder = None
    if args.out:
        folder = results_folder(args.out, name=name, inputs={**meta["inputs"], "command": "converge"})
    with folder if folder is not None else contextlib.nullcontext() as staged:
        table = convergence_study(
            problem, args.n_e, args.N_e, instance=name, method=method,
            time_limit_per_cell=limits["time_limit"], max_candidates=limits["max_candidates"],
            continuous_tol=args.tol, progress=progress_enabled(args),
            max_labels_per_cell=limits["max_labels"],
        )
        files: list[str] = []
        if staged is not None:
            written = _write_outputs(table, staged.path, name, plots=not args.no_plots)
            files = [str(staged.published(f)) for f in written]
    if args.json:
        _print_json(table, meta, name, files)
    else:
        _print_tables(table)
    return 0


def _print_tables(table: pd.DataFrame) -> None:
    """The cell table and the fitted slopes on stdout."""
    from optnav.studies.convergence import fit_rates, to_markdown

    rates = fit_rates(table)
    sys.stdout.write(to_markdown(table))
    if not rates.empty:
        sys.stdout.write("\nfitted log-log slopes of the gap:\n")
        sys.stdout.write(rates.to_string(index=False) + "\n")


def _print_json(table: pd.DataFrame, meta: dict[str, Any], name: str, files: list[str]) -> None:
    """One JSON object: provenance, the cells, the fitted rates, the continuous bracket, files."""
    from optnav.io import _plain
    from optnav.studies.convergence import fit_rates

    out = {**meta, "instance": name, "cells": _plain(table.to_dict(orient="records")),
           "rates": _plain(fit_rates(table).to_dict(orient="records")),
           "continuous": _plain(table.attrs["continuous"]), "files": files}
    json.dump(out, sys.stdout, allow_nan=False)
    sys.stdout.write("\n")


def _write_outputs(table: pd.DataFrame, out: Path, name: str, *, plots: bool) -> list[Path]:
    """CSV, Markdown and JSON files of the study (and its PNG figures) into ``out``."""
    from optnav.io import _plain, atomic_write, write_json
    from optnav.studies.convergence import fit_rates, to_markdown

    with atomic_write(out / f"{name}_convergence.csv") as fh:
        table.to_csv(fh, index=False)
    with atomic_write(out / f"{name}_rates.csv") as fh:
        fit_rates(table).to_csv(fh, index=False)
    with atomic_write(out / f"{name}_convergence.md") as fh:
        fh.write(to_markdown(table))
    from optnav import __version__

    write_json(out / f"{name}_continuous.json",
               {"optnav_version": __version__, **_plain(table.attrs["continuous"])})
    if plots:
        from optnav.plotting.convergence import save_convergence_figures

        save_convergence_figures(table, out, prefix=f"{name}_convergence", title=name)
    return sorted(p for p in out.iterdir() if p.is_file())
