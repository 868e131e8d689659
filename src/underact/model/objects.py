"""Grasp targets: meshes loaded and validated, mass properties and collision parts.

A :class:`MeshObject` is what a hand grasps: a triangle surface in metres, a default friction
coefficient and the convex collision parts MuJoCo needs (MuJoCo collides a mesh by its convex
hull, so a non-convex object must be given as several convex parts, see
:mod:`underact.model.decompose`).

Object frame
------------
Right-handed, metres. For a **mesh file** the object frame is the file's own frame: vertices are
only scaled by the unit (``"mm"`` → × 1e-3), never moved or rotated, so that contacts written
against the file stay valid. The **built-in objects** (:mod:`underact.model.household`) put the
origin at the centre of their axis-aligned bounding box, z up for an object standing on a table.

Mass properties (uniform density)
---------------------------------
* centre of mass c: the volume centroid when the mesh is a closed solid (watertight and
  consistently wound); otherwise the area-weighted centroid of the surface, with a
  :class:`MeshWarning` (an open surface has no inside, so no volume centroid).
* characteristic length ρ = max over vertices of ``|v − c|``: the largest distance from c to the
  surface. Exact for a triangle mesh, because the distance to c is convex, so its maximum over a
  triangle lies at a corner. Object torques are divided by ρ (see DESIGN.md).
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import numpy.typing as npt
import trimesh

from underact.exceptions import GeometryError, InputError, format_choices
from underact.model.collision import (
    FLAT_TOLERANCE,
    CollisionPart,
    PartKind,
    check_geometry,
    mesh_sha256,
)
from underact.typed import BoolArray, FloatArray, IntArray
from underact.warnings import MeshWarning

__all__ = ["FLAT_TOLERANCE", "PLAUSIBLE_SIZE_M", "SUPPORTED_EXTENSIONS", "CollisionPart",
           "MeshObject", "MeshWarning", "PartKind", "Unit", "get_object", "load_object",
           "mesh_sha256"]

Unit = Literal["m", "mm"]

SUPPORTED_EXTENSIONS = ("glb", "obj", "off", "ply", "stl")
"""Mesh file extensions :func:`load_object` reads (case-insensitive)."""

PLAUSIBLE_SIZE_M = (1e-3, 5.0)
"""[m] Range of the largest bounding-box extent outside which :func:`load_object` warns that the
unit is probably wrong."""

SIZE_MATCH_REL = 0.01
"""``MeshObject.size_mm`` must match the mesh's bounding box within this fraction per axis."""

_UNIT_SCALE = {"m": 1.0, "mm": 1e-3}
_CHUNK = 200_000  # points × faces per block in the winding-number test (~30 MB)


