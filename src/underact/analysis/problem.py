r"""The quasistatic equilibrium problem of one grasp (paper eq 3–8), as an inspectable object.

Variables ``x = [a'; s; β; λ] ≥ 0``: free actuator forces a' [N] (modes with unknown forces),
upper-bound slacks s [N], the contact amplitudes β (one per cone generator) and the reactions λ
[N·m | N] of the joints resting on a limit (lower limits first, then upper). The first two blocks
have the same place for every grasp of a hand, which lets a batch be assembled as one tensor.
The problem is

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
(The verdict of a ``TensionBounds`` grasp is judged against F with the tensions its solution
applies in place of the bounds': :mod:`underact.analysis.result`.)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from underact.analysis.actuation import (
    ActuationBlocks,
    ActuationMode,
    build_actuation_blocks,
    build_grasp_actuation_blocks,
)
from underact.exceptions import ProblemDefinitionError
from underact.mechanics import ContactMaps, build_contact_maps
from underact.model.grasp import Grasp
from underact.model.hand import Hand, HandKinematics, KinematicsBatch
from underact.model.pose import (
    matrix_to_quaternion,
    quaternion_to_matrix,
    quaternions_to_matrices,
)
from underact.solvers.base import NonnegativeQP
from underact.solvers.batch import QPBatch, make_trusted_constructor
from underact.tolerances import DEFAULT_TOLERANCES, Tolerances
from underact.typed import BoolArray, FloatArray, IntArray

__all__ = ["EquilibriumBatch", "EquilibriumProblem", "VariableLayout",
           "assemble_equilibrium_problem", "build_equilibrium_batch",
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
    tension_scale
        [N], the tendon-tension part of F (the rest is the springs').
    joint_row_length
        (nv,) float, ℓ_j [m]: ρ for hinges, 1 for slides.
    layout
        Variable blocks.
    actuator_offset
        (n_actuator,) float, [N]: a_0 (given forces or lower bounds; zeros for ``total``).
    tendon_ratio
        (n_tendon, n_actuator) float, R.
    limit_joint, limit_sign
        (n_limit,) int / float: joint index and +1 (lower limit) / −1 (upper limit) of each
        reaction column.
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
    tension_scale: float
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


# the batch builder checks a whole chunk at once; its per-grasp problems skip __init__'s detour
_new_problem = make_trusted_constructor(EquilibriumProblem)


@dataclass(frozen=True, slots=True, kw_only=True)
class BatchColumns:
    """Where the blocks of x sit in a batch's padded (B, W) variable array.

    Attributes
    ----------
    generator_grasp, generator_column
        (g,) int: grasp (row) and column of each generator's amplitude β.
    limit_grasp, limit_column
        (L,) int: grasp and column of each limit reaction λ.
    actuator
        Columns of the free actuator forces a', the same in every grasp of a batch.
    """

    generator_grasp: IntArray
    generator_column: IntArray
    limit_grasp: IntArray
    limit_column: IntArray
    actuator: slice


@dataclass(frozen=True, slots=True, kw_only=True)
class EquilibriumBatch:
    """The problems of B grasps of one hand and actuation, with their stacked arrays.

    Generators are grouped by contact, contacts by grasp, limit reactions by grasp, so grasp
    b's part of each stacked array is a contiguous slice.

    Attributes
    ----------
    problems
        (B,) the per-grasp problems (their arrays are views of the stacked ones).
    qp
        The B scaled QPs, padded and packed.
    columns
        Where β, λ and a' sit in the padded variable array.
    generators
        (g, 6) float, world: cone generators of every contact [force; moment about the point].
    objective_rows
        (g, 6) float: each generator's column of its grasp's objective matrix, i.e. its grasp
        map column over F (force rows [N/N], torque rows over ρ).
    generator_contact
        (g,) int, non-decreasing: contact (index into the stacked contacts) of each generator.
    contact_start
        (B + 1,) int: grasp b owns contacts ``contact_start[b]:contact_start[b + 1]``.
    contact_normals
        (k, 3) float, unit, world.
    rhos
        (B,) float, [m]: torque scaling lengths.
    actuation_scale
        (B,) float, F [N].
    limit_joint, limit_sign
        (L,) int / float: joint and +1 (lower) / −1 (upper) of each limit reaction.
    """

    problems: tuple[EquilibriumProblem, ...]
    qp: QPBatch
    columns: BatchColumns
    generators: FloatArray
    objective_rows: FloatArray
    generator_contact: IntArray
    contact_start: IntArray
    contact_normals: FloatArray
    rhos: FloatArray
    actuation_scale: FloatArray
    limit_joint: IntArray
    limit_sign: FloatArray

    @classmethod
    def of_problem(cls, problem: EquilibriumProblem) -> EquilibriumBatch:
        """A batch of one problem (e.g. one a user built or changed)."""
        layout = problem.layout
        g, limits = problem.generators.shape[0], problem.limit_joint.shape[0]
        columns = BatchColumns(
            generator_grasp=np.zeros(g, dtype=np.intp),
            generator_column=np.arange(layout.beta.start, layout.beta.stop),
            limit_grasp=np.zeros(limits, dtype=np.intp),
            limit_column=np.arange(layout.limit.start, layout.limit.stop),
            actuator=layout.actuator)
        return cls(problems=(problem,), qp=QPBatch.stack([problem.qp]), columns=columns,
                   generators=problem.generators,
                   objective_rows=problem.qp.objective_matrix[:, layout.beta].T,
                   generator_contact=problem.contact_index,
                   contact_start=np.array([0, problem.contact_points.shape[0]]),
                   contact_normals=problem.contact_normals, rhos=np.array([problem.rho]),
                   actuation_scale=np.array([problem.actuation_scale]),
                   limit_joint=problem.limit_joint, limit_sign=problem.limit_sign)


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
    """Build the QPs of many grasps of one hand; the algebra runs once on stacked arrays.

    Raises
    ------
    ModelError
        Unknown joint, body or actuator names.
    ProblemDefinitionError
        Inconsistent actuation (bounds, zero actuation) or bad contacts.
    """
    if not grasps:
        return []
    return list(build_equilibrium_batch(hand, grasps, actuation=actuation,
                                        friction_edges=friction_edges,
                                        tolerances=tolerances).problems)


def build_equilibrium_batch(
    hand: Hand,
    grasps: Sequence[Grasp],
    *,
    actuation: ActuationMode | Sequence[ActuationMode],
    friction_edges: int = DEFAULT_FRICTION_EDGES,
    tolerances: Tolerances = DEFAULT_TOLERANCES,
) -> EquilibriumBatch:
    """:func:`build_equilibrium_problems`, keeping the stacked arrays for batch solves.

    ``actuation`` is one mode for every grasp, or one :class:`GivenTension` per grasp.

    Raises
    ------
    ModelError
        Unknown joint, body or actuator names.
    ProblemDefinitionError
        Inconsistent actuation (bounds, zero actuation), bad contacts, or no grasps.
    """
    if not grasps:
        raise ProblemDefinitionError("an equilibrium batch needs at least one grasp")
    kinematics = hand.grasp_kinematics(grasps, limit_tolerance=tolerances.limit_contact)
    parts = [_GraspPart.of(g) for g in grasps]
    if isinstance(actuation, Sequence):
        if len(actuation) != len(grasps):
            raise ProblemDefinitionError(f"{len(actuation)} actuations for {len(grasps)} grasps")
        blocks = build_grasp_actuation_blocks(actuation, hand.actuator_names,
                                              hand.actuation.tendon_ratio)
    else:
        blocks = build_actuation_blocks(actuation, hand.actuator_names,
                                        hand.actuation.tendon_ratio)
    context = _HandContext(np.array([t == "slide" for t in hand.joint_types]),
                           hand.actuation.tendon_ratio,
                           (hand.joint_names, hand.tendon_names, hand.actuator_names),
                           tolerances)
    return _assemble(parts, kinematics, blocks, context, friction_edges)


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
    base_rotation: FloatArray | None = None,
) -> EquilibriumProblem:
    """Assemble one QP from posture quantities (no MuJoCo call), e.g. from a closing simulator.

    Parameters are those of :class:`EquilibriumProblem`; ``kinematics`` comes from
    :meth:`Hand.compute_kinematics`; ``names`` is (joint, tendon, actuator) names;
    ``base_rotation`` (3, 3) is the hand base's rotation, the frame the friction polygons'
    tangents are chosen in (None: the world's; a grasp's analysis uses its base pose).
    """
    joint_names, tendon_names, actuator_names = (tuple(n) for n in names)
    part = _GraspPart(grasp_id, tuple(contact_bodies), np.asarray(contact_points, dtype=float),
                      np.asarray(contact_normals, dtype=float), np.asarray(mu, dtype=float),
                      np.asarray(torsional_mu, dtype=float),
                      np.asarray(object_center, dtype=float), float(rho),
                      np.array([1.0, 0.0, 0.0, 0.0]) if base_rotation is None
                      else matrix_to_quaternion(base_rotation))
    blocks = build_actuation_blocks(actuation, actuator_names, tendon_ratio)
    context = _HandContext(np.asarray(is_slide, dtype=bool), tendon_ratio,
                           (joint_names, tendon_names, actuator_names), tolerances)
    return _assemble([part], KinematicsBatch.stack([kinematics]), blocks, context,
                     friction_edges).problems[0]


@dataclass(frozen=True, slots=True)
class _HandContext:
    """Per-hand constants of the assembly."""

    is_slide: BoolArray
    tendon_ratio: FloatArray
    names: tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]
    tolerances: Tolerances


class _GraspPart(NamedTuple):
    """The grasp fields the assembly reads, as arrays (from a Grasp or from raw inputs).

    A named tuple: made once per grasp in the batch loop, where a frozen dataclass costs 3×.
    """

    id: str
    bodies: tuple[str, ...]
    points: FloatArray
    normals: FloatArray
    mu: FloatArray
    torsional_mu: FloatArray
    center: FloatArray
    rho: float
    base_quaternion: FloatArray  # (4,): the hand base, the frame cone tangents are chosen in

    @classmethod
    def of(cls, grasp: Grasp) -> _GraspPart:
        obj = grasp.object
        return cls(grasp.id, grasp.contact_bodies, grasp.contact_points,
                   grasp.contact_normals, grasp.contact_mu, grasp.contact_torsional_mu,
                   obj.center_of_mass, obj.rho, grasp.base_pose.quaternion)


def _refuse_non_finite(parts: Sequence[_GraspPart], what: str, values: FloatArray) -> None:
    """ProblemDefinitionError naming the grasps whose (B,) ``values`` are NaN or inf."""
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        names = [parts[b].id for b in bad[:5].tolist()]
        raise ProblemDefinitionError(
            f"grasp(s) {names}{' …' if bad.size > 5 else ''}: the {what} is NaN or inf — joint "
            "values, contact points or tensions far outside any physical range (a unit "
            "mistake?)")


@np.errstate(over="ignore", invalid="ignore")  # overflows are found below and named
def _assemble(parts: Sequence[_GraspPart], kinematics: KinematicsBatch,
              blocks: ActuationBlocks, context: _HandContext,
              friction_edges: int) -> EquilibriumBatch:
    """The QPs of a batch of grasps of one hand (module docstring), built as stacked tensors."""
    counts = np.array([p.points.shape[0] for p in parts])
    if not counts.all():
        empty = [p.id for p, c in zip(parts, counts, strict=True) if not c]
        raise ProblemDefinitionError(f"grasps {empty} have no contacts")
    rhos = np.array([p.rho for p in parts])
    centers = np.array([p.center for p in parts])
    maps = build_contact_maps(
        normals=np.concatenate([p.normals for p in parts]),
        points=np.concatenate([p.points for p in parts]),
        mu=np.concatenate([p.mu for p in parts]),
        torsional_mu=np.concatenate([p.torsional_mu for p in parts]),
        jacobians=kinematics.contact_jacobians,
        object_centers=np.repeat(centers, counts, axis=0), rhos=np.repeat(rhos, counts),
        num_edges=friction_edges,
        tangent_axes=_tangent_axes(parts, counts))
    spring = kinematics.spring_torque  # (B, nv)
    row_length = np.where(context.is_slide[None, :], 1.0, rhos[:, None])  # (B, nv)
    _reject_trivial(parts, blocks, spring)
    scale = blocks.tension_scale + np.sum(np.abs(spring) / row_length, axis=1)  # (B,)
    _refuse_non_finite(parts, "load scale F (tensions plus spring torques)", scale)
    contact_start = np.concatenate(([0], np.cumsum(counts)))
    generator_start = np.searchsorted(maps.contact_index, contact_start)
    owner = np.repeat(np.arange(len(parts)), np.diff(generator_start))  # grasp of generator
    local = np.arange(owner.size) - generator_start[owner]  # its index within the grasp
    limits = _LimitColumns.of(kinematics)
    layout = _layout(blocks, np.diff(generator_start), limits.counts)
    equality, rhs = _equality_rows(kinematics, maps, blocks, context, layout, owner, local,
                                   spring, limits)
    row_scale = np.concatenate((1.0 / (row_length * scale[:, None]),
                                np.repeat(1.0 / scale[:, None], rhs.shape[1] - spring.shape[1],
                                          axis=1)), axis=1)
    equality *= row_scale[:, :, None]
    rhs *= row_scale
    objective = np.zeros((len(parts), 6, layout.width))
    objective_rows = maps.grasp_map.T / scale[owner][:, None]  # (g, 6)
    objective[owner, :, layout.prefix + local] = objective_rows
    for name, tensor in (("objective", objective), ("equality", equality), ("rhs", rhs)):
        if not np.isfinite(tensor.sum()):  # one scan per chunk; the QPs then skip theirs
            _refuse_non_finite(parts, f"QP {name}", tensor.reshape(len(parts), -1).sum(axis=1))
    tolerances = context.tolerances
    qp = QPBatch.of(objective=objective, equality=equality, rhs=rhs,
                    widths=layout.prefix + layout.betas + layout.limits,
                    feasibility_tol=tolerances.feasibility_rel,
                    certificate_bound=tolerances.certificate_force_ratio * scale,
                    check_finite=False)
    columns = BatchColumns(
        generator_grasp=owner, generator_column=layout.prefix + local,
        limit_grasp=limits.grasp,
        limit_column=layout.prefix + layout.betas[limits.grasp] + limits.index,
        actuator=slice(0, layout.num_free))
    local_contact = maps.contact_index - contact_start[owner]  # contact index within its grasp
    problems = _problems(parts, qp, maps, local_contact, blocks, context, layout, limits,
                         (contact_start, generator_start, scale, row_length))
    return EquilibriumBatch(problems=problems, qp=qp, columns=columns,
                            generators=maps.generators, objective_rows=objective_rows,
                            generator_contact=maps.contact_index,
                            contact_start=contact_start, contact_normals=maps.normals,
                            rhos=rhos,
                            actuation_scale=scale, limit_joint=limits.joint,
                            limit_sign=limits.sign)


def _tangent_axes(parts: Sequence[_GraspPart], counts: IntArray) -> FloatArray:
    """(3, 3) for one grasp, else (k, 3, 3): each contact's hand base rotation."""
    if len(parts) == 1:
        return quaternion_to_matrix(parts[0].base_quaternion)
    rotations = quaternions_to_matrices(np.array([p.base_quaternion for p in parts]))
    return np.repeat(rotations, counts, axis=0)


