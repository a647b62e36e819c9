"""The split-tent tangent bound: a rigorous upper bound on the continuous optimum at any N.

It starts from weak duality: for any ``lam >= 0`` and any admissible profile with samples
``x`` (risk ``R(x) <= eps``),

    sum_k P(x_k) <= sum_k P(x_k) - lam*(R(x) - eps) =: L_lam(x) + lam*eps,

so ``OPT <= lam*eps + max_{x in X} L_lam(x)`` over the rate/D1 polytope ``X`` (the budget
dropped), and over-estimates that maximum rigorously.

Split every tent at a time ``s_k`` in its interval: the tent is ``<= a + h*t`` before and
``<= b + h*(delta - t)`` after, so ``c(a, b) >= A(a, s_k) + A(b, delta - s_k)`` with
``A(x, tau) = (G(x + h*tau) - G(x))/h`` for *every* ``s_k`` (equality at the apex time).
This makes ``L_lam <= sum_k phi_k(x_k)``, separable. Each ``phi_k`` is checked concave on the
whole reachable interval of ``x_k`` (cell bounds from the monotone curvature of the models);
a concave function lies below its tangent, and the maximum of the resulting linear function
over ``X`` is a chain LP solved exactly in closed form (D1 handled by weak LP duality with
any multipliers ``nu >= 0``). The split times are the apex times of the solver's profile,
lowered where needed for concavity; stages no split time can make concave get a concave
envelope instead. No solver's reported objective enters the bound.

It applies to risk models with a ``reciprocal_scale`` (``C(d) = s/d``) on profiles that stay
below ``D2``, and to reception models that are concave or have a monotone curvature. The grid
bounds (:mod:`.grid`, :mod:`.lattice`) cover the rest at small N.

Floating-point error is covered by an explicit margin on every returned bound.
"""

from __future__ import annotations

import math

import numpy as np

from optnav._types import BoolArray, FloatArray, IntArray
from optnav.problem import DistanceProblem
from optnav.solvers._jit import jit
from optnav.solvers.continuous.certificate.bound import Bound
from optnav.solvers.continuous.reduction import rate_limit, reachable_range

__all__ = ["ROUNDING_MARGIN", "chain_lp_bound", "split_tangent_bound"]


#: Relative margin added to every bound for rounding (the sums themselves use math.fsum).
ROUNDING_MARGIN = 1e-11


def chain_lp_bound(
    problem: DistanceProblem, g: FloatArray, nu: FloatArray | None = None
) -> float:
    """Upper bound on ``max g.x`` over ``x_0 = d0``, ``|x_{k+1} - x_k| <= h*delta``, ``x >= D1``.

    Weak duality with multipliers ``nu >= 0`` on ``x_k >= D1``: with ``g~ = g + nu`` and
    suffix sums ``S_j = sum_{k >= j} g~_k``,

        g.x <= g~.x - D1*sum(nu) <= d0*S_1 + h*delta*sum_{j=1}^{N} |S_j| - D1*sum(nu),

    the last step being the exact maximum without ``D1`` (each step ``x_{j} - x_{j-1}``
    takes ``+-h*delta`` by the sign of ``S_j``). Exact (the LP optimum) when ``nu`` are
    optimal multipliers, e.g. ``nu = 0`` when the maximiser stays above ``D1``.

    Parameters
    ----------
    problem : DistanceProblem
    g : (N,) ndarray
        Coefficients of ``x_1..x_N``.
    nu : (N,) ndarray, optional
        Multipliers of ``x_k >= D1`` (clipped at 0).

    Returns
    -------
    float
    """
    gg = np.asarray(g, dtype=float)
    nn = np.zeros(gg.shape) if nu is None else np.maximum(np.asarray(nu, dtype=float), 0.0)
    gt = gg + nn
    S = np.cumsum(gt[::-1])[::-1]
    r = rate_limit(problem)
    val = math.fsum([problem.d0 * S[0], r * math.fsum(np.abs(S)), -problem.D1 * math.fsum(nn)])
    err = 1e-13 * (abs(problem.d0 * S[0]) + r * float(np.sum(np.abs(S))) * gg.size
                   + problem.D1 * float(np.sum(nn)))
    return val + err


