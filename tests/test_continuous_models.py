"""Every model family through the continuous solver and its certificate.

* the models' derivative bounds (``derivative_bound``, ``second_derivative_bound``) contain
  the sampled derivatives on random intervals (the certificate's second-order cell bounds
  rest on them);
* the second-order cell bounds of :func:`band.second_order_cells` dominate ``phi`` sampled
  finely on each cell, for every family, kinks and jumps included;
* Hypothesis (derandomized) on random instances of every family, including long ``T`` where
  ``D2`` is reachable: the continuous value is never below the exact discrete optimum, and
  its bound never below the value of a feasible path found by an independent random search
  (evaluated by :func:`optnav.evaluate_path`).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import optnav
from optnav.evaluate import evaluate_path
from optnav.models import LogisticReception, PowerRisk
from optnav.problem import DistanceProblem
from optnav.solvers.continuous.certificate.band import HAVE_NUMBA, second_order_cells
from optnav.solvers.continuous.reduction import (
    antiderivative,
    path_knots,
    rate_limit,
    retreat_profile,
    total_risk,
)


def _step(d: np.ndarray) -> np.ndarray:
    return np.where(np.asarray(d) < 40.0, 0.05, 0.01)


def _zero(lo: np.ndarray, hi: np.ndarray) -> tuple[float, float]:
    return 0.0, 0.0


def _step_anti(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return np.where(x < 40.0, 0.05 * x, 2.0 + 0.01 * (x - 40.0))


def family(name: str) -> dict[str, Any]:
    """The model changes of one family (keyword arguments of ``paper_problem``)."""
    return {
        "paper": {},
        "exponential": {"reception": optnav.ExponentialReception(length=30.0)},
        "acoustic": {"reception": optnav.AcousticReception.preset(
            "medium-range-telemetry", nominal_range=60.0)},
        "acoustic-lf": {"reception": optnav.AcousticReception.preset(
            "long-range-lf", nominal_range=60.0)},
        "table": {"reception": optnav.TableReception([10.0, 30.0, 50.0, 70.0, 90.0, 110.0],
                                                     [0.9, 0.75, 0.5, 0.3, 0.15, 0.05])},
        "table-risk": {"risk": optnav.TableRisk([5.0, 20.0, 40.0, 80.0], [0.2, 0.05, 0.02, 0.005])},
        "logistic": {"reception": LogisticReception(midpoint=50.0, width=8.0)},
        "inv-square": {"risk": PowerRisk(scale=10.0, power=2.0)},
        "step": {"risk": optnav.CallableRisk(_step, breakpoints=[40.0], derivative_bound=_zero,
                                             second_derivative_bound=_zero,
                                             antiderivative=_step_anti, name="step")},
        "step-bare": {"risk": optnav.CallableRisk(_step, breakpoints=[40.0], name="step")},
    }[name]


FAMILIES = ("paper", "exponential", "acoustic", "acoustic-lf", "table", "table-risk",
            "logistic", "inv-square", "step", "step-bare")


def long_t(name: str, N: int, frac: float = 0.5, **changes: Any) -> DistanceProblem:
    """``paper_problem(T=N)`` of one family, eps ``frac`` of the way from the risk of always
    retreating to that of always approaching (clamped at ``D1``)."""
    p = optnav.paper_problem(N=N, T=float(N), eps=1.0, **{**family(name), **changes})
    k = np.arange(N + 1.0)
    near = np.maximum(p.D1, p.d0 - k * rate_limit(p))
    lo, hi = total_risk(p, retreat_profile(p)), total_risk(p, near)
    # never the least risk itself (a step risk from d0 below its jump can make both equal)
    return p.replace(eps=max(lo + frac * (hi - lo), lo * (1.0 + 1e-3)))


# -- derivative bounds ---------------------------------------------------------------------
BOUNDED = [
    optnav.ReciprocalReception(),
    optnav.ReciprocalRisk(),
    optnav.ExponentialReception(length=30.0),
    LogisticReception(midpoint=50.0, width=8.0),
    LogisticReception(midpoint=-3.0, width=0.5, p0=0.7),
    PowerRisk(scale=10.0, power=2.0),
    PowerRisk(scale=2.0, power=0.5),
    optnav.TableReception([10.0, 30.0, 50.0, 70.0, 90.0, 110.0], [0.9, 0.75, 0.5, 0.3, 0.15, 0.05]),
    optnav.TableRisk([5.0, 20.0, 40.0, 80.0], [0.2, 0.05, 0.02, 0.005]),
    optnav.AcousticReception.preset("short-range-hf", nominal_range=60.0),
    optnav.AcousticReception.preset("medium-range-telemetry", nominal_range=60.0),
    optnav.AcousticReception.preset("long-range-lf", nominal_range=60.0),
]


def _second(m: Any, x: np.ndarray) -> np.ndarray:
    """``f''`` sampled: the closed form where there is one, else differences of ``f'``."""
    if hasattr(m, "_dpchip"):
        inside = (x >= m.knots[0]) & (x <= m.knots[-1])
        return np.where(inside, m._dpchip.derivative()(np.clip(x, m.knots[0], m.knots[-1])), 0.0)
    return np.asarray(m.second_derivative(x), float)


