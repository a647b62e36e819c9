"""Continuous benchmark: optnav's certified solver against the tools a user would pick instead.

Instance: the paper's window (d0 = 50 m, T = 50 s, eps = 0.95, P = 1/(1.2+d), C = 1/d) with
``N`` samples, ``N`` from 1e2 (1e3) to 1e6. Methods, each given its best formulation:

``optnav``            ``optnav.solve(p, method="continuous", tol=1e-6)``, the default route
                      (Newton first, the certificate policy, the independent evaluator, a
                      verified Plan), after a tiny solve in the same process has loaded
                      numba's caches (import and JIT loading excluded, like IPOPT's plugin);
``optnav-first-call`` the same call as the process's first solve (numba's import and its
                      cache load, or its compilation when the cache is cold, included);
``optnav-cvxpy``      the same with the cvxpy/Clarabel convex-concave backend (small N);
``cvxpy-naive-ccp``   a plain convex-concave loop a cvxpy user would write: samples joined by
                      straight lines, risk by the trapezoid rule with ``inv_pos`` (conservative
                      for convex C), P linearised, re-solved until the value stalls;
``casadi-ipopt``      CasADi Opti + IPOPT on the exact N+1 reduction with the closed-form tent
                      risk (N+1 variables, smooth closed-form constraints, derivatives by
                      CasADi's automatic differentiation), from the same start as optnav's
                      Newton (the interior half-rate ramp ``d0 + 0.5 h delta k``), a local
                      optimum without a bound; ``casadi`` is imported and IPOPT run once on a
                      tiny instance before the clock starts (its Opti model is built inside);
                      up to N = 1e5 (at 1e6 one run takes longer than a session can spare);
``scipy-slsqp``       SLSQP on the same reduction from the same start (dense; small N only).

Every answer is re-evaluated by optnav's independent evaluator (value, exact risk along the
returned path, feasibility); peers' values are reported as returned with a ``feasible`` flag.
Each run is a fresh process (spawn) reporting its own peak resident memory; every cell
(method, N) runs ``--repeats`` times (default 3) and the tables give medians.

Writes into ``--out`` (default ``benchmarks/results/continuous``): ``continuous_runs.csv``
(every run), ``continuous.csv/.json`` (medians per cell: ``N, method, runs, seconds,
seconds_min, seconds_max, cpu_seconds, value, value_repaired, upper_bound, gap, feasible,
peak_rss_mib, status``; ``value_repaired`` is a peer's value after the repair optnav applies to
its own samples (rates clipped, then pulled toward the retreat profile until the exact budget
holds); ``cpu_seconds`` is the process CPU time, fairer than wall time on a shared machine),
``continuous_ratios.csv`` (peer time / optnav time and value difference per N),
``continuous_vs_ipopt.csv`` (optnav and its first call against IPOPT per N, the issue's
target), ``continuous_fit.json`` (fitted time exponent of optnav from 1e3 up),
``continuous.md`` and ``continuous_time.png`` (log-log time against N: the paper window,
and the long-T family read from ``continuous_longT.csv`` when present).

MPC re-solve (``mpc_resolve``, also alone with ``--mpc-only``): the paper window (N = 50)
re-solved with ``start=`` a previous plan after a change of ``d0`` by U(-0.5, 0.5) m and of
``eps`` by U(-1 %, 0); ``from-base`` starts every re-solve from the base plan, ``chain``
from the previous re-solve (as a closed loop would). The cold solve of each perturbed
window runs in the same process as the baseline. Writes ``continuous_mpc.csv/.json/.md``
and ``continuous_mpc.png`` (time histogram).

Usage: ``python -m benchmarks.continuous [--quick | --full | --mpc-only | --paper-only |
--first-call] [--repeats K] [--out DIR]`` (``--paper-only``: the paper-window table without
the MPC and long-T parts; ``--first-call``: optnav's and IPOPT's first solve in a process,
``casadi`` imported first, up to N = 1e4, into ``OUT/first_call``).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks import json_clean, markdown_table, write_rows
from optnav._types import FloatArray

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "continuous"

FULL_SIZES = [100, 1000, 10_000, 100_000, 1_000_000]
QUICK_SIZES = [30]
#: Largest N each method is run at (full mode).
LIMITS = {"optnav": 1_000_000, "optnav-first-call": 1_000_000, "optnav-cvxpy": 100,
          "cvxpy-naive-ccp": 1000, "casadi-ipopt": 100_000, "scipy-slsqp": 100}
#: Methods run only when asked for (``--first-call``): IPOPT's first solve in a process
#: (``import casadi`` excluded, its plugin load included), beside optnav's first call.
EXTRA_LIMITS = {"casadi-ipopt-first-call": 10_000}
QUICK_LIMITS = {m: 30 for m in LIMITS}
#: Fresh processes per cell (method, N); the tables give medians.
REPEATS = 3
#: Cells run fewer times than ``--repeats`` (minutes per run): (method, N) -> runs.
FEWER_RUNS: dict[tuple[str, int], int] = {}
#: Cells run after all the others (minutes per run under load): (N, method).
SLOW_CELLS = {(100_000, "casadi-ipopt")}
#: The relative gap asked of optnav at every N.
TOL = 1e-6
#: Seconds after which a run is abandoned (reported as ``timeout``).
TIME_LIMIT = 900.0


def _peak_rss_mib() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _evaluate(problem: Any, x: FloatArray) -> tuple[float, bool, float]:
    """Value, feasibility and risk of samples joined by their tents (the best path through them)."""
    from optnav.solvers.continuous.reduction import rate_limit, total_risk

    r = rate_limit(problem)
    ok_rate = bool(np.all(np.abs(np.diff(x)) <= r * (1 + 1e-9))) and abs(x[0] - problem.d0) < 1e-9
    risk = total_risk(problem, x)
    value = float(np.sum(problem.reception(x)))
    feasible = ok_rate and bool(np.min(x) >= problem.D1 * (1 - 1e-12)) and risk <= problem.eps * (1 + 1e-9)
    return value, feasible, risk


def _naive_ccp(problem: Any, quick: bool) -> dict[str, Any]:
    import cvxpy as cp

    p = problem
    N, r, dt = p.N, p.h * p.delta, p.delta
    x_cur = p.d0 + r * np.arange(N + 1)  # feasible start: retreat at full rate
    x = cp.Variable(N + 1)
    w = np.full(N + 1, dt)
    w[0] = w[-1] = dt / 2
    cons = [x[0] == p.d0, x >= p.D1, cp.diff(x) <= r, cp.diff(x) >= -r,
            w @ cp.inv_pos(x) <= p.eps]
    value = float(np.sum(p.reception(x_cur)))
    its = 0
    for _ in range(3 if quick else 60):
        its += 1
        g = p.reception.derivative(x_cur)
        prob = cp.Problem(cp.Maximize(g @ x), cons)
        prob.solve(solver="CLARABEL", ignore_dpp=True)
        if x.value is None:
            break
        x_new = np.asarray(x.value, float)
        v_new = float(np.sum(p.reception(x_new)))
        if v_new <= value * (1 + 1e-7):
            if v_new > value:
                x_cur, value = x_new, v_new
            break
        x_cur, value = x_new, v_new
    return {"x": x_cur, "iterations": its, "status": "local"}


def _common_start(problem: Any) -> FloatArray:
    """The start every local peer gets, optnav's Newton start: the interior half-rate ramp
    ``d0 + 0.5 h delta k`` (N+1,), metres."""
    from optnav.solvers.continuous.reduction import rate_limit

    return problem.d0 + 0.5 * rate_limit(problem) * np.arange(problem.N + 1.0)


def _tent_risk_symbolic(ca: Any, a: Any, b: Any, h: float, r: float) -> Any:
    m = 0.5 * (a + b + r)
    return (ca.log(m / a) + ca.log(m / b)) / h


def _casadi(problem: Any) -> dict[str, Any]:
    import casadi as ca

    p = problem
    N, r, h = p.N, p.h * p.delta, p.h
    opti = ca.Opti()
    x = opti.variable(N + 1)
    a, b = x[:-1], x[1:]
    opti.minimize(-ca.sum1(1.0 / (p.reception.offset + x)))
    opti.subject_to(x[0] == p.d0)
    opti.subject_to(x >= p.D1)
    opti.subject_to(opti.bounded(-r, b - a, r))
    opti.subject_to(ca.sum1(_tent_risk_symbolic(ca, a, b, h, r)) <= p.eps)
    opti.set_initial(x, _common_start(p))
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-10,
                                                  "max_iter": 3000})
    try:
        sol = opti.solve()
        xv = np.asarray(sol.value(x), float).ravel()
        status = "local"
    except RuntimeError:
        xv = np.asarray(opti.debug.value(x), float).ravel()
        status = "failed"
    return {"x": xv, "iterations": 0, "status": status}


def _slsqp(problem: Any, quick: bool) -> dict[str, Any]:
    from scipy.optimize import minimize

    from optnav.solvers.continuous.reduction import tent_risk, tent_risk_gradient

    p = problem
    N, r = p.N, p.h * p.delta

    def full(y: FloatArray) -> FloatArray:
        return np.concatenate([[p.d0], y])

    def f(y: FloatArray) -> float:
        return -float(np.sum(p.reception(y)))

    def fg(y: FloatArray) -> FloatArray:
        return -p.reception.derivative(y)

    def risk_c(y: FloatArray) -> float:
        x = full(y)
        return p.eps - float(np.sum(tent_risk(p, x[:-1], x[1:])))

    def risk_g(y: FloatArray) -> FloatArray:
        x = full(y)
        ga, gb = tent_risk_gradient(p, x[:-1], x[1:])
        g = -gb.copy()
        g[:-1] -= ga[1:]
        return g

    D = np.zeros((N, N))
    D[np.arange(N), np.arange(N)] = 1.0
    D[np.arange(1, N), np.arange(N - 1)] = -1.0
    off = np.zeros(N)
    off[0] = p.d0
    cons = [{"type": "ineq", "fun": risk_c, "jac": risk_g},
            {"type": "ineq", "fun": lambda y: r - (D @ y - off), "jac": lambda y: -D},
            {"type": "ineq", "fun": lambda y: r + (D @ y - off), "jac": lambda y: D}]
    y0 = _common_start(p)[1:]
    res = minimize(f, y0, jac=fg, constraints=cons, bounds=[(p.D1, None)] * N, method="SLSQP",
                   options={"maxiter": 100 if quick else 1000, "ftol": 1e-14})
    return {"x": full(res.x), "iterations": int(res.nit), "status": "local" if res.success else "failed"}


def _warm_up(method: str, quick: bool) -> None:
    """Load what a method needs before its clock starts: numba's caches for ``optnav``,
    casadi and the IPOPT plugin for ``casadi-ipopt`` (one solve on N = 20 each)."""
    import optnav

    tiny = optnav.paper_problem(N=20)
    if method == "optnav":
        optnav.solve(tiny, method="continuous", tol=TOL)
    elif method == "casadi-ipopt":
        _casadi(tiny)
    elif method == "casadi-ipopt-first-call":
        import casadi  # noqa: F401  (the import excluded, the first IPOPT solve timed)
    elif method in ("optnav-cvxpy", "cvxpy-naive-ccp"):
        import cvxpy  # noqa: F401  (import time excluded, as for the others)
    elif method == "scipy-slsqp":
        import scipy.optimize  # noqa: F401


def _worker(method: str, N: int, quick: bool, queue: Any) -> None:
    import optnav

    p = optnav.paper_problem(N=N)
    row: dict[str, Any] = {"N": N, "method": method}
    try:
        _warm_up(method, quick)
        t0 = time.perf_counter()
        c0 = time.process_time()
        if method.startswith("optnav"):
            options: dict[str, Any] = {}
            if method == "optnav-cvxpy":
                options = {"backend": "cvxpy", "max_iterations": 10 if quick else 60}
            plan = optnav.solve(p, method="continuous", tol=TOL, **options)
            seconds = time.perf_counter() - t0
            plan.verify()
            row.update(seconds=seconds, value=plan.value, upper_bound=plan.upper_bound,
                       gap=plan.gap, feasible=True, value_repaired=plan.value,
                       status=str(plan.status), iterations=plan.iterations)
        else:
            runner = {"cvxpy-naive-ccp": lambda: _naive_ccp(p, quick), "casadi-ipopt": lambda: _casadi(p),
                      "casadi-ipopt-first-call": lambda: _casadi(p),
                      "scipy-slsqp": lambda: _slsqp(p, quick)}[method]
            out = runner()
            seconds = time.perf_counter() - t0
            value, feasible, _risk = _evaluate(p, out["x"])
            repaired = value
            if not feasible:  # the same repair optnav applies to its own samples
                from optnav.solvers.continuous.solve import _repair

                repaired, ok, _ = _evaluate(p, _repair(p, np.asarray(out["x"], float)))
                repaired = repaired if ok else math.nan
            row.update(seconds=seconds, value=value, upper_bound=math.nan, gap=math.nan,
                       feasible=feasible, value_repaired=repaired, status=out["status"],
                       iterations=out["iterations"])
        row["cpu_seconds"] = time.process_time() - c0
    except ImportError as exc:
        row.update(seconds=math.nan, value=math.nan, upper_bound=math.nan, gap=math.nan,
                   feasible=False, status=f"missing ({exc.name})", iterations=0,
                   cpu_seconds=math.nan)
    except Exception as exc:  # a peer failing is a result, not a crash of the benchmark
        row.update(seconds=math.nan, value=math.nan, upper_bound=math.nan,
                   gap=math.nan, feasible=False, status=f"error: {type(exc).__name__}: {exc}"[:200],
                   iterations=0, cpu_seconds=math.nan)
    row["peak_rss_mib"] = _peak_rss_mib()
    queue.put(row)


class _Box:
    """A stand-in for a queue when a quick run stays in this process."""

    def __init__(self) -> None:
        self.item: dict[str, Any] | None = None

    def put(self, item: dict[str, Any]) -> None:
        self.item = item


def _run_one(method: str, N: int, quick: bool) -> dict[str, Any]:
    if quick:  # seconds matter more than isolation: run in this process
        box = _Box()
        _worker(method, N, quick, box)
        assert box.item is not None
        return box.item
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_worker, args=(method, N, quick, queue))
    proc.start()
    limit = 60.0 if quick else TIME_LIMIT
    try:
        row = queue.get(timeout=limit)
    except Exception:
        row = {"N": N, "method": method, "seconds": math.nan, "value": math.nan,
               "upper_bound": math.nan, "gap": math.nan, "feasible": False,
               "status": f"timeout ({limit:.0f} s)", "iterations": 0, "peak_rss_mib": math.nan,
               "value_repaired": math.nan,
               "cpu_seconds": math.nan}
    proc.join(5)
    if proc.is_alive():
        proc.kill()
        proc.join()
    return row


def _fit_exponent(rows: list[dict[str, Any]], method: str = "optnav") -> dict[str, Any]:
    """Least-squares slope of log(time) against log(N) for N >= 1e3 (wall and CPU time)."""
    out: dict[str, Any] = {"method": method}
    for key in ("seconds", "cpu_seconds"):
        pts = [(r["N"], r[key]) for r in rows
               if r["method"] == method and r["N"] >= 1000 and math.isfinite(r.get(key, math.nan))]
        name = "exponent" if key == "seconds" else "exponent_cpu"
        if len(pts) < 2:
            out[name] = None
            continue
        out[name] = float(np.polyfit(np.log([n for n, _ in pts]), np.log([t for _, t in pts]), 1)[0])
        out["points"] = len(pts)
        out["range"] = [int(min(n for n, _ in pts)), int(max(n for n, _ in pts))]
    return out


def _ratios(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    base = {r["N"]: r for r in rows if r["method"] == "optnav" and math.isfinite(r["seconds"])}
    out = []
    for r in rows:
        b = base.get(r["N"])
        if b is None or r["method"] == "optnav":
            continue
        out.append({
            "N": r["N"], "method": r["method"],
            "time_ratio_vs_optnav": r["seconds"] / b["seconds"] if math.isfinite(r["seconds"]) else math.nan,
            "value_rel_diff_vs_optnav": (r["value"] - b["value"]) / b["value"]
            if math.isfinite(r["value"]) else math.nan,
            "repaired_value_rel_diff_vs_optnav": (r.get("value_repaired", math.nan) - b["value"])
            / b["value"],
            "feasible": r["feasible"],
        })
    return out


def _plot(rows: list[dict[str, Any]], path: Path, longt: Path | None = None) -> None:
    """Log-log time against N: the paper window (median of the runs, min-max bars) and,
    when ``longt`` (``continuous_longT.csv``) exists, the long-T family beside it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from optnav.io import atomic_write

    frame = pd.read_csv(longt) if longt is not None and Path(longt).exists() else None
    fig, axes = plt.subplots(1, 2 if frame is not None else 1, figsize=(12 if frame is not None
                             else 6.4, 4.6), squeeze=False)
    ax = axes[0, 0]
    for method in dict.fromkeys(r["method"] for r in rows):
        pts = sorted((r["N"], r["seconds"], r.get("seconds_min", r["seconds"]),
                      r.get("seconds_max", r["seconds"])) for r in rows
                     if r["method"] == method and math.isfinite(r["seconds"]))
        if pts:
            n, t = [q[0] for q in pts], [q[1] for q in pts]
            err = [[q[1] - q[2] for q in pts], [q[3] - q[1] for q in pts]]
            ax.errorbar(n, t, yerr=err, fmt="o-", capsize=2, label=method)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("samples N")
    ax.set_ylabel("seconds (median of fresh processes)")
    ax.set_title("Paper window (T = 50 s)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    if frame is not None:
        ax2 = axes[0, 1]
        colours = {g: f"C{i}" for i, g in enumerate(dict.fromkeys(frame["geometry"]))}
        styles = {m: ("-", "os^vD"[i % 5]) for i, m in enumerate(
            m for m in dict.fromkeys(frame["method"]) if m != "casadi-ipopt")}
        styles["casadi-ipopt"] = ("--", "x")
        for (geometry, method), grp in frame.groupby(["geometry", "method"], sort=False):
            grp = grp[np.isfinite(grp["seconds"].astype(float))].sort_values("N")
            if len(grp):  # colour: geometry; line and marker: method (IPOPT dashed)
                ls, mk = styles[method]
                ax2.loglog(grp["N"], grp["seconds"], ls=ls, marker=mk, color=colours[geometry],
                           label=f"{geometry}: {method}", ms=4)
        ax2.set_xlabel("samples N (T = N s)")
        ax2.set_ylabel("seconds")
        ax2.set_title("Long-T family (continuous_longT.csv)")
        ax2.grid(True, which="both", alpha=0.3)
        ax2.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)


