r"""The global design QP over a whole grasp pool (paper §4.3, eq 13–16).

For grasps j = 1 … N with contact amplitudes β_j ≥ 0 and joint-limit reactions λ_j ≥ 0, and
design parameters that enter the joint torques linearly — tendon-route parameters p and joint
stiffnesses k — the QP is

.. math::

    \min_{β, λ, p, k}\; \sum_j \| H_j β_j − L_j λ_j − δ (B_j p + a_j) − S_j k − c_j \|^2
    \quad\text{s.t.}\quad G_j β_j = 0,\; β_j, λ_j ≥ 0,\;
    p_{min} ≤ p ≤ p_{max},\; k_{min} ≤ k ≤ k_{max},\; E p = e,\; F k = f,\; A p ≤ b

with ``H_j = J_cᵀ D`` (joint torque per amplitude), ``G_j`` the grasp map (object equilibrium is
exact, eq 13–14), ``δ(B_j p + a_j)`` the tendon torques (eq 9; δ the tendon force) and
``S_j k`` the spring torques (``S_j = −diag(θ_j)`` for springs at rest at θ = 0); ``c_j`` are
torques the design leaves fixed. The residual of grasp j is its *unbalanced joint torque* (the
paper's Fig 6).

Normalisation: the problem without springs is homogeneous in (β, δ), so both sides need a
scale. We follow the original: the tendon force is fixed, δ = 1 N, **and** each grasp's
amplitudes sum to 1 (``amplitude_sum``; with unit normals that is 1 N of total normal contact
force per grasp). Fixing δ alone is not enough — measured on the paper gripper's pool, the
optimum then shrinks the tendon moment arms towards zero (l_i → −0.1 … −0.9 mm), because small
tendon torques are easy to "balance" with small contact forces; fixing both scales makes the
objective a mismatch between unit tendon and unit contact forces. ``amplitude_sum=None`` drops
the second normalisation.

Rows are scaled to N·mm and parameters to mm / N·mm/rad internally for conditioning. Backends:
``"block-ipm"`` (the default) is our structured interior point (:mod:`._global_qp_ipm`): the
grasp blocks are independent given the design, so each Newton system is solved by block
elimination onto the few design parameters, in batched numpy over grasps of equal shape.
``"piqp"`` (PIQP's sparse solver) and ``"clarabel"`` solve the lifted form (t = residual,
minimise ½‖t‖²) assembled as one sparse QP. Measured with ``bench/global_qp.py`` on the paper
gripper's synthetic pools, all three reach the same optimum; block-ipm is the fastest from a
few hundred grasps up (the numbers are in ``bench/README.md``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import scipy.sparse as sp

from underact.exceptions import ProblemDefinitionError, SolverError
from underact.typed import FloatArray, IntArray

if TYPE_CHECKING:
    from underact.design._global_qp_ipm import GraspStack

__all__ = ["DesignBounds", "GlobalDesignResult", "GraspBlocks", "solve_global_design"]

_TORQUE_SCALE = 1e3  # rows in N·mm
_LENGTH_SCALE = 1e3  # p in mm
_STIFFNESS_SCALE = 1e3  # k in N·mm/rad


@dataclass(frozen=True, slots=True, kw_only=True)
class GraspBlocks:
    """One grasp's matrices (module docstring), SI units.

    Attributes
    ----------
    id
        Grasp id.
    hand_map
        (nv, g) float, H = J_cᵀ D [N·m per unit amplitude].
    grasp_map
        (6, g) float, G [N per unit amplitude; torque rows over ρ].
    limit_map
        (nv, n_limit) float, L: +e_j for a lower limit, −e_j for an upper one.
    route_matrix, route_offset
        (nv, P) float [m/m] and (nv,) float [m]: tendon torque per newton ``B p + a``.
    spring_matrix
        (nv, K) float, S [rad]: spring torque ``S k``.
    fixed_torque
        (nv,) float, [N·m]: torques the design does not change and the tendon force does not
        scale (springs the design leaves alone); None: zero.
    """

    id: str
    hand_map: FloatArray
    grasp_map: FloatArray
    limit_map: FloatArray
    route_matrix: FloatArray
    route_offset: FloatArray
    spring_matrix: FloatArray
    fixed_torque: FloatArray | None = None


@dataclass(frozen=True, slots=True, kw_only=True)
class DesignBounds:
    """Bounds and linear equalities of the design parameters (SI units).

    Attributes
    ----------
    p_min, p_max
        (P,) float, [m]; equal entries fix a parameter.
    k_min, k_max
        (K,) float, [N·m/rad].
    p_equality, p_rhs
        (E, P) float and (E,) float [m]: ``E p = e`` (e.g. r + d = 25 mm, or a symmetric design).
    p_inequality, p_upper
        (I, P) float and (I,) float [m]: ``A p ≤ b`` (e.g. tendon routes that stay valid).
    k_equality, k_rhs
        (F, K) float and (F,) float: ``F k = f``.
    """

    p_min: FloatArray
    p_max: FloatArray
    k_min: FloatArray
    k_max: FloatArray
    p_equality: FloatArray | None = None
    p_rhs: FloatArray | None = None
    k_equality: FloatArray | None = None
    k_rhs: FloatArray | None = None
    p_inequality: FloatArray | None = None
    p_upper: FloatArray | None = None

    def check(self) -> None:
        """Raise ProblemDefinitionError for inconsistent shapes or crossed bounds."""
        for low, high, what in ((self.p_min, self.p_max, "p"), (self.k_min, self.k_max, "k")):
            if np.shape(low) != np.shape(high) or np.ndim(low) != 1:
                raise ProblemDefinitionError(f"{what} bounds must be 1-D of equal length")
            if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
                raise ProblemDefinitionError(f"{what} bounds must be finite")
            crossed = np.flatnonzero(np.asarray(low) > np.asarray(high))
            if crossed.size:
                raise ProblemDefinitionError(f"{what} bounds cross at indices {crossed.tolist()}")
        for matrix, rhs, size, what in (
                (self.p_equality, self.p_rhs, len(self.p_min), "p_equality and p_rhs"),
                (self.k_equality, self.k_rhs, len(self.k_min), "k_equality and k_rhs"),
                (self.p_inequality, self.p_upper, len(self.p_min), "p_inequality and p_upper")):
            if (matrix is None) != (rhs is None):
                raise ProblemDefinitionError(f"{what}: give both or neither")
            if matrix is None or rhs is None:
                continue
            if (np.ndim(matrix) != 2 or np.shape(matrix)[1] != size
                    or np.shape(rhs) != (np.shape(matrix)[0],)):
                raise ProblemDefinitionError(f"{what} must be (E, {size}) and (E,), got "
                                             f"{np.shape(matrix)} and {np.shape(rhs)}")
            if not (np.all(np.isfinite(matrix)) and np.all(np.isfinite(rhs))):
                raise ProblemDefinitionError(f"{what} must be finite")


@dataclass(frozen=True, slots=True, kw_only=True)
class GlobalDesignResult:
    """The optimal design and what it leaves unbalanced.

    Attributes
    ----------
    p
        (P,) float, [m]: route parameters.
    k
        (K,) float, [N·m/rad]: stiffnesses.
    unbalanced_torque
        (N,) float, [N·m]: per grasp, the norm of its joint-torque residual at the optimum.
    objective
        [N²·m²]: Σ_j ‖residual_j‖².
    backend
        The backend that solved: ``"block-ipm"``, ``"piqp"`` or ``"clarabel"``.
    iterations
        Its iterations.
    reduced_accuracy
        True when block-ipm's steps broke down with the iterate within 100 × its tolerance
        (:mod:`underact.design._global_qp_ipm`): an optimum, less tightly converged. Every other
        stop short of an optimum raises :class:`~underact.exceptions.SolverError`.
    fallbacks
        Under ``backend="auto"``: why each backend tried before this one failed, in order.
    solve_time_s
        [s], of the backend that solved.
    grasp_ids
        (N,) the grasps, in order.
    """

    p: FloatArray
    k: FloatArray
    unbalanced_torque: FloatArray
    objective: float
    backend: str
    iterations: int
    reduced_accuracy: bool = False
    fallbacks: tuple[str, ...] = ()
    solve_time_s: float
    grasp_ids: tuple[str, ...]

    @property
    def status(self) -> str:
        """One phrase, e.g. ``"solved (block-ipm, 24 iterations)"``, then any fallbacks."""
        solved = "solved to reduced accuracy" if self.reduced_accuracy else "solved"
        return "; ".join([f"{solved} ({self.backend}, {self.iterations} iterations)",
                          *self.fallbacks])

    def __repr__(self) -> str:
        """One line: status, objective, median residual and the design."""
        median = float(np.median(self.unbalanced_torque)) if self.grasp_ids else float("nan")
        return (f"GlobalDesignResult({self.status}: objective {self.objective:.4g} N²·m², "
                f"median unbalanced {median:.4g} N·m over {len(self.grasp_ids)} grasps, "
                f"p = {np.round(self.p, 6).tolist()} m, k = {np.round(self.k, 6).tolist()} "
                "N·m/rad)")

    def to_dict(self) -> dict[str, Any]:
        """JSON form, SI units (the keys name them); per-grasp torques keyed by grasp id."""
        return {"p_m": self.p.tolist(), "k_N_m_per_rad": self.k.tolist(),
                "objective_N2m2": self.objective, "status": self.status,
                "backend": self.backend, "iterations": self.iterations,
                "reduced_accuracy": self.reduced_accuracy, "fallbacks": list(self.fallbacks),
                "solve_time_s": self.solve_time_s,
                "unbalanced_torque_N_m": dict(zip(self.grasp_ids,
                                                  self.unbalanced_torque.tolist(),
                                                  strict=True))}


def solve_global_design(blocks: Sequence[GraspBlocks], bounds: DesignBounds, *,
                        tendon_force: float = 1.0, amplitude_sum: float | None = 1.0,
                        backend: str = "auto") -> GlobalDesignResult:
    """Solve the global QP (module docstring).

    Parameters
    ----------
    tendon_force
        δ [N] > 0.
    amplitude_sum
        [N] > 0: Σ β_j of every grasp, or None for free amplitudes (module docstring).
    backend
        ``"auto"`` (``"block-ipm"``, the fastest here, then PIQP and Clarabel if it stops
        short), ``"block-ipm"``, ``"piqp"`` or ``"clarabel"`` (module docstring). Parameters
        with equal bounds are substituted as constants before the solve (interior-point
        solvers dislike empty boxes).

    Raises
    ------
    ProblemDefinitionError
        No grasps, inconsistent shapes or bounds.
    SolverError
        The solver did not reach an optimum. With free amplitudes the problem is always feasible
        (β = 0); with ``amplitude_sum`` it is feasible when every grasp has force closure (the
        pool's filter), as in the paper.
    """
    if not blocks:
        raise ProblemDefinitionError("the global design QP needs at least one grasp")
    bounds.check()
    for block in blocks:
        _check_block(block, len(bounds.p_min), len(bounds.k_min))
    if amplitude_sum is not None and not (np.isfinite(amplitude_sum) and amplitude_sum > 0):
        raise ProblemDefinitionError(f"amplitude_sum must be finite and > 0 N, or None; got "
                                     f"{amplitude_sum}")
    if not (np.isfinite(tendon_force) and tendon_force > 0):
        raise ProblemDefinitionError(f"tendon_force must be > 0 N, got {tendon_force}")
    if backend not in _BACKENDS:
        raise ProblemDefinitionError(f"unknown global-QP backend {backend!r}; use one of "
                                     f"{', '.join(map(repr, _BACKENDS))}")
    reduced = _Reduction.of(bounds)
    failures: list[str] = []
    if backend in ("auto", "block-ipm"):
        start = time.perf_counter()
        try:
            return _solve_stacked(blocks, reduced, tendon_force, amplitude_sum, start)
        except SolverError as error:
            if backend == "block-ipm":
                raise
            failures.append(f"block-ipm failed: {error}")
    blocks = [reduced.block(b) for b in blocks]
    bounds = reduced.bounds
    layout = _Layout.of(blocks, len(bounds.p_min), len(bounds.k_min))
    start = time.perf_counter()
    solved = _solve_with(backend, layout, blocks, bounds, tendon_force, amplitude_sum, failures)
    x = solved.x
    residual = _residuals(layout, blocks, x, tendon_force)
    p, k = reduced.full(x[layout.p] / _LENGTH_SCALE, x[layout.k] / _STIFFNESS_SCALE)
    return GlobalDesignResult(p=p, k=k, unbalanced_torque=np.array(
        [np.linalg.norm(r) for r in residual]), objective=float(sum(r @ r for r in residual)),
        backend=solved.backend, iterations=solved.iterations, fallbacks=tuple(failures),
        solve_time_s=time.perf_counter() - start, grasp_ids=tuple(b.id for b in blocks))


_BACKENDS = ("auto", "block-ipm", "piqp", "clarabel")


def _solve_with(backend: str, layout: _Layout, blocks: Sequence[GraspBlocks],
                bounds: DesignBounds, tendon_force: float, amplitude_sum: float | None,
                failures: list[str]) -> _Solved:
    """``auto`` after block-ipm: PIQP, then Clarabel if PIQP stops short (``failures`` grows)."""
    if backend != "auto":
        return _solve(layout, blocks, bounds, tendon_force, amplitude_sum, backend)
    try:
        return _solve(layout, blocks, bounds, tendon_force, amplitude_sum, "piqp")
    except SolverError as first:
        failures.append(f"piqp failed: {first}")
    try:
        return _solve(layout, blocks, bounds, tendon_force, amplitude_sum, "clarabel")
    except SolverError as error:
        raise SolverError("; ".join([*failures, str(error)])) from error


class _Solved(NamedTuple):
    """A sparse backend's optimum: the scaled variables, who solved, in how many iterations."""

    x: FloatArray
    backend: str
    iterations: int


@dataclass(frozen=True, slots=True)
class _Reduction:
    """Parameters with equal bounds are constants: folded into the blocks, not variables."""

    free_p: np.ndarray  # (P,) bool
    free_k: np.ndarray  # (K,) bool
    fixed_p: FloatArray  # (P,) values where not free
    fixed_k: FloatArray
    bounds: DesignBounds  # over the free parameters only

    @classmethod
    def of(cls, bounds: DesignBounds) -> _Reduction:
        p_min, p_max = np.asarray(bounds.p_min, float), np.asarray(bounds.p_max, float)
        k_min, k_max = np.asarray(bounds.k_min, float), np.asarray(bounds.k_max, float)
        free_p, free_k = p_min < p_max, k_min < k_max
        fixed_p, fixed_k = np.where(free_p, 0.0, p_min), np.where(free_k, 0.0, k_min)
        p_eq, p_rhs = _reduce_rows(bounds.p_equality, bounds.p_rhs, free_p, fixed_p, "equality")
        k_eq, k_rhs = _reduce_rows(bounds.k_equality, bounds.k_rhs, free_k, fixed_k, "equality")
        p_in, p_up = _reduce_rows(bounds.p_inequality, bounds.p_upper, free_p, fixed_p,
                                  "inequality")
        reduced = DesignBounds(p_min=p_min[free_p], p_max=p_max[free_p], k_min=k_min[free_k],
                               k_max=k_max[free_k], p_equality=p_eq, p_rhs=p_rhs,
                               k_equality=k_eq, k_rhs=k_rhs, p_inequality=p_in, p_upper=p_up)
        return cls(free_p, free_k, fixed_p, fixed_k, reduced)

    def block(self, block: GraspBlocks) -> GraspBlocks:
        """The block with the fixed parameters' torques moved into its offsets."""
        route = np.asarray(block.route_matrix, float)
        spring = np.asarray(block.spring_matrix, float)
        fixed = 0.0 if block.fixed_torque is None else block.fixed_torque
        return dataclasses.replace(
            block, route_matrix=route[:, self.free_p],
            route_offset=block.route_offset + route[:, ~self.free_p] @ self.fixed_p[~self.free_p],
            spring_matrix=spring[:, self.free_k],
            fixed_torque=fixed + spring[:, ~self.free_k] @ self.fixed_k[~self.free_k])

    def full(self, p: FloatArray, k: FloatArray) -> tuple[FloatArray, FloatArray]:
        """All parameters from the free ones."""
        full_p, full_k = self.fixed_p.copy(), self.fixed_k.copy()
        full_p[self.free_p], full_k[self.free_k] = p, k
        return full_p, full_k


def _reduce_rows(matrix: FloatArray | None, rhs: FloatArray | None, free: np.ndarray,
                 fixed: FloatArray, kind: str) -> tuple[FloatArray | None, FloatArray | None]:
    """Rows over the free columns; rows left without free entries must already hold."""
    if matrix is None or rhs is None:
        return None, None
    matrix = np.asarray(matrix, float)
    if matrix.ndim != 2 or matrix.shape[1] != free.size:
        return matrix, np.asarray(rhs, float)  # reported by DesignBounds.check
    moved = np.asarray(rhs, float) - matrix[:, ~free] @ fixed[~free]
    reduced = matrix[:, free]
    empty = ~np.any(reduced != 0.0, axis=1)
    scale = 1e-9 * max(1.0, float(np.max(np.abs(fixed), initial=0.0)))
    broken = moved[empty] < -scale if kind == "inequality" else np.abs(moved[empty]) > scale
    if np.any(broken):
        raise ProblemDefinitionError(f"a parameter {kind} cannot hold with the fixed "
                                     f"parameters (rows {np.flatnonzero(empty)[broken].tolist()})")
    if np.all(empty):
        return None, None
    return reduced[~empty], moved[~empty]


@dataclass(frozen=True, slots=True)
class _Layout:
    """Columns [β; λ; p; k; t] and the residual rows of every grasp."""

    beta: list[slice]
    limit: list[slice]
    rows: list[slice]
    p: slice
    k: slice
    t: slice
    width: int

    @classmethod
    def of(cls, blocks: Sequence[GraspBlocks], n_p: int, n_k: int) -> _Layout:
        column, beta, limit = 0, [], []
        for block in blocks:  # checked by solve_global_design
            beta.append(slice(column, column + block.hand_map.shape[1]))
            column += block.hand_map.shape[1]
        for block in blocks:
            limit.append(slice(column, column + block.limit_map.shape[1]))
            column += block.limit_map.shape[1]
        p = slice(column, column + n_p)
        k = slice(p.stop, p.stop + n_k)
        row, rows = 0, []
        for block in blocks:
            rows.append(slice(row, row + block.hand_map.shape[0]))
            row += block.hand_map.shape[0]
        t = slice(k.stop, k.stop + row)
        return cls(beta, limit, rows, p, k, t, t.stop)


def _check_block(block: GraspBlocks, n_p: int, n_k: int) -> None:
    """Shapes against the hand map and the bounds, and finite values, naming the field."""
    if np.ndim(block.hand_map) != 2:
        raise ProblemDefinitionError(f"grasp {block.id!r}: hand_map must be (nv, g), got shape "
                                     f"{np.shape(block.hand_map)}")
    nv, g = block.hand_map.shape
    shapes = {"grasp_map": (6, g), "route_matrix": (nv, n_p), "route_offset": (nv,),
              "spring_matrix": (nv, n_k)}
    if block.fixed_torque is not None:
        shapes["fixed_torque"] = (nv,)
    for name, shape in shapes.items():
        if np.shape(getattr(block, name)) != shape:
            raise ProblemDefinitionError(
                f"grasp {block.id!r}: {name} has shape {np.shape(getattr(block, name))}, "
                f"expected {shape} (nv = {nv} rows and g = {g} columns of hand_map; "
                f"P = {n_p} design parameters in the bounds' p_min, K = {n_k} in k_min)")
    if np.ndim(block.limit_map) != 2 or np.shape(block.limit_map)[0] != nv:
        raise ProblemDefinitionError(f"grasp {block.id!r}: limit_map must be ({nv}, n_limit), "
                                     f"got shape {np.shape(block.limit_map)}")
    for name in ("hand_map", "limit_map", *shapes):
        if not np.all(np.isfinite(getattr(block, name))):
            raise ProblemDefinitionError(f"grasp {block.id!r}: {name} holds NaN or inf")


def _solve(layout: _Layout, blocks: Sequence[GraspBlocks], bounds: DesignBounds,
           tendon_force: float, amplitude_sum: float | None,
           backend: str) -> _Solved:
    equality, rhs = _equalities(layout, blocks, bounds, tendon_force, amplitude_sum)
    lower, upper = _box(layout, bounds)
    general, general_upper = _general_inequalities(layout, bounds)
    if backend == "piqp":
        return _solve_piqp(layout, equality, rhs, lower, upper, general, general_upper)
    return _solve_clarabel(layout, equality, rhs, lower, upper, general, general_upper)


def _solve_stacked(blocks: Sequence[GraspBlocks], reduced: _Reduction, tendon_force: float,
                   amplitude_sum: float | None, start: float) -> GlobalDesignResult:
    """Backend ``"block-ipm"``: grasps stacked by block shape, the structured interior point."""
    from underact.design._global_qp_ipm import build_block_qp, solve_block_qp

    stacks = _grasp_stacks(blocks, reduced, tendon_force, amplitude_sum)
    bounds = reduced.bounds
    n_p, n_k = len(bounds.p_min), len(bounds.k_min)
    equality, equality_rhs = _design_equalities(bounds)
    inequality, inequality_upper = None, None
    if bounds.p_inequality is not None and bounds.p_upper is not None:
        matrix = np.asarray(bounds.p_inequality, dtype=float)
        inequality = np.hstack((matrix, np.zeros((matrix.shape[0], n_k))))
        inequality_upper = np.asarray(bounds.p_upper, dtype=float) * _LENGTH_SCALE
    qp = build_block_qp(
        stacks, lower=np.concatenate((np.asarray(bounds.p_min) * _LENGTH_SCALE,
                                      np.asarray(bounds.k_min) * _STIFFNESS_SCALE)),
        upper=np.concatenate((np.asarray(bounds.p_max) * _LENGTH_SCALE,
                              np.asarray(bounds.k_max) * _STIFFNESS_SCALE)),
        equality=equality, equality_rhs=equality_rhs, inequality=inequality,
        inequality_upper=inequality_upper)
    solution = solve_block_qp(qp)
    z = solution.design
    torque = np.zeros(len(blocks))
    for stack, u in zip(stacks, solution.columns, strict=True):
        residual = (np.einsum("bvn,bn->bv", stack.hand, u) - stack.design @ z
                    - stack.offset) / _TORQUE_SCALE  # recomputed from the data [N·m]
        torque[stack.index] = np.linalg.norm(residual, axis=1)
    p, k = reduced.full(z[:n_p] / _LENGTH_SCALE, z[n_p:] / _STIFFNESS_SCALE)
    return GlobalDesignResult(
        p=p, k=k, unbalanced_torque=torque, objective=float(torque @ torque),
        backend="block-ipm", iterations=solution.iterations,
        reduced_accuracy=solution.status != "solved",
        solve_time_s=time.perf_counter() - start, grasp_ids=tuple(b.id for b in blocks))


def _grasp_stacks(blocks: Sequence[GraspBlocks], reduced: _Reduction, tendon_force: float,
                  amplitude_sum: float | None) -> list[GraspStack]:
    """The scaled blocks, grasps of one shape (nv, g, n_limit) stacked.

    Fixed parameters are moved into the offsets, as in :meth:`_Reduction.block`.
    """
    groups: dict[tuple[int, ...], list[int]] = {}
    for j, block in enumerate(blocks):  # checked by solve_global_design
        groups.setdefault((*block.hand_map.shape, block.limit_map.shape[1]), []).append(j)
    return [_grasp_stack([blocks[j] for j in index], np.array(index, dtype=np.intp), reduced,
                         tendon_force, amplitude_sum) for index in groups.values()]


def _grasp_stack(blocks: Sequence[GraspBlocks], index: IntArray, reduced: _Reduction,
                 tendon_force: float, amplitude_sum: float | None) -> GraspStack:
    from underact.design._global_qp_ipm import GraspStack

    def stacked(name: str) -> FloatArray:
        return np.stack([np.asarray(getattr(b, name), dtype=float) for b in blocks])

    hand, limit, grasp = stacked("hand_map"), stacked("limit_map"), stacked("grasp_map")
    route, spring = stacked("route_matrix"), stacked("spring_matrix")
    fixed = np.stack([np.zeros(hand.shape[1]) if b.fixed_torque is None else
                      np.asarray(b.fixed_torque, dtype=float) for b in blocks])
    free_p, free_k = reduced.free_p, reduced.free_k
    offset = (tendon_force * (stacked("route_offset") + route[:, :, ~free_p]
                              @ reduced.fixed_p[~free_p])
              + fixed + spring[:, :, ~free_k] @ reduced.fixed_k[~free_k])
    count, _, g = grasp.shape
    if amplitude_sum is not None:
        grasp = np.concatenate((grasp, np.ones((count, 1, g))), axis=1)
    balance_rhs = np.zeros(grasp.shape[:2])
    if amplitude_sum is not None:
        balance_rhs[:, -1] = amplitude_sum
    return GraspStack(
        index=index, hand=_TORQUE_SCALE * np.concatenate((hand, -limit), axis=2),
        design=np.concatenate((tendon_force * _TORQUE_SCALE / _LENGTH_SCALE
                               * route[:, :, free_p],
                               _TORQUE_SCALE / _STIFFNESS_SCALE * spring[:, :, free_k]),
                              axis=2),
        offset=_TORQUE_SCALE * offset,
        balance=np.concatenate((grasp, np.zeros((count, grasp.shape[1], limit.shape[2]))),
                               axis=2), balance_rhs=balance_rhs)


def _design_equalities(bounds: DesignBounds) -> tuple[FloatArray | None, FloatArray | None]:
    """``E [p; k] = e`` (scaled) from the p and k equalities, or (None, None)."""
    n_p, n_k = len(bounds.p_min), len(bounds.k_min)
    rows, rhs = [], []
    if bounds.p_equality is not None and bounds.p_rhs is not None:
        matrix = np.asarray(bounds.p_equality, dtype=float)
        rows.append(np.hstack((matrix, np.zeros((matrix.shape[0], n_k)))))
        rhs.append(np.asarray(bounds.p_rhs, dtype=float) * _LENGTH_SCALE)
    if bounds.k_equality is not None and bounds.k_rhs is not None:
        matrix = np.asarray(bounds.k_equality, dtype=float)
        rows.append(np.hstack((np.zeros((matrix.shape[0], n_p)), matrix)))
        rhs.append(np.asarray(bounds.k_rhs, dtype=float) * _STIFFNESS_SCALE)
    if not rows:
        return None, None
    return np.vstack(rows), np.concatenate(rhs)


def _hessian(layout: _Layout) -> sp.csc_matrix:
    t = np.arange(layout.t.start, layout.t.stop)
    return sp.csc_matrix((np.ones(t.size), (t, t)), shape=(layout.width, layout.width))


def _solve_piqp(layout: _Layout, equality: sp.csc_matrix, rhs: FloatArray, lower: FloatArray,
                upper: FloatArray, general: sp.csc_matrix | None,
                general_upper: FloatArray | None) -> _Solved:
    import piqp

    solver = piqp.SparseSolver()
    solver.settings.verbose = False
    solver.settings.eps_abs = 1e-7  # scaled units (N·mm, mm); tighter stalls on large pools
    solver.settings.eps_rel = 1e-8
    solver.settings.max_iter = 500
    solver.setup(_hessian(layout), np.zeros(layout.width), equality, rhs, general, None,
                 general_upper, lower, upper)
    raw = solver.solve()
    if raw != piqp.PIQP_SOLVED:
        raise SolverError(f"global design QP: PIQP stopped with status {raw}")
    return _Solved(np.asarray(solver.result.x, dtype=float), "piqp",
                   int(solver.result.info.iter))


def _solve_clarabel(layout: _Layout, equality: sp.csc_matrix, rhs: FloatArray,
                    lower: FloatArray, upper: FloatArray, general: sp.csc_matrix | None,
                    general_upper: FloatArray | None) -> _Solved:
    import clarabel

    n = layout.width
    finite_low, finite_high = np.flatnonzero(np.isfinite(lower)), np.flatnonzero(
        np.isfinite(upper))
    rows = [sp.csc_matrix((-np.ones(finite_low.size), (np.arange(finite_low.size),
                                                       finite_low)), shape=(finite_low.size, n)),
            sp.csc_matrix((np.ones(finite_high.size), (np.arange(finite_high.size),
                                                       finite_high)),
                          shape=(finite_high.size, n))]
    limits = [-lower[finite_low], upper[finite_high]]
    if general is not None and general_upper is not None:
        rows.append(general)
        limits.append(general_upper)
    inequality = sp.vstack(rows)
    constraints = sp.vstack([equality, inequality]).tocsc()
    cones = [clarabel.ZeroConeT(equality.shape[0]),
             clarabel.NonnegativeConeT(inequality.shape[0])]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solver = clarabel.DefaultSolver(_hessian(layout), np.zeros(n), constraints,
                                    np.concatenate([rhs, *limits]), cones, settings)
    solution = solver.solve()
    status = str(solution.status)
    if "Solved" not in status or "Almost" in status:
        raise SolverError(f"global design QP: Clarabel stopped with status {status}")
    return _Solved(np.asarray(solution.x, dtype=float), "clarabel", int(solution.iterations))


def _equalities(layout: _Layout, blocks: Sequence[GraspBlocks], bounds: DesignBounds,
                tendon_force: float,
                amplitude_sum: float | None) -> tuple[sp.csc_matrix, FloatArray]:
    """Rows ``t − (Hβ − Lλ − δBp − Sk) = −δa``, ``Gβ = 0``, ``Σβ = s``, parameter equalities.

    Assembled as COO triplets, grasp by grasp.
    """
    rows, cols, vals, rhs = [], [], [], []
    row = 0
    for block, beta, limit, own in zip(blocks, layout.beta, layout.limit, layout.rows,
                                       strict=True):
        nv = block.hand_map.shape[0]
        pieces = ((-_TORQUE_SCALE * block.hand_map, beta.start),
                  (_TORQUE_SCALE * block.limit_map, limit.start),
                  (tendon_force * _TORQUE_SCALE / _LENGTH_SCALE * block.route_matrix,
                   layout.p.start),
                  (_TORQUE_SCALE / _STIFFNESS_SCALE * block.spring_matrix, layout.k.start),
                  (np.eye(nv), layout.t.start + own.start))
        for matrix, first in pieces:
            r, c = np.nonzero(matrix)
            rows.append(row + r)
            cols.append(first + c)
            vals.append(matrix[r, c])
        fixed = 0.0 if block.fixed_torque is None else block.fixed_torque
        rhs.append(-_TORQUE_SCALE * (tendon_force * block.route_offset + fixed))
        row += nv
        balance = block.grasp_map if amplitude_sum is None else np.vstack(
            (block.grasp_map, np.ones(block.grasp_map.shape[1])))
        r, c = np.nonzero(balance)
        rows.append(row + r)
        cols.append(beta.start + c)
        vals.append(balance[r, c])
        rhs.append(np.zeros(6) if amplitude_sum is None else np.append(np.zeros(6),
                                                                        amplitude_sum))
        row += balance.shape[0]
    for given, vector, columns, scale in (
            (bounds.p_equality, bounds.p_rhs, layout.p, _LENGTH_SCALE),
            (bounds.k_equality, bounds.k_rhs, layout.k, _STIFFNESS_SCALE)):
        if given is None or vector is None:
            continue
        matrix = np.asarray(given, dtype=float)
        r, c = np.nonzero(matrix)
        rows.append(row + r)
        cols.append(columns.start + c)
        vals.append(matrix[r, c])
        rhs.append(np.asarray(vector, dtype=float) * scale)
        row += matrix.shape[0]
    equality = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                     np.concatenate(cols))),
                             shape=(row, layout.width))
    return equality, np.concatenate(rhs)


