"""The faster exact solver (compiled dominance, band-limited programmes, secant dual steps,
candidate buffer) against complete search, its numpy reference code, and its own bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import optnav
import optnav.solvers.discrete.exact as exact_module
import optnav.solvers.discrete.stages as stages_module
from optnav.solvers._deadline import Deadline
from optnav.solvers.discrete.kernels import HAVE_NUMBA, dominance_kernel
from tests.test_discrete import instances

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="the compiled kernels need numba")

SETTINGS = settings(derandomize=True, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow])


def _brute(problem, n_e, N_e):
    try:
        return optnav.solve_discrete(problem, n_e, N_e, method="brute")
    except optnav.InfeasibleError:
        return None


def _exact(problem, n_e, N_e, **options):
    try:
        return optnav.solve_discrete(problem, n_e, N_e, method="exact", **options)
    except optnav.InfeasibleError:
        return None


@SETTINGS
@given(instances())
def test_fast_exact_equals_brute_force_and_its_bound_holds(case):
    """The optimum of random small classes equals complete search to 1e-12, is re-verified by
    the evaluator, and the (secant-accelerated) dual bound is never below it."""
    prob, n_e, N_e = case
    brute = _brute(prob, n_e, N_e)
    exact = _exact(prob, n_e, N_e)
    assert (brute is None) == (exact is None)
    if brute is None:
        return
    assert exact.status is optnav.Status.OPTIMAL
    assert math.isclose(exact.value, brute.value, rel_tol=1e-12)
    exact.verify()
    if "dual_bound" in exact.info:
        assert exact.info["dual_bound"] >= brute.value * (1 - 1e-12)


@pytest.fixture
def numpy_only(monkeypatch):
    """Run the solver on its numpy code (as without numba)."""
    def apply() -> None:
        monkeypatch.setattr(exact_module, "HAVE_NUMBA", False)
        monkeypatch.setattr(stages_module, "HAVE_NUMBA", False)
    return apply


CASES = [
    (optnav.paper_problem(), 5, 5),
    (optnav.paper_problem(), 7, 6),
    (optnav.paper_problem(), 12, 4),
    (optnav.paper_problem(d0=115.0, eps=0.2), 6, 6),
    (optnav.paper_problem(d0=20.0, eps=6.0), 6, 5),
    (optnav.paper_problem(d0=30.0, eps=1.5), 9, 3),
]


@pytest.mark.parametrize("problem, n_e, N_e", CASES)
def test_kernels_equal_the_numpy_code(problem, n_e, N_e, numpy_only):
    """Compiled and numpy programmes give bitwise the same tables, and the search the same
    labels and plan (the band-limited loops, the pushed forward programme, the least-risk
    programmes on reachable levels, the compiled dominance and the candidate buffer)."""
    fast = _prepare(problem, n_e, N_e)
    plan_fast = _exact(problem, n_e, N_e)
    numpy_only()
    ref = _prepare(problem, n_e, N_e)
    plan_ref = _exact(problem, n_e, N_e)
    st_f, st_r = fast.st, ref.st
    reach = _reachable(st_f)
    np.testing.assert_array_equal(np.where(reach, fast.Rsuf, np.inf),
                                  np.where(reach, ref.Rsuf, np.inf))
    np.testing.assert_array_equal(fast.Rpre, ref.Rpre)
    assert fast.dual.lam == ref.dual.lam and fast.dual.bound == ref.dual.bound
    lams = np.array([0.9, 1.0, 1.1]) * fast.dual.lam
    for name in ("lagrangian_backward", "lagrangian_forward"):
        a, b = getattr(st_f, name)(lams), getattr(st_r, name)(lams)
        for field in ("score", "value", "risk", "choice"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=name)
    # the forward table pruned by the node bound against the incumbent, as the search uses it
    G_f, G_r = st_f.lagrangian_backward(lams), st_r.lagrangian_backward(lams)
    margin = exact_module.BOUND_RTOL * fast.scale
    a = st_f.lagrangian_forward(lams, prune=(G_f.score, fast.eps_tol, fast.dual.value, margin))
    b = st_r.lagrangian_forward(lams, prune=(G_r.score, ref.eps_tol, ref.dual.value, margin))
    for field in ("score", "value", "risk", "choice"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    ks_a = st_f.lagrangian_path(fast.dual.lam * 1.001)
    ks_b = st_r.lagrangian_path(fast.dual.lam * 1.001)
    np.testing.assert_array_equal(ks_a[0], ks_b[0])
    assert plan_fast.value == plan_ref.value
    np.testing.assert_array_equal(plan_fast.rates, plan_ref.rates)
    for key in ("labels", "pruned_bound", "pruned_dominance", "pruned_feasibility"):
        assert plan_fast.info.get(key) == plan_ref.info.get(key), key


def _prepare(problem, n_e, N_e):
    return exact_module._prepare(problem, n_e, N_e, Deadline(math.inf), {})


def _reachable(st_):
    """(N_e + 1, M) levels within ``n_e * i`` of d0 at layer ``i``."""
    idx = np.arange(st_.n_levels)[None, :]
    layer = np.arange(st_.N_e + 1)[:, None]
    return np.abs(idx - st_.start) <= st_.n_e * layer


@SETTINGS
@given(st.integers(0, 300), st.integers(1, 9), st.integers(0, 2**32 - 1),
       st.sampled_from([1, 2, 5]))
def test_dominance_kernel_keeps_what_the_lexsort_code_keeps(n, levels, seed, grid):
    """Same labels, same order, ties included (values and risks drawn on a coarse grid)."""
    rng = np.random.default_rng(seed)
    lev = rng.integers(0, levels, n)
    val = np.round(rng.random(n) * grid, 1)
    rsk = np.round(rng.random(n) * grid, 1)
    ub = rng.random(n)
    inc, margin = float(rng.random() * 0.5), 1e-3
    keep = ub + margin >= inc
    expect = np.flatnonzero(keep)[exact_module._dominance(lev[keep], val[keep], rsk[keep])]
    got, passed = dominance_kernel(lev, val, rsk, ub, margin, inc, levels)
    assert passed == int(keep.sum())
    np.testing.assert_array_equal(np.asarray(got), expect)


@SETTINGS
@given(instances())
def test_pruning_never_drops_the_optimum(case):
    """The complete-search optimum lies inside the restricted bands, and at each of its
    levels the Lagrangian node bound (F + G + lam*eps at the search's multipliers, the bound
    of every label pruning) is at least its value."""
    prob, n_e, N_e = case
    brute = _brute(prob, n_e, N_e)
    if brute is None:
        return
    prep = _prepare(prob, n_e, N_e)
    st_ = prep.st
    ks = np.rint(brute.rates * n_e / prob.h).astype(np.int64) + n_e
    levels = [st_.start]
    for k in ks:
        levels.append(int(st_.dest[levels[-1], k]))
    v, _, ok = st_.path_totals(ks)
    assert ok and math.isclose(v, brute.value, rel_tol=1e-12)
    for i, m in enumerate(levels):
        band = st_.band(i)
        assert band.start <= m < band.stop, (i, m, band)
    if prep.dual.optimal:
        return
    lams = np.unique(np.asarray(exact_module.LAMBDA_FACTORS) * prep.dual.lam)
    G, F = st_.lagrangian_backward(lams), st_.lagrangian_forward(lams)
    margin = exact_module.BOUND_RTOL * prep.scale
    Fp = st_.lagrangian_forward(lams, prune=(G.score, prep.eps_tol, prep.dual.value, margin))
    for i, m in enumerate(levels):
        node = F.score[i, m] + G.score[i, m] + lams * prep.eps_tol
        assert float(node.min()) + margin >= v, (i, m, node, v)
        pruned = Fp.score[i, m] + G.score[i, m] + lams * prep.eps_tol  # pruned table too
        assert float(pruned.min()) + margin >= v, (i, m, pruned, v)
    assert prep.info["dual_bound"] >= v


def test_small_buffers_and_compaction_give_the_same_labels(monkeypatch):
    """A candidate buffer that must grow and compact often changes no label."""
    prob = optnav.paper_problem(d0=115.0, eps=0.2)
    ref = optnav.solve_discrete(prob, 6, 6, method="exact")
    monkeypatch.setattr(exact_module, "_BLOCK", 5)
    monkeypatch.setattr(exact_module, "_COMPACT", 17)
    plan = optnav.solve_discrete(prob, 6, 6, method="exact")
    assert plan.value == ref.value
    np.testing.assert_array_equal(plan.rates, ref.rates)
    assert plan.info["labels"] == ref.info["labels"]


def test_phase_seconds_cover_the_solve():
    """plan.info names every phase with wall and CPU seconds."""
    plan = optnav.solve_discrete(optnav.paper_problem(), 8, 8, method="exact")
    phases = plan.info["phase_seconds"]
    assert set(phases) == {"stage tables", "least-risk programmes", "Lagrangian dual",
                           "bound tables", "beam search", "label search"}
    assert all(v >= 0 for v in phases.values())
    assert set(plan.info["phase_cpu_seconds"]) == set(phases)


@SETTINGS
@given(instances(), st.sampled_from([1, 3, 50]))
def test_beam_incumbent_never_changes_the_optimum(case, width):
    """With or without the beam that seeds the incumbent (any width), the optimum is the same
    and equals complete search; the beam's incumbent is never above it."""
    prob, n_e, N_e = case
    brute = _brute(prob, n_e, N_e)
    if brute is None:
        return
    old = exact_module.BEAM_WIDTH
    try:
        exact_module.BEAM_WIDTH = 0
        plain = _exact(prob, n_e, N_e)
        exact_module.BEAM_WIDTH = width
        beamed = _exact(prob, n_e, N_e)
    finally:
        exact_module.BEAM_WIDTH = old
    assert "beam_labels" not in plain.info
    assert math.isclose(beamed.value, brute.value, rel_tol=1e-12)
    assert math.isclose(plain.value, brute.value, rel_tol=1e-12)
    assert beamed.status is optnav.Status.OPTIMAL
    if "beam_incumbent" in beamed.info:
        assert beamed.info["beam_incumbent"] <= brute.value * (1 + 1e-12)


def test_beam_prunes_the_d2_window():
    """On the window starting beyond D2 the beam's incumbent cuts the labels by orders of
    magnitude (2.3e6 without it at (50, 50)); the same optimum with and without."""
    prob = optnav.paper_problem(d0=115.0, eps=0.2)
    old = exact_module.BEAM_WIDTH
    try:
        exact_module.BEAM_WIDTH = 0
        plain = optnav.solve_discrete(prob, 20, 20, method="exact")
    finally:
        exact_module.BEAM_WIDTH = old
    beamed = optnav.solve_discrete(prob, 20, 20, method="exact")
    assert beamed.value == plain.value
    assert beamed.info["labels"] * 20 < plain.info["labels"], (beamed.info, plain.info)
