"""File input and output: TOML problem files (data only), atomic writes and results folders.

Inputs are checked before they are read: a problem file or a model's table file must be a
regular file of bounded size (:func:`check_input_file`), so ``/dev/zero`` or a FIFO is refused
at once instead of being read for ever. Outputs are checked before any computation
(:func:`check_output_folder`, :func:`check_output_file`, :func:`safe_name`) and written
atomically: a single file through :func:`atomic_write`, a folder of results through
:func:`results_folder`, which builds it in a temporary sibling and swaps it in with a
``manifest.json`` (optnav version, inputs, their hash, every file) written last.

Temporary names carry the writer's process id (``.NAME.PID.XXXX.tmp``,
``.NAME.staging-PID-XXXX``): a later run removes those whose process is gone (a SIGKILL), and
never those of a live writer.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import logging
import math
import os
import re
import shutil
import stat
import tempfile
import tomllib
import uuid
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO, Any

from optnav.errors import InvalidParameterError, OptnavError
from optnav.problem import DistanceProblem

__all__ = [
    "MANIFEST",
    "MAX_INPUT_BYTES",
    "OutputError",
    "ResultsFolder",
    "atomic_write",
    "check_input_file",
    "check_output_file",
    "check_output_folder",
    "clean_stale_temporaries",
    "config_hash",
    "load_problem",
    "read_manifest",
    "read_toml",
    "results_folder",
    "safe_name",
    "write_json",
]

_log = logging.getLogger(__name__)

#: Largest input file read (problem TOML, model tables): 64 MiB.
MAX_INPUT_BYTES = 64 * 2**20
#: Name of the manifest of a results folder (written last).
MANIFEST = "manifest.json"
#: The ``kind`` every optnav manifest carries.
MANIFEST_KIND = "optnav results"


class OutputError(OptnavError, OSError):
    """An output file or folder cannot be written (a full disk, no permission, a bad path).

    Parameters
    ----------
    parameter : str
        The option or argument naming the output (``"--out"``, ``"path"``).
    path : str
        The file or folder.
    reason : str
        What is wrong.
    """

    def __init__(self, parameter: str, path: str, reason: str) -> None:
        self.parameter = parameter
        self.path = path
        self.reason = reason
        super().__init__(f"{parameter} {path!s:.200} {reason}")


# -- inputs -----------------------------------------------------------------------------------
def _as_path(what: str, path: Any) -> Path:
    """``path`` as a :class:`Path`, or a typed error naming ``what``."""
    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
        raise InvalidParameterError(what, path, "must be a file path (str or os.PathLike)")
    text = os.fspath(path)
    if isinstance(text, bytes) or not text or "\0" in text:
        raise InvalidParameterError(what, path, "must be a non-empty file path")
    return Path(text)


def check_input_file(path: Any, what: str = "problem file", *, max_bytes: int = MAX_INPUT_BYTES) -> Path:
    """Refuse anything but an existing regular file of at most ``max_bytes`` bytes.

    The check uses ``stat`` only, so a FIFO, a device (``/dev/zero``) or a socket is refused
    at once, without opening it.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    what : str
        Its name in error messages (``"problem file"``, ``"reception.file"``).
    max_bytes : int
        Largest accepted size.

    Returns
    -------
    Path
        ``path`` as a :class:`Path`.

    Raises
    ------
    InvalidParameterError
        If the path is missing, not a regular file, unreadable or too large.
    """
    p = _as_path(what, path)
    try:
        st = p.stat()
    except FileNotFoundError as exc:
        raise InvalidParameterError(what, str(p), "does not exist") from exc
    except OSError as exc:
        raise InvalidParameterError(what, str(p), f"cannot be read ({exc.strerror})") from exc
    if stat.S_ISDIR(st.st_mode):
        raise InvalidParameterError(what, str(p), "is a folder, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise InvalidParameterError(what, str(p), "is not a regular file (a device, FIFO or socket)")
    if st.st_size > max_bytes:
        raise InvalidParameterError(what, str(p), f"is larger than {max_bytes} bytes ({st.st_size} bytes)")
    return p


def _read_bounded(p: Path, what: str, max_bytes: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of a checked regular file, never more than ``max_bytes`` of them."""
    check_input_file(p, what, max_bytes=max_bytes)
    try:
        with p.open("rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise InvalidParameterError(what, str(p), f"cannot be read ({exc.strerror})") from exc
    if len(data) > max_bytes:  # it grew after the check
        raise InvalidParameterError(what, str(p), f"is larger than {max_bytes} bytes")
    return data


def read_toml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Parse a TOML file as plain data (``tomllib``: no code is executed).

    Raises
    ------
    InvalidParameterError
        If the path is not a regular file of bounded size, is unreadable or not valid TOML.
    """
    p = _as_path("problem file", path)
    data = _read_bounded(p, "problem file")
    try:
        return tomllib.loads(data.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InvalidParameterError("problem file", str(p), f"is not valid TOML ({exc})") from exc


def load_problem(path: str | os.PathLike[str], **overrides: Any) -> DistanceProblem:
    """Read a :class:`DistanceProblem` from a TOML file.

    The top-level keys are the problem's fields; models are sub-tables
    (``[reception] kind = "reciprocal" offset = 1.2``). Relative file paths inside model tables
    (``file = ...``) are resolved against the TOML file's folder and must be regular files of
    bounded size. ``overrides`` replace fields (``None`` values are ignored).

    Raises
    ------
    InvalidParameterError
        For a bad path, file, table file or field.
    """
    data = read_toml(path)
    base = Path(path).resolve().parent
    for role in ("reception", "risk"):
        table = data.get(role)
        if isinstance(table, dict) and isinstance(table.get("file"), str):
            f = Path(table["file"])
            resolved = f if f.is_absolute() else base / f
            check_input_file(resolved, f"{role}.file")
            table["file"] = str(resolved)
    data.update({k: v for k, v in overrides.items() if v is not None})
    return DistanceProblem.from_dict(data)


# -- output checks ----------------------------------------------------------------------------
def _nearest_existing(p: Path) -> Path:
    """``p`` or its closest existing ancestor."""
    p = p.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe_writable(folder: Path, what: str, shown: Path) -> None:
    """Create and remove a file in ``folder`` (the only reliable test, root included)."""
    try:
        fd, probe = tempfile.mkstemp(prefix=f".optnav-probe.{os.getpid()}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise OutputError(what, str(shown), f"cannot be written ({exc.strerror or exc})") from exc
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)


def check_output_folder(path: Any, what: str = "--out") -> Path:
    """Check, before any computation, that ``path`` can be (or is) a writable folder.

    Nothing is created: the closest existing ancestor must be a folder where a file can be
    created.

    Returns
    -------
    Path
        ``path`` as a :class:`Path`.

    Raises
    ------
    OutputError
        If ``path`` is an existing file, lies under a file, or cannot be written.
    """
    p = _as_path(what, path)
    if p.exists() and not p.is_dir():
        raise OutputError(what, str(p), "is an existing file, not a folder")
    anchor = _nearest_existing(p)
    if not anchor.is_dir():
        raise OutputError(what, str(p), f"cannot be created: {anchor} is a file, not a folder")
    _probe_writable(anchor, what, p)
    return p


def check_output_file(path: Any, what: str = "--out", *, suffixes: tuple[str, ...] = ()) -> Path:
    """Check, before any computation, that ``path`` can be written as a file.

    Parameters
    ----------
    path : str or os.PathLike
    what : str
        The option naming it in error messages.
    suffixes : tuple of str
        Accepted suffixes (``(".csv", ".parquet")``); empty accepts any.

    Raises
    ------
    InvalidParameterError
        For a suffix not in ``suffixes``.
    OutputError
        If ``path`` is a folder, lies under a file, or its folder cannot be written.
    """
    p = _as_path(what, path)
    if suffixes and p.suffix not in suffixes:
        raise InvalidParameterError(what, str(p), f"must end in one of {list(suffixes)}")
    if p.is_dir():
        raise OutputError(what, str(p), "is an existing folder, not a file")
    if p.exists() and not p.is_file():
        raise OutputError(what, str(p), "is not a regular file")
    check_output_folder(p.parent, what)
    return p


_SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,99}")


def safe_name(name: Any, what: str = "--name") -> str:
    """``name`` if it is a plain file-name prefix that stays inside its folder.

    Letters, digits and ``._+-``, starting with a letter or digit, at most 100 characters: no
    separator, no ``..``, no hidden name.

    Raises
    ------
    InvalidParameterError
        Otherwise.
    """
    if not isinstance(name, str) or not _SAFE_NAME.fullmatch(name) or ".." in name:
        raise InvalidParameterError(
            what, name, "must be a plain name (letters, digits, '._+-'; no path separators or '..')"
        )
    return name


# -- atomic files -----------------------------------------------------------------------------
def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (on this machine)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return pid < 2**31  # exists but not ours, or an impossible pid
    return True


_TMP_PID = re.compile(r"\.(?P<pid>\d+)\.[^.]+\.tmp$")
_STAGING_PID = re.compile(r"\.(?:staging|old)-(?P<pid>\d+)-[^.]+$")
_TMP_OLD = re.compile(r"\.[a-z0-9_]{8}\.tmp")


def clean_stale_temporaries(folder: str | os.PathLike[str], name: str) -> list[Path]:
    """Remove the leftovers of writers of ``folder/name`` that died (a SIGKILL).

    Temporary files ``.NAME.PID.XXXX.tmp`` and folders ``.NAME.staging-PID-XXXX`` /
    ``.NAME.old-PID-XXXX`` whose process is gone are removed, and so are empty temporary files
    of earlier versions (``.NAME.XXXX.tmp``). Those of a live process are kept.

    Returns
    -------
    list of Path
        What was removed.
    """
    base = Path(folder)
    removed: list[Path] = []
    if not base.is_dir():
        return removed
    prefix = f".{name}."
    for entry in base.iterdir():
        if not entry.name.startswith(prefix):
            continue
        rest = entry.name[len(prefix) - 1:]
        m = _TMP_PID.fullmatch(rest) or _STAGING_PID.fullmatch(rest)
        if m is not None and _pid_alive(int(m.group("pid"))):
            continue
        old_empty_tmp = m is None and _TMP_OLD.fullmatch(rest) is not None and entry.is_file() \
            and entry.stat().st_size == 0
        if m is None and not old_empty_tmp:
            continue
        with contextlib.suppress(OSError):
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
            removed.append(entry)
            _log.info("removed %s, left by a writer that is gone", entry)
    return removed


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on success rename it over ``path``.

    An exception (or an interrupt) inside the block removes the temporary file, so no
    truncated output is ever left at ``path``; leftovers of killed writers of the same
    ``path`` are removed first (:func:`clean_stale_temporaries`).

    Raises
    ------
    OutputError
        If the file cannot be created, written or renamed (no space, no permission).
    """
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        clean_stale_temporaries(target.parent, target.name)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise OutputError("path", str(target), f"cannot be written ({exc.strerror or exc})") from exc
    try:
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; give the usual permissions
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, OptnavError):
            raise OutputError("path", str(target), f"cannot be written ({exc.strerror or exc})") from exc
        raise


