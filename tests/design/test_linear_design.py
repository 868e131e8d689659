"""Design files and the global QP for any fixed-tendon hand, checked against MuJoCo."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from underact.analysis.pools import PoolSettings, generate_pool
from underact.design.design_file import DesignParameter, DesignSpace, load_design
from underact.design.global_qp import solve_global_design
from underact.design.linear_design import (
    design_blocks,
    design_bounds,
    export_design,
    optimize_design,
)
from underact.exceptions import InputError
from underact.model.builtin_hands import two_finger_xml
from underact.model.hand import Hand
from underact.model.household import builtin_object
from underact.model.pose import Pose

DESIGN = """
[design]
tendon_force = 1.0

[[parameter]]
name = "arm1"
kind = "moment_arm"
entries = [["left_flexor", "left_j1"], ["right_flexor", "right_j1"]]
min = 0.004
max = 0.012

[[parameter]]
name = "arm3"
kind = "moment_arm"
entries = [["left_flexor", "left_j3"], ["right_flexor", "right_j3"]]
min = 0.002
max = 0.010

[[parameter]]
name = "k3"
kind = "stiffness"
joints = ["left_j3", "right_j3"]
min = 0.005
max = 0.05

[[equality]]
terms = { arm1 = 1.0, arm3 = -2.0 }
rhs = 0.0
"""


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201
    folder = tmp_path_factory.mktemp("design")
    hand_file = folder / "two_finger.xml"
    hand_file.write_text(two_finger_xml())
    design_file = folder / "design.toml"
    design_file.write_text(DESIGN)
    hand = Hand.from_file(hand_file)
    pool = generate_pool(hand, [builtin_object("can")],
                         settings=PoolSettings(spacing=0.03, epsilon_linf=False))
    return hand_file, hand, load_design(design_file), list(pool.grasps)


def test_blocks_reproduce_mujocos_torques_at_the_mjcf_design(setup) -> None:  # noqa: ANN001
    hand_file, hand, space, grasps = setup
    blocks = design_blocks(hand, grasps, space)
    p0 = np.array([0.010, 0.006])  # the built-in's pulley radii on j1 and j3
    k0 = np.array([0.01])
    ratio = hand.actuation.tendon_ratio[:, 0]
    for block, grasp in zip(blocks, grasps, strict=True):
        q = hand.joint_vector(grasp.joint_values)
        kin = hand.compute_kinematics(q, base_pose=Pose(), contact_bodies=(),
                                      contact_points=np.zeros((0, 3)), limit_tolerance=0.0)
        mujoco_torque = -kin.tendon_jacobian.T @ ratio + kin.spring_torque
        model = (block.route_matrix @ p0 + block.route_offset + block.spring_matrix @ k0
                 + block.fixed_torque)
        np.testing.assert_allclose(model, mujoco_torque, atol=1e-12)


def test_the_optimum_respects_the_file_and_exports_to_mjcf(setup, tmp_path: Path) -> None:  # noqa: ANN001
    hand_file, hand, space, grasps = setup
    bounds = design_bounds(space)
    result = solve_global_design(design_blocks(hand, grasps, space), bounds)
    arm1, arm3 = result.p
    assert 0.004 - 1e-9 <= arm1 <= 0.012 + 1e-9 and 0.002 - 1e-9 <= arm3 <= 0.010 + 1e-9
    assert arm1 == pytest.approx(2 * arm3, abs=1e-9)
    exported = tmp_path / "optimised.xml"
    exported.write_text(export_design(hand_file, space, result.p, result.k))
    optimised = Hand.from_file(exported)
    q = np.full(len(optimised.joint_names), 0.3)
    kin = optimised.compute_kinematics(q, base_pose=Pose(), contact_bodies=(),
                                       contact_points=np.zeros((0, 3)), limit_tolerance=0.0)
    arms = -kin.tendon_jacobian  # (tendon, joint): fixed tendon moment arms
    left = optimised.tendon_names.index("left_flexor")
    assert arms[left, optimised.joint_names.index("left_j1")] == pytest.approx(arm1)
    assert arms[left, optimised.joint_names.index("left_j3")] == pytest.approx(arm3)
    assert arms[left, optimised.joint_names.index("left_j2")] == pytest.approx(0.008)  # kept
    stiffness = optimised.mj_model.jnt_stiffness
    assert stiffness[optimised.joint_names.index("right_j3")] == pytest.approx(result.k[0])


def test_optimize_design_solves_at_the_files_tendon_force(setup) -> None:  # noqa: ANN001
    """The file's δ is used (a caller of solve_global_design must pass it; its default is 1 N)."""
    _, hand, space, grasps = setup
    strong = dataclasses.replace(space, tendon_force=5.0)
    blocks = design_blocks(hand, grasps, space)
    at_five = solve_global_design(blocks, design_bounds(space), tendon_force=5.0)
    at_one = solve_global_design(blocks, design_bounds(space), tendon_force=1.0)
    result = optimize_design(hand, grasps, strong)
    np.testing.assert_allclose(result.p, at_five.p, atol=1e-9)
    np.testing.assert_allclose(result.k, at_five.k, atol=1e-9)
    assert result.objective == pytest.approx(at_five.objective, rel=1e-6)
    assert abs(result.objective - at_one.objective) > 1e-3 * at_one.objective


