"""Measured reception and risk curves: isotonic fit, PCHIP interpolant, residuals, CSV and TOML."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate
from scipy.optimize import isotonic_regression

import optnav
import optnav.io
from optnav.errors import InvalidParameterError
from optnav.models.tabulated import TableReception, TableRisk, isotonic_nonincreasing, read_table_csv


def synthetic_trial(seed: int = 0):
    """A synthetic sea-trial log: 20 packets at each of 12 ranges, logistic truth, binomial noise."""
    rng = np.random.default_rng(seed)
    d = np.arange(10.0, 130.0, 10.0)
    truth = 1.0 / (1.0 + np.exp((d - 70.0) / 8.0))
    sent = np.full(d.size, 20)
    received = rng.binomial(sent, truth)
    return d, received, sent, truth


# -- the isotonic fit ------------------------------------------------------------------------
def test_pav_known_example():
    fit = isotonic_nonincreasing([1.0, 0.5, 0.7, 0.2])
    np.testing.assert_allclose(fit, [1.0, 0.6, 0.6, 0.2])
    fit_w = isotonic_nonincreasing([1.0, 0.5, 0.7, 0.2], [1, 3, 1, 1])
    np.testing.assert_allclose(fit_w, [1.0, 0.55, 0.55, 0.2])


@settings(derandomize=True, max_examples=100, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0, 1), st.floats(0.1, 10)), min_size=1, max_size=40),
)
def test_pav_matches_scipy(pairs):
    y = np.array([p[0] for p in pairs])
    w = np.array([p[1] for p in pairs])
    ours = isotonic_nonincreasing(y, w)
    ref = isotonic_regression(y, weights=w, increasing=False).x
    np.testing.assert_allclose(ours, ref, atol=1e-12)
    assert np.all(np.diff(ours) <= 1e-15)


# -- the fitted curve -------------------------------------------------------------------------
def test_residuals_of_a_violating_table():
    m = TableReception([10, 20, 30, 40], [1.0, 0.5, 0.7, 0.2])
    np.testing.assert_allclose(m.fitted, [1.0, 0.6, 0.6, 0.2])
    np.testing.assert_allclose(m.residuals, [0.0, -0.1, 0.1, 0.0], atol=1e-15)
    assert m.rms_residual == pytest.approx(np.sqrt(0.02 / 4))
    assert m.max_abs_residual == pytest.approx(0.1)
    assert "rms_residual=0.0707" in repr(m)


def test_monotone_table_is_interpolated_exactly():
    d = np.array([5.0, 20.0, 50.0, 90.0])
    v = np.array([0.99, 0.9, 0.4, 0.05])
    m = TableReception(d, v)
    np.testing.assert_allclose(m(d), v)
    assert m.rms_residual == 0.0


def test_curve_is_c1_monotone_in_range_and_held_outside():
    d, received, sent, _ = synthetic_trial()
    m = TableReception(d, received / sent, weight=sent)
    x = np.linspace(0.0, 200.0, 20001)
    p = m(x)
    assert np.all((p >= 0) & (p <= 1))
    assert np.all(np.diff(p) <= 1e-15)
    assert np.all(p[x <= d[0]] == m.fitted[0]) and np.all(p[x >= d[-1]] == m.fitted[-1])
    # C1 inside: left and right derivative limits agree at interior knots.
    for k in d[1:-1]:
        assert float(m.derivative(k - 1e-9)) == pytest.approx(float(m.derivative(k + 1e-9)), abs=1e-6)
    assert np.all(m.derivative(x[(x < d[0]) | (x > d[-1])]) == 0.0)
    inner = x[(x > d[0] + 1e-3) & (x < d[-1] - 1e-3)]
    fd = (m(inner + 1e-6) - m(inner - 1e-6)) / 2e-6
    np.testing.assert_allclose(m.derivative(inner), fd, atol=1e-6)
    m.check(1.0, 300.0)


def test_integral_is_exact_including_the_held_parts():
    d, received, sent, _ = synthetic_trial(1)
    m = TableReception(d, received / sent, weight=sent)
    assert m.exact_integral
    for a, b in [(0.0, 200.0), (15.0, 65.0), (130.0, 300.0), (80.0, 12.0)]:
        ref = integrate.quad(
            lambda t: float(m(t)),
            a,
            b,
            points=[k for k in d if min(a, b) < k < max(a, b)],
            limit=400,
            epsabs=1e-13,
            epsrel=1e-13,
        )[0]
        assert float(m.integral(a, b)) == pytest.approx(ref, rel=1e-10, abs=1e-10)


def test_synthetic_trial_fit_recovers_the_truth():
    d, received, sent, truth = synthetic_trial()
    m = TableReception(d, received / sent, weight=sent)
    # Binomial standard error with 20 packets is at most 0.11; the monotone fit is within it.
    assert np.max(np.abs(m.fitted - truth)) < 0.15
    assert 0.0 < m.rms_residual < 0.1


def test_risk_table_and_cutoff_in_a_problem():
    risk = TableRisk([10, 30, 60, 110], [0.1, 0.03, 0.015, 0.009])
    problem = optnav.paper_problem(risk=risk)
    assert problem.risk_rate(120.0) == 0.0
    plan = optnav.solve_discrete(problem, 3, 3, method="brute")
    plan.verify()


def test_extrapolation_error_is_caught_by_the_problem():
    table = TableReception([20, 60, 120], [0.9, 0.5, 0.1], extrapolation="error")
    with pytest.raises(InvalidParameterError, match="outside the table"):
        optnav.paper_problem(reception=table)  # D1 = 10 m is not covered
    optnav.paper_problem(reception=table, D1=20.0)  # covered: fine


# -- files -----------------------------------------------------------------------------------
def test_csv_with_sent_and_received(tmp_path):
    d, received, sent, _ = synthetic_trial()
    path = tmp_path / "trial.csv"
    lines = ["range,sent,received"] + [f"{a},{s},{r}" for a, s, r in zip(d, sent, received, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    _dist, value, weight = read_table_csv(path)
    np.testing.assert_allclose(value, received / sent)
    np.testing.assert_allclose(weight, sent)
    m = TableReception(file=path)
    assert m == TableReception(d, received / sent, weight=sent)
    assert "trial.csv" in repr(m)


def test_toml_problem_with_a_relative_table_file(tmp_path):
    (tmp_path / "trial.csv").write_text("distance,value\n10,0.98\n40,0.9\n80,0.3\n130,0.02\n")
    (tmp_path / "risk.csv").write_text("d,c\n10,0.1\n110,0.009\n")
    (tmp_path / "p.toml").write_text(
        "d0 = 50.0\nT = 50.0\nN = 50\nD1 = 10.0\nD2 = 110.0\nh = 0.3\neps = 0.95\n"
        '[reception]\nkind = "table"\nfile = "trial.csv"\n'
        '[risk]\nkind = "table"\nfile = "risk.csv"\n'
    )
    problem = optnav.io.load_problem(tmp_path / "p.toml")
    assert isinstance(problem.reception, TableReception) and isinstance(problem.risk, TableRisk)
    # Serialised inline: the copy no longer needs the CSV file.
    again = optnav.DistanceProblem.from_dict(problem.to_dict())
    assert again == problem


@pytest.mark.parametrize(
    "text, match",
    [
        ("distance,value\n", "header row and at least one data row"),
        ("foo,value\n1,0.5\n", "no range column"),
        ("distance,bar\n1,0.5\n", "no value column"),
        ("distance,value\n1,abc\n", "non-numeric cell 'abc'.*row 2"),
        ("distance,value\n1\n", "non-numeric cell None"),
        ("range,sent,received\n10,5,6\n", "received <= sent"),
    ],
)
def test_bad_csv_files_are_rejected(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InvalidParameterError, match=match):
        TableReception(file=path)


def test_missing_csv_file(tmp_path):
    with pytest.raises(InvalidParameterError, match="does not exist"):
        TableReception(file=tmp_path / "nope.csv")


@pytest.mark.parametrize(
    "cls, kwargs, parameter",
    [
        (TableReception, dict(distance=[1, 2], value=[0.5, 1.5]), "reception.value"),
        (TableReception, dict(distance=[1, 2], value=[0.5, -0.1]), "reception.value"),
        (TableRisk, dict(distance=[1, 2], value=[0.5, -0.1]), "risk.value"),
        (TableReception, dict(distance=[1, 2, 3], value=[0.5, 0.4]), "reception.value"),
        (TableReception, dict(distance=[1, 1], value=[0.5, 0.4]), "reception.distance"),
        (TableReception, dict(distance=[1, float("nan")], value=[0.5, 0.4]), "reception.distance"),
        (TableReception, dict(distance=[1, 2], value=[0.5, float("inf")]), "reception.value"),
        (TableReception, dict(distance=[-1, 2], value=[0.5, 0.4]), "reception.distance"),
        (TableReception, dict(distance=[1, 2], value=[0.5, 0.4], weight=[1, 0]), "reception.weight"),
        (TableReception, dict(distance=[1, 2], value=[0.5, 0.4], weight=[1]), "reception.weight"),
        (TableReception, dict(distance=[[1, 2]], value=[[0.5, 0.4]]), "reception.distance"),
        (TableReception, dict(distance=["a", "b"], value=[0.5, 0.4]), "reception.distance"),
        (TableReception, dict(distance=[1, 2], value=[0.5, 0.4], extrapolation="linear"), "extrapolation"),
        (TableReception, dict(distance=None, value=None), "reception.distance"),
        (TableReception, dict(distance=[0.0, 2.2e-309], value=[1.0, 0.0]), "reception.distance"),
        (TableReception, dict(distance=[1, 2], value=[0.5, 0.4], file="x.csv"), "reception.file"),
    ],
)
def test_invalid_tables_name_the_parameter(cls, kwargs, parameter):
    with pytest.raises(InvalidParameterError) as info:
        cls(**kwargs)
    assert parameter in info.value.parameter


def test_unknown_table_key_is_rejected():
    with pytest.raises(InvalidParameterError, match="unknown or missing keys"):
        optnav.model_from_dict(
            "reception", {"kind": "table", "distance": [1, 2], "value": [1, 0], "smooth": 1}
        )


def _cubic_integral_exact(m: TableRisk, a: float, b: float) -> float:
    """``integral_a^b`` of the fitted curve in exact rational arithmetic, for ``a, b`` inside
    one piece: the piece's float coefficients, integrated exactly (the reference)."""
    from fractions import Fraction

    pp = m._pchip  # the PCHIP curve as a scipy PPoly: c[k, i] (x - x_i)^(3-k)
    i = int(np.searchsorted(pp.x, a, side="right")) - 1
    x0 = Fraction(float(pp.x[i]))

    def primitive(x: float) -> Fraction:
        t = Fraction(x) - x0
        return sum((Fraction(float(pp.c[k, i])) * t ** (4 - k) / (4 - k) for k in range(4)),
                   Fraction(0))

    return float(primitive(b) - primitive(a))


