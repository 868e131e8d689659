"""The built-in example: a planar two-finger tendon gripper and a few grasps on fixed objects.

The gripper (``planar_gripper``): a palm and two mirrored fingers of two phalanges (45 and 35 mm),
pulley moment arms 10 and 6 mm, joint springs 0.01 N·m/rad with rest at 0 rad, joint limits
0–1.6 rad, one actuator ``hand`` pulling both flexor tendons through a differential pulley
(each tendon carries half the actuator force). Fingers point along world −z from the palm and
close towards the world x = 0 plane; everything lies in the x–z plane.

The grasps are built from the closed-form planar kinematics (no MuJoCo), so their contact points
lie exactly on the link centre lines with normals perpendicular to the links, pointing into the
object; see :func:`demo_grasps`.
"""

from __future__ import annotations

import numpy as np

from underact.model.builtin import FingerSpec, finger_link_frames, planar_hand_xml
from underact.model.grasp import Contact, Grasp, GraspObject
from underact.typed import FloatArray

__all__ = ["DEMO_TENSION_N", "demo_fingers", "demo_grasps", "demo_hand_xml"]

DEMO_TENSION_N = 20.0
"""Actuator force [N] the demo analyses its grasps with."""

_HALF_SPAN = 0.03  # [m] finger bases at x = ±30 mm


def demo_fingers() -> tuple[FingerSpec, FingerSpec]:
    """The two fingers: ``left`` at x = −30 mm closing towards +x, ``right`` mirrored."""
    common = {"link_lengths": (0.045, 0.035), "moment_arms": (0.010, 0.006),
              "stiffness": (0.01, 0.01), "joint_range": (0.0, 1.6), "link_radius": 0.007}
    left = FingerSpec(name="left", position=(-_HALF_SPAN, 0.0, -0.005),
                      xyaxes=(0, 0, -1, 0, -1, 0), **common)  # type: ignore[arg-type]
    right = FingerSpec(name="right", position=(_HALF_SPAN, 0.0, -0.005),
                       xyaxes=(0, 0, -1, 0, 1, 0), **common)  # type: ignore[arg-type]
    return left, right


def demo_hand_xml() -> str:
    """MJCF of the demo gripper."""
    left, right = demo_fingers()
    pairs = list(zip(left.joint_names(), right.joint_names(), strict=True))
    return planar_hand_xml((left, right), tendon="fixed", coactuation=(0.5, 0.5),
                           model_name="planar_gripper",
                           symmetry=(pairs, (0.0, 0.0, 0.0, 1.0)))  # 180° about the palm z


def _finger_contact(finger: FingerSpec, q: FloatArray, link: int, distance: float,
                    mu: float) -> Contact:
    """Contact on ``link`` at ``distance`` [m] from its joint, palmar normal, world frame."""
    origins, directions = finger_link_frames(finger, q)
    local = origins[link] + distance * directions[link]  # (x, z) in the finger frame
    normal_local = np.array([directions[link, 1], -directions[link, 0]])  # palmar side
    side = -1.0 if finger.name == "left" else 1.0
    # finger frame x -> world −z, finger frame z -> world (side)·x (left: −z_l -> +x)
    point = np.array([finger.position[0] + side * local[1], 0.0,
                      finger.position[2] - local[0]])
    normal = np.array([side * normal_local[1], 0.0, -normal_local[0]])
    return Contact(body=f"{finger.name}_{link + 1}", point=point, normal=normal, mu=mu)


def demo_grasps() -> list[Grasp]:
    """The demo grasps, one per verdict at the demo tension.

    An enveloping grasp with a palm contact (stable), a fingertip pinch (unbalanced) and a
    proximal-only grasp whose distal joints keep closing (slip).
    """
    left, right = demo_fingers()
    grasps = []
    for grasp_id, q, links, mu, palm in (
        ("envelope_palm", (0.9, 0.9), ((0, 0.030), (1, 0.020)), 0.5, True),
        ("fingertip_pinch", (0.3, 1.1), ((1, 0.030),), 0.5, False),
        ("proximal_only", (0.5, 0.5), ((0, 0.035),), 0.3, False),
    ):
        q_vec = np.array(q)
        contacts = [_finger_contact(f, q_vec, link, s, mu) for f in (left, right)
                    for link, s in links]
        if palm:
            contacts.append(Contact(body="palm", point=np.array([0.0, 0.0, -0.005]),
                                    normal=np.array([0.0, 0.0, -1.0]), mu=mu))
        points = np.array([c.point for c in contacts])
        center = np.array([0.0, 0.0, points[:, 2].mean()])
        rho = float(np.max(np.linalg.norm(points - center, axis=1)))
        joints = {name: value for f in (left, right)
                  for name, value in zip(f.joint_names(), q, strict=True)}
        grasps.append(Grasp(id=grasp_id, joint_values=joints, contacts=tuple(contacts),
                            object=GraspObject(name=f"{grasp_id}_object", center_of_mass=center,
                                               rho=rho)))
    return grasps
