"""Seeded random hands and grasps for cross-solver tests (not a test module)."""

from __future__ import annotations

import numpy as np

from underact import Contact, ContactType, Grasp, GraspObject, Hand, Pose
from underact.analysis.actuation import GivenTension, TensionBounds, TotalTension
from underact.model.builtin import FingerSpec, planar_hand_xml


def random_hand(rng: np.random.Generator, *, fingers: int, links: int,
                coactuated: bool) -> tuple[Hand, list[FingerSpec]]:
    specs = []
    for i in range(fingers):
        angle = 2 * np.pi * i / fingers
        radial = np.array([np.cos(angle), np.sin(angle), 0.0])
        down = np.array([0.0, 0.0, -1.0])
        y_axis = np.cross(radial, down)  # finger frame: x down, z outward -> curls inward
        specs.append(FingerSpec(
            name=f"f{i}", link_lengths=tuple(rng.uniform(0.02, 0.05, links)),
            moment_arms=tuple(rng.uniform(0.003, 0.015, links)),
            stiffness=tuple(rng.uniform(0.0, 0.05, links)),
            spring_reference=tuple(rng.uniform(-0.1, 0.1, links)), joint_range=(0.0, 1.6),
            position=tuple(0.03 * radial), xyaxes=(*down, *y_axis)))
    ratios = tuple(rng.uniform(0.3, 1.0, fingers)) if coactuated else None
    return Hand.from_xml_string(planar_hand_xml(specs, coactuation=ratios)), specs


def random_grasp(rng: np.random.Generator, hand: Hand, specs: list[FingerSpec],
                 contacts: int, grasp_id: str) -> Grasp:
    """Random posture (some joints on limits), contacts on link centre lines with normals
    perpendicular-ish to the links, computed with MuJoCo's own body poses."""
    import mujoco

    q = rng.uniform(0.0, 1.6, hand.nv)
    q[rng.random(hand.nv) < 0.1] = 0.0
    model, data = hand.mj_model, mujoco.MjData(hand.mj_model)
    model.body_pos[hand.body_id(hand.base_body)] = 0.0
    model.body_quat[hand.body_id(hand.base_body)] = (1, 0, 0, 0)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    items = []
    # every finger touches with its distal link, so most joints can be balanced
    choices = [(f, f.num_joints - 1) for f in specs if rng.random() < 0.9] or [
        (specs[0], specs[0].num_joints - 1)]
    for _ in range(contacts):
        finger = specs[rng.integers(len(specs))]
        choices.append((finger, int(rng.integers(finger.num_joints))))
    for finger, link in choices:
        body = hand.body_id(f"{finger.name}_{link + 1}")
        rotation = data.xmat[body].reshape(3, 3)
        along = rng.uniform(0.1, 0.95) * finger.link_lengths[link]
        point = data.xpos[body] + rotation @ np.array([along, 0.0, 0.0])
        normal = rotation @ (np.array([0.0, 0.0, -1.0]) + rng.normal(scale=0.3, size=3))
        soft = rng.random() < 0.2
        items.append(Contact(body=f"{finger.name}_{link + 1}", point=point,
                             normal=normal / np.linalg.norm(normal),
                             mu=float(rng.choice([0.0, rng.uniform(0.2, 1.2)], p=[0.1, 0.9])),
                             type=ContactType.SOFT if soft else ContactType.POINT,
                             torsional_mu=float(rng.uniform(0.0, 0.01)) if soft else 0.0))
    if rng.random() < 0.3:
        items.append(Contact(body="palm", point=(0.0, 0.0, -0.005), normal=(0.0, 0.0, -1.0),
                             mu=0.5))
    center = np.mean([c.point for c in items], axis=0) + rng.normal(scale=0.005, size=3)
    return Grasp(id=grasp_id, joint_values=dict(zip(hand.joint_names, q, strict=True)),
                 contacts=tuple(items), base_pose=Pose(),
                 object=GraspObject(name="o", center_of_mass=center, rho=0.05))


