"""Dense NNLS backend: the equality-weighted least-squares form of the per-grasp QP.

``min ½|Mx|² s.t. Ax = b, x ≥ 0`` is solved as the nonnegative least-squares problem
``min |[M; w·A] x − [0; w·b]|`` (Lawson–Hanson, scipy's compiled ``nnls``). When the weighted
solution misses ``Ax = b``, a phase-1 NNLS ``min_{x≥0} |Ax − b|`` decides: its residual
``y = b − Ax*`` satisfies ``Aᵀy ≤ 0`` and ``bᵀy = |y|²`` at optimality (the NNLS KKT conditions),
which is exactly a Farkas certificate, verified before it is believed. Borderline cases that are
neither certified infeasible nor met by the weighted solve are handed to the exact PIQP backend.
"""

from __future__ import annotations

import time

import numpy as np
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

__all__ = ["NNLSBackend", "phase1_certificate"]


def _nnls(matrix: FloatArray, rhs: FloatArray) -> tuple[FloatArray | None, int]:
    """Run scipy's NNLS; ``(None, maxiter)`` when it hit its iteration limit."""
    maxiter = 10 * matrix.shape[1]
    try:
        x, _ = nnls(matrix, rhs, maxiter=maxiter)
    except RuntimeError:  # scipy raises on "Maximum number of iterations reached"
        return None, maxiter
    return np.asarray(x, dtype=float), -1


def phase1_certificate(problem: NonnegativeQP) -> FloatArray | None:
    """Farkas vector from ``min_{x≥0} |Ax − b|``, normalised to ``bᵀy = 1``; None if not proven."""
    x1, _ = _nnls(problem.equality_matrix, problem.equality_rhs)
    if x1 is None:
        return None
    y = problem.equality_rhs - problem.equality_matrix @ x1
    if not check_farkas_certificate(problem, y):
        return None
    return normalise_certificate(problem, y)


class NNLSBackend:
    """Weighted NNLS with a certified phase 1 (default backend for the per-grasp problem)."""

    name = "nnls"

    def __init__(self, *, penalty_weight: float) -> None:
        self.penalty_weight = penalty_weight

    def solve(self, problem: NonnegativeQP) -> QPSolution:
        """Solve; see the module docstring for the decision sequence."""
        start = time.perf_counter()
        m, a, b = problem.objective_matrix, problem.equality_matrix, problem.equality_rhs
        w = self.penalty_weight
        stacked = np.vstack((m, w * a))
        rhs = np.concatenate((np.zeros(m.shape[0]), w * b))
        x, limit = _nnls(stacked, rhs)
        if x is not None and equality_violation(problem, x) <= problem.feasibility_tol:
            multipliers = (w * w) * (a @ x - b)
            return build_solution(problem, backend=self.name, status=SolverStatus.OPTIMAL,
                                  raw_status="weighted nnls", iterations=-1, started_at=start,
                                  x=x, multipliers=multipliers)
        certificate = phase1_certificate(problem)
        if certificate is not None:
            return build_solution(problem, backend=self.name, status=SolverStatus.INFEASIBLE,
                                  raw_status="phase-1 farkas", iterations=-1, started_at=start,
                                  certificate=certificate)
        return self._borderline(problem, start, limit)

    def _borderline(self, problem: NonnegativeQP, start: float, limit: int) -> QPSolution:
        """Neither met nor certified: ask the exact interior-point solver."""
        from underact.solvers.piqp_backend import PIQPBackend

        exact = PIQPBackend().solve(problem)
        report = SolverReport(
            backend=self.name,
            status=exact.report.status,
            raw_status=f"borderline -> piqp: {exact.report.raw_status}",
            iterations=exact.report.iterations,
            solve_time_s=time.perf_counter() - start,
            message="weighted NNLS missed the equalities"
            + (f" (iteration limit {limit})" if limit > 0 else "")
            + "; phase 1 did not certify infeasibility; resolved by PIQP. "
            + exact.report.message,
        )
        return QPSolution(report=report, x=exact.x, multipliers=exact.multipliers,
                          certificate=exact.certificate)
