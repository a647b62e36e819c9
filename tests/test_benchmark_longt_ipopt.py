"""The CasADi+IPOPT peer of the long-T benchmark works on optnav's exact reduction."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from benchmarks.continuous import _evaluate
from benchmarks.continuous_longt import LONGT_GEOMETRIES, longt_problem
from optnav.solvers.continuous.reduction import rate_limit, total_risk

ca = pytest.importorskip("casadi")

from benchmarks.longt_ipopt import build, solve_from, symbolic_total_risk  # noqa: E402


@settings(max_examples=40, deadline=None, derandomize=True)
@given(geometry=st.sampled_from(LONGT_GEOMETRIES), N=st.integers(2, 300),
       near_d2=st.booleans(), seed=st.integers(0, 2**31 - 1))
def test_symbolic_risk_is_the_reduction_risk(geometry: str, N: int, near_d2: bool,
                                             seed: int) -> None:
    """The graph's risk (cut off at D2) equals ``reduction.total_risk`` to 1e-12 relative on
    rate-feasible paths, also ones that cross D2, hold at it or stay above it."""
    p = longt_problem(geometry, N)
    r = rate_limit(p)
    rng = np.random.default_rng(seed)
    kinds = rng.integers(0, 4, N)
    steps = np.select([kinds == 0, kinds == 1, kinds == 2], [-r, 0.0, r],
                      rng.uniform(-r, r, N))
    start = p.D2 - 3 * r if near_d2 else p.d0
    x = np.maximum(start + np.concatenate([[0.0], np.cumsum(steps)]), p.D1)
    if near_d2:
        x[N // 2:] = np.maximum(x[N // 2:], p.D2)  # a hold at or above D2
        for k in range(1, N + 1):  # back within the rate limit, sample by sample
            x[k] = min(max(x[k], x[k - 1] - r), x[k - 1] + r)
    assert np.all(np.abs(np.diff(x)) <= r * (1 + 1e-12))
    exact = total_risk(p, x)
    assert math.isclose(symbolic_total_risk(p, x), exact, rel_tol=1e-12, abs_tol=0.0)
    assert math.isclose(symbolic_total_risk(p, x, lifted=True), exact, rel_tol=1e-12,
                        abs_tol=0.0)


def test_ipopt_from_the_retreat_start_is_feasible_and_not_worse_than_it() -> None:
    """A local IPOPT answer on the exp-reception instance: feasible by optnav's evaluator and
    at least the retreat start's value (IPOPT improves on a feasible start there)."""
    from optnav.solvers.continuous.reduction import retreat_profile

    p = longt_problem("exp-reception", 60)
    nlp = build(p)
    x0 = retreat_profile(p)
    out = solve_from(nlp, x0)
    value, feasible, risk = _evaluate(p, out["x"])
    assert out["success"] and feasible and risk <= p.eps * (1 + 1e-9)
    assert value >= float(np.sum(p.reception(x0)))
    assert out["x"][0] == pytest.approx(p.d0, abs=1e-12)
