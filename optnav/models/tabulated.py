"""Reception and risk curves measured in trials: a table of (range, value) pairs, fitted monotone.

A sea trial logs, at a number of ranges, the fraction of packets received (or an observed
risk rate). :class:`TableReception` and :class:`TableRisk` turn such a table into a model:

1. rows at the same range are merged (weighted mean of the values, weights added);
2. a weighted isotonic regression (pool-adjacent-violators) makes the values non-increasing
   in range (the least-squares closest non-increasing sequence);
3. a PCHIP interpolant (Fritsch-Carlson, :class:`scipy.interpolate.PchipInterpolator`)
   through the fitted points gives a C1, monotone curve that stays within the fitted values
   (so a reception curve stays in [0, 1]);
4. beyond the table the curve is held constant at its end values (``extrapolation="hold"``,
   the default; the derivative is 0 there), or evaluation outside the table is refused
   (``extrapolation="error"``: the problem's range check then names the uncovered distances).

The fit's residuals (observed minus fitted, in the input order) are kept in ``residuals`` and
summarised by ``rms_residual`` / ``max_abs_residual`` and in ``repr``. The integral is exact:
the antiderivative of the piecewise cubic, plus linear pieces where the curve is held.

A CSV file needs a header row. The range column is named ``distance``, ``range`` or ``d``
(metres); the value column ``value``, ``success``, ``success_rate``, ``p``, ``probability``,
``risk`` or ``c``; an optional weight column ``weight``, ``n``, ``trials`` or ``count``
(e.g. packets sent). Alternatively columns ``sent`` and ``received`` give value = received /
sent with weight = sent. Only numbers are read (``csv`` module; nothing is executed).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from optnav._types import FloatArray
from optnav.errors import InvalidParameterError
from optnav.models.base import ReceptionModel, RiskModel, register_model

__all__ = ["TableReception", "TableRisk", "isotonic_nonincreasing", "read_table_csv"]


EXTRAPOLATIONS = ("hold", "error")
_DISTANCE_COLUMNS = ("distance", "range", "d")
_VALUE_COLUMNS = ("value", "success", "success_rate", "p", "probability", "risk", "c")
_WEIGHT_COLUMNS = ("weight", "n", "trials", "count")


def isotonic_nonincreasing(values: ArrayLike, weights: ArrayLike | None = None) -> FloatArray:
    """Weighted least-squares non-increasing fit (:func:`scipy.optimize.isotonic_regression`).

    Parameters
    ----------
    values : (n,) array_like
        Observations in order of increasing abscissa.
    weights : (n,) array_like, optional
        Positive weights (default 1).

    Returns
    -------
    (n,) ndarray
        The non-increasing sequence minimising ``sum w_i (y_i - f_i)^2``.
    """
    from scipy.optimize import isotonic_regression  # imported on first use: import optnav stays light

    y = np.asarray(values, dtype=np.float64)
    w = None if weights is None else np.asarray(weights, dtype=np.float64)
    return np.asarray(isotonic_regression(y, weights=w, increasing=False).x, dtype=np.float64)


def _column(header: list[str], names: Sequence[str]) -> int | None:
    lowered = [h.strip().lower() for h in header]
    for name in names:
        if name in lowered:
            return lowered.index(name)
    return None


def read_table_csv(path: str | os.PathLike[str]) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """Read ``(distance, value, weight)`` columns from a CSV file with a header row.

    Returns
    -------
    distance, value : (n,) ndarray
    weight : (n,) ndarray or None

    Raises
    ------
    InvalidParameterError
        For a missing or unreadable file, missing columns or non-numeric cells (naming the
        file, row and column).
    """
    from optnav.io import check_input_file  # here: optnav.io imports the models

    p = check_input_file(path, "table file")
    try:
        with p.open(newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if r and any(c.strip() for c in r)]
    except FileNotFoundError as exc:
        raise InvalidParameterError("file", str(p), "does not exist") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidParameterError("file", str(p), f"cannot be read ({exc})") from exc
    if len(rows) < 2:
        raise InvalidParameterError("file", str(p), "needs a header row and at least one data row")
    header, body = rows[0], rows[1:]
    i_d = _column(header, _DISTANCE_COLUMNS)
    i_v = _column(header, _VALUE_COLUMNS)
    i_w = _column(header, _WEIGHT_COLUMNS)
    i_sent, i_recv = _column(header, ("sent",)), _column(header, ("received",))
    if i_d is None:
        raise InvalidParameterError(
            "file",
            str(p),
            f"has no range column (one of {list(_DISTANCE_COLUMNS)})",
            context=f"header={header}",
        )
    if i_v is None and (i_sent is None or i_recv is None):
        raise InvalidParameterError(
            "file",
            str(p),
            f"has no value column (one of {list(_VALUE_COLUMNS)}, or sent and received)",
            context=f"header={header}",
        )

    def number(row: list[str], i: int, line: int) -> float:
        try:
            return float(row[i])
        except (IndexError, ValueError) as exc:
            cell = row[i] if i < len(row) else None
            raise InvalidParameterError(
                "file", str(p), f"has a non-numeric cell {cell!r} in column {header[i]!r} at row {line}"
            ) from exc

    d = np.array([number(r, i_d, k + 2) for k, r in enumerate(body)])
    if i_v is not None:
        v = np.array([number(r, i_v, k + 2) for k, r in enumerate(body)])
        w = None if i_w is None else np.array([number(r, i_w, k + 2) for k, r in enumerate(body)])
    elif i_sent is not None and i_recv is not None:
        sent = np.array([number(r, i_sent, k + 2) for k, r in enumerate(body)])
        recv = np.array([number(r, i_recv, k + 2) for k, r in enumerate(body)])
        if np.any(sent <= 0) or np.any(recv < 0) or np.any(recv > sent):
            raise InvalidParameterError(
                "file", str(p), "needs 0 <= received <= sent and sent > 0 on every row"
            )
        v, w = recv / sent, sent
    else:  # pragma: no cover - excluded by the header check above
        raise InvalidParameterError("file", str(p), "has no value column")
    return d, v, w


def _vector(name: str, data: Any) -> FloatArray:
    try:
        arr = np.asarray(data, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(name, data, "must be a sequence of numbers") from exc
    if arr.ndim != 1:
        raise InvalidParameterError(name, data, "must be one-dimensional")
    if not np.all(np.isfinite(arr)):
        raise InvalidParameterError(name, data, "must contain only finite numbers")
    return arr


#: 3-point Gauss-Legendre rule: exact for the cubic pieces of the fitted curve.
_GL3 = np.polynomial.legendre.leggauss(3)


class _TableMixin:
    """Shared fitting, evaluation and integration of tabulated models."""

    kind: ClassVar[str] = "table"
    role: ClassVar[str]
    #: A measured curve is of unknown shape (the fit is monotone, not convex or concave).
    convex: bool | None = None
    concave: bool | None = None
    exact_integral: bool = True
    #: The PCHIP curve is C^1 inside the table; at its ends it meets the held values with a
    #: kink, never a jump.
    continuous_at_breakpoints: bool = True
    _upper: ClassVar[float | None] = None  # 1.0 for reception

    def __init__(
        self,
        distance: ArrayLike | None = None,
        value: ArrayLike | None = None,
        *,
        weight: ArrayLike | None = None,
        file: str | os.PathLike[str] | None = None,
        extrapolation: str = "hold",
    ) -> None:
        role = self.role
        if file is not None:
            if distance is not None or value is not None:
                raise InvalidParameterError(
                    f"{role}.file", str(file), "cannot be combined with distance/value"
                )
            if not isinstance(file, (str, os.PathLike)):
                raise InvalidParameterError(f"{role}.file", file, "must be a path")
            distance, value, weight = read_table_csv(file)
        if distance is None or value is None:
            raise InvalidParameterError(f"{role}.distance", distance, "and value (or file) are required")
        d = _vector(f"{role}.distance", distance)
        v = _vector(f"{role}.value", value)
        if d.shape != v.shape:
            raise InvalidParameterError(
                f"{role}.value",
                value,
                f"must have one entry per distance ({d.size})",
                context=f"got {v.size}",
            )
        w = np.ones_like(d) if weight is None else _vector(f"{role}.weight", weight)
        if w.shape != d.shape:
            raise InvalidParameterError(
                f"{role}.weight", weight, f"must have one entry per distance ({d.size})"
            )
        if np.any(w <= 0):
            raise InvalidParameterError(f"{role}.weight", weight, "must be > 0")
        if np.any(d < 0):
            raise InvalidParameterError(f"{role}.distance", distance, "must be >= 0 (metres)")
        if np.any(v < 0) or (self._upper is not None and np.any(v > self._upper)):
            bound = f"be in [0, {self._upper:g}]" if self._upper is not None else "be >= 0"
            raise InvalidParameterError(f"{role}.value", value, f"must {bound}")
        if extrapolation not in EXTRAPOLATIONS:
            raise InvalidParameterError(
                f"{role}.extrapolation", extrapolation, f"must be one of {list(EXTRAPOLATIONS)}"
            )
        self.extrapolation = extrapolation
        self.file = None if file is None else str(file)
        self.distance_data, self.value_data, self.weight_data = d, v, w
        # 1. merge duplicate ranges (weighted means), 2. isotonic fit, 3. PCHIP.
        xs, inverse = np.unique(d, return_inverse=True)
        if xs.size < 2:
            raise InvalidParameterError(f"{role}.distance", distance, "needs at least two distinct ranges")
        wsum = np.bincount(inverse, weights=w)
        ymean = np.bincount(inverse, weights=w * v) / wsum
        fitted = isotonic_nonincreasing(ymean, wsum)
        if self._upper is not None:
            fitted = np.clip(fitted, 0.0, self._upper)
        self.knots = xs
        self.fitted = fitted
        self.residuals = v - fitted[inverse]
        self.rms_residual = float(np.sqrt(np.average(self.residuals**2, weights=w)))
        self.max_abs_residual = float(np.max(np.abs(self.residuals)))
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            slopes = np.diff(fitted) / np.diff(xs)
        if not np.all(np.isfinite(slopes)):
            raise InvalidParameterError(
                f"{role}.distance", distance, "has ranges too close together to interpolate (slopes overflow)"
            )
        try:
            from scipy.interpolate import PchipInterpolator

            self._pchip = PchipInterpolator(xs, fitted, extrapolate=False)
        except ValueError as exc:  # pragma: no cover - scipy's own checks, after ours
            raise InvalidParameterError(
                f"{role}.distance", distance, f"cannot be interpolated ({exc})"
            ) from exc
        self._dpchip = self._pchip.derivative()
        self._anti = self._pchip.antiderivative()
        self._anti_end = float(self._anti(xs[-1]))

    # -- evaluation ----------------------------------------------------------------------
    def _outside(self, x: FloatArray) -> None:
        if self.extrapolation == "error":
            out = (x < self.knots[0]) | (x > self.knots[-1])
            if np.any(out):
                bad = float(x[out].flat[0])
                raise InvalidParameterError(
                    f"{self.role}.extrapolation",
                    "error",
                    f"refuses d={bad:.6g} m outside the table [{self.knots[0]:g}, {self.knots[-1]:g}] m; "
                    "extend the table or use extrapolation='hold'",
                )

    def __call__(self, d: ArrayLike) -> FloatArray:
        x = np.asarray(d, dtype=np.float64)
        self._outside(x)
        xc = np.clip(x, self.knots[0], self.knots[-1])
        out = np.asarray(self._pchip(xc), dtype=np.float64)
        lo = 0.0
        return np.clip(out, lo, self._upper if self._upper is not None else np.inf)

    def derivative(self, d: ArrayLike) -> FloatArray:
        """Exact derivative of the PCHIP curve (per metre); 0 where the curve is held."""
        x = np.asarray(d, dtype=np.float64)
        inside = (x >= self.knots[0]) & (x <= self.knots[-1])
        out = np.asarray(self._dpchip(np.clip(x, self.knots[0], self.knots[-1])), dtype=np.float64)
        return np.where(inside, out, 0.0)

    def _primitive(self, x: FloatArray) -> FloatArray:
        x0, x1 = self.knots[0], self.knots[-1]
        xc = np.clip(x, x0, x1)
        inner = np.asarray(self._anti(xc), dtype=np.float64)
        below = np.minimum(x - x0, 0.0) * self.fitted[0]
        above = np.maximum(x - x1, 0.0) * self.fitted[-1]
        return inner + below + above

    def integral(self, a: ArrayLike, b: ArrayLike) -> FloatArray:
        """Exact integral from ``a`` to ``b`` (metres) of the fitted curve (piecewise cubic).

        Limits within one piece of the curve (between two table ranges, or beyond the ends
        where it is held) are integrated directly by a 3-point Gauss-Legendre rule, exact for a
        cubic, so the result keeps its relative accuracy however close ``b`` is to ``a``; a
        difference of the antiderivative at the two limits would lose
        ``log10(|a| / |b - a|)`` digits. Limits in different pieces use the antiderivative.
        """
        a_, b_ = np.broadcast_arrays(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
        self._outside(a_)
        self._outside(b_)
        out = np.array(self._primitive(b_) - self._primitive(a_), dtype=np.float64)
        same = np.searchsorted(self.knots, a_, side="right") == np.searchsorted(self.knots, b_, side="right")
        if np.any(same):
            lo, hi = a_[same], b_[same]
            half = 0.5 * (hi - lo)
            pts = (0.5 * (lo + hi))[..., None] + half[..., None] * _GL3[0]
            out[same] = half * np.sum(_GL3[1] * self(pts), axis=-1)
        return out

    def derivative_bound(self, lo: ArrayLike, hi: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Exact range of ``f'`` on each ``[lo, hi]`` (metres): per cubic piece, ``f'`` is a
        quadratic, bounded by its values at the clipped ends and at its vertex; 0 where the
        curve is held. See :meth:`optnav.models.base.Model.derivative_bound`."""
        return self._piece_range(lo, hi, 1)

    def second_derivative_bound(self, lo: ArrayLike,
                                hi: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Exact range of ``f''`` on each ``[lo, hi]`` (metres): linear on each cubic piece,
        bounded by its one-sided values at the clipped ends; 0 where the curve is held."""
        return self._piece_range(lo, hi, 2)

    def _piece_range(self, lo: ArrayLike, hi: ArrayLike,
                     order: int) -> tuple[FloatArray, FloatArray]:
        """``(min, max)`` of the ``order``-th derivative (1 or 2) of the PCHIP curve over
        ``[lo, hi]`` (broadcast), piece by piece of the pieces each interval meets."""
        a, b = np.broadcast_arrays(np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64))
        a, b = a.ravel(), b.ravel()
        xs = self.knots
        c = np.asarray(self._pchip.c, dtype=np.float64)  # (4, n - 1), in powers of x - xs[i]
        held = (a < xs[0]) | (b > xs[-1])
        out_lo = np.where(held, 0.0, np.inf)
        out_hi = np.where(held, 0.0, -np.inf)
        ac, bc = np.clip(a, xs[0], xs[-1]), np.clip(b, xs[0], xs[-1])
        i_lo = np.clip(np.searchsorted(xs, ac, side="right") - 1, 0, xs.size - 2)
        i_hi = np.clip(np.searchsorted(xs, bc, side="left") - 1, 0, xs.size - 2)
        inside = ac <= bc
        for off in range(int(np.max(i_hi - i_lo, initial=0)) + 1):
            idx = np.flatnonzero(inside & (i_lo + off <= i_hi))  # the intervals meeting piece
            if idx.size == 0:                                     # i_lo + off (most: off = 0)
                continue
            i = np.minimum(i_lo[idx] + off, xs.size - 2)
            u0 = np.maximum(ac[idx], xs[i]) - xs[i]
            u1 = np.minimum(bc[idx], xs[i + 1]) - xs[i]
            c0, c1, c2 = c[0, i], c[1, i], c[2, i]
            if order == 1:
                vals = [3 * c0 * u * u + 2 * c1 * u + c2 for u in (u0, u1)]
                with np.errstate(divide="ignore", invalid="ignore"):
                    uv = np.where(c0 != 0.0, -c1 / (3.0 * c0), u0)
                uv = np.clip(uv, u0, u1)
                vals.append(3 * c0 * uv * uv + 2 * c1 * uv + c2)
            else:
                vals = [6 * c0 * u + 2 * c1 for u in (u0, u1)]
            for v in vals:
                out_lo[idx] = np.minimum(out_lo[idx], v)
                out_hi[idx] = np.maximum(out_hi[idx], v)
        # a few ulps of the polynomial evaluations, outward
        pad = 1e-12 * np.maximum(np.abs(out_lo), np.abs(out_hi)) + 1e-300
        shape = np.broadcast(np.asarray(lo), np.asarray(hi)).shape
        return (out_lo - pad).reshape(shape), (out_hi + pad).reshape(shape)

    def breakpoints(self) -> tuple[float, ...]:
        """The table's ranges (metres): the PCHIP knots."""
        return tuple(float(x) for x in self.knots)

    # -- serialisation -------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The raw table inline (self-contained, independent of the CSV file)."""
        out: dict[str, Any] = {
            "kind": self.kind,
            "distance": self.distance_data.tolist(),
            "value": self.value_data.tolist(),
        }
        if not np.all(self.weight_data == 1.0):
            out["weight"] = self.weight_data.tolist()
        if self.extrapolation != "hold":
            out["extrapolation"] = self.extrapolation
        return out

    def __repr__(self) -> str:
        src = f"file={self.file!r}, " if self.file else ""
        return (
            f"{type(self).__name__}({src}{self.distance_data.size} rows, {self.knots.size} ranges "
            f"{self.knots[0]:g}..{self.knots[-1]:g} m, rms_residual={self.rms_residual:.3g}, "
            f"max_abs_residual={self.max_abs_residual:.3g}, extrapolation={self.extrapolation!r})"
        )


class TableReception(_TableMixin, ReceptionModel):
    """A reception probability fitted to measured (range, success rate) pairs.

    Parameters
    ----------
    distance : (n,) array_like, optional
        Ranges, metres (>= 0, at least two distinct).
    value : (n,) array_like, optional
        Observed success rates in [0, 1].
    weight : (n,) array_like, optional
        Positive weights (e.g. packets sent at that range); default 1.
    file : path, optional
        A CSV file instead of ``distance``/``value`` (see the module docstring for columns;
        in a TOML problem file a relative path is resolved against the TOML file's folder).
    extrapolation : {"hold", "error"}, default "hold"
        Beyond the table: hold the end values, or refuse.

    Attributes
    ----------
    knots, fitted : (m,) ndarray
        The distinct ranges (metres) and the isotonic fit there.
    residuals : (n,) ndarray
        Observed minus fitted value, in input order.
    rms_residual, max_abs_residual : float
        Weighted root-mean-square and largest absolute residual.
    """

    _upper: ClassVar[float | None] = 1.0


class TableRisk(_TableMixin, RiskModel):
    """A risk rate ``C(d)`` (per second) fitted to (range, value) pairs: see
    :class:`TableReception`; values must be >= 0. The problem applies the ``D2`` cut-off."""

    _upper: ClassVar[float | None] = None


register_model("reception", TableReception.kind, TableReception)
register_model("risk", TableRisk.kind, TableRisk)
