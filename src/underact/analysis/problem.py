r"""The quasistatic equilibrium problem of one grasp (paper eq 3–8), as an inspectable object.

Variables ``x = [β; a'; λ; s] ≥ 0``: contact amplitudes β (one per cone generator), free actuator
forces a' [N] (modes with unknown forces), joint-limit reactions λ [N·m | N] and upper-bound slacks
s [N]. The problem is

.. math::

    \min_x\ \|G β\|^2 \quad\text{s.t.}\quad
    H β + J_dᵀ R (a_0 + a') − L λ = −K(θ − θ_{rest})\quad\text{(joint equilibrium, eq 7)}

with ``H = J_cᵀ D`` (hand map of the generators), ``G`` the grasp map with torque rows divided by
ρ, ``J_d = ∂L/∂θ`` the tendon Jacobian, ``R`` the actuator→tendon ratios, ``L`` the limit
directions (``+e_j`` at a lower limit, ``−e_j`` at an upper one), plus

* ``GivenTension``: ``a' `` absent, ``a_0`` = the given forces;
* ``TotalTension``: ``a_0 = 0``, row ``Σ a' = total``;
* ``TensionBounds``: ``a_0 = lower``, rows ``a'_k + s_k = upper_k − lower_k`` for finite upper.

Scaling. The actuation scale F [N] is ``Σ_t δ_t + Σ_j |τ_spring,j|/ℓ_j`` with the tendon tensions
δ implied by the given forces (``GivenTension``), by ``total`` times the largest column sum of R
(``TotalTension``), or by the finite upper bounds, else the lower bounds (``TensionBounds``);
ℓ_j = ρ for hinges and 1 m for slides. Joint rows are divided by ``ℓ_j F``, the other rows and
the objective by F, so every tolerance in :class:`~underact.tolerances.Tolerances` is relative.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from underact.analysis.actuation import ActuationBlocks, ActuationMode, build_actuation_blocks
from underact.exceptions import ProblemDefinitionError
from underact.mechanics import ContactMaps, build_contact_maps
from underact.model.grasp import Grasp
from underact.model.hand import Hand, HandKinematics
from underact.solvers.base import NonnegativeQP
from underact.tolerances import DEFAULT_TOLERANCES, Tolerances
from underact.typed import BoolArray, FloatArray, IntArray

__all__ = ["EquilibriumProblem", "VariableLayout", "assemble_equilibrium_problem",
           "build_equilibrium_problem", "build_equilibrium_problems"]

DEFAULT_FRICTION_EDGES = 8


@dataclass(frozen=True, slots=True, kw_only=True)
class VariableLayout:
    """Where each block of x lives (slices into the (n,) variable vector)."""

    beta: slice
    actuator: slice
    limit: slice
    slack: slice


@dataclass(frozen=True, slots=True, kw_only=True)
class EquilibriumProblem:
    """Everything needed to solve and to interpret one grasp's equilibrium QP.

    Attributes
    ----------
    grasp_id
        Grasp identifier.
    qp
        The scaled canonical problem handed to a backend.
    mode
        ``"given"``, ``"total"`` or ``"bounds"``.
    actuation_scale
        F [N], see the module docstring.
    joint_row_length
        (nv,) float, ℓ_j [m]: ρ for hinges, 1 for slides.
    layout
        Variable blocks.
    actuator_offset
        (n_actuator,) float, [N]: a_0 (given forces or lower bounds; zeros for ``total``).
    tendon_ratio
        (n_tendon, n_actuator) float, R.
    limit_joint, limit_sign
        (n_limit,) int: joint index and +1 (lower limit) / −1 (upper limit) of each reaction.
    generators
        (g, 6) float, world: cone generators [force; moment about contact point].
    contact_index
        (g,) int: contact of each generator.
    contact_points, contact_normals
        (k, 3) float, world [m] / unit.
    object_center
        (3,) float, [m], world: reference point of the residual wrench.
    rho
        [m], torque scaling length.
    contact_bodies, joint_names, tendon_names, actuator_names
        Names, in the orders used by every array above.
    tolerances
        The tolerances the problem was scaled for.
    """

    grasp_id: str
    qp: NonnegativeQP
    mode: str
    actuation_scale: float
    joint_row_length: FloatArray
    layout: VariableLayout
    actuator_offset: FloatArray
    tendon_ratio: FloatArray
    limit_joint: IntArray
    limit_sign: FloatArray
    generators: FloatArray
    contact_index: IntArray
    contact_points: FloatArray
    contact_normals: FloatArray
    object_center: FloatArray
    rho: float
    contact_bodies: tuple[str, ...]
    joint_names: tuple[str, ...]
    tendon_names: tuple[str, ...]
    actuator_names: tuple[str, ...]
    tolerances: Tolerances

    @property
    def num_joints(self) -> int:
        """Nv."""
        return int(self.joint_row_length.shape[0])


def build_equilibrium_problem(
    hand: Hand,
    grasp: Grasp,
    *,
    actuation: ActuationMode,
    friction_edges: int = DEFAULT_FRICTION_EDGES,
    tolerances: Tolerances = DEFAULT_TOLERANCES,
) -> EquilibriumProblem:
    """Build the equilibrium QP of ``grasp`` performed by ``hand`` (paper eq 7–8).

    Raises
    ------
    ModelError
        Unknown joint, body or actuator names.
    ProblemDefinitionError
        Inconsistent actuation (bounds, zero actuation) or bad contacts.
    """
    return build_equilibrium_problems(hand, [grasp], actuation=actuation,
                                      friction_edges=friction_edges, tolerances=tolerances)[0]


def build_equilibrium_problems(
    hand: Hand,
    grasps: Sequence[Grasp],
    *,
    actuation: ActuationMode,
    friction_edges: int = DEFAULT_FRICTION_EDGES,
    tolerances: Tolerances = DEFAULT_TOLERANCES,
) -> list[EquilibriumProblem]:
    """Build the QPs of many grasps of one hand; the contact algebra runs once for all.

    Raises
    ------
    ModelError
        Unknown joint, body or actuator names.
    ProblemDefinitionError
        Inconsistent actuation (bounds, zero actuation) or bad contacts.
    """
    if not grasps:
        return []
    kinematics = [_grasp_kinematics(hand, g, tolerances) for g in grasps]
    contacts = [c for g in grasps for c in g.contacts]
    counts = np.array([len(g.contacts) for g in grasps])
    centers = np.repeat(np.array([g.object.center_of_mass for g in grasps]), counts, axis=0)
    maps = build_contact_maps(
        normals=np.array([c.normal for c in contacts]),
        points=np.array([c.point for c in contacts]),
        mu=np.array([c.mu for c in contacts]),
        torsional_mu=np.array([c.torsional_mu for c in contacts]),
        jacobians=np.concatenate([k.contact_jacobians for k in kinematics]),
        object_centers=centers, rhos=np.repeat([g.object.rho for g in grasps], counts),
        num_edges=friction_edges)
    blocks = build_actuation_blocks(actuation, hand.actuator_names, hand.actuation.tendon_ratio)
    context = _HandContext.of(hand, tolerances)
    contact_bounds = np.concatenate(([0], np.cumsum(counts)))
    generator_bounds = np.searchsorted(maps.contact_index, contact_bounds)
    return [
        _problem_from_maps(grasp, kin, maps, slice(c0, c1), slice(g0, g1), blocks, context)
        for grasp, kin, (c0, c1), (g0, g1) in zip(
            grasps, kinematics, pairwise(contact_bounds), pairwise(generator_bounds),
            strict=True)
    ]


def _grasp_kinematics(hand: Hand, grasp: Grasp, tolerances: Tolerances) -> HandKinematics:
    q = hand.joint_vector(grasp.joint_values, what=f"grasp {grasp.id!r}")
    return hand.compute_kinematics(
        q, base_pose=grasp.base_pose, contact_bodies=[c.body for c in grasp.contacts],
        contact_points=grasp.contact_points, limit_tolerance=tolerances.limit_contact)


@dataclass(frozen=True, slots=True)
class _HandContext:
    """Per-hand constants of the assembly."""

    is_slide: BoolArray
    tendon_ratio: FloatArray
    names: tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]
    tolerances: Tolerances

    @classmethod
    def of(cls, hand: Hand, tolerances: Tolerances) -> _HandContext:
        return cls(np.array([t == "slide" for t in hand.joint_types]),
                   hand.actuation.tendon_ratio,
                   (hand.joint_names, hand.tendon_names, hand.actuator_names), tolerances)


def assemble_equilibrium_problem(
    *,
    grasp_id: str,
    kinematics: HandKinematics,
    contact_bodies: tuple[str, ...],
    contact_points: FloatArray,
    contact_normals: FloatArray,
    mu: FloatArray,
    torsional_mu: FloatArray,
    object_center: FloatArray,
    rho: float,
    is_slide: BoolArray,
    tendon_ratio: FloatArray,
    names: tuple[Sequence[str], Sequence[str], Sequence[str]],
    actuation: ActuationMode,
    friction_edges: int = DEFAULT_FRICTION_EDGES,
    tolerances: Tolerances = DEFAULT_TOLERANCES,
) -> EquilibriumProblem:
    """Assemble one QP from posture quantities (no MuJoCo call), e.g. from a closing simulator.

    Parameters are those of :class:`EquilibriumProblem`; ``kinematics`` comes from
    :meth:`Hand.compute_kinematics`; ``names`` is (joint, tendon, actuator) names.
    """
    k = contact_points.shape[0]
    maps = build_contact_maps(
        normals=contact_normals, points=contact_points, mu=mu, torsional_mu=torsional_mu,
        jacobians=kinematics.contact_jacobians,
        object_centers=np.broadcast_to(object_center, (k, 3)), rhos=np.full(k, float(rho)),
        num_edges=friction_edges)
    joint_names, tendon_names, actuator_names = (tuple(n) for n in names)
    blocks = build_actuation_blocks(actuation, actuator_names, tendon_ratio)
    context = _HandContext(is_slide, tendon_ratio, (joint_names, tendon_names, actuator_names),
                           tolerances)
    part = _GraspPart(grasp_id, contact_bodies, contact_points,
                      np.asarray(object_center, dtype=float), float(rho))
    return _problem_from_maps(part, kinematics, maps, slice(0, k),
                              slice(0, maps.generators.shape[0]), blocks, context)


@dataclass(frozen=True, slots=True)
class _GraspPart:
    """The grasp fields the assembly reads (a Grasp or the same from raw arrays)."""

    id: str
    bodies: tuple[str, ...]
    contact_points: FloatArray
    center_of_mass: FloatArray
    rho: float


def _problem_from_maps(grasp: Grasp | _GraspPart, kinematics: HandKinematics,
                       maps: ContactMaps, contacts: slice, columns: slice,
                       blocks: ActuationBlocks, context: _HandContext) -> EquilibriumProblem:
    """One grasp's QP from its slice of the stacked contact maps (module docstring)."""
    if isinstance(grasp, Grasp):
        grasp = _GraspPart(grasp.id, tuple(c.body for c in grasp.contacts),
                           grasp.contact_points, grasp.object.center_of_mass, grasp.object.rho)
    spring = kinematics.spring_torque
    row_length = np.where(context.is_slide, 1.0, grasp.rho)
    if not blocks.tension_floor > 0 and not np.any(spring):
        raise ProblemDefinitionError(
            f"grasp {grasp.id!r}: the actuation admits the trivial all-zero solution (no tendon "
            "force is required and the springs are at rest); give a tension, a total tension "
            "or a positive lower bound")
    scale = blocks.tension_scale + float(np.sum(np.abs(spring) / row_length))
    limit_joint, limit_sign = _limit_reactions(kinematics)
    layout = _layout(columns.stop - columns.start, blocks, limit_joint.shape[0])
    tendon_torque_map = kinematics.tendon_jacobian.T @ context.tendon_ratio  # (nv, n_act) [m]
    equality = np.zeros((spring.shape[0] + blocks.extra_rhs.shape[0], layout.slack.stop))
    _fill_equality(equality, maps.hand_map[:, columns], tendon_torque_map, limit_joint,
                   limit_sign, blocks, layout)
    rhs = np.concatenate((spring - tendon_torque_map @ blocks.offset, blocks.extra_rhs))
    row_scale = np.concatenate((1.0 / (row_length * scale),
                                np.full(blocks.extra_rhs.shape[0], 1.0 / scale)))
    objective = np.zeros((6, layout.slack.stop))
    objective[:, layout.beta] = maps.grasp_map[:, columns] * (1.0 / scale)
    tolerances = context.tolerances
    qp = NonnegativeQP(
        objective_matrix=objective, equality_matrix=equality * row_scale[:, None],
        equality_rhs=rhs * row_scale, feasibility_tol=tolerances.feasibility_rel,
        certificate_bound=tolerances.certificate_force_ratio * scale)
    joint_names, tendon_names, actuator_names = context.names
    return EquilibriumProblem(
        grasp_id=grasp.id, qp=qp, mode=blocks.mode, actuation_scale=scale,
        joint_row_length=row_length, layout=layout, actuator_offset=blocks.offset,
        tendon_ratio=context.tendon_ratio, limit_joint=limit_joint, limit_sign=limit_sign,
        generators=maps.generators[columns],
        contact_index=maps.contact_index[columns] - contacts.start,
        contact_points=grasp.contact_points, contact_normals=maps.normals[contacts],
        object_center=np.asarray(grasp.center_of_mass, dtype=float), rho=float(grasp.rho),
        contact_bodies=grasp.bodies, joint_names=joint_names, tendon_names=tendon_names,
        actuator_names=actuator_names, tolerances=tolerances)