def _mpc_problems(repeats: int, seed: int = 0) -> list[Any]:
    """The perturbed paper windows: ``d0 + U(-0.5, 0.5)`` m, ``eps * U(0.99, 1)``."""
    import dataclasses

    import optnav

    base = optnav.paper_problem()
    rng = np.random.default_rng(seed)
    return [dataclasses.replace(base, d0=base.d0 + float(rng.uniform(-0.5, 0.5)),
                                eps=base.eps * float(rng.uniform(0.99, 1.0)))
            for _ in range(repeats)]


def mpc_resolve(out: Path = DEFAULT_OUT, repeats: int = 100) -> list[dict[str, Any]]:
    """Time warm re-solves of the paper window against cold solves in the same process.

    Returns one row per protocol (``from-base``, ``chain``): medians and 90th percentiles
    of the wall times (ms), the cold median, their ratio, the statuses and the largest gap.
    """
    import os

    import optnav

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    base_plan = optnav.solve(optnav.paper_problem(), method="continuous")
    problems = _mpc_problems(repeats)
    optnav.solve(problems[0], method="continuous", start=base_plan)  # JIT and caches
    load0 = os.getloadavg()[0]
    cold_t: list[float] = []
    warm: dict[str, list[Any]] = {"from-base": [], "chain": []}
    prev = base_plan
    for q in problems:
        t = time.perf_counter()
        cold = optnav.solve(q, method="continuous")
        cold_t.append(time.perf_counter() - t)
        for proto in ("from-base", "chain"):
            t, c = time.perf_counter(), time.process_time()
            plan = optnav.solve(q, method="continuous", start=base_plan if proto == "from-base" else prev)
            dt = time.perf_counter() - t
            warm[proto].append((dt, plan, cold, time.process_time() - c))
            if proto == "chain":
                prev = plan
    load = 0.5 * (load0 + os.getloadavg()[0])
    rows = []
    cold_med = float(np.median(cold_t))
    for proto, res in warm.items():
        ts = np.array([r[0] for r in res])
        gaps = [(r[1].upper_bound - r[1].value) / r[1].value for r in res]
        rows.append({
            "protocol": proto, "repeats": repeats, "median_ms": 1e3 * float(np.median(ts)),
            "p90_ms": 1e3 * float(np.percentile(ts, 90)), "max_ms": 1e3 * float(ts.max()),
            "median_cpu_ms": 1e3 * float(np.median([r[3] for r in res])),
            "cold_median_ms": 1e3 * cold_med, "cold_over_warm": cold_med / float(np.median(ts)),
            "optimal": sum(str(r[1].status) == "optimal" for r in res),
            "warm_converged": sum(str(r[1].info.get("warm", "")).startswith("warm-newton:converged")
                                  for r in res),
            "max_gap": float(max(gaps)),
            "max_value_diff_vs_cold": float(max(abs(r[1].value - r[2].value) / r[2].value
                                                for r in res)),
            "load_average": load,
        })
    _write_mpc(out, rows, warm, cold_t)
    return rows


