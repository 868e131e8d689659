"""Built-in household objects at real sizes, generated procedurally (deterministic, no files).

The paper's five (glass, flask, mug, telephone receiver, toy plane) plus twelve everyday objects
for the gripper pool. :func:`builtin_object` builds one as a :class:`MeshObject`; the table is
:data:`BUILTIN_OBJECTS` (size, friction default, description) and :func:`builtin_names`.

Object frame
------------
Origin at the centre of the axis-aligned bounding box, metres. Objects that stand on a table
(vessels, bottle, can, box, book lying flat) have z up and, when round, z as the axis of
revolution. Long objects (hammer, screwdriver, banana, receiver, plane) lie along x, z up as
they rest on a table. The mug's handle points to +x; the hammer's head lies along y.

Geometry and collision parts
----------------------------
* Objects made of primitives (can, ball, apple, box, book, hammer, screwdriver, telephone
  receiver, toy plane, banana, the mug's handle) expose those MuJoCo primitives exactly
  (box, sphere, cylinder, capsule, ellipsoid); the surface ``mesh`` is the manifold3d union of
  their tessellations (:func:`primitive_surface`), so it is watertight and slightly inside
  the primitives.
* Solids of revolution (glass, flask, mug body, bottle, bowl, cup, wine glass) are revolved
  (r, z) profiles. Their parts are cut at the profile's heights: a solid slab is a cylinder
  (constant radius) or a convex frustum ``mesh`` part; a hollow slab (a vessel wall) is
  :data:`WALL_SECTORS` convex wall pieces, each the hull of its outer arc and inner chord. The
  outer arcs and frusta use the mesh's own 64 sections, so the parts contain the mesh exactly;
  an inner chord lies at most r·(1 − cos(π/32)) ≈ 0.5 % of the inner radius (0.2 mm) inside
  the cavity, which makes the parts 2–7 % larger than the wall volume. No CoACD run is needed
  (building all seventeen objects takes about a second).
* In every built-in the parts contain the surface mesh (the tessellation is inscribed).
* The mug is hollow and its handle is a ring of six capsules around a free hole (about
  21 mm × 35 mm) that a finger can pass through; no part fills the hole.
* Friction defaults are coarse values for rubber-padded fingers on the material named in the
  description; override them per analysis.
"""

from __future__ import annotations

import difflib
import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from itertools import pairwise
from types import MappingProxyType

import numpy as np
import trimesh

from underact.exceptions import GeometryError, InputError, format_choices
from underact.model.collision import CollisionPart, mesh_sha256
from underact.model.objects import MeshObject
from underact.typed import FloatArray

__all__ = ["BUILTIN_OBJECTS", "PAPER_OBJECTS", "POOL_OBJECTS", "WALL_SECTORS", "BuiltinSpec",
           "builtin_names", "builtin_object", "primitive_surface"]

WALL_SECTORS = 32
"""Convex pieces around one hollow slab of a vessel wall (divides the 64 mesh sections)."""

_SECTIONS = 64  # cylinders and revolved profiles (a multiple of 4: extents stay exact)
_ROUND_SECTIONS = 32  # spheres, capsules, ellipsoids: meridians; 8 steps per quarter arc
_MM = 1e-3
Profile = Sequence[tuple[float, float]]  # (r, z) [mm], z non-decreasing
Geometry = tuple[trimesh.Trimesh, tuple[CollisionPart, ...]]  # [m], construction frame


@dataclass(frozen=True, slots=True, kw_only=True)
class BuiltinSpec:
    """One built-in object.

    Attributes
    ----------
    name
        Key in :data:`BUILTIN_OBJECTS`.
    size_mm
        (3,) [mm]: documented bounding-box extents along x, y, z (the geometry matches them
        within 1 %).
    mu
        Default friction coefficient.
    description
        What it is and what it is made of.
    build
        Builds (surface [m], collision parts [m]) in a construction frame; recentred later.
    """

    name: str
    size_mm: tuple[float, float, float]
    mu: float
    description: str
    build: Callable[[], Geometry]


