"""Compiled (numba) Euler steps of the closed loop inside a window (:mod:`.inloop`).

:func:`window_steps` performs, step by step, the same floating-point operations in the same
order as the scalar Python loop of :meth:`optnav.simulation.inloop.ClosedLoop.drive_python`
(LOS guidance, the heading-aware NL2, the barrier filter, the sign law (8), Euler on the USV and
the range-rate observer), between two re-plan instants; the re-planning itself stays in Python.
Outputs agree with the Python loop up to the last bits of the libm functions (``sin``, ``cos``,
``atan``). Without numba the function runs as plain Python (same results, slower).

Packing (to keep the signature short): ``par`` holds the constants, ``state`` the integrator
state carried from one call to the next (updated in place), see :data:`PAR` and :data:`STATE`.
"""

from __future__ import annotations

import math
import os

import numpy as np

from optnav._types import FloatArray
from optnav.solvers._jit import HAVE_NUMBA, jit

__all__ = [
    "HAVE_NUMBA", "PAR", "PYTHON_LOOP", "STATE", "STEER_PAR", "STEER_STATE", "steer_steps", "window_steps",
]

#: Run the scalar Python loops (the kernels' reference) instead: ``OPTNAV_PYTHON_LOOP=1`` in the
#: environment at import, or set at run time (tests compare the two).
PYTHON_LOOP = os.environ.get("OPTNAV_PYTHON_LOOP", "") == "1"

#: Order of the constants in ``par``: step (s), final step, AUV speed (m/s), track heading
#: (rad) and its cosine/sine, largest rate h (m/s), USV speed range (m/s), USV turn rate (rad/s),
#: boundary layer (rad), feedback gain (1/s), barrier gain (1/s), observer weight, LOS on (1/0),
#: look-ahead (m), cross-track reference (m), largest LOS angle (rad), barrier on (1/0),
#: D_safe (m), governor retreating (1/0), USV depth coordinate z (m).
PAR = (
    "dt", "n", "v", "th0", "c0", "s0", "h", "V_lo", "V_hi", "W_s", "phi", "kfb", "gamma", "beta",
    "los", "L", "cross_ref", "max_angle", "safety", "d_safe", "retreating", "zs",
)
#: Order of the state in ``state``: USV position (m), heading (rad), observer estimate (m/s),
#: last filtered speed (m/s).
STATE = ("xs", "ys", "ths2", "w_r", "v_f")


@jit
def _heading_rate(theta: float, theta0: float, w_max: float, phi: float) -> float:
    """:func:`optnav.navigation.control.heading_rate` (``phi`` already validated)."""
    err = (theta - theta0 + math.pi) % (2.0 * math.pi) - math.pi
    if phi == 0.0:
        if err > 0:
            return -w_max
        if err < 0:
            return w_max
        return 0.0
    return -w_max * max(-1.0, min(1.0, err / phi))


