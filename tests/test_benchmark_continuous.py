"""The continuous benchmark's quick mode runs and writes its files."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from benchmarks import continuous, continuous_longt


def test_quick_benchmark_writes_tidy_files(tmp_path: Path) -> None:
    rows = continuous.run(tmp_path, quick=True, methods=("optnav", "cvxpy-naive-ccp"))
    assert {r["method"] for r in rows} == {"optnav", "cvxpy-naive-ccp"}
    frame = pd.read_csv(tmp_path / "continuous.csv")
    for col in ("N", "method", "seconds", "value", "upper_bound", "gap", "peak_rss_mib"):
        assert col in frame.columns
    ours = frame[frame.method == "optnav"].iloc[0]
    peer = frame[frame.method == "cvxpy-naive-ccp"].iloc[0]
    assert ours.status == "optimal" and ours.gap <= 1e-6
    assert ours.upper_bound >= peer.value  # the certificate bounds every peer's answer
    meta = json.loads((tmp_path / "continuous.json").read_text())
    assert "environment" in meta and meta["meta"]["mode"] == "quick"
    assert (tmp_path / "continuous_time.png").stat().st_size > 1000
    ratios = pd.read_csv(tmp_path / "continuous_ratios.csv")
    assert set(ratios.method) == {"cvxpy-naive-ccp"}
    runs = pd.read_csv(tmp_path / "continuous_runs.csv")
    assert len(runs) == 2 and set(runs.run) == {0}
    versus = pd.read_csv(tmp_path / "continuous_vs_ipopt.csv")
    assert list(versus.N) == [30] and versus.optnav_seconds.iloc[0] == ours.seconds


def test_median_row_takes_the_median_run_and_counts_failures() -> None:
    """A cell's row: the median wall time of its runs, the answer of the median run, and
    failed runs said in the status."""
    runs = [{"N": 5, "method": "m", "seconds": t, "value": v, "status": "optimal",
             "cpu_seconds": t, "peak_rss_mib": 1.0}
            for t, v in ((3.0, 30.0), (1.0, 10.0), (2.0, 20.0))]
    runs.append({"N": 5, "method": "m", "seconds": math.nan, "value": math.nan,
                 "status": "timeout", "cpu_seconds": math.nan, "peak_rss_mib": math.nan})
    row = continuous._median_row(runs)
    assert row["seconds"] == 2.0 and row["value"] == 20.0 and row["runs"] == 3
    assert (row["seconds_min"], row["seconds_max"]) == (1.0, 3.0)
    assert row["status"] == "optimal (1 of 4 runs failed)"


def test_vs_ipopt_ratio_only_against_a_local_ipopt_answer() -> None:
    """The optnav/IPOPT ratio uses IPOPT's time only when IPOPT returned a local optimum."""
    rows = [{"N": 10, "method": "optnav", "seconds": 1.0, "value": 2.0, "gap": 0.0,
             "status": "optimal"},
            {"N": 10, "method": "casadi-ipopt", "seconds": 4.0, "value_repaired": 2.0,
             "status": "local"},
            {"N": 20, "method": "optnav", "seconds": 1.0, "value": 2.0, "gap": 0.0,
             "status": "optimal"},
            {"N": 20, "method": "casadi-ipopt", "seconds": 0.5, "value_repaired": 1.0,
             "status": "failed"}]
    out = {r["N"]: r for r in continuous._vs_ipopt(rows)}
    assert out[10]["optnav_over_ipopt"] == 0.25
    assert math.isnan(out[20]["optnav_over_ipopt"])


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
