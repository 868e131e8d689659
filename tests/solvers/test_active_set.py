"""The optional numba active-set backend: known answers derived here, agreement with ``nnls`` on
random instances, and the fallback / missing-dependency paths."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from tests.random_grasps import mixed_instance

from underact import Verdict, analyze_grasp
from underact.exceptions import SolverNotAvailable
from underact.solvers import QPBackend, make_backend
from underact.solvers.base import NonnegativeQP, QPSolution, SolverStatus, check_farkas_certificate

FALLBACK = "fallback"  # raw statuses of answers the kernel left to nnls start with this


@pytest.fixture
def active_set() -> QPBackend:
    pytest.importorskip("numba")
    return make_backend("active-set")


def qp(m: list[list[float]], a: list[list[float]], b: list[float]) -> NonnegativeQP:
    return NonnegativeQP(objective_matrix=np.array(m, dtype=float),
                         equality_matrix=np.array(a, dtype=float),
                         equality_rhs=np.array(b, dtype=float), feasibility_tol=1e-9)


def assert_kkt(problem: NonnegativeQP, solution: QPSolution, *, tol: float = 1e-12) -> None:
    """x ≥ 0, Ax = b, z = MᵀMx + Aᵀν ≥ 0 and zᵀx = 0: optimality of this convex QP."""
    m, a, b = problem.objective_matrix, problem.equality_matrix, problem.equality_rhs
    x, nu = solution.x, solution.multipliers
    assert solution.report.status is SolverStatus.OPTIMAL, solution.report
    assert x.min() >= 0.0
    np.testing.assert_allclose(a @ x, b, rtol=0, atol=tol)
    z = m.T @ (m @ x) + a.T @ nu
    assert z.min() >= -tol, z
    assert abs(x @ z) <= tol, (x, z)


# --------------------------------------------------------------------------- known answers


def test_two_variables_one_equality_interior_optimum(active_set):
    # min ½(x1² + 4 x2²) s.t. x1 + x2 = 1: stationarity x1 = 4 x2, so x = (4/5, 1/5);
    # MᵀMx + Aᵀν = (x1 + ν, 4 x2 + ν) = 0 gives ν = −4/5.
    problem = qp([[1.0, 0.0], [0.0, 2.0]], [[1.0, 1.0]], [1.0])
    solution = active_set.solve(problem)
    assert solution.report.raw_status == "active set"
    np.testing.assert_allclose(solution.x, [0.8, 0.2], rtol=0, atol=1e-15)
    np.testing.assert_allclose(solution.multipliers, [-0.8], rtol=0, atol=1e-15)
    assert_kkt(problem, solution)


def test_two_variables_one_equality_bound_active(active_set):
    # min ½(x1 + x2)² s.t. x1 − x2 = 1, x ≥ 0: x1 = 1 + x2 makes the objective ½(1 + 2 x2)²,
    # smallest at the bound x2 = 0, so x = (1, 0). With g = MᵀMx = (1, 1): z1 = 1 + ν = 0 gives
    # ν = −1, and z2 = 1 − ν = 2 ≥ 0 is the bound's multiplier.
    problem = qp([[1.0, 1.0]], [[1.0, -1.0]], [1.0])
    solution = active_set.solve(problem)
    assert solution.report.raw_status == "active set"
    np.testing.assert_allclose(solution.x, [1.0, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(solution.multipliers, [-1.0], rtol=0, atol=1e-15)
    assert_kkt(problem, solution)


def test_sign_infeasible_problem_is_certified(active_set):
    # x1 + x2 = −1 has no solution with x ≥ 0; y = −1 proves it: Aᵀy = (−1, −1) ≤ 0, bᵀy = 1.
    problem = qp([[1.0, 0.0], [0.0, 1.0]], [[1.0, 1.0]], [-1.0])
    solution = active_set.solve(problem)
    assert solution.report.status is SolverStatus.INFEASIBLE
    assert solution.report.raw_status == "phase-1 farkas"
    assert check_farkas_certificate(problem, solution.certificate)
    np.testing.assert_allclose(solution.certificate, [-1.0], rtol=0, atol=1e-15)
    assert np.all(np.isnan(solution.x))


def test_contradicting_rows_are_certified(active_set):
    # x1 + x2 = 1 and x1 + x2 = 2: y ∝ (−1, 1) has Aᵀy = 0 and bᵀy > 0 (an exact certificate).
    problem = qp([[1.0, 0.0], [0.0, 1.0]], [[1.0, 1.0], [1.0, 1.0]], [1.0, 2.0])
    solution = active_set.solve(problem)
    assert solution.report.status is SolverStatus.INFEASIBLE
    assert check_farkas_certificate(problem, solution.certificate)
    y = solution.certificate
    assert problem.equality_rhs @ y == pytest.approx(1.0, rel=1e-14)
    np.testing.assert_allclose(problem.equality_matrix.T @ y, 0.0, rtol=0, atol=1e-14)


def test_duplicated_column(active_set):
    # Columns 2 and 3 are identical in M and A: only s = x2 + x3 matters, and the problem is the
    # interior one above: x1 = 4/5, s = 1/5, objective ½(x1² + 4 s²) = 2/5.
    problem = qp([[1.0, 0.0, 0.0], [0.0, 2.0, 2.0]], [[1.0, 1.0, 1.0]], [1.0])
    solution = active_set.solve(problem)
    x = solution.x
    assert x[0] == pytest.approx(0.8, abs=1e-15)
    assert x[1] + x[2] == pytest.approx(0.2, abs=1e-15)
    assert 0.5 * np.sum((problem.objective_matrix @ x) ** 2) == pytest.approx(0.4, abs=1e-15)
    assert_kkt(problem, solution)


def test_duplicated_row_is_dropped(active_set):
    # A has rank 1 < q = 2 (the second row is twice the first, and so is b): the kernel finds no
    # basis, the backend drops the dependent row and solves again. Same optimum as above, and
    # Aᵀν = (−4/5, −4/5) whichever row was kept.
    problem = qp([[1.0, 0.0], [0.0, 2.0]], [[1.0, 1.0], [2.0, 2.0]], [1.0, 2.0])
    solution = active_set.solve(problem)
    assert solution.report.raw_status == "active set (1 dependent rows dropped)"
    np.testing.assert_allclose(solution.x, [0.8, 0.2], rtol=0, atol=1e-15)
    np.testing.assert_allclose(problem.equality_matrix.T @ solution.multipliers, [-0.8, -0.8],
                               rtol=0, atol=1e-15)
    assert_kkt(problem, solution)


def test_duplicated_row_with_other_rhs_is_certified(active_set):
    # Rows x1 + x2 = 1 and 2(x1 + x2) = 3 are dependent and inconsistent: y = (−2, 1) gives
    # Aᵀy = 0 and bᵀy = 1.
    problem = qp([[1.0, 0.0], [0.0, 1.0]], [[1.0, 1.0], [2.0, 2.0]], [1.0, 3.0])
    solution = active_set.solve(problem)
    assert solution.report.status is SolverStatus.INFEASIBLE
    assert check_farkas_certificate(problem, solution.certificate)


def test_all_zero_objective(active_set):
    # M = 0: every feasible point is optimal with objective 0; ν = 0 makes z = 0.
    problem = qp([[0.0, 0.0, 0.0]] * 6, [[1.0, 2.0, 3.0]], [6.0])
    solution = active_set.solve(problem)
    assert solution.report.raw_status == "active set"
    assert np.sum((problem.objective_matrix @ solution.x) ** 2) == 0.0
    np.testing.assert_allclose(solution.multipliers, [0.0], atol=0)
    assert_kkt(problem, solution)


def test_no_rows_and_no_columns(active_set):
    # q = 0: x = 0 is optimal. n = 0 with b ≠ 0: y = b is an exact certificate.
    empty_rows = active_set.solve(NonnegativeQP(
        objective_matrix=np.array([[1.0, 2.0]]), equality_matrix=np.zeros((0, 2)),
        equality_rhs=np.zeros(0), feasibility_tol=1e-9))
    assert empty_rows.report.status is SolverStatus.OPTIMAL
    np.testing.assert_array_equal(empty_rows.x, [0.0, 0.0])
    no_columns = active_set.solve(NonnegativeQP(
        objective_matrix=np.zeros((6, 0)), equality_matrix=np.zeros((1, 0)),
        equality_rhs=np.array([2.0]), feasibility_tol=1e-9))
    assert no_columns.report.status is SolverStatus.INFEASIBLE


def test_iteration_limit_falls_back_and_says_so():
    pytest.importorskip("numba")
    from underact.solvers.active_set_backend import ActiveSetBackend

    backend = ActiveSetBackend(penalty_weight=1e6, max_iterations=0)
    problem = qp([[1.0, 0.0], [0.0, 2.0]], [[1.0, 1.0]], [1.0])
    solution = backend.solve(problem)
    assert solution.report.status is SolverStatus.OPTIMAL
    assert solution.report.raw_status.startswith("fallback (iteration-limit) -> nnls: ")
    assert "iteration limit" in solution.report.message
    np.testing.assert_allclose(solution.x, [0.8, 0.2], rtol=0, atol=1e-12)


def test_objective_with_more_than_six_rows_falls_back(active_set):
    # M = [I; I; I; I] (8×2): ½|Mx|² = 2|x|², smallest on x1 + x2 = 1 at x = (1/2, 1/2).
    problem = qp(np.vstack([np.eye(2)] * 4).tolist(), [[1.0, 1.0]], [1.0])
    solution = active_set.solve(problem)
    assert solution.report.raw_status.startswith("fallback (not run) -> nnls: ")
    np.testing.assert_allclose(solution.x, [0.5, 0.5], rtol=0, atol=1e-12)


def test_missing_numba_is_named_and_auto_falls_back(monkeypatch: pytest.MonkeyPatch):
    from underact.solvers import resolve_backend_name

    monkeypatch.setitem(sys.modules, "numba", None)  # makes `import numba` raise ImportError
    with pytest.raises(SolverNotAvailable, match=r"pip install 'numba'"):
        make_backend("active-set")
    assert resolve_backend_name("auto") == "nnls"
    assert make_backend("auto").name == "nnls"


# --------------------------------------------------------------------------- random instances


def compare_with_nnls(count: int, seed: int) -> dict[str, int]:
    """Verdicts equal, objectives to 1e-8 relative (floor 1e-9 F²), self-check tight.

    Answers the kernel left to nnls (``fallbacks``, nnls's answers under this backend's name)
    get the same checks except stationarity.
    """
    rng = np.random.default_rng(seed)
    ours, default = make_backend("active-set"), make_backend("nnls")
    reference = make_backend("clarabel")
    tally = {"compared": 0, "feasible": 0, "slip": 0, "fallbacks": 0,
             "nnls_less_accurate": 0}
    for i in range(count):
        hand, grasp, actuation = mixed_instance(rng, i)
        a = analyze_grasp(hand, grasp, actuation=actuation, backend=ours)
        b = analyze_grasp(hand, grasp, actuation=actuation, backend=default)
        tally["compared"] += 1
        tally["fallbacks"] += a.solver.raw_status.startswith(FALLBACK)
        assert a.verdict is b.verdict, (i, a.verdict, b.verdict, a.solver, b.solver)
        check = a.compute_residuals()
        if a.verdict is Verdict.SLIP:
            tally["slip"] += 1
            assert check.certificate <= 1.0, (i, check)
            continue
        tally["feasible"] += 1
        scale2 = a.actuation_scale**2
        if abs(a.objective - b.objective) > 1e-8 * max(b.objective, 1e-9 * scale2):
            # Only where nnls did not end on its exact polish (it handed the grasp to PIQP or
            # Clarabel, accurate to ~1e-6): the kernel's answer must then be KKT-certified and
            # agree with the interior-point reference to that accuracy.
            tally["nnls_less_accurate"] += 1
            assert b.solver.raw_status != "weighted nnls + polish", (i, b.solver)
            assert not a.solver.raw_status.startswith(FALLBACK), (i, a.solver)
            assert check.stationarity <= 1e-7, (i, check)
            c = analyze_grasp(hand, grasp, actuation=actuation, backend=reference)
            assert abs(a.objective - c.objective) <= 1e-5 * max(c.objective, 1e-9 * scale2), (
                i, a.objective, b.objective, c.objective)
        assert check.joint_equilibrium <= 1e-9, (i, check)
        if not a.solver.raw_status.startswith(FALLBACK):
            # nnls's own ν can miss stationarity on rank-deficient A (a lstsq ν on a singular
            # KKT system), so the bound is asserted on the kernel's answers only
            assert check.stationarity <= 1e-7, (i, check)
        assert check.nonnegativity == 0.0, (i, check)
    return tally


def test_agrees_with_nnls_on_random_instances():
    pytest.importorskip("numba")
    tally = compare_with_nnls(40, seed=7)
    assert tally["feasible"] >= 8 and tally["slip"] >= 8, tally
    assert tally["fallbacks"] <= 0.1 * tally["compared"], tally
    assert tally["nnls_less_accurate"] <= 0.05 * tally["feasible"], tally


@pytest.mark.slow
def test_agrees_with_nnls_on_many_random_instances():
    pytest.importorskip("numba")
    tally = compare_with_nnls(400, seed=11)
    assert tally["feasible"] >= 100 and tally["slip"] >= 100, tally
    assert tally["fallbacks"] <= 0.1 * tally["compared"], tally
    assert tally["nnls_less_accurate"] <= 0.05 * tally["feasible"], tally


def test_solve_many_equals_solve_one_by_one():
    pytest.importorskip("numba")
    from underact.analysis import build_equilibrium_problem

    rng = np.random.default_rng(5)
    backend = make_backend("active-set")
    problems = []
    for i in range(30):
        hand, grasp, actuation = mixed_instance(rng, i)
        problems.append(build_equilibrium_problem(hand, grasp, actuation=actuation).qp)
    batched = backend.solve_many(problems)  # type: ignore[attr-defined]
    for problem, together in zip(problems, batched, strict=True):
        alone = backend.solve(problem)
        assert together.report.status is alone.report.status
        assert together.report.raw_status == alone.report.raw_status
        np.testing.assert_array_equal(together.x, alone.x)
        np.testing.assert_array_equal(together.certificate, alone.certificate)
