"""Theorem 1, measured: the discrete optimum ``V(n_e, N_e)`` against the continuous supremum.

Theorem 1 of Savkin, Verma and Anstee (2022) says that the optimum of the enumerator's class
(piecewise-constant rates ``j*h/n_e`` on ``N_e`` equal intervals, eqs. 11-14) converges to the
supremum ``V*`` over all admissible profiles as ``n_e`` and ``N_e`` grow. This module measures
it on a grid of classes, with every number certified:

* each cell's discrete optimum is **exact** (status ``optimal``) where the exact solver (or,
  for small classes, complete search) reaches, and otherwise a **bracket**
  ``[V_lower, V_upper]`` taken from a ``bracketed`` plan, stated as such;
* ``V*`` is bracketed by ``[S_lower, S_upper]``: ``S_lower`` is the best feasible profile known
  (the continuous solver's plan, or any feasible discrete plan, since every discrete class is
  a subset of the admissible profiles) and ``S_upper`` is the continuous solver's rigorous
  upper bound;
* hence the gap ``V* - V`` lies in the rigorous interval
  ``[max(0, S_lower - V_upper), S_upper - V_lower]``;
* ``V`` must be non-decreasing along nested classes: ``(n_e, N_e)`` is a subset of
  ``(n_e', N_e')`` whenever ``n_e | n_e'`` and ``N_e | N_e'`` (the rate grid refines and every
  interval is a union of finer ones). Each cell records whether that holds against every
  nested sub-class in the grid, proven from the brackets (``"ok"``), refuted (``"VIOLATED"``)
  or not decidable from the brackets (``"undetermined"``);
* the empirical rate is the least-squares slope of ``log(gap)`` against ``log(n_e)`` at fixed
  ``N_e`` and against ``log(N_e)`` at fixed ``n_e`` (:func:`fit_rates`), using only exact cells
  whose gap is resolved (well above the uncertainty of ``V*``).

No plotting here; figures are in :mod:`optnav.plotting.convergence`.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from optnav._validate import integer, real
from optnav.errors import (
    InfeasibleError,
    InvalidParameterError,
    OptnavError,
    ProblemTooLargeError,
)
from optnav.plan import CERTIFIED, Plan, Status
from optnav.problem import DistanceProblem
from optnav.solvers.registry import METHODS, solve

__all__ = [
    "CELL_COLUMNS",
    "DEFAULT_N_E",
    "DEFAULT_N_E_INTERVALS",
    "RATE_COLUMNS",
    "check_nesting",
    "continuous_bracket",
    "convergence_study",
    "fit_rates",
    "nested_lower_bounds",
    "to_markdown",
]

#: Default rate resolutions (each doubles the previous: nested classes).
DEFAULT_N_E: tuple[int, ...] = (1, 2, 4, 8)
#: Default interval counts (divisors of the paper's N = 50).
DEFAULT_N_E_INTERVALS: tuple[int, ...] = (1, 2, 5, 10, 25, 50)

#: Columns of the per-cell table, in order.
CELL_COLUMNS: tuple[str, ...] = (
    "instance", "n_e", "N_e", "candidates", "method", "status", "V", "V_lower", "V_upper",
    "V_lower_nested", "risk", "seconds", "V_star", "V_star_lower", "V_star_upper", "gap",
    "gap_lower", "gap_upper", "rel_gap", "gap_resolved", "monotone_n_e", "monotone_N_e", "message",
)
#: Columns of the fitted-rate table.
RATE_COLUMNS: tuple[str, ...] = (
    "instance", "along", "fixed", "fixed_value", "slope", "intercept", "n_points", "x_min", "x_max",
)

#: Relative tolerance of the nesting comparisons (values from one evaluator; rounding only).
NEST_RTOL = 1e-9


def _as_class_values(name: str, values: Sequence[int]) -> tuple[int, ...]:
    try:
        out = tuple(values)
    except TypeError as exc:
        raise InvalidParameterError(name, values, "must be a sequence of positive integers") from exc
    if not out:
        raise InvalidParameterError(name, values, "must not be empty")
    for v in out:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise InvalidParameterError(name, values, "must contain positive integers only")
    if len(set(out)) != len(out):
        raise InvalidParameterError(name, values, "must not repeat a value")
    return tuple(sorted(int(v) for v in out))


def _check_table(name: str, table: Any, columns: Sequence[str]) -> pd.DataFrame:
    """``table`` if it is a DataFrame with ``columns``, else a typed error naming ``name``."""
    if not isinstance(table, pd.DataFrame):
        raise InvalidParameterError(name, type(table).__name__, "must be a pandas DataFrame of study cells")
    missing = [c for c in columns if c not in table.columns]
    if missing:
        raise InvalidParameterError(name, f"DataFrame with columns {list(table.columns)}",
                                    f"lacks the columns {missing}")
    return table


def _pick_method(method: str) -> str:
    discrete = [name for name, entry in METHODS.items() if entry.family == "discrete"]
    if method == "auto":
        return "exact"
    if method not in discrete:
        raise InvalidParameterError("method", method, f"must be 'auto' or one of {sorted(discrete)}")
    return method


def _solve_cell(
    problem: DistanceProblem, n_e: int, N_e: int, method: str, limits: dict[str, Any]
) -> dict[str, Any]:
    """One cell: the discrete optimum (or bracket) of class ``(n_e, N_e)`` as a row.

    ``limits`` are solver options (``max_candidates``, ``time_limit``, ``max_labels``); each
    goes to the method only if it takes it.
    """
    log10_count = N_e * math.log10(2 * n_e + 1)
    candidates = float((2 * n_e + 1) ** N_e) if log10_count < 300 else math.inf
    row: dict[str, Any] = {
        "n_e": n_e, "N_e": N_e, "candidates": candidates, "method": method,
        "V": math.nan, "V_lower": math.nan, "V_upper": math.nan, "risk": math.nan,
        "seconds": math.nan, "message": "",
    }
    accepted = METHODS[method].options
    options: dict[str, Any] = {"n_e": n_e, "N_e": N_e}
    options.update({k: v for k, v in limits.items() if k in accepted})
    start = time.perf_counter()
    try:
        plan = solve(problem, method=method, **options)
    except InfeasibleError as exc:
        row.update(status="infeasible", seconds=time.perf_counter() - start,
                   message=f"no profile of the class meets eps; min risk {exc.min_risk:.10g}")
        return row
    except ProblemTooLargeError as exc:
        row.update(status="not_run", seconds=time.perf_counter() - start, message=str(exc))
        return row
    except OptnavError as exc:  # a solver failure is reported, not hidden
        row.update(status="error", seconds=time.perf_counter() - start,
                   message=f"{type(exc).__name__}: {exc}")
        return row
    row.update(_plan_columns(plan))
    return row


def _plan_columns(plan: Plan) -> dict[str, Any]:
    exact = plan.status is Status.OPTIMAL
    upper = plan.value if exact else (
        plan.upper_bound if plan.status in CERTIFIED else math.inf
    )
    return {
        "status": str(plan.status),
        "V": plan.value if exact else math.nan,
        "V_lower": plan.value,
        "V_upper": float(upper),
        "risk": plan.risk,
        "seconds": plan.seconds,
        "message": plan.message,
    }


def continuous_bracket(
    problem: DistanceProblem, tol: float = 1e-6, *, jump_time_limit: float = 600.0
) -> dict[str, Any]:
    """The certified continuous optimum ``V*`` as ``{value, upper_bound, status, seconds, message}``.

    Calls ``optnav.solve(problem, method="continuous", tol=tol)``. When its plan is not
    certified to ``tol`` and the window is small (``N <= 200``) with a risk model convex below
    ``D2``, the jump-class bound (:func:`~optnav.solvers.continuous.certificate.jump.jump_certify`:
    a dynamic programme over distance cells and the number of pieces wholly below ``D2``, with
    multiplier and potentials from polished local optima) tightens the bracket, and its best
    polished profile (verified by the independent evaluator) replaces the plan's value when
    higher. If the solve fails, ``value`` and ``upper_bound`` are ``nan`` and ``message`` says
    why. Only rigorous bounds provide ``upper_bound``; ``status`` is ``"optimal"`` when the
    final relative gap is within ``tol``.

    Parameters
    ----------
    problem : DistanceProblem
    tol : float
        Relative gap target passed to the continuous solver.
    jump_time_limit : float
        Seconds after which the jump-class bound starts no further programme (``0``: skip it).
    """
    out: dict[str, Any] = {
        "value": math.nan, "upper_bound": math.nan, "status": "unavailable",
        "seconds": math.nan, "message": "",
    }
    start = time.perf_counter()
    try:
        plan = solve(problem, method="continuous", tol=tol)
    except OptnavError as exc:
        out.update(status="error", seconds=time.perf_counter() - start,
                   message=f"{type(exc).__name__}: {exc}")
        return out
    out.update(
        value=plan.value,
        upper_bound=plan.upper_bound if plan.status in CERTIFIED else math.nan,
        status=str(plan.status), seconds=plan.seconds, message=plan.message,
    )
    if _gap(out) > tol and problem.N <= 200 and jump_time_limit > 0:
        _jump_tighten(problem, plan, out, tol, jump_time_limit)
        out["seconds"] = time.perf_counter() - start
    return out


def _gap(out: dict[str, Any]) -> float:
    """Relative gap of a bracket dict (``inf`` when the bound is missing)."""
    v, ub = float(out["value"]), float(out["upper_bound"])
    if not (math.isfinite(v) and math.isfinite(ub)):
        return math.inf
    return (ub - v) / max(abs(v), 1e-300)


def _jump_tighten(problem: DistanceProblem, plan: Plan, out: dict[str, Any], tol: float,
                  time_limit: float) -> None:
    """Update ``out`` in place with the jump-class certificate where it applies and helps."""
    from optnav.solvers.continuous.certificate.jump import decline_reason, jump_certify

    if decline_reason(problem):
        return
    cert = jump_certify(problem, [np.asarray(plan.distance, dtype=float)], tol=tol,
                        time_limit=time_limit)
    if cert.x is not None and cert.value > out["value"]:
        out["value"] = cert.value
    if math.isfinite(cert.bound):
        ub = out["upper_bound"]
        out["upper_bound"] = cert.bound if math.isnan(ub) else min(float(ub), cert.bound)
    out["upper_bound"] = max(float(out["upper_bound"]), float(out["value"]))
    out["status"] = "optimal" if _gap(out) <= tol else "bracketed"
    out["message"] = f"{out['message']}; {cert.detail} (gap {_gap(out):.3g})"


def _nested_status(small: pd.Series, big: pd.Series) -> str:
    """Compare a sub-class ``small`` with a super-class ``big``: ok / VIOLATED / undetermined."""
    def interval(r: pd.Series) -> tuple[float, float]:
        if r["status"] == "infeasible":
            return -math.inf, -math.inf
        lo = r["V_lower"] if np.isfinite(r["V_lower"]) else -math.inf
        hi = r["V_upper"] if not math.isnan(r["V_upper"]) else math.inf
        return float(lo), float(hi)

    s_lo, s_hi = interval(small)
    b_lo, b_hi = interval(big)
    scale = max([1.0, *(abs(x) for x in (s_lo, s_hi, b_lo, b_hi) if math.isfinite(x))])
    tol = NEST_RTOL * scale
    if s_hi <= b_lo + tol:
        return "ok"
    if s_lo > b_hi + tol:
        return "VIOLATED"
    return "undetermined"


def check_nesting(table: pd.DataFrame) -> pd.DataFrame:
    """Check that ``V`` is non-decreasing along nested classes.

    For every cell, compares it with every cell of the grid that is a sub-class along one axis:
    same ``N_e`` and ``n_e'`` dividing ``n_e`` (column ``monotone_n_e``), or same ``n_e`` and
    ``N_e'`` dividing ``N_e`` (column ``monotone_N_e``). The result is ``"ok"`` when every such
    comparison is proven by the brackets, ``"VIOLATED"`` when one is refuted, ``"undetermined"``
    when some cannot be decided, and ``""`` when the cell has no nested sub-class in the grid.

    Parameters
    ----------
    table : DataFrame
        One instance's cells, with columns ``n_e, N_e, status, V_lower, V_upper``.

    Returns
    -------
    DataFrame
        A copy with the two ``monotone_*`` columns set.
    """
    _check_table("table", table, ("n_e", "N_e", "status", "V_lower", "V_upper"))
    out = table.copy()
    cells = {(int(r.n_e), int(r.N_e)): r for _, r in out.iterrows()}
    for axis in ("n_e", "N_e"):
        col: list[str] = []
        for _, r in out.iterrows():
            n, m = int(r.n_e), int(r.N_e)
            if axis == "n_e":
                subs = [cells[(k, m)] for k in sorted({a for a, b in cells if b == m})
                        if k < n and n % k == 0]
            else:
                subs = [cells[(n, k)] for k in sorted({b for a, b in cells if a == n})
                        if k < m and m % k == 0]
            if not subs:
                col.append("")
                continue
            verdicts = {_nested_status(s, r) for s in subs}
            col.append("VIOLATED" if "VIOLATED" in verdicts
                       else "undetermined" if "undetermined" in verdicts else "ok")
        out[f"monotone_{axis}"] = col
    return out


def nested_lower_bounds(table: pd.DataFrame) -> pd.Series:
    """Best known lower bound on each cell's optimum, using the plans of its nested sub-classes.

    Class ``(a, b)`` is a subset of ``(n, m)`` when ``a | n`` and ``b | m``, so every feasible
    plan found for ``(a, b)`` is feasible in ``(n, m)``: ``max V_lower`` over the sub-classes in
    the grid (the cell itself included) is a rigorous lower bound. It tightens the brackets of
    cells the exact solver could not finish.

    Parameters
    ----------
    table : DataFrame
        One instance's cells (columns ``n_e, N_e, V_lower``).

    Returns
    -------
    Series
        Aligned with ``table``; ``nan`` when no sub-class has a feasible plan.
    """
    _check_table("table", table, ("n_e", "N_e", "V_lower"))
    cells = list(zip(table["n_e"].astype(int), table["N_e"].astype(int), table["V_lower"],
                     strict=True))
    out = []
    for n, m, _ in cells:
        vals = [v for a, b, v in cells if n % a == 0 and m % b == 0 and not math.isnan(v)]
        out.append(max(vals) if vals else math.nan)
    return pd.Series(out, index=table.index, dtype=float)


def fit_rates(table: pd.DataFrame) -> pd.DataFrame:
    """Least-squares log-log slopes of the gap: along ``n_e`` at fixed ``N_e``, and vice versa.

    Only cells with an exact ``V`` and a resolved gap (``gap_resolved``: the gap exceeds ten
    times the uncertainty of ``V*``) enter; a line needs at least two such cells. A slope of
    ``-1`` means ``gap ~ 1/n_e``. At a fixed ``N_e`` the gap cannot fall below the gap of the
    ``N_e``-interval class with continuous rates, so long lines flatten: read the slopes with
    the table.

    Parameters
    ----------
    table : DataFrame
        Output of :func:`convergence_study` (one or more instances).

    Returns
    -------
    DataFrame
        Columns :data:`RATE_COLUMNS`, one row per fitted line.
    """
    _check_table("table", table, ("instance", "n_e", "N_e", "gap", "gap_resolved"))
    rows: list[dict[str, Any]] = []
    usable = table[table["gap_resolved"].astype(bool)]
    for instance, sub in usable.groupby("instance", sort=False):
        for along, fixed in (("n_e", "N_e"), ("N_e", "n_e")):
            for value, line in sub.groupby(fixed):
                line = line.sort_values(along)
                if len(line) < 2:
                    continue
                x = np.log(line[along].to_numpy(float))
                y = np.log(line["gap"].to_numpy(float))
                slope, intercept = np.polyfit(x, y, 1)
                rows.append({
                    "instance": instance, "along": along, "fixed": fixed,
                    "fixed_value": int(value), "slope": float(slope),
                    "intercept": float(intercept), "n_points": len(line),
                    "x_min": int(line[along].min()), "x_max": int(line[along].max()),
                })
    return pd.DataFrame(rows, columns=list(RATE_COLUMNS))


def convergence_study(
    problem: DistanceProblem,
    n_e_values: Sequence[int] = DEFAULT_N_E,
    N_e_values: Sequence[int] = DEFAULT_N_E_INTERVALS,
    *,
    instance: str = "problem",
    method: str = "auto",
    time_limit_per_cell: float | None = 30.0,
    max_candidates: int = 2 * 10**6,
    continuous_tol: float = 1e-6,
    progress: bool = False,
    max_labels_per_cell: int | None = None,
    jump_time_limit: float = 600.0,
) -> pd.DataFrame:
    """Measure Theorem 1 on a grid of discrete classes: ``V(n_e, N_e)`` against ``V*``.

    Parameters
    ----------
    problem : DistanceProblem
    n_e_values : sequence of int
        Rate resolutions; doubling values give nested classes (e.g. ``1, 2, 4, 8``).
    N_e_values : sequence of int
        Interval counts; only values dividing each other nest (e.g. ``1, 2, 5, 10, 25, 50``).
    instance : str
        Label stored in the ``instance`` column.
    method : str
        ``"auto"`` (the ``"exact"`` solver) or any registered discrete method.
    time_limit_per_cell : float or None, seconds
        Passed to the solvers that take a ``time_limit``; past it the cell is a bracket.
        ``None`` (or ``inf``): no wall-clock limit, so the table does not depend on the
        machine's speed.
    max_candidates : int
        Complete search refuses classes with more profiles (the cell is then ``not_run``).
    continuous_tol : float
        Relative gap target of the continuous solver.
    progress : bool
        Show a tqdm progress bar over the cells (only when stderr is a terminal).
    max_labels_per_cell : int, optional
        Passed to the solvers that take a ``max_labels`` cap (a deterministic work limit);
        past it the cell is a bracket.
    jump_time_limit : float, seconds
        Budget of the jump-class bound that tightens an uncertified ``V*`` (see
        :func:`continuous_bracket`); ``0`` skips it.

    Returns
    -------
    DataFrame
        One row per cell, columns :data:`CELL_COLUMNS`:

        * ``V``: the exact optimum (``nan`` unless ``status == "optimal"``);
        * ``V_lower <= V <= V_upper``: the bracket of the cell's own solve (``V_upper = inf``
          when no bound is known);
        * ``V_lower_nested``: the best plan of any nested sub-class in the grid
          (:func:`nested_lower_bounds`);
        * ``V_star``: the best known feasible value of the continuous problem (``nan`` when no
          continuous solver ran; then ``V_star_lower`` is the best discrete value, a valid
          lower bound only), bracketed by ``V_star_lower <= sup <= V_star_upper``;
        * ``gap = V_star - V`` and its rigorous interval ``[gap_lower, gap_upper]``;
        * the nesting checks of :func:`check_nesting`.

        ``attrs["rates"]`` holds :func:`fit_rates`'s table
        and ``attrs["continuous"]`` the continuous solver's summary.

    Raises
    ------
    InvalidParameterError
        For an invalid grid, method or limit.
    """
    if not isinstance(problem, DistanceProblem):
        raise InvalidParameterError("problem", problem, "must be a DistanceProblem")
    n_e_vals = _as_class_values("n_e_values", n_e_values)
    N_e_vals = _as_class_values("N_e_values", N_e_values)
    cells = [(n, m) for m in N_e_vals for n in n_e_vals]
    solver = _pick_method(method)
    tol = real("continuous_tol", continuous_tol, lo=0.0, lo_open=True)
    limits = _cell_limits(time_limit_per_cell, max_labels_per_cell, max_candidates)
    jump_limit = real("jump_time_limit", jump_time_limit, lo=0.0)
    cont, rows = _run_grid(problem, cells, solver, limits, tol, instance, progress, jump_limit)
    table = pd.DataFrame(rows)
    table.insert(0, "instance", instance)
    table = _add_gap_columns(table, cont)
    table["monotone_n_e"] = ""
    table["monotone_N_e"] = ""
    table = check_nesting(table)
    table = table[list(CELL_COLUMNS)]
    table.attrs["continuous"] = cont
    table.attrs["rates"] = fit_rates(table).to_dict("records")
    return table


def _cell_limits(
    time_limit: float | None, max_labels: int | None, max_candidates: int
) -> dict[str, Any]:
    """The per-cell work limits as solver options (validated; unset ones left out)."""
    limits: dict[str, Any] = {
        "max_candidates": integer("max_candidates", max_candidates, lo=1, reason="must be a positive integer")
    }
    if time_limit is not None and time_limit != math.inf:  # inf: no limit, as None
        limits["time_limit"] = real("time_limit_per_cell", time_limit, lo=0.0, lo_open=True)
    if max_labels is not None:
        limits["max_labels"] = integer("max_labels_per_cell", max_labels, lo=1,
                                       reason="must be a positive integer")
    return limits


def _run_grid(
    problem: DistanceProblem,
    cells: list[tuple[int, int]],
    method: str,
    limits: dict[str, Any],
    tol: float,
    instance: str,
    progress: bool,
    jump_limit: float = 600.0,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The continuous bracket, then one row per cell, with an optional progress bar."""
    bar = None
    if progress and sys.stderr.isatty():  # no carriage-return lines in logs
        from tqdm.auto import tqdm

        bar = tqdm(total=len(cells) + 1, desc=f"converge {instance}", unit="cell")
    rows: list[dict[str, Any]] = []
    try:
        cont = continuous_bracket(problem, tol, jump_time_limit=jump_limit)
        if bar is not None:
            bar.update(1)
        for n, m in cells:
            rows.append(_solve_cell(problem, n, m, method, limits))
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return cont, rows


