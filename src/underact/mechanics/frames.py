"""Contact frames: an orthonormal basis (n, t1, t2) per contact, world frame.

Tangent convention (deterministic, documented because cone edges are placed relative to it):
``t1 = normalise(e × n)`` where e is the axis of a reference frame least aligned with n (lowest
index on ties), and ``t2 = n × t1``. So (n, t1, t2) is right-handed and, for a normal in the
reference x–z plane, t1 lies in that plane. The reference frame is the world unless ``axes``
is given; the analysis gives each grasp's hand base frame, so that a rotation of the whole
scene (base pose, contacts, object) rotates every friction polygon with it and changes no
verdict.
"""

from __future__ import annotations

import numpy as np

from underact.exceptions import GeometryError
from underact.mechanics.vec import cross
from underact.typed import FloatArray

__all__ = ["compute_contact_frames"]


def compute_contact_frames(normals: FloatArray, axes: FloatArray | None = None) -> FloatArray:
    """Contact frames for unit normals.

    Parameters
    ----------
    normals
        (k, 3) float, unit, world frame, hand → object.
    axes
        (3, 3) or (k, 3, 3) float, rotation(s) whose columns are the reference axes e is chosen
        from, world frame (``Pose.rotation`` of the hand base); None: the world axes.

    Returns
    -------
    frames
        (k, 3, 3) float, world frame: ``frames[i, :, 0] = n_i``, ``[:, 1] = t1_i``,
        ``[:, 2] = t2_i``.

    Raises
    ------
    GeometryError
        A normal is not finite or not of unit length (to 1e-6).
    """
    n = np.asarray(normals, dtype=float)
    if n.ndim != 2 or n.shape[1] != 3:
        raise GeometryError(f"normals must have shape (k, 3), got {n.shape}")
    length = np.sqrt(np.einsum("ki,ki->k", n, n))
    if not np.all(np.abs(length - 1.0) <= 1e-6):  # also false for NaN
        raise GeometryError("contact normals must be finite unit vectors")
    if axes is None:
        e = np.zeros_like(n)
        e[np.arange(len(n)), np.argmin(np.abs(n), axis=1)] = 1.0
    else:
        rotation = np.asarray(axes, dtype=float)
        if rotation.ndim == 2:  # one frame: its columns, i.e. the rows of Rᵀ
            e = rotation.T[np.argmin(np.abs(n @ rotation), axis=1)]
        else:
            local = np.einsum("kji,kj->ki", rotation, n)  # Rᵀ n: the normal in that frame
            e = rotation[np.arange(len(n)), :, np.argmin(np.abs(local), axis=1)]
    t1 = cross(e, n)
    t1 /= np.sqrt(np.einsum("ki,ki->k", t1, t1))[:, None]
    return np.stack((n, t1, cross(n, t1)), axis=2)
