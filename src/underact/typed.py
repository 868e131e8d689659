"""Array and literal aliases shared by the package."""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import numpy.typing as npt

__all__ = ["BackendName", "FloatArray", "IntArray", "BoolArray"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]
AnyArray = npt.NDArray[Any]
BackendName = Literal["nnls", "piqp", "clarabel"]
