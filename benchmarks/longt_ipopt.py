"""CasADi + IPOPT on the exact N+1 tent reduction, the long-T family's local peer.

The reduction is optnav's own (``optnav.solvers.continuous.reduction``): samples ``x``
(N+1,) metres, ``x[0] = d0``, ``x >= D1``, ``|x[k+1] - x[k]| <= h delta`` and the exact
tent risk with the cut-off at ``D2`` (``C(d) = s/d`` below ``D2``, ``0`` above), maximise
``sum_k P(x[k])``. For a tent from ``a`` to ``b`` with apex ``m = (a + b + h delta)/2``

    c(a, b) = (s/h) [log1p(da / min(a, D2)) + log1p(db / min(b, D2))],
    da = max(0, min((b - a + h delta)/2, D2 - a)),  db likewise,

which is ``(2 G(min(m, D2)) - G(min(a, D2)) - G(min(b, D2)))/h`` with
``G(x) = s log x`` written from the samples' difference (no cancellation, the same digits as
``reduction.tent_risk``). It is exact, and it is not smooth at ``D2`` (the risk rate jumps
there). The kink that matters is the convex one of ``-G(min(a, D2))`` at ``a = D2``, exactly
where optimal paths hold: IPOPT on this ``fmin`` form (formulations ``dense`` and ``banded``)
ran into its iteration limit from every start on the beyond-D2 geometry at N = 100 and ended
4 % below its phase-profile start on the paper geometry at N = 1e4.

The ``lifted`` formulations replace each ``min(x[k], D2)`` by a variable ``w[k]`` with
``D1 <= w[k] <= D2`` and ``w[k] <= x[k]``: since ``G`` increases, the lifted risk is at least
the exact one (a lifted-feasible path is feasible) and equal to it at ``w = min(x, D2)``,
where an optimum puts ``w`` (raising ``w`` only lowers the risk); the holds at ``D2`` are
then smooth points. The remaining kink, ``min(m, D2)`` of a tent's apex, is concave and is
met only by the few tents whose apex crosses ``D2``; no smooth lifting exists for it (the
apex enters the budget as ``2 min(G(m), G(D2))``, which an epigraph cannot lift).

Budget: ``dense`` / ``lifted`` have one budget row over every piece (a dense row in the KKT
matrix, and a build that grows about as N^2); ``banded`` / ``lifted-banded`` carry a running
risk ``s[k+1] = s[k] + c(...)``, ``s[N] <= eps`` (every row local, build linear in N;
``constr_viol_tol`` 1e-12 so that the N equalities do not add up to a budget overrun). The
graph is one SX function of a piece mapped over the N pieces (``Function.map``) inside an MX
problem (not expanded: expanding to SX builds superlinearly). The benchmark uses
``lifted-banded``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from optnav._types import FloatArray

#: IPOPT options chosen by measurement on N = 1e3 and 1e4 with the ``fmin`` formulations
#: (``python -m benchmarks.longt_ipopt --tune``: ``continuous_longT_ipopt_tuning.csv``;
#: adaptive mu took 31-133 iterations where monotone took 641-723 on the paper geometry;
#: ``bound_relax_factor`` 0 because IPOPT's default 1e-8 relaxation left answers 1e-8 over
#: eps, beyond the evaluator's 1e-9); ``constr_viol_tol`` 1e-12 for the running risk.
IPOPT_OPTIONS: dict[str, Any] = {
    "linear_solver": "mumps",
    "hessian_approximation": "exact",
    "mu_strategy": "adaptive",
    "tol": 1e-8,
    "bound_relax_factor": 0.0,
    "constr_viol_tol": 1e-12,
    "acceptable_tol": 1e-6,
    "acceptable_iter": 10,
    "max_iter": 3000,
    "print_level": 0,
    "sb": "yes",
}


def _piece_risk(ca: Any, problem: Any) -> Any:
    """SX function ``(a, b) -> c(a, b)`` of one tent (exact, cut off at ``D2``)."""
    p = problem
    s = p.risk.reciprocal_scale
    if s is None:
        raise ValueError("the IPOPT peer needs a reciprocal risk (C = s/d)")
    r, h, D2 = p.h * p.delta, p.h, p.D2
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    da = ca.fmax(0.0, ca.fmin(0.5 * (b - a + r), D2 - a))
    db = ca.fmax(0.0, ca.fmin(0.5 * (a - b + r), D2 - b))
    c = (s / h) * (ca.log1p(da / ca.fmin(a, D2)) + ca.log1p(db / ca.fmin(b, D2)))
    return ca.Function("c", [a, b], [c])


def _piece_risk_lifted(ca: Any, problem: Any) -> Any:
    """SX function ``(a, b, wa, wb) -> (s/h)[log(min(m, D2)/wa) + log(min(m, D2)/wb)]`` with
    the lifted samples ``w <= min(x, D2)``: at least the exact risk (G increases), equal to it
    when ``w = min(x, D2)``, where an optimum puts it; smooth at holds at D2."""
    p = problem
    s = p.risk.reciprocal_scale
    if s is None:
        raise ValueError("the IPOPT peer needs a reciprocal risk (C = s/d)")
    r, h, D2 = p.h * p.delta, p.h, p.D2
    a, b, wa, wb = (ca.SX.sym(n) for n in ("a", "b", "wa", "wb"))
    da = ca.fmin(0.5 * (b - a + r) + (a - wa), D2 - wa)
    db = ca.fmin(0.5 * (a - b + r) + (b - wb), D2 - wb)
    c = (s / h) * (ca.log1p(da / wa) + ca.log1p(db / wb))
    return ca.Function("c_lifted", [a, b, wa, wb], [c])


def _reception(ca: Any, problem: Any) -> Any:
    """SX function ``x -> P(x)`` for the reciprocal and exponential receptions."""
    P = problem.reception
    x = ca.SX.sym("x")
    if hasattr(P, "offset"):
        expr = getattr(P, "scale", 1.0) / (P.offset + x)
    elif hasattr(P, "length"):
        expr = P.p0 * ca.exp(-x / P.length)
    else:
        raise ValueError(f"the IPOPT peer has no closed form for {type(P).__name__}")
    return ca.Function("P", [x], [expr])


def symbolic_total_risk(problem: Any, x: FloatArray, lifted: bool = False) -> float:
    """The CasADi graph's risk of samples ``x`` (N+1,), summed with ``math.fsum``: checked
    against ``reduction.total_risk`` in the tests. ``lifted``: the lifted pieces at
    ``w = min(x, D2)``."""
    import casadi as ca

    xx = np.asarray(x, float)
    n = xx.size - 1
    if lifted:
        w = np.minimum(xx, problem.D2)
        c = _piece_risk_lifted(ca, problem).map(n)
        out = c(xx[:-1][None, :], xx[1:][None, :], w[:-1][None, :], w[1:][None, :])
    else:
        out = _piece_risk(ca, problem).map(n)(xx[:-1][None, :], xx[1:][None, :])
    return math.fsum(np.asarray(out).ravel())


def build(problem: Any, formulation: str = "lifted-banded", options: dict[str, Any] | None = None,
          graph: str = "mx") -> dict[str, Any]:
    """The IPOPT solver of the reduction and its bounds.

    Parameters
    ----------
    problem : DistanceProblem
    formulation : {"lifted-banded", "lifted", "banded", "dense"}
        Lifted cut-off (``w <= min(x, D2)``) or ``fmin``; running-risk variables (banded
        KKT) or one budget row.
    options : dict, optional
        IPOPT options replacing :data:`IPOPT_OPTIONS` entries.
    graph : {"mx", "sx"}
        ``mx``: the mapped piece functions stay an MX graph (derivatives of the map are maps);
        ``sx``: expanded to one SX graph.

    Returns
    -------
    dict
        ``solver`` (casadi.Function), ``lbx, ubx, lbg, ubg`` (arrays), ``n`` (N+1), the
        ``formulation`` and ``build_seconds`` (wall).
    """
    import casadi as ca

    t0 = time.perf_counter()
    p = problem
    N, r = p.N, p.h * p.delta
    cmap = _piece_risk(ca, p).map(N)
    pmap = _reception(ca, p).map(N + 1)
    x = ca.MX.sym("x", N + 1)
    a, b = x[:-1].T, x[1:].T
    pieces = cmap(a, b)
    f = -ca.sum2(pmap(x.T))
    lbx = np.full(N + 1, p.D1)
    ubx = np.full(N + 1, np.inf)
    lbx[0] = ubx[0] = p.d0
    if formulation == "dense":
        g = ca.vertcat((b - a).T, ca.sum2(pieces))
        lbg = np.concatenate([np.full(N, -r), [-np.inf]])
        ubg = np.concatenate([np.full(N, r), [p.eps]])
        z = x
    elif formulation == "banded":
        # z interleaves (x[k], s[k]) so the KKT matrix stays banded in the given order.
        z = ca.MX.sym("z", 2 * (N + 1))
        xs = ca.reshape(z, 2, N + 1)
        x_, s_ = xs[0, :], xs[1, :]
        pieces = cmap(x_[:-1], x_[1:])
        f = -ca.sum2(pmap(x_))
        g = ca.reshape(ca.vertcat(x_[1:] - x_[:-1], s_[1:] - s_[:-1] - pieces), 2 * N, 1)
        lbg = np.ravel(np.vstack([np.full(N, -r), np.zeros(N)]), order="F")
        ubg = np.ravel(np.vstack([np.full(N, r), np.zeros(N)]), order="F")
        lbx = np.ravel(np.vstack([lbx, np.zeros(N + 1)]), order="F")
        ubx = np.ravel(np.vstack([ubx, np.full(N + 1, p.eps)]), order="F")
        ubx[1] = 0.0  # s[0] = 0
    elif formulation == "lifted":
        # z interleaves (x[k], w[k]), w <= x and w <= D2: the cut-off without a kink at holds
        z = ca.MX.sym("z", 2 * (N + 1))
        xw = ca.reshape(z, 2, N + 1)
        x_, w_ = xw[0, :], xw[1, :]
        lmap = _piece_risk_lifted(ca, p).map(N)
        pieces = lmap(x_[:-1], x_[1:], w_[:-1], w_[1:])
        f = -ca.sum2(pmap(x_))
        g = ca.vertcat((x_[1:] - x_[:-1]).T, (x_ - w_).T, ca.sum2(pieces))
        lbg = np.concatenate([np.full(N, -r), np.zeros(N + 1), [-np.inf]])
        ubg = np.concatenate([np.full(N, r), np.full(N + 1, np.inf), [p.eps]])
        lbx = np.ravel(np.vstack([lbx, np.full(N + 1, p.D1)]), order="F")
        ubx = np.ravel(np.vstack([ubx, np.full(N + 1, p.D2)]), order="F")
    elif formulation == "lifted-banded":
        # z interleaves (x[k], w[k], s[k]): the lifted cut-off and a running risk
        z = ca.MX.sym("z", 3 * (N + 1))
        xws = ca.reshape(z, 3, N + 1)
        x_, w_, s_ = xws[0, :], xws[1, :], xws[2, :]
        lmap = _piece_risk_lifted(ca, p).map(N)
        pieces = lmap(x_[:-1], x_[1:], w_[:-1], w_[1:])
        f = -ca.sum2(pmap(x_))
        g = ca.vertcat(ca.reshape(ca.vertcat(x_[1:] - x_[:-1], s_[1:] - s_[:-1] - pieces),
                                  2 * N, 1), (x_ - w_).T)
        lbg = np.concatenate([np.ravel(np.vstack([np.full(N, -r), np.zeros(N)]), order="F"),
                              np.zeros(N + 1)])
        ubg = np.concatenate([np.ravel(np.vstack([np.full(N, r), np.zeros(N)]), order="F"),
                              np.full(N + 1, np.inf)])
        lbx = np.ravel(np.vstack([lbx, np.full(N + 1, p.D1), np.zeros(N + 1)]), order="F")
        ubx = np.ravel(np.vstack([ubx, np.full(N + 1, p.D2), np.full(N + 1, p.eps)]),
                       order="F")
        ubx[2] = 0.0  # s[0] = 0
    else:
        raise ValueError("formulation must be 'banded', 'dense', 'lifted' or 'lifted-banded', "
                         f"got {formulation!r}")
    opts = {**IPOPT_OPTIONS, **(options or {})}
    solver = ca.nlpsol("ipopt_longt", "ipopt", {"x": z, "f": f, "g": g},
                       {"expand": graph == "sx", "print_time": False, "ipopt": opts})
    return {"solver": solver, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg, "n": N + 1,
            "formulation": formulation, "build_seconds": time.perf_counter() - t0,
            "problem": p}


def _initial(nlp: dict[str, Any], x0: FloatArray) -> FloatArray:
    """The solver's start from samples ``x0`` (the running risk of ``x0`` for ``banded``)."""
    if nlp["formulation"] == "dense":
        return np.asarray(x0, float)
    xx = np.asarray(x0, float)
    if nlp["formulation"] == "lifted":
        return np.ravel(np.vstack([xx, np.minimum(xx, nlp["problem"].D2)]), order="F")
    from optnav.solvers.continuous.reduction import tent_risk

    p = nlp["problem"]
    s = np.concatenate([[0.0], np.cumsum(tent_risk(p, xx[:-1], xx[1:]))])
    if nlp["formulation"] == "lifted-banded":
        return np.ravel(np.vstack([xx, np.minimum(xx, p.D2), s]), order="F")
    return np.ravel(np.vstack([xx, s]), order="F")


