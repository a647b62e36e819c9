"""Compiled Newton centring for the paper-type reduced problem (numba via :mod:`optnav.solvers._jit`).

The fast path of :class:`~optnav.solvers.continuous.backends.newton._Lagrangian`: reception
``P(d) = sp / (op + d)`` (:class:`~optnav.models.paper.ReciprocalReception`, ``kind = 0``) or
``P(d) = sp * exp(-d / op)`` (:class:`~optnav.models.exponential.ExponentialReception`,
``kind = 1``: ``sp = p0``, ``op = length``) and risk
``C(d) = s/d`` with ``D2`` out of reach, so the tent risk of a piece ``(a, b)`` is
``(s/h) * (log1p((r + b - a)/(2a)) + log1p((r - b + a)/(2b)))``. One call runs up to
``max_steps`` damped Newton steps of ``L_lam + mu * barrier`` exactly as
:func:`~optnav.solvers.continuous.backends.newton._center` does in numpy (same decrement
test, same regularising shift of a non-definite Hessian, same Armijo backtracking), with no
array allocated per step beyond a few work vectors. The caller checks its deadline between
calls (numba has no clock).

Without numba the functions run as plain Python loops (correct, slow); the caller then keeps
the numpy path.
"""

from __future__ import annotations

import math

import numpy as np

from optnav._types import FloatArray
from optnav.solvers._jit import HAVE_NUMBA, jit

__all__ = ["HAVE_NUMBA", "RECEPTION_EXPONENTIAL", "RECEPTION_RECIPROCAL", "center_steps",
           "compensated_sum", "direction", "objective"]

#: Reception kinds of the kernels: ``sp/(op + d)`` and ``sp*exp(-d/op)``.
RECEPTION_RECIPROCAL = 0
RECEPTION_EXPONENTIAL = 1


@jit
def _reception(d: float, op: float, sp: float, kind: int) -> tuple[float, float, float]:
    """``P(d)``, ``P'(d)`` and ``P''(d)`` of the reception ``kind`` (metres, per metre, per
    square metre)."""
    if kind == 1:
        v = sp * math.exp(-d / op)
        return v, -v / op, v / (op * op)
    q = op + d
    return sp / q, -sp / (q * q), 2.0 * sp / (q * q * q)


@jit
def _value(y: FloatArray, d0: float, r: float, s_h: float, D1: float, op: float, sp: float,
           lam: float, mu: float, kind: int = 0) -> float:
    """``L_lam + mu * barrier`` at the free samples ``y`` (n,); ``-inf`` outside the polytope."""
    n = y.size
    obj = 0.0
    bar = 0.0
    prev = d0
    for i in range(n):
        yi = y[i]
        d = yi - prev
        up = r - d
        dn = r + d
        lo = yi - D1
        if up <= 0.0 or dn <= 0.0 or lo <= 0.0:
            return -math.inf
        u = 0.5 * (r + d) / prev
        v = 0.5 * (r - d) / yi
        # log1p(u) + log1p(v) = log1p(u + v + u*v) and one log of the slacks' product: two
        # logarithms per sample instead of five (the product of three slacks of at most
        # ~1e3 r stays far from overflow; an underflow gives -inf, a rejected step)
        obj += _reception(yi, op, sp, kind)[0] - lam * s_h * math.log1p(u + v + u * v)
        bar += math.log(up * dn * lo)
        prev = yi
    return obj + mu * bar


