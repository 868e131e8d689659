"""Symmetry and invariance: mirror images, rigid motions, and the friction trend."""

from __future__ import annotations

import numpy as np
import pytest

from underact import (
    Contact,
    GivenTension,
    Grasp,
    GraspObject,
    Pose,
    TotalTension,
    Verdict,
    analyze_grasp,
    load_demo,
)
from underact.model.demo import _finger_contact, demo_fingers


def two_finger_grasp(q_left, q_right, mu, links=((0, 0.03), (1, 0.02))):
    left, right = demo_fingers()
    contacts = [_finger_contact(f, np.asarray(q), link, s, mu)
                for f, q in ((left, q_left), (right, q_right)) for link, s in links]
    joints = {**dict(zip(left.joint_names(), q_left, strict=True)),
              **dict(zip(right.joint_names(), q_right, strict=True))}
    return Grasp(id="g", joint_values=joints, contacts=tuple(contacts),
                 object=GraspObject(name="o", center_of_mass=(0.0, 0.0, -0.06), rho=0.05))


def test_symmetric_grasp_leaves_a_residual_along_the_symmetry_axis_that_shrinks_with_mu():
    hand, _ = load_demo()
    norms = []
    for mu in (0.0, 0.1, 0.2, 0.3, 0.5, 0.8, 1.2):
        result = analyze_grasp(hand, two_finger_grasp((0.3, 1.0), (0.3, 1.0), mu),
                               actuation=GivenTension({"hand": 5.0}))
        assert result.is_feasible
        scale = result.actuation_scale
        np.testing.assert_allclose(result.residual_force[:2], 0.0, atol=1e-7 * scale)
        np.testing.assert_allclose(result.residual_torque, 0.0, atol=1e-7 * scale * 0.05)
        norms.append(abs(result.residual_force[2]))
    assert all(b <= a + 1e-7 for a, b in zip(norms, norms[1:], strict=False)), norms
    assert norms[0] > 0.1 and norms[-1] < 1e-6 * 5.0, norms


def mirror_grasp(grasp: Grasp) -> Grasp:
    """Reflect x → −x, which swaps the left and right fingers of the demo gripper."""
    swap = {"left": "right", "right": "left"}

    def rename(name: str) -> str:
        side, _, rest = name.partition("_")
        return f"{swap[side]}_{rest}" if side in swap else name

    flip = np.array([-1.0, 1.0, 1.0])
    contacts = tuple(Contact(body=rename(c.body), point=c.point * flip, normal=c.normal * flip,
                             mu=c.mu) for c in grasp.contacts)
    return Grasp(id="mirror", joint_values={rename(k): v for k, v in grasp.joint_values.items()},
                 contacts=contacts,
                 object=GraspObject(name="o", center_of_mass=grasp.object.center_of_mass * flip,
                                    rho=grasp.object.rho))


@pytest.mark.parametrize("actuation", [GivenTension({"hand": 6.0}), TotalTension(6.0)],
                         ids=["given", "total"])
def test_mirrored_grasp_gives_mirrored_forces(actuation):
    hand, _ = load_demo()
    grasp = two_finger_grasp((0.3, 1.0), (0.45, 0.8), 0.6)
    a = analyze_grasp(hand, grasp, actuation=actuation)
    b = analyze_grasp(hand, mirror_grasp(grasp), actuation=actuation)
    assert a.verdict is b.verdict and a.is_feasible
    assert a.residual_norm == pytest.approx(b.residual_norm, rel=1e-6, abs=1e-9)
    np.testing.assert_allclose(b.residual_force, a.residual_force * [-1, 1, 1], atol=1e-7)
    # reflection is improper: the torque pseudo-vector maps as (τx, −τy, −τz)
    np.testing.assert_allclose(b.residual_torque, a.residual_torque * [1, -1, -1], atol=1e-8)


def rotation_quaternion(axis, angle):
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return np.concatenate(([np.cos(angle / 2)], np.sin(angle / 2) * axis))


def rotate(quaternion, v):
    w, x, y, z = quaternion
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return r @ np.asarray(v)


@pytest.mark.parametrize("grasp_index", [0, 1, 2])
def test_rigid_motion_of_the_whole_grasp_changes_nothing(grasp_index):
    hand, grasps = load_demo()
    grasp = grasps[grasp_index]
    quaternion = rotation_quaternion((0.3, -1.0, 0.5), 1.1)
    shift = np.array([0.4, -0.2, 1.3])

    def move(p):
        return rotate(quaternion, p) + shift

    moved = Grasp(
        id="moved", joint_values=grasp.joint_values, base_pose=Pose(shift, quaternion),
        contacts=tuple(Contact(body=c.body, point=move(c.point),
                               normal=rotate(quaternion, c.normal), mu=c.mu)
                       for c in grasp.contacts),
        object=GraspObject(name="o", center_of_mass=move(grasp.object.center_of_mass),
                           rho=grasp.object.rho))
    actuation = GivenTension({"hand": 20.0})
    a, b = analyze_grasp(hand, grasp, actuation=actuation), analyze_grasp(hand, moved,
                                                                          actuation=actuation)
    assert a.verdict is b.verdict
    if a.verdict is Verdict.SLIP:  # the moved grasp's slip is certified too
        assert b.compute_residuals().certificate <= 1.0
        return
    # the optimal residual is unique (a stable one is solver noise below the tolerance)
    assert b.residual_norm == pytest.approx(a.residual_norm, rel=1e-6, abs=1e-8)
    np.testing.assert_allclose(b.residual_force, rotate(quaternion, a.residual_force),
                               atol=1e-7)
    if a.verdict is Verdict.UNBALANCED and len(grasp.contacts) == 2:  # forces determined
        np.testing.assert_allclose(b.normal_forces, a.normal_forces, rtol=1e-5, atol=1e-8)


@pytest.mark.parametrize("upper", [1e2, 1e4, 1e7])
def test_a_loose_upper_tension_bound_does_not_change_the_verdict(upper: float) -> None:
    """Once the bound exceeds the tensions the solution applies, it is not active: the verdict
    and the residual must be those of no upper bound (before, F counted the bound, and 1e7 N
    called a 1.3 N residual at 5.6 N of tension stable)."""
    import underact

    hand, grasps = underact.load_demo()
    pinch = next(g for g in grasps if g.id == "fingertip_pinch")
    result = underact.analyze_grasp(hand, pinch,
                                    actuation=underact.TensionBounds(upper={"hand": upper}))
    reference = underact.analyze_grasp(hand, pinch, actuation=underact.TensionBounds())
    assert np.max(result.tendon_tensions) < 1e2  # the bound is slack in every case
    assert result.residual_norm == pytest.approx(reference.residual_norm, rel=1e-6)
    assert result.verdict is reference.verdict
    applied = float(np.sum(result.tendon_tensions))
    if result.residual_norm > 1e-3 * applied:  # far above 1e-6 × any F the tensions imply
        assert result.verdict is underact.Verdict.UNBALANCED
