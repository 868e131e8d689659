"""Stacked problems (``underact.solvers.batch``): the batch checks against the per-problem
definitions in ``underact.solvers.base``, the packed views, the trusted constructor, and batch
solves against one-by-one solves."""

from __future__ import annotations

import dataclasses
import math
import pickle

import numpy as np
import pytest
from tests.random_grasps import mixed_instance

from underact.analysis import build_equilibrium_problem
from underact.solvers import make_backend
from underact.solvers.base import (
    NonnegativeQP,
    QPSolution,
    SolverReport,
    SolverStatus,
    accepts_certificate,
    certificate_strength,
    equality_violation,
)
from underact.solvers.batch import (
    QPBatch,
    QPBatchSolution,
    batch_accepts_certificates,
    batch_certificate_strengths,
    batch_equality_violations,
    make_trusted_constructor,
)
from underact.solvers.presolve import solve_batch_with_presolve, solve_with_presolve


def random_problems(rng: np.random.Generator, count: int, *, p: int = 3,
                    q: int = 4) -> list[NonnegativeQP]:
    """Problems of varied widths with equal row counts."""
    problems = []
    for _ in range(count):
        n = int(rng.integers(1, 9))
        problems.append(NonnegativeQP(objective_matrix=rng.normal(size=(p, n)),
                                      equality_matrix=rng.normal(size=(q, n)),
                                      equality_rhs=rng.normal(size=q),
                                      feasibility_tol=float(rng.uniform(1e-9, 1e-3)),
                                      certificate_bound=float(rng.uniform(0.1, 10.0))))
    return problems


def padded(batch: QPBatch, vectors: list[np.ndarray]) -> np.ndarray:
    out = np.zeros((batch.size, batch.equality.shape[2]))
    for b, v in enumerate(vectors):
        out[b, :v.size] = v
    return out


def test_packed_views_and_padding_reproduce_every_problem():
    problems = random_problems(np.random.default_rng(1), 12)
    batch = QPBatch.stack(problems)
    for b, (original, view) in enumerate(zip(problems, batch.problems, strict=True)):
        n = original.num_variables
        for name in ("objective_matrix", "equality_matrix", "equality_rhs"):
            np.testing.assert_array_equal(getattr(view, name), getattr(original, name))
        assert view.objective_matrix.flags.c_contiguous
        assert view.equality_matrix.flags.c_contiguous
        assert view.feasibility_tol == original.feasibility_tol
        assert view.certificate_bound == original.certificate_bound
        assert not batch.objective[b, :, n:].any() and not batch.equality[b, :, n:].any()
    part = batch.subset(np.array([2, 5, 11]))
    for b, i in enumerate([2, 5, 11]):
        np.testing.assert_array_equal(part.problems[b].equality_matrix,
                                      problems[i].equality_matrix)


def test_batch_rejects_inconsistent_shapes_and_non_finite_data():
    from underact.exceptions import ProblemDefinitionError

    problems = random_problems(np.random.default_rng(2), 3)
    batch = QPBatch.stack(problems)
    with pytest.raises(ProblemDefinitionError, match="widths"):
        QPBatch.of(objective=batch.objective, equality=batch.equality, rhs=batch.rhs,
                   widths=batch.widths + 100, feasibility_tol=1e-9, certificate_bound=1.0)
    with pytest.raises(ProblemDefinitionError):
        QPBatch.of(objective=batch.objective, equality=batch.equality, rhs=batch.rhs[:, :2],
                   widths=batch.widths, feasibility_tol=1e-9, certificate_bound=1.0)
    equality = batch.equality.copy()
    equality[1, 0, 0] = np.nan
    with pytest.raises(ProblemDefinitionError, match="NaN"):
        QPBatch.of(objective=batch.objective, equality=equality, rhs=batch.rhs,
                   widths=batch.widths, feasibility_tol=1e-9, certificate_bound=1.0)
    with pytest.raises(ProblemDefinitionError, match="equal row counts"):
        QPBatch.stack([*problems, *random_problems(np.random.default_rng(3), 1, q=5)])


def test_batch_checks_equal_the_per_problem_definitions():
    rng = np.random.default_rng(3)
    problems = random_problems(rng, 40)
    batch = QPBatch.stack(problems)
    xs = [rng.uniform(0.0, 1.0, qp.num_variables) for qp in problems]
    violations = batch_equality_violations(batch, padded(batch, xs))
    for qp, x, got in zip(problems, xs, violations, strict=True):
        assert got == pytest.approx(equality_violation(qp, x), rel=1e-12, abs=1e-15)
    # candidate certificates: random, exact, useless (bᵀy ≤ 0) and NaN rows
    ys = []
    for b, qp in enumerate(problems):
        y = rng.normal(size=qp.equality_rhs.size)
        if b % 4 == 1:  # exact: flip columns so that Aᵀy ≤ 0, and b = y gives bᵀy = |y|² > 0
            qp.equality_matrix[:] *= -np.sign(qp.equality_matrix.T @ y)
            qp.equality_rhs[:] = y
        elif b % 4 == 2:
            y *= -np.sign(qp.equality_rhs @ y)
        elif b % 8 == 3:
            y[0] = np.nan
        ys.append(y)
    batch = QPBatch.stack(problems)
    margins, bounds = batch_certificate_strengths(batch, np.array(ys))
    accepted = batch_accepts_certificates(batch, margins, bounds)
    for qp, y, margin, bound, ok in zip(problems, ys, margins, bounds, accepted, strict=True):
        want_margin, want_bound = certificate_strength(qp, y)
        assert margin == pytest.approx(want_margin, rel=1e-12, abs=1e-15)
        if math.isinf(want_bound):
            assert math.isinf(bound)
        else:
            assert bound == pytest.approx(want_bound, rel=1e-10, abs=1e-15)
        assert bool(ok) == accepts_certificate(qp, want_margin, want_bound)
    assert accepted.any() and not accepted.all()
    assert np.isinf(bounds).sum() >= 10 and (bounds == 0.0).any()


