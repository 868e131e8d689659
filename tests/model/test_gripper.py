"""The paper's gripper: the linear route model against MuJoCo's tendon moment arms; the build."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from underact.exceptions import ModelError
from underact.model.annotations import HandAnnotations
from underact.model.gripper import (
    GripperDesign,
    gripper_xml,
    route_matrix,
    route_validity_limit,
)
from underact.model.hand import Hand
from underact.model.pose import Pose
from underact.model.transpose import symmetry_error
from underact.warnings import ModelWarning


def _random_design(rng: np.random.Generator) -> GripperDesign:
    """Within the paper's bounds: |l| ≤ 5 mm, 3 ≤ r ≤ 10 mm, 15 ≤ d ≤ 22 mm."""
    offsets = rng.uniform(-0.005, 0.005, size=6)
    radius = rng.uniform(0.003, 0.010)
    high = min(math.pi / 2, *(route_validity_limit(float(v), radius) for v in offsets))
    return GripperDesign(route_offsets=tuple(offsets), joint_radius=radius,
                         link_length=rng.uniform(0.015, 0.022),
                         stiffness=tuple(rng.uniform(0.001, 0.002, size=6)),
                         joint_range=(0.0, high))


def _kinematics(hand: Hand, q: np.ndarray):  # noqa: ANN202
    return hand.compute_kinematics(q, base_pose=Pose(), contact_bodies=(),
                                   contact_points=np.zeros((0, 3)), limit_tolerance=0.0)


def test_the_linear_route_model_equals_mujocos_tendon_torques() -> None:
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(10):
        design = _random_design(rng)
        hand = Hand.from_xml_string(gripper_xml(design))
        ratio = hand.actuation.tendon_ratio[:, 0]  # both tendons, ratio 1
        for _ in range(12):
            q = rng.uniform(*design.joint_range, size=6)
            matrix, offset = route_matrix(q)
            model_torque = matrix @ design.parameters + offset  # per unit actuator force
            mujoco_torque = -hand.compute_kinematics(
                q, base_pose=Pose(), contact_bodies=(), contact_points=np.zeros((0, 3)),
                limit_tolerance=0.0).tendon_jacobian.T @ ratio
            np.testing.assert_allclose(model_torque, mujoco_torque, rtol=1e-9,
                                       atol=1e-9 * np.max(np.abs(mujoco_torque)))
            checked += 1
    assert checked >= 100


def test_joint_pitch_is_d_plus_2r_and_links_fill_the_rest() -> None:
    design = GripperDesign(joint_radius=0.007, link_length=0.018)
    hand = Hand.from_xml_string(gripper_xml(design))
    model = hand.mj_model
    data = mujoco.MjData(model)
    data.qpos[:] = [0.3, 0.5, 0.2, 0.1, 0.4, 0.6]
    mujoco.mj_kinematics(model, data)
    for finger in ("left", "right"):
        anchors = [data.xanchor[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT,
                                                  f"{finger}_j{j}")] for j in (1, 2, 3)]
        for a, b in zip(anchors, anchors[1:], strict=False):
            assert np.linalg.norm(b - a) == pytest.approx(0.018 + 2 * 0.007, abs=1e-12)
        box = model.geom_size[model.body_geomadr[hand.body_id(f"{finger}_1")]]
        assert 2 * box[0] == pytest.approx(0.018)  # the link is d long, r clear of each joint
    palm_face = -model.geom_size[model.body_geomadr[hand.body_id("palm")]][2]
    first = model.jnt_pos[0] + model.body_pos[hand.body_id("left_1")]
    assert palm_face - first[2] == pytest.approx(0.007)  # joint 0 is r below the palm face


def test_spring_torques_are_minus_k_theta() -> None:
    design = GripperDesign(stiffness=(0.001, 0.0012, 0.0014, 0.0016, 0.0018, 0.002))
    hand = Hand.from_xml_string(gripper_xml(design))
    q = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    np.testing.assert_allclose(_kinematics(hand, q).spring_torque,
                               -np.asarray(design.stiffness) * q)


def test_the_gripper_is_symmetric_and_declares_it() -> None:
    hand = Hand.from_xml_string(gripper_xml(GripperDesign.ad_hoc()))
    symmetry = HandAnnotations.of(hand).symmetry
    assert symmetry is not None
    rng = np.random.default_rng(2)
    for _ in range(10):
        assert symmetry_error(hand, symmetry, rng.uniform(0, 1.5, size=6)) < 1e-12


def test_a_route_invalid_within_the_joint_range_warns() -> None:
    design = GripperDesign(route_offsets=(0.005,) * 6, joint_radius=0.003)
    crossing = math.degrees(2 * math.atan(3 / 5))  # the sites cross at θ = 2·atan(r / l)
    with pytest.warns(ModelWarning, match=f"valid up to {crossing:.1f}°"):
        gripper_xml(design)
    assert route_validity_limit(-0.002, 0.003) == math.pi


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"route_offsets": (0.005,) * 5}, "6 finite"),
    ({"joint_radius": 0.0}, "joint_radius"),
    ({"link_length": -0.02}, "link_length"),
    ({"stiffness": (-0.001,) * 6}, "stiffness"),
    ({"joint_range": (1.0, 0.5)}, "joint_range"),
])
def test_bad_designs_are_model_errors(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ModelError, match=match):
        GripperDesign(**kwargs)  # type: ignore[arg-type]
