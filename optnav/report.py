"""Reproduction of the paper's section 5: all three scenarios, the figures, and a Markdown report.

:func:`reproduce` runs Scenarios I-III, the speed-feasible planning comparison (a cross-track
offset that makes the plain NL2 saturate) and the acceleration-limited tracking comparison,
writes every output with :func:`write_outputs` and a ``report.md`` that puts the measured
numbers next to the paper's claims.
"""

from __future__ import annotations

import dataclasses
import itertools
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
    from optnav import __version__

    summary = {"optnav_version": __version__, **result.summary()}
    summary["config"] = _plain(result.config.to_dict())  # the run's inputs, every field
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
    seeds: int = 100,
    open_seeds: int = 30,
    workers: int = 2,
    progress: Callable[[str], None] | None = None,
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
    seeds : int, default 100
        Monte Carlo seeds per noisy scenario over which every claim is judged for the closed
        loop (the default system; 0 = the single seed only).
    open_seeds : int, default 30
        Seeds of the paper's open loop in the same Monte Carlo (the first ``open_seeds`` of the
        same seeds; fewer by default to keep ``optnav reproduce`` near 2-3 minutes on 2 cores).
    workers : int, default 2
        Processes for the Monte Carlo runs.
    progress : callable, optional
        Called with one line of text as each stage starts (the CLI prints it to stderr).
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

    say = progress or (lambda _msg: None)
    say(f"running Scenarios I-III (seed {seed})")
    runs = _paper_runs(run, overrides)
    if extensions:
        say("running the extensions (offset start, tracking, rate bound, open loop, held noise)")
        runs.update(_extension_runs(run, overrides))
    summaries: dict[str, Any] = {}
    for name, res in runs.items():
        say(f"writing {name}")
        write_outputs(res, out / name, figures=figures and _has_figures(name))
        summaries[name] = res.summary()
    if figures and extensions:
        from optnav.plotting.simulation import plot_compare, save_figure

        for k in (2, 3):
            say(f"writing compare_scenario{k}.png")
            fig = plot_compare(runs[f"scenario{k}"], runs[f"scenario{k}_open_loop"])
            save_figure(fig, out / f"compare_scenario{k}.png")
    mc = monte_carlo(seeds, planner, workers, say, overrides, open_seeds) if seeds > 0 else {}
    seconds = time.perf_counter() - start
    text = _report_text(runs, summaries, seconds, figures, mc)
    with atomic_write(out / "report.md") as fh:
        fh.write(text)
    from optnav import __version__

    write_json(out / "summaries.json", {"optnav_version": __version__, "seconds": seconds,
                                        "seed": seed, "runs": summaries})
    return summaries


Runner = Callable[[ScenarioConfig], SimulationResult]

#: First seed of the report's Monte Carlo (seeds SEED0 .. SEED0 + seeds - 1).
SEED0 = 1000


def _has_figures(name: str) -> bool:
    """Whether run ``name`` gets figures (every one of them is referenced in report.md)."""
    return name in FIGURE_RUNS


def _mc_one(args: tuple[int, bool, int, str, dict[str, Any]]) -> dict[str, Any]:
    """One Monte Carlo run: the scalars the claims are judged on."""
    k, closed, seed, planner, overrides = args
    cfg = scenario(k, **overrides)
    if not closed:
        cfg = cfg.replace(closed_loop=None)
    r = simulate(cfg, seed, planner=planner).summary()
    w = r["windows"]
    ends = [x["d0"] for x in w[1:]] + [r["d_end"]]
    starts = [x["d0"] for x in w]
    floor = r["d_safe"] if r.get("d_safe") is not None else cfg.D1  # the planning floor (D_safe)
    decreasing = all(b < a or b <= floor + 1.0 for a, b in zip(starts, ends, strict=True))
    return {
        "min_d": r["min_distance"], "ahead": r["nl2_ahead"], "risk": r["risk_ratio_max"],
        "rate": r["max_abs_rate"], "rate_1s": r["max_abs_rate_1s"], "decreasing": decreasing,
        "msgs": r["messages_expected_nl1_nl2"], "msgs1": r["messages_expected_nl1"],
        "sat": r["time_saturated"], "over": r["windows_over_eps"], "seconds": r["seconds"],
    }