def _write_mpc(out: Path, rows: list[dict[str, Any]], warm: dict[str, list[Any]],
               cold_t: list[float]) -> None:
    """The MPC tables (CSV/JSON/Markdown) and the histogram of the wall times."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from optnav.io import atomic_write

    write_rows(out, "continuous_mpc", rows, meta={"instance": "paper_problem() perturbed"})
    with atomic_write(out / "continuous_mpc.md") as fh:
        fh.write(markdown_table(pd.DataFrame(rows), digits=4) +
                 "\n![MPC re-solve times](continuous_mpc.png)\n")
    fig, ax = plt.subplots(figsize=(6, 3.5))
    bins = [float(b) for b in np.logspace(-4, 0, 60)]
    for proto, res in warm.items():
        ax.hist([r[0] for r in res], bins=bins, alpha=0.6, label=f"warm ({proto})")
    ax.hist(cold_t, bins=bins, alpha=0.6, label="cold")
    ax.axvline(2e-3, color="k", ls="--", lw=1, label="2 ms target")
    ax.set_xscale("log")
    ax.set_xlabel("wall time per solve (s)")
    ax.set_ylabel("solves")
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_write(out / "continuous_mpc.png", "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)


def _median_row(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """One cell's runs as one row: medians of the times and memory, the run of median wall
    time for the answer (value, bound, status), ``runs`` the count and the time range."""
    ok = [r for r in runs if math.isfinite(r.get("seconds", math.nan))]
    if not ok:
        return {**runs[0], "runs": len(runs), "seconds_min": math.nan, "seconds_max": math.nan}
    ok.sort(key=lambda r: r["seconds"])
    row = dict(ok[(len(ok) - 1) // 2])
    secs = [r["seconds"] for r in ok]
    row.update(runs=len(ok), seconds=float(np.median(secs)), seconds_min=min(secs),
               seconds_max=max(secs),
               cpu_seconds=float(np.median([r.get("cpu_seconds", math.nan) for r in ok])),
               peak_rss_mib=float(np.median([r.get("peak_rss_mib", math.nan) for r in ok])))
    if len(ok) < len(runs):
        row["status"] = f"{row['status']} ({len(runs) - len(ok)} of {len(runs)} runs failed)"
    return row


def run(out: Path = DEFAULT_OUT, quick: bool = False, methods: tuple[str, ...] | None = None,
        repeats: int | None = None) -> list[dict[str, Any]]:
    """Run the benchmark and write its files into ``out``; returns the median rows.

    ``methods`` restricts the methods run (default: all of :data:`LIMITS`); ``repeats`` is
    the number of fresh processes per cell (default :data:`REPEATS`, 1 in quick mode).
    """
    import os

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sizes = QUICK_SIZES if quick else FULL_SIZES
    limits = QUICK_LIMITS if quick else LIMITS
    if methods is not None:
        limits = {**limits, **{m: c for m, c in EXTRA_LIMITS.items() if m in methods}}
    k = repeats if repeats is not None else (1 if quick else REPEATS)
    loads = [os.getloadavg()[0]]
    runs: list[dict[str, Any]] = []
    rows = []
    cells = [(N, method) for N in sizes for method, cap in limits.items()
             if N <= cap and (methods is None or method in methods)]
    # the slowest cells last, so that a run cut short still has every other cell
    cells.sort(key=lambda c: (c in SLOW_CELLS, sizes.index(c[0])))
    for N, method in cells:
        cell = []
        for i in range(min(k, FEWER_RUNS.get((method, N), k))):
            cell.append({**_run_one(method, N, quick), "run": i})
            loads.append(os.getloadavg()[0])
        runs.extend(cell)
        med = _median_row(cell)
        rows.append(med)
        rows.sort(key=lambda r: (sizes.index(r["N"]), list(limits).index(r["method"])))
        # written after every cell: the files always hold the cells finished so far
        write_outputs(out, rows, quick, runs=runs, load=float(np.median(loads)))
        print(f"cell N={N} {method}: median {med['seconds']:.4g} s of {len(cell)}", flush=True)
    return rows


def add_cell(out: Path, method: str, N: int, runs: int = 1) -> dict[str, Any]:
    """Run one cell (``method`` at ``N``, ``runs`` fresh processes) and merge it into the
    tables already in ``out`` (a previous row of that cell is replaced); the table keeps its
    recorded load (its other cells'), each new run records ``load_at_start`` and
    ``load_at_end``. Returns the cell's median row."""
    import os

    out = Path(out)
    old = json.loads((out / "continuous.json").read_text(encoding="utf-8"))
    runs_path = out / "continuous_runs.json"
    old_runs = json.loads(runs_path.read_text(encoding="utf-8"))["rows"] if runs_path.exists() \
        else []
    cell = []
    for i in range(runs):
        start = os.getloadavg()[0]
        cell.append({**_run_one(method, N, False), "run": i, "load_at_start": start,
                     "load_at_end": os.getloadavg()[0]})
    med = _median_row(cell)
    rows = [r for r in old["rows"] if (r["N"], r["method"]) != (N, method)] + [med]
    order = list(LIMITS) + [m for m in EXTRA_LIMITS if m not in LIMITS]
    rows.sort(key=lambda r: (r["N"], order.index(r["method"]) if r["method"] in order else 99))
    all_runs = [r for r in old_runs if (r["N"], r["method"]) != (N, method)] + cell
    write_outputs(out, rows, False, runs=all_runs,
                  load=float(old["meta"].get("load_average_median", math.nan)))
    return med


def _vs_ipopt(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per N: optnav's median time (warm, first call) against CasADi+IPOPT's, and ratios."""
    by = {(r["N"], r["method"]): r for r in rows}
    out = []
    for N in sorted({r["N"] for r in rows}):
        ours, first, ip = by.get((N, "optnav")), by.get((N, "optnav-first-call")), \
            by.get((N, "casadi-ipopt"))
        if ours is None:
            continue
        ip_s = ip["seconds"] if ip is not None and str(ip["status"]).startswith("local") \
            else math.nan
        first_s = first["seconds"] if first is not None else math.nan
        out.append({
            "N": N, "optnav_seconds": ours["seconds"], "optnav_first_call_seconds": first_s,
            "ipopt_seconds": ip_s, "optnav_over_ipopt": ours["seconds"] / ip_s,
            "first_call_over_ipopt": first_s / ip_s,
            "optnav_gap": ours["gap"], "optnav_status": ours["status"],
            "ipopt_value_rel_diff": (ip["value_repaired"] - ours["value"]) / ours["value"]
            if ip is not None else math.nan,
            "runs": f"{ours.get('runs', 1)}/{ip.get('runs', 0) if ip is not None else 0}",
        })
    return out


def write_outputs(out: Path, rows: list[dict[str, Any]], quick: bool,
                  runs: list[dict[str, Any]] | None = None, load: float = math.nan) -> None:
    """Write the CSV/JSON tables, the fit, the Markdown summary and the plot for ``rows``
    (median rows; ``runs`` every run, ``load`` the median 1-minute load average)."""
    import pandas as pd

    from optnav.io import atomic_write

    fit = _fit_exponent(rows)
    ratios = _ratios(rows)
    versus = _vs_ipopt(rows)
    meta = {"mode": "quick" if quick else "full", "fit": fit, "instance": "paper_problem(N=N)",
            "tol": TOL, "load_average_median": load}
    write_rows(out, "continuous", rows, meta=meta)
    if runs is not None:
        write_rows(out, "continuous_runs", runs, meta=meta)
    write_rows(out, "continuous_ratios", ratios, meta=meta)
    write_rows(out, "continuous_vs_ipopt", versus, meta=meta)
    with atomic_write(out / "continuous_fit.json") as fh:
        json.dump(json_clean(fit), fh, indent=1)
        fh.write("\n")
    cols = [c for c in ["N", "method", "runs", "seconds", "seconds_min", "seconds_max",
                        "cpu_seconds", "value", "value_repaired", "upper_bound", "gap",
                        "feasible", "peak_rss_mib", "status"] if c in pd.DataFrame(rows).columns]
    table = pd.DataFrame(rows)[cols]
    exp, exp_cpu = fit.get("exponent"), fit.get("exponent_cpu")
    text = (f"Medians over fresh processes per cell (`runs`), tol {TOL:g} at every N, "
            f"median 1-minute load average {load:.2f} on the 2-core machine during the run.\n\n"
            + (markdown_table(pd.DataFrame(versus), digits=4) + "\n" if versus else "")
            + markdown_table(table, digits=10) + "\n"
            + (markdown_table(pd.DataFrame(ratios), digits=4) if ratios else ""))
    if exp is not None and exp_cpu is not None:
        text += (f"\nFitted time exponent of optnav from N = 1e3 up: wall {exp:.3g}, "
                 f"CPU {exp_cpu:.3g}.\n")
    text += "\n![time against N](continuous_time.png)\n"
    with atomic_write(out / "continuous.md") as fh:
        fh.write(text)
    _plot(rows, out / "continuous_time.png", longt=out / "continuous_longT.csv")


def readme_block(out: Path) -> str:
    """The Markdown block for benchmarks/README.md (the tables of the last run)."""
    path = Path(out) / "continuous.md"
    text = path.read_text(encoding="utf-8") if path.exists() else "_Not run yet._\n"
    try:  # the README sits in benchmarks/: images relative to it
        rel0 = Path(out).resolve().relative_to(Path(__file__).resolve().parent).as_posix()
    except ValueError:
        rel0 = str(out)
    text = ("_Paper window: `python -m benchmarks.continuous --paper-only` (the table below; "
            "`--full` also runs the MPC re-solve and the long-T family). The first table is "
            "the issue's target: optnav's median time against CasADi+IPOPT's at each N, both "
            "from the same start, import and JIT loading excluded; `optnav-first-call` "
            "includes numba's import and cache load._\n\n"
            + text.replace("](continuous_time.png)", f"]({rel0}/continuous_time.png)"))
    longt = Path(out) / "continuous_longT.md"
    if not longt.exists():
        return text
    try:  # the README sits in benchmarks/: images relative to it
        rel = Path(out).resolve().relative_to(Path(__file__).resolve().parent).as_posix()
    except ValueError:
        rel = str(out)
    body = longt.read_text(encoding="utf-8").replace("](continuous_longT", f"]({rel}/continuous_longT")
    return text + "\n" + body


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="tiny sizes, seconds (CI)")
    mode.add_argument("--full", action="store_true", help="N up to 1e6 (default)")
    mode.add_argument("--mpc-only", action="store_true", help="only the MPC re-solve rows")
    mode.add_argument("--longt-only", action="store_true", help="only the long-T family")
    mode.add_argument("--paper-only", action="store_true",
                      help="only the paper-window table (no MPC, no long-T)")
    mode.add_argument("--first-call", action="store_true",
                      help="only the first solve in a process, optnav against IPOPT, N <= 1e4 "
                           "(into OUT/first_call)")
    ap.add_argument("--repeats", type=int, default=None,
                    help=f"fresh processes per cell (default {REPEATS}; 1 with --quick)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="results folder")
    ap.add_argument("--cell", nargs=2, metavar=("METHOD", "N"), default=None,
                    help="run only this cell (e.g. casadi-ipopt 1000000) and merge it into "
                         "the tables in --out (--repeats runs, default 1)")
    args = ap.parse_args(argv)
    from benchmarks.continuous_longt import run_longt

    if args.cell is not None:
        med = add_cell(args.out, args.cell[0], int(args.cell[1]), runs=args.repeats or 1)
        _print_rows([med])
        return 0

    if args.longt_only:
        run_longt(args.out)
        return 0
    if args.paper_only:
        _print_rows(run(args.out, repeats=args.repeats))
        return 0
    if args.first_call:  # into a folder of its own: the main table is not overwritten
        _print_rows(run(args.out / "first_call", repeats=args.repeats,
                        methods=("optnav-first-call", "casadi-ipopt-first-call")))
        return 0
    if args.mpc_only or not args.quick:
        for r in mpc_resolve(args.out, repeats=20 if args.quick else 100):
            print(f"mpc {r['protocol']:<10} median {r['median_ms']:.3f} ms, CPU "
                  f"{r['median_cpu_ms']:.3f} ms (cold "
                  f"{r['cold_median_ms']:.2f} ms, x{r['cold_over_warm']:.1f}), "
                  f"optimal {r['optimal']}/{r['repeats']}, max gap {r['max_gap']:.1e}")
        if args.mpc_only:
            return 0
    rows = run(args.out, quick=args.quick, repeats=args.repeats)
    run_longt(args.out, quick=args.quick)
    _print_rows(rows)
    return 0


def _print_rows(rows: list[dict[str, Any]]) -> None:
    """One line per median row."""
    for r in rows:
        print(f"N={r['N']:>8} {r['method']:<18} {r['seconds']:9.4f} s value={r['value']:.10g} "
              f"gap={r['gap']:.2e} rss={r['peak_rss_mib']:.0f} MiB {r['status']}")


if __name__ == "__main__":
    sys.exit(main())
