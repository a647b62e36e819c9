"""The jump-class bound (optnav/solvers/continuous/certificate/jump.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import optnav
from optnav.evaluate import evaluate_path
from optnav.solvers.continuous.certificate import jump
from optnav.solvers.continuous.certificate.lattice import HAVE_NUMBA
from optnav.solvers.continuous.reduction import (
    path_knots,
    rate_limit,
    repair,
    retreat_profile,
    tent_risk,
    total_risk,
)

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="the jump-class kernel needs numba")


def _admissible(p: optnav.DistanceProblem, rng: np.random.Generator) -> np.ndarray:
    """A random admissible profile: random, bang-bang or hover-then-dive steps, blended
    toward retreat until it meets the budget."""
    r = rate_limit(p)
    u = rng.random()
    if u < 0.35:
        steps = rng.uniform(-1.0, 1.0, p.N) * r
    elif u < 0.7:  # close at full rate for a while, then open
        k = int(rng.integers(0, p.N + 1))
        steps = np.where(np.arange(p.N) < k, -r, r) * rng.uniform(0.9, 1.0)
    else:  # down to D2, hover there, dive at the end (the d2 instance's shape)
        x = [p.d0]
        k_dive = int(rng.integers(0, p.N + 1))
        for k in range(p.N):
            floor = min(x[-1], p.D2) if k < k_dive else p.D1
            x.append(max(p.D1, floor, x[-1] - r * rng.uniform(0.95, 1.0)))
        steps = np.diff(np.asarray(x))
    x = [p.d0]
    for s in steps:
        x.append(max(p.D1, x[-1] + s))
    y = np.asarray(x)
    assert np.all(np.abs(np.diff(y)) <= r * (1 + 1e-12))
    out = repair(p, y)  # blended toward the retreat profile until within eps
    assert total_risk(p, out) <= p.eps
    return out


def _instance(N: int, d0: float, frac: float, offset: float) -> optnav.DistanceProblem:
    """Paper models, 1-second samples, a start near D2 = 110 m (so D2 is reachable)."""
    base = optnav.paper_problem(N=N, T=float(N), d0=d0,
                                reception=optnav.ReciprocalReception(offset=offset))
    full = total_risk(base, np.maximum(base.D1, d0 - rate_limit(base) * np.arange(N + 1)))
    least = total_risk(base, retreat_profile(base))   # eps between retreat and approach
    return base.replace(eps=least + frac * (full - least) + 1e-4)


def _class_of(p: optnav.DistanceProblem, x: np.ndarray) -> int:
    """Number of deep pieces of ``x`` (the labels that give its true risk)."""
    return int(jump._pattern(p, x).sum())


def test_split_reproduces_the_tent_risk() -> None:
    """c = c1 + J*tau on random pairs across D2, and c1's gradient is its derivative."""
    p = optnav.paper_problem(d0=115.0, eps=0.2)
    rng = np.random.default_rng(3)
    r = rate_limit(p)
    a = rng.uniform(105.0, 114.0, 400)
    b = np.clip(a + rng.uniform(-r, r, 400), p.D1, None)
    J = jump._jump(p)
    c1, ga, _ = jump.c1_and_gradient(p, a, b, J)
    assert np.allclose(c1 + J * jump._tau(p, a, b), tent_risk(p, a, b), rtol=1e-12, atol=1e-15)
    e = 1e-6
    num_a = (jump.c1_and_gradient(p, a + e, b, J)[0] - jump.c1_and_gradient(p, a - e, b, J)[0]) / (2 * e)
    inside = np.abs(b - a) < r - 2 * e
    assert np.allclose(ga[inside], num_a[inside], rtol=1e-5, atol=1e-9)


@settings(derandomize=True, max_examples=25, deadline=None)
@given(N=st.integers(3, 9), d0=st.floats(106.0, 114.0), frac=st.floats(0.05, 0.9),
       offset=st.floats(0.5, 5.0), lam=st.floats(0.0, 3.0), s_scale=st.floats(0.0, 3.0),
       rho_scale=st.floats(0.0, 4.0), K=st.integers(2, 5))
