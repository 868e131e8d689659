"""Grasp wrench space quality against answers derived here, independently of the module.

Closed forms (planar, wrench (f_x, f_y, τ_z/ρ), edges n ± μ t):

* **Antipodal disc**, radius R, ρ = R, contacts at (∓R, 0) pushing ±x. The four edge wrenches
  are a = (1, μ, −μ), b = (1, −μ, μ), c = (−1, μ, μ), d = (−1, −μ, −μ); they sum to 0.
  - L1: the hull is the tetrahedron abcd. The face bcd has normal ∝ (μ, 1, −1) and passes at
    μ x + y − z = −μ, distance μ/√(μ² + 2); the symmetries (x, y, z) → (x, −y, −z) and
    (−x, y, −z) map it to the three others, so ε_1 = μ / √(μ² + 2).
  - L∞: conv(0, a, b) ⊕ conv(0, c, d). Facet normals are the plane normals of the two
    triangles ((0, 1, ±1)) and cross products of one edge of each (edges a, b, a − b and
    c, d, c − d). With h(u) = max(0, u·a, u·b) + max(0, u·c, u·d): h = √2 μ for (0, 1, ±1)/√2,
    2μ/√(1 + μ²) for a × c, a × d, …, 1 for (a − b) × (c − d) = e_x, and for
    u = −(a × (c − d)) = −(2μ, −1, 1)/√(4μ² + 2): u·a = 0, u·b < 0, u·c = u·d = 2μ/√(4μ² + 2),
    so h = 2μ/√(4μ² + 2), the smallest: ε_∞ = μ / √(μ² + ½).
* **Frictionless square** [−1, 1]², ρ = 1, pushes (+x at (−1, ½)), (−x at (1, −½)),
  (+y at (½, −1)), (−y at (−½, 1)): wrenches A = (1, 0, −½), B = (−1, 0, −½), C = (0, 1, ½),
  D = (0, −1, ½), summing to 0. L1: face BCD has normal ∝ (1, 0, −1) at x − z = −½, distance
  1/(2√2), and all faces alike: ε_1 = √2/4. L∞ (zonotope): candidate normals A × B = e_y,
  C × D = e_x (h = 1) and A × C ∝ (1, −1, 2), A × D ∝ (1, 1, 2), … (h = 2/√6): ε_∞ = 2/√6.
* **Nguyen** (two planar contacts): force closure iff the segment between the contacts lies
  strictly inside both friction cones, i.e. iff its angle α with each normal is < atan μ.

Spatial checks use independent methods: for the origin inside a convex body K,
ε = min over unit u of the support function h_K(u), found by dense sampling and refined by the
polar ascent y ← argmax {u·y : y ∈ K°} (linear programs; every step's 1/|y| = h_K(y/|y|) is an
exact upper bound and ascent stops at a facet of K); frictionless grasps use exact facet
enumeration (a simplex for L1 with d + 1 wrenches, a zonotope for L∞).
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import QhullError

import underact.analysis.quality as quality_module
from underact.analysis.quality import (
    GraspQuality,
    contact_wrenches,
    grasp_qualities,
    grasp_quality,
    quality_of_grasp,
)
from underact.exceptions import (
    GeometryError,
    InputError,
    ProblemDefinitionError,
    SolverError,
)
from underact.model.grasp import Contact, ContactType, Grasp, GraspObject

ROOT = Path(__file__).resolve().parents[2]

# ----------------------------------------------------------------------------- helpers


def rotation_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def signed_permutations() -> list[np.ndarray]:
    """The 24 proper rotations mapping world axes to world axes."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((-1.0, 1.0), repeat=3):
            m = np.zeros((3, 3))
            m[np.arange(3), perm] = signs
            if np.linalg.det(m) > 0:
                out.append(m)
    return out