def random_actuation(rng: np.random.Generator, hand: Hand):
    names = hand.actuator_names
    kind = rng.integers(3)
    if kind == 0:
        return GivenTension({n: float(rng.uniform(0.0, 20.0)) for n in names})
    if kind == 1:
        return TotalTension(float(rng.uniform(1.0, 20.0)))
    lower = {n: float(rng.uniform(0.0, 5.0)) for n in names}
    upper = {n: lower[n] + float(rng.uniform(0.0, 15.0)) for n in names if rng.random() < 0.7}
    return TensionBounds(lower=lower, upper=upper)


def planted_instance(rng: np.random.Generator, *, fingers: int, links: int, extra: int,
                     grasp_id: str):
    """A feasible-by-construction instance: random contact amplitudes β ≥ 0 give joint torques
    H β, and the pulley radii are then chosen so that one tendon per finger pulling 10 N plus the
    springs produce exactly those torques. Returns (hand, grasp, tension per tendon [N])."""
    from dataclasses import replace

    from underact.mechanics import build_contact_generators, build_hand_map, compute_contact_frames

    while True:
        probe, specs = random_hand(rng, fingers=fingers, links=links, coactuated=False)
        grasp = random_grasp(rng, probe, specs, extra, grasp_id)
        kin = probe.compute_kinematics(probe.joint_vector(grasp.joint_values),
                                       base_pose=grasp.base_pose,
                                       contact_bodies=[c.body for c in grasp.contacts],
                                       contact_points=grasp.contact_points, limit_tolerance=0.0)
        frames = compute_contact_frames(grasp.contact_normals, grasp.base_pose.rotation)
        generators, index = build_contact_generators(
            frames, np.array([c.mu for c in grasp.contacts]),
            np.array([c.torsional_mu for c in grasp.contacts]), num_edges=8)
        torque = build_hand_map(generators, index, kin.contact_jacobians) @ rng.uniform(
            0.0, 1.0, generators.shape[0])
        arms = (torque - kin.spring_torque) / 10.0
        if np.all(arms > 5e-4) and np.all(arms < 0.05):
            break
    per_finger = arms.reshape(fingers, links)
    specs = [replace(spec, moment_arms=tuple(per_finger[i])) for i, spec in enumerate(specs)]
    hand = Hand.from_xml_string(planar_hand_xml(specs))
    return hand, grasp, {name: 10.0 for name in hand.actuator_names}


def planted_actuation(rng: np.random.Generator, tensions: dict[str, float]):
    """An actuation mode that admits the planted tensions."""
    kind = rng.integers(3)
    if kind == 0:
        return GivenTension(tensions)
    if kind == 1:
        return TotalTension(sum(tensions.values()))
    return TensionBounds(lower={n: t * float(rng.uniform(0.3, 1.0)) for n, t in tensions.items()},
                         upper={n: t * float(rng.uniform(1.0, 2.0)) for n, t in tensions.items()})


SHAPES = [(2, 3, True), (3, 2, False), (4, 4, True)]  # fingers, links, coactuated


def mixed_instance(rng: np.random.Generator, i: int):
    """Instance i of the cross-solver sequence: odd i random (mostly slip), even i planted
    feasible. Returns (hand, grasp, actuation)."""
    fingers, links, coactuated = SHAPES[i % len(SHAPES)]
    extra = int(rng.integers(0, 2 * fingers + 1))
    if i % 2:
        hand, specs = random_hand(rng, fingers=fingers, links=links, coactuated=coactuated)
        return hand, random_grasp(rng, hand, specs, extra, f"r{i}"), random_actuation(rng, hand)
    hand, grasp, tensions = planted_instance(rng, fingers=fingers, links=links, extra=extra,
                                             grasp_id=f"r{i}")
    return hand, grasp, planted_actuation(rng, tensions)
