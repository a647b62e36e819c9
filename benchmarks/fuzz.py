"""Fuzz campaign: random valid and invalid problems through every solver.

Each case is a random :class:`optnav.DistanceProblem` (random geometry, budget and models: the
paper's reciprocal curves, exponential, the physical acoustic link, measured tables, an
S-shaped callable) and a random discrete class, optionally broken by one mutation (NaN,
infinities, zero or negative lengths, ``D1 >= D2``, ``d0 < D1``, ``eps <= 0`` or below the
least achievable risk, bad ``n_e`` / ``N_e``, absurd sizes, increasing or out-of-range models,
unknown fields or methods). Every solver present (``brute``, ``exact``, ``continuous``) runs on
it under a per-case time limit, and each outcome is classified:

- ``plan``: a plan came back, and passed ``plan.verify()`` (the independent evaluator);
- ``typed_error:<Class>``: an :class:`optnav.OptnavError` subclass was raised;
- ``untyped_error:<Class>``: anything else was raised (a defect);
- ``violation``: a returned plan failed verification or violated a constraint (a defect);
- ``timeout``: the time limit was hit (a hang; a defect);
- ``disagreement``: two solvers returned inconsistent optima or bounds (a defect);
- ``infeasible_inconsistent``: an InfeasibleError whose ``min_risk`` does not exceed ``eps``, or
  whose ``min_risk`` is not achievable when re-solved at that budget (a defect).

Writes ``fuzz.csv`` (one row per outcome class), ``fuzz.json`` (counts, defects with their cases,
the environment) and ``fuzz.png`` (the counts) into ``--out`` (default
``benchmarks/results/fuzz``). ``--quick`` runs 200 cases (seconds), ``--full`` 10,000.

Usage: ``python -m benchmarks.fuzz [--quick | --full] [--cases N] [--seed S] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import math
import signal
import sys
import threading
import time
import traceback
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

import optnav
from optnav._types import FloatArray
from optnav.errors import InfeasibleError, OptnavError

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "fuzz"
QUICK_CASES = 200
#: Cases the continuous solver sees in --quick mode (it takes about 0.5 s a case).
QUICK_CONTINUOUS = 10
FULL_CASES = 10_000
#: Seconds per solver call before it counts as a hang (the exact solver gets a third of it as
#: its own time limit, so it should bracket well before).
TIME_LIMIT = 20.0
#: Typed outcomes worth a look (a solver refusing its own unverifiable answer, a backend failure).
NOTABLE = ("typed_error:VerificationError", "typed_error:SolverError")
#: Complete search refuses larger classes (ProblemTooLargeError) to keep the campaign bounded.
BRUTE_MAX = 200_000
#: The discrete method cross-checking the continuous ones in --quick mode (complete search).
CROSS_CHECK = "brute"
DEFECTS = ("untyped_error", "violation", "timeout", "disagreement", "infeasible_inconsistent",
           "deadline_overrun", "unit_disagreement")

BAD_REALS: tuple[Any, ...] = (math.nan, math.inf, -math.inf, -1.0, 0.0, "1.0", None, 1e308)
BAD_INTS: tuple[Any, ...] = (0, -1, 2.5, "5", None, True, math.nan, 10**12)
BAD_CLASS: tuple[Any, ...] = (0, -3, 2.5, "3", None, True, 10**6, 10**9)


class CaseTimeout(BaseException):
    """Raised by the alarm inside a solver call (a BaseException, so no solver swallows it)."""


@contextlib.contextmanager
def time_limit(seconds: float | None) -> Iterator[None]:
    """Raise :class:`CaseTimeout` in the main thread after ``seconds`` (SIGALRM; Unix).

    ``None`` sets no alarm (the block's outcome then never depends on the machine's speed).
    """

    def handler(signum: int, frame: Any) -> None:
        raise CaseTimeout(f"over {seconds:g} s")

    if seconds is None:
        yield
        return
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "SIGALRM"):
        yield  # signals only reach the main thread (and not on Windows): no limit there
        return
    previous = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


# -- cases ------------------------------------------------------------------------------------
def _logistic(mid: float, width: float) -> Any:
    def p(d: FloatArray) -> FloatArray:
        return 1.0 / (1.0 + np.exp(np.clip((np.asarray(d) - mid) / width, -700, 700)))

    return p


def build_model(role: str, spec: dict[str, Any]) -> Any:
    """A reception or risk model from a plain spec (``{"kind": ..., **params}``)."""
    kind = spec["kind"]
    if kind == "logistic":
        return optnav.CallableReception(_logistic(spec["mid"], spec["width"]), name="logistic")
    if kind == "increasing":
        cls = optnav.CallableReception if role == "reception" else optnav.CallableRisk
        return cls(lambda d: np.minimum(1.0, np.asarray(d) / 1e4), name="increasing")
    if kind == "above_one":
        return optnav.CallableReception(lambda d: 1.5 + 0.0 * np.asarray(d), name="above_one")
    if kind == "nan":
        cls = optnav.CallableReception if role == "reception" else optnav.CallableRisk
        return cls(lambda d: np.full(np.shape(d), np.nan), name="nan")
    if kind == "acoustic":
        return optnav.AcousticReception.preset(spec["preset"], nominal_range=spec["nominal_range"])
    return optnav.model_from_dict(role, spec)


def random_case(rng: np.random.Generator, invalid_rate: float = 0.3) -> dict[str, Any]:
    """A random case: problem fields, model specs, the class and an optional mutation."""
    D1 = float(rng.uniform(1.0, 30.0))
    D2 = D1 + float(rng.uniform(1.0, 150.0))
    d0 = D1 if rng.random() < 0.1 else D1 + float(rng.uniform(0.0, D2 - D1 + 50.0))
    T = float(rng.uniform(1.0, 100.0))
    N = int(rng.integers(1, 61))
    h = float(rng.uniform(0.01, 2.0))
    # Budget around the risk of holding d0 for the whole window (C = scale/d): log-uniform.
    eps = float(T / max(d0, D1) * 10 ** rng.uniform(-1.5, 1.0))
    fields: dict[str, Any] = dict(d0=d0, T=T, N=N, D1=D1, D2=D2, h=h, eps=eps)
    span = D2 + h * T + 50.0
    kind = rng.choice(["reciprocal", "exponential", "acoustic", "table", "logistic"])
    if kind == "reciprocal":
        reception: dict[str, Any] = {"kind": "reciprocal", "offset": float(rng.uniform(0.5, 5.0))}
    elif kind == "exponential":
        reception = {
            "kind": "exponential",
            "p0": float(rng.uniform(0.2, 1.0)),
            "length": float(rng.uniform(5, 200)),
        }
    elif kind == "acoustic":
        reception = {
            "kind": "acoustic",
            "preset": str(rng.choice(["short-range-hf", "medium-range-telemetry", "long-range-lf"])),
            "nominal_range": float(rng.uniform(D1, span)),
        }
    elif kind == "table":
        xs = np.sort(rng.uniform(0.0, span, int(rng.integers(2, 12))))
        ys = np.clip(
            1.0 / (1.0 + np.exp((xs - rng.uniform(D1, span)) / rng.uniform(2, 30)))
            + rng.normal(0, 0.05, xs.size),
            0.0,
            1.0,
        )
        reception = {"kind": "table", "distance": xs.tolist(), "value": ys.tolist()}
    else:
        reception = {
            "kind": "logistic",
            "mid": float(rng.uniform(D1, span)),
            "width": float(rng.uniform(1, 30)),
        }
    if rng.random() < 0.8:
        risk: dict[str, Any] = {"kind": "reciprocal", "scale": float(rng.uniform(0.2, 3.0))}
    else:
        xs = np.sort(rng.uniform(0.0, D2 * 1.2, int(rng.integers(2, 8))))
        risk = {"kind": "table", "distance": xs.tolist(), "value": (1.0 / (1.0 + xs)).tolist()}
    case: dict[str, Any] = {
        "fields": fields,
        "reception": reception,
        "risk": risk,
        "n_e": int(rng.integers(1, 5)),
        "N_e": int(rng.integers(1, 5)),
        "method": None,
        "mutation": None,
    }
    if rng.random() < 0.1:  # a larger class: the exact solver's ground (brute refuses it)
        case["n_e"], case["N_e"] = int(rng.integers(5, 11)), int(rng.integers(5, 11))
    if rng.random() < invalid_rate:
        mutate(case, rng)
    return case


def mutate(case: dict[str, Any], rng: np.random.Generator) -> None:
    """Break one thing in ``case`` (recorded in ``case["mutation"]``)."""
    f = case["fields"]
    what = int(rng.integers(0, 11))
    if what == 0:
        name = str(rng.choice(["d0", "T", "D1", "D2", "h", "eps"]))
        f[name] = BAD_REALS[int(rng.integers(len(BAD_REALS)))]
        case["mutation"] = f"{name}={f[name]!r}"
    elif what == 1:
        f["N"] = BAD_INTS[int(rng.integers(len(BAD_INTS)))]
        case["mutation"] = f"N={f['N']!r}"
    elif what == 2:
        name = str(rng.choice(["n_e", "N_e"]))
        case[name] = BAD_CLASS[int(rng.integers(len(BAD_CLASS)))]
        case["mutation"] = f"{name}={case[name]!r}"
    elif what == 3:
        f["D1"] = f["D2"] + float(rng.uniform(0.0, 10.0))
        case["mutation"] = "D1 >= D2"
    elif what == 4:
        f["d0"] = f["D1"] * float(rng.uniform(0.0, 0.999))
        case["mutation"] = "d0 < D1"
    elif what == 5:
        f["eps"] = float(10 ** rng.uniform(-12, -4))
        case["mutation"] = "eps tiny"
    elif what == 6:
        case["reception"] = {"kind": str(rng.choice(["increasing", "above_one", "nan"]))}
        case["mutation"] = f"reception {case['reception']['kind']}"
    elif what == 7:
        case["risk"] = {"kind": str(rng.choice(["increasing", "nan"]))}
        case["mutation"] = f"risk {case['risk']['kind']}"
    elif what == 8:
        f["colour"] = "red"
        case["mutation"] = "unknown field"
    elif what == 9:
        case["method"] = "magic"
        case["mutation"] = "unknown method"
    else:
        case["n_e"], case["N_e"] = 10**5, 10**5
        case["mutation"] = "absurd class"


# -- running ----------------------------------------------------------------------------------
def _methods(family: str | None = None) -> list[str]:
    """Registered methods (of ``family`` if given), the discrete family first."""
    names = [m for m, e in optnav.METHODS.items() if e.family == "discrete"]
    names += [m for m, e in optnav.METHODS.items() if e.family != "discrete"]
    return [m for m in names if family is None or optnav.METHODS[m].family == family]


def _is_discrete(method: str) -> bool:
    entry = optnav.METHODS.get(method)
    return entry is not None and entry.family == "discrete"


def solve_options(
    method: str, case: dict[str, Any], limit: float | None, max_labels: int | None = None
) -> dict[str, Any]:
    """The options ``optnav.solve`` gets for ``method`` on ``case``.

    Discrete methods get the case's class ``(n_e, N_e)``, a third of the per-call ``limit`` as
    their own ``time_limit`` (so they bracket well before the hang alarm), ``max_labels`` and
    :data:`BRUTE_MAX` as ``max_candidates`` where they accept them; continuous methods get
    ``tol=1e-4``. An unregistered method gets none: ``optnav.solve`` refuses it by name.
    """
    entry = optnav.METHODS.get(method)
    if entry is None:
        return {}
    if entry.family != "discrete":
        return {"tol": 1e-4}
    options: dict[str, Any] = {"n_e": case["n_e"], "N_e": case["N_e"]}
    if limit is not None and "time_limit" in entry.options:
        options["time_limit"] = limit / 3.0
    if max_labels is not None and "max_labels" in entry.options:
        options["max_labels"] = max_labels
    if "max_candidates" in entry.options:
        options["max_candidates"] = BRUTE_MAX
    return options


def _solve(
    problem: Any, method: str, case: dict[str, Any], limit: float | None, max_labels: int | None
) -> Any:
    return optnav.solve(problem, method=method, **solve_options(method, case, limit, max_labels))


def _brief(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)[-1:]
    where = f" at {Path(tb[0].filename).name}:{tb[0].lineno}" if tb else ""
    return f"{type(exc).__name__}: {str(exc)[:300]}{where}"


def _build(case: dict[str, Any], limit: float | None) -> tuple[Any, dict[str, Any] | None]:
    """The case's problem through the data path, or ``(None, record)`` when building fails."""
    try:
        with time_limit(limit):
            fields = dict(case["fields"])
            fields["reception"] = build_model("reception", case["reception"])
            fields["risk"] = build_model("risk", case["risk"])
            return optnav.DistanceProblem.from_dict(fields), None  # the data path (TOML, JSON)
    except CaseTimeout as exc:
        return None, {"stage": "build", "outcome": "timeout", "detail": str(exc)}
    except OptnavError as exc:
        return None, {"stage": "build", "outcome": f"typed_error:{type(exc).__name__}",
                      "detail": str(exc)[:200]}
    except Exception as exc:  # a defect: recorded, not raised
        return None, {"stage": "build", "outcome": f"untyped_error:{type(exc).__name__}",
                      "detail": _brief(exc)}


