"""Derivatives of the reception and risk models up to second order (closed forms where known)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..models import ExponentialReception, Model, ReciprocalReception, ReciprocalRisk

FloatArray = NDArray[np.float64]


def second_derivative(model: Model, x: FloatArray) -> FloatArray:
    """``f''(x)``: closed form for the built-in models, central differences of ``f'`` otherwise.

    Parameters
    ----------
    model : Model
    x : ndarray
        Distances, metres.
    """
    if isinstance(model, ReciprocalReception):
        return 2.0 / (model.offset + x) ** 3
    if isinstance(model, ExponentialReception):
        return model(x) / model.length**2
    if isinstance(model, ReciprocalRisk):
        return 2.0 * model.scale / x**3
    step = 1e-4 * np.maximum(1.0, np.abs(x))
    return (model.derivative(x + step) - model.derivative(x - step)) / (2.0 * step)


def has_monotone_curvature(model: Model) -> bool:
    """True when ``f''`` is known to be positive and non-increasing in ``d`` (built-ins only).

    ``1/(offset+d)``, ``p0*exp(-d/L)`` and ``s/d`` all have decreasing positive second
    derivatives; the certificate's cell bounds rely on it.
    """
    return isinstance(model, ReciprocalReception | ExponentialReception | ReciprocalRisk)
