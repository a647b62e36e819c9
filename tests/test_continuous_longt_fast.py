"""Long horizons with D2 out of the optimum's reach: the compiled exponential kernel, the
surrogate Newton, the rounded-down band grid and the hold skip of the band bound."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import optnav
from optnav.models.exponential import ExponentialReception
from optnav.solvers.continuous.backends import newton as nw
from optnav.solvers.continuous.backends import newton_kernels as nk
from optnav.solvers.continuous.certificate import band
from optnav.solvers.continuous.reduction import rate_limit, repair, retreat_profile, total_risk

pytestmark = pytest.mark.skipif(not band.HAVE_NUMBA, reason="numba not installed")


def _longt(N: int, exp: bool, D2: float | None = None) -> optnav.DistanceProblem:
    """The long-T instance of ``benchmarks.continuous_longt`` (T = N, eps halfway)."""
    changes: dict[str, object] = {}
    if exp:
        changes["reception"] = ExponentialReception(length=30.0)
    if D2 is not None:
        changes["D2"] = D2
    p = optnav.paper_problem(N=N, T=float(N), eps=1.0, **changes)
    k = np.arange(N + 1.0)
    near = np.maximum(p.D1, p.d0 - k * rate_limit(p))
    return p.replace(eps=0.5 * (total_risk(p, retreat_profile(p)) + total_risk(p, near)))


@settings(max_examples=12, deadline=None, derandomize=True)
@given(N=st.integers(2, 80), lam_f=st.floats(0.3, 3.0), mu_exp=st.integers(-10, -3),
       seed=st.integers(0, 2**16))
def test_exponential_kernel_matches_the_numpy_path(N: int, lam_f: float, mu_exp: int,
                                                   seed: int) -> None:
    """The compiled centring with the exponential reception (kind 1) evaluates the same
    barrier Lagrangian as the numpy path and one compiled step lands on the numpy step."""
    p = _longt(N, exp=True, D2=1e4)  # D2 out of reach: the exact closed form
    obj = nw._Lagrangian(p)
    assert obj.compiled and obj.kind == nk.RECEPTION_EXPONENTIAL
    rng = np.random.default_rng(seed)
    r = obj.r
    y = np.maximum(p.d0 + np.cumsum(rng.uniform(-0.6 * r, 0.6 * r, N)), p.D1 + 0.5 * r)
    y = nw._schedule(p, np.concatenate([[p.d0], y]), None, None)[0]
    lam, mu = lam_f * 7.0, 10.0 ** mu_exp
    args = (p.d0, r, obj.s_h, p.D1, obj.P_offset, obj.P_scale, lam, mu)
    F = obj.value(y, lam, mu)
    assert nk.objective(y, *args, obj.kind) == pytest.approx(F, rel=1e-12, abs=1e-12)
    y_k, F_k, steps, centred, failed = nk.center_steps(y, F, *args, 1e-14, 1, obj.kind)
    step = nw._newton_step(obj, y, F, lam, mu, 1e-14)
    assert steps == 1 and not failed and F_k >= F
    if step is not None and not centred:
        np.testing.assert_allclose(y_k, step[0], rtol=0, atol=1e-6 * r)


@pytest.mark.parametrize("exp", [False, True])
def test_surrogate_newton_is_admissible_and_binds(exp: bool) -> None:
    """With D2 in reach of profiles (not of the optimum) Newton maximises the closed-form
    surrogate: the answer is admissible by the exact tent risk, uses the budget, and is not
    below the band DP start's."""
    p = _longt(600, exp=exp, D2=150.0 if not exp else None)
    assert p.d_max + rate_limit(p) >= p.D2  # D2 in reach of profiles
    assert nw._surrogate_default(p, None)
    res = nw.solve_budget(p, tol=1e-9)
    assert res.success
    x = repair(p, res.x)
    assert total_risk(p, x) <= p.eps * (1 + 1e-12)
    assert total_risk(p, x) >= p.eps * (1 - 1e-8)
    assert float(np.max(x)) + rate_limit(p) < p.D2
    x_dp, _ = band.dp_start(p)
    assert math.fsum(p.reception(x)) >= math.fsum(p.reception(repair(p, x_dp))) - 1e-9
    # an exact start near D2 switches the surrogate off
    assert not nw._surrogate_default(p, np.full(p.N + 1, p.D2))


def _exact_power(row: np.ndarray, K: int, V: np.ndarray, m: int) -> np.ndarray:
    """``T^m V`` by ``m`` plain steps of the band operator (numpy)."""
    W = V.copy()
    M = row.size
    for _ in range(m):
        pad = np.concatenate([np.full(K, -np.inf), W, np.full(K, -np.inf)])
        win = np.max(np.stack([pad[i:i + M] for i in range(2 * K + 1)]), axis=0)
        W = row + win
    return W


@settings(max_examples=25, deadline=None, derandomize=True)
@given(M=st.integers(5, 60), K=st.integers(1, 4), m=st.integers(1, 120),
       c=st.sampled_from([1e-3, 0.1, 1.0, 10.0]), seed=st.integers(0, 2**16))
def test_skip_bounds_the_band_operator_power(M: int, K: int, m: int, c: float,
                                             seed: int) -> None:
    """The hold skip is an upper bound of ``T^m V`` at every cell, for any row, start and
    run length (also short runs and rows with several near-best cells)."""
    rng = np.random.default_rng(seed)
    row = -np.abs(rng.normal(0.0, 1.0, M)) * rng.choice([1e-3, 1.0], M) + rng.normal()
    V = rng.normal(0.0, 3.0, M)
    V[rng.random(M) < 0.3] = -np.inf
    if not np.isfinite(V).any():
        V[0] = 0.0
    out = band._skip_bound(V, row, K, m, c)
    assert out is not None
    W, err = out
    exact = _exact_power(row, K, V, m)
    fin = np.isfinite(exact)
    assert np.all(W[fin] + err >= exact[fin] - 1e-9 * (1 + np.abs(exact[fin])))


