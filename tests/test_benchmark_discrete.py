"""The discrete benchmark's --quick mode runs end to end (so it cannot rot)."""

from __future__ import annotations

import json
import math

import pandas as pd

from benchmarks import discrete


def test_quick_benchmark_writes_consistent_results(tmp_path):
    assert discrete.main(["--quick", "--out", str(tmp_path)]) == 0
    rows = pd.read_csv(tmp_path / "discrete.csv")
    for col in ["instance", "n_e", "N_e", "candidates", "method", "seconds", "value", "status",
                "upper_bound"]:
        assert col in rows.columns
    assert set(rows.method) == {"brute", "exact"}
    assert (rows.candidates == (2 * rows.n_e + 1) ** rows.N_e).all()
    ratios = pd.read_csv(tmp_path / "discrete_ratios.csv")
    assert len(ratios) >= 3
    assert (ratios.value_rel_diff <= 1e-12).all()  # both methods found the same optimum
    assert (ratios.speedup > 0).all() and ratios.speedup.map(math.isfinite).all()
    meta = json.loads((tmp_path / "discrete.json").read_text())
    assert meta["environment"]["versions"]["optnav"]
    assert (tmp_path / "discrete_time.png").stat().st_size > 1000
    block = discrete.readme_block(tmp_path)
    assert "speedup" in block and "discrete_time.png" in block


def test_speedup_mode_runs_fresh_processes_and_summarises(tmp_path):
    """The --speedup machinery on a small class, the current tree standing in for the
    baseline (no git worktree is made): both codes agree, ratios and phases are recorded."""
    summary = discrete.run_speedup(tmp_path, repeats=1, baseline="self",
                                   tree=discrete.REPO, targets=[("paper", 5, 5)])
    assert len(summary) == 1
    row = summary.iloc[0]
    assert row.current_status == "optimal" and row.baseline_status == "optimal"
    assert row.value_rel_diff <= 1e-12
    assert row.speedup_wall > 0 and row.speedup_cpu > 0
    runs = pd.read_csv(tmp_path / "discrete_speedup.csv")
    assert len(runs) == 2 and "wall label search" in runs.columns
    assert (tmp_path / "discrete_speedup.png").stat().st_size > 1000
    (tmp_path / "discrete.md").write_text("x\n")
    assert "discrete_speedup.png" in discrete.readme_block(tmp_path)