@pytest.mark.parametrize("model", BOUNDED, ids=[f"{type(m).__name__}-{i}" for i, m in enumerate(BOUNDED)])
def test_derivative_bounds_contain_the_derivatives(model):
    """On 600 random intervals of 1e-3..30 m within 1..200 m, the bounds contain ``f'`` and
    ``f''`` at 301 points of each (the acoustic ``f''`` by differences: 1e-6 relative slack)."""
    rng = np.random.default_rng(7)
    lo = rng.uniform(1.0, 200.0, 600)
    hi = lo + 10.0 ** rng.uniform(-3.0, 1.5, 600)
    x = lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, 301)
    for bound, f in ((model.derivative_bound, model.derivative),
                     (model.second_derivative_bound, lambda d: _second(model, d))):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            L, H = bound(lo, hi)
            v = np.asarray(f(x), float)
        if not np.all(np.isfinite(L)):
            continue  # a model that declares nothing (never unsound)
        slack = 1e-6 * np.max(np.abs(v)) if model.kind == "acoustic" else 1e-12 * np.max(np.abs(v))
        assert np.all(v.min(axis=1) >= L - slack)
        assert np.all(v.max(axis=1) <= H + slack)


def test_models_without_declared_bounds_are_unknown_not_wrong():
    """A bare callable declares only ``f' <= 0``; its curvature is unknown."""
    m = optnav.CallableRisk(lambda d: 1.0 / d)
    L, H = m.derivative_bound(np.array([1.0, 2.0]), np.array([2.0, 3.0]))
    assert np.all(L == -np.inf) and np.all(H == 0.0)
    L2, H2 = m.second_derivative_bound(1.0, 2.0)
    assert L2 == -np.inf and H2 == np.inf


def test_callable_bounds_are_checked():
    with pytest.raises(optnav.InvalidParameterError, match="derivative_bound"):
        optnav.CallableRisk(_step, derivative_bound=3.0)
    with pytest.raises(optnav.InvalidParameterError, match="continuous"):
        optnav.CallableRisk(_step, continuous="yes")
    with pytest.raises(optnav.InvalidParameterError, match="antiderivative"):
        optnav.CallableRisk(_step, antiderivative=1.0)


def test_callable_antiderivative_matches_the_quadrature():
    """A declared antiderivative gives the quadrature's integrals (1e-12 relative) across the
    jump, and marks the integral exact."""
    exact = optnav.CallableRisk(_step, breakpoints=[40.0], antiderivative=_step_anti)
    quad = optnav.CallableRisk(_step, breakpoints=[40.0])
    assert exact.exact_integral and not quad.exact_integral
    rng = np.random.default_rng(1)
    a = rng.uniform(5.0, 100.0, 200)
    b = a + 10.0 ** rng.uniform(-3.0, 1.5, 200)
    np.testing.assert_allclose(exact.integral(a, b), quad.integral(a, b), rtol=1e-11, atol=1e-15)