def _chain_lp_argmax(problem: DistanceProblem, g: FloatArray) -> FloatArray:
    """Maximiser of ``g.x`` over the chain without the D1 constraint, samples (N+1,)."""
    S = np.cumsum(g[::-1])[::-1]
    steps = rate_limit(problem) * np.sign(S)
    return problem.d0 + np.concatenate([[0.0], np.cumsum(steps)])


def _d1_multipliers(problem: DistanceProblem, g: FloatArray) -> FloatArray | None:
    """Multipliers of ``x >= D1`` from an LP solve (HiGHS); only their sign-feasibility matters.

    ``None`` when HiGHS does not report an optimum.
    """
    N = g.size
    r = rate_limit(problem)
    import scipy.sparse as sp  # imported on first use: import optnav stays light
    from scipy.optimize import linprog

    D = sp.diags([np.ones(N), -np.ones(N - 1)], [0, -1], shape=(N, N), format="csr")
    b = np.full(N, r)
    b[0] += problem.d0
    b2 = np.full(N, r)
    b2[0] -= problem.d0
    A = sp.vstack([D, -D], format="csr")
    res = linprog(-g, A_ub=A, b_ub=np.concatenate([b, b2]),
                  bounds=[(problem.D1, None)] * N, method="highs")
    if res.status != 0:
        return None
    return np.maximum(np.asarray(res.lower.marginals, dtype=float), 0.0)


def _risk_scale(problem: DistanceProblem) -> float:
    """``s`` of a risk ``C(d) = s/d`` (the callers check the capability first)."""
    s = problem.risk.reciprocal_scale
    if s is None:  # pragma: no cover - guarded by split_tangent_bound
        raise TypeError("the split-tangent bound needs a risk model of the form s/d")
    return s


def _A(problem: DistanceProblem, x: FloatArray, tau: FloatArray) -> FloatArray:
    """Risk ``(G(x + h*tau) - G(x))/h`` of opening at full rate from ``x`` for ``tau`` s."""
    s = _risk_scale(problem)
    h = problem.h
    return (s / h) * np.log1p(h * tau / x)


def _A_prime(problem: DistanceProblem, x: FloatArray, tau: FloatArray) -> FloatArray:
    """``dA/dx = (C(x + h*tau) - C(x))/h = -s*tau/(x*(x + h*tau))``."""
    return -_risk_scale(problem) * tau / (x * (x + problem.h * tau))


def _tau_required(
    problem: DistanceProblem, lam: float, edges: FloatArray
) -> FloatArray:
    """Per distance cell, the opening time ``tau`` making ``P - lam*A(., tau)`` concave there.

    On a cell ``[x0, x1]``: ``P''(x) <= P''(x0)`` and ``A''(x, tau) >= A''(x1, tau)`` (both
    curvatures decrease with distance), and ``A''(x1, tau) = (s/h)(1/x1^2 - 1/(x1+h tau)^2)``
    increases with ``tau``; the returned ``tau`` solves ``lam*A''(x1, tau) = P''(x0)`` (with
    a relative safety factor), ``inf`` when no ``tau`` suffices, 0 when ``P'' <= 0``.
    """
    x0, x1 = edges[:-1], edges[1:]
    q = problem.reception.second_derivative(x0) * (1.0 + 1e-9)
    s = _risk_scale(problem)
    h = problem.h
    out = np.zeros(x0.shape)
    pos = q > 0
    if lam <= 0:
        out[pos] = np.inf
        return out
    arg = 1.0 / x1[pos] ** 2 - q[pos] * h / (lam * s)
    tau = np.full(arg.shape, np.inf)
    ok = arg > 0
    tau[ok] = (1.0 / np.sqrt(arg[ok]) - x1[pos][ok]) / h
    out[pos] = tau * (1.0 + 1e-9)
    return out