def sphere_grasp(rng: np.random.Generator, k: int, radius: float = 0.05):
    u = rng.normal(size=(k, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    return radius * u, -u


def equator_grasp(radius: float):
    angles = 2.0 * np.pi * np.arange(3) / 3.0
    outward = np.stack((np.cos(angles), np.sin(angles), np.zeros(3)), axis=1)
    return radius * outward, -outward


def fc_sphere_grasp(rng: np.random.Generator, k: int, mu: float = 0.5, num_edges: int = 8):
    while True:
        points, normals = sphere_grasp(rng, k)
        q = grasp_quality(points, normals, mu, center_of_mass=np.zeros(3), rho=0.05,
                          num_edges=num_edges)
        if q.force_closure and q.epsilon_l1 > 1e-3:
            return points, normals


def unit_directions(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    u = rng.normal(size=(n, d))
    return u / np.linalg.norm(u, axis=1)[:, None]


def support_l1(edges: np.ndarray, u: np.ndarray) -> np.ndarray:
    """h(u) = max over all edge wrenches of u·w; edges (g, d), u (n, d)."""
    return np.max(u @ edges.T, axis=1)


def support_linf(by_contact: np.ndarray, u: np.ndarray) -> np.ndarray:
    """h(u) = Σ_contacts max(0, max over the contact's edges of u·w); by_contact (k, e, d)."""
    return np.sum(np.maximum(0.0, np.max(np.einsum("ked,nd->nke", by_contact, u), axis=2)),
                  axis=1)


def polar_ascent_l1(edges: np.ndarray, u: np.ndarray) -> float:
    d = edges.shape[1]
    best = math.inf
    for _ in range(200):
        res = linprog(-u, A_ub=edges, b_ub=np.ones(len(edges)), bounds=[(None, None)] * d,
                      method="highs-ds")
        assert res.status == 0
        norm = float(np.linalg.norm(res.x))
        if 1.0 / norm >= best * (1.0 - 1e-13):
            return best
        best, u = 1.0 / norm, res.x / norm
    return best


def polar_ascent_linf(by_contact: np.ndarray, u: np.ndarray) -> float:
    k, e, d = by_contact.shape
    rows = []
    for c in range(k):
        for j in range(e):
            row = np.zeros(d + k)
            row[:d], row[d + c] = by_contact[c, j], -1.0
            rows.append(row)
    rows.append(np.concatenate((np.zeros(d), np.ones(k))))
    a_ub, b_ub = np.array(rows), np.concatenate((np.zeros(k * e), [1.0]))
    bounds = [(None, None)] * d + [(0.0, None)] * k
    best = math.inf
    for _ in range(200):
        res = linprog(np.concatenate((-u, np.zeros(k))), A_ub=a_ub, b_ub=b_ub, bounds=bounds,
                      method="highs-ds")
        assert res.status == 0
        y = res.x[:d]
        norm = float(np.linalg.norm(y))
        if 1.0 / norm >= best * (1.0 - 1e-13):
            return best
        best, u = 1.0 / norm, y / norm
    return best


def independent_epsilons(by_contact: np.ndarray, rng: np.random.Generator,
                         samples: int = 20000, starts: int = 8) -> tuple[float, float, float,
                                                                            float]:
    """(ε_1, ε_∞) by sampling + polar ascent, and the sampled minima of both supports."""
    edges = by_contact.reshape(-1, by_contact.shape[2])
    u = unit_directions(rng, samples, edges.shape[1])
    h1, hinf = support_l1(edges, u), support_linf(by_contact, u)
    eps1 = min(polar_ascent_l1(edges, u[i]) for i in np.argsort(h1)[:starts])
    epsinf = min(polar_ascent_linf(by_contact, u[i]) for i in np.argsort(hinf)[:starts])
    return eps1, epsinf, float(h1.min()), float(hinf.min())


# ----------------------------------------------------------------------------- planar closed forms


@pytest.mark.parametrize("mu", [0.1, 0.5, 1.0, 3.0])
@pytest.mark.parametrize("radius", [0.03, 1.0])
def test_planar_antipodal_disc_closed_form(mu, radius):
    points = np.array([[-radius, 0.0], [radius, 0.0]])
    normals = np.array([[1.0, 0.0], [-1.0, 0.0]])
    q = grasp_quality(points, normals, mu, center_of_mass=np.zeros(2), rho=radius, planar=True)
    assert q.force_closure and q.dimension == 3 and q.num_wrenches == 4
    assert q.epsilon_l1 == pytest.approx(mu / math.sqrt(mu**2 + 2.0), abs=1e-9)
    assert q.epsilon_linf == pytest.approx(mu / math.sqrt(mu**2 + 0.5), abs=1e-9)


@pytest.mark.parametrize("angle", [0.0, 0.7, 2.0, -2.9])
def test_planar_rigid_motion_and_3d_input(angle):
    """Any rotation about z plus a translation, given as (k, 3) with z ignored."""
    mu, radius = 0.6, 0.04
    rot = rotation_z(angle)
    shift = np.array([0.3, -1.2, 0.25])
    points = np.array([[-radius, 0.0, 0.0], [radius, 0.0, 0.0]]) @ rot.T + shift
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]) @ rot.T
    q = grasp_quality(points, normals, mu, center_of_mass=shift, rho=radius, planar=True)
    assert q.epsilon_l1 == pytest.approx(mu / math.sqrt(mu**2 + 2.0), abs=1e-9)
    assert q.epsilon_linf == pytest.approx(mu / math.sqrt(mu**2 + 0.5), abs=1e-9)


def nguyen_pair(alpha: float, mirrored: bool):
    points = np.array([[0.0, 0.0], [0.08, 0.0]])
    n1 = (math.cos(alpha), math.sin(alpha))
    n2 = (-math.cos(alpha), math.sin(alpha) if mirrored else -math.sin(alpha))
    return points, np.array([n1, n2])


@pytest.mark.parametrize("mu", [0.2, 0.5, 1.5])
@pytest.mark.parametrize("mirrored", [True, False])
@pytest.mark.parametrize("center", [(0.04, 0.0), (0.01, 0.03)])
def test_planar_nguyen_two_contacts(mu, mirrored, center):
    for alpha, expected in ((math.atan(mu) - 0.01, True), (math.atan(mu) + 0.01, False)):
        points, normals = nguyen_pair(alpha, mirrored)
        q = grasp_quality(points, normals, mu, center_of_mass=np.array(center), rho=0.05,
                          planar=True)
        assert q.force_closure is expected, (alpha, math.atan(mu))
        assert (q.epsilon_l1 > 0.0) is expected


def test_planar_frictionless_square_closed_form():
    points = np.array([[-1.0, 0.5], [1.0, -0.5], [0.5, -1.0], [-0.5, 1.0]])
    normals = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    q = grasp_quality(points, normals, 0.0, center_of_mass=np.zeros(2), rho=1.0, planar=True)
    assert q.force_closure and q.num_wrenches == 4
    assert q.epsilon_l1 == pytest.approx(math.sqrt(2.0) / 4.0, abs=1e-9)
    assert q.epsilon_linf == pytest.approx(2.0 / math.sqrt(6.0), abs=1e-9)
    # any three of them leave a direction unresisted
    for drop in range(4):
        keep = [i for i in range(4) if i != drop]
        q3 = grasp_quality(points[keep], normals[keep], 0.0, center_of_mass=np.zeros(2),
                           rho=1.0, planar=True)
        assert not q3.force_closure


# ----------------------------------------------------------------------------- spatial


@pytest.mark.parametrize("mu", [0.3, 0.8])
def test_three_contacts_on_equator_against_support_function(mu):
    radius = 0.05
    points, normals = equator_grasp(radius)
    q = grasp_quality(points, normals, mu, center_of_mass=np.zeros(3), rho=radius)
    assert q.force_closure and q.dimension == 6 and q.num_wrenches == 24
    by_contact = contact_wrenches(points, normals, mu, center_of_mass=np.zeros(3), rho=radius)
    eps1, epsinf, h1_min, hinf_min = independent_epsilons(by_contact, np.random.default_rng(1))
    assert q.epsilon_l1 == pytest.approx(eps1, rel=1e-6)
    assert q.epsilon_linf == pytest.approx(epsinf, rel=1e-6)
    # ε is a lower bound of the support function in every direction
    assert h1_min >= q.epsilon_l1 - 1e-12 and hinf_min >= q.epsilon_linf - 1e-12


def test_three_frictionless_contacts_are_not_force_closure():
    points, normals = equator_grasp(0.05)
    q = grasp_quality(points, normals, 0.0, center_of_mass=np.zeros(3), rho=0.05)
    assert not q.force_closure and q.num_wrenches == 3
    assert q.epsilon_l1 == 0.0 and q.epsilon_linf == 0.0


def test_random_four_contact_grasp_against_support_function():
    rng = np.random.default_rng(5)
    points, normals = fc_sphere_grasp(rng, 4, mu=0.4)
    mu = np.array([0.4, 0.3, 0.5, 0.4])
    q = grasp_quality(points, normals, mu, center_of_mass=np.array([0.002, -0.001, 0.0]),
                      rho=0.05)
    by_contact = contact_wrenches(points, normals, mu,
                                  center_of_mass=np.array([0.002, -0.001, 0.0]), rho=0.05)
    eps1, epsinf, _, _ = independent_epsilons(by_contact, rng)
    assert q.force_closure
    assert q.epsilon_l1 == pytest.approx(eps1, rel=1e-6)
    assert q.epsilon_linf == pytest.approx(epsinf, rel=1e-6)


def test_linf_matches_hull_of_all_minkowski_sums():
    """Brute force: the hull of every sum of one point of each {0} ∪ E_i (few edges)."""
    from scipy.spatial import ConvexHull

    rng = np.random.default_rng(8)
    points, normals = fc_sphere_grasp(rng, 3, mu=0.7, num_edges=4)
    q = grasp_quality(points, normals, 0.7, center_of_mass=np.zeros(3), rho=0.05, num_edges=4)
    by_contact = contact_wrenches(points, normals, 0.7, center_of_mass=np.zeros(3), rho=0.05,
                                  num_edges=4)
    sets = [np.vstack((np.zeros(6), w)) for w in by_contact]
    sums = np.array([sum(choice) for choice in itertools.product(*sets)])
    assert q.force_closure
    assert q.epsilon_linf == pytest.approx(-ConvexHull(sums).equations[:, -1].max(), abs=1e-9)


def test_antipodal_point_contacts_lack_torsion_soft_fingers_close():
    radius = 0.04
    points = np.array([[-radius, 0.0, 0.0], [radius, 0.0, 0.0]])
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    point = grasp_quality(points, normals, 0.5, center_of_mass=np.zeros(3), rho=radius)
    assert not point.force_closure  # torque about the x axis: no wrench has one
    assert point.epsilon_l1 == 0.0 and point.epsilon_linf == 0.0
    soft = grasp_quality(points, normals, 0.5, center_of_mass=np.zeros(3), rho=radius,
                         torsional_mu=0.01)
    assert soft.force_closure and soft.num_wrenches == 20
    by_contact = contact_wrenches(points, normals, 0.5, center_of_mass=np.zeros(3), rho=radius,
                                  torsional_mu=0.01)
    assert by_contact.shape == (2, 10, 6)
    eps1, epsinf, _, _ = independent_epsilons(by_contact, np.random.default_rng(2))
    assert soft.epsilon_l1 == pytest.approx(eps1, rel=1e-6)
    assert soft.epsilon_linf == pytest.approx(epsinf, rel=1e-6)


CUBE_POINTS = np.array([[0.0, -0.5, 1.0], [-1.0, 0.5, 0.0], [-0.5, 1.0, 0.0], [0.5, -1.0, 0.5],
                        [1.0, -0.5, -0.5], [0.5, -1.0, -0.5], [0.5, -0.5, -1.0]])
CUBE_NORMALS = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 1.0, 0.0],
                         [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


def frictionless_wrenches(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    return np.hstack((normals, np.cross(points, normals)))


def test_seven_frictionless_contacts_on_a_cube_form_closure():
    w = frictionless_wrenches(CUBE_POINTS, CUBE_NORMALS)  # (7, 6), ρ = 1, centre 0
    # form closure: rank 6 and the one-dimensional null space of wᵀ is strictly one-signed
    assert np.linalg.matrix_rank(w) == 6
    null = np.linalg.svd(w.T)[2][-1]
    assert np.all(null > 1e-6) or np.all(null < -1e-6)
    # L1: the hull is a simplex; facet j passes through the other six points
    eps1 = min(1.0 / np.linalg.norm(np.linalg.solve(np.delete(w, j, axis=0), np.ones(6)))
               for j in range(7))
    # L∞: a zonotope; facet normals are orthogonal to 5 of the generators
    candidates = [np.linalg.svd(w[list(s)])[2][-1] for s in itertools.combinations(range(7), 5)]
    u = np.array(candidates + [-c for c in candidates])
    epsinf = float(np.min(np.sum(np.maximum(0.0, u @ w.T), axis=1)))
    q = grasp_quality(CUBE_POINTS, CUBE_NORMALS, 0.0, center_of_mass=np.zeros(3), rho=1.0)
    assert q.force_closure and q.num_wrenches == 7
    assert q.epsilon_l1 == pytest.approx(eps1, abs=1e-9)
    assert q.epsilon_linf == pytest.approx(epsinf, abs=1e-9)
    for drop in range(7):  # six wrenches cannot positively span R^6
        keep = [i for i in range(7) if i != drop]
        assert not grasp_quality(CUBE_POINTS[keep], CUBE_NORMALS[keep], 0.0,
                                 center_of_mass=np.zeros(3), rho=1.0).force_closure


# ----------------------------------------------------------------------------- invariance


def test_frictionless_any_rigid_motion():
    rng = np.random.default_rng(3)
    base = grasp_quality(CUBE_POINTS, CUBE_NORMALS, 0.0, center_of_mass=np.zeros(3), rho=1.0)
    for _ in range(3):
        rot, shift = random_rotation(rng), rng.normal(size=3)
        q = grasp_quality(CUBE_POINTS @ rot.T + shift, CUBE_NORMALS @ rot.T, 0.0,
                          center_of_mass=shift, rho=1.0)
        assert q.epsilon_l1 == pytest.approx(base.epsilon_l1, abs=1e-9)
        assert q.epsilon_linf == pytest.approx(base.epsilon_linf, abs=1e-9)


def test_spatial_rigid_motion_with_friction():
    """Translations, and the rotations that keep the tangent convention covariant.

    t1 is built from the world axis least aligned with n, so a rotation mapping world axes to
    world axes maps each friction polygon to itself (up to a half turn, which the 8 edges
    share); random normals avoid ties in |n_i|.
    """
    rng = np.random.default_rng(4)
    points, normals = fc_sphere_grasp(rng, 4, mu=0.5)
    center = np.array([0.003, 0.001, -0.002])
    base = grasp_quality(points, normals, 0.5, center_of_mass=center, rho=0.05,
                         torsional_mu=[0.0, 0.002, 0.0, 0.001])
    for rot in signed_permutations()[::5]:
        shift = rng.normal(size=3)
        q = grasp_quality(points @ rot.T + shift, normals @ rot.T, 0.5,
                          center_of_mass=center @ rot.T + shift, rho=0.05,
                          torsional_mu=[0.0, 0.002, 0.0, 0.001])
        assert q.epsilon_l1 == pytest.approx(base.epsilon_l1, abs=1e-9)
        assert q.epsilon_linf == pytest.approx(base.epsilon_linf, abs=1e-9)


@pytest.mark.parametrize("scale", [1e-3, 0.2, 40.0])
def test_scaling_geometry_and_rho(scale):
    rng = np.random.default_rng(6)
    points, normals = fc_sphere_grasp(rng, 3, mu=0.6)
    center = np.array([0.001, 0.0, 0.002])
    base = grasp_quality(points, normals, 0.6, center_of_mass=center, rho=0.05)
    q = grasp_quality(scale * points, normals, 0.6, center_of_mass=scale * center,
                      rho=scale * 0.05)
    assert q.epsilon_l1 == pytest.approx(base.epsilon_l1, rel=1e-9)
    assert q.epsilon_linf == pytest.approx(base.epsilon_linf, rel=1e-9)


# ----------------------------------------------------------------------------- monotonicity


def test_epsilon_grows_with_friction():
    rng = np.random.default_rng(12)
    points, normals = fc_sphere_grasp(rng, 3, mu=0.3)
    values = [grasp_quality(points, normals, mu, center_of_mass=np.zeros(3), rho=0.05)
              for mu in (0.3, 0.5, 0.8, 1.2)]
    l1 = np.array([v.epsilon_l1 for v in values])
    linf = np.array([v.epsilon_linf for v in values])
    assert np.all(np.diff(l1) >= -1e-12) and l1[-1] > l1[0]
    assert np.all(np.diff(linf) >= -1e-12) and linf[-1] > linf[0]


def test_linf_between_l1_and_k_times_l1():
    rng = np.random.default_rng(7)
    for k in (3, 4, 5):
        points, normals = fc_sphere_grasp(rng, k)
        q = grasp_quality(points, normals, 0.5, center_of_mass=np.zeros(3), rho=0.05)
        assert q.epsilon_l1 <= q.epsilon_linf + 1e-12
        assert q.epsilon_linf <= k * q.epsilon_l1 + 1e-12


def test_six_contacts_finish():
    rng = np.random.default_rng(9)
    points, normals = fc_sphere_grasp(rng, 6)
    q = grasp_quality(points, normals, 0.5, center_of_mass=np.zeros(3), rho=0.05)
    assert q.force_closure and q.num_wrenches == 48
    assert q.epsilon_l1 <= q.epsilon_linf <= 6 * q.epsilon_l1


# ----------------------------------------------------------------------------- edge wrenches


def test_contact_wrenches_are_unit_normal_cone_edges():
    rng = np.random.default_rng(10)
    points, normals = sphere_grasp(rng, 3)
    mu = np.array([0.4, 0.0, 0.9])
    center, rho = np.array([0.01, 0.0, -0.01]), 0.07
    w = contact_wrenches(points, normals, mu, center_of_mass=center, rho=rho, num_edges=6)
    assert w.shape == (3, 6, 6)
    for i in range(3):
        force, torque = w[i, :, :3], w[i, :, 3:]
        np.testing.assert_allclose(force @ normals[i], 1.0, atol=1e-12)
        tangential = force - np.outer(force @ normals[i], normals[i])
        np.testing.assert_allclose(np.linalg.norm(tangential, axis=1), mu[i], atol=1e-12)
        np.testing.assert_allclose(torque, np.cross(points[i] - center, force) / rho,
                                   atol=1e-12)
    np.testing.assert_allclose(w[1], np.broadcast_to(w[1, 0], (6, 6)))  # μ = 0: one generator
    q = grasp_quality(points, normals, mu, center_of_mass=center, rho=rho, num_edges=6)
    assert q.num_wrenches == 13


def test_planar_contact_wrenches():
    points = np.array([[0.0, 0.02], [0.03, 0.0]])
    normals = np.array([[0.0, -1.0], [-1.0, 0.0]])
    w = contact_wrenches(points, normals, [0.5, 0.0], center_of_mass=np.zeros(2), rho=0.02,
                         planar=True)
    assert w.shape == (2, 2, 3)
    # contact 0: f = (±0.5, −1), τ = x f_y − y f_x = −0.02·(±0.5) → /ρ = ∓0.5
    np.testing.assert_allclose(sorted(map(tuple, w[0])), [(-0.5, -1.0, 0.5), (0.5, -1.0, -0.5)],
                               atol=1e-12)
    np.testing.assert_allclose(w[1], [[-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]], atol=1e-12)


# ----------------------------------------------------------------------------- degenerate cases


def test_single_contact_is_not_force_closure():
    q = grasp_quality([[0.0, 0.0, 0.05]], [[0.0, 0.0, -1.0]], 0.8, center_of_mass=np.zeros(3),
                      rho=0.05)
    assert not q.force_closure and q.epsilon_l1 == 0.0 and q.num_wrenches == 8


def test_coplanar_frictionless_contacts_rank_deficient():
    """Points and normals in the plane z = 0: no f_z, τ_x or τ_y can be produced."""
    angles = np.linspace(0.0, 2.0 * np.pi, 9)[:-1]
    points = np.stack((np.cos(angles), np.sin(angles), np.zeros(8)), axis=1) * 0.05
    normals = -points / 0.05
    tangent = np.stack((-np.sin(angles), np.cos(angles), np.zeros(8)), axis=1)
    normals = (normals + 0.3 * tangent) / math.sqrt(1.09)
    q = grasp_quality(points, normals, 0.0, center_of_mass=np.zeros(3), rho=0.05)
    assert not q.force_closure and q.epsilon_l1 == 0.0 and q.epsilon_linf == 0.0


def test_collinear_contacts_with_friction_rank_deficient():
    points = np.array([[-0.05, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.0, 0.0]])
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    q = grasp_quality(points, normals, 0.9, center_of_mass=np.zeros(3), rho=0.05)
    assert not q.force_closure


def test_origin_on_the_boundary_is_not_force_closure():
    """Nguyen exactly at the cone boundary (α = atan μ): ε = 0 up to rounding."""
    mu = 0.5
    points, normals = nguyen_pair(math.atan(mu), mirrored=True)
    q = grasp_quality(points, normals, mu, center_of_mass=np.array([0.04, 0.0]), rho=0.05,
                      planar=True)
    assert not q.force_closure


def test_tolerance_sets_the_force_closure_threshold():
    points = np.array([[-1.0, 0.0], [1.0, 0.0]])
    normals = np.array([[1.0, 0.0], [-1.0, 0.0]])
    eps1 = 0.5 / math.sqrt(0.25 + 2.0)
    kwargs = {"center_of_mass": np.zeros(2), "rho": 1.0, "planar": True}
    assert grasp_quality(points, normals, 0.5, tolerance=0.9 * eps1, **kwargs).force_closure
    q = grasp_quality(points, normals, 0.5, tolerance=1.1 * eps1, **kwargs)
    assert not q.force_closure and q.epsilon_l1 == 0.0 and q.epsilon_linf == 0.0


# ----------------------------------------------------------------------------- qhull failures


def test_qhull_failure_retries_joggled_then_raises(monkeypatch):
    real = quality_module.ConvexHull
    calls: list[object] = []

    def flaky(points, qhull_options=None):
        calls.append(qhull_options)
        if qhull_options != "QJ":
            raise QhullError("simulated precision error")
        return real(points, qhull_options=qhull_options)

    monkeypatch.setattr(quality_module, "ConvexHull", flaky)
    mu, radius = 0.5, 0.03
    points = np.array([[-radius, 0.0], [radius, 0.0]])
    normals = np.array([[1.0, 0.0], [-1.0, 0.0]])
    kwargs = {"center_of_mass": np.zeros(2), "rho": radius, "planar": True}
    q = grasp_quality(points, normals, mu, **kwargs)
    assert "QJ" in calls and q.force_closure  # joggled facets: exact to ~1e-11
    assert q.epsilon_l1 == pytest.approx(mu / math.sqrt(mu**2 + 2.0), abs=1e-8)
    assert q.epsilon_linf == pytest.approx(mu / math.sqrt(mu**2 + 0.5), abs=1e-8)

    def broken(points, qhull_options=None):
        raise QhullError("simulated failure")

    monkeypatch.setattr(quality_module, "ConvexHull", broken)
    with pytest.raises(SolverError, match="qhull failed") as info:
        grasp_quality(points, normals, mu, **kwargs)
    assert isinstance(info.value.__cause__, QhullError)


# ----------------------------------------------------------------------------- bad input


GOOD = {"points": np.array([[-0.05, 0.0, 0.0], [0.05, 0.0, 0.0]]),
        "normals": np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])}


