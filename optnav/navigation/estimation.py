"""The USV's estimate of the AUV from received messages and the modem's range (paper's Remark 3).

The paper assumes the USV knows the AUV's position; Remark 3 notes it only learns it from the
messages it receives. :class:`AuvEstimator` is a Kalman filter on the AUV's horizontal
position. Between messages it dead-reckons with what the USV knows of NL1 (speed ``v``, the
heading law (10) towards ``theta0``, from the last heading reported) and grows the covariance
by the position-rate noise's intensity; each received message reports the AUV's position (std
``position_std``), heading and depth, and the modem measures the range (std ``range_std``,
an extended-Kalman update). Plain scalar Python: it runs at every integrator step.

:func:`risk_error_reserve` turns the filter's covariance into the risk a window must keep back:
the USV books the risk ``integral C(d_hat) dt`` along its *estimated* distance, while the
window's budget is checked along the true one.
"""

from __future__ import annotations

import math

from optnav.navigation.control import heading_rate

__all__ = ["AuvEstimator", "risk_error_reserve"]


class AuvEstimator:
    """Kalman filter of the AUV's horizontal position ``(x, y)`` (metres) seen from the USV.

    Parameters
    ----------
    x, y, z, theta : float
        The AUV's known start (metres, radians; ``z`` up).
    v, theta0, w_max : float
        NL1: speed (m/s), commanded heading (rad), turn rate (rad/s).
    q_x, q_y : float
        Diffusion intensities of the position noise, m^2/s (variance times hold time).
    position_std, range_std : float
        Measurement stds, metres.
    """

    def __init__(
        self, x: float, y: float, z: float, theta: float, v: float, theta0: float, w_max: float,
        q_x: float, q_y: float, position_std: float, range_std: float,
    ) -> None:
        self.x, self.y, self.z, self.theta = x, y, z, theta
        self.v, self.theta0, self.w_max = v, theta0, w_max
        self.q_x, self.q_y = q_x, q_y
        self.r_pos, self.r_rng = position_std**2, range_std**2
        self.pxx, self.pxy, self.pyy = 0.0, 0.0, 0.0
        self.updates = 0

    def predict(self, dt: float) -> None:
        """Dead-reckon one step of ``dt`` seconds with NL1 and grow the covariance."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        self.x += self.v * c * dt
        self.y += self.v * s * dt
        self.theta += heading_rate(self.theta, self.theta0, self.w_max) * dt
        self.pxx += self.q_x * dt
        self.pyy += self.q_y * dt

    def _update(self, hx: float, hy: float, innov: float, r: float) -> None:
        """Scalar Kalman update with measurement row ``(hx, hy)``, innovation and variance ``r``."""
        phx = self.pxx * hx + self.pxy * hy
        phy = self.pxy * hx + self.pyy * hy
        s = hx * phx + hy * phy + r
        kx, ky = phx / s, phy / s
        self.x += kx * innov
        self.y += ky * innov
        self.pxx -= kx * phx
        self.pxy -= kx * phy
        self.pyy -= ky * phy

    def message(self, x_m: float, y_m: float, z_m: float, theta_m: float) -> None:
        """Fuse a received message: the AUV's reported position (m), depth and heading (rad)."""
        self._update(1.0, 0.0, x_m - self.x, self.r_pos)
        self._update(0.0, 1.0, y_m - self.y, self.r_pos)
        self.z, self.theta = z_m, theta_m
        self.updates += 1

    def range(self, xs: float, ys: float, zs: float, measured: float) -> None:
        """Fuse the modem's range ``measured`` (m) from the USV at ``(xs, ys, zs)`` (EKF)."""
        rx, ry, rz = self.x - xs, self.y - ys, self.z - zs
        pred = math.sqrt(rx * rx + ry * ry + rz * rz)
        if pred <= 0:
            return
        self._update(rx / pred, ry / pred, measured - pred, self.r_rng)

    def radial_std(self, ux: float, uy: float) -> float:
        """Std (m) of the estimate along the horizontal unit vector ``(ux, uy)``."""
        return math.sqrt(max(ux * ux * self.pxx + 2 * ux * uy * self.pxy + uy * uy * self.pyy, 0.0))

    def radial_diffusion(self, ux: float, uy: float) -> float:
        """Growth rate (m^2/s) of the estimate's variance along ``(ux, uy)`` between messages."""
        return ux * ux * self.q_x + uy * uy * self.q_y


def risk_error_reserve(
    est: AuvEstimator, ux: float, uy: float, t: float, tau_m: float, slope: float, z: float
) -> float:
    """Risk (s) to keep back for the estimation error over the next ``t`` seconds.

    The radial error ``e = d - d_hat`` of the estimate is modelled as a stationary process of
    variance ``s^2 = P_r + q_r tau_m / 2`` (``P_r`` the filter's radial variance now, ``q_r``
    its growth rate between messages, so ``s^2`` is the variance averaged over the mean gap
    ``tau_m`` between received messages) with correlation time ``tau_m`` (a message resets
    it): ``std(integral_0^t e) <= s min(t, sqrt(2 tau_m t))``. To first order the booked and
    the true risk differ by ``|C'(d_low)|`` times that integral (``slope``); the reserve is
    ``z`` of its std.

    Parameters
    ----------
    est : AuvEstimator
        The filter, at the window's start.
    ux, uy : float
        Direction of the AUV from the USV (horizontal components of the unit vector).
    t : float
        Seconds ahead (the window), >= 0.
    tau_m : float
        Mean seconds between received messages, > 0.
    slope : float
        ``|dC/dd|`` at the lowest distance the plan may reach, 1/(m s).
    z : float
        Quantile (e.g. the closed loop's per-window ``risk_z``).

    Returns
    -------
    float
        ``z slope s min(t, sqrt(2 tau_m t))``, risk units (seconds).
    """
    s2 = est.radial_std(ux, uy) ** 2 + 0.5 * est.radial_diffusion(ux, uy) * tau_m
    t = max(t, 0.0)
    return z * abs(slope) * math.sqrt(max(s2, 0.0)) * min(t, math.sqrt(2.0 * tau_m * t))
