"""Reception probability P(d) and collision-risk density C(d) models.

A model is a scalar function of the distance ``d`` between the vehicles (metres). Reception
models return a probability in [0, 1] that a message sent at distance ``d`` is received (the
paper's ``P``, eq. 14); risk models return a non-negative risk rate per second (the paper's
``C``, eq. 5). Both must be non-increasing in ``d``.

The risk cut-off at ``D2`` (``C(d) = 0`` for ``d >= D2``) belongs to the problem, not to the
model: :class:`~optnav.problem.DistanceProblem` applies it, so the same model can serve
problems with different ``D2``.

Every model exposes its value, its derivative, its integral (exact where a closed form
exists, otherwise a composite Gauss-Legendre antiderivative with a relative error bound of
1e-12), and what is known of its shape (``convex``, ``concave``) so that solvers can choose a
formulation.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from optnav._types import FloatArray
from optnav._validate import real
from optnav.errors import InvalidParameterError

__all__ = ["Model", "ReceptionModel", "RiskModel", "model_from_dict", "register_model"]


#: Nodes and weights of the Gauss-Legendre rules used by the generic antiderivative.
_GL_LOW = np.polynomial.legendre.leggauss(10)
_GL_HIGH = np.polynomial.legendre.leggauss(20)
#: Relative accuracy the generic antiderivative is refined to (per cell, against the total).
QUADRATURE_RTOL = 1e-12


def _as_float_array(d: ArrayLike) -> FloatArray:
    return np.asarray(d, dtype=np.float64)


def _magnitude(x: FloatArray) -> FloatArray:
    """``|x|``, or 1 where ``x = 0``: the scale of a relative difference step (unit-free)."""
    ax = np.abs(x)
    return np.where(ax > 0, ax, 1.0)


def _check_positive(name: str, value: float) -> float:
    return real(name, value, lo=0.0, lo_open=True)


class Model:
    """A non-increasing scalar function of distance.

    Subclasses implement :meth:`__call__` and may override :meth:`derivative` and
    :meth:`integral` with closed forms. The class attributes ``convex`` and ``concave`` state
    what is known of the shape on ``d > 0`` (``None`` when unknown).
    """

    kind: ClassVar[str] = "model"
    role: ClassVar[str] = "model"
    convex: bool | None = None
    concave: bool | None = None
    #: True when ``f''`` is known to be positive and non-increasing in ``d`` (the
    #: continuous certificate's cell bounds rely on it).
    monotone_curvature: bool = False
    #: ``s`` when the model is exactly ``s / d`` (solvers then use the closed-form logarithms
    #: of the tent risk and the exact difference-of-convex split at ``D2``); ``None`` otherwise.
    reciprocal_scale: float | None = None
    #: True when :meth:`integral` is a closed form rather than a quadrature.
    exact_integral: bool = False
    #: True when the model is continuous at its :meth:`breakpoints` (kinks only, no jumps);
    #: the continuous certificate's second-order cell bounds then evaluate the model at a
    #: breakpoint instead of bounding a one-sided limit by monotonicity.
    continuous_at_breakpoints: bool = False

    def __call__(self, d: ArrayLike) -> FloatArray:  # pragma: no cover - abstract
        raise NotImplementedError

    def derivative(self, d: ArrayLike) -> FloatArray:
        """Derivative with respect to ``d`` (per metre); central differences by default.

        Parameters
        ----------
        d : array_like
            Distances, metres.

        Returns
        -------
        ndarray
            Same shape as ``d``.
        """
        x = _as_float_array(d)
        step = 1e-6 * _magnitude(x)
        return (self(x + step) - self(x - step)) / (2.0 * step)

    def derivative_bound(self, lo: ArrayLike, hi: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Rigorous lower and upper bounds of ``f'`` on each interval ``[lo, hi]``.

        The bounds hold wherever ``f`` is differentiable, i.e. between the declared
        :meth:`breakpoints` (a jump's Dirac mass and a kink's one-sided slopes at the
        breakpoint itself are excluded; the continuous certificate treats breakpoints as
        candidate points of their own). The default knows only what monotonicity gives,
        ``f' <= 0``, and, when ``monotone_curvature`` is declared and there are no
        breakpoints, that ``f'`` is increasing: ``[f'(lo), min(f'(hi), 0)]``. Models with
        closed forms override it.

        Parameters
        ----------
        lo, hi : array_like
            Interval ends, metres, ``lo <= hi`` (broadcast).

        Returns
        -------
        lower, upper : ndarray
            Broadcast shape of ``lo`` and ``hi``; units of the model per metre. ``-inf``
            where nothing is known.
        """
        lo_, hi_ = np.broadcast_arrays(_as_float_array(lo), _as_float_array(hi))
        if self.monotone_curvature and not self.breakpoints():
            return (np.asarray(self.derivative(lo_), float),
                    np.minimum(np.asarray(self.derivative(hi_), float), 0.0))
        return np.full(lo_.shape, -np.inf), np.zeros(lo_.shape)

    def second_derivative_bound(self, lo: ArrayLike,
                                hi: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Rigorous lower and upper bounds of ``f''`` on each interval ``[lo, hi]``.

        Valid between the declared :meth:`breakpoints` (see :meth:`derivative_bound`). The
        default: ``[f''(hi), f''(lo)]`` when ``monotone_curvature`` is declared and there are
        no breakpoints, otherwise unknown (``-inf, inf``): the continuous certificate then
        uses its first-order cell bounds for this model.

        Parameters
        ----------
        lo, hi : array_like
            Interval ends, metres, ``lo <= hi`` (broadcast).

        Returns
        -------
        lower, upper : ndarray
            Broadcast shape of ``lo`` and ``hi``; units of the model per square metre.
        """
        lo_, hi_ = np.broadcast_arrays(_as_float_array(lo), _as_float_array(hi))
        if self.monotone_curvature and not self.breakpoints():
            return (np.asarray(self.second_derivative(hi_), float),
                    np.asarray(self.second_derivative(lo_), float))
        return np.full(lo_.shape, -np.inf), np.full(lo_.shape, np.inf)

    # -- integration ---------------------------------------------------------------------
    def second_derivative(self, d: ArrayLike) -> FloatArray:
        """``f''(d)``, per square metre: central differences of :meth:`derivative` unless overridden."""
        x = _as_float_array(d)
        step = 1e-4 * _magnitude(x)
        return (self.derivative(x + step) - self.derivative(x - step)) / (2.0 * step)

    def integral(self, a: ArrayLike, b: ArrayLike) -> FloatArray:
        """Integral of the model from ``a`` to ``b`` (element-wise, broadcast).

        The default is a composite Gauss-Legendre antiderivative, refined cell by cell until a
        10-point and a 20-point rule agree to ``QUADRATURE_RTOL`` (1e-12) of the integral over
        the tabulated range; subclasses with a closed form override it.

        Parameters
        ----------
        a, b : array_like
            Lower and upper limits, metres (``b < a`` gives the negated integral).

        Returns
        -------
        ndarray
            Broadcast shape of ``a`` and ``b``; units of the model times metres.
        """
        a_, b_ = np.broadcast_arrays(_as_float_array(a), _as_float_array(b))
        if a_.size == 0:
            return np.zeros(a_.shape)
        table = self._table_covering(
            min(float(a_.min()), float(b_.min())), max(float(a_.max()), float(b_.max()))
        )
        return self._table_integral(np.minimum(a_, b_), np.maximum(a_, b_), table) * np.where(
            b_ < a_, -1.0, 1.0
        )

    def _table_integral(
        self, lo: FloatArray, hi: FloatArray, table: tuple[FloatArray, FloatArray]
    ) -> FloatArray:
        """``integral_lo^hi`` (``lo <= hi``) from the table without cancellation.

        Limits in one cell: one 20-point rule straight over ``[lo, hi]`` (a difference of two
        partial integrals from the cell's left edge would lose ``log10(cell/(hi - lo))``
        digits). Limits in different cells: the rule from ``lo`` up to the next edge, the
        tabulated whole cells between, and the rule from the last edge to ``hi``.
        """
        edges, cumulative = table
        last = len(edges) - 2
        ia = np.clip(np.searchsorted(edges, lo, side="right") - 1, 0, last)
        ib = np.clip(np.searchsorted(edges, hi, side="right") - 1, 0, last)
        same = ia == ib
        right = np.where(same, hi, edges[np.minimum(ia + 1, last + 1)])
        left = np.where(same, hi, edges[ib])
        whole = np.where(same, 0.0, cumulative[ib] - cumulative[np.minimum(ia + 1, last + 1)])
        return self._rule(lo, right) + whole + self._rule(left, hi)

    def _rule(self, a: FloatArray, b: FloatArray) -> FloatArray:
        """20-point Gauss-Legendre rule over ``[a, b]`` (element-wise)."""
        nodes, weights = _GL_HIGH
        half = 0.5 * (b - a)
        pts = (0.5 * (a + b))[..., None] + half[..., None] * nodes
        return np.asarray(half * np.sum(weights * self(pts), axis=-1), dtype=float)

    def _table_covering(self, lo: float, hi: float) -> tuple[FloatArray, FloatArray]:
        table = getattr(self, "_table", None)
        if table is None or lo < table[0][0] or hi > table[0][-1]:
            if table is not None:
                lo, hi = min(lo, table[0][0]), max(hi, table[0][-1])
            # a relative margin: the table is the same in metres as in millimetres
            span = hi - lo if hi > lo else max(abs(hi), 1e-300)
            table = self._build_table(max(lo - 1e-9 * span, 1e-300), hi + 1e-9 * span)
            object.__setattr__(self, "_table", table)
        return table

    def _cell_integrals(self, left: FloatArray, right: FloatArray) -> tuple[FloatArray, FloatArray]:
        half = 0.5 * (right - left)
        mid = 0.5 * (right + left)
        out = []
        for nodes, weights in (_GL_LOW, _GL_HIGH):
            pts = mid[:, None] + half[:, None] * nodes
            out.append(half * np.sum(weights * self(pts), axis=1))
        return out[0], out[1]

    def _build_table(self, lo: float, hi: float) -> tuple[FloatArray, FloatArray]:
        breaks = [b for b in self.breakpoints() if lo < b < hi]
        edges = np.unique(np.concatenate([np.linspace(lo, hi, 257), np.asarray(breaks, float)]))
        for _ in range(40):
            low, high = self._cell_integrals(edges[:-1], edges[1:])
            scale = max(float(np.sum(np.abs(high))), 1e-300)
            bad = np.abs(high - low) > QUADRATURE_RTOL * scale / len(high)
            if not bad.any():
                break
            mids = 0.5 * (edges[:-1][bad] + edges[1:][bad])
            edges = np.unique(np.concatenate([edges, mids]))
        else:  # pragma: no cover - only for pathological user models
            raise InvalidParameterError(
                self.role, self, "could not be integrated to 1e-12 relative accuracy"
            )
        cumulative = np.concatenate([[0.0], np.cumsum(high)])
        return edges, cumulative

    def breakpoints(self) -> tuple[float, ...]:
        """Distances (metres) where the model has a kink or a jump; used by quadrature."""
        return ()

    # -- validation and serialisation ----------------------------------------------------
    def check(self, lo: float, hi: float, *, samples: int = 2001) -> None:
        """Check numerically that the model is finite, in range and non-increasing on [lo, hi].

        Raises
        ------
        InvalidParameterError
            Naming the model's role (``reception`` or ``risk``) and the offending distances.
        """
        d = np.unique(np.concatenate([np.linspace(lo, hi, samples),
                                      [b for b in self.breakpoints() if lo <= b <= hi]]))
        try:
            v = _as_float_array(self(d))
        except Exception as exc:  # user callables may raise anything
            raise InvalidParameterError(self.role, self, f"raised {exc!r} when evaluated") from exc
        if v.shape != d.shape:
            raise InvalidParameterError(
                self.role, self, f"must return an array of the input's shape {d.shape}, got {v.shape}"
            )
        if not np.all(np.isfinite(v)):
            i = int(np.argmin(np.isfinite(v)))
            raise InvalidParameterError(self.role, self, f"must be finite, is {v[i]} at d={d[i]:.6g}")
        self._check_range(d, v)
        # relative to the model's own magnitude, so the verdict does not depend on the units
        rises = np.diff(v) > 1e-12 * float(np.max(np.abs(v)))
        if rises.any():
            i = int(np.argmax(rises))
            raise InvalidParameterError(
                self.role, self,
                f"must be non-increasing in distance, but rises from {v[i]:.6g} at d={d[i]:.6g} "
                f"to {v[i + 1]:.6g} at d={d[i + 1]:.6g}",
            )

    def _check_range(self, d: FloatArray, v: FloatArray) -> None:
        if np.any(v < 0):
            i = int(np.argmax(v < 0))
            raise InvalidParameterError(self.role, self, f"must be >= 0, is {v[i]:.6g} at d={d[i]:.6g}")

    def to_dict(self) -> dict[str, Any]:
        """Parameters as plain data (the TOML sub-table), including ``kind``."""
        raise InvalidParameterError(self.role, self, "cannot be serialised (a user callable)")

    def __repr__(self) -> str:
        try:
            params = {k: v for k, v in self.to_dict().items() if k != "kind"}
        except InvalidParameterError:
            params = {}
        inner = ", ".join(f"{k}={v!r}" for k, v in params.items())
        return f"{type(self).__name__}({inner})"

    def __eq__(self, other: object) -> bool:
        if type(self) is not type(other):
            return NotImplemented
        try:
            return self.to_dict() == other.to_dict()
        except InvalidParameterError:
            return self is other

    def __hash__(self) -> int:
        try:
            return hash(tuple(sorted((k, repr(v)) for k, v in self.to_dict().items())))
        except InvalidParameterError:
            return id(self)


class ReceptionModel(Model):
    """A message-reception probability ``P(d)`` in [0, 1], non-increasing in ``d``."""

    role: ClassVar[str] = "reception"

    def _check_range(self, d: FloatArray, v: FloatArray) -> None:
        if np.any((v < 0) | (v > 1)):
            i = int(np.argmax((v < 0) | (v > 1)))
            raise InvalidParameterError(
                self.role, self, f"must be a probability in [0, 1], is {v[i]:.6g} at d={d[i]:.6g}"
            )


class RiskModel(Model):
    """A collision-risk rate ``C(d) >= 0`` (per second), non-increasing in ``d``."""

    role: ClassVar[str] = "risk"



_REGISTRY: dict[tuple[str, str], type[Model]] = {}


def register_model(role: str, kind: str, cls: type[Model]) -> None:
    """Make ``cls`` constructible from a TOML/JSON table ``{kind = ..., **params}``.

    Parameters
    ----------
    role : {"reception", "risk"}
    kind : str
        The value of the ``kind`` key.
    cls : type
        Called with the remaining keys as keyword arguments.
    """
    _REGISTRY[(role, kind)] = cls





def model_from_dict(role: str, data: Any) -> Model:
    """Build a model from plain data such as a TOML sub-table.

    Parameters
    ----------
    role : {"reception", "risk"}
    data : dict
        ``{"kind": ..., **parameters}``.

    Raises
    ------
    InvalidParameterError
        For a missing or unknown ``kind`` or parameters the model rejects.
    """
    if not isinstance(data, dict):
        raise InvalidParameterError(role, data, "must be a table with a 'kind' key")
    params = dict(data)
    kind = params.pop("kind", None)
    if kind is None:
        raise InvalidParameterError(f"{role}.kind", None, "is required")
    if not isinstance(kind, str):
        raise InvalidParameterError(f"{role}.kind", kind, "must be a string")
    cls = _REGISTRY.get((role, kind))
    if cls is None:
        known = sorted(k for r, k in _REGISTRY if r == role)
        raise InvalidParameterError(f"{role}.kind", kind, f"must be one of {known}")
    try:
        return cls(**params)
    except TypeError as exc:
        raise InvalidParameterError(role, data, f"has unknown or missing keys ({exc})") from exc
