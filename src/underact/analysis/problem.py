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

import numpy as np

from underact.analysis.actuation import (
    ActuationMode,
    GivenTension,
    TensionBounds,
    TotalTension,
    resolve_forces,
)
from underact.exceptions import ProblemDefinitionError
from underact.mechanics import (
    build_contact_generators,
    build_grasp_map,
    build_hand_map,
    compute_contact_frames,
)
from underact.model.grasp import Grasp
from underact.model.hand import Hand, HandKinematics
from underact.solvers.base import NonnegativeQP
from underact.tolerances import DEFAULT_TOLERANCES, Tolerances
from underact.typed import BoolArray, FloatArray, IntArray

__all__ = ["EquilibriumProblem", "VariableLayout", "build_equilibrium_problem",
           "assemble_equilibrium_problem"]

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
        """nv."""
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
    q = hand.joint_vector(grasp.joint_values, what=f"grasp {grasp.id!r}")
    kinematics = hand.compute_kinematics(
        q, base_pose=grasp.base_pose, contact_bodies=[c.body for c in grasp.contacts],
        contact_points=grasp.contact_points, limit_tolerance=tolerances.limit_contact)
    return assemble_equilibrium_problem(
        grasp_id=grasp.id,
        kinematics=kinematics,
        contact_bodies=tuple(c.body for c in grasp.contacts),
        contact_points=grasp.contact_points,
        contact_normals=grasp.contact_normals,
        mu=np.array([c.mu for c in grasp.contacts]),
        torsional_mu=np.array([c.torsional_mu for c in grasp.contacts]),
        object_center=grasp.object.center_of_mass,
        rho=grasp.object.rho,
        is_slide=np.array([t == "slide" for t in hand.joint_types]),
        tendon_ratio=hand.actuation.tendon_ratio,
        names=(hand.joint_names, hand.tendon_names, hand.actuator_names),
        actuation=actuation,
        friction_edges=friction_edges,
        tolerances=tolerances,
    )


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
    """Assemble the QP from posture quantities (no MuJoCo call; vectorised over contacts).

    Parameters are those of :class:`EquilibriumProblem`; ``kinematics`` comes from
    :meth:`Hand.compute_kinematics`; ``names`` is (joint, tendon, actuator) names.
    """
    joint_names, tendon_names, actuator_names = (tuple(n) for n in names)
    frames = compute_contact_frames(contact_normals)
    generators, contact_index = build_contact_generators(
        frames, mu, torsional_mu, num_edges=friction_edges)
    grasp_map = build_grasp_map(generators, contact_points[contact_index], object_center, rho)
    hand_map = build_hand_map(generators, contact_index, kinematics.contact_jacobians)
    row_length = np.where(is_slide, 1.0, rho)
    limit_joint, limit_sign = _limit_reactions(kinematics)
    spring = kinematics.spring_torque
    tendon_torque_map = kinematics.tendon_jacobian.T @ tendon_ratio  # (nv, n_actuator) [m]
    blocks = _actuation_blocks(actuation, actuator_names, tendon_ratio)
    scale = blocks.tension_scale + float(np.sum(np.abs(spring) / row_length))
    if not blocks.tension_floor > 0 and not np.any(spring):
        raise ProblemDefinitionError(
            f"grasp {grasp_id!r}: the actuation admits the trivial all-zero solution (no tendon "
            "force is required and the springs are at rest); give a tension, a total tension "
            "or a positive lower bound")
    n_beta, n_act, n_lim = generators.shape[0], blocks.num_free, limit_joint.shape[0]
    n_slack = blocks.slack_rows.shape[0]
    layout = VariableLayout(
        beta=slice(0, n_beta), actuator=slice(n_beta, n_beta + n_act),
        limit=slice(n_beta + n_act, n_beta + n_act + n_lim),
        slack=slice(n_beta + n_act + n_lim, n_beta + n_act + n_lim + n_slack))
    n = layout.slack.stop
    nv = spring.shape[0]
    joint_rows = np.zeros((nv, n))
    joint_rows[:, layout.beta] = hand_map
    if n_act:
        joint_rows[:, layout.actuator] = tendon_torque_map
    joint_rows[limit_joint, layout.limit.start + np.arange(n_lim)] = -limit_sign
    joint_rhs = spring - tendon_torque_map @ blocks.offset
    joint_scale = 1.0 / (row_length * scale)
    extra_rows = np.zeros((blocks.extra_rhs.shape[0], n))
    extra_rows[:, layout.actuator] = blocks.extra_actuator
    extra_rows[np.arange(n_slack) + blocks.extra_rhs.shape[0] - n_slack,
               layout.slack.start + np.arange(n_slack)] = 1.0
    objective = np.zeros((6, n))
    objective[:, layout.beta] = grasp_map / scale
    qp = NonnegativeQP(
        objective_matrix=objective,
        equality_matrix=np.vstack((joint_rows * joint_scale[:, None], extra_rows / scale)),
        equality_rhs=np.concatenate((joint_rhs * joint_scale, blocks.extra_rhs / scale)),
        feasibility_tol=tolerances.feasibility_rel,
        certificate_bound=tolerances.certificate_force_ratio * scale,
    )
    return EquilibriumProblem(
        grasp_id=grasp_id, qp=qp, mode=blocks.mode, actuation_scale=scale,
        joint_row_length=row_length, layout=layout, actuator_offset=blocks.offset,
        tendon_ratio=tendon_ratio, limit_joint=limit_joint, limit_sign=limit_sign,
        generators=generators, contact_index=contact_index, contact_points=contact_points,
        contact_normals=frames[:, :, 0], object_center=np.asarray(object_center, dtype=float),
        rho=float(rho), contact_bodies=contact_bodies, joint_names=joint_names,
        tendon_names=tendon_names, actuator_names=actuator_names, tolerances=tolerances)