def test_skip_is_tight_on_a_long_hold() -> None:
    """A concave row (a hold's): the skip's maximum is within 1e-8 of the exact power's
    after a run of 5000 stages from a start near the best cell, at the price ``c = |lam|``
    of the band DP (a larger price widens the set held for free)."""
    M, K, m = 400, 8, 5000
    j = np.arange(M)
    row = 0.01 - 1e-6 * (j - 200.0) ** 2
    V = np.full(M, -np.inf)
    V[180] = 0.0
    W, err = band._skip_bound(V, row, K, m, 0.01)  # type: ignore[misc]
    exact = _exact_power(row, K, V, m)
    assert float(np.max(W)) + err >= float(np.max(exact))
    assert float(np.max(W)) - float(np.max(exact)) <= 1e-8 * abs(float(np.max(exact)))


@pytest.mark.parametrize(("exp", "N"), [(False, 700), (True, 700), (True, 3000)])
def test_long_horizon_bound_dominates_and_certifies(exp: bool, N: int) -> None:
    """The rounded-down, skipped band bound is never below the plain rounded-down DP (it
    bounds it), nor below admissible profiles, and proves 1e-6 on the long-T instances."""
    p = _longt(N, exp=exp, D2=1000.0 if not exp else None)
    res = nw.solve_budget(p, tol=1e-9)
    x = repair(p, res.x)
    value = math.fsum(p.reception(x))
    lam = float(res.lam)
    Q = band._q_for(p, x, 8, down=True, snap=band._SNAP)
    plain = band.band_bound(p, lam, x, 8, Q=Q, snap=band._SNAP, down=True)
    skipped = band.band_bound(p, lam, x, 8, Q=Q, snap=band._SNAP, down=True, skip=True)
    assert skipped >= plain - 1e-12 * abs(plain)
    assert skipped - plain <= 1e-7 * abs(plain)
    bound, _K = band.long_horizon_bound(p, x, lam, value, 1e-6)
    assert bound >= value
    assert (bound - value) / value <= 1e-6
    # random admissible profiles (pulled toward the retreat until within budget) stay below
    rng = np.random.default_rng(N)
    r = rate_limit(p)
    for _ in range(5):
        y = np.maximum(p.d0 + np.concatenate([[0.0], np.cumsum(rng.uniform(-r, r, N))]), p.D1)
        y = repair(p, np.minimum(y, p.D2))
        assert math.fsum(p.reception(y)) <= bound


@settings(max_examples=8, deadline=None, derandomize=True)
@given(N=st.integers(3, 40), d0=st.floats(12.0, 90.0), lam=st.floats(0.0, 3.0),
       K=st.integers(1, 6), exp=st.booleans())
def test_rounded_down_band_bound_dominates_the_lattice(N: int, d0: float, lam: float,
                                                       K: int, exp: bool) -> None:
    """Rounded down or skipped, the band bound stays above ``lam*eps + L_lam`` of profiles
    on a fine lattice (every rate step split in 4, the best of many random walks)."""
    p = _longt(N, exp=exp).replace(d0=d0)
    r = rate_limit(p)
    rng = np.random.default_rng(N * 7 + K)
    from optnav.solvers.continuous.reduction import tent_risk

    best = -math.inf
    for _ in range(300):
        steps = rng.integers(-4, 5, N) * (r / 4)
        y = np.clip(d0 + np.concatenate([[0.0], np.cumsum(steps)]), p.D1, p.D2)
        if np.any(np.abs(np.diff(y)) > r * (1 + 1e-12)):
            continue
        L = math.fsum(p.reception(y)) - lam * (math.fsum(tent_risk(p, y[:-1], y[1:])) - p.eps)
        best = max(best, L)
    for down, skip in ((True, False), (True, True), (False, True)):
        b = band.band_bound(p, lam, np.full(N + 1, d0), K, Q=64, down=down, skip=skip,
                            snap=band._SNAP)
        assert b >= best - 1e-9 * abs(best)


@pytest.mark.parametrize("case", ["paper", "exp", "long-exp", "D2-window"])
def test_rounded_down_bounds_stay_above_certified_plans(case: str) -> None:
    """Weak duality: at any multiplier the rounded-down bound (skipped or not) is at least
    the value of an admissible plan (here ``optnav.solve``'s certified one)."""
    if case == "paper":
        p = optnav.paper_problem(N=40)
    elif case == "exp":
        p = optnav.paper_problem(N=40, reception=ExponentialReception(length=30.0))
    elif case == "long-exp":
        p = _longt(400, exp=True)
    else:
        p = optnav.paper_problem(N=60, T=200.0, eps=1.0)
        p = p.replace(eps=1.5 * total_risk(p, retreat_profile(p)))
    plan = optnav.solve(p, method="continuous", tol=1e-6)
    x = np.asarray(plan.distance, dtype=float)
    lam0 = plan.info.get("multiplier", 1.0)
    lam0 = lam0 if isinstance(lam0, float) and math.isfinite(lam0) else 1.0
    for f in (0.5, 1.0, 2.0):
        for skip in (False, True):
            b = band.band_bound(p, f * lam0, x, 4, Q=1024, down=True, skip=skip,
                                snap=band._SNAP)
            assert b >= plan.value * (1 - 1e-12)

