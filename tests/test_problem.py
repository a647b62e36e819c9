"""Invalid input is rejected with typed errors that name the parameter; TOML round trips."""

from __future__ import annotations

import math

import numpy as np
import pytest
from typed_errors import INF, NAN, Row, assert_typed_error

import optnav
from optnav.errors import InvalidParameterError, ProblemTooLargeError
from optnav.io import load_problem

P = optnav.paper_problem


def _increasing(d: np.ndarray) -> np.ndarray:
    return np.minimum(1.0, d / 1000.0)


BASE = dict(d0=50.0, T=50.0, N=50, D1=10.0, D2=110.0, h=0.3, eps=0.95)


def _with(**changes):
    out = dict(BASE)
    out.update(changes)
    return out


@pytest.mark.parametrize("kwargs, exc, match", [
    (_with(d0=math.nan), InvalidParameterError, r"d0 must be finite, got d0=nan"),
    (_with(T=math.inf), InvalidParameterError, r"T must be finite, got T=inf"),
    (_with(D1=-math.inf), InvalidParameterError, r"D1 must be finite"),
    (_with(h=math.nan), InvalidParameterError, r"h must be finite"),
    (_with(eps=math.inf), InvalidParameterError, r"eps must be finite"),
    (_with(D2=math.nan), InvalidParameterError, r"D2 must be finite"),
    (_with(T=0.0), InvalidParameterError, r"T must be > 0, got T=0.0"),
    (_with(T=-5.0), InvalidParameterError, r"T must be > 0, got T=-5.0"),
    (_with(h=0.0), InvalidParameterError, r"h must be > 0, got h=0.0"),
    (_with(h=-0.3), InvalidParameterError, r"h must be > 0"),
    (_with(eps=0.0), InvalidParameterError, r"eps must be > 0, got eps=0.0"),
    (_with(eps=-1.0), InvalidParameterError, r"eps must be > 0, got eps=-1.0"),
    (_with(D1=0.0, d0=5.0), InvalidParameterError, r"D1 must be > 0"),
    (_with(D1=-1.0), InvalidParameterError, r"D1 must be > 0"),
    (_with(D1=110.0), InvalidParameterError, r"D1 must be < D2, got D1=110.0, D2=110.0"),
    (_with(D1=120.0, d0=130.0), InvalidParameterError, r"D1 must be < D2, got D1=120.0"),
    (_with(d0=9.5), InvalidParameterError, r"d0 must be >= D1.*got d0=9.5, D1=10.0"),
    (_with(N=2.5), InvalidParameterError, r"N must be an integer, got N=2.5"),
    (_with(N=50.0), InvalidParameterError, r"N must be an integer"),
    (_with(N=True), InvalidParameterError, r"N must be an integer"),
    (_with(N=0), InvalidParameterError, r"N must be >= 1, got N=0"),
    (_with(N=-3), InvalidParameterError, r"N must be >= 1"),
    (_with(d0="50"), InvalidParameterError, r"d0 must be a real number"),
    (_with(eps=None), InvalidParameterError, r"eps must be a real number"),
    (_with(reception=lambda d: 1 / d), InvalidParameterError, r"reception must be a ReceptionModel"),
    (_with(risk="1/d"), InvalidParameterError, r"risk must be a RiskModel"),
    (_with(rate_bound=3.0), InvalidParameterError, r"rate_bound must provide"),
    # user models that are not admissible on the reachable range [D1, d0 + h*T]
    (_with(reception=optnav.CallableReception(lambda d: d / 100.0, name="rising")),
     InvalidParameterError, r"reception.*non-increasing"),
    (_with(reception=optnav.CallableReception(lambda d: 50.0 / d, name="above one")),
     InvalidParameterError, r"reception.*probability in \[0, 1\]"),
    (_with(reception=optnav.CallableReception(lambda d: -1.0 / d, name="negative")),
     InvalidParameterError, r"reception.*probability in \[0, 1\]"),
    (_with(risk=optnav.CallableRisk(lambda d: np.sin(d / 10.0) + 2.0, name="wavy")),
     InvalidParameterError, r"risk.*non-increasing"),
    (_with(risk=optnav.CallableRisk(lambda d: -1.0 / d, name="negative risk")),
     InvalidParameterError, r"risk must be >= 0"),
    (_with(risk=optnav.CallableRisk(lambda d: np.where(d > 30, np.nan, 1 / d), name="nan")),
     InvalidParameterError, r"risk must be finite"),
])
def test_distance_problem_rejects(kwargs, exc, match):
    with pytest.raises(exc, match=match) as info:
        optnav.DistanceProblem(**kwargs)
    assert isinstance(info.value, ValueError)


