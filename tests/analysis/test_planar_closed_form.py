"""Planar tendon–pulley fingers against moment balance derived here, by hand.

Finger frame: links along +x, flexion (positive q) towards −z, joint axes +y. Link i points along
u_i = (cos φ_i, −sin φ_i) in (x, z) with φ_i = q_1 + … + q_i. A contact on link i at distance
s_i from joint i, normal n_i = (−sin φ_i, −cos φ_i) (perpendicular, palmar side). The hand's
force on the object f_i n_i loads joint j ≤ i with torque f_i h_ji where

    h_ji = s_i + Σ_{l=j}^{i−1} L_l cos(φ_i − φ_l)       (lever arm of n_i about joint j)

and joint equilibrium with the pulley model reads  Σ_{i≥j} h_ji f_i = r_j δ − k_j (q_j − q0_j).
"""

from __future__ import annotations

import numpy as np
import pytest
from tests.conftest import make_finger, make_hand

from underact import Contact, GivenTension, Grasp, GraspObject, Verdict, analyze_grasp
from underact.model.builtin import FingerSpec, finger_link_frames


def lever_arms(finger: FingerSpec, q: np.ndarray, s: np.ndarray) -> np.ndarray:
    phi = np.cumsum(q)
    n = len(q)
    h = np.zeros((n, n))
    for j in range(n):
        for i in range(j, n):
            h[j, i] = s[i] + sum(finger.link_lengths[m] * np.cos(phi[i] - phi[m])
                                 for m in range(j, i))
    return h


def perpendicular_grasp(finger: FingerSpec, q: np.ndarray, s: np.ndarray, mu: float,
                        links: list[int] | None = None) -> Grasp:
    origins, directions = finger_link_frames(finger, q)
    phi = np.cumsum(q)
    contacts = []
    for i in links if links is not None else range(len(q)):
        x, z = origins[i] + s[i] * directions[i]
        contacts.append(Contact(body=f"f_{i + 1}", point=(x, 0.0, z),
                                normal=(-np.sin(phi[i]), 0.0, -np.cos(phi[i])), mu=mu))
    return Grasp(id="g", joint_values={f"f_j{j + 1}": v for j, v in enumerate(q)},
                 object=GraspObject(name="o", center_of_mass=(0.04, 0.0, -0.05), rho=0.05),
                 contacts=tuple(contacts))


def expected_forces(finger: FingerSpec, q: np.ndarray, s: np.ndarray, tension: float):
    tau = np.asarray(finger.moment_arms) * tension - np.asarray(finger.stiffness) * q
    return np.linalg.solve(lever_arms(finger, q, s), tau)


def random_case(rng: np.random.Generator, n_links: int, tension: float = 10.0):
    """A finger whose pulley radii make the frictionless forces a chosen random vector
    (negative entries half the time), so feasible and infeasible cases both occur."""
    while True:
        q = rng.uniform(0.05, 0.9, n_links)
        s = rng.uniform(0.2, 0.8, n_links) * np.array((0.05, 0.04, 0.03)[:n_links])
        target = rng.uniform(0.2, 2.0, n_links)
        if rng.random() < 0.5:
            target[rng.integers(n_links)] *= -0.5
        probe = make_finger(n_links)
        arms = (lever_arms(probe, q, s) @ target + np.asarray(probe.stiffness) * q) / tension
        if np.all(arms > 1e-3):
            return make_finger(n_links, moment_arms=tuple(arms)), q, s


@pytest.mark.parametrize("n_links", [2, 3])
def test_frictionless_forces_match_moment_balance(n_links, backend, rng):
    checked = {"feasible": 0, "infeasible": 0}
    for _ in range(25):
        finger, q, s = random_case(rng, n_links)
        hand = make_hand([finger])
        tension = 10.0
        expected = expected_forces(finger, q, s, tension)
        result = analyze_grasp(hand, perpendicular_grasp(finger, q, s, 0.0),
                               actuation=GivenTension({"f_flexor": tension}), backend=backend)
        margin = np.min(expected) / np.max(np.abs(expected))
        if abs(margin) < 1e-6:
            continue  # on the boundary: either answer is right
        if margin > 0:
            checked["feasible"] += 1
            assert result.is_feasible, (expected, result.verdict)
            np.testing.assert_allclose(result.normal_forces, expected, rtol=1e-6,
                                       atol=1e-9 * tension)
            np.testing.assert_allclose(result.tangential_forces, 0.0, atol=1e-9 * tension)
        else:
            checked["infeasible"] += 1
            assert result.verdict is Verdict.SLIP, (expected, result.verdict)
            assert result.infeasibility_margin > 0
    assert checked["feasible"] >= 3 and checked["infeasible"] >= 3, checked


def test_slip_certificate_is_a_farkas_proof(rng):
    for _ in range(50):
        finger, q, s = random_case(rng, 3)
        if np.min(expected_forces(finger, q, s, 5.0)) < -1e-3:
            break
    hand = make_hand([finger])
    result = analyze_grasp(hand, perpendicular_grasp(finger, q, s, 0.0),
                           actuation=GivenTension({"f_flexor": 5.0}))
    assert result.verdict is Verdict.SLIP
    qp = result.problem.qp
    y = result.certificate
    assert qp.equality_rhs @ y == pytest.approx(1.0)
    # Farkas: for x >= 0 with Ax = b, 1 = yᵀAx <= max(Aᵀy)·Σx, so Σx >= 1/max(Aᵀy)
    violation = max(float(np.max(qp.equality_matrix.T @ y)), 0.0)
    assert violation * 1e6 * result.actuation_scale <= 1.0
    assert result.certified_force_bound >= 1e6 * result.actuation_scale
    assert result.compute_residuals().certificate <= 1.0