def _box(layout: _Layout, bounds: DesignBounds) -> tuple[FloatArray, FloatArray]:
    """Variable bounds (scaled): β, λ ≥ 0; p and k within their bounds; t free."""
    lower = np.full(layout.width, -np.inf)
    upper = np.full(layout.width, np.inf)
    lower[:layout.p.start] = 0.0
    lower[layout.p], upper[layout.p] = (np.asarray(bounds.p_min) * _LENGTH_SCALE,
                                        np.asarray(bounds.p_max) * _LENGTH_SCALE)
    lower[layout.k], upper[layout.k] = (np.asarray(bounds.k_min) * _STIFFNESS_SCALE,
                                        np.asarray(bounds.k_max) * _STIFFNESS_SCALE)
    return lower, upper


def _general_inequalities(layout: _Layout, bounds: DesignBounds
                          ) -> tuple[sp.csc_matrix | None, FloatArray | None]:
    """``A p ≤ b`` rows over the full variable vector (scaled), or (None, None)."""
    if bounds.p_inequality is None or bounds.p_upper is None:
        return None, None
    matrix = np.asarray(bounds.p_inequality, dtype=float)
    r, c = np.nonzero(matrix)
    general = sp.csc_matrix((matrix[r, c], (r, layout.p.start + c)),
                            shape=(matrix.shape[0], layout.width))
    return general, np.asarray(bounds.p_upper, dtype=float) * _LENGTH_SCALE


def _residuals(layout: _Layout, blocks: Sequence[GraspBlocks], x: FloatArray,
               tendon_force: float) -> list[FloatArray]:
    """Per grasp, ``Hβ − Lλ − δ(Bp + a) − Sk`` [N·m], recomputed from the solution."""
    p = x[layout.p] / _LENGTH_SCALE
    k = x[layout.k] / _STIFFNESS_SCALE
    out = []
    for block, beta, limit in zip(blocks, layout.beta, layout.limit, strict=True):
        tendon = tendon_force * (block.route_matrix @ p + block.route_offset)
        fixed = 0.0 if block.fixed_torque is None else block.fixed_torque
        out.append(block.hand_map @ x[beta] - block.limit_map @ x[limit] - tendon
                   - block.spring_matrix @ k - fixed)
    return out
