"""Tests of the continuous solver: reduction, certificate, public API, failures."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

import optnav
from optnav import InfeasibleError, InvalidParameterError, SolverError
from optnav.evaluate import evaluate_path
from optnav.plan import CERTIFIED, Status
from optnav.solvers.continuous import solve as solve_mod
from optnav.solvers.continuous import solve_continuous
from optnav.solvers.continuous.reduction import (
    path_knots,
    rate_limit,
    retreat_profile,
    tent_risk,
    total_risk,
)


def _random_samples(problem: optnav.DistanceProblem, rng: np.random.Generator) -> np.ndarray:
    r = rate_limit(problem)
    x = [problem.d0]
    for _ in range(problem.N):
        x.append(max(problem.D1, x[-1] + rng.uniform(-1.0, 1.0) * r))
    return np.asarray(x)


def _feasible_random(problem: optnav.DistanceProblem, rng: np.random.Generator) -> np.ndarray:
    """A random admissible profile within the budget (blended toward the retreat profile)."""
    x = _random_samples(problem, rng)
    ret = retreat_profile(problem)
    lo, hi = 0.0, 1.0
    if total_risk(problem, x) <= problem.eps:
        return x
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if total_risk(problem, (1 - mid) * x + mid * ret) <= problem.eps:
            hi = mid
        else:
            lo = mid
    return (1 - hi) * x + hi * ret


# -- the reduction ------------------------------------------------------------------------
@pytest.mark.parametrize("d0", [50.0, 104.0])
def test_tent_risk_matches_fine_time_grid(d0: float) -> None:
    """Sum of closed-form tent risks == the risk integral of the tent path on a fine time grid."""
    p = optnav.paper_problem(d0=d0, N=20)
    x = _random_samples(p, np.random.default_rng(1))
    times, values = path_knots(p, x)
    fine = np.linspace(0.0, p.T, 400_001)
    D = np.interp(fine, times, values)
    grid = np.trapezoid(p.risk_rate(D), fine)
    assert total_risk(p, x) == pytest.approx(grid, rel=2e-5)
    assert evaluate_path(p, times, values).risk == pytest.approx(total_risk(p, x), rel=1e-12)


@pytest.mark.parametrize(
    "a, b",
    [(50.0, 50.1), (50.0, 49.7), (109.5, 109.6), (109.9, 109.95), (108.0, 108.3), (110.0, 110.2)],
)
def test_tent_closed_form_vs_quadrature_including_D2(a: float, b: float) -> None:
    """Closed form (logs, cut-off at D2) against adaptive quadrature over time."""
    p = optnav.paper_problem(d0=100.0)
    h, dt = p.h, p.delta

    def tent(s: float) -> float:
        return min(a + h * s, b + h * (dt - s))

    m = 0.5 * (a + b + h * dt)
    s_apex = (m - a) / h
    points = [s_apex] + [s for s in ((p.D2 - a) / h, dt - (p.D2 - b) / h) if 0 < s < dt]
    ref, _ = quad(lambda s: float(p.risk_rate(np.array([tent(s)]))[0]), 0.0, dt,
                  points=points, epsabs=1e-14, epsrel=1e-12, limit=200)
    assert float(tent_risk(p, a, b)) == pytest.approx(ref, rel=1e-9, abs=1e-14)


def test_generic_risk_model_uses_model_integral() -> None:
    """A CallableRisk equal to 1/d gives the same tent risk as the closed form."""
    p = optnav.paper_problem(d0=100.0)
    q = p.replace(risk=optnav.CallableRisk(lambda d: 1.0 / d, derivative=lambda d: -1.0 / d**2))
    a = np.array([50.0, 109.8, 100.0])
    b = np.array([50.2, 109.9, 99.8])
    np.testing.assert_allclose(tent_risk(q, a, b), tent_risk(p, a, b), rtol=1e-9)


@settings(derandomize=True, max_examples=30, deadline=None)
@given(seed=st.integers(0, 10**6))
def test_tent_is_the_least_risk_path_between_samples(seed: int) -> None:
    """Any admissible zig-zag between two samples has at least the tent's risk.

    The zig-zag is admissible by construction, so no draw is discarded: seven pieces with
    random slopes in ``[-h, h]``, blended toward all ``+h`` (or all ``-h``) just enough to end
    at ``b``; a convex combination of admissible slopes is admissible.
    """
    p = optnav.paper_problem(N=1)
    rng = np.random.default_rng(seed)
    r = rate_limit(p)
    a = 50.0
    b = a + rng.uniform(-r, r)
    times = np.linspace(0.0, p.T, 8)
    dt = np.diff(times)
    slopes = rng.uniform(-1.0, 1.0, dt.size) * p.h
    reach = float(slopes @ dt)
    extreme = math.copysign(p.h, b - a - reach)  # the slopes that move the end furthest
    theta = (b - a - reach) / (extreme * float(np.sum(dt)) - reach)
    slopes = (1.0 - theta) * slopes + theta * extreme
    vals = a + np.concatenate([[0.0], np.cumsum(slopes * dt)])
    assert vals[-1] == pytest.approx(b, abs=1e-12)
    vals[-1] = b
    assert 0.0 <= theta <= 1.0 and float(np.min(vals)) >= p.D1
    assert np.max(np.abs(np.diff(vals) / dt)) <= p.h * (1 + 1e-12)
    path_risk = evaluate_path(p, times, vals).risk
    assert path_risk >= float(tent_risk(p, a, b)) * (1 - 1e-12)


# -- solve_continuous on the paper's instance --------------------------------------------
def test_paper_instance_certified() -> None:
    p = optnav.paper_problem()
    plan = solve_continuous(p, tol=1e-6)
    plan.verify()
    assert plan.status is Status.OPTIMAL
    assert plan.gap <= 1e-6
    assert plan.distance.shape == (p.N + 1,)
    assert plan.risk <= p.eps * (1 + 1e-9)
    # the path is admissible at any time
    t = np.linspace(0.0, p.T, 1001)
    D = plan.path(t)
    assert np.all(D >= p.D1 - 1e-12)
    assert np.all(np.abs(np.diff(D) / np.diff(t)) <= p.h * (1 + 1e-9))


@pytest.mark.parametrize("n_e, N_e", [(5, 5), (3, 4), (2, 10), (6, 3)])
def test_continuous_dominates_discrete(n_e: int, N_e: int) -> None:
    p = optnav.paper_problem()
    plan = solve_continuous(p, tol=1e-6)
    method = "exact" if "exact" in optnav.DISCRETE_METHODS else "brute"
    disc = optnav.solve_discrete(p, n_e, N_e, method=method)
    assert plan.value >= disc.value - 1e-12
    assert plan.upper_bound >= disc.value


def test_upper_bound_dominates_random_admissible_profiles() -> None:
    p = optnav.paper_problem()
    plan = solve_continuous(p, tol=1e-6)
    rng = np.random.default_rng(7)
    best = -math.inf
    for _ in range(300):
        x = _feasible_random(p, rng)  # its tent path is admissible with risk total_risk(x)
        assert total_risk(p, x) <= p.eps
        value = float(np.sum(p.reception(x)))
        best = max(best, value)
        assert value <= plan.upper_bound
    assert best <= plan.value + 1e-12


def test_budget_not_binding_is_closed_form() -> None:
    p = optnav.paper_problem(eps=5.0)
    plan = solve_continuous(p)
    k = np.arange(p.N + 1)
    np.testing.assert_allclose(plan.distance, np.maximum(p.D1, p.d0 - k * p.h * p.delta))
    assert plan.status is Status.OPTIMAL and plan.upper_bound == pytest.approx(plan.value)


# -- concave reception: one convex solve -------------------------------------------------
def test_concave_reception_global_and_single_cvxpy_solve_cannot_improve() -> None:
    """For a concave (here linear) P the problem is convex: the plan is certified, and one
    cvxpy solve of the convex restriction at the plan (risk majorant, tight there) returns
    the same value."""
    import cvxpy as cp

    P = optnav.CallableReception(lambda d: 1.0 - d / 200.0, derivative=lambda d: -np.ones_like(d) / 200.0,
                                 convex=True, concave=True, name="linear")
    p = optnav.paper_problem(reception=P, eps=0.9, N=40)
    plan = solve_continuous(p, tol=1e-7)
    assert plan.status is Status.OPTIMAL
    x_hat = plan.distance
    r, s, h = rate_limit(p), p.risk.scale, p.h
    m_hat = 0.5 * (x_hat[:-1] + x_hat[1:] + r)
    w = np.full(p.N + 1, 2.0)
    w[0] = w[-1] = 1.0
    x = cp.Variable(p.N + 1)
    lin_const = float(np.sum(2 * s * np.log(m_hat) - 2 * (s / m_hat) * m_hat))
    risk = (lin_const + 2 * ((s / m_hat) @ (0.5 * (x[:-1] + x[1:] + r))) - s * (w @ cp.log(x))) / h
    prob = cp.Problem(cp.Maximize(cp.sum(1 - x / 200.0)),
                      [x[0] == p.d0, x >= p.D1, cp.diff(x) <= r, cp.diff(x) >= -r, risk <= p.eps])
    prob.solve(solver="CLARABEL")
    assert prob.value == pytest.approx(plan.value, rel=1e-6)


def test_backends_agree_on_a_convex_instance() -> None:
    P = optnav.CallableReception(lambda d: 1.0 - d / 200.0, derivative=lambda d: -np.ones_like(d) / 200.0,
                                 convex=True, concave=True, name="linear")
    p = optnav.paper_problem(reception=P, eps=0.9, N=30)
    a = solve_continuous(p, backend="newton", tol=1e-7)
    b = solve_continuous(p, backend="cvxpy", tol=1e-7, max_iterations=60)
    c = solve_continuous(p, backend="clarabel", tol=1e-7, max_iterations=60)
    assert b.value == pytest.approx(a.value, rel=1e-5)
    assert c.value == pytest.approx(b.value, rel=1e-6)  # same loop, direct vs through cvxpy
    assert min(a.upper_bound, b.upper_bound, c.upper_bound) >= max(a.value, b.value, c.value) * (1 - 1e-9)


# -- errors and failures ------------------------------------------------------------------
def test_infeasible_budget_reports_min_risk() -> None:
    p = optnav.paper_problem(eps=0.5)
    with pytest.raises(InfeasibleError) as info:
        solve_continuous(p)
    ret = retreat_profile(p)
    expect = evaluate_path(p, p.times, ret).risk
    assert info.value.min_risk == pytest.approx(expect, rel=1e-12)
    assert info.value.eps == 0.5


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"tol": 0.0}, "tol"),
        ({"tol": float("nan")}, "tol"),
        ({"backend": "gurobi"}, "backend"),
        ({"max_iterations": 0}, "max_iterations"),
        ({"time_limit": -1.0}, "time_limit"),
        ({"start": np.zeros(3)}, "start"),
    ],
)
def test_invalid_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        solve_continuous(optnav.paper_problem(), **kwargs)


class _Bound:
    def max_rate(self, d, direction):  # type: ignore[no-untyped-def]
        return np.full(np.shape(d), 0.2)

    def admissible(self, a, b, e):  # type: ignore[no-untyped-def]
        return np.abs(np.asarray(e)) <= 0.2


def test_rate_bound_is_rejected_not_ignored() -> None:
    p = optnav.paper_problem(rate_bound=_Bound())
    with pytest.raises(InvalidParameterError, match="rate_bound"):
        solve_continuous(p)


def test_backend_failure_falls_back_and_is_reported(monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise SolverError("newton", "numerical-error", "injected failure")

    monkeypatch.setitem(solve_mod.BACKENDS, "newton", broken)
    p = optnav.paper_problem(N=20)
    plan = solve_continuous(p, backend="newton", max_iterations=5)
    plan.verify()
    assert "numerical-error" in plan.message
    assert plan.info["backends"][0]["status"] == "numerical-error"
    assert plan.info["backends"][1]["backend"] == "clarabel"


def test_all_backends_failing_falls_back_to_a_certified_start(monkeypatch: pytest.MonkeyPatch) -> None:
    """With every local backend broken the plan comes from the discrete start, still verified and
    bounded, and the failures are reported; the bound keeps its meaning."""
    def broken(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise SolverError("x", "infeasible_inaccurate", "injected")

    p = optnav.paper_problem(N=10)
    reference = solve_continuous(p)
    for name in list(solve_mod.BACKENDS):
        monkeypatch.setitem(solve_mod.BACKENDS, name, broken)
    # the Newton-first attempt of the auto route calls Newton directly: break it too
    monkeypatch.setattr(solve_mod, "_newton_first", lambda *a, **k: None)
    plan = solve_continuous(p)
    plan.verify()
    assert "infeasible_inaccurate" in plan.message
    assert "certified fallback" in plan.info["fallback_start"]
    assert plan.value <= reference.upper_bound * (1 + 1e-12)
    assert plan.upper_bound >= reference.value * (1 - 1e-12)
    discrete = optnav.solve_discrete(p, 5, 5, method="exact")
    assert plan.value >= discrete.value * (1 - 1e-12)


def test_table_risk_reaching_D2_is_solved_not_failed() -> None:
    """Found by the fuzz campaign: the Newton multiplier search cannot bracket this budget
    (a measured risk curve, start beyond D2) and no other backend takes a table risk."""
    p = optnav.paper_problem(
        d0=164.76, T=41.75, N=47, D1=5.309, D2=146.31, h=0.7896, eps=0.1118,
        risk=optnav.TableRisk([0.0, 50.0, 150.0], [1.0, 0.02, 0.006]),
    )
    plan = solve_continuous(p)
    plan.verify()
    discrete = optnav.solve_discrete(p, 5, 5, method="exact")
    assert plan.value >= discrete.value * (1 - 1e-12)
    assert plan.upper_bound >= plan.value


# -- harder models ------------------------------------------------------------------------
def test_near_D2_instance() -> None:
    """Profiles reach D2 = 110 m, where the paper's risk jumps from 1/D2 to 0."""
    p0 = optnav.paper_problem(d0=100.0, N=25)
    eps = 1.3 * total_risk(p0, retreat_profile(p0))
    p = p0.replace(eps=eps)
    plan = solve_continuous(p, tol=1e-6, max_iterations=40)
    plan.verify()
    assert plan.status in CERTIFIED
    disc = optnav.solve_discrete(p, 4, 5, method="brute")
    assert plan.value >= disc.value - 1e-12
    rng = np.random.default_rng(3)
    for _ in range(100):
        x = _feasible_random(p, rng)
        assert float(np.sum(p.reception(x))) <= plan.upper_bound


