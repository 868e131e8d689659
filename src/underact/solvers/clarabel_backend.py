"""Clarabel backend: the conic reference solver, on the lifted form.

Variables ``(x, t)`` with ``t = M x``; minimise ``½|t|²`` subject to ``A x = b`` and ``M x − t = 0``
(zero cones) and ``x ≥ 0`` (nonnegative cone). Clarabel's infeasibility certificate z satisfies
``Aᵀz_eq = z_nn ≥ 0`` and ``bᵀz_eq < 0``; our Farkas vector is ``y = −z_eq``, verified again.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from underact.solvers.base import (
    NonnegativeQP,
    QPSolution,
    SolverStatus,
    build_solution,
    check_farkas_certificate,
    equality_violation,
    normalise_certificate,
)
from underact.typed import FloatArray

__all__ = ["ClarabelBackend"]

_ITERATION_LIMIT = {"MaxIterations", "MaxTime"}


class ClarabelBackend:
    """Adapter for ``clarabel.DefaultSolver``."""

    name = "clarabel"

    def __init__(self, *, max_iter: int = 200) -> None:
        self.max_iter = max_iter

    def solve(self, problem: NonnegativeQP) -> QPSolution:
        """Solve the lifted conic form."""
        import clarabel

        start = time.perf_counter()
        m, a, b = problem.objective_matrix, problem.equality_matrix, problem.equality_rhs
        p, n, q = m.shape[0], problem.num_variables, a.shape[0]
        hessian = sp.block_diag((sp.csc_matrix((n, n)), sp.identity(p)), format="csc")
        constraints = sp.bmat(
            [[sp.csc_matrix(a), None], [sp.csc_matrix(m), -sp.identity(p)],
             [-sp.identity(n), None]],
            format="csc",
        )
        rhs = np.concatenate((b, np.zeros(p + n)))
        cones = [clarabel.ZeroConeT(q + p), clarabel.NonnegativeConeT(n)]
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.max_iter = self.max_iter
        settings.tol_gap_abs = 1e-11
        settings.tol_gap_rel = 1e-11
        settings.tol_feas = 1e-11
        solver = clarabel.DefaultSolver(hessian, np.zeros(n + p), constraints, rhs, cones,
                                        settings)
        sol = solver.solve()
        raw = str(sol.status)
        common = {"backend": self.name, "raw_status": raw, "iterations": int(sol.iterations),
                  "started_at": start}
        z = np.asarray(sol.z, dtype=float)
        if raw in ("Solved", "AlmostSolved"):
            x = np.maximum(np.asarray(sol.x, dtype=float)[:n], 0.0)
            if equality_violation(problem, x) <= problem.feasibility_tol:
                # Clarabel's Lagrangian is ... + zᵀ(Ax + s − b): ν = z_eq in our convention.
                return build_solution(problem, status=SolverStatus.OPTIMAL, x=x,
                                      multipliers=z[:q], **common)  # type: ignore[arg-type]
            return build_solution(problem, status=SolverStatus.NUMERICAL_ERROR,
                                  message="solved status but equality residual above tolerance",
                                  **common)  # type: ignore[arg-type]
        if raw in ("PrimalInfeasible", "AlmostPrimalInfeasible"):
            return self._infeasible(problem, -z[:q], common)
        from underact.solvers.nnls_backend import phase1_certificate

        certificate = phase1_certificate(problem)  # a stalled solve may still be decidable
        if certificate is not None:
            return build_solution(problem, status=SolverStatus.INFEASIBLE, certificate=certificate,
                                  message="Clarabel stopped; infeasibility certified by phase-1 "
                                  "NNLS", **common)  # type: ignore[arg-type]
        status = (SolverStatus.ITERATION_LIMIT if raw in _ITERATION_LIMIT
                  else SolverStatus.NUMERICAL_ERROR)
        return build_solution(problem, status=status, **common)  # type: ignore[arg-type]

    @staticmethod
    def _infeasible(problem: NonnegativeQP, y: FloatArray,
                    common: dict[str, object]) -> QPSolution:
        """Accept Clarabel's infeasibility claim only with a verified Farkas vector.

        Its own vector is tried first, then one from an exact phase-1 NNLS (interior-point
        certificates are only approximately dual-feasible).
        """
        if check_farkas_certificate(problem, y):
            return build_solution(problem, status=SolverStatus.INFEASIBLE,
                                  certificate=normalise_certificate(problem, y),
                                  **common)  # type: ignore[arg-type]
        from underact.solvers.nnls_backend import phase1_certificate

        polished = phase1_certificate(problem)
        if polished is not None:
            return build_solution(problem, status=SolverStatus.INFEASIBLE, certificate=polished,
                                  message="Clarabel's certificate polished by phase-1 NNLS",
                                  **common)  # type: ignore[arg-type]
        return build_solution(problem, status=SolverStatus.NUMERICAL_ERROR,
                              message="claimed primal infeasible, no Farkas vector verified",
                              **common)  # type: ignore[arg-type]


