"""``optnav plan PROBLEM.toml``: plan one window with any registered method, print it as JSON."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from optnav.io import load_problem
from optnav.problem import DistanceProblem
from optnav.solvers.registry import METHODS

__all__ = ["FIELD_FLAGS", "add_problem_arguments", "method_options", "problem_from_args", "register", "run"]

#: Flags that override fields of the problem file (flag name -> field).
FIELD_FLAGS = {"d0": float, "T": float, "N": int, "D1": float, "D2": float, "h": float, "eps": float}

#: Solver options with a default on the command line: given to a method only if it takes them.
DEFAULTED_OPTIONS = ("n_e", "N_e", "tol")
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
    p.add_argument("--method", default="exact",
                   help=f"one of {' | '.join(METHODS)} (default exact)")
    p.add_argument("--n-e", dest="n_e", type=int, default=5, help="rate resolution n_e (default 5)")
    p.add_argument("--N-e", dest="N_e", type=int, default=5, help="number of rate intervals N_e (default 5)")
    p.add_argument("--tol", type=float, default=1e-6, help="relative gap target (continuous)")
    p.add_argument("--max-candidates", type=int, default=None, help="brute's refusal threshold")
    p.add_argument("--time-limit", type=float, default=None,
                   help="seconds before the solver returns a bracketed plan (exact, continuous)")
    p.add_argument("--max-labels", type=int, default=None,
                   help="exact: label cap before it returns a bracketed plan")
    p.add_argument("--json", action="store_true", help="print one JSON object (the default output)")
    p.set_defaults(func=run)


def method_options(args: argparse.Namespace) -> dict[str, Any]:
    """The ``optnav.solve`` options the flags give ``args.method``.

    Flags with a default (``--n-e``, ``--N-e``, ``--tol``) go to the methods that take them;
    flags without one go to the solver whenever they are set, so a method that does not take
    one refuses it by name. An unknown method gets none: :func:`optnav.solve` then lists every
    registered method.
    """
    entry = METHODS.get(args.method)
    if entry is None:
        return {}
    options = {key: getattr(args, key) for key in DEFAULTED_OPTIONS if key in entry.options}
    options.update({key: getattr(args, key) for key in OPTIONAL_OPTIONS if getattr(args, key) is not None})
    return options


def run(args: argparse.Namespace) -> int:
    """Solve the problem file with ``optnav.solve`` and print the plan as one JSON line."""
    from optnav.solvers.registry import solve

    problem = problem_from_args(args)
    plan = solve(problem, method=args.method, **method_options(args))
    out = plan.to_dict()
    out["feasible"] = plan.evaluate().feasible
    json.dump(out, sys.stdout, allow_nan=False)
    sys.stdout.write("\n")
    return 0