def test_s_shaped_callable_reception() -> None:
    """A logistic P (neither convex nor concave): certified by the grid bound."""
    P = optnav.CallableReception(lambda d: 1.0 / (1.0 + np.exp((d - 45.0) / 4.0)), name="logistic")
    p = optnav.paper_problem(reception=P, N=25)
    plan = solve_continuous(p, tol=1e-6, max_iterations=40)
    plan.verify()
    assert plan.status in CERTIFIED
    disc = optnav.solve_discrete(p, 4, 5, method="brute")
    assert plan.value >= disc.value - 1e-12
    rng = np.random.default_rng(5)
    for _ in range(100):
        x = _feasible_random(p, rng)
        assert float(np.sum(p.reception(x))) <= plan.upper_bound


def test_cli_plan_continuous(capsys: pytest.CaptureFixture[str]) -> None:
    from pathlib import Path

    from optnav.cli import main

    toml = Path(__file__).resolve().parents[1] / "examples" / "paper.toml"
    assert main(["plan", str(toml), "--method", "continuous", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["method"] == "continuous" and out["feasible"]
    assert out["upper_bound"] >= out["value"] and out["gap"] <= 1e-6


def test_envelope_stages_bound_random_profiles() -> None:
    """d0 = 20 m: the reachable range extends where the Lagrangian is not concave, so some
    stages use the concave envelope; the bound must still dominate every admissible profile."""
    p = optnav.paper_problem(d0=20.0, eps=3.0, N=30)
    plan = solve_continuous(p, tol=1e-6)
    split = next(b for b in plan.info["bounds"] if b["method"] == "split-tangent")
    assert math.isfinite(split["value"]) and "envelope" in split["detail"]
    assert split["value"] >= plan.value
    rng = np.random.default_rng(11)
    for _ in range(200):
        x = _feasible_random(p, rng)
        assert float(np.sum(p.reception(x))) <= split["value"]
    disc = optnav.solve_discrete(p, 5, 5, method="brute")
    assert disc.value <= plan.value + 1e-12 <= split["value"] + 1e-12


def test_arithmetic_overflow_is_a_typed_solver_error(monkeypatch: pytest.MonkeyPatch) -> None:
    """Overflow deep in the numerics (the fuzz campaign met one at T = 1e308) surfaces typed."""
    def overflowing(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise OverflowError("math range error")

    monkeypatch.setattr(solve_mod, "retreat_profile", overflowing)
    with pytest.raises(SolverError, match="numerical-overflow"):
        solve_continuous(optnav.paper_problem(N=10))


@settings(max_examples=15, deadline=None, derandomize=True)
@given(N=st.integers(1, 120), lam_f=st.floats(0.5, 2.0), mu_exp=st.integers(-12, -3),
       seed=st.integers(0, 2**16))
def test_compiled_centring_matches_the_numpy_path(N: int, lam_f: float, mu_exp: int,
                                                  seed: int) -> None:
    """The compiled Newton centring (newton_kernels) takes the numpy path's steps: from
    every iterate of the numpy path one compiled step lands on the numpy step's point (or
    both stop), and neither lowers the barrier Lagrangian."""
    from optnav.solvers.continuous.backends import newton as nw
    from optnav.solvers.continuous.backends import newton_kernels as nk

    if not nk.HAVE_NUMBA:
        pytest.skip("numba not installed: only the numpy path exists")
    p = optnav.paper_problem(N=N)
    obj = nw._Lagrangian(p)
    assert obj.compiled
    rng = np.random.default_rng(seed)
    r = obj.r
    y = p.d0 + np.cumsum(rng.uniform(-0.6 * r, 0.6 * r, N))
    y = np.maximum(y, p.D1 + 0.5 * r)
    y = nw._schedule(p, np.concatenate([[p.d0], y]), None, None)[0]
    lam = lam_f * 0.0193 * N  # the paper window's multiplier is about 0.0193 N
    mu = 10.0 ** mu_exp
    args = (p.d0, r, obj.s_h, p.D1, obj.P_offset, obj.P_scale, lam, mu)
    F = obj.value(y, lam, mu)
    assert nk.objective(y, *args) == pytest.approx(F, rel=1e-12, abs=1e-12)
    for _ in range(40):
        y_k, F_k, steps, centred, _failed = nk.center_steps(y, F, *args, 1e-14, 1)
        step = nw._newton_step(obj, y, F, lam, mu, 1e-14)
        assert steps == 1
        assert F_k >= F
        if step is None or centred:  # at the rounding level the two may stop a step apart
            F_n = F if step is None else step[1]
            assert abs(F_k - F_n) <= 1e-9 * abs(F) + 1e-12
            break
        # rounding differs (fused loops), and a nearly singular shifted matrix amplifies it
        np.testing.assert_allclose(y_k, step[0], rtol=0, atol=1e-6 * r)
        assert F_k == pytest.approx(step[1], rel=1e-8, abs=1e-12)
        assert step[1] >= F
        y, F = step
    y_c, _its = nw._center(obj, y, lam, mu, 1e-14, math.inf)
    assert obj.value(y_c, lam, mu) >= F - 1e-12 * abs(F)


def test_direction_kernel_regularises_an_indefinite_matrix() -> None:
    """The compiled LDL^T shifts a non-definite ``-H`` until definite, as the banded
    Cholesky path does, and reports the shift."""
    from optnav.solvers.continuous.backends import newton as nw

    g = np.array([1.0, -2.0, 0.5])
    diag = np.array([1.0, -1.0, -2.0])  # -H has a negative entry: not definite
    off = np.array([0.3, 0.1])
    dy, shift = nw._newton_direction(g, diag, off)
    assert shift > 0
    M = np.diag(-diag + shift) + np.diag(-off, 1) + np.diag(-off, -1)
    np.testing.assert_allclose(M @ dy, g, rtol=1e-10, atol=1e-12)
    _dy0, shift0 = nw._newton_direction(g, -np.abs(diag) - 1.0, off)
    assert shift0 == 0.0


def test_newton_first_on_the_paper_window_skips_the_band_dp() -> None:
    """On the paper window (D2 out of reach) the default route runs Newton from its
    interior start first; the split-tangent bound proves tol, so the band DP is skipped,
    and the plan is certified, verified and not below the discrete (5, 5) optimum."""
    p = optnav.paper_problem(N=300)
    plan = solve_continuous(p)
    assert plan.status is Status.OPTIMAL and plan.gap <= 1e-6
    assert plan.info["start"].startswith("interior start (Newton first")
    assert "dp_multiplier" not in plan.info
    assert [b["method"] for b in plan.info["bounds"]] == ["split-tangent"]
    plan.verify()
    discrete = optnav.solve(p, method="exact", n_e=5, N_e=5)
    assert plan.value >= discrete.value


def test_newton_first_falls_through_to_the_band_dp_when_the_bound_misses_tol() -> None:
    """With a tolerance the cheap bound cannot prove, the band DP route runs after the
    Newton-first attempt, and the better of the two primal answers is kept."""
    p = optnav.paper_problem(N=60)
    plan = solve_continuous(p, tol=1e-13)
    assert "above tol: band DP route" in plan.info["newton_first"]
    assert "dp_multiplier" in plan.info
    reference = solve_continuous(p)
    assert plan.value >= reference.value * (1 - 1e-12)
    assert plan.upper_bound >= plan.value
    plan.verify()


def test_newton_step_cap_is_a_typed_solver_error() -> None:
    """``max_newton_steps`` bounds the Newton steps in all: past it a ``step-limit``
    SolverError (the Newton-first attempt then hands over to the band DP route)."""
    from optnav.solvers.continuous.backends.newton import solve_budget

    p = optnav.paper_problem(N=100)
    with pytest.raises(SolverError) as info:
        solve_budget(p, tol=1e-9, max_newton_steps=5)
    assert info.value.status == "step-limit"
    res = solve_budget(p, tol=1e-9, max_newton_steps=1000)
    assert res.success and res.nit <= 1000


def test_split_tangent_declines_past_its_envelope_stage_cap() -> None:
    """With fewer envelope stages allowed than an instance needs, the split-tangent bound
    declines (inf) instead of computing the envelopes; with the default it is finite."""
    from optnav.solvers.continuous.certificate.tangent import split_tangent_bound
    from optnav.solvers.continuous.reduction import rate_limit, retreat_profile, total_risk

    # a long horizon, D2 out of reach: distances where P'' > lam C'' are reachable
    p = optnav.paper_problem(N=100, T=100.0, D2=1000.0, eps=1.0)
    near = np.maximum(p.D1, p.d0 - np.arange(p.N + 1.0) * rate_limit(p))
    p = p.replace(eps=0.5 * (total_risk(p, retreat_profile(p)) + total_risk(p, near)))
    plan = solve_continuous(p, backend="newton")
    lam = plan.info["multiplier"]
    full = split_tangent_bound(p, np.asarray(plan.distance), lam)
    if "0 stages by concave envelope" in full.detail:
        pytest.skip("this instance needs no envelope stage")
    assert math.isfinite(full.value) and full.value >= plan.value
    capped = split_tangent_bound(p, np.asarray(plan.distance), lam, max_envelope_stages=0)
    assert capped.value == math.inf and "not concave" in capped.detail


def test_zero_value_everywhere_reachable_is_optimal_with_zero_gap() -> None:
    """Reception 0 at every reachable distance (a table ending at 0 before D1): the plan's
    value is 0 and its bound is 0 to the float floor, so it is optimal with gap 0 (it came
    back bracketed with an infinite gap)."""
    p = optnav.paper_problem(reception=optnav.TableReception([1.0, 5.0], [1.0, 0.0]), eps=0.95)
    plan = optnav.solve(p, method="continuous")
    assert plan.value == 0.0
    assert plan.status == optnav.Status.OPTIMAL
    assert plan.gap == 0.0
