"""The ``optnav`` command line: thin wrappers over the library.

Each sub-command lives in its own module exposing ``register(subparsers)``, which adds its
parser and sets ``func`` to a callable ``func(args) -> int``. Errors are printed to stderr as
one line, with a non-zero exit code and no traceback.

The conventions every command shares live here (see docs/cli.md):

- ``--method`` names the planning method everywhere (:func:`add_method_argument`; the old
  ``--planner`` of simulate and reproduce is a hidden, deprecated alias);
- ``-q/--quiet`` and ``-v/--verbose`` on every command (:func:`configure_output`);
- progress bars only when stderr is a terminal and ``--quiet`` is not given
  (:func:`progress_enabled`);
- flags that do not apply to the chosen method or kind are refused (:func:`reject_flags`);
- every JSON output carries the optnav version and the inputs (:func:`provenance`).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, NoReturn

from optnav.errors import InvalidParameterError, OptnavError

__all__ = [
    "add_method_argument",
    "check_method",
    "configure_output",
    "main",
    "progress_enabled",
    "provenance",
    "reject_flags",
    "run_folder",
    "warn",
]

#: Sub-command modules, in the order ``optnav --help`` lists them.
COMMANDS = ("plan", "simulate", "reproduce", "converge", "bench", "sweep")
#: Argument names that are not inputs of a run (left out of :func:`provenance`).
_NOT_INPUTS = frozenset({"func", "quiet", "verbose", "json", "progress", "no_progress", "command"})


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit code 2, like argparse
        self.exit(2, f"optnav: error: {message}\n")


class _DeprecatedAlias(argparse.Action):
    """Store the value like the new flag, and remember that the old spelling was used."""

    def __init__(self, option_strings: Sequence[str], dest: str, new: str = "", **kwargs: Any) -> None:
        self.new = new
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        setattr(namespace, self.dest, values)
        used = list(getattr(namespace, "_deprecated", []))
        used.append((option_string, self.new))
        namespace._deprecated = used


def add_method_argument(parser: argparse.ArgumentParser, *, default: str | None, help: str,
                        old_names: Iterable[str] = ()) -> None:
    """``--method`` (dest ``method``), with hidden deprecated aliases such as ``--planner``."""
    parser.add_argument("--method", default=default, help=help)
    for old in old_names:
        parser.add_argument(old, dest="method", action=_DeprecatedAlias, new="--method",
                            help=argparse.SUPPRESS)


def check_method(method: Any, family: str | None = None, *, extra: Sequence[str] = ()) -> str:
    """``method`` if it is a registered method (of ``family``) or one of ``extra``.

    Raises
    ------
    InvalidParameterError
        Naming ``--method`` and the accepted names.
    """
    from optnav.solvers.registry import METHODS

    names = [*extra, *(n for n, e in METHODS.items() if family is None or e.family == family)]
    if method not in names:
        raise InvalidParameterError("--method", method, f"must be one of {names}")
    return str(method)


def reject_flags(args: argparse.Namespace, flags: Mapping[str, str], why: str) -> None:
    """Refuse every flag of ``flags`` (dest -> spelling) that was given (is not ``None``).

    Raises
    ------
    InvalidParameterError
        Naming the first such flag and ``why`` (e.g. ``"with --method brute"``).
    """
    for dest, flag in flags.items():
        value = getattr(args, dest, None)
        if value is not None and value is not False:
            raise InvalidParameterError(flag, value, f"does not apply {why}")


def progress_enabled(args: argparse.Namespace) -> bool:
    """Progress bars: only when stderr is a terminal, and neither --quiet nor --no-progress."""
    if getattr(args, "quiet", False) or getattr(args, "no_progress", False):
        return False
    return bool(getattr(sys.stderr, "isatty", lambda: False)())


def warn(args: argparse.Namespace, message: str) -> None:
    """One ``optnav CMD: warning: ...`` line on stderr, unless --quiet."""
    if not getattr(args, "quiet", False):
        print(f"optnav {args.command}: warning: {message}", file=sys.stderr)


def configure_output(args: argparse.Namespace) -> None:
    """Logging of the ``optnav`` loggers to stderr: errors only with --quiet, INFO with -v,
    DEBUG with -vv; and the warnings of deprecated flags."""
    level = logging.ERROR if args.quiet else {0: logging.WARNING, 1: logging.INFO}.get(args.verbose,
                                                                                       logging.DEBUG)
    logger = logging.getLogger("optnav")
    logger.setLevel(level)
    if not any(getattr(h, "_optnav_cli", False) for h in logger.handlers):
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter(f"optnav {args.command}: %(levelname)s: %(message)s"))
        handler._optnav_cli = True  # type: ignore[attr-defined]
        logger.addHandler(handler)
    for old, new in getattr(args, "_deprecated", []):
        warn(args, f"{old} is deprecated, use {new}")


def provenance(args: argparse.Namespace) -> dict[str, Any]:
    """``optnav_version``, ``command`` and ``inputs`` (every argument that shapes the result)."""
    from optnav import __version__
    from optnav.io import _plain

    inputs = {k: v for k, v in vars(args).items() if k not in _NOT_INPUTS and not k.startswith("_")}
    return {"optnav_version": __version__, "command": args.command, "inputs": _plain(inputs)}


def run_folder(args: argparse.Namespace) -> Any:
    """:func:`optnav.io.results_folder` for ``args.out``, with the command's provenance.

    Enter it before computing: ``--out`` is checked then; the results are published whole,
    with ``manifest.json``, when the block succeeds.
    """
    from optnav.io import results_folder

    meta = provenance(args)
    return results_folder(args.out, inputs={**meta["inputs"], "command": args.command})


def _add_common_arguments(parser: argparse.ArgumentParser) -> None:
    """``-q/--quiet`` and ``-v/--verbose`` (repeatable) on a sub-command."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-q", "--quiet", action="store_true",
                       help="no progress bars, warnings or log messages on stderr (errors still)")
    group.add_argument("-v", "--verbose", action="count", default=0,
                       help="log messages on stderr (-v: info, -vv: debug)")


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every sub-command of :data:`COMMANDS`."""
    parser = _Parser(prog="optnav", description="Plan USV motion for acoustic data offload from an AUV.")
    from optnav import __version__

    parser.add_argument("--version", action="version", version=f"optnav {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    for sub_parser in sub.choices.values():
        _add_common_arguments(sub_parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``optnav`` script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        configure_output(args)
        return int(args.func(args) or 0)
    except OptnavError as exc:
        print(f"optnav {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"optnav {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # stdout closed early (``optnav plan ... | head``): not an error of ours
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except Exception as exc:  # the CLI never prints a traceback
        print(f"optnav {args.command}: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
