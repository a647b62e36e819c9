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
serial loop in this process when Dask is not installed (or ``scheduler="serial"``).

Faults: each task is retried ``retries`` times and may be given a ``task_timeout``; a task
that still fails does not stop the others. With ``out``, every finished task's rows are
appended to a journal beside the table (``TABLE.partial.jsonl``) as they arrive, and
``resume=True`` skips the tasks it holds, so a sweep that failed (a task that kills its
workers, a scheduler that lost every worker for ``no_worker_timeout`` seconds) is continued,
not restarted. Rows are gathered in task order, so the table is the same whether it ran
serially, on any cluster, or in several resumed parts.

Output: a ``.csv`` file, or ``.parquet`` with the ``parquet`` extra (pyarrow; never a silent
change of format), published with a ``NAME_manifest.json`` (optnav version, inputs, files) by
:func:`optnav.io.results_folder`. Everything about ``out`` is checked before any task runs.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import logging
import math
import os
import re
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from optnav._validate import integer, real
from optnav.errors import InfeasibleError, InvalidParameterError, MissingDependencyError, OptnavError
from optnav.io import atomic_write, check_output_file, check_output_folder, config_hash, results_folder
from optnav.problem import DistanceProblem
from optnav.simulation.scenarios import scenario
from optnav.solvers.discrete.common import check_class
from optnav.solvers.registry import METHODS, solve

__all__ = [
    "SWEEP_KINDS",
    "TABLE_SUFFIXES",
    "Journal",
    "NoWorkersError",
    "SweepError",
    "Task",
    "TaskTimeoutError",
    "grid_tasks",
    "run_tasks",
    "scenario_tasks",
    "sweep",
    "write_table",
]

_log = logging.getLogger(__name__)

#: The sweep kinds :func:`sweep` accepts.
SWEEP_KINDS = ("scenario", "grid")
#: Table formats :func:`write_table` writes (``.parquet`` needs the ``parquet`` extra).
TABLE_SUFFIXES = (".csv", ".parquet")
#: Seconds without any worker after which a Dask sweep gives up (:class:`NoWorkersError`).
NO_WORKER_TIMEOUT = 60.0


class SweepError(OptnavError):
    """A sweep could not finish every task; the finished rows are kept.

    Attributes
    ----------
    rows : list of dict
        The rows of the tasks that finished, in task order.
    failures : dict
        Task key -> what went wrong.
    journal : str or None
        The journal holding the finished rows (``resume=True`` continues from it).
    """

    def __init__(self, message: str, *, rows: list[dict[str, Any]] | None = None,
                 failures: dict[str, str] | None = None, journal: str | None = None) -> None:
        self.rows = rows or []
        self.failures = failures or {}
        self.journal = journal
        super().__init__(message)


class TaskTimeoutError(SweepError):
    """A task ran longer than its ``task_timeout``."""


class NoWorkersError(SweepError):
    """The Dask scheduler had no worker for ``no_worker_timeout`` seconds."""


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
    seed_list = _seed_list(seeds)
    if not seed_list:
        raise InvalidParameterError("seeds", seeds, "must not be empty")
    if len(set(seed_list)) != len(seed_list) or min(seed_list) < 0:
        raise InvalidParameterError("seeds", seeds, "must be distinct non-negative integers")
    integer("batch_size", batch_size, lo=1, reason="must be a positive integer")
    nums = _int_items("scenarios", scenarios)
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


def _is_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _int_items(name: str, values: Any) -> list[int]:
    """``values`` as a list of integers (no floats, strings or booleans), or a typed error."""
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        raise InvalidParameterError(name, values, "must be a sequence of integers")
    items = list(values)
    bad = [v for v in items if not _is_int(v)]
    if bad:
        raise InvalidParameterError(name, values, f"must hold integers only (got {bad[0]!r})")
    return [int(v) for v in items]


def _seed_list(seeds: Any) -> list[int]:
    """``seeds`` (an int ``n``: ``0..n-1``) as a list of integers."""
    if _is_int(seeds):
        if seeds < 0:
            raise InvalidParameterError("seeds", seeds, "must be >= 0")
        return list(range(int(seeds)))
    return _int_items("seeds", seeds)


