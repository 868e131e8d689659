r"""Grasp wrench space (GWS) quality: force closure and the Ferrari–Canny ε, L1 and L∞.

Edge wrenches are the cone generators with unit normal force as object wrenches about the
centre of mass, torque over ρ: spatial ones exactly as the equilibrium analysis builds them
(:mod:`underact.mechanics`), d = 6; planar ones ``n ± μ t``, ``t = (−n_y, n_x)``, as
``(f_x, f_y, τ_z/ρ)``, d = 3. ``W_1 = conv(∪_i E_i)`` (Σ normal forces ≤ 1) and
``W_∞ = ⊕_i conv({0} ∪ E_i)`` (each normal force ≤ 1); ε is the distance from the origin to the
nearest facet, 0 unless the origin is strictly inside, and force closure is ``ε_1 > tolerance``.
``W_1 ⊆ W_∞ ⊆ k W_1``, so ``ε_1 ≤ ε_∞ ≤ k ε_1``. Conventions and costs: ``docs/quality.md``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from underact.exceptions import GeometryError, ProblemDefinitionError, SolverError
from underact.mechanics import build_contact_generators, build_grasp_map, compute_contact_frames
from underact.model.grasp import NORMAL_UNIT_TOL, Grasp
from underact.typed import FloatArray, IntArray

__all__ = ["MAX_SUPPORT_ROUNDS", "RANK_RTOL", "SUPPORT_BATCH", "SUPPORT_GAP_RTOL",
           "GraspQuality", "contact_wrenches", "grasp_qualities", "grasp_quality",
           "quality_of_grasp"]

RANK_RTOL = 1e-10
"""A wrench set is flat when its smallest centred singular value is ≤ ``RANK_RTOL × σ_max``."""

SUPPORT_GAP_RTOL = 1e-11
"""ε_∞ is certified to ``SUPPORT_GAP_RTOL × R``, R = Σ_i max_k |w_ik| (a bound on |W_∞|)."""

SUPPORT_BATCH = 6
"""ε_∞ refinement: support points of this many nearest facets join the inner hull per round."""

MAX_SUPPORT_ROUNDS = 500
"""Safety cap on the ε_∞ refinement rounds (each adds a vertex of W_∞; typical 10–60)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class GraspQuality:
    """Force closure and ε of one grasp.

    Attributes
    ----------
    force_closure
        True when the origin is strictly inside the GWS: ``epsilon_l1 > tolerance``.
    epsilon_l1
        [N per N of total normal force, dimensionless]: inradius about the origin of the L1 GWS
        (Σ normal forces ≤ 1); 0.0 when not in force closure.
    epsilon_linf
        [N per N of largest normal force, dimensionless]: the same for the L∞ GWS (every normal
        force ≤ 1); 0.0 when not in force closure. ``epsilon_l1 ≤ epsilon_linf``. None when
        not computed (``linf=False``: it costs ≈ 10× the L1 part).
    num_wrenches
        Number of distinct edge wrenches (cone generators) over all contacts.
    dimension
        6 (spatial: force, torque/ρ) or 3 (planar: f_x, f_y, τ_z/ρ).
    """

    force_closure: bool
    epsilon_l1: float
    epsilon_linf: float | None
    num_wrenches: int
    dimension: int

    def to_dict(self) -> dict[str, object]:
        """Plain JSON-ready fields."""
        return asdict(self)


@dataclass(frozen=True, slots=True)
class _Contacts:
    """Validated contact data; s = 3 spatial, 2 planar (z dropped)."""

    points: FloatArray  # (k, s) [m], world
    normals: FloatArray  # (k, s) unit, world, hand → object
    mu: FloatArray  # (k,)
    torsional_mu: FloatArray  # (k,) [m]
    center: FloatArray  # (s,) [m], world
    rho: float  # [m]


