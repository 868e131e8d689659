r"""The canonical per-grasp problem, the solver report vocabulary and the backend protocol.

Every backend solves the same problem

.. math::

    \min_x \tfrac12 \|M x\|^2 \quad \text{s.t.} \quad A x = b, \quad x \ge 0,

and returns one of four statuses. ``INFEASIBLE`` is only ever returned together with a Farkas
certificate y that :func:`check_farkas_certificate` accepted. With y normalised to ``bᵀy = 1``
and ``v = max(Aᵀy, 0)``, every ``x ≥ 0`` with ``A x = b`` satisfies ``1 = xᵀAᵀy ≤ v·Σx``, so
no solution has ``Σx < 1/v``: the certificate is accepted when ``1/v`` exceeds the problem's
``certificate_bound`` (exactly infeasible when v = 0). A backend that merely stopped
reports ``ITERATION_LIMIT`` or ``NUMERICAL_ERROR``, which the analysis turns into an error, never
into a physical verdict.

Multiplier convention (all backends): the Lagrangian is
``L = ½|Mx|² + νᵀ(Ax − b) − zᵀx``, so at an optimum ``MᵀMx + Aᵀν = z ≥ 0`` and ``zᵀx = 0``.
"""

from __future__ import annotations

import math
import time
from dataclasses import InitVar, dataclass, field
from enum import StrEnum
from typing import Protocol

import numpy as np

from underact.exceptions import ProblemDefinitionError
from underact.typed import FloatArray

__all__ = [
    "NonnegativeQP",
    "QPBackend",
    "QPSolution",
    "SolverReport",
    "SolverStatus",
    "check_farkas_certificate",
    "farkas_margin",
]


class SolverStatus(StrEnum):
    """What the backend established. Only ``OPTIMAL`` and ``INFEASIBLE`` are answers."""

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"  # certified by a verified Farkas vector, never merely claimed
    ITERATION_LIMIT = "iteration_limit"
    NUMERICAL_ERROR = "numerical_error"

    @property
    def is_answer(self) -> bool:
        """True for the two statuses that carry a physical meaning."""
        return self in (SolverStatus.OPTIMAL, SolverStatus.INFEASIBLE)


@dataclass(frozen=True, slots=True, kw_only=True)
class SolverReport:
    """How one solve went.

    Attributes
    ----------
    backend
        Backend name, e.g. ``"nnls"``.
    status
        Our status vocabulary (see :class:`SolverStatus`).
    raw_status
        The backend's own status string, kept verbatim for bug reports.
    iterations
        Iterations reported by the backend (``-1`` when it does not report them).
    solve_time_s
        Wall time spent inside the backend [s].
    message
        Human-readable detail, e.g. why a claimed infeasibility was rejected.
    """

    backend: str
    status: SolverStatus
    raw_status: str
    iterations: int
    solve_time_s: float
    message: str = ""

    def to_dict(self) -> dict[str, object]:
        """Plain-JSON form."""
        return {
            "backend": self.backend,
            "status": self.status.value,
            "raw_status": self.raw_status,
            "iterations": self.iterations,
            "solve_time_s": self.solve_time_s,
            "message": self.message,
        }


@dataclass(frozen=True, slots=True, kw_only=True)
class NonnegativeQP:
    """``min ½|M x|²  s.t.  A x = b,  x ≥ 0``, with the equality rows already scaled.

    Attributes
    ----------
    objective_matrix
        (p, n) float, M.
    equality_matrix
        (q, n) float, A; rows scaled to comparable magnitude by the problem builder.
    equality_rhs
        (q,) float, b, scaled like A.
    feasibility_tol
        Largest accepted ``max|A x − b|`` (same scaled units as b).
    certificate_bound
        An infeasibility certificate must exclude every solution with ``Σx`` up to this.
    check_finite
        Init-only: skip the NaN/inf scan when the caller has already scanned the data (the
        batched assembly scans a whole chunk at once).
    """

    objective_matrix: FloatArray
    equality_matrix: FloatArray
    equality_rhs: FloatArray
    feasibility_tol: float
    certificate_bound: float = np.inf
    check_finite: InitVar[bool] = True

    def __post_init__(self, check_finite: bool) -> None:
        p_n = self.objective_matrix.shape
        q_n = self.equality_matrix.shape
        if len(p_n) != 2 or len(q_n) != 2 or p_n[1] != q_n[1]:
            raise ProblemDefinitionError(f"M {p_n} and A {q_n} must be 2-D with equal columns")
        if self.equality_rhs.shape != (q_n[0],):
            raise ProblemDefinitionError(f"b {self.equality_rhs.shape} must be ({q_n[0]},)")
        for name in ("objective_matrix", "equality_matrix", "equality_rhs"):
            if check_finite and not math.isfinite(float(getattr(self, name).sum())):
                raise ProblemDefinitionError(f"{name} contains NaN or inf")

    @property
    def num_variables(self) -> int:
        """n, the number of nonnegative variables."""
        return int(self.equality_matrix.shape[1])


