"""Model constructors and ``model_from_dict``: bad input raises a typed error naming the parameter."""

from __future__ import annotations

from decimal import Decimal, localcontext

import numpy as np
import pytest
from typed_errors import INF, NAN, Row, assert_typed_error

import optnav
from optnav.errors import InvalidParameterError

MODEL_ROWS: list[Row] = [
    (
        "reciprocal offset negative",
        lambda: optnav.ReciprocalReception(-1.0),
        InvalidParameterError,
        "reception.offset",
    ),
    (
        "reciprocal offset nan",
        lambda: optnav.ReciprocalReception(NAN),
        InvalidParameterError,
        "reception.offset",
    ),
    (
        "reciprocal offset string",
        lambda: optnav.ReciprocalReception("a"),
        InvalidParameterError,
        "reception.offset",
    ),
    (
        "exponential p0 > 1",
        lambda: optnav.ExponentialReception(p0=2.0),
        InvalidParameterError,
        "reception.p0",
    ),
    (
        "exponential length 0",
        lambda: optnav.ExponentialReception(length=0.0),
        InvalidParameterError,
        "reception.length",
    ),
    ("risk scale 0", lambda: optnav.ReciprocalRisk(0.0), InvalidParameterError, "risk.scale"),
    ("risk scale inf", lambda: optnav.ReciprocalRisk(INF), InvalidParameterError, "risk.scale"),
    ("callable not callable", lambda: optnav.CallableReception(3), InvalidParameterError, "must be callable"),
    (
        "model_from_dict not a table",
        lambda: optnav.model_from_dict("reception", [1]),
        InvalidParameterError,
        "table",
    ),
    (
        "model_from_dict no kind",
        lambda: optnav.model_from_dict("reception", {}),
        InvalidParameterError,
        "reception.kind",
    ),
    (
        "model_from_dict unknown kind",
        lambda: optnav.model_from_dict("reception", {"kind": "laser"}),
        InvalidParameterError,
        "reception.kind must be one of",
    ),
    (
        "model_from_dict kind not a string",
        lambda: optnav.model_from_dict("reception", {"kind": ["a"]}),
        InvalidParameterError,
        "reception.kind must be a string",
    ),
    (
        "model_from_dict unknown key",
        lambda: optnav.model_from_dict("reception", {"kind": "reciprocal", "colour": 1}),
        InvalidParameterError,
        "unknown or missing keys",
    ),
    (
        "acoustic frequency nan",
        lambda: optnav.AcousticReception(frequency_khz=NAN),
        InvalidParameterError,
        "reception.frequency_khz",
    ),
    (
        "acoustic shipping > 1",
        lambda: optnav.AcousticReception(shipping=2.0),
        InvalidParameterError,
        "reception.shipping",
    ),
    (
        "table increasing beyond [0,1]",
        lambda: optnav.TableReception([1, 2], [0.5, 1.5]),
        InvalidParameterError,
        "reception.value",
    ),
    ("table one range", lambda: optnav.TableRisk([5, 5], [0.1, 0.2]), InvalidParameterError, "risk.distance"),
]



@pytest.mark.parametrize("call, exc, match", [pytest.param(*r[1:], id=r[0]) for r in MODEL_ROWS])
def test_bad_values_raise_typed_errors(call, exc, match):
    assert_typed_error(call, exc, match)


def test_callable_breakpoints_are_declared_and_validated() -> None:
    import pytest

    from optnav import InvalidParameterError
    from optnav.models.callable import CallableReception, CallableRisk

    C = CallableRisk(lambda d: np.where(d < 30.0, 0.05, 0.01), breakpoints=[40.0, 30.0, 30.0])
    assert C.breakpoints() == (30.0, 40.0)
    assert CallableReception(lambda d: 1.0 / (1.0 + d)).breakpoints() == ()
    with pytest.raises(InvalidParameterError):
        CallableRisk(lambda d: 1.0 / d, breakpoints=[float("nan")])
    with pytest.raises(InvalidParameterError):
        CallableRisk(lambda d: 1.0 / d, breakpoints=["x"])


