"""The independent evaluator against closed forms and brute-force quadrature."""

from __future__ import annotations

import dataclasses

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
