"""Closed-loop simulation of the paper's scenarios (section 5) and its command line."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pandas as pd
import pytest
from typed_errors import NAN, Row, assert_typed_error

import optnav
from optnav.cli import main
from optnav.errors import InvalidParameterError as _IPE
from optnav.errors import ProblemTooLargeError
from optnav.report import offset_position
from optnav.simulation.closed_loop import COLUMNS
from optnav.solvers import Method

REQUIRED = [
    "t",
    "x_auv",
    "y_auv",
    "z_auv",
    "theta_auv",
    "v_auv",
    "x_usv",
    "y_usv",
    "theta_usv",
    "v_usv",
    "d",
    "D_plan",
    "e",
    "eps",
    "expected_received",
    "expected_received_nl1",
    "received",
    "received_nl1",
    "window",
]
STATE = [
    "x_auv",
    "y_auv",
    "z_auv",
    "theta_auv",
    "x_usv",
    "y_usv",
    "theta_usv",
    "v_usv",
    "d",
    "expected_received",
    "expected_received_nl1",
]


@pytest.fixture(scope="module")
def scen1():
    return optnav.simulate(optnav.scenario(1), seed=0)


def test_scenario1_columns_and_shapes(scen1):
    frame = scen1.to_frame()
    assert list(frame.columns[: len(COLUMNS)]) == list(COLUMNS)
    assert set(REQUIRED) <= set(frame.columns)
    assert len(frame) == round(520 / 0.1) + 1
    assert frame["t"].iloc[-1] == pytest.approx(520.0)
    assert not frame[STATE].isna().any().any()
    assert (frame["window"].iloc[-1], frame["window"].min()) == (9, -1)
    assert len(scen1.windows) == 10


def test_scenario1_headings_converge_within_20s(scen1):
    s = scen1.summary()
    assert s["heading_settle_auv"] <= 20.0 and s["heading_settle_usv"] <= 20.0
    # after t0 only the sign law's chattering is left: one step of W*dt
    assert s["heading_error_max_auv"] <= math.degrees(0.12 * 0.01) * 1.01
    assert s["heading_error_max_usv"] <= math.degrees(0.12 * 0.01) * 1.01


def test_scenario1_distance_follows_plan(scen1):
    s = scen1.summary()
    cfg = scen1.config
    assert s["tracking_error_max"] < 0.05  # centimetres
    assert s["min_distance"] >= cfg.D1
    assert s["max_abs_rate"] <= cfg.h * 1.01  # chattering headings: < 1 % above h
    assert s["time_saturated"] == 0.0
    d0 = [w["d0"] for w in scen1.windows]
    assert d0[-1] < d0[0] and s["d_end"] < s["d_start"]  # the separation decreases
    frame = scen1.to_frame()
    win = frame[frame["window"] >= 0]
    np.testing.assert_allclose(win["d"], win["D_plan"], atol=0.05)
    # the plans are the solver's: each window starts at the measured distance
    for w in scen1.windows:
        assert w["plan_risk"] <= w["eps_used"] * (1 + 1e-9)
        assert w["risk_realised"] == pytest.approx(w["plan_risk"], rel=5e-3)


def test_scenario1_nl2_receives_more_than_nl1(scen1):
    s = scen1.summary()
    assert s["messages_expected_nl1_nl2"] > s["messages_expected_nl1"]
    assert s["messages_received_nl1_nl2"] >= s["messages_received_nl1"]
    # expected count = sum of P(d) over the 501 sample instants (p = 1)
    frame = scen1.to_frame()
    inst = frame[np.isclose((frame["t"] - 20.0) % 1.0, 0.0, atol=1e-9) & (frame["t"] >= 20.0)]
    assert len(inst) == 501
    assert s["messages_expected_nl1"] == pytest.approx(float(np.sum(1 / (1.2 + inst["d_nl1"]))), rel=1e-9)
    # the NL1 baseline keeps its distance (up to the drift of the two chattering headings)
    assert np.ptp(frame.loc[frame["t"] >= 20.0, "d_nl1"]) < 0.1


def test_to_csv_matches_frame(scen1, tmp_path):
    path = tmp_path / "ts.csv"
    scen1.to_csv(path)
    back = pd.read_csv(path)
    frame = scen1.to_frame()
    assert list(back.columns) == list(frame.columns)
    np.testing.assert_allclose(back["d"], frame["d"], rtol=1e-9)
    assert json.dumps(scen1.summary(), allow_nan=False)


def test_speed_feasible_planning_avoids_saturation():
    pos = offset_position(1)
    plain = optnav.simulate(optnav.scenario(1, usv_position=pos, dt=0.02), seed=0)
    feas = optnav.simulate(optnav.scenario(1, usv_position=pos, dt=0.02, speed_feasible=True), seed=0)
    a, b = plain.summary(), feas.summary()
    assert a["time_saturated"] > 1.0 and a["tracking_error_max"] > 0.5
    assert b["time_saturated"] == 0.0 and b["tracking_error_max"] < 0.1
    for w in feas.windows:
        assert w["rho"] > 10.0


def test_tracking_layer_bounds_acceleration():
    tr = optnav.TrackingConfig(a_max=0.05)
    res = optnav.simulate(optnav.scenario(1, K=3, dt=0.02, record_dt=0.02, tracking=tr), seed=0)
    frame = res.to_frame()
    acc = np.abs(np.diff(frame["v_usv"].to_numpy())) / 0.02
    assert acc.max() <= tr.a_max * (1 + 1e-9)
    s = res.summary()
    assert s["tracking_qp"]["solves"] == round(3 * 50 / tr.tau)
    assert s["tracking_error_max"] < 5.0  # a lag, bounded, not a divergence


def test_tracking_layer_keeps_D1_and_rate_limit():
    # the full Scenario I ends next to D1: without the limits the lagging USV overshoots
    free = optnav.TrackingConfig(a_max=0.05, enforce_limits=False)
    held = optnav.TrackingConfig(a_max=0.05)
    a = optnav.simulate(optnav.scenario(1, dt=0.02, tracking=free)).summary()
    b = optnav.simulate(optnav.scenario(1, dt=0.02, tracking=held)).summary()
    assert a["max_abs_rate"] > 0.4
    assert b["max_abs_rate"] <= 0.3 * 1.05  # the cap is imposed on the predicted geometry
    assert b["min_distance"] >= 10.0 - 0.05
    assert b["tracking_qp"]["soft_solves"] > 0


@pytest.mark.parametrize("k", [2, 3])
def test_noisy_scenarios_stable_and_reproducible(k):
    cfg = optnav.scenario(k, K=4)
    a = optnav.simulate(cfg, seed=3).to_frame()
    b = optnav.simulate(cfg, seed=3).to_frame()
    c = optnav.simulate(cfg, seed=4).to_frame()
    pd.testing.assert_frame_equal(a, b)
    assert not np.allclose(a["d"], c["d"])
    assert not a[STATE].isna().any().any()
    assert a["d"].max() < 500.0 and (a["d"] > 0).all()
    depth = -a["z_auv"]
    assert depth.between(2.0, 150.0).all() and depth.std() > 0
    assert a["v_usv"].abs().max() <= 2.74 + 0.2 + 5 * math.sqrt(0.1) + 0.1


def test_planners_agree():
    cfg = optnav.scenario(1, K=2, dt=0.05)
    ex = optnav.simulate(cfg, planner="exact")
    br = optnav.simulate(cfg, planner="brute")
    for w1, w2 in zip(ex.windows, br.windows, strict=True):
        assert w1["plan_value"] == pytest.approx(w2["plan_value"], rel=1e-10)


def test_continuous_planner_runs():
    res = optnav.simulate(optnav.scenario(1, K=1, dt=0.05), planner="continuous")
    assert res.planner == "continuous" and res.summary()["tracking_error_max"] < 0.1


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: optnav.scenario(4), "scenario"),
        (lambda: optnav.scenario(1, bogus=1), "bogus"),
        (lambda: optnav.scenario(1, dt=0.03), "dt"),
        (lambda: optnav.scenario(1, p=1.5), "p"),
        (lambda: optnav.scenario(1, auv_position=(0.0, 0.0, -1.0)), "auv_position"),
        (lambda: optnav.scenario(1, auv_noise_var=(1.0, 1.0)), "auv_noise_var"),
        (lambda: optnav.scenario(1, eps_policy="nope"), "eps_policy"),
        (lambda: optnav.simulate(optnav.scenario(1), seed=-1), "seed"),
        (lambda: optnav.simulate(optnav.scenario(1), planner="nope"), "planner"),
        (lambda: optnav.simulate("scenario 1"), "config"),
    ],
)
def test_invalid_input(call, match):
    with pytest.raises(optnav.InvalidParameterError, match=match):
        call()


def test_cli_simulate_writes_files(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "--scenario", "2", "--seed", "1", "--K", "1", "--dt", "0.05", "--out", str(out)])
    assert code == 0
    for name in (
        "timeseries.csv",
        "summary.json",
        "headings.png",
        "speeds.png",
        "e.png",
        "distance.png",
        "eps.png",
        "messages.png",
        "trajectories.png",
    ):
        assert (out / name).stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    for key in (
        "messages_expected_nl1_nl2",
        "messages_expected_nl1",
        "min_distance",
        "max_abs_rate",
        "time_saturated",
        "tracking_error_max",
    ):
        assert key in summary
    assert set(REQUIRED) <= set(pd.read_csv(out / "timeseries.csv").columns)
    assert json.loads(capsys.readouterr().out)["scenario"] == "Scenario II"
    assert main(["simulate", "--scenario", "1", "--dt", "0.03", "--out", str(out)]) == 2


@pytest.mark.slow
def test_cli_reproduce_writes_report(tmp_path):
    out = tmp_path / "rep"
    assert main(["reproduce", "--K", "1", "--dt", "0.05", "--seeds", "2", "--out", str(out)]) == 0
    text = (out / "report.md").read_text()
    assert "NL1+NL2 receives more than NL1" in text and "speed-feasible" in text
    for k in (1, 2, 3):
        assert (out / f"scenario{k}" / "messages.png").stat().st_size > 0
        assert (out / f"scenario{k}" / "timeseries.csv").exists()
    for line in text.splitlines():
        if line.startswith("!["):
            assert (out / line.split("](")[1][:-1]).exists()


def test_mission_budget_carries_unused_risk_forward():
    total = 4.0
    res = optnav.simulate(optnav.scenario(2, K=3, dt=0.05, eps_policy=f"mission:{total}"), seed=2)
    spent = 0.0
    for k, w in enumerate(res.windows):
        share = (total - spent) / (3 - k)
        assert w["eps"] == pytest.approx(min(max(share, w["r_min"] * (1 + 1e-9)), w["r_max"]), rel=1e-12)
        spent += w["risk_realised"]
    assert spent > 0


def test_window_starting_below_D1_retreats():
    res = optnav.simulate(optnav.scenario(1, D1=60.0, K=2, dt=0.05))
    first = res.windows[0]
    assert first["status"] == "retreat" and first["d0"] < 60.0
    assert "retreat" in res.notes[0]
    assert res.windows[1]["d0"] == pytest.approx(first["d0"] + 0.3 * 50.0, abs=0.05)
    assert res.windows[1]["status"] == "optimal"


def test_planning_goes_through_the_registry(monkeypatch):
    # a method the simulation has never heard of, registered like any other: the simulation
    # plans every window with optnav.solve and follows a plan with extra knots (as a
    # continuous plan has) exactly
    calls = []

    def stand_in(problem, tol=1e-6):
        calls.append(tol)
        return optnav.solve(problem, method="exact", n_e=2, N_e=10)

    entry = Method(name="stand_in", family="continuous", solver=stand_in, options=("tol",), summary="")
    monkeypatch.setitem(optnav.METHODS, "stand_in", entry)
    res = optnav.simulate(optnav.scenario(1, K=2, dt=0.05), planner="stand_in", planner_options={"tol": 1e-4})
    assert res.planner == "stand_in" and calls == [1e-4, 1e-4]
    assert res.summary()["tracking_error_max"] < 0.1
    # a discrete-family method gets the class (n_e, N_e)
    seen = []

    def discrete(problem, n_e=5, N_e=5):
        seen.append((n_e, N_e))
        return optnav.solve(problem, method="exact", n_e=n_e, N_e=N_e)

    entry = Method(name="d_stand_in", family="discrete", solver=discrete, options=("n_e", "N_e"), summary="")
    monkeypatch.setitem(optnav.METHODS, "d_stand_in", entry)
    optnav.simulate(optnav.scenario(1, K=1, dt=0.05), planner="d_stand_in", n_e=3, N_e=4)
    assert seen == [(3, 4)]


def test_unknown_planner_lists_the_registered_methods():
    with pytest.raises(optnav.InvalidParameterError, match="planner") as info:
        optnav.simulate(optnav.scenario(1, K=1), planner="magic")
    for name in optnav.METHODS:
        assert repr(name) in str(info.value)


def test_noise_realisation_does_not_depend_on_dt():
    # zero-order-hold noise (noise_period = 1 s), open loop: the same disturbance at any step
    kw = {"K": 2, "noise_period": 1.0, "closed_loop": None}
    a = optnav.simulate(optnav.scenario(2, dt=0.01, **kw), seed=5).to_frame()
    b = optnav.simulate(optnav.scenario(2, dt=0.02, **kw), seed=5).to_frame()
    c = optnav.simulate(optnav.scenario(2, dt=0.01, **kw), seed=6).to_frame()
    assert np.max(np.abs(a["d"] - b["d"])) < 0.1
    assert np.max(np.abs(a["d"] - c["d"])) > 1.0


# -- bad input --------------------------------------------------------------------------------
SIMULATION_ROWS: list[Row] = [
    ("scenario 0", lambda: optnav.scenario(0), _IPE, "scenario"),
    ("scenario 4", lambda: optnav.scenario(4), _IPE, "scenario"),
    ("scenario float", lambda: optnav.scenario(1.5), _IPE, "scenario"),
    ("scenario unknown override", lambda: optnav.scenario(1, colour=1), _IPE, "colour"),
    ("scenario dt zero", lambda: optnav.scenario(1, dt=0.0), _IPE, "dt"),
    ("scenario dt nan", lambda: optnav.scenario(1, dt=NAN), _IPE, "dt"),
    ("scenario K zero", lambda: optnav.scenario(1, K=0), _IPE, "K"),
    ("scenario K float", lambda: optnav.scenario(1, K=2.5), _IPE, "K"),
    ("scenario N zero", lambda: optnav.scenario(1, N=0), _IPE, "N"),
    ("scenario D1 >= D2", lambda: optnav.scenario(1, D1=200.0), _IPE, "D1"),
    ("simulate not a config", lambda: optnav.simulate({"k": 1}), _IPE, "config"),
    (
        "simulate seed negative",
        lambda: optnav.simulate(optnav.scenario(1), seed=-1),
        _IPE,
        "seed",
    ),
    (
        "simulate seed float",
        lambda: optnav.simulate(optnav.scenario(1), seed=1.5),
        _IPE,
        "seed",
    ),
    (
        "simulate planner unknown",
        lambda: optnav.simulate(optnav.scenario(1, K=1), planner="magic"),
        _IPE,
        "planner",
    ),
    ("FixedEps nan", lambda: optnav.FixedEps(NAN), _IPE, "eps"),
    ("FixedEps zero", lambda: optnav.FixedEps(0.0), _IPE, "eps"),
    ("FractionEps > 1", lambda: optnav.FractionEps(1.5), _IPE, "fraction"),
    ("MissionBudget negative", lambda: optnav.MissionBudget(-1.0), _IPE, "total"),
    (
        "scenario absurd steps",
        lambda: optnav.simulate(optnav.scenario(1, dt=1e-12), seed=0),
        ProblemTooLargeError,
        "",
    ),
]


@pytest.mark.parametrize("call, exc, match", [pytest.param(*r[1:], id=r[0]) for r in SIMULATION_ROWS])
def test_bad_simulation_values_raise_typed_errors(call, exc, match):
    assert_typed_error(call, exc, match)


def _fail_rename(monkeypatch):
    def boom(src, dst):
        raise OSError("simulated crash during rename")

    monkeypatch.setattr(optnav.io.os, "replace", boom)


def test_simulation_csv_is_atomic(tmp_path, monkeypatch):
    result = optnav.simulate(optnav.scenario(1, K=1), seed=0)
    _fail_rename(monkeypatch)
    with pytest.raises(OSError, match="simulated crash"):
        result.to_csv(tmp_path / "timeseries.csv")
    assert os.listdir(tmp_path) == []


# -- the closed loop (issue 11) ---------------------------------------------------------------
def test_closed_loop_keeps_d1_and_budget_under_noise():
    # short runs, few seeds: the 1000-seed validation lives in benchmarks/closed_loop.py
    for k in (2, 3):
        for seed in (1, 2):
            s = optnav.simulate(optnav.scenario(k, K=2), seed=seed).summary()
            assert s["min_distance"] >= 10.0
            assert s["windows_over_eps"] == 0
            assert s["nl2_ahead"]


def test_open_loop_and_held_noise_remain_available():
    cfg = optnav.scenario(2, K=1, noise_period=1.0, closed_loop=None)
    assert cfg.noise_hold == 1.0 and cfg.closed_loop is None
    s = optnav.simulate(cfg, seed=3).summary()
    assert s["replans"] == 0 and s["d_safe"] == 10.0
    assert optnav.scenario(2).noise_period is None and optnav.scenario(2).closed_loop is not None


def test_closed_loop_with_estimation_runs():
    from optnav.simulation.feedback import ClosedLoopConfig

    cfg = optnav.scenario(3, K=1, closed_loop=ClosedLoopConfig(estimation=True))
    s = optnav.simulate(cfg, seed=4).summary()
    assert s["finite"] and s["estimator_updates"] >= 0 and s["min_distance"] > 0


@pytest.mark.parametrize(
    "k, period, seed",
    [(1, None, 5), (3, None, 5), (3, 1.0, 5), (2, 1.0, 0)],
)
def test_compiled_loops_match_python_loops(monkeypatch: pytest.MonkeyPatch, k: int, period: float | None,
                                           seed: int) -> None:
    """The compiled Euler loops (steer and the closed loop's window) give the scalar Python loops'
    outputs up to floating-point rounding (docs/simulation.md, section 10)."""
    from optnav.simulation import _kernels
    from optnav.simulation.feedback import ClosedLoopConfig

    cfg = optnav.scenario(k, noise_period=period).replace(K=2, closed_loop=ClosedLoopConfig())
    monkeypatch.setattr(_kernels, "PYTHON_LOOP", True)
    ref = optnav.simulate(cfg, seed)
    monkeypatch.setattr(_kernels, "PYTHON_LOOP", False)
    fast = optnav.simulate(cfg, seed)
    for col in ("d", "x_usv", "y_usv", "theta_usv", "v_usv", "v_cmd", "x_auv", "d_nl1"):
        np.testing.assert_allclose(fast.columns[col], ref.columns[col], rtol=0, atol=1e-9, err_msg=col)
    np.testing.assert_allclose(fast.traces["d"], ref.traces["d"], rtol=0, atol=1e-9)
    s_ref, s_fast = ref.summary(), fast.summary()
    for key in ("messages_expected_nl1_nl2", "messages_expected_nl1", "min_distance", "time_saturated"):
        assert s_fast[key] == pytest.approx(s_ref[key], rel=1e-9, abs=1e-12), key
    assert s_fast["replans"] == s_ref["replans"]
    assert s_fast["replan_solves"] == s_ref["replan_solves"]
    for w_ref, w_fast in zip(s_ref["windows"], s_fast["windows"], strict=True):
        assert w_fast["risk_realised"] == pytest.approx(w_ref["risk_realised"], rel=1e-9)
        assert w_fast["risk_measured"] == pytest.approx(w_ref["risk_measured"], rel=1e-9)
        assert w_fast["barrier_seconds"] == pytest.approx(w_ref["barrier_seconds"], abs=0.5)


def test_open_loop_compiled_steer_is_bitwise_python(monkeypatch: pytest.MonkeyPatch) -> None:
    """Scenario I's open loop (the pinned regression run) gives the same bits with both loops."""
    from optnav.simulation import _kernels

    cfg = optnav.scenario(1).replace(K=2, closed_loop=None)
    monkeypatch.setattr(_kernels, "PYTHON_LOOP", False)
    fast = optnav.simulate(cfg, 0)
    monkeypatch.setattr(_kernels, "PYTHON_LOOP", True)
    ref = optnav.simulate(cfg, 0)
    for col in COLUMNS:
        np.testing.assert_array_equal(fast.columns[col], ref.columns[col], err_msg=col)


def test_closed_loop_benchmark_rows_and_readme_block(tmp_path: os.PathLike[str]) -> None:
    """benchmarks/closed_loop: a row compares messages on the seeds both loops ran, and the README
    block shows the numbers of the written table (docs/simulation.md, section 11)."""
    from pathlib import Path

    from benchmarks import write_rows
    from benchmarks.closed_loop import _row, readme_block

    def frame(seeds: list[int], msgs: list[float], min_d: list[float]) -> pd.DataFrame:
        m = len(seeds)
        return pd.DataFrame({
            "seed": seeds, "messages_expected_nl1_nl2": msgs, "messages_expected_nl1": [9.0] * m,
            "min_distance": min_d, "windows_over_eps": [0] * m, "risk_ratio_max": [0.9] * m,
            "nl2_ahead": [True] * (m - 1) + [False], "d_safe": [10.5] * m, "rho_max": [3.0] * m,
            "time_saturated": [0.0] * m, "replan_solves": [2] * m, "seconds": [0.2] * m,
            "cpu_seconds": [0.1] * m, "messages_tube_bound": [8.0] + [10.0] * (m - 1),
            "min_distance_nl1": [9.5] + [20.0] * (m - 1), "risk_realised_total": [25.0] * m,
        })

    closed = frame([1, 2, 3, 4], [20.0, 22.0, 30.0, 30.0], [10.4, 10.6, 11.0, 12.0])
    open_ = frame([1, 2], [20.0, 20.0], [9.0, 10.5])
    row = _row("scenario 2, noise step", closed, open_, 12.0)
    assert row["messages_mean"] == pytest.approx(25.5)
    assert row["messages_common_mean"] == pytest.approx(21.0)  # seeds 1 and 2 only
    assert row["messages_at_least_open"] is True
    assert row["open_runs"] == 2 and row["open_runs_below_D1"] == 1
    assert row["runs_nl2_not_ahead"] == 1 and row["safe"] is True
    # NL1 (9.0) above the tube's bound in seed 1 only (8.0), which is ahead: 1 and 0
    assert row["runs_nl1_above_tube_bound"] == 1 and row["runs_nl2_not_ahead_nl1_above_tube_bound"] == 0
    assert row["runs_nl1_below_D1"] == 1 and row["risk_total_mean"] == pytest.approx(25.0)
    assert row["deepest_dip_below_d_safe"] == pytest.approx(0.1)  # 10.5 - 10.4
    out = Path(tmp_path)
    write_rows(out / "closed_loop", "closed_loop", [row], meta={"seed_start": 100000, "runs": 4})
    block = readme_block(out)
    assert "seeds 100000-100003" in block
    assert "| 21.00 / 20.00 (+5.0 %, 2 seeds) | 25.00 / 25.00 | 1/2 | 9.00 | 1 (0) |" in block
    assert "| 0.20 | 0.100 | 12 |" in block


def test_default_budget_follows_the_loop() -> None:
    """``eps_policy=None`` (the default): the paper's fraction rule for the open loop, the mission
    budget of the paper's total for the closed loop; ``replace`` re-picks it when the loop
    changes, and an explicit policy is kept."""
    from optnav.simulation.budget import PAPER_MISSION_RISK
    from optnav.simulation.feedback import ClosedLoopConfig

    mission, fraction = optnav.MissionBudget(PAPER_MISSION_RISK), optnav.FractionEps(0.5)
    assert optnav.scenario(1).eps_policy == fraction
    for k in (2, 3):
        closed = optnav.scenario(k)
        assert closed.eps_policy == mission
        assert optnav.scenario(k, closed_loop=None).eps_policy == fraction
        assert closed.replace(closed_loop=None).eps_policy == fraction
        assert closed.replace(closed_loop=None).replace(closed_loop=ClosedLoopConfig()).eps_policy == mission
        assert closed.replace(K=4).eps_policy.total == pytest.approx(0.4 * PAPER_MISSION_RISK)
        kept = optnav.scenario(k, eps_policy="fraction:0.3")
        assert kept.replace(closed_loop=None).eps_policy == optnav.FractionEps(0.3)
        assert kept.replace(K=3).eps_policy == optnav.FractionEps(0.3)
    assert optnav.scenario(1, closed_loop=ClosedLoopConfig()).eps_policy == mission
    assert optnav.scenario(1).replace(closed_loop=ClosedLoopConfig()).eps_policy == mission