def _limit_reactions(kinematics: HandKinematics) -> tuple[IntArray, FloatArray]:
    lower = np.flatnonzero(kinematics.at_lower_limit)
    upper = np.flatnonzero(kinematics.at_upper_limit)
    joints = np.concatenate((lower, upper)).astype(np.intp)
    signs = np.concatenate((np.ones(lower.size), -np.ones(upper.size)))
    return joints, signs


@dataclass(frozen=True, slots=True)
class _ActuationBlocks:
    mode: str
    num_free: int
    offset: FloatArray  # (n_actuator,) a_0 [N]
    extra_actuator: FloatArray  # (r, n_free) coefficients of a' in the extra rows
    extra_rhs: FloatArray  # (r,) [N]
    slack_rows: IntArray  # actuators with a finite upper bound (last rows of the extra block)
    tension_scale: float  # [N]
    tension_floor: float  # [N] least total tension any admissible actuation applies


def _actuation_blocks(actuation: ActuationMode, names: tuple[str, ...],
                      ratio: FloatArray) -> _ActuationBlocks:
    n_act = len(names)
    column_sum = ratio.sum(axis=0) if n_act else np.zeros(0)
    none = np.zeros(0, dtype=np.intp)
    if isinstance(actuation, GivenTension):
        forces = resolve_forces(actuation.forces, names, default=0.0, what="given tension")
        if not np.all(np.isfinite(forces)):
            raise ProblemDefinitionError("given tensions must be finite")
        tension = float(column_sum @ forces)
        return _ActuationBlocks("given", 0, forces, np.zeros((0, 0)), np.zeros(0), none,
                                tension, tension)
    if n_act == 0:
        raise ProblemDefinitionError("the hand has no actuators, so its forces cannot be free")
    if isinstance(actuation, TotalTension):
        return _ActuationBlocks("total", n_act, np.zeros(n_act), np.ones((1, n_act)),
                                np.array([actuation.total]), none,
                                float(actuation.total * column_sum.max()),
                                float(actuation.total * column_sum.min()))
    if isinstance(actuation, TensionBounds):
        return _bounds_blocks(actuation, names, column_sum)
    raise ProblemDefinitionError(f"unknown actuation mode {actuation!r}")


def _bounds_blocks(actuation: TensionBounds, names: tuple[str, ...],
                   column_sum: FloatArray) -> _ActuationBlocks:
    lower = resolve_forces(actuation.lower, names, default=0.0, what="lower tension bounds")
    upper = resolve_forces(actuation.upper, names, default=np.inf, what="upper tension bounds")
    if not np.all(np.isfinite(lower)):
        raise ProblemDefinitionError("lower tension bounds must be finite")
    crossed = [n for n, lo, hi in zip(names, lower, upper, strict=True) if lo > hi]
    if crossed:
        raise ProblemDefinitionError(f"tension bounds: lower > upper for {crossed}")
    finite = np.flatnonzero(np.isfinite(upper))
    rows = np.zeros((finite.size, len(names)))
    rows[np.arange(finite.size), finite] = 1.0
    reach = np.where(np.isfinite(upper), upper, lower)
    return _ActuationBlocks("bounds", len(names), lower, rows, upper[finite] - lower[finite],
                            finite.astype(np.intp), float(column_sum @ reach),
                            float(column_sum @ lower))
