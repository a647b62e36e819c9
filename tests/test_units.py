"""Unit changes: the same window in other units gives the same plan, up to the units (issue 12).

The paper's window is restated with lengths multiplied by ``metres`` (1e3 for millimetres) and
times by ``seconds`` (1/3600 for hours). Every quantity then changes by a known factor:
distances by ``metres``, times by ``seconds``, rates by ``metres/seconds``, the risk (an
integral over time of a rate per second) by ``seconds``; ``P`` is the same function of the
physical distance (``ReciprocalReception(offset=1.2*m, scale=m)``), so the value does not
change. Each solver must return the same status and the same numbers to 1e-9 relative
(docs/guide/numerics.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import optnav
from optnav.errors import InfeasibleError, ScaleError
from optnav.models import ReciprocalReception, ReciprocalRisk

RTOL = 1e-9

#: (label, length factor, time factor): the unit systems of the issue.
UNITS = [
    ("mm", 1e3, 1.0),
    ("um", 1e6, 1.0),
    ("hours", 1.0, 1.0 / 3600.0),
    ("mm+hours", 1e3, 1.0 / 3600.0),
    ("km+ms", 1e-3, 1e3),
]

#: (method, options): brute, exact on a few classes, continuous.
SOLVERS = [
    ("brute", {"n_e": 5, "N_e": 5}),
    ("exact", {"n_e": 5, "N_e": 5}),
    ("exact", {"n_e": 3, "N_e": 7}),
    ("exact", {"n_e": 8, "N_e": 3}),
    ("continuous", {}),
]


def in_units(metres: float, seconds: float, **changes: Any) -> optnav.DistanceProblem:
    """The paper's window (with ``changes`` in metres and seconds) in other units."""
    p = optnav.paper_problem(**changes)
    return optnav.DistanceProblem(
        d0=p.d0 * metres, T=p.T * seconds, N=p.N, D1=p.D1 * metres, D2=p.D2 * metres,
        h=p.h * metres / seconds, eps=p.eps * seconds,
        reception=ReciprocalReception(offset=1.2 * metres, scale=metres),
        risk=ReciprocalRisk(scale=metres),
    )


def rel(a: Any, b: Any) -> float:
    """Largest relative difference of two arrays (or numbers)."""
    a_, b_ = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a_ - b_) / np.maximum(np.abs(b_), 1e-300)))


def assert_same_plan(base: optnav.Plan, plan: optnav.Plan, metres: float, seconds: float) -> None:
    """``plan`` (in other units) is ``base`` (in metres and seconds) up to the units."""
    assert plan.status == base.status
    assert rel(plan.value, base.value) <= RTOL
    assert rel(plan.risk / seconds, base.risk) <= RTOL
    assert rel(plan.distance / metres, base.distance) <= RTOL
    assert plan.knot_times.shape == base.knot_times.shape
    assert rel(plan.knot_values / metres, base.knot_values) <= RTOL
    np.testing.assert_allclose(plan.knot_times / seconds, base.knot_times, rtol=RTOL,
                               atol=RTOL * base.problem.T)
    if np.isfinite(base.upper_bound):
        assert rel(plan.upper_bound, base.upper_bound) <= RTOL
    if base.rates is not None:
        assert plan.rates is not None
        np.testing.assert_allclose(plan.rates * seconds / metres, base.rates, rtol=RTOL,
                                   atol=RTOL * base.problem.h)


_BASE: dict[tuple[str, str, str], optnav.Plan] = {}


def base_plan(method: str, options: dict[str, Any], **changes: Any) -> optnav.Plan:
    """The plan in metres and seconds (solved once per test session)."""
    key = (method, repr(sorted(options.items())), repr(sorted(changes.items())))
    if key not in _BASE:
        _BASE[key] = optnav.solve(in_units(1.0, 1.0, **changes), method=method, **options)
    return _BASE[key]


