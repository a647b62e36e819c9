"""Mode-class Lagrangian bounds (certificate/switch.py) and phase primals (certificate/phases.py).

Rigour: every bound is checked against the exact and brute-force discrete optima and against
random rate-feasible paths, per class (a path's Lagrangian is below its own class's bound),
at arbitrary multipliers, grids, buckets, regions and with the stationary jump on and off.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import optnav
from optnav.problem import DistanceProblem, paper_problem
from optnav.solvers.continuous.certificate.band import HAVE_NUMBA, Grid
from optnav.solvers.continuous.certificate.phases import phase_primal, phase_profile
from optnav.solvers.continuous.certificate.switch import (
    _buckets,
    _regions,
    class_bounds,
    dir_bounds,
    switch_bound,
)
from optnav.solvers.continuous.reduction import rate_limit, retreat_profile, total_risk

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba (extra 'fast') not installed")


def long_t(N: int, frac: float = 0.5, **changes: object) -> DistanceProblem:
    """1-second sampling (T = N), eps a fraction of the way from always retreating to always
    approaching (0.5: the benchmark's long-T family)."""
    p = paper_problem(N=N, T=float(N), eps=1.0, **changes)
    k = np.arange(N + 1.0)
    near = np.maximum(p.D1, p.d0 - k * rate_limit(p))
    lo, hi = total_risk(p, retreat_profile(p)), total_risk(p, near)
    return p.replace(eps=lo + frac * (hi - lo))


def small(d0: float, N: int, frac: float, h: float = 3.0) -> DistanceProblem:
    """A long-T instance where D2 is reachable in a few stages (h = 3 m/s: 33 stages from
    D1 to D2), so every class is populated at small N."""
    return long_t(N, frac, d0=d0, h=h)


def classify(p: DistanceProblem, x: np.ndarray, K: int, low: float, high: float,
             switches: int, down: bool) -> int:
    """The layer of ``x`` recomputed independently: regions from the rounded cells."""
    g = Grid(p, K)
    ja, jb = _regions(p, g, low, high)
    xc = np.clip(x, p.D1, p.D2)
    u = (xc - g.base) / g.s
    j = np.floor(u + 1e-9).astype(int) + 1 if down else np.ceil(u - 1e-9).astype(int)
    j = np.clip(j, 0, g.M - 1)
    layer, count = 0, 0
    mode = 0
    for jj in j:
        region = 1 if jj <= ja else (2 if jj >= jb else 0)
        if region == 0 or region == mode:
            continue
        if mode != 0:
            count += 1
        mode = region
    if mode == 0:
        return 0
    c = min(count, switches)
    layer = (1 if mode == 1 else 2) + 2 * c
    return layer


def lagrangian(p: DistanceProblem, x: np.ndarray, lam: float) -> float:
    """``sum P - lam (risk - eps)``: the value every bound of ``x``'s class dominates."""
    return math.fsum(p.reception(x)) - lam * (total_risk(p, x) - p.eps)


def random_path(p: DistanceProblem, seed: int) -> np.ndarray:
    """A rate-feasible path with long holds and full-rate runs (the shapes that matter)."""
    rng = np.random.default_rng(seed)
    r = rate_limit(p)
    x = np.empty(p.N + 1)
    x[0] = p.d0
    step = 0.0
    for k in range(1, p.N + 1):
        if rng.random() < 0.15:
            step = rng.choice([-r, 0.0, r, rng.uniform(-r, r)])
        x[k] = min(max(x[k - 1] + step, p.D1), p.D2 + 2.0)
    return x


@settings(max_examples=12, deadline=None, derandomize=True)
@given(d0=st.floats(15.0, 105.0), frac=st.floats(0.1, 0.9), lam_f=st.floats(0.3, 3.0),
       K=st.sampled_from([1, 2, 4]), buckets=st.sampled_from([3, 5, 9]),
       down=st.booleans(), seed=st.integers(0, 10_000))
def test_dir_bound_dominates_every_path_of_its_class(d0, frac, lam_f, K, buckets, down,
                                                    seed):
    """At any multiplier, each class's bound is above the Lagrangian of every path in that
    class (random paths, classified independently)."""
    p = small(d0, 60, frac)
    lam = lam_f * 0.8
    b = dir_bounds(p, lam, K=K, buckets=buckets, low=0.2, high=0.9, switches=2, down=down,
                   block=8)
    for i in range(25):
        x = random_path(p, seed + i)
        c = classify(p, x, K, 0.2, 0.9, 2, down)
        assert b[c] >= lagrangian(p, np.clip(x, p.D1, p.D2), lam) - 1e-9 * abs(b[c])


@settings(max_examples=8, deadline=None, derandomize=True)
@given(N_e=st.sampled_from([3, 4, 5]), per=st.integers(3, 8), d0=st.floats(20.0, 105.0),
       frac=st.floats(0.1, 0.9))
def test_switch_bound_never_below_the_exact_discrete_optimum(N_e, per, d0, frac):
    """``max_c min_lam g_c`` dominates the exact discrete optimum (method "exact")."""
    p = small(d0, N_e * per, frac)
    plan = optnav.solve(p, method="exact", n_e=3, N_e=N_e)
    x0 = retreat_profile(p)
    res = switch_bound(p, x0, math.fsum(p.reception(x0)), K=2, max_dps=12)
    assert res.bound.value >= plan.value * (1 - 1e-12)
    assert np.all(res.class_bounds <= np.inf)


@settings(max_examples=5, deadline=None, derandomize=True)
@given(d0=st.floats(30.0, 100.0), frac=st.floats(0.2, 0.8), lam_f=st.floats(0.5, 2.0))
def test_class_bounds_never_below_brute_force(d0, frac, lam_f):
    """The profile-split variant against complete enumeration at (n_e, N_e) = (2, 4)."""
    p = small(d0, 12, frac)
    plan = optnav.solve(p, method="brute", n_e=2, N_e=4)
    x0 = retreat_profile(p)
    for lam in (0.5 * lam_f, lam_f):
        b = class_bounds(p, lam, x0, K=2, low=0.2, high=0.9)
        assert b.max() >= plan.value * (1 - 1e-12)


def test_jump_only_loosens_and_barely():
    """The stationary jump is a super-solution: never below the stage-by-stage DP. A layer
    whose predecessor layer holds at a higher rate inherits that rate over the jump (a
    constant loss, whatever N): within 1e-3 relative here, equal where none does."""
    p = long_t(3000)
    for lam in (0.7, 0.81):
        a = dir_bounds(p, lam, K=2, jump=True, block=64)
        b = dir_bounds(p, lam, K=2, jump=False)
        fin = np.isfinite(b)
        assert np.all(a[fin] >= b[fin] - 1e-12 * np.abs(b[fin]))
        assert np.all(a[fin] - b[fin] <= 1e-3 * np.abs(b[fin]))
        assert np.min(a[fin] - b[fin]) <= 1e-9 * np.max(np.abs(b[fin]))


def test_buckets_partition_the_offsets():
    """Every cell offset -K..K lies in exactly one move bucket; full-rate moves alone."""
    for K in (1, 2, 3, 8, 16):
        for n in (3, 5, 7, 9):
            olo, ohi, mid = _buckets(K, n)
            covered = np.concatenate([np.arange(a, b + 1) for a, b in zip(olo, ohi, strict=True)])
            assert sorted(covered.tolist()) == list(range(-K, K + 1))
            assert olo[0] == ohi[0] == -K and olo[-1] == ohi[-1] == K
            assert np.all((mid >= olo) & (mid <= ohi))


@pytest.mark.parametrize("geometry", [{}, {"d0": 100.0}, {"d0": 130.0}, {"d0": 111.0}])
def test_phase_primal_admissible_and_better_than_retreat(geometry):
    """Phase profiles keep the budget and the rate bound, their values are their sums, and
    the best beats the retreat profile."""
    p = long_t(2000, **geometry)
    out = phase_primal(p, iters=25)
    assert out
    r = rate_limit(p)
    for value, _family, x, _a in out:
        assert abs(x[0] - p.d0) < 1e-12 and x.min() >= p.D1
        assert np.all(np.abs(np.diff(x)) <= r * (1 + 1e-12))
        assert total_risk(p, x) <= p.eps * (1 + 1e-12)
        assert value == pytest.approx(math.fsum(p.reception(x)), rel=1e-12)
    assert out[0][0] > math.fsum(p.reception(retreat_profile(p)))
    if p.d0 <= p.D2:
        x = phase_profile(p, "low-high", 12.0, 500.0)
        assert x[500] == pytest.approx(12.0) and x[-1] == pytest.approx(p.D2)


@pytest.mark.parametrize("family", ["low-high", "high-low", "hold"])
def test_phase_profiles_from_beyond_d2_start_at_d0(family):
    """A start beyond D2 (d0 = 130 m, D2 = 110 m): every phase profile starts at d0 and keeps
    the rate bound (the two-level shapes were capped at D2 from stage 0, a profile that did
    not start at d0: a held-out check found plans pulled all the way to the retreat)."""
    p = long_t(2000, d0=130.0)
    r = rate_limit(p)
    for a, s in ((p.D1, 0.0), (p.D1, 900.0), (40.0, 1500.0)):
        x = phase_profile(p, family, a, s)
        assert x[0] == p.d0
        assert np.all(np.abs(np.diff(x)) <= r * (1 + 1e-12))


def test_switch_closes_most_of_the_duality_gap_on_beyond_d2():
    """beyond-D2 at N = 1000: the Lagrangian certificate stopped at a 6.9e-2 gap; the phase
    primal and the mode-class bound bring it below 1e-3 (still bracketed, not 1e-6)."""
    p = long_t(1000, d0=100.0)
    value, _fam, x, _a = phase_primal(p, iters=30)[0]
    res = switch_bound(p, x, value, K=4, max_dps=30)
    gap = (res.bound.value - value) / value
    assert 0.0 <= gap < 1e-3


def _low_rate(p: DistanceProblem, lam: float, K: int, buckets: int, n: int) -> float:
    """Per-stage rate of the low layer (last met the low region, no switch) between ``N``
    and ``N + n`` stages, no jump, minus the exact best hold's ``P(a) - lam c(a, a)``."""
    from optnav.solvers.continuous.reduction import tent_risk

    q = long_t(p.N + n)
    a = dir_bounds(p, lam, K=K, buckets=buckets, switches=1, jump=False) - lam * p.eps
    b = dir_bounds(q, lam, K=K, buckets=buckets, switches=1, jump=False) - lam * q.eps
    lv = np.linspace(p.D1, p.D1 + 2.0, 4001)
    hold = np.asarray(p.reception(lv), float) - lam * tent_risk(p, lv, lv)
    return float((b[1] - a[1]) / n - hold.max())


def test_three_buckets_relax_the_hold_at_d1_to_second_order():
    """The optimum holds at D1. Five buckets let a relaxed path zig-zag there with tents
    split off their apex (per-stage excess over the exact best hold about 4.5e-5 at K = 4);
    three buckets split every non-full-rate tent at delta/2, a hold's exact apex, leaving
    only the cell bounds' own error (about 2.2e-7 at K = 4 and 4e-9 at K = 8 since the
    cells take the exact maximum of their quadratic majorant; 5.8e-7 and 3.3e-8 before)."""
    p = long_t(1000)
    lam = 0.809
    five = _low_rate(p, lam, 4, 5, 500)
    three4 = _low_rate(p, lam, 4, 3, 500)
    three8 = _low_rate(p, lam, 8, 3, 500)
    assert five > 1e-5
    assert -1e-9 < three4 < 2e-6
    assert -1e-9 < three8 < 0.2 * three4


def test_three_bucket_class_bound_dominates_the_phase_profiles():
    """Near the tight regime (long-T paper, N = 2000, the default three buckets), each phase
    profile's exact Lagrangian stays below its own class's bound at multipliers around the
    dual optimum."""
    p = long_t(2000)
    out = phase_primal(p, iters=25)
    for lam in (0.80, 0.809, 0.82):
        b = dir_bounds(p, lam, K=4, switches=1)
        for _v, _family, x, _a in out:
            c = classify(p, x, 4, 0.05, 0.999, 1, False)
            assert b[c] >= lagrangian(p, x, lam) - 1e-9 * abs(b[c])


def test_switch_certify_default_gap_on_long_t_paper():
    """The defaults (r/8 grid, three buckets) at N = 1e4 on the paper geometry: the gap was
    5.9e-4 with r/4 and five buckets; now below 1e-4 (not 1e-6: a transition constant of
    about 0.03 in value stays). The bound stays above the primal."""
    from optnav.solvers.continuous.certificate.switch import switch_certify

    p = long_t(10_000)
    x0 = retreat_profile(p)
    sw = switch_certify(p, x0, math.fsum(p.reception(x0)))
    gap = (sw.bound.value - sw.value) / sw.value
    assert 0.0 <= gap < 1e-4


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=4), st.floats(0.0, 2.0),
       st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=9, unique=True))
