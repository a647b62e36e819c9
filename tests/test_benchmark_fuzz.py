"""Fuzz the solvers with Hypothesis: random valid and invalid problems, every solver present.

Zero untyped exceptions, zero returned plans that violate a constraint (``plan.verify()`` and the
evaluator), and consistent answers across solvers. The classification lives in
``benchmarks/fuzz.py`` (whose ``--full`` run does 10,000 cases, with a per-call hang alarm);
here Hypothesis draws the cases, a few hundred in total.

No wall-clock limit is set here (``limit=None``): the exact solver is bounded by a label cap and
the continuous solver by its iteration cap, so every outcome is the same on a busy machine.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import optnav
from benchmarks import fuzz, fuzz_wide, fuzz_wide_cases

#: Label cap of the exact solver per call: a work limit, not a time limit. Past it the plan is
#: bracketed (with a rigorous bound, still cross-checked), so the outcome never depends on speed.
MAX_LABELS = 200_000
SETTINGS = dict(derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow], database=None)


@st.composite
def reception_specs(draw: Any, lo: float, hi: float) -> dict[str, Any]:
    kind = draw(st.sampled_from(["reciprocal", "exponential", "acoustic", "table", "logistic"]))
    if kind == "reciprocal":
        return {"kind": kind, "offset": draw(st.floats(0.5, 5.0))}
    if kind == "exponential":
        return {"kind": kind, "p0": draw(st.floats(0.2, 1.0)), "length": draw(st.floats(5.0, 200.0))}
    if kind == "acoustic":
        return {
            "kind": kind,
            "preset": draw(st.sampled_from(["short-range-hf", "medium-range-telemetry", "long-range-lf"])),
            "nominal_range": draw(st.floats(lo, hi)),
        }
    if kind == "table":
        steps = draw(st.lists(st.floats(0.01, hi / 2), min_size=2, max_size=10))
        base = draw(st.floats(0.0, lo))
        xs = [base + sum(steps[:k]) for k in range(len(steps))]  # increasing, at least 1 cm apart
        ys = draw(st.lists(st.floats(0.0, 1.0), min_size=len(xs), max_size=len(xs)))
        return {"kind": kind, "distance": xs, "value": ys}  # any values: the fit makes them monotone
    return {"kind": "logistic", "mid": draw(st.floats(lo, hi)), "width": draw(st.floats(1.0, 30.0))}


@st.composite
def cases(draw: Any, *, mutate: bool, max_class: int = 4) -> dict[str, Any]:
    D1 = draw(st.floats(1.0, 30.0))
    D2 = D1 + draw(st.floats(1.0, 150.0))
    d0 = D1 + draw(st.floats(0.0, D2 - D1 + 50.0))
    T = draw(st.floats(1.0, 100.0))
    h = draw(st.floats(0.01, 2.0))
    eps = T / d0 * 10 ** draw(st.floats(-1.5, 1.0))
    fields = dict(d0=d0, T=T, N=draw(st.integers(1, 60)), D1=D1, D2=D2, h=h, eps=eps)
    hi = D2 + h * T + 50.0
    risk = draw(
        st.one_of(
            st.builds(lambda s: {"kind": "reciprocal", "scale": s}, st.floats(0.2, 3.0)),
            st.builds(
                lambda x: {"kind": "table", "distance": [0.0, x], "value": [1.0, 1.0 / (1.0 + x)]},
                st.floats(1.0, 200.0),
            ),
        )
    )
    case: dict[str, Any] = {
        "fields": fields,
        "reception": draw(reception_specs(D1, hi)),
        "risk": risk,
        "n_e": draw(st.integers(1, max_class)),
        "N_e": draw(st.integers(1, max_class)),
        "method": None,
        "mutation": None,
    }
    if mutate:
        what = draw(
            st.sampled_from(
                [
                    "real",
                    "N",
                    "class",
                    "D1>=D2",
                    "d0<D1",
                    "eps tiny",
                    "reception",
                    "risk",
                    "unknown field",
                    "method",
                    "absurd",
                ]
            )
        )
        case["mutation"] = what
        if what == "real":
            name = draw(st.sampled_from(["d0", "T", "D1", "D2", "h", "eps"]))
            fields[name] = draw(st.sampled_from(fuzz.BAD_REALS))
        elif what == "N":
            fields["N"] = draw(st.sampled_from(fuzz.BAD_INTS))
        elif what == "class":
            name = draw(st.sampled_from(["n_e", "N_e"]))
            case[name] = draw(st.sampled_from(fuzz.BAD_CLASS))
        elif what == "D1>=D2":
            fields["D1"] = D2 + draw(st.floats(0.0, 10.0))
        elif what == "d0<D1":
            fields["d0"] = D1 * draw(st.floats(0.0, 0.999))
        elif what == "eps tiny":
            fields["eps"] = 10 ** draw(st.floats(-12, -4))
        elif what == "reception":
            case["reception"] = {"kind": draw(st.sampled_from(["increasing", "above_one", "nan"]))}
        elif what == "risk":
            case["risk"] = {"kind": draw(st.sampled_from(["increasing", "nan"]))}
        elif what == "unknown field":
            fields["colour"] = "red"
        elif what == "method":
            case["method"] = "magic"
        else:
            case["n_e"] = case["N_e"] = 10**5
    return case


DISCRETE = [name for name, entry in optnav.METHODS.items() if entry.family == "discrete"]
CONTINUOUS = [name for name, entry in optnav.METHODS.items() if entry.family == "continuous"]


def _check(case: dict[str, Any], methods: list[str] | None = None) -> list[dict[str, Any]]:
    records = fuzz.run_case(case, limit=None, max_labels=MAX_LABELS,
                            methods=DISCRETE if methods is None else methods)
    defects = [r for r in records if r["outcome"].split(":")[0] in fuzz.DEFECTS]
    assert not defects, f"{defects} for case {case}"
    return records


@settings(max_examples=150, **SETTINGS)
@given(cases(mutate=False))
def test_fuzz_valid_problems(case):
    records = _check(case)
    # A valid problem is built, and every solver either plans or names why it cannot.
    assert records and records[0]["stage"] != "build", records
    for r in records:
        assert r["outcome"] == "plan" or r["outcome"].startswith("typed_error:"), r


@settings(max_examples=150, **SETTINGS)
@given(cases(mutate=True))
def test_fuzz_invalid_problems(case):
    records = _check(case)
    if case["mutation"] in ("real", "N", "D1>=D2", "d0<D1", "reception", "risk", "unknown field"):
        # Almost all of these must be refused when the problem is built (1e308 can be valid).
        big = any(v == 1e308 for v in case["fields"].values() if isinstance(v, float))
        if not big:
            assert records[0]["stage"] == "build" and records[0]["outcome"].startswith("typed_error:"), (
                records
            )
    if case["mutation"] == "eps tiny" and _least_risk(case) > case["fields"]["eps"]:
        # Refused unless a zero-risk path exists (e.g. d0 >= D2, where retreating costs nothing).
        assert all(r["outcome"] != "plan" for r in records if r["stage"] in ("brute", "exact")), records


def _least_risk(case: dict[str, Any]) -> float:
    """The least achievable risk of the case's problem: the retreat at ``+h`` (exact)."""
    from optnav.simulation.budget import risk_range

    problem, _ = fuzz._build(case, None)
    return risk_range(problem)[0] if problem is not None else math.inf