@jit
def window_steps(
    k0: int, k1: int, a: int, j0: int, par: FloatArray, state: FloatArray,
    xa: FloatArray, ya: FloatArray, za: FloatArray, tha: FloatArray, dv: FloatArray,
    wu0: FloatArray, wu1: FloatArray, wu2: FloatArray, has_wu: bool,
    D: FloatArray, e: FloatArray, out: FloatArray,
) -> tuple[int, int, int]:
    """Integrate local steps ``k0 .. k1-1`` of a segment starting at run step ``a``.

    Parameters
    ----------
    k0, k1 : int
        Local step range (``k`` indexes the segment's arrays).
    a : int
        Run step of local step 0; the run's final step ``par[1]`` is recorded, not integrated.
    j0 : int
        Window step of local step 0 (``a - window start``), the index into ``D`` and ``e``.
    par : (22,) ndarray
        Constants, in the order of :data:`PAR`.
    state : (5,) ndarray
        Integrator state, in the order of :data:`STATE`; updated in place.
    xa, ya, za, tha : (m + 1,) ndarray
        AUV position (m) and heading (rad) at each step (one more value: after the last step).
    dv : (m,) ndarray
        Speed disturbance of the USV, m/s.
    wu0, wu1, wu2 : (m,) ndarray
        USV position-rate (m/s) and heading-rate (rad/s) noise (ignored unless ``has_wu``).
    D, e : (W + 1,), (W,) ndarray
        The window's plan (m) and rate (m/s) at its steps.
    out : (9, m) ndarray
        Rows: true d, USV x, y (m), actual speed, NL2's command (m/s), saturated (1/0),
        heading (rad), d after the step (m), measured d (m); filled for ``k0 .. end``.

    Returns
    -------
    k_end, sat_steps, bar_steps : int
        One past the last local step recorded, and the saturated and barrier-active steps
        counted among those integrated.
    """
    dt, n, v, th0, c0, s0, h = par[0], int(par[1]), par[2], par[3], par[4], par[5], par[6]
    V_lo, V_hi, W_s, phi, kfb, gamma, beta = par[7], par[8], par[9], par[10], par[11], par[12], par[13]
    los, L, cross_ref, max_angle = par[14] != 0.0, par[15], par[16], par[17]
    safety, d_safe, retreating, zs = par[18] != 0.0, par[19], par[20] != 0.0, par[21]
    xs, ys, ths2, w_r, v_f = state[0], state[1], state[2], state[3], state[4]
    sat_steps = 0
    bar_steps = 0
    k_end = k1
    for k in range(k0, k1):
        i = a + k
        j = j0 + k
        xak, yak, zak = xa[k], ya[k], za[k]
        d = math.sqrt((xs - xak) ** 2 + (ys - yak) ** 2 + (zs - zak) ** 2)
        rx, ry, rz = xs - xak, ys - yak, zs - zak
        d_m = math.sqrt(rx * rx + ry * ry + rz * rz)
        e_cmd = e[j] + kfb * (D[j] - d_m)
        e_cmd = -h if e_cmd < -h else (h if e_cmd > h else e_cmd)
        if los:
            ang = math.atan((-rx * s0 + ry * c0 - cross_ref) / L) * 1.0
            psi = th0 - max(-max_angle, min(max_angle, ang))
        else:
            psi = th0
        cs, ss = math.cos(ths2), math.sin(ths2)
        ca, sa = math.cos(tha[k]), math.sin(tha[k])
        q, qa = (rx * cs + ry * ss) / d_m, (rx * ca + ry * sa) / d_m
        if retreating:
            v_nom = V_hi if q > 0.0 else V_lo
        else:
            qn = (rx * cs + ry * ss) / d_m if d_m > 0 else 0.0
            qan = (rx * ca + ry * sa) / d_m if d_m > 0 else 0.0
            need = e_cmd - w_r + v * qan
            if abs(qn) < 1e-3:
                v_nom = v if need == 0.0 else math.copysign(math.inf, need * (qn if qn != 0 else 1.0))
            else:
                v_nom = need / qn
        lo, hi = -math.inf, math.inf
        if safety:
            need_b = -gamma * (d_m - d_safe) + v * qa - w_r
            if q > 1e-9:
                lo = need_b / q
            elif q < -1e-9:
                hi = need_b / q
        v_b = min(max(v_nom, lo), hi)
        active = v_b != v_nom
        v_f = min(max(v_b, V_lo), V_hi)
        vs_eff = v_f + dv[k]
        sat = not (V_lo <= v_nom <= V_hi)
        out[0, k], out[1, k], out[2, k], out[3, k] = d, xs, ys, vs_eff
        out[4, k], out[5, k], out[6, k], out[8, k] = v_nom, 1.0 if sat else 0.0, ths2, d_m
        if i == n:
            k_end = k + 1
            break
        om = _heading_rate(ths2, psi, W_s, phi)
        if has_wu:
            xs += (vs_eff * cs + wu0[k]) * dt
            ys += (vs_eff * ss + wu1[k]) * dt
            ths2 += (om + wu2[k]) * dt
        else:
            xs += vs_eff * cs * dt
            ys += vs_eff * ss * dt
            ths2 += om * dt
        sat_steps += 1 if sat else 0
        bar_steps += 1 if active else 0
        nx, ny, nz = xs - xa[k + 1], ys - ya[k + 1], zs - za[k + 1]
        d_next = math.sqrt(nx * nx + ny * ny + nz * nz)
        out[7, k] = d_next
        if beta > 0.0:
            w_r += beta * ((d_next - d) / dt - (q * v_f - v * qa) - w_r)
    state[0], state[1], state[2], state[3], state[4] = xs, ys, ths2, w_r, v_f
    return k_end, sat_steps, bar_steps


def new_out(m: int) -> FloatArray:
    """The ``out`` array of :func:`window_steps` for a segment of ``m`` steps (NaN-filled)."""
    return np.full((9, m), np.nan)


