"""Static grasp pictures: geometry helpers against closed forms, PNG sizes, atomic writes, CLI."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

import underact
from underact.analysis.actuation import GivenTension
from underact.analysis.closing import TendonMechanism, trace_closing
from underact.analysis.equilibrium import analyze_grasp
from underact.analysis.result import EquilibriumResult, Verdict
from underact.cli.render_cmd import EPILOG, object_parts_of, render
from underact.exceptions import InputError, ModelError, ProblemDefinitionError
from underact.model.builtin import finger_link_frames
from underact.model.collision import CollisionPart
from underact.model.demo import demo_fingers, demo_hand_xml
from underact.model.grasp import Grasp, GraspObject
from underact.model.grasp_file import load_grasps, save_grasps
from underact.model.hand import Hand
from underact.model.objects import get_object
from underact.model.pool import ObjectRef
from underact.model.pose import Pose, quaternion_to_matrix
from underact.model.scene import Scene
from underact.report.render import (
    ZERO_FORCE_REL,
    compute_cone_edges,
    compute_force_arrows,
    compute_hand_surfaces,
    plot_closing_snapshots,
    plot_pool_statistics,
    primitive_triangles,
    render_grasp,
)

LINK_RADIUS = 0.007  # [m] demo_fingers()


def png_size(path: Path) -> tuple[int, int]:
    header = path.read_bytes()[:24]
    assert header[:8] == b"\x89PNG\r\n\x1a\n" and header[12:16] == b"IHDR"
    width, height = struct.unpack(">II", header[16:24])
    return width, height


def assert_png(path: Path, size: tuple[int, int]) -> None:
    assert path.stat().st_size > 0
    assert png_size(path) == size
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no temporary left behind


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    axis = b - a
    t = np.clip((points - a) @ axis / (axis @ axis), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * axis), axis=1)


# ---------------------------------------------------------------------- geometry
@pytest.mark.parametrize("kind, size", [("box", (0.01, 0.02, 0.03)), ("sphere", (0.02,)),
                                        ("ellipsoid", (0.01, 0.02, 0.03)),
                                        ("cylinder", (0.01, 0.03)), ("capsule", (0.01, 0.03))])
def test_primitives_are_closed_forms_wound_outwards(kind: str, size: tuple[float, ...]) -> None:
    triangles = primitive_triangles(kind, size)
    vertices = triangles.reshape(-1, 3)
    if kind == "box":
        assert np.allclose(np.abs(vertices), size)
    elif kind == "sphere":
        assert np.allclose(np.linalg.norm(vertices, axis=1), size[0])
    elif kind == "ellipsoid":
        assert np.allclose(np.sum((vertices / size) ** 2, axis=1), 1.0)
    elif kind == "capsule":
        ends = np.array([[0, 0, -size[1]], [0, 0, size[1]]])
        assert np.allclose(segment_distance(vertices, *ends), size[0])
    else:
        radial = np.linalg.norm(vertices[:, :2], axis=1)
        assert np.all(np.isclose(radial, size[0]) | np.isclose(radial, 0.0))
        assert np.allclose(np.abs(vertices[:, 2]), size[1])
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    assert np.all(np.einsum("fk,fk->f", normals, triangles.mean(axis=1)) > 0)
    with pytest.raises(InputError, match="plane"):
        primitive_triangles("plane", (1.0,))


def test_hand_surfaces_follow_closed_form_kinematics(demo: tuple[Hand, list[Grasp]]) -> None:
    """Each phalanx capsule lies at the link radius from the closed-form link axis."""
    hand, grasps = demo
    grasp = grasps[0]
    q = hand.joint_vector(grasp.joint_values)
    surfaces = compute_hand_surfaces(hand, q, grasp.base_pose)
    for finger in demo_fingers():
        side = -1.0 if finger.name == "left" else 1.0
        values = [grasp.joint_values[name] for name in finger.joint_names()]
        origins, directions = finger_link_frames(finger, values)
        for link, length in enumerate(finger.link_lengths):
            ends = [origins[link], origins[link] + length * directions[link]]
            a, b = (np.array([finger.position[0] + side * e[1], 0.0, finger.position[2] - e[0]])
                    for e in ends)
            matches = [s for s in surfaces if np.allclose(
                segment_distance(s.triangles.reshape(-1, 3), a, b), LINK_RADIUS, atol=1e-9)]
            assert len(matches) == 1, (finger.name, link)


def test_base_pose_moves_everything_and_is_restored(demo: tuple[Hand, list[Grasp]]) -> None:
    hand, grasps = demo
    q = hand.joint_vector(grasps[1].joint_values)
    before = np.array(hand.mj_model.body_pos), np.array(hand.mj_model.body_quat)
    shift = np.array([0.1, -0.2, 0.3])
    still = compute_hand_surfaces(hand, q, Pose.identity())
    moved = compute_hand_surfaces(hand, q, Pose(shift, np.array([1.0, 0.0, 0.0, 0.0])))
    assert len(still) == len(moved) == hand.mj_model.ngeom
    for a, b in zip(still, moved, strict=True):
        assert np.allclose(b.triangles, a.triangles + shift)
    assert np.array_equal(hand.mj_model.body_pos, before[0])
    assert np.array_equal(hand.mj_model.body_quat, before[1])
    with pytest.raises(ModelError, match="shape"):
        compute_hand_surfaces(hand, q[:-1], Pose.identity())


def test_cone_edges_open_by_mu(demo: tuple[Hand, list[Grasp]]) -> None:
    grasp = demo[1][0]
    length = 0.01
    tips = compute_cone_edges(grasp, length=length, num_edges=6)
    assert tips.shape == (len(grasp.contacts), 6, 3)
    edges = (tips - grasp.contact_points[:, None]) / length  # n + μ t_k
    normal_part = np.einsum("kmi,ki->km", edges, grasp.contact_normals)
    tangential = edges - normal_part[..., None] * grasp.contact_normals[:, None]
    assert np.allclose(normal_part, 1.0)
    assert np.allclose(np.linalg.norm(tangential, axis=2), grasp.contact_mu[:, None])


def test_force_arrows_match_the_result(demo: tuple[Hand, list[Grasp]],
                                       results: list[EquilibriumResult]) -> None:
    for grasp, result in zip(demo[1], results, strict=True):
        arrows = compute_force_arrows(grasp, result)
        norms = np.linalg.norm(result.contact_forces, axis=1)
        nonzero = np.flatnonzero(np.isfinite(norms)
                                 & (norms > ZERO_FORCE_REL * result.actuation_scale))
        assert np.array_equal(arrows.contact_index, nonzero)
        assert np.array_equal(arrows.tails, grasp.contact_points[nonzero])
        assert np.allclose(arrows.tips,
                           arrows.tails + arrows.scale * result.contact_forces[nonzero])
        if result.verdict is Verdict.SLIP:  # no legal forces: nothing to draw
            assert arrows.tails.shape == (0, 3) and arrows.scale == 0.0
            continue
        assert len(nonzero) > 0
        longest = max(norms[nonzero].max(), np.linalg.norm(result.residual_force)
                      if len(arrows.residual_tails) else 0.0)
        assert arrows.scale == pytest.approx(grasp.object.rho / longest)
        if result.verdict is Verdict.UNBALANCED:
            assert np.array_equal(arrows.residual_tails, grasp.object.center_of_mass[None])
            assert np.allclose(arrows.residual_tips, grasp.object.center_of_mass
                               + arrows.scale * result.residual_force)
    given = compute_force_arrows(demo[1][0], results[0], force_scale=0.002)
    assert np.allclose(given.tips - given.tails,
                       0.002 * results[0].contact_forces[given.contact_index])
    with pytest.raises(ProblemDefinitionError, match="force_scale"):
        compute_force_arrows(demo[1][0], results[0], force_scale=-1.0)
    with pytest.raises(ProblemDefinitionError, match="contacts"):
        compute_force_arrows(demo[1][1], results[0])


# ---------------------------------------------------------------------- figures
def test_render_grasp_geometry_only(tmp_path: Path, demo: tuple[Hand, list[Grasp]]) -> None:
    path = tmp_path / "g.png"
    render_grasp(demo[0], demo[1][0], path)
    assert_png(path, (960, 720))


@pytest.mark.parametrize("index", [0, 1, 2], ids=["stable", "unbalanced", "slip"])
def test_render_grasp_with_forces_and_object(tmp_path: Path, demo: tuple[Hand, list[Grasp]],
                                             results: list[EquilibriumResult],
                                             index: int) -> None:
    grasp = demo[1][index]
    parts = [CollisionPart(kind="sphere", size=(0.8 * grasp.object.rho,),
                           position=grasp.object.center_of_mass)]
    path = tmp_path / "forces.png"
    render_grasp(demo[0], grasp, path, result=results[index], object_parts=parts,
                 size=(640, 480), title="test")
    assert_png(path, (640, 480))


def test_render_grasp_rejects_bad_output(tmp_path: Path, demo: tuple[Hand, list[Grasp]]) -> None:
    with pytest.raises(InputError, match="size"):
        render_grasp(demo[0], demo[1][0], tmp_path / "a.png", size=(10, 720))
    with pytest.raises(InputError, match="does not exist"):
        render_grasp(demo[0], demo[1][0], tmp_path / "missing" / "a.png")
    with pytest.raises(ProblemDefinitionError, match="contacts"):
        render_grasp(demo[0], demo[1][1], tmp_path / "a.png",
                     result=analyze_grasp(demo[0], demo[1][0], actuation=GivenTension(
                         {"hand": 1.0}), backend="nnls"))
    assert list(tmp_path.iterdir()) == []


def test_closing_snapshots(tmp_path: Path, demo: tuple[Hand, list[Grasp]]) -> None:
    hand = demo[0]
    parts = [CollisionPart(kind="cylinder", size=(0.018, 0.03), position=np.array([0, 0, -0.04]),
                           quaternion=np.array([np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0]))]
    trace = trace_closing(Scene(hand, parts, object_name="cylinder"), Pose.identity(),
                          TendonMechanism(hand))
    assert trace.events  # the fingers touch the cylinder on the way
    path = tmp_path / "closing.png"
    plot_closing_snapshots(hand, parts, trace, path)
    panels = len(trace.events) + 1
    assert_png(path, (320 * min(panels, 5), 320 * -(-panels // 5)))


def test_pool_statistics(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    path = tmp_path / "pool.png"
    plot_pool_statistics(rng.gamma(2.0, 0.05, 150), rng.integers(2, 7, 150), path, title="pool")
    assert_png(path, (1200, 480))
    plot_pool_statistics([], [], path, title="empty pool")
    assert_png(path, (1200, 480))
    with pytest.raises(InputError, match="epsilons"):
        plot_pool_statistics([0.1, -0.2], [3, 3], path, title="bad")
    with pytest.raises(InputError, match="contacts_per_grasp"):
        plot_pool_statistics([0.1], [2.5], path, title="bad")


# ---------------------------------------------------------------------- objects and CLI
def test_object_parts_from_pool_names_and_mesh_files(tmp_path: Path,
                                                     demo: tuple[Hand, list[Grasp]]) -> None:
    import trimesh

    grasp = demo[1][0]
    mug = Grasp(id="on_mug", joint_values=grasp.joint_values, contacts=grasp.contacts,
                object=GraspObject(name="mug", center_of_mass=np.zeros(3), rho=0.05))
    turn = np.array([np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)])  # 90° about z
    pose = Pose(np.array([0.0, 0.0, 0.1]), turn)
    reference = ObjectRef(name="mug", source="builtin:mug", sha256="0" * 64, unit="m", pose=pose,
                          center_of_mass=np.zeros(3), rho=0.05, mu=0.5)
    pool = tmp_path / "pool.json"
    save_grasps(pool, [mug], objects={"mug": reference})
    parts = object_parts_of(load_grasps(pool), mug)
    expected = get_object("mug").collision_parts()
    assert parts is not None and len(parts) == len(expected)
    kinds = {p.kind for p in expected}
    assert "mesh" in kinds and len(kinds) > 1  # both branches of the pose transform
    for part, original in zip(parts, expected, strict=True):
        assert part.kind == original.kind
        if part.kind == "mesh":
            assert np.allclose(part.vertices, original.vertices @ pose.rotation.T + pose.position)
        else:
            assert np.allclose(part.position, pose.rotation @ original.position + pose.position)
            assert np.allclose(quaternion_to_matrix(part.quaternion),
                               pose.rotation @ quaternion_to_matrix(original.quaternion))
    mesh_path = tmp_path / "box.stl"
    trimesh.creation.box(extents=(0.04, 0.05, 0.06)).export(mesh_path)
    on_mesh = Grasp(id="on_mesh", joint_values=grasp.joint_values, contacts=grasp.contacts,
                    object=GraspObject(name=str(mesh_path), center_of_mass=np.zeros(3), rho=0.05))
    mesh_parts = object_parts_of(load_grasps(pool), on_mesh)
    assert mesh_parts is not None and mesh_parts[0].kind == "mesh"
    assert np.allclose(np.ptp(mesh_parts[0].vertices, axis=0), (0.04, 0.05, 0.06))
    assert object_parts_of(load_grasps(pool), grasp) is None  # demo objects: no geometry


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("demo")
    hand_path, grasps_path = folder / "gripper.xml", folder / "grasps.json"
    hand_path.write_text(demo_hand_xml(), encoding="utf-8")
    save_grasps(grasps_path, underact.load_demo()[1], hand_path=hand_path.name)
    return hand_path, grasps_path


def invoke(*args: object) -> tuple[int, str]:
    app = typer.Typer()
    app.command("render", epilog=EPILOG)(render)
    app.command("unused")(lambda: None)  # two commands: "render" stays a subcommand
    result = CliRunner().invoke(app, ["render", *(str(a) for a in args)])
    return result.exit_code, result.stderr


@pytest.mark.parametrize("actuation", [(), ("--tendon-force", "hand=20"),
                                       ("--total-tension", "20")],
                         ids=["geometry", "given", "total"])
def test_cli_renders_the_demo(tmp_path: Path, files: tuple[Path, Path],
                              actuation: tuple[str, ...]) -> None:
    out = tmp_path / "pinch.png"
    code, stderr = invoke(*files, "--grasp", "fingertip_pinch", "--out", out, "--width", 480,
                          "--height", 360, "--backend", "nnls", *actuation)
    assert code == 0, stderr
    assert_png(out, (480, 360))
    assert ("geometry only" in stderr) == (not actuation)


def test_cli_default_output_name(tmp_path: Path, files: tuple[Path, Path],
                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, stderr = invoke(*files, "--grasp", "envelope_palm", "--width", 200, "--height", 200)
    assert code == 0, stderr
    assert_png(tmp_path / "envelope_palm.png", (200, 200))


def test_cli_rejects_an_unknown_grasp(tmp_path: Path, files: tuple[Path, Path]) -> None:
    code, stderr = invoke(*files, "--grasp", "fingertip_pinc", "--out", tmp_path / "x.png")
    assert code == 1
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1
    assert "InputError" in stderr and "'envelope_palm'" in stderr
    assert "did you mean 'fingertip_pinch'?" in stderr
    assert list(tmp_path.iterdir()) == []


def test_a_picture_name_must_end_in_png(tmp_path: Path) -> None:
    """PNG bytes went into a .jpg before."""
    from underact.report.render import render_grasp

    hand, grasps = underact.load_demo()
    with pytest.raises(underact.InputError, match="ending in .png"):
        render_grasp(hand, grasps[0], tmp_path / "grasp.jpg")
    assert list(tmp_path.iterdir()) == []
