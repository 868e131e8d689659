"""Mesh loading, validation, mass properties and collision parts (underact.model.objects)."""

from __future__ import annotations

import hashlib
import math
import pickle
from pathlib import Path

import numpy as np
import pytest
import trimesh

from underact.exceptions import GeometryError, InputError
from underact.model.objects import (
    SUPPORTED_EXTENSIONS,
    CollisionPart,
    MeshObject,
    MeshWarning,
    get_object,
    load_object,
)

EXTENTS = np.array([0.04, 0.06, 0.10])  # [m]
OFFSET = np.array([0.01, 0.02, 0.03])  # [m], box centre in the file frame


def _box_file(tmp_path: Path, extension: str, *, scale: float = 1.0) -> Path:
    mesh = trimesh.creation.box(extents=EXTENTS * scale).apply_translation(OFFSET * scale)
    path = tmp_path / f"box.{extension}"
    mesh.export(path)
    return path


def _obj(tmp_path: Path, name: str, vertices: list[list[float]], faces: list[list[int]]) -> Path:
    lines = [f"v {x} {y} {z}" for x, y, z in vertices]
    lines += ["f " + " ".join(str(i + 1) for i in face) for face in faces]
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("extension", SUPPORTED_EXTENSIONS)
def test_box_mass_properties_match_closed_form(tmp_path: Path, extension: str) -> None:
    path = _box_file(tmp_path, extension)
    obj = load_object(path)
    float32 = extension in ("glb", "ply", "stl")  # binary formats store float32 coordinates
    rel, atol = (1e-6, 1e-8) if float32 else (1e-9, 1e-12)
    assert obj.is_solid
    assert obj.volume == pytest.approx(float(np.prod(EXTENTS)), rel=rel)
    np.testing.assert_allclose(obj.center_of_mass, OFFSET, atol=atol)
    # ρ of a box about its centre is the half-diagonal
    assert obj.characteristic_length == pytest.approx(0.5 * float(np.linalg.norm(EXTENTS)),
                                                      rel=rel)
    np.testing.assert_allclose(obj.bounds, [OFFSET - EXTENTS / 2, OFFSET + EXTENTS / 2],
                               atol=atol)
    np.testing.assert_allclose(obj.size_mm, EXTENTS * 1e3, rtol=rel)
    assert obj.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    assert obj.source == str(path.absolute()) and obj.name == "box" and obj.unit == "m"


def test_box_inertia_matches_closed_form(tmp_path: Path) -> None:
    obj = load_object(_box_file(tmp_path, "obj"))
    density = 1000.0
    mass = density * float(np.prod(EXTENTS))
    a, b, c = EXTENTS
    expected = mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    np.testing.assert_allclose(obj.inertia(density=density), expected, rtol=1e-9, atol=1e-15)


def test_millimetre_file_is_scaled_to_metres(tmp_path: Path) -> None:
    path = _box_file(tmp_path, "stl", scale=1000.0)
    obj = load_object(path, unit="mm")
    assert obj.unit == "mm"
    raw = trimesh.load_mesh(path, process=False)
    np.testing.assert_allclose(obj.bounds, np.asarray(raw.bounds) * 1e-3, atol=1e-12)
    assert obj.volume == pytest.approx(float(np.prod(EXTENTS)), rel=1e-9)
    np.testing.assert_allclose(obj.center_of_mass, OFFSET, atol=1e-12)


def test_cylinder_volume_and_rho() -> None:
    r, h, n = 0.03, 0.12, 64
    part = CollisionPart(kind="cylinder", size=(r, h / 2))
    obj = MeshObject(name="c", source="test", sha256="", unit="m", mesh=part.to_trimesh(),
                     mu=0.5, size_mm=(2e3 * r, 2e3 * r, 1e3 * h))
    polygon_area = 0.5 * n * r * r * math.sin(2 * math.pi / n)  # inscribed 64-gon
    assert obj.volume == pytest.approx(polygon_area * h, rel=1e-9)
    np.testing.assert_allclose(obj.center_of_mass, 0.0, atol=1e-12)
    assert obj.characteristic_length == pytest.approx(math.hypot(r, h / 2), rel=1e-12)


