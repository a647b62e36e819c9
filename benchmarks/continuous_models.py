"""Model-family continuous benchmark: N = 1e3, long T, every model family optnav represents.

The instance is the long-T family's (:func:`benchmarks.continuous_longt.longt_problem`): the
paper's geometry (``d0 = 50 m, D1 = 10 m, D2 = 110 m, h = 0.3 m/s``) with 1-second sampling,
``T = N``, and eps halfway between the risk of always retreating at the full rate and that
of always approaching (clamped at ``D1``), with one model replaced per case:

* ``acoustic:<preset>``: :meth:`optnav.AcousticReception.preset` (the three presets, each
  calibrated to ``P(60 m) = 0.5`` so that the S-curve falls inside ``[D1, D2]``);
* ``table6``: a 6-point :class:`optnav.TableReception` (PCHIP of a monotone fit);
* ``logistic``: :class:`optnav.models.LogisticReception` (midpoint 50 m, width 8 m);
* ``inv-square``: :class:`optnav.models.PowerRisk` ``10/d^2``;
* ``step``: a :class:`optnav.CallableRisk` step (0.05 below 40 m, 0.01 above) with its jump
  declared (``breakpoints=[40]``), its derivative bounds ``(0, 0)`` and its exact
  (piecewise-linear) antiderivative;
* ``logistic-callable`` / ``inv-square-callable``: the same curves as bare callables (no
  derivative bounds): the rows that show what a model without them can be certified to.

Methods: ``optnav.solve(problem, method="continuous", tol=1e-6)`` (median wall time of 3
runs after a JIT warm-up on N = 50), and CasADi + IPOPT on the same N+1 tent reduction from
10 starts (retreat, approach, hold, half-rate ramp and 6 seeded random rate-feasible walks;
the table as a B-spline interpolant of its PCHIP curve, the step smoothed by a logistic of
width 0.25 m, the ``D2`` cut-off as an ``fmin`` kink), every answer scored by optnav's
evaluator. Each case runs in a fresh process. Writes ``continuous_models.csv/.json/.md``
and ``continuous_models.png`` into ``--out`` (default ``benchmarks/results/continuous``).

Usage: ``python -m benchmarks.continuous_models [--quick] [--out DIR] [--case NAME ...]``.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import statistics
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks import markdown_table, write_rows
from benchmarks.continuous import DEFAULT_OUT, _Box, _evaluate
from optnav._types import FloatArray

CASES = ("acoustic:short-range-hf", "acoustic:medium-range-telemetry", "acoustic:long-range-lf",
         "table6", "logistic", "inv-square", "step", "logistic-callable", "inv-square-callable")
QUICK_CASES = ("table6", "step")
N_DEFAULT = 1000
N_QUICK = 100
IPOPT_STARTS = 10
OPTNAV_REPEATS = 3
#: A case whose first optnav run takes longer than this (seconds) is not repeated.
SLOW_SECONDS = 20.0
TABLE6 = ([10.0, 30.0, 50.0, 70.0, 90.0, 110.0], [0.9, 0.75, 0.5, 0.3, 0.15, 0.05])
STEP_AT, STEP_NEAR, STEP_FAR = 40.0, 0.05, 0.01
#: Width (metres) of the logistic smoothing of the step given to IPOPT (its answers are
#: scored, and repaired when needed, on the exact step).
STEP_SMOOTHING = 0.25


def _step(d: FloatArray) -> FloatArray:
    return np.where(np.asarray(d) < STEP_AT, STEP_NEAR, STEP_FAR)


def _step_antiderivative(x: FloatArray) -> FloatArray:
    x = np.asarray(x, dtype=float)
    return np.where(x < STEP_AT, STEP_NEAR * x, STEP_NEAR * STEP_AT + STEP_FAR * (x - STEP_AT))


def _zero_bound(lo: FloatArray, hi: FloatArray) -> tuple[float, float]:
    return 0.0, 0.0


def _logistic(d: FloatArray) -> FloatArray:
    return 1.0 / (1.0 + np.exp((np.asarray(d) - 50.0) / 8.0))


def _inv_square(d: FloatArray) -> FloatArray:
    return 10.0 / np.asarray(d) ** 2


def case_models(name: str) -> dict[str, Any]:
    """The model changes of case ``name`` (keyword arguments of ``paper_problem``)."""
    import optnav
    from optnav.models import LogisticReception, PowerRisk

    if name.startswith("acoustic:"):
        return {"reception": optnav.AcousticReception.preset(name.split(":", 1)[1],
                                                             nominal_range=60.0)}
    table = {
        "table6": lambda: {"reception": optnav.TableReception(*TABLE6)},
        "logistic": lambda: {"reception": LogisticReception(midpoint=50.0, width=8.0)},
        "inv-square": lambda: {"risk": PowerRisk(scale=10.0, power=2.0)},
        "step": lambda: {"risk": optnav.CallableRisk(
            _step, breakpoints=[STEP_AT], derivative_bound=_zero_bound,
            second_derivative_bound=_zero_bound, antiderivative=_step_antiderivative,
            name="step")},
        "logistic-callable": lambda: {"reception": optnav.CallableReception(
            _logistic, name="logistic")},
        "inv-square-callable": lambda: {"risk": optnav.CallableRisk(
            _inv_square, derivative=lambda d: -20.0 / np.asarray(d) ** 3, name="inv-square")},
    }
    if name not in table:
        raise ValueError(f"unknown case {name!r}; choose from {', '.join(CASES)}")
    return table[name]()


def case_problem(name: str, N: int) -> Any:
    """The long-T instance of case ``name`` with ``N`` samples (``T = N`` seconds)."""
    import optnav
    from optnav.solvers.continuous.reduction import rate_limit, retreat_profile, total_risk

    p = optnav.paper_problem(N=N, T=float(N), eps=1.0, **case_models(name))
    k = np.arange(N + 1.0)
    near = np.maximum(p.D1, p.d0 - k * rate_limit(p))
    return p.replace(eps=0.5 * (total_risk(p, retreat_profile(p)) + total_risk(p, near)))


# -- CasADi + IPOPT ------------------------------------------------------------------------
def _reception_symbolic(ca: Any, P: Any, x: Any) -> Any:
    """``P(x)`` as a CasADi expression (a B-spline of the curve for tables)."""
    kind = getattr(P, "kind", "")
    if kind == "reciprocal":
        return P.scale / (P.offset + x)
    if kind == "logistic" or getattr(P, "name", "") == "logistic":
        mid, width, p0 = getattr(P, "midpoint", 50.0), getattr(P, "width", 8.0), getattr(P, "p0", 1.0)
        return p0 / (1.0 + ca.exp((x - mid) / width))
    if kind == "acoustic" and P.band_method == "narrowband" and P.detection_threshold_db is None:
        ln10 = math.log(10.0)
        tl = 10.0 * P.spreading * ca.log(x) / ln10 + float(P._alpha[0]) * x / 1000.0
        gamma = 10.0 ** ((P._snr0 - tl) / 10.0) * P._ebn0_factor
        ber = (0.5 * (1.0 - ca.erf(ca.sqrt(gamma))) if P.modulation == "bpsk"
               else 0.5 * ca.exp(-gamma / 2))
        return ca.exp(P.packet_bits * ca.log1p(-ber))
    grid = np.linspace(0.0, 400.0, 1601)  # tables (and anything else): a smooth interpolant
    spline = ca.interpolant("P", "bspline", [grid], np.asarray(P(grid), float))
    return spline(x)


def _antiderivative_symbolic(ca: Any, C: Any, x: Any) -> Any:
    """An antiderivative of ``C`` as a CasADi expression."""
    kind, name = getattr(C, "kind", ""), getattr(C, "name", "")
    if kind == "reciprocal":
        return C.scale * ca.log(x)
    if kind == "power" or name == "inv-square":
        k, s = getattr(C, "power", 2.0), getattr(C, "scale", 10.0)
        return s * ca.log(x) if k == 1.0 else s * x ** (1.0 - k) / (1.0 - k)
    if name == "step":  # IPOPT fails on the exact step: a logistic smoothing, width 0.25 m
        w = STEP_SMOOTHING
        return STEP_FAR * x + (STEP_NEAR - STEP_FAR) * (x - w * ca.log1p(ca.exp((x - STEP_AT) / w)))
    raise NotImplementedError(f"no symbolic antiderivative for {C!r}")


def _ipopt_starts(p: Any, n: int) -> list[FloatArray]:
    """Retreat, approach, hold, half-rate ramp, then seeded random rate-feasible walks."""
    from optnav.solvers.continuous.reduction import rate_limit, retreat_profile

    r = rate_limit(p)
    k = np.arange(p.N + 1.0)
    starts = [retreat_profile(p), np.maximum(p.D1, p.d0 - r * k), np.full(p.N + 1, p.d0),
              np.minimum(p.d0 + 0.5 * r * k, p.D2)]
    rng = np.random.default_rng(20261215)
    while len(starts) < n:
        steps = rng.uniform(-r, r, p.N)
        x = np.empty(p.N + 1)
        x[0] = p.d0
        for i, s in enumerate(steps):
            x[i + 1] = min(max(x[i] + s, p.D1), p.D2)
        starts.append(x)
    return starts[:n]


def run_ipopt(p: Any, n_starts: int = IPOPT_STARTS) -> dict[str, Any]:
    """CasADi + IPOPT on the N+1 reduction from ``n_starts`` starts: the best answer that
    optnav's evaluator finds feasible (repaired by optnav when a raw answer is not)."""
    import casadi as ca

    from optnav.solvers.continuous.reduction import repair

    N, r, h, D2 = p.N, p.h * p.delta, p.h, p.D2
    opti = ca.Opti()
    x = opti.variable(N + 1)
    a, b = x[:-1], x[1:]
    m = 0.5 * (a + b + r)

    def G(y: Any) -> Any:
        return _antiderivative_symbolic(ca, p.risk, ca.fmin(y, D2))

    risk = ca.sum1(2.0 * G(m) - G(a) - G(b)) / h
    opti.minimize(-ca.sum1(_reception_symbolic(ca, p.reception, x)))
    opti.subject_to(x[0] == p.d0)
    opti.subject_to(x >= p.D1)
    opti.subject_to(opti.bounded(-r, b - a, r))
    opti.subject_to(risk <= p.eps)
    # bound_relax_factor 0: IPOPT's default relaxes every bound by 1e-8 relative, and its
    # answers then miss the evaluator's tolerance (1e-9) on the rate and the budget
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-10,
                                                  "max_iter": 3000, "bound_relax_factor": 0.0})
    best = {"value": -math.inf, "raw_feasible": 0, "times": [], "statuses": []}
    for x0 in _ipopt_starts(p, n_starts):
        t = time.perf_counter()
        opti.set_initial(x, x0)
        try:
            xv = np.asarray(opti.solve().value(x), float).ravel()
            status = "local"
        except RuntimeError:
            xv = np.asarray(opti.debug.value(x), float).ravel()
            status = "failed"
        best["times"].append(time.perf_counter() - t)
        best["statuses"].append(status)
        value, feasible, _ = _evaluate(p, xv)
        if not feasible:
            value, feasible, _ = _evaluate(p, repair(p, xv))
        else:
            best["raw_feasible"] += 1
        if feasible and value > best["value"]:
            best["value"] = value
    return best


