"""The wide fuzz (issue 12): every scale, every model kind, deadlines, unit changes, hard kills.

Each case (:func:`benchmarks.fuzz_wide_cases.wide_case`) runs in a worker **process** through
every method of one solver family. Before each solver call the worker tells the parent which
stage starts and how long it may take (:func:`kill_after`: ``1.1 time_limit + 1 s`` plus
:data:`HANG_MARGIN`); the parent kills a worker whose CPU time in that stage passes it
(``SIGKILL``: a hang in compiled code cannot block the campaign) and records ``timeout`` (a
hang), or whose wall clock passes :data:`WALL_FACTOR` times it with less CPU (``timeout_load``:
the shared machine's load), then starts a new worker and goes on. Results are appended to a
JSONL journal as they finish (one line a case), so ``--resume`` continues a stopped run; the summary
(``fuzz_wide_<family>_seed<S>.csv/.json/.png``) is rebuilt from the journal.

Per solver call: the method's ``time_limit`` (:data:`TIME_LIMITS`, where the method takes one),
wall-clock and CPU seconds and their ratio to the limit; ``deadline_overrun`` when the wall
clock exceeds ``1.1 time_limit + 1 s`` and the CPU time does too, ``deadline_overrun_load`` when
only the wall clock does (the machine's load). A case may carry a unit-changed copy
(:data:`benchmarks.fuzz_wide_cases.UNIT_CHANGES`): the same method on the copy must give the same
outcome class (plan, or the same error class), overlapping certified brackets ``[value,
upper_bound]`` (relative :data:`UNIT_RTOL`), equal optima when both are ``optimal`` in a discrete
class, and the same status unless a deadline was reached; ``unit_disagreement`` otherwise.

Usage: ``python -m benchmarks.fuzz_wide --family discrete|continuous [--cases N] [--seed S]
[--workers 1|2] [--resume] [--out DIR]`` (also ``python -m benchmarks.fuzz --wide``).
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import multiprocessing as mp
import os
import signal
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Iterable
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

import numpy as np

import optnav
from benchmarks.fuzz import _feasible_witness as feasible_witness
from benchmarks.fuzz_wide_cases import UNIT_CHANGES, build_problem, reproducer, unit_copy, wide_case
from optnav.errors import InfeasibleError, OptnavError

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "fuzz_wide"
#: ``time_limit`` (seconds) per method; a method that takes one and is not listed gets DEFAULT_LIMIT.
TIME_LIMITS = {"continuous": 2.0, "exact": 5.0}
DEFAULT_LIMIT = 5.0
#: Allowed overrun of a deadline: 10 % + 1 s (issue 12).
OVERRUN = (1.10, 1.0)
#: Seconds past the allowed overrun before a call is killed as a hang.
HANG_MARGIN = 10.0
#: Kill time (s) of a call to a method without a time_limit, of building, of checking a plan.
NO_LIMIT_KILL, BUILD_KILL, CHECK_KILL = 30.0, 30.0, 60.0
#: Kill time (s) of a new worker's warm-up (imports, JIT caches).
WARMUP_KILL = 180.0
#: A call is killed as a hang when its CPU time passes its kill time (Linux: /proc), or its wall
#: clock passes WALL_FACTOR times it (``timeout_load``: the machine's load, not the solver).
WALL_FACTOR = 4.0
#: Seconds between the parent's looks at its workers' CPU times.
POLL = 0.25
#: Relative tolerances of a unit-changed copy: continuous bracket overlap, discrete optima.
UNIT_RTOL = {"continuous": 1e-6, "discrete": 1e-9}
#: Probability that a case also runs a unit-changed copy.
UNIT_RATE = 0.3
#: Complete search's candidate cap (ProblemTooLargeError past it).
BRUTE_MAX = 200_000
#: The issue's defect categories and the outcomes each counts.
CATEGORIES: dict[str, tuple[str, ...]] = {
    "untyped_errors": ("untyped_error",),
    "verification_errors": ("typed_error:VerificationError", "violation"),
    "inconsistent_infeasibility": ("infeasible_inconsistent",),
    "deadline_overruns": ("deadline_overrun",),
    "deadline_overruns_wall_clock_only": ("deadline_overrun_load",),
    "hangs": ("timeout",),
    "hangs_wall_clock_only": ("timeout_load",),
    "crashes": ("crash",),
    "disagreements": ("disagreement",),
    "unit_disagreements": ("unit_disagreement",),
}

Send = Callable[[tuple[Any, ...]], None]


def category(outcome: str) -> str | None:
    """The defect category of an outcome (``None``: not a defect)."""
    for name, outcomes in CATEGORIES.items():
        if outcome in outcomes or outcome.split(":")[0] in outcomes:
            return name
    return None


def methods_of(family: str) -> list[str]:
    """Registered methods of ``family`` ("discrete" or "continuous")."""
    return [m for m, e in optnav.METHODS.items() if e.family == family]


def options_for(method: str, case: dict[str, Any]) -> dict[str, Any]:
    """Solver options of ``method`` on ``case``: class, time limit, caps (from the registry)."""
    entry = optnav.METHODS[method]
    options: dict[str, Any] = {}
    if entry.family == "discrete":
        options.update(n_e=case["n_e"], N_e=case["N_e"])
    else:
        options["tol"] = 1e-4
    if "time_limit" in entry.options:
        options["time_limit"] = TIME_LIMITS.get(method, DEFAULT_LIMIT)
    if "max_candidates" in entry.options:
        options["max_candidates"] = BRUTE_MAX
    return options


def kill_after(options: dict[str, Any]) -> float:
    """Seconds after which a call with ``options`` is killed as a hang."""
    limit = options.get("time_limit")
    if limit is None:
        return NO_LIMIT_KILL
    return OVERRUN[0] * limit + OVERRUN[1] + HANG_MARGIN


def overrun(rec: dict[str, Any]) -> dict[str, Any] | None:
    """A ``deadline_overrun`` record when a timed call took longer than 1.1 time_limit + 1 s."""
    limit = rec.get("time_limit")
    if limit is None or "seconds" not in rec:
        return None
    allowed = OVERRUN[0] * limit + OVERRUN[1]
    if rec["seconds"] <= allowed:
        return None
    cpu = rec.get("cpu_seconds", math.nan)
    outcome = "deadline_overrun" if cpu > allowed else "deadline_overrun_load"
    return {"stage": rec["stage"], "outcome": outcome,
            "detail": f"{rec['seconds']:.2f} s wall, {cpu:.2f} s CPU with time_limit={limit:g} s",
            "seconds": rec["seconds"], "cpu_seconds": cpu, "time_limit": limit}


# -- one case, in the worker ----------------------------------------------------------------------
def _brief(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)[-1:]
    where = f" at {Path(tb[0].filename).name}:{tb[0].lineno}" if tb else ""
    return f"{type(exc).__name__}: {str(exc)[:300]}{where}"


def _timed_solve(
    problem: Any, method: str, options: dict[str, Any], stage: str, send: Send
) -> tuple[Any, dict[str, Any]]:
    """One solver call, announced to the parent; ``(plan or exception, timing record)``."""
    send(("start", stage, kill_after(options), options.get("time_limit")))
    t0, c0 = time.perf_counter(), time.process_time()
    result: Any
    try:
        result = optnav.solve(problem, method=method, **options)
    except Exception as exc:  # classified by the caller
        result = exc
    limit = options.get("time_limit")
    seconds = time.perf_counter() - t0
    cpu = time.process_time() - c0
    timing: dict[str, Any] = {"seconds": seconds, "cpu_seconds": cpu, "time_limit": limit}
    if limit:
        timing["ratio"] = seconds / float(limit)
    return result, timing


def _classify(problem: Any, method: str, options: dict[str, Any], result: Any, stage: str,
              send: Send) -> dict[str, Any]:
    """The outcome of one call: plan (verified), typed or untyped error, violation, inconsistency."""
    rec: dict[str, Any] = {"stage": stage}
    if isinstance(result, InfeasibleError):
        rec.update(outcome="typed_error:InfeasibleError", detail=str(result)[:200], min_risk=result.min_risk)
        send(("start", f"{stage}:check", CHECK_KILL))
        witness = feasible_witness(problem)
        if not result.min_risk > problem.eps * (1 - 1e-9):
            rec["outcome"] = "infeasible_inconsistent"
        elif witness:
            detail = f"{witness}; the solver said: {result}"[:300]
            rec.update(outcome="infeasible_inconsistent", detail=detail)
        elif math.isfinite(result.min_risk) and optnav.METHODS[method].family == "discrete":
            relaxed, _ = _timed_solve(problem.replace(eps=result.min_risk * (1 + 1e-9) + 1e-300), method,
                                      options, f"{stage}:recheck", send)
            if isinstance(relaxed, (InfeasibleError, optnav.VerificationError)):
                rec.update(outcome="infeasible_inconsistent",
                           detail=f"re-solve at min_risk={result.min_risk!r}: {relaxed}"[:300])
        return rec
    if isinstance(result, OptnavError):
        return {**rec, "outcome": f"typed_error:{type(result).__name__}", "detail": str(result)[:200]}
    if isinstance(result, Exception):
        return {**rec, "outcome": f"untyped_error:{type(result).__name__}", "detail": _brief(result)}
    send(("start", f"{stage}:check", CHECK_KILL))
    rec.update(status=str(result.status), value=float(result.value), upper_bound=float(result.upper_bound))
    try:
        result.verify()
        ev = result.evaluate()
        ok = ev.feasible and result.risk <= problem.eps * (1 + 1e-9) + 1e-300
        rec["outcome"] = "plan" if ok else "violation"
        if not ok:
            rec["detail"] = f"feasible={ev.feasible}, risk {result.risk!r} vs eps {problem.eps!r}"
    except OptnavError as exc:
        rec.update(outcome="violation", detail=str(exc)[:300])
    except Exception as exc:
        rec.update(outcome=f"untyped_error:{type(exc).__name__}", detail=_brief(exc))
    return rec


def run_method(problem: Any, method: str, case: dict[str, Any], send: Send, stage: str | None = None
               ) -> tuple[dict[str, Any], Any]:
    """One method on one problem: its record (outcome and timing) and the raw result."""
    options = options_for(method, case)
    stage = stage or method
    result, timing = _timed_solve(problem, method, options, stage, send)
    rec = {**_classify(problem, method, options, result, stage, send), **timing}
    return rec, result


def _bracket(rec: dict[str, Any]) -> tuple[float, float] | None:
    if rec.get("outcome") != "plan" or rec.get("status") not in ("optimal", "bracketed"):
        return None
    return rec["value"], rec["upper_bound"]


def compare_units(base: dict[str, Any], copy: dict[str, Any], family: str, s: float = 1.0) -> dict[str, Any]:
    """``unit_ok`` or ``unit_disagreement`` (or ``unit_skipped``) of a copy against its base.

    ``s`` is the copy's time factor: an InfeasibleError's ``min_risk`` scales with it.
    """
    stage = copy["stage"]
    out = {"stage": stage, "outcome": "unit_ok"}
    kind_a, kind_b = base["outcome"].split(":")[0], copy["outcome"].split(":")[0]
    if "timeout" in (kind_a, kind_b) or category(base["outcome"]) or category(copy["outcome"]):
        return {**out, "outcome": "unit_skipped", "detail": "a defect of its own"}
    late = [r for r in (base, copy) if r.get("time_limit") and r.get("seconds", 0) >= 0.8 * r["time_limit"]]
    what = f"{base['outcome']} {base.get('status', '')} vs {copy['outcome']} {copy.get('status', '')}"
    if base["outcome"] != copy["outcome"]:
        if late and "typed_error:TimeLimitError" in (base["outcome"], copy["outcome"]):
            return {**out, "outcome": "unit_skipped", "detail": f"deadline: {what}"}
        return {**out, "outcome": "unit_disagreement", "detail": what}
    ra, rb = base.get("min_risk"), copy.get("min_risk")
    if ra is not None and rb is not None and math.isfinite(ra) and math.isfinite(rb):
        if abs(rb - s * ra) > UNIT_RTOL[family] * max(abs(rb), abs(s * ra)):
            return {**out, "outcome": "unit_disagreement",
                    "detail": f"min_risk {ra!r} vs {rb!r} in the copy (time factor {s:g})"}
    a, b = _bracket(base), _bracket(copy)
    if a is None or b is None:
        return out
    tol = UNIT_RTOL[family] * max(1.0, abs(a[0]), abs(b[0]))
    detail = f"base [{a[0]!r}, {a[1]!r}] {base['status']}, copy [{b[0]!r}, {b[1]!r}] {copy['status']}"
    if a[0] > b[1] + tol or b[0] > a[1] + tol:
        return {**out, "outcome": "unit_disagreement", "detail": f"brackets apart: {detail}"}
    both_optimal = base["status"] == copy["status"] == "optimal"
    if family == "discrete" and both_optimal and abs(a[0] - b[0]) > tol:
        return {**out, "outcome": "unit_disagreement", "detail": f"optima differ: {detail}"}
    if base["status"] != copy["status"] and not late:
        return {**out, "outcome": "unit_disagreement", "detail": f"status differs: {detail}"}
    return out


def run_case(case: dict[str, Any], methods: list[str], send: Send) -> list[dict[str, Any]]:
    """Every method of ``methods`` on ``case`` (and its unit copy, if drawn), classified."""
    family = optnav.METHODS[methods[0]].family
    send(("start", "build", BUILD_KILL))
    try:
        problem = build_problem(case)
    except OptnavError as exc:
        return [{"stage": "build", "outcome": f"typed_error:{type(exc).__name__}", "detail": str(exc)[:200]}]
    except Exception as exc:
        return [{"stage": "build", "outcome": f"untyped_error:{type(exc).__name__}", "detail": _brief(exc)}]
    rng = np.random.default_rng([case["seed"], case["index"], 1])
    units = UNIT_CHANGES[int(rng.integers(len(UNIT_CHANGES)))] if rng.random() < UNIT_RATE else None
    out: list[dict[str, Any]] = []
    plans: dict[str, Any] = {}
    for method in methods:
        rec, result = run_method(problem, method, case, send)
        out.append(rec)
        late = overrun(rec)
        if late is not None:
            out.append(late)
        if rec["outcome"] == "plan":
            plans[method] = result
        if units is not None:
            out.extend(_unit_records(case, method, rec, units, family, send))
        send(("partial", out))  # kept by the parent if a later stage hangs
    from benchmarks.fuzz import _cross_check

    out.extend(_cross_check(plans))
    return out


def _unit_records(case: dict[str, Any], method: str, base: dict[str, Any], units: tuple[str, float, float],
                  family: str, send: Send) -> list[dict[str, Any]]:
    """The unit-changed copy of ``case`` through ``method``: its own record and the comparison."""
    copy = unit_copy(case, *units)
    stage = f"{method}@{units[0]}"
    send(("start", f"{stage}:build", BUILD_KILL))
    try:
        problem = build_problem(copy)
    except Exception as exc:
        rec = {"stage": stage, "outcome": f"typed_error:{type(exc).__name__}" if isinstance(exc, OptnavError)
               else f"untyped_error:{type(exc).__name__}", "detail": _brief(exc)}
        return [rec, compare_units(base, rec, family, units[2])]
    rec, _ = run_method(problem, method, copy, send, stage)
    late = overrun(rec)
    return [rec, *([late] if late else []), compare_units(base, rec, family, units[2])]


# -- workers ---------------------------------------------------------------------------------------
CaseFn = Callable[[dict[str, Any], list[str], Send], list[dict[str, Any]]]


def _warm_up(methods: list[str]) -> None:
    """One small solve per method (JIT caches, lazy imports), outside any measurement."""
    problem = optnav.paper_problem(N=20)
    for method in methods:
        with_class = {"n_e": 2, "N_e": 2} if optnav.METHODS[method].family == "discrete" else {}
        try:
            optnav.solve(problem, method=method, **with_class)
        except OptnavError:
            pass


def _die_with_parent() -> None:
    """Linux: the kernel kills this worker when its parent dies (no orphaned solves)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _worker(conn: Connection, methods: list[str], case_fn: CaseFn, warm: bool) -> None:
    """Worker loop: receive a case, run it, send progress and the records; ``None`` ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides
    _die_with_parent()
    warnings.simplefilter("ignore")
    if warm:
        _warm_up(methods)
    conn.send(("ready",))
    while True:
        case = conn.recv()
        if case is None:
            return
        try:
            records = case_fn(case, methods, conn.send)
        except Exception as exc:  # the harness's own failure, recorded as a defect
            records = [{"stage": "harness", "outcome": f"untyped_error:{type(exc).__name__}",
                        "detail": _brief(exc)}]
        conn.send(("done", records))


class Worker:
    """A worker process, the case it runs, the stage it is in and when it is killed."""

    def __init__(self, methods: list[str], case_fn: CaseFn, warm: bool) -> None:
        ctx = mp.get_context("fork")
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker, args=(child, methods, case_fn, warm), daemon=True)
        self.proc.start()
        child.close()
        self.case: dict[str, Any] | None = None
        self.records: list[dict[str, Any]] = []
        self.ready = False
        self.limit: float | None = None
        self.arm("warm-up", WARMUP_KILL)

    def arm(self, stage: str, kill: float, limit: float | None = None) -> None:
        """``stage`` starts now and may take ``kill`` seconds of CPU (WALL_FACTOR times in wall clock).

        ``limit`` is the stage's own ``time_limit`` (s), if it has one.
        """
        self.stage, self.kill_s, self.limit = stage, kill, limit
        self.started, self.cpu0 = time.perf_counter(), _proc_cpu(self.proc.pid)
        self.deadline = self.started + kill * (WALL_FACTOR if math.isfinite(self.cpu0) else 1.0)

    def cpu(self) -> float:
        """CPU seconds of the current stage so far (NaN where /proc is absent)."""
        return _proc_cpu(self.proc.pid) - self.cpu0

    def overdue(self, now: float) -> str | None:
        """``timeout`` (CPU past the kill time), ``timeout_load`` (wall clock only) or ``None``."""
        if self.case is None and self.ready:
            return None
        if self.cpu() > self.kill_s:
            return "timeout"
        return ("timeout_load" if math.isfinite(self.cpu0) else "timeout") if now > self.deadline else None

    def give(self, case: dict[str, Any]) -> None:
        self.case, self.records, self.ready = case, [], False
        self.arm("queued", BUILD_KILL)
        self.conn.send(case)

    def kill(self) -> None:
        if self.proc.is_alive():
            os.kill(self.proc.pid, signal.SIGKILL)  # type: ignore[arg-type]
        self.proc.join(5.0)
        self.conn.close()

    def stop(self) -> None:
        try:
            self.conn.send(None)
        except OSError:
            pass
        self.proc.join(5.0)
        if self.proc.is_alive():
            self.kill()


def _proc_cpu(pid: int | None) -> float:
    """CPU seconds (user + system, all threads) of process ``pid`` from /proc; NaN elsewhere."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return math.nan