def _layout(n_beta: int, blocks: ActuationBlocks, n_limit: int) -> VariableLayout:
    a = n_beta + blocks.num_free
    lim = a + n_limit
    return VariableLayout(beta=slice(0, n_beta), actuator=slice(n_beta, a),
                          limit=slice(a, lim), slack=slice(lim, lim + blocks.slack_rows.shape[0]))


def _fill_equality(equality: FloatArray, hand_map: FloatArray, tendon_torque_map: FloatArray,
                   limit_joint: IntArray, limit_sign: FloatArray, blocks: ActuationBlocks,
                   layout: VariableLayout) -> None:
    """Unscaled rows: joint equilibrium (nv), then normalisation / upper-bound rows."""
    nv = hand_map.shape[0]
    equality[:nv, layout.beta] = hand_map
    if blocks.num_free:
        equality[:nv, layout.actuator] = tendon_torque_map
        equality[nv:, layout.actuator] = blocks.extra_actuator
    equality[limit_joint, layout.limit.start + np.arange(limit_joint.shape[0])] = -limit_sign
    n_slack = blocks.slack_rows.shape[0]
    if n_slack:
        rows = equality.shape[0] - n_slack + np.arange(n_slack)
        equality[rows, layout.slack.start + np.arange(n_slack)] = 1.0


_NO_LIMITS = (np.zeros(0, dtype=np.intp), np.zeros(0))
for _empty in _NO_LIMITS:
    _empty.setflags(write=False)


def _limit_reactions(kinematics: HandKinematics) -> tuple[IntArray, FloatArray]:
    if not (kinematics.at_lower_limit.any() or kinematics.at_upper_limit.any()):
        return _NO_LIMITS
    lower = np.flatnonzero(kinematics.at_lower_limit)
    upper = np.flatnonzero(kinematics.at_upper_limit)
    joints = np.concatenate((lower, upper)).astype(np.intp)
    signs = np.concatenate((np.ones(lower.size), -np.ones(upper.size)))
    return joints, signs
