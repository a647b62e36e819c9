"""Vehicle limits and the speed rate bound: bad input raises a typed error naming the parameter."""

from __future__ import annotations

import pytest
from typed_errors import NAN, Row, assert_typed_error

import optnav
from optnav.errors import InvalidParameterError

NAVIGATION_ROWS: list[Row] = [
    ("AUV V_max nan", lambda: optnav.AUV(V_max=NAN), InvalidParameterError, "V_max"),
    ("USV W_max negative", lambda: optnav.USV(W_max=-1.0), InvalidParameterError, "W_max"),
    (
        "SpeedRateBound rho nan",
        lambda: optnav.SpeedRateBound(V_max=2.74, v=1.7, rho=NAN),
        InvalidParameterError,
        "rho",
    ),
]


@pytest.mark.parametrize("call, exc, match", [pytest.param(*r[1:], id=r[0]) for r in NAVIGATION_ROWS])
def test_bad_values_raise_typed_errors(call, exc, match):
    assert_typed_error(call, exc, match)
