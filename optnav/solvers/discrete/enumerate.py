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

import numpy as np

from optnav._validate import integer
from optnav.errors import InfeasibleError, ProblemTooLargeError
from optnav.evaluate import piece_risk
from optnav.plan import Plan
from optnav.problem import DistanceProblem
from optnav.solvers.discrete.common import (
    DISTANCE_SLACK,
    RISK_SLACK,
    plan_from_rates,
    rate_grid,
    sample_layout,
)

__all__ = ["DEFAULT_MAX_CANDIDATES", "solve_brute"]

#: Default refusal threshold; (2n_e+1)^N_e above this raises ProblemTooLargeError.
DEFAULT_MAX_CANDIDATES = 10**8
#: Floats held per chunk and array; bounds memory (a few arrays of this size, well under 1 GiB).
_CHUNK_FLOATS = 2**22


def solve_brute(
    problem: DistanceProblem,
    n_e: int,
    N_e: int,
    *,
    max_candidates: int | None = None,
    progress: bool | None = None,
) -> Plan:
    """Complete search of the class (eqs. 11-14). See :func:`optnav.solve_discrete`."""
    start = time.perf_counter()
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
    grid = rate_grid(problem, n_e)
    de = problem.T / N_e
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
    try:
        for lo in range(0, count, chunk):
            idx = np.arange(lo, min(lo + chunk, count), dtype=np.int64)
            digits = (idx[:, None] // powers) % K
            rates = grid[digits]
            knots = np.empty((idx.size, N_e + 1))
            knots[:, 0] = problem.d0
            np.cumsum(rates * de, axis=1, out=knots[:, 1:])
            knots[:, 1:] += problem.d0
            ok = knots.min(axis=1) >= problem.D1 * (1 - DISTANCE_SLACK)
            if problem.rate_bound is not None:
                ok &= np.asarray(
                    problem.rate_bound.admissible(knots[:, :-1], knots[:, 1:], rates), dtype=bool
                ).all(axis=1)
            # Models are only defined (and validated) on [D1, d_max]: evaluate admissible rows only.
            value = np.full(idx.size, -np.inf)
            risk = np.full(idx.size, np.inf)
            if ok.any():
                k_ok, r_ok = knots[ok], rates[ok]
                samples = k_ok[:, seg] + r_ok[:, seg] * offset
                value[ok] = problem.reception(samples).sum(axis=1)
                risk[ok] = piece_risk(problem, k_ok[:, :-1], k_ok[:, 1:], de).sum(axis=1)
                min_risk = min(min_risk, float(risk[ok].min()))
            feas = ok & (risk <= problem.eps * (1 + RISK_SLACK))
            n_feasible += int(feas.sum())
            if feas.any():
                masked = np.where(feas, value, -np.inf)
                i = int(np.argmax(masked))
                if masked[i] > best_value:
                    best_value, best_index = float(masked[i]), int(idx[i])
            if bar is not None:
                bar.update(idx.size)
    finally:
        if bar is not None:
            bar.close()
    if best_index < 0:
        raise InfeasibleError(problem.eps, min_risk, f"rate profiles with n_e={n_e}, N_e={N_e}")
    digits = (best_index // powers) % K
    return plan_from_rates(
        problem, grid[digits], method="brute", n_e=n_e, N_e=N_e,
        seconds=time.perf_counter() - start, claimed_value=best_value,
        iterations=count, message=f"complete search of {count} profiles, {n_feasible} feasible",
        info={"candidates": count, "feasible": n_feasible},
    )
