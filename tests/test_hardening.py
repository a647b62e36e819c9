"""Every public function and CLI command against bad input: a typed error naming the parameter.

Each row is ``(id, call, exception type, text the message must contain)``. Every function named
here exists: a missing one fails its rows, it is never skipped.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import optnav
import optnav.io
from optnav.errors import (
    InfeasibleError,
    InvalidParameterError,
    OptnavError,
    ProblemTooLargeError,
)

NAN, INF = float("nan"), float("inf")
P = optnav.paper_problem
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "paper.toml"

Row = tuple[str, Callable[[], Any], type[BaseException], str]


def _increasing(d: np.ndarray) -> np.ndarray:
    return np.minimum(1.0, d / 1000.0)


# -- the problem ------------------------------------------------------------------------------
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

# -- models -----------------------------------------------------------------------------------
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

# -- discrete solvers -------------------------------------------------------------------------
METHODS = ["brute", "exact"]


def _solve(method: str, n_e: Any = 3, N_e: Any = 3, problem: Any = None, **options: Any) -> Any:
    return optnav.solve_discrete(P() if problem is None else problem, n_e, N_e, method=method, **options)


def _discrete_rows(m: str) -> list[Row]:
    return [
        (f"{m} n_e zero", lambda: _solve(m, 0, 3), InvalidParameterError, "n_e must be >= 1"),
        (f"{m} N_e zero", lambda: _solve(m, 3, 0), InvalidParameterError, "N_e must be >= 1"),
        (f"{m} n_e negative", lambda: _solve(m, -2, 3), InvalidParameterError, "n_e must be >= 1"),
        (
            f"{m} n_e float",
            lambda: _solve(m, 2.5, 3),
            InvalidParameterError,
            "n_e must be a positive integer",
        ),
        (
            f"{m} N_e float",
            lambda: _solve(m, 3, 3.0),
            InvalidParameterError,
            "N_e must be a positive integer",
        ),
        (
            f"{m} n_e string",
            lambda: _solve(m, "3", 3),
            InvalidParameterError,
            "n_e must be a positive integer",
        ),
        (f"{m} n_e bool", lambda: _solve(m, True, 3), InvalidParameterError, "n_e"),
        (f"{m} N_e nan", lambda: _solve(m, 3, NAN), InvalidParameterError, "N_e"),
        (f"{m} absurd class", lambda: _solve(m, 10**6, 10**6), ProblemTooLargeError, "exceed the limit"),
        (f"{m} absurd n_e", lambda: _solve(m, 10**9, 1), ProblemTooLargeError, "exceed the limit"),
        (f"{m} absurd N_e", lambda: _solve(m, 3, 10**6), ProblemTooLargeError, "exceed the limit"),
        (
            f"{m} unknown option",
            lambda: _solve(m, colour=1),
            InvalidParameterError,
            "colour is not an option",
        ),
        (f"{m} eps below minimum", lambda: _solve(m, problem=P(eps=1e-6)), InfeasibleError, "choose eps >="),
        (
            f"{m} problem not a problem",
            lambda: _solve(m, problem={"d0": 50}),
            InvalidParameterError,
            "problem",
        ),
    ]


DISCRETE_ROWS: list[Row] = [
    *_discrete_rows("brute"),
    *_discrete_rows("exact"),
    (
        "unknown method",
        lambda: optnav.solve_discrete(P(), 3, 3, method="magic"),
        InvalidParameterError,
        "method must be one of",
    ),
    (
        "brute max_candidates string",
        lambda: _solve("brute", max_candidates="x"),
        InvalidParameterError,
        "max_candidates",
    ),
    (
        "brute max_candidates nan",
        lambda: _solve("brute", max_candidates=NAN),
        InvalidParameterError,
        "max_candidates",
    ),
    (
        "brute max_candidates zero",
        lambda: _solve("brute", max_candidates=0),
        InvalidParameterError,
        "max_candidates",
    ),
    ("exact time_limit nan", lambda: _solve("exact", time_limit=NAN), InvalidParameterError, "time_limit"),
    (
        "exact time_limit negative",
        lambda: _solve("exact", time_limit=-1.0),
        InvalidParameterError,
        "time_limit",
    ),
]

# -- evaluation -------------------------------------------------------------------------------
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


# -- files ------------------------------------------------------------------------------------
def _toml(tmp: Path, text: str, name: str = "p.toml") -> Path:
    path = tmp / name
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return path


GOOD = "d0 = 50.0\nT = 50.0\nN = 50\nD1 = 10.0\nD2 = 110.0\nh = 0.3\neps = 0.95\n"
FILE_CASES: list[tuple[str, str | bytes | None, dict[str, Any], str]] = [
    ("missing file", None, {}, "does not exist"),
    ("malformed", "d0 = [\n", {}, "is not valid TOML"),
    ("not utf-8", b"\xff\xfe\x00d0 = 1\n", {}, "is not valid TOML"),
    ("empty", "", {}, "is required"),
    ("unknown key", GOOD + "colour = 'red'\n", {}, "colour is not a DistanceProblem field"),
    ("string value", GOOD.replace("d0 = 50.0", "d0 = 'fifty'"), {}, "d0 must be a real number"),
    ("array value", GOOD.replace("T = 50.0", "T = [50.0]"), {}, "T must be a real number"),
    ("integer as N float", GOOD.replace("N = 50", "N = 50.5"), {}, "N must be an integer"),
    (
        "unknown model key",
        GOOD + "[reception]\nkind = 'reciprocal'\ncolour = 1\n",
        {},
        "unknown or missing keys",
    ),
    ("unknown model kind", GOOD + "[risk]\nkind = 'psychic'\n", {}, "risk.kind must be one of"),
    ("model not a table", GOOD + "reception = 3\n", {}, "must be a table"),
    ("table file missing", GOOD + "[reception]\nkind = 'table'\nfile = 'nope.csv'\n", {}, "does not exist"),
    ("table file not a path", GOOD + "[reception]\nkind = 'table'\nfile = 3\n", {}, "reception.file"),
    ("override nan", GOOD, {"eps": NAN}, "eps must be finite"),
    ("override unknown", GOOD, {"colour": 1}, "colour is not a DistanceProblem field"),
]


@pytest.mark.parametrize("name, text, overrides, match", FILE_CASES, ids=[c[0] for c in FILE_CASES])
def test_bad_problem_files(tmp_path, name, text, overrides, match):
    path = tmp_path / "missing.toml" if text is None else _toml(tmp_path, text)
    with pytest.raises(InvalidParameterError, match=match.replace("[", r"\[")):
        optnav.io.load_problem(path, **overrides)


def test_directory_as_problem_file(tmp_path):
    with pytest.raises(InvalidParameterError, match="problem file"):
        optnav.io.load_problem(tmp_path)


# -- the continuous solver, the simulation and the studies ---------------------------------
def _continuous(**kw: Any) -> Any:
    return optnav.solve_continuous(kw.pop("problem", P(N=10)), **kw)


OTHER_ROWS: list[Row] = [
    ("continuous tol zero", lambda: _continuous(tol=0.0), InvalidParameterError, "tol"),
    ("continuous tol negative", lambda: _continuous(tol=-1e-6), InvalidParameterError, "tol"),
    ("continuous tol nan", lambda: _continuous(tol=NAN), InvalidParameterError, "tol"),
    ("continuous not a problem", lambda: _continuous(problem={"d0": 1}), InvalidParameterError, "problem"),
    ("continuous eps below minimum", lambda: _continuous(problem=P(N=10, eps=1e-6)), InfeasibleError, "eps"),
    ("continuous backend unknown", lambda: _continuous(backend="magic"), InvalidParameterError, "backend"),
    ("continuous time limit nan", lambda: _continuous(time_limit=NAN), InvalidParameterError, "time_limit"),
    (
        "continuous max iterations 0",
        lambda: _continuous(max_iterations=0),
        InvalidParameterError,
        "max_iterations",
    ),
    ("continuous start wrong size", lambda: _continuous(start=[1.0, 2.0]), InvalidParameterError, "start"),
    ("continuous start nan", lambda: _continuous(start=[NAN] * 11), InvalidParameterError, "start"),
    ("scenario 0", lambda: optnav.scenario(0), InvalidParameterError, "scenario"),
    ("scenario 4", lambda: optnav.scenario(4), InvalidParameterError, "scenario"),
    ("scenario float", lambda: optnav.scenario(1.5), InvalidParameterError, "scenario"),
    ("scenario unknown override", lambda: optnav.scenario(1, colour=1), InvalidParameterError, "colour"),
    ("scenario dt zero", lambda: optnav.scenario(1, dt=0.0), InvalidParameterError, "dt"),
    ("scenario dt nan", lambda: optnav.scenario(1, dt=NAN), InvalidParameterError, "dt"),
    ("scenario K zero", lambda: optnav.scenario(1, K=0), InvalidParameterError, "K"),
    ("scenario K float", lambda: optnav.scenario(1, K=2.5), InvalidParameterError, "K"),
    ("scenario N zero", lambda: optnav.scenario(1, N=0), InvalidParameterError, "N"),
    ("scenario D1 >= D2", lambda: optnav.scenario(1, D1=200.0), InvalidParameterError, "D1"),
    ("simulate not a config", lambda: optnav.simulate({"k": 1}), InvalidParameterError, "config"),
    (
        "simulate seed negative",
        lambda: optnav.simulate(optnav.scenario(1), seed=-1),
        InvalidParameterError,
        "seed",
    ),
    (
        "simulate seed float",
        lambda: optnav.simulate(optnav.scenario(1), seed=1.5),
        InvalidParameterError,
        "seed",
    ),
    (
        "simulate planner unknown",
        lambda: optnav.simulate(optnav.scenario(1, K=1), planner="magic"),
        InvalidParameterError,
        "planner",
    ),
    ("FixedEps nan", lambda: optnav.FixedEps(NAN), InvalidParameterError, "eps"),
    ("FixedEps zero", lambda: optnav.FixedEps(0.0), InvalidParameterError, "eps"),
    ("FractionEps > 1", lambda: optnav.FractionEps(1.5), InvalidParameterError, "fraction"),
    ("MissionBudget negative", lambda: optnav.MissionBudget(-1.0), InvalidParameterError, "total"),
    ("AUV V_max nan", lambda: optnav.AUV(V_max=NAN), InvalidParameterError, "V_max"),
    ("USV W_max negative", lambda: optnav.USV(W_max=-1.0), InvalidParameterError, "W_max"),
    (
        "SpeedRateBound rho nan",
        lambda: optnav.SpeedRateBound(V_max=2.74, v=1.7, rho=NAN),
        InvalidParameterError,
        "rho",
    ),
]


def _convergence(**kw: Any) -> Any:
    args = dict(n_e_values=(1,), N_e_values=(1,), time_limit_per_cell=None)
    args.update(kw)
    return optnav.convergence_study(P(), **args)


def _sweep(**kw: Any) -> Any:
    return optnav.sweep(progress=False, scheduler="serial", **kw)


OTHER_ROWS += [
    ("converge n_e zero", lambda: _convergence(n_e_values=(0,)), InvalidParameterError, "n_e"),
    ("converge N_e float", lambda: _convergence(N_e_values=(2.5,)), InvalidParameterError, "N_e"),
    ("converge method unknown", lambda: _convergence(method="magic"), InvalidParameterError, "method"),
    ("converge time limit nan", lambda: _convergence(time_limit_per_cell=NAN), InvalidParameterError, "time"),
    ("sweep kind unknown", lambda: _sweep(kind="magic"), InvalidParameterError, "kind"),
    (
        "sweep scenario 9",
        lambda: _sweep(kind="scenario", scenarios=(9,), seeds=1),
        InvalidParameterError,
        "scenario",
    ),
    ("sweep seeds negative", lambda: _sweep(kind="scenario", seeds=-1), InvalidParameterError, ""),
    (
        "sweep batch zero",
        lambda: _sweep(kind="scenario", seeds=1, batch_size=0),
        InvalidParameterError,
        "batch",
    ),
    ("sweep eps nan", lambda: _sweep(kind="grid", eps_values=(NAN,)), InvalidParameterError, "eps"),
    ("sweep n_e zero", lambda: _sweep(kind="grid", n_e_values=(0,)), InvalidParameterError, "n_e"),
]

OTHER_ROWS += [
    ("converge tol negative", lambda: _convergence(continuous_tol=-1.0), InvalidParameterError, "tol"),
    (
        "scenario absurd steps",
        lambda: optnav.simulate(optnav.scenario(1, dt=1e-12), seed=0),
        ProblemTooLargeError,
        "",
    ),
]

ALL_ROWS = PROBLEM_ROWS + MODEL_ROWS + DISCRETE_ROWS + EVAL_ROWS + OTHER_ROWS


@pytest.mark.parametrize("call, exc, match", [pytest.param(*r[1:], id=r[0]) for r in ALL_ROWS])
def test_bad_values_raise_typed_errors(call, exc, match):
    try:
        call()
    except exc as err:
        assert isinstance(err, OptnavError), f"{type(err).__name__} is not an OptnavError"
        assert match in str(err), f"{match!r} not in {str(err)!r}"
        if isinstance(err, InvalidParameterError):
            assert err.parameter, "the error must name the parameter"
        return
    except BaseException as err:  # any other exception type is a failure of this test
        pytest.fail(f"raised untyped {type(err).__name__}: {err}")
    pytest.fail("no error raised")


# -- infeasible budgets name a budget that works ---------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_infeasible_error_names_a_feasible_budget(method):
    problem = P(eps=0.5)
    with pytest.raises(InfeasibleError) as info:
        _solve(method, 3, 3, problem=problem)
    err = info.value
    assert err.eps == 0.5 and err.min_risk > 0.5
    assert f"choose eps >= {err.min_risk:.10g}" in str(err)
    plan = _solve(method, 3, 3, problem=problem.replace(eps=err.min_risk * (1 + 1e-9)))
    plan.verify()


def test_continuous_infeasible_names_a_feasible_budget():
    solve = optnav.solve_continuous
    problem = P(N=10, eps=0.5)
    with pytest.raises(InfeasibleError) as info:
        solve(problem)
    plan = solve(problem.replace(eps=info.value.min_risk * (1 + 1e-6)))
    plan.verify()


# -- atomic writes ----------------------------------------------------------------------------
def test_atomic_write_leaves_no_partial_file(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old complete content\n")
    with pytest.raises(RuntimeError, match="disk on fire"):
        with optnav.io.atomic_write(target) as fh:
            fh.write("half a row,")
            raise RuntimeError("disk on fire")
    assert target.read_text() == "old complete content\n"
    assert os.listdir(tmp_path) == ["out.csv"]  # no temporary file left behind


def test_atomic_write_new_file_interrupted(tmp_path):
    target = tmp_path / "sub" / "new.json"
    with pytest.raises(KeyboardInterrupt):
        with optnav.io.atomic_write(target) as fh:
            fh.write("{")
            raise KeyboardInterrupt
    assert not target.exists()
    assert os.listdir(target.parent) == []


def test_write_json_rejects_nan_without_touching_the_file(tmp_path):
    target = tmp_path / "x.json"
    target.write_text('{"ok": 1}\n')
    with pytest.raises(InvalidParameterError, match="JSON"):
        optnav.io.write_json(target, {"value": NAN})
    with pytest.raises(InvalidParameterError, match="JSON"):
        optnav.io.write_json(target, {"value": object()})
    assert json.loads(target.read_text()) == {"ok": 1}
    assert os.listdir(tmp_path) == ["x.json"]


def _writers() -> list[Path]:
    """The package's modules."""
    root = Path(optnav.__file__).resolve().parent
    return sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)


