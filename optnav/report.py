"""Reproduction of the paper's section 5: all three scenarios, the figures, and a Markdown report.

:func:`reproduce` runs Scenarios I-III, the speed-feasible planning comparison (a cross-track
offset that makes the plain NL2 saturate) and the acceleration-limited tracking comparison,
writes every output with :func:`write_outputs` and a ``report.md`` that puts the measured
numbers next to the paper's claims.
"""

from __future__ import annotations

import dataclasses
import math
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from optnav.io import atomic_write, write_json
from optnav.navigation.tracking import TrackingConfig
from optnav.simulation.closed_loop import SimulationResult, simulate
from optnav.simulation.scenarios import ScenarioConfig, scenario

__all__ = ["offset_position", "reproduce", "write_outputs"]

#: Cross-track offset (m) of the USV's start in the speed-feasibility comparison.
DEMO_OFFSET = 15.0


def write_outputs(
    result: SimulationResult, out_dir: str | os.PathLike[str], *, figures: bool = True
) -> dict[str, Path]:
    """Write ``timeseries.csv``, ``summary.json`` and (optionally) every figure into ``out_dir``.

    Returns
    -------
    dict of str to Path
        What was written (``"timeseries"``, ``"summary"``, and one entry per figure).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = {"timeseries": out / "timeseries.csv", "summary": out / "summary.json"}
    result.to_csv(written["timeseries"])
    summary = result.summary()
    summary["config"] = _plain(result.config.to_dict())
    write_json(written["summary"], summary)
    if figures:
        from optnav.plotting.simulation import plot_all

        written.update(plot_all(result, out))
    return written


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, (int, str, bool)) or x is None:
        return x
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return _plain(dataclasses.asdict(x))
    return repr(x)


def offset_position(k: int = 1, offset: float = DEMO_OFFSET) -> tuple[float, float, float]:
    """The scenario's USV start moved ``offset`` metres to the left of the track ``theta0``."""
    cfg = scenario(k)
    th = math.radians(cfg.theta0_deg)
    x, y, z = cfg.usv_position
    return (x - offset * math.sin(th), y + offset * math.cos(th), z)