def test_trusted_constructor_sets_every_field_like_the_dataclass():
    values = {"backend": "b", "status": SolverStatus.OPTIMAL, "raw_status": "r",
              "iterations": 3, "solve_time_s": 0.5, "message": "m"}
    build = make_trusted_constructor(SolverReport)
    made = build(**values)
    assert type(made) is SolverReport
    assert made == SolverReport(**values)
    assert pickle.loads(pickle.dumps(made)) == made
    with pytest.raises(dataclasses.FrozenInstanceError):
        made.iterations = 4  # type: ignore[misc]
    with pytest.raises(TypeError):
        build(**{k: v for k, v in values.items() if k != "message"})  # no defaults applied
    with pytest.raises(TypeError):
        build(**values, extra=1)


def test_active_set_batch_equals_solve_one_by_one():
    pytest.importorskip("numba")
    rng = np.random.default_rng(5)
    backend = make_backend("active-set")
    problems = []
    for i in range(40):
        hand, grasp, actuation = mixed_instance(rng, i)
        problems.append(build_equilibrium_problem(hand, grasp, actuation=actuation).qp)
    groups: dict[tuple[int, int], list[NonnegativeQP]] = {}
    for qp in problems:
        rows = (qp.objective_matrix.shape[0], qp.equality_matrix.shape[0])
        groups.setdefault(rows, []).append(qp)
    statuses = set()
    for members in groups.values():
        batch = QPBatch.stack(members)
        answers = backend.solve_batch(batch)  # type: ignore[attr-defined]
        together = solve_batch_with_presolve(backend, batch)
        for b, qp in enumerate(members):
            alone = solve_with_presolve(backend, qp)
            n = qp.num_variables
            statuses.add(alone.report.status)
            assert together.reports[b].status is alone.report.status
            assert together.reports[b].raw_status == alone.report.raw_status
            np.testing.assert_array_equal(together.x[b, :n], alone.x)
            np.testing.assert_array_equal(together.certificate[b], alone.certificate)
            assert not together.x[b, n:].any()  # padding stays zero
            if equality_is_plain(qp):  # no presolve: the raw batch answer is the same
                assert answers.reports[b].raw_status == alone.report.raw_status
                np.testing.assert_array_equal(answers.x[b, :n], alone.x)
                np.testing.assert_array_equal(answers.multipliers[b], alone.multipliers)
    assert {SolverStatus.OPTIMAL, SolverStatus.INFEASIBLE} <= statuses


def equality_is_plain(qp: NonnegativeQP) -> bool:
    return bool(qp.equality_matrix.any(axis=1).all())


def test_presolve_batch_mixes_empty_row_problems_with_batch_solves():
    """Problems with an empty equality row are certified or reduced one by one; the others
    still go through ``solve_batch`` (this backend records which problems it received)."""
    pytest.importorskip("numba")
    inner = make_backend("active-set")

    class Recording:
        name = "recording"

        def __init__(self) -> None:
            self.batched: list[int] = []

        def solve(self, problem: NonnegativeQP) -> QPSolution:
            return inner.solve(problem)

        def solve_batch(self, batch: QPBatch) -> QPBatchSolution:
            self.batched.append(batch.size)
            return inner.solve_batch(batch)  # type: ignore[attr-defined, no-any-return]

    # min ½|x|² s.t. x1 + x2 = 1 (feasible: x = (½, ½)), the same with an empty row 0 = 1
    # (certified infeasible by y = e_2) and with an empty row 0 = 0 (dropped: x = (½, ½)).
    def qp(rows: list[list[float]], rhs: list[float]) -> NonnegativeQP:
        return NonnegativeQP(objective_matrix=np.eye(2), equality_matrix=np.array(rows),
                             equality_rhs=np.array(rhs), feasibility_tol=1e-9,
                             certificate_bound=10.0)

    problems = [qp([[1.0, 1.0], [1.0, -1.0]], [1.0, 0.0]),
                qp([[1.0, 1.0], [0.0, 0.0]], [1.0, 1.0]),
                qp([[1.0, 1.0], [0.0, 0.0]], [1.0, 0.0]),
                qp([[2.0, 2.0], [1.0, -1.0]], [1.0, 0.0])]
    backend = Recording()
    answers = solve_batch_with_presolve(backend, QPBatch.stack(problems))
    assert backend.batched == [2]
    assert [r.status for r in answers.reports] == [
        SolverStatus.OPTIMAL, SolverStatus.INFEASIBLE, SolverStatus.OPTIMAL,
        SolverStatus.OPTIMAL]
    np.testing.assert_allclose(answers.x, [[0.5, 0.5], [np.nan, np.nan], [0.5, 0.5],
                                           [0.25, 0.25]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(answers.certificate[1], [0.0, 1.0], rtol=0, atol=0)