@jit
def _derivatives(y: FloatArray, d0: float, r: float, s_h: float, D1: float, op: float,
                 sp: float, lam: float, mu: float, g: FloatArray, diag: FloatArray,
                 off: FloatArray, kind: int = 0) -> None:
    """Gradient ``g`` (n,), Hessian diagonal ``diag`` (n,) and super-diagonal ``off`` (n-1,)
    of ``L_lam + mu * barrier``, written in place (the numpy formulas of ``_Lagrangian``)."""
    n = y.size
    for i in range(n):
        _v, d1P, d2P = _reception(y[i], op, sp, kind)
        g[i] = d1P + mu / (y[i] - D1)
        diag[i] = d2P - mu / ((y[i] - D1) * (y[i] - D1))
    prev = d0
    for k in range(n):  # piece k joins x_k = prev and x_{k+1} = y[k]
        a = prev
        b = y[k]
        m = 0.5 * (a + b + r)
        inv_m2 = 1.0 / (m * m)
        ga = s_h * (1.0 / m - 1.0 / a)
        gb = s_h * (1.0 / m - 1.0 / b)
        haa = s_h * (1.0 / (a * a) - 0.5 * inv_m2)
        hbb = s_h * (1.0 / (b * b) - 0.5 * inv_m2)
        hab = -0.5 * s_h * inv_m2
        d = b - a
        up = r - d
        dn = r + d
        bd = mu * (-1.0 / up + 1.0 / dn)
        bq = mu * (1.0 / (up * up) + 1.0 / (dn * dn))
        g[k] += -lam * gb + bd
        diag[k] += -lam * hbb - bq
        if k >= 1:  # the piece's left end is the free sample y[k-1]
            g[k - 1] += -lam * ga - bd
            diag[k - 1] += -lam * haa - bq
            off[k - 1] = -lam * hab + bq
        prev = b


@jit
def direction(g: FloatArray, diag: FloatArray, off: FloatArray, dy: FloatArray,
              dd: FloatArray, ell: FloatArray, shift_out: FloatArray) -> bool:
    """Solve ``(-H + shift*I) dy = g`` (``H`` tridiagonal: ``diag`` (n,), ``off`` (n-1,)) by
    ``LDL^T``, raising ``shift`` from 0 to ``max(1e-12*max|diag|, 10*shift)`` until definite
    (60 tries, the rule of the banded Cholesky path); ``False`` when no shift worked.
    ``dy`` (n,) receives the solution, ``shift_out`` (1,) the shift; ``dd``, ``ell``: work (n,)."""
    n = g.size
    scale = 0.0
    for i in range(n):
        scale = max(scale, abs(diag[i]))
    shift = 0.0
    for _ in range(60):
        ok = True
        dd[0] = -diag[0] + shift
        if not dd[0] > 0.0:
            ok = False
        else:
            dy[0] = g[0]
            for i in range(1, n):
                b = -off[i - 1]
                ell[i] = b / dd[i - 1]
                dd[i] = -diag[i] + shift - ell[i] * b
                if not dd[i] > 0.0:
                    ok = False
                    break
                dy[i] = g[i] - ell[i] * dy[i - 1]
        if ok:
            dy[n - 1] /= dd[n - 1]
            for i in range(n - 2, -1, -1):
                dy[i] = dy[i] / dd[i] - ell[i + 1] * dy[i + 1]
            shift_out[0] = shift
            return True
        shift = max(1e-12 * scale, shift * 10.0)
    return False


@jit
def _max_step(y: FloatArray, dy: FloatArray, d0: float, r: float, D1: float) -> float:
    """Largest step (0.995 of the way to the boundary, at most 1) keeping every slack positive."""
    alpha = 1.0
    prev_y = d0
    prev_dy = 0.0
    for i in range(y.size):
        d = y[i] - prev_y
        ddy = dy[i] - prev_dy
        if -ddy < 0.0:  # the opening slack r - d shrinks
            alpha = min(alpha, 0.995 * ((r - d) / ddy))
        if ddy < 0.0:  # the closing slack r + d shrinks
            alpha = min(alpha, 0.995 * (-(r + d) / ddy))
        if dy[i] < 0.0:
            alpha = min(alpha, 0.995 * (-(y[i] - D1) / dy[i]))
        prev_y = y[i]
        prev_dy = dy[i]
    return alpha