def _f(x: Any, nd: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    if isinstance(x, float):
        return f"{x:.{nd}f}"
    return str(x)


def _ok(flag: bool) -> str:
    return "yes" if flag else "**no**"


def reproduce(
    out_dir: str | os.PathLike[str],
    *,
    seed: int = 0,
    planner: str = "exact",
    n_e: int = 5,
    N_e: int = 5,
    figures: bool = True,
    extensions: bool = True,
    **overrides: Any,
) -> dict[str, Any]:
    """Run Scenarios I-III (and the extensions) and write ``out_dir/report.md`` with the figures.

    Parameters
    ----------
    out_dir : path
        Output folder; one sub-folder per run (``scenario1``, ...).
    seed : int, default 0
    planner, n_e, N_e
        As in :func:`optnav.simulate`.
    figures : bool, default True
        Write the PNGs.
    extensions : bool, default True
        Also run the speed-feasible planning and acceleration-limited tracking comparisons.
    **overrides
        Fields applied to every scenario (e.g. ``dt=0.05``, ``K=2`` for a quick run).

    Returns
    -------
    dict
        The summaries of every run, keyed by sub-folder name.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()

    def run(config: ScenarioConfig) -> SimulationResult:
        return simulate(config, seed, planner=planner, n_e=n_e, N_e=N_e)

    runs = _paper_runs(run, overrides)
    if extensions:
        runs.update(_extension_runs(run, overrides))
    summaries: dict[str, Any] = {}
    for name, res in runs.items():
        write_outputs(res, out / name, figures=figures and (name.startswith("scenario") or "offset" in name))
        summaries[name] = res.summary()
    seconds = time.perf_counter() - start
    text = _report_text(runs, summaries, seconds, figures)
    with atomic_write(out / "report.md") as fh:
        fh.write(text)
    write_json(out / "summaries.json", {"seconds": seconds, "runs": summaries})
    return summaries


Runner = Callable[[ScenarioConfig], SimulationResult]


def _paper_runs(run: Runner, overrides: dict[str, Any]) -> dict[str, SimulationResult]:
    """Scenarios I-III of the paper, keyed ``scenario1`` ... ``scenario3``."""
    return {f"scenario{k}": run(scenario(k, **overrides)) for k in (1, 2, 3)}


def _extension_runs(run: Runner, overrides: dict[str, Any]) -> dict[str, SimulationResult]:
    """The comparisons beyond the paper: offset start with and without the rate bound,
    acceleration-limited tracking, Scenario III with the rate bound, per-step noise."""
    pos = offset_position(1)
    runs = {
        "offset_plain": run(
            scenario(1, usv_position=pos, name="Scenario I, offset start, plain NL2", **overrides)
        ),
        "offset_speed_feasible": run(
            scenario(1, usv_position=pos, speed_feasible=True,
                     name="Scenario I, offset start, rate bound", **overrides)
        ),
    }
    tr = TrackingConfig()
    runs["tracking"] = run(
        scenario(1, tracking=tr, name=f"Scenario I, tracking a_max={tr.a_max:g}", **overrides)
    )
    free = TrackingConfig(enforce_limits=False)
    runs["tracking_free"] = run(
        scenario(1, tracking=free, name=f"Scenario I, tracking a_max={free.a_max:g}, no limits", **overrides)
    )
    runs["scenario3_speed_feasible"] = run(
        scenario(3, speed_feasible=True, rate_margin=0.3, name="Scenario III, rate bound", **overrides)
    )
    for k in (2, 3):
        base = scenario(k, **overrides)
        runs[f"scenario{k}_noise_per_step"] = run(
            base.replace(noise_period=base.dt, name=f"{base.name}, noise drawn every step")
        )
    return runs


def _tracking_row(name: str, r: dict[str, Any]) -> str:
    cells = [
        _f(r["tracking_error_max"], 4),
        _f(r["tracking_error_rms"], 4),
        _f(r["messages_expected_nl1_nl2"], 3),
        _f(r["min_distance"], 2),
        _f(r["max_abs_rate"], 3),
    ]
    return f"| {name} | " + " | ".join(cells) + " |"


def _report_text(runs: dict[str, SimulationResult], s: dict[str, Any], seconds: float, figures: bool) -> str:
    """The whole of ``report.md``: one function per section."""
    cfg = runs["scenario1"].config
    lines = _header(runs["scenario1"], seconds)
    lines += _claims_table(s, cfg)
    lines += _noise_note(s, cfg)
    lines += _scenario1_numbers(s["scenario1"], cfg)
    if "offset_plain" in s:
        lines += _speed_feasible_section(s)
        lines += _noise_variance_section(runs, s)
        lines += _tracking_section(runs, s)
    if figures:
        lines += _figures_section(runs)
    return "\n".join(lines) + "\n"


PAPER_SCENARIOS = ((1, "scenario1"), (2, "scenario2"), (3, "scenario3"))


def _header(first: SimulationResult, seconds: float) -> list[str]:
    """Title, the run's settings and the machine."""
    cfg = first.config
    return [
        "# optnav: reproduction of Savkin, Verma and Anstee (Drones 2022), section 5",
        "",
        f"Planner `{first.planner}` (n_e, N_e) as requested, eps policy `{cfg.eps_policy.to_dict()}`, "
        f"integrator step dt = {cfg.dt:g} s, seed {first.seed}, {cfg.K} windows of T = {cfg.T:g} s after "
        f"t0 = {cfg.t0:g} s. Total wall time {seconds:.1f} s on {platform.machine()} "
        f"(Python {platform.python_version()}). Parameter readings and modelling choices: "
        "docs/simulation.md.",
        "",
    ]


def _claims_table(s: dict[str, Any], cfg: ScenarioConfig) -> list[str]:
    """The paper's claims next to the measured numbers, one row per claim and scenario."""
    lines = [
        "## The paper's claims next to the measured numbers",
        "",
        "| claim (paper) | scenario | measured | holds |",
        "|---|---|---|---|",
    ]
    lines += [_heading_row(k, s[key]) for k, key in PAPER_SCENARIOS]
    lines += [_messages_row(k, s[key]) for k, key in PAPER_SCENARIOS]
    lines += [_separation_row(k, s[key]) for k, key in PAPER_SCENARIOS]
    lines += _bound_rows(s["scenario1"], cfg)
    lines += [_stability_row(k, s[key], cfg) for k, key in PAPER_SCENARIOS[1:]]
    return lines


def _heading_row(k: int, r: dict[str, Any]) -> str:
    ha, hu = r["heading_settle_auv"], r["heading_settle_usv"]
    return (
        f"| both headings reach theta0 within 20 s (Figs. 1-2) | {k} | "
        f"AUV {_f(ha, 1)} s, USV {_f(hu, 1)} s "
        f"(first time within 1 deg; max error after t0: AUV {_f(r['heading_error_max_auv'], 2)}, "
        f"USV {_f(r['heading_error_max_usv'], 2)} deg) | {_ok(ha <= 20 and hu <= 20)} |"
    )


def _messages_row(k: int, r: dict[str, Any]) -> str:
    return (
        f"| NL1+NL2 receives more than NL1 (Figs. 7, 16, 21) | {k} | expected "
        f"{_f(r['messages_expected_nl1_nl2'], 2)} vs {_f(r['messages_expected_nl1'], 2)}; realised "
        f"{r['messages_received_nl1_nl2']} vs {r['messages_received_nl1']} | "
        f"{_ok(r['messages_expected_nl1_nl2'] > r['messages_expected_nl1'])} |"
    )


def _separation_row(k: int, r: dict[str, Any]) -> str:
    d0s = [w["d0"] for w in r["windows"]]
    return (
        f"| separation decreases over the windows (Figs. 5, 9, 18) | {k} | d at window starts: "
        f"{', '.join(_f(x, 1) for x in d0s)}; end {_f(r['d_end'], 1)} m | {_ok(r['d_end'] < d0s[0])} |"
    )


def _bound_rows(r1: dict[str, Any], cfg: ScenarioConfig) -> list[str]:
    """Scenario I: the distance and rate bounds (eqs. 4, 6) and the tracking of D (eq. 20)."""
    return [
        f"| d >= D1 and abs(dd/dt) <= h (eqs. 4, 6) | 1 | "
        f"min d {_f(r1['min_distance'])} m (D1 = {cfg.D1:g}), "
        f"max abs(dd/dt) {_f(r1['max_abs_rate'], 4)} m/s (h = {cfg.h:g}) | "
        f"{_ok(r1['min_distance'] >= cfg.D1 and r1['max_abs_rate'] <= cfg.h * 1.02)} |",
        f"| d follows D (eq. 20) | 1 | max abs(d - D) {_f(r1['tracking_error_max'], 4)} m, "
        f"RMS {_f(r1['tracking_error_rms'], 4)} m | {_ok(r1['tracking_error_max'] < 0.1)} |",
    ]


def _stability_row(k: int, r: dict[str, Any], cfg: ScenarioConfig) -> str:
    stable = r["finite"] and r["max_distance"] < 10 * cfg.D2
    return (
        f"| system stable under noise | {k} | finite: {r['finite']}, d in [{_f(r['min_distance'], 1)}, "
        f"{_f(r['max_distance'], 1)}] m, depth in [{_f(r['depth_min'], 2)}, {_f(r['depth_max'], 2)}] m, "
        f"NL2 speed saturated {_f(r['time_saturated'], 1)} s | {_ok(stable)} |"
    )


def _noise_note(s: dict[str, Any], cfg: ScenarioConfig) -> list[str]:
    """Why the collision bound is not guaranteed under noise."""
    return [
        "",
        "Under noise the collision bound is not guaranteed (the plan is open-loop within a window):",
        f"minimum distance {_f(s['scenario2']['min_distance'], 2)} m (II) and "
        f"{_f(s['scenario3']['min_distance'], 2)} m (III) against D1 = {cfg.D1:g} m. The cross-track offset",
        "performs a random walk that NL2 does not control, so the USV can come close to abeam, where",
        "eq. (15) demands unbounded speeds; the saturation times above measure it.",
        "",
    ]


def _scenario1_numbers(r1: dict[str, Any], cfg: ScenarioConfig) -> list[str]:
    """Scenario I's wall time, messages, tracking error, saturation and budgets."""
    return [
        "## Scenario I key numbers",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| simulation wall time (520 s, dt = {cfg.dt:g} s, both closed loops) | {_f(r1['seconds'], 2)} s |",
        f"| of which planning ({cfg.K} windows) | {_f(r1['planning_seconds'], 2)} s |",
        f"| expected messages NL1+NL2 / NL1 | {_f(r1['messages_expected_nl1_nl2'], 2)} / "
        f"{_f(r1['messages_expected_nl1'], 2)} (+{100 * r1['message_gain']:.0f} %) |",
        f"| tracking error max / RMS | {_f(r1['tracking_error_max'], 4)} / "
        f"{_f(r1['tracking_error_rms'], 4)} m |",
        f"| NL2 speed saturated | {_f(r1['time_saturated'], 2)} s |",
        "",
        "Per-window budget (eps policy): "
        + ", ".join(f"{_f(w['eps_used'], 3)}" for w in r1["windows"])
        + ".",
        "",
    ]


def _speed_feasible_section(s: dict[str, Any]) -> list[str]:
    """Offset start, plain NL2 against the rate bound; Scenario III with the rate bound."""
    a, b = s["offset_plain"], s["offset_speed_feasible"]
    lines = [
        "## Beyond the paper: speed-feasible planning",
        "",
        f"Scenario I with the USV starting {DEMO_OFFSET:g} m to the left of the track "
        "(cross-track offset "
        f"rho about {_f(a['windows'][0]['rho'], 1)} m at t0). Plain NL2 plans below rho and the USV is "
        "driven abeam, where eq. (15) saturates; with the rate bound of optnav.ratebound (from "
        "V_s^max, v and rho) every planned profile is realisable.",
        "",
        "| run | NL2 speed saturated (s) | max abs(d - D) (m) | RMS (m) | min d (m) "
        "| expected messages |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in (("plain NL2", a), ("with rate bound", b)):
        lines.append(
            f"| {name} | {_f(r['time_saturated'], 2)} | {_f(r['tracking_error_max'], 4)} | "
            f"{_f(r['tracking_error_rms'], 4)} | {_f(r['min_distance'], 2)} | "
            f"{_f(r['messages_expected_nl1_nl2'], 2)} |"
        )
    c3, c3b = s["scenario3"], s["scenario3_speed_feasible"]
    lines += [
        "",
        "Scenario III with the rate bound (speed margin 0.3 m/s): saturated "
        f"{_f(c3b['time_saturated'], 1)} s "
        f"(plain: {_f(c3['time_saturated'], 1)} s), expected messages "
        f"{_f(c3b['messages_expected_nl1_nl2'], 2)} (plain: {_f(c3['messages_expected_nl1_nl2'], 2)}), "
        f"min d {_f(c3b['min_distance'], 2)} m (plain: {_f(c3['min_distance'], 2)} m).",
        "",
    ]
    return lines


def _noise_variance_section(runs: dict[str, SimulationResult], s: dict[str, Any]) -> list[str]:
    """Scenarios II and III with the noise held 1 s (default) and drawn every step."""
    config = runs["scenario2"].config
    lines = [
        "## The two readings of the noise variance",
        "",
        "docs/simulation.md section 5: optnav holds each N(0, variance) sample for 1 s (the paper's",
        "sampling interval); drawing a new sample at every integrator step instead gives the same",
        f"variances a diffusion {config.noise_period / config.dt:g} "
        "times smaller. Seed as above:",
        "",
        "| scenario | noise | NL2 saturated (s) | RMS abs(d - D) (m) | min d (m) "
        "| messages NL1+NL2 / NL1 |",
        "|---|---|---|---|---|---|",
    ]
    for k in (2, 3):
        for key, label in (
            (f"scenario{k}", "held 1 s (default)"),
            (f"scenario{k}_noise_per_step", "every step"),
        ):
            r = s[key]
            lines.append(
                f"| {k} | {label} | {_f(r['time_saturated'], 1)} | {_f(r['tracking_error_rms'], 2)} | "
                f"{_f(r['min_distance'], 2)} | {_f(r['messages_expected_nl1_nl2'], 2)} / "
                f"{_f(r['messages_expected_nl1'], 2)} |"
            )
    lines.append("")
    return lines


def _tracking_section(runs: dict[str, SimulationResult], s: dict[str, Any]) -> list[str]:
    """Acceleration-limited tracking against NL2's speeds applied directly, and its QP cost."""
    t = s["tracking"]
    qp = t.get("tracking_qp", {})
    tc = runs["tracking"].config.tracking or TrackingConfig()
    return [
        "## Beyond the paper: acceleration-limited speed tracking",
        "",
        f"OSQP QP every {tc.tau:g} s over {tc.horizon} steps, a_max = {tc.a_max:g} m/s^2, "
        "warm-started. Scenario I:",
        "",
        "| run | max abs(d - D) (m) | RMS (m) | expected messages | min d (m) | max abs(dd/dt) (m/s) |",
        "|---|---|---|---|---|---|",
        _tracking_row("NL2 speeds applied directly", s["scenario1"]),
        _tracking_row("tracking, acceleration limit only", s["tracking_free"]),
        _tracking_row("tracking with the D1 and h limits (default)", t),
        "",
        f"Tracking-layer cost (default run): {qp.get('solves', 0)} QP solves "
        f"({qp.get('soft_solves', 0)} with the soft D1 rows), {_f(qp.get('mean_iterations'), 1)} OSQP "
        f"iterations each on average, {_f(qp.get('seconds'), 3)} s in total "
        f"({_f(1e6 * qp.get('seconds', 0.0) / max(1, qp.get('solves', 1)), 0)} us per step).",
        "",
    ]


#: Figure file stems and their captions.
FIGURE_CAPTIONS = {
    "headings": "headings of both vehicles",
    "speeds": "speeds",
    "e": "planned rate e(t)",
    "distance": "d(t) with D(t), D1, D2",
    "eps": "eps per window",
    "messages": "cumulative messages, NL1 vs NL1+NL2",
    "trajectories": "3-D trajectories",
}


def _figures_section(runs: dict[str, SimulationResult]) -> list[str]:
    """Links to every figure of the paper's scenarios and the offset comparison."""
    lines = ["## Figures", ""]
    for key in ("scenario1", "scenario2", "scenario3", "offset_plain", "offset_speed_feasible"):
        if key not in runs:
            continue
        lines += [f"### {runs[key].config.name}", ""]
        for stem, label in FIGURE_CAPTIONS.items():
            lines.append(f"![{runs[key].config.name}: {label}]({key}/{stem}.png)")
        lines.append("")
    return lines
