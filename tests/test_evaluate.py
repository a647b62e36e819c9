"""The independent evaluator against closed forms and brute-force quadrature."""

from __future__ import annotations

import dataclasses
from decimal import Decimal, localcontext

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate
from typed_errors import INF, NAN, Row, assert_typed_error

import optnav
from optnav.errors import InvalidParameterError
from optnav.evaluate import piece_risk


def _quad_piece(problem, a, b, tau):
    """Adaptive quadrature in time of the cut-off risk rate, split at the D2 crossing."""
    f = lambda t: float(problem.risk_rate(a + (b - a) * t / tau))  # noqa: E731
    pts = []
    if (a - problem.D2) * (b - problem.D2) < 0:
        pts.append(tau * (problem.D2 - a) / (b - a))
    val, _ = integrate.quad(f, 0.0, tau, points=pts or None, epsabs=0, epsrel=1e-13, limit=200)
    return val


@settings(derandomize=True, max_examples=200, deadline=None)
@given(
    a=st.floats(10.0, 200.0),
    b=st.floats(10.0, 200.0),
    tau=st.floats(0.1, 30.0),
)
def test_piece_risk_matches_quadrature(a, b, tau):
    prob = optnav.paper_problem()
    got = float(piece_risk(prob, a, b, tau))
    assert got == pytest.approx(_quad_piece(prob, a, b, tau), rel=1e-10, abs=1e-14)


def test_piece_risk_closed_form_cases():
    prob = optnav.paper_problem()
    # flat piece below D2: tau * C(a)
    assert piece_risk(prob, 20.0, 20.0, 10.0) == pytest.approx(10.0 / 20.0, rel=1e-15)
    # entirely above D2: zero
    assert piece_risk(prob, 120.0, 130.0, 10.0) == 0.0
    # crossing D2 upward from 100 to 120 over 20 s: (20/20) * ln(110/100)
    assert piece_risk(prob, 100.0, 120.0, 20.0) == pytest.approx(np.log(1.1), rel=1e-14)
    # symmetric in direction
    assert piece_risk(prob, 120.0, 100.0, 20.0) == pytest.approx(np.log(1.1), rel=1e-14)
    # a nearly flat piece keeps full relative accuracy (log1p)
    d = 1e-9
    assert piece_risk(prob, 50.0, 50.0 + d, 10.0) == pytest.approx(10.0 / (50.0 + d / 2), rel=1e-14)


def test_generic_integral_matches_closed_form():
    """A user model without a closed form is integrated to 1e-12 relative."""
    user = optnav.CallableRisk(lambda d: 1.0 / d)
    closed = optnav.ReciprocalRisk()
    a = np.array([10.0, 10.0, 37.3, 99.0])
    b = np.array([110.0, 10.5, 80.1, 109.99])
    np.testing.assert_allclose(user.integral(a, b), closed.integral(a, b), rtol=1e-12)
    prob = optnav.paper_problem(risk=user)
    ref = optnav.paper_problem()
    rates = [0.3, -0.3, 0.12, -0.06, 0.0]
    assert optnav.evaluate_rates(prob, rates).risk == pytest.approx(
        optnav.evaluate_rates(ref, rates).risk, rel=1e-12
    )


