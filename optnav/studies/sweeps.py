"""Embarrassingly parallel sweeps on Dask: Monte Carlo over noise seeds, and class/budget grids.

Two kinds of sweep, each a list of pure, seeded tasks whose rows are gathered into one tidy
table:

``kind="scenario"``
    Closed-loop simulations (:func:`optnav.simulate`) of Scenarios II and III (or any
    scenario numbers) over noise seeds. Seeds are batched into tasks (``batch_size`` runs per
    task) to amortise scheduling; each run is seeded by its own seed alone, so the table does
    not depend on the batching, the number of workers or their order.
``kind="grid"``
    The discrete optimum (:func:`optnav.solve_discrete`) over a grid of ``(n_e, N_e, eps)``,
    one task per cell.

Execution: a :class:`distributed.LocalCluster` with ``n_workers`` single-threaded worker
processes by default; an existing scheduler when ``scheduler="tcp://host:8786"`` is given; a
serial loop in this process when Dask is not installed (or ``scheduler="serial"``). The table
is written atomically as Parquet when pyarrow is installed, else as CSV.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from optnav._validate import real
from optnav.errors import InfeasibleError, InvalidParameterError, MissingDependencyError, OptnavError
from optnav.io import atomic_write
from optnav.problem import DistanceProblem
from optnav.simulation.scenarios import scenario
from optnav.solvers.discrete.common import check_class
from optnav.solvers.registry import METHODS, solve

__all__ = [
    "SWEEP_KINDS",
    "Task",
    "grid_tasks",
    "run_tasks",
    "scenario_tasks",
    "sweep",
    "write_table",
]

#: The sweep kinds :func:`sweep` accepts.
SWEEP_KINDS = ("scenario", "grid")


@dataclasses.dataclass(frozen=True)
class Task:
    """One pure unit of work: ``func(*args)`` returns a list of row dicts.

    Attributes
    ----------
    key : str
        Unique, deterministic name (Dask key and row order).
    func : callable
        A module-level function (picklable), deterministic given ``args``.
    args : tuple
    runs : int
        Number of runs (rows) the task produces, for the progress bar.
    """

    key: str
    func: Callable[..., list[dict[str, Any]]]
    args: tuple[Any, ...]
    runs: int = 1


# -- tasks ------------------------------------------------------------------------------------
def _scenario_batch(number: int, seeds: tuple[int, ...], overrides: dict[str, Any]) -> list[dict[str, Any]]:
    """Run scenario ``number`` once per seed; one summary row per run (a pure task)."""
    from optnav.simulation import scenarios as _scenarios
    from optnav.simulation.closed_loop import simulate

    config = _scenarios.scenario(number, **overrides) if overrides else _scenarios.scenario(number)
    rows = []
    for seed in seeds:
        t0, c0 = time.perf_counter(), time.process_time()
        result = simulate(config, seed=int(seed))
        cpu = time.process_time() - c0
        summary = _summarise_run(result)
        row: dict[str, Any] = {"scenario": int(number), "seed": int(seed),
                               "scenario_name": summary.pop("scenario", "")}
        summary.pop("seed", None)
        row.update(summary)
        row["seconds"] = time.perf_counter() - t0
        row["cpu_seconds"] = cpu
        rows.append(row)
    return rows


def _summarise_run(result: Any) -> dict[str, Any]:
    """Scalar summary of one simulation result (its ``summary()`` numbers)."""
    summary = result.summary() if callable(getattr(result, "summary", None)) else result.summary
    out: dict[str, Any] = {}
    for key, value in dict(summary).items():
        if isinstance(value, (bool, int, float, str, np.integer, np.floating, np.bool_)):
            out[str(key)] = value.item() if hasattr(value, "item") else value
    return out


def _grid_cell(
    problem: DistanceProblem, n_e: int, N_e: int, eps: float, method: str, options: dict[str, Any]
) -> list[dict[str, Any]]:
    """The discrete optimum of one ``(n_e, N_e, eps)`` cell as one row (a pure task)."""
    row: dict[str, Any] = {"n_e": n_e, "N_e": N_e, "eps": eps, "method": method}
    t0 = time.perf_counter()
    try:
        plan = solve(problem.replace(eps=eps), method=method, n_e=n_e, N_e=N_e, **options)
    except InfeasibleError as exc:
        row.update(status="infeasible", value=math.nan, upper_bound=math.nan, risk=math.nan,
                   min_risk=exc.min_risk, message=str(exc))
    except OptnavError as exc:
        row.update(status="error", value=math.nan, upper_bound=math.nan, risk=math.nan,
                   min_risk=math.nan, message=f"{type(exc).__name__}: {exc}")
    else:
        plan.verify()
        row.update(status=str(plan.status), value=plan.value, upper_bound=plan.upper_bound,
                   risk=plan.risk, min_risk=math.nan, message=plan.message,
                   rates=" ".join(f"{r:.6g}" for r in plan.rates) if plan.rates is not None else "")
    row["seconds"] = time.perf_counter() - t0
    return [row]


def scenario_tasks(
    scenarios: Sequence[int] = (2, 3),
    seeds: Iterable[int] | int = 100,
    *,
    batch_size: int = 25,
    overrides: dict[str, Any] | None = None,
) -> list[Task]:
    """Monte Carlo tasks: every scenario in ``scenarios`` once per seed, ``batch_size`` per task.

    Parameters
    ----------
    scenarios : sequence of int
        Scenario numbers for :func:`optnav.scenario` (2 and 3 are the noisy ones).
    seeds : int or iterable of int
        An int ``n`` means seeds ``0..n-1``.
    batch_size : int
        Runs per task.
    overrides : dict, optional
        Keyword changes passed to ``optnav.scenario(number, **overrides)``.
    """
    seed_list = list(range(seeds)) if isinstance(seeds, (int, np.integer)) else [int(s) for s in seeds]
    if not seed_list:
        raise InvalidParameterError("seeds", seeds, "must not be empty")
    if len(set(seed_list)) != len(seed_list) or min(seed_list) < 0:
        raise InvalidParameterError("seeds", seeds, "must be distinct non-negative integers")
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise InvalidParameterError("batch_size", batch_size, "must be a positive integer")
    nums = [int(k) for k in scenarios]
    if not nums:
        raise InvalidParameterError("scenarios", scenarios, "must not be empty")
    for k in nums:  # refuse unknown scenarios or bad overrides here, before any task or progress bar
        scenario(k, **dict(overrides or {}))
    tasks = []
    for k in nums:
        for i in range(0, len(seed_list), batch_size):
            batch = tuple(seed_list[i:i + batch_size])
            tasks.append(Task(f"scenario{k}-seeds{batch[0]}-{batch[-1]}-{i}", _scenario_batch,
                              (k, batch, dict(overrides or {})), runs=len(batch)))
    return tasks


def _budgets(eps_values: Sequence[float]) -> list[float]:
    """``eps_values`` as a non-empty list of positive finite budgets."""
    try:
        budgets = [real("eps_values", e, lo=0.0, lo_open=True) for e in eps_values]
    except (InvalidParameterError, TypeError) as exc:
        raise InvalidParameterError("eps_values", eps_values, "must be positive finite budgets") from exc
    if not budgets:
        raise InvalidParameterError("eps_values", eps_values, "must be positive finite budgets")
    return budgets


def grid_tasks(
    problem: DistanceProblem,
    n_e_values: Sequence[int] = (1, 2, 4),
    N_e_values: Sequence[int] = (1, 2, 5),
    eps_values: Sequence[float] | None = None,
    *,
    method: str = "exact",
    options: dict[str, Any] | None = None,
) -> list[Task]:
    """One task per ``(n_e, N_e, eps)`` cell (``eps_values`` default: the problem's ``eps``)."""
    if not isinstance(problem, DistanceProblem):
        raise InvalidParameterError("problem", problem, "must be a DistanceProblem")
    eps_list = [problem.eps] if eps_values is None else _budgets(eps_values)
    for n_e in n_e_values:
        for N_e in N_e_values:
            check_class(n_e, N_e)
    discrete = sorted(name for name, entry in METHODS.items() if entry.family == "discrete")
    if method not in discrete:
        raise InvalidParameterError("method", method, f"must be one of {discrete}")
    tasks = []
    for eps in eps_list:
        for N_e in N_e_values:
            for n_e in n_e_values:
                tasks.append(Task(f"grid-n{n_e}-N{N_e}-eps{eps!r}", _grid_cell,
                                  (problem, int(n_e), int(N_e), eps, method, dict(options or {}))))
    return tasks


# -- execution --------------------------------------------------------------------------------
def _distributed() -> Any:
    """Import ``distributed`` (a separate function so tests can simulate its absence)."""
    import distributed

    return distributed


def run_tasks(
    tasks: Sequence[Task],
    *,
    scheduler: str | None = None,
    n_workers: int = 2,
    progress: bool = True,
) -> tuple[list[dict[str, Any]], str]:
    """Run tasks and gather their rows in task order.

    Parameters
    ----------
    tasks : sequence of Task
    scheduler : str, optional
        ``None``: a new local cluster of ``n_workers`` processes (serial when Dask is missing);
        ``"tcp://host:port"``: an existing scheduler; ``"serial"``: this process.
    n_workers : int
        Worker processes of the local cluster (one thread each).
    progress : bool
        A tqdm bar over the runs.

    Returns
    -------
    (list of dict, str)
        The rows, and how they were run (``"serial"``, ``"local:<n>"`` or the address).

    Raises
    ------
    MissingDependencyError
        If a scheduler address is given and Dask is not installed.
    """
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
        raise InvalidParameterError("n_workers", n_workers, "must be a positive integer")
    if scheduler is not None and scheduler != "serial" and not isinstance(scheduler, str):
        raise InvalidParameterError("scheduler", scheduler, "must be an address like tcp://host:8786")
    from tqdm.auto import tqdm

    total = sum(t.runs for t in tasks)
    bar = tqdm(total=total, unit="run", desc="sweep", disable=not progress)
    results: dict[str, list[dict[str, Any]]] = {}
    try:
        dist = None
        if scheduler != "serial":
            try:
                dist = _distributed()
            except ImportError as exc:
                if scheduler is not None:
                    raise MissingDependencyError("distributed", "dask") from exc
        if dist is None:
            how = "serial"
            for task in tasks:
                results[task.key] = task.func(*task.args)
                bar.update(task.runs)
        else:
            how = _run_dask(dist, tasks, scheduler, n_workers, results, bar)
    finally:
        bar.close()
    rows: list[dict[str, Any]] = []
    for task in tasks:
        rows.extend(results[task.key])
    return rows, how


def _run_dask(dist: Any, tasks: Sequence[Task], scheduler: str | None, n_workers: int,
              results: dict[str, list[dict[str, Any]]], bar: Any) -> str:
    cluster = None
    if scheduler is None:
        cluster = dist.LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                    dashboard_address=":0")
        client = dist.Client(cluster)
        how = f"local:{n_workers}"
    else:
        try:
            client = dist.Client(scheduler, timeout="20s")
        except OSError as exc:
            raise InvalidParameterError("scheduler", scheduler, f"cannot be reached ({exc})") from exc
        how = scheduler
    try:
        by_key = {t.key: t for t in tasks}
        futures = [client.submit(t.func, *t.args, key=f"optnav-sweep-{t.key}", pure=False)
                   for t in tasks]
        for future in dist.as_completed(futures):
            key = str(future.key).removeprefix("optnav-sweep-")
            results[key] = future.result()
            bar.update(by_key[key].runs)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return how


