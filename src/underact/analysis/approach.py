"""Approach directions on a grid over the six faces of the object's bounding box (paper §4.1).

For each face of the axis-aligned bounding box (object frame = world frame), grid points are laid
out on the face with the given spacing, centred on the face: ``n_u = ⌊extent_u / spacing⌋ + 1``
points along each face axis ``u`` (one point, the face centre, when the face is narrower than the
spacing). At each point the hand approaches along the face's **inward** normal with its approach
axis (:class:`HandAnnotations`); its spread axis is aligned with the face's first tangent box
axis and then rolled about the approach direction by ``k·π / rolls``, ``k = 0 … rolls − 1`` (so
``rolls = 2`` gives the two box-aligned orientations; a 180° roll is a transpose, see
:mod:`underact.analysis.transpose`).

Faces are named by their outward normal: ``+x, −x, +y, −y, +z, −z`` (written ``px, nx, …`` in
ids). Tangent axes of a face with normal axis i are the other two axes in increasing order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from underact.exceptions import InputError
from underact.model.annotations import HandAnnotations
from underact.model.pose import Pose, matrix_to_quaternion
from underact.typed import FloatArray

__all__ = ["Approach", "approach_count", "sample_approaches"]

_FACE_LABELS = ("px", "nx", "py", "ny", "pz", "nz")


@dataclass(frozen=True, slots=True, kw_only=True)
class Approach:
    """One approach: where the hand comes from and how it is rolled.

    Attributes
    ----------
    id
        ``FACE_i_j_rK``, e.g. ``pz_2_1_r0``.
    face
        Face label (``px`` = the +x face, …).
    point
        (3,) float, [m], world: the grid point on the face; the palm origin moves along the line
        through it.
    direction
        (3,) float, unit, world: the approach direction (the face's inward normal).
    roll
        [rad], roll of the spread axis about ``direction``.
    orientation
        (4,) float, unit quaternion (w, x, y, z): ``R_world_palm`` of the hand.
    """

    id: str
    face: str
    point: FloatArray
    direction: FloatArray
    roll: float
    orientation: FloatArray

    def start_pose(self, standoff: float) -> Pose:
        """Pose of the palm ``standoff`` [m] outside the face along the approach line."""
        return Pose(self.point - standoff * self.direction, self.orientation)

    def to_dict(self) -> dict[str, object]:
        """Plain-JSON provenance of the approach."""
        return {"id": self.id, "face": self.face, "point": self.point.tolist(),
                "direction": self.direction.tolist(), "roll": self.roll}


def sample_approaches(bounds: FloatArray, annotations: HandAnnotations, *, spacing: float,
                      rolls: int) -> list[Approach]:
    """All approaches of the grid (module docstring), in a fixed order.

    Parameters
    ----------
    bounds
        (2, 3) float, [m], world: bounding-box min and max corners.
    annotations
        The hand's approach and spread axes.
    spacing
        [m] > 0, grid spacing on each face.
    rolls
        ≥ 1, roll angles per grid point.

    Raises
    ------
    InputError
        Non-positive spacing or roll count, or an empty/inverted box.
    """
    bounds = _checked(bounds, spacing, rolls)
    approaches = []
    for face_index, label in enumerate(_FACE_LABELS):
        axis, outward = face_index // 2, 1.0 - 2.0 * (face_index % 2)
        tangents = [a for a in range(3) if a != axis]
        direction = np.zeros(3)
        direction[axis] = -outward
        u = np.zeros(3)
        u[tangents[0]] = 1.0
        angles = [k * np.pi / rolls for k in range(rolls)]
        rolled = [(roll, _orientation(annotations, direction, _rotate(u, direction, roll)))
                  for roll in angles]  # the same at every point of the face
        for i, j, point in _face_grid(bounds, axis, outward, tangents, spacing):
            for k, (roll, orientation) in enumerate(rolled):
                approaches.append(Approach(id=f"{label}_{i}_{j}_r{k}", face=label, point=point,
                                           direction=direction.copy(), roll=roll,
                                           orientation=orientation.copy()))
    return approaches


def approach_count(bounds: FloatArray, *, spacing: float, rolls: int) -> int:
    """``len(sample_approaches(bounds, ..., spacing=spacing, rolls=rolls))``, without them.

    Raises
    ------
    InputError
        As :func:`sample_approaches`.
    """
    bounds = _checked(bounds, spacing, rolls)
    count = 0
    for axis in range(3):
        first, second = (len(_axis_offsets(bounds, t, spacing)) for t in range(3) if t != axis)
        count += 2 * first * second  # the two faces normal to the axis
    return rolls * count


def _checked(bounds: FloatArray, spacing: float, rolls: int) -> FloatArray:
    bounds = np.asarray(bounds, dtype=float)
    if not (np.isfinite(spacing) and spacing > 0):
        raise InputError(f"spacing must be > 0 m, got {spacing!r}")
    if rolls < 1:
        raise InputError(f"rolls must be ≥ 1, got {rolls!r}")
    if bounds.shape != (2, 3) or not np.all(np.isfinite(bounds)) or np.any(
            bounds[1] < bounds[0]):
        raise InputError(f"bounds must be finite (2, 3) min/max corners, got {bounds.tolist()}")
    return bounds


def _axis_offsets(bounds: FloatArray, axis: int, spacing: float) -> FloatArray:
    """Grid offsets [m] from the face centre along box axis ``axis`` (module docstring)."""
    extent = bounds[1, axis] - bounds[0, axis]
    count = int(np.floor(extent / spacing + 1e-9)) + 1
    return np.asarray((np.arange(count) - (count - 1) / 2.0) * spacing, dtype=np.float64)


def _face_grid(bounds: FloatArray, axis: int, outward: float, tangents: list[int],
               spacing: float) -> list[tuple[int, int, FloatArray]]:
    center = bounds.mean(axis=0)
    offsets = [_axis_offsets(bounds, t, spacing) for t in tangents]
    grid = []
    for i, a in enumerate(offsets[0]):
        for j, b in enumerate(offsets[1]):
            point = center.copy()
            point[axis] = bounds[1, axis] if outward > 0 else bounds[0, axis]
            point[tangents[0]] += a
            point[tangents[1]] += b
            grid.append((i, j, point))
    return grid


def _rotate(vector: FloatArray, axis: FloatArray, angle: float) -> FloatArray:
    """Rodrigues rotation of ``vector`` about unit ``axis`` (⟂ vector here)."""
    rotated: FloatArray = (np.cos(angle) * vector + np.sin(angle) * np.cross(axis, vector)
                           + (1.0 - np.cos(angle)) * (axis @ vector) * axis)
    return rotated


def _orientation(annotations: HandAnnotations, direction: FloatArray,
                 spread: FloatArray) -> FloatArray:
    """Quaternion of R with ``R·approach_axis = direction`` and ``R·spread_axis = spread``."""
    palm = np.column_stack((annotations.approach_axis, annotations.spread_axis,
                            np.cross(annotations.approach_axis, annotations.spread_axis)))
    world = np.column_stack((direction, spread, np.cross(direction, spread)))
    return matrix_to_quaternion(world @ palm.T)