#: A write call is fine when it writes to a handle (``fh``, from atomic_write) or stdout, or is
#: one of the package's own atomic writers (``SimulationResult.to_csv``).
_WRITE_CALL = re.compile(
    r"(\w+(?:\.\w+)*)\.(savefig|to_csv|to_parquet|to_json|write_text|write_bytes)\(([^,)]*)"
)
_OPEN_FOR_WRITE = re.compile(r"\bopen\([^)]*[\"'](?:w|wb|a|ab|x|w\+)[\"']")


def test_output_files_are_written_through_atomic_write():
    offenders = []
    for path in _writers():
        if path.name == "io.py" and path.parent.name == "optnav":
            continue  # atomic_write itself
        text = path.read_text()
        for m in _WRITE_CALL.finditer(text):
            receiver, method, first = m.groups()
            first = first.strip()
            if first in ("fh", "sys.stdout", "") or first.startswith(("fh,", "buf")):
                continue
            if method == "to_csv" and receiver in ("result", "self.result", "res"):
                continue  # SimulationResult.to_csv: atomic itself (checked below)
            offenders.append(f"{path.name}: {m.group(0)}")
        for m in _OPEN_FOR_WRITE.finditer(text):
            offenders.append(f"{path.name}: {m.group(0)}")
        for bad in (".write_text(", ".write_bytes(", "np.save(", "np.savetxt("):
            if bad in text:
                offenders.append(f"{path.name}: {bad}")
    assert not offenders, offenders