def _add_gap_columns(table: pd.DataFrame, cont: dict[str, Any]) -> pd.DataFrame:
    """The ``V*`` bracket, the gaps with their rigorous intervals, and ``gap_resolved``."""
    feasible_lower = table["V_lower"].max(skipna=True)
    known = [x for x in (cont["value"], feasible_lower) if not math.isnan(x)]
    s_lo = max(known) if known else math.nan
    s_hi = float(cont["upper_bound"])
    table["V_star"] = s_lo if not math.isnan(cont["value"]) else math.nan
    table["V_star_lower"] = s_lo
    table["V_star_upper"] = s_hi
    table["gap"] = table["V_star"] - table["V"]
    table["V_lower_nested"] = nested_lower_bounds(table)
    table["gap_lower"] = np.maximum(0.0, s_lo - table["V_upper"])
    table["gap_upper"] = s_hi - table["V_lower_nested"]
    table["rel_gap"] = table["gap"] / s_lo if s_lo else math.nan
    uncertainty = s_hi - s_lo if math.isfinite(s_hi) else math.inf
    table["gap_resolved"] = (
        (table["status"] == "optimal")
        & np.isfinite(table["gap"])
        & (table["gap"] > 10.0 * max(uncertainty, 1e-12 * abs(s_lo)))
    )
    return table