def _revolve(profile: list[tuple[float, float]], sections: int = _SECTIONS) -> trimesh.Trimesh:
    """Closed solid of revolution about z of an (r, z) profile that starts and ends on the axis."""
    mesh = trimesh.creation.revolve(np.array(profile, dtype=float), sections=sections)
    if mesh.volume < 0.0:
        mesh.invert()
    return mesh


def primitive_surface(kind: str, size: tuple[float, ...]) -> trimesh.Trimesh:
    """Watertight tessellation of a primitive in its own frame, inscribed in it.

    ``size`` follows MuJoCo (see :class:`CollisionPart`), in metres. Cylinders have 64
    sections; spheres, capsules and ellipsoids 32 meridians and 16 latitude steps. Vertices lie
    on the exact surface and the extents are exact.
    """
    mesh: trimesh.Trimesh
    if kind == "box":
        mesh = trimesh.creation.box(extents=2.0 * np.array(size))
        return mesh
    if kind == "cylinder":
        mesh = trimesh.creation.cylinder(radius=size[0], height=2.0 * size[1], sections=_SECTIONS)
        return mesh
    half = 0.0 if kind in ("sphere", "ellipsoid") else size[1]
    radius = 1.0 if kind == "ellipsoid" else size[0]
    angles = np.linspace(0.0, np.pi / 2.0, _ROUND_SECTIONS // 4 + 1)  # keeps 0° and 90°
    lower = [(radius * np.sin(a), -half - radius * np.cos(a)) for a in angles]
    upper = [(r, -z) for r, z in reversed(lower)]
    mesh = _revolve(lower + (upper[1:] if half == 0.0 else upper), _ROUND_SECTIONS)
    if kind == "ellipsoid":
        mesh.apply_transform(np.diag([*size, 1.0]))
    return mesh


# -- primitives (arguments in mm) -------------------------------------------------------------

def _quat_z_to(direction: Sequence[float]) -> FloatArray:
    """(4,) unit quaternion (w, x, y, z) turning +z onto ``direction``."""
    d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    if d[2] < -1.0 + 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    q: FloatArray = np.array([1.0 + d[2], -d[1], d[0], 0.0])
    return q / np.linalg.norm(q)


def _box(center: Sequence[float], half: Sequence[float]) -> CollisionPart:
    return CollisionPart(kind="box", size=tuple(_MM * h for h in half),
                         position=_MM * np.array(center))


def _rod(kind: str, start: Sequence[float], end: Sequence[float],
         radius: float) -> CollisionPart:
    """Cylinder or capsule of ``radius`` whose axis (or cap centres) runs from start to end."""
    a, b = np.array(start, dtype=float), np.array(end, dtype=float)
    return CollisionPart(kind="capsule" if kind == "capsule" else "cylinder",
                         size=(_MM * radius, _MM * 0.5 * float(np.linalg.norm(b - a))),
                         position=_MM * 0.5 * (a + b), quaternion=_quat_z_to(b - a))


def _tilted_cylinder(center: Sequence[float], radius: float, half: float,
                     tilt_y_deg: float) -> CollisionPart:
    angle = math.radians(tilt_y_deg)
    return CollisionPart(kind="cylinder", size=(_MM * radius, _MM * half),
                         position=_MM * np.array(center),
                         quaternion=np.array([math.cos(angle / 2), 0.0, math.sin(angle / 2), 0.0]))


def _union(meshes: Sequence[trimesh.Trimesh]) -> trimesh.Trimesh:
    if len(meshes) == 1:
        return meshes[0]
    union: trimesh.Trimesh = trimesh.boolean.union(list(meshes), engine="manifold")
    return union


def _of_parts(*parts: CollisionPart) -> Geometry:
    return _union([p.to_trimesh() for p in parts]), parts


# -- solids of revolution ---------------------------------------------------------------------

def _revolved(outer: Profile, inner: Profile = ()) -> Geometry:
    """Solid (no ``inner``) or open vessel about z; profiles in mm, bottom to top.

    ``outer`` runs from the bottom edge to the top (the rim of a vessel); ``inner`` from the
    cavity floor's edge to the rim. The axis closes the profile at the bottom, at the top of a
    solid and at the cavity floor.
    """
    top = inner[0][1] if inner else outer[-1][1]
    polygon = [(0.0, outer[0][1]), *outer, *reversed(inner), (0.0, top)]
    mesh = _revolve([(_MM * r, _MM * z) for r, z in polygon])
    levels = sorted({z for _, z in (*outer, *inner)})
    parts: list[CollisionPart] = []
    for low, high in pairwise(levels):
        r_out = _radii(outer, low, high)
        if r_out is None:
            raise GeometryError(f"outer profile does not span z = {low}..{high} mm")
        r_in = _radii(inner, low, high)
        parts.extend(_solid_slab(r_out, low, high) if r_in is None
                     else _wall_slab(r_out, r_in, low, high))
    return mesh, tuple(parts)


def _radii(chain: Profile, low: float, high: float) -> tuple[float, float] | None:
    """Radii at ``low`` and ``high`` of the chain segment spanning that slab, else None."""
    for (r0, z0), (r1, z1) in pairwise(chain):
        if z1 > z0 and z0 <= low and high <= z1:
            return (r0 + (r1 - r0) * (low - z0) / (z1 - z0),
                    r0 + (r1 - r0) * (high - z0) / (z1 - z0))
    return None


def _ring(radius: float, z: float, angles: FloatArray) -> FloatArray:
    return _MM * np.column_stack([radius * np.cos(angles), radius * np.sin(angles),
                                  np.full(len(angles), z)])


def _hull(points: FloatArray) -> CollisionPart:
    hull = trimesh.convex.convex_hull(points)
    return CollisionPart(kind="mesh", vertices=np.array(hull.vertices),
                         faces=np.array(hull.faces))


def _solid_slab(r: tuple[float, float], low: float, high: float) -> list[CollisionPart]:
    if r[0] == r[1]:
        return [CollisionPart(kind="cylinder", size=(_MM * r[0], _MM * 0.5 * (high - low)),
                              position=np.array([0.0, 0.0, _MM * 0.5 * (low + high)]))]
    angles = np.linspace(0.0, 2.0 * np.pi, _SECTIONS, endpoint=False)
    return [_hull(np.vstack([_ring(r[0], low, angles), _ring(r[1], high, angles)]))]


def _wall_slab(r_out: tuple[float, float], r_in: tuple[float, float], low: float,
               high: float) -> list[CollisionPart]:
    step = _SECTIONS // WALL_SECTORS
    parts = []
    for k in range(WALL_SECTORS):
        arc = 2.0 * np.pi * np.arange(k * step, (k + 1) * step + 1) / _SECTIONS
        ends = arc[[0, -1]]
        parts.append(_hull(np.vstack([_ring(r_out[0], low, arc), _ring(r_out[1], high, arc),
                                      _ring(r_in[0], low, ends), _ring(r_in[1], high, ends)])))
    return parts


# -- the objects (dimensions in mm) ------------------------------------------------------------

def _glass() -> Geometry:
    return _revolved([(32, 0), (37.5, 120)], [(30.4, 8), (35.5, 120)])


def _flask() -> Geometry:
    return _revolved([(42.5, 0), (42.5, 2), (17, 100), (17, 145)],
                     [(40.5, 2), (15, 100), (15, 145)])


def _mug() -> Geometry:
    body, body_parts = _revolved([(41, 0), (41, 95)], [(37, 6), (37, 95)])
    arc = [(44 + 24 * math.cos(a), 0.0, 50 + 24 * math.sin(a))
           for a in np.radians(np.arange(-90, 91, 30))]
    handle = tuple(_rod("capsule", a, b, 6) for a, b in pairwise(arc))
    return _union([body, *(p.to_trimesh() for p in handle)]), body_parts + handle


def _telephone_receiver() -> Geometry:
    return _of_parts(_rod("capsule", (-85, 0, 0), (85, 0, 0), 14),
                     _tilted_cylinder((85, 0, -22), 27, 12, 20),
                     _tilted_cylinder((-85, 0, -22), 27, 12, -20))


def _toy_plane() -> Geometry:
    return _of_parts(_rod("capsule", (-75, 0, 0), (75, 0, 0), 12),
                     _box((10, 0, 0), (20, 90, 3)), _box((-65, 0, 0), (12.5, 35, 2)),
                     _box((-68, 0, 25), (12, 2, 16)))


def _bottle() -> Geometry:
    return _revolved([(32.5, 0), (32.5, 150), (13, 185), (13, 205)])


def _can() -> Geometry:
    return _of_parts(_rod("cylinder", (0, 0, -61), (0, 0, 61), 33))


def _banana() -> Geometry:
    points = [(110 * math.sin(a), 110 * (1 - math.cos(a)), 0.0)
              for a in np.radians(np.arange(-45, 46, 15))]
    radii = (11, 14, 16, 16, 14, 11)
    return _of_parts(*(_rod("capsule", a, b, r)
                       for (a, b), r in zip(pairwise(points), radii, strict=True)))


def _hammer() -> Geometry:
    return _of_parts(_rod("cylinder", (0, 0, 0), (300, 0, 0), 13),
                     _box((285, 0, 0), (15, 62.5, 16)))


def _screwdriver() -> Geometry:
    return _of_parts(_rod("cylinder", (0, 0, 0), (100, 0, 0), 15),
                     _rod("cylinder", (98, 0, 0), (198, 0, 0), 3),
                     _box((201, 0, 0), (4, 3, 0.6)))


def _bowl() -> Geometry:
    return _revolved([(40, 0), (66, 25), (75, 65)], [(36, 5), (62, 25), (71, 65)])


def _cup() -> Geometry:
    return _revolved([(30, 0), (45, 110)], [(28.5, 1.5), (43.5, 110)])


def _wine_glass() -> Geometry:
    return _revolved([(37.5, 0), (37.5, 4), (4, 12), (4, 95), (26, 110), (40, 140), (35, 200)],
                     [(22, 110), (38, 140), (33, 200)])


def _spec(name: str, size: tuple[float, float, float], mu: float, description: str,
          build: Callable[[], Geometry]) -> tuple[str, BuiltinSpec]:
    return name, BuiltinSpec(name=name, size_mm=size, mu=mu, description=description,
                             build=build)


BUILTIN_OBJECTS: MappingProxyType[str, BuiltinSpec] = MappingProxyType(dict([
    _spec("glass", (75, 75, 120), 0.4, "drinking glass (tumbler), hollow, 2 mm wall, "
          "8 mm base; glass", _glass),
    _spec("flask", (85, 85, 145), 0.4, "250 mL Erlenmeyer flask, hollow, 2 mm wall; glass",
          _flask),
    _spec("mug", (115, 82, 95), 0.5, "coffee mug, hollow, 4 mm wall, ring handle (+x) with a "
          "finger hole; glazed ceramic", _mug),
    _spec("telephone_receiver", (229, 54, 56.5), 0.5, "classic telephone handset: capsule "
          "handle, ear and mouth cups tilted 20 degrees; plastic", _telephone_receiver),
    _spec("toy_plane", (174, 180, 53), 0.5, "toy aeroplane: capsule fuselage along x, wings, "
          "tailplane and fin; plastic", _toy_plane),
    _spec("bottle", (65, 65, 205), 0.4, "500 mL water bottle, closed (cap on); PET", _bottle),
    _spec("can", (66, 66, 122), 0.4, "12 oz drinks can, closed; aluminium", _can),
    _spec("box", (150, 80, 60), 0.5, "small cardboard box (tea box); cardboard",
          lambda: _of_parts(_box((0, 0, 0), (75, 40, 30)))),
    _spec("ball", (67, 67, 67), 0.6, "tennis ball; felt",
          lambda: _of_parts(CollisionPart(kind="sphere", size=(0.0335,)))),
    _spec("bowl", (150, 150, 65), 0.5, "cereal bowl, hollow, 4 mm rim; ceramic", _bowl),
    _spec("banana", (177.5, 59.1, 32), 0.6, "banana: six tapering capsules on a 110 mm arc in "
          "the x-y plane; peel", _banana),
    _spec("hammer", (300, 125, 32), 0.5, "claw hammer simplified: cylinder handle along x, "
          "box head along y; wood and steel", _hammer),
    _spec("screwdriver", (205, 30, 30), 0.6, "flat screwdriver: handle, shaft and blade along "
          "x; rubber grip, steel", _screwdriver),
    _spec("book", (230, 155, 30), 0.5, "paperback book lying flat; paper",
          lambda: _of_parts(_box((0, 0, 0), (115, 77.5, 15)))),
    _spec("cup", (90, 90, 110), 0.5, "12 oz paper coffee cup, tapered, hollow, 1.5 mm wall; "
          "paper", _cup),
    _spec("apple", (80, 80, 72), 0.6, "apple as an ellipsoid; skin",
          lambda: _of_parts(CollisionPart(kind="ellipsoid", size=(0.040, 0.040, 0.036)))),
    _spec("wine_glass", (80, 80, 200), 0.4, "wine glass: foot, stem and hollow tulip bowl "
          "(2 mm wall); glass", _wine_glass),
]))
"""Built-in objects by name (see the module docstring for frames and collision parts)."""


PAPER_OBJECTS = ("glass", "flask", "toy_plane", "mug", "telephone_receiver")
"""The paper's five objects (its Harvard-hand study)."""

POOL_OBJECTS = (*PAPER_OBJECTS, "bottle", "can", "box", "ball", "banana", "hammer",
                "screwdriver", "book", "cup", "apple")
"""The 15-object set of the two-finger gripper pool: everything a 94 mm aperture can hold (the
150 mm bowl and the wine glass are left out)."""


def builtin_names() -> tuple[str, ...]:
    """Names of the built-in objects, in table order."""
    return tuple(BUILTIN_OBJECTS)


def _shifted(part: CollisionPart, shift: FloatArray) -> CollisionPart:
    if part.kind == "mesh" and part.vertices is not None:
        return replace(part, vertices=part.vertices + shift)
    return replace(part, position=part.position + shift)


def builtin_object(name: str) -> MeshObject:
    """Build a built-in object (object frame: bounding-box centre, see the module docstring).

    The geometry is generated once per process; every call returns a new object with its own
    copy of the surface mesh (the collision parts are immutable and shared).

    Raises
    ------
    InputError
        Unknown name (the message lists the built-ins and suggests the closest).
    """
    spec = BUILTIN_OBJECTS.get(name)
    if spec is None:
        close = difflib.get_close_matches(name, BUILTIN_OBJECTS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise InputError(f"unknown built-in object {name!r}; built-ins: "
                         f"{format_choices(BUILTIN_OBJECTS)}{hint}")
    mesh, parts, sha256 = _generated(name)
    return MeshObject(name=name, source=f"builtin:{name}", sha256=sha256, unit="m",
                      mesh=mesh.copy(), mu=spec.mu, size_mm=spec.size_mm,
                      description=spec.description, explicit_parts=parts)


@functools.cache
def _generated(name: str) -> tuple[trimesh.Trimesh, tuple[CollisionPart, ...], str]:
    """The centred surface (kept here: callers get copies), its parts and its sha256."""
    mesh, parts = BUILTIN_OBJECTS[name].build()
    shift = -0.5 * (mesh.bounds[0] + mesh.bounds[1])
    mesh.apply_translation(shift)
    return mesh, tuple(_shifted(p, shift) for p in parts), mesh_sha256(mesh.vertices, mesh.faces)