def test_sphere_rho_is_its_radius() -> None:
    part = CollisionPart(kind="sphere", size=(0.05,), position=np.array([0.1, 0.0, 0.0]))
    mesh = part.to_trimesh()
    obj = MeshObject(name="s", source="test", sha256="", unit="m", mesh=mesh, mu=0.5,
                     size_mm=(100.0, 100.0, 100.0))
    np.testing.assert_allclose(obj.center_of_mass, [0.1, 0.0, 0.0], atol=1e-12)
    assert obj.characteristic_length == pytest.approx(0.05, rel=1e-12)


def test_l_shape_centre_of_mass(tmp_path: Path) -> None:
    a = trimesh.creation.box(extents=[0.06, 0.02, 0.02]).apply_translation([0.02, 0.0, 0.0])
    b = trimesh.creation.box(extents=[0.02, 0.04, 0.02]).apply_translation([0.0, 0.03, 0.0])
    path = tmp_path / "l.obj"
    trimesh.boolean.union([a, b], engine="manifold").export(path)
    obj = load_object(path)
    va, vb = 0.06 * 0.02 * 0.02, 0.02 * 0.04 * 0.02
    expected = (va * np.array([0.02, 0.0, 0.0]) + vb * np.array([0.0, 0.03, 0.0])) / (va + vb)
    assert obj.volume == pytest.approx(va + vb, rel=1e-9)
    np.testing.assert_allclose(obj.center_of_mass, expected, atol=1e-12)


def test_open_mesh_warns_and_uses_the_surface_centroid(tmp_path: Path) -> None:
    a, b, c = EXTENTS
    box = trimesh.creation.box(extents=EXTENTS)
    keep = box.face_normals[:, 2] < 0.5  # drop the two triangles of the +z face
    path = tmp_path / "open.obj"
    trimesh.Trimesh(box.vertices, box.faces[keep], process=False).export(path)
    with pytest.warns(MeshWarning, match="open.obj.*surface centroid"):
        obj = load_object(path)
    # five faces remain: -z (area ab, centre z = -c/2) and the four sides (centres z = 0)
    expected_z = a * b * (-c / 2) / (a * b + 2 * b * c + 2 * a * c)
    np.testing.assert_allclose(obj.center_of_mass, [0.0, 0.0, expected_z], atol=1e-12)
    assert not obj.is_solid
    with pytest.raises(GeometryError, match="not a closed solid"):
        _ = obj.volume
    with pytest.raises(GeometryError, match="closed solid"):
        obj.contains([[0.0, 0.0, 0.0]])


def test_glb_scene_with_several_meshes_is_concatenated(tmp_path: Path) -> None:
    first = trimesh.creation.box(extents=[0.02, 0.02, 0.02])
    second = trimesh.creation.box(extents=[0.02, 0.04, 0.02])
    scene = trimesh.Scene()
    shift = np.eye(4)
    shift[0, 3] = 0.1
    scene.add_geometry(first, transform=shift)
    scene.add_geometry(second)
    path = tmp_path / "scene.glb"
    scene.export(path)  # type: ignore[no-untyped-call]
    obj = load_object(path)
    assert obj.volume == pytest.approx(8e-6 + 16e-6, rel=1e-6)
    np.testing.assert_allclose(obj.bounds, [[-0.01, -0.02, -0.01], [0.11, 0.02, 0.01]],
                               atol=1e-7)


def test_contains_box(tmp_path: Path) -> None:
    obj = load_object(_box_file(tmp_path, "off"))
    points = OFFSET + np.array([[0, 0, 0], [0.019, 0.029, 0.049], [0.021, 0, 0], [0, 0, -0.051]])
    assert obj.contains(points).tolist() == [True, True, False, False]


def test_convex_file_is_one_mesh_part(tmp_path: Path) -> None:
    obj = load_object(_box_file(tmp_path, "obj"))
    (part,) = obj.collision_parts(cache_dir=tmp_path / "cache")
    assert part.kind == "mesh" and part.vertices is not None
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    expected = OFFSET + corners * EXTENTS / 2
    assert sorted(map(tuple, np.round(part.vertices, 12))) == \
        sorted(map(tuple, np.round(expected, 12)))
    assert not (tmp_path / "cache").exists()  # no decomposition was needed


def test_derived_arrays_are_read_only(tmp_path: Path) -> None:
    obj = load_object(_box_file(tmp_path, "obj"))
    with pytest.raises(ValueError):
        obj.center_of_mass[0] = 1.0
    with pytest.raises(ValueError):
        obj.bounds[0, 0] = 1.0