def to_markdown(table: pd.DataFrame, *, digits: int = 6) -> str:
    """A Markdown table of the cells (exact values, brackets stated as such).

    Parameters
    ----------
    table : DataFrame
        Output of :func:`convergence_study`.
    digits : int
        Significant digits shown.
    """
    _check_table("table", table, CELL_COLUMNS)
    def num(x: float) -> str:
        if x is None or (isinstance(x, float) and math.isnan(x)):
            return "–"
        if math.isinf(x):
            return "∞" if x > 0 else "−∞"
        return f"{x:.{digits}g}"

    lines = [
        "| instance | n_e | N_e | status | V (or bracket) | V* bracket | gap V*−V | rigorous gap "
        "| nested n_e | nested N_e | s |",
        "|---|---:|---:|---|---|---|---|---|---|---|---:|",
    ]
    for _, r in table.iterrows():
        if r["status"] == "optimal":
            v = num(r["V"])
        elif r["status"] == "bracketed":
            lo = max(r["V_lower"], r.get("V_lower_nested", r["V_lower"]))
            v = f"[{num(lo)}, {num(r['V_upper'])}] (bracket)"
        else:
            v = str(r["status"])
        star = f"[{num(r['V_star_lower'])}, {num(r['V_star_upper'])}]"
        gap_iv = f"[{num(r['gap_lower'])}, {num(r['gap_upper'])}]"
        lines.append(
            f"| {r['instance']} | {r['n_e']} | {r['N_e']} | {r['status']} | {v} | {star} "
            f"| {num(r['gap'])} | {gap_iv} | {r['monotone_n_e']} | {r['monotone_N_e']} "
            f"| {num(r['seconds'])} |"
        )
    return "\n".join(lines) + "\n"