def test_friction_moves_the_two_link_boundary_as_predicted():
    """Two links, contacts on the link centre lines. The tangential force t2 on link 2 (along
    u_2) has zero moment about joint 2 and moment L_1·sin(q_2) about joint 1, so

        f_1 s_1 = τ_1 − f_2 h_12 + t_2 L_1 sin q_2,   f_2 = τ_2 / s_2,   |t_2| ≤ μ_eff f_2,

    feasible iff τ_1 − f_2 h_12 + μ_eff f_2 L_1 sin q_2 ≥ 0. The 8-edge inscribed polygon has
    μ cos(π/8) ≤ μ_eff ≤ μ in any tangent direction, so slip below μ* and hold above
    μ*/cos(π/8)."""
    finger = make_finger(2, moment_arms=(0.006, 0.01))
    q = np.array([0.3, 0.8])
    s = np.array([0.03, 0.02])
    tension = 10.0
    tau = np.asarray(finger.moment_arms) * tension - np.asarray(finger.stiffness) * q
    h = lever_arms(finger, q, s)
    f2 = tau[1] / s[1]
    deficit = f2 * h[0, 1] - tau[0]
    assert deficit > 0, "the frictionless grasp must be infeasible for this test"
    mu_star = deficit / (f2 * finger.link_lengths[0] * np.sin(q[1]))
    hand = make_hand([finger])
    actuation = GivenTension({"f_flexor": tension})

    def verdict(mu: float) -> Verdict:
        return analyze_grasp(hand, perpendicular_grasp(finger, q, s, mu),
                             actuation=actuation).verdict

    assert verdict(0.0) is Verdict.SLIP
    assert verdict(0.97 * mu_star) is Verdict.SLIP
    assert verdict(1.03 * mu_star / np.cos(np.pi / 8)) is not Verdict.SLIP
    with_64_edges = analyze_grasp(hand, perpendicular_grasp(finger, q, s, 1.003 * mu_star /
                                                            np.cos(np.pi / 64)),
                                  actuation=actuation, friction_edges=64)
    assert with_64_edges.is_feasible
    # at the predicted force balance, the link-2 contact needs exactly f_2 = τ_2 / s_2
    assert with_64_edges.normal_forces[1] == pytest.approx(f2, rel=1e-6)


def test_joint_on_limit_gets_a_one_sided_reaction():
    """Distal joint at its upper limit with no contact on it: the limit must absorb the
    tendon torque minus the spring, r_2 δ − k_2 q_2 ≥ 0; the proximal contact alone balances
    joint 1 (link 2 carries no load): f_1 = (r_1 δ − k_1 q_1) / s_1."""
    finger = make_finger(2, joint_range=(0.0, 0.9))
    q = np.array([0.4, 0.9])
    s = np.array([0.03, 0.02])
    hand = make_hand([finger])
    tension = 8.0
    result = analyze_grasp(hand, perpendicular_grasp(finger, q, s, 0.0, links=[0]),
                           actuation=GivenTension({"f_flexor": tension}))
    r, k = np.asarray(finger.moment_arms), np.asarray(finger.stiffness)
    assert result.is_feasible
    assert result.normal_forces[0] == pytest.approx((r[0] * tension - k[0] * q[0]) / s[0],
                                                    rel=1e-6)
    assert result.limit_torques[1] == pytest.approx(-(r[1] * tension - k[1] * q[1]), rel=1e-6)
    off_limit = perpendicular_grasp(finger, np.array([0.4, 0.85]), s, 0.0, links=[0])
    free = analyze_grasp(hand, off_limit, actuation=GivenTension({"f_flexor": tension}))
    assert free.verdict is Verdict.SLIP  # the distal joint keeps closing


def test_scaling_the_actuation_scales_the_forces(rng):
    """Without springs every torque is δ·r, so the equilibrium problem at δ = 7 N is the one at
    1 N scaled by 7: the same verdict, and 7 times the residual wrench (unique: the projection
    of 0 onto a convex set) and the contact forces."""
    for _ in range(100):  # a case the closed form says the contacts can hold (no slip)
        finger, q, s = random_case(rng, 3)
        stiffless = make_finger(3, moment_arms=finger.moment_arms, stiffness=(0.0, 0.0, 0.0))
        if np.min(expected_forces(stiffless, q, s, 1.0)) > 0:
            break
    hand = make_hand([stiffless])
    grasp = perpendicular_grasp(stiffless, q, s, 0.4)
    one = analyze_grasp(hand, grasp, actuation=GivenTension({"f_flexor": 1.0}))
    seven = analyze_grasp(hand, grasp, actuation=GivenTension({"f_flexor": 7.0}))
    assert one.verdict is seven.verdict is not Verdict.SLIP
    assert one.residual_norm > 1e-6  # not a trivially zero case
    np.testing.assert_allclose(seven.residual_norm, 7.0 * one.residual_norm, rtol=1e-6,
                               atol=1e-9)
    np.testing.assert_allclose(seven.residual_force, 7.0 * one.residual_force, rtol=1e-6,
                               atol=1e-9)
    assert one.normal_forces.max() > 1e-6
    np.testing.assert_allclose(seven.normal_forces, 7.0 * one.normal_forces, rtol=1e-6,
                               atol=1e-9)
    np.testing.assert_allclose(seven.tangential_forces, 7.0 * one.tangential_forces,
                               rtol=1e-6, atol=1e-9)
