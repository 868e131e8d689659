"""Rigid poses: position [m] and unit quaternion (w, x, y, z), MuJoCo's convention."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from underact.exceptions import GeometryError
from underact.typed import FloatArray

__all__ = ["Pose", "fields_equal", "matrix_to_quaternion", "quaternion_multiply",
           "quaternion_to_matrix"]


def fields_equal(a: object, b: object) -> bool:
    """Value equality of two dataclasses of the same type whose fields may hold arrays."""
    if type(a) is not type(b):
        return NotImplemented  # type: ignore[no-any-return]
    for name in a.__dataclass_fields__:  # type: ignore[attr-defined]
        if name.startswith("_"):  # derived caches
            continue
        left, right = getattr(a, name), getattr(b, name)
        if isinstance(left, np.ndarray) or isinstance(right, np.ndarray):
            if not np.array_equal(left, right):
                return False
        elif left != right:
            return False
    return True


def _frozen(values: object, shape: tuple[int, ...], what: str) -> FloatArray:
    try:
        array = np.array(values, dtype=float).reshape(shape)
    except (TypeError, ValueError) as err:
        raise GeometryError(f"{what} must be {shape} numbers, got {values!r}") from err
    if not np.isfinite(array).all():
        raise GeometryError(f"{what} must be finite, got {array.tolist()}")
    array.setflags(write=False)
    return array


@dataclass(frozen=True, slots=True, eq=False)
class Pose:
    """Pose of a frame in the world.

    Attributes
    ----------
    position
        (3,) float, [m], world frame: origin of the posed frame.
    quaternion
        (4,) float, unit (w, x, y, z): rotation from the posed frame to world (R_world_frame).
    """

    position: FloatArray = field(default_factory=lambda: np.zeros(3))
    quaternion: FloatArray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))

    def __post_init__(self) -> None:
        position = _frozen(self.position, (3,), "pose position")
        quaternion = _frozen(self.quaternion, (4,), "pose quaternion")
        norm = float(np.linalg.norm(quaternion))
        if abs(norm - 1.0) > 1e-6:
            raise GeometryError(f"pose quaternion must have unit norm, got norm {norm:.6g}")
        if abs(norm - 1.0) > 1e-12:  # leave exact-enough unit quaternions bit-for-bit
            quaternion = quaternion / norm
        quaternion.setflags(write=False)
        object.__setattr__(self, "position", position)
        object.__setattr__(self, "quaternion", quaternion)

    __eq__ = fields_equal
    __hash__ = None  # type: ignore[assignment]

    @classmethod
    def identity(cls) -> Pose:
        """The world frame itself."""
        return cls()

    def to_dict(self) -> dict[str, list[float]]:
        """Plain-JSON form."""
        return {"position": self.position.tolist(), "quaternion": self.quaternion.tolist()}

    @property
    def rotation(self) -> FloatArray:
        """(3, 3) float: ``R_world_frame`` (columns are the frame's axes in the world)."""
        return quaternion_to_matrix(self.quaternion)

    def compose(self, other: Pose) -> Pose:
        """``self ∘ other``: ``other`` is given in this pose's frame; the result in the world."""
        return Pose(self.position + self.rotation @ other.position,
                    quaternion_multiply(self.quaternion, other.quaternion))


def quaternion_to_matrix(quaternion: FloatArray) -> FloatArray:
    """(3, 3) rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in quaternion)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quaternions_to_matrices(quaternions: FloatArray) -> FloatArray:
    """(B, 3, 3) rotation matrices of (B, 4) unit quaternions (w, x, y, z), vectorised."""
    q = np.asarray(quaternions, dtype=float)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    matrices = np.zeros((q.shape[0], 3, 3))
    matrices[:, 0, 0] = 1 - 2 * (y * y + z * z)
    matrices[:, 0, 1] = 2 * (x * y - w * z)
    matrices[:, 0, 2] = 2 * (x * z + w * y)
    matrices[:, 1, 0] = 2 * (x * y + w * z)
    matrices[:, 1, 1] = 1 - 2 * (x * x + z * z)
    matrices[:, 1, 2] = 2 * (y * z - w * x)
    matrices[:, 2, 0] = 2 * (x * z - w * y)
    matrices[:, 2, 1] = 2 * (y * z + w * x)
    matrices[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return matrices


def matrix_to_quaternion(rotation: FloatArray) -> FloatArray:
    """(4,) unit quaternion (w, x, y, z) with w ≥ 0 of a (3, 3) rotation matrix."""
    m = np.asarray(rotation, dtype=float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    candidates = np.array([trace, m[0, 0], m[1, 1], m[2, 2]])
    k = int(np.argmax(candidates))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + trace)
        q = np.array([s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s,
                      (m[1, 0] - m[0, 1]) / s])
    else:
        i, j, h = k - 1, k % 3, (k + 1) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[h, h])
        q = np.zeros(4)
        q[0] = (m[h, j] - m[j, h]) / s
        q[1 + i] = s / 4
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + h] = (m[h, i] + m[i, h]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def quaternion_multiply(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product ``a ⊗ b`` of (w, x, y, z) quaternions (rotation b first, then a)."""
    aw, ax, ay, az = (float(v) for v in a)
    bw, bx, by, bz = (float(v) for v in b)
    return np.array([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw])