def _handle(w: Worker, msg: tuple[Any, ...]) -> list[dict[str, Any]] | None:
    """Update ``w`` from one message; the finished case's records on ``done``."""
    if msg[0] == "ready":
        w.ready = True
    elif msg[0] == "start":
        w.arm(msg[1], float(msg[2]), msg[3] if len(msg) > 3 else None)
    elif msg[0] == "partial":
        w.records = list(msg[1])
    elif msg[0] == "done":
        w.ready = True
        return list(msg[1])
    return None


def execute(cases: Iterable[dict[str, Any]], methods: list[str], *, workers: int = 1,
            case_fn: CaseFn = run_case, warm: bool = True,
            on_result: Callable[[dict[str, Any], list[dict[str, Any]]], None]) -> None:
    """Run ``cases`` in ``workers`` processes; ``on_result(case, records)`` as each finishes.

    A worker that outlives its stage's kill time is killed (``timeout`` record for that stage,
    after the records it had finished), one that dies is recorded as ``crash``; either way a
    new worker takes the next case.
    """
    todo = iter(cases)
    pool = [Worker(methods, case_fn, warm) for _ in range(max(1, workers))]
    exhausted = False
    try:
        while True:
            for w in pool:
                if w.ready and w.case is None and not exhausted:
                    nxt = next(todo, None)
                    if nxt is None:
                        exhausted = True
                    else:
                        w.give(nxt)
            busy = [w for w in pool if w.case is not None or not w.ready]
            if exhausted and not [w for w in pool if w.case is not None]:
                return
            if not busy:
                continue
            timeout = max(0.0, min(POLL, min(w.deadline for w in busy) - time.perf_counter()))
            for conn in wait([w.conn for w in busy], timeout=timeout):
                w = next(w for w in pool if w.conn is conn)
                try:
                    msg = w.conn.recv()
                except (EOFError, OSError):
                    _replace(pool, w, methods, case_fn, warm, on_result, "crash")
                    continue
                records = _handle(w, msg)
                if records is not None and w.case is not None:
                    case, w.case = w.case, None
                    on_result(case, records)
            now = time.perf_counter()
            for w in list(pool):
                late = w.overdue(now)
                if late is not None:
                    _replace(pool, w, methods, case_fn, warm, on_result, late)
    finally:
        for w in pool:
            w.stop()


