"""Complete search over all ``(2 n_e + 1) ** N_e`` rate profiles: the paper's method (section 4).

Candidates are enumerated in chunks (memory stays bounded at any size) and each is evaluated
directly: its knots by a cumulative sum, ``P`` at every sample, the exact risk of every piece.
This deliberately shares nothing with the exact solver's stage tables, so that the two check
each other.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from optnav._validate import integer, time_limit_seconds
from optnav.errors import InfeasibleError, ProblemTooLargeError, TimeLimitError
from optnav.evaluate import piece_risk
from optnav.plan import Plan, Status
from optnav.problem import DistanceProblem
from optnav.solvers._deadline import Deadline
from optnav.solvers.discrete.common import (
    BOUNDARY_RTOL,
    DISTANCE_SLACK,
    evaluator_accepts,
    plan_from_rates,
    rate_grid,
    risk_threshold,
    sample_layout,
)

__all__ = ["DEFAULT_MAX_CANDIDATES", "solve_brute"]

#: Default refusal threshold; (2n_e+1)^N_e above this raises ProblemTooLargeError.
DEFAULT_MAX_CANDIDATES = 10**8
#: Floats held per chunk and array; bounds memory (a few arrays of this size, well under 1 GiB)
#: and the time between two deadline checks (one chunk evaluates ``P`` at this many samples:
#: about 0.16 s for the costliest fuzz model, an acoustic preset at 0.6 us a value under load).
_CHUNK_FLOATS = 2**18


def _count(n_e: int, N_e: int, max_candidates: Any) -> int:
    """``(2 n_e + 1) ** N_e``, refused above ``max_candidates`` (default
    :data:`DEFAULT_MAX_CANDIDATES`) with :class:`~optnav.errors.ProblemTooLargeError`."""
    K = 2 * n_e + 1
    if max_candidates is None:
        limit = DEFAULT_MAX_CANDIDATES
    else:
        limit = integer("max_candidates", max_candidates, lo=1)
    # K**N_e can have millions of digits (seconds to compute): refuse by logarithms first.
    log_count = N_e * math.log10(K)
    if log_count > 4000:
        raise ProblemTooLargeError(
            "candidate profiles", math.inf, limit,
            f"(2*n_e+1)**N_e = {K}**{N_e} ~ 10**{log_count:.1f}; use method='exact' or a smaller class",
        )
    count = K**N_e
    if count > limit:
        raise ProblemTooLargeError(
            "candidate profiles", count, limit,
            "pass max_candidates to raise the limit, or use method='exact'",
        )
    return count


def _evaluate_chunk(problem: DistanceProblem, rates: NDArray[np.float64], seg: NDArray[np.int64],
                    offset: NDArray[np.float64]
                    ) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
    """Admissibility, value and risk of a chunk of rate profiles ``rates`` (n, N_e).

    Knots by a cumulative sum, ``P`` at every sample, the exact risk of every piece; value
    ``-inf`` and risk ``inf`` on inadmissible rows (models are only defined, and validated, on
    ``[D1, d_max]``: only admissible rows are evaluated). Each is (n,).
    """
    n, N_e = rates.shape
    de = problem.T / N_e
    knots = np.empty((n, N_e + 1))
    knots[:, 0] = problem.d0
    np.cumsum(rates * de, axis=1, out=knots[:, 1:])
    knots[:, 1:] += problem.d0
    ok = knots.min(axis=1) >= problem.D1 * (1 - DISTANCE_SLACK)
    if problem.rate_bound is not None:
        ok &= np.asarray(
            problem.rate_bound.admissible(knots[:, :-1], knots[:, 1:], rates), dtype=bool
        ).all(axis=1)
    value = np.full(n, -np.inf)
    risk = np.full(n, np.inf)
    if ok.any():
        k_ok, r_ok = knots[ok], rates[ok]
        samples = k_ok[:, seg] + r_ok[:, seg] * offset
        value[ok] = problem.reception(samples).sum(axis=1)
        risk[ok] = piece_risk(problem, k_ok[:, :-1], k_ok[:, 1:], de).sum(axis=1)
    return ok, value, risk


def _best_in_chunk(problem: DistanceProblem, rates: NDArray[np.float64], value: NDArray[np.float64],
                   risk: NDArray[np.float64], ok: NDArray[np.bool_], above: float) -> int:
    """Row of the best candidate of a chunk whose value exceeds ``above``, or -1.

    Rows clearly within the budget count as feasible; rows within :data:`BOUNDARY_RTOL` of it
    are decided by the evaluator (best value first), so brute accepts exactly its plans.
    """
    thr = risk_threshold(problem)
    sure = ok & (risk <= thr * (1 - BOUNDARY_RTOL))
    near = ok & ~sure & (risk <= thr * (1 + BOUNDARY_RTOL))
    best = np.where(sure, value, -np.inf)
    i = int(np.argmax(best))
    best_v = max(float(best[i]), above) if sure.any() else above
    found = i if sure.any() and best[i] > above else -1
    cand = np.flatnonzero(near & (value > best_v))
    for j in cand[np.argsort(-value[cand], kind="stable")]:
        if evaluator_accepts(problem, rates[j]):
            return int(j)
    return found


def solve_brute(
    problem: DistanceProblem,
    n_e: int,
    N_e: int,
    *,
    max_candidates: int | None = None,
    time_limit: float | None = None,
    progress: bool | None = None,
) -> Plan:
    """Complete search of the class (eqs. 11-14). See :func:`optnav.solve_discrete`.

    Parameters
    ----------
    problem : DistanceProblem
    n_e, N_e : int
        The class.
    max_candidates : int, optional
        Refusal threshold on ``(2 n_e + 1) ** N_e`` (default :data:`DEFAULT_MAX_CANDIDATES`).
    time_limit : float, optional
        Seconds (``time.perf_counter()``), counted from the call. Checked before every chunk
        of candidates (a chunk holds at most 2**18 sample values, well under a second). At
        the deadline the best feasible profile of the chunks searched is returned with status
        ``BRACKETED`` and ``upper_bound = inf`` (a partial enumeration bounds nothing); with
        none yet, :class:`~optnav.errors.TimeLimitError`. The final verification of the plan
        (one evaluation) is not covered.
    progress : bool, optional
        Progress bar (default: on a terminal for more than 5e6 profiles).

    Raises
    ------
    TimeLimitError
        At the deadline with no feasible profile found yet.
    """
    start = time.perf_counter()
    deadline = Deadline(time_limit_seconds(time_limit))
    K = 2 * n_e + 1
    count = _count(n_e, N_e, max_candidates)
    grid = rate_grid(problem, n_e)
    seg, offset = sample_layout(problem, N_e)
    chunk = max(1, _CHUNK_FLOATS // (problem.N + 1 + N_e))
    powers = K ** np.arange(N_e - 1, -1, -1, dtype=np.int64)
    best_value, best_index = -np.inf, -1
    min_risk = np.inf
    n_feasible = 0
    show = progress if progress is not None else (count > 5 * 10**6 and sys.stderr.isatty())
    bar = None
    if show:
        from tqdm.auto import tqdm

        bar = tqdm(total=count, unit="profile", unit_scale=True, desc="brute", leave=False)
    searched, stopped = 0, False
    try:
        for lo in range(0, count, chunk):
            if deadline.expired():
                stopped = True
                break
            idx = np.arange(lo, min(lo + chunk, count), dtype=np.int64)
            rates = grid[(idx[:, None] // powers) % K]
            ok, value, risk = _evaluate_chunk(problem, rates, seg, offset)
            if ok.any():
                min_risk = min(min_risk, float(risk[ok].min()))
            n_feasible += int((ok & (risk <= risk_threshold(problem))).sum())
            i = _best_in_chunk(problem, rates, value, risk, ok, best_value)
            if i >= 0:
                best_value, best_index = float(value[i]), int(idx[i])
            searched += idx.size
            if bar is not None:
                bar.update(idx.size)
    finally:
        if bar is not None:
            bar.close()
    seconds = time.perf_counter() - start
    if stopped and best_index < 0:
        raise TimeLimitError("brute", deadline.limit, seconds,
                             f"{searched} of {count} profiles searched, none feasible yet")
    if best_index < 0:
        raise InfeasibleError(problem.eps, min_risk, f"rate profiles with n_e={n_e}, N_e={N_e}")
    digits = (best_index // powers) % K
    info: dict[str, Any] = {"candidates": count, "feasible": n_feasible, "searched": searched}
    if stopped:
        info["stopped"] = "time limit"
        return plan_from_rates(
            problem, grid[digits], method="brute", n_e=n_e, N_e=N_e, seconds=seconds,
            claimed_value=best_value, status=Status.BRACKETED, upper_bound=math.inf,
            iterations=searched, info=info,
            message=(f"time limit reached after {seconds:.3g} s: {searched} of {count} profiles "
                     f"searched, {n_feasible} feasible; best so far, no bound"),
        )
    return plan_from_rates(
        problem, grid[digits], method="brute", n_e=n_e, N_e=N_e,
        seconds=seconds, claimed_value=best_value,
        iterations=count, message=f"complete search of {count} profiles, {n_feasible} feasible",
        info=info,
    )