def _winding_numbers(vertices: FloatArray, faces: IntArray, points: FloatArray) -> FloatArray:
    """Generalised winding number of a closed surface around each point (1 inside, 0 outside).

    Van Oosterom–Strackee solid angle of each triangle seen from each point, summed over the
    triangles and divided by 4π. vertices (n, 3) [m], faces (f, 3), points (k, 3) [m];
    returns (k,).
    """
    result = np.zeros(len(points))
    step = max(1, _CHUNK // max(1, len(faces)))
    for start in range(0, len(points), step):
        block = points[start:start + step]
        rel = [vertices[None, :, i] - block[:, i, None] for i in range(3)]  # 3 × (k, n)
        length = np.sqrt(rel[0] ** 2 + rel[1] ** 2 + rel[2] ** 2)
        ax, ay, az = (r[:, faces[:, 0]] for r in rel)  # (k, f) each
        bx, by, bz = (r[:, faces[:, 1]] for r in rel)
        cx, cy, cz = (r[:, faces[:, 2]] for r in rel)
        la, lb, lc = (length[:, faces[:, j]] for j in range(3))
        det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
        den = (la * lb * lc + (ax * bx + ay * by + az * bz) * lc
               + (ax * cx + ay * cy + az * cz) * lb + (bx * cx + by * cy + bz * cz) * la)
        result[start:start + step] = np.arctan2(det, den).sum(axis=1) / (2.0 * np.pi)
    return result


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class MeshObject:
    """An object to grasp: surface, friction default, mass properties and collision parts.

    Derived quantities are computed once at construction; treat ``mesh`` as read-only (take
    ``mesh.copy()`` to modify it, then build a new object). Pickles with its mesh.

    Attributes
    ----------
    name
        Label, e.g. ``"mug"`` or the file stem.
    source
        ``"builtin:NAME"`` or the absolute path of the mesh file.
    sha256
        Hex sha256 of the file bytes (file) or of :func:`mesh_sha256` of the mesh (built-in).
    unit
        Unit the source was given in; ``mesh`` is always in metres.
    mesh
        trimesh.Trimesh, [m], object frame (see the module docstring).
    mu
        Default Coulomb friction coefficient of hand contacts on this object (≥ 0).
    size_mm
        (3,) [mm]: bounding-box extents along x, y, z (the documented size); checked against
        the mesh within ``SIZE_MATCH_REL``.
    description
        One line of text.
    explicit_parts
        Collision parts given by the builder (built-ins), object frame; None: derived from the
        mesh by :meth:`collision_parts`.
    """

    name: str
    source: str
    sha256: str
    unit: Unit
    mesh: trimesh.Trimesh
    mu: float
    size_mm: tuple[float, float, float]
    description: str = ""
    explicit_parts: tuple[CollisionPart, ...] | None = None
    _center_of_mass: FloatArray = field(init=False, repr=False)
    _rho: float = field(init=False, repr=False)
    _bounds: FloatArray = field(init=False, repr=False)
    _volume: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        where = self.source
        if self.unit not in _UNIT_SCALE:
            raise InputError(f"{where}: unit must be 'm' or 'mm', got {self.unit!r}")
        object.__setattr__(self, "mu", _check_mu(self.mu, where))
        if not isinstance(self.mesh, trimesh.Trimesh):
            raise InputError(f"{where}: mesh must be a trimesh.Trimesh, "
                             f"got {type(self.mesh).__name__}")
        vertices = np.asarray(self.mesh.vertices, dtype=float)
        check_geometry(vertices, np.asarray(self.mesh.faces, dtype=np.intp), where)
        bounds = np.array(self.mesh.bounds, dtype=float)
        self._check_size(bounds[1] - bounds[0])
        volume = float(self.mesh.volume) if self.mesh.is_volume else float("nan")
        if volume <= FLAT_TOLERANCE * float(np.max(bounds[1] - bounds[0])) ** 3:
            raise GeometryError(f"{where}: degenerate mesh: closed surface with volume "
                                f"{volume:.3g} m^3 (zero, or wound inside out)")
        com = self.mesh.center_mass if np.isfinite(volume) else _surface_centroid(self.mesh)
        if not np.isfinite(volume):
            warnings.warn(f"{where}: the mesh is not a closed solid (open or inconsistently "
                          f"wound surface), so it has no volume: the centre of mass falls back "
                          f"to the area-weighted surface centroid", MeshWarning, stacklevel=3)
        com = np.array(com, dtype=float)
        rho = float(np.max(np.linalg.norm(vertices - com, axis=1)))
        for array in (com, bounds):
            array.setflags(write=False)
        for name, value in (("_center_of_mass", com), ("_rho", rho), ("_bounds", bounds),
                            ("_volume", volume)):
            object.__setattr__(self, name, value)
        if self.explicit_parts is not None:
            parts = tuple(self.explicit_parts)
            if not parts or not all(isinstance(p, CollisionPart) for p in parts):
                raise InputError(f"{where}: explicit_parts must be a non-empty tuple of "
                                 f"CollisionPart")
            object.__setattr__(self, "explicit_parts", parts)

    def _check_size(self, extents: FloatArray) -> None:
        size = np.array(self.size_mm, dtype=float).reshape(-1)
        if size.shape != (3,) or not np.all(np.isfinite(size)):
            raise InputError(f"{self.source}: size_mm must be 3 finite numbers [mm], "
                             f"got {self.size_mm!r}")
        if np.any(np.abs(size - 1e3 * extents) > SIZE_MATCH_REL * 1e3 * extents):
            raise GeometryError(f"{self.source}: size_mm {tuple(size.tolist())} does not match "
                                f"the mesh bounding box {tuple(np.round(1e3 * extents, 3))} mm")
        object.__setattr__(self, "size_mm", (float(size[0]), float(size[1]), float(size[2])))

    @property
    def center_of_mass(self) -> FloatArray:
        """(3,) float, [m], object frame: volume centroid (surface centroid if not a solid)."""
        return self._center_of_mass

    @property
    def characteristic_length(self) -> float:
        """[m] ρ = max distance from the centre of mass to the surface (> 0)."""
        return self._rho

    @property
    def bounds(self) -> FloatArray:
        """(2, 3) float, [m], object frame: min and max corner of the bounding box."""
        return self._bounds

    @property
    def is_solid(self) -> bool:
        """True when the mesh is a closed, consistently wound surface (it has a volume)."""
        return bool(np.isfinite(self._volume))

    @property
    def volume(self) -> float:
        """[m³] Enclosed volume.

        Raises
        ------
        GeometryError
            The mesh is not a closed solid.
        """
        if not self.is_solid:
            raise GeometryError(f"{self.source}: the mesh is not a closed solid: no volume")
        return self._volume

    def inertia(self, *, density: float) -> FloatArray:
        """(3, 3) float, [kg·m²], object-frame axes: inertia tensor about the centre of mass.

        Parameters
        ----------
        density
            [kg/m³], uniform, > 0.

        Raises
        ------
        GeometryError
            The mesh is not a closed solid.
        """
        if not self.is_solid or not 0.0 < density < np.inf:
            raise GeometryError(f"{self.source}: inertia needs a closed solid and a finite "
                                f"density > 0 [kg/m^3], got density {density}")
        unit_density = np.array(self.mesh.moment_inertia, dtype=float) / self.mesh.density
        return density * unit_density

    def contains(self, points: npt.ArrayLike) -> BoolArray:
        """Which points lie inside the solid (generalised winding number > 1/2; no rtree needed).

        Parameters
        ----------
        points
            (k, 3) float, [m], object frame.

        Returns
        -------
        BoolArray
            (k,) bool.

        Raises
        ------
        GeometryError
            The mesh is not a closed solid.
        """
        if not self.is_solid:
            raise GeometryError(f"{self.source}: inside/outside needs a closed solid")
        p = np.atleast_2d(np.asarray(points, dtype=float))
        inside: BoolArray = _winding_numbers(np.asarray(self.mesh.vertices, dtype=float),
                                             np.asarray(self.mesh.faces, dtype=np.intp), p) > 0.5
        return inside

    def collision_parts(self, *, cache_dir: Path | None = None) -> tuple[CollisionPart, ...]:
        """Convex collision parts, object frame, for MuJoCo.

        Built-ins return their own parts (primitives stay primitives); a convex mesh is one
        ``mesh`` part; any other mesh goes through CoACD
        (:func:`underact.model.decompose.convex_decomposition`), cached on disk by mesh hash.

        Parameters
        ----------
        cache_dir
            Folder of the decomposition cache; None: ``$UNDERACT_CACHE_DIR/convex`` or
            ``~/.cache/underact/convex``.
        """
        if self.explicit_parts is not None:
            return self.explicit_parts
        if self.is_solid and self.mesh.is_convex:
            return (CollisionPart(kind="mesh", vertices=np.array(self.mesh.vertices),
                                  faces=np.array(self.mesh.faces)),)
        from underact.model.decompose import convex_decomposition

        return convex_decomposition(self.mesh, cache_dir=cache_dir)


def _check_mu(mu: float, where: str) -> float:
    try:
        value = float(mu)
    except (TypeError, ValueError) as err:
        raise InputError(f"{where}: mu must be a number, got {mu!r}") from err
    if not 0.0 <= value < np.inf:
        raise InputError(f"{where}: mu must be finite and >= 0, got {value}")
    return value


def _surface_centroid(mesh: trimesh.Trimesh) -> FloatArray:
    areas = np.asarray(mesh.area_faces, dtype=float)
    centroid: FloatArray = areas @ np.asarray(mesh.triangles_center) / areas.sum()
    return centroid


def _read_arrays(path: Path) -> tuple[FloatArray, IntArray]:
    """Vertices and faces of every mesh in a file (scene transforms applied), unprocessed."""
    try:
        scene = trimesh.load_scene(str(path), file_type=path.suffix[1:].lower(), process=False)
        meshes = [g for g in scene.dump() if isinstance(g, trimesh.Trimesh)]
    except Exception as err:  # trimesh raises anything from its parsers on a corrupt file
        raise GeometryError(f"{path}: cannot read as {path.suffix[1:].upper()}: "
                            f"{type(err).__name__}: {err}") from err
    if not meshes or all(len(m.faces) == 0 for m in meshes):
        raise GeometryError(f"{path}: empty mesh: no triangle faces (empty or corrupt file)")
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    vertices = np.concatenate([np.asarray(m.vertices, dtype=float) for m in meshes])
    faces = np.concatenate([np.asarray(m.faces, dtype=np.intp).reshape(-1, 3) + offset
                            for m, offset in zip(meshes, offsets, strict=True)])
    return vertices, faces


def _clean(vertices: FloatArray, faces: IntArray) -> trimesh.Trimesh:
    """Merge duplicate corners (STL), drop degenerate faces, orient a closed solid outwards."""
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    if mesh.is_volume and mesh.volume < 0.0:
        mesh.invert()
    return mesh


def _warn_size(mesh: trimesh.Trimesh, unit: Unit, path: Path) -> None:
    largest = float(np.max(mesh.extents))
    low, high = PLAUSIBLE_SIZE_M
    if low <= largest <= high:
        return
    other = "mm" if unit == "m" else "m"
    warnings.warn(f"{path}: largest extent {largest:.4g} m is outside the plausible range "
                  f"[{low:g}, {high:g}] m for a grasped object with unit={unit!r}; did you mean "
                  f"unit={other!r}?", MeshWarning, stacklevel=3)


def load_object(path: str | Path, *, unit: Unit = "m", mu: float = 0.5,
                name: str | None = None) -> MeshObject:
    """Load a mesh file (STL, OBJ, PLY, OFF, GLB) as a grasp target, in metres.

    A file with several meshes (e.g. a GLB scene) is concatenated with its scene transforms.
    Duplicate vertices are merged and zero-area faces dropped; nothing is moved.

    Parameters
    ----------
    path
        Mesh file.
    unit
        Unit of the file's coordinates, ``"m"`` or ``"mm"``.
    mu
        Default friction coefficient (finite, ≥ 0).
    name
        Label; default the file stem.

    Returns
    -------
    MeshObject
        ``source`` is the absolute path, ``sha256`` that of the file bytes.

    Raises
    ------
    InputError
        Bad ``unit`` or ``mu``.
    GeometryError
        Missing, unreadable or unsupported file; empty, non-finite or degenerate mesh. The
        message starts with the path. Warns :class:`MeshWarning` for an open surface or an
        implausible size (probably the wrong unit).
    """
    path = Path(path).expanduser().absolute()
    if unit not in _UNIT_SCALE:
        raise InputError(f"{path}: unit must be 'm' or 'mm', got {unit!r}")
    mu = _check_mu(mu, str(path))
    extension = path.suffix[1:].lower()
    if extension not in SUPPORTED_EXTENSIONS:
        raise GeometryError(f"{path}: unsupported mesh format {path.suffix or '(none)'!r}; "
                            f"supported: {format_choices(SUPPORTED_EXTENSIONS)}")
    try:
        data = path.read_bytes()
    except OSError as err:
        raise GeometryError(f"{path}: cannot read the file: {err.strerror or err}") from err
    vertices, faces = _read_arrays(path)
    check_geometry(vertices, faces, str(path))
    mesh = _clean(vertices * _UNIT_SCALE[unit], faces)
    _warn_size(mesh, unit, path)
    extents = np.asarray(mesh.extents, dtype=float) * 1e3
    return MeshObject(name=name or path.stem, source=str(path),
                      sha256=hashlib.sha256(data).hexdigest(), unit=unit, mesh=mesh, mu=mu,
                      size_mm=(float(extents[0]), float(extents[1]), float(extents[2])),
                      description=f"mesh file {path.name} ({unit})")


def get_object(name_or_path: str | Path, *, unit: Unit = "m",
               mu: float | None = None) -> MeshObject:
    """A built-in object by name, or a mesh file by path.

    Parameters
    ----------
    name_or_path
        A name from :func:`underact.model.household.builtin_names`, or a path with a supported
        extension.
    unit
        Unit of a mesh file; built-ins are defined in metres (``"mm"`` is refused for them).
    mu
        Friction coefficient; None: the built-in's default, or 0.5 for a file.

    Raises
    ------
    InputError
        Neither a built-in name nor a mesh path (lists the built-ins, with a suggestion).
    GeometryError
        As :func:`load_object`.
    """
    from underact.model.household import builtin_names, builtin_object

    text = str(name_or_path)
    if text in builtin_names():
        if unit != "m":
            raise InputError(f"built-in object {text!r} is defined in metres; unit={unit!r} "
                             f"only applies to mesh files")
        obj = builtin_object(text)
        return obj if mu is None else dataclasses.replace(obj, mu=mu)
    if Path(text).suffix or Path(text).exists():
        return load_object(text, unit=unit, mu=0.5 if mu is None else mu)
    close = difflib.get_close_matches(text, builtin_names(), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise InputError(f"unknown object {text!r}: not a built-in and not a mesh file path "
                     f"({format_choices(SUPPORTED_EXTENSIONS)}); built-ins: "
                     f"{format_choices(builtin_names())}{hint}")

