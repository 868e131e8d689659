"""Rigid poses: position [m] and unit quaternion (w, x, y, z), MuJoCo's convention."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from underact.exceptions import GeometryError
from underact.typed import FloatArray

__all__ = ["Pose", "fields_equal"]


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
    if not np.all(np.isfinite(array)):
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
