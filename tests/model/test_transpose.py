"""Hand annotations, symmetries and transposed grasps."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from underact.analysis.actuation import TotalTension
from underact.analysis.equilibrium import analyze_grasps
from underact.exceptions import ModelError
from underact.model.annotations import HandAnnotations, make_symmetry
from underact.model.builtin_hands import load_hand
from underact.model.demo import demo_grasps
from underact.model.hand import Hand
from underact.model.pose import (
    Pose,
    matrix_to_quaternion,
    quaternion_multiply,
    quaternion_to_matrix,
)
from underact.model.transpose import body_map, symmetry_error, transpose_grasp


def test_pose_helpers_agree_with_mujoco() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        a, b = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 4)))
        matrix = np.zeros(9)
        mujoco.mju_quat2Mat(matrix, a)
        np.testing.assert_allclose(quaternion_to_matrix(a), matrix.reshape(3, 3), atol=1e-14)
        product = np.zeros(4)
        mujoco.mju_mulQuat(product, a, b)
        np.testing.assert_allclose(quaternion_multiply(a, b), product, atol=1e-14)
        back = matrix_to_quaternion(quaternion_to_matrix(a))
        np.testing.assert_allclose(back, a * np.sign(a[0]), atol=1e-12)


@pytest.mark.parametrize("name", ["two-finger", "planar-gripper"])
def test_built_in_hands_are_symmetric_under_their_declared_symmetry(name: str) -> None:
    hand = load_hand(name)
    symmetry = HandAnnotations.of(hand).symmetry
    assert symmetry is not None
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(0.0, 1.6, size=len(hand.joint_names))
        assert symmetry_error(hand, symmetry, q) < 1e-12
    identity = make_symmetry({}, [0.0, 0.0, 0.0, 1.0], hand)  # rotation without the swap
    assert symmetry_error(hand, identity, np.full(len(hand.joint_names), 0.5)) > 0.01


def _local(hand: Hand, q: np.ndarray, pose: Pose, body: str, point: np.ndarray) -> np.ndarray:
    """A world point in the frame of a body at posture q."""
    model = hand.mj_model
    data = mujoco.MjData(model)
    base = hand.body_id(hand.base_body)
    model.body_pos[base], model.body_quat[base] = pose.position, pose.quaternion
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    index = hand.body_id(body)
    return data.xmat[index].reshape(3, 3).T @ (point - data.xpos[index])


def test_transposed_contacts_sit_at_the_same_place_on_the_partner_link() -> None:
    hand = load_hand("planar-gripper")
    symmetry = HandAnnotations.of(hand).symmetry
    assert symmetry is not None
    for grasp in demo_grasps():
        image = transpose_grasp(grasp, hand, symmetry)
        q = hand.joint_vector(grasp.joint_values)
        q_image = hand.joint_vector(image.joint_values)
        for before, after in zip(grasp.contacts, image.contacts, strict=True):
            np.testing.assert_array_equal(after.point, before.point)
            np.testing.assert_array_equal(after.normal, before.normal)
            if before.body == hand.base_body:
                assert after.body == before.body
                continue
            np.testing.assert_allclose(
                _local(hand, q_image, image.base_pose, after.body, after.point),
                _local(hand, q, grasp.base_pose, before.body, before.point), atol=1e-12)


def test_a_symmetric_hand_balances_a_grasp_and_its_transpose_alike() -> None:
    hand = load_hand("planar-gripper")
    symmetry = HandAnnotations.of(hand).symmetry
    assert symmetry is not None
    grasps = demo_grasps()
    images = [transpose_grasp(g, hand, symmetry) for g in grasps]
    results = analyze_grasps(hand, [*grasps, *images], actuation=TotalTension(20.0))
    for original, image in zip(results[:len(grasps)], results[len(grasps):], strict=True):
        assert image.verdict == original.verdict
        assert image.objective == pytest.approx(original.objective, rel=1e-6, abs=1e-12,
                                                nan_ok=True)  # NaN for slip


def test_transposing_twice_gives_the_original_grasp_back() -> None:
    hand = load_hand("two-finger")
    symmetry = HandAnnotations.of(hand).symmetry
    assert symmetry is not None
    grasp = demo_grasps()[0]
    grasp = type(grasp)(id=grasp.id, joint_values={n: 0.1 * i for i, n in
                                                    enumerate(hand.joint_names)},
                        object=grasp.object, contacts=tuple(
                            type(c)(body="left_2", point=c.point, normal=c.normal, mu=c.mu)
                            for c in grasp.contacts), base_pose=grasp.base_pose)
    twice = transpose_grasp(transpose_grasp(grasp, hand, symmetry), hand, symmetry, suffix="")
    assert dict(twice.joint_values) == dict(grasp.joint_values)
    assert [c.body for c in twice.contacts] == [c.body for c in grasp.contacts]
    np.testing.assert_allclose(quaternion_to_matrix(twice.base_pose.quaternion),
                               quaternion_to_matrix(grasp.base_pose.quaternion), atol=1e-12)


def test_body_map_pairs_the_finger_links() -> None:
    hand = load_hand("two-finger")
    symmetry = HandAnnotations.of(hand).symmetry
    assert symmetry is not None
    mapping = body_map(hand, symmetry)
    assert mapping["palm"] == "palm"
    assert mapping["left_2"] == "right_2" and mapping["right_3"] == "left_3"


def _hand_with_custom(custom: str) -> Hand:
    return Hand.from_xml_string(f"""
<mujoco><compiler angle="radian"/><custom>{custom}</custom><worldbody><body name="palm">
  <geom type="sphere" size="0.01"/>
  <body name="a"><joint name="ja" type="hinge" range="0 1"/><geom type="sphere" size="0.01"/>
  </body>
  <body name="b"><joint name="jb" type="hinge" range="0 1"/><geom type="sphere" size="0.01"/>
  </body>
</body></worldbody></mujoco>""")


@pytest.mark.parametrize(("custom", "match"), [
    ('<text name="underact:closing" data="ja:2"/>', "needs \\+1 or -1"),
    ('<text name="underact:closing" data="jx:+1"/>', "unknown joint 'jx'"),
    ('<text name="underact:closing" data="ja"/>', "NAME:VALUE"),
    ('<numeric name="underact:approach" data="0 0 0"/>', "not all zero"),
    ('<numeric name="underact:approach" data="0 1"/>', "3 finite numbers"),
    ('<numeric name="underact:spread" data="0 0 1"/>', "perpendicular"),
    ('<text name="underact:symmetry:joints" data="ja:jb"/>', "rotation too"),
    ('<text name="underact:symmetry:joints" data="ja:jq"/>'
     '<numeric name="underact:symmetry:rotation" data="0 0 0 1"/>', "unknown joint 'jq'"),
])
def test_malformed_annotations_name_the_field(custom: str, match: str) -> None:
    with pytest.raises(ModelError, match=match):
        HandAnnotations.of(_hand_with_custom(custom))


def test_closing_signs_set_the_open_posture() -> None:
    annotations = HandAnnotations.of(
        _hand_with_custom('<text name="underact:closing" data="jb:-1"/>'))
    np.testing.assert_array_equal(annotations.closing_sign, [1.0, -1.0])
    np.testing.assert_array_equal(annotations.open_posture, [0.0, 1.0])
