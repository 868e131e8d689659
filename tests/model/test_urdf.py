"""URDF hands: the root link is the base, meshes are found, the kinematics are the URDF's.

The finger below is a planar two-link chain about the x axis, so its contact Jacobian has a
closed form: column j is ``axis × (p − o_j)``, with ``o_j`` joint j's origin and p the point, both
worked out in the test from the URDF's numbers.
"""

from __future__ import annotations

import pickle
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

from underact.cli.main import app
from underact.exceptions import ModelError
from underact.model.collision import CollisionPart
from underact.model.hand import Hand
from underact.model.pose import Pose
from underact.model.scene import Scene

BASE_HEIGHT, PROXIMAL, DISTAL = 0.005, 0.05, 0.03  # [m]: palm → j1, j1 → j2, link 2's length
INERTIAL = ('<inertial><mass value="0.05"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" '
            'ixz="0" iyz="0"/></inertial>')


def _finger_urdf(distal_geometry: str = f'<cylinder radius="0.008" length="{DISTAL}"/>') -> str:
    return f"""<robot name="finger">
  <link name="palm"><collision><geometry><box size="0.04 0.04 0.01"/></geometry></collision>
    {INERTIAL}</link>
  <link name="proximal"><collision><origin xyz="0 0 {PROXIMAL / 2}"/>
    <geometry><cylinder radius="0.008" length="{PROXIMAL}"/></geometry></collision>{INERTIAL}
  </link>
  <link name="distal"><collision><origin xyz="0 0 {DISTAL / 2}"/>
    <geometry>{distal_geometry}</geometry></collision>{INERTIAL}</link>
  <joint name="j1" type="revolute"><parent link="palm"/><child link="proximal"/>
    <origin xyz="0 0 {BASE_HEIGHT}"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="proximal"/><child link="distal"/>
    <origin xyz="0 0 {PROXIMAL}"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1.2" effort="1" velocity="1"/></joint>
</robot>
"""


def _rotation_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def test_the_root_link_is_the_base_and_the_kinematics_are_the_urdfs(tmp_path: Path) -> None:
    path = tmp_path / "finger.urdf"
    path.write_text(_finger_urdf(), encoding="utf-8")
    hand = Hand.from_file(path)
    assert hand.base_body == "palm"  # MuJoCo's URDF default would fuse it into the world
    assert hand.joint_names == ("j1", "j2")
    np.testing.assert_allclose(hand.joint_ranges, [[0.0, 1.5], [0.0, 1.2]])
    assert hand.actuator_names == () and not hand.joint_stiffness.any()  # URDF has neither
    q = np.array([0.7, 0.4])
    o1 = np.array([0.0, 0.0, BASE_HEIGHT])
    o2 = o1 + _rotation_x(q[0]) @ [0.0, 0.0, PROXIMAL]
    point = o2 + _rotation_x(q[0] + q[1]) @ [0.0, 0.0, 0.8 * DISTAL]
    kinematics = hand.compute_kinematics(q, base_pose=Pose.identity(), contact_bodies=["distal"],
                                         contact_points=point[None], limit_tolerance=1e-9)
    axis = np.array([1.0, 0.0, 0.0])
    expected = np.column_stack([np.cross(axis, point - o1), np.cross(axis, point - o2)])
    np.testing.assert_allclose(kinematics.contact_jacobians[0][:3], expected, atol=1e-12)
    again = pickle.loads(pickle.dumps(hand))  # how a worker process gets it
    assert (again.joint_names, again.base_body, again.fingerprint) == (
        hand.joint_names, "palm", hand.fingerprint)
    # a 2 cm cube beside the straight finger, its near face at y = 2 cm, level with the distal
    # link: 2 cm − the 8 mm radius from the distal cylinder; from the proximal one, whose top
    # rim (z = 5.5 cm) is 5 mm below the cube's bottom edge, the diagonal to that edge
    middle = BASE_HEIGHT + PROXIMAL + DISTAL / 2
    scene = Scene(hand, [CollisionPart(kind="box", size=(0.01, 0.01, 0.01),
                                       position=(0.0, 0.03, middle))],
                  object_name="box", margin=0.05)
    scene.place(Pose.identity(), np.zeros(2))
    distances = scene.body_distances()
    gaps = {name: distances[scene.body_names.index(name)] for name in ("proximal", "distal")}
    below = middle - 0.01 - (BASE_HEIGHT + PROXIMAL)
    assert gaps["distal"] == pytest.approx(0.02 - 0.008, abs=1e-6)
    assert gaps["proximal"] == pytest.approx(np.hypot(0.02 - 0.008, below), abs=1e-6)


def _with_mesh(folder: Path, filename: str) -> Path:
    path = folder / "finger.urdf"
    path.write_text(_finger_urdf(f'<mesh filename="{filename}"/>'), encoding="utf-8")
    return path