def test_error_names_parameter_and_value():
    with pytest.raises(InvalidParameterError) as info:
        optnav.DistanceProblem(**_with(h=-0.3))
    assert info.value.parameter == "h"
    assert info.value.value == -0.3


def test_problem_is_immutable():
    prob = optnav.paper_problem()
    with pytest.raises(AttributeError):
        prob.d0 = 60.0  # type: ignore[misc]
    assert prob.replace(d0=60.0).d0 == 60.0 and prob.d0 == 50.0
    with pytest.raises(InvalidParameterError, match="d0 must be >= D1"):
        prob.replace(d0=1.0)


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(n_e=0), InvalidParameterError, r"n_e must be >= 1, got n_e=0"),
    (dict(N_e=0), InvalidParameterError, r"N_e must be >= 1, got N_e=0"),
    (dict(n_e=-2), InvalidParameterError, r"n_e must be >= 1"),
    (dict(n_e=2.5), InvalidParameterError, r"n_e must be a positive integer, got n_e=2.5"),
    (dict(N_e=3.0), InvalidParameterError, r"N_e must be a positive integer"),
    (dict(N_e="5"), InvalidParameterError, r"N_e must be a positive integer"),
    (dict(n_e=True), InvalidParameterError, r"n_e must be a positive integer"),
    (dict(method="dijkstra"), InvalidParameterError, r"method must be one of \['brute', 'exact'"),
    (dict(method=None), InvalidParameterError, r"method must be one of"),
    # brute takes a time_limit now (cb244f5); max_labels is still exact's alone
    (dict(method="brute", max_labels=10), InvalidParameterError,
     r"max_labels is not an option of method 'brute'"),
    (dict(method="exact", max_candidates=10), InvalidParameterError,
     r"max_candidates is not an option of method 'exact'"),
    (dict(method="exact", colour="red"), InvalidParameterError, r"colour is not an option"),
    (dict(method="exact", time_limit=-1.0), InvalidParameterError,
     r"time_limit must be a positive number of seconds"),
    (dict(method="exact", max_labels=0), InvalidParameterError, r"max_labels must be a positive"),
    (dict(n_e=10, N_e=10, method="brute"), ProblemTooLargeError,
     r"1\.668e\+13 candidate profiles exceed the limit of 1e\+08"),
    (dict(n_e=5, N_e=5, method="brute", max_candidates=1000), ProblemTooLargeError,
     r"1\.611e\+05 candidate profiles exceed the limit of 1000"),
])
def test_solve_discrete_rejects(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        optnav.solve_discrete(optnav.paper_problem(), **kwargs)


def test_solve_discrete_rejects_non_problem():
    with pytest.raises(InvalidParameterError, match="problem must be a DistanceProblem"):
        optnav.solve_discrete(BASE, 5, 5)  # type: ignore[arg-type]


def test_too_large_error_carries_the_count():
    with pytest.raises(ProblemTooLargeError) as info:
        optnav.solve_discrete(optnav.paper_problem(), 7, 9, method="brute")
    assert info.value.count == 15**9
    assert info.value.limit == 10**8
    assert "method='exact'" in str(info.value)


def test_brute_limit_can_be_raised():
    plan = optnav.solve_discrete(optnav.paper_problem(), 2, 3, method="brute", max_candidates=125)
    assert plan.info["candidates"] == 125


@pytest.mark.parametrize("prob", [
    optnav.paper_problem(),
    optnav.paper_problem(d0=12.5, eps=2.0, N=17, h=0.7),
    optnav.DistanceProblem(d0=80.0, T=30.0, N=9, D1=5.0, D2=90.0, h=1.1, eps=0.2,
                           reception=optnav.ExponentialReception(0.9, 60.0),
                           risk=optnav.ReciprocalRisk(2.5)),
])
def test_toml_round_trip(prob, tmp_path):
    path = tmp_path / "problem.toml"
    path.write_text(_to_toml(prob.to_dict()))
    back = load_problem(path)
    assert back == prob
    assert back.to_dict() == prob.to_dict()
    assert optnav.evaluate_rates(back, [0.1] * 5).value == optnav.evaluate_rates(prob, [0.1] * 5).value


def test_toml_overrides_and_unknown_keys(tmp_path):
    path = tmp_path / "problem.toml"
    path.write_text(_to_toml(optnav.paper_problem().to_dict()))
    assert load_problem(path, eps=1.2, d0=None).eps == 1.2
    path.write_text(_to_toml({**optnav.paper_problem().to_dict(), "speed": 3.0}))
    with pytest.raises(InvalidParameterError, match="speed is not a DistanceProblem field"):
        load_problem(path)
    data = optnav.paper_problem().to_dict()
    del data["eps"]
    path.write_text(_to_toml(data))
    with pytest.raises(InvalidParameterError, match="eps is required"):
        load_problem(path)
    path.write_text("d0 = [")
    with pytest.raises(InvalidParameterError, match="is not valid TOML"):
        load_problem(path)
    with pytest.raises(InvalidParameterError, match="does not exist"):
        load_problem(tmp_path / "missing.toml")


def _to_toml(data: dict) -> str:
    """A minimal TOML writer for flat problem tables with model sub-tables."""
    def fmt(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        return repr(v)

    lines = [f"{k} = {fmt(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines.extend(f"{kk} = {fmt(vv)}" for kk, vv in v.items())
    return "\n".join(lines) + "\n"


# -- bad input: a typed error naming the parameter ----------------------------------------
PROBLEM_ROWS: list[Row] = [
    ("d0 nan", lambda: P(d0=NAN), InvalidParameterError, "d0 must be finite"),
    ("d0 inf", lambda: P(d0=INF), InvalidParameterError, "d0 must be finite"),
    ("d0 string", lambda: P(d0="50"), InvalidParameterError, "d0 must be a real number"),
    ("d0 < D1", lambda: P(d0=5.0), InvalidParameterError, "d0 must be >= D1"),
    ("T zero", lambda: P(T=0.0), InvalidParameterError, "T must be > 0"),
    ("T negative", lambda: P(T=-50.0), InvalidParameterError, "T must be > 0"),
    ("T nan", lambda: P(T=NAN), InvalidParameterError, "T must be finite"),
    ("D1 zero", lambda: P(D1=0.0), InvalidParameterError, "D1 must be > 0"),
    ("D1 negative", lambda: P(D1=-1.0), InvalidParameterError, "D1 must be > 0"),
    ("D1 >= D2", lambda: P(D1=110.0, d0=120.0), InvalidParameterError, "D1 must be < D2"),
    ("D1 > D2", lambda: P(D1=200.0, d0=250.0), InvalidParameterError, "D1 must be < D2"),
    ("D2 inf", lambda: P(D2=INF), InvalidParameterError, "D2 must be finite"),
    ("h zero", lambda: P(h=0.0), InvalidParameterError, "h must be > 0"),
    ("h negative", lambda: P(h=-0.3), InvalidParameterError, "h must be > 0"),
    ("h*T overflow", lambda: P(h=1e300, T=1e300), InvalidParameterError, "h must keep"),
    ("eps zero", lambda: P(eps=0.0), InvalidParameterError, "eps must be > 0"),
    ("eps negative", lambda: P(eps=-1.0), InvalidParameterError, "eps must be > 0"),
    ("eps nan", lambda: P(eps=NAN), InvalidParameterError, "eps must be finite"),
    ("N zero", lambda: P(N=0), InvalidParameterError, "N must be >= 1"),
    ("N negative", lambda: P(N=-5), InvalidParameterError, "N must be >= 1"),
    ("N float", lambda: P(N=50.0), InvalidParameterError, "N must be an integer"),
    ("N bool", lambda: P(N=True), InvalidParameterError, "N must be an integer"),
    ("N absurd", lambda: P(N=10**12), ProblemTooLargeError, "1e+12 sampling intervals N"),
    (
        "unknown field",
        lambda: P(colour="red"),
        InvalidParameterError,
        "colour is not a DistanceProblem field",
    ),
    ("replace unknown", lambda: P().replace(colour="red"), InvalidParameterError, "colour"),
    (
        "reception not a model",
        lambda: P(reception=lambda d: 1 / d),
        InvalidParameterError,
        "reception must be",
    ),
    ("risk not a model", lambda: P(risk=3.0), InvalidParameterError, "risk must be a RiskModel"),
    (
        "reception increasing",
        lambda: P(reception=optnav.CallableReception(_increasing)),
        InvalidParameterError,
        "reception must be non-increasing",
    ),
    (
        "reception above 1",
        lambda: P(reception=optnav.CallableReception(lambda d: 2.0 + 0 * d)),
        InvalidParameterError,
        "reception must be a probability in [0, 1]",
    ),
    (
        "reception negative",
        lambda: P(reception=optnav.CallableReception(lambda d: -1.0 / d)),
        InvalidParameterError,
        "reception must be a probability",
    ),
    (
        "reception nan",
        lambda: P(reception=optnav.CallableReception(lambda d: np.nan * d)),
        InvalidParameterError,
        "reception must be finite",
    ),
    (
        "reception raises",
        lambda: P(reception=optnav.CallableReception(lambda d: 1 / 0)),
        InvalidParameterError,
        "reception raised ZeroDivisionError",
    ),
    (
        "reception wrong shape",
        lambda: P(reception=optnav.CallableReception(lambda d: np.ones(3))),
        InvalidParameterError,
        "reception",
    ),
    (
        "risk increasing",
        lambda: P(risk=optnav.CallableRisk(lambda d: d)),
        InvalidParameterError,
        "risk must be non-increasing",
    ),
    (
        "risk negative",
        lambda: P(risk=optnav.CallableRisk(lambda d: -1.0 / d)),
        InvalidParameterError,
        "risk must be >= 0",
    ),
    (
        "from_dict not a table",
        lambda: optnav.DistanceProblem.from_dict([1, 2]),
        InvalidParameterError,
        "problem",
    ),
    (
        "from_dict unknown key",
        lambda: optnav.DistanceProblem.from_dict({**P().to_dict(), "colour": 1}),
        InvalidParameterError,
        "colour is not a DistanceProblem field",
    ),
    (
        "from_dict missing key",
        lambda: optnav.DistanceProblem.from_dict({"d0": 50.0}),
        InvalidParameterError,
        "required",
    ),
]



@pytest.mark.parametrize("call, exc, match", [pytest.param(*r[1:], id=r[0]) for r in PROBLEM_ROWS])
def test_bad_values_raise_typed_errors(call, exc, match):
    assert_typed_error(call, exc, match)


def test_check_scale_names_the_ratio_and_the_limit() -> None:
    """``h*delta/d_max`` against ``MIN_RATE_STEP = 1e4 * 2**-52``: unit-free, checked on demand
    (a problem below the limit is still a valid problem: it can be evaluated)."""
    from optnav.errors import ScaleError
    from optnav.problem import MIN_RATE_STEP, MIN_RATE_STEP_ULPS

    assert MIN_RATE_STEP_ULPS == 1e4 and MIN_RATE_STEP == pytest.approx(2.220446049250313e-12)
    ok = optnav.paper_problem()
    assert ok.rate_step_ratio == pytest.approx(0.3 / 65.0)
    ok.check_scale()
    tiny = optnav.paper_problem(h=1e-11, eps=1.0)
    assert optnav.evaluate_rates(tiny, [0.0]).feasible
    assert_typed_error(tiny.check_scale, ScaleError, "h*delta/d_max must be >= 2.22e-12")
    # the same ratio in millimetres and hours: the same verdict
    mm_h = tiny.replace(d0=5e4, D1=1e4, D2=1.1e5, T=50 / 3600, h=1e-8 * 3600, eps=1.0 / 3600,
                        reception=optnav.ReciprocalReception(offset=1200.0, scale=1e3),
                        risk=optnav.ReciprocalRisk(scale=1e3))
    assert mm_h.rate_step_ratio == pytest.approx(tiny.rate_step_ratio, rel=1e-12)
    assert_typed_error(mm_h.check_scale, ScaleError, "units in the last place")
