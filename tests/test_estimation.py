"""The USV's Kalman estimate of the AUV in the closed loop (Remark 3; docs/simulation.md section 13)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import optnav
from optnav.navigation.estimation import AuvEstimator, risk_error_reserve
from optnav.simulation.closed_loop import simulate
from optnav.simulation.feedback import ClosedLoopConfig


def _estimator(q: float = 0.015) -> AuvEstimator:
    return AuvEstimator(0.0, 0.0, -5.0, 0.4, 1.7, math.radians(60.0), 0.12, q, q, 1.0, 0.5)


def test_reserve_zero_at_no_time_and_linear_in_z_and_slope() -> None:
    est = _estimator()
    est.predict(20.0)
    assert risk_error_reserve(est, 1.0, 0.0, 0.0, 12.0, 0.01, 4.0) == 0.0
    a = risk_error_reserve(est, 0.6, 0.8, 50.0, 12.0, 0.01, 2.0)
    assert risk_error_reserve(est, 0.6, 0.8, 50.0, 12.0, 0.02, 2.0) == pytest.approx(2 * a)
    assert risk_error_reserve(est, 0.6, 0.8, 50.0, 12.0, -0.01, 4.0) == pytest.approx(2 * a)


@settings(derandomize=True, max_examples=40, deadline=None)
@given(st.floats(0.5, 100.0), st.floats(0.5, 100.0), st.floats(1.0, 60.0))
def test_reserve_grows_with_time_and_at_most_as_sqrt_past_the_gap(t1: float, t2: float, tau: float) -> None:
    est = _estimator()
    est.predict(5.0)
    lo, hi = sorted((t1, t2))
    r_lo = risk_error_reserve(est, 1.0, 0.0, lo, tau, 0.01, 3.0)
    r_hi = risk_error_reserve(est, 1.0, 0.0, hi, tau, 0.01, 3.0)
    assert r_lo <= r_hi
    if lo >= 2 * tau:  # past the correlation time the error's integral grows like sqrt(t)
        assert r_hi / r_lo == pytest.approx(math.sqrt(hi / lo), rel=1e-9)


def test_filter_is_consistent_on_a_random_walk() -> None:
    """Errors of the estimate against a simulated AUV stay within the filter's own std (about 99.7 %)."""
    rng = np.random.default_rng(7)
    dt, q = 0.1, 0.05
    est = _estimator(q)
    x = y = 0.0
    z_scores = []
    for step in range(20000):
        th = est.theta  # the AUV steers by NL1, which the estimator knows: the same heading
        x += est.v * math.cos(th) * dt + rng.normal(0.0, math.sqrt(q * dt))
        y += est.v * math.sin(th) * dt + rng.normal(0.0, math.sqrt(q * dt))
        est.predict(dt)
        th = est.theta
        if step % 120 == 0:
            est.message(x + rng.normal(0.0, 1.0), y + rng.normal(0.0, 1.0), -5.0, th)
            xs, ys = x + 30.0, y + 10.0
            est.range(xs, ys, 0.0, math.sqrt((x - xs) ** 2 + (y - ys) ** 2 + 25.0) + rng.normal(0.0, 0.5))
        if step % 50 == 25:
            z_scores.append((x - est.x) / est.radial_std(1.0, 0.0))
    z = np.asarray(z_scores)
    assert est.updates == 167
    assert np.mean(np.abs(z) > 3.0) < 0.01
    assert 0.6 < float(np.std(z)) < 1.4


def test_scenario_2_with_estimation_keeps_d1_and_the_window_budgets() -> None:
    cfg = optnav.scenario(2, K=3, closed_loop=ClosedLoopConfig(estimation=True))
    res = simulate(cfg, 5)
    s = res.summary()
    assert s["estimator_updates"] > 0
    assert s["min_distance"] >= cfg.D1
    assert s["windows_over_eps"] == 0
    planned = [w for w in s["windows"] if w["status"] != "retreat"]
    assert planned
    for w in planned:
        assert w["reserve_estimation"] > 0.0
        assert w["eps_target"] == pytest.approx(w["eps_used"] - w["reserve_estimation"])
        assert w["risk_realised"] <= w["eps_used"]
    # the windows are planned from the estimate, not from the true distance
    t = res.traces["t"]
    true_d0 = [float(np.interp(w["t_start"], t, res.traces["d"])) for w in s["windows"]]
    assert any(abs(a - w["d0"]) > 1e-6 for a, w in zip(true_d0, s["windows"], strict=True))


def test_estimation_off_leaves_the_window_records_as_before() -> None:
    s = simulate(optnav.scenario(2, K=1), 3).summary()
    assert "eps_target" not in s["windows"][0] and "reserve_estimation" not in s["windows"][0]
    assert s["estimator_updates"] == 0
