"""How long ``import optnav`` takes, against the interpreter and numpy alone (target <= 0.3 s).

Each measurement is a fresh ``python -X importtime -c "import ..."`` process; the number kept is
the cumulative import time of the top-level module that ``-X importtime`` reports (interpreter
start-up excluded), median of the repeats. The same run records which heavy optional modules
``import optnav`` pulls in (none of scipy.special, scipy.interpolate, pandas, cvxpy, matplotlib
or dask should be loaded until they are used).

Run: ``python -m benchmarks.import_time [--quick] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

from benchmarks import DEFAULT_OUT, write_rows

#: Modules that ``import optnav`` must not load eagerly.
HEAVY = ("scipy.special", "scipy.interpolate", "scipy.optimize", "scipy.linalg", "scipy.sparse", "pandas",
         "cvxpy", "matplotlib", "dask", "numba", "casadi")
#: The target of the light-import issue, seconds.
TARGET_SECONDS = 0.3


def _import_seconds(module: str) -> float:
    """Cumulative import time of ``module`` in a fresh interpreter, seconds."""
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", f"import {module}"],
        capture_output=True, text=True, check=True,
    )
    for line in reversed(proc.stderr.splitlines()):
        parts = [p.strip() for p in line.split("|")]
        if len(parts) == 3 and parts[2] == module:
            return int(parts[1]) * 1e-6
    raise RuntimeError(f"-X importtime printed no line for {module}")


def _loaded_heavy() -> list[str]:
    code = (
        "import sys, json, optnav; "
        f"print(json.dumps([m for m in {list(HEAVY)!r} if m in sys.modules]))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return list(json.loads(proc.stdout))


def run(out: Path = DEFAULT_OUT, quick: bool = True) -> list[dict[str, Any]]:
    """Median import times of numpy, scipy and optnav, and the optnav/numpy ratio.

    Returns
    -------
    list of dict
        One row per module: ``module, seconds_median, repeats, ratio_to_numpy`` and, for optnav,
        ``target_seconds`` and ``heavy_loaded`` (heavy modules found in ``sys.modules``).
    """
    repeats = 5 if quick else 15
    modules = ("numpy", "scipy", "optnav")
    samples: dict[str, list[float]] = {m: [] for m in modules}
    for _ in range(repeats):  # interleaved, so machine load hits every module alike
        for m in modules:
            samples[m].append(_import_seconds(m))
    medians = {m: statistics.median(v) for m, v in samples.items()}
    rows: list[dict[str, Any]] = []
    for m in modules:
        rows.append({"module": m, "seconds_median": medians[m], "repeats": repeats,
                     "ratio_to_numpy": medians[m] / medians["numpy"]})
    rows[-1]["target_seconds"] = TARGET_SECONDS
    rows[-1]["heavy_loaded"] = ",".join(_loaded_heavy()) or "none"
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_rows(out, "import_time", rows, meta={"target_seconds": TARGET_SECONDS})
    _plot(out, rows)
    return rows


def _plot(out: Path, rows: list[dict[str, Any]]) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from optnav.io import atomic_write

    fig = Figure(figsize=(5.0, 3.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    names = [r["module"] for r in rows]
    ax.bar(names, [r["seconds_median"] for r in rows], color=["0.6", "0.6", "C0"])
    ax.axhline(TARGET_SECONDS, color="C3", linestyle="--", label=f"target {TARGET_SECONDS} s")
    ax.set_ylabel("import time, s (median)")
    ax.set_title("import time in a fresh interpreter")
    ax.legend(loc="upper left")
    fig.tight_layout()
    with atomic_write(out / "import_time.png", mode="wb") as fh:
        fig.savefig(fh, format="png", dpi=120)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.import_time", description=__doc__)
    parser.add_argument("--quick", action="store_true", help="5 repeats (default 15)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    for row in run(args.out, quick=args.quick):
        print(f"{row['module']:>8}: {row['seconds_median'] * 1e3:7.1f} ms "
              f"({row['ratio_to_numpy']:.2f}x numpy)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
