"""Solve grasp equilibrium problems into results (paper §3): the public analysis entry points."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Literal

from underact.analysis.actuation import ActuationMode
from underact.analysis.problem import (
    DEFAULT_FRICTION_EDGES,
    EquilibriumBatch,
    EquilibriumProblem,
    build_equilibrium_batch,
    build_equilibrium_problem,
)
from underact.analysis.result import (
    EquilibriumResult,
    Verdict,
    build_batch_results,
    build_result,
)
from underact.exceptions import ProblemDefinitionError, SolverError
from underact.model.fit import warn_grasp_fit
from underact.model.grasp import Grasp
from underact.model.hand import Hand
from underact.solvers import DEFAULT_BACKEND, QPBackend, QPSolution, make_backend
from underact.solvers.batch import QPBatchSolution
from underact.solvers.presolve import solve_batch_with_presolve, solve_with_presolve
from underact.tolerances import DEFAULT_TOLERANCES, Tolerances

__all__ = ["analyze_grasp", "analyze_grasps", "solve_equilibrium_problem"]

OnFailure = Literal["raise", "record"]


def solve_equilibrium_problem(
    problem: EquilibriumProblem,
    *,
    backend: str | QPBackend = DEFAULT_BACKEND,
    on_failure: OnFailure = "raise",
) -> EquilibriumResult:
    """Solve a built problem.

    Parameters
    ----------
    problem
        From :func:`~underact.analysis.problem.build_equilibrium_problem`.
    backend
        Backend name (``"auto"``, ``"active-set"``, ``"nnls"``, ``"piqp"``, ``"clarabel"``;
        see :mod:`underact.solvers`) or an instance.
    on_failure
        ``"raise"``: a solver that gives no answer raises :class:`SolverError`;
        ``"record"``: it yields a result with verdict ``indeterminate`` (for batch runs).

    Raises
    ------
    SolverError
        The backend crashed, or (with ``on_failure="raise"``) did not reach an answer.
    SolverNotAvailable
        Unknown or uninstalled backend name.
    """
    _check_on_failure(on_failure)
    solver = _backend(backend, problem.tolerances)
    result = build_result(problem, _solve(problem, solver))
    _check_answered(result, on_failure)
    return result


def _backend(backend: str | QPBackend, tolerances: Tolerances) -> QPBackend:
    return make_backend(backend, tolerances=tolerances) if isinstance(backend, str) else backend


def _check_on_failure(on_failure: object) -> None:
    if on_failure not in ("raise", "record"):
        raise ProblemDefinitionError(
            f"on_failure must be 'raise' or 'record', got {on_failure!r}")


def _solve(problem: EquilibriumProblem, solver: QPBackend) -> QPSolution:
    try:
        return solve_with_presolve(solver, problem.qp)
    except Exception as err:  # any crash inside a backend is a SolverError, chained
        raise SolverError(f"grasp {problem.grasp_id!r}: backend {solver.name!r} crashed: "
                          f"{err}") from err


def _solve_batch(batch: EquilibriumBatch, solver: QPBackend) -> QPBatchSolution:
    try:
        return solve_batch_with_presolve(solver, batch.qp)
    except Exception as err:  # any crash inside a backend is a SolverError, chained
        raise SolverError(f"backend {solver.name!r} crashed on a batch of {batch.qp.size} "
                          f"grasps (first {batch.problems[0].grasp_id!r}): {err}") from err


def _check_answered(result: EquilibriumResult, on_failure: OnFailure) -> None:
    if result.verdict is Verdict.INDETERMINATE and on_failure == "raise":
        report = result.solver
        raise SolverError(
            f"grasp {result.grasp_id!r}: backend {report.backend!r} gave no answer "
            f"({report.status.value}, raw {report.raw_status!r}) {report.message}".rstrip()
            + "; try backend='clarabel' or report the grasp")


def analyze_grasp(
    hand: Hand,
    grasp: Grasp,
    *,
    actuation: ActuationMode,
    backend: str | QPBackend = DEFAULT_BACKEND,
    friction_edges: int = DEFAULT_FRICTION_EDGES,
    tolerances: Tolerances = DEFAULT_TOLERANCES,
    on_failure: OnFailure = "raise",
    check_fit: bool = True,
) -> EquilibriumResult:
    """Analyse one grasp: build its equilibrium QP (eq 7–8) and solve it into a verdict.

    ``actuation`` says how the tendons are driven (:mod:`underact.analysis.actuation`);
    ``friction_edges`` is the number of edges of the linearised friction cones, and the other
    arguments are as for :func:`solve_equilibrium_problem`. ``check_fit``: warn
    (:class:`~underact.warnings.GraspFitWarning`) when a joint value is outside its range or a
    contact point is off its link (:mod:`underact.model.fit`); the grasp is analysed as given.

    Raises
    ------
    ProblemDefinitionError
        The grasp does not fit the hand (unknown joint or body, bad values), or a bad argument.
    SolverError
        As :func:`solve_equilibrium_problem`.

    Examples
    --------
    >>> import underact
    >>> hand, grasps = underact.load_demo()
    >>> result = underact.analyze_grasp(hand, grasps[0],
    ...                                 actuation=underact.GivenTension({"hand": 10.0}))
    >>> result.verdict.value
    'stable'
    """
    problem = build_equilibrium_problem(hand, grasp, actuation=actuation,
                                        friction_edges=friction_edges, tolerances=tolerances)
    if check_fit:
        warn_grasp_fit(hand, [grasp], stacklevel=2)
    return solve_equilibrium_problem(problem, backend=backend, on_failure=on_failure)


def analyze_grasps(
    hand: Hand,
    grasps: Iterable[Grasp],
    *,
    actuation: ActuationMode | Sequence[ActuationMode],
    backend: str | QPBackend = DEFAULT_BACKEND,
    friction_edges: int = DEFAULT_FRICTION_EDGES,
    tolerances: Tolerances = DEFAULT_TOLERANCES,
    on_failure: OnFailure = "record",
    progress: Callable[[EquilibriumResult], None] | None = None,
    chunk_size: int = 256,
    check_fit: bool = True,
) -> list[EquilibriumResult]:
    """Analyse many grasps of one hand.

    The contact algebra is vectorised per chunk of ``chunk_size`` grasps, one backend instance
    serves all, and solver failures are recorded as ``indeterminate`` by default.
    ``actuation`` is one mode for all grasps, or one
    :class:`~underact.analysis.actuation.GivenTension` per grasp (e.g. the forces of the
    instants of a closing); each result is the same as the grasp's own analysis.
    ``backend``, ``friction_edges``, ``tolerances``, ``on_failure`` and ``check_fit`` (one
    warning for all the grasps) are as for :func:`analyze_grasp` and
    :func:`solve_equilibrium_problem`; ``progress`` is called with each result as it is made.

    Raises
    ------
    ProblemDefinitionError
        A bad grasp or argument (``chunk_size`` < 1, as many actuations as grasps, …).
    SolverError
        As :func:`solve_equilibrium_problem`.
    """
    _check_on_failure(on_failure)
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
        raise ProblemDefinitionError(f"chunk_size must be an integer ≥ 1, got {chunk_size!r}")
    if isinstance(grasps, Grasp):
        raise ProblemDefinitionError("analyze_grasps takes an iterable of grasps; for one "
                                     "grasp, call analyze_grasp")
    solver = _backend(backend, tolerances)
    results: list[EquilibriumResult] = []
    pending = list(grasps)
    if check_fit and pending:
        warn_grasp_fit(hand, pending, stacklevel=2)
    per_grasp = actuation if isinstance(actuation, Sequence) else None
    if per_grasp is not None and len(per_grasp) != len(pending):
        raise ProblemDefinitionError(f"{len(per_grasp)} actuations for {len(pending)} grasps")
    for start in range(0, len(pending), chunk_size):
        batch = build_equilibrium_batch(
            hand, pending[start:start + chunk_size],
            actuation=actuation if per_grasp is None else per_grasp[start:start + chunk_size],
            friction_edges=friction_edges, tolerances=tolerances)
        for result in build_batch_results(batch, _solve_batch(batch, solver)):
            _check_answered(result, on_failure)
            results.append(result)
            if progress is not None:
                progress(result)
    return results