@pytest.mark.parametrize(("text", "match"), [
    (DESIGN.replace('kind = "stiffness"', 'kind = "stifness"'), "kind"),
    (DESIGN.replace("min = 0.005", "mn = 0.005"), "did you mean 'min'"),
    (DESIGN.replace("max = 0.012", "max = 0.001"), "min 0.004 > max 0.001"),
    (DESIGN.replace("arm3 = -2.0", "arm4 = -2.0"), "unknown parameter 'arm4'"),
    ("[[parameter]]\nname = 1\n", "name"),
    ("this is = = not toml", "invalid TOML"),
    (DESIGN.replace('joints = ["left_j3", "right_j3"]', 'joints = ["left_j2", "right_j3"]')
     + '[[parameter]]\nname = "k2"\nkind = "stiffness"\njoints = ["left_j2"]\nmin = 0.001\n'
       'max = 0.01\n', r"parameter\[3\]: 'k2' and 'k3' both set the stiffness of joint 'left_j2'"),
    (DESIGN.replace('entries = [["left_flexor", "left_j3"], ["right_flexor", "right_j3"]]',
                    'entries = [["left_flexor", "left_j3"], ["right_flexor", "right_j1"]]'),
     "'arm3' and 'arm1' both set the moment arm of tendon 'right_flexor' on joint 'right_j1'"),
])
def test_bad_design_files_name_the_file_and_field(tmp_path: Path, text: str,
                                                  match: str) -> None:
    path = tmp_path / "design.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as info:
        load_design(path)
    assert str(path) in str(info.value)


def test_design_names_must_exist_in_the_hand(setup, tmp_path: Path) -> None:  # noqa: ANN001
    _, hand, _, grasps = setup
    path = tmp_path / "design.toml"
    path.write_text(DESIGN.replace('"left_j3"]', '"left_j9"]'))
    with pytest.raises(InputError, match="left_j9"):
        design_blocks(hand, grasps, load_design(path))
    path.write_text(DESIGN.replace('["left_flexor", "left_j1"]', '["palm_tendon", "left_j1"]'))
    with pytest.raises(InputError, match="not a fixed tendon"):
        design_blocks(hand, grasps, load_design(path))
    path.write_text(DESIGN.replace("terms = { arm1 = 1.0, arm3 = -2.0 }",
                                   "terms = { arm1 = 1.0, k3 = -2.0 }"))
    with pytest.raises(InputError, match="mixes"):
        design_blocks(hand, grasps, load_design(path))


def test_design_values_read_back_what_the_mjcf_was_built_with() -> None:
    from underact.design.linear_design import design_values, design_variant
    from underact.design.sweep_builtin import sdm_design_space
    from underact.model.sdm_hand import sdm_hand_xml

    space = sdm_design_space()
    built = Hand.from_xml_string(sdm_hand_xml(torque_ratio=0.4, stiffness_ratio=0.3))
    np.testing.assert_allclose(design_values(built, space), (0.4, 0.3), rtol=1e-12)
    default = Hand.from_xml_string(sdm_hand_xml())  # torque ratio 0.6, stiffness ratio 0.5
    varied = design_variant(default, space, [0.8, 0.7])
    np.testing.assert_allclose(design_values(varied, space), (0.8, 0.7), rtol=1e-12)
    narrow = DesignSpace(parameters=tuple(
        DesignParameter(name=p.name, kind=p.kind, entries=p.entries, low=0.9, high=1.0,
                        scale=p.scale) for p in space.parameters), equalities=(),
        tendon_force=1.0, source="narrow.toml")
    assert design_values(default, narrow) == (0.9, 0.9)  # 0.6 and 0.5 clipped to [0.9, 1]
    wrong = DesignSpace(parameters=(DesignParameter(
        name="arm", kind="moment_arm", entries=(("f1_flexor", "no_such_joint"),), low=0.1,
        high=1.0),), equalities=(), tendon_force=1.0, source="wrong.toml")
    with pytest.raises(InputError, match="wrong.toml: parameter 'arm'.*no_such_joint"):
        design_values(default, wrong)
