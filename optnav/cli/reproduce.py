"""``optnav reproduce --out DIR``: all three scenarios, the extensions, the figures and report.md."""

from __future__ import annotations

import argparse
import sys

from optnav.cli import check_method, progress_enabled, run_folder
from optnav.cli.simulate import add_run_arguments, overrides_from_args


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Add the ``reproduce`` sub-command to ``sub``."""
    p = sub.add_parser("reproduce", help="reproduce the paper's section 5: report.md with every figure")
    p.add_argument("--out", required=True, help="output folder (report.md, one sub-folder per run)")
    add_run_arguments(p)
    p.add_argument("--no-figures", action="store_true", help="skip the PNGs")
    p.add_argument(
        "--no-extensions",
        action="store_true",
        help="only the paper's three scenarios (no rate-bound / tracking comparisons)",
    )
    p.add_argument("--seeds", type=int, default=100,
                   help="Monte Carlo seeds per noisy scenario for the claims (default 100; 0 = off)")
    p.add_argument("--open-seeds", type=int, default=30,
                   help="of those seeds, how many also run the paper's open loop for comparison (default 30)")
    p.set_defaults(func=run)


def _say(msg: str) -> None:
    print(f"optnav reproduce: {msg}", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    """Reproduce section 5 into ``--out`` and say where the report is."""
    from pathlib import Path

    from optnav.report import reproduce

    check_method(args.method)
    with run_folder(args) as staged:
        summaries = reproduce(
            staged.path,
            seed=args.seed,
            planner=args.method,
            n_e=args.n_e,
            N_e=args.N_e,
            figures=not args.no_figures,
            extensions=not args.no_extensions,
            seeds=args.seeds,
            open_seeds=args.open_seeds,
            progress=_say if progress_enabled(args) else None,
            **overrides_from_args(args),
        )
    report = Path(args.out) / "report.md"
    print(f"wrote {report} ({len(summaries)} runs)", file=sys.stdout)
    return 0