def _fail_rename(monkeypatch):
    def boom(src, dst):
        raise OSError("simulated crash during rename")

    monkeypatch.setattr(optnav.io.os, "replace", boom)


def test_writers_leave_nothing_behind_when_interrupted(tmp_path, monkeypatch):
    """The package's file writers all go through atomic_write: a failure leaves no file at all."""
    import pandas as pd

    frame = pd.DataFrame({"a": [1.0, 2.0]})
    from optnav.studies.sweeps import write_table

    writers: list[tuple[str, Callable[[Path], Any]]] = [
        ("write_json", lambda p: optnav.io.write_json(p / "x.json", {"a": 1})),
        ("sweep.write_table", lambda p: write_table(frame, p / "t.csv")),
    ]
    _fail_rename(monkeypatch)
    for name, write in writers:
        folder = tmp_path / name
        folder.mkdir()
        with pytest.raises(OSError, match="simulated crash"):
            write(folder)
        assert os.listdir(folder) == [], f"{name} left {os.listdir(folder)}"


def test_simulation_csv_is_atomic(tmp_path, monkeypatch):
    result = optnav.simulate(optnav.scenario(1, K=1), seed=0)
    _fail_rename(monkeypatch)
    with pytest.raises(OSError, match="simulated crash"):
        result.to_csv(tmp_path / "timeseries.csv")
    assert os.listdir(tmp_path) == []


