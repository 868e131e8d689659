"""Built-in household objects (underact.model.household)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from underact.exceptions import InputError
from underact.model.household import BUILTIN_OBJECTS, builtin_names, builtin_object
from underact.model.objects import CollisionPart, MeshObject

PAPER_FIVE = {"glass", "flask", "mug", "telephone_receiver", "toy_plane"}
REVOLVED = ["glass", "flask", "bottle", "bowl", "cup", "wine_glass"]
N_SECTIONS = 64
POLYGON_FACTOR = N_SECTIONS / (2 * math.pi) * math.sin(2 * math.pi / N_SECTIONS)


@pytest.fixture(scope="module")
def objects() -> dict[str, MeshObject]:
    return {name: builtin_object(name) for name in builtin_names()}


def _frustum(r0: float, r1: float, height: float) -> float:
    return math.pi * height / 3.0 * (r0 * r0 + r0 * r1 + r1 * r1)


def _inside_any(parts: tuple[CollisionPart, ...], points: np.ndarray) -> np.ndarray:
    inside: np.ndarray = np.any([part.contains(points) for part in parts], axis=0)
    return inside


def test_each_call_gives_its_own_mesh_of_the_same_object(objects: dict[str, MeshObject]) -> None:
    """The geometry is generated once per process; a caller that changes its mesh (against the
    contract) must not change what the next caller gets."""
    first = objects["mug"]
    again = builtin_object("mug")
    assert again is not first and again.mesh is not first.mesh
    np.testing.assert_array_equal(again.mesh.vertices, first.mesh.vertices)
    np.testing.assert_array_equal(again.mesh.faces, first.mesh.faces)
    assert (again.sha256, again.explicit_parts) == (first.sha256, first.explicit_parts)
    np.testing.assert_array_equal(again.center_of_mass, first.center_of_mass)
    again.mesh.apply_translation([0.1, 0.0, 0.0])
    third = builtin_object("mug")
    np.testing.assert_array_equal(third.mesh.bounds, first.mesh.bounds)
    assert np.allclose(third.mesh.bounds.sum(axis=0), 0.0)  # still centred on its box


def test_the_set_has_the_papers_five_and_ten_more() -> None:
    names = set(builtin_names())
    assert PAPER_FIVE <= names
    assert len(names - PAPER_FIVE) >= 10


@pytest.mark.parametrize("name", builtin_names())
def test_builtin_is_a_sound_solid_of_documented_size(objects: dict[str, MeshObject],
                                                     name: str) -> None:
    obj, spec = objects[name], BUILTIN_OBJECTS[name]
    assert obj.name == name and obj.source == f"builtin:{name}" and obj.unit == "m"
    assert obj.mesh.is_watertight and obj.is_solid and obj.volume > 0.0
    np.testing.assert_allclose(obj.mesh.extents * 1e3, spec.size_mm, rtol=0.01)
    np.testing.assert_allclose(obj.bounds[0] + obj.bounds[1], 0.0, atol=1e-12)  # bbox centre
    assert 0.0 < obj.mu <= 1.0 and obj.mu == spec.mu
    # ρ, the largest distance from the centre of mass to the surface: its farthest vertex, at
    # least half the largest extent and at most the farthest bounding-box corner
    rho, com = obj.characteristic_length, obj.center_of_mass
    assert rho == pytest.approx(np.linalg.norm(obj.mesh.vertices - com, axis=1).max(), rel=1e-9)
    corners = np.array(np.meshgrid(*obj.bounds.T)).reshape(3, -1).T
    assert 0.5 * obj.mesh.extents.max() <= rho <= np.linalg.norm(corners - com, axis=1).max()
    assert obj.explicit_parts is not None and obj.explicit_parts
    for part in obj.explicit_parts:
        if part.kind == "mesh":
            assert part.to_trimesh().is_convex


def test_builtins_are_deterministic() -> None:
    first, second = builtin_object("mug"), builtin_object("mug")
    assert first.sha256 == second.sha256
    assert first.collision_parts() == second.collision_parts()


def test_builtin_parts_need_no_decomposition(objects: dict[str, MeshObject],
                                            tmp_path: Path) -> None:
    for obj in objects.values():
        assert obj.collision_parts(cache_dir=tmp_path) == obj.explicit_parts
    assert list(tmp_path.iterdir()) == []


def test_simple_shapes_are_exact_primitives(objects: dict[str, MeshObject]) -> None:
    (can,) = objects["can"].collision_parts()
    assert can.kind == "cylinder" and can.size == pytest.approx((0.033, 0.061))
    (ball,) = objects["ball"].collision_parts()
    assert ball.kind == "sphere" and ball.size == pytest.approx((0.0335,))
    assert objects["ball"].characteristic_length == pytest.approx(0.0335, rel=1e-12)
    (box,) = objects["box"].collision_parts()
    assert box.kind == "box" and box.size == pytest.approx((0.075, 0.040, 0.030))
    assert objects["box"].characteristic_length == pytest.approx(math.hypot(0.075, 0.04, 0.03))
    (apple,) = objects["apple"].collision_parts()
    assert apple.kind == "ellipsoid"
    for part in (can, ball, box, apple):
        np.testing.assert_allclose(part.position, 0.0, atol=1e-15)


def test_can_and_glass_volumes_match_closed_forms(objects: dict[str, MeshObject]) -> None:
    # revolved/cylindrical meshes are inscribed 64-gons: area factor n/(2π)·sin(2π/n)
    can = POLYGON_FACTOR * math.pi * 0.033**2 * 0.122
    assert objects["can"].volume == pytest.approx(can, rel=1e-9)
    np.testing.assert_allclose(objects["can"].center_of_mass, 0.0, atol=1e-12)
    glass = POLYGON_FACTOR * (_frustum(0.032, 0.0375, 0.120) - _frustum(0.0304, 0.0355, 0.112))
    assert objects["glass"].volume == pytest.approx(glass, rel=1e-9)


@pytest.mark.parametrize("name", builtin_names())
def test_parts_contain_the_mesh(objects: dict[str, MeshObject], name: str) -> None:
    obj = objects[name]
    points = np.random.default_rng(7).uniform(obj.bounds[0], obj.bounds[1], (1500, 3))
    in_mesh = obj.contains(points)
    in_parts = _inside_any(obj.collision_parts(), points)
    assert in_mesh.sum() > 20
    assert not np.any(in_mesh & ~in_parts)  # tessellations are inscribed in the parts
    if name in REVOLVED:  # wall pieces overshoot only by their inner chords
        assert (in_parts & ~in_mesh).sum() < 0.10 * in_mesh.sum()


@pytest.mark.parametrize("name", ["glass", "cup", "bowl", "mug", "flask", "wine_glass"])
def test_vessels_are_hollow(objects: dict[str, MeshObject], name: str) -> None:
    obj = objects[name]
    top = obj.bounds[1, 2]
    cavity = np.array([[0.0, 0.0, top - 0.01], [0.0, 0.0, top - 0.03]])
    if name == "mug":
        cavity[:, 0] = _mug_body(obj)[0]
    assert not obj.contains(cavity).any()
    assert not _inside_any(obj.collision_parts(), cavity).any()


def _mug_body(obj: MeshObject) -> tuple[float, float]:
    """Axis x and radius of the mug body, from its base cylinder part."""
    (base,) = [p for p in obj.collision_parts() if p.kind == "cylinder"]
    return float(base.position[0]), base.size[0]


def _circle_xz(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares circle through points in the x-z plane: centre (x, z), radius."""
    x, z = points[:, 0], points[:, 2]
    a = np.column_stack([2 * x, 2 * z, np.ones_like(x)])
    (cx, cz, c), *_ = np.linalg.lstsq(a, x * x + z * z, rcond=None)
    return np.array([cx, cz]), float(math.sqrt(c + cx * cx + cz * cz))


