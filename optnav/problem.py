"""The distance-profile planning problem of Savkin, Verma and Anstee (2022), section 3.

Over one planning window ``[0, T]`` (time measured from the window start ``t0``) with ``N``
samples ``t_k = k*T/N``, choose a distance profile ``D(t)`` with ``D(0) = d0`` to maximise

    F(D) = sum_{k=0}^{N} P(D(t_k))                                   (eq. 14)

subject to ``D(t) >= D1`` (eq. 4), ``|dD/dt| <= h`` (eq. 6) and
``integral_0^T C(D(t)) dt <= eps`` (eq. 5), where ``C(d) = 0`` for ``d >= D2``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from optnav._types import FloatArray
from optnav._validate import integer, real
from optnav.errors import InvalidParameterError, ProblemTooLargeError, ScaleError
from optnav.models import (
    Model,
    ReceptionModel,
    ReciprocalReception,
    ReciprocalRisk,
    RiskModel,
    model_from_dict,
)

__all__ = ["MAX_SAMPLES", "MIN_RATE_STEP", "MIN_RATE_STEP_ULPS", "DistanceProblem", "RateBound",
           "paper_problem"]


#: Largest ``N`` accepted: every solver and the evaluator hold arrays of ``N + 1`` floats (80 MB
#: each at this size); larger requests raise ProblemTooLargeError instead of exhausting memory.
MAX_SAMPLES = 10**7


#: Smallest rate step ``h * delta`` the solvers accept, in units in the last place of the
#: largest reachable distance ``d_max = d0 + h*T``: below it the samples, stored as doubles,
#: cannot resolve one step (the evaluator's rate check allows ``RATE_ULPS = 4`` ulp of rounding
#: per piece, so at this limit rounding is at most 4e-4 of a step).
MIN_RATE_STEP_ULPS = 1e4
#: The same limit as a dimensionless ratio: ``h * delta / d_max >= MIN_RATE_STEP`` (about
#: 2.2e-12; e.g. ``h >= 1.5e-10 m/s`` at the paper's ``delta = 1 s`` and ``d0 = 50 m``).
MIN_RATE_STEP = MIN_RATE_STEP_ULPS * float(np.finfo(np.float64).eps)


@runtime_checkable
class RateBound(Protocol):
    """A distance-dependent bound on the rate ``e = dD/dt`` (beyond the constant ``h``).

    Used for speed-feasible planning: the rate a USV can realise with NL2 depends on the
    distance and on whether it is opening or closing (see :mod:`optnav.navigation.control`).
    """

    def max_rate(self, d: ArrayLike, direction: ArrayLike) -> FloatArray:
        """Largest admissible ``|e|`` (m/s) at distance ``d`` moving in ``direction`` (+1 opening,
        -1 closing)."""
        ...

    def admissible(self, a: ArrayLike, b: ArrayLike, e: ArrayLike) -> NDArray[np.bool_]:
        """Whether the constant rate ``e`` is admissible all along the piece from ``a`` to ``b``."""
        ...


@dataclasses.dataclass(frozen=True, kw_only=True, eq=True)
class DistanceProblem:
    """One planning window of the distance-profile problem (immutable, validated).

    Parameters
    ----------
    d0 : float
        Measured distance at the window start, metres; ``d0 >= D1``.
    T : float
        Window length, seconds; ``T > 0``.
    N : int
        Number of sampling intervals; messages are sent at the ``N + 1`` instants ``k*T/N``.
    D1 : float
        Collision distance, metres: ``D(t) >= D1`` always; ``0 < D1 < D2``.
    D2 : float
        Safe distance, metres: the risk rate is zero at ``d >= D2``.
    h : float
        Bound on ``|dD/dt|``, metres per second; ``h > 0``.
    eps : float
        Risk budget, the bound on ``integral_0^T C(D(t)) dt``; ``eps > 0``.
    reception : ReceptionModel, default ReciprocalReception(offset=1.2)
        ``P(d)``, the probability a message sent at distance ``d`` is received.
    risk : RiskModel, default ReciprocalRisk()
        ``C(d)`` below ``D2`` (the problem applies the cut-off at ``D2``).
    rate_bound : RateBound, optional
        An extra distance-dependent bound on ``|dD/dt|`` (speed-feasible planning).

    Raises
    ------
    InvalidParameterError
        Naming the parameter and the value, for any invalid field.
    """

    d0: float
    T: float
    N: int
    D1: float
    D2: float
    h: float
    eps: float
    reception: ReceptionModel = dataclasses.field(default_factory=ReciprocalReception)
    risk: RiskModel = dataclasses.field(default_factory=ReciprocalRisk)
    rate_bound: RateBound | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("d0", "T", "D1", "D2", "h", "eps"):
            set_(self, name, real(name, getattr(self, name)))
        set_(self, "N", integer("N", self.N))
        if self.N < 1:
            raise InvalidParameterError("N", self.N, "must be >= 1")
        if self.N > MAX_SAMPLES:
            raise ProblemTooLargeError(
                "sampling intervals N", self.N, MAX_SAMPLES, "plan over shorter windows (N <= 1e7)"
            )
        for name in ("T", "D1", "D2", "h", "eps"):
            if getattr(self, name) <= 0:
                raise InvalidParameterError(name, getattr(self, name), "must be > 0")
        if not self.D1 < self.D2:
            raise InvalidParameterError(
                "D1", self.D1, "must be < D2", context=f"D2={self.D2!r}"
            )
        if not math.isfinite(self.d0 + self.h * self.T):
            raise InvalidParameterError(
                "h", self.h, "must keep the largest reachable distance d0 + h*T finite",
                context=f"d0={self.d0!r}, T={self.T!r}",
            )
        if self.d0 < self.D1:
            raise InvalidParameterError(
                "d0", self.d0, "must be >= D1 (Assumption 1, eq. 17)", context=f"D1={self.D1!r}"
            )
        if not isinstance(self.reception, ReceptionModel):
            raise InvalidParameterError(
                "reception", self.reception, "must be a ReceptionModel (e.g. CallableReception(f))"
            )
        if not isinstance(self.risk, RiskModel):
            raise InvalidParameterError(
                "risk", self.risk, "must be a RiskModel (e.g. CallableRisk(f))"
            )
        if self.rate_bound is not None and not isinstance(self.rate_bound, RateBound):
            raise InvalidParameterError(
                "rate_bound", self.rate_bound, "must provide max_rate(d, direction) and admissible(a, b, e)"
            )
        self.reception.check(self.D1, self.d_max)
        self.risk.check(self.D1, max(self.D1, min(self.D2, self.d_max)))

    # -- derived quantities --------------------------------------------------------------
    @property
    def delta(self) -> float:
        """Sampling interval ``T / N``, seconds."""
        return self.T / self.N

    @property
    def times(self) -> FloatArray:
        """Sample times ``k*T/N``, shape ``(N+1,)``, seconds from the window start."""
        return np.linspace(0.0, self.T, self.N + 1)

    @property
    def d_max(self) -> float:
        """Largest reachable distance ``d0 + h*T``, metres."""
        return self.d0 + self.h * self.T

    @property
    def rate_step_ratio(self) -> float:
        """``h * delta / d_max``: one sample-to-sample rate step against the largest reachable
        distance (dimensionless, the same in every unit system)."""
        return self.h * self.delta / self.d_max

    def check_scale(self) -> None:
        """Refuse a problem double precision cannot solve reliably, before any work.

        Every solver calls it (through :func:`optnav.solve`, :func:`optnav.solve_discrete`
        and :func:`optnav.solve_continuous`). The rule: the rate step ``h * delta`` must be at
        least :data:`MIN_RATE_STEP_ULPS` (1e4) units in the last place of ``d_max = d0 + h*T``,
        i.e. ``rate_step_ratio >= MIN_RATE_STEP`` (about 2.2e-12). Below it, one step of the
        samples is lost in their own rounding and no answer could be checked.

        Raises
        ------
        ScaleError
            Naming the ratio ``h*delta/d_max``, its value and the limit.
        """
        ratio = self.rate_step_ratio
        if not ratio >= MIN_RATE_STEP:
            raise ScaleError(
                "h*delta/d_max", ratio,
                f"must be >= {MIN_RATE_STEP:.3g} ({MIN_RATE_STEP_ULPS:g} units in the last place): "
                "double precision cannot resolve one rate step h*delta against the distances; "
                "raise h or lengthen the sampling interval T/N",
                context=f"h={self.h!r}, delta={self.delta!r}, d_max={self.d_max!r}",
            )

    def risk_rate(self, d: ArrayLike) -> FloatArray:
        """``C(d)`` with the problem's cut-off: zero at ``d >= D2``.

        Parameters
        ----------
        d : array_like
            Distances, metres.
        """
        x = np.asarray(d, dtype=np.float64)
        out = np.zeros(x.shape)
        below = x < self.D2
        if below.any():
            out[below] = self.risk(x[below])
        return out

    def replace(self, **changes: Any) -> DistanceProblem:
        """A copy with some fields changed (validated again; unknown fields are rejected)."""
        _check_fields(changes)
        return dataclasses.replace(self, **changes)

    # -- serialisation -------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The fields as plain data (models as ``{kind = ..., ...}`` tables)."""
        out: dict[str, Any] = {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name not in ("reception", "risk", "rate_bound")
        }
        out["reception"] = self.reception.to_dict()
        out["risk"] = self.risk.to_dict()
        if self.rate_bound is not None and hasattr(self.rate_bound, "to_dict"):
            out["rate_bound"] = self.rate_bound.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DistanceProblem:
        """Build a problem from plain data (e.g. a parsed TOML file).

        Unknown keys are rejected, not ignored.

        Raises
        ------
        InvalidParameterError
            For unknown keys, missing fields or invalid values.
        """
        if not isinstance(data, Mapping):
            raise InvalidParameterError("problem", data, "must be a table of DistanceProblem fields")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise InvalidParameterError(
                unknown[0], data[unknown[0]], "is not a DistanceProblem field",
                context=f"known fields: {sorted(names)}",
            )
        required = {f.name for f in dataclasses.fields(cls)
                    if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING}
        missing = sorted(required - set(data))
        if missing:
            raise InvalidParameterError(missing[0], None, "is required")
        kwargs = dict(data)
        for role in ("reception", "risk"):
            if role in kwargs and not isinstance(kwargs[role], Model):
                kwargs[role] = model_from_dict(role, kwargs[role])
        if "rate_bound" in kwargs and isinstance(kwargs["rate_bound"], Mapping):
            from optnav.navigation.ratebound import rate_bound_from_dict  # local: optional feature

            kwargs["rate_bound"] = rate_bound_from_dict(kwargs["rate_bound"])
        return cls(**kwargs)


def _check_fields(changes: Mapping[str, Any]) -> None:
    names = {f.name for f in dataclasses.fields(DistanceProblem)}
    unknown = sorted(set(changes) - names)
    if unknown:
        raise InvalidParameterError(
            unknown[0], changes[unknown[0]], "is not a DistanceProblem field",
            context=f"known fields: {sorted(names)}",
        )


def paper_problem(**changes: Any) -> DistanceProblem:
    """The section 5 instance of the paper (one window), with optional changes.

    ``d0 = 50 m, T = 50 s, N = 50, D1 = 10 m, D2 = 110 m, h = 0.3 m/s, eps = 0.95``,
    ``P(d) = 1/(1.2 + d)``, ``C(d) = 1/d``. The paper never states ``d0`` or ``eps`` for a
    single window; these are the values used throughout optnav's references.
    """
    _check_fields(changes)
    base: dict[str, Any] = dict(d0=50.0, T=50.0, N=50, D1=10.0, D2=110.0, h=0.3, eps=0.95)
    base.update(changes)
    return DistanceProblem(**base)
