"""Acceleration-limited speed tracking: a short-horizon QP, solved with OSQP, warm-started.

NL2 asks for a piecewise-constant ``dD/dt`` and hence a USV speed that jumps at every rate
change. A real USV has a bounded acceleration ``a_max``. Every ``tau`` seconds this layer
chooses the next ``H`` speed commands (held for ``tau`` each). It works with the *opening
speed* ``w = side * (u - v)`` (``side = sign(s)``, ``u`` the USV speed, ``v`` the AUV's), so
that ``|s|`` grows by ``tau * w`` per step whichever side the USV is on and the QP matrices
never change:

    minimise   q * sum_j (|s|_j - |s_ref|_j)**2 + r * sum_j (w_j - w_cmd_j)**2
               + rho_s * sum_j sigma_j**2 + mu_s * sum_j sigma_j
    subject to |w_0 - w_now| <= a_max*tau,  |w_j - w_{j-1}| <= a_max*tau,
               lo_j <= w_j <= hi_j,                                (speed range, rate cap)
               |s|_j + sigma_j >= s_min,  sigma_j >= 0              (soft d >= D1)

where ``|s|_j = |s_0| + tau * sum_{i<=j} w_i`` is the predicted along-track separation,
``|s_ref|_j = sqrt(D_j**2 - rho**2)`` the separation that puts the distance on the plan ``D``
at ``t + (j+1)*tau``, ``w_cmd_j`` NL2's (eq. 15) command there, ``s_min = sqrt(D1**2 - rho**2)``
and the rate cap ``|w_j| <= h * D_j / |s_ref|_j`` keeps ``|dd/dt| <= h`` (eq. 6) along the
plan's geometry. The box is widened, where needed, to what the acceleration limit can reach
from ``w_now``, so the QP is always feasible; the slack ``sigma`` makes the ``D1`` constraint
soft (an exact penalty with weight ``mu_s``) for the same reason. With ``enforce_limits=False``
only the acceleration and speed limits are kept.

The first command is applied through a rate limiter, so the realised speed obeys
``|dv_s/dt| <= a_max`` exactly; the QP guarantees the limiter never clips. OSQP is set up once
(the matrices depend only on ``q, r, tau, H``); each step updates the linear term and the
bounds and warm-starts from the previous solution shifted by one step.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from optnav._types import BoolArray, FloatArray
from optnav._validate import integer, real
from optnav.errors import InvalidParameterError, SolverError
from optnav.navigation.control import nl2_speed_geometric

__all__ = ["SpeedTracker", "TrackingConfig", "horizon_reference"]

#: Below this reference separation (metres) the rate cap is replaced by ``BIG_CAP``.
ABEAM_REF = 1e-6
#: Rate cap (m/s) used abeam of the plan's geometry (no cap: the speed range binds first).
BIG_CAP = 1e6


@dataclasses.dataclass(frozen=True, kw_only=True)
class TrackingConfig:
    """Parameters of the tracking layer.

    Parameters
    ----------
    a_max : float, default 0.05
        Largest ``|dv_s/dt|``, m/s^2.
    tau : float, default 0.5
        Control period (the QP's step), seconds; a multiple of the integrator step.
    horizon : int, default 20
        Number of steps ``H`` in the QP.
    q : float, default 1.0
        Weight on the separation error, 1/m^2.
    r : float, default 0.1
        Weight on the deviation from NL2's speed command, s^2/m^2.
    enforce_limits : bool, default True
        Add the rate cap ``|dd/dt| <= h`` and the soft ``d >= D1`` constraint.
    slack_weight : float, default 100
        ``rho_s = mu_s`` of the soft ``D1`` constraint.
    d1_margin : float, default 0.2
        Metres added to ``D1`` in the QP: the prediction holds each command for ``tau`` while
        the rate-limited actuator ramps to it, which lets the realised distance dip a few
        centimetres below the predicted one.
    """

    a_max: float = 0.05
    tau: float = 0.5
    horizon: int = 20
    q: float = 1.0
    r: float = 0.1
    enforce_limits: bool = True
    slack_weight: float = 100.0
    d1_margin: float = 0.2

    def __post_init__(self) -> None:
        for name in ("a_max", "tau", "q", "r", "slack_weight"):
            object.__setattr__(self, name, real(name, getattr(self, name), lo=0.0, lo_open=True))
        horizon = integer("horizon", self.horizon, lo=2, reason="must be an integer >= 2")
        object.__setattr__(self, "horizon", horizon)
        object.__setattr__(self, "d1_margin", real("d1_margin", self.d1_margin, lo=0.0))
        if not isinstance(self.enforce_limits, bool):
            raise InvalidParameterError("enforce_limits", self.enforce_limits, "must be True or False")

    def to_dict(self) -> dict[str, Any]:
        """Plain data (the fields)."""
        return dataclasses.asdict(self)


def horizon_reference(
    D: FloatArray, e: FloatArray, rho: float, side: float, v: float, h: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The QP's references along the plan: separation, NL2's speed command and the rate cap.

    Parameters
    ----------
    D : (H,) ndarray
        Planned distance at the end of each QP step, metres.
    e : (H,) ndarray
        Planned rate ``dD/dt`` on each step, m/s.
    rho : float
        Cross-track offset, metres.
    side : float
        ``+1`` (USV ahead) or ``-1`` (behind).
    v : float
        AUV speed, m/s.
    h : float
        Rate bound of eq. (6), m/s.

    Returns
    -------
    s_ref, v_cmd, rate_cap : (H,) ndarray
        ``side * sqrt(D**2 - rho**2)`` (metres, 0 where ``D <= rho``); NL2's command
        :func:`~optnav.navigation.control.nl2_speed_geometric` on that geometry (m/s, ``+-inf``
        abeam; the tracker clips it to the speed range); ``h * D / |s_ref|`` (m/s), the opening
        speed that keeps ``|dd/dt| <= h``, ``BIG_CAP`` abeam.
    """
    abs_ref = np.sqrt(np.maximum(D * D - rho * rho, 0.0))
    s_ref = side * abs_ref
    v_cmd = np.array(
        [
            nl2_speed_geometric(s, d, v, rate, side)
            for s, d, rate in zip(s_ref.tolist(), D.tolist(), e.tolist(), strict=True)
        ]
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        cap = np.where(abs_ref > ABEAM_REF, h * D / abs_ref, BIG_CAP)
    return s_ref, v_cmd, cap


class SpeedTracker:
    """The tracking QP of the module docstring, one OSQP instance reused for every step.

    Parameters
    ----------
    config : TrackingConfig
    v_min, v_max : float
        USV speed range, m/s.
    """

    def __init__(self, config: TrackingConfig, v_min: float, v_max: float) -> None:
        import osqp
        import scipy.sparse as sp  # imported with the tracker: import optnav stays light

        self.config = config
        self.v_min, self.v_max = float(v_min), float(v_max)
        H, tau = config.horizon, config.tau
        self._H = H
        self._L = np.tril(np.ones((H, H))) * tau
        P_w = sp.csc_matrix(2.0 * (config.q * self._L.T @ self._L + config.r * np.eye(H)))
        diff = sp.eye(H, format="csc") - sp.eye(H, k=-1, format="csc")
        Z = sp.csc_matrix((H, H))
        I_ = sp.eye(H, format="csc")
        settings = dict(
            verbose=False, warm_starting=True, eps_abs=1e-6, eps_rel=1e-6, polishing=False, max_iter=10000
        )
        # two instances, each set up once: without the D1 rows (the common case, about half the
        # iterations) and with them and their slack (only when a D1 row can bind)
        self._plain = osqp.OSQP()
        A = sp.vstack([diff, I_], format="csc")
        self._plain.setup(
            sp.triu(P_w, format="csc"),
            np.zeros(H),
            A,
            np.full(2 * H, -1e30),
            np.full(2 * H, 1e30),
            **settings,
        )
        self._soft = osqp.OSQP()
        P = sp.block_diag([P_w, 2.0 * config.slack_weight * I_], format="csc")
        A = sp.vstack(
            [
                sp.hstack([diff, Z]),
                sp.hstack([I_, Z]),
                sp.hstack([sp.csc_matrix(self._L), I_]),
                sp.hstack([Z, I_]),
            ],
            format="csc",
        )
        self._soft.setup(
            sp.triu(P, format="csc"),
            np.zeros(2 * H),
            A,
            np.full(4 * H, -1e30),
            np.full(4 * H, 1e30),
            **settings,
        )
        self._x_plain: FloatArray | None = None
        self._x_soft: FloatArray | None = None
        self._x: FloatArray | None = None
        self._sigma: FloatArray | None = None
        self._side = 1.0
        self._v_auv = 0.0
        self.solves = 0
        self.soft_solves = 0
        self.inaccurate = 0
        self.iterations = 0
        self.seconds = 0.0
        self.solver_seconds = 0.0

    def command(
        self,
        v_now: float,
        v_auv: float,
        s0: float,
        s_ref: ArrayLike,
        v_cmd: ArrayLike,
        *,
        s_min: float = 0.0,
        rate_cap: ArrayLike | None = None,
    ) -> float:
        """Solve one QP; return the first speed command ``u_0``, m/s.

        Parameters
        ----------
        v_now : float
            Current USV speed (actuator state), m/s.
        v_auv : float
            AUV speed assumed over the horizon, m/s.
        s0 : float
            Current along-track separation, metres (its sign is the side).
        s_ref : (H,) array_like
            Reference separation at the end of each step, metres (same sign as ``s0``).
        v_cmd : (H,) array_like
            NL2's speed command at each step, m/s.
        s_min : float, default 0
            Smallest admissible ``|s|`` (``sqrt(D1**2 - rho**2)``), metres (used when
            ``enforce_limits``).
        rate_cap : (H,) array_like, optional
            Largest ``|w_j|`` keeping ``|dd/dt| <= h``, m/s (used when ``enforce_limits``).

        Returns
        -------
        float
            ``u_0`` within ``a_max * tau`` of ``v_now`` and inside ``[v_min, v_max]``, m/s.

        Raises
        ------
        SolverError
            If OSQP returns no usable solution.
        """
        start = time.perf_counter()
        cfg = self.config
        side = 1.0 if s0 >= 0 else -1.0
        abs_s0 = abs(s0)
        c = np.abs(np.asarray(s_ref, dtype=float)) - abs_s0
        wc = side * (np.clip(np.asarray(v_cmd, dtype=float), self.v_min, self.v_max) - v_auv)
        step = cfg.a_max * cfg.tau
        w_now = side * (v_now - v_auv)
        lo, hi = self._box(side, v_auv, w_now, step, rate_cap)
        qw = -2.0 * (cfg.q * (self._L.T @ c) + cfg.r * wc)
        binding = np.zeros(self._H, dtype=bool)
        if cfg.enforce_limits:
            # a D1 row can bind only if closing as fast as the box allows brings |s| below s_min
            worst = abs_s0 + cfg.tau * np.cumsum(np.minimum(lo, 0.0))
            binding = worst < s_min
        x = self._solve(qw, lo, hi, w_now, step, binding, s_min - abs_s0)
        self._side = side
        self._v_auv = v_auv
        self.seconds += time.perf_counter() - start
        w0 = min(max(float(x[0]), w_now - step), w_now + step)
        return min(max(v_auv + side * w0, self.v_min), self.v_max)

    def _box(
        self, side: float, v_auv: float, w_now: float, step: float, rate_cap: ArrayLike | None
    ) -> tuple[FloatArray, FloatArray]:
        """Bounds ``lo, hi`` (each (H,), m/s) on the opening speeds ``w_j``.

        The speed range (and the rate cap, with ``enforce_limits``), widened to what the
        acceleration limit can reach from ``w_now`` so that the QP is always feasible.
        """
        H = self._H
        a, b = side * (self.v_min - v_auv), side * (self.v_max - v_auv)
        lo, hi = np.full(H, min(a, b)), np.full(H, max(a, b))
        if self.config.enforce_limits and rate_cap is not None:
            cap = np.asarray(rate_cap, dtype=float)
            lo, hi = np.maximum(lo, -cap), np.minimum(hi, cap)
        reach = step * np.arange(1, H + 1)
        return np.minimum(lo, w_now + reach), np.maximum(hi, w_now - reach)

    def _solve(
        self,
        qw: FloatArray,
        lo: FloatArray,
        hi: FloatArray,
        w_now: float,
        step: float,
        binding: BoolArray,
        s_low: float,
    ) -> FloatArray:
        """Update, warm-start and solve the plain or the soft-``D1`` OSQP instance.

        Parameters
        ----------
        qw : (H,) ndarray
            Linear term of the objective in ``w``, s/m.
        lo, hi : (H,) ndarray
            Box on ``w`` from :meth:`_box`, m/s.
        w_now : float
            Current opening speed, m/s.
        step : float
            ``a_max * tau``, m/s.
        binding : (H,) ndarray of bool
            Steps whose ``D1`` row can bind (the soft instance is used if any can).
        s_low : float
            ``s_min - |s_0|``, metres: the lower bound of the ``D1`` rows.

        Returns
        -------
        (H,) ndarray
            The opening speeds ``w_0..w_{H-1}``, m/s.
        """
        H, cfg = self._H, self.config
        lo_d = np.concatenate([np.full(H, -step), lo])
        hi_d = np.concatenate([np.full(H, step), hi])
        lo_d[0], hi_d[0] = w_now - step, w_now + step
        if binding.any():
            solver = self._soft
            self.soft_solves += 1
            l_s = np.concatenate([lo_d, np.where(binding, s_low, -1e30), np.zeros(H)])
            u_s = np.concatenate([hi_d, np.full(H, 1e30), np.where(binding, 1e30, 0.0)])
            solver.update(q=np.concatenate([qw, np.full(H, cfg.slack_weight)]), l=l_s, u=u_s)
            prev = self._x_soft
            if prev is not None:
                solver.warm_start(x=np.concatenate([prev[1:H], prev[H - 1 : H], prev[H + 1 :], prev[-1:]]))
        else:
            solver = self._plain
            solver.update(q=qw, l=lo_d, u=hi_d)
            prev = self._x_plain
            if prev is not None:
                solver.warm_start(x=np.concatenate([prev[1:], prev[-1:]]))
        x = self._accept(solver.solve(raise_error=False))  # status checked in _accept
        if solver is self._soft:
            self._x_soft = x
            self._sigma = x[H:].copy()
        else:
            self._x_plain = x
            self._sigma = np.zeros(H)
        self._x = x[:H]
        return self._x

    def _accept(self, res: Any) -> FloatArray:
        """The solution vector of an OSQP result, counted in the statistics.

        Raises
        ------
        SolverError
            If OSQP returns no finite solution or neither converged nor hit its iteration limit.
        """
        status = str(res.info.status).lower()
        if (
            res.x is None
            or not np.all(np.isfinite(res.x))
            or not ("solved" in status or "maximum iterations" in status)
        ):
            raise SolverError("osqp", status, "speed-tracking QP")
        if status != "solved":
            # an iterate that is not fully converged is still a usable command: the
            # acceleration and speed limits are re-imposed on it in command()
            self.inaccurate += 1
        self.solves += 1
        self.iterations += int(res.info.iter)
        self.solver_seconds += float(res.info.solve_time)
        return np.asarray(res.x, dtype=float)

    @property
    def last_solution(self) -> FloatArray | None:
        """The speed commands ``u_0..u_{H-1}`` of the last solve (m/s), or ``None``."""
        if self._x is None:
            return None
        return self._v_auv + self._side * self._x

    @property
    def last_slack(self) -> FloatArray | None:
        """The slack ``sigma`` of the soft ``D1`` constraint in the last solve (m), or ``None``."""
        return None if self._sigma is None else self._sigma.copy()

    def stats(self) -> dict[str, Any]:
        """Counts (solves, soft-D1 solves, not fully converged), OSQP iterations, wall and OSQP seconds."""
        return {
            "solves": self.solves,
            "soft_solves": self.soft_solves,
            "inaccurate": self.inaccurate,
            "iterations": self.iterations,
            "seconds": self.seconds,
            "osqp_solve_seconds": self.solver_seconds,
            "mean_iterations": self.iterations / self.solves if self.solves else math.nan,
        }