def _replace(pool: list[Worker], w: Worker, methods: list[str], case_fn: CaseFn, warm: bool,
             on_result: Callable[[dict[str, Any], list[dict[str, Any]]], None], outcome: str) -> None:
    """Kill ``w``, record its case's ``outcome`` at the stage it was in, start a new worker."""
    seconds, cpu = time.perf_counter() - w.started, w.cpu()
    w.kill()
    if w.case is not None:
        rec = {"stage": w.stage.split(":")[0] if outcome == "crash" else w.stage,
               "outcome": outcome, "seconds": seconds, "cpu_seconds": cpu, "time_limit": w.limit,
               "detail": f"{outcome} in stage {w.stage!r} after {seconds:.1f} s wall, "
                         f"{cpu:.1f} s CPU (kill at {w.kill_s:g} s CPU)"}
        late = overrun(rec) if outcome == "timeout_load" else None  # CPU past the allowed overrun?
        cpu_late = [late] if late is not None and late["outcome"] == "deadline_overrun" else []
        on_result(w.case, [*w.records, rec, *cpu_late])
    elif outcome != "crash":
        raise RuntimeError(f"a worker did not start within {WARMUP_KILL:g} s")
    pool[pool.index(w)] = Worker(methods, case_fn, warm)


# -- the campaign: journal, resume, summary ---------------------------------------------------------
def journal_path(out: Path, family: str, seed: int) -> Path:
    return Path(out) / f"journal_{family}_seed{seed}.jsonl"