def test_power_and_logistic_models():
    """Closed forms against quadrature; TOML round trip; typed errors."""
    from scipy.integrate import quad

    c = PowerRisk(scale=10.0, power=2.0)
    assert c.integral(10.0, 20.0) == pytest.approx(quad(lambda d: 10.0 / d**2, 10.0, 20.0)[0], rel=1e-14)
    c1 = PowerRisk(scale=3.0, power=1.0)
    assert c1.reciprocal_scale == 3.0 and c.reciprocal_scale is None
    ref = float(optnav.ReciprocalRisk(3.0).integral(2.0, 5.0))
    assert float(c1.integral(2.0, 5.0)) == pytest.approx(ref, rel=1e-15)
    assert optnav.model_from_dict("risk", c.to_dict()) == c
    m = LogisticReception(midpoint=50.0, width=8.0, p0=0.9)
    assert optnav.model_from_dict("reception", m.to_dict()) == m
    assert float(m(50.0)) == pytest.approx(0.45)
    d = np.linspace(0.0, 120.0, 50)
    num = (m(d + 1e-5) - m(d - 1e-5)) / 2e-5
    np.testing.assert_allclose(m.derivative(d), num, rtol=1e-6, atol=1e-12)
    for bad in (dict(width=0.0), dict(p0=1.5), dict(midpoint=math.nan)):
        with pytest.raises(optnav.InvalidParameterError):
            LogisticReception(**bad)
    with pytest.raises(optnav.InvalidParameterError, match="power"):
        PowerRisk(power=-1.0)


# -- cell bounds ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", FAMILIES)
def test_second_order_cells_dominate_phi(name):
    """``second_order_cells`` is at least ``phi`` sampled at 401 points of every cell, on cells
    across ``[D1, D2]`` with random half-tent times (kinks at ``D2 - h t``, a step's jump
    and the table's knots inside some cells)."""
    p = long_t(name, 100)
    rng = np.random.default_rng(3)
    n = 400
    width = 10.0 ** rng.uniform(-3.0, 0.3, n)
    lo = rng.uniform(p.D1, p.D2 - width)
    up = lo + width
    t_in, t_out = rng.uniform(0.0, p.delta, n), rng.uniform(0.0, p.delta, n)
    t_out[::5] = 0.0
    lam = 3.0

    def phi(x: np.ndarray, ti: np.ndarray, to: np.ndarray) -> np.ndarray:
        G0 = antiderivative(p, x)
        A = (antiderivative(p, x + p.h * ti) - G0 + antiderivative(p, x + p.h * to) - G0) / p.h
        return np.asarray(p.reception(x), float) - lam * A

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        bound = second_order_cells(p, lam, lo, up, t_in, t_out, phi(lo, t_in, t_out),
                                   phi(up, t_in, t_out))
        s = np.linspace(0.0, 1.0, 401)
        xs = lo[:, None] + width[:, None] * s
        vals = phi(xs, t_in[:, None] + 0 * s, t_out[:, None] + 0 * s)
    ok = np.isfinite(bound)
    if name == "step-bare":
        assert not ok.any()  # no curvature bound declared: first order only
        return
    assert ok.all()
    assert np.all(bound[ok] >= vals.max(axis=1)[ok] - 1e-12 * np.abs(vals).max())


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.floats(-5.0, 5.0), st.floats(-3.0, 3.0), st.floats(0.0, 4.0), st.floats(1e-4, 2.0),
       st.floats(0.0, 1.0))