def _budgets(eps_values: Sequence[float]) -> list[float]:
    """``eps_values`` as a non-empty list of positive finite budgets."""
    try:
        budgets = [real("eps_values", e, lo=0.0, lo_open=True) for e in eps_values]
    except (InvalidParameterError, TypeError) as exc:
        raise InvalidParameterError("eps_values", eps_values, "must be positive finite budgets") from exc
    if not budgets:
        raise InvalidParameterError("eps_values", eps_values, "must be positive finite budgets")
    return budgets


def _check_options(method: str, options: dict[str, Any] | None) -> dict[str, Any]:
    """The solver ``options`` of a grid, checked before any cell runs.

    Every name must be an option of ``method``, and the work limits must be usable (a
    ``time_limit`` of 0 would turn every cell into an error).
    """
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise InvalidParameterError("options", options, "must be a dict of solver options")
    accepted = METHODS[method].options
    for key, value in options.items():
        if key in ("n_e", "N_e", "eps") or key not in accepted:
            allowed = [k for k in accepted if k not in ("n_e", "N_e")]
            raise InvalidParameterError(f"options.{key}", value, f"is not a grid option of method {method!r}",
                                        context=f"options: {allowed}")
        if key == "time_limit" and value is not None and value != math.inf:
            real("options.time_limit", value, lo=0.0, lo_open=True)
        positive = _is_int(value) and value >= 1
        if key in ("max_labels", "max_candidates") and value is not None and not positive:
            raise InvalidParameterError(f"options.{key}", value, "must be a positive integer")
    return dict(options)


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
    options = _check_options(method, options)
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


def _call_task(func: Callable[..., list[dict[str, Any]]], args: tuple[Any, ...], key: str,
               timeout: float | None) -> list[dict[str, Any]]:
    """``func(*args)``, or :class:`TaskTimeoutError` after ``timeout`` seconds (runs on workers).

    The task runs in a daemon thread that is abandoned on timeout (Python cannot stop a
    thread): the caller gets its answer in time, and a task that never ends costs one thread.
    """
    if timeout is None:
        return func(*args)
    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["rows"] = func(*args)
        except BaseException as exc:  # handed to the caller's thread
            box["error"] = exc

    thread = threading.Thread(target=target, name=f"optnav-sweep-{key}", daemon=True)
    thread.start()
    thread.join(timeout)
    if thread.is_alive():
        raise TaskTimeoutError(f"task {key} ran longer than task_timeout={timeout:g} s")
    if "error" in box:
        raise box["error"]
    return box["rows"]


_ADDRESS = re.compile(r"(?:tcp|tls|inproc|ucx|ws|wss)://[^\s/]+(?:/\S*)?|[\w.\-\[\]:]+:\d+")


def _check_run_options(scheduler: Any, n_workers: Any, retries: Any, task_timeout: Any,
                       no_worker_timeout: Any) -> float | None:
    """Validate the execution options; return ``task_timeout`` as a float (or ``None``)."""
    integer("n_workers", n_workers, lo=1, reason="must be a positive integer")
    if scheduler is not None and scheduler != "serial" and (
        not isinstance(scheduler, str) or not _ADDRESS.fullmatch(scheduler)
    ):
        raise InvalidParameterError("scheduler", scheduler,
                                    "must be 'serial' or a scheduler address like tcp://host:8786")
    if not _is_int(retries) or retries < 0:
        raise InvalidParameterError("retries", retries, "must be a non-negative integer")
    real("no_worker_timeout", no_worker_timeout, lo=0.0, lo_open=True)
    if task_timeout is None or task_timeout == math.inf:
        return None
    return real("task_timeout", task_timeout, lo=0.0, lo_open=True)