@pytest.mark.parametrize(("change", "error", "message"), [
    ({"normals": np.array([[np.nan, 0.0, 0.0], [-1.0, 0.0, 0.0]])}, GeometryError, "finite"),
    ({"normals": np.array([[2.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])}, GeometryError, "unit"),
    ({"points": np.array([[np.inf, 0.0, 0.0], [0.05, 0.0, 0.0]])}, GeometryError, "finite"),
    ({"points": np.zeros((3, 3))}, ProblemDefinitionError, "same shape"),
    ({"points": np.zeros((2, 2))}, ProblemDefinitionError, r"\(k, 3\)"),
    ({"points": np.zeros((0, 3)), "normals": np.zeros((0, 3))}, ProblemDefinitionError,
     "k >= 1"),
    ({"mu": -0.1}, ProblemDefinitionError, "mu must be finite and >= 0"),
    ({"mu": [0.5, 0.5, 0.5]}, ProblemDefinitionError, r"shape \(2,\)"),
    ({"mu": np.nan}, ProblemDefinitionError, "mu"),
    ({"rho": 0.0}, ProblemDefinitionError, "rho must be finite and > 0"),
    ({"rho": -1.0}, ProblemDefinitionError, "rho"),
    ({"center_of_mass": np.zeros(2)}, ProblemDefinitionError, "center_of_mass"),
    ({"center_of_mass": np.array([np.nan, 0.0, 0.0])}, GeometryError, "center_of_mass"),
    ({"num_edges": 2}, ProblemDefinitionError, "at least 3 edges"),
    ({"num_edges": 4.0}, ProblemDefinitionError, "integer"),
    ({"torsional_mu": -0.01}, ProblemDefinitionError, "torsional_mu"),
    ({"tolerance": -1.0}, ProblemDefinitionError, "tolerance"),
])
def test_bad_input(change, error, message):
    kwargs = {"points": GOOD["points"], "normals": GOOD["normals"], "mu": 0.5,
              "center_of_mass": np.zeros(3), "rho": 0.05}
    kwargs.update(change)
    with pytest.raises(error, match=message) as info:
        grasp_quality(kwargs.pop("points"), kwargs.pop("normals"), kwargs.pop("mu"), **kwargs)
    assert isinstance(info.value, InputError) and isinstance(info.value, ValueError)


def test_bad_planar_input():
    points = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    tilted = np.array([[0.8, 0.0, 0.6], [-1.0, 0.0, 0.0]])
    with pytest.raises(GeometryError, match="x–y plane"):
        grasp_quality(points, tilted, 0.5, center_of_mass=np.zeros(3), rho=0.05, planar=True)
    with pytest.raises(ProblemDefinitionError, match="planar"):
        grasp_quality(points, np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]), 0.5,
                      center_of_mass=np.zeros(3), rho=0.05, planar=True, torsional_mu=0.01)