def _reject_trivial(parts: Sequence[_GraspPart], blocks: ActuationBlocks,
                    spring: FloatArray) -> None:
    floors = np.broadcast_to(blocks.tension_floor, (len(parts),))
    for part, torque, floor in zip(parts, spring, floors, strict=True):
        if floor <= 0 and not np.any(torque):
            raise ProblemDefinitionError(
                f"grasp {part.id!r}: the actuation admits the trivial all-zero solution (no "
                "tendon force is required and the springs are at rest); give a tension, a "
                "total tension or a positive lower bound")


@dataclass(frozen=True, slots=True)
class _LimitColumns:
    """Limit reactions of a batch, ordered by grasp, then lower before upper, then joint."""

    grasp: IntArray  # (L,) owner of each reaction column
    joint: IntArray  # (L,)
    sign: FloatArray  # (L,) +1 lower limit, −1 upper limit
    index: IntArray  # (L,) position among its grasp's reactions
    start: IntArray  # (B + 1,) first reaction of each grasp
    counts: IntArray  # (B,)

    @classmethod
    def of(cls, kinematics: KinematicsBatch) -> _LimitColumns:
        lower_b, lower_j = np.nonzero(kinematics.at_lower_limit)
        upper_b, upper_j = np.nonzero(kinematics.at_upper_limit)
        grasp = np.concatenate((lower_b, upper_b))
        order = np.argsort(grasp, kind="stable")  # per grasp: lower limits, then upper
        grasp = grasp[order]
        joint = np.concatenate((lower_j, upper_j))[order]
        sign = np.concatenate((np.ones(lower_b.size), -np.ones(upper_b.size)))[order]
        start = np.searchsorted(grasp, np.arange(kinematics.joint_values.shape[0] + 1))
        index = np.arange(grasp.size) - start[grasp]
        return cls(grasp, joint.astype(np.intp), sign, index, start, np.diff(start))


