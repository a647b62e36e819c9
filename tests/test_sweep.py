"""Sweeps: the same table serially, on a fresh 2-worker local cluster and on an existing scheduler."""

from __future__ import annotations

import importlib.util
import math
from typing import Any

import pandas as pd
import pytest
from typed_errors import NAN, Row, assert_typed_error

import optnav
from optnav.cli import main as cli_main
from optnav.errors import InvalidParameterError as _IPE
from optnav.studies import sweeps as sweep_mod
from optnav.studies.sweeps import grid_tasks, run_tasks, scenario_tasks, sweep, write_table

#: Scenario runs kept cheap: two windows at a coarser integrator step.
CHEAP = {"K": 2, "dt": 0.05, "record_dt": 0.5}


def _grid(**kwargs):
    return sweep("grid", n_e_values=(1, 2), N_e_values=(1, 2), eps_values=(0.8, 0.95, 1.3),
                 progress=False, **kwargs)


def test_grid_matches_direct_solves() -> None:
    table = _grid(scheduler="serial")
    assert table.attrs["how"] == "serial"
    assert len(table) == 12
    problem = optnav.paper_problem()
    for _, r in table.iterrows():
        p = problem.replace(eps=r["eps"])
        try:
            ref = optnav.solve_discrete(p, int(r["n_e"]), int(r["N_e"]), method="brute")
        except optnav.InfeasibleError as exc:
            assert r["status"] == "infeasible"
            assert math.isclose(r["min_risk"], exc.min_risk, rel_tol=1e-9)
        else:
            assert r["status"] == "optimal"
            assert math.isclose(r["value"], ref.value, rel_tol=1e-12)
    assert set(table["status"]) == {"optimal", "infeasible"}  # eps = 0.8 is infeasible at n_e = 1


def test_scenario_tasks_are_seeded_and_batch_independent() -> None:
    a, how = run_tasks(scenario_tasks((3,), [4, 5, 6], batch_size=1, overrides=CHEAP),
                       scheduler="serial", progress=False)
    b, _ = run_tasks(scenario_tasks((3,), [4, 5, 6], batch_size=3, overrides=CHEAP),
                     scheduler="serial", progress=False)
    assert how == "serial"
    drop = ["seconds", "planning_seconds", "cpu_seconds"]
    fa = pd.DataFrame(a).drop(columns=drop, errors="ignore")
    fb = pd.DataFrame(b).drop(columns=drop, errors="ignore")
    pd.testing.assert_frame_equal(fa, fb)
    assert list(fa["seed"]) == [4, 5, 6]
    assert fa["messages_received_nl1_nl2"].nunique() > 1 or fa["min_distance"].nunique() == 3


def test_serial_fallback_without_dask(monkeypatch) -> None:
    def missing() -> None:
        raise ImportError("No module named 'distributed'")

    monkeypatch.setattr(sweep_mod, "_distributed", missing)
    table = _grid()
    assert table.attrs["how"] == "serial" and len(table) == 12
    with pytest.raises(optnav.MissingDependencyError, match="optnav\\[dask\\]"):
        _grid(scheduler="tcp://127.0.0.1:8786")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"kind": "nope"}, "must be one of"),
        ({"kind": "scenario", "seeds": []}, "must not be empty"),
        ({"kind": "scenario", "seeds": [1, 1]}, "distinct"),
        ({"kind": "scenario", "batch_size": 0}, "positive integer"),
        ({"kind": "grid", "eps_values": (-1.0,)}, "positive finite"),
        ({"kind": "grid", "n_workers": 0}, "positive integer"),
    ],
)
def test_invalid_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises(optnav.InvalidParameterError, match=match):
        sweep(progress=False, scheduler="serial", **kwargs)


def test_write_table_falls_back_to_csv(tmp_path, monkeypatch) -> None:
    frame = pd.DataFrame({"a": [1, 2], "b": [0.5, math.nan]})
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "pyarrow" else real(name, *a))
    path = write_table(frame, tmp_path / "t.parquet")
    assert path.suffix == ".csv"
    pd.testing.assert_frame_equal(pd.read_csv(path), frame)
    assert not list(tmp_path.glob(".*tmp"))  # atomic: no temporary file left


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as c:
        yield c


def test_local_cluster_and_existing_scheduler_match_serial(cluster, tmp_path) -> None:
    serial = sweep("scenario", scenarios=(2, 3), seeds=3, batch_size=2, overrides=CHEAP,
                   scheduler="serial", progress=False)
    remote = sweep("scenario", scenarios=(2, 3), seeds=3, batch_size=2, overrides=CHEAP,
                   scheduler=cluster.scheduler_address, progress=False, out=tmp_path)
    assert remote.attrs["how"] == cluster.scheduler_address
    drop = ["seconds", "planning_seconds", "cpu_seconds"]
    pd.testing.assert_frame_equal(serial.drop(columns=drop), remote.drop(columns=drop))
    assert list(serial["scenario"]) == [2, 2, 2, 3, 3, 3]
    assert remote.attrs["path"].startswith(str(tmp_path))


@pytest.mark.slow
def test_default_starts_a_two_worker_local_cluster() -> None:
    pytest.importorskip("distributed")
    table = _grid(n_workers=2)
    assert table.attrs["how"] == "local:2"
    pd.testing.assert_frame_equal(table.drop(columns="seconds"),
                                  _grid(scheduler="serial").drop(columns="seconds"))


def test_cli_sweep_grid(tmp_path, capsys) -> None:
    out = tmp_path / "g.csv"
    code = cli_main(["sweep", "grid", "--n-e", "1,2", "--N-e", "1,2", "--eps", "0.95,1.2",
                     "--scheduler", "serial", "--no-progress", "--out", str(out)])
    assert code == 0
    assert "8 rows" in capsys.readouterr().out
    assert len(pd.read_csv(out)) == 8


def test_grid_tasks_are_deterministic_keys() -> None:
    tasks = grid_tasks(optnav.paper_problem(), (1, 2), (1,), (0.9, 1.0))
    assert len({t.key for t in tasks}) == 4


def _sweep(**kw: Any) -> Any:
    return optnav.sweep(progress=False, scheduler="serial", **kw)


SWEEP_ROWS: list[Row] = [
    ("sweep kind unknown", lambda: _sweep(kind="magic"), _IPE, "kind"),
    (
        "sweep scenario 9",
        lambda: _sweep(kind="scenario", scenarios=(9,), seeds=1),
        _IPE,
        "scenario",
    ),
    ("sweep seeds negative", lambda: _sweep(kind="scenario", seeds=-1), _IPE, ""),
    (
        "sweep batch zero",
        lambda: _sweep(kind="scenario", seeds=1, batch_size=0),
        _IPE,
        "batch",
    ),
    ("sweep eps nan", lambda: _sweep(kind="grid", eps_values=(NAN,)), _IPE, "eps"),
    ("sweep n_e zero", lambda: _sweep(kind="grid", n_e_values=(0,)), _IPE, "n_e"),
]


@pytest.mark.parametrize("call, exc, match", [pytest.param(*r[1:], id=r[0]) for r in SWEEP_ROWS])
def test_bad_sweep_values_raise_typed_errors(call, exc, match):
    assert_typed_error(call, exc, match)
