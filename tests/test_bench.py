"""The benchmark harness: quick run, missing sub-benchmarks reported loudly, README blocks."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks import BENCHMARKS, environment  # noqa: E402
from benchmarks import __main__ as harness  # noqa: E402
from optnav.cli import main as cli_main  # noqa: E402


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
    """Every sub-benchmark in --quick mode; those not written yet are reported as missing."""
    names = [n for n in BENCHMARKS if n not in HARNESS_TEST_SKIPS]
    argv = ["--quick", "--out", str(tmp_path), "--no-readme"]
    for name in names:
        argv += ["--only", name]
    code = harness.main(argv)
    summary = pd.read_csv(tmp_path / "harness.csv")
    assert list(summary["benchmark"]) == names
    assert set(summary["status"]) <= {"ok", "missing", "failed"}
    assert code == (0 if set(summary["status"]) <= {"ok", "missing"} else 1)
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
