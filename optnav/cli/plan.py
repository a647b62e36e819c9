"""``optnav plan PROBLEM.toml``: plan one window and print the plan as JSON."""

from __future__ import annotations

import argparse
import json
import sys

from optnav.io import load_problem
from optnav.problem import DistanceProblem

#: Flags that override fields of the problem file (flag name -> field).
FIELD_FLAGS = {"d0": float, "T": float, "N": int, "D1": float, "D2": float, "h": float, "eps": float}


def add_problem_arguments(parser: argparse.ArgumentParser) -> None:
    """The positional problem file and one override flag per scalar field (``--d0 60``)."""
    parser.add_argument("problem", help="TOML file whose keys are DistanceProblem fields")
    for name, typ in FIELD_FLAGS.items():
        parser.add_argument(f"--{name}", type=typ, default=None, help=f"override the file's {name}")


def problem_from_args(args: argparse.Namespace) -> DistanceProblem:
    """Load the problem file with the override flags applied."""
    return load_problem(args.problem, **{k: getattr(args, k) for k in FIELD_FLAGS})


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="plan one window (discrete or continuous)")
    add_problem_arguments(p)
    p.add_argument("--method", default="exact", help="exact | brute | continuous (default exact)")
    p.add_argument("--n-e", dest="n_e", type=int, default=5, help="rate resolution n_e (default 5)")
    p.add_argument("--N-e", dest="N_e", type=int, default=5, help="number of rate intervals N_e (default 5)")
    p.add_argument("--tol", type=float, default=1e-6, help="relative gap target (continuous)")
    p.add_argument("--max-candidates", type=int, default=None, help="brute's refusal threshold")
    p.add_argument("--time-limit", type=float, default=None, help="exact: seconds before bracketing")
    p.add_argument("--json", action="store_true", help="print one JSON object (the default output)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from optnav.solvers.discrete import solve_discrete

    problem = problem_from_args(args)
    if args.method == "continuous":
        from optnav.solvers.continuous import solve_continuous

        plan = solve_continuous(problem, tol=args.tol)
    else:
        options = {}
        if args.max_candidates is not None:
            options["max_candidates"] = args.max_candidates
        if args.time_limit is not None and args.method == "exact":
            options["time_limit"] = args.time_limit
        plan = solve_discrete(problem, args.n_e, args.N_e, method=args.method, **options)
    out = plan.to_dict()
    out["feasible"] = plan.evaluate().feasible
    json.dump(out, sys.stdout, allow_nan=False)
    sys.stdout.write("\n")
    return 0
