"""PIQP dense backend: the exact interior-point solver for the per-grasp QP.

Solves ``min ½xᵀ(MᵀM)x s.t. Ax = b, x ≥ 0`` directly. A ``primal infeasible`` claim is accepted
only with a verified Farkas vector: PIQP's equality dual is tried first (both signs), then the
phase-1 NNLS certificate; if neither verifies the status is ``NUMERICAL_ERROR``. When PIQP stops
without an answer, a verified phase-1 certificate may still establish infeasibility.
"""

from __future__ import annotations

import time

import numpy as np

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

__all__ = ["PIQPBackend"]


class PIQPBackend:
    """Adapter for ``piqp.DenseSolver``."""

    name = "piqp"

    def __init__(self, *, max_iter: int = 100) -> None:
        self.max_iter = max_iter

    def solve(self, problem: NonnegativeQP) -> QPSolution:
        """Solve with PIQP and map its status to ours."""
        import piqp

        start = time.perf_counter()
        m, a, b = problem.objective_matrix, problem.equality_matrix, problem.equality_rhs
        n = problem.num_variables
        solver = piqp.DenseSolver()
        solver.settings.verbose = False
        solver.settings.max_iter = self.max_iter
        solver.settings.eps_abs = 1e-10
        solver.settings.eps_rel = 1e-11
        hessian = np.asfortranarray(m.T @ m)
        solver.setup(hessian, np.zeros(n), np.asfortranarray(a), b, None, None, None,
                     np.zeros(n), None)
        raw = solver.solve()
        info = solver.result.info
        iterations = int(info.iter)
        raw_name = str(raw).split(".")[-1]
        if raw == piqp.PIQP_SOLVED:
            x = np.maximum(np.asarray(solver.result.x, dtype=float), 0.0)
            if equality_violation(problem, x) <= problem.feasibility_tol:
                # PIQP's Lagrangian uses +yᵀ(Ax − b): same sign as ours.
                nu = np.asarray(solver.result.y, dtype=float)
                return self._done(problem, SolverStatus.OPTIMAL, raw_name, iterations, start,
                                  x=x, multipliers=nu)
            return self._done(problem, SolverStatus.NUMERICAL_ERROR, raw_name, iterations, start,
                              message="solved status but equality residual above tolerance")
        if raw == piqp.PIQP_PRIMAL_INFEASIBLE:
            y = self._certificate(problem, np.asarray(solver.result.y, dtype=float))
            if y is not None:
                return self._done(problem, SolverStatus.INFEASIBLE, raw_name, iterations, start,
                                  certificate=y)
            return self._done(problem, SolverStatus.NUMERICAL_ERROR, raw_name, iterations, start,
                              message="claimed primal infeasible, no Farkas vector verified")
        # PIQP can stall on infeasible problems without detecting them (seen on frictionless
        # fingers): a verified phase-1 certificate still settles the question.
        from underact.solvers.nnls_backend import phase1_certificate

        certificate = phase1_certificate(problem)
        if certificate is not None:
            return self._done(problem, SolverStatus.INFEASIBLE, raw_name, iterations, start,
                              certificate=certificate,
                              message="PIQP stopped; infeasibility certified by phase-1 NNLS")
        status = (SolverStatus.ITERATION_LIMIT if raw == piqp.PIQP_MAX_ITER_REACHED
                  else SolverStatus.NUMERICAL_ERROR)
        return self._done(problem, status, raw_name, iterations, start)

    def _done(self, problem: NonnegativeQP, status: SolverStatus, raw: str, iterations: int,
              start: float, **fields: FloatArray | str) -> QPSolution:
        return build_solution(problem, backend=self.name, status=status, raw_status=raw,
                              iterations=iterations, started_at=start, **fields)  # type: ignore[arg-type]

    def _certificate(self, problem: NonnegativeQP, dual: FloatArray) -> FloatArray | None:
        for candidate in (-dual, dual):
            if check_farkas_certificate(problem, candidate):
                return normalise_certificate(problem, candidate)
        from underact.solvers.nnls_backend import phase1_certificate

        return phase1_certificate(problem)