def _json_default(value: Any) -> Any:
    """numpy scalars and paths in JSON."""
    if hasattr(value, "item") and callable(value.item):
        return value.item()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise TypeError(f"Object of type {type(value).__name__} is not JSON serializable")


def write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as indented JSON, atomically.

    Raises
    ------
    InvalidParameterError
        If ``data`` is not JSON-serialisable (NaN and infinities included); no file is left.
    """
    try:
        text = json.dumps(data, indent=2, allow_nan=False, default=_json_default)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError("data", type(data).__name__, f"is not JSON-serialisable ({exc})") from exc
    with atomic_write(path) as fh:
        fh.write(text + "\n")


# -- results folders --------------------------------------------------------------------------
def _plain(value: Any) -> Any:
    """``value`` as JSON data: non-finite floats become ``None``, paths strings, tuples lists."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        return [_plain(v) for v in value]
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if hasattr(value, "item") and callable(value.item):
        return _plain(value.item())
    return repr(value)


def config_hash(inputs: Mapping[str, Any]) -> str:
    """SHA-256 of the canonical JSON of ``inputs`` (sorted keys), as hex."""
    text = json.dumps(_plain(inputs), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _file_table(root: Path) -> dict[str, dict[str, Any]]:
    """Every file under ``root`` (relative POSIX path -> bytes and sha256)."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file():
            out[p.relative_to(root).as_posix()] = {"bytes": p.stat().st_size, "sha256": _sha256(p)}
    return out


def read_manifest(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The optnav manifest at ``path`` (a file), or ``None`` if absent or not an optnav one."""
    p = Path(path)
    try:
        data = json.loads(_read_bounded(p, "manifest", 16 * 2**20).decode("utf-8"))
    except (InvalidParameterError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("kind") == MANIFEST_KIND else None


def _manifest(inputs: Mapping[str, Any], files: dict[str, Any], state: str) -> dict[str, Any]:
    from optnav import __version__

    return {
        "kind": MANIFEST_KIND,
        "state": state,
        "optnav_version": __version__,
        "command": inputs.get("command"),
        "seed": inputs.get("seed"),
        "config_hash": config_hash(inputs),
        "inputs": _plain(inputs),
        "files": files,
    }


@dataclasses.dataclass
class ResultsFolder:
    """Where a :func:`results_folder` block writes, and where its files will be published.

    Attributes
    ----------
    path : Path
        The staging folder the block writes into.
    target : Path
        The results folder.
    """

    path: Path
    target: Path

    def published(self, file: str | os.PathLike[str]) -> Path:
        """Where ``file`` (a path under :attr:`path`) is once the block has succeeded."""
        return self.target / Path(file).absolute().relative_to(self.path.absolute())


def _check_replaceable(target: Path, what: str) -> None:
    """An existing results folder must be empty or hold an optnav manifest."""
    if not target.is_dir():
        return
    if any(target.iterdir()) and read_manifest(target / MANIFEST) is None:
        raise OutputError(
            what, str(target),
            f"is a non-empty folder without an optnav {MANIFEST}; choose a new folder or empty it",
        )


def _swap_in(staging: Path, target: Path) -> None:
    """Replace ``target`` (if any) by ``staging``: two renames, then the old one is removed."""
    old = None
    if target.exists():
        old = target.parent / f".{target.name}.old-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        os.rename(target, old)
    os.rename(staging, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _publish_named(staging: Path, target: Path, name: str, inputs: Mapping[str, Any]) -> None:
    """Move the files of ``staging`` into the shared folder ``target`` under a manifest.

    A manifest in state ``"writing"`` listing the old and new files goes first, so a crash
    midway leaves a record of every file to clean; the stale files of the previous run are
    then removed, and the final manifest is written last.
    """
    manifest_path = target / f"{name}_{MANIFEST}"
    previous = read_manifest(manifest_path)
    old_files = set(previous["files"]) if previous else set()
    files = _file_table(staging)
    union = {f: files.get(f, {}) for f in sorted(old_files | set(files))}
    write_json(manifest_path, _manifest(inputs, union, "writing"))
    for rel in files:
        dest = target / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.replace(staging / rel, dest)
    for rel in old_files - set(files):
        if rel != manifest_path.name:
            with contextlib.suppress(FileNotFoundError):
                (target / rel).unlink()
    write_json(manifest_path, _manifest(inputs, files, "complete"))


@contextlib.contextmanager
def results_folder(
    path: Any, *, inputs: Mapping[str, Any], name: str | None = None, what: str = "--out"
) -> Iterator[ResultsFolder]:
    """Build a results folder in a temporary sibling and publish it whole, with a manifest.

    With ``name=None`` the folder is the result: it must be missing, empty, or an earlier
    optnav results folder (with a ``manifest.json``), which is replaced whole, so no stale
    file of an earlier run remains. With ``name`` the folder is shared by several results,
    each a set of files ``name_*`` with its own ``name_manifest.json``; the block's files
    replace those of the previous manifest of that name.

    The checks run when the block is entered, before any computation. On an exception inside
    the block nothing is published and the staging folder is removed. Leftovers of killed
    runs are removed first.

    Parameters
    ----------
    path : str or os.PathLike
        The results folder.
    inputs : mapping
        What produced the results (``command``, ``seed``, options): stored in the manifest
        with the optnav version and ``config_hash(inputs)``.
    name : str, optional
        The result's name in a shared folder (checked with :func:`safe_name`).
    what : str
        The option naming ``path`` in error messages.

    Yields
    ------
    ResultsFolder
        ``.path`` is the staging folder to write into.

    Raises
    ------
    OutputError
        If the folder cannot be written, is a file, or is a foreign non-empty folder.
    """
    target = check_output_folder(path, what).absolute()
    if name is not None:
        safe_name(name, "name")
    else:
        _check_replaceable(target, what)
    home = target if name is not None else target.parent
    label = name if name is not None else target.name
    created = not target.exists()
    try:
        home.mkdir(parents=True, exist_ok=True)
        clean_stale_temporaries(home, label)
        staging = Path(tempfile.mkdtemp(prefix=f".{label}.staging-{os.getpid()}-", dir=home))
    except OSError as exc:
        raise OutputError(what, str(target), f"cannot be written ({exc.strerror or exc})") from exc
    try:
        yield ResultsFolder(staging, target)
        if name is None:
            write_json(staging / MANIFEST, _manifest(inputs, _file_table(staging), "complete"))
            _swap_in(staging, target)
        else:
            _publish_named(staging, target, name, inputs)
        _log.info("published %s%s", target, "" if name is None else f" ({name}_*)")
    except BaseException as exc:
        shutil.rmtree(staging, ignore_errors=True)
        if created and name is not None:
            with contextlib.suppress(OSError):
                target.rmdir()  # only if still empty
        if isinstance(exc, OSError) and not isinstance(exc, OptnavError):
            raise OutputError(what, str(target), f"cannot be written ({exc.strerror or exc})") from exc
        raise
    finally:
        if staging.exists() and name is not None:
            shutil.rmtree(staging, ignore_errors=True)