@settings(derandomize=True, max_examples=60, deadline=None)
@given(
    d0=st.floats(10.0, 150.0),
    rates=st.lists(st.integers(-5, 5), min_size=1, max_size=7),
    N=st.integers(1, 60),
)
def test_evaluate_rates_against_dense_time_grid(d0, rates, N):
    """Value from explicit sampling, risk from quadrature of each interval in time."""
    prob = optnav.paper_problem(d0=d0, N=N)
    e = np.array(rates) * prob.h / 5
    ev = optnav.evaluate_rates(prob, e)
    N_e = len(e)
    de = prob.T / N_e

    def D(t):
        i = min(int(t // de), N_e - 1)
        return d0 + de * e[:i].sum() + e[i] * (t - i * de)

    value = sum(float(prob.reception(D(t))) for t in prob.times)
    assert ev.value == pytest.approx(value, rel=1e-12)
    risk = 0.0
    for i in range(N_e):
        a, b = D(i * de), D(i * de) + e[i] * de
        risk += _quad_piece(prob, a, b, de)
    assert ev.risk == pytest.approx(risk, rel=1e-9, abs=1e-13)
    grid = np.concatenate([np.linspace(0, prob.T, 2001), np.arange(N_e + 1) * de])
    assert ev.min_distance == pytest.approx(min(D(t) for t in grid), abs=1e-9)
    expect_ok = ev.min_distance >= prob.D1 and ev.risk <= prob.eps
    assert ev.feasible == expect_ok or abs(ev.risk - prob.eps) < 1e-9


def test_violations_are_reported():
    prob = optnav.paper_problem(d0=12.0, eps=0.1)
    ev = optnav.evaluate_rates(prob, [-0.3, 0.6])
    assert not ev.feasible
    joined = " ".join(ev.violations)
    assert "D1" in joined and "h=" in joined and "eps" in joined


def test_plan_verify_catches_tampering():
    plan = optnav.solve_discrete(optnav.paper_problem(), 2, 3, method="brute")
    plan.verify()
    bad = dataclasses.replace(plan, value=plan.value + 1e-3)
    with pytest.raises(optnav.VerificationError, match="reported value"):
        bad.verify()
    off_grid = dataclasses.replace(plan, rates=plan.rates + 0.01)
    with pytest.raises(optnav.VerificationError, match="grid"):
        off_grid.verify()
    low_bound = dataclasses.replace(plan, upper_bound=plan.value - 0.1)
    with pytest.raises(optnav.VerificationError, match="upper bound"):
        low_bound.verify()


def test_plan_path_interpolates_and_checks_times():
    plan = optnav.solve_discrete(optnav.paper_problem(), 5, 5, method="brute")
    t = np.array([0.0, 5.0, 10.0, 25.0, 50.0])
    np.testing.assert_allclose(plan.path(t), [50.0, 51.5, 53.0, 54.8, 49.4], rtol=1e-12)
    np.testing.assert_allclose(plan.path(plan.problem.times), plan.distance, rtol=1e-12)
    with pytest.raises(optnav.InvalidParameterError, match="t must be"):
        plan.path([-1.0])
    d = plan.to_dict()
    assert d["status"] == "optimal" and d["method"] == "brute" and len(d["distance"]) == 51


# -- bad input --------------------------------------------------------------------------------
P = optnav.paper_problem

EVAL_ROWS: list[Row] = [
    ("path nan", lambda: optnav.evaluate_path(P(), [0, 50], [50, NAN]), InvalidParameterError, "finite"),
    ("path inf", lambda: optnav.evaluate_path(P(), [0, 50], [50, INF]), InvalidParameterError, "finite"),
    (
        "path lengths",
        lambda: optnav.evaluate_path(P(), [0, 25, 50], [50, 50]),
        InvalidParameterError,
        "knot_times",
    ),
    ("path one knot", lambda: optnav.evaluate_path(P(), [0], [50]), InvalidParameterError, "knot_times"),
    (
        "path unsorted",
        lambda: optnav.evaluate_path(P(), [50, 0], [50, 50]),
        InvalidParameterError,
        "increase",
    ),
    (
        "path short window",
        lambda: optnav.evaluate_path(P(), [0, 40], [50, 50]),
        InvalidParameterError,
        "from 0 to T",
    ),
    (
        "path strings",
        lambda: optnav.evaluate_path(P(), ["a", "b"], [50, 50]),
        InvalidParameterError,
        "numbers",
    ),
    (
        "rates nan",
        lambda: optnav.evaluate_rates(P(), [0.1, NAN]),
        InvalidParameterError,
        "rates must be finite",
    ),
    ("rates empty", lambda: optnav.evaluate_rates(P(), []), InvalidParameterError, "rates"),
    ("rates 2-D", lambda: optnav.evaluate_rates(P(), [[0.1, 0.2]]), InvalidParameterError, "rates"),
    ("rates strings", lambda: optnav.evaluate_rates(P(), ["fast"]), InvalidParameterError, "rates"),
]


@pytest.mark.parametrize("call, exc, match", [pytest.param(*r[1:], id=r[0]) for r in EVAL_ROWS])
def test_bad_values_raise_typed_errors(call, exc, match):
    assert_typed_error(call, exc, match)


def test_short_pieces_split_at_declared_breakpoints() -> None:
    import optnav
    from optnav.evaluate import piece_risk
    from optnav.models.callable import CallableRisk

    def step(d: np.ndarray) -> np.ndarray:
        return np.where(d < 30.0, 0.05, 0.01)

    a = np.array([29.9995, 29.0, 25.0])
    b = np.array([30.0004, 31.0, 35.0])
    tau = np.array([0.003, 0.1, 1.0])
    exact = tau / (b - a) * (0.05 * (30.0 - a) + 0.01 * (b - 30.0))
    declared = optnav.paper_problem().replace(risk=CallableRisk(step, breakpoints=[30.0]))
    assert np.allclose(piece_risk(declared, a, b, tau), exact, rtol=1e-12, atol=0.0)
    undeclared = optnav.paper_problem().replace(risk=CallableRisk(step))
    assert abs(piece_risk(undeclared, a[:1], b[:1], tau[:1])[0] / exact[0] - 1) > 1e-3


# -- scale-free numerics (issue 12; docs/guide/numerics.md) ---------------------------------

RATIOS = [1e-15, 1e-13, 1e-11, 1e-9, 1e-7, 1e-5, 1e-3, 1e-1]


def _ln(x: Decimal) -> Decimal:
    """Natural logarithm in 50-digit decimal arithmetic (the high-precision reference)."""
    with localcontext() as ctx:
        ctx.prec = 50
        return x.ln()


@pytest.mark.parametrize("ratio", RATIOS)
@pytest.mark.parametrize("a", [1e-3, 50.0, 1e9])
def test_piece_risk_of_nearly_flat_pieces_against_50_digits(a: float, ratio: float) -> None:
    """``tau/(b-a) * s*ln(b/a)`` at ``(b-a)/a`` from 1e-15 to 0.1: full relative accuracy.

    The reference is the same piece in 50-digit decimal arithmetic (from the rounded ``b``, so
    the comparison measures the evaluator, not the rounding of its inputs)."""
    problem = optnav.paper_problem(d0=a, D1=a / 2, D2=a * 10, risk=optnav.ReciprocalRisk(scale=a))
    b = a * (1 + ratio)
    tau = 7.0
    with localcontext() as ctx:
        ctx.prec = 50
        A, B = Decimal(a), Decimal(b)
        ref = float(Decimal(tau) * A * _ln(B / A) / (B - A))
    assert float(piece_risk(problem, a, b, tau)) == pytest.approx(ref, rel=4e-16)
    assert float(piece_risk(problem, b, a, tau)) == pytest.approx(ref, rel=4e-16)


@pytest.mark.parametrize("ratio", RATIOS)
def test_tent_risk_of_a_tiny_rate_step_against_50_digits(ratio: float) -> None:
    """The continuous reduction's tent risk when ``h*delta/a`` is tiny: the legs' rises come
    from the sample difference, not from ``m - a`` (which lost every digit at 1e-15)."""
    from optnav.solvers.continuous.reduction import tent_risk

    problem = optnav.paper_problem(h=50.0 * ratio)  # h*delta / d0 = ratio
    a, b = 50.0, 50.0 + 0.3 * problem.h  # within one rate step
    with localcontext() as ctx:
        ctx.prec = 50
        A, B = Decimal(a), Decimal(b)
        r = Decimal(problem.h) * Decimal(problem.delta)
        m = (A + B + r) / 2
        ref = float((_ln(m / A) + _ln(m / B)) / Decimal(problem.h))
    assert float(tent_risk(problem, a, b)) == pytest.approx(ref, rel=1e-13)


def test_rate_check_allows_the_rounding_of_large_distances() -> None:
    """Samples near 1e9 m with h*dt = 1e-3 m: an exact-rate path rounds by up to an ulp
    (1.2e-7 m, 1.2e-4 of a step) and must pass; a path 1e-3 over h must not."""
    problem = optnav.paper_problem(d0=1e9, D1=5e8, D2=2e9, h=1e-3, eps=1e3)
    times = np.linspace(0.0, problem.T, 51)
    exact = problem.d0 + problem.h * times
    assert np.any(np.abs(np.diff(exact) / np.diff(times)) > problem.h * (1 + 1e-9))  # rounding
    assert optnav.evaluate_path(problem, times, exact).feasible
    fast = problem.d0 + 1.001 * problem.h * times
    ev = optnav.evaluate_path(problem, times, fast)
    assert not ev.feasible and "max |dD/dt|" in ev.violations[0]


def test_rate_allowance_is_the_documented_rule() -> None:
    from optnav.evaluate import RATE_RTOL, RATE_ULPS, rate_allowance

    problem = optnav.paper_problem(d0=1e6, D1=10.0, D2=2e6)
    v = np.array([1e6, 1e6 + 1.0, 1e6 - 2.0])
    dt = np.array([10.0, 20.0])
    slack = RATE_ULPS * (np.spacing(1e6) + problem.h * np.spacing(problem.T))
    np.testing.assert_array_equal(rate_allowance(problem, v, dt), problem.h * dt * (1 + RATE_RTOL) + slack)


def test_distance_floor_allows_the_rounding_of_the_knots() -> None:
    """d0 = 1e9 m and D1 = 1 m: a knot that should be D1 is off by ~an ulp of 1e9 (1.2e-7 m),
    far above 1e-12 * D1; it passes, and a knot 1e-6 m below D1 does not."""
    from optnav.evaluate import distance_floor

    problem = optnav.paper_problem(d0=1e9, D1=1.0, D2=2e9, h=1e8, eps=1e12)
    t = np.array([0.0, 10.0, problem.T])
    assert optnav.evaluate_path(problem, t, [1e9, 1.0 - 1.2e-7, 1.0]).feasible
    assert not optnav.evaluate_path(problem, t, [1e9, 1.0 - 1e-6, 1.0]).feasible
    assert distance_floor(problem, [1e9, 1.0]) == pytest.approx(1.0 - 4 * np.spacing(1e9), rel=1e-15)


# The reproducers of issue 12 (benchmarks/results/fuzz_wide/reproducers.json) and the wide
# fuzz's (d0 == D1 with a tiny h): right answers or a ScaleError, never a VerificationError.

def test_large_distances_solve_and_verify() -> None:
    P = optnav.paper_problem
    problem = P(d0=1e8, D1=5e7, D2=2e8, h=1e-3, eps=1.5e-6)
    plans = [optnav.solve(problem, method=m, n_e=3, N_e=2) for m in ("brute", "exact")]
    assert plans[0].value == pytest.approx(plans[1].value, rel=1e-12)
    for plan in plans:
        assert plan.evaluate().feasible and plan.risk <= problem.eps * (1 + 1e-12)


@pytest.mark.parametrize("method", ["brute", "exact"])
def test_start_on_D1_with_a_tiny_rate(method: str) -> None:
    """The discrete solvers kept a level 2.5e-11 relative below D1 (their slack was 1e-10, the
    evaluator's 1e-12): the plan failed its own verification."""
    problem = optnav.paper_problem(h=1e-10, d0=100.0, D1=100.0, N=1, eps=1.0)
    plan = optnav.solve(problem, method=method, n_e=1, N_e=2)
    assert plan.evaluate().min_distance >= problem.D1 * (1 - 1e-12)
    assert plan.value == pytest.approx(1.0 / 101.2 + 1.0 / (101.2 + 5e-9), rel=1e-12)


def test_continuous_at_a_tiny_rate_holds_or_beats_d0() -> None:
    """h = 1e-9: the continuous solver called eps = 1.000001 infeasible with min_risk
    1.0000036, though holding d0 = 50 m for 50 s has risk exactly 1."""
    problem = optnav.paper_problem(h=1e-9, eps=1.000001)
    plan = optnav.solve(problem, method="continuous")
    hold = optnav.evaluate_rates(problem, [0.0])
    assert hold.risk == pytest.approx(1.0, rel=1e-15)
    assert plan.value >= hold.value and plan.risk <= problem.eps * (1 + 1e-12)
    with pytest.raises(optnav.InfeasibleError) as info:
        optnav.solve(problem.replace(eps=0.999), method="continuous")
    retreat = optnav.evaluate_rates(problem, [problem.h])
    assert info.value.min_risk == pytest.approx(retreat.risk, rel=1e-13)


@pytest.mark.parametrize("method", ["brute", "exact", "continuous"])
def test_unresolvable_rate_step_is_refused(method: str) -> None:
    """h = 1e-11 m/s over 1 s against 50 m is 2e-13 of the distance, 900 ulp: a ScaleError
    naming the ratio and the limit, before any work."""
    from optnav.problem import MIN_RATE_STEP

    problem = optnav.paper_problem(h=1e-11, eps=1.000001)
    options = {} if method == "continuous" else {"n_e": 3, "N_e": 2}
    assert_typed_error(lambda: optnav.solve(problem, method=method, **options), optnav.ScaleError,
                       f"h*delta/d_max must be >= {MIN_RATE_STEP:.3g}")
    call = (optnav.solve_continuous if method == "continuous" else
            lambda p: optnav.solve_discrete(p, 3, 2, method=method))
    assert_typed_error(lambda: call(problem), optnav.ScaleError, "units in the last place")
    # just above the limit the same window is solved
    assert MIN_RATE_STEP == pytest.approx(1e4 * 2.0**-52)
    ok = problem.replace(h=1.01 * MIN_RATE_STEP * 50.0)
    assert optnav.solve(ok, method=method, **options).evaluate().feasible


@settings(derandomize=True, max_examples=40, deadline=None)
@given(
    metres=st.floats(1e-3, 1e6),
    seconds=st.floats(1e-4, 1e4),
    rates=st.lists(st.sampled_from([-1.0, -0.6, -0.2, 0.0, 0.4, 1.0]), min_size=1, max_size=6),
)
def test_evaluation_is_unit_free(metres: float, seconds: float, rates: list[float]) -> None:
    """The same rate profile in other units: value equal, risk and distances scaled, to 1e-12."""
    base = optnav.paper_problem(d0=30.0, eps=0.6)
    scaled = base.replace(
        d0=30.0 * metres, T=base.T * seconds, D1=base.D1 * metres, D2=base.D2 * metres,
        h=base.h * metres / seconds, eps=0.6 * seconds,
        reception=optnav.ReciprocalReception(offset=1.2 * metres, scale=metres),
        risk=optnav.ReciprocalRisk(scale=metres),
    )
    e = np.asarray(rates) * base.h
    ev, ev2 = optnav.evaluate_rates(base, e), optnav.evaluate_rates(scaled, e * metres / seconds)
    assert ev2.value == pytest.approx(ev.value, rel=1e-12)
    assert ev2.risk / seconds == pytest.approx(ev.risk, rel=1e-12)
    np.testing.assert_allclose(ev2.distance / metres, ev.distance, rtol=1e-12)
    assert ev2.feasible == ev.feasible


def test_rate_bound_sees_slopes_less_the_rounding_of_the_knots() -> None:
    """A distance-dependent bound met with equality at d ~ 2.7e9 m: the knots' slopes exceed it
    by 4e-9 relative from rounding alone, which the rate bound (tolerance 1e-9) refused."""
    from optnav.navigation.ratebound import SpeedRateBound

    bound = SpeedRateBound(V_max=2.74, v=1.7, rho=0.0)
    h = float(bound.max_rate(1e9, -1))
    problem = optnav.paper_problem(d0=2.72e9, D1=1.36e9, D2=5.44e9, h=h, eps=1e12, rate_bound=bound)
    plan = optnav.solve(problem, method="exact", n_e=1, N_e=7)
    v, t = plan.knot_values, plan.knot_times
    raw = np.diff(v) / np.diff(t)
    assert not np.all(bound.admissible(v[:-1], v[1:], raw))  # the premise: rounding alone
    assert plan.evaluate().feasible and np.allclose(plan.rates, -h, rtol=1e-15)


@pytest.mark.parametrize("method", ["brute", "exact"])
def test_value_known_to_the_rounding_of_an_excursion(method: str) -> None:
    """h*T/D1 ~ 1e10: the best profile leaves 1.4 mm, goes 6e5 m out and comes back. Its last
    sample carries the rounding of 6e5 m (1e-10 m, 7e-8 of the sample) and P = exp(-d/1 mm) is
    steep there: the solver's and the evaluator's values differ by 1.8e-9 relative, which
    value_rounding covers (the discrete solvers raised VerificationError)."""
    from optnav.evaluate import value_rounding

    problem = optnav.DistanceProblem(
        d0=0.00136, T=368100.0, N=2, D1=0.001017, D2=0.004511, h=26.7, eps=2.6e6,
        reception=optnav.ExponentialReception(p0=1.0, length=0.001),
        risk=optnav.ReciprocalRisk(scale=0.001),
    )
    with np.errstate(over="ignore"):  # the solvers also evaluate P at levels far below D1
        plan = optnav.solve(problem, method=method, n_e=4, N_e=4)
    assert plan.evaluate().feasible and float(np.max(plan.knot_values)) > 1e5
    allowed = value_rounding(problem, plan.distance, float(np.max(plan.knot_values)), 5)
    assert 1e-9 * plan.value < allowed < 1e-4 * plan.value
