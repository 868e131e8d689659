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

:meth:`ActiveSetBackend.solve_batch` solves a whole :class:`~underact.solvers.batch.QPBatch`
in one compiled call (:func:`~underact.solvers.active_set_kernel.solve_kernel_many`) and maps
the answers the same way, the checks vectorised over the batch; only the problems that need a
retry or the fallback go through the per-problem path.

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
from underact.solvers.batch import (
    QPBatch,
    QPBatchSolution,
    batch_accepts_certificates,
    batch_certificate_strengths,
    column_mask,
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
    """Compile (or load from cache) the kernels: a two-variable problem, alone and batched."""
    problem = NonnegativeQP(objective_matrix=np.array([[1.0, -1.0]]),
                            equality_matrix=np.array([[1.0, 1.0]]), equality_rhs=np.array([1.0]),
                            feasibility_tol=1e-9)
    backend = ActiveSetBackend(penalty_weight=1e6)
    backend.solve(problem)
    backend.solve_batch(QPBatch.stack([problem]))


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
        for members in groups.values():
            batch = QPBatch.stack([problems[i] for i in members])
            answers = self.solve_batch(batch)
            for b, (i, n) in enumerate(zip(members, batch.widths.tolist(), strict=True)):
                solutions[i] = answers.solution(b, n)
        return [s for s in solutions if s is not None]

    def solve_batch(self, batch: QPBatch) -> QPBatchSolution:
        """:meth:`solve` for every problem of a batch, in one compiled call.

        Each report's ``solve_time_s`` is its share of the batch call (plus any fallback).
        """
        size, q = batch.rhs.shape
        rows_m = batch.objective.shape[1]
        if rows_m > kernel.MAX_OBJECTIVE_ROWS:
            return QPBatchSolution.stack(batch, [self.solve(p) for p in batch.problems])
        start = time.perf_counter()
        x = np.zeros((size, batch.equality.shape[2]))
        nu, y = np.zeros((size, q)), np.zeros((size, q))
        codes = np.zeros(size, dtype=np.int64)
        iterations = np.zeros(size, dtype=np.int64)
        kernel.solve_kernel_many(batch.objective_packed, batch.equality_packed, batch.rhs,
                                 batch.widths, rows_m, batch.feasibility_tol, self.rel_tol,
                                 self.max_iterations, x, nu, y, codes, iterations)
        share = (time.perf_counter() - start) / max(size, 1)
        optimal = (codes == kernel.OPTIMAL) & np.isfinite(x.sum(axis=1) + nu.sum(axis=1))
        proven = codes == kernel.INFEASIBLE
        if proven.any():
            proven &= batch_accepts_certificates(batch, *batch_certificate_strengths(batch, y))
        reports: list[SolverReport] = []
        shared: dict[tuple[int, int], SolverReport] = {}  # equal reports: one frozen object
        for b, (ok, farkas, code, count) in enumerate(zip(
                optimal.tolist(), proven.tolist(), codes.tolist(), iterations.tolist(),
                strict=True)):
            if not (ok or farkas):
                reports.append(self._rerun(batch, b, x, nu, y, code, count,
                                           time.perf_counter() - share))
                continue
            report = shared.get((code, count))
            if report is None:
                report = shared[(code, count)] = SolverReport(
                    backend=self.name,
                    status=SolverStatus.OPTIMAL if ok else SolverStatus.INFEASIBLE,
                    raw_status="active set" if ok else "phase-1 farkas",
                    iterations=count, solve_time_s=share)
            if farkas:
                y[b] = normalise_certificate(batch.problems[b], y[b])
            reports.append(report)
        x[proven[:, None] & column_mask(batch.widths, x.shape[1])] = np.nan
        nu[proven] = np.nan
        y[optimal] = np.nan
        return QPBatchSolution(reports=tuple(reports), x=x, multipliers=nu, certificate=y)

    def _rerun(self, batch: QPBatch, b: int, x: FloatArray, nu: FloatArray, y: FloatArray,
               code: int, iterations: int, start: float) -> SolverReport:
        """Problem b of a batch through :meth:`_interpret` (retry, fallback); rows updated."""
        n = int(batch.widths[b])
        solution = self._interpret(batch.problems[b], start, code, iterations,
                                   x[b, :n].copy(), nu[b].copy(), y[b].copy())
        x[b, :n], nu[b], y[b] = solution.x, solution.multipliers, solution.certificate
        return solution.report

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