def test_mug_handle_is_a_ring_around_a_free_hole(objects: dict[str, MeshObject]) -> None:
    mug = objects["mug"]
    capsules = [p for p in mug.collision_parts() if p.kind == "capsule"]
    assert len(capsules) >= 3
    ends = []
    for part in capsules:  # cap centres: position ± half_length along the part's axis
        w, x, y, z = part.quaternion
        axis = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
        ends += [part.position + s * part.size[1] * axis for s in (-1, 1)]
    centre, radius = _circle_xz(np.array(ends))
    tube = capsules[0].size[0]
    axis_x, body_r = _mug_body(mug)
    body_surface = axis_x + body_r
    inner_edge = centre[0] + radius * math.cos(math.pi / 12) - tube  # chord sag allowed
    gap = inner_edge - body_surface
    assert gap > 0.015  # a 15 mm finger fits between body and handle
    hole = np.array([0.5 * (body_surface + inner_edge), 0.0, centre[1]])
    # a finger of radius 0.4·gap pushed through the hole along y meets nothing
    angles = np.linspace(0.0, 2 * math.pi, 12, endpoint=False)
    disc = np.column_stack([np.cos(angles), np.zeros(12), np.sin(angles)]) * 0.4 * gap
    finger = np.vstack([hole + disc + [0.0, y, 0.0] for y in np.linspace(-0.06, 0.06, 9)]
                       + [hole])
    assert not mug.contains(finger).any()
    assert not _inside_any(mug.collision_parts(), finger).any()
    # ... and the hole is enclosed: body on one side, handle on the three others
    for direction in ([1, 0, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1]):
        ray = hole + np.outer(np.linspace(0.0, 0.05, 101), direction)
        assert mug.contains(ray).any(), direction
        assert _inside_any(mug.collision_parts(), ray).any(), direction


def test_unknown_name_lists_builtins_and_suggests() -> None:
    with pytest.raises(InputError, match=r"'wineglass'.*'apple'.*did you mean 'wine_glass'"):
        builtin_object("wineglass")
