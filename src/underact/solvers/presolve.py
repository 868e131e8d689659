"""Presolve shared by every backend: empty equality rows.

A joint with no contact distal to it and not resting on a limit has an all-zero equality row.
With a nonzero right-hand side (tendon or spring torque) no forces can balance it — the joint
keeps moving — and ``y = sign(b_i) e_i`` is an exact Farkas certificate (``Aᵀy = 0``,
``bᵀy = |b_i|``). With a zero right-hand side the row is redundant and is dropped, because
interior-point solvers stall on rank-deficient equalities.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from underact.solvers.base import (
    NonnegativeQP,
    QPBackend,
    QPSolution,
    SolverStatus,
    build_solution,
    normalise_certificate,
)
from underact.solvers.batch import QPBatch, QPBatchSolution

__all__ = ["solve_batch_with_presolve", "solve_many_with_presolve", "solve_with_presolve"]


def solve_with_presolve(backend: QPBackend, problem: NonnegativeQP) -> QPSolution:
    """Handle empty rows, then hand the rest to ``backend``."""
    a, b = problem.equality_matrix, problem.equality_rhs
    empty = ~a.any(axis=1)
    if not empty.any():
        return backend.solve(problem)
    start = time.perf_counter()
    unbalanced = np.flatnonzero(empty & (np.abs(b) > problem.feasibility_tol))
    if unbalanced.size:
        y = np.zeros_like(b)
        y[unbalanced[0]] = np.sign(b[unbalanced[0]])
        return build_solution(
            problem, backend=backend.name, status=SolverStatus.INFEASIBLE,
            raw_status="presolve", iterations=0, started_at=start,
            message=f"equality rows {unbalanced.tolist()} have no force that could balance them",
            certificate=normalise_certificate(problem, y))
    keep = ~empty
    reduced = NonnegativeQP(objective_matrix=problem.objective_matrix, equality_matrix=a[keep],
                            equality_rhs=b[keep], feasibility_tol=problem.feasibility_tol,
                            certificate_bound=problem.certificate_bound)
    inner = backend.solve(reduced)
    multipliers = np.zeros_like(b)
    multipliers[keep] = inner.multipliers
    certificate = np.full_like(b, np.nan)
    if inner.report.status is SolverStatus.INFEASIBLE:
        certificate = np.zeros_like(b)
        certificate[keep] = inner.certificate
    return QPSolution(report=inner.report, x=inner.x, multipliers=multipliers,
                      certificate=certificate)


def solve_many_with_presolve(backend: QPBackend,
                             problems: Sequence[NonnegativeQP]) -> list[QPSolution]:
    """:func:`solve_with_presolve` for many problems, batched where the backend supports it.

    Problems without empty rows go to ``backend.solve_many`` in one call when the backend has
    it; the others (and every problem for a backend without it) are solved one by one.
    """
    solve_many = getattr(backend, "solve_many", None)
    if solve_many is None:
        return [solve_with_presolve(backend, p) for p in problems]
    plain = [i for i, p in enumerate(problems) if p.equality_matrix.any(axis=1).all()]
    solutions: list[QPSolution | None] = [None] * len(problems)
    for i, solution in zip(plain, solve_many([problems[i] for i in plain]), strict=True):
        solutions[i] = solution
    for i, problem in enumerate(problems):
        if solutions[i] is None:
            solutions[i] = solve_with_presolve(backend, problem)
    return [s for s in solutions if s is not None]



def solve_batch_with_presolve(backend: QPBackend, batch: QPBatch) -> QPBatchSolution:
    """:func:`solve_with_presolve` for every problem of a batch.

    Problems without empty rows go to ``backend.solve_batch`` in one call when the backend has
    it; the others (and every problem for a backend without it) are solved one by one.
    """
    solve_batch = getattr(backend, "solve_batch", None)
    plain = np.all(np.any(batch.equality != 0.0, axis=2), axis=1)  # (B,): no empty row
    if solve_batch is not None and plain.all():
        answers: QPBatchSolution = solve_batch(batch)
        return answers
    solutions: list[QPSolution | None] = [None] * batch.size
    if solve_batch is not None and plain.any():
        index = np.flatnonzero(plain)
        part = batch.subset(index)
        answers = solve_batch(part)
        for j, (i, n) in enumerate(zip(index.tolist(), part.widths.tolist(), strict=True)):
            solutions[i] = answers.solution(j, n)
    for i, problem in enumerate(batch.problems):
        if solutions[i] is None:
            solutions[i] = solve_with_presolve(backend, problem)
    return QPBatchSolution.stack(batch, [s for s in solutions if s is not None])