def _run_method(
    problem: Any, method: str, case: dict[str, Any], limit: float | None, max_labels: int | None,
    recheck: bool, *, deadline: float | None = None,
) -> tuple[dict[str, Any], Any]:
    """One solver call classified: its outcome record and the plan (``None`` unless valid).

    ``deadline`` (seconds) is given as ``time_limit`` to a method that takes one (the wide fuzz).
    """
    rec: dict[str, Any] = {"stage": method}
    plan = None
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        with time_limit(limit):
            if deadline is not None:
                options = solve_options(method, case, None, max_labels)
                if "time_limit" in getattr(optnav.METHODS.get(method), "options", ()):
                    options["time_limit"] = deadline
                plan = optnav.solve(problem, method=method, **options)
            else:
                plan = _solve(problem, method, case, limit, max_labels)
            try:
                plan.verify()
                ev = plan.evaluate()
                ok = ev.feasible and plan.risk <= problem.eps * (1 + 1e-9) + 1e-12
            except OptnavError as exc:
                ok, rec["detail"] = False, str(exc)[:300]
        rec["outcome"] = "plan" if ok else "violation"
        plan = plan if ok else None
    except CaseTimeout as exc:
        rec.update(outcome="timeout", detail=str(exc))
    except InfeasibleError as exc:
        rec.update(outcome="typed_error:InfeasibleError", detail=str(exc)[:200])
        witness = _feasible_witness(problem)
        if not exc.min_risk > problem.eps * (1 - 1e-9):
            rec["outcome"] = "infeasible_inconsistent"
        elif witness:
            rec.update(outcome="infeasible_inconsistent", detail=f"{witness}; the solver said: {exc}"[:300])
        elif recheck and _is_discrete(method) and math.isfinite(exc.min_risk):
            rec.update(_recheck(problem, method, case, exc.min_risk, limit, max_labels))
    except OptnavError as exc:
        rec.update(outcome=f"typed_error:{type(exc).__name__}", detail=str(exc)[:200])
    except Exception as exc:  # a defect
        rec.update(outcome=f"untyped_error:{type(exc).__name__}", detail=_brief(exc))
    rec["seconds"] = time.perf_counter() - t0
    rec["cpu_seconds"] = time.process_time() - c0
    return rec, plan