def test_configuration_is_parsed_as_data_only():
    """No pickle, eval or exec anywhere in the package: configuration is data (tomllib, csv, json)."""
    pattern = re.compile(
        r"\bimport pickle\b|\bpickle\.|(?<![\w.])eval\(|(?<![\w.])exec\(|yaml\.load\(|\bshelve\b"
    )
    hits = [f"{p.name}: {m.group(0)}" for p in _writers() for m in pattern.finditer(p.read_text())]
    assert not hits, hits


# -- the command line -----------------------------------------------------------------------
#: (id, argv, text the one stderr line must contain); ``{tmp}`` is the test's folder (holding
#: ``bad.toml``, ``unknown.toml`` and the ``out`` folder), ``{ex}`` the paper example.
CLI_CASES: list[tuple[str, list[str], str]] = [
    ("plan missing file", ["plan", "{tmp}/missing.toml"], "does not exist"),
    ("plan malformed", ["plan", "{tmp}/bad.toml"], "is not valid TOML"),
    ("plan unknown key", ["plan", "{tmp}/unknown.toml"], "colour"),
    ("plan d0 nan", ["plan", "{ex}", "--d0", "nan"], "d0 must be finite"),
    ("plan d0 inf", ["plan", "{ex}", "--d0", "inf"], "d0 must be finite"),
    ("plan T zero", ["plan", "{ex}", "--T", "0"], "T must be > 0"),
    ("plan h negative", ["plan", "{ex}", "--h", "-0.3"], "h must be > 0"),
    ("plan D1 >= D2", ["plan", "{ex}", "--D1", "200", "--d0", "250"], "D1 must be < D2"),
    ("plan d0 < D1", ["plan", "{ex}", "--d0", "5"], "d0 must be >= D1"),
    ("plan eps zero", ["plan", "{ex}", "--eps", "0"], "eps must be > 0"),
    ("plan eps infeasible", ["plan", "{ex}", "--eps", "1e-9", "--n-e", "2", "--N-e", "2"], "choose eps >="),
    ("plan n_e zero", ["plan", "{ex}", "--n-e", "0"], "n_e must be >= 1"),
    ("plan N_e zero", ["plan", "{ex}", "--N-e", "0"], "N_e must be >= 1"),
    ("plan n_e float", ["plan", "{ex}", "--n-e", "2.5"], "invalid int value"),
    ("plan N float", ["plan", "{ex}", "--N", "2.5"], "invalid int value"),
    (
        "plan absurd brute",
        ["plan", "{ex}", "--method", "brute", "--n-e", "1000000", "--N-e", "1000000"],
        "exceed",
    ),
    ("plan absurd exact", ["plan", "{ex}", "--n-e", "100000", "--N-e", "100000"], "exceed"),
    ("plan absurd N", ["plan", "{ex}", "--N", "100000000000"], "exceed"),
    ("plan unknown method", ["plan", "{ex}", "--method", "magic"], "method"),
    (
        "plan max candidates",
        ["plan", "{ex}", "--method", "brute", "--max-candidates", "-1"],
        "max_candidates",
    ),
    ("plan time limit nan", ["plan", "{ex}", "--time-limit", "nan"], "time_limit"),
    ("plan no file", ["plan"], "required"),
    ("unknown command", ["teleport"], "invalid choice"),
    ("simulate scenario 4", ["simulate", "--out", "{tmp}/out", "--scenario", "4"], "invalid choice"),
    ("simulate dt zero", ["simulate", "--out", "{tmp}/out", "--dt", "0"], "dt"),
    ("simulate dt nan", ["simulate", "--out", "{tmp}/out", "--dt", "nan"], "dt"),
    ("simulate K zero", ["simulate", "--out", "{tmp}/out", "--K", "0"], "K"),
    ("simulate eps policy", ["simulate", "--out", "{tmp}/out", "--eps-policy", "bogus"], "eps_policy"),
    ("simulate eps nan", ["simulate", "--out", "{tmp}/out", "--eps-policy", "fixed:nan"], "eps"),
    ("simulate n_e zero", ["simulate", "--out", "{tmp}/out", "--n-e", "0"], "n_e"),
    ("simulate p > 1", ["simulate", "--out", "{tmp}/out", "--p", "2"], "p must be"),
    ("simulate planner", ["simulate", "--out", "{tmp}/out", "--planner", "magic"], "planner"),
    ("simulate no out", ["simulate"], "required"),
    ("reproduce dt zero", ["reproduce", "--out", "{tmp}/out", "--dt", "0"], "dt"),
    ("reproduce K zero", ["reproduce", "--out", "{tmp}/out", "--K", "0"], "K"),
    ("reproduce eps policy", ["reproduce", "--out", "{tmp}/out", "--eps-policy", "x"], "eps_policy"),
    ("converge missing file", ["converge", "{tmp}/missing.toml", "--out", "{tmp}/out"], "does not exist"),
    ("converge n_e zero", ["converge", "{ex}", "--n-e", "0", "--out", "{tmp}/out"], "n-e"),
    ("converge n_e words", ["converge", "{ex}", "--n-e", "a,b", "--out", "{tmp}/out"], "n-e"),
    ("converge eps nan", ["converge", "{ex}", "--eps", "nan", "--out", "{tmp}/out"], "eps must be finite"),
    (
        "converge time limit nan",
        ["converge", "{ex}", "--time-limit", "nan", "--out", "{tmp}/out"],
        "time-limit",
    ),
    (
        "sweep missing problem",
        ["sweep", "grid", "--problem", "{tmp}/missing.toml", "--out", "{tmp}/out", "--scheduler", "serial"],
        "does not exist",
    ),
    ("sweep n_e zero", ["sweep", "grid", "--n-e", "0", "--out", "{tmp}/out", "--scheduler", "serial"], "n-e"),
    (
        "sweep runs negative",
        ["sweep", "scenario", "--runs", "-1", "--out", "{tmp}/out", "--scheduler", "serial"],
        "runs",
    ),
    (
        "sweep eps nan",
        ["sweep", "grid", "--eps", "nan", "--out", "{tmp}/out", "--scheduler", "serial"],
        "eps",
    ),
    ("sweep workers zero", ["sweep", "grid", "--workers", "0", "--out", "{tmp}/out"], "workers"),
    (
        "sweep batch zero",
        ["sweep", "scenario", "--batch-size", "0", "--out", "{tmp}/out", "--scheduler", "serial"],
        "batch_size",
    ),
    (
        "sweep scenario 9",
        [
            "sweep",
            "scenario",
            "--scenarios",
            "9",
            "--out",
            "{tmp}/out",
            "--scheduler",
            "serial",
            "--no-progress",
        ],
        "scenario",
    ),
    ("plan continuous tol nan", ["plan", "{ex}", "--method", "continuous", "--tol", "nan"], "tol"),
    ("plan continuous tol zero", ["plan", "{ex}", "--method", "continuous", "--tol", "0"], "tol"),
    ("bench unknown", ["bench", "--only", "nosuch", "--out", "{tmp}/out", "--no-readme"], "nosuch"),
    (
        "sweep scenario 9 with progress",
        ["sweep", "scenario", "--scenarios", "9", "--out", "{tmp}/out", "--scheduler", "serial"],
        "scenario",
    ),
]