@settings(max_examples=40, **SETTINGS)
@given(cases(mutate=False, max_class=3))
def test_fuzz_continuous(case):
    case["fields"]["N"] = min(case["fields"]["N"], 20)
    records = _check(case, methods=[fuzz.CROSS_CHECK, *CONTINUOUS])
    stages = {r["stage"] for r in records}
    assert set(CONTINUOUS) <= stages or records[0]["stage"] == "build"


def test_campaign_counts_are_consistent():
    """The script's counting on a small run: every case accounted for, no defects."""
    result = fuzz.campaign(30, seed=3, limit=None, max_labels=MAX_LABELS)
    assert result["cases"] == 30 and result["valid_cases"] + result["invalid_cases"] == 30
    assert sum(result["counts"].values()) >= 30
    assert all(v == 0 for v in result["defects"].values()), result["defect_examples"]


def test_time_limit_interrupts_a_hang():
    """The campaign's hang alarm fires inside a blocking call (a sleep, not a computation)."""
    import time

    with pytest.raises(fuzz.CaseTimeout):
        with fuzz.time_limit(0.2):
            time.sleep(5)


def test_no_time_limit_sets_no_alarm():
    import signal

    with fuzz.time_limit(None):
        assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)


def test_exact_many_intervals_is_refused_before_any_search():
    """Formerly a multi-minute hang (n_e=3, N_e=1e6 passed the table-size guard)."""
    problem = optnav.paper_problem(d0=16.5, T=93.9, N=22, D1=12.44, D2=44.86, h=0.3787, eps=3.63)
    with pytest.raises(optnav.ProblemTooLargeError, match="exceed the limit"):
        optnav.solve(problem, method="exact", n_e=3, N_e=10**6)