# -- one case ------------------------------------------------------------------------------
def _worker(name: str, N: int, queue: Any) -> None:
    """One case in a fresh process: optnav (warm-up, then median of the repeats) and IPOPT."""
    import optnav

    warnings.simplefilter("ignore", RuntimeWarning)  # overflow warnings of the acoustic presets
    row: dict[str, Any] = {"case": name, "N": N}
    try:
        optnav.solve(case_problem(name, 50), method="continuous", tol=1e-6)
        p = case_problem(name, N)
        row["eps"] = p.eps
        times, plan = [], None
        cpu = []
        for _ in range(OPTNAV_REPEATS):
            t0, c0 = time.perf_counter(), time.process_time()
            plan = optnav.solve(p, method="continuous", tol=1e-6)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            if times[-1] > SLOW_SECONDS:
                break  # a slow case is timed once (the 2-core machine is shared)
        row.update(optnav_runs=len(times), optnav_cpu_seconds=statistics.median(cpu))
        assert plan is not None
        _, feasible, _ = _evaluate(p, np.asarray(plan.distance, float))
        row.update(optnav_seconds=statistics.median(times), optnav_seconds_max=max(times),
                   optnav_value=plan.value, optnav_bound=plan.upper_bound,
                   optnav_gap=(plan.upper_bound - plan.value) / plan.value,
                   optnav_status=str(plan.status), optnav_feasible=feasible)
    except Exception as exc:  # a failure is a result
        row.update(optnav_seconds=math.nan, optnav_value=math.nan, optnav_bound=math.nan,
                   optnav_gap=math.nan, optnav_status=f"error: {type(exc).__name__}: {exc}"[:200])
    try:
        t0 = time.perf_counter()
        ip = run_ipopt(case_problem(name, N))
        row.update(ipopt_seconds=time.perf_counter() - t0,
                   ipopt_median_start_seconds=statistics.median(ip["times"]),
                   ipopt_best_value=ip["value"], ipopt_raw_feasible=ip["raw_feasible"],
                   ipopt_local=sum(s == "local" for s in ip["statuses"]))
    except Exception as exc:
        row.update(ipopt_seconds=math.nan, ipopt_best_value=math.nan,
                   ipopt_status=f"error: {type(exc).__name__}: {exc}"[:200])
    v, iv = row.get("optnav_value", math.nan), row.get("ipopt_best_value", math.nan)
    row["optnav_minus_ipopt_rel"] = (v - iv) / abs(iv) if math.isfinite(iv) and iv else math.nan
    queue.put(row)


