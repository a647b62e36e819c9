"""The mission planned jointly (optnav/simulation/mission.py, docs/simulation.md section 13)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import optnav
from optnav.errors import InvalidParameterError
from optnav.evaluate import piece_risk
from optnav.problem import paper_problem
from optnav.simulation.budget import policy_from_spec, risk_range
from optnav.simulation.closed_loop import simulate
from optnav.simulation.mission import (
    JointBudget,
    MissionState,
    joint_problem,
    mission_eps,
    segment_risk,
)

#: Scenario I's greedy result under the default budget (tests/test_regression.py pins it).
GREEDY_EXACT = 25.5158751043532


def test_spec_and_validation() -> None:
    assert policy_from_spec("joint:20") == JointBudget(20.0)
    spec = {"policy": "joint", "total": 5.0, "replan": True}
    assert policy_from_spec(spec) == JointBudget(5.0, replan=True)
    assert policy_from_spec("joint") == JointBudget()
    assert JointBudget(3.0).to_dict()["policy"] == "joint"
    for bad in ({"total": 0.0}, {"total": -1.0}, {"total": math.nan}, {"total": 1.0, "time_limit": 0.0}):
        with pytest.raises(InvalidParameterError, match=next(iter(k for k in bad if k != "total"), "total")):
            JointBudget(**bad)
    cfg = optnav.scenario(1, eps_policy="joint:12")
    assert isinstance(cfg.eps_policy, JointBudget) and cfg.eps_policy.total == 12.0


def test_joint_problem_concatenates_windows() -> None:
    w = paper_problem(d0=40.0)
    j = joint_problem(w, 3, 7.5)
    assert (j.T, j.N, j.eps, j.d0, j.D1) == (3 * w.T, 3 * w.N, 7.5, w.d0, w.D1)
    assert j.delta == w.delta


@settings(derandomize=True, max_examples=40, deadline=None)
@given(
    st.lists(st.floats(10.0, 150.0), min_size=2, max_size=8),
    st.floats(0.05, 0.95),
)
def test_segment_risk_is_the_exact_piecewise_integral(values: list[float], frac: float) -> None:
    p = paper_problem()
    x = np.asarray(values)
    t = np.arange(x.size) * 7.0
    total = float(np.sum(piece_risk(p, x[:-1], x[1:], np.diff(t))))
    assert segment_risk(p, t, x, float(t[-1])) == pytest.approx(total, rel=1e-12, abs=1e-15)
    # split anywhere: the two parts add up, and a fine trapezoid agrees
    cut = frac * float(t[-1])
    head = segment_risk(p, t, x, cut)
    tail_t = np.concatenate([[cut], t[t > cut]])
    tail_x = np.concatenate([[np.interp(cut, t, x)], x[t > cut]])
    assert head + segment_risk(p, tail_t, tail_x, float(t[-1])) == pytest.approx(total, rel=1e-10)
    tt = np.linspace(0.0, cut, 20001)
    dd = np.interp(tt, t, x)
    c = np.where(dd < p.D2, 1.0 / dd, 0.0)
    assert head == pytest.approx(float(np.trapezoid(c, tt)), rel=2e-3, abs=1e-3)


def test_mission_eps_retreats_when_the_budget_is_gone() -> None:
    w = paper_problem(d0=30.0)
    r_min, _ = risk_range(w)
    state = MissionState()
    eps, note = mission_eps(JointBudget(1.0), w, 3, 10, r_min, [0.6, 0.3], state)
    assert eps == pytest.approx(r_min * (1 + 1e-9)) and "retreat" in note
    assert state.solves == 0


def test_mission_eps_shares_add_up_to_the_joint_plan() -> None:
    """With ``replan=False`` the shares of the windows are the joint plan's risks per window."""
    w = paper_problem(d0=30.0)
    r_min, _ = risk_range(w)
    state = MissionState()
    pol = JointBudget(4.0, replan=False)
    shares = [mission_eps(pol, w, 0, 3, r_min, [], state)[0]]
    for k in (1, 2):  # as if every window had followed the joint plan and spent exactly its share
        w_k = paper_problem(d0=float(np.interp(k * w.T, state.times, state.values)))
        shares.append(mission_eps(pol, w_k, k, 3, risk_range(w_k)[0], shares[:k], state)[0])
    assert state.solves == 1
    assert sum(shares) == pytest.approx(segment_risk(w, state.times, state.values, 3 * w.T), rel=1e-9)
    assert sum(shares) <= 4.0 * (1 + 1e-9)
    # a window that overdrew its share is paid back by the next one
    over = mission_eps(pol, w, 2, 3, 0.0, [shares[0], shares[1] + 0.1], state)[0]
    assert over == pytest.approx(shares[2] - 0.1, rel=1e-9)