def _mesh(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box((0.016, 0.016, DISTAL)).export(path)
    return path


def test_package_and_relative_mesh_names_are_found(
        tmp_path: Path, tmp_path_factory: pytest.TempPathFactory,
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    package = tmp_path / "my_hand"
    _mesh(package / "meshes" / "distal.stl")
    urdf_folder = package / "urdf"
    urdf_folder.mkdir()
    assert Hand.from_file(_with_mesh(urdf_folder, "package://my_hand/meshes/distal.stl")
                          ).joint_names == ("j1", "j2")
    assert Hand.from_file(_with_mesh(urdf_folder, "../meshes/distal.stl")).base_body == "palm"
    elsewhere = tmp_path_factory.mktemp("elsewhere")  # no folder above it holds my_hand
    urdf = _with_mesh(elsewhere, "package://my_hand/meshes/distal.stl")
    with pytest.raises(ModelError, match=r"finger\.urdf.*'package://my_hand/meshes/distal\.stl'"
                                         r".*'my_hand'.*ROS_PACKAGE_PATH"):
        Hand.from_file(urdf)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path))
    assert Hand.from_file(urdf).base_body == "palm"
    with pytest.raises(ModelError, match=r"finger\.urdf: mesh 'gone\.stl' not found"):
        Hand.from_file(_with_mesh(elsewhere, "gone.stl"))


def test_the_mjcf_of_a_urdf_takes_the_documented_tendons(tmp_path: Path) -> None:
    urdf = tmp_path / "finger.urdf"
    urdf.write_text(_finger_urdf(), encoding="utf-8")
    out = tmp_path / "finger.xml"
    result = CliRunner().invoke(app, ["hand", str(urdf), "--mjcf", str(out)])
    assert result.exit_code == 0, (result.stdout, result.stderr)
    assert "URDF cannot declare them" in result.stderr and "--mjcf" in result.stderr
    assert Hand.from_file(out).joint_names == ("j1", "j2")
    docs = (Path(__file__).resolve().parents[2] / "docs" / "conventions.md").read_text(
        encoding="utf-8")
    snippet = re.search(r"## URDF hands.*?```xml\n(.*?)```", docs, re.S)
    assert snippet is not None
    lines = snippet.group(1).replace("left_j", "j1").replace("right_j", "j2").splitlines()
    default, additions = lines[0], "\n".join(lines[1:])
    text = out.read_text(encoding="utf-8")
    text = text.replace('<compiler angle="radian"/>', f'<compiler angle="radian"/>\n{default}')
    out.write_text(text.replace("</mujoco>", f"{additions}\n</mujoco>"), encoding="utf-8")
    hand = Hand.from_file(out)
    assert hand.actuator_names == ("hand",)
    np.testing.assert_allclose(hand.joint_stiffness, [0.05, 0.05])
    kinematics = hand.compute_kinematics(np.zeros(2), base_pose=Pose.identity(),
                                         contact_bodies=[], contact_points=np.zeros((0, 3)),
                                         limit_tolerance=1e-9)
    np.testing.assert_allclose(kinematics.tendon_jacobian, [[-0.01, 0.01]])  # L = Σ c_j q_j
    edited = out.read_bytes()  # writing the MJCF again would lose those additions: refused
    again = CliRunner().invoke(app, ["hand", str(urdf), "--mjcf", str(out)])
    assert again.exit_code == 1 and "--mjcf" in again.stderr and "exists" in again.stderr
    assert out.read_bytes() == edited and again.stdout == ""


def test_the_mjcf_of_a_urdf_is_rewritten_when_unchanged(tmp_path: Path) -> None:
    urdf = tmp_path / "finger.urdf"
    urdf.write_text(_finger_urdf(), encoding="utf-8")
    out = tmp_path / "finger.xml"
    for _ in range(2):  # the same file again: a rerun is fine
        result = CliRunner().invoke(app, ["hand", str(urdf), "--mjcf", str(out)])
        assert result.exit_code == 0, (result.stdout, result.stderr)
    folder = CliRunner().invoke(app, ["hand", str(urdf), "--mjcf", str(tmp_path)])
    assert folder.exit_code == 1
    assert folder.stderr.startswith(f"error: InputError: --mjcf {tmp_path}")


def test_a_negative_joint_stiffness_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "finger.xml"
    urdf = tmp_path / "finger.urdf"
    urdf.write_text(_finger_urdf(), encoding="utf-8")
    text = Hand.from_file(urdf).make_spec().to_xml()
    path.write_text(text.replace('<joint name="j2"', '<joint name="j2" stiffness="-0.01"'),
                    encoding="utf-8")
    with pytest.raises(ModelError, match=r"finger\.xml: joint stiffness must be ≥ 0.*\['j2'\]"):
        Hand.from_file(path)


def test_contact_clearance_is_the_distance_past_the_links_bounding_sphere(tmp_path: Path) -> None:
    path = tmp_path / "finger.urdf"
    path.write_text(_finger_urdf(), encoding="utf-8")
    hand = Hand.from_file(path)
    q = np.array([0.7, 0.4])
    o2 = np.array([0.0, 0.0, BASE_HEIGHT]) + _rotation_x(q[0]) @ [0.0, 0.0, PROXIMAL]
    centre = o2 + _rotation_x(q[0] + q[1]) @ [0.0, 0.0, DISTAL / 2]  # the distal cylinder's
    radius = np.hypot(0.008, DISTAL / 2)  # its bounding sphere: radius and half-length
    on_surface = centre + _rotation_x(q[0] + q[1]) @ [0.0, 0.008, 0.0]
    away = centre + np.array([0.1, 0.0, 0.0])  # along the joint axis, beyond the proximal link
    clearances = hand.contact_clearances(q, base_pose=Pose.identity(),
                                         contact_bodies=["distal", "distal"],
                                         contact_points=np.array([on_surface, away]))
    np.testing.assert_allclose(clearances, [0.0, 0.1 - radius], atol=1e-12)