def test_floor_never_above_the_minimum_of_a_convex_function(kinks, curv, ts):
    """``_floor`` (the stall rule of the class minimisation) is a lower bound of the minimum
    of any convex function consistent with the samples: a max of lines plus a quadratic."""
    from optnav.solvers.continuous.certificate.switch import _floor

    def f(t: float) -> float:
        return max(abs(t - a) * (1.0 + i) for i, a in enumerate(kinks)) + curv * t * t

    t = sorted(ts)
    v = [f(x) for x in t]
    i = int(np.argmin(v))
    if i in (0, len(t) - 1):
        return
    grid = np.linspace(t[i - 1], t[i + 1], 20001)
    true_min = min(f(x) for x in grid)
    assert _floor(t, v, i) <= true_min + 1e-9


@pytest.mark.slow
@pytest.mark.skipif(not HAVE_NUMBA, reason="needs the compiled kernels (the fast extra)")
def test_solve_certifies_long_t_paper_at_one_million_stages():
    """``optnav.solve`` on the long-T paper geometry at N = 1e6 (T = 1e6 s): optimal within
    1e-6 (the holds at D1 and D2 cost the cell bounds nothing since they take the exact
    maximum of their quadratic majorant; gap 6.6e-7, about 25 s on 2 cores)."""
    p = long_t(1_000_000)
    plan = optnav.solve(p, method="continuous", tol=1e-6)
    assert plan.status == "optimal"
    assert plan.value <= plan.upper_bound <= plan.value * (1.0 + 1e-6)


@pytest.mark.skipif(not HAVE_NUMBA, reason="needs the compiled kernels (the fast extra)")
def test_mode_classes_follow_a_profile_that_stays_far_above_d1():
    """Paper models, N = 259, T = 207 s, d0 = 73 m (a held-out check): the plan descends
    slowly and never comes below 33 m, D2 = 137 m is in reach, and the Lagrangian duality gap
    is about 0.1. With the low region at 5 % of [D1, D2] the mode-class bound left 3.9e-2;
    with it just below the profile's own depth, below 2e-3 (6.6e-4 measured)."""
    p = paper_problem(d0=73.09807296990267, D1=5.220826646157851, D2=136.80432813203723,
                      h=0.8039510015052912, N=259, T=206.839043217463, eps=4.573147265047282)
    plan = optnav.solve(p, method="continuous", tol=1e-6)
    assert plan.value <= plan.upper_bound <= plan.value * (1.0 + 2e-3)
    assert sum(b["method"] == "switch" for b in plan.info["bounds"]) >= 2