#: Order of the constants of :func:`steer_steps`: step (s), final step, track heading (rad), boundary
#: layer (rad), AUV speed (m/s), USV depth coordinate (m), AUV and USV turn rates (rad/s), depth band
#: (z, m), wave amplitude (m/s), frequency (rad/s), phase (rad), baseline speed command (m/s).
STEER_PAR = (
    "dt", "n", "th0", "phi", "v", "zs", "W_a", "W_s", "Zlo", "Zhi", "wave_a", "wave_w", "wave_p", "vb_cmd",
)
#: Order of the state of :func:`steer_steps`: AUV x, y, z (m), heading (rad), USV heading (rad),
#: baseline USV x, y (m).
STEER_STATE = ("xa", "ya", "za", "tha", "ths", "xb", "yb")


@jit
def steer_steps(
    a: int, b: int, par: FloatArray, state: FloatArray, wa: FloatArray, has_wa: bool,
    wu: FloatArray, has_wu: bool, wm: FloatArray, has_wm: bool, out: FloatArray,
) -> int:
    """:meth:`optnav.simulation.closed_loop._Run.steer` over run steps ``a .. b-1``.

    Parameters
    ----------
    a, b : int
        Run steps.
    par : (14,) ndarray
        Constants, in the order of :data:`STEER_PAR`.
    state : (7,) ndarray
        State, in the order of :data:`STEER_STATE`; updated in place.
    wa, wu : (4, m) ndarray
        AUV and USV noise per step (ignored unless ``has_wa`` / ``has_wu``).
    wm : (m,) ndarray
        Extra speed noise per step (ignored unless ``has_wm``).
    out : (12, m + 1) ndarray
        Rows ``tha, ths, xa, ya, za, cos, sin, dv, xb, yb, vb, db`` (the keys of ``steer``),
        filled for the steps recorded; ``xa, ya, za`` one more value (after the last step).

    Returns
    -------
    int
        Number of steps recorded (``b - a``, or fewer when the final step comes first).
    """
    dt, n, theta0, phi, v, zs = par[0], int(par[1]), par[2], par[3], par[4], par[5]
    W_a, W_s, Zlo, Zhi = par[6], par[7], par[8], par[9]
    wave_a, wave_w, wave_p, vb_cmd = par[10], par[11], par[12], par[13]
    xa, ya, za, tha, ths, xb, yb = state[0], state[1], state[2], state[3], state[4], state[5], state[6]
    m = b - a
    for k in range(b - a):
        i = a + k
        cs, ss = math.cos(ths), math.sin(ths)
        t = i * dt
        dv = wave_a * math.sin(wave_w * t + wave_p) if wave_a > 0 else 0.0
        if has_wu and i < n:
            dv += wu[3, k]
        if has_wm and i < n:
            dv += wm[k]
        vb_eff = vb_cmd + dv
        bx, by, rz = xb - xa, yb - ya, zs - za
        out[0, k], out[1, k], out[2, k], out[3, k], out[4, k] = tha, ths, xa, ya, za
        out[5, k], out[6, k], out[7, k], out[8, k], out[9, k] = cs, ss, dv, xb, yb
        out[10, k], out[11, k] = vb_eff, math.sqrt(bx * bx + by * by + rz * rz)
        if i == n:
            m = k + 1
            break
        om_a = _heading_rate(tha, theta0, W_a, phi)
        om_s = _heading_rate(ths, theta0, W_s, phi)
        ca, sa = math.cos(tha), math.sin(tha)
        if has_wa:
            xa += (v * ca + wa[0, k]) * dt
            ya += (v * sa + wa[1, k]) * dt
            tha += (om_a + wa[2, k]) * dt
            za = min(max(za - wa[3, k] * dt, Zlo), Zhi)
        else:
            xa += v * ca * dt
            ya += v * sa * dt
            tha += om_a * dt
        if has_wu:
            xb += (vb_eff * cs + wu[0, k]) * dt
            yb += (vb_eff * ss + wu[1, k]) * dt
            ths += (om_s + wu[2, k]) * dt
        else:
            xb += vb_eff * cs * dt
            yb += vb_eff * ss * dt
            ths += om_s * dt
    out[2, m], out[3, m], out[4, m] = xa, ya, za
    state[0], state[1], state[2], state[3], state[4], state[5], state[6] = xa, ya, za, tha, ths, xb, yb
    return m
