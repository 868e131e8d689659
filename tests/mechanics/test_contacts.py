"""Contact frames, friction-cone generators and the grasp/hand maps, against first principles."""

from __future__ import annotations

import numpy as np
import pytest

from underact import GeometryError, ProblemDefinitionError
from underact.mechanics import (
    build_contact_generators,
    build_grasp_map,
    build_hand_map,
    compute_contact_frames,
)


def unit_vectors(rng, k):
    v = rng.normal(size=(k, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_frames_turn_with_their_reference_axes(rng):
    """Frames from axes R are R times the world-axis frames of the normals seen in R."""
    from underact.model.pose import quaternion_to_matrix

    normals = unit_vectors(rng, 50)
    for _ in range(5):
        q = rng.normal(size=4)
        rotation = quaternion_to_matrix(q / np.linalg.norm(q))
        turned = compute_contact_frames(normals, rotation)
        local = compute_contact_frames(normals @ rotation)  # rows: Rᵀ n
        np.testing.assert_allclose(turned, rotation @ local, atol=1e-12)
    np.testing.assert_array_equal(compute_contact_frames(normals, np.eye(3)),
                                  compute_contact_frames(normals))


def test_frames_are_right_handed_orthonormal_with_n_first(rng):
    normals = np.vstack((unit_vectors(rng, 200), np.eye(3), -np.eye(3)))
    frames = compute_contact_frames(normals)
    for n, frame in zip(normals, frames, strict=True):
        np.testing.assert_allclose(frame.T @ frame, np.eye(3), atol=1e-12)
        assert np.linalg.det(frame) == pytest.approx(1.0)
        np.testing.assert_allclose(frame[:, 0], n, atol=1e-15)


def test_tangent_of_an_in_plane_normal_stays_in_the_plane():
    angle = np.linspace(0, 2 * np.pi, 17)
    normals = np.column_stack((np.cos(angle), np.zeros_like(angle), np.sin(angle)))
    frames = compute_contact_frames(normals)
    np.testing.assert_allclose(frames[:, 1, 1], 0.0, atol=1e-15)  # t1 has no y component


@pytest.mark.parametrize("bad", [[[0.0, 0.0, 0.0]], [[np.nan, 0.0, 1.0]], [[0.0, 0.0, 2.0]]])
def test_bad_normals_are_rejected(bad):
    with pytest.raises(GeometryError):
        compute_contact_frames(np.array(bad))


def test_cone_edges_lie_on_the_cone_and_span_the_inscribed_polygon(rng):
    normals = unit_vectors(rng, 5)
    mu = rng.uniform(0.1, 1.5, 5)
    frames = compute_contact_frames(normals)
    generators, index = build_contact_generators(frames, mu, np.zeros(5), num_edges=8)
    assert generators.shape == (40, 6) and np.all(np.diff(index) >= 0)
    for g, i in zip(generators, index, strict=True):
        normal_part = g[:3] @ normals[i]
        tangential = g[:3] - normal_part * normals[i]
        assert normal_part == pytest.approx(1.0)
        assert np.linalg.norm(tangential) == pytest.approx(mu[i])  # on the cone boundary
        np.testing.assert_allclose(g[3:], 0.0)
    # any tangential force of size mu·cos(pi/8) is a nonnegative combination of two edges
    from scipy.optimize import nnls

    for i in range(5):
        t = frames[i][:, 1] * np.cos(0.3) + frames[i][:, 2] * np.sin(0.3)
        target = normals[i] + mu[i] * np.cos(np.pi / 8) * t
        _, residual = nnls(generators[index == i, :3].T, target)
        assert residual < 1e-12


def test_frictionless_and_soft_contacts_have_the_documented_generators():
    frames = compute_contact_frames(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]))
    generators, index = build_contact_generators(frames, np.array([0.0, 0.5]),
                                                 np.array([0.0, 0.01]), num_edges=6)
    assert index.tolist() == [0] + [1] * 8
    np.testing.assert_allclose(generators[0], [0, 0, 1, 0, 0, 0])
    torsion = generators[-2:]
    np.testing.assert_allclose(torsion[:, :3], [[1, 0, 0], [1, 0, 0]])
    np.testing.assert_allclose(torsion[:, 3:], [[0.01, 0, 0], [-0.01, 0, 0]])
    with pytest.raises(ProblemDefinitionError):
        build_contact_generators(frames, np.array([0.0, 0.5]), np.zeros(2), num_edges=2)


def test_grasp_map_is_force_and_moment_about_the_centre_over_rho(rng):
    generators = np.hstack((rng.normal(size=(4, 3)), rng.normal(size=(4, 3))))
    points, center, rho = rng.normal(size=(4, 3)), rng.normal(size=3), 0.07
    grasp_map = build_grasp_map(generators, points, center, rho)
    for j in range(4):
        f, m = generators[j, :3], generators[j, 3:]
        r = points[j] - center
        torque = np.array([r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2],
                           r[0] * f[1] - r[1] * f[0]]) + m
        np.testing.assert_allclose(grasp_map[:3, j], f)
        np.testing.assert_allclose(grasp_map[3:, j], torque / rho)


def test_hand_map_is_the_transposed_jacobian_times_the_wrench(rng):
    generators = rng.normal(size=(6, 6))
    index = np.array([0, 0, 1, 1, 1, 2])
    jacobians = rng.normal(size=(3, 6, 5))
    hand_map = build_hand_map(generators, index, jacobians)
    for j in range(6):
        np.testing.assert_allclose(hand_map[:, j], jacobians[index[j]].T @ generators[j])