def _feasible_witness(problem: Any) -> str:
    """A constant-rate profile (hold ``d0``, or retreat at ``h``) that meets the budget, if any.

    Both lie in every discrete class and in the continuous problem, so an InfeasibleError is
    wrong when one of them is feasible with a margin (checked by the independent evaluator).
    """
    for rate, what in ((0.0, "holding d0"), (problem.h, "retreating at the full rate h")):
        try:
            ev = optnav.evaluate_rates(problem, [rate])
        except Exception:  # the evaluator's own refusal: no witness
            continue
        if ev.feasible and ev.risk <= problem.eps * (1 - 1e-9):
            return f"{what} has risk {ev.risk!r} <= eps={problem.eps!r}"
    return ""


def run_case(
    case: dict[str, Any],
    *,
    limit: float | None = TIME_LIMIT,
    max_labels: int | None = None,
    recheck: bool = True,
    methods: list[str] | None = None,
) -> list[dict[str, Any]]:
    """Run every solver (or ``methods``) on one case.

    Parameters
    ----------
    case : dict
        From :func:`random_case` (or a test's strategy).
    limit : float or None, seconds
        Hang alarm of each call (and a third of it is the discrete solvers' own
        ``time_limit``); ``None``: no wall-clock limit at all, so the outcome does not depend
        on the machine's speed (what the test suite uses).
    max_labels : int, optional
        Label cap of the discrete solvers that accept one (a deterministic work limit).
    recheck : bool
        Re-solve an InfeasibleError's ``min_risk`` budget, which must then be feasible.
    methods : list of str, optional
        Registered method names (default every one; the case's own ``method`` wins).

    Returns
    -------
    list of dict
        One outcome record per solver call (or one for construction), plus cross-check records.
    """
    problem, failure = _build(case, limit)
    if failure is not None:
        return [failure]
    if case.get("method"):
        methods = [case["method"]]
    elif methods is None:
        methods = _methods()
    out: list[dict[str, Any]] = []
    plans: dict[str, Any] = {}
    for method in methods:
        rec, plan = _run_method(problem, method, case, limit, max_labels, recheck)
        out.append(rec)
        if plan is not None:
            plans[method] = plan
    out.extend(_cross_check(plans))
    return out


