"""Array aliases shared by every module (one place, so a shape convention changes once)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["BoolArray", "FloatArray", "IntArray"]

#: A float64 array; docstrings state its shape and unit.
FloatArray = NDArray[np.float64]
#: An int64 array (lattice indices, counts).
IntArray = NDArray[np.int64]
#: A boolean mask.
BoolArray = NDArray[np.bool_]
