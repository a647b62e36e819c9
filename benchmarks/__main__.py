"""``python -m benchmarks`` (or ``optnav bench``): run every benchmark into one results folder.

Runs the sub-benchmarks of :data:`benchmarks.BENCHMARKS` (discrete, continuous, continuous_longt,
continuous_models, simulation, closed_loop, mission, estimation, convergence, fuzz, sweep,
deadlines, import_time) at one size, ``--quick`` (seconds; what CI runs) or ``--full`` (the published
tables), with a progress bar, writing everything into ``--out DIR``:

* each benchmark's own tidy CSV/JSON and PNG files;
* ``harness.csv`` / ``harness.json``: one row per benchmark (status, seconds, rows, mode, the
  way it was run), with the machine, the versions of optnav and its solvers, and the date;
* ``environment.json``: the same machine and version record alone.

Interface with the benchmark modules: each exposes ``run(out: Path, quick: bool)`` returning a
list of dicts or a DataFrame. A module without ``run`` is run as a script
(``python -m benchmarks.<name> --quick|--full --out DIR``); a name without a module is
skipped, loudly (a warning on stderr and status ``missing`` in ``harness.csv``).

``benchmarks/README.md``: with ``--full`` (or ``--update-readme``) the harness rewrites, for
each benchmark that ran, only the block between ``<!-- bench:<name>:begin -->`` and
``<!-- bench:<name>:end -->`` (if the section's owner put those markers there), plus its own
``harness`` block. Text outside the markers is never touched. A module may provide
``readme_block(out: Path) -> str`` to choose what goes into its block; otherwise the harness
writes the returned rows as a table and links the PNG files the module wrote.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import subprocess
import sys
import time
import traceback
from pathlib import Path
from typing import Any, NoReturn

from benchmarks import (
    BENCHMARKS,
    DEFAULT_OUT,
    environment,
    json_clean,
    markdown_table,
    write_rows,
)

HERE = Path(__file__).resolve().parent
README = HERE / "README.md"

#: Rows of a benchmark's result shown in its README block when it provides no readme_block.
README_ROWS = 40


def _rows_of(result: Any) -> list[dict[str, Any]]:
    import pandas as pd

    if result is None:
        return []
    if isinstance(result, pd.DataFrame):
        return result.to_dict("records")
    return [dict(r) for r in result]


def run_one(name: str, out: Path, quick: bool) -> dict[str, Any]:
    """Run one sub-benchmark; never raises (failures are recorded in the returned row).

    Returns
    -------
    dict
        ``benchmark, status (ok | failed | missing), how (run | script | -), seconds, rows,
        message``, and under the private key ``_rows`` the rows returned (in-process runs).
    """
    row: dict[str, Any] = {"benchmark": name, "mode": "quick" if quick else "full",
                           "status": "missing", "how": "-", "seconds": 0.0, "rows": 0,
                           "message": ""}
    path = HERE / f"{name}.py"
    if importlib.util.find_spec(f"benchmarks.{name}") is None or not path.exists():
        row["message"] = f"benchmarks/{name}.py does not exist"
        print(f"benchmarks: SKIPPED {name}: {row['message']}", file=sys.stderr)
        return row
    before = {p.name for p in out.glob("*.png")}
    t0 = time.perf_counter()
    try:
        module = importlib.import_module(f"benchmarks.{name}")
        if callable(getattr(module, "run", None)):
            row["how"] = "run"
            rows = _rows_of(module.run(out, quick))
            row["rows"] = len(rows)
            row["_rows"] = rows
        else:
            row["how"] = "script"
            cmd = [sys.executable, "-m", f"benchmarks.{name}", "--quick" if quick else "--full",
                   "--out", str(out.resolve())]
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=HERE.parent)
            if proc.returncode != 0:
                tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
                raise RuntimeError(f"exit code {proc.returncode}: " + " | ".join(tail))
        row["status"] = "ok"
    except Exception as exc:  # one broken benchmark must not stop the others
        row["status"] = "failed"
        row["message"] = f"{type(exc).__name__}: {exc}"
        print(f"benchmarks: FAILED {name}: {row['message']}", file=sys.stderr)
        traceback.print_exc(file=sys.stderr)
    row["seconds"] = time.perf_counter() - t0
    row["_pngs"] = sorted({p.name for p in out.glob("*.png")} - before) or sorted(
        p.name for p in out.glob(f"{name}*.png")
    )
    return row


def _block(name: str, row: dict[str, Any], out: Path, env: dict[str, Any]) -> str:
    module = sys.modules.get(f"benchmarks.{name}")
    custom = getattr(module, "readme_block", None) if module is not None else None
    if callable(custom):
        try:
            return str(custom(out)).rstrip() + "\n"
        except Exception as exc:  # a broken custom block falls back to the generic one
            print(f"benchmarks: {name}.readme_block failed ({type(exc).__name__}: {exc}); "
                  "writing the generic block", file=sys.stderr)
    import pandas as pd

    lines = [f"_Regenerated by `python -m benchmarks --{row['mode']}` on {env['date_utc']} "
             f"({env['cpu']}, {env['cpu_count']} cores); files in `{_rel(out)}`._", ""]
    rows = row.get("_rows") or []
    if rows:
        frame = pd.DataFrame(rows).head(README_ROWS)
        lines += [markdown_table(frame)]
        if len(rows) > README_ROWS:
            lines += [f"({len(rows) - README_ROWS} more rows in the CSV.)", ""]
    for png in row.get("_pngs", []):
        lines.append(f"![{png}]({_rel(out)}/{png})")
    return "\n".join(lines).rstrip() + "\n"


def _rel(out: Path) -> str:
    try:
        return os.path.relpath(out.resolve(), HERE)
    except ValueError:  # pragma: no cover - other drive on Windows
        return str(out)


def replace_block(text: str, name: str, body: str) -> tuple[str, bool]:
    """Replace the text between ``<!-- bench:<name>:begin -->`` and ``...:end -->``.

    Returns
    -------
    (str, bool)
        The new text and whether both markers were found (if not, the text is unchanged).
    """
    begin, end = f"<!-- bench:{name}:begin -->", f"<!-- bench:{name}:end -->"
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        return text, False
    return text[: i + len(begin)] + "\n" + body + text[j:], True


def update_readme(results: list[dict[str, Any]], out: Path, env: dict[str, Any],
                  harness_seconds: float, readme: Path = README) -> list[str]:
    """Rewrite the marked blocks of ``benchmarks/README.md``; return the blocks updated."""
    from optnav.io import atomic_write

    text = readme.read_text(encoding="utf-8") if readme.exists() else ""
    updated: list[str] = []
    for row in results:
        if row["status"] != "ok":
            continue
        text, found = replace_block(text, row["benchmark"], _block(row["benchmark"], row, out, env))
        if found:
            updated.append(row["benchmark"])
    import pandas as pd

    summary = pd.DataFrame([{k: v for k, v in r.items() if not k.startswith("_")} for r in results])
    versions = ", ".join(f"{k} {v}" for k, v in env["versions"].items() if v)
    body = (f"_Last run {env['date_utc']}, mode {results[0]['mode'] if results else '-'}, "
            f"{harness_seconds:.1f} s in total on {env['cpu']} ({env['cpu_count']} cores); "
            f"{versions}._\n\n" + markdown_table(summary))
    text, found = replace_block(text, "harness", body)
    if found:
        updated.append("harness")
    if updated:
        with atomic_write(readme) as fh:
            fh.write(text)
    return updated


def _readme_only(names: tuple[str, ...], out: Path, readme: Path = README) -> int:
    """Rewrite the blocks of ``names`` from the files in ``out`` (no benchmark is run)."""
    from optnav.io import atomic_write

    text = readme.read_text(encoding="utf-8") if readme.exists() else ""
    updated = []
    for name in names:
        module = importlib.import_module(f"benchmarks.{name}")
        block = getattr(module, "readme_block", None)
        if not callable(block):
            print(f"benchmarks: {name} has no readme_block; skipped", file=sys.stderr)
            continue
        text, found = replace_block(text, name, str(block(out)).rstrip() + "\n")
        if found:
            updated.append(name)
    if updated:
        with atomic_write(readme) as fh:
            fh.write(text)
    print(f"benchmarks/README.md blocks updated: {', '.join(updated) or 'none'}")
    return 0


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit code 2), as optnav's CLI."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def main(argv: list[str] | None = None) -> int:
    """Command line of the harness; returns 0 when every benchmark that exists succeeded."""
    parser = _Parser(prog="python -m benchmarks", description=(__doc__ or "").splitlines()[0])
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="small sizes, seconds (default)")
    size.add_argument("--full", action="store_true", help="the published tables (minutes)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="results folder")
    parser.add_argument("--only", action="append", default=None, metavar="NAME",
                        help=f"run only these (repeatable; default all of {', '.join(BENCHMARKS)})")
    parser.add_argument("--update-readme", action="store_true",
                        help="rewrite the marked blocks of benchmarks/README.md (default with --full)")
    parser.add_argument("--no-readme", action="store_true", help="never touch benchmarks/README.md")
    parser.add_argument("--readme-only", action="store_true",
                        help="run nothing: rewrite the README blocks of the --only benchmarks from "
                             "the results already in --out (modules with readme_block)")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.only or ()) - set(BENCHMARKS))
    if unknown:
        parser.error(f"--only {unknown[0]!r} is not a benchmark; choose from {', '.join(BENCHMARKS)}")
    if args.readme_only:
        return _readme_only(tuple(args.only or BENCHMARKS), args.out)
    quick = not args.full
    names = tuple(args.only) if args.only else BENCHMARKS
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    env = environment()
    from optnav.io import write_json

    write_json(out / "environment.json", json_clean(env))
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    with tqdm(names, desc="benchmarks", unit="bench") as bar:
        for name in bar:
            bar.set_postfix_str(name)
            results.append(run_one(name, out, quick))
    total = time.perf_counter() - t0
    public = [{k: v for k, v in r.items() if not k.startswith("_")} for r in results]
    write_rows(out, "harness", public, meta={"seconds_total": total, "quick": quick})
    for r in public:
        print(f"{r['benchmark']:<12} {r['status']:<8} {r['how']:<7} {r['seconds']:8.2f} s "
              f"{r['rows']:6d} rows  {r['message']}")
    print(f"total {total:.1f} s; results in {out}")
    if (args.full or args.update_readme) and not args.no_readme:
        updated = update_readme(results, out, env, total)
        print(f"benchmarks/README.md blocks updated: {', '.join(updated) or 'none (no markers)'}")
    return 0 if all(r["status"] in ("ok", "missing") for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
