"""Dense NNLS backend: the equality-weighted least-squares form of the per-grasp QP, polished.

``min ½|Mx|² s.t. Ax = b, x ≥ 0`` is solved in three steps:

1. the weighted nonnegative least-squares problem ``min |[M; w·A] x − [0; w·b]|`` (Lawson–Hanson,
   scipy's compiled ``nnls``) picks the support of the solution; it meets ``Ax = b`` only to
   about ``|ν|/w²``, which can move the objective by 1e-5 relative on ill-conditioned grasps;
2. a polish solves the equality-constrained least squares exactly on that support (one KKT
   solve), which meets ``Ax = b`` to rounding and yields the multipliers ν;
3. when the weighted solution misses ``Ax = b``, a phase-1 NNLS ``min_{x≥0} |Ax − b|`` decides:
   its residual ``y = b − Ax*`` satisfies ``Aᵀy ≤ 0`` and ``bᵀy = |y|²`` at optimality (the NNLS
   KKT conditions), which is exactly a Farkas certificate, verified before it is believed.

Anything left undecided (no legal point, no certificate) goes to the exact interior-point
solvers, PIQP then Clarabel, and the report says so.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg
from scipy.optimize import nnls

from underact.solvers.base import (
    NonnegativeQP,
    QPSolution,
    SolverReport,
    SolverStatus,
    build_solution,
    check_farkas_certificate,
    equality_violation,
    normalise_certificate,
)
from underact.typed import FloatArray

__all__ = ["NNLSBackend", "phase1_certificate", "polish_on_support"]


_GESV = scipy.linalg.get_lapack_funcs("gesv", dtype=np.float64)
_POLISH_ROUNDS = 5
_SUPPORT_GAP = 1e-9  # relative objective excess accepted after dropping variables
_EXACT_EQUALITY = 1e-13  # scaled equality residual below which the weighted x is exact enough


def _nnls(matrix: FloatArray, rhs: FloatArray) -> FloatArray | None:
    """Scipy's NNLS, or None when it stopped at its iteration limit."""
    try:
        x, _ = nnls(matrix, rhs, maxiter=10 * matrix.shape[1] + 10)
    except RuntimeError:  # scipy raises on "Maximum number of iterations reached"
        return None
    return np.asarray(x, dtype=float)


def phase1_certificate(problem: NonnegativeQP) -> FloatArray | None:
    """Farkas vector from ``min_{x≥0} |Ax − b|``, normalised to ``bᵀy = 1``; None if not proven."""
    x1 = _nnls(problem.equality_matrix, problem.equality_rhs)
    if x1 is None:
        return None
    y = problem.equality_rhs - problem.equality_matrix @ x1
    if not check_farkas_certificate(problem, y):
        return None
    return normalise_certificate(problem, y)


def polish_on_support(problem: NonnegativeQP, x: FloatArray, *,
                      rank_revealing: bool = False) -> tuple[FloatArray, FloatArray]:
    """Exact ``min ½|Mz|² s.t. Az = b`` with z zero off the support of x (KKT solve).

    Returns
    -------
    z
        (n,) float; may have negative entries when the support was wrong.
    multipliers
        (q,) float, ν with ``MᵀMz + Aᵀν = 0`` on the support (the module convention).
    """
    support = np.flatnonzero(x > 0.0)
    s, q = support.size, problem.equality_rhs.shape[0]
    m_s = problem.objective_matrix[:, support]
    a_s = problem.equality_matrix[:, support]
    kkt = np.zeros((s + q, s + q))
    kkt[:s, :s] = m_s.T @ m_s
    kkt[:s, s:] = a_s.T
    kkt[s:, :s] = a_s
    rhs = np.zeros(s + q)
    rhs[s:] = problem.equality_rhs
    info = 1
    if not rank_revealing:
        _, _, solution, info = _GESV(kkt, rhs)  # LAPACK LU: 2x cheaper than np.linalg.solve
    if info != 0:
        # singular KKT (dependent joint rows, free directions): rank-revealing least squares
        solution = scipy.linalg.lstsq(kkt, rhs, lapack_driver="gelsy", check_finite=False)[0]
    z = np.zeros_like(x)
    z[support] = solution[:s]
    return z, solution[s:]


def _polish_interior_point(problem: NonnegativeQP, solution: QPSolution) -> QPSolution:
    """Sharpen an interior-point optimum (accurate to ~1e-6) by the exact polish on its support.

    Interior-point iterates keep every variable slightly positive, so the support is read with a
    relative threshold; the polished point replaces the original only if it is legal and no
    worse.
    """
    x = solution.x
    support = np.where(x > 1e-9 * max(float(x.max(initial=0.0)), 1e-300), x, 0.0)
    z, nu = polish_on_support(problem, support)
    if not np.all(np.isfinite(z)) or float(z.min()) < -problem.feasibility_tol:
        return solution
    z = np.maximum(z, 0.0)
    if (equality_violation(problem, z) <= problem.feasibility_tol
            and _objective(problem, z) <= _objective(problem, x) * (1 + 1e-12) + 1e-30):
        return QPSolution(report=solution.report, x=z, multipliers=nu,
                          certificate=solution.certificate)
    return solution