def _nan(n: int) -> FloatArray:
    return np.full(n, np.nan)


@dataclass(frozen=True, slots=True, kw_only=True)
class QPSolution:
    """A backend's answer.

    Attributes
    ----------
    report
        Status and diagnostics.
    x
        (n,) float; NaN unless ``report.status`` is ``OPTIMAL``.
    multipliers
        (q,) float, ν in the convention of this module; NaN when unavailable.
    certificate
        (q,) float, Farkas y normalised to ``bᵀy = 1``; NaN unless ``INFEASIBLE``.
    """

    report: SolverReport
    x: FloatArray
    multipliers: FloatArray
    certificate: FloatArray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def failed(cls, problem: NonnegativeQP, report: SolverReport) -> QPSolution:
        """A solution that carries no answer, only the report."""
        q = problem.equality_matrix.shape[0]
        return cls(report=report, x=_nan(problem.num_variables), multipliers=_nan(q),
                   certificate=_nan(q))


class QPBackend(Protocol):
    """What a solver adapter provides."""

    name: str

    def solve(self, problem: NonnegativeQP) -> QPSolution:
        """Solve ``problem``; never raise for a physical outcome, only for a crash."""
        ...


def farkas_margin(problem: NonnegativeQP, y: FloatArray) -> float:
    """``bᵀy/|y|``: lower bound on ``min_{x≥0} |A x − b|₂`` when ``Aᵀy ≤ 0`` (scaled units)."""
    norm_y = float(np.linalg.norm(y))
    if not np.isfinite(norm_y) or norm_y == 0.0:
        return 0.0
    return float(problem.equality_rhs @ y) / norm_y


def certified_bound(problem: NonnegativeQP, y: FloatArray) -> float:
    """``1/max(Aᵀŷ, 0)`` with ``ŷ = y/bᵀy``: no ``x ≥ 0`` with ``Ax = b`` has a smaller ``Σx``.

    0 when y proves nothing (``bᵀy ≤ 0`` or not finite); inf for an exact certificate.
    """
    if y.shape != problem.equality_rhs.shape or not math.isfinite(float(y.sum())):
        return 0.0
    gap = float(problem.equality_rhs @ y)
    if not gap > 0.0:
        return 0.0
    violation = max(float((problem.equality_matrix.T @ y).max(initial=0.0)), 0.0) / gap
    return np.inf if violation <= 0.0 else 1.0 / violation


def certificate_strength(problem: NonnegativeQP, y: FloatArray) -> tuple[float, float]:
    """(:func:`farkas_margin`, :func:`certified_bound`) of a candidate Farkas vector."""
    return farkas_margin(problem, y), certified_bound(problem, y)


def accepts_certificate(problem: NonnegativeQP, margin: float, bound: float) -> bool:
    """The acceptance rule: bound ≥ ``certificate_bound`` and margin > feasibility tolerance.

    The margin condition makes the proof about more than rounding.
    """
    return bound >= problem.certificate_bound and margin > problem.feasibility_tol


def check_farkas_certificate(problem: NonnegativeQP, y: FloatArray) -> bool:
    """Accept y as a proof that ``A x = b, x ≥ 0`` has no solution (see the module docstring)."""
    return accepts_certificate(problem, *certificate_strength(problem, y))


def normalise_certificate(problem: NonnegativeQP, y: FloatArray) -> FloatArray:
    """Scale a Farkas vector so that ``bᵀy = 1``."""
    return y / float(problem.equality_rhs @ y)


def equality_violation(problem: NonnegativeQP, x: FloatArray) -> float:
    """``max|A x − b|`` in the problem's scaled units."""
    residual = problem.equality_matrix @ x - problem.equality_rhs
    return float(np.abs(residual).max()) if residual.size else 0.0


def build_solution(
    problem: NonnegativeQP,
    *,
    backend: str,
    status: SolverStatus,
    raw_status: str,
    iterations: int,
    started_at: float,
    message: str = "",
    x: FloatArray | None = None,
    multipliers: FloatArray | None = None,
    certificate: FloatArray | None = None,
) -> QPSolution:
    """Assemble a :class:`QPSolution` once, filling whatever is absent with NaN."""
    n, q = problem.num_variables, problem.equality_rhs.shape[0]
    report = SolverReport(backend=backend, status=status, raw_status=raw_status,
                          iterations=iterations, solve_time_s=time.perf_counter() - started_at,
                          message=message)
    return QPSolution(
        report=report,
        x=x if x is not None else _nan(n),
        multipliers=multipliers if multipliers is not None else _nan(q),
        certificate=certificate if certificate is not None else _nan(q),
    )
