"""Long-T continuous benchmark: 1-second sampling, T = N, eps halfway.

The long-horizon family of the continuous benchmark: ``paper_problem(N=N, T=N)`` on several
geometries, with eps halfway between the risk of always retreating at the full rate and that
of always approaching (clamped at ``D1``). Methods: optnav's Lagrangian certificate
(``optnav-lagrange``), ``optnav.solve`` (``optnav-solve``) and CasADi + IPOPT on the same
N+1 reduction (``casadi-ipopt``), each in a fresh process. Writes
``continuous_longT.csv/.json/.md``, ``continuous_longT_ratios.csv/.json`` and
``continuous_longT_time.png`` into ``--out`` (default ``benchmarks/results/continuous``).

Usage: ``python -m benchmarks.continuous_longt [--quick] [--out DIR] [--sizes 100,1e6]
[--geometries paper,beyond-D2] [--methods optnav-switch] [--merge]`` (also run by
``python -m benchmarks.continuous --longt-only`` and at the end of ``--full``).
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks import markdown_table, write_rows
from benchmarks.continuous import (
    DEFAULT_OUT,
    TIME_LIMIT,
    _Box,
    _evaluate,
    _peak_rss_mib,
)
from optnav._types import FloatArray

#: Geometries of the long-T family: name -> changes to ``paper_problem`` (the models are
#: built in the worker). ``paper`` and ``beyond-D2`` reach ``D2`` (the optimum goes there
#: and comes back); the other two keep ``D2`` out of the optimum's reach.
LONGT_GEOMETRIES = ("paper", "beyond-D2", "exp-reception", "D2=1000")
LONGT_SIZES = [100, 1000, 10_000, 100_000, 1_000_000]
LONGT_QUICK_SIZES = [100]
LONGT_METHODS = ("optnav-lagrange", "optnav-switch", "optnav-switch-b5", "optnav-solve",
                 "casadi-ipopt")
#: ``switch_certify`` options per mode-class method: the default (``K = 8``, three move
#: buckets) and the earlier configuration (``K = 4``, five buckets) for comparison.
SWITCH_OPTIONS: dict[str, dict[str, int]] = {"optnav-switch": {},
                                             "optnav-switch-b5": {"K": 4, "buckets": 5}}
#: Largest N per method (full mode): optnav.solve's own route (band DP start, Newton, every
#: bound of the policy) is far slower than the Lagrangian certificate alone.
LONGT_LIMITS = {"optnav-lagrange": 100_000, "optnav-switch": 1_000_000,
                "optnav-switch-b5": 1_000_000, "optnav-solve": 1_000_000,
                "casadi-ipopt": 1_000_000}
#: Geometries where D2 is in reach (a Lagrangian duality gap): the mode-class certificate
#: ``optnav-switch`` runs there (and only there above N = 1e4).
SWITCH_GEOMETRIES = ("paper", "beyond-D2")


def longt_problem(geometry: str, N: int) -> Any:
    """The long-T instance: ``paper_problem`` with ``T = N`` (1-second sampling) and eps
    halfway between the risk of always retreating at the full rate and that of always
    approaching (clamped at ``D1``)."""
    import optnav
    from optnav.models.exponential import ExponentialReception
    from optnav.solvers.continuous.reduction import rate_limit, retreat_profile, total_risk

    table: dict[str, dict[str, Any]] = {"paper": {}, "beyond-D2": {"d0": 100.0},
                               "exp-reception": {"reception": ExponentialReception(length=30.0)},
                               "D2=1000": {"D2": 1000.0}}
    changes = table[geometry]
    p = optnav.paper_problem(N=N, T=float(N), eps=1.0, **changes)
    k = np.arange(N + 1.0)
    near = np.maximum(p.D1, p.d0 - k * rate_limit(p))
    return p.replace(eps=0.5 * (total_risk(p, retreat_profile(p)) + total_risk(p, near)))


#: Wall-time limit of one CasADi+IPOPT run (build and every start), seconds, by largest N;
#: each start gets an equal share as IPOPT's ``max_wall_time``.
IPOPT_TIME_LIMITS = {1000: 120.0, 10_000: 300.0, 100_000: 400.0, 1_000_000: 300.0}
#: ``optnav.solve``'s ``time_limit`` per run (its cooperative deadline: a verified
#: ``bracketed`` best-so-far at expiry), seconds.
OPTNAV_SOLVE_TIME_LIMIT = 120.0


def _ipopt_formulation(N: int) -> str:
    """``lifted-banded`` at every N (``benchmarks.longt_ipopt``): the lifted cut-off
    ``w <= min(x, D2)`` has no kink at holds at D2 (the plain ``fmin`` form ran into IPOPT's
    3000-iteration limit from every start on beyond-D2 at N = 100, and ended 4 % below the
    phase start on paper at N = 1e4), and the running risk keeps the build linear in N (a
    dense budget row's build grows about as N^2: ``continuous_longT_ipopt_build.csv``)."""
    del N
    return "lifted-banded"


def _ipopt_limit(N: int) -> float:
    return next(v for n, v in sorted(IPOPT_TIME_LIMITS.items()) if N <= n)


def _ipopt_starts(p: Any) -> tuple[dict[str, FloatArray], float]:
    """The starts, in order: optnav's own (the retreat profile), the best phase profile
    (``certificate.phases.phase_primal``: the warm start optnav's certificate uses) and, for
    N <= 1e3, a half-rate ramp and the approach; with the phase search's wall seconds."""
    from optnav.solvers.continuous.certificate.phases import phase_primal
    from optnav.solvers.continuous.reduction import rate_limit, retreat_profile

    t = time.perf_counter()
    phases = phase_primal(p)
    phase_seconds = time.perf_counter() - t
    starts = {"retreat": retreat_profile(p)}
    if phases:
        starts["phase"] = phases[0][2]
    if p.N <= 1000:
        r, k = rate_limit(p), np.arange(p.N + 1.0)
        starts["ramp"] = p.d0 + 0.5 * r * k
        starts["approach"] = np.maximum(p.d0 - r * k, p.D1)
    return starts, phase_seconds


def _casadi_longt(problem: Any) -> dict[str, Any]:
    """CasADi + IPOPT on the exact N+1 reduction with the cut-off at D2
    (``benchmarks.longt_ipopt``: dense budget row, mapped MX graph, :data:`IPOPT_OPTIONS`),
    from each start of :func:`_ipopt_starts`; the best answer that optnav's evaluator finds
    feasible is the result. Returns its samples, status, value, the build's and the first
    start's seconds and one record per start."""
    from benchmarks.longt_ipopt import build, solve_from

    p = problem
    starts, phase_seconds = _ipopt_starts(p)
    limit = _ipopt_limit(p.N)
    nlp = build(p, _ipopt_formulation(p.N), {"max_wall_time": max(1.0, limit / len(starts))})
    best: dict[str, Any] = {"x": None, "status": "failed", "value": -math.inf,
                            "build_seconds": nlp["build_seconds"], "time_limit": limit,
                            "formulation": nlp["formulation"],
                            "phase_seconds": phase_seconds, "starts": []}
    for name, x0 in starts.items():
        out = solve_from(nlp, x0)
        value, feasible, _ = _evaluate(p, out["x"])
        start_value, _, _ = _evaluate(p, x0)
        best["starts"].append({"start": name, "seconds": round(out["seconds"], 4),
                               "iterations": out["iterations"],
                               "ipopt_status": out["ipopt_status"], "value": value,
                               "feasible": feasible, "start_value": start_value})
        # a converged answer beats an iterate left at the time limit; among equals, the value
        rank = (out["success"], value)
        if feasible and ("rank" not in best or rank > best["rank"]):
            best.update(x=out["x"], value=value, best_start=name, rank=rank,
                        status="local" if out["success"] else
                        f"time limit, feasible iterate ({out['ipopt_status']})")
        elif best["x"] is None:
            best.update(x=out["x"], best_start=name)
        if name == "retreat":
            best["first_seconds"] = nlp["build_seconds"] + out["seconds"]
    if "rank" not in best:
        st = [s["ipopt_status"] for s in best["starts"]]
        best["status"] = "time limit" if any("Time" in s for s in st) else "failed"
    best.pop("rank", None)
    return best


def _longt_worker(geometry: str, N: int, method: str, queue: Any) -> None:
    """One long-T run (in a fresh process in full mode): the JIT caches are loaded on a tiny
    instance first, outside the timing."""
    import optnav
    from optnav.solvers.continuous.certificate.lagrange import lagrange_certify
    from optnav.solvers.continuous.certificate.switch import switch_certify
    from optnav.solvers.continuous.reduction import retreat_profile

    p = longt_problem(geometry, N)
    row: dict[str, Any] = {"geometry": geometry, "N": N, "method": method, "eps": p.eps}
    try:
        if method == "optnav-lagrange":
            small = longt_problem(geometry, 50)
            x_s = retreat_profile(small)
            lagrange_certify(small, x_s, math.fsum(small.reception(x_s)), tol=1e-6)
        elif method == "optnav-solve":
            optnav.solve(longt_problem(geometry, 50), method="continuous")
        elif method == "casadi-ipopt":
            from benchmarks.longt_ipopt import build, solve_from

            small = longt_problem(geometry, 50)
            solve_from(build(small), _ipopt_starts(small)[0]["retreat"])
        elif method in SWITCH_OPTIONS:
            small = longt_problem(geometry, 50)
            x_s = retreat_profile(small)
            switch_certify(small, x_s, math.fsum(small.reception(x_s)), max_dps=2,
                           **SWITCH_OPTIONS[method])
        t0, c0 = time.perf_counter(), time.process_time()
        if method == "optnav-lagrange":
            x0 = retreat_profile(p)
            res = lagrange_certify(p, x0, math.fsum(p.reception(x0)), tol=1e-6,
                                   deadline=time.perf_counter() + TIME_LIMIT, phases=True)
            seconds = time.perf_counter() - t0
            value, feasible, _ = _evaluate(p, res.x)
            ub = res.bound.value
            row.update(status="optimal" if (ub - value) / value <= 1e-6 else "bracketed",
                       value_repaired=value,
                       detail=f"{res.primal}; {res.bound.detail}"[:300])
        elif method in SWITCH_OPTIONS:
            x0 = retreat_profile(p)
            sw = switch_certify(p, x0, math.fsum(p.reception(x0)), tol=1e-6,
                                deadline=time.perf_counter() + TIME_LIMIT,
                                **SWITCH_OPTIONS[method])
            seconds = time.perf_counter() - t0
            value, feasible, _ = _evaluate(p, sw.x)
            ub = sw.bound.value
            row.update(status="optimal" if (ub - value) / value <= 1e-6 else "bracketed",
                       value_repaired=value, detail=f"{sw.primal}; {sw.bound.detail}"[:300])
        elif method == "optnav-solve":
            plan = optnav.solve(p, method="continuous", tol=1e-6,
                                time_limit=OPTNAV_SOLVE_TIME_LIMIT)
            seconds = time.perf_counter() - t0
            value, feasible, ub = plan.value, True, plan.upper_bound
            row.update(status=str(plan.status), detail="", value_repaired=value)
        else:
            out = _casadi_longt(p)
            # IPOPT's time: the build and every start, without optnav's phase search (the
            # warm start is given, as the issue asks; the total is kept beside it)
            total = time.perf_counter() - t0
            seconds = total - out["phase_seconds"]
            value, feasible, _ = _evaluate(p, out["x"])
            from optnav.solvers.continuous.reduction import repair

            rep, ok, _ = _evaluate(p, repair(p, np.asarray(out["x"], float)))
            ub = math.nan
            row.update(status=out["status"], first_start_seconds=out["first_seconds"],
                       build_seconds=out["build_seconds"], ipopt_time_limit=out["time_limit"],
                       ipopt_formulation=out["formulation"],
                       phase_start_seconds=out["phase_seconds"],
                       seconds_with_phase_start=total,
                       best_start=out.get("best_start", ""),
                       value_repaired=rep if ok else math.nan,
                       detail="; ".join(f"{s['start']}: {s['seconds']:.3g} s {s['iterations']} it "
                                        f"{s['ipopt_status']} {s['value']:.10g}"
                                        f"{'' if s['feasible'] else ' (infeasible)'}"
                                        f" from {s['start_value']:.10g}"
                                        for s in out["starts"]))
        row.update(seconds=seconds, cpu_seconds=time.process_time() - c0, value=value,
                   feasible=feasible, upper_bound=ub,
                   gap=(ub - value) / value if math.isfinite(ub) else math.nan)
    except ImportError as exc:
        row.update(seconds=math.nan, value=math.nan, upper_bound=math.nan, gap=math.nan,
                   feasible=False, status=f"missing ({exc.name})")
    except Exception as exc:  # a failure is a result
        row.update(seconds=math.nan, value=math.nan, upper_bound=math.nan, gap=math.nan,
                   feasible=False, status=f"error: {type(exc).__name__}: {exc}"[:200])
    row["peak_rss_mib"] = _peak_rss_mib()
    queue.put(row)


def _process_limit(method: str, N: int) -> float:
    """Seconds the parent waits for one run's row: the method's own limit and a margin for
    the import, the warm-up and the evaluation."""
    if method == "casadi-ipopt":
        return _ipopt_limit(N) + 600.0
    if method == "optnav-solve":
        return OPTNAV_SOLVE_TIME_LIMIT + 300.0
    return TIME_LIMIT + 120.0


def _longt_one(geometry: str, N: int, method: str, quick: bool) -> dict[str, Any]:
    if quick:
        box = _Box()
        _longt_worker(geometry, N, method, box)
        assert box.item is not None
        return box.item
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_longt_worker, args=(geometry, N, method, queue))
    proc.start()
    try:
        row = queue.get(timeout=_process_limit(method, N))
    except Exception:
        row = {"geometry": geometry, "N": N, "method": method, "seconds": math.nan,
               "value": math.nan, "upper_bound": math.nan, "gap": math.nan, "feasible": False,
               "status": f"timeout ({_process_limit(method, N):.0f} s)",
               "peak_rss_mib": math.nan}
    proc.join(5)
    if proc.is_alive():
        proc.kill()
        proc.join()
    return row