def _recheck(
    problem: Any, method: str, case: dict[str, Any], min_risk: float, limit: float | None,
    max_labels: int | None,
) -> dict[str, Any]:
    """Re-solve at the budget the InfeasibleError named: it must be feasible."""
    try:
        with time_limit(limit):
            relaxed = problem.replace(eps=min_risk * (1 + 1e-9) + 1e-15)
            plan = _solve(relaxed, method, case, limit, max_labels)
            plan.verify()
    except CaseTimeout:
        return {}  # counted by the first call's own timing; no verdict
    except OptnavError as exc:
        return {"outcome": "infeasible_inconsistent", "detail": f"re-solve at min_risk failed: {exc}"[:300]}
    except Exception as exc:
        return {"outcome": f"untyped_error:{type(exc).__name__}", "detail": _brief(exc)}
    return {}


def _disagreement(stage: str, detail: str) -> dict[str, Any]:
    return {"stage": stage, "outcome": "disagreement", "detail": detail}


def _cross_check(plans: dict[str, Any]) -> list[dict[str, Any]]:
    """Consistency of the plans of one case.

    Two discrete methods solve the same class: an ``optimal`` plan's value must equal the
    other's, and every plan's value must lie below the other's upper bound. Every discrete class
    is a subset of the admissible profiles, so a continuous method's rigorous upper bound must
    be at least every discrete plan's value.
    """
    out = []
    discrete = [(m, p) for m, p in plans.items() if _is_discrete(m)]
    continuous = [(m, p) for m, p in plans.items() if not _is_discrete(m)]
    for i, (m_a, a) in enumerate(discrete):
        for m_b, b in discrete[i + 1:]:
            tol = 1e-9 * max(1.0, abs(a.value))
            stage = f"{m_a}~{m_b}"
            if a.status == "optimal" and b.status == "optimal" and abs(a.value - b.value) > tol:
                out.append(_disagreement(stage, f"{m_a} {a.value!r} vs {m_b} {b.value!r}"))
            elif a.value > b.upper_bound + tol or b.value > a.upper_bound + tol:
                out.append(_disagreement(
                    stage, f"{m_a} [{a.value!r}, {a.upper_bound!r}] vs {m_b} [{b.value!r}, {b.upper_bound!r}]"
                ))
    for m_c, c in continuous:
        if not math.isfinite(c.upper_bound):
            continue
        for m_d, d in discrete:
            if c.upper_bound < d.value - 1e-6 * max(1.0, abs(d.value)):
                out.append(_disagreement(
                    f"{m_d}~{m_c}", f"{m_c} bound {c.upper_bound!r} < discrete optimum {d.value!r}"
                ))
    return out