@pytest.mark.parametrize("method, options", SOLVERS, ids=lambda v: v if isinstance(v, str) else
                         "-".join(f"{k}{x}" for k, x in v.items()) or "default")
@pytest.mark.parametrize("label, metres, seconds", UNITS, ids=[u[0] for u in UNITS])
def test_paper_window_in_other_units(label: str, metres: float, seconds: float, method: str,
                                     options: dict[str, Any]) -> None:
    base = base_plan(method, options)
    plan = optnav.solve(in_units(metres, seconds), method=method, **options)
    assert_same_plan(base, plan, metres, seconds)


@pytest.mark.parametrize("method, options", [("brute", {"n_e": 3, "N_e": 5}),
                                             ("exact", {"n_e": 5, "N_e": 5})], ids=["brute", "exact"])
@pytest.mark.parametrize("label, metres, seconds", UNITS, ids=[u[0] for u in UNITS])
def test_window_reaching_D2_in_other_units(label: str, metres: float, seconds: float, method: str,
                                           options: dict[str, Any]) -> None:
    """From d0 = 100 m with eps = 0.35 the plans cross D2 = 110 m (the risk rate's jump)."""
    base = base_plan(method, options, d0=100.0, eps=0.35)
    assert float(np.max(base.knot_values)) > 110.0
    plan = optnav.solve(in_units(metres, seconds, d0=100.0, eps=0.35), method=method, **options)
    assert_same_plan(base, plan, metres, seconds)


@pytest.mark.parametrize("method, options", [("brute", {"n_e": 3, "N_e": 3}),
                                             ("exact", {"n_e": 3, "N_e": 3}), ("continuous", {})],
                         ids=["brute", "exact", "continuous"])
@pytest.mark.parametrize("label, metres, seconds", UNITS, ids=[u[0] for u in UNITS])
def test_infeasible_budget_in_other_units(label: str, metres: float, seconds: float, method: str,
                                          options: dict[str, Any]) -> None:
    """eps = 0.5 is below every admissible risk: the same refusal, its min_risk in new units."""
    def min_risk(metres: float, seconds: float) -> float:
        problem = in_units(metres, seconds).replace(eps=0.5 * seconds)
        with pytest.raises(InfeasibleError) as info:
            optnav.solve(problem, method=method, **options)
        assert info.value.min_risk > problem.eps
        return float(info.value.min_risk)

    assert rel(min_risk(metres, seconds) / seconds, min_risk(1.0, 1.0)) <= RTOL


@pytest.mark.parametrize("label, metres, seconds", UNITS, ids=[u[0] for u in UNITS])
def test_scale_refusal_is_unit_free(label: str, metres: float, seconds: float) -> None:
    """The refusal depends on the dimensionless h*delta/d_max only: the same in every unit."""
    # h = 1e-11 m/s over delta = 1 s against 50 m: 2e-13, below the limit of about 2.2e-12
    tiny = in_units(metres, seconds).replace(h=1e-11 * metres / seconds)
    assert rel(tiny.rate_step_ratio, 1e-11 / (50.0 + 50e-11)) <= 1e-12
    for method, options in SOLVERS:
        with pytest.raises(ScaleError, match=r"h\*delta/d_max"):
            optnav.solve(tiny, method=method, **options)


@settings(derandomize=True, max_examples=25, deadline=None)
@given(
    metres=st.floats(1e-4, 1e8),
    seconds=st.floats(1e-5, 1e5),
    eps=st.sampled_from([0.9, 0.95, 1.2]),
)
def test_any_unit_change_gives_the_same_discrete_optimum(metres: float, seconds: float,
                                                         eps: float) -> None:
    """Arbitrary (not power-of-ten) unit factors: exact (4, 3) is the same plan to 1e-9."""
    options = {"n_e": 4, "N_e": 3}
    base = base_plan("exact", options, eps=eps)
    plan = optnav.solve(in_units(metres, seconds, eps=eps), method="exact", **options)
    assert_same_plan(base, plan, metres, seconds)