def solve_from(nlp: dict[str, Any], x0: FloatArray) -> dict[str, Any]:
    """One IPOPT run from samples ``x0`` (N+1,) metres: its samples, IPOPT's return status,
    iteration count and wall seconds (the time limit is the build's ``max_wall_time``)."""
    solver = nlp["solver"]
    t = time.perf_counter()
    kw = dict(x0=_initial(nlp, x0), lbx=nlp["lbx"], ubx=nlp["ubx"], lbg=nlp["lbg"],
              ubg=nlp["ubg"])
    sol = solver(**kw)
    seconds = time.perf_counter() - t
    stats = solver.stats()
    z = np.asarray(sol["x"], float).ravel()
    step = {"dense": 1, "banded": 2, "lifted": 2, "lifted-banded": 3}[nlp["formulation"]]
    x = z[0::step]
    return {"x": x, "ipopt_status": str(stats.get("return_status")),
            "success": bool(stats.get("success")), "iterations": int(stats.get("iter_count", -1)),
            "seconds": seconds}


def tune(sizes: tuple[int, ...] = (1000, 10_000),
         geometries: tuple[str, ...] = ("paper", "exp-reception"),
         max_wall: float = 60.0, lifted: bool = False) -> list[dict[str, Any]]:
    """The measurements behind :data:`IPOPT_OPTIONS`: each formulation and ``mu_strategy``
    (and ``tol``) from the phase start (and the retreat start at N = 1e3), wall seconds,
    iterations, IPOPT status and the evaluator's value and feasibility, one row per run."""
    import os

    from benchmarks.continuous import _evaluate
    from benchmarks.continuous_longt import longt_problem
    from optnav.solvers.continuous.certificate.phases import phase_primal
    from optnav.solvers.continuous.reduction import retreat_profile

    variants: list[tuple[str, dict[str, Any]]] = [
        ("dense", {"mu_strategy": "adaptive"}), ("dense", {"mu_strategy": "monotone"}),
                ("banded", {"mu_strategy": "adaptive"}), ("banded", {"mu_strategy": "monotone"}),
                ("dense", {"mu_strategy": "adaptive", "tol": 1e-10}),
                ("dense", {"mu_strategy": "adaptive", "bound_relax_factor": 1e-8})]
    if lifted:  # the benchmark's formulation, after the fmin forms' failures at D2
        variants = [("lifted-banded", {"mu_strategy": "adaptive"}),
                    ("lifted-banded", {"mu_strategy": "monotone"})]
    rows = []
    for g in geometries:
        for N in sizes:
            p = longt_problem(g, N)
            starts = {"phase": phase_primal(p)[0][2]}
            if N <= 1000:
                starts["retreat"] = retreat_profile(p)
            for form, opts in variants:
                nlp = build(p, form, {**opts, "max_wall_time": max_wall})
                for name, x0 in starts.items():
                    out = solve_from(nlp, x0)
                    value, feasible, risk = _evaluate(p, out["x"])
                    rows.append({"geometry": g, "N": N, "formulation": form,
                                 "options": ", ".join(f"{k}={v}" for k, v in opts.items()),
                                 "start": name, "build_seconds": nlp["build_seconds"],
                                 "seconds": out["seconds"], "iterations": out["iterations"],
                                 "ipopt_status": out["ipopt_status"], "value": value,
                                 "feasible": feasible, "risk_over_eps_minus_1": risk / p.eps - 1,
                                 "load_average": os.getloadavg()[0]})
                    print(rows[-1], flush=True)
    return rows