def test_majorant_max_is_exact_on_its_own_quadratic_and_bounds_concavity(a, b, m, w, frac):
    """``_majorant_max`` is the exact maximum of a quadratic of curvature ``-m`` (its own
    majorant), the endpoint value when the chord is steeper than ``m w/2``, and never below a
    function whose curvature is ``>= -m`` (here a quadratic of curvature ``-m*frac``)."""
    from optnav.solvers.continuous.certificate.band import _majorant_max

    u = np.linspace(0.0, w, 2001)
    for curv in (m, m * frac):
        f = a + b * u - 0.5 * curv * u * u
        got = float(_majorant_max(np.array([f[0]]), np.array([f[-1]]), np.array([w]),
                                  np.array([m]))[0])
        assert got >= f.max() - 1e-12 * (1.0 + abs(f).max())
        if curv == m:  # exact up to the sampling of f and a few ulps
            assert got <= f.max() + 1e-6 * (1.0 + abs(b) * w + m * w * w)
    if abs(b) > m * w:  # steep: the larger endpoint, no curvature term
        f = a + b * u - 0.5 * m * frac * u * u
        got = float(_majorant_max(np.array([f[0]]), np.array([f[-1]]), np.array([w]),
                                  np.array([m]))[0])
        assert got <= max(f[0], f[-1]) + 0.5 * m * w * w * 1e-9 + 1e-12 * (1.0 + abs(f).max())


@pytest.mark.skipif(not HAVE_NUMBA, reason="needs the compiled kernels (the fast extra)")
def test_tube_search_stops_when_first_order_cells_cannot_reach_tol(monkeypatch):
    """A risk callable without derivative bounds gets first-order cells only, whose gap falls
    as 1/m: the tube search stops once even its finest grid cannot reach tol (it refined to
    ``m_max`` before, 15 minutes at N = 1e3) and says so; the bound stays above the plan."""
    from optnav.solvers.continuous.certificate import tube

    calls: list[int] = []
    real = tube.tube_bound

    def counted(*args: Any, **kwargs: Any) -> Any:
        calls.append(int(kwargs.get("m", 64)))
        return real(*args, **kwargs)

    monkeypatch.setattr(tube, "tube_bound", counted)
    risk = optnav.CallableRisk(lambda d: 10.0 / np.asarray(d, float) ** 2,
                               derivative=lambda d: -20.0 / np.asarray(d, float) ** 3,
                               name="inv-square")
    p = long_t("paper", 300, risk=risk)
    plan = optnav.solve(p, method="continuous", tol=1e-6)
    assert plan.status == "bracketed"
    assert plan.upper_bound >= plan.value
    assert max(calls) <= 64  # never refined toward m_max = 1024
    details = " ".join(str(b["detail"]) for b in plan.info["bounds"])
    assert "first-order cells" in details


@pytest.mark.skipif(not HAVE_NUMBA, reason="needs the compiled kernels (the fast extra)")
def test_step_risk_plan_is_polished_in_a_corridor():
    """On a step risk the band DP start holds on grid points 0.1 m off both of its levels
    (just above the jump and D1); the plan is the corridor-polished profile (N = 300: 10.4842
    -> 10.5201, +0.34 %), and a further polish finds nothing."""
    from optnav.solvers.continuous.certificate.corridor import corridor_polish

    p = long_t("step", 300)
    plan = optnav.solve(p, method="continuous", tol=1e-6)
    assert "corridor" in str(plan.info.get("primal", ""))
    _x, again = corridor_polish(p, plan.distance)
    assert again <= plan.value * (1.0 + 1e-9)
    assert plan.value <= plan.upper_bound


@pytest.mark.skipif(not HAVE_NUMBA, reason="needs the compiled kernels (the fast extra)")
def test_table_risk_short_horizon_reaches_the_better_basin():
    """A piecewise-linear table risk at N = 100 (long T): the local routes hold in a basin
    that dips before approaching (2.2447); the optimum's basin retreats first (scipy SLSQP run
    apart from two starts: 2.25452). The budget lattice's path, polished in a corridor, then
    by SLSQP, reaches it; the plan stays admissible and below its bound."""
    p = long_t("table-risk", 100)
    plan = optnav.solve(p, method="continuous", tol=1e-6)
    assert plan.value >= 2.2540
    assert plan.value <= plan.upper_bound
    t, v = path_knots(p, plan.distance)
    ev = evaluate_path(p, t, v)
    assert ev.feasible
    assert "SLSQP" in str(plan.info.get("primal", ""))