def contact_wrenches(points: FloatArray, normals: FloatArray, mu: float | FloatArray, *,
                     center_of_mass: FloatArray, rho: float, num_edges: int = 8,
                     torsional_mu: float | FloatArray | None = None,
                     planar: bool = False, axes: FloatArray | None = None) -> FloatArray:
    """Edge wrenches of every contact, per unit normal force.

    Parameters
    ----------
    points
        (k, 3) float, [m], world (planar: (k, 2), or (k, 3) with z ignored): contact points.
    normals
        (k, 3) float, unit (to ``NORMAL_UNIT_TOL``, then renormalised), world, hand → object
        (planar: (k, 2), or (k, 3) with z ≈ 0).
    mu
        Scalar or (k,) float, ≥ 0: Coulomb coefficients.
    center_of_mass
        (3,) float, [m], world (planar: (2,) or (3,), z ignored): torque reference point.
    rho
        [m], > 0: characteristic length dividing the torques.
    num_edges
        m ≥ 3, friction polygon edges (spatial only; the planar cone is exact with 2 edges).
    torsional_mu
        None, scalar or (k,) float, [m], ≥ 0: soft-finger torsion (spatial only).
    planar
        Work in the x–y plane with wrenches (f_x, f_y, τ_z/ρ).
    axes
        (3, 3) float, world, spatial only: a rotation whose columns are the axes the friction
        polygons' tangents are chosen from — the hand base's (``Pose.rotation``), which makes
        ε independent of how the whole scene is placed in the world. None: the world axes
        (docs/conventions.md).

    Returns
    -------
    wrenches
        (k, e, d) float, dimensionless, world: d = 6 ``[f ; τ/ρ]`` or 3 ``(f_x, f_y, τ_z/ρ)``
        about the centre of mass; e is the most generators of any contact, and a contact with
        fewer repeats its first generator (which changes no hull).

    Raises
    ------
    ProblemDefinitionError
        Wrong shapes, μ < 0, ρ ≤ 0, num_edges < 3, torsion in planar mode.
    GeometryError
        Non-finite points or centre, non-unit or non-finite normals.
    """
    data = _validate(points, normals, mu, torsional_mu, center_of_mass, rho, planar)
    return _per_contact(*_edge_wrenches(data, num_edges, _axes(axes, planar)))


def grasp_quality(points: FloatArray, normals: FloatArray, mu: float | FloatArray, *,
                  center_of_mass: FloatArray, rho: float, num_edges: int = 8,
                  torsional_mu: float | FloatArray | None = None, planar: bool = False,
                  tolerance: float = 1e-9, linf: bool = True,
                  linf_min_epsilon_l1: float = 0.0,
                  axes: FloatArray | None = None) -> GraspQuality:
    """Force closure and ε (L1 and L∞) of a set of contacts.

    Parameters
    ----------
    points, normals, mu, center_of_mass, rho, num_edges, torsional_mu, planar, axes
        See :func:`contact_wrenches`.
    tolerance
        ≥ 0, dimensionless: force closure needs ``ε_1 > tolerance``.
    linf
        Also compute ε_∞ (else ``epsilon_linf`` is None).
    linf_min_epsilon_l1
        Compute ε_∞ only for grasps with ``ε_1 ≥`` this (None below it): a filter on ε_1 need
        not pay for ε_∞ of the grasps it drops.

    Returns
    -------
    quality
        :class:`GraspQuality`. A degenerate wrench set (fewer than d + 1 wrenches, or one
        whose affine hull has a width ≤ tolerance in some direction) is not in force closure.

    Raises
    ------
    ProblemDefinitionError
        Bad shapes or coefficients (see :func:`contact_wrenches`), tolerance < 0, ``axes`` not
        a rotation or given in planar mode.
    GeometryError
        Non-finite geometry, non-unit normals.
    SolverError
        qhull failed on a full-dimensional wrench set, also with joggled input.
    """
    tolerance = float(tolerance)
    if not (0.0 <= tolerance < np.inf):
        raise ProblemDefinitionError(f"tolerance must be finite and >= 0, got {tolerance}")
    data = _validate(points, normals, mu, torsional_mu, center_of_mass, rho, planar)
    wrenches, index = _edge_wrenches(data, num_edges, _axes(axes, planar))
    return _quality(wrenches, index, tolerance, linf, linf_min_epsilon_l1)


def quality_of_grasp(grasp: Grasp, *, num_edges: int = 8, tolerance: float = 1e-9,
                     linf: bool = True, linf_min_epsilon_l1: float = 0.0) -> GraspQuality:
    """Spatial :func:`grasp_quality` of a :class:`~underact.model.grasp.Grasp`.

    Uses its contact points, normals, μ, torsional μ, its object's centre of mass and ρ, and
    its hand base's axes for the friction polygons, as the equilibrium analysis does. Raises
    what :func:`grasp_quality` raises.
    """
    return grasp_quality(grasp.contact_points, grasp.contact_normals, grasp.contact_mu,
                         center_of_mass=grasp.object.center_of_mass, rho=grasp.object.rho,
                         num_edges=num_edges, torsional_mu=grasp.contact_torsional_mu,
                         tolerance=tolerance, linf=linf,
                         linf_min_epsilon_l1=linf_min_epsilon_l1,
                         axes=grasp.base_pose.rotation)


