"""Exact active-set backend (numba): two phases, no penalty weight, NNLS as the safety net.

:mod:`underact.solvers.active_set_kernel` solves ``min ½|Mx|² s.t. Ax = b, x ≥ 0`` with a
Lawson–Hanson phase 1 (feasibility, or a Farkas candidate) and a primal active-set phase 2 with
Givens-updated factorisations. Its answers are mapped as follows:

* kernel *optimal* → ``OPTIMAL`` with x and ν (``MᵀMx + Aᵀν ≥ 0``, the convention of
  :mod:`underact.solvers.base`), x meeting ``Ax = b`` to rounding;
* kernel *infeasible* → ``INFEASIBLE`` only when the phase-1 residual ``y = b − Ax`` passes
  :func:`~underact.solvers.base.check_farkas_certificate`; it is returned normalised to
  ``bᵀy = 1``;
* kernel *rank-deficient* (A has dependent rows, e.g. frictionless contacts that load several
  joints through one normal force) → the kernel is run once more on the rows that a pivoted QR
  of Aᵀ finds independent; its answer is kept only if it passes the checks above on the *full*
  problem (``max|Ax − b| ≤ feasibility_tol`` over every row, or a Farkas vector, zero on the
  dropped rows, that verifies), with ν zero on the dropped rows (their span is already that of
  the kept rows, so ``Aᵀν`` and the optimality conditions are unchanged);
* anything else (near-feasible, iteration limit, numerical trouble, a rank-deficient retry, a
  certificate that does not verify, or an M with more than six rows) → the problem is re-solved
  by :class:`~underact.solvers.nnls_backend.NNLSBackend`, and the report's ``raw_status`` and
  ``message`` say so.

Needs numba (a dependency of underact). The kernel is compiled on the first solve after an
install (about 15 s) and then loaded from numba's on-disk cache (``cache=True``, ~0.3 s); call
:func:`warm_up` to pay that up front.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np
import scipy.linalg

from underact.solvers import active_set_kernel as kernel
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
from underact.solvers.nnls_backend import NNLSBackend
from underact.typed import FloatArray, IntArray

__all__ = ["ActiveSetBackend", "warm_up"]

_RANK_REL = 1e-10  # a row is dependent when its pivot is below this × the largest pivot
_REASONS = {
    kernel.OPTIMAL: "kernel's optimum failed its finiteness or equality check",
    kernel.INFEASIBLE: "kernel's phase-1 Farkas candidate did not verify",
    kernel.NEAR_FEASIBLE: "phase-1 residual within the feasibility tolerance but not 0",
    kernel.ITERATION_LIMIT: "kernel hit its iteration limit",
    kernel.NUMERICAL: "kernel hit numerical trouble (singular basis or reduced Hessian)",
    kernel.RANK_DEFICIENT: "kernel found no numerically full-rank basis of the equality rows",
}


def _contiguous(problem: NonnegativeQP) -> tuple[FloatArray, FloatArray, FloatArray]:
    return (np.ascontiguousarray(problem.objective_matrix, dtype=np.float64),
            np.ascontiguousarray(problem.equality_matrix, dtype=np.float64),
            np.ascontiguousarray(problem.equality_rhs, dtype=np.float64))


def _independent_rows(a: FloatArray) -> IntArray:
    """Indices (ascending) of a maximal set of independent rows of A (pivoted QR of Aᵀ)."""
    if a.size == 0:
        return np.arange(a.shape[0])
    r, pivots = scipy.linalg.qr(a.T, mode="r", pivoting=True, check_finite=False)
    diagonal = np.abs(np.diag(r))
    rank = int(np.count_nonzero(diagonal > _RANK_REL * diagonal[0]))
    return np.sort(pivots[:rank]).astype(np.intp)


def warm_up() -> None:
    """Compile (or load from cache) the kernel by solving a two-variable problem."""
    problem = NonnegativeQP(objective_matrix=np.array([[1.0, -1.0]]),
                            equality_matrix=np.array([[1.0, 1.0]]), equality_rhs=np.array([1.0]),
                            feasibility_tol=1e-9)
    ActiveSetBackend(penalty_weight=1e6).solve(problem)


class ActiveSetBackend:
    """Adapter for the numba active-set kernel, falling back to weighted NNLS when undecided.

    Parameters
    ----------
    penalty_weight
        Weight of the fallback :class:`~underact.solvers.nnls_backend.NNLSBackend`.
    rel_tol
        Pricing tolerance of phase 2, relative to the size of the terms of ``MᵀMx + Aᵀν``.
    max_iterations
        Iteration limit of phase 2 (phase 1 has ``10 n + 10``).
    """

    name = "active-set"

    def __init__(self, *, penalty_weight: float, rel_tol: float = 1e-12,
                 max_iterations: int = 400) -> None:
        self.penalty_weight = penalty_weight
        self.rel_tol = rel_tol
        self.max_iterations = max_iterations
        self._fallback = NNLSBackend(penalty_weight=penalty_weight)

    def solve(self, problem: NonnegativeQP) -> QPSolution:
        """Solve with the kernel; see the module docstring for the status mapping."""
        start = time.perf_counter()
        m, a, b = _contiguous(problem)
        if m.shape[0] > kernel.MAX_OBJECTIVE_ROWS:
            return self._too_many_rows(problem, start)
        status, iterations, x, nu, y = self._run(problem, m, a, b)
        return self._interpret(problem, start, status, iterations, x, nu, y)

    def solve_many(self, problems: Sequence[NonnegativeQP]) -> list[QPSolution]:
        """:meth:`solve` for many problems, with one compiled call per group of equal shapes.

        Each report's ``solve_time_s`` is its share of the batch call (plus any fallback).
        """
        solutions: list[QPSolution | None] = [None] * len(problems)
        groups: dict[tuple[int, int], list[int]] = {}
        for i, problem in enumerate(problems):
            rows = (problem.objective_matrix.shape[0], problem.equality_matrix.shape[0])
            groups.setdefault(rows, []).append(i)
        for (rows_m, rows_a), members in groups.items():
            if rows_m > kernel.MAX_OBJECTIVE_ROWS:
                for i in members:
                    solutions[i] = self.solve(problems[i])
                continue
            for i, solution in zip(members, self._solve_group([problems[i] for i in members],
                                                              rows_m, rows_a), strict=True):
                solutions[i] = solution
        return [s for s in solutions if s is not None]

    def _solve_group(self, problems: Sequence[NonnegativeQP], rows_m: int,
                     rows_a: int) -> list[QPSolution]:
        start = time.perf_counter()
        widths = np.array([p.num_variables for p in problems], dtype=np.int64)
        out = np.zeros(int(widths.sum()) + 2 * rows_a * len(problems))
        status = np.zeros(len(problems), dtype=np.int64)
        iterations = np.zeros(len(problems), dtype=np.int64)
        kernel.solve_kernel_many(
            np.concatenate([p.objective_matrix.ravel() for p in problems]),
            np.concatenate([p.equality_matrix.ravel() for p in problems]),
            np.concatenate([p.equality_rhs for p in problems]), widths, rows_m, rows_a,
            problems[0].feasibility_tol, self.rel_tol, self.max_iterations, out, status,
            iterations)
        share = (time.perf_counter() - start) / len(problems)
        solutions, offset = [], 0
        for problem, n, code, count in zip(problems, widths, status, iterations, strict=True):
            x = out[offset:offset + n]
            nu = out[offset + n:offset + n + rows_a]
            y = out[offset + n + rows_a:offset + n + 2 * rows_a]
            offset += int(n) + 2 * rows_a
            solutions.append(self._interpret(problem, time.perf_counter() - share, int(code),
                                             int(count), x, nu, y))
        return solutions

    def _too_many_rows(self, problem: NonnegativeQP, start: float) -> QPSolution:
        rows = problem.objective_matrix.shape[0]
        return self._fall_back(problem, start, "not run",
                               f"objective has {rows} rows (kernel takes at most "
                               f"{kernel.MAX_OBJECTIVE_ROWS})", iterations=0)

    def _interpret(self, problem: NonnegativeQP, start: float, status: int, iterations: int,
                   x: FloatArray, nu: FloatArray, y: FloatArray) -> QPSolution:
        """Map one kernel answer to a solution (module docstring), retrying dependent rows."""
        a = problem.equality_matrix
        raw_suffix = ""
        if status == kernel.RANK_DEFICIENT:
            keep = _independent_rows(a)
            if keep.size < a.shape[0]:
                m, a_c, b = _contiguous(problem)
                status, more, x, nu_kept, y_kept = self._run(problem, m, a_c[keep], b[keep])
                iterations += more
                nu, y = np.zeros(a.shape[0]), np.zeros(a.shape[0])
                nu[keep], y[keep] = nu_kept, y_kept
                raw_suffix = f" ({a.shape[0] - keep.size} dependent rows dropped)"
        # the kernel rechecks max|Ax − b| on the rows it saw; dropped rows are checked here
        if (status == kernel.OPTIMAL and math.isfinite(float(x.sum()) + float(nu.sum()))
                and (not raw_suffix or equality_violation(problem, x) <= problem.feasibility_tol)):
            return build_solution(problem, backend=self.name, status=SolverStatus.OPTIMAL,
                                  raw_status="active set" + raw_suffix, iterations=iterations,
                                  started_at=start, x=x, multipliers=nu)
        if status == kernel.INFEASIBLE and check_farkas_certificate(problem, y):
            return build_solution(problem, backend=self.name, status=SolverStatus.INFEASIBLE,
                                  raw_status="phase-1 farkas" + raw_suffix,
                                  iterations=iterations, started_at=start,
                                  certificate=normalise_certificate(problem, y))
        name = kernel.STATUS_NAMES[status] + raw_suffix
        return self._fall_back(problem, start, name, _REASONS[status], iterations=iterations)

    def _run(self, problem: NonnegativeQP, m: FloatArray, a: FloatArray,
             b: FloatArray) -> tuple[int, int, FloatArray, FloatArray, FloatArray]:
        """One kernel call: (status, iterations, x, ν, phase-1 residual y)."""
        q, n = a.shape
        out = np.zeros(n + 2 * q)
        status, it1, it2, _ = kernel.solve_kernel(m, a, b, problem.feasibility_tol,
                                                  self.rel_tol, self.max_iterations, out)
        return int(status), int(it1) + int(it2), out[:n], out[n:n + q], out[n + q:]

    def _fall_back(self, problem: NonnegativeQP, start: float, kernel_status: str, reason: str,
                   *, iterations: int) -> QPSolution:
        """Re-solve with weighted NNLS; the report keeps this backend's name and says why."""
        inner = self._fallback.solve(problem)
        report = SolverReport(
            backend=self.name,
            status=inner.report.status,
            raw_status=f"fallback ({kernel_status}) -> {inner.report.backend}: "
                       f"{inner.report.raw_status}",
            iterations=iterations if inner.report.iterations < 0
            else iterations + inner.report.iterations,
            solve_time_s=time.perf_counter() - start,
            message=f"{reason}; resolved by {inner.report.backend}. "
                    f"{inner.report.message}".rstrip(),
        )
        return QPSolution(report=report, x=inner.x, multipliers=inner.multipliers,
                          certificate=inner.certificate)
