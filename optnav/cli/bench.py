"""``optnav bench``: run the benchmark harness of a source checkout as ``python -m benchmarks``.

The harness lives in the repository's ``benchmarks/`` folder, which is not part of the
installed package: this command finds the checkout beside the package, runs the harness there
in a child process (the same interpreter, ``sys.executable``), relays its output as it comes
and returns its exit code. Nothing here imports ``benchmarks``.
"""

from __future__ import annotations

import argparse
import codecs
import os
import subprocess
import sys
import threading
from pathlib import Path
from typing import IO, TextIO

from optnav.errors import InvalidParameterError

__all__ = ["benchmark_command", "checkout_root", "register", "run"]


def checkout_root() -> Path:
    """The source checkout holding ``optnav/`` and ``benchmarks/`` (an editable install).

    Returns
    -------
    Path
        The folder to run ``python -m benchmarks`` in.

    Raises
    ------
    InvalidParameterError
        When optnav is not installed from a source checkout (no ``benchmarks/`` beside it).
    """
    root = Path(__file__).resolve().parents[2]
    harness = root / "benchmarks" / "__main__.py"
    if not harness.is_file():
        raise InvalidParameterError(
            "benchmarks folder", str(harness.parent),
            "does not exist; optnav bench needs a source checkout (git clone, then pip install -e .)",
        )
    return root


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Add the ``bench`` sub-command to ``sub``."""
    p = sub.add_parser("bench", help="run the benchmarks (python -m benchmarks of a source checkout)")
    size = p.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="small sizes, seconds (default)")
    size.add_argument("--full", action="store_true", help="the published tables (minutes)")
    p.add_argument("--out", default=None, help="results folder (default benchmarks/results)")
    p.add_argument("--only", action="append", default=None, metavar="NAME",
                   help="run only this benchmark (repeatable)")
    p.add_argument("--update-readme", action="store_true", help="rewrite benchmarks/README.md blocks")
    p.add_argument("--no-readme", action="store_true", help="never touch benchmarks/README.md")
    p.set_defaults(func=run)


def benchmark_command(args: argparse.Namespace) -> list[str]:
    """The harness's command line for the parsed ``optnav bench`` arguments.

    ``--out`` is made absolute, since the harness runs in the checkout, not in the caller's
    folder. The harness itself checks the ``--only`` names.
    """
    argv: list[str] = [sys.executable, "-m", "benchmarks", "--full" if args.full else "--quick"]
    if args.out:
        argv += ["--out", str(Path(args.out).resolve())]
    for name in args.only or []:
        argv += ["--only", name]
    if args.update_readme:
        argv.append("--update-readme")
    if args.no_readme:
        argv.append("--no-readme")
    return argv


def _relay(source: IO[bytes], sink: TextIO) -> None:
    """Copy a child's byte stream to ``sink`` as it arrives (progress bars included)."""
    decoder = codecs.getincrementaldecoder("utf-8")(errors="replace")
    while chunk := os.read(source.fileno(), 65536):
        sink.write(decoder.decode(chunk))
        sink.flush()
    sink.write(decoder.decode(b"", final=True))
    sink.flush()


def run(args: argparse.Namespace) -> int:
    """Run ``python -m benchmarks`` in the checkout; its exit code is the command's."""
    root = checkout_root()
    env = dict(os.environ)
    if getattr(args, "quiet", False) or not sys.stderr.isatty():
        env["TQDM_DISABLE"] = "1"  # tqdm >= 4.66 reads its defaults from TQDM_* variables
    with subprocess.Popen(benchmark_command(args), cwd=root, stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, env=env) as proc:
        assert proc.stdout is not None and proc.stderr is not None
        relays = [threading.Thread(target=_relay, args=(proc.stdout, sys.stdout), daemon=True),
                  threading.Thread(target=_relay, args=(proc.stderr, sys.stderr), daemon=True)]
        for thread in relays:
            thread.start()
        try:
            code = proc.wait()
        except BaseException:  # an interrupt stops the child too
            proc.kill()
            raise
        finally:
            for thread in relays:
                thread.join()
    return code
