"""Rotating a whole scene (hand base, contacts, object) changes no verdict and no residual.

The friction polygons are fixed to the hand base (docs/conventions.md). With tangents from the
world axes, the 8-edge polygons turned against the contacts when the scene turned, and marginal
grasps of this pool flipped between stable and slip.
"""

from __future__ import annotations

import numpy as np
import pytest

import underact
from underact.analysis.pools import PoolSettings, generate_pool
from underact.model.builtin_hands import load_hand
from underact.model.grasp import Contact, Grasp, GraspObject
from underact.model.household import builtin_object
from underact.model.pose import Pose, matrix_to_quaternion, quaternion_to_matrix


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return quaternion_to_matrix(q / np.linalg.norm(q))


def _rotated(grasp: Grasp, rotation: np.ndarray) -> Grasp:
    base = grasp.base_pose
    pose = Pose(rotation @ base.position, matrix_to_quaternion(rotation @ base.rotation))
    contacts = tuple(Contact(body=c.body, point=rotation @ c.point, normal=rotation @ c.normal,
                             mu=c.mu, type=c.type, torsional_mu=c.torsional_mu)
                     for c in grasp.contacts)
    obj = GraspObject(name=grasp.object.name, rho=grasp.object.rho,
                      center_of_mass=rotation @ grasp.object.center_of_mass)
    return Grasp(id=grasp.id, joint_values=dict(grasp.joint_values), object=obj,
                 contacts=contacts, base_pose=pose)


@pytest.fixture(scope="module")
def pool() -> tuple[underact.Hand, list[Grasp]]:
    hand = load_hand("two-finger")
    generated = generate_pool(hand, [builtin_object("glass")],
                              settings=PoolSettings(spacing=0.03, epsilon_linf=False))
    return hand, list(generated.grasps)


@pytest.mark.parametrize("actuation", [underact.GivenTension({"hand": 10.0}),
                                       underact.TotalTension(10.0)], ids=["given", "total"])
def test_rotating_the_scene_changes_no_verdict(pool: tuple[underact.Hand, list[Grasp]],
                                               actuation: underact.ActuationMode) -> None:
    hand, grasps = pool
    assert len(grasps) >= 10
    reference = underact.analyze_grasps(hand, grasps, actuation=actuation)
    rng = np.random.default_rng(3)
    for _ in range(4):
        rotation = _random_rotation(rng)
        turned = underact.analyze_grasps(hand, [_rotated(g, rotation) for g in grasps],
                                         actuation=actuation)
        for before, after in zip(reference, turned, strict=True):
            assert after.verdict is before.verdict, before.grasp_id
            if before.is_feasible:
                assert after.residual_norm == pytest.approx(
                    before.residual_norm, abs=1e-9 * before.actuation_scale)
                np.testing.assert_allclose(after.residual_force,
                                           rotation @ before.residual_force,
                                           atol=1e-9 * before.actuation_scale)
