"""``solve(method="continuous", exhaustive=True)``: the jump-class and mode-class bounds in the
policy. Each must stay rigorous (never below an independently found admissible plan) and may
only improve on the standard route."""

from __future__ import annotations

import pytest

import optnav
from benchmarks.continuous_longt import longt_problem
from tests.typed_errors import assert_typed_error


def test_exhaustive_is_validated() -> None:
    assert_typed_error(
        lambda: optnav.solve(optnav.paper_problem(), method="continuous", exhaustive="yes"),
        optnav.InvalidParameterError, "exhaustive")


def test_exhaustive_changes_nothing_when_the_standard_route_already_proves_tol() -> None:
    p = optnav.paper_problem()
    a = optnav.solve(p, method="continuous")
    b = optnav.solve(p, method="continuous", exhaustive=True)
    assert a.status == b.status == optnav.Status.OPTIMAL
    assert b.value == a.value and b.upper_bound == a.upper_bound


@pytest.mark.slow
def test_exhaustive_certifies_the_d2_window() -> None:
    """The window starting beyond D2 (d0 = 115 m, eps = 0.2): the standard bounds leave about
    1e-3 (the risk jumps at D2); the jump-class bound proves 1e-6, and its bound is above the
    exact discrete optimum and the standard plan."""
    p = optnav.paper_problem(d0=115.0, eps=0.2)
    std = optnav.solve(p, method="continuous")
    ex = optnav.solve(p, method="continuous", exhaustive=True)
    assert std.gap > 1e-4
    assert ex.status == optnav.Status.OPTIMAL and ex.gap <= 1e-6
    assert ex.value >= std.value * (1.0 - 1e-12)  # the same optimum, to rounding
    disc = optnav.solve(p, method="exact", n_e=8, N_e=5)
    assert ex.upper_bound >= disc.value >= 0.9 * ex.value
    assert ex.upper_bound >= std.value
    assert optnav.evaluate_path(p, ex.knot_times, ex.knot_values).feasible
    assert any(b["method"] == "jump-class" for b in ex.info["bounds"])


@pytest.mark.slow
def test_the_mode_class_bound_narrows_a_long_horizon_duality_gap_by_default() -> None:
    """Long T with D2 in reach (N = 300): the Lagrangian bounds keep a duality gap above 2e-3;
    the standard route detects it and runs the mode-class bound, which proves below 1e-3;
    ``exhaustive=True`` does not run it twice."""
    p = longt_problem("paper", 300)
    std = optnav.solve(p, method="continuous")
    lagrangian = [b["value"] for b in std.info["bounds"]
                  if b["method"] in ("split-tangent", "band-dp", "lagrange")]
    assert min(lagrangian) > std.value * (1.0 + 2e-3)
    assert any(b["method"] == "switch" for b in std.info["bounds"])
    assert std.gap < 1e-3 and std.upper_bound >= std.value
    ex = optnav.solve(p, method="continuous", exhaustive=True)
    assert ex.value == std.value and ex.upper_bound == std.upper_bound
    runs = sum(b["method"] == "switch" for b in std.info["bounds"])
    assert sum(b["method"] == "switch" for b in ex.info["bounds"]) == runs  # not run again


@pytest.mark.slow
def test_a_two_level_long_horizon_starts_from_the_phase_profiles() -> None:
    """N = 1000, long T, paper geometry: the best phase profile (approach, hold, full-rate move
    to D2, hold) is the primal, the Lagrangian steps are skipped for the mode-class bound, and
    the plan is at least the phase profile's value (44.7493 against 44.7385 before)."""
    from optnav.solvers.continuous.certificate.phases import phase_primal

    p = longt_problem("paper", 1000)
    value, family, _, _ = phase_primal(p)[0]
    assert family != "hold"
    plan = optnav.solve(p, method="continuous")
    assert plan.info["start"].startswith("phase profile")
    assert plan.value >= value * (1.0 - 1e-12)
    methods = [b["method"] for b in plan.info["bounds"]]
    assert "switch" in methods and "lagrange" not in methods
    assert plan.upper_bound >= plan.value and plan.gap < 1e-3
    assert plan.verify().feasible
