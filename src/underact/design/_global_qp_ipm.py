r"""A structured interior point for the global design QP (backend ``"block-ipm"``).

The pool's QP couples N independent grasp blocks through a few design parameters only, so each
Newton system is solved by block elimination in batched numpy instead of a sparse factorisation
of the whole KKT matrix. In the solver's (scaled) units the problem is

.. math::

    \min_{u_j ≥ 0,\, z}\; ½ \sum_j \|W_j u_j − M_j z − c_j\|^2
    \quad\text{s.t.}\quad C_j u_j = d_j,\; E z = e,\; A z ≤ b

with u_j = [β_j; λ_j] (amplitudes and limit reactions) and z the free design parameters (the
box bounds are rows of A). Presolve:

* ``E z = e`` is eliminated: ``z = z_0 + Z ζ`` with Z an orthonormal null-space basis of E;
* each grasp's equality rows ``C_j`` are orthonormalised; dependent rows (the zero torque rows
  of a planar grasp map) are dropped, and a dependent row with a non-zero right-hand side is
  a certified infeasibility (a grasp that cannot balance the object);
* grasps with equal block shapes are stacked into 3-D arrays of at most ``_CHUNK`` grasps.

Mehrotra's predictor–corrector, with ``π_j = −(W_j u_j − M_j z − c_j)`` the residual's
multiplier, ``y_j`` the equality multipliers, ``s_j`` the duals of u_j ≥ 0 and ``w, v`` the
slack and dual of ``A ζ ≤ b``. With ``D_j = diag(s_j / u_j)``, ``Φ_j = [W_j; C_j]`` and
``N_j = [M_j Z; 0]``, the per-grasp matrix

.. math::  K_j = Φ_j D_j^{-1} Φ_jᵀ + \operatorname{diag}(I, 0)

(nv + q rows, SPD) gives ``Δω_j = [Δπ_j; Δy_j] = K_j^{-1} (ρ_j + N_j Δζ)``, and Δζ solves the
small SPD Schur complement ``(Σ_j N_jᵀ K_j^{-1} N_j + Aᵀ (v/w) A) Δζ = …``; Δu, Δs, Δw, Δv
follow. A step costs a few passes over the stacked Φ, linear in the pool size; ``Φ D⁻¹ Φᵀ =
K − diag`` and the products Φu, Φᵀω carried along with the steps save most of the others.

Numerics (measured on the paper gripper's pools, 140–10 000 grasps): near the optimum the
normal equations lose digits, so once the gap is below ``_ENDGAME`` the products are recomputed
exactly and each direction gets iterative refinement, on the reduced system and once on the
ω equations; each K_j is equilibrated and inverted, and a nearly singular one (a degenerate
grasp) gets a pseudo-inverse. Without these the primal residual stalled near 1e-7. The
start scales the floor of each grasp's duals by its own data and lifts a grasp whose
complementarity starts far below the pool's: a grasp whose joint torques its equilibrium
fixes has a zero least-norm dual, and without these the default pool's route solves broke
down at iteration 0 (``_start``). Every large reduction is an ``einsum``: a threaded BLAS
dot or gemv on this 2-core shared machine made the solve 3× slower.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from underact.exceptions import SolverError
from underact.typed import FloatArray, IntArray

__all__ = ["BlockQP", "BlockSolution", "GraspStack", "build_block_qp", "solve_block_qp"]

_RANK_TOL = 1e-13  # an eigenvalue of C Cᵀ below this × the largest: a dependent row
_CHUNK = 1024  # grasps per stack at most (keeps each work array ≲ 10 MB)
_STEP_FRACTION = 0.99  # of the step to the boundary
_ENDGAME = 1e-4  # relative gap below which directions are refined and products recomputed
_REDUCED_PASSES = 2  # refinement passes on the reduced system, in the endgame
_FULL_PASSES = 1  # refinement passes on the whole Newton system, in the endgame
_CONDITION_LIMIT = 1e10  # an equilibrated K_j whose inverse exceeds this goes through eigh
_PINV_TOL = 1e-14  # eigenvalues of an equilibrated matrix below this × the largest: dropped
_AHEAD = 1e-2  # a gap below this × the infeasibility is held while feasibility catches up
_LOOSE = 100.0  # a breakdown is accepted within this × the tolerance
_CENTRED = 0.1  # a grasp starts with mean u·s at least this × the pool's mean (see _start)


@dataclass(frozen=True, slots=True, kw_only=True)
class GraspStack:
    """Grasps with blocks of one shape, stacked: the input of :func:`build_block_qp`.

    b grasps, nv residual rows, n columns u = [β; λ], q equality rows, m design parameters
    (the solver's scaled units).

    Attributes
    ----------
    index
        (b,) int: the grasps' positions in the pool.
    hand
        (b, nv, n) float: W.
    design
        (b, nv, m) float: M.
    offset
        (b, nv) float: c.
    balance, balance_rhs
        (b, q, n) and (b, q) float: C and d.
    """

    index: IntArray
    hand: FloatArray
    design: FloatArray
    offset: FloatArray
    balance: FloatArray
    balance_rhs: FloatArray


@dataclass(frozen=True, slots=True, kw_only=True)
class _Stack:
    """A chunk of one GraspStack (rows ``rows`` of input stack ``source``), presolved.

    ``phi = [W; C]`` (b, k, n), k = nv + q, C with orthonormal rows (zero where dropped);
    ``phi_t`` its transpose (b, n, k); ``design = M Z`` (b, nv, m'); ``target =
    [c + M z_0; d]`` (b, k); ``diagonal`` (b, k): 1 on the residual and the dropped rows.
    """

    source: int
    rows: slice
    nv: int
    phi: FloatArray
    phi_t: FloatArray
    design: FloatArray
    target: FloatArray
    diagonal: FloatArray


@dataclass(frozen=True, slots=True, kw_only=True)
class BlockQP:
    """The QP of the module docstring, prepared for :func:`solve_block_qp`.

    Attributes
    ----------
    stacks
        Chunks of at most ``_CHUNK`` grasps of the input stacks.
    sizes
        Per input stack, (b, n): the shape of its columns u.
    rows, upper
        (r, m') float and (r,) float: ``A Z ζ ≤ b − A z_0``, rows of unit norm.
    basis, origin
        (m, m') float and (m,) float: ``z = z_0 + Z ζ``.
    start
        (m',) float: the starting ζ (the box centre projected onto ``E z = e``).
    """

    stacks: tuple[_Stack, ...]
    sizes: tuple[tuple[int, int], ...]
    rows: FloatArray
    upper: FloatArray
    basis: FloatArray
    origin: FloatArray
    start: FloatArray


@dataclass(frozen=True, slots=True, kw_only=True)
class BlockSolution:
    """The optimum found by :func:`solve_block_qp`.

    Attributes
    ----------
    columns
        Per input :class:`GraspStack`, (b, n) float: u = [β; λ] (≥ 0).
    design
        (m,) float: z.
    iterations
        Interior-point iterations.
    status
        ``"solved"``, or ``"solved to reduced accuracy"`` when the steps broke down with the
        iterate within ``_LOOSE`` × the tolerance.
    """

    columns: tuple[FloatArray, ...]
    design: FloatArray
    iterations: int
    status: str


def build_block_qp(stacks: Sequence[GraspStack], *, lower: FloatArray, upper: FloatArray,
                   equality: FloatArray | None, equality_rhs: FloatArray | None,
                   inequality: FloatArray | None,
                   inequality_upper: FloatArray | None) -> BlockQP:
    """Presolve and reparametrise the QP of the module docstring.

    Parameters
    ----------
    stacks
        The grasps, by block shape.
    lower, upper
        (m,) float, finite: box bounds of z.
    equality, equality_rhs
        (E, m) and (E,) float, or None: ``E z = e``.
    inequality, inequality_upper
        (I, m) and (I,) float, or None: ``A z ≤ b``.

    Raises
    ------
    SolverError
        A grasp's equalities or the design equalities are inconsistent, or a design row
        without free parameters is violated (the problem is infeasible).
    """
    m = lower.size
    basis, origin = _null_space(equality, equality_rhs, m)
    start = basis.T @ (0.5 * (lower + upper) - origin)
    rows = [np.eye(m), -np.eye(m)]
    limits = [upper, -lower]
    if inequality is not None and inequality_upper is not None:
        rows.append(inequality)
        limits.append(inequality_upper)
    reduced, bound = _design_rows(np.vstack(rows), np.concatenate(limits), basis, origin)
    chunks = tuple(_stack(i, stack, slice(first, first + _CHUNK), basis, origin)
                   for i, stack in enumerate(stacks)
                   for first in range(0, stack.index.size, _CHUNK))
    return BlockQP(stacks=chunks, sizes=tuple(s.hand.shape[::2] for s in stacks),
                   rows=reduced, upper=bound, basis=basis, origin=origin, start=start)


def _null_space(equality: FloatArray | None, rhs: FloatArray | None,
                m: int) -> tuple[FloatArray, FloatArray]:
    """Z (orthonormal columns) and z_0 (least norm) with ``{z : E z = e} = {z_0 + Z ζ}``."""
    if equality is None or rhs is None or equality.shape[0] == 0:
        return np.eye(m), np.zeros(m)
    left, singular, right_t = np.linalg.svd(equality, full_matrices=True)
    rank = int(np.sum(singular > np.sqrt(_RANK_TOL) * max(singular.max(initial=0.0), 1e-300)))
    origin = right_t[:rank].T @ ((left[:, :rank].T @ rhs) / singular[:rank])
    if np.max(np.abs(equality @ origin - rhs), initial=0.0) > 1e-9 * (1.0 + np.abs(rhs).max()):
        raise SolverError("global design QP: block-ipm presolve: the parameter equalities are "
                          "inconsistent")
    return np.ascontiguousarray(right_t[rank:].T), origin


def _design_rows(rows: FloatArray, limits: FloatArray, basis: FloatArray,
                 origin: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Rows in ζ, scaled to unit norm; rows without free parameters checked and dropped."""
    reduced = rows @ basis
    bound = limits - rows @ origin
    norm = np.linalg.norm(reduced, axis=1)
    empty = norm <= 1e-12 * np.maximum(np.linalg.norm(rows, axis=1), 1e-300)
    if np.any(bound[empty] < -1e-9 * (1.0 + np.abs(limits[empty]))):
        raise SolverError("global design QP: block-ipm presolve: the parameter bounds and "
                          "equalities leave no feasible design")
    keep = ~empty
    return reduced[keep] / norm[keep, None], bound[keep] / norm[keep]


def _stack(source: int, stack: GraspStack, rows: slice, basis: FloatArray,
           origin: FloatArray) -> _Stack:
    """A chunk of ``stack`` with orthonormalised equality rows (dependent ones dropped)."""
    w, m_full, c, d = (stack.hand[rows], stack.design[rows], stack.balance[rows],
                       stack.balance_rhs[rows])
    eigenvalues, vectors = np.linalg.eigh(c @ c.transpose(0, 2, 1))
    dropped = eigenvalues <= _RANK_TOL * np.maximum(eigenvalues[:, -1:], 1e-300)
    projected = (d[:, None, :] @ vectors)[:, 0]  # Uᵀ d
    size = 1.0 + np.abs(d).max(axis=1, keepdims=True, initial=0.0)
    broken = dropped & (np.abs(projected) > 1e-9 * size)
    if np.any(broken):
        grasp = int(stack.index[rows][np.flatnonzero(broken.any(axis=1))[0]])
        raise SolverError(f"global design QP: block-ipm presolve: the equality rows of grasp "
                          f"{grasp} (index in the pool) are inconsistent: it cannot balance "
                          f"the object")
    scale = np.where(dropped, 0.0, 1.0 / np.sqrt(np.where(dropped, 1.0, eigenvalues)))
    phi = np.concatenate((w, (vectors * scale[:, None, :]).transpose(0, 2, 1) @ c), axis=1)
    b, nv = w.shape[:2]
    return _Stack(source=source, rows=rows, nv=nv, phi=phi,
                  phi_t=np.ascontiguousarray(phi.transpose(0, 2, 1)),
                  design=np.ascontiguousarray(m_full @ basis),
                  target=np.concatenate((stack.offset[rows] + m_full @ origin,
                                         scale * projected), axis=1),
                  diagonal=np.concatenate((np.ones((b, nv)), dropped.astype(float)), axis=1))


@dataclass(slots=True)
class _Point:
    """One stack's iterate: u, s (b, n) and ω = [π; y] (b, k), k = nv + q.

    ``phi_u`` = Φu (b, k) and ``phi_t_omega`` = Φᵀω (b, n) are carried along with the steps
    (updated from the directions' own products) and recomputed exactly in the endgame.
    """

    u: FloatArray
    s: FloatArray
    omega: FloatArray
    phi_u: FloatArray
    phi_t_omega: FloatArray


@dataclass(slots=True)
class _Design:
    """The design's iterate: ζ (m'); the slack w and dual v of ``A ζ ≤ b`` (r)."""

    zeta: FloatArray
    w: FloatArray
    v: FloatArray


@dataclass(frozen=True, slots=True)
class _Iterate:
    points: list[_Point]
    design: _Design


@dataclass(frozen=True, slots=True)
class _Direction:
    """One stack's direction: Δu, Δs (b, n), Δω (b, k), ΦΔu (b, k), ΦᵀΔω (b, n)."""

    u: FloatArray
    s: FloatArray
    omega: FloatArray
    phi_u: FloatArray
    phi_t_omega: FloatArray

    def plus(self, other: _Direction) -> _Direction:
        return _Direction(self.u + other.u, self.s + other.s, self.omega + other.omega,
                          self.phi_u + other.phi_u, self.phi_t_omega + other.phi_t_omega)


@dataclass(frozen=True, slots=True)
class _Step:
    """A whole direction: per stack, and the design's Δζ, Δw, Δv."""

    points: list[_Direction]
    design: _Design

    def plus(self, other: _Step) -> _Step:
        return _Step([a.plus(b) for a, b in zip(self.points, other.points, strict=True)],
                     _Design(self.design.zeta + other.design.zeta,
                             self.design.w + other.design.w, self.design.v + other.design.v))


@dataclass(frozen=True, slots=True)
class _Rhs:
    """One stack's right-hand side of the Newton equations (see _solve).

    ``standard``: a_u = Φᵀω + s (the dual residual's negative) — its share of D⁻¹h is
    D⁻¹Φᵀω; ``extra`` (b, n) or None: the rest of D⁻¹h; ``xi_u`` (b, n): ξ/u, with ξ the
    complementarity right-hand side; ``omega`` (b, k): a_ω.
    """

    standard: bool
    extra: FloatArray | None
    xi_u: FloatArray
    omega: FloatArray


@dataclass(frozen=True, slots=True)
class _DesignRhs:
    """The design's right-hand sides: a_ζ (m'), ξ_w (r), a_v (r)."""

    zeta: FloatArray
    xi_w: FloatArray
    v: FloatArray


@dataclass(frozen=True, slots=True)
class _Factor:
    """One stack's Newton matrices at an iterate.

    D⁻¹ = u/s and D = s/u (b, n); K and K⁻¹ (b, k, k); K⁻¹N (b, k, m'); D⁻¹Φᵀω (b, n).
    """

    d_inverse: FloatArray
    d: FloatArray
    matrix: FloatArray
    inverse: FloatArray
    inverse_n: FloatArray
    scaled_phi_t_omega: FloatArray


@dataclass(frozen=True, slots=True)
class _Schur:
    """The design's matrices: H = Aᵀ (v/w) A and S⁻¹ = (Σ_j N_jᵀ K_j⁻¹ N_j + H)⁻¹ (m', m')."""

    barrier: FloatArray
    inverse: FloatArray


@dataclass(frozen=True, slots=True)
class _Error:
    """Relative errors of an iterate: the largest residual and the duality gap."""

    infeasibility: float
    gap: float

    @property
    def worst(self) -> float:
        return max(self.infeasibility, self.gap)


class _Breakdown(Exception):
    """A Newton step could not be computed or taken."""


def solve_block_qp(qp: BlockQP, *, tolerance: float = 1e-8,
                   max_iterations: int = 60) -> BlockSolution:
    """Mehrotra predictor–corrector on :class:`BlockQP` (module docstring).

    Parameters
    ----------
    tolerance
        Relative stopping tolerance of the primal and dual residuals (against their largest
        terms) and of the duality gap (against max(1, objective); it bounds the objective's
        error).
    max_iterations
        Iteration limit (the paper gripper's pools take 11–35; an infeasible pool, which
        this method cannot certify, ends here or in a breakdown, and so does an unbounded
        optimal set, e.g. a grasp with limit columns +e_j and −e_j, whose reactions are
        free along a ray).

    Raises
    ------
    SolverError
        No optimum within ``max_iterations``; or the Newton steps broke down (a singular
        matrix, a stalled step, non-finite values) before ``_LOOSE`` × ``tolerance`` was met.
    """
    x = _start(qp)
    endgame = False
    for iteration in range(max_iterations):
        if endgame:
            _recompute_products(qp, x)
        residual, error = _residuals(qp, x)
        if error.worst <= tolerance:
            if not endgame:  # confirm with exact products before stopping
                _recompute_products(qp, x)
                residual, error = _residuals(qp, x)
            if error.worst <= tolerance:
                return _solution(qp, x, iteration, "solved")
        endgame = endgame or error.gap < _ENDGAME
        try:
            _step(qp, x, residual, error, endgame)
        except _Breakdown as failure:
            _recompute_products(qp, x)
            if _residuals(qp, x)[1].worst <= _LOOSE * tolerance:
                return _solution(qp, x, iteration, "solved to reduced accuracy")
            raise SolverError(f"global design QP: block-ipm broke down at iteration "
                              f"{iteration} ({failure})") from failure
    raise SolverError(f"global design QP: block-ipm reached {max_iterations} iterations")


def _times(stack: _Stack, u: FloatArray) -> FloatArray:
    """Φ u: (b, n) → (b, k)."""
    out: FloatArray = np.einsum("bkn,bn->bk", stack.phi, u)  # einsum: no threaded BLAS
    return out


def _t_times(stack: _Stack, omega: FloatArray) -> FloatArray:
    """Φᵀ ω: (b, k) → (b, n)."""
    return (stack.phi_t @ omega[:, :, None])[:, :, 0]


def _matvec(matrix: FloatArray, vector: FloatArray) -> FloatArray:
    """(b, k, l) @ (b, l) → (b, k)."""
    return (matrix @ vector[:, :, None])[:, :, 0]


def _design_times(stack: _Stack, zeta: FloatArray) -> FloatArray:
    """[M ζ; 0]: (m',) → (b, k)."""
    out = np.zeros(stack.target.shape)
    out[:, :stack.nv] = np.einsum("bvm,m->bv", stack.design, zeta)
    return out


def _design_t_times(stack: _Stack, omega: FloatArray) -> FloatArray:
    """Σ_j M_jᵀ π_j: (b, k) → (m',)."""
    out: FloatArray = np.einsum("bvm,bv->m", stack.design, omega[:, :stack.nv])
    return out


def _rows_times(qp: BlockQP, zeta: FloatArray) -> FloatArray:
    """A ζ: (m',) → (r,)."""
    out: FloatArray = np.einsum("rm,m->r", qp.rows, zeta)
    return out


def _rows_t_times(qp: BlockQP, v: FloatArray) -> FloatArray:
    """Aᵀ v: (r,) → (m',)."""
    out: FloatArray = np.einsum("rm,r->m", qp.rows, v)
    return out


def _top(arrays: Sequence[FloatArray]) -> float:
    return max((float(np.abs(a).max(initial=0.0)) for a in arrays), default=0.0)


def _gap(x: _Iterate) -> float:
    return (sum(float(np.einsum("bn,bn->", p.u, p.s)) for p in x.points)
            + float(np.einsum("r,r->", x.design.w, x.design.v)))


def _count(x: _Iterate) -> int:
    return sum(p.u.size for p in x.points) + x.design.w.size


def _start(qp: BlockQP) -> _Iterate:
    """Mehrotra's start: least-norm primal and dual points, shifted to balanced positives.

    The shifts are per grasp (:func:`_balanced`, the floor of s relative to max |Wᵀπ|),
    then each grasp's s is lifted to a mean u·s ≥ ``_CENTRED`` × the pool's mean μ
    (:func:`_centred`). The design duals v start from the least-norm solution of the
    design's dual equation, at least μ / w.

    Both safeguards are for a grasp whose joint torques its equilibrium fixes: rows W in
    the row space of C, so Wu = T Cu = T d for every feasible u (28 of the 838 grasps of
    the paper gripper's default pool where this was found, four-contact screwdriver and
    toy-plane grasps). Its least-norm dual s = −(I − CᵀC) Wᵀπ is zero, yet any
    s ∈ range(Cᵀ) balances the dual equation with some y; its u is free along null(C),
    where the objective is flat and only the barrier, of curvature s/u, holds it. With
    the former absolute floor such a grasp started at s = 1e-8 (u ~ 0.05, the pool's
    μ = 37), and the first corrector, asked to raise its u·s from 1e-10 to σμ, moved u by
    −7e8 along null(C): step lengths of 5.7e-11 and 9.8e-11, breakdowns at iteration 0 of
    both stage-1 route solves there. Measured on that pool: with both safeguards the
    stage-1 solves take 24 and 25 iterations and the ad-hoc and stage-2 solves 19–20
    (37–38 before); with the floor alone 26, 28 and 21; the lift alone fails on a pool
    where every grasp is of this kind (μ itself is then at the floor). The synthetic pools
    of bench/global_qp.py have no such grasp and keep their iteration counts.
    """
    points = []
    zeta = qp.start.copy()
    for stack in qp.stacks:
        nv = stack.nv
        u = _t_times(stack, np.concatenate((np.zeros_like(stack.target[:, :nv]),
                                            stack.target[:, nv:]), axis=1))  # Cᵀd: C u = d
        omega = stack.target - _times(stack, u) + _design_times(stack, zeta)
        omega[:, nv:] = 0.0
        w_pi = _t_times(stack, omega)  # Wᵀπ
        omega[:, nv:] = -_times(stack, w_pi)[:, nv:]  # the least-norm s
        s = -_t_times(stack, omega)
        u = u + np.maximum(-1.5 * u.min(axis=1, keepdims=True), 0.0)
        s = s + np.maximum(-1.5 * s.min(axis=1, keepdims=True), 0.0)
        u, s = _balanced(u, s, np.abs(w_pi).max(axis=1, keepdims=True))
        points.append(_Point(u=u, s=s, omega=omega, phi_u=_times(stack, u),
                             phi_t_omega=_t_times(stack, omega)))
    mu = _centred(points)
    w = qp.upper - _rows_times(qp, zeta)
    if not w.size:
        return _Iterate(points, _Design(zeta=zeta, w=w, v=w.copy()))
    w = np.maximum(w, 1e-2 * max(float(np.abs(w).mean()), 1e-6))
    gradient = np.zeros(qp.start.size)
    for stack, p in zip(qp.stacks, points, strict=True):
        gradient += _design_t_times(stack, p.omega)
    v = np.linalg.lstsq(qp.rows.T, -gradient, rcond=None)[0]
    v = np.maximum(v + max(-1.5 * float(v.min()), 0.0), mu / w)
    return _Iterate(points, _Design(zeta=zeta, w=w, v=v))


def _centred(points: Sequence[_Point]) -> float:
    """Lift each grasp's s to a mean u·s ≥ ``_CENTRED`` μ, μ the pool's mean u·s; return μ.

    The shift is added to s, not u: u = Cᵀd (shifted) meets the grasp's equalities, and the
    grasps that need the lift are those whose s is a free choice (:func:`_start`).
    """
    mu = float(np.mean([np.mean(p.u * p.s) for p in points])) if points else 1.0
    for p in points:
        deficit = _CENTRED * mu - np.mean(p.u * p.s, axis=1, keepdims=True)
        p.s += np.maximum(deficit, 0.0) / np.mean(p.u, axis=1, keepdims=True)
    return float(np.mean([np.mean(p.u * p.s) for p in points])) if points else 1.0


def _balanced(u: FloatArray, s: FloatArray,
              dual_scale: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Mehrotra's second shift, grasp by grasp, with a floor for all-zero rows.

    The floor of s is 1e-2 × the larger of max |s| and ``dual_scale`` (b, 1), max |Wᵀπ|
    (the dual equation's terms): a grasp's least-norm s can be exactly zero (:func:`_start`).
    """
    product = np.sum(u * s, axis=1, keepdims=True)
    sum_u, sum_s = np.sum(u, axis=1, keepdims=True), np.sum(s, axis=1, keepdims=True)
    floor_u = 1e-2 * np.maximum(np.abs(u).max(axis=1, keepdims=True), 1e-6)
    floor_s = 1e-2 * np.maximum(np.maximum(np.abs(s).max(axis=1, keepdims=True), dual_scale),
                                1e-6)
    u = u + np.maximum(0.5 * product / np.maximum(sum_s, 1e-300), floor_u)
    s = s + np.maximum(0.5 * product / np.maximum(sum_u, 1e-300), floor_s)
    return u, s


def _recompute_products(qp: BlockQP, x: _Iterate) -> None:
    for stack, p in zip(qp.stacks, x.points, strict=True):
        p.phi_u = _times(stack, p.u)
        p.phi_t_omega = _t_times(stack, p.omega)


@dataclass(frozen=True, slots=True)
class _Residual:
    """KKT residuals.

    Per stack r_u = −Φᵀω − s (b, n) and r_ω = [c + Mζ − Wu − π; d − Cu] (b, k); the
    design's r_ζ = Σ Mᵀπ + Aᵀv (m') and r_v = b − Aζ − w (r).
    """

    u: list[FloatArray]
    omega: list[FloatArray]
    zeta: FloatArray
    v: FloatArray


def _residuals(qp: BlockQP, x: _Iterate) -> tuple[_Residual, _Error]:
    """KKT residuals, and the largest of them relative to its terms (and the relative gap)."""
    r_u, r_omega = [], []
    r_zeta = _rows_t_times(qp, x.design.v)
    dual_terms, pi_terms, y_terms = _top([r_zeta]), 0.0, 0.0
    pi_error, y_error, dual_error, objective = 0.0, 0.0, 0.0, 0.0
    for stack, p in zip(qp.stacks, x.points, strict=True):
        nv = stack.nv
        target = stack.target + _design_times(stack, x.design.zeta)
        omega = target - p.phi_u
        omega[:, :nv] -= p.omega[:, :nv]
        dual = -p.phi_t_omega - p.s
        mt_pi = _design_t_times(stack, p.omega)
        r_u.append(dual)
        r_omega.append(omega)
        r_zeta = r_zeta + mt_pi
        pi_terms = max(pi_terms, _top([target[:, :nv], p.phi_u[:, :nv], p.omega[:, :nv]]))
        y_terms = max(y_terms, _top([target[:, nv:], p.phi_u[:, nv:]]))
        dual_terms = max(dual_terms, _top([p.phi_t_omega, p.s, mt_pi]))
        pi_error = max(pi_error, _top([omega[:, :nv]]))
        y_error = max(y_error, _top([omega[:, nv:]]))
        dual_error = max(dual_error, _top([dual]))
        objective += 0.5 * float(np.einsum("bv,bv->", p.omega[:, :nv], p.omega[:, :nv]))
    a_zeta = _rows_times(qp, x.design.zeta)
    r_v = qp.upper - a_zeta - x.design.w
    v_terms = _top([qp.upper, a_zeta, x.design.w])
    infeasibility = max(pi_error / (1.0 + pi_terms), y_error / (1.0 + y_terms),
                        max(dual_error, _top([r_zeta])) / (1.0 + dual_terms),
                        _top([r_v]) / (1.0 + v_terms))
    error = _Error(infeasibility=infeasibility, gap=_gap(x) / max(1.0, objective))
    return _Residual(r_u, r_omega, r_zeta, r_v), error


def _step(qp: BlockQP, x: _Iterate, residual: _Residual, error: _Error,
          endgame: bool) -> None:
    """One predictor–corrector step, applied to x in place."""
    count = _count(x)
    mu = _gap(x) / count
    passes = (_REDUCED_PASSES, _FULL_PASSES) if endgame else (0, 0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        factors = [_factor(stack, p) for stack, p in zip(qp.stacks, x.points, strict=True)]
        schur = _schur(qp, factors, x.design)
        rhs = [_Rhs(True, None, -p.s, r) for p, r in zip(x.points, residual.omega,
                                                          strict=True)]
        design_rhs = _DesignRhs(-residual.zeta, -x.design.w * x.design.v, residual.v)
        affine = _refined(qp, x, factors, schur, rhs, design_rhs, passes)
        alpha = min(1.0, _max_step(x, affine))
        products = [d.u * d.s for d in affine.points]
        design_product = affine.design.w * affine.design.v
        cross = sum(float(np.sum(q)) for q in products) + float(np.sum(design_product))
        mu_affine = max(((1.0 - alpha) * mu * count + alpha * alpha * cross) / count, 0.0)
        sigma = min(1.0, (mu_affine / mu) ** 3) if mu > 0 else 0.0
        if error.gap < _AHEAD * error.infeasibility:
            sigma = 1.0  # the gap is far ahead of feasibility: hold μ, restore feasibility
        target = sigma * mu
        rhs = []
        for p, q, r in zip(x.points, products, residual.omega, strict=True):
            g = target - q
            rhs.append(_Rhs(True, g / p.s, g / p.u - p.s, r))
        design_rhs = _DesignRhs(-residual.zeta, target - x.design.w * x.design.v
                                - design_product, residual.v)
        step = _refined(qp, x, factors, schur, rhs, design_rhs, passes)
        alpha = min(1.0, _max_step(x, step))
        alpha *= _STEP_FRACTION
        if not np.isfinite(alpha) or alpha < 1e-10:
            raise _Breakdown(f"step length {alpha:.1e}")
        _apply(x, step, alpha)
    if not all(np.all(np.isfinite(p.u)) and np.all(np.isfinite(p.omega))
               for p in x.points):
        raise _Breakdown("non-finite iterate")


def _factor(stack: _Stack, p: _Point) -> _Factor:
    d_inverse = p.u / p.s
    k = (stack.phi * d_inverse[:, None, :]) @ stack.phi_t
    diagonal = np.arange(k.shape[1])
    k[:, diagonal, diagonal] += stack.diagonal
    inverse = _spd_inverse(k)
    return _Factor(d_inverse, p.s / p.u, k, inverse, inverse[:, :, :stack.nv] @ stack.design,
                   d_inverse * p.phi_t_omega)


def _spd_inverse(matrix: FloatArray) -> FloatArray:
    """Inverses of SPD matrices (b, k, k), equilibrated; nearly singular ones by eigh.

    A nearly singular K_j (a degenerate grasp near the optimum) has its null directions
    dropped, as in a pseudo-inverse; the refinement passes recover the rest.
    """
    if not np.all(np.isfinite(matrix)):
        raise _Breakdown("non-finite Newton matrix")
    diagonal = np.einsum("bii->bi", matrix)
    scale = 1.0 / np.sqrt(np.where(diagonal > 0, diagonal, 1.0))
    outer = scale[:, :, None] * scale[:, None, :]
    equilibrated = matrix * outer
    try:
        inverse = np.linalg.inv(equilibrated)
        bad = ~(np.abs(inverse).max(axis=(1, 2)) <= _CONDITION_LIMIT)  # NaN is bad too
    except np.linalg.LinAlgError:
        inverse = np.zeros_like(equilibrated)
        bad = np.ones(matrix.shape[0], dtype=bool)
    if np.any(bad):
        inverse[bad] = _pseudo_inverse(equilibrated[bad])
    return inverse * outer


def _pseudo_inverse(matrix: FloatArray) -> FloatArray:
    """Pseudo-inverses of symmetric PSD matrices (…, k, k) by eigh, tiny eigenvalues dropped."""
    values, vectors = np.linalg.eigh(matrix)
    keep = values > _PINV_TOL * values[..., -1:]
    inverse_values = np.where(keep, 1.0 / np.where(keep, values, 1.0), 0.0)
    out: FloatArray = (vectors * inverse_values[..., None, :]) @ np.swapaxes(vectors, -1, -2)
    return out


def _schur(qp: BlockQP, factors: Sequence[_Factor], design: _Design) -> _Schur:
    """S⁻¹ equilibrated, null directions dropped."""
    barrier = np.einsum("ri,rj->ij", qp.rows * (design.v / design.w)[:, None], qp.rows)
    matrix = barrier
    for stack, factor in zip(qp.stacks, factors, strict=True):
        matrix = matrix + np.einsum("bvm,bvk->mk", stack.design,
                                    factor.inverse_n[:, :stack.nv])
    if matrix.size == 0:
        return _Schur(barrier, matrix)
    if not np.all(np.isfinite(matrix)):
        raise _Breakdown("non-finite design Schur complement")
    diagonal = np.diag(matrix)
    scale = 1.0 / np.sqrt(np.where(diagonal > 0, diagonal, 1.0))
    outer = scale[:, None] * scale[None, :]
    return _Schur(barrier, _pseudo_inverse(0.5 * (matrix + matrix.T) * outer) * outer)


def _solve(qp: BlockQP, x: _Iterate, factors: Sequence[_Factor], schur: _Schur,
           rhs: Sequence[_Rhs], design_rhs: _DesignRhs, refinements: int) -> _Step:
    """The Newton direction for the right-hand sides (a_u, ξ_u, a_ω, a_ζ, ξ_w, a_v).

    Equations: ``−ΦᵀΔω − Δs = a_u``, ``s Δu + u Δs = ξ_u``, ``Φ Δu + [Δπ; 0] − N Δζ = a_ω``,
    ``Σ N_jᵀ Δω_j + AᵀΔv = a_ζ``, ``v Δw + w Δv = ξ_w``, ``A Δζ + Δw = a_v``, N = [M; 0].
    With ``h = a_u + ξ_u / u``: ``Δu = D⁻¹(h + ΦᵀΔω)``, ``Δs = (ξ_u − s Δu)/u``, and the
    reduced system ``K_j Δω_j − N_j Δζ = ρ_j = a_ω − Φ D⁻¹ h``, ``Σ N_jᵀ Δω_j + H Δζ = g``,
    solved by block elimination and ``refinements`` passes of iterative refinement (its
    matrices are exact, their inverses lose digits). ``Φ D⁻¹ Φᵀ = K − diag`` saves the pass
    over Φ for the standard part of h.
    """
    v, w = x.design.v, x.design.w
    g = design_rhs.zeta - _rows_t_times(qp, (design_rhs.xi_w - v * design_rhs.v) / w)
    rhos = []
    for stack, p, f, r in zip(qp.stacks, x.points, factors, rhs, strict=True):
        rho = r.omega.copy()
        if r.standard:
            rho -= _matvec(f.matrix, p.omega) - stack.diagonal * p.omega
        if r.extra is not None:
            rho -= _times(stack, r.extra)
        rhos.append(rho)
    omegas, d_zeta = _reduced_solve(qp, factors, schur, rhos, g)
    for _ in range(refinements):
        e_rho = [rho - _matvec(f.matrix, omega) + _design_times(stack, d_zeta)
                 for stack, f, rho, omega in zip(qp.stacks, factors, rhos, omegas, strict=True)]
        e_g = g - schur.barrier @ d_zeta
        for stack, omega in zip(qp.stacks, omegas, strict=True):
            e_g = e_g - _design_t_times(stack, omega)
        delta_omegas, delta_zeta = _reduced_solve(qp, factors, schur, e_rho, e_g)
        omegas = [o + d for o, d in zip(omegas, delta_omegas, strict=True)]
        d_zeta = d_zeta + delta_zeta
    points = []
    for stack, f, r, rho, omega in zip(qp.stacks, factors, rhs, rhos, omegas, strict=True):
        phi_t_omega = _t_times(stack, omega)
        d_u = f.d_inverse * phi_t_omega
        if r.standard:
            d_u += f.scaled_phi_t_omega
        if r.extra is not None:
            d_u += r.extra
        d_s = r.xi_u - f.d * d_u
        phi_u = r.omega - rho + _matvec(f.matrix, omega) - stack.diagonal * omega
        points.append(_Direction(d_u, d_s, omega, phi_u, phi_t_omega))
    d_w = design_rhs.v - _rows_times(qp, d_zeta)
    return _Step(points, _Design(zeta=d_zeta, w=d_w, v=(design_rhs.xi_w - v * d_w) / w))


def _reduced_solve(qp: BlockQP, factors: Sequence[_Factor], schur: _Schur,
                   rhos: Sequence[FloatArray],
                   g: FloatArray) -> tuple[list[FloatArray], FloatArray]:
    """Block elimination: ``S Δζ = g − Σ Nᵀ K⁻¹ ρ``, then ``Δω = K⁻¹ ρ + K⁻¹ N Δζ``."""
    partial = [_matvec(f.inverse, rho) for f, rho in zip(factors, rhos, strict=True)]
    right = g
    for stack, omega in zip(qp.stacks, partial, strict=True):
        right = right - _design_t_times(stack, omega)
    d_zeta = schur.inverse @ right
    omegas = [omega + f.inverse_n @ d_zeta for f, omega in zip(factors, partial, strict=True)]
    return omegas, d_zeta


def _refined(qp: BlockQP, x: _Iterate, factors: Sequence[_Factor], schur: _Schur,
             rhs: Sequence[_Rhs], design_rhs: _DesignRhs, passes: tuple[int, int]) -> _Step:
    """The direction, with passes = (reduced, full) of iterative refinement."""
    step = _solve(qp, x, factors, schur, rhs, design_rhs, passes[0])
    for _ in range(passes[1]):
        defect, design_defect = _defect(qp, x, step, rhs, design_rhs)
        step = step.plus(_solve(qp, x, factors, schur, defect, design_defect, passes[0]))
    return step


def _defect(qp: BlockQP, x: _Iterate, step: _Step, rhs: Sequence[_Rhs],
            design_rhs: _DesignRhs) -> tuple[list[_Rhs], _DesignRhs]:
    """The right-hand sides minus the Newton equations at ``step``, ΦΔu by a pass over Φ.

    Only the ω equations carry a defect worth correcting: _solve meets the u and
    complementarity equations to rounding by construction (measured: 1e-17 against 1e-6 for
    ω in the endgame), but Δu = D⁻¹(h + ΦᵀΔω) cancels digits where D⁻¹ is large.
    """
    out = []
    a_zeta = design_rhs.zeta - _rows_t_times(qp, step.design.v)
    for stack, p, d, r in zip(qp.stacks, x.points, step.points, rhs, strict=True):
        a_omega = r.omega - _times(stack, d.u) + _design_times(stack, step.design.zeta)
        a_omega[:, :stack.nv] -= d.omega[:, :stack.nv]
        out.append(_Rhs(False, None, np.zeros_like(p.u), a_omega))
        a_zeta = a_zeta - _design_t_times(stack, d.omega)
    design = _DesignRhs(
        a_zeta, design_rhs.xi_w - x.design.v * step.design.w - x.design.w * step.design.v,
        design_rhs.v - _rows_times(qp, step.design.zeta) - step.design.w)
    return out, design


def _ratio(value: FloatArray, change: FloatArray) -> float:
    """The largest α ≤ ∞ with value + α change ≥ 0 (value > 0)."""
    if value.size == 0:
        return np.inf
    shrink = -float(np.min(change / value))
    return 1.0 / shrink if shrink > 0 else np.inf


def _max_step(x: _Iterate, step: _Step) -> float:
    alpha = min(_ratio(x.design.w, step.design.w), _ratio(x.design.v, step.design.v))
    for p, d in zip(x.points, step.points, strict=True):
        alpha = min(alpha, _ratio(p.u, d.u), _ratio(p.s, d.s))
    return alpha


def _apply(x: _Iterate, step: _Step, alpha: float) -> None:
    for p, d in zip(x.points, step.points, strict=True):
        p.u += alpha * d.u
        p.s += alpha * d.s
        p.omega += alpha * d.omega
        p.phi_u += alpha * d.phi_u
        p.phi_t_omega += alpha * d.phi_t_omega
    x.design.zeta += alpha * step.design.zeta
    x.design.w += alpha * step.design.w
    x.design.v += alpha * step.design.v


def _solution(qp: BlockQP, x: _Iterate, iterations: int, status: str) -> BlockSolution:
    columns = [np.zeros(size) for size in qp.sizes]
    for stack, p in zip(qp.stacks, x.points, strict=True):
        columns[stack.source][stack.rows] = p.u
    return BlockSolution(columns=tuple(columns), design=qp.origin + qp.basis @ x.design.zeta,
                         iterations=iterations, status=status)
