"""Continuous benchmark: optnav's certified solver against the tools a user would pick instead.

Instance: the paper's window (d0 = 50 m, T = 50 s, eps = 0.95, P = 1/(1.2+d), C = 1/d) with
``N`` samples, ``N`` from 1e2 (1e3) to 1e6. Methods, each given its best formulation:

``optnav-newton``   :func:`optnav.solve_continuous` (Lagrangian barrier Newton + certificate);
``optnav-cvxpy``    the same with the cvxpy/Clarabel convex-concave backend (small N);
``cvxpy-naive-ccp`` a plain convex-concave loop a cvxpy user would write: samples joined by
                    straight lines, risk by the trapezoid rule with ``inv_pos`` (conservative
                    for convex C), P linearised, re-solved until the value stalls;
``casadi-ipopt``    CasADi Opti + IPOPT on the exact N+1 reduction with the closed-form tent risk
                    (its best formulation: N+1 variables, smooth closed-form constraints,
                    derivatives by CasADi's automatic differentiation), a local optimum
                    without a bound;
``scipy-slsqp``     SLSQP on the same reduction (dense; small N only).

Every answer is re-evaluated by optnav's independent evaluator (value, exact risk along the
returned path, feasibility); peers' values are reported as returned with a ``feasible`` flag.
Each run is a fresh process (spawn) reporting its own peak resident memory.

Writes into ``--out`` (default ``benchmarks/results/continuous``): ``continuous.csv/.json``
(``N, method, seconds, cpu_seconds, value, value_repaired, upper_bound, gap, feasible,
peak_rss_mib, status``; ``value_repaired`` is a peer's value after the repair optnav applies to
its own samples (rates clipped, then pulled toward the retreat profile until the exact budget
holds); ``cpu_seconds`` is the process CPU time, fairer than wall time on a shared machine),
``continuous_ratios.csv`` (peer time / optnav time and value difference per N),
``continuous_fit.json`` (fitted time exponent of optnav from 1e3 up), ``continuous.md`` and
``continuous_time.png`` (log-log time against N, all methods).

MPC re-solve (``mpc_resolve``, also alone with ``--mpc-only``): the paper window (N = 50)
re-solved with ``start=`` a previous plan after a change of ``d0`` by U(-0.5, 0.5) m and of
``eps`` by U(-1 %, 0); ``from-base`` starts every re-solve from the base plan, ``chain``
from the previous re-solve (as a closed loop would). The cold solve of each perturbed
window runs in the same process as the baseline. Writes ``continuous_mpc.csv/.json/.md``
and ``continuous_mpc.png`` (time histogram).

Usage: ``python -m benchmarks.continuous [--quick | --full | --mpc-only] [--out DIR]``.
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
LIMITS = {"optnav-newton": 1_000_000, "optnav-cvxpy": 100, "cvxpy-naive-ccp": 1000,
          "casadi-ipopt": 100_000, "scipy-slsqp": 100}
QUICK_LIMITS = {"optnav-newton": 30, "optnav-cvxpy": 30, "cvxpy-naive-ccp": 30,
                "casadi-ipopt": 30, "scipy-slsqp": 30}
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
    opti.set_initial(x, p.d0 + 0.5 * r * np.arange(N + 1))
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
    y0 = p.d0 + 0.5 * r * np.arange(1, N + 1)
    res = minimize(f, y0, jac=fg, constraints=cons, bounds=[(p.D1, None)] * N, method="SLSQP",
                   options={"maxiter": 100 if quick else 1000, "ftol": 1e-14})
    return {"x": full(res.x), "iterations": int(res.nit), "status": "local" if res.success else "failed"}


def _worker(method: str, N: int, quick: bool, queue: Any) -> None:
    import optnav

    p = optnav.paper_problem(N=N)
    tol = 1e-6 if N <= 10_000 else 1e-4
    t0 = time.perf_counter()
    c0 = time.process_time()
    row: dict[str, Any] = {"N": N, "method": method}
    try:
        if method.startswith("optnav"):
            backend = "newton" if method == "optnav-newton" else "cvxpy"
            iters = 200 if backend == "newton" else (10 if quick else 60)
            plan = optnav.solve(p, method="continuous", tol=tol, backend=backend, max_iterations=iters)
            seconds = time.perf_counter() - t0
            plan.verify()
            row.update(seconds=seconds, value=plan.value, upper_bound=plan.upper_bound,
                       gap=plan.gap, feasible=True, value_repaired=plan.value,
                       status=str(plan.status),
                       iterations=plan.iterations)
        else:
            runner = {"cvxpy-naive-ccp": lambda: _naive_ccp(p, quick), "casadi-ipopt": lambda: _casadi(p),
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
    except ImportError as exc:
        row.update(seconds=math.nan, value=math.nan, upper_bound=math.nan, gap=math.nan,
                   feasible=False, status=f"missing ({exc.name})", iterations=0)
    except Exception as exc:  # a peer failing is a result, not a crash of the benchmark
        row.update(seconds=time.perf_counter() - t0, value=math.nan, upper_bound=math.nan,
                   gap=math.nan, feasible=False, status=f"error: {type(exc).__name__}: {exc}"[:200],
                   iterations=0)
    row["cpu_seconds"] = time.process_time() - c0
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


def _fit_exponent(rows: list[dict[str, Any]], method: str = "optnav-newton") -> dict[str, Any]:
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
    base = {r["N"]: r for r in rows if r["method"] == "optnav-newton" and math.isfinite(r["seconds"])}
    out = []
    for r in rows:
        b = base.get(r["N"])
        if b is None or r["method"] == "optnav-newton":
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


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from optnav.io import atomic_write

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for method in dict.fromkeys(r["method"] for r in rows):
        pts = sorted((r["N"], r["seconds"]) for r in rows
                     if r["method"] == method and math.isfinite(r["seconds"]))
        if pts:
            ax.loglog([n for n, _ in pts], [s for _, s in pts], "o-", label=method)
    ax.set_xlabel("samples N")
    ax.set_ylabel("seconds (one fresh process each)")
    ax.set_title("Continuous problem, paper window: time against N")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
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
            t = time.perf_counter()
            plan = optnav.solve(q, method="continuous", start=base_plan if proto == "from-base" else prev)
            dt = time.perf_counter() - t
            warm[proto].append((dt, plan, cold))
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
    bins = np.logspace(-4, 0, 60)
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


def run(out: Path = DEFAULT_OUT, quick: bool = False,
        methods: tuple[str, ...] | None = None) -> list[dict[str, Any]]:
    """Run the benchmark and write its files into ``out``; returns the rows.

    ``methods`` restricts the methods run (default: all of :data:`LIMITS`).
    """


    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sizes = QUICK_SIZES if quick else FULL_SIZES
    limits = QUICK_LIMITS if quick else LIMITS
    rows = []
    for N in sizes:
        for method, cap in limits.items():
            if N <= cap and (methods is None or method in methods):
                rows.append(_run_one(method, N, quick))
    write_outputs(out, rows, quick)
    return rows


def write_outputs(out: Path, rows: list[dict[str, Any]], quick: bool) -> None:
    """Write the CSV/JSON tables, the fit, the Markdown summary and the plot for ``rows``."""
    import pandas as pd

    from optnav.io import atomic_write

    fit = _fit_exponent(rows)
    ratios = _ratios(rows)
    meta = {"mode": "quick" if quick else "full", "fit": fit, "instance": "paper_problem(N=N)"}
    write_rows(out, "continuous", rows, meta=meta)
    write_rows(out, "continuous_ratios", ratios, meta=meta)
    with atomic_write(out / "continuous_fit.json") as fh:
        json.dump(json_clean(fit), fh, indent=1)
        fh.write("\n")
    cols = ["N", "method", "seconds", "cpu_seconds", "value", "value_repaired", "upper_bound",
            "gap", "feasible", "peak_rss_mib", "status"]
    table = pd.DataFrame(rows)[cols]
    exp, exp_cpu = fit.get("exponent"), fit.get("exponent_cpu")
    text = (markdown_table(table, digits=10) + "\n" +
            (markdown_table(pd.DataFrame(ratios), digits=4) if ratios else "") +
            f"\nFitted time exponent of optnav-newton from N = 1e3 up: wall {exp:.3g}, "
            f"CPU {exp_cpu:.3g}.\n\n![time against N](continuous_time.png)\n"
            if exp is not None and exp_cpu is not None else "\n")
    with atomic_write(out / "continuous.md") as fh:
        fh.write(text)
    _plot(rows, out / "continuous_time.png")


def readme_block(out: Path) -> str:
    """The Markdown block for benchmarks/README.md (the tables of the last run)."""
    path = Path(out) / "continuous.md"
    text = path.read_text(encoding="utf-8") if path.exists() else "_Not run yet._\n"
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
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="results folder")
    args = ap.parse_args(argv)
    from benchmarks.continuous_longt import run_longt

    if args.longt_only:
        run_longt(args.out)
        return 0
    if args.mpc_only or not args.quick:
        for r in mpc_resolve(args.out, repeats=20 if args.quick else 100):
            print(f"mpc {r['protocol']:<10} median {r['median_ms']:.3f} ms (cold "
                  f"{r['cold_median_ms']:.2f} ms, x{r['cold_over_warm']:.1f}), "
                  f"optimal {r['optimal']}/{r['repeats']}, max gap {r['max_gap']:.1e}")
        if args.mpc_only:
            return 0
    rows = run(args.out, quick=args.quick)
    run_longt(args.out, quick=args.quick)
    for r in rows:
        print(f"N={r['N']:>8} {r['method']:<16} {r['seconds']:9.3f} s value={r['value']:.10g} "
              f"gap={r['gap']:.2e} rss={r['peak_rss_mib']:.0f} MiB {r['status']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