def _jsonable_case(case: dict[str, Any]) -> dict[str, Any]:
    from benchmarks import json_clean

    return json_clean(case)


def campaign(
    cases: int,
    seed: int = 0,
    *,
    limit: float | None = TIME_LIMIT,
    max_labels: int | None = None,
    progress: bool = False,
    methods: list[str] | None = None,
) -> dict[str, Any]:
    """Run ``cases`` random cases; counts of every outcome class and the defects found.

    ``limit`` and ``max_labels`` are as in :func:`run_case`.
    """
    rng = np.random.default_rng(seed)
    counts: collections.Counter[str] = collections.Counter()
    per_stage: collections.Counter[str] = collections.Counter()
    defects: list[dict[str, Any]] = []
    notable: list[dict[str, Any]] = []
    slowest = 0.0
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=cases, unit="case", desc="fuzz")
    t0 = time.perf_counter()
    n_valid = 0
    for i in range(cases):
        case = random_case(rng)
        n_valid += case["mutation"] is None
        for rec in run_case(case, limit=limit, max_labels=max_labels, methods=methods):
            counts[rec["outcome"]] += 1
            per_stage[f"{rec['stage']}:{rec['outcome']}"] += 1
            slowest = max(slowest, float(rec.get("seconds", 0.0)))
            if rec["outcome"].split(":")[0] in DEFECTS:
                defects.append({"case_index": i, **rec, "case": _jsonable_case(case)})
            elif rec["outcome"] in NOTABLE and len(notable) < 50:
                notable.append({"case_index": i, **rec, "case": _jsonable_case(case)})
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return {
        "cases": cases,
        "seed": seed,
        "valid_cases": n_valid,
        "invalid_cases": cases - n_valid,
        "time_limit_s": limit,
        "seconds": time.perf_counter() - t0,
        "slowest_call_s": slowest,
        "methods": _methods() if methods is None else list(methods),
        "counts": dict(sorted(counts.items())),
        "per_stage": dict(sorted(per_stage.items())),
        "defects": {k: sum(v for o, v in counts.items() if o.split(":")[0] == k) for k in DEFECTS},
        "defect_examples": defects[:50],
        "notable_examples": notable,
    }


