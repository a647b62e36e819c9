"""File input and output: TOML problem files (data only) and atomic writes."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from optnav.errors import InvalidParameterError
from optnav.problem import DistanceProblem

__all__ = ["atomic_write", "load_problem", "read_toml", "write_json"]


def read_toml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Parse a TOML file as plain data (``tomllib``: no code is executed).

    Raises
    ------
    InvalidParameterError
        If the file is missing, unreadable or not valid TOML.
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError as exc:
        raise InvalidParameterError("problem file", str(p), "does not exist") from exc
    except OSError as exc:
        raise InvalidParameterError("problem file", str(p), f"cannot be read ({exc.strerror})") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InvalidParameterError("problem file", str(p), f"is not valid TOML ({exc})") from exc


def load_problem(path: str | os.PathLike[str], **overrides: Any) -> DistanceProblem:
    """Read a :class:`DistanceProblem` from a TOML file.

    The top-level keys are the problem's fields; models are sub-tables
    (``[reception] kind = "reciprocal" offset = 1.2``). Relative file paths inside model tables
    (``file = ...``) are resolved against the TOML file's folder. ``overrides`` replace fields.
    """
    data = read_toml(path)
    base = Path(path).resolve().parent
    for role in ("reception", "risk"):
        table = data.get(role)
        if isinstance(table, dict) and isinstance(table.get("file"), str):
            f = Path(table["file"])
            table["file"] = str(f if f.is_absolute() else base / f)
    data.update({k: v for k, v in overrides.items() if v is not None})
    return DistanceProblem.from_dict(data)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on success rename it over ``path``.

    An exception (or an interrupt) inside the block removes the temporary file, so no
    truncated output is ever left at ``path``.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; give the usual permissions
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as indented JSON, atomically.

    Raises
    ------
    InvalidParameterError
        If ``data`` is not JSON-serialisable (NaN and infinities included); no file is left.
    """
    try:
        text = json.dumps(data, indent=2, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError("data", type(data).__name__, f"is not JSON-serialisable ({exc})") from exc
    with atomic_write(path) as fh:
        fh.write(text + "\n")
