"""Acceleration-limited speed tracking: a short-horizon QP, solved with OSQP, warm-started.

NL2 asks for a piecewise-constant ``dD/dt`` and hence a USV speed that jumps at every rate
change. A real USV has a bounded acceleration ``a_max``. Every ``tau`` seconds this layer
chooses the next ``H`` speed commands ``u_0..u_{H-1}`` (held for ``tau`` each) by

    minimise   q * sum_j (s_j - s_ref_j)**2 + r * sum_j (u_j - v_cmd_j)**2
    subject to |u_0 - v_now| <= a_max*tau,  |u_j - u_{j-1}| <= a_max*tau,  V_min <= u_j <= V_max

where ``s_j = s_0 + tau * sum_{i<=j} (u_i - v)`` is the predicted along-track separation,
``s_ref_j = sign(s_0) * sqrt(D_j**2 - rho**2)`` the separation that puts the distance on the
plan ``D`` at ``t + (j+1)*tau``, and ``v_cmd_j`` NL2's (eq. 15) speed command there. The first
command is applied through a rate limiter, so the realised speed obeys ``|dv_s/dt| <= a_max``
exactly; the QP guarantees the limiter never clips (``|u_0 - v_now| <= a_max*tau``).

The QP matrices depend only on ``(q, r, tau, H)``: OSQP is set up once; each step updates the
linear term and the first constraint's bounds and warm-starts from the previous solution
shifted by one step.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .errors import InvalidParameterError, SolverError

__all__ = ["SpeedTracker", "TrackingConfig"]

FloatArray = NDArray[np.float64]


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
    """

    a_max: float = 0.05
    tau: float = 0.5
    horizon: int = 20
    q: float = 1.0
    r: float = 0.1

    def __post_init__(self) -> None:
        for name in ("a_max", "tau", "q", "r"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise InvalidParameterError(name, v, "must be finite and > 0")
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or self.horizon < 2:
            raise InvalidParameterError("horizon", self.horizon, "must be an integer >= 2")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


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

        self.config = config
        self.v_min, self.v_max = float(v_min), float(v_max)
        H, tau = config.horizon, config.tau
        self._L = np.tril(np.ones((H, H))) * tau
        P = 2.0 * (config.q * self._L.T @ self._L + config.r * np.eye(H))
        diff = sp.eye(H, format="csc") - sp.eye(H, k=-1, format="csc")
        A = sp.vstack([diff, sp.eye(H)], format="csc")
        step = config.a_max * tau
        self._l = np.concatenate([np.full(H, -step), np.full(H, self.v_min)])
        self._u = np.concatenate([np.full(H, step), np.full(H, self.v_max)])
        self._solver = osqp.OSQP()
        self._solver.setup(
            sp.triu(sp.csc_matrix(P), format="csc"),
            np.zeros(H),
            A,
            self._l.copy(),
            self._u.copy(),
            verbose=False,
            warm_starting=True,
            eps_abs=1e-6,
            eps_rel=1e-6,
            polishing=False,
            max_iter=4000,
        )
        self._x: FloatArray | None = None
        self.solves = 0
        self.iterations = 0
        self.seconds = 0.0
        self.solver_seconds = 0.0

    def command(self, v_now: float, v_auv: float, s0: float, s_ref: FloatArray, v_cmd: FloatArray) -> float:
        """Solve one QP; return the first speed command ``u_0``, m/s.

        Parameters
        ----------
        v_now : float
            Current USV speed (actuator state), m/s.
        v_auv : float
            AUV speed assumed over the horizon, m/s.
        s0 : float
            Current along-track separation, metres.
        s_ref : (H,) ndarray
            Reference separation at the end of each step, metres.
        v_cmd : (H,) ndarray
            NL2's speed command at each step, m/s (clipped to the speed range).

        Raises
        ------
        SolverError
            If OSQP returns no usable solution.
        """
        start = time.perf_counter()
        cfg = self.config
        L = self._L
        c = np.asarray(s_ref, dtype=float) - s0 + L @ np.full(cfg.horizon, v_auv)
        vc = np.clip(np.asarray(v_cmd, dtype=float), self.v_min, self.v_max)
        qvec = -2.0 * (cfg.q * (L.T @ c) + cfg.r * vc)
        step = cfg.a_max * cfg.tau
        lo, hi = self._l, self._u
        # u_0 - 0 in [v_now - step, v_now + step] (first row of the difference matrix is u_0)
        lo[0] = max(v_now - step, self.v_min)
        hi[0] = min(v_now + step, self.v_max)
        if lo[0] > hi[0]:  # current speed outside the range (disturbance): move towards it
            lo[0] = hi[0] = min(max(v_now, self.v_min), self.v_max)
        self._solver.update(q=qvec, l=lo, u=hi)
        if self._x is not None:
            self._solver.warm_start(x=np.concatenate([self._x[1:], self._x[-1:]]))
        res = self._solver.solve(raise_error=False)  # status checked below
        status = str(res.info.status)
        if res.x is None or not np.all(np.isfinite(res.x)) or "solved" not in status.lower():
            raise SolverError("osqp", status, "speed-tracking QP")
        self._x = np.asarray(res.x, dtype=float)
        self.solves += 1
        self.iterations += int(res.info.iter)
        self.solver_seconds += float(res.info.solve_time)
        self.seconds += time.perf_counter() - start
        u0 = float(self._x[0])
        return min(max(u0, lo[0]), hi[0])

    @property
    def last_solution(self) -> FloatArray | None:
        """The full command sequence ``u_0..u_{H-1}`` of the last solve (m/s), or ``None``."""
        return None if self._x is None else self._x.copy()

    def stats(self) -> dict[str, Any]:
        """Solves, total OSQP iterations, wall seconds in :meth:`command`, OSQP's own solve seconds."""
        return {
            "solves": self.solves,
            "iterations": self.iterations,
            "seconds": self.seconds,
            "osqp_solve_seconds": self.solver_seconds,
            "mean_iterations": self.iterations / self.solves if self.solves else math.nan,
        }