def test_nearly_unit_normals_are_renormalised():
    points, normals = fc_sphere_grasp(np.random.default_rng(14), 3)
    exact = grasp_quality(points, normals, 0.5, center_of_mass=np.zeros(3), rho=0.05)
    q = grasp_quality(points, normals * (1.0 + 5e-4), 0.5, center_of_mass=np.zeros(3),
                      rho=0.05)
    assert q.epsilon_l1 == pytest.approx(exact.epsilon_l1, abs=1e-12)


# ----------------------------------------------------------------------------- Grasp facade


FACADE_POINTS, FACADE_NORMALS = fc_sphere_grasp(np.random.default_rng(13), 3)


def make_grasp(kind: ContactType = ContactType.POINT, torsion: float = 0.0) -> Grasp:
    points, normals = FACADE_POINTS, FACADE_NORMALS
    contacts = tuple(Contact(body=f"b{i}", point=p, normal=n, mu=0.5, type=kind,
                             torsional_mu=torsion) for i, (p, n) in enumerate(zip(points,
                                                                                   normals,
                                                                                   strict=True)))
    return Grasp(id="g", joint_values={}, contacts=contacts,
                 object=GraspObject(name="ball", center_of_mass=(0.0, 0.0, 0.0), rho=0.05))


def test_quality_of_grasp_and_batch():
    points, normals = FACADE_POINTS, FACADE_NORMALS
    expected = grasp_quality(points, normals, 0.5, center_of_mass=np.zeros(3), rho=0.05)
    assert quality_of_grasp(make_grasp()) == expected
    soft = quality_of_grasp(make_grasp(ContactType.SOFT, 0.002))
    assert soft.num_wrenches == 30 and soft.epsilon_l1 >= expected.epsilon_l1 - 1e-12
    assert grasp_qualities([make_grasp(), make_grasp()]) == [expected, expected]
    fewer = quality_of_grasp(make_grasp(), num_edges=4)
    assert fewer.num_wrenches == 12 and fewer.epsilon_l1 <= expected.epsilon_l1


def test_to_dict_is_json():
    q = quality_of_grasp(make_grasp())
    data = json.loads(json.dumps(q.to_dict()))
    assert data == {"force_closure": True, "epsilon_l1": q.epsilon_l1,
                    "epsilon_linf": q.epsilon_linf, "num_wrenches": 24, "dimension": 6}
    assert GraspQuality(**data) == q