def _plot(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from optnav.io import atomic_write

    items = sorted(result["counts"].items(), key=lambda kv: -kv[1])
    fig, ax = plt.subplots(figsize=(8, 0.35 * len(items) + 1.5))
    labels = [k for k, _ in items]
    colours = ["tab:red" if k.split(":")[0] in DEFECTS else "tab:blue" for k in labels]
    ax.barh(labels, [v for _, v in items], color=colours)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlabel("solver outcomes (log scale)")
    ax.set_title(f"fuzz: {result['cases']} cases, seed {result['seed']}; red = defect")
    fig.tight_layout()
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=100)
    plt.close(fig)


def _merge(result: dict[str, Any], extra: dict[str, Any]) -> None:
    """Add the counts, defects and examples of the campaign ``extra`` into ``result``."""
    for key in ("counts", "per_stage"):
        merged = collections.Counter(result[key]) + collections.Counter(extra[key])
        result[key] = dict(sorted(merged.items()))
    result["defects"] = {k: result["defects"][k] + extra["defects"][k] for k in DEFECTS}
    result["defect_examples"] += extra["defect_examples"]


def run(
    out: Path,
    quick: bool,
    *,
    cases: int | None = None,
    seed: int = 0,
    progress: bool = False,
    methods: list[str] | None = None,
    limit: float | None = TIME_LIMIT,
    max_labels: int | None = None,
) -> list[dict[str, Any]]:
    """Harness entry point: run the campaign, write fuzz.csv/.json/.png, return the rows.

    ``limit`` and ``max_labels`` are as in :func:`run_case`.
    """
    from benchmarks import write_rows

    n = cases if cases is not None else (QUICK_CASES if quick else FULL_CASES)
    continuous = _methods("continuous")
    if quick and methods is None and continuous:
        # --quick stays at seconds: the discrete solvers on every case, the continuous solver
        # (about 0.5 s a case) with complete search as its cross-check on QUICK_CONTINUOUS cases.
        result = campaign(n, seed, limit=limit, max_labels=max_labels, progress=progress,
                          methods=_methods("discrete"))
        extra = campaign(min(n, QUICK_CONTINUOUS), seed + 1, limit=limit, max_labels=max_labels,
                         progress=progress, methods=[CROSS_CHECK, *continuous])
        _merge(result, extra)
        result["continuous_cases"] = extra["cases"]
        result["methods"] = _methods()
    else:
        result = campaign(n, seed, limit=limit, max_labels=max_labels, progress=progress,
                          methods=methods)
    rows = [
        {"outcome": k, "count": v, "defect": k.split(":")[0] in DEFECTS} for k, v in result["counts"].items()
    ]
    out = Path(out)
    meta = {k: v for k, v in result.items() if k != "counts"}
    write_rows(out, "fuzz", rows, meta=meta)
    _plot(result, out / "fuzz.png")
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help=f"{QUICK_CASES} cases (default)")
    size.add_argument("--full", action="store_true", help=f"{FULL_CASES} cases")
    parser.add_argument("--cases", type=int, default=None, help="number of cases (overrides the size)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None,
                        help="results folder (default results/fuzz, or results/fuzz_wide with --wide)")
    parser.add_argument("--progress", action="store_true")
    parser.add_argument("--methods", default=None, help="comma-separated solvers (default: all present)")
    parser.add_argument("--wide", action="store_true",
                        help="the wide fuzz (every scale, deadlines, unit changes): --quick 50 cases, "
                             "--full 10,000 per solver family")
    parser.add_argument("--family", choices=("discrete", "continuous"), default=None,
                        help="wide fuzz: one solver family (default: both, one after the other)")
    args = parser.parse_args(argv)
    if args.wide:
        return _main_wide(args)
    if args.cases is not None and args.cases < 1:
        parser.error("--cases must be >= 1")
    methods = None if args.methods is None else [m for m in args.methods.split(",") if m]
    out = DEFAULT_OUT if args.out is None else args.out
    rows = run(out, not args.full, cases=args.cases, seed=args.seed, progress=args.progress, methods=methods)
    for r in sorted(rows, key=lambda r: -r["count"]):
        print(f"{r['count']:8d}  {r['outcome']}{'   <-- defect' if r['defect'] else ''}")
    return 1 if any(r["defect"] for r in rows) else 0