def test_slsqp_polish_is_admissible_and_declines_long_horizons():
    """The dense polish returns an admissible profile (rates, D1, budget) from a start that
    is not, and declines above its horizon cap."""
    from optnav.solvers.continuous.backends.slsqp import SLSQP_MAX_N, slsqp_polish

    p = long_t("inv-square", 40)
    start = np.maximum(p.D1, p.d0 - np.arange(p.N + 1.0))  # too fast and over budget
    out = slsqp_polish(p, start, max_iter=30)
    assert out is not None
    x, value = out
    t, v = path_knots(p, x)
    assert evaluate_path(p, t, v).feasible
    assert value == pytest.approx(math.fsum(p.reception(x)), rel=1e-12)
    assert slsqp_polish(long_t("inv-square", SLSQP_MAX_N + 1), start) is None


# -- solver properties ---------------------------------------------------------------------
def _random_feasible(p: DistanceProblem, rng: np.random.Generator, tries: int = 30) -> float:
    """Best value among random rate-feasible walks, each scaled toward the retreat profile
    until the budget holds (an independent search: no solver code)."""
    r = rate_limit(p)
    best = -math.inf
    retreat = retreat_profile(p)
    for _ in range(tries):
        x = np.empty(p.N + 1)
        x[0] = p.d0
        bias = rng.uniform(-1.0, 0.3)
        for k in range(p.N):
            x[k + 1] = min(max(x[k] + r * np.clip(bias + rng.normal(0, 0.5), -1, 1), p.D1), p.D2)
        for w in np.linspace(1.0, 0.0, 11):
            y = np.maximum(w * x + (1 - w) * retreat, p.D1)
            t, v = path_knots(p, y)
            ev = evaluate_path(p, t, v)
            if ev.feasible:
                best = max(best, ev.value)
                break
    return best


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba (extra 'fast') not installed")
@settings(max_examples=8, deadline=None, derandomize=True)
@given(name=st.sampled_from(FAMILIES), N_e=st.sampled_from([3, 4]), per=st.integers(2, 3),
       d0=st.floats(30.0, 105.0), frac=st.floats(0.15, 0.85))
def test_continuous_never_below_exact_discrete(name, N_e, per, d0, frac):
    """Long T (T = N, D2 reachable from every d0 drawn): the continuous plan's value is at
    least the exact discrete optimum at (n_e, N_e) = (3, N_e), and its bound at least both."""
    p = long_t(name, N_e * per, frac, d0=d0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        disc = optnav.solve(p, method="exact", n_e=3, N_e=N_e)
        plan = optnav.solve(p, method="continuous", tol=1e-6)
    assert plan.value >= disc.value * (1 - 1e-9)
    if math.isfinite(plan.upper_bound):
        assert plan.upper_bound >= plan.value * (1 - 1e-12)
        assert plan.upper_bound >= disc.value * (1 - 1e-12)


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba (extra 'fast') not installed")
@settings(max_examples=10, deadline=None, derandomize=True)
@given(name=st.sampled_from(FAMILIES), N=st.integers(6, 14), d0=st.floats(20.0, 105.0),
       frac=st.floats(0.1, 0.9), seed=st.integers(0, 2**16))
def test_bound_never_below_random_feasible_paths(name, N, d0, frac, seed):
    """The continuous bound dominates every feasible random path (independent search)."""
    p = long_t(name, N, frac, d0=d0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        plan = optnav.solve(p, method="continuous", tol=1e-6)
    best = _random_feasible(p, np.random.default_rng(seed))
    if math.isfinite(plan.upper_bound) and math.isfinite(best):
        assert plan.upper_bound >= best * (1 - 1e-12)