def read_journal(path: Path) -> dict[int, dict[str, Any]]:
    """The finished cases of a journal by index (a torn last line is ignored)."""
    done: dict[int, dict[str, Any]] = {}
    if not path.exists():
        return done
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            try:
                entry = json.loads(line)
            except json.JSONDecodeError:
                continue
            done[int(entry["index"])] = entry
    return done


def _entry(case: dict[str, Any], records: list[dict[str, Any]]) -> dict[str, Any]:
    """One journal line: the case's index and records (and the case itself when it has a defect)."""
    from benchmarks import json_clean

    entry: dict[str, Any] = {"index": case["index"], "records": records}
    if any(category(r["outcome"]) for r in records):
        entry["case"] = case
    return json_clean(entry)


def campaign(family: str, cases: int, *, seed: int = 0, out: Path = DEFAULT_OUT, workers: int = 1,
             resume: bool = False, progress: bool = False, case_fn: CaseFn = run_case, warm: bool = True,
             journal: Path | None = None) -> dict[str, Any]:
    """Cases ``0 .. cases-1`` of campaign ``seed`` through the methods of ``family``.

    Parameters
    ----------
    family : {"discrete", "continuous"}
    cases : int
        Number of cases (indices ``0 .. cases-1``).
    seed : int
        Campaign seed (case ``i`` is ``wide_case(seed, i)``).
    out : Path
        Results folder (journal ``journal_<family>_seed<S>.jsonl`` and the summary files).
    workers : int
        Worker processes (1 or 2 on a shared machine).
    resume : bool
        Keep the journal's finished cases and run only the others (else the journal restarts).
    progress : bool
        Print a line every 100 cases.
    case_fn : callable
        ``case_fn(case, methods, send) -> records`` run in the worker (tests replace it).
    warm : bool
        Warm each new worker up (one small solve per method) before it takes cases.
    journal : Path, optional
        The journal file (default from ``out``, ``family`` and ``seed``).

    Returns
    -------
    dict
        :func:`summarise` of the journal.
    """
    methods = methods_of(family)
    if not methods:
        raise optnav.InvalidParameterError("family", family, "has no registered methods")
    path = journal or journal_path(out, family, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    done = read_journal(path) if resume else {}
    if not resume and path.exists():
        path.unlink()
    if warm:  # in the parent too: workers fork with the package imported and compiled
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _warm_up(methods)
    todo = (wide_case(seed, i) for i in range(cases) if i not in done)
    count, t0 = [len(done)], time.perf_counter()
    with open(path, "a", encoding="utf-8") as fh:
        def on_result(case: dict[str, Any], records: list[dict[str, Any]]) -> None:
            fh.write(json.dumps(_entry(case, records)) + "\n")
            fh.flush()
            count[0] += 1
            if progress and count[0] % 100 == 0:
                print(f"{family}: {count[0]}/{cases} cases, {time.perf_counter() - t0:.0f} s", flush=True)

        execute(todo, methods, workers=workers, case_fn=case_fn, warm=warm, on_result=on_result)
    return summarise(read_journal(path), family=family, seed=seed, methods=methods)


def summarise(
    done: dict[int, dict[str, Any]], *, family: str, seed: int, methods: list[str]
) -> dict[str, Any]:
    """Counts per ``method:outcome`` and per defect category (solver calls, unit copies included),
    the cases with each category, deadline ratios, examples (5 a category)."""
    counts: collections.Counter[str] = collections.Counter()
    examples: dict[str, list[dict[str, Any]]] = collections.defaultdict(list)
    ratios: dict[str, list[float]] = collections.defaultdict(list)
    cases_with: dict[str, set[int]] = collections.defaultdict(set)
    for index in sorted(done):
        for rec in done[index]["records"]:
            method = rec["stage"].split(":")[0]
            method = method.split("@")[0] + ("@units" if "@" in method else "")  # a unit copy's calls
            counts[f"{method}:{rec['outcome']}"] += 1
            if rec.get("ratio") is not None and not rec["outcome"].startswith("deadline_overrun"):
                ratios[rec["stage"].split("@")[0]].append(float(rec["ratio"]))
            name = category(rec["outcome"])
            if name is not None:
                cases_with[name].add(index)
            if name is not None and len(examples[name]) < 5:
                examples[name].append({**rec, "case_index": index, "case": done[index].get("case")})
    categories = {name: 0 for name in CATEGORIES}
    for key, n in counts.items():
        name = category(key.split(":", 1)[1])
        if name is not None:
            categories[name] += n
    deadline = {m: {"calls": len(r), "median_ratio": float(np.median(r)), "max_ratio": float(np.max(r)),
                    "over_1": int(np.sum(np.asarray(r) > 1.0))} for m, r in ratios.items() if r}
    return {"family": family, "seed": seed, "cases": len(done), "methods": methods,
            "time_limits_s": {m: TIME_LIMITS.get(m, DEFAULT_LIMIT) for m in methods
                              if "time_limit" in optnav.METHODS[m].options},
            "overrun_rule": "wall > 1.1 time_limit + 1 s", "hang_margin_s": HANG_MARGIN,
            "unit_rate": UNIT_RATE, "unit_changes": [u[0] for u in UNIT_CHANGES], "unit_rtol": UNIT_RTOL,
            "categories": categories, "cases_with": {k: len(cases_with[k]) for k in CATEGORIES},
            "counts": dict(sorted(counts.items())), "deadline_ratios": deadline,
            "examples": dict(examples)}


def write_summary(result: dict[str, Any], out: Path, commit: str = "") -> Path:
    """``fuzz_wide_<family>_seed<S>.csv/.json/.png`` in ``out``; returns the JSON path."""
    from benchmarks import write_rows

    name = f"fuzz_wide_{result['family']}_seed{result['seed']}"
    rows = [{"category": k, "count": v} for k, v in result["categories"].items()]
    rows += [{"category": f"outcome {k}", "count": v} for k, v in result["counts"].items()]
    meta = {k: v for k, v in result.items() if k != "counts"}
    meta["commit"] = commit
    write_rows(Path(out), name, rows, meta=meta)
    _plot_wide(result, Path(out) / f"{name}.png")
    return Path(out) / f"{name}.json"


def _colour(outcome: str) -> str:
    """Red for a defect, orange for a wall-clock-only overrun (the load), blue otherwise."""
    name = category(outcome)
    return "tab:blue" if name is None else "tab:orange" if name.endswith("wall_clock_only") else "tab:red"


def _plot_wide(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from optnav.io import atomic_write

    items = sorted(result["counts"].items(), key=lambda kv: -kv[1])
    fig, ax = plt.subplots(figsize=(9, 0.3 * len(items) + 1.5))
    labels = [k for k, _ in items]
    ax.barh(labels, [v for _, v in items],
            color=[_colour(k.split(":", 1)[1]) for k in labels])
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlabel("outcomes per method (log scale)")
    ax.set_title(f"wide fuzz, {result['family']}: {result['cases']} cases, seed {result['seed']}\n"
                 "red = defect, orange = the machine's load (wall clock only)", fontsize=10)
    fig.tight_layout()
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=90)
    plt.close(fig)


def _commit() -> str:
    """HEAD's short hash, and the package files changed in the working tree (a shared tree)."""
    import subprocess

    def git(*args: str) -> str:
        return subprocess.run(["git", *args], capture_output=True, text=True,
                              cwd=Path(__file__).resolve().parent, check=False).stdout.strip()

    try:
        head = git("rev-parse", "--short", "HEAD")
        dirty = [line[3:] for line in git("status", "--porcelain", "--", "optnav").splitlines()]
    except OSError:
        return ""
    return head + (f" + uncommitted {', '.join(dirty)}" if dirty else "")


def reproducers(result: dict[str, Any]) -> list[dict[str, Any]]:
    """One line of Python, the observed outcome and what is expected, per example of each defect."""
    out = []
    for name, items in result["examples"].items():
        for ex in items:
            if ex.get("case") is None:
                continue
            stage = ex["stage"].split(":")[0]
            method = stage.split("@")[0].split("~")[0]
            case = ex["case"]
            if "@" in stage:
                label = stage.split("@")[1]
                m, s = next((u[1], u[2]) for u in UNIT_CHANGES if u[0] == label)
                case = unit_copy(case, label, m, s)
            if method not in optnav.METHODS:
                continue
            out.append({"category": name, "stage": ex["stage"], "case_index": ex["case_index"],
                        "python": reproducer(case, method, options_for(method, case)),
                        "observed": f"{ex['outcome']}: {ex.get('detail', '')}"[:400],
                        "expected": EXPECTED.get(name, "no defect")})
    return out


EXPECTED = {
    "untyped_errors": "a plan or an OptnavError subclass",
    "verification_errors": "a plan that passes plan.verify() (or a typed refusal such as ScaleError)",
    "inconsistent_infeasibility": "InfeasibleError only when min_risk > eps and no constant-rate "
                                  "witness meets eps",
    "deadline_overruns": "return (plan, or TimeLimitError) within 1.1 time_limit + 1 s",
    "hangs": f"return within 1.1 time_limit + 1 s (killed after {HANG_MARGIN:g} s more of CPU)",
    "hangs_wall_clock_only": "the same; killed on the wall clock with less CPU (the load)",
    "crashes": "no crash of the process",
    "disagreements": "consistent optima and bounds across methods",
    "unit_disagreements": "the same outcome, status and value in changed units",
}


#: The README table's defect columns (category, heading).
README_COLUMNS = (("untyped_errors", "untyped"), ("verification_errors", "VerificationError"),
                  ("inconsistent_infeasibility", "inconsistent infeasibility"),
                  ("deadline_overruns", "overruns (CPU too)"),
                  ("deadline_overruns_wall_clock_only", "overruns (wall clock only)"), ("hangs", "hangs"),
                  ("hangs_wall_clock_only", "hangs (wall clock only)"),
                  ("crashes", "crashes"), ("disagreements", "disagreements"),
                  ("unit_disagreements", "unit disagreements"))


def readme_table(paths: list[Path]) -> str:
    """A markdown table of the summaries ``fuzz_wide_<family>_seed<S>.json`` (one row each)."""
    heads = " | ".join(h for _, h in README_COLUMNS)
    head = f"| family | seed | cases | unit-copy calls | commit | {heads} |"
    lines = [head, "|---|---:|---:|---:|---|" + "---:|" * len(README_COLUMNS)]
    for path in paths:
        data = json.loads(Path(path).read_text())
        meta, rows = data["meta"], data["rows"]
        copies = sum(r["count"] for r in rows if "@units:unit_" in r["category"])
        cells = " | ".join(str(meta["categories"].get(k, 0)) for k, _ in README_COLUMNS)
        lines.append(f"| {meta['family']} | {meta['seed']} | {meta['cases']} | {copies} | "
                     f"{meta.get('commit', '')} | {cells} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", choices=("discrete", "continuous"), required=True)
    parser.add_argument("--cases", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, choices=(1, 2), default=1)
    parser.add_argument("--resume", action="store_true", help="continue the journal of this family and seed")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--progress", action="store_true")
    parser.add_argument("--report", action="store_true",
                        help="run nothing: rebuild the summary files from the journal (a stopped run)")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # stop the workers on the way out
    if args.cases < 1:
        parser.error("--cases must be >= 1")
    path = journal_path(args.out, args.family, args.seed)
    meta = path.with_suffix(".meta.json")
    if args.report:
        result = summarise(read_journal(path), family=args.family, seed=args.seed,
                           methods=methods_of(args.family))
        started = json.loads(meta.read_text())["commit"] if meta.exists() else ""
    else:
        started = _commit()  # the code the workers fork from (warmed up in the parent first)
        args.out.mkdir(parents=True, exist_ok=True)
        meta.write_text(json.dumps({"commit": started, "cases": args.cases, "seed": args.seed,
                                    "workers": args.workers, "started_utc": time.strftime("%H:%M:%S",
                                                                                          time.gmtime())}))
        result = campaign(args.family, args.cases, seed=args.seed, out=args.out, workers=args.workers,
                          resume=args.resume, progress=args.progress)
    write_summary(result, args.out, started)
    print(f"wide fuzz, {args.family}: {result['cases']} cases (seed {args.seed})")
    for name, count in result["categories"].items():
        print(f"{count:8d}  {name}")
    defects = [k for k in CATEGORIES if not k.endswith("wall_clock_only")]
    return 1 if any(result["categories"][k] for k in defects) else 0


if __name__ == "__main__":
    sys.exit(main())