def grasp_qualities(grasps: Iterable[Grasp], *, num_edges: int = 8,
                    tolerance: float = 1e-9) -> list[GraspQuality]:
    """:func:`quality_of_grasp` of each grasp, in order."""
    return [quality_of_grasp(g, num_edges=num_edges, tolerance=tolerance) for g in grasps]


# ----------------------------------------------------------------------------- validation


def _validate(points: FloatArray, normals: FloatArray, mu: float | FloatArray,
              torsional_mu: float | FloatArray | None, center_of_mass: FloatArray,
              rho: float, planar: bool) -> _Contacts:
    """Check and normalise the inputs (see :func:`contact_wrenches`)."""
    p = _coordinates(points, "points", planar)
    n = _coordinates(normals, "normals", planar)
    if p.shape != n.shape:
        raise ProblemDefinitionError(f"points {np.shape(points)} and normals "
                                     f"{np.shape(normals)} must have the same shape")
    k = p.shape[0]
    n = _unit_normals(n, np.asarray(normals, dtype=float), planar)
    center = np.asarray(center_of_mass, dtype=float)
    allowed = ((2,), (3,)) if planar else ((3,),)
    if center.shape not in allowed:
        raise ProblemDefinitionError(f"center_of_mass has shape {center.shape}, expected "
                                     f"{'(2,) or (3,)' if planar else '(3,)'}")
    if not np.all(np.isfinite(center)):
        raise GeometryError(f"center_of_mass must be finite, got {center}")
    rho = float(rho)
    if not (0.0 < rho < np.inf):
        raise ProblemDefinitionError(f"rho must be finite and > 0 [m], got {rho}")
    torsion = _coefficients(0.0 if torsional_mu is None else torsional_mu, k, "torsional_mu")
    if planar and np.any(torsion):
        raise ProblemDefinitionError("torsional_mu must be 0 in planar mode: torsion about an "
                                     "in-plane normal has no (f_x, f_y, τ_z) component")
    return _Contacts(points=p, normals=n, mu=_coefficients(mu, k, "mu"), torsional_mu=torsion,
                     center=center[:p.shape[1]], rho=rho)


def _coordinates(values: FloatArray, what: str, planar: bool) -> FloatArray:
    """(k, 3) → spatial (k, 3); planar (k, 2) or (k, 3) → (k, 2)."""
    array = np.asarray(values, dtype=float)
    widths = (2, 3) if planar else (3,)
    if array.ndim != 2 or array.shape[0] < 1 or array.shape[1] not in widths:
        expected = "(k, 2) or (k, 3)" if planar else "(k, 3)"
        raise ProblemDefinitionError(f"{what} must have shape {expected} with k >= 1, "
                                     f"got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise GeometryError(f"{what} must be finite")
    return array[:, :2] if planar else array


def _unit_normals(normals: FloatArray, given: FloatArray, planar: bool) -> FloatArray:
    """Accept normals within NORMAL_UNIT_TOL of unit length (planar: and of the x–y plane)."""
    if planar and given.shape[1] == 3 and np.any(np.abs(given[:, 2]) > NORMAL_UNIT_TOL):
        raise GeometryError("planar normals must lie in the x–y plane (|n_z| <= "
                            f"{NORMAL_UNIT_TOL}), got n_z = {given[:, 2]}")
    norm = np.sqrt(np.einsum("ki,ki->k", normals, normals))
    bad = np.flatnonzero(np.abs(norm - 1.0) > NORMAL_UNIT_TOL)
    if bad.size:
        raise GeometryError(f"contact normals must be unit vectors (to {NORMAL_UNIT_TOL}); "
                            f"contact {int(bad[0])} has norm {norm[bad[0]]:.6g}")
    return np.asarray(normals / norm[:, None])


def _coefficients(value: float | FloatArray, k: int, what: str) -> FloatArray:
    """A scalar or (k,) coefficient as a (k,) array, finite and ≥ 0."""
    array = np.asarray(value, dtype=float)
    if array.shape not in ((), (k,)):
        raise ProblemDefinitionError(f"{what} must be a scalar or have shape ({k},), "
                                     f"got {array.shape}")
    if not np.all(np.isfinite(array) & (array >= 0.0)):
        raise ProblemDefinitionError(f"{what} must be finite and >= 0, got {array}")
    return np.broadcast_to(array, (k,)).copy()


# ----------------------------------------------------------------------------- wrenches


def _axes(axes: FloatArray | None, planar: bool) -> FloatArray | None:
    """``axes`` checked: None, or a (3, 3) rotation (spatial only)."""
    if axes is None:
        return None
    if planar:
        raise ProblemDefinitionError("axes choose spatial friction-polygon tangents; the planar "
                                     "cone has none")
    rotation = np.asarray(axes, dtype=float)
    if rotation.shape != (3, 3) or not np.all(np.isfinite(rotation)):
        raise ProblemDefinitionError(f"axes must be a finite (3, 3) rotation, got shape "
                                     f"{rotation.shape}")
    if not (np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6)
            and np.linalg.det(rotation) > 0):
        raise ProblemDefinitionError("axes must be a rotation: orthonormal columns, det +1")
    return rotation


