"""Sweeps: the same table serially, on a fresh 2-worker local cluster and on an existing scheduler."""

from __future__ import annotations

import functools
import importlib.util
import json
import math
import os
import threading
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from typed_errors import NAN, Row, assert_typed_error

import optnav
from optnav.cli import main as cli_main
from optnav.errors import InvalidParameterError as _IPE
from optnav.io import OutputError
from optnav.studies import sweeps as sweep_mod
from optnav.studies.sweeps import (
    NoWorkersError,
    SweepError,
    Task,
    TaskTimeoutError,
    grid_tasks,
    run_tasks,
    scenario_tasks,
    sweep,
    write_table,
)

#: Scenario runs kept cheap: two windows at a coarser integrator step.
CHEAP = {"K": 2, "dt": 0.05, "record_dt": 0.5}


def _timeless(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` without its timing columns (``seconds``, ``cpu_seconds``, ``*_seconds``)."""
    return frame.drop(columns=[c for c in frame.columns if str(c).endswith("seconds")])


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
    fa = _timeless(pd.DataFrame(a))
    fb = _timeless(pd.DataFrame(b))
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


def test_parquet_without_pyarrow_is_refused_not_changed(tmp_path, monkeypatch) -> None:
    """Never a silent change of format: .parquet without pyarrow names the ``parquet`` extra."""
    frame = pd.DataFrame({"a": [1, 2], "b": [0.5, math.nan]})
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "pyarrow" else real(name, *a))
    assert_typed_error(lambda: write_table(frame, tmp_path / "t.parquet"), optnav.MissingDependencyError,
                       "optnav[parquet]")
    assert_typed_error(lambda: _grid(scheduler="serial", out=tmp_path / "g.parquet"),
                       optnav.MissingDependencyError, "optnav[parquet]")
    assert list(tmp_path.iterdir()) == []  # refused before any task ran: nothing written
    path = write_table(frame, tmp_path / "t.csv")
    pd.testing.assert_frame_equal(pd.read_csv(path), frame)
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]  # atomic: no temporary file left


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
    pd.testing.assert_frame_equal(_timeless(serial), _timeless(remote))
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
    ("sweep seeds float", lambda: _sweep(kind="scenario", seeds=[1.5]), _IPE, "seeds"),
    ("sweep seeds bool", lambda: _sweep(kind="scenario", seeds=[True]), _IPE, "seeds"),
    ("sweep seeds string", lambda: _sweep(kind="scenario", seeds="12"), _IPE, "seeds"),
    ("sweep scenarios words", lambda: _sweep(kind="scenario", scenarios=["x"], seeds=1), _IPE, "scenarios"),
    ("sweep scenarios float", lambda: _sweep(kind="scenario", scenarios=[2.5], seeds=1), _IPE, "scenarios"),
    ("sweep time limit zero", lambda: _sweep(kind="grid", options={"time_limit": 0}), _IPE, "time_limit"),
    ("sweep time limit nan", lambda: _sweep(kind="grid", options={"time_limit": NAN}), _IPE, "time_limit"),
    ("sweep option unknown", lambda: _sweep(kind="grid", options={"colour": 1}), _IPE, "options.colour"),
    ("sweep option n_e", lambda: _sweep(kind="grid", options={"n_e": 1}), _IPE, "options.n_e"),
    ("sweep labels zero", lambda: _sweep(kind="grid", options={"max_labels": 0}), _IPE, "max_labels"),
    ("sweep options list", lambda: _sweep(kind="grid", options=[1]), _IPE, "options"),
    (
        "sweep scheduler words",
        lambda: optnav.sweep("grid", scheduler="foo bar", progress=False),
        _IPE,
        "scheduler",
    ),
    ("sweep scheduler int", lambda: optnav.sweep("grid", scheduler=8786, progress=False), _IPE, "scheduler"),
    ("sweep retries negative", lambda: _sweep(kind="grid", retries=-1), _IPE, "retries"),
    ("sweep task timeout zero", lambda: _sweep(kind="grid", task_timeout=0), _IPE, "task_timeout"),
    (
        "sweep no worker timeout",
        lambda: _sweep(kind="grid", no_worker_timeout=NAN),
        _IPE,
        "no_worker_timeout",
    ),
    ("sweep resume without out", lambda: _sweep(kind="grid", resume=True), _IPE, "resume"),
    (
        "sweep out under a file",
        lambda: _sweep(kind="grid", out="/dev/null/g.csv"),
        OutputError,
        "not a folder",
    ),
    ("sweep out a device", lambda: _sweep(kind="grid", out="/dev/null"), OutputError, "out"),
    ("sweep out bad name", lambda: _sweep(kind="grid", out="/tmp/my table.csv"), _IPE, "plain name"),
]


@pytest.mark.parametrize("call, exc, match", [pytest.param(*r[1:], id=r[0]) for r in SWEEP_ROWS])
def test_bad_sweep_values_raise_typed_errors(call, exc, match):
    assert_typed_error(call, exc, match)


# -- faults: journal, resume, retries, timeouts, lost workers ----------------------------------
DROP = ["seconds"]


def _flaky_grid(monkeypatch, fail_cell: tuple[int, int]) -> dict[str, Any]:
    """Make the grid cell ``fail_cell`` raise while ``state["fail"]``; count every cell run."""
    state: dict[str, Any] = {"fail": True, "calls": 0}
    real = sweep_mod._grid_cell

    @functools.wraps(real)
    def cell(problem, n_e, N_e, eps, method, options):
        state["calls"] += 1
        if state["fail"] and (n_e, N_e) == fail_cell:
            raise RuntimeError("worker lost")
        return real(problem, n_e, N_e, eps, method, options)

    monkeypatch.setattr(sweep_mod, "_grid_cell", cell)
    return state


def test_failed_tasks_keep_finished_rows_and_resume_matches_serial(tmp_path, monkeypatch) -> None:
    serial = _grid(scheduler="serial")
    state = _flaky_grid(monkeypatch, (2, 2))
    out = tmp_path / "g.csv"
    with pytest.raises(SweepError, match="3 of 12 sweep tasks failed") as err:
        _grid(scheduler="serial", out=out)
    assert len(err.value.rows) == 9 and len(err.value.failures) == 3
    journal = Path(err.value.journal)
    assert journal.name == "g.csv.partial.jsonl" and len(journal.read_text().splitlines()) == 1 + 9
    assert not out.exists()  # no table from a failed sweep
    state.update(fail=False, calls=0)
    resumed = _grid(scheduler="serial", out=out, resume=True)
    assert state["calls"] == 3 and resumed.attrs["resumed"] == 9  # only the failed cells ran again
    pd.testing.assert_frame_equal(resumed.drop(columns=DROP), serial.drop(columns=DROP))
    pd.testing.assert_frame_equal(pd.read_csv(out).drop(columns=DROP),
                                  pd.read_csv(_csv(serial, tmp_path)).drop(columns=DROP))
    assert not journal.exists()
    manifest = json.loads((tmp_path / "g_manifest.json").read_text())
    assert manifest["state"] == "complete" and list(manifest["files"]) == ["g.csv"]
    assert manifest["optnav_version"] == optnav.__version__
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.csv", "g_manifest.json", "serial.csv"]


def _csv(frame: pd.DataFrame, folder: Path) -> Path:
    path = folder / "serial.csv"
    frame.to_csv(path, index=False)
    return path


def test_resume_refuses_the_journal_of_another_sweep(tmp_path, monkeypatch) -> None:
    _flaky_grid(monkeypatch, (1, 1))
    with pytest.raises(SweepError):
        _grid(scheduler="serial", out=tmp_path / "g.csv")
    assert_typed_error(lambda: sweep("grid", n_e_values=(1,), N_e_values=(1,), progress=False,
                                     scheduler="serial", out=tmp_path / "g.csv", resume=True),
                       _IPE, "journal of a different sweep")


def test_retries_rerun_a_failed_task() -> None:
    attempts = {"n": 0}

    def flaky() -> list[dict[str, Any]]:
        attempts["n"] += 1
        if attempts["n"] == 1:
            raise RuntimeError("transient")
        return [{"x": 1}]

    rows, _ = run_tasks([Task("t", flaky, ())], scheduler="serial", progress=False, retries=1)
    assert rows == [{"x": 1}] and attempts["n"] == 2


def test_a_task_that_never_finishes_times_out_typed() -> None:
    """A fake task that blocks until released: only the typed outcome is asserted."""
    release = threading.Event()

    def never() -> list[dict[str, Any]]:
        release.wait()
        return []

    tasks = [Task("ok", lambda: [{"x": 1}], ()), Task("hang", never, ())]
    try:
        with pytest.raises(SweepError) as err:
            run_tasks(tasks, scheduler="serial", progress=False, task_timeout=0.2)
    finally:
        release.set()
    assert err.value.rows == [{"x": 1}]
    assert err.value.failures["hang"].startswith(TaskTimeoutError.__name__)


def test_scheduler_without_workers_is_a_typed_error() -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=":0") as empty:
        with pytest.raises(NoWorkersError, match="no worker"):
            run_tasks([Task("t", lambda: [{"x": 1}], ())], scheduler=empty.scheduler_address,
                      progress=False, no_worker_timeout=0.2)


def test_a_task_that_kills_its_worker_keeps_the_other_rows() -> None:
    distributed = pytest.importorskip("distributed")
    import dask

    def killer() -> list[dict[str, Any]]:
        os._exit(1)

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as c:
        tasks = [Task("ok", lambda: [{"x": 1}], ()), Task("kill", killer, ())]
        with pytest.raises(SweepError, match="1 of 2 sweep tasks failed") as err:
            # a retry, so that "ok" survives even if it shared the dying worker
            run_tasks(tasks, scheduler=c.scheduler_address, progress=False, retries=1)
    assert err.value.rows == [{"x": 1}] and "KilledWorker" in err.value.failures["kill"]
