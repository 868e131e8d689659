"""Small-array vector helpers; ``np.cross`` costs ~16 µs per call on the arrays we use."""

from __future__ import annotations

import numpy as np

from underact.typed import FloatArray

__all__ = ["cross"]


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise cross product of (..., 3) arrays (broadcasting like ``np.cross``)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)