@jit
def _upper_hull(y: FloatArray, f: FloatArray, out: IntArray) -> int:  # pragma: no cover - numba
    """Indices of the upper hull of the points ``(y[j], f[j])`` (``y`` increasing), by the
    monotone chain, written to ``out[:n]``; returns ``n``."""
    n = 0
    for j in range(y.size):
        while n >= 2:
            a = out[n - 2]
            b = out[n - 1]
            if (f[b] - f[a]) * (y[j] - y[a]) <= (f[j] - f[a]) * (y[b] - y[a]):
                n -= 1
            else:
                break
        out[n] = j
        n += 1
    return n


def _envelope_at(
    problem: DistanceProblem, lam: float, lo: float, hi: float, tau1: float, tau2: float,
    x_hat: float, points: int = 4097,
) -> tuple[float, float]:
    """Value and slope at ``x_hat`` of a concave majorant of ``phi`` on ``[lo, hi]``.

    ``phi(x) = P(x) - lam*(A(x, tau1) + A(x, tau2))``. The upper hull of ``phi`` on a uniform
    grid, raised by ``P''(lo) * w^2 / 8`` (``phi'' <= P'' <= P''(lo)`` as ``A'' >= 0`` and ``P''``
    decreases; the interpolation error of a function with curvature at most ``c`` on a cell of
    width ``w`` is at most ``c w^2/8``), lies above ``phi`` everywhere on the interval and is
    concave, so its tangent at ``x_hat`` bounds ``phi`` on the interval.
    """
    p = problem
    lo_, hi_ = min(lo, x_hat), max(hi, x_hat)
    if hi_ - lo_ <= 0:
        v = float(p.reception(np.array([x_hat]))[0]) - lam * float(
            (_A(p, np.array([x_hat]), np.array([tau1])) + _A(p, np.array([x_hat]), np.array([tau2])))[0])
        return v, 0.0
    y = np.linspace(lo_, hi_, points)
    f = p.reception(y) - lam * (_A(p, y, np.full(points, tau1)) + _A(p, y, np.full(points, tau2)))
    idx = np.empty(points, dtype=np.int64)
    hull = idx[:_upper_hull(y, f, idx)]
    hx, hf = y[hull], f[hull]
    w = (hi_ - lo_) / (points - 1)
    c = max(0.0, float(p.reception.second_derivative(np.array([lo_]))[0]))
    margin = c * w * w / 8.0 + 1e-12 * (float(np.max(np.abs(f))) + 1.0)
    i = int(np.clip(np.searchsorted(hx, x_hat, side="right") - 1, 0, len(hx) - 2))
    slope = (hf[i + 1] - hf[i]) / (hx[i + 1] - hx[i])
    return float(hf[i] + slope * (x_hat - hx[i]) + margin), float(slope)


def _declined(problem: DistanceProblem, lam: float) -> str:
    """Why the bound does not apply to this problem and multiplier ("" when it does)."""
    if problem.risk.reciprocal_scale is None:
        return "needs a risk model of the form s/d"
    if not (problem.reception.concave is True or problem.reception.monotone_curvature):
        return "needs a reception model with known curvature"
    if not lam >= 0 or not math.isfinite(lam):
        return "invalid multiplier"
    return ""


