"""Tendon moment arms and Jacobians: MuJoCo against closed forms and finite differences."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from tests.analysis.test_planar_closed_form import perpendicular_grasp, random_case
from tests.conftest import make_finger, make_hand

from underact import GivenTension, analyze_grasp
from underact.model.pose import Pose


def kinematics(hand, q, bodies=(), points=None, pose=None):
    points = np.zeros((0, 3)) if points is None else points
    return hand.compute_kinematics(np.asarray(q, dtype=float), base_pose=pose or Pose(),
                                   contact_bodies=list(bodies), contact_points=points,
                                   limit_tolerance=1e-9)


def test_fixed_tendon_has_constant_moment_arms(rng):
    finger = make_finger(3)
    hand = make_hand([finger])
    for _ in range(10):
        q = rng.uniform(-0.5, 1.5, 3)
        jd = kinematics(hand, q).tendon_jacobian
        np.testing.assert_allclose(jd, [-np.asarray(finger.moment_arms)], rtol=1e-12)


def test_spatial_routing_sites_give_the_routing_point_moment_arm(rng):
    """Sites at (∓s, −h) around a joint: the crossing segment is at distance
    s·sin(q/2) + h·cos(q/2) from the joint axis (symmetric chord of the bend), valid while the
    sites have not crossed, q < 2·atan(s/h)."""
    finger = make_finger(3, site_spacing=0.008)
    hand = make_hand([finger], tendon="spatial")
    h = np.asarray(finger.moment_arms)
    for _ in range(20):
        q = rng.uniform(-0.5, 0.95, 3) * 2 * np.arctan(0.008 / h)
        expected = -(0.008 * np.sin(q / 2) + h * np.cos(q / 2))
        np.testing.assert_allclose(kinematics(hand, q).tendon_jacobian[0], expected, rtol=1e-9)


def test_spatial_and_fixed_tendons_with_equal_arms_give_equal_forces(rng):
    """At a posture q, a fixed tendon with r_j = s sin(q_j/2) + h_j cos(q_j/2) is the same
    mechanism as the spatial route, so the analysis must return the same contact forces."""
    spacing, feasible = 0.012, 0
    for _ in range(40):
        fixed_finger, q, s = random_case(rng, 3)
        arms = np.asarray(fixed_finger.moment_arms)
        h = (arms - spacing * np.sin(q / 2)) / np.cos(q / 2)
        if np.any(h < 1e-3) or np.any(q >= 2 * np.arctan(spacing / h)):
            continue
        spatial_finger = make_finger(3, moment_arms=tuple(h), site_spacing=spacing)
        spatial = make_hand([spatial_finger], tendon="spatial")
        fixed = make_hand([fixed_finger])
        grasp = perpendicular_grasp(fixed_finger, q, s, 0.5)
        a = analyze_grasp(spatial, grasp, actuation=GivenTension({"f_flexor": 10.0}))
        b = analyze_grasp(fixed, grasp, actuation=GivenTension({"f_flexor": 10.0}))
        assert a.verdict is b.verdict
        if a.is_feasible:
            feasible += 1
            assert a.objective == pytest.approx(b.objective, rel=1e-6, abs=1e-12)
            np.testing.assert_allclose(a.normal_forces, b.normal_forces, rtol=1e-5, atol=1e-8)
    assert feasible >= 3


def test_tendon_jacobian_matches_finite_differences_of_length(rng):
    finger = make_finger(3)
    hand = make_hand([finger], tendon="spatial")
    model, data = hand.mj_model, mujoco.MjData(hand.mj_model)

    def length(q):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_tendon(model, data)
        return data.ten_length.copy()

    for _ in range(5):
        q = rng.uniform(0.1, 1.4, 3)
        step = 1e-6
        numeric = np.column_stack([(length(q + step * e) - length(q - step * e)) / (2 * step)
                                   for e in np.eye(3)])
        np.testing.assert_allclose(kinematics(hand, q).tendon_jacobian, numeric, atol=1e-8)


def test_contact_jacobian_matches_finite_differences_of_a_body_point(rng):
    """J(p) dq equals the motion of the point fixed on the body, found by re-posing with
    mj_integratePos and transporting the point with the body's pose."""
    finger = make_finger(3)
    hand = make_hand([finger])
    model, data = hand.mj_model, mujoco.MjData(hand.mj_model)
    pose = Pose(position=(0.1, -0.2, 0.3), quaternion=(np.cos(0.3), 0.0, np.sin(0.3), 0.0))
    body = hand.body_id("f_3")
    for _ in range(5):
        q = rng.uniform(0.1, 1.4, 3)
        kinematics(hand, q, pose=pose)  # poses the base in the shared model
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        point_world = data.xpos[body] + data.xmat[body].reshape(3, 3) @ np.array([0.01, 0, 0])
        kin = kinematics(hand, q, ["f_3"], point_world[None], pose)
        local = data.xmat[body].reshape(3, 3).T @ (point_world - data.xpos[body])
        dq = rng.normal(size=3)
        step = 1e-6
        moved = q.copy()
        mujoco.mj_integratePos(model, moved, dq, step)
        data.qpos[:] = moved
        mujoco.mj_kinematics(model, data)
        moved_point = data.xpos[body] + data.xmat[body].reshape(3, 3) @ local
        np.testing.assert_allclose(kin.contact_jacobians[0, :3] @ dq,
                                   (moved_point - point_world) / step, atol=1e-5)
        assert np.isclose(np.linalg.norm(kin.contact_jacobians[0, 3:] @ dq), abs(dq.sum()))


def test_base_pose_moves_the_hand():
    finger = make_finger(2)
    hand = make_hand([finger])
    pose = Pose(position=(1.0, 2.0, 3.0))
    q = np.zeros(2)
    at_origin = kinematics(hand, q, ["f_1"], np.array([[0.01, 0.0, 0.0]]))
    moved = kinematics(hand, q, ["f_1"], np.array([[1.01, 2.0, 3.0]]), pose)
    np.testing.assert_allclose(at_origin.contact_jacobians, moved.contact_jacobians, atol=1e-12)


def test_coactuation_distributes_one_actuator_over_tendons():
    left, right = make_finger(2, name="a"), make_finger(2, name="b", position=(0.05, 0, 0))
    hand = make_hand([left, right], coactuation=(0.5, 0.25))
    assert hand.actuator_names == ("hand",)
    np.testing.assert_allclose(hand.actuation.tendon_ratio, [[0.5], [0.25]])
    solo = make_hand([left, right])
    assert solo.actuator_names == ("a_flexor", "b_flexor")
    np.testing.assert_allclose(solo.actuation.tendon_ratio, np.eye(2))


def test_hands_pickle_from_string_and_from_file(tmp_path, monkeypatch):
    import pickle

    from underact.model.builtin import planar_hand_xml

    finger = make_finger(2)
    from_string = make_hand([finger])
    path = tmp_path / "hand.xml"
    path.write_text(planar_hand_xml([finger]))
    monkeypatch.chdir(tmp_path)
    from underact import Hand

    from_file = Hand.from_file("hand.xml")
    monkeypatch.chdir("/")
    for hand in (from_string, from_file):
        clone = pickle.loads(pickle.dumps(hand))
        assert clone.joint_names == hand.joint_names
        np.testing.assert_array_equal(clone.joint_stiffness, hand.joint_stiffness)
