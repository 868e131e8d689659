"""Convex collision parts of objects, in MuJoCo's geom conventions, and mesh sanity checks."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt
import trimesh

from underact.exceptions import GeometryError, format_choices
from underact.model.pose import Pose, fields_equal, quaternion_to_matrix
from underact.typed import BoolArray, FloatArray, IntArray

__all__ = ["FLAT_TOLERANCE", "CollisionPart", "PartKind", "check_geometry", "mesh_sha256"]

PartKind = Literal["box", "sphere", "cylinder", "capsule", "ellipsoid", "mesh"]

FLAT_TOLERANCE = 1e-9
"""A mesh is flat (unusable) when its thinnest principal extent is at most this fraction of its
largest; relative tolerances on face area and volume use the same number."""

_SIZE_LENGTH = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2, "ellipsoid": 3, "mesh": 0}


def mesh_sha256(vertices: npt.ArrayLike, faces: npt.ArrayLike) -> str:
    """Hex sha256 of a mesh: vertices (n, 3) as little-endian float64, faces (f, 3) as int64."""
    digest = hashlib.sha256(b"underact.mesh.v1\0")
    digest.update(np.ascontiguousarray(vertices, dtype="<f8").tobytes())
    digest.update(np.ascontiguousarray(faces, dtype="<i8").tobytes())
    return digest.hexdigest()


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class CollisionPart:
    """One convex collision shape of an object, in MuJoCo's geom conventions.

    Attributes
    ----------
    kind
        ``box | sphere | cylinder | capsule | ellipsoid | mesh``.
    size
        [m], MuJoCo geom size: box half-extents (3,), sphere (r,), cylinder and capsule
        (r, half_length) along the part's z axis, ellipsoid radii (3,); ``()`` for a mesh.
    position
        (3,) float, [m], object frame: origin of the part frame. Zero for a mesh.
    quaternion
        (4,) float, unit (w, x, y, z): rotation from the part frame to the object frame.
        Identity for a mesh.
    vertices
        (n, 3) float, [m], object frame: corners of a convex piece; only for ``mesh``.
    faces
        (f, 3) int, indices into ``vertices``, wound outwards; only for ``mesh``.
    """

    kind: PartKind
    size: tuple[float, ...] = ()
    position: FloatArray = field(default_factory=lambda: np.zeros(3))
    quaternion: FloatArray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    vertices: FloatArray | None = None
    faces: IntArray | None = None

    __eq__ = fields_equal
    __hash__ = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.kind not in _SIZE_LENGTH:
            raise GeometryError(f"collision part kind must be one of "
                                f"{format_choices(_SIZE_LENGTH)}, got {self.kind!r}")
        size = tuple(float(s) for s in self.size)
        if len(size) != _SIZE_LENGTH[self.kind] or not all(0.0 < s < np.inf for s in size):
            raise GeometryError(f"{self.kind} part: size must be {_SIZE_LENGTH[self.kind]} "
                                f"finite numbers > 0 [m], got {self.size!r}")
        pose = Pose(self.position, self.quaternion)
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "position", pose.position)
        object.__setattr__(self, "quaternion", pose.quaternion)
        if self.kind == "mesh":
            self._check_mesh(pose)
        elif self.vertices is not None or self.faces is not None:
            raise GeometryError(f"{self.kind} part: vertices and faces are only for mesh parts")

    def _check_mesh(self, pose: Pose) -> None:
        if self.vertices is None or self.faces is None:
            raise GeometryError("mesh part: needs vertices and faces")
        if np.any(pose.position != 0.0) or np.any(pose.quaternion != (1.0, 0.0, 0.0, 0.0)):
            raise GeometryError("mesh part: vertices are in the object frame, so position must "
                                "be 0 and quaternion identity")
        vertices = np.array(self.vertices, dtype=float)
        faces = np.array(self.faces, dtype=np.intp)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) < 4:
            raise GeometryError(f"mesh part: vertices must be (n >= 4, 3), got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) < 4:
            raise GeometryError(f"mesh part: faces must be (f >= 4, 3), got {faces.shape}")
        check_geometry(vertices, faces, "mesh part")
        vertices.setflags(write=False)
        faces.setflags(write=False)
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "faces", faces)

    def contains(self, points: npt.ArrayLike) -> BoolArray:
        """Which points lie inside the part (or on its surface).

        Parameters
        ----------
        points
            (k, 3) float, [m], object frame.

        Returns
        -------
        BoolArray
            (k,) bool. Mesh parts use the half-spaces of their convex hull (1e-12 m slack).
        """
        p = np.atleast_2d(np.asarray(points, dtype=float))
        if self.kind == "mesh" and self.vertices is not None:
            hull = trimesh.convex.convex_hull(self.vertices)
            offsets = np.einsum("ij,ij->i", hull.face_normals, hull.triangles[:, 0])
            in_hull: BoolArray = np.all(p @ hull.face_normals.T <= offsets + 1e-12, axis=1)
            return in_hull
        local = (p - self.position) @ quaternion_to_matrix(self.quaternion)
        s = self.size
        radial = np.hypot(local[:, 0], local[:, 1])
        if self.kind == "box":
            inside = np.all(np.abs(local) <= np.array(s), axis=1)
        elif self.kind == "sphere":
            inside = np.linalg.norm(local, axis=1) <= s[0]
        elif self.kind == "ellipsoid":
            inside = np.sum((local / np.array(s)) ** 2, axis=1) <= 1.0
        elif self.kind == "cylinder":
            inside = (radial <= s[0]) & (np.abs(local[:, 2]) <= s[1])
        else:  # capsule: distance to the segment between the cap centres
            inside = np.hypot(radial, np.maximum(np.abs(local[:, 2]) - s[1], 0.0)) <= s[0]
        result: BoolArray = np.asarray(inside, dtype=np.bool_)
        return result

    def to_trimesh(self) -> trimesh.Trimesh:
        """Watertight surface in the object frame, inscribed in the part.

        See :func:`underact.model.household.primitive_surface` for the tessellation.
        """
        if self.kind == "mesh":
            return trimesh.Trimesh(vertices=np.array(self.vertices), faces=np.array(self.faces),
                                   process=False)
        from underact.model.household import primitive_surface

        mesh = primitive_surface(self.kind, self.size)
        transform = np.eye(4)
        transform[:3, :3] = quaternion_to_matrix(self.quaternion)
        transform[:3, 3] = self.position
        return mesh.apply_transform(transform)


def check_geometry(vertices: FloatArray, faces: IntArray, where: str) -> None:
    """Reject meshes no analysis can use; messages start with ``where`` (e.g. the file).

    Parameters
    ----------
    vertices
        (n, 3) float, [m].
    faces
        (f, 3) int.

    Raises
    ------
    GeometryError
        No faces, non-finite vertices, face indices out of range, zero extent, every face
        degenerate, or a flat mesh (all vertices in one plane).
    """
    if len(faces) == 0:
        raise GeometryError(f"{where}: empty mesh: no triangle faces")
    bad = ~np.all(np.isfinite(vertices), axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise GeometryError(f"{where}: {int(bad.sum())} of {len(vertices)} vertices are not "
                            f"finite (NaN or inf), first: vertex {first} = "
                            f"{vertices[first].tolist()}")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise GeometryError(f"{where}: face indices outside [0, {len(vertices)})")
    used = vertices[np.unique(faces)]
    scale = float(np.max(used.max(axis=0) - used.min(axis=0)))
    if scale == 0.0:
        raise GeometryError(f"{where}: degenerate mesh: zero extent (all vertices coincide)")
    corners = vertices[faces]
    areas = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0],
                                          corners[:, 2] - corners[:, 0]), axis=1)
    if not np.any(areas > (FLAT_TOLERANCE * scale) ** 2):
        raise GeometryError(f"{where}: degenerate mesh: every face has zero area")
    spread = np.linalg.svd(used - used.mean(axis=0), compute_uv=False)
    if spread[-1] <= FLAT_TOLERANCE * spread[0]:
        raise GeometryError(f"{where}: degenerate mesh: flat (all vertices lie in one plane), "
                            f"so it has no volume to grasp")