def test_class_bounds_dominate_every_admissible_profile(
    N: int, d0: float, frac: float, offset: float, lam: float, s_scale: float,
    rho_scale: float, K: int,
) -> None:
    """For any multiplier and any (linear and quadratic) potentials, each class's bound is
    >= every random admissible profile of that class, and the largest is >= the exact
    discrete optimum."""
    p = _instance(N, d0, frac, offset)
    rng = np.random.default_rng(11)
    x_ref = _admissible(p, rng)
    s = s_scale * 1e-3 * rng.standard_normal(N + 1)
    rho = rho_scale * np.cumsum(p.reception.second_derivative(x_ref)[::-1])[::-1]
    b = jump.class_bounds(p, K, lam, s, rho=rho, centre=x_ref)
    for _ in range(200):
        x = _admissible(p, rng)
        n = _class_of(p, x)
        assert n < b.size
        assert b[n] >= float(np.sum(p.reception(x))) - 1e-12
    disc = optnav.solve_discrete(p, 2, N, method="exact")
    assert np.max(b) >= disc.value - 1e-12


@settings(derandomize=True, max_examples=8, deadline=None)
@given(N=st.integers(4, 10), d0=st.floats(108.0, 114.0), frac=st.floats(0.1, 0.8))
def test_jump_certify_brackets_the_optimum(N: int, d0: float, frac: float) -> None:
    """The certificate's profile is admissible (independent evaluator), its value is never
    above its bound, and the bound is >= brute-force discrete optima and random profiles."""
    p = _instance(N, d0, frac, 1.2)
    cert = jump.jump_certify(p, [], time_limit=60.0, K=6)
    assert cert.x is not None
    ev = evaluate_path(p, *path_knots(p, cert.x))
    assert ev.feasible
    assert math.isclose(ev.value, cert.value, rel_tol=1e-12)
    assert cert.bound >= cert.value
    brute = optnav.solve(p, method="brute", n_e=2, N_e=N)
    assert cert.bound >= brute.value - 1e-12
    rng = np.random.default_rng(5)
    for _ in range(200):
        x = _admissible(p, rng)
        assert cert.bound >= float(np.sum(p.reception(x))) - 1e-12


def test_declines_without_a_convex_risk() -> None:
    """A risk model not declared convex is declined (infinite bound), not mis-bounded."""
    p = optnav.paper_problem(d0=115.0, eps=0.2)
    step = optnav.CallableRisk(lambda d: np.where(np.asarray(d) < 60.0, 0.02, 0.01), name="step")
    q = p.replace(risk=step)
    assert jump.decline_reason(q)
    assert jump.jump_certify(q, []).bound == math.inf


@pytest.mark.slow
def test_d2_instance_certified_to_1e_6() -> None:
    """The Theorem 1 study's d2_matters window (d0 = 115 m, eps = 0.2, N = 50): V* to 1e-6
    (measured gap 5.1e-7: [0.4611960726, 0.4611963085])."""
    p = optnav.paper_problem(d0=115.0, eps=0.2)
    cert = jump.jump_certify(p, [], time_limit=300.0)
    assert cert.gap <= 1e-6
    assert cert.value >= 0.46119607


def test_declines_a_programme_above_the_work_cap() -> None:
    """The cap on state transitions per programme is checked before any work is done."""
    p = optnav.paper_problem(d0=115.0, eps=0.2)
    assert jump._work(p, 16) == pytest.approx(6.45e7, rel=0.01)
    cert = jump.jump_certify(p, [], max_work=1e6)
    assert cert.bound == math.inf and cert.x is None
    assert "too large" in cert.detail


def test_no_time_left_gives_no_bound() -> None:
    """A zero time limit: no programme runs, the bound is infinite (no claim), not an error."""
    p = _instance(6, 111.0, 0.4, 1.2)
    cert = jump.jump_certify(p, [retreat_profile(p)], time_limit=0.0)
    assert cert.bound == math.inf
    assert cert.runs == 0