def test_options_follow_the_registry():
    """The harness picks each method's options from its family and option list, not its name."""
    case = {"n_e": 2, "N_e": 3}
    for name, entry in optnav.METHODS.items():
        options = fuzz.solve_options(name, case, limit=None, max_labels=7)
        assert set(options) <= set(entry.options), name
        if entry.family == "discrete":
            assert options["n_e"] == 2 and options["N_e"] == 3
            assert "time_limit" not in options
            assert options.get("max_labels", 7) == 7
    assert fuzz.solve_options("magic", case, limit=None) == {}


def test_fuzz_script_quick_writes_its_files(tmp_path):
    rows = fuzz.run(tmp_path, quick=True, cases=15, seed=0, limit=None, max_labels=MAX_LABELS)
    assert {"fuzz.csv", "fuzz.json", "fuzz.png"} <= {p.name for p in tmp_path.iterdir()}
    assert sum(r["count"] for r in rows) >= 15
    assert not any(r["defect"] for r in rows)
    assert math.isfinite(sum(r["count"] for r in rows))


# -- the wide fuzz -----------------------------------------------------------------------------
def test_wide_cases_span_the_issue_ranges():
    """Drawing only (no solve): every scale of issue 12, every model kind, mostly small N."""
    cases = [fuzz_wide_cases.wide_case(0, i) for i in range(3000)]
    f = {k: np.array([c["fields"][k] for c in cases]) for k in ("h", "T", "N", "D1", "D2", "d0")}
    assert 1e-12 <= f["h"].min() < 1e-10 and 10 < f["h"].max() <= 1e2
    assert 1e-3 <= f["T"].min() < 1e-2 and 1e6 < f["T"].max() <= 1e7
    assert f["N"].min() >= 1 and 1e4 < f["N"].max() <= 1e5
    assert np.mean(f["N"] <= 100) > 0.85  # most cases small: the campaign stays affordable
    assert 1e-3 <= f["D1"].min() < 1e-2 and 1e9 < f["D2"].max() <= 1e10
    assert (f["D1"] < f["D2"]).all() and (f["d0"] >= f["D1"]).all() and (f["d0"] <= 1e10).all()
    variants = fuzz_wide_cases.VARIANT_KINDS
    drawn_rx = {c["reception"]["kind"] for c in cases}
    drawn_risk = {c["risk"]["kind"] for c in cases}
    assert drawn_rx == set(fuzz_wide_cases.RECEPTION_KINDS) | set(variants["reception"])
    assert drawn_risk == set(fuzz_wide_cases.RISK_KINDS) | set(variants["risk"])
    # every kind model_from_dict knows is drawn, through model_from_dict itself
    from optnav.models import base

    built = {(role, type(fuzz_wide_cases.build_wide_model(role, c[role])).__name__)
             for c in cases[:600] for role in ("reception", "risk")}
    for role, kind in base._REGISTRY:
        cls = base._REGISTRY[(role, kind)].__name__
        assert (role, cls) in built, (role, kind)
    # a case is redrawn alone from (seed, index)
    assert fuzz_wide_cases.wide_case(0, 17) == cases[17]