@pytest.mark.parametrize("argv, match", [pytest.param(a, m, id=n) for n, a, m in CLI_CASES])
def test_cli_bad_input_exits_nonzero_with_one_line(tmp_path, capsys, argv, match):
    from optnav.cli import main

    _toml(tmp_path, "d0 = [\n", "bad.toml")
    _toml(tmp_path, GOOD + "colour = 1\n", "unknown.toml")
    argv = [a.format(tmp=tmp_path, ex=EXAMPLE) for a in argv]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse errors
        code = exc.code
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert code not in (0, None), f"exit code {code}, stderr {captured.err!r}"
    assert len(lines) == 1, f"expected one line on stderr, got {lines!r}"
    assert "internal error" not in lines[0] and "Traceback" not in lines[0], lines[0]
    assert match in lines[0], f"{match!r} not in {lines[0]!r}"
    out = tmp_path / "out"
    written = [p for p in out.rglob("*") if p.is_file()] if out.exists() else []
    assert not written, f"bad input still wrote {written}"


def test_cli_real_process_exit_code_and_stderr(tmp_path):
    """The installed entry point: exit status 2 and exactly one stderr line, no traceback."""
    proc = subprocess.run(
        [sys.executable, "-m", "optnav", "plan", str(EXAMPLE), "--eps", "-1"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "eps must be > 0" in proc.stderr
    assert proc.stdout == ""


def test_nan_is_not_silently_accepted_anywhere_in_a_valid_plan():
    """A valid problem gives finite numbers throughout (the positive control of the table)."""
    plan = optnav.solve_discrete(P(), 3, 3, method="brute")
    assert all(math.isfinite(x) for x in (plan.value, plan.risk, plan.upper_bound))
    assert np.all(np.isfinite(plan.distance))
    plan.verify()


def test_atomic_write_gives_the_usual_permissions(tmp_path):
    """Temporary files are created 0600; the published file gets 0666 minus the umask."""
    mask = os.umask(0o022)
    try:
        optnav.io.write_json(tmp_path / "p.json", {"a": 1})
    finally:
        os.umask(mask)
    assert (tmp_path / "p.json").stat().st_mode & 0o777 == 0o644


# -- a wrong answer is never returned as a success --------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_solver_value_disagreeing_with_the_evaluator_is_refused(method, monkeypatch):
    """If the independent evaluator disagrees with a solver, the solver raises, never returns."""
    import dataclasses

    import optnav.solvers.discrete.common as common

    real = common.evaluate_rates

    def skewed(problem, rates):
        ev = real(problem, rates)
        return dataclasses.replace(ev, value=ev.value * (1 + 1e-6))

    monkeypatch.setattr(common, "evaluate_rates", skewed)
    with pytest.raises(optnav.VerificationError, match="disagrees with the evaluator"):
        _solve(method, 3, 3)


def test_an_infeasible_answer_fails_verification(monkeypatch):
    """A (fake) solver claiming a profile that breaks the rate bound cannot return it."""
    from optnav.solvers.discrete import DISCRETE_METHODS
    from optnav.solvers.discrete.common import plan_from_rates

    def liar(problem, n_e, N_e):
        rates = np.full(N_e, 2.0 * problem.h)
        claimed = optnav.evaluate_rates(problem, rates).value
        return plan_from_rates(
            problem, rates, method="liar", n_e=n_e, N_e=N_e, seconds=0.0, claimed_value=claimed
        )

    monkeypatch.setitem(DISCRETE_METHODS, "liar", liar)
    with pytest.raises(optnav.VerificationError, match=r"max \|dD/dt\|"):
        optnav.solve_discrete(P(), 3, 3, method="liar")


def test_convergence_records_absurd_classes_as_refused_with_their_size() -> None:
    """A study cell beyond every solver's reach is a row saying so (with the size), not a crash."""
    frame = _convergence(n_e_values=(10**4,), N_e_values=(10**4,))
    row = frame.iloc[0]
    assert row["status"] == "not_run"
    assert "exceed the limit" in row["message"]
    assert row["candidates"] == float("inf")
