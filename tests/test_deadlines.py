"""Cooperative deadlines (``time_limit``) of every solver, and the tolerance boundary.

No test here depends on the machine's speed: a deadline is either already past at the first
check (``time_limit=1e-9``) or driven by a counting clock that expires at the ``k``-th check
(``optnav.solvers._deadline.clock`` replaced), so every expiry point is reached on purpose.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import optnav
from optnav.evaluate import FEASIBILITY_RTOL
from optnav.solvers import _deadline
from optnav.solvers._deadline import Deadline, DeadlineReached
from optnav.solvers.continuous.certificate import band
from optnav.solvers.discrete import enumerate as enumerate_module

EXAMPLE = "examples/paper.toml"


class CountingClock:
    """A clock that reads 0 for its first ``k`` readings and 10 afterwards: a deadline of 1 s
    set at the first reading expires exactly at the ``k + 1``-th."""

    def __init__(self, k: int) -> None:
        self.k = k
        self.calls = 0

    def __call__(self) -> float:
        self.calls += 1
        return 0.0 if self.calls <= self.k else 10.0


def _bracketed_or_time_limit(run):
    """Run ``run()``: a verified bracketed (or optimal) plan, or a TimeLimitError."""
    try:
        plan = run()
    except optnav.TimeLimitError as exc:
        assert exc.time_limit > 0 and exc.elapsed >= 0
        assert "time_limit" in str(exc)
        return None
    plan.verify()
    assert plan.status in (optnav.Status.BRACKETED, optnav.Status.OPTIMAL)
    assert plan.upper_bound >= plan.value * (1 - 1e-12)
    return plan


@pytest.mark.parametrize("method", ["brute", "exact"])
def test_discrete_deadline_past_at_the_first_check_is_a_typed_error(method):
    with pytest.raises(optnav.TimeLimitError, match=rf"{method} reached its time_limit=1e-09") as err:
        optnav.solve(optnav.paper_problem(), method=method, n_e=3, N_e=3, time_limit=1e-9)
    assert err.value.method == method


def test_continuous_deadline_past_at_the_first_check_returns_the_retreat_bracketed():
    """The least-risk retreat is always admissible: the continuous solver always has a plan."""
    plan = optnav.solve(optnav.paper_problem(), method="continuous", time_limit=1e-9)
    plan.verify()
    assert plan.status is optnav.Status.BRACKETED
    assert plan.upper_bound >= plan.value
    assert "time limit" in plan.message
    assert plan.info.get("stopped") == "time limit"


def test_every_method_takes_time_limit_with_the_same_validation():
    for name in ("brute", "exact", "continuous"):
        assert "time_limit" in optnav.METHODS[name].options
        with pytest.raises(optnav.InvalidParameterError, match="time_limit"):
            optnav.solve(optnav.paper_problem(), method=name, time_limit=-1.0)


def _count_checks(monkeypatch, run) -> int:
    clock = CountingClock(10**9)
    monkeypatch.setattr(_deadline, "clock", clock)
    run()
    return clock.calls


@pytest.mark.parametrize("method, n_e, N_e", [("exact", 5, 5), ("exact", 3, 12), ("brute", 3, 4)])
def test_discrete_expiry_at_every_check(monkeypatch, method, n_e, N_e):
    """Expiry at each cooperative check in turn (with one stage per compiled call, so that it
    falls between chunks of every numba kernel): a verified bracketed plan or TimeLimitError,
    never another error (no SystemError from compiled code); unexpired, the optimum."""
    monkeypatch.setattr(_deadline, "CHUNK_WORK", 1)  # one layer per kernel call
    monkeypatch.setattr(enumerate_module, "_CHUNK_FLOATS", 20_000)  # brute: a few hundred a chunk
    problem = optnav.paper_problem()
    reference = optnav.solve(problem, method=method, n_e=n_e, N_e=N_e)

    def run():
        return optnav.solve(problem, method=method, n_e=n_e, N_e=N_e, time_limit=1.0)

    total = _count_checks(monkeypatch, run)
    assert total >= 3
    outcomes = []
    for k in range(1, total + 1):
        monkeypatch.setattr(_deadline, "clock", CountingClock(k))
        plan = _bracketed_or_time_limit(run)
        outcomes.append(plan)
        if plan is not None:
            assert plan.value <= reference.value * (1 + 1e-12)
            assert plan.upper_bound >= reference.value * (1 - 1e-12)
    assert outcomes[0] is None  # the first check: nothing known yet
    assert any(p is not None and p.status is optnav.Status.BRACKETED for p in outcomes)
    last = outcomes[-1]
    assert last is not None and math.isclose(last.value, reference.value, rel_tol=1e-12)


def test_exact_bracket_after_the_least_risk_programme_has_no_invented_bound(monkeypatch):
    """Expired in the value tables (after the least-risk path is known): that path, bracketed,
    with ``upper_bound = inf`` (no bound is known yet), ``null`` in JSON."""
    monkeypatch.setattr(_deadline, "CHUNK_WORK", 1)
    problem = optnav.paper_problem()
    for k in range(1, 40):
        monkeypatch.setattr(_deadline, "clock", CountingClock(k))
        plan = _bracketed_or_time_limit(
            lambda: optnav.solve(problem, method="exact", n_e=4, N_e=6, time_limit=1.0))
        if plan is not None and "least-risk path" in plan.message:
            assert plan.upper_bound == math.inf and plan.gap == math.inf
            assert plan.to_dict()["upper_bound"] is None
            return
    pytest.fail("no expiry point between the least-risk programme and the dual")


def test_brute_bracket_is_the_best_of_the_searched_prefix(monkeypatch):
    problem = optnav.paper_problem()
    full = optnav.solve(problem, method="brute", n_e=3, N_e=4)
    monkeypatch.setattr(enumerate_module, "_CHUNK_FLOATS", 20_000)  # a few hundred per chunk
    monkeypatch.setattr(_deadline, "clock", CountingClock(1))  # the start, then expired

    def run():
        return optnav.solve(problem, method="brute", n_e=3, N_e=4, time_limit=1.0)

    with pytest.raises(optnav.TimeLimitError, match="0 of 2401 profiles searched"):
        run()
    for k in range(2, 14):  # k - 1 chunks searched: the best of their candidates, no bound
        monkeypatch.setattr(_deadline, "clock", CountingClock(k))
        plan = _bracketed_or_time_limit(run)
        if plan is not None:
            assert plan.status is optnav.Status.BRACKETED and plan.upper_bound == math.inf
            assert plan.value <= full.value
            assert plan.info["searched"] == (k - 1) * (20_000 // (problem.N + 1 + 4))
            return
    pytest.fail("no feasible profile in the first 12 chunks")


def test_band_kernels_expire_cleanly_between_chunks(monkeypatch):
    """The band DP (grid maximiser and bound) raises the internal DeadlineReached between
    chunks of stages, never a SystemError out of numba; dp_start keeps its within-budget end."""
    problem = optnav.paper_problem(N=300)
    monkeypatch.setattr(_deadline, "CHUNK_WORK", 1)
    monkeypatch.setattr(_deadline, "clock", CountingClock(1))
    past = Deadline(1.0)  # set at the reading 0, expired at every later one
    with pytest.raises(DeadlineReached, match="band DP start"):
        band.grid_path(problem, 1.0, 2, past)
    x = np.full(problem.N + 1, problem.d0)
    with pytest.raises(DeadlineReached, match="band bound"):
        band.band_bound(problem, 1.0, x, 4, deadline=past)
    results = []
    for k in (3, 50, 400, 2000, 10**6):
        monkeypatch.setattr(_deadline, "clock", CountingClock(k))
        try:
            xs, lam = band.dp_start(problem, deadline=Deadline(1.0))
        except DeadlineReached:
            results.append(None)
            continue
        from optnav.solvers.continuous.reduction import total_risk

        assert xs.shape == (problem.N + 1,) and lam > 0
        assert total_risk(problem, xs) <= problem.eps
        results.append(xs)
    assert results[0] is None and results[-1] is not None


def test_ambient_deadline_reaches_band_dp_called_without_one(monkeypatch):
    monkeypatch.setattr(_deadline, "clock", CountingClock(1))
    problem = optnav.paper_problem(N=50)
    band.grid_path(problem, 1.0, 2)  # no deadline at all: runs
    with _deadline.within(Deadline(1.0)), pytest.raises(DeadlineReached):
        band.grid_path(problem, 1.0, 2)
    assert _deadline.ambient() is None


def _cli(argv, capsys):
    from optnav.cli import main

    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("method", ["brute", "exact"])
def test_cli_time_limit_without_a_plan_is_exit_code_2_one_line(capsys, method):
    code, out, err = _cli(["plan", EXAMPLE, "--method", method, "--time-limit", "1e-9"], capsys)
    assert code == 2 and out == ""
    assert err.count("\n") == 1
    assert err.startswith(f"optnav plan: error: {method} reached its time_limit=1e-09 s")
    assert "raise time_limit" in err


def test_cli_time_limit_continuous_prints_the_bracketed_plan(capsys):
    code, out, _err = _cli(["plan", EXAMPLE, "--method", "continuous", "--time-limit", "1e-9"], capsys)
    assert code == 0
    doc = json.loads(out)
    assert doc["status"] == "bracketed" and doc["feasible"] is True
    assert doc["inputs"]["time_limit"] == 1e-9


# -- the tolerance boundary ------------------------------------------------------------------
def _budget_at_the_boundary(risk: float, accept: bool) -> float:
    """The budget ``eps`` with ``risk`` at ``eps (1 + FEASIBILITY_RTOL)``: the largest ``eps``
    the evaluator rejects ``risk`` at (``accept=False``), or the next float up (``True``)."""
    eps = risk / (1 + FEASIBILITY_RTOL)
    while risk <= eps * (1 + FEASIBILITY_RTOL):
        eps = math.nextafter(eps, 0.0)
    while risk > eps * (1 + FEASIBILITY_RTOL):
        eps = math.nextafter(eps, math.inf)
    return eps if accept else math.nextafter(eps, 0.0)


@pytest.mark.parametrize("n_e, N_e", [(3, 3), (5, 5), (6, 3)])  # (6, 3): own sums disagreed
@pytest.mark.parametrize("accept", [True, False])
def test_brute_and_exact_accept_the_same_plans_at_eps_times_1_plus_1e12(n_e, N_e, accept):
    """The optimum of the class sits exactly at ``eps (1 + 1e-12)`` (evaluator's risk): both
    methods return it when the evaluator accepts it, and both the same other plan when not."""
    base = optnav.paper_problem()
    opt = optnav.solve(base, method="brute", n_e=n_e, N_e=N_e)
    problem = base.replace(eps=_budget_at_the_boundary(opt.risk, accept))
    assert (opt.risk <= problem.eps * (1 + FEASIBILITY_RTOL)) is accept
    brute = optnav.solve(problem, method="brute", n_e=n_e, N_e=N_e)
    exact = optnav.solve(problem, method="exact", n_e=n_e, N_e=N_e)
    assert exact.status is optnav.Status.OPTIMAL
    assert brute.value == exact.value
    if accept:
        assert brute.value == opt.value
        np.testing.assert_array_equal(brute.rates, opt.rates)
    else:
        assert brute.value < opt.value
    for plan in (brute, exact):
        assert plan.evaluate().feasible


def test_continuous_expiry_at_sampled_clock_readings(monkeypatch):
    """The continuous solver reads ``time.perf_counter`` in many places (backends, bounds):
    with that clock (and the deadline clock) replaced by a counter, expiry at any sampled
    reading gives a verified plan, bracketed unless its bound still proves ``tol``."""
    import time

    problem = optnav.paper_problem(N=40)
    reference = optnav.solve(problem, method="continuous", tol=1e-4)
    readings = CountingClock(10**9)
    monkeypatch.setattr(time, "perf_counter", readings)
    monkeypatch.setattr(_deadline, "clock", readings)
    optnav.solve(problem, method="continuous", tol=1e-4, time_limit=1.0)
    total = readings.calls
    assert total > 10
    ks = sorted({int(k) for k in np.geomspace(1, total, 16)})
    for k in ks:
        clock = CountingClock(k)
        monkeypatch.setattr(time, "perf_counter", clock)
        monkeypatch.setattr(_deadline, "clock", clock)
        plan = optnav.solve(problem, method="continuous", tol=1e-4, time_limit=1.0)
        plan.verify()
        assert plan.value <= reference.upper_bound * (1 + 1e-9)
        assert plan.upper_bound >= reference.value * (1 - 1e-9)
        if plan.status is optnav.Status.OPTIMAL:
            assert plan.gap <= 1e-4
        else:
            assert plan.status is optnav.Status.BRACKETED


def test_grid_bound_declines_past_its_deadline():
    from optnav.solvers.continuous.certificate.grid import grid_bound

    problem = optnav.paper_problem(N=30)
    assert grid_bound(problem, 1.0, deadline=-math.inf).value == math.inf
    assert math.isfinite(grid_bound(problem, 1.0).value)


def test_deadline_benchmark_quick_writes_its_tables(tmp_path):
    """``python -m benchmarks.deadlines --quick`` runs and writes its files (no timing checked)."""
    from benchmarks import deadlines

    assert deadlines.main(["--quick", "--repeats", "1", "--out", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "deadlines.json").read_text())["rows"]
    assert {r["method"] for r in rows} == {"brute", "exact", "continuous"}
    assert all(r["time_limit"] == 0.5 and r["ratio"] >= 0 for r in rows)
    assert (tmp_path / "deadlines_summary.csv").exists() and (tmp_path / "deadlines.png").exists()