@pytest.mark.parametrize("index", range(0, 70, 5))
def test_unit_copies_are_the_same_physical_problem(index):
    """Lengths x m and times x s: fields scale, P'(m d) = P(d) and C'(m d) = C(d) (1e-12)."""
    case = fuzz_wide_cases.wide_case(4, index)
    base = fuzz_wide_cases.build_problem(case)
    for label, m, s in fuzz_wide_cases.UNIT_CHANGES:
        copy = fuzz_wide_cases.build_problem(fuzz_wide_cases.unit_copy(case, label, m, s))
        assert copy.N == base.N
        for name, factor in (("d0", m), ("D1", m), ("D2", m), ("T", s), ("h", m / s), ("eps", s)):
            assert math.isclose(getattr(copy, name), getattr(base, name) * factor, rel_tol=1e-14), name
        d = np.linspace(base.D1, base.D2, 33)
        np.testing.assert_allclose(copy.reception(m * d), base.reception(d), rtol=1e-12, atol=1e-300)
        np.testing.assert_allclose(copy.risk(m * d), base.risk(d), rtol=1e-12, atol=1e-300)


def _rec(outcome="plan", status="optimal", value=1.0, upper=1.0, **kw):
    return {"stage": "exact", "outcome": outcome, "status": status, "value": value, "upper_bound": upper,
            **kw}


def test_wide_classification():
    late = fuzz_wide.overrun({"stage": "exact", "seconds": 10.0, "cpu_seconds": 9.0, "time_limit": 5.0})
    assert late is not None and late["outcome"] == "deadline_overrun"
    busy = fuzz_wide.overrun({"stage": "exact", "seconds": 10.0, "cpu_seconds": 0.5, "time_limit": 5.0})
    assert busy is not None and busy["outcome"] == "deadline_overrun_load"
    in_time = {"stage": "exact", "seconds": 6.4, "cpu_seconds": 6.4, "time_limit": 5.0}  # 5.5 + 1
    assert fuzz_wide.overrun(in_time) is None
    assert fuzz_wide.overrun({"stage": "brute", "seconds": 60.0, "time_limit": None}) is None
    assert fuzz_wide.category("typed_error:VerificationError") == "verification_errors"
    assert fuzz_wide.category("untyped_error:ZeroDivisionError") == "untyped_errors"
    assert fuzz_wide.category("timeout") == "hangs" and fuzz_wide.category("plan") is None
    assert fuzz_wide.category("timeout_load") == "hangs_wall_clock_only"
    assert fuzz_wide.category("unit_disagreement") == "unit_disagreements"
    assert fuzz_wide.kill_after({"time_limit": 2.0}) == pytest.approx(2.2 + 1 + fuzz_wide.HANG_MARGIN)


@pytest.mark.parametrize(
    "base, copy, family, outcome",
    [
        (_rec(), _rec(value=1.0 + 1e-12, upper=1.0 + 1e-12), "discrete", "unit_ok"),
        (_rec(), _rec(value=1.0 + 1e-6, upper=1.0 + 1e-6), "discrete", "unit_disagreement"),
        (_rec(upper=1.1), _rec(value=1.05, upper=1.05), "continuous", "unit_ok"),  # brackets overlap
        (_rec(upper=1.0), _rec(value=1.01, upper=1.02), "continuous", "unit_disagreement"),
        (_rec(), _rec(status="bracketed", upper=2.0), "discrete", "unit_disagreement"),
        (_rec(), _rec(status="bracketed", upper=2.0, seconds=4.9, time_limit=5.0), "discrete", "unit_ok"),
        (_rec(), _rec(outcome="typed_error:InfeasibleError"), "discrete", "unit_disagreement"),
        (_rec(outcome="typed_error:ScaleError"), _rec(outcome="typed_error:ScaleError"), "continuous",
         "unit_ok"),
        (_rec(), _rec(outcome="timeout"), "discrete", "unit_skipped"),
        (_rec(outcome="typed_error:InfeasibleError", min_risk=2.0),
         _rec(outcome="typed_error:InfeasibleError", min_risk=7200 * (1 + 1e-12)), "discrete", "unit_ok"),
        (_rec(outcome="typed_error:InfeasibleError", min_risk=2.0),
         _rec(outcome="typed_error:InfeasibleError", min_risk=2.0), "discrete", "unit_disagreement"),
    ],
)
def test_unit_comparison(base, copy, family, outcome):
    got = fuzz_wide.compare_units(base, {**copy, "stage": "exact@time*3600"}, family, 3600.0)
    assert got["outcome"] == outcome


