"""The benchmark harness: quick run, unknown sub-benchmarks reported loudly, README blocks, and
``optnav bench`` running it as ``python -m benchmarks`` in a child process."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from benchmarks import BENCHMARKS, environment
from benchmarks import __main__ as harness
from optnav.cli import main as cli_main


def test_environment_records_versions() -> None:
    env = environment()
    for key in ("date_utc", "machine", "cpu", "cpu_count", "python", "versions"):
        assert key in env
    for name in ("optnav", "numpy", "cvxpy", "clarabel", "osqp"):
        assert env["versions"][name], name


def test_quick_convergence_through_the_harness(tmp_path: Path) -> None:
    code = harness.main(["--quick", "--only", "convergence", "--out", str(tmp_path)])
    assert code == 0
    summary = pd.read_csv(tmp_path / "harness.csv")
    assert list(summary["benchmark"]) == ["convergence"]
    assert summary.loc[0, "status"] == "ok" and summary.loc[0, "rows"] == 27
    payload = json.loads((tmp_path / "convergence.json").read_text())
    assert payload["environment"]["versions"]["cvxpy"]
    cells = pd.read_csv(tmp_path / "convergence.csv")
    assert set(cells["instance"]) == {"paper", "d1_binds", "d2_matters"}
    assert (cells["status"] == "optimal").all()
    assert (tmp_path / "convergence_paper_heatmap.png").stat().st_size > 0


def test_missing_benchmark_is_skipped_loudly(tmp_path: Path, capsys) -> None:
    row = harness.run_one("no_such_benchmark", tmp_path, quick=True)
    assert row["status"] == "missing"
    assert "SKIPPED no_such_benchmark" in capsys.readouterr().err


def test_failing_benchmark_is_recorded(tmp_path: Path, monkeypatch, capsys) -> None:
    import benchmarks.convergence as conv

    def boom(out: Path, quick: bool) -> None:
        raise RuntimeError("deliberate")

    monkeypatch.setattr(conv, "run", boom)
    row = harness.run_one("convergence", tmp_path, quick=True)
    assert row["status"] == "failed" and "deliberate" in row["message"]
    assert "FAILED convergence" in capsys.readouterr().err


def test_replace_block_touches_only_the_marked_text() -> None:
    text = "intro\n<!-- bench:x:begin -->\nold\n<!-- bench:x:end -->\noutro by someone else\n"
    new, found = harness.replace_block(text, "x", "new table\n")
    assert found
    assert new == "intro\n<!-- bench:x:begin -->\nnew table\n<!-- bench:x:end -->\noutro by someone else\n"
    same, found = harness.replace_block(text, "y", "ignored")
    assert not found and same == text


def test_update_readme_preserves_other_sections(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("# B\n## Discrete\nhand-written\n<!-- bench:harness:begin -->\n"
                      "<!-- bench:harness:end -->\n")
    rows = [{"benchmark": "demo", "mode": "quick", "status": "ok", "how": "run",
             "seconds": 1.0, "rows": 2, "message": "", "_rows": [{"a": 1}]}]
    updated = harness.update_readme(rows, tmp_path, environment(), 1.0, readme=readme)
    assert updated == ["harness"]
    text = readme.read_text()
    assert "hand-written" in text and "| demo | quick | ok |" in text


#: The fuzz campaign (about a minute even in --quick mode) is exercised by its own tests.
HARNESS_TEST_SKIPS = ("fuzz",)


@pytest.mark.slow
def test_full_quick_harness(tmp_path: Path) -> None:
    """Every sub-benchmark in --quick mode, one harness row each."""
    names = [n for n in BENCHMARKS if n not in HARNESS_TEST_SKIPS]
    argv = ["--quick", "--out", str(tmp_path), "--no-readme"]
    for name in names:
        argv += ["--only", name]
    code = harness.main(argv)
    summary = pd.read_csv(tmp_path / "harness.csv")
    assert list(summary["benchmark"]) == names
    assert set(summary["status"]) <= {"ok", "failed"}
    assert code == (0 if set(summary["status"]) == {"ok"} else 1)
    assert (summary.loc[summary["benchmark"] == "convergence", "status"] == "ok").all()


def test_cli_bench(tmp_path: Path, capsys) -> None:
    code = cli_main(["bench", "--quick", "--only", "no_such_benchmark", "--out", str(tmp_path),
                     "--no-readme"])
    assert code == 2
    captured = capsys.readouterr()
    assert "no_such_benchmark" in captured.err and "is not a benchmark" in captured.err
    assert not (tmp_path / "harness.csv").exists()
    code = cli_main(["bench", "--quick", "--only", "discrete", "--out", str(tmp_path), "--no-readme"])
    assert code == 0
    assert "discrete" in capsys.readouterr().out
    assert (tmp_path / "harness.csv").exists() and (tmp_path / "environment.json").exists()


def test_cli_bench_command_line(tmp_path: Path, monkeypatch) -> None:
    """The child runs in the checkout with this interpreter, so a relative --out is made absolute."""
    import sys

    from optnav.cli import build_parser
    from optnav.cli.bench import benchmark_command, checkout_root

    monkeypatch.chdir(tmp_path)
    args = build_parser().parse_args(["bench", "--full", "--only", "discrete", "--out", "rel",
                                      "--no-readme"])
    assert benchmark_command(args) == [sys.executable, "-m", "benchmarks", "--full", "--out",
                                       str(tmp_path / "rel"), "--only", "discrete", "--no-readme"]
    assert (checkout_root() / "benchmarks" / "__main__.py").is_file()


def test_cli_bench_without_a_checkout(tmp_path: Path, monkeypatch, capsys) -> None:
    import optnav.cli.bench as bench

    monkeypatch.setattr(bench, "__file__", str(tmp_path / "site" / "optnav" / "cli" / "bench.py"))
    code = cli_main(["bench", "--quick"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs a source checkout" in err[0]


def test_the_package_never_imports_benchmarks() -> None:
    """benchmarks/ is not shipped in the wheel: optnav runs it only as a child process."""
    import re

    import optnav

    root = Path(optnav.__file__).resolve().parent
    pattern = re.compile(r"^\s*(import benchmarks|from benchmarks\b)|sys\.path\.(insert|append)", re.M)
    hits = [str(p) for p in root.rglob("*.py") if pattern.search(p.read_text(encoding="utf-8"))]
    assert not hits, hits