def _one(name: str, N: int, quick: bool) -> dict[str, Any]:
    load = os.getloadavg()[0]
    row = _one_run(name, N, quick)
    row["load_at_start"] = load
    return row


def _one_run(name: str, N: int, quick: bool) -> dict[str, Any]:
    if quick:
        box = _Box()
        _worker(name, N, box)
        assert box.item is not None
        return box.item
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_worker, args=(name, N, queue))
    proc.start()
    try:
        row: dict[str, Any] = queue.get(timeout=900.0)
    except Exception:
        row = {"case": name, "N": N, "optnav_status": "timeout (900 s)"}
    proc.join(5)
    if proc.is_alive():
        proc.kill()
        proc.join()
    return row


def run(out: Path = DEFAULT_OUT, quick: bool = False,
        cases: tuple[str, ...] | None = None, append: bool = False) -> list[dict[str, Any]]:
    """Run the cases and write the tables and the plot into ``out``; returns the rows.
    ``append``: the rows of other cases already in ``out``'s JSON are kept (in case order)
    and the load recorded is the larger of theirs and this run's."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cases = cases or (QUICK_CASES if quick else CASES)
    N = N_QUICK if quick else N_DEFAULT
    load0 = os.getloadavg()[0]
    rows = []
    for name in cases:
        rows.append(_one(name, N, quick))
        r = rows[-1]
        print(f"models {name:<32} N={N} optnav {r.get('optnav_seconds', math.nan):6.2f} s "
              f"gap={r.get('optnav_gap', math.nan):.2e} {r.get('optnav_status', '')} | "
              f"ipopt {r.get('ipopt_seconds', math.nan):6.2f} s "
              f"rel diff {r.get('optnav_minus_ipopt_rel', math.nan):+.2e}", flush=True)
    load = 0.5 * (load0 + os.getloadavg()[0])
    old = out / "continuous_models.json"
    if append and old.exists():
        import json

        data = json.loads(old.read_text(encoding="utf-8"))
        done = {r["case"] for r in rows}
        rows = rows + [r for r in data["rows"] if r["case"] not in done]
        rows.sort(key=lambda r: CASES.index(r["case"]) if r["case"] in CASES else len(CASES))
        load = max(load, float(data["meta"].get("load_average", 0.0)))
    write(out, rows, quick, load)
    return rows


COLUMNS = ["case", "N", "optnav_seconds", "optnav_cpu_seconds", "optnav_runs", "optnav_value",
           "optnav_bound", "optnav_gap", "optnav_status", "ipopt_seconds",
           "ipopt_median_start_seconds", "ipopt_best_value", "ipopt_local", "ipopt_raw_feasible",
           "optnav_minus_ipopt_rel", "load_at_start"]


def write(out: Path, rows: list[dict[str, Any]], quick: bool, load: float) -> None:
    """``continuous_models.csv/.json/.md`` and ``continuous_models.png``."""
    meta = {"mode": "quick" if quick else "full", "load_average": load,
            "family": "longt_problem geometry (paper, T=N, eps halfway), one model replaced",
            "ipopt_starts": IPOPT_STARTS, "optnav_repeats": OPTNAV_REPEATS}
    write_rows(out, "continuous_models", rows, meta=meta)
    render(out, rows, load)


def render(out: Path, rows: list[dict[str, Any]], load: float) -> None:
    """``continuous_models.md`` and ``continuous_models.png`` from the rows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from optnav.io import atomic_write

    frame = pd.DataFrame(rows)
    table = frame[[c for c in COLUMNS if c in frame.columns]]
    sizes = sorted({int(r["N"]) for r in rows})
    text = (f"### Model families (N = {', '.join(map(str, sizes))}, T = N, eps halfway)\n\n"
            "`python -m benchmarks.continuous_models` (`results/continuous/continuous_models.*`). "
            "The long-T instance (paper geometry, 1-second sampling, eps halfway between always "
            "retreating and always approaching) with one model replaced per case. `optnav`: "
            f"`optnav.solve(method=\"continuous\", tol=1e-6)`, median of {OPTNAV_REPEATS} runs "
            f"after a warm-up (one run when it takes over {SLOW_SECONDS:.0f} s; wall and CPU seconds); "
            "`optnav_gap` = (bound - value)/value. `ipopt`: CasADi + IPOPT on the "
            f"same N+1 reduction from {IPOPT_STARTS} starts (total time; the best answer within "
            "1e-9 of every constraint by `benchmarks.continuous._evaluate`, repaired by optnav "
            "when not; a table is given to IPOPT as a B-spline of its curve, the step as a "
            "logistic smoothing of width 0.25 m). `optnav_minus_ipopt_rel` >= 0: optnav is not "
            "below the best IPOPT start (a few 1e-12 below it on acoustic long-range-lf: a "
            "local inaccuracy of optnav's primal inside its certified gap; the final budget "
            "pull uses the budget left, 1.1e-7 -> 1.1e-10 of eps, but that is worth only "
            "2e-12 of value there). Wall times at a high load: compare the CPU column. "
            "The `-callable` rows "
            "are the same curves without derivative bounds: "
            "their cells get first-order bounds only.\n\n"
            f"Load average during the run: {load:.1f} (2 cores shared with other jobs).\n\n"
            + markdown_table(table, digits=8) + "\n"
            + "\n![model families: time and gap](continuous_models.png)\n")
    with atomic_write(out / "continuous_models.md") as fh:
        fh.write(text)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9.5, 4.2))
    names = [str(r["case"]) for r in rows]
    y = np.arange(len(rows))
    ax1.barh(y - 0.2, [_num(r.get("optnav_seconds")) for r in rows], 0.4, label="optnav")
    ax1.barh(y + 0.2, [_num(r.get("ipopt_seconds")) for r in rows], 0.4,
             label=f"IPOPT ({IPOPT_STARTS} starts)")
    ax1.set_yticks(y, names, fontsize=7)
    ax1.set_xscale("log")
    ax1.set_xlabel("wall seconds")
    ax1.legend(fontsize=7)
    gaps = [max(_num(r.get("optnav_gap")), 1e-12) for r in rows]
    ax2.barh(y, gaps, 0.5, color="tab:green")
    ax2.axvline(1e-6, color="k", ls=":", lw=1)
    ax2.set_yticks(y, [""] * len(rows))
    ax2.set_xscale("log")
    ax2.set_xlabel("certified relative gap (1e-6 target dotted)")
    fig.suptitle(f"Model families at N = {rows[0]['N'] if rows else ''}, T = N", fontsize=9)
    fig.tight_layout()
    with atomic_write(out / "continuous_models.png", "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)


def _num(v: Any) -> float:
    """A float of a row's entry (``nan`` for a missing one: the JSON stores NaN as null)."""
    return math.nan if v is None else float(v)


def readme_block(out: Path) -> str:
    """The README block: the Markdown of the last run (``out`` or ``out / "continuous"``)."""
    out = Path(out)
    for folder in (out, out / "continuous"):
        path = folder / "continuous_models.md"
        if path.exists():
            text = path.read_text(encoding="utf-8")
            try:  # the README sits in benchmarks/: images relative to it
                rel = folder.resolve().relative_to(Path(__file__).resolve().parent).as_posix()
                text = text.replace("](continuous_models.png)", f"]({rel}/continuous_models.png)")
            except ValueError:
                pass
            return text
    return "_Not run yet._\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help=f"N = {N_QUICK}, two cases, in-process")
    mode.add_argument("--full", action="store_true", help="every case at N = 1e3 (default)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="results folder")
    ap.add_argument("--case", action="append", choices=CASES, help="only these cases (repeatable)")
    ap.add_argument("--append", action="store_true",
                    help="keep the other cases' rows of the .json in --out (re-run only --case)")
    ap.add_argument("--render-only", action="store_true",
                    help="run nothing: rewrite the .md and .png from the .json in --out")
    args = ap.parse_args(argv)
    if args.render_only:
        import json

        data = json.loads((args.out / "continuous_models.json").read_text(encoding="utf-8"))
        render(args.out, data["rows"], float(data["meta"].get("load_average", math.nan)))
        return 0
    run(args.out, quick=args.quick, cases=tuple(args.case) if args.case else None,
        append=args.append)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