def _fake_solver(case, methods, send):
    """A stand-in for run_case: case 1 spins past its CPU kill time after one finished stage,
    case 2 sleeps past its wall-clock kill time, case 3 kills its process."""
    import os
    import time

    if case["index"] == 1:
        send(("partial", [{"stage": "first", "outcome": "plan"}]))
    send(("start", "fake", 0.02 if case["index"] == 2 else 0.2))  # seconds of CPU
    if case["index"] == 1:
        while True:  # a hang that burns CPU, as one in compiled code does
            pass
    if case["index"] == 2:
        time.sleep(600)  # no CPU: the load's signature
    if case["index"] == 3:
        os._exit(3)
    return [{"stage": "fake", "outcome": "plan"}]


@pytest.mark.parametrize("workers", [1, 2])
def test_a_hanging_solver_is_killed_and_the_campaign_goes_on(monkeypatch, workers):
    """A CPU hang is killed on its CPU time, a sleep on the wall clock (WALL_FACTOR x its kill
    time: 1 s here, long enough for the spinning case to reach 0.2 s of CPU on a loaded machine)."""
    monkeypatch.setattr(fuzz_wide, "WALL_FACTOR", 50.0)
    results = {}

    def on_result(case, records):
        results[case["index"]] = [r["outcome"] for r in records]

    cases = ({"index": i} for i in range(5))
    fuzz_wide.execute(cases, ["exact"], workers=workers, case_fn=_fake_solver, warm=False,
                      on_result=on_result)
    assert results == {0: ["plan"], 1: ["plan", "timeout"], 2: ["timeout_load"], 3: ["crash"], 4: ["plan"]}


def test_wide_campaign_journal_and_resume(tmp_path):
    """Three real cases, then --resume to five: only the two new ones run; summary files written."""
    first = fuzz_wide.campaign("discrete", 3, seed=5, out=tmp_path, warm=False)
    assert first["cases"] == 3
    journal = fuzz_wide.journal_path(tmp_path, "discrete", 5)
    before = journal.read_text().splitlines()
    second = fuzz_wide.campaign("discrete", 5, seed=5, out=tmp_path, warm=False, resume=True)
    after = journal.read_text().splitlines()
    assert after[:3] == before and len(after) == 5 and second["cases"] == 5
    assert sorted(fuzz_wide.read_journal(journal)) == [0, 1, 2, 3, 4]
    assert sum(v for k, v in second["counts"].items() if k.startswith(("brute:", "exact:"))) >= 10
    fuzz_wide.write_summary(second, tmp_path, "test")
    names = {p.name for p in tmp_path.iterdir()}
    assert {f"fuzz_wide_discrete_seed5.{ext}" for ext in ("csv", "json", "png")} <= names


def test_unit_changed_paper_windows_give_the_same_plan():
    """mm, um, hours and mixtures: every method's plan, converted back, is the plan in m and s."""
    records = fuzz.unit_campaign(limit=None)
    assert len(records) == len(optnav.METHODS) * len(fuzz.UNIT_CHANGES)
    bad = [r for r in records if r["outcome"] != "unit_ok"]
    assert not bad, bad


@pytest.mark.parametrize("method", ["exact", "continuous"])
def test_wide_unit_copies_of_the_paper_window_agree(method):
    """The harness's own unit copies (run in-process): the paper window agrees in every unit change."""
    p = optnav.paper_problem()
    case = {"fields": dict(d0=p.d0, T=p.T, N=p.N, D1=p.D1, D2=p.D2, h=p.h, eps=p.eps),
            "reception": {"kind": "reciprocal", "offset": 1.2}, "risk": {"kind": "reciprocal", "scale": 1.0},
            "n_e": 3, "N_e": 3, "seed": 0, "index": 0, "units": None, "mutation": None, "method": None}
    family = optnav.METHODS[method].family
    base, _ = fuzz_wide.run_method(fuzz_wide_cases.build_problem(case), method, case, lambda msg: None)
    assert base["outcome"] == "plan", base
    for units in fuzz_wide_cases.UNIT_CHANGES:
        records = fuzz_wide._unit_records(case, method, base, units, family, lambda msg: None)
        assert records[-1]["outcome"] == "unit_ok", records