@pytest.mark.parametrize("ratio", [1e-15, 1e-12, 1e-9, 1e-6, 1e-3])
@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e9])
def test_integral_of_a_nearly_flat_interval_is_exact(scale: float, ratio: float) -> None:
    """Within one piece of the curve a 3-point rule (exact for a cubic) integrates directly:
    the difference of the antiderivative at two close limits lost ``log10(1/ratio)`` digits."""
    m = TableRisk(distance=np.array([0.0, 10.0, 30.0, 80.0, 200.0]) * scale,
                  value=[5.0, 3.0, 1.0, 0.5, 0.1])
    for a in (20.0 * scale, 45.0 * scale):
        b = a * (1 + ratio)
        ref = _cubic_integral_exact(m, a, b)
        assert float(m.integral(a, b)) == pytest.approx(ref, rel=1e-14)
        assert float(m.integral(b, a)) == pytest.approx(-ref, rel=1e-14)
    # beyond the table, where the curve is held, the integral is the held value times b - a
    a = 250.0 * scale
    b = a * (1 + ratio)
    assert float(m.integral(a, b)) == pytest.approx(0.1 * (b - a), rel=1e-15)
    # arrays mixing near and far limits: each by its own route
    got = m.integral(np.array([20.0, 5.0]) * scale, np.array([20.0 * (1 + ratio), 150.0]) * scale)
    assert got[0] == pytest.approx(_cubic_integral_exact(m, 20.0 * scale, 20.0 * scale * (1 + ratio)),
                                   rel=1e-14)
    assert got[1] == pytest.approx(float(m._primitive(np.array(150.0 * scale))
                                         - m._primitive(np.array(5.0 * scale))), rel=1e-13)