@dataclass(frozen=True, slots=True)
class _BatchLayout:
    """Column blocks ``[a'; s; β; λ]`` of a batch: a', s fixed; β and λ sized per grasp."""

    num_free: int
    prefix: int  # first β column
    betas: IntArray  # (B,) generators per grasp
    limits: IntArray  # (B,) limit reactions per grasp
    width: int  # columns of the batch tensor
    beta_counts: list[int]  # betas as Python ints (numpy scalar indexing is slow per grasp)
    limit_counts: list[int]

    def of_grasp(self, b: int) -> VariableLayout:
        beta_end = self.prefix + self.beta_counts[b]
        return VariableLayout(actuator=slice(0, self.num_free),
                              slack=slice(self.num_free, self.prefix),
                              beta=slice(self.prefix, beta_end),
                              limit=slice(beta_end, beta_end + self.limit_counts[b]))


def _layout(blocks: ActuationBlocks, betas: IntArray, limits: IntArray) -> _BatchLayout:
    prefix = blocks.num_free + blocks.slack_rows.shape[0]
    return _BatchLayout(blocks.num_free, prefix, betas, limits,
                        prefix + int(np.max(betas + limits)), betas.tolist(), limits.tolist())


def _equality_rows(kinematics: KinematicsBatch, maps: ContactMaps,
                   blocks: ActuationBlocks, context: _HandContext, layout: _BatchLayout,
                   owner: IntArray, local: IntArray, spring: FloatArray,
                   limits: _LimitColumns) -> tuple[FloatArray, FloatArray]:
    """Unscaled equality rows of every grasp: (B, q, n) matrices and (B, q) right-hand sides."""
    batch, nv = spring.shape
    extra = blocks.extra_rhs.shape[0]
    equality = np.zeros((batch, nv + extra, layout.width))
    tendon = kinematics.tendon_jacobian  # (B, n_tendon, nv)
    torque_map = np.einsum("btv,tk->bvk", tendon, context.tendon_ratio)  # (B, nv, n_act) [m]
    free = slice(0, layout.num_free)
    if blocks.num_free:
        equality[:, :nv, free] = torque_map
        equality[:, nv:, free] = blocks.extra_actuator
    n_slack = blocks.slack_rows.shape[0]
    if n_slack:
        equality[:, nv + extra - n_slack + np.arange(n_slack),
                 layout.num_free + np.arange(n_slack)] = 1.0
    equality[owner, :nv, layout.prefix + local] = maps.hand_map.T
    # a reaction +e_j (lower limit) or −e_j (upper) enters joint equilibrium as −L λ
    equality[limits.grasp, limits.joint,
             layout.prefix + layout.betas[limits.grasp] + limits.index] = -limits.sign
    rhs = np.zeros((batch, nv + extra))
    if blocks.offset.ndim == 2:  # per-grasp given tensions
        rhs[:, :nv] = spring - np.einsum("bvk,bk->bv", torque_map, blocks.offset)
    else:
        rhs[:, :nv] = spring - torque_map @ blocks.offset
    rhs[:, nv:] = blocks.extra_rhs
    return equality, rhs


