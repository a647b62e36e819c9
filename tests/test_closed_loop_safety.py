"""The closed loop's safety sizing, the risk governor and the simulation's bounded memory."""

from __future__ import annotations

import math

import numpy as np
import pytest

import optnav
from optnav.errors import ProblemTooLargeError
from optnav.navigation.safety import risk_reserve, tube_margin
from optnav.simulation import closed_loop
from optnav.simulation.noise import RunNoise


def test_tube_margin_per_run_grows_with_exposure_and_confidence() -> None:
    base = tube_margin(4.1, 0.01, 1.04)
    assert 0.7 < base < 1.0  # Scenario II, noise drawn every step: the OU regime
    assert tube_margin(4.1, 0.01, 1.04, exposure=5000.0) > base
    assert tube_margin(4.1, 0.01, 1.04, p_fail=1e-6) > base
    assert tube_margin(4.1, 0.01, 1.04, gamma=3.0) < base  # a stiffer barrier, a thinner tube
    held = tube_margin(4.1, 1.0, 1.04)  # the saturated regime: the authority is below the noise
    assert held > 20.0
    assert tube_margin(0.0, 1.0, 1.04) == 0.0


def test_risk_reserve_accounts_for_the_capped_feedback() -> None:
    free = risk_reserve(4.1, 1.0, 0.3, 40.0, 50.0)
    capped = risk_reserve(4.1, 1.0, 0.3, 40.0, 50.0, rate_cap=0.6)
    assert capped > free > 0
    # per-step noise: the cap never binds, same reserve
    assert risk_reserve(4.1, 0.01, 0.3, 11.0, 50.0, rate_cap=0.6) == pytest.approx(
        risk_reserve(4.1, 0.01, 0.3, 11.0, 50.0)
    )
    assert risk_reserve(4.1, 1.0, 0.3, 40.0, 0.0) == 0.0


@pytest.mark.parametrize("period", [None, 0.3])
def test_noise_by_segments_equals_one_draw(period: float | None) -> None:
    cfg = optnav.scenario(3, noise_period=period, K=1)
    whole = RunNoise(cfg, 7).segment(0, 3000)
    parts = RunNoise(cfg, 7)
    pieces = [parts.segment(a, b) for a, b in ((0, 1015), (1015, 2000), (2000, 3000))]
    for src in range(2):
        for comp in range(4):
            joined = [x for p in pieces for x in p[src][comp]]  # type: ignore[index]
            assert joined == whole[src][comp]  # type: ignore[index]
    assert [x for p in pieces for x in p[2]] == whole[2]  # type: ignore[union-attr]


def test_thinned_traces_keep_the_statistics(monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = optnav.scenario(2, K=2, dt=0.02, record_dt=0.1)
    full = optnav.simulate(cfg, seed=11)
    monkeypatch.setattr(closed_loop, "TRACE_STEPS", 1001)
    thin = optnav.simulate(cfg, seed=11)
    assert thin.stats["trace_stride"] > 1 and full.stats["trace_stride"] == 1
    assert thin.traces["d"].size < full.traces["d"].size / 2
    assert thin.traces["t"].size == thin.traces["d"].size
    for key in ("min_distance", "max_abs_rate", "messages_expected_nl1_nl2", "risk_ratio_max"):
        assert thin.stats[key] == full.stats[key]
    assert thin.stats["tracking_error_rms"] == pytest.approx(full.stats["tracking_error_rms"], rel=1e-12)
    np.testing.assert_array_equal(thin.traces["d"], full.traces["d"][:: thin.stats["trace_stride"]])


def test_too_many_rows_refused_and_large_csv_warned(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    with pytest.raises(ProblemTooLargeError, match="recorded rows"):
        optnav.scenario(1, dt=5e-5, record_dt=5e-5)
    res = optnav.simulate(optnav.scenario(1, K=1), seed=0)
    monkeypatch.setattr(closed_loop, "CSV_WARN_BYTES", 1000)
    with pytest.warns(closed_loop.LargeOutputWarning, match="GB"):
        res.to_csv(tmp_path / "t.csv")


def test_progress_reports_fractions_up_to_one() -> None:
    seen: list[float] = []
    optnav.simulate(optnav.scenario(1, K=2), seed=0, progress=seen.append)
    assert seen == sorted(seen) and seen[-1] == 1.0 and len(seen) >= 3


@pytest.mark.parametrize("k", [2, 3])
def test_held_noise_keeps_d1_and_every_budget(k: int) -> None:
    # the held reading: tube in the saturated regime, risk governor; a short mission, fixed seeds
    for seed in (21, 22):
        s = optnav.simulate(optnav.scenario(k, noise_period=1.0, K=3), seed=seed).summary()
        assert s["min_distance"] >= 10.0
        assert s["windows_over_eps"] == 0
        assert s["d_safe"] > 30.0
        assert all(
            w["risk_realised"] <= w["eps_used"] for w in s["windows"] if w["eps_used"] is not None
        )
        assert math.isfinite(s["risk_ratio_max"])


def test_compare_figure_has_both_loops() -> None:
    pytest.importorskip("matplotlib")
    from optnav.plotting.simulation import plot_compare, plot_eps

    cfg = optnav.scenario(2, K=1)
    closed, open_ = optnav.simulate(cfg, seed=1), optnav.simulate(cfg.replace(closed_loop=None), seed=1)
    fig = plot_compare(closed, open_)
    assert len(fig.axes) == 4
    assert "closed loop" in fig.axes[0].get_title() and "open loop" in fig.axes[1].get_title()
    assert len(plot_eps(closed).axes) == 2  # budgets, and realised / eps


def test_noise_free_closed_loop_keeps_every_window_within_eps() -> None:
    """Scenario I, closed loop on, continuous planner: the plan spends its eps exactly, and the
    integration reserve keeps the realised (Euler-integrated, true-distance) risk within it."""
    from optnav.simulation.feedback import ClosedLoopConfig

    s = optnav.simulate(optnav.scenario(1, closed_loop=ClosedLoopConfig()), 0,
                        planner="continuous").summary()
    ratios = [w["risk_realised"] / w["eps_used"] for w in s["windows"]]
    assert len(ratios) == 10 and max(ratios) <= 1.0, ratios
    assert s["min_distance"] >= 10.0


def test_closed_loop_mission_budget_carries_unused_risk_forward() -> None:
    """Scenario II's default budget: window k gets ``(total - realised so far) / (K - k)``,
    clipped to its range, every window's realised risk stays within it, and the tube's message
    bound is what the summary says."""
    from optnav.simulation.budget import PAPER_MISSION_RISK

    cfg = optnav.scenario(2)
    s = optnav.simulate(cfg, seed=4).summary()
    total, spent = PAPER_MISSION_RISK, 0.0
    # the early windows (far out) are clipped at r_max; the later ones get the share
    assert any(w["eps"] < w["r_max"] for w in s["windows"])
    for k, w in enumerate(s["windows"]):
        share = (total - spent) / (cfg.K - k)
        assert w["eps"] == pytest.approx(max(min(share, w["r_max"]), w["r_min"] * (1 + 1e-9)), rel=1e-12)
        assert w["risk_realised"] <= w["eps_used"]
        spent += w["risk_realised"]
    assert s["risk_realised_total"] == pytest.approx(spent, rel=1e-12)
    assert s["min_distance"] >= cfg.D1
    n = cfg.K * cfg.N + 1
    assert s["messages_tube_bound"] == pytest.approx(cfg.p * float(cfg.reception(s["d_safe"])) * n)
