r"""Many canonical problems with equal row counts, stacked: the batch form of :mod:`.base`.

A :class:`QPBatch` holds B problems ``min ½|M_b x|² s.t. A_b x = b_b, x ≥ 0`` whose M have the
same number of rows p and whose A have the same number of rows q; the number of variables
``n_b`` varies. Each is stored twice:

* padded, as (B, p, W) and (B, q, W) tensors whose columns beyond ``n_b`` are zero, for the
  vectorised checks of this module (a zero column changes neither ``Ax`` nor ``max(Aᵀy, 0)``);
* packed, each ``M_b`` and ``A_b`` row-major one after the other, for kernels that walk the
  problems in turn; ``QPBatch.problems[b]`` is a :class:`~underact.solvers.base.NonnegativeQP`
  whose matrices are views of the packed buffers.

A :class:`QPBatchSolution` carries the answers in the same padded layout. The checks here are
the batch forms of :func:`~underact.solvers.base.equality_violation`,
:func:`~underact.solvers.base.certificate_strength` and
:func:`~underact.solvers.base.accepts_certificate`, with the same definitions.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any, TypeVar

import numpy as np

from underact.exceptions import ProblemDefinitionError
from underact.solvers.base import NonnegativeQP, QPSolution, SolverReport
from underact.typed import BoolArray, FloatArray, IntArray

__all__ = ["QPBatch", "QPBatchSolution", "batch_accepts_certificates",
           "batch_certificate_strengths", "batch_equality_violations", "column_mask",
           "make_trusted_constructor"]

_T = TypeVar("_T")


def make_trusted_constructor(cls: type[_T]) -> Callable[..., _T]:
    """A keyword-only constructor of the slotted dataclass ``cls`` that skips its checks.

    Every field must be given (defaults are not applied) and is stored as is, through the slot
    descriptors: no ``__post_init__``, no frozen-``__setattr__`` detour, about twice as fast as
    ``cls(...)``. For builders that validated a whole batch at once and make one object per
    problem. The source is generated, as :mod:`dataclasses` generates ``__init__``.
    """
    names = [f.name for f in fields(cls)]  # type: ignore[arg-type]
    namespace: dict[str, Any] = {"new": object.__new__, "cls": cls}
    namespace.update({f"set_{name}": getattr(cls, name).__set__ for name in names})
    source = (f"def construct(*, {', '.join(names)}):\n    obj = new(cls)\n"
              + "".join(f"    set_{name}(obj, {name})\n" for name in names)
              + "    return obj\n")
    exec(source, namespace)  # noqa: S102 (generated from the field names only)
    constructor: Callable[..., _T] = namespace["construct"]
    return constructor


# the batch validates its data once, so its per-problem views skip NonnegativeQP's checks
_checked_qp = make_trusted_constructor(NonnegativeQP)


def column_mask(widths: IntArray, width: int) -> BoolArray:
    """(B, W) bool: True on the columns ``j < n_b`` that belong to problem b."""
    return np.arange(width)[None, :] < widths[:, None]


@dataclass(frozen=True, slots=True, kw_only=True)
class QPBatch:
    """B problems with equal row counts, padded and packed (module docstring).

    Attributes
    ----------
    objective
        (B, p, W) float: ``M_b`` in columns ``[:n_b]``, zeros beyond.
    equality
        (B, q, W) float: ``A_b`` in columns ``[:n_b]``, zeros beyond (rows already scaled).
    rhs
        (B, q) float: ``b_b``.
    widths
        (B,) int64: ``n_b``.
    feasibility_tol, certificate_bound
        (B,) float: those of each problem (see :class:`~underact.solvers.base.NonnegativeQP`).
    objective_packed, equality_packed
        (Σ p n_b,) / (Σ q n_b,) float: the ``M_b`` / ``A_b``, row-major, in problem order.
    problems
        (B,) the problems, as views of the packed buffers.
    """

    objective: FloatArray
    equality: FloatArray
    rhs: FloatArray
    widths: IntArray
    feasibility_tol: FloatArray
    certificate_bound: FloatArray
    objective_packed: FloatArray
    equality_packed: FloatArray
    problems: tuple[NonnegativeQP, ...]

    @classmethod
    def of(cls, *, objective: FloatArray, equality: FloatArray, rhs: FloatArray,
           widths: IntArray, feasibility_tol: float | FloatArray,
           certificate_bound: float | FloatArray, check_finite: bool = True) -> QPBatch:
        """Validate padded tensors once and pack them.

        ``feasibility_tol`` and ``certificate_bound`` are one value for all or (B,) values;
        ``check_finite=False`` skips the NaN/inf scan when the caller has already made it.

        Raises
        ------
        ProblemDefinitionError
            Inconsistent shapes, or (with ``check_finite``) a NaN or inf.
        """
        widths = np.asarray(widths, dtype=np.int64)
        sizes = _checked_widths(objective, equality, rhs, widths)
        if check_finite:
            for name, value in (("objective", objective), ("equality", equality),
                                ("rhs", rhs)):
                if not math.isfinite(float(value.sum())):
                    raise ProblemDefinitionError(f"the batch {name} contains NaN or inf")
        batch, p, width = objective.shape
        q = equality.shape[1]
        tol, bound = _per_problem(feasibility_tol, batch), _per_problem(certificate_bound, batch)
        if min(sizes, default=width) == width:  # no padding: the tensors are packed already
            objective_packed, equality_packed = objective.reshape(-1), equality.reshape(-1)
            problems = tuple(
                _checked_qp(objective_matrix=m, equality_matrix=a, equality_rhs=row,
                            feasibility_tol=t, certificate_bound=c)
                for m, a, row, t, c in zip(objective, equality, rhs, tol.tolist(),
                                           bound.tolist(), strict=True))
        else:
            mask = column_mask(widths, width)
            objective_packed = objective[np.broadcast_to(mask[:, None, :], objective.shape)]
            equality_packed = equality[np.broadcast_to(mask[:, None, :], equality.shape)]
            ends_m = np.cumsum(p * widths).tolist()
            ends_a = np.cumsum(q * widths).tolist()
            problems = tuple(
                _checked_qp(objective_matrix=objective_packed[e_m - p * n:e_m].reshape(p, n),
                            equality_matrix=equality_packed[e_a - q * n:e_a].reshape(q, n),
                            equality_rhs=row, feasibility_tol=t, certificate_bound=c)
                for n, e_m, e_a, row, t, c in zip(sizes, ends_m, ends_a, rhs,
                                                  tol.tolist(), bound.tolist(), strict=True))
        return cls(objective=objective, equality=equality, rhs=rhs, widths=widths,
                   feasibility_tol=tol, certificate_bound=bound,
                   objective_packed=objective_packed, equality_packed=equality_packed,
                   problems=problems)

    @classmethod
    def stack(cls, problems: Sequence[NonnegativeQP]) -> QPBatch:
        """Pad and stack problems with equal row counts (their data were checked already).

        Raises
        ------
        ProblemDefinitionError
            No problems, or unequal row counts.
        """
        if not problems:
            raise ProblemDefinitionError("a QP batch needs at least one problem")
        p, q = problems[0].objective_matrix.shape[0], problems[0].equality_matrix.shape[0]
        if any(qp.objective_matrix.shape[0] != p or qp.equality_matrix.shape[0] != q
               for qp in problems):
            raise ProblemDefinitionError("a QP batch needs equal row counts in every problem")
        if len(problems) == 1:  # the one problem's own arrays, as a batch of one (no copy)
            return cls._of_one(problems[0])
        widths = np.array([qp.num_variables for qp in problems], dtype=np.int64)
        width = int(widths.max())
        objective = np.zeros((len(problems), p, width))
        equality = np.zeros((len(problems), q, width))
        for b, (qp, n) in enumerate(zip(problems, widths.tolist(), strict=True)):
            objective[b, :, :n] = qp.objective_matrix
            equality[b, :, :n] = qp.equality_matrix
        return cls.of(objective=objective, equality=equality,
                      rhs=np.array([qp.equality_rhs for qp in problems]).reshape(-1, q),
                      widths=widths,
                      feasibility_tol=np.array([qp.feasibility_tol for qp in problems]),
                      certificate_bound=np.array([qp.certificate_bound for qp in problems]),
                      check_finite=False)

    @classmethod
    def _of_one(cls, qp: NonnegativeQP) -> QPBatch:
        m = np.ascontiguousarray(qp.objective_matrix, dtype=np.float64)
        a = np.ascontiguousarray(qp.equality_matrix, dtype=np.float64)
        return cls(objective=m[None], equality=a[None],
                   rhs=np.asarray(qp.equality_rhs, dtype=np.float64)[None],
                   widths=np.array([a.shape[1]], dtype=np.int64),
                   feasibility_tol=np.array([qp.feasibility_tol], dtype=float),
                   certificate_bound=np.array([qp.certificate_bound], dtype=float),
                   objective_packed=m.reshape(-1), equality_packed=a.reshape(-1),
                   problems=(qp,))

    @property
    def size(self) -> int:
        """B, the number of problems."""
        return int(self.rhs.shape[0])

    def subset(self, index: IntArray) -> QPBatch:
        """The problems ``index`` (ascending), as a batch of their own."""
        return QPBatch.of(objective=self.objective[index], equality=self.equality[index],
                          rhs=self.rhs[index], widths=self.widths[index],
                          feasibility_tol=self.feasibility_tol[index],
                          certificate_bound=self.certificate_bound[index], check_finite=False)


def _per_problem(value: float | FloatArray, batch: int) -> FloatArray:
    """(B,) float: one value for every problem, or the (B,) values given."""
    if isinstance(value, float | int):
        return np.full(batch, float(value))
    array = np.asarray(value, dtype=float)
    return array if array.shape == (batch,) else np.array(np.broadcast_to(array, (batch,)))


def _checked_widths(objective: FloatArray, equality: FloatArray, rhs: FloatArray,
                    widths: IntArray) -> list[int]:
    """The widths as Python ints, once the shapes are known to be consistent."""
    if objective.ndim != 3 or equality.ndim != 3 or objective.shape[::2] != equality.shape[::2]:
        raise ProblemDefinitionError(f"M {objective.shape} and A {equality.shape} must be "
                                     "(B, p, W) and (B, q, W)")
    batch, q, width = equality.shape
    if rhs.shape != (batch, q) or widths.shape != (batch,):
        raise ProblemDefinitionError(f"b {rhs.shape} must be ({batch}, {q}) and the widths "
                                     f"{widths.shape} ({batch},)")
    sizes: list[int] = widths.tolist()
    if sizes and not (0 <= min(sizes) and max(sizes) <= width):
        raise ProblemDefinitionError(f"problem widths must lie in [0, {width}]")
    return sizes


@dataclass(frozen=True, slots=True, kw_only=True)
class QPBatchSolution:
    """Answers to a :class:`QPBatch`, in its padded layout.

    Attributes
    ----------
    reports
        (B,) one report per problem (problems with equal reports may share one object).
    x
        (B, W) float: row b holds x in ``[:n_b]`` (NaN unless ``OPTIMAL``) and zeros beyond.
    multipliers
        (B, q) float: ν (convention of :mod:`.base`); NaN when unavailable.
    certificate
        (B, q) float: Farkas y normalised to ``bᵀy = 1``; NaN unless ``INFEASIBLE``.
    """

    reports: tuple[SolverReport, ...]
    x: FloatArray
    multipliers: FloatArray
    certificate: FloatArray

    def solution(self, b: int, width: int) -> QPSolution:
        """Problem b's answer (``width`` = its ``n_b``), as views."""
        return QPSolution(report=self.reports[b], x=self.x[b, :width],
                          multipliers=self.multipliers[b], certificate=self.certificate[b])

    @classmethod
    def stack(cls, batch: QPBatch, solutions: Sequence[QPSolution]) -> QPBatchSolution:
        """Stack per-problem answers; a vector of the wrong shape becomes NaN."""
        size, q = batch.rhs.shape
        if size == 1 and _fits(solutions[0], int(batch.widths[0]), q):  # views, no copies
            one = solutions[0]
            return cls(reports=(one.report,), x=one.x[None], multipliers=one.multipliers[None],
                       certificate=one.certificate[None])
        x = np.zeros((size, batch.equality.shape[2]))
        multipliers = np.full((size, q), np.nan)
        certificate = np.full((size, q), np.nan)
        for b, (solution, n) in enumerate(zip(solutions, batch.widths.tolist(), strict=True)):
            x[b, :n] = solution.x if solution.x.shape == (n,) else np.nan
            if solution.multipliers.shape == (q,):
                multipliers[b] = solution.multipliers
            if solution.certificate.shape == (q,):
                certificate[b] = solution.certificate
        return cls(reports=tuple(s.report for s in solutions), x=x, multipliers=multipliers,
                   certificate=certificate)


