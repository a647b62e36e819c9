"""The ``optnav`` command line: thin wrappers over the library.

Each sub-command lives in its own module exposing ``register(subparsers)``, which adds its
parser and sets ``func`` to a callable ``func(args) -> int``. Errors are printed to stderr as
one line, with a non-zero exit code and no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NoReturn

from optnav.errors import OptnavError

__all__ = ["main"]

#: Sub-command modules, in the order ``optnav --help`` lists them.
COMMANDS = ("plan", "simulate", "reproduce", "converge", "bench", "sweep")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit code 2, like argparse
        self.exit(2, f"optnav: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every sub-command of :data:`COMMANDS`."""
    parser = _Parser(prog="optnav", description="Plan USV motion for acoustic data offload from an AUV.")
    from optnav import __version__

    parser.add_argument("--version", action="version", version=f"optnav {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``optnav`` script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except OptnavError as exc:
        print(f"optnav {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"optnav {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # the CLI never prints a traceback
        print(f"optnav {args.command}: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