def monte_carlo(
    seeds: int,
    planner: str,
    workers: int,
    say: Callable[[str], None],
    overrides: dict[str, Any],
    open_seeds: int | None = None,
) -> dict[str, list[dict[str, Any]]]:
    """Scenarios II and III, closed loop over ``seeds`` seeds and open loop over ``open_seeds``.

    Runs in ``workers`` processes; ``open_seeds=None`` runs the open loop on all ``seeds``.

    Returns
    -------
    dict
        ``"<k>_closed"`` / ``"<k>_open"`` -> one dict of scalars per run (see :func:`_mc_one`).
    """
    from concurrent.futures import ProcessPoolExecutor

    out: dict[str, list[dict[str, Any]]] = {}
    with ProcessPoolExecutor(max_workers=max(1, workers)) as pool:
        for k in (2, 3):
            for closed in (True, False):
                key = f"{k}_{'closed' if closed else 'open'}"
                n = seeds if closed or open_seeds is None else min(seeds, open_seeds)
                if n <= 0:
                    continue
                say(f"Monte Carlo {key}: {n} seeds")
                jobs = [(k, closed, SEED0 + i, planner, overrides) for i in range(n)]
                out[key] = list(pool.map(_mc_one, jobs, chunksize=5))
    return out


def _mc_section(mc: dict[str, list[dict[str, Any]]], cfg: ScenarioConfig) -> list[str]:
    """Every claim judged over the Monte Carlo runs: fraction that holds and worst case."""
    if not mc:
        return []
    n = max(len(v) for v in mc.values())
    lines = [
        "",
        f"## The claims over {n} seeds per noisy scenario (seeds {SEED0}..{SEED0 + n - 1})",
        "",
        "Strict criteria: d >= D1 at every integrator step; abs(dd/dt) <= h with no tolerance (at the",
        "integrator step, and over the sampling interval of 1 s); the separation decreases in every",
        "window (or is within 1 m of the planning floor D_safe); every window's realised risk, from",
        "the true distance, within its eps. `closed` is optnav's closed loop (the default), `open`",
        "the paper's open-loop law (on the first seeds of the same list, `--open-seeds`). Noise drawn",
        "at every step (the default).",
        "",
        "| scenario | loop | runs | d >= D1 | worst min d (m) | NL1+NL2 > NL1 | risk <= eps in every window "
        "| windows over eps | worst risk/eps | abs(dd/dt) <= h (step / 1 s) | worst (1 s) "
        "| separation decreases | mean messages | median s/run |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key, rows in mc.items():
        k, loop = key.split("_")
        m = len(rows)

        def count(flags: list[bool], m: int = m) -> str:
            return f"{sum(flags)}/{m}"

        secs = sorted(r["seconds"] for r in rows)
        lines.append(
            f"| {k} | {loop} | {m} | {count([r['min_d'] >= cfg.D1 for r in rows])} | "
            f"{_f(min(r['min_d'] for r in rows), 2)} | {count([bool(r['ahead']) for r in rows])} | "
            f"{count([r['risk'] <= 1.0 for r in rows])} | {sum(r['over'] for r in rows)} | "
            f"{_f(max(r['risk'] for r in rows), 3)} | "
            f"{count([r['rate'] <= cfg.h for r in rows])} / {count([r['rate_1s'] <= cfg.h for r in rows])} | "
            f"{_f(max(r['rate_1s'] for r in rows), 2)} | {count([bool(r['decreasing']) for r in rows])} | "
            f"{_f(sum(r['msgs'] for r in rows) / m, 2)} | {_f(secs[m // 2], 2)} |"
        )
    lines += ["", *_mc_common_seeds(mc), ""]
    return lines


def _mc_common_seeds(mc: dict[str, list[dict[str, Any]]]) -> list[str]:
    """Closed against open loop on the seeds both ran: messages, and the price of safety."""
    out = []
    for k in (2, 3):
        closed, open_ = mc.get(f"{k}_closed", []), mc.get(f"{k}_open", [])
        m = min(len(closed), len(open_))
        if m == 0:
            continue
        mc_, mo = (sum(r["msgs"] for r in x[:m]) / m for x in (closed, open_))
        below = sum(r["min_d"] < 10.0 for r in open_[:m])
        out.append(
            f"Scenario {k}, the same {m} seeds: closed loop {mc_:.2f} expected messages against the open "
            f"loop's {mo:.2f} ({100 * (mc_ / mo - 1):+.1f} %), which breaks D1 in {below}/{m} of these runs: "
            "the closed loop trades those messages for the margin D_safe - D1 and the risk reserve."
        )
    return out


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
        runs[f"scenario{k}_open_loop"] = run(
            base.replace(closed_loop=None, name=f"{base.name}, paper's open loop")
        )
        runs[f"scenario{k}_noise_held"] = run(
            base.replace(noise_period=1.0, name=f"{base.name}, noise held 1 s")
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


def _report_text(
    runs: dict[str, SimulationResult], s: dict[str, Any], seconds: float, figures: bool,
    mc: dict[str, list[dict[str, Any]]] | None = None,
) -> str:
    """The whole of ``report.md``: one function per section."""
    cfg = runs["scenario1"].config
    lines = _header(runs["scenario1"], seconds)
    lines += _claims_table(s, cfg)
    lines += _mc_section(mc or {}, cfg)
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
        f"Planner `{first.planner}` (n_e, N_e) as requested; Scenario I's eps policy "
        f"`{cfg.eps_policy.to_dict()}` (the closed loops of II and III: a mission budget of the "
        "paper's total risk, docs/simulation.md sections 6 and 11); "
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
    lines += [_d1_row(k, s[key], cfg) for k, key in PAPER_SCENARIOS]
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
    d0s = [w["d0"] for w in r["windows"]] + [r["d_end"]]
    floor = r["d_safe"] if r.get("d_safe") is not None else 10.0
    ok = all(b < a or b <= floor + 1.0 for a, b in itertools.pairwise(d0s))
    return (
        f"| separation decreases in every window (or stays within 1 m of the floor D_safe = {floor:.2f} m) "
        f"(Figs. 5, 9, 18) | {k} | "
        f"d at window starts: {', '.join(_f(x, 1) for x in d0s[:-1])}; end {_f(r['d_end'], 1)} m "
        f"| {_ok(ok)} |"
    )


def _bound_rows(r1: dict[str, Any], cfg: ScenarioConfig) -> list[str]:
    """Scenario I: the distance and rate bounds (eqs. 4, 6) and the tracking of D (eq. 20)."""
    return [
        f"| d >= D1 and abs(dd/dt) <= h (eqs. 4, 6) | 1 | "
        f"min d {_f(r1['min_distance'])} m (D1 = {cfg.D1:g}), "
        f"max abs(dd/dt) {_f(r1['max_abs_rate'], 4)} m/s (h = {cfg.h:g}) | "
        f"{_ok(r1['min_distance'] >= cfg.D1 and r1['max_abs_rate'] <= cfg.h)} |",
        f"| d follows D (eq. 20) | 1 | max abs(d - D) {_f(r1['tracking_error_max'], 4)} m, "
        f"RMS {_f(r1['tracking_error_rms'], 4)} m | {_ok(r1['tracking_error_max'] < 0.1)} |",
    ]


def _d1_row(k: int, r: dict[str, Any], cfg: ScenarioConfig) -> str:
    return (
        f"| d >= D1 (eq. 4), this seed | {k} | min d {_f(r['min_distance'], 2)} m (D1 = {cfg.D1:g}, "
        f"barrier at {_f(r['d_safe'], 2)} m) | {_ok(r['min_distance'] >= cfg.D1)} |"
    )


def _stability_row(k: int, r: dict[str, Any], cfg: ScenarioConfig) -> str:
    stable = r["finite"] and r["max_distance"] < 10 * cfg.D2 and r["min_distance"] >= cfg.D1
    return (
        f"| system stable under noise | {k} | finite: {r['finite']}, d in [{_f(r['min_distance'], 1)}, "
        f"{_f(r['max_distance'], 1)}] m, depth in [{_f(r['depth_min'], 2)}, {_f(r['depth_max'], 2)}] m, "
        f"NL2 speed saturated {_f(r['time_saturated'], 1)} s | {_ok(stable)} |"
    )


def _noise_note(s: dict[str, Any], cfg: ScenarioConfig) -> list[str]:
    """What the closed loop does under noise, and what the paper's open loop does."""
    o2, o3 = s.get("scenario2_open_loop"), s.get("scenario3_open_loop")
    lines = [
        "",
        "Scenarios II and III run optnav's closed loop (replanning, LOS guidance, barrier filter at",
        "D_safe = D1 + tube margin, docs/simulation.md): minimum distance "
        f"{_f(s['scenario2']['min_distance'], 2)} m (II) and {_f(s['scenario3']['min_distance'], 2)} m (III)"
        f" against D1 = {cfg.D1:g} m.",
    ]
    if o2 is not None and o3 is not None:
        lines.append(
            f"The paper's open loop on the same seed: {_f(o2['min_distance'], 2)} m (II), "
            f"{_f(o3['min_distance'], 2)} m (III)."
        )
    return [*lines, ""]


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
        "driven abeam, where eq. (15) saturates; with the rate bound of optnav.navigation.ratebound (from "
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
        "docs/simulation.md section 5: optnav draws a new N(0, variance) sample at every integrator",
        "step (the default); holding each sample for 1 s (the paper's sampling interval) gives the",
        f"same variances a diffusion {1.0 / config.dt:g} times larger. Closed loop, seed as above:",
        "",
        "| scenario | noise | NL2 saturated (s) | RMS abs(d - D) (m) | min d (m) "
        "| messages NL1+NL2 / NL1 |",
        "|---|---|---|---|---|---|",
    ]
    for k in (2, 3):
        for key, label in (
            (f"scenario{k}", "every step (default)"),
            (f"scenario{k}_noise_held", "held 1 s"),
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
    "eps": "eps per window, realised risk against eps",
    "messages": "cumulative messages, NL1 vs NL1+NL2",
    "trajectories": "3-D trajectories",
}


#: The runs whose figures are written (and all referenced below).
FIGURE_RUNS = ("scenario1", "scenario2", "scenario3", "scenario2_open_loop", "scenario3_open_loop",
               "offset_plain", "offset_speed_feasible")


def _figures_section(runs: dict[str, SimulationResult]) -> list[str]:
    """Links to every figure written: the paper's scenarios, the open loop, the offset comparison."""
    lines = ["## Figures", ""]
    if "scenario2_open_loop" in runs:
        lines += ["### Closed loop against the paper's open loop (same seed)", ""]
        lines += [f"![Scenario {k}: closed against open loop](compare_scenario{k}.png)" for k in (2, 3)]
        lines.append("")
    for key in FIGURE_RUNS:
        if key not in runs:
            continue
        lines += [f"### {runs[key].config.name}", ""]
        for stem, label in FIGURE_CAPTIONS.items():
            lines.append(f"![{runs[key].config.name}: {label}]({key}/{stem}.png)")
        lines.append("")
    return lines
