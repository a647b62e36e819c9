"""``optnav bench``: run the benchmark harness (``python -m benchmarks``) of a source checkout."""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from optnav.errors import InvalidParameterError


def benchmarks_folder() -> Path:
    """The repository's ``benchmarks/`` folder, beside the ``optnav`` package.

    Raises
    ------
    InvalidParameterError
        When optnav is not installed from a source checkout (no ``benchmarks/`` beside it).
    """
    folder = Path(__file__).resolve().parents[2] / "benchmarks"
    if not (folder / "__main__.py").is_file():
        raise InvalidParameterError(
            "benchmarks folder", str(folder),
            "does not exist; optnav bench needs a source checkout (pip install -e .)",
        )
    return folder


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run the benchmarks (discrete, continuous, simulation, convergence)")
    size = p.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="small sizes, seconds (default)")
    size.add_argument("--full", action="store_true", help="the published tables (minutes)")
    p.add_argument("--out", default=None, help="results folder (default benchmarks/results)")
    p.add_argument("--only", action="append", default=None, metavar="NAME",
                   help="run only this benchmark (repeatable)")
    p.add_argument("--update-readme", action="store_true", help="rewrite benchmarks/README.md blocks")
    p.add_argument("--no-readme", action="store_true", help="never touch benchmarks/README.md")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    folder = benchmarks_folder()
    root = str(folder.parent)
    if root not in sys.path:
        sys.path.insert(0, root)
    harness = importlib.import_module("benchmarks.__main__")
    for name in args.only or []:
        if name not in harness.BENCHMARKS:
            raise InvalidParameterError(
                "--only", name, "is not a benchmark", context=f"choose from {', '.join(harness.BENCHMARKS)}"
            )
    argv: list[str] = ["--full"] if args.full else ["--quick"]
    if args.out:
        argv += ["--out", args.out]
    for name in args.only or []:
        argv += ["--only", name]
    if args.update_readme:
        argv.append("--update-readme")
    if args.no_readme:
        argv.append("--no-readme")
    return int(harness.main(argv))