def _objective(problem: NonnegativeQP, x: FloatArray) -> float:
    """``|M x|²`` in the problem's scaled units."""
    wrench = problem.objective_matrix @ x
    return float(wrench @ wrench)


class NNLSBackend:
    """Weighted NNLS + polish + certified phase 1 (default backend for the per-grasp problem)."""

    name = "nnls"

    def __init__(self, *, penalty_weight: float) -> None:
        self.penalty_weight = penalty_weight

    def solve(self, problem: NonnegativeQP) -> QPSolution:
        """Solve; see the module docstring for the decision sequence."""
        start = time.perf_counter()
        m, a, b = problem.objective_matrix, problem.equality_matrix, problem.equality_rhs
        w = self.penalty_weight
        x = _nnls(np.vstack((m, w * a)), np.concatenate((np.zeros(m.shape[0]), w * b)))
        if x is not None:
            legal = self._legal_point(problem, x)
            if legal is not None:
                z, nu, raw = legal
                return build_solution(problem, backend=self.name, status=SolverStatus.OPTIMAL,
                                      raw_status=raw, iterations=-1, started_at=start, x=z,
                                      multipliers=nu)
            if equality_violation(problem, x) > problem.feasibility_tol:
                certificate = phase1_certificate(problem)
                if certificate is not None:
                    return build_solution(problem, backend=self.name,
                                          status=SolverStatus.INFEASIBLE,
                                          raw_status="phase-1 farkas", iterations=-1,
                                          started_at=start, certificate=certificate)
        return self._borderline(problem, start, stopped=x is None)

    @staticmethod
    def _legal_point(problem: NonnegativeQP,
                     x: FloatArray) -> tuple[FloatArray, FloatArray, str] | None:
        """The polished point if it is legal and trustworthy, else None (go exact).

        The polish on supp(x) is exact when the support is right. When it comes out negative,
        the variables that turned negative are dropped and the polish repeated (a few rounds);
        such a point is accepted only if its objective does not exceed the weighted one's by
        more than ``_SUPPORT_GAP`` (the weighted optimum is within rounding of the true one, so a
        much worse objective means a wrong support). The weighted x itself is accepted only if
        it meets the equalities to ``_EXACT_EQUALITY``: a looser x can be 1e-4 off in objective.
        """
        support = x
        for round_ in range(_POLISH_ROUNDS):
            # round 0 by LU; later rounds rank-revealing (dependent joint rows make the KKT
            # singular), round 1 on the same support, then dropping what turned negative
            z, nu = polish_on_support(problem, support, rank_revealing=round_ > 0)
            if not np.all(np.isfinite(z)):
                if round_ > 0:
                    break
                continue
            if float(z.min()) >= -problem.feasibility_tol:
                z = np.maximum(z, 0.0)
                value = _objective(problem, z)
                if equality_violation(problem, z) <= problem.feasibility_tol and (
                        round_ <= 1 or value <= _objective(problem, x) * (1 + _SUPPORT_GAP)
                        + 1e-24):
                    return z, nu, "weighted nnls + polish"
                if round_ > 0:
                    break
            elif round_ > 0:
                support = np.where(z > 0.0, support, 0.0)
        if equality_violation(problem, x) <= _EXACT_EQUALITY:
            return x, np.full(problem.equality_rhs.shape, np.nan), "weighted nnls"
        return None

    def _borderline(self, problem: NonnegativeQP, start: float, *, stopped: bool) -> QPSolution:
        """Neither a legal point nor a certificate: ask the exact solvers (PIQP, Clarabel)."""
        from underact.solvers.clarabel_backend import ClarabelBackend
        from underact.solvers.piqp_backend import PIQPBackend

        exact = PIQPBackend().solve(problem)
        if not exact.report.status.is_answer:
            exact = ClarabelBackend().solve(problem)
        if exact.report.status is SolverStatus.OPTIMAL:
            exact = _polish_interior_point(problem, exact)
        report = SolverReport(
            backend=self.name,
            status=exact.report.status,
            raw_status=f"borderline -> {exact.report.backend}: {exact.report.raw_status}",
            iterations=exact.report.iterations,
            solve_time_s=time.perf_counter() - start,
            message=("weighted NNLS hit its iteration limit" if stopped
                     else "weighted NNLS gave no legal point and phase 1 no certificate")
            + f"; resolved by {exact.report.backend}. {exact.report.message}".rstrip(),
        )
        return QPSolution(report=report, x=exact.x, multipliers=exact.multipliers,
                          certificate=exact.certificate)
