"""Rotating a whole scene (hand base, contacts, object) changes no verdict, residual or ε.

The friction polygons are fixed to the hand base (docs/conventions.md). With tangents from the
world axes, the 8-edge polygons turned against the contacts when the scene turned, and marginal
grasps of this pool flipped between stable and slip.
"""

from __future__ import annotations

import numpy as np
import pytest

import underact
from underact.analysis.pools import PoolSettings, generate_pool
from underact.analysis.quality import grasp_quality, quality_of_grasp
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
    assert len(generated.grasps) >= 10  # the tests below loop over its grasps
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


def test_rotating_the_scene_changes_no_epsilon(pool: tuple[underact.Hand, list[Grasp]]) -> None:
    """ε (the pool filter) uses the same base-fixed polygons as the analysis."""
    _, grasps = pool
    reference = [quality_of_grasp(g) for g in grasps]
    rng = np.random.default_rng(5)
    for _ in range(3):
        rotation = _random_rotation(rng)
        for grasp, before in zip(grasps, reference, strict=True):
            after = quality_of_grasp(_rotated(grasp, rotation))
            assert after.force_closure is before.force_closure, grasp.id
            assert after.epsilon_l1 == pytest.approx(before.epsilon_l1, rel=1e-6)
            assert after.epsilon_linf == pytest.approx(before.epsilon_linf, rel=1e-6)


def test_raw_points_take_the_axes_of_their_frame(pool: tuple[underact.Hand, list[Grasp]]) -> None:
    """Raw contacts with the base's axes give the grasp's ε; a turned scene, turned axes."""
    grasp = pool[1][0]
    rotation = _random_rotation(np.random.default_rng(8))
    turned = _rotated(grasp, rotation)

    def raw(g: Grasp, axes: np.ndarray) -> float:
        return grasp_quality(g.contact_points, g.contact_normals, g.contact_mu,
                             center_of_mass=g.object.center_of_mass, rho=g.object.rho,
                             axes=axes).epsilon_l1

    expected = quality_of_grasp(grasp).epsilon_l1
    assert raw(grasp, grasp.base_pose.rotation) == pytest.approx(expected, rel=1e-12)
    assert raw(turned, rotation @ grasp.base_pose.rotation) == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("axes", [np.eye(2), np.diag([1.0, 1.0, -1.0]), 2 * np.eye(3),
                                  np.full((3, 3), np.nan)], ids=["shape", "mirror", "scaled",
                                                                  "nan"])
def test_axes_must_be_a_rotation(axes: np.ndarray) -> None:
    with pytest.raises(underact.ProblemDefinitionError, match="axes must be"):
        grasp_quality(np.zeros((3, 3)) + np.eye(3), -np.eye(3), 0.5,
                      center_of_mass=np.zeros(3), rho=0.05, axes=axes)