# -- the wide fuzz: every scale, every model kind, deadlines, unit changes --------------------
#: Hang alarm (s) of one solve of the paper window in other units (:func:`unit_campaign`); the
#: random wide campaign itself is :mod:`benchmarks.fuzz_wide` (worker processes, hard kills).
WIDE_HANG = 30.0
#: Unit changes of the paper window: (label, metres -> unit factor, seconds -> unit factor).
UNIT_CHANGES: tuple[tuple[str, float, float], ...] = (
    ("mm", 1e3, 1.0),
    ("um", 1e6, 1.0),
    ("hours", 1.0, 1.0 / 3600.0),
    ("mm+hours", 1e3, 1.0 / 3600.0),
    ("um+hours", 1e6, 1.0 / 3600.0),
    ("um+minutes", 1e6, 1.0 / 60.0),
)


def random_wide_case(rng: np.random.Generator, invalid_rate: float = 0.0) -> dict[str, Any]:
    """A case of the wide fuzz (issue 12's ranges): see :mod:`benchmarks.fuzz_wide_cases`."""
    from benchmarks.fuzz_wide_cases import random_wide_case as draw

    return draw(rng, invalid_rate)


def _in_units(metres: float, seconds: float) -> optnav.DistanceProblem:
    """The paper's window with lengths times ``metres`` and times times ``seconds``."""
    from optnav.models import ReciprocalReception, ReciprocalRisk

    p = optnav.paper_problem()
    return optnav.DistanceProblem(
        d0=p.d0 * metres, T=p.T * seconds, N=p.N, D1=p.D1 * metres, D2=p.D2 * metres,
        h=p.h * metres / seconds, eps=p.eps * seconds,
        reception=ReciprocalReception(offset=1.2 * metres), risk=ReciprocalRisk(scale=1.0 * metres),
    )


