"""optnav benchmarks: one script per subject, and a harness that runs them all.

Each benchmark module (``discrete``, ``continuous``, ``simulation``, ``convergence``, ...)
exposes ``run(out: Path, quick: bool) -> list[dict] | DataFrame`` and a command line
``python -m benchmarks.<name> [--quick] [--out DIR]``. ``python -m benchmarks`` (or
``optnav bench``) runs them together; see :mod:`benchmarks.__main__`.

This module holds the helpers the scripts share: the machine and version record every result
file carries (:func:`environment`), tidy-table writers, and a median-of-repeats timer.
"""

from __future__ import annotations

import datetime as _dt
import importlib
import os
import platform
import statistics
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

__all__ = [
    "BENCHMARKS",
    "DEFAULT_OUT",
    "environment",
    "json_clean",
    "markdown_table",
    "median_seconds",
    "write_rows",
]

#: Sub-benchmarks the harness runs, in order (module names inside this package).
BENCHMARKS: tuple[str, ...] = (
    "discrete", "continuous", "continuous_longt", "continuous_models", "simulation", "closed_loop",
    "mission", "estimation", "convergence", "fuzz", "sweep", "deadlines", "import_time",
)

#: Default results folder (inside the repository's benchmarks/ folder).
DEFAULT_OUT = Path(__file__).resolve().parent / "results"

_VERSIONED = ("optnav", "numpy", "scipy", "cvxpy", "clarabel", "osqp", "pandas", "dask",
              "distributed", "casadi", "matplotlib")


def _version(name: str) -> str | None:
    try:
        module = importlib.import_module(name)
    except Exception:  # missing or broken optional package: recorded as absent
        return None
    version = getattr(module, "__version__", None)
    if version is None:
        try:
            from importlib.metadata import version as meta_version

            version = meta_version(name)
        except Exception:
            return None
    return str(version)


def environment() -> dict[str, Any]:
    """Machine, versions of optnav and its solvers, and the date (UTC) of a benchmark run."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = None
    return {
        "date_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "machine": platform.node(),
        "platform": platform.platform(),
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "load_1min": load,
        "python": platform.python_version(),
        "versions": {name: _version(name) for name in _VERSIONED},
    }


def median_seconds(func: Callable[[], Any], repeats: int = 5) -> float:
    """Median wall-clock seconds of ``repeats`` calls of ``func`` (same process, same inputs)."""
    times = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        func()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def json_clean(x: Any) -> Any:
    """``x`` with non-finite floats as ``None`` and numpy scalars as Python numbers (recursive)."""
    import math

    if isinstance(x, Mapping):
        return {str(k): json_clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_clean(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, (str, bytes)):
        try:
            return json_clean(x.item())
        except (ValueError, TypeError):
            return str(x)
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    return str(x)


def markdown_table(frame: Any, *, digits: int = 4) -> str:
    """A GitHub Markdown table of a DataFrame (floats to ``digits`` significant digits)."""
    cols = [str(c) for c in frame.columns]

    def cell(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.{digits}g}"
        return str(v)

    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in frame.itertuples(index=False):
        lines.append("| " + " | ".join(cell(v) for v in row) + " |")
    return "\n".join(lines) + "\n"


def write_rows(
    out: Path, name: str, rows: Iterable[Mapping[str, Any]] | Any, *, meta: Mapping[str, Any] | None = None
) -> tuple[Path, Path]:
    """Write a tidy table as ``<name>.csv`` and ``<name>.json`` (rows + environment), atomically.

    Parameters
    ----------
    out : Path
        Results folder.
    name : str
        File stem.
    rows : iterable of mappings, or DataFrame
    meta : mapping, optional
        Extra metadata stored in the JSON beside :func:`environment`.

    Returns
    -------
    (Path, Path)
        The CSV and JSON files.
    """
    import json

    import pandas as pd

    from optnav.io import atomic_write

    frame = rows if isinstance(rows, pd.DataFrame) else pd.DataFrame(list(rows))
    csv_path = Path(out) / f"{name}.csv"
    json_path = Path(out) / f"{name}.json"
    with atomic_write(csv_path) as fh:
        frame.to_csv(fh, index=False)

    records = [dict(r) for r in frame.to_dict("records")]
    payload = json_clean({"environment": environment(), "meta": dict(meta or {}), "rows": records})
    with atomic_write(json_path) as fh:
        json.dump(payload, fh, indent=1, default=str, allow_nan=False)
        fh.write("\n")
    return csv_path, json_path