def test_callable_step_risk_integrates_exactly_across_declared_jump() -> None:
    from optnav.models.callable import CallableRisk

    C = CallableRisk(lambda d: np.where(d < 30.0, 0.05, 0.01), breakpoints=[30.0])
    a, b = np.array([12.0, 29.5, 31.0]), np.array([45.0, 30.25, 33.0])
    exact = 0.05 * (np.minimum(b, 30.0) - np.minimum(a, 30.0)) + 0.01 * (
        np.maximum(b, 30.0) - np.maximum(a, 30.0))
    assert np.allclose(C.integral(a, b), exact, rtol=1e-12, atol=0.0)


# -- integrals of nearly flat intervals (issue 12; docs/guide/numerics.md) ------------------

RATIOS = [1e-15, 1e-12, 1e-9, 1e-6, 1e-3, 1e-1]


@pytest.mark.parametrize("ratio", RATIOS)
@pytest.mark.parametrize("a", [1e-3, 50.0, 1e9])
def test_exponential_integral_near_a_equals_b(a: float, ratio: float) -> None:
    """``length * p0 * exp(-a/L) * -expm1(-(b-a)/L)``: a difference P(a) - P(b) lost
    ``log10(1/ratio)`` digits (all of them at 1e-15)."""
    model = optnav.ExponentialReception(p0=0.75, length=3.0 * a)
    b = a * (1 + ratio)
    with localcontext() as ctx:  # the reference in 50-digit decimal arithmetic
        ctx.prec = 50
        A, B, L = Decimal(a), Decimal(b), Decimal(3.0 * a)
        ref = float(Decimal("0.75") * L * ((-A / L).exp() - (-B / L).exp()))
    assert float(model.integral(a, b)) == pytest.approx(ref, rel=1e-15)
    assert float(model.integral(b, a)) == pytest.approx(-ref, rel=1e-15)


@pytest.mark.parametrize("ratio", RATIOS)
@pytest.mark.parametrize("a", [1e-3, 50.0, 1e9])
def test_quadrature_integral_near_a_equals_b(a: float, ratio: float) -> None:
    """A model without a closed form (a user 1/d) over ``[a, a(1 + ratio)]``: one rule straight
    over the interval; a difference of two partial integrals from the cell's edge lost digits."""
    model = optnav.CallableRisk(lambda d: a / d)
    model.integral(a / 2, 2 * a)  # the quadrature table covers a cell around a
    b = a * (1 + ratio)
    with localcontext() as ctx:
        ctx.prec = 50
        ref = float(Decimal(a) * (Decimal(b) / Decimal(a)).ln())
    assert float(model.integral(a, b)) == pytest.approx(ref, rel=1e-13)


def test_reciprocal_reception_scale_is_a_unit_change() -> None:
    """``scale / (offset + d)``: in kilometres the paper's P is ``0.001 / (0.0012 + d)``."""
    km = optnav.ReciprocalReception(offset=1.2e-3, scale=1e-3)
    m = optnav.ReciprocalReception()
    d = np.array([10.0, 50.0, 110.0])
    np.testing.assert_allclose(km(d / 1e3), m(d), rtol=1e-15)
    np.testing.assert_allclose(km.derivative(d / 1e3) / 1e3, m.derivative(d), rtol=1e-15)
    np.testing.assert_allclose(km.second_derivative(d / 1e3) / 1e6, m.second_derivative(d), rtol=1e-15)
    np.testing.assert_allclose(km.integral(0.01, 0.05) * 1e3, m.integral(10.0, 50.0), rtol=1e-15)
    assert m.to_dict() == {"kind": "reciprocal", "offset": 1.2}  # the paper's table unchanged
    assert optnav.models.model_from_dict("reception", km.to_dict()) == km
    assert_typed_error(lambda: optnav.ReciprocalReception(scale=0.0), InvalidParameterError,
                       "reception.scale")