def _fits(solution: QPSolution, n: int, q: int) -> bool:
    return (solution.x.shape == (n,) and solution.multipliers.shape == (q,)
            and solution.certificate.shape == (q,) and solution.x.dtype == np.float64
            and solution.multipliers.dtype == np.float64
            and solution.certificate.dtype == np.float64)


def batch_equality_violations(batch: QPBatch, x: FloatArray) -> FloatArray:
    """(B,) ``max|A_b x_b − b_b|`` (scaled units); x is (B, W), zero beyond ``n_b``."""
    residual: FloatArray = np.einsum("bqw,bw->bq", batch.equality, x) - batch.rhs
    violation: FloatArray = np.abs(residual).max(axis=1, initial=0.0)
    return violation


def batch_certificate_strengths(batch: QPBatch,
                                y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(B,) Farkas margins ``bᵀy/|y|`` and certified bounds ``1/max(Aᵀŷ, 0)`` of rows y.

    The batch form of :func:`~underact.solvers.base.certificate_strength`: 0 for a row that
    proves nothing (not finite, ``bᵀy ≤ 0``), bound inf for an exact certificate. Every sum
    runs over one problem's own q rows in a fixed order, so a problem's numbers do not depend
    on the other problems of the batch (nor on the padding they bring).
    """
    finite = np.isfinite(y.sum(axis=1))
    if not finite.all():
        y = np.where(finite[:, None], y, 0.0)
    norm = np.sqrt((y * y).sum(axis=1))
    gap = (batch.rhs * y).sum(axis=1)
    margin = np.divide(gap, norm, out=np.zeros_like(gap), where=norm > 0.0)
    violation = (batch.equality * y[:, :, None]).sum(axis=1).max(axis=1, initial=0.0)
    proves = gap > 0.0
    exact = proves & (violation <= 0.0)
    bound = np.divide(gap, violation, out=np.zeros_like(gap), where=proves & ~exact)
    bound[exact] = np.inf
    return margin, bound


def batch_accepts_certificates(batch: QPBatch, margin: FloatArray,
                               bound: FloatArray) -> BoolArray:
    """(B,) :func:`~underact.solvers.base.accepts_certificate` of each problem."""
    accepted: BoolArray = (bound >= batch.certificate_bound) & (margin > batch.feasibility_tol)
    return accepted