def _selected(geometry: str, N: int, method: str, quick: bool) -> bool:
    """Whether the full run measures ``method`` at ``(geometry, N)`` (a 2-core budget)."""
    if N > LONGT_LIMITS[method] or (quick and method == "optnav-solve"):
        return False
    if method in SWITCH_OPTIONS:
        return geometry in SWITCH_GEOMETRIES
    if method in ("casadi-ipopt", "optnav-solve"):
        return True
    # above 1e4: one geometry for the Lagrangian certificate (150-645 s at 1e4)
    return N < 100_000 or geometry == "exp-reception"


def _merge(out: Path, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of ``out``'s last ``continuous_longT.json`` with ``rows`` replacing those of
    the same (geometry, N, method), in the order geometry, N, method."""
    import json

    path = out / "continuous_longT.json"
    old = json.loads(path.read_text())["rows"] if path.exists() else []
    key = lambda r: (r["geometry"], int(r["N"]), r["method"])  # noqa: E731
    merged = {key(r): r for r in old}
    merged.update({key(r): r for r in rows})
    g_order = {g: i for i, g in enumerate(LONGT_GEOMETRIES)}
    m_order = {m: i for i, m in enumerate(LONGT_METHODS)}
    return sorted(merged.values(), key=lambda r: (g_order.get(r["geometry"], 99), int(r["N"]),
                                                  m_order.get(r["method"], 99)))


def run_longt(out: Path = DEFAULT_OUT, quick: bool = False,
              sizes: list[int] | None = None,
              geometries: tuple[str, ...] = LONGT_GEOMETRIES,
              methods: tuple[str, ...] = LONGT_METHODS,
              merge: bool = False) -> list[dict[str, Any]]:
    """Run the long-T family (optnav's Lagrangian certificate, the mode-class certificate,
    optnav.solve, CasADi+IPOPT on the same reduction) and write
    ``continuous_longT.csv/.json/.md`` and ``continuous_longT_time.png`` into ``out``;
    ``merge``: keep the other rows of the last run. Returns the rows written."""
    import os

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sizes = sizes or (LONGT_QUICK_SIZES if quick else LONGT_SIZES)
    geoms = ("exp-reception",) if quick else geometries
    load0 = os.getloadavg()[0]
    rows = []
    for geometry in geoms:
        for N in sizes:
            for method in methods:
                if not _selected(geometry, N, method, quick):
                    continue
                rows.append(_longt_one(geometry, N, method, quick))
                r = rows[-1]
                rows[-1]["load_average"] = os.getloadavg()[0]
                print(f"longT {geometry:<13} N={N:>7} {method:<15} {r['seconds']:8.2f} s "
                      f"value={r['value']:.10g} gap={r['gap']:.2e} {r['status']}", flush=True)
                if merge:  # every row on disk as soon as it is measured
                    write_longt(out, _merge(out, rows), quick, os.getloadavg()[0])
    load = 0.5 * (load0 + os.getloadavg()[0])
    if merge:
        rows = _merge(out, rows)
    write_longt(out, rows, quick, load)
    return rows


def _num(v: Any) -> float:
    """A row's number (``None`` after a JSON round trip, or a string) as a float (nan)."""
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _ipopt_start(row: dict[str, Any], start: str) -> tuple[float, str, float]:
    """Seconds, IPOPT status and value of one start of a ``casadi-ipopt`` row, read back
    from its ``detail`` (nan, "", nan when it has none)."""
    import re

    m = re.search(rf"{start}: ([0-9.e+-]+) s [0-9]+ it (\S+) ([0-9.e+-]+)",
                  str(row.get("detail", "")))
    return (float(m.group(1)), m.group(2), float(m.group(3))) if m else (math.nan, "", math.nan)


def _longt_ratios(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per geometry, N and optnav method (``optnav-solve`` first, then the certificates): its
    time over CasADi+IPOPT's best-of-starts time (build and every start, without optnav's
    phase search), over IPOPT's first start (build + retreat) and over IPOPT from the phase
    profile alone (build + that start: "IPOPT given the same warm start"), and the value
    differences."""
    key = {(r["geometry"], int(r["N"]), r["method"]): r for r in rows}
    out = []
    for (g, N, m), r in key.items():
        ip = key.get((g, N, "casadi-ipopt"))
        if m not in ("optnav-solve", "optnav-lagrange", *SWITCH_OPTIONS) or ip is None:
            continue
        t, ti, v, vi = (_num(r["seconds"]), _num(ip["seconds"]), _num(r["value"]),
                        _num(ip["value"]))
        t1 = _num(ip.get("first_start_seconds"))
        tp, sp, vp = _ipopt_start(ip, "phase")
        tp += _num(ip.get("build_seconds"))
        out.append({"geometry": g, "N": N, "method": m, "optnav_s": t, "ipopt_s": ti,
                    "ipopt_first_start_s": t1, "ipopt_phase_start_s": tp,
                    "time_ratio_optnav_over_ipopt": t / ti,
                    "time_ratio_optnav_over_ipopt_first_start": t / t1,
                    "time_ratio_optnav_over_ipopt_phase_start": t / tp,
                    "ipopt_phase_start_status": sp, "ipopt_phase_start_value": vp,
                    "value": v, "ipopt_value": vi, "ipopt_status": ip["status"],
                    "ipopt_best_start": ip.get("best_start", ""),
                    "ipopt_feasible": ip["feasible"],
                    "value_rel_diff_ipopt_minus_optnav": (vi - v) / v,
                    "gap": _num(r["gap"]), "status": r["status"],
                    "load_optnav": _num(r.get("load_average")),
                    "load_ipopt": _num(ip.get("load_average"))})
    m_order = {m: i for i, m in enumerate(("optnav-solve", "optnav-lagrange", *SWITCH_OPTIONS))}
    g_order = {g: i for i, g in enumerate(LONGT_GEOMETRIES)}
    return sorted(out, key=lambda q: (m_order[q["method"]], g_order.get(q["geometry"], 99),
                                      q["N"]))


def _plot_longt(out: Path, rows: list[dict[str, Any]]) -> None:
    """``continuous_longT_time.png``: log-log wall time against N, one panel per geometry, one
    line per method (the same colour and marker in every panel); runs that gave no time are
    left out, runs that ended without a local optimum or certificate (IPOPT failed or hit its
    limit) are drawn as open markers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from optnav.io import atomic_write

    styles = {"optnav-solve": ("tab:blue", "s", "-"), "optnav-lagrange": ("tab:green", "o", "-"),
              "optnav-switch": ("tab:purple", "D", "-"),
              "optnav-switch-b5": ("tab:gray", "d", "-."),
              "casadi-ipopt": ("tab:red", "^", "--")}
    geoms = [g for g in LONGT_GEOMETRIES if any(r["geometry"] == g for r in rows)]
    ncol = 2 if len(geoms) > 1 else 1
    nrow = math.ceil(len(geoms) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 3.9 * nrow), squeeze=False,
                             sharex=True, sharey=True)
    for ax, g in zip(axes.ravel(), geoms, strict=False):
        for m in LONGT_METHODS:
            pts = sorted((int(r["N"]), _num(r["seconds"]), str(r["status"])) for r in rows
                         if r["geometry"] == g and r["method"] == m
                         and math.isfinite(_num(r["seconds"])))
            if not pts:
                continue
            c, mk, ls = styles[m]
            ax.loglog([n for n, _, _ in pts], [t for _, t, _ in pts], ls, color=c, marker=mk,
                      label=m, markersize=5)
            bad = [(n, t) for n, t, s in pts if s == "failed" or s.startswith("time")]
            if bad:
                ax.loglog(*zip(*bad, strict=True), mk, color="white", markeredgecolor=c,
                          markersize=8)
        ax.set_title(g, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("samples N (= T, seconds)")
    for ax in axes[:, 0]:
        ax.set_ylabel("wall seconds (fresh process)")
    for ax in axes.ravel()[len(geoms):]:
        ax.set_visible(False)
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    for ax in axes.ravel()[1:len(geoms)]:
        for hd, lb in zip(*ax.get_legend_handles_labels(), strict=True):
            if lb not in labels:
                handles.append(hd)
                labels.append(lb)
    fig.legend(handles, labels, loc="lower center", ncol=min(5, len(labels)), fontsize=8,
               frameon=False)
    fig.suptitle("Long-T family (T = N): wall time against N (open marker: IPOPT failed or "
                 "hit its limit)", fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 0.96))
    with atomic_write(out / "continuous_longT_time.png", "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)


def write_longt(out: Path, rows: list[dict[str, Any]], quick: bool, load: float) -> None:
    """The long-T tables, the Markdown summary and the log-log plot."""
    import matplotlib

    matplotlib.use("Agg")
    import pandas as pd

    from optnav.io import atomic_write

    meta = {"mode": "quick" if quick else "full", "load_average": load,
            "family": "paper_problem(T=N), eps halfway retreat/approach"}
    write_rows(out, "continuous_longT", rows, meta=meta)
    ratios = _longt_ratios(rows)
    write_rows(out, "continuous_longT_ratios", ratios, meta=meta)
    cols = ["geometry", "N", "method", "seconds", "cpu_seconds", "value", "value_repaired",
            "upper_bound", "gap", "feasible", "peak_rss_mib", "load_average", "status"]
    table = pd.DataFrame(rows)[[c for c in cols if c in pd.DataFrame(rows).columns]]
    text = ("### Long-T family (T = N, 1-second sampling, eps halfway)\n\n"
            "`python -m benchmarks.continuous --longt-only` (`results/continuous/"
            "continuous_longT.*`). `paper_problem(N=N, T=N)` with eps halfway between the "
            "risk of always retreating at the full rate and that of always approaching "
            "(clamped at D1); geometries `paper` (d0 = 50 m), `beyond-D2` (d0 = 100 m), "
            "`exp-reception` (P = exp(-d/30)), `D2=1000` (D2 out of the optimum's reach). "
            "`optnav-lagrange`: `certificate.lagrange.lagrange_certify` from the retreat "
            "profile (multiplier bisection with the grid Lagrangian DP, splice of the two "
            "bracketing maximisers, Newton polish, two-level tube bound); `optnav-solve`: "
            "`optnav.solve(method=\"continuous\", tol=1e-6)` (its own route; the Lagrangian "
            "bound is one step of its policy; `time_limit` "
            f"{OPTNAV_SOLVE_TIME_LIMIT:.0f} s, a verified `bracketed` best-so-far at expiry); "
            "`casadi-ipopt` (`benchmarks/longt_ipopt.py`): `nlpsol` + IPOPT (MUMPS, exact "
            "Hessian, adaptive mu, tol 1e-8, no bound relaxation: options chosen on N = 1e3 "
            "and 1e4, `continuous_longT_ipopt_tuning.csv`) on the exact N+1 reduction with the "
            "cut-off at D2 (`fmin`/`fmax`, equal to `reduction.total_risk` to 1e-12: "
            "`tests/test_benchmark_longt_ipopt.py`), one dense budget row, an MX graph of "
            "mapped SX piece functions; starts: optnav's own (the retreat profile, "
            "`first_start_seconds` = build + that start), the best phase profile "
            "(`certificate.phases.phase_primal`, the warm start the issue asks for) and, up to "
            "N = 1e3, a half-rate ramp and the approach; every start gets an equal share of "
            "the run's wall limit (" + ", ".join(f"{v:.0f} s up to N = {n:.0e}" for n, v in
                                                 sorted(IPOPT_TIME_LIMITS.items()))
            + ") as `max_wall_time`; the row is the best answer the evaluator finds feasible "
            "(`best_start`; `detail` lists every start's seconds, iterations, IPOPT status, "
            "value and its start's value); `seconds` = build + every start, without optnav's "
            "phase search (`phase_start_seconds`; `seconds_with_phase_start` includes it), "
            "`build_seconds` apart. `feasible = False` marks answers beyond 1e-9 of a "
            "constraint, `value_repaired` their value after optnav's repair. IPOPT is a local "
            "method on a problem that is not smooth at D2: from a phase profile that holds at "
            "D2 it may end below its own start (`detail`). When D2 is in reach (`paper`, "
            "`beyond-D2`) the two Lagrangian "
            "maximisers at the dual-optimal multiplier sit near D1 and at D2: every path "
            "between them pays a transition of (D2 - D1)/(h delta) stages whatever N, so the "
            "Lagrangian duality gap is a constant, about 1/N relative, and those rows stay "
            "`bracketed`. `optnav-switch` (`certificate.switch.switch_certify`, those two "
            "geometries only): the best phase profile (`certificate.phases`: approach, hold, "
            "full-rate move to or from D2, hold) as the primal, and the bound max over mode "
            "classes (which of the regions x <= D1 + 0.05 (D2 - D1) and x >= D1 + 0.999 "
            "(D2 - D1) the path met last, and how often it switched) of min over lam of each "
            "class's Lagrangian bound (band DP over (move bucket, class, cell) on the r/8 "
            "grid, split times from each tent's own move with three buckets: full-rate down, "
            "between (split at delta/2, a hold's exact apex), full-rate up; stationary stages "
            "jumped over by a max-plus super-solution). `optnav-switch-b5`: the same with the "
            "earlier r/4 grid and five buckets, whose zig-zags near D1 kept a gap of about "
            "5e-4 at every N (`--rates`, `continuous_longT_switch_rates.csv`). Rows merged "
            "from several runs: `load_average` is each row's own.\n\n"
            f"Load average during the run: {load:.1f} (2 cores, shared with other jobs: "
            "wall times are inflated several times, for every method alike).\n\n"
            + markdown_table(table, digits=10) + "\n"
            + (markdown_table(pd.DataFrame(ratios), digits=4) if ratios else "")
            + "\n![long-T time against N](continuous_longT_time.png)\n")
    with atomic_write(out / "continuous_longT.md") as fh:
        fh.write(text)
    _plot_longt(out, rows)


def switch_rates(out: Path = DEFAULT_OUT,
                 grids: tuple[tuple[int, int], ...] = ((4, 9), (8, 17), (4, 5), (8, 5), (16, 5),
                                                       (4, 3), (8, 3)),
                 lam: float = 0.809, sizes: tuple[int, int] = (1000, 2000)) -> list[dict[str, Any]]:
    """The per-stage rate of the mode-class relaxation against the exact best hold (paper
    geometry): ``(bound(N2) - bound(N1))/(N2 - N1)`` per layer at ``lam``, no jump, for each
    ``(K, buckets)``; writes ``continuous_longT_switch_rates.csv/.json``. The excess of the
    low-hold layers over the exact hold is what kept the five-bucket bound about 5e-4 above
    the optimum at every N; three buckets split holds at their exact apex (excess 5.8e-7 at
    ``K = 4``, 3.3e-8 at ``K = 8``)."""
    import os

    from optnav.solvers.continuous.certificate.switch import dir_bounds
    from optnav.solvers.continuous.reduction import tent_risk

    rows = []
    for K, nb in grids:
        vals = {}
        for N in sizes:
            p = longt_problem("paper", N)
            vals[N] = dir_bounds(p, lam, K=K, buckets=nb, switches=1, jump=False) - lam * p.eps
        rate = (vals[sizes[1]] - vals[sizes[0]]) / (sizes[1] - sizes[0])
        a = np.linspace(p.D1, p.D1 + 2.0, 20001)
        hold = np.asarray(p.reception(a), float) - lam * tent_risk(p, a, a)
        top = float(np.asarray(p.reception(np.array([p.D2])), float)[0])
        rows.append({"K": K, "buckets": nb, "lam": lam, "rate_low_layer": float(rate[1]),
                     "rate_high_layer": float(rate[2]), "exact_best_low_hold": float(hold.max()),
                     "exact_high_hold": top, "excess_low": float(rate[1] - hold.max()),
                     "predicted_excess_lam_h_dC_(delta/2K)^2": lam * p.h / p.D1 ** 2
                     * (p.delta / (2 * K)) ** 2, "load_average": os.getloadavg()[0]})
    write_rows(Path(out), "continuous_longT_switch_rates", rows,
               meta={"family": "paper_problem(T=N), eps halfway", "sizes": list(sizes)})
    return rows


def rewrite_longt(out: Path = DEFAULT_OUT) -> list[dict[str, Any]]:
    """Re-write ``continuous_longT.*``, the ratios and the plot from the rows of the last
    ``continuous_longT.json`` in ``out`` (no run); the load quoted is the median of the
    rows' own. Returns the rows."""
    import json

    rows = _merge(Path(out), [])
    loads = [_num(r.get("load_average")) for r in rows]
    loads = [v for v in loads if math.isfinite(v)]
    mode = json.loads((Path(out) / "continuous_longT.json").read_text())["meta"].get("mode")
    write_longt(Path(out), rows, mode == "quick", float(np.median(loads)) if loads else math.nan)
    return rows


def readme_block(out: Path = DEFAULT_OUT) -> str:
    """The Markdown block of the last run (``continuous_longT.md`` in ``out``) for the
    benchmarks README, its image path made relative to ``benchmarks/``."""
    path = Path(out) / "continuous_longT.md"
    if not path.exists():
        return "### Long-T family\n\n(not run yet: `python -m benchmarks.continuous_longt`)\n"
    rel = Path(out).resolve().relative_to(Path(__file__).resolve().parent).as_posix() \
        if Path(out).resolve().is_relative_to(Path(__file__).resolve().parent) else str(out)
    return path.read_text().replace("](continuous_longT_time.png)",
                                    f"]({rel}/continuous_longT_time.png)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="N = 100 on one geometry (seconds)")
    mode.add_argument("--full", action="store_true", help="every size and geometry (default)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="results folder")
    ap.add_argument("--sizes", type=lambda t: [int(float(v)) for v in t.split(",")],
                    default=None, help="comma-separated N (default: all)")
    ap.add_argument("--geometries", type=lambda t: tuple(t.split(",")), default=LONGT_GEOMETRIES)
    ap.add_argument("--methods", type=lambda t: tuple(t.split(",")), default=LONGT_METHODS)
    ap.add_argument("--rates", action="store_true",
                    help="only the relaxation's per-stage rates (continuous_longT_switch_rates)")
    ap.add_argument("--merge", action="store_true",
                    help="keep the other rows of the last run (replace the ones re-measured)")
    ap.add_argument("--rewrite", action="store_true",
                    help="only re-write the tables, ratios and plot from the last JSON")
    args = ap.parse_args(argv)
    if args.rewrite:
        rewrite_longt(args.out)
        return 0
    if args.rates:
        for row in switch_rates(args.out):
            print(row)
        return 0
    run_longt(args.out, quick=args.quick, sizes=args.sizes, geometries=args.geometries,
              methods=args.methods, merge=args.merge)
    return 0


if __name__ == "__main__":
    sys.exit(main())