@jit
def center_steps(y: FloatArray, F: float, d0: float, r: float, s_h: float, D1: float,
                 op: float, sp: float, lam: float, mu: float, floor: float,
                 max_steps: int, kind: int = 0) -> tuple[FloatArray, float, int, bool, bool]:
    """Up to ``max_steps`` Newton ascent steps of ``L_lam + mu * barrier`` from ``y`` (n,).

    Parameters
    ----------
    y : (n,) ndarray
        Free samples ``x_1..x_N``, metres, strictly inside the polytope (not modified).
    F : float
        The objective at ``y`` (:func:`_value`).
    d0, r, s_h, D1 : float
        ``x_0`` (m), the rate step ``h*delta`` (m), ``s/h`` of the risk ``s/d`` (s), ``D1`` (m).
    op, sp : float
        Offset (m) and scale of the reception ``sp/(op + d)``, or length (m) and ``p0`` of
        ``sp*exp(-d/op)``.
    lam, mu, floor : float
        Multiplier, barrier weight and the centring floor (units of ``P``).
    max_steps : int
    kind : int, default 0
        :data:`RECEPTION_RECIPROCAL` or :data:`RECEPTION_EXPONENTIAL`.

    Returns
    -------
    y : (n,) ndarray
        The last accepted point.
    F : float
        Its objective.
    steps : int
        Steps counted as the numpy ``_center`` counts them (each attempt, accepted or not).
    centred : bool
        True when the iteration ended (decrement below its floor, no ascent step, non-definite
        matrix, or a gain below ``floor``); False when only ``max_steps`` ran out.
    failed : bool
        True when the Newton matrix could not be made definite (the numpy path raises).
    """
    n = y.size
    y = y.copy()
    g = np.empty(n)
    diag = np.empty(n)
    off = np.empty(max(n - 1, 1))
    dy = np.empty(n)
    dd = np.empty(n)
    ell = np.empty(n)
    y_new = np.empty(n)
    shift = np.zeros(1)
    steps = 0
    for _ in range(max_steps):
        steps += 1
        _derivatives(y, d0, r, s_h, D1, op, sp, lam, mu, g, diag, off, kind)
        if not direction(g, diag, off, dy, dd, ell, shift):
            return y, F, steps, True, True
        dec = 0.0
        for i in range(n):
            dec += g[i] * dy[i]
        if dec <= max(1e-9 * mu * n, floor) or not math.isfinite(dec):
            return y, F, steps, True, False
        alpha = _max_step(y, dy, d0, r, D1)
        accepted = False
        F_new = F
        while alpha > 1e-12:
            for i in range(n):
                y_new[i] = y[i] + alpha * dy[i]
            F_new = _value(y_new, d0, r, s_h, D1, op, sp, lam, mu, kind)
            if F_new >= F + 1e-4 * alpha * dec:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            return y, F, steps, True, False
        gain = F_new - F
        y[:] = y_new
        F = F_new
        if gain <= floor:
            return y, F, steps, True, False
    return y, F, steps, False, False


@jit
def objective(y: FloatArray, d0: float, r: float, s_h: float, D1: float, op: float,
              sp: float, lam: float, mu: float, kind: int = 0) -> float:
    """``L_lam + mu * barrier`` at ``y`` (n,) (the compiled :func:`_value`)."""
    return _value(y, d0, r, s_h, D1, op, sp, lam, mu, kind)


@jit
def compensated_sum(v: FloatArray) -> float:
    """Neumaier's compensated sum of ``v`` (n,): error at most ``2 ulp(|sum|) + n^2 u^2
    sum|v|`` (``u`` the unit round-off), within an ulp of :func:`math.fsum` for the
    same-signed risks and receptions summed here, at a fraction of its cost."""
    s = 0.0
    c = 0.0
    for i in range(v.size):
        x = v[i]
        t = s + x
        if abs(s) >= abs(x):
            c += (s - t) + x
        else:
            c += (x - t) + s
        s = t
    return s + c