def test_pickle_round_trip(tmp_path: Path) -> None:
    obj = load_object(_box_file(tmp_path, "stl"), mu=0.7)
    copy = pickle.loads(pickle.dumps(obj))
    assert (copy.name, copy.source, copy.sha256, copy.mu, copy.size_mm) == \
        (obj.name, obj.source, obj.sha256, obj.mu, obj.size_mm)
    np.testing.assert_array_equal(copy.mesh.vertices, obj.mesh.vertices)
    np.testing.assert_array_equal(copy.center_of_mass, obj.center_of_mass)
    assert copy.characteristic_length == obj.characteristic_length
    assert copy.collision_parts() == obj.collision_parts()


# -- bad input: every error names the file ----------------------------------------------------

def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nothing.stl"
    with pytest.raises(GeometryError, match=r"nothing\.stl.*cannot read"):
        load_object(path)


def test_unsupported_extension_lists_the_formats(tmp_path: Path) -> None:
    path = tmp_path / "mesh.step"
    path.write_text("x")
    with pytest.raises(GeometryError, match=r"mesh\.step.*'glb', 'obj', 'off', 'ply', 'stl'"):
        load_object(path)


@pytest.mark.parametrize(("name", "content"), [
    ("garbage.ply", b"ply\nformat nonsense\n"),
    ("garbage.obj", b"v 1 2\nf 1 2 3 4\n"),
    ("garbage.glb", b"glTF\x02\x00\x00\x00garbage"),
    ("garbage.stl", b"\x00\x01garbage" * 3),
    ("empty.stl", b""),
    ("empty.off", b""),
])
def test_corrupt_or_empty_file(tmp_path: Path, name: str, content: bytes) -> None:
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(GeometryError, match=rf"{name}: (cannot read|empty mesh)"):
        load_object(path)


TETRA = [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]


def test_non_finite_vertices(tmp_path: Path) -> None:
    path = _obj(tmp_path, "nan.obj", [[0, 0, 0], [1, 0, 0], [0, math.nan, 0], [0, 0, 1]], TETRA)
    with pytest.raises(GeometryError, match=r"nan\.obj: 1 of 4 vertices are not finite"):
        load_object(path)


@pytest.mark.parametrize(("vertices", "match"), [
    ([[0, 0, 0]] * 4, "zero extent"),
    ([[0, 0, 0], [0.01, 0, 0], [0.02, 0, 0], [0.03, 0, 0]], "every face has zero area"),
    ([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0.01, 0.01, 0]], "flat"),
])
def test_degenerate_meshes(tmp_path: Path, vertices: list[list[float]], match: str) -> None:
    path = _obj(tmp_path, "degenerate.obj", vertices, TETRA)
    with pytest.raises(GeometryError, match=rf"degenerate\.obj: degenerate mesh: {match}"):
        load_object(path)


@pytest.mark.parametrize("mu", [-0.1, math.nan, math.inf])
def test_bad_mu(tmp_path: Path, mu: float) -> None:
    path = _box_file(tmp_path, "obj")
    with pytest.raises(InputError, match=r"box\.obj: mu must be finite and >= 0"):
        load_object(path, mu=mu)


def test_bad_unit(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="unit must be 'm' or 'mm'"):
        load_object(_box_file(tmp_path, "obj"), unit="cm")  # type: ignore[arg-type]


def test_implausible_sizes_suggest_the_other_unit(tmp_path: Path) -> None:
    millimetres = _box_file(tmp_path, "stl", scale=1000.0)  # 100 mm written as 100
    with pytest.warns(MeshWarning, match=r"box\.stl: largest extent 100 m.*unit='mm'"):
        load_object(millimetres, unit="m")
    metres = _box_file(tmp_path, "obj")  # 0.1 m read as millimetres
    with pytest.warns(MeshWarning, match=r"box\.obj: largest extent 0\.0001 m.*unit='m'"):
        load_object(metres, unit="mm")


def test_size_mm_must_match_the_mesh() -> None:
    mesh = trimesh.creation.box(extents=[0.01, 0.02, 0.03])
    with pytest.raises(GeometryError, match="does not match the mesh bounding box"):
        MeshObject(name="b", source="test", sha256="", unit="m", mesh=mesh, mu=0.5,
                   size_mm=(10.0, 20.0, 31.0))