def _edge_wrenches(data: _Contacts, num_edges: int,
                   axes: FloatArray | None) -> tuple[FloatArray, IntArray]:
    """(g, d) dimensionless edge wrenches about the centre of mass, and their (g,) contacts."""
    if isinstance(num_edges, bool) or not isinstance(num_edges, int | np.integer):
        raise ProblemDefinitionError(f"num_edges must be an integer, got {num_edges!r}")
    if num_edges < 3:
        raise ProblemDefinitionError(f"friction cones need at least 3 edges, got {num_edges}")
    if data.points.shape[1] == 2:
        return _planar_wrenches(data)
    frames = compute_contact_frames(data.normals, axes)
    generators, index = build_contact_generators(frames, data.mu, data.torsional_mu,
                                                 num_edges=int(num_edges))
    grasp_map = build_grasp_map(generators, data.points[index], data.center, data.rho)
    return np.ascontiguousarray(grasp_map.T), index


def _planar_wrenches(data: _Contacts) -> tuple[FloatArray, IntArray]:
    """Planar edges ``n ± μ t``, ``t = (−n_y, n_x)``; (g, 3) wrenches (f_x, f_y, τ_z/ρ)."""
    n = data.normals
    tangent = np.stack((-n[:, 1], n[:, 0]), axis=1)
    sign = np.array((1.0, -1.0))
    force = n[:, None, :] + sign[None, :, None] * data.mu[:, None, None] * tangent[:, None, :]
    keep = np.stack((np.ones(len(n), dtype=bool), data.mu > 0.0), axis=1)
    index = np.repeat(np.arange(len(n), dtype=np.intp), 2).reshape(keep.shape)[keep]
    force = force[keep]
    lever = data.points[index] - data.center
    torque = lever[:, 0] * force[:, 1] - lever[:, 1] * force[:, 0]
    return np.column_stack((force, torque / data.rho)), index


# ----------------------------------------------------------------------------- hulls


def _quality(wrenches: FloatArray, index: IntArray, tolerance: float, linf: bool,
             linf_min_epsilon_l1: float) -> GraspQuality:
    """ε_1 from the hull of all edges; ε_∞ by support-point refinement, only in force closure."""
    count, dimension = wrenches.shape
    epsilon_l1 = 0.0
    if _is_full_dimensional(wrenches, tolerance):
        epsilon_l1 = _origin_depth(_hull(wrenches).equations)
    if epsilon_l1 <= tolerance:
        return GraspQuality(force_closure=False, epsilon_l1=0.0, epsilon_linf=0.0,
                            num_wrenches=count, dimension=dimension)
    wanted = linf and epsilon_l1 >= linf_min_epsilon_l1
    epsilon_linf = _linf_depth(wrenches, _per_contact(wrenches, index)) if wanted else None
    return GraspQuality(force_closure=True, epsilon_l1=epsilon_l1, epsilon_linf=epsilon_linf,
                        num_wrenches=count, dimension=dimension)


def _is_full_dimensional(wrenches: FloatArray, tolerance: float) -> bool:
    """Whether conv(wrenches) can hold a ball of radius > tolerance.

    The hull lies in a slab of half-width σ_min about its centroid (σ_min the smallest singular
    value of the centred wrenches), so ε_1 ≤ σ_min: σ_min ≤ tolerance rules force closure out.
    """
    count, dimension = wrenches.shape
    if count <= dimension:
        return False
    sigma = np.linalg.svd(wrenches - wrenches.mean(axis=0), compute_uv=False)
    return bool(sigma[-1] > max(tolerance, RANK_RTOL * sigma[0]))