def build_scaling(sizes: tuple[int, ...] = (20_000, 50_000, 100_000, 200_000),
                  geometry: str = "exp-reception") -> list[dict[str, Any]]:
    """Build cost of each formulation against N: wall and CPU seconds of ``build`` and of a
    first call with ``max_iter = 0`` (IPOPT's set-up, the first evaluations and MUMPS'
    analysis), peak RSS after both. The dense budget row makes both grow about as N^2."""
    import os
    import resource

    from benchmarks.continuous_longt import longt_problem

    rows = []
    for N in sizes:
        p = longt_problem(geometry, N)
        for form in ("dense", "banded"):
            c0 = time.process_time()
            nlp = build(p, form, {"max_iter": 0})
            c1 = time.process_time()
            t1 = time.perf_counter()
            nlp["solver"](x0=_initial(nlp, p.d0 + p.h * p.delta * np.arange(N + 1.0)),
                          lbx=nlp["lbx"], ubx=nlp["ubx"], lbg=nlp["lbg"], ubg=nlp["ubg"])
            rows.append({"geometry": geometry, "N": N, "formulation": form,
                         "build_seconds": nlp["build_seconds"], "build_cpu_seconds": c1 - c0,
                         "first_call_seconds": time.perf_counter() - t1,
                         "first_call_cpu_seconds": time.process_time() - c1,
                         "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
                         / 1024.0, "load_average": os.getloadavg()[0]})
            print(rows[-1], flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks.longt_ipopt [--tune] [--build] [--out DIR]``: the option
    measurements (``continuous_longT_ipopt_tuning.*``) and the build scaling
    (``continuous_longT_ipopt_build.*``)."""
    import argparse
    from pathlib import Path

    from benchmarks import write_rows
    from benchmarks.continuous import DEFAULT_OUT

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--tune", action="store_true")
    ap.add_argument("--build", action="store_true")
    ap.add_argument("--tune-lifted", action="store_true",
                    help="mu strategies on lifted-banded, N = 1e3 and 1e4, paper and beyond-D2")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    meta = {"family": "long-T (benchmarks.continuous_longt.longt_problem)",
            "ipopt_options": {k: str(v) for k, v in IPOPT_OPTIONS.items()}}
    if args.tune:
        write_rows(args.out, "continuous_longT_ipopt_tuning", tune(), meta=meta)
    if args.tune_lifted:
        write_rows(args.out, "continuous_longT_ipopt_tuning_lifted",
                   tune(geometries=("paper", "beyond-D2"), lifted=True, max_wall=120.0),
                   meta=meta)
    if args.build:
        write_rows(args.out, "continuous_longT_ipopt_build", build_scaling(), meta=meta)
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