class Journal:
    """Rows of finished tasks, appended to a JSON-lines file as each task finishes.

    The first line names the sweep (a hash of its tasks); each further line is one task's
    ``{"key": ..., "rows": [...]}``. A journal of another sweep is refused on resume; a last
    line cut short by a crash is ignored.

    Parameters
    ----------
    path : path
        The journal file.
    fingerprint : str
        Hash of the sweep's tasks.
    resume : bool
        Keep the tasks an existing journal holds; else start a new one.
    """

    def __init__(self, path: str | os.PathLike[str], fingerprint: str, *, resume: bool) -> None:
        self.path = Path(path)
        self.fingerprint = fingerprint
        self.done: dict[str, list[dict[str, Any]]] = {}
        if resume and self.path.is_file():
            self._load()
        mode = "a" if self.done else "w"
        self._fh = self.path.open(mode, encoding="utf-8")  # append-only journal: torn last line ignored
        if not self.done:
            self._line({"journal": "optnav sweep", "fingerprint": fingerprint})

    def _load(self) -> None:
        lines = self.path.read_text(encoding="utf-8").splitlines()
        try:
            header = json.loads(lines[0]) if lines else {}
        except ValueError:
            header = {}
        if header.get("fingerprint") != self.fingerprint:
            raise InvalidParameterError(
                "resume", str(self.path), "is the journal of a different sweep (other tasks or inputs); "
                "remove it or rerun without resume")
        for line in lines[1:]:
            try:
                entry = json.loads(line)
            except ValueError:  # a line cut short by a crash: that task runs again
                continue
            self.done[str(entry["key"])] = list(entry["rows"])

    def _line(self, data: dict[str, Any]) -> None:
        from optnav.io import _json_default

        self._fh.write(json.dumps(data, default=_json_default) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def add(self, key: str, rows: list[dict[str, Any]]) -> None:
        """Record a finished task."""
        self._line({"key": key, "rows": rows})
        self.done[key] = rows

    def close(self, *, remove: bool) -> None:
        """Close the file (and remove it once the table is written)."""
        self._fh.close()
        if remove:
            self.path.unlink(missing_ok=True)


@dataclasses.dataclass
class _Progress:
    """Where finished rows go: the result dict, the journal and the progress bar."""

    results: dict[str, list[dict[str, Any]]]
    failures: dict[str, str]
    journal: Journal | None
    bar: Any

    def finished(self, task: Task, rows: list[dict[str, Any]]) -> None:
        self.results[task.key] = rows
        if self.journal is not None:
            self.journal.add(task.key, rows)
        self.bar.update(task.runs)

    def failed(self, task: Task, exc: BaseException) -> None:
        self.failures[task.key] = f"{type(exc).__name__}: {str(exc)[:300]}"
        _log.warning("sweep task %s failed: %s", task.key, self.failures[task.key])


def run_tasks(
    tasks: Sequence[Task],
    *,
    scheduler: str | None = None,
    n_workers: int = 2,
    progress: bool = True,
    retries: int = 0,
    task_timeout: float | None = None,
    no_worker_timeout: float = NO_WORKER_TIMEOUT,
    journal: Journal | None = None,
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
        A tqdm bar over the runs (only when stderr is a terminal).
    retries : int
        Further attempts of a task that raised (or whose worker died).
    task_timeout : float, optional
        Seconds a task may run before it fails with :class:`TaskTimeoutError`.
    no_worker_timeout : float
        Seconds a Dask scheduler may have no worker before :class:`NoWorkersError`.
    journal : Journal, optional
        Finished tasks are skipped, new ones recorded as they finish.

    Returns
    -------
    (list of dict, str)
        The rows, and how they were run (``"serial"``, ``"local:<n>"`` or the address).

    Raises
    ------
    SweepError
        If some task failed after its retries (the others still ran; their rows are in the
        error and the journal); :class:`NoWorkersError` if the scheduler had no worker.
    MissingDependencyError
        If a scheduler address is given and Dask is not installed.
    """
    timeout = _check_run_options(scheduler, n_workers, retries, task_timeout, no_worker_timeout)
    from tqdm.auto import tqdm

    done = dict(journal.done) if journal is not None else {}
    todo = [t for t in tasks if t.key not in done]
    bar = tqdm(total=sum(t.runs for t in tasks), initial=sum(t.runs for t in tasks if t.key in done),
               unit="run", desc="sweep", disable=not progress or not sys.stderr.isatty())
    state = _Progress(done, {}, journal, bar)
    how = "serial"
    _log.info("%d sweep tasks to run, %d taken from the journal", len(todo), len(tasks) - len(todo))
    try:
        dist = None
        if scheduler != "serial":
            try:
                dist = _distributed()
            except ImportError as exc:
                if scheduler is not None:
                    raise MissingDependencyError("distributed", "dask") from exc
        if dist is None:
            _run_serial(todo, state, retries, timeout)
        else:
            how = _run_dask(dist, todo, scheduler, n_workers, state, retries, timeout,
                            float(no_worker_timeout))
    except SweepError as exc:  # no worker, or the scheduler went away: say what is kept
        kept = f"; the {len(done)} finished tasks are kept in {journal.path}" if journal is not None else ""
        raise type(exc)(f"{exc}{kept}", rows=_ordered(tasks, done), failures=state.failures,
                        journal=_where(journal)) from exc
    finally:
        bar.close()
    if state.failures:
        _raise_failures(tasks, state, journal)
    return _ordered(tasks, done), how


def _ordered(tasks: Sequence[Task], results: dict[str, list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """The rows of the finished tasks, in task order."""
    return [row for t in tasks for row in results.get(t.key, [])]


def _where(journal: Journal | None) -> str | None:
    return None if journal is None else str(journal.path)


def _raise_failures(tasks: Sequence[Task], state: _Progress, journal: Journal | None) -> None:
    """The :class:`SweepError` of a sweep with failed tasks (the finished rows kept)."""
    key, why = next(iter(state.failures.items()))
    kept = (f"the {len(state.results)} finished tasks are kept in {journal.path}; rerun with resume "
            "(--resume) to retry only the failed ones") if journal is not None else \
        "give out= to keep the finished rows in a journal"
    raise SweepError(f"{len(state.failures)} of {len(tasks)} sweep tasks failed (first: {key}: {why}); "
                     f"{kept}", rows=_ordered(tasks, state.results), failures=state.failures,
                     journal=_where(journal))


def _run_serial(tasks: Sequence[Task], state: _Progress, retries: int, timeout: float | None) -> None:
    """Run the tasks in this process, each up to ``1 + retries`` times."""
    for task in tasks:
        for attempt in range(retries + 1):
            try:
                rows = _call_task(task.func, task.args, task.key, timeout)
            except Exception as exc:  # the task's own failure: recorded, the others still run
                if attempt == retries:
                    state.failed(task, exc)
            else:
                state.finished(task, rows)
                break


def _connect(dist: Any, scheduler: str | None, n_workers: int) -> tuple[Any, Any, str]:
    """A client of a new local cluster or of ``scheduler``: ``(client, cluster, how)``."""
    if scheduler is None:
        cluster = dist.LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                    dashboard_address=":0")
        return dist.Client(cluster), cluster, f"local:{n_workers}"
    try:
        client = dist.Client(scheduler, timeout="20s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise InvalidParameterError("scheduler", scheduler, f"cannot be reached ({exc})") from exc
    return client, None, scheduler


def _run_dask(dist: Any, tasks: Sequence[Task], scheduler: str | None, n_workers: int, state: _Progress,
              retries: int, timeout: float | None, no_worker_timeout: float) -> str:
    """Run the tasks on Dask, recording each as it finishes; watch for a scheduler without workers."""
    client, cluster, how = _connect(dist, scheduler, n_workers)
    try:
        by_key = {f"optnav-sweep-{t.key}": t for t in tasks}
        pending = {client.submit(_call_task, t.func, t.args, t.key, timeout, key=k, pure=False,
                                 retries=retries) for k, t in by_key.items()}
        idle_since: float | None = None
        while pending:
            try:
                finished, pending = dist.wait(pending, timeout=min(1.0, no_worker_timeout),
                                              return_when="FIRST_COMPLETED")
            except TimeoutError:
                finished = set()
            except Exception as exc:  # the connection to the scheduler broke
                raise SweepError(f"lost the Dask scheduler {how} ({type(exc).__name__}: {exc})") from exc
            for future in finished:
                _collect(future, by_key[str(future.key)], state)
            idle_since = _check_workers(client, idle_since, no_worker_timeout, how)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return how


def _collect(future: Any, task: Task, state: _Progress) -> None:
    """Record one finished Dask future (its rows, or its error: a task error, KilledWorker)."""
    if future.status == "finished":
        state.finished(task, future.result())
        return
    try:
        exc = future.exception()
    except Exception as err:  # cancelled futures raise instead of returning their error
        exc = err
    state.failed(task, exc if isinstance(exc, BaseException) else RuntimeError(future.status))


def _check_workers(client: Any, idle_since: float | None, limit: float, how: str) -> float | None:
    """``None`` while the scheduler has workers; raise :class:`NoWorkersError` after ``limit`` s."""
    try:
        workers = client.nthreads()
    except Exception as exc:  # the scheduler itself went away
        raise SweepError(f"lost the Dask scheduler {how} ({type(exc).__name__}: {exc})") from exc
    if workers:
        return None
    now = time.monotonic()
    if idle_since is None:
        return now
    if now - idle_since >= limit:
        raise NoWorkersError(f"the Dask scheduler {how} has had no worker for {limit:g} s "
                             "(no_worker_timeout); start workers, or rerun with resume")
    return idle_since


# -- output -----------------------------------------------------------------------------------
def _require_parquet() -> None:
    """:class:`MissingDependencyError` naming the ``parquet`` extra when pyarrow is missing."""
    if importlib.util.find_spec("pyarrow") is None:
        raise MissingDependencyError("pyarrow", "parquet")


def write_table(frame: pd.DataFrame, path: str | os.PathLike[str]) -> Path:
    """Write a table atomically, as CSV (``.csv``) or Parquet (``.parquet``).

    Returns
    -------
    Path
        The file written (``path``).

    Raises
    ------
    InvalidParameterError
        For another suffix.
    MissingDependencyError
        For ``.parquet`` without pyarrow (``pip install 'optnav[parquet]'``): the format is
        never changed silently.
    """
    target = check_output_file(path, "path", suffixes=TABLE_SUFFIXES)
    if target.suffix == ".parquet":
        _require_parquet()
        with atomic_write(target, "wb") as fh:
            frame.to_parquet(fh, index=False)
        return target
    with atomic_write(target) as fh:
        frame.to_csv(fh, index=False)
    return target


def default_table_path(folder: str | os.PathLike[str], kind: str) -> Path:
    """``<folder>/sweep_<kind>.csv`` (Parquet only when asked for by name)."""
    return Path(folder) / f"sweep_{kind}.csv"


def _table_target(out: str | os.PathLike[str], kind: str) -> Path:
    """The table file ``out`` names (a file, or a folder), checked before any task runs."""
    target = Path(out)
    if target.suffix not in TABLE_SUFFIXES:
        check_output_folder(target, "out")
        target = default_table_path(target, kind)
    check_output_file(target, "out", suffixes=TABLE_SUFFIXES)
    from optnav.io import safe_name

    safe_name(target.stem, "out")
    if target.suffix == ".parquet":
        _require_parquet()
    return target


def _tasks(kind: str, scenarios: Sequence[int], seeds: Iterable[int] | int, batch_size: int,
           overrides: dict[str, Any] | None, problem: DistanceProblem | None, n_e_values: Sequence[int],
           N_e_values: Sequence[int], eps_values: Sequence[float] | None, method: str,
           options: dict[str, Any] | None) -> list[Task]:
    """The tasks of a sweep of ``kind``."""
    if kind == "scenario":
        return scenario_tasks(scenarios, seeds, batch_size=batch_size, overrides=overrides)
    if kind == "grid":
        from optnav.problem import paper_problem

        return grid_tasks(problem if problem is not None else paper_problem(), n_e_values,
                          N_e_values, eps_values, method=method, options=options)
    raise InvalidParameterError("kind", kind, f"must be one of {SWEEP_KINDS}")


def _fingerprint(kind: str, tasks: Sequence[Task]) -> str:
    """A hash of the tasks (keys and arguments): a resumed journal must match it."""
    return config_hash({"kind": kind, "tasks": [(t.key, t.func.__name__, repr(t.args)) for t in tasks]})


def _all_failed(kind: str, frame: pd.DataFrame) -> None:
    """A grid whose every cell is an error is a failure, not a table."""
    if kind == "grid" and len(frame) and (frame["status"] == "error").all():
        raise SweepError(f"every one of the {len(frame)} grid cells failed: {frame['message'].iloc[0]}")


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
    resume: bool = False,
    retries: int = 0,
    task_timeout: float | None = None,
    no_worker_timeout: float = NO_WORKER_TIMEOUT,
    inputs: dict[str, Any] | None = None,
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
        Progress bar over the runs (only when stderr is a terminal).
    out : path, optional
        File (``.csv``, or ``.parquet`` with the ``parquet`` extra) or folder (then
        ``sweep_<kind>.csv``) to write, with its ``NAME_manifest.json``; checked first.
    resume : bool
        Skip the tasks the journal of ``out`` holds (from an earlier run that failed).
    retries, task_timeout, no_worker_timeout
        Fault handling: see :func:`run_tasks`.
    inputs : dict, optional
        What to record as the sweep's inputs in the manifest (the CLI gives its arguments).

    Returns
    -------
    DataFrame
        One row per run (scenario) or cell (grid). ``attrs`` holds ``how`` (where it ran),
        ``seconds`` (wall clock), ``tasks``, ``resumed`` (tasks taken from the journal) and
        ``path`` (the file written, if any).

    Raises
    ------
    SweepError
        If tasks failed (finished rows kept in the journal), or every grid cell is an error.
    """
    target = _table_target(out, kind) if out is not None else None
    if resume and target is None:
        raise InvalidParameterError("resume", resume, "needs out= (the journal lives beside the table)")
    tasks = _tasks(kind, scenarios, seeds, batch_size, overrides, problem, n_e_values, N_e_values,
                   eps_values, method, options)
    _check_run_options(scheduler, n_workers, retries, task_timeout, no_worker_timeout)
    t0 = time.perf_counter()
    if target is None:
        rows, how = run_tasks(tasks, scheduler=scheduler, n_workers=n_workers, progress=progress,
                              retries=retries, task_timeout=task_timeout, no_worker_timeout=no_worker_timeout)
        frame = _frame(rows, how, t0, len(tasks), 0)
        _all_failed(kind, frame)
        return frame
    record = {"command": "sweep", "kind": kind, **(inputs or {}), "fingerprint": _fingerprint(kind, tasks)}
    with results_folder(target.parent, name=target.stem, inputs=record, what="out") as staged:
        journal = Journal(target.with_name(target.name + ".partial.jsonl"), record["fingerprint"],
                          resume=resume)
        resumed = len(journal.done)
        try:
            rows, how = run_tasks(tasks, scheduler=scheduler, n_workers=n_workers, progress=progress,
                                  retries=retries, task_timeout=task_timeout,
                                  no_worker_timeout=no_worker_timeout, journal=journal)
        finally:
            journal.close(remove=False)
        frame = _frame(rows, how, t0, len(tasks), resumed)
        _all_failed(kind, frame)
        write_table(frame, staged.path / target.name)
    journal.close(remove=True)
    frame.attrs["path"] = str(target)
    return frame


def _frame(rows: list[dict[str, Any]], how: str, t0: float, tasks: int, resumed: int) -> pd.DataFrame:
    """The table of ``rows`` with its ``attrs``."""
    frame = pd.DataFrame(rows)
    frame.attrs.update(how=how, seconds=time.perf_counter() - t0, tasks=tasks, resumed=resumed)
    return frame