def test_scenario_1_joint_beats_greedy_within_every_window_eps() -> None:
    """Scenario I, exact planner: the joint budget with the greedy run's own total risk receives more."""
    greedy = simulate(optnav.scenario(1), 0, planner="exact").summary()
    total = sum(w["risk_realised"] for w in greedy["windows"])
    assert greedy["messages_expected_nl1_nl2"] == pytest.approx(GREEDY_EXACT, rel=1e-9)
    joint = simulate(optnav.scenario(1, eps_policy=JointBudget(total)), 0, planner="exact")
    s = joint.summary()
    assert s["messages_expected_nl1_nl2"] > greedy["messages_expected_nl1_nl2"] + 0.1
    assert s["windows_over_eps"] == 0
    assert all(w["risk_realised"] <= w["eps_used"] for w in s["windows"])
    assert sum(w["risk_realised"] for w in s["windows"]) <= total * (1 + 1e-3)
    assert s["min_distance"] >= 10.0
    assert all(math.isfinite(w["joint_value"]) for w in s["windows"])


def test_replanning_re_solves_from_the_measured_distance_with_the_budget_left() -> None:
    w = paper_problem(d0=30.0)
    state = MissionState()
    pol = JointBudget(4.0, replan=True)
    first, _ = mission_eps(pol, w, 0, 3, risk_range(w)[0], [], state)
    w1 = paper_problem(d0=float(np.interp(w.T, state.times, state.values)) + 1.0)  # one metre off the plan
    second, _ = mission_eps(pol, w1, 1, 3, risk_range(w1)[0], [first], state)
    assert state.solves == 2
    # the new joint plan covers the two windows left within what is left of the budget
    assert segment_risk(w1, state.times, state.values, 2 * w.T) <= (4.0 - first) * (1 + 1e-6)
    assert float(state.values[0]) == pytest.approx(w1.d0)
    assert 0.0 < second <= 4.0 - first


def test_a_failed_joint_solve_falls_back_to_the_even_share(monkeypatch: pytest.MonkeyPatch) -> None:
    from optnav.errors import TimeLimitError
    from optnav.simulation import mission

    def fail(*args: object, **kwargs: object) -> None:
        raise TimeLimitError("continuous", 1.0, 1.2)

    monkeypatch.setattr(mission, "_solve_joint", fail)
    w = paper_problem(d0=30.0)
    eps, note = mission_eps(JointBudget(6.0), w, 1, 3, risk_range(w)[0], [1.0], MissionState())
    assert eps == pytest.approx(2.5) and "TimeLimitError" in note


def test_a_joint_run_is_reproducible_from_its_configuration() -> None:
    """No time limit by default: the joint plan, hence the run, does not depend on the machine's load."""
    cfg = optnav.scenario(1, K=2, dt=0.05, eps_policy="joint:2.2")
    a, b = (simulate(cfg, 0, planner="exact").summary() for _ in range(2))
    assert a["messages_expected_nl1_nl2"] == b["messages_expected_nl1_nl2"]
    assert [w["eps"] for w in a["windows"]] == [w["eps"] for w in b["windows"]]