def _problems(parts: Sequence[_GraspPart], qp: QPBatch, maps: ContactMaps,
              local_contact: IntArray, blocks: ActuationBlocks, context: _HandContext,
              layout: _BatchLayout, limits: _LimitColumns,
              starts: tuple[IntArray, IntArray, FloatArray, FloatArray],
              ) -> tuple[EquilibriumProblem, ...]:
    """Each grasp's problem: its QP from the batch, the other arrays views of batch arrays.

    The views cost no more memory than copies: every batch array they point into is unpadded.
    """
    contact_start, generator_start, scale, row_length = starts
    contact_at, generator_at = contact_start.tolist(), generator_start.tolist()
    limit_at, scales = limits.start.tolist(), scale.tolist()  # Python ints: cheap per grasp
    tension_scales = np.broadcast_to(blocks.tension_scale, (len(parts),)).tolist()
    joint_names, tendon_names, actuator_names = context.names
    layouts: dict[tuple[int, int], VariableLayout] = {}  # frozen: grasps of equal sizes share
    problems = []
    for b, part in enumerate(parts):
        sizes = (layout.beta_counts[b], layout.limit_counts[b])
        own = layouts.get(sizes)
        if own is None:
            own = layouts[sizes] = layout.of_grasp(b)
        g0, g1, r0, r1 = generator_at[b], generator_at[b + 1], limit_at[b], limit_at[b + 1]
        problems.append(_new_problem(
            grasp_id=part.id, qp=qp.problems[b], mode=blocks.mode, actuation_scale=scales[b],
            tension_scale=tension_scales[b], joint_row_length=row_length[b], layout=own,
            actuator_offset=blocks.offset[b] if blocks.offset.ndim == 2 else blocks.offset,
            tendon_ratio=context.tendon_ratio, limit_joint=limits.joint[r0:r1],
            limit_sign=limits.sign[r0:r1], generators=maps.generators[g0:g1],
            contact_index=local_contact[g0:g1], contact_points=part.points,
            contact_normals=maps.normals[contact_at[b]:contact_at[b + 1]],
            object_center=part.center, rho=part.rho, contact_bodies=part.bodies,
            joint_names=joint_names, tendon_names=tendon_names,
            actuator_names=actuator_names, tolerances=context.tolerances))
    return tuple(problems)
