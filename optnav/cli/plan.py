"""``optnav plan PROBLEM.toml``: plan one window with any registered method, print it as JSON.

The output is always one JSON object on one line (schema in docs/cli.md): the plan's fields,
``feasible``, and the provenance (``optnav_version``, ``command``, ``inputs``). ``--json`` is
accepted for compatibility and changes nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from optnav.cli import add_method_argument, progress_enabled, provenance
from optnav.io import load_problem
from optnav.problem import DistanceProblem
from optnav.solvers.registry import METHODS

__all__ = ["FIELD_FLAGS", "add_problem_arguments", "method_options", "problem_from_args", "register", "run"]

#: Flags that override fields of the problem file (flag name -> field).
FIELD_FLAGS = {"d0": float, "T": float, "N": int, "D1": float, "D2": float, "h": float, "eps": float}

#: Solver options with a default on the command line: given to a method only if it takes them,
#: and refused by a method that lacks them when given explicitly.
DEFAULTED_OPTIONS = {"n_e": 5, "N_e": 5, "tol": 1e-6}
#: Solver options without a default: given when set, and refused by a method that lacks them.
OPTIONAL_OPTIONS = ("max_candidates", "time_limit", "max_labels")


def add_problem_arguments(parser: argparse.ArgumentParser) -> None:
    """The positional problem file and one override flag per scalar field (``--d0 60``)."""
    parser.add_argument("problem", help="TOML file whose keys are DistanceProblem fields")
    for name, typ in FIELD_FLAGS.items():
        parser.add_argument(f"--{name}", type=typ, default=None, help=f"override the file's {name}")


def problem_from_args(args: argparse.Namespace) -> DistanceProblem:
    """Load the problem file with the override flags applied."""
    return load_problem(args.problem, **{k: getattr(args, k) for k in FIELD_FLAGS})


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Add the ``plan`` sub-command to ``sub``."""
    p = sub.add_parser("plan", help="plan one window (any registered method)")
    add_problem_arguments(p)
    add_method_argument(p, default="exact", help=f"one of {' | '.join(METHODS)} (default exact)")
    p.add_argument("--n-e", dest="n_e", type=int, default=None,
                   help="rate resolution n_e (discrete; default 5)")
    p.add_argument("--N-e", dest="N_e", type=int, default=None,
                   help="number of rate intervals N_e (discrete; default 5)")
    p.add_argument("--tol", type=float, default=None, help="relative gap target (continuous; default 1e-6)")
    p.add_argument("--max-candidates", type=int, default=None, help="brute's refusal threshold")
    p.add_argument("--time-limit", type=float, default=None,
                   help="seconds before the solver returns its best plan so far, bracketed "
                        "(every method; exit code 2 when it has none)")
    p.add_argument("--max-labels", type=int, default=None,
                   help="exact: label cap before it returns a bracketed plan")
    p.add_argument("--json", action="store_true", help=argparse.SUPPRESS)  # always JSON
    p.set_defaults(func=run)


def method_options(args: argparse.Namespace) -> dict[str, Any]:
    """The ``optnav.solve`` options the flags give ``args.method``.

    Flags with a default (``--n-e``, ``--N-e``, ``--tol``) get it for the methods that take
    them; every flag that is set goes to the solver, so a method that does not take it refuses
    it by name. An unknown method gets none: :func:`optnav.solve` then lists every registered
    method.
    """
    entry = METHODS.get(args.method)
    if entry is None:
        return {}
    options = {key: default for key, default in DEFAULTED_OPTIONS.items() if key in entry.options}
    for key in (*DEFAULTED_OPTIONS, *OPTIONAL_OPTIONS):
        if getattr(args, key, None) is not None:
            options[key] = getattr(args, key)
    return options


def run(args: argparse.Namespace) -> int:
    """Solve the problem file with ``optnav.solve`` and print the plan as one JSON line."""
    from optnav.solvers.registry import solve

    problem = problem_from_args(args)
    options = method_options(args)
    entry = METHODS.get(args.method)
    if entry is not None and "progress" in entry.options and progress_enabled(args):
        options["progress"] = True  # a bar on stderr for the methods that have one, on a terminal
    plan = solve(problem, method=args.method, **options)
    out = plan.to_dict()
    out["feasible"] = plan.evaluate().feasible
    out.update(provenance(args))
    json.dump(out, sys.stdout, allow_nan=False)
    sys.stdout.write("\n")
    return 0
