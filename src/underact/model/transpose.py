"""Transposed grasps: the same contacts held by the hand's mirror-image configuration.

For a hand with a symmetry (:class:`~underact.model.annotations.Symmetry`: a rotation S of the
palm about its origin and a joint permutation π under which the hand maps onto itself), the
transpose of a grasp keeps every contact point, normal and μ in the world, rotates the base to
``R_world_palm · S`` and gives joint ``π(j)`` the value of joint ``j`` — the paper's 180° wrist
roll that swaps the fingers. Each contact moves to the body that now occupies its body's place:
the body of joint ``π(j)`` for the body of joint ``j``; joint-less bodies (the palm) stay.

The symmetry must be a proper rotation that maps each link's frame onto its partner's frame
(true for the built-in hands; :func:`symmetry_error` measures it for any hand).
"""

from __future__ import annotations

from collections.abc import Mapping

import mujoco
import numpy as np

from underact.exceptions import ModelError
from underact.model.annotations import Symmetry
from underact.model.grasp import Contact, Grasp
from underact.model.hand import Hand
from underact.model.pose import Pose, quaternion_multiply
from underact.typed import FloatArray

__all__ = ["body_map", "symmetry_error", "transpose_grasp"]


def body_map(hand: Hand, symmetry: Symmetry) -> dict[str, str]:
    """Body name → the body that takes its place in the transposed hand.

    Raises
    ------
    ModelError
        The joint map sends the joints of one body to joints of different bodies.
    """
    model = hand.mj_model
    joint_body = [hand.body_names[int(b) - 1] for b in model.jnt_bodyid]
    mapping = {name: name for name in hand.body_names}
    for joint, partner in symmetry.joint_map.items():
        body = joint_body[hand.joint_names.index(joint)]
        image = joint_body[hand.joint_names.index(partner)]
        if mapping[body] not in (body, image):
            raise ModelError(f"{hand.source}: symmetry sends the joints of body {body!r} to "
                             f"different bodies ({mapping[body]!r} and {image!r})")
        mapping[body] = image
    return mapping


def transpose_grasp(grasp: Grasp, hand: Hand, symmetry: Symmetry, *,
                    suffix: str = "_t", bodies: Mapping[str, str] | None = None) -> Grasp:
    """The transpose of ``grasp`` (module docstring), with id ``grasp.id + suffix``."""
    bodies = body_map(hand, symmetry) if bodies is None else bodies
    joints = {symmetry.joint_map[name]: value for name, value in grasp.joint_values.items()}
    pose = Pose(grasp.base_pose.position,
                quaternion_multiply(grasp.base_pose.quaternion, symmetry.rotation))
    contacts = tuple(Contact(body=bodies.get(c.body, c.body), point=c.point, normal=c.normal,
                             mu=c.mu, type=c.type, torsional_mu=c.torsional_mu)
                     for c in grasp.contacts)
    return Grasp(id=grasp.id + suffix, joint_values=joints, object=grasp.object,
                 contacts=contacts, base_pose=pose)


def symmetry_error(hand: Hand, symmetry: Symmetry, joint_values: FloatArray) -> float:
    """[m]: how far the transposed hand is from occupying the same space as the original.

    Poses the hand at ``joint_values`` (base at the identity) and at the transposed posture
    (base rotated by the symmetry). For every geom, its centre and the two ends of its local z
    axis scaled by its size are compared with the nearest geom of the same type and size on the
    image body; returns the largest distance (0 for an exact symmetry).
    """
    mapping = body_map(hand, symmetry)
    q = np.asarray(joint_values, dtype=float)
    permuted = np.zeros_like(q)
    for index, name in enumerate(hand.joint_names):
        permuted[hand.joint_names.index(symmetry.joint_map[name])] = q[index]
    original = _geom_markers(hand, q, Pose.identity())
    image = _geom_markers(hand, permuted, Pose(np.zeros(3), symmetry.rotation))
    model = hand.mj_model
    body_of = np.asarray(model.geom_bodyid)
    shape = np.column_stack((model.geom_type, model.geom_size))
    worst = 0.0
    for g in range(model.ngeom):
        body = hand.body_names[int(body_of[g]) - 1] if body_of[g] else None
        if body is None:
            continue
        partners = [h for h in range(model.ngeom) if body_of[h] == hand.body_id(mapping[body])
                    and np.allclose(shape[h], shape[g])]
        if not partners:
            return float("inf")
        worst = max(worst, min(_marker_distance(original[g], image[h]) for h in partners))
    return worst


def _marker_distance(a: FloatArray, b: FloatArray) -> float:
    """Distance of (3, 3) markers [centre, end+, end−], the two ends compared either way."""
    straight = np.linalg.norm(a - b, axis=1).max()
    flipped = np.linalg.norm(a - b[[0, 2, 1]], axis=1).max()
    return float(min(straight, flipped))


def _geom_markers(hand: Hand, q: FloatArray, pose: Pose) -> FloatArray:
    """(ngeom, 3, 3) [m], world: each geom's centre and centre ± size_z · its z axis."""
    model = hand.mj_model
    data = mujoco.MjData(model)
    base = hand.body_id(hand.base_body)
    saved = (model.body_pos[base].copy(), model.body_quat[base].copy())
    model.body_pos[base], model.body_quat[base] = pose.position, pose.quaternion
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    model.body_pos[base], model.body_quat[base] = saved
    centres = np.asarray(data.geom_xpos)
    z_axes = np.asarray(data.geom_xmat).reshape(-1, 3, 3)[:, :, 2]
    reach = z_axes * np.asarray(model.geom_size)[:, 1:2]
    return np.stack((centres, centres + reach, centres - reach), axis=1)