# -- get_object -------------------------------------------------------------------------------

def test_get_object_by_name_and_by_path(tmp_path: Path) -> None:
    mug = get_object("mug")
    assert mug.name == "mug" and mug.source == "builtin:mug"
    assert get_object("mug", mu=0.9).mu == 0.9
    path = _box_file(tmp_path, "obj")
    assert get_object(str(path)).volume == pytest.approx(float(np.prod(EXTENTS)))
    assert get_object(str(path)).mu == 0.5


def test_get_object_unknown_name_suggests() -> None:
    with pytest.raises(InputError, match=r"unknown object 'mgu'.*'ball'.*did you mean 'mug'"):
        get_object("mgu")
    with pytest.raises(InputError, match="defined in metres"):
        get_object("mug", unit="mm")


# -- collision parts ----------------------------------------------------------------------------

QUARTER_TURN_Z = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])


def test_part_contains_primitives() -> None:
    box = CollisionPart(kind="box", size=(0.01, 0.02, 0.03), quaternion=QUARTER_TURN_Z)
    # a quarter turn about z maps the local y half-extent 0.02 onto world x
    assert box.contains([[0.015, 0, 0], [0, 0.015, 0], [0, 0.009, 0.029]]).tolist() == \
        [True, False, True]
    capsule = CollisionPart(kind="capsule", size=(0.01, 0.02), position=np.array([0, 0, 0.1]))
    cylinder = CollisionPart(kind="cylinder", size=(0.01, 0.02), position=np.array([0, 0, 0.1]))
    cap_point = [[0.0, 0.0, 0.1 + 0.025], [0.009, 0.0, 0.1 + 0.025]]
    assert capsule.contains(cap_point).tolist() == [True, False]  # hypot(9, 5) mm > 10 mm
    assert cylinder.contains(cap_point).tolist() == [False, False]
    ellipsoid = CollisionPart(kind="ellipsoid", size=(0.01, 0.02, 0.03))
    assert ellipsoid.contains([[0, 0.019, 0], [0.0071, 0, 0.0213]]).tolist() == [True, False]


def test_mesh_part_contains_by_half_spaces() -> None:
    hull = trimesh.creation.box(extents=[0.02, 0.02, 0.02])
    part = CollisionPart(kind="mesh", vertices=hull.vertices, faces=hull.faces)
    assert part.contains([[0.0099, 0, 0], [0.0101, 0, 0]]).tolist() == [True, False]
    assert part.to_trimesh().volume == pytest.approx(8e-6)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"kind": "cone", "size": (1.0,)}, "kind must be one of"),
    ({"kind": "box", "size": (0.01, 0.02)}, "size must be 3 finite numbers"),
    ({"kind": "sphere", "size": (-0.01,)}, "size must be 1 finite numbers"),
    ({"kind": "mesh"}, "needs vertices and faces"),
    ({"kind": "sphere", "size": (0.01,), "vertices": np.zeros((4, 3))}, "only for mesh parts"),
    ({"kind": "mesh", "position": [0.1, 0, 0], "vertices": trimesh.creation.box().vertices,
      "faces": trimesh.creation.box().faces}, "position must be 0"),
    ({"kind": "box", "size": (1.0, 1.0, 1.0), "quaternion": [1.0, 1.0, 0.0, 0.0]}, "unit norm"),
])
def test_part_validation(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(GeometryError, match=match):
        CollisionPart(**kwargs)  # type: ignore[arg-type]


def test_part_surfaces_are_watertight_with_exact_extents() -> None:
    for kind, size, extents in [("sphere", (0.02,), (0.04, 0.04, 0.04)),
                                ("capsule", (0.01, 0.03), (0.02, 0.02, 0.08)),
                                ("ellipsoid", (0.01, 0.02, 0.03), (0.02, 0.04, 0.06)),
                                ("cylinder", (0.01, 0.03), (0.02, 0.02, 0.06))]:
        mesh = CollisionPart(kind=kind, size=size).to_trimesh()  # type: ignore[arg-type]
        assert mesh.is_volume, kind
        np.testing.assert_allclose(mesh.extents, extents, rtol=1e-12, err_msg=kind)