def _required_opening(p: DistanceProblem, lam: float, lo: FloatArray, hi: FloatArray,
                      cells: int) -> FloatArray:
    """Per stage ``k`` (N+1,), the opening time ``tau`` (seconds) that makes ``phi_k`` concave
    on the whole range ``[lo_k, hi_k]`` (metres): the maximum of ``_tau_required`` over
    the distance cells the range covers (prefix maxima from the cell of ``d0``)."""
    if p.reception.concave is True:
        return np.zeros(p.N + 1)
    edges = np.linspace(float(np.min(lo)), float(np.max(hi)), cells + 1)
    tau_cell = _tau_required(p, lam, edges)
    j0 = int(np.clip(np.searchsorted(edges, p.d0, side="right") - 1, 0, cells - 1))
    left = np.maximum.accumulate(tau_cell[: j0 + 1][::-1])[::-1]   # max over j..j0
    right = np.maximum.accumulate(tau_cell[j0:])                    # max over j0..j
    jl = np.clip(np.searchsorted(edges, lo, side="right") - 1, 0, j0)
    jh = np.clip(np.searchsorted(edges, hi, side="left") - 1, j0, cells - 1)
    return np.asarray(np.maximum(left[jl], right[jh - j0]), dtype=float)


def _split_times(p: DistanceProblem, x: FloatArray,
                 tau_req: FloatArray) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Split times: the apex times of ``x`` (N+1,), lowered by one backward pass for concavity.

    Returns
    -------
    s_star : (N,) ndarray
        Apex time of each tent of ``x``, seconds into its interval.
    s : (N,) ndarray
        The split times used.
    env : (N+1,) bool ndarray
        Stages (samples) that no split time makes concave on their range: they get a concave
        envelope instead.
    """
    N, h, dt = p.N, p.h, p.delta
    s_star = np.clip(0.5 * (dt + np.diff(x) / h), 0.0, dt)
    s = s_star.copy()
    # Stages that no split can make concave on their whole range (tau_req > delta) get a
    # concave envelope instead; the others are made concave by lowering split times.
    env = np.zeros(N + 1, dtype=bool)
    env[1:] = tau_req[1:] > dt
    req = np.where(env, 0.0, tau_req)
    # stage N: tau = delta - s_{N-1}; stage k: tau = s_k + delta - s_{k-1}
    s[N - 1] = min(s[N - 1], dt - req[N])
    for k in range(N - 1, 0, -1):
        s[k - 1] = min(s[k - 1], s[k] + dt - req[k])
    s = np.clip(s, 0.0, dt)
    tau1, tau2 = _openings(p, s)
    env[1:] |= tau1 + tau2 < req[1:]
    return s_star, s, env


def _openings(p: DistanceProblem, s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """For stages 1..N: opening time after the sample and closing time into it (N,), seconds."""
    return np.concatenate([s[1:], [0.0]]), p.delta - s


def _separable_tangent(
    p: DistanceProblem, xs: FloatArray, lam: float, s: FloatArray, lo: FloatArray,
    hi: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """Values ``phi_k(x_k)``, slopes ``g_k`` and opening risks of the separable majorant.

    Parameters
    ----------
    xs : (N,) ndarray
        Samples ``x_1..x_N``, metres.
    s : (N,) ndarray
        Split times, seconds.
    lo, hi : (N+1,) ndarray
        Reachable range of each sample, metres.

    Returns
    -------
    phi, g : (N,) ndarray
        ``P - lam*(A1 + A2)`` and a supergradient of it at ``xs`` (per metre).
    A : (N,) ndarray
        ``A1 + A2``, the split risk of each stage.
    slack : float
        Allowance for numerical derivatives of a concave ``P`` without a known monotone
        curvature (0 when ``P.monotone_curvature``).
    """
    tau1, tau2 = _openings(p, s)
    P = p.reception
    A1, A2 = _A(p, xs, tau1), _A(p, xs, tau2)
    phi = P(xs) - lam * (A1 + A2)
    slack = 0.0
    if P.monotone_curvature:
        dP = P.derivative(xs)  # a model of known curvature has its derivative in closed form
    else:
        # A user's concave P: its derivative may be numerical, so use secant slopes, which
        # bracket every supergradient of a concave function (sL <= P'(x) <= sR); the
        # half-width, plus their rounding, is paid for over the reachable range of x_k.
        eta = 1e-6 * np.maximum(1.0, np.abs(xs))
        Px = P(xs)
        sR = (Px - P(xs - eta)) / eta
        sL = (P(xs + eta) - Px) / eta
        dP = 0.5 * (sL + sR)
        half = 0.5 * np.abs(sR - sL) + 8.0 * 2.2e-16 * (np.abs(Px) + 1.0) / eta
        reach = np.maximum(xs - lo[1:], hi[1:] - xs)
        slack = math.fsum(half * reach) * (1 + 1e-9)
    g = dP - lam * (_A_prime(p, xs, tau1) + _A_prime(p, xs, tau2))
    return phi, g, A1 + A2, slack


def split_tangent_bound(
    problem: DistanceProblem, x_hat: FloatArray, lam: float, *, cells: int = 4096,
    max_envelope_stages: int = 2000,
) -> Bound:
    """Split-tent tangent bound (see the module docstring).

    Parameters
    ----------
    problem : DistanceProblem
    x_hat : (N+1,) ndarray
        Samples of an admissible profile (the solver's answer), metres.
    lam : float
        Multiplier ``>= 0`` of the budget (the solver's), units of ``P`` per unit of risk.
    cells : int
        Distance cells used for the concavity check.
    max_envelope_stages : int, default 2000
        The bound declines (``inf``) when more stages than this need the concave envelope
        (each costs a hull on a ``cells``-point grid: about 6 ms).

    Returns
    -------
    Bound
        ``value = inf`` with the reason in ``detail`` when the method does not apply.
    """
    p = problem
    name = "split-tangent"
    reason = _declined(p, lam)
    if reason:
        return Bound(math.inf, name, lam, reason)
    lo, hi = reachable_range(p)
    x = np.asarray(x_hat, dtype=float)
    lo = np.minimum(lo, x)
    hi = np.maximum(hi, x)
    if float(np.max(hi)) + rate_limit(p) >= p.D2:
        return Bound(math.inf, name, lam, "profiles can reach D2, where the risk jumps")
    s_star, s, env = _split_times(p, x, _required_opening(p, lam, lo, hi, cells))
    env_idx = np.flatnonzero(env[1:])
    if env_idx.size > max_envelope_stages:
        return Bound(math.inf, name, lam,
                     f"the Lagrangian is not concave at {env_idx.size} stages at this multiplier")
    xs = x[1:]
    P = p.reception
    phi, g, A, slack = _separable_tangent(p, xs, lam, s, lo, hi)
    if env_idx.size:
        if not P.monotone_curvature:
            return Bound(math.inf, name, lam,
                         "non-concave stages need a reception model with monotone curvature")
        phi = phi.copy()
        g = g.copy()
        tau1, tau2 = _openings(p, s)
        for i in env_idx:
            phi[i], g[i] = _envelope_at(p, lam, float(lo[i + 1]), float(hi[i + 1]),
                                        float(tau1[i]), float(tau2[i]), float(xs[i]))
    const = float(P(np.array([p.d0]))[0]) - lam * float(_A(p, np.array([p.d0]), np.array([s[0]]))[0])
    # -- exact chain LP of the tangent --------------------------------------------------
    nu = None
    if float(np.min(_chain_lp_argmax(p, g))) < p.D1:
        nu = _d1_multipliers(p, g)
        if nu is None:
            return Bound(math.inf, name, lam, "LP multipliers for D1 unavailable")
    lp = chain_lp_bound(p, g, nu)
    gx = math.fsum(g * xs)
    total = math.fsum([lam * p.eps, const, math.fsum(phi), lp, -gx, slack])
    scale = (lam * p.eps + abs(const) + float(np.sum(np.abs(P(xs)))) + lam * float(np.sum(A))
             + abs(lp) + float(np.sum(np.abs(g * xs))))
    return Bound(total + ROUNDING_MARGIN * scale, name, lam,
                 f"{int(np.sum(s < s_star - 1e-15 * p.delta))} split times lowered, "
                 f"{env_idx.size} stages by concave envelope")
