"""Controllers, NL2 geometry, the speed rate bound, eps policies and the tracking QP.

The control-law tests call exactly the functions :func:`optnav.simulate` runs at every step
(:func:`heading_rate`, :func:`separation`, :func:`distance_feedback`,
:func:`nl2_speed_geometric`, :func:`horizon_reference`, :meth:`SpeedTracker.command`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import optnav
from optnav.navigation.control import (
    ABEAM,
    cos_alpha,
    distance_feedback,
    heading_rate,
    nl2_speed,
    nl2_speed_geometric,
    separation,
    track_geometry,
    wrap_angle,
)
from optnav.navigation.kinematics import AUV, USV
from optnav.navigation.ratebound import SpeedRateBound, rate_bound_from_dict
from optnav.navigation.tracking import SpeedTracker, TrackingConfig, horizon_reference
from optnav.simulation.budget import FixedEps, FractionEps, MissionBudget, policy_from_spec, risk_range


# -- sliding-mode headings (eqs. 8-10) --------------------------------------------------------
def _integrate_heading(theta_deg: float, w_max: float, dt: float, t_end: float, phi: float = 0.0):
    theta0 = math.radians(60.0)
    th = math.radians(theta_deg)
    out = []
    for _ in range(round(t_end / dt)):
        th += heading_rate(th, theta0, w_max, phi) * dt
        out.append(th)
    return np.degrees(np.array(out))


@pytest.mark.parametrize("start_deg", [25.0, 0.0])  # AUV from 25 deg, USV from 0 deg
def test_heading_converges_within_20s(start_deg):
    dt = 0.01
    hist = _integrate_heading(start_deg, 0.12, dt, 40.0)
    reach = np.argmax(np.abs(hist - 60.0) <= 0.12 * dt * 180 / math.pi + 1e-9) * dt
    assert reach <= 20.0
    # after 20 s the sign law chatters inside one step of W_max*dt around theta0
    assert np.max(np.abs(hist[round(20 / dt) :] - 60.0)) <= math.degrees(0.12 * dt) + 1e-9
    # exact arrival time of a constant-rate turn
    assert reach == pytest.approx(math.radians(60 - start_deg) / 0.12, abs=2 * dt)


def test_boundary_layer_removes_chattering():
    hist_sign = _integrate_heading(0.0, 0.12, 0.05, 60.0)
    hist_bl = _integrate_heading(0.0, 0.12, 0.05, 60.0, phi=0.05)
    tail_sign = np.abs(np.diff(hist_sign[-200:]))
    tail_bl = np.abs(np.diff(hist_bl[-200:]))
    assert tail_sign.max() > 0.1  # the sign law switches by W*dt every step
    assert tail_bl.max() < 1e-6


def test_heading_turns_the_short_way_and_sign_cases():
    theta0 = math.radians(10.0)
    assert heading_rate(math.radians(350.0), theta0, 0.12) == pytest.approx(0.12)
    assert heading_rate(math.radians(30.0), theta0, 0.12) == pytest.approx(-0.12)
    assert heading_rate(theta0, theta0, 0.12) == 0.0
    assert isinstance(heading_rate(0.3, theta0, 0.12), float)
    assert wrap_angle(3 * math.pi) == pytest.approx(-math.pi)
    # NL1's turn from the AUV's 25 deg start towards theta0 = 60 deg
    assert heading_rate(math.radians(25.0), math.radians(60.0), 0.12) == 0.12
    # boundary layer: proportional inside phi, saturated outside, the short way round
    assert heading_rate(theta0 + 0.01, theta0, 0.12, 0.05) == pytest.approx(-0.12 * 0.2)
    assert heading_rate(theta0 - 1.0, theta0, 0.12, 0.05) == 0.12
    assert heading_rate(theta0 + 2 * math.pi - 0.01, theta0, 0.12, 0.05) == pytest.approx(0.12 * 0.2)
    for bad in (-1.0, math.inf, math.nan):
        with pytest.raises(optnav.InvalidParameterError, match="boundary_layer"):
            heading_rate(0.0, 0.0, 0.12, boundary_layer=bad)


# -- NL2, eq. (15), on a hand-computed geometry ----------------------------------------------------
def test_nl2_matches_eq15_on_hand_geometry():
    # theta0 = 90 deg (u = +y); p_usv - p_auv = (2, 6, 3): s = 6, rho = sqrt(13), d = 7
    p_auv, p_usv, theta0 = np.array([0.0, 0.0, -3.0]), np.array([2.0, 6.0, 0.0]), math.pi / 2
    g = track_geometry(p_auv, p_usv, theta0)
    assert (float(g.s), float(g.rho) ** 2, float(g.d)) == pytest.approx((6.0, 13.0, 7.0))
    assert cos_alpha(p_auv, p_usv, theta0) == pytest.approx(-6.0 / 7.0)
    # eq. (15): v_s = v - e / cos(alpha) = 1.7 - 0.3 / (-6/7) = 1.7 + 0.35
    assert nl2_speed(p_auv, p_usv, theta0, 1.7, 0.3) == pytest.approx(2.05)
    assert nl2_speed(p_auv, p_usv, theta0, 1.7, -0.3) == pytest.approx(1.35)
    assert nl2_speed_geometric(6.0, 7.0, 1.7, 0.3) == pytest.approx(2.05)
    # the scalar measurement the simulation uses gives the same geometry
    s, cross, d = separation(2.0, 6.0, 3.0, math.cos(theta0), math.sin(theta0))
    assert (s, math.hypot(cross, 3.0) ** 2, d) == pytest.approx((6.0, 13.0, 7.0))
    assert d == math.sqrt(4.0 + 36.0 + 9.0)
    # alpha measured in the horizontal plane only would give a different speed
    assert 1.7 + 0.3 * math.sqrt(40.0) / 6.0 != pytest.approx(2.05)
    # and the command really makes dd/dt = e (both vehicles moving along u)
    u = np.array([0.0, 1.0, 0.0])
    for e in (0.3, -0.3, 0.17):
        vs = float(nl2_speed(p_auv, p_usv, theta0, 1.7, e))
        tau = 1e-6
        d1 = np.linalg.norm(p_usv + vs * tau * u - (p_auv + 1.7 * tau * u))
        assert (d1 - 7.0) / tau == pytest.approx(e, rel=1e-5)


def test_nl2_behind_and_abeam():
    # USV behind (s = -6): opening needs v_s < v
    assert nl2_speed([0.0, 6.0, -3.0], [2.0, 0.0, 0.0], math.pi / 2, 1.7, 0.3) == pytest.approx(1.35)
    assert nl2_speed_geometric(-6.0, 7.0, 1.7, 0.3, -1.0) == pytest.approx(1.35)
    # abeam (|s| <= ABEAM): infinite command, signed by the side the window started on
    assert nl2_speed_geometric(0.0, 5.0, 1.7, 0.3) == math.inf
    assert nl2_speed_geometric(ABEAM / 2, 5.0, 1.7, 0.3, -1.0) == -math.inf
    assert nl2_speed_geometric(0.0, 5.0, 1.7, -0.3, -1.0) == math.inf
    assert nl2_speed_geometric(0.0, 5.0, 1.7, 0.0) == 1.7
    assert nl2_speed_geometric(2 * ABEAM, 5.0, 1.7, 0.0) == 1.7
    # vectorised form: same law element by element
    p_usv = np.array([[2.0, 6.0, 0.0], [2.0, -6.0, 0.0]])
    out = nl2_speed([0.0, 0.0, -3.0], p_usv, math.pi / 2, 1.7, [0.3, 0.3])
    assert out.shape == (2,) and out == pytest.approx([2.05, 1.35])


def test_distance_feedback():
    assert distance_feedback(0.3, 50.0, 49.0, 0.0) == 0.3  # the paper's open-loop NL2
    assert distance_feedback(0.3, 50.0, 49.0, 0.2) == pytest.approx(0.5)
    assert distance_feedback(-0.1, 20.0, 21.0, 0.5) == pytest.approx(-0.6)


# -- vehicles --------------------------------------------------------------------------------------
def test_vehicle_saturation_and_derivatives():
    auv, usv = AUV(), USV()
    der = auv.derivative([0.0, 0.0, -5.0, 0.0], 5.0, 1.0, 3.0)
    np.testing.assert_allclose(der, [2.24, 0.0, -2.0, 0.12])
    der = usv.derivative([0.0, 0.0, math.pi / 2], -9.0, -1.0)
    np.testing.assert_allclose(der, [0.0, -2.74, -0.12], atol=1e-12)
    assert auv.clamp_depth(-1.0) == -2.0 and auv.clamp_depth(-200.0) == -150.0
    assert list(auv.depth_ok([-1.0, -5.0])) == [False, True]
    with pytest.raises(optnav.InvalidParameterError):
        AUV(Z_min=10.0, Z_max=5.0)
    with pytest.raises(optnav.InvalidParameterError):
        USV(V_min=3.0)


# -- speed rate bound ------------------------------------------------------------------------------
bounds = st.builds(
    SpeedRateBound,
    V_max=st.floats(2.0, 4.0),
    v=st.floats(0.5, 1.6),
    rho=st.floats(0.0, 30.0),
    side=st.sampled_from([1, -1]),
    margin=st.floats(0.0, 0.3),
)


@settings(derandomize=True, max_examples=200, deadline=None)
@given(bounds, st.floats(1.0, 120.0), st.floats(1.0, 120.0), st.floats(-0.5, 0.5))
def test_rate_bound_admissible_is_exact_along_the_piece(rb, a, b, e):
    dense = np.linspace(a, b, 2001)
    need = np.abs(e) <= rb.max_rate(dense, np.sign(e)) * (1 + 1e-9)
    bound_low = float(rb.max_rate(min(a, b), np.sign(e)))
    if e != 0 and abs(abs(e) - bound_low) <= 1e-7 * max(bound_low, 1e-12):
        return  # on the boundary: both answers are acceptable
    assert bool(rb.admissible(a, b, e)) == (e == 0 or bool(need.all()))


@settings(derandomize=True, max_examples=200, deadline=None)
@given(bounds, st.floats(0.0, 60.0), st.floats(-0.6, 0.6))
def test_rate_bound_is_the_speed_limit(rb, extra, e):
    d = rb.rho + 0.01 + extra
    s = rb.side * math.sqrt(d * d - rb.rho**2)
    vs = float(nl2_speed_geometric(s, d, rb.v, e))
    lo, hi = rb.speed_range
    if e == 0:
        return
    bound = float(rb.max_rate(d, np.sign(e)))
    if abs(abs(e) - bound) <= 1e-7 * bound:
        return
    assert (lo <= vs <= hi) == (abs(e) <= bound)


def test_rate_bound_values_and_round_trip():
    rb = SpeedRateBound(V_max=2.74, v=1.7, rho=8.0, side=-1)
    d = 10.0
    g = math.sqrt(d * d - 64.0) / d
    # behind and closing: (V_max - v) g; behind and opening: (v + V_max) g (docs/simulation.md)
    assert rb.max_rate(d, -1) == pytest.approx((2.74 - 1.7) * g)
    assert rb.max_rate(d, 1) == pytest.approx((1.7 + 2.74) * g)
    assert rb.max_rate(7.0, 1) == 0.0
    prob = optnav.paper_problem(rate_bound=rb)
    back = optnav.DistanceProblem.from_dict(prob.to_dict())
    assert back.rate_bound == rb
    assert rate_bound_from_dict(rb.to_dict()) == rb
    for bad in ({"kind": "other"}, {"V_max": 2.0, "v": 1.0}, {"V_max": 2.0, "v": 1.0, "rho": 1.0, "x": 1}):
        with pytest.raises(optnav.InvalidParameterError):
            rate_bound_from_dict(bad)
    with pytest.raises(optnav.InvalidParameterError):
        SpeedRateBound(V_max=2.0, v=2.5, rho=1.0)


def test_planner_respects_rate_bound():
    # rho close to the distances the plan wants: the unbounded plan is not realisable
    rb = SpeedRateBound(V_max=2.74, v=1.7, rho=30.0, side=1)
    prob = optnav.paper_problem(d0=32.0, eps=2.0, rate_bound=rb)
    plain = optnav.solve_discrete(prob.replace(rate_bound=None), 5, 5, method="exact")
    assert not rb.admissible(plain.knot_values[:-1], plain.knot_values[1:], plain.rates).all()
    plan = optnav.solve_discrete(prob, 5, 5, method="exact")
    plan.verify()
    t = np.linspace(0, prob.T, 5001)
    D = plan.path(t)
    e = np.repeat(plan.rates, 1000)
    assert np.all(np.abs(e) <= rb.max_rate(D[:-1], np.sign(e)) * (1 + 1e-9) + (e == 0))
    assert plan.value <= plain.value + 1e-12


# -- eps policies ----------------------------------------------------------------------------------
def test_risk_range_brackets_every_profile():
    prob = optnav.paper_problem(d0=30.0)
    r_min, r_max = risk_range(prob)
    assert optnav.evaluate_rates(prob, [0.3] * 5).risk == pytest.approx(r_min, rel=1e-12)
    free = optnav.solve_discrete(prob.replace(eps=1e6), 5, 5, method="exact")
    at_max = optnav.solve_discrete(prob.replace(eps=r_max), 5, 5, method="exact")
    assert at_max.value == pytest.approx(free.value, rel=1e-12)
    assert free.risk <= r_max * (1 + 1e-12)
    with pytest.raises(optnav.InfeasibleError):
        optnav.solve_discrete(prob.replace(eps=r_min * 0.999), 5, 5, method="exact")


def test_policies():
    assert FixedEps(0.95).choose(0, 10, 0.8, 1.1, []) == 0.95
    assert FixedEps(0.5).choose(0, 10, 0.8, 1.1, []) == pytest.approx(0.8, rel=1e-8)
    assert FractionEps(0.5).choose(3, 10, 1.0, 2.0, [1.0]) == pytest.approx(1.5)
    mb = MissionBudget(10.0)
    assert mb.choose(0, 10, 0.5, 2.0, []) == pytest.approx(1.0)
    # windows 0-1 spent 1.0 of their 2.0 share: the remaining 9.0 is spread over 8 windows
    assert mb.choose(2, 10, 0.5, 2.0, [0.5, 0.5]) == pytest.approx(9.0 / 8)
    assert mb.choose(2, 10, 0.5, 1.05, [0.5, 0.5]) == pytest.approx(1.05)  # capped at r_max
    assert policy_from_spec("fraction:0.3") == FractionEps(0.3)
    assert policy_from_spec({"policy": "mission", "total": 5.0}) == MissionBudget(5.0)
    assert policy_from_spec("fixed") == FixedEps()
    for bad in ("nope:1", "fixed:x", {"policy": "fixed", "zzz": 1}, 3):
        with pytest.raises(optnav.InvalidParameterError):
            policy_from_spec(bad)
    with pytest.raises(optnav.InvalidParameterError):
        FractionEps(1.5)


# -- tracking QP -----------------------------------------------------------------------------------
def test_tracking_qp_respects_acceleration_and_matches_cvxpy():
    cvxpy = pytest.importorskip("cvxpy")
    cfg = TrackingConfig(a_max=0.05, tau=0.5, horizon=12, q=1.0, r=0.1)
    tr = SpeedTracker(cfg, -2.74, 2.74)
    H = cfg.horizon
    s_ref = 40.0 + np.cumsum(np.full(H, 0.5 * 0.6))  # wants +0.6 m/s relative: a jump of 0.6 m/s
    v_cmd = np.full(H, 2.3)
    u0 = tr.command(1.7, 1.7, 40.0, s_ref, v_cmd)
    x = tr.last_solution
    assert x is not None
    step = cfg.a_max * cfg.tau
    assert abs(u0 - 1.7) <= step * (1 + 1e-6)
    assert np.all(np.abs(np.diff(np.concatenate([[1.7], x]))) <= step + 1e-5)
    # the same QP written independently in cvxpy
    u = cvxpy.Variable(H)
    L = np.tril(np.ones((H, H))) * cfg.tau
    s_pred = 40.0 + L @ (u - 1.7)
    obj = cfg.q * cvxpy.sum_squares(s_pred - s_ref) + cfg.r * cvxpy.sum_squares(u - v_cmd)
    cons = [cvxpy.abs(u[0] - 1.7) <= step, cvxpy.abs(cvxpy.diff(u)) <= step, cvxpy.abs(u) <= 2.74]
    cvxpy.Problem(cvxpy.Minimize(obj), cons).solve(solver="CLARABEL")
    np.testing.assert_allclose(x, u.value, atol=2e-3)
    # warm-started repeat solves stay consistent
    for _ in range(5):
        u0 = tr.command(u0, 1.7, 40.0, s_ref, v_cmd)
    assert tr.stats()["solves"] == 6
    with pytest.raises(optnav.InvalidParameterError, match="a_max"):
        TrackingConfig(a_max=0.0)
    with pytest.raises(optnav.InvalidParameterError, match="d1_margin"):
        TrackingConfig(d1_margin=-0.1)


def test_horizon_reference_is_nl2_along_the_plan():
    D = np.array([30.0, 20.0, 8.0, 10.0])
    e = np.array([0.3, -0.3, 0.3, 0.0])
    s_ref, v_cmd, cap = horizon_reference(D, e, 8.0, -1.0, 1.7, 0.3)
    abs_ref = np.sqrt(np.maximum(D * D - 64.0, 0.0))
    np.testing.assert_array_equal(s_ref, -abs_ref)
    for k in range(4):
        assert v_cmd[k] == nl2_speed_geometric(s_ref[k], D[k], 1.7, e[k], -1.0)
    assert v_cmd[2] == -math.inf and v_cmd[3] == 1.7  # abeam of the plan; e = 0
    assert cap[0] == pytest.approx(0.3 * 30.0 / abs_ref[0]) and cap[2] == 1e6


@settings(derandomize=True, max_examples=100, deadline=None)
@given(
    st.floats(-60.0, 60.0),
    st.floats(-30.0, 30.0),
    st.floats(-20.0, 0.0),
    st.floats(0.0, 2 * math.pi),
    st.floats(-0.3, 0.3),
)
def test_nl2_gives_dd_dt_equal_e(along, cross, z, theta0, e):
    if abs(along) < 1.0:
        return  # near abeam the command is huge; covered by the rate bound
    u = np.array([math.cos(theta0), math.sin(theta0), 0.0])
    n = np.array([-math.sin(theta0), math.cos(theta0), 0.0])
    p_auv = np.array([3.0, -2.0, z])
    p_usv = p_auv + along * u + cross * n
    p_usv[2] = 0.0
    vs = float(nl2_speed(p_auv, p_usv, theta0, 1.7, e))
    d0 = np.linalg.norm(p_usv - p_auv)
    tau = 1e-6
    d1 = np.linalg.norm(p_usv + vs * tau * u - p_auv - 1.7 * tau * u)
    assert (d1 - d0) / tau == pytest.approx(e, abs=1e-5)


def test_paper_mission_risk_is_what_the_paper_law_realises_in_scenario_i() -> None:
    """``PAPER_MISSION_RISK`` (the closed loop's default mission budget) is the risk the paper's
    open-loop law (fraction 0.5, exact planner) realises over Scenario I's 10 windows."""
    from optnav.simulation.budget import PAPER_MISSION_RISK, PAPER_WINDOWS, closed_loop_policy

    s = optnav.simulate(optnav.scenario(1), seed=0).summary()
    assert len(s["windows"]) == PAPER_WINDOWS
    assert sum(w["risk_realised"] for w in s["windows"]) == pytest.approx(PAPER_MISSION_RISK, abs=5e-4)
    assert closed_loop_policy(10) == MissionBudget(PAPER_MISSION_RISK)
    assert closed_loop_policy(4).total == pytest.approx(0.4 * PAPER_MISSION_RISK)