def _hull(points: FloatArray, *, merged: bool = True) -> ConvexHull:
    """Hull of full-dimensional points by qhull.

    ``merged``: qhull's default facet merging, the robust mode. Otherwise first tried without
    merging ("Q0", about twice as fast, for intermediate hulls only). Both fall back to joggled
    input ("QJ": facet planes exact to ~1e-11 of the point scale).
    """
    for options in ((None,) if merged else ("Q0", None)):
        try:
            return ConvexHull(points, qhull_options=options)
        except QhullError:
            continue
    try:
        return ConvexHull(points, qhull_options="QJ")
    except QhullError as error:
        raise SolverError(f"qhull failed on {points.shape[0]} points in {points.shape[1]}-D, "
                          "also with joggled input (QJ)") from error


def _origin_depth(equations: FloatArray) -> float:
    """Distance from the origin to the nearest facet plane; 0 if the origin is not inside.

    qhull's facet equations are ``a·x + b ≤ 0`` inside with |a| = 1, so the distance is −b.
    """
    return max(0.0, -float(np.max(equations[:, -1])))


def _per_contact(wrenches: FloatArray, index: IntArray) -> FloatArray:
    """(k, e, d) wrenches by contact, short contacts padded with their first generator."""
    counts = np.bincount(index)
    first = np.concatenate(([0], np.cumsum(counts)[:-1]))
    slot = np.arange(int(counts.max()))[None, :]
    return np.asarray(wrenches[first[:, None] + np.minimum(slot, counts[:, None] - 1)])


def _linf_depth(wrenches: FloatArray, by_contact: FloatArray) -> float:
    """ε_∞ = inradius about the origin of ``W_∞ = ⊕_i conv({0} ∪ E_i)``, certified.

    ``Q = conv(points) ⊆ W_∞`` starts from the edges and W_∞'s support points along ±axes.
    For a facet of Q (unit normal a, distance b) ``ε(Q) ≤ ε_∞ ≤ h(a)``, with
    ``h(a) = Σ_i max(0, max_k a·w_ik)`` the support function of W_∞. When the nearest facet
    has ``h(a) − b ≤ SUPPORT_GAP_RTOL × R`` (R = Σ_i max_k |w_ik| bounds |W_∞|), b is ε_∞;
    otherwise the support points of the SUPPORT_BATCH nearest facets (vertices of W_∞ beyond
    them) join Q. Every round adds a new vertex of W_∞ (or ends), so the loop ends.
    """
    dimension = wrenches.shape[1]
    gap = SUPPORT_GAP_RTOL * float(np.sum(np.max(np.linalg.norm(by_contact, axis=2), axis=1)))
    axes = np.vstack((np.eye(dimension), -np.eye(dimension)))
    points = np.vstack((wrenches, _support_points(by_contact, axes)))
    merged = False  # unmerged qhull while refining; the certificate is rechecked merged
    for _ in range(MAX_SUPPORT_ROUNDS):
        hull = _hull(points, merged=merged)
        offsets = hull.equations[:, -1]
        nearest = np.argsort(offsets)[::-1][:SUPPORT_BATCH]
        normals, depths = hull.equations[nearest, :-1], -offsets[nearest]
        support = _support_points(by_contact, normals)
        excess = np.einsum("qd,qd->q", normals, support) - depths
        fresh = _fresh_rows(support[excess > gap], points)
        done = bool(excess[0] <= gap) or len(fresh) == 0  # certified, or at rounding level
        if done and merged:
            return max(0.0, float(depths[0]))
        merged = done
        points = np.vstack((points[hull.vertices], fresh))
    raise SolverError(f"epsilon_linf did not converge in {MAX_SUPPORT_ROUNDS} rounds")


def _support_points(by_contact: FloatArray, directions: FloatArray) -> FloatArray:
    """(q, d) points of W_∞ maximising ``direction · w``: each contact's best of {0} ∪ E_i.

    Parameters
    ----------
    by_contact
        (k, e, d) float, dimensionless: edge wrenches by contact.
    directions
        (q, d) float: query directions.
    """
    score = np.einsum("ked,qd->qke", by_contact, directions)
    best = np.argmax(score, axis=2)  # (q, k)
    active = np.take_along_axis(score, best[:, :, None], axis=2)[:, :, 0] > 0.0
    chosen = by_contact[np.arange(by_contact.shape[0])[None, :], best]  # (q, k, d)
    return np.asarray(np.einsum("qk,qkd->qd", active, chosen))


def _fresh_rows(candidates: FloatArray, existing: FloatArray) -> FloatArray:
    """(c', d) distinct rows of ``candidates`` (c, d) that are not rows of ``existing``."""
    known = np.all(candidates[:, None, :] == existing[None, :, :], axis=2).any(axis=1)
    return np.unique(candidates[~known], axis=0)
