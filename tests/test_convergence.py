"""Theorem 1 study: cells against independent solves, brackets, nesting checks, fitted rates, CLI."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
import pytest
from typed_errors import NAN, Row, assert_typed_error

import optnav
from optnav.cli import main as cli_main
from optnav.errors import InvalidParameterError as _IPE
from optnav.io import OutputError
from optnav.studies.convergence import (
    CELL_COLUMNS,
    RATE_COLUMNS,
    check_nesting,
    convergence_study,
    fit_rates,
    to_markdown,
)

GRID_N = (1, 2, 4)
GRID_M = (1, 2, 5)

P = optnav.paper_problem


@pytest.fixture(scope="module")
def paper_table() -> pd.DataFrame:
    # no wall-clock limit: every cell is solved to optimality whatever the machine's load
    return convergence_study(optnav.paper_problem(), GRID_N, GRID_M, instance="paper",
                             time_limit_per_cell=None)


def test_cells_match_complete_search(paper_table: pd.DataFrame) -> None:
    assert list(paper_table.columns) == list(CELL_COLUMNS)
    assert len(paper_table) == len(GRID_N) * len(GRID_M)
    problem = optnav.paper_problem()
    for _, r in paper_table.iterrows():
        assert r["status"] == "optimal"
        ref = optnav.solve_discrete(problem, int(r["n_e"]), int(r["N_e"]), method="brute")
        assert math.isclose(r["V"], ref.value, rel_tol=1e-12)
        assert r["V_lower"] == r["V"] == r["V_upper"]


def test_brackets_are_consistent(paper_table: pd.DataFrame) -> None:
    t = paper_table
    # every discrete class is admissible: the best cell is a lower bound on the supremum
    assert (t["V_star_lower"] >= t["V_lower"].max() - 1e-12).all()
    assert (t["gap_lower"] >= 0).all()
    assert not math.isnan(t.attrs["continuous"]["upper_bound"])  # the certified continuous bound
    assert (t["V_star_upper"] >= t["V_star_lower"] * (1 - 1e-9)).all()
    assert (t["gap_upper"] >= t["gap_lower"] - 1e-12).all()
    assert ((t["gap"] >= t["gap_lower"] - 1e-12) & (t["gap"] <= t["gap_upper"] + 1e-12)).all()


def test_paper_grid_is_monotone_along_nested_classes(paper_table: pd.DataFrame) -> None:
    t = paper_table.set_index(["n_e", "N_e"])
    assert t.loc[(1, 1), "monotone_n_e"] == "" and t.loc[(1, 1), "monotone_N_e"] == ""
    assert t.loc[(4, 5), "monotone_n_e"] == "ok"  # against n_e = 1 and 2
    assert t.loc[(4, 5), "monotone_N_e"] == "ok"  # against N_e = 1 (5 is not a multiple of 2)
    assert not (paper_table[["monotone_n_e", "monotone_N_e"]] == "VIOLATED").any().any()
    # the check is not vacuous: the values really increase along nested classes
    assert t.loc[(2, 5), "V"] >= t.loc[(1, 5), "V"] and t.loc[(1, 2), "V"] >= t.loc[(1, 1), "V"]


def _synthetic(rows: list[tuple[int, int, str, float, float]]) -> pd.DataFrame:
    return pd.DataFrame(
        [{"n_e": n, "N_e": m, "status": s, "V_lower": lo, "V_upper": hi} for n, m, s, lo, hi in rows]
    )


@pytest.mark.parametrize(
    "small, big, expected",
    [
        (("optimal", 1.0, 1.0), ("optimal", 1.1, 1.1), "ok"),
        (("optimal", 1.2, 1.2), ("optimal", 1.1, 1.1), "VIOLATED"),
        (("optimal", 1.0, 1.0), ("bracketed", 0.9, 1.5), "undetermined"),
        (("bracketed", 0.5, 0.8), ("bracketed", 0.9, 1.5), "ok"),
        (("infeasible", math.nan, math.nan), ("optimal", 1.0, 1.0), "ok"),
        (("optimal", 1.0, 1.0), ("infeasible", math.nan, math.nan), "VIOLATED"),
    ],
)
def test_check_nesting_verdicts(small: tuple, big: tuple, expected: str) -> None:
    t = check_nesting(_synthetic([(2, 5, *small), (4, 5, *big), (2, 10, *big), (3, 5, *big)]))
    by = t.set_index(["n_e", "N_e"])
    assert by.loc[(4, 5), "monotone_n_e"] == expected  # 2 divides 4
    assert by.loc[(2, 10), "monotone_N_e"] == expected  # 5 divides 10
    assert by.loc[(3, 5), "monotone_n_e"] == ""  # 2 does not divide 3: not nested


def test_fit_rates_recovers_a_power_law() -> None:
    rows = []
    for n in (1, 2, 4, 8):
        for m in (1, 2, 4):
            rows.append({"instance": "synthetic", "n_e": n, "N_e": m, "gap_resolved": True,
                         "gap": 0.3 * n ** -2.0 * m ** -1.0})
    rates = fit_rates(pd.DataFrame(rows))
    assert list(rates.columns) == list(RATE_COLUMNS)
    along_n = rates[rates["along"] == "n_e"]
    along_m = rates[rates["along"] == "N_e"]
    assert len(along_n) == 3 and len(along_m) == 4
    np.testing.assert_allclose(along_n["slope"], -2.0, atol=1e-9)
    np.testing.assert_allclose(along_m["slope"], -1.0, atol=1e-9)


def test_fit_rates_skips_unresolved_cells() -> None:
    frame = pd.DataFrame([{"instance": "x", "n_e": n, "N_e": 1, "gap_resolved": n < 2,
                           "gap": 1.0 / n} for n in (1, 2, 4)])
    assert fit_rates(frame).empty  # only one resolved cell on the line


def test_bracketed_cell_is_stated_as_such() -> None:
    """A cell the exact solver cannot finish within its label cap is a bracket, never a value."""
    problem = optnav.paper_problem()
    table = convergence_study(problem, (1,), (1,), method="brute")
    frame = table.copy()
    frame.loc[0, ["status", "V", "V_lower", "V_upper"]] = ["bracketed", math.nan, 0.9, 0.95]
    md = to_markdown(frame)
    assert "[0.9, 0.95] (bracket)" in md


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_e_values": ()}, "must not be empty"),
        ({"n_e_values": (0, 1)}, "positive integers"),
        ({"N_e_values": (2, 2)}, "must not repeat"),
        ({"method": "magic"}, "must be 'auto' or one of"),
        ({"time_limit_per_cell": -1.0}, "must be > 0"),
        ({"max_labels_per_cell": 0}, "positive integer"),
    ],
)
def test_invalid_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises(optnav.InvalidParameterError, match=match):
        convergence_study(optnav.paper_problem(), **kwargs)


def test_cli_converge_writes_outputs(tmp_path, capsys) -> None:
    code = cli_main(["converge", "examples/paper.toml", "--n-e", "1,2", "--N-e", "1,2",
                     "--method", "brute", "--out", str(tmp_path), "--name", "p"])
    assert code == 0
    out = capsys.readouterr().out
    assert "| p | 2 | 2 | optimal |" in out
    csv = pd.read_csv(tmp_path / "p_convergence.csv")
    assert len(csv) == 4 and set(csv["status"]) == {"optimal"}
    for name in ("p_convergence.md", "p_rates.csv", "p_continuous.json",
                 "p_convergence_loglog.png", "p_convergence_heatmap.png"):
        assert (tmp_path / name).stat().st_size > 0


def test_cli_converge_rejects_bad_lists(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        cli_main(["converge", "examples/paper.toml", "--n-e", "1,x"])
    assert exc.value.code == 2
    assert "comma-separated integers" in capsys.readouterr().err


def test_nested_lower_bounds_use_sub_class_plans() -> None:
    from optnav.studies.convergence import nested_lower_bounds

    frame = pd.DataFrame({"n_e": [1, 2, 2, 3], "N_e": [1, 1, 2, 1],
                          "V_lower": [0.5, 0.4, math.nan, 0.1]})
    got = nested_lower_bounds(frame).tolist()
    # (2,1) contains (1,1); (2,2) contains (1,1) and (2,1); (3,1) contains (1,1) only
    assert got == [0.5, 0.5, 0.5, 0.5]
    frame.loc[0, "V_lower"] = math.nan
    got = nested_lower_bounds(frame).tolist()
    assert math.isnan(got[0]) and got[1] == 0.4 and got[2] == 0.4 and got[3] == 0.1


def test_label_cap_brackets_a_cell_deterministically() -> None:
    """A label cap (not a time limit) makes the exact solver bracket: the same on any machine."""
    table = convergence_study(optnav.paper_problem(), (4,), (5,), time_limit_per_cell=None,
                              max_labels_per_cell=10)
    row = table.iloc[0]
    assert row["status"] == "bracketed"
    assert row["V_lower"] <= row["V_upper"] and math.isnan(row["V"])


def _convergence(**kw: Any) -> Any:
    args = dict(n_e_values=(1,), N_e_values=(1,), time_limit_per_cell=None)
    args.update(kw)
    return optnav.convergence_study(P(), **args)


def _figures(out: str = "/tmp", prefix: str = "p") -> Any:
    from optnav.plotting.convergence import save_convergence_figures

    return save_convergence_figures(pd.DataFrame(), out, prefix=prefix)  # refused before drawing


CONVERGENCE_ROWS: list[Row] = [
    ("converge n_e zero", lambda: _convergence(n_e_values=(0,)), _IPE, "n_e"),
    ("converge N_e float", lambda: _convergence(N_e_values=(2.5,)), _IPE, "N_e"),
    ("converge method unknown", lambda: _convergence(method="magic"), _IPE, "method"),
    ("converge time limit nan", lambda: _convergence(time_limit_per_cell=NAN), _IPE, "time"),
    ("converge max candidates zero", lambda: _convergence(max_candidates=0), _IPE, "max_candidates"),
    ("converge max candidates str", lambda: _convergence(max_candidates="9"), _IPE, "max_candidates"),
    ("fit_rates None", lambda: fit_rates(None), _IPE, "DataFrame"),
    ("fit_rates no columns", lambda: fit_rates(pd.DataFrame()), _IPE, "lacks the columns"),
    ("check_nesting list", lambda: check_nesting([1, 2]), _IPE, "DataFrame"),
    ("to_markdown int", lambda: to_markdown(3), _IPE, "DataFrame"),
    ("to_markdown partial", lambda: to_markdown(pd.DataFrame({"n_e": [1]})), _IPE, "lacks the columns"),
    ("figures prefix escapes", lambda: _figures(prefix="../x"), _IPE, "prefix"),
    ("figures out a file", lambda: _figures(out="/dev/null"), OutputError, "not a folder"),
    ("converge tol negative", lambda: _convergence(continuous_tol=-1.0), _IPE, "tol"),
    ("converge jump limit negative", lambda: _convergence(jump_time_limit=-1.0), _IPE,
     "jump_time_limit"),
]


@pytest.mark.parametrize("call, exc, match", [pytest.param(*r[1:], id=r[0]) for r in CONVERGENCE_ROWS])
def test_bad_study_values_raise_typed_errors(call, exc, match):
    assert_typed_error(call, exc, match)


def test_convergence_records_absurd_classes_as_refused_with_their_size() -> None:
    """A study cell beyond every solver's reach is a row saying so (with the size), not a crash."""
    frame = _convergence(n_e_values=(10**4,), N_e_values=(10**4,))
    row = frame.iloc[0]
    assert row["status"] == "not_run"
    assert "exceed the limit" in row["message"]
    assert row["candidates"] == float("inf")


def test_continuous_bracket_tightens_a_d2_window_with_the_jump_bound() -> None:
    """A small window that crosses D2, with a target below the solver's own gap: the
    jump-class step keeps a bracket of the solver's plan and of the exact discrete optimum,
    never wider than the solver's, and the message names the bound."""
    from optnav.studies.convergence import _jump_tighten

    p = optnav.paper_problem(N=12, T=12.0, d0=111.5, eps=0.03)
    plan = optnav.solve(p, method="continuous", tol=1e-3)
    out = {"value": plan.value, "upper_bound": plan.upper_bound, "status": str(plan.status),
           "seconds": plan.seconds, "message": plan.message}
    _jump_tighten(p, plan, out, 1e-14, 60.0)
    assert "jump-class DP" in out["message"]
    assert out["value"] >= plan.value
    assert out["value"] <= out["upper_bound"] <= plan.upper_bound
    disc = optnav.solve_discrete(p, 2, 12, method="exact")
    assert disc.value <= out["upper_bound"]
