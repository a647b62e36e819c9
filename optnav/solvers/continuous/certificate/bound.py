"""The result type of every upper bound of the certificate."""

from __future__ import annotations

import dataclasses

__all__ = ["Bound"]


@dataclasses.dataclass(frozen=True)
class Bound:
    """A rigorous upper bound on the continuous optimum and how it was obtained.

    Attributes
    ----------
    value : float
        The bound, units of ``sum P`` (``inf`` when the method does not apply).
    method : str
        ``"split-tangent"``, ``"grid"``, ``"budget-grid"`` or ``"budget-lattice"``.
    lam : float
        Multiplier of the risk budget used (``nan`` for the multiplier-free budget grid).
    detail : str
        Why the method did not apply, or its parameters.
    """

    value: float
    method: str
    lam: float
    detail: str = ""
