"""The continuous benchmark's quick mode runs and writes its files."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from benchmarks import continuous, continuous_longt


def test_quick_benchmark_writes_tidy_files(tmp_path: Path) -> None:
    rows = continuous.run(tmp_path, quick=True, methods=("optnav-newton", "cvxpy-naive-ccp"))
    assert {r["method"] for r in rows} == {"optnav-newton", "cvxpy-naive-ccp"}
    frame = pd.read_csv(tmp_path / "continuous.csv")
    for col in ("N", "method", "seconds", "value", "upper_bound", "gap", "peak_rss_mib"):
        assert col in frame.columns
    ours = frame[frame.method == "optnav-newton"].iloc[0]
    peer = frame[frame.method == "cvxpy-naive-ccp"].iloc[0]
    assert ours.status == "optimal" and ours.gap <= 1e-6
    assert ours.upper_bound >= peer.value  # the certificate bounds every peer's answer
    meta = json.loads((tmp_path / "continuous.json").read_text())
    assert "environment" in meta and meta["meta"]["mode"] == "quick"
    assert (tmp_path / "continuous_time.png").stat().st_size > 1000
    ratios = pd.read_csv(tmp_path / "continuous_ratios.csv")
    assert set(ratios.method) == {"cvxpy-naive-ccp"}


def test_quick_long_t_family_writes_tables_and_plot(tmp_path: Path) -> None:
    """The long-T quick mode: one certified optnav row and the IPOPT peer on the same instance."""
    rows = continuous_longt.run_longt(tmp_path, quick=True)
    ours = next(r for r in rows if r["method"] == "optnav-lagrange")
    assert ours["status"] == "optimal" and ours["gap"] <= 1e-6 and ours["feasible"]
    peer = [r for r in rows if r["method"] == "casadi-ipopt"]
    if peer and peer[0]["status"] == "local" and math.isfinite(peer[0]["value_repaired"]):
        assert ours["upper_bound"] >= peer[0]["value_repaired"]  # the bound covers the peer
    frame = pd.read_csv(tmp_path / "continuous_longT.csv")
    assert {"geometry", "N", "method", "seconds", "gap"} <= set(frame.columns)
    assert (tmp_path / "continuous_longT_time.png").stat().st_size > 1000
    assert "Long-T family" in (tmp_path / "continuous_longT.md").read_text()