def _unit_record(
    method: str, label: str, base: Any, plan: Any, metres: float, seconds: float
) -> dict[str, Any]:
    """Compare a plan in other units with the plan in metres and seconds (back-converted)."""
    stage = f"{method}@{label}"
    if isinstance(base, Exception) or isinstance(plan, Exception):
        same = type(base) is type(plan)
        return {"stage": stage, "outcome": "unit_ok" if same else "unit_disagreement",
                "detail": f"{type(base).__name__} in m/s vs {type(plan).__name__} in {label}"}
    times = np.asarray(plan.knot_times) / seconds
    values = np.asarray(plan.knot_values) / metres
    ev = optnav.evaluate_path(optnav.paper_problem(), times, values)
    gap = abs(ev.value - base.value) / max(abs(base.value), 1e-300)
    tol = 1e-6 if optnav.METHODS[method].family == "discrete" else 1e-3
    ok = ev.feasible and gap <= tol
    return {"stage": stage, "outcome": "unit_ok" if ok else "unit_disagreement",
            "detail": f"value {base.value!r} in m/s, {ev.value!r} back from {label} (rel {gap:.2e}); "
                      f"feasible {ev.feasible}"}


def unit_campaign(
    methods: list[str] | None = None, *, limit: float | None = WIDE_HANG
) -> list[dict[str, Any]]:
    """The paper window in mm, um, hours and mixtures, through every method: the same plan.

    ``limit`` is the hang alarm of each solve (``None``: none, as the test suite runs it).
    """
    records = []
    for method in methods or _methods():
        options = {"tol": 1e-4} if not _is_discrete(method) else {"n_e": 5, "N_e": 5}
        results: dict[str, Any] = {}
        for label, metres, seconds in (("m/s", 1.0, 1.0), *UNIT_CHANGES):
            try:
                with time_limit(limit):
                    results[label] = optnav.solve(_in_units(metres, seconds), method=method, **options)
            except (Exception, CaseTimeout) as exc:  # compared, not raised
                results[label] = exc if isinstance(exc, Exception) else RuntimeError(str(exc))
        for label, metres, seconds in UNIT_CHANGES:
            records.append(_unit_record(method, label, results["m/s"], results[label], metres, seconds))
    return records


def _main_wide(args: argparse.Namespace) -> int:
    """``--wide``: :mod:`benchmarks.fuzz_wide` per family (worker processes, journal, hard kills)."""
    from benchmarks import fuzz_wide

    n = args.cases if args.cases is not None else (WIDE_FULL if args.full else WIDE_QUICK)
    status = 0
    for family in [args.family] if args.family else ["discrete", "continuous"]:
        out = args.out if args.out is not None else fuzz_wide.DEFAULT_OUT
        argv = ["--family", family, "--cases", str(n), "--seed", str(args.seed), "--out", str(out)]
        if args.progress:
            argv.append("--progress")
        status |= fuzz_wide.main(argv)
    return status


#: Cases of the wide fuzz per solver family (--quick, --full).
WIDE_QUICK, WIDE_FULL = 50, 10_000


if __name__ == "__main__":
    sys.exit(main())