# -- output -----------------------------------------------------------------------------------
def write_table(frame: pd.DataFrame, path: str | os.PathLike[str]) -> Path:
    """Write a table atomically: Parquet when ``path`` ends in ``.parquet`` and pyarrow is
    installed, else CSV (the suffix is changed to ``.csv`` if needed).

    Returns
    -------
    Path
        The file written.
    """
    target = Path(path)
    if target.suffix == ".parquet" and importlib.util.find_spec("pyarrow") is not None:
        with atomic_write(target, "wb") as fh:
            frame.to_parquet(fh, index=False)
        return target
    if target.suffix != ".csv":
        target = target.with_suffix(".csv")
    with atomic_write(target) as fh:
        frame.to_csv(fh, index=False)
    return target


def default_table_path(folder: str | os.PathLike[str], kind: str) -> Path:
    """``<folder>/sweep_<kind>.parquet`` if pyarrow is installed, else ``.csv``."""
    suffix = ".parquet" if importlib.util.find_spec("pyarrow") is not None else ".csv"
    return Path(folder) / f"sweep_{kind}{suffix}"


def sweep(
    kind: str = "scenario",
    *,
    scenarios: Sequence[int] = (2, 3),
    seeds: Iterable[int] | int = 100,
    batch_size: int = 25,
    overrides: dict[str, Any] | None = None,
    problem: DistanceProblem | None = None,
    n_e_values: Sequence[int] = (1, 2, 4),
    N_e_values: Sequence[int] = (1, 2, 5),
    eps_values: Sequence[float] | None = None,
    method: str = "exact",
    options: dict[str, Any] | None = None,
    scheduler: str | None = None,
    n_workers: int = 2,
    progress: bool = True,
    out: str | os.PathLike[str] | None = None,
) -> pd.DataFrame:
    """Run a sweep on Dask and gather one tidy table.

    Parameters
    ----------
    kind : {"scenario", "grid"}
        Monte Carlo over seeds of closed-loop scenarios, or a grid of discrete classes and
        budgets.
    scenarios, seeds, batch_size, overrides
        ``kind="scenario"``: see :func:`scenario_tasks`.
    problem, n_e_values, N_e_values, eps_values, method, options
        ``kind="grid"``: see :func:`grid_tasks` (``problem`` default: the paper's window;
        ``options`` are solver options such as ``time_limit``).
    scheduler : str, optional
        ``None`` (a local cluster), ``"tcp://host:8786"`` (an existing scheduler) or
        ``"serial"``.
    n_workers : int
        Local cluster size.
    progress : bool
        Progress bar over the runs.
    out : path, optional
        File (``.parquet`` or ``.csv``) or folder (then ``sweep_<kind>.parquet|csv``) to write.

    Returns
    -------
    DataFrame
        One row per run (scenario) or cell (grid). ``attrs`` holds ``how`` (where it ran),
        ``seconds`` (wall clock) and ``path`` (the file written, if any).
    """
    if kind == "scenario":
        tasks = scenario_tasks(scenarios, seeds, batch_size=batch_size, overrides=overrides)
    elif kind == "grid":
        from optnav.problem import paper_problem

        tasks = grid_tasks(problem if problem is not None else paper_problem(), n_e_values,
                           N_e_values, eps_values, method=method, options=options)
    else:
        raise InvalidParameterError("kind", kind, f"must be one of {SWEEP_KINDS}")
    t0 = time.perf_counter()
    rows, how = run_tasks(tasks, scheduler=scheduler, n_workers=n_workers, progress=progress)
    frame = pd.DataFrame(rows)
    frame.attrs.update(how=how, seconds=time.perf_counter() - t0, tasks=len(tasks))
    if out is not None:
        target = Path(out)
        if target.suffix not in (".parquet", ".csv"):
            target = default_table_path(target, kind)
        frame.attrs["path"] = str(write_table(frame, target))
    return frame
