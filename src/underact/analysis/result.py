"""Results of the equilibrium analysis: a verdict, forces, and a self-check.

Verdict rules (DESIGN.md):

* ``slip``: the joint equilibrium cannot be met by any legal contact forces, *certified* by a
  verified Farkas vector (see :mod:`underact.solvers.base`);
* ``unbalanced``: feasible, residual object wrench norm above
  ``stable_wrench_rel × actuation_scale``;
* ``stable``: feasible, residual at or below it;
* for ``TensionBounds``, whose F counts the bounds, the threshold's F counts the tendon tensions
  the solution applies instead (the springs' part unchanged): a loose upper bound (1e7 N) must
  not call a 1 N residual at 5 N of tension stable, nor a tight lower bound make it stricter;
* ``indeterminate``: the solver did not answer (never turned into one of the above).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Any

import numpy as np

from underact.analysis.problem import EquilibriumBatch, EquilibriumProblem
from underact.solvers.base import (
    QPSolution,
    SolverReport,
    SolverStatus,
    certified_bound,
    equality_violation,
)
from underact.solvers.batch import (
    QPBatch,
    QPBatchSolution,
    batch_accepts_certificates,
    batch_certificate_strengths,
    batch_equality_violations,
    column_mask,
    make_trusted_constructor,
)
from underact.typed import FloatArray, IntArray

__all__ = ["EquilibriumResiduals", "EquilibriumResult", "Verdict", "build_batch_results",
           "build_result", "build_results"]


class Verdict(StrEnum):
    """Physical outcome of a grasp analysis."""

    STABLE = "stable"
    UNBALANCED = "unbalanced"
    SLIP = "slip"
    INDETERMINATE = "indeterminate"


@dataclass(frozen=True, slots=True, kw_only=True)
class EquilibriumResiduals:
    """How well a result satisfies its own problem, recomputed from the problem data.

    Every field is ``inf`` when undefined for the verdict (e.g. forces of a slipping grasp).

    Attributes
    ----------
    joint_equilibrium
        max_j |row residual| / (ℓ_j F), dimensionless (feasible results).
    nonnegativity
        max(−x, 0) [N | N·m].
    objective
        |recomputed ‖Gβ‖² − reported| / F², dimensionless.
    stationarity
        max(−(MᵀMx + Aᵀν), 0), dimensionless, ν estimated when the backend gives none.
    complementarity
        |xᵀ(MᵀMx + Aᵀν)|, dimensionless.
    certificate
        ``certificate_bound / certified bound`` for a slip certificate: ≤ 1 when the Farkas
        proof excludes every legal solution up to the required amplitude (0 if exact).
    """

    joint_equilibrium: float
    nonnegativity: float
    objective: float
    stationarity: float
    complementarity: float
    certificate: float


@dataclass(frozen=True, slots=True, kw_only=True)
class EquilibriumResult:
    """Outcome of one grasp's equilibrium analysis. Arrays are NaN where undefined.

    Attributes
    ----------
    grasp_id
        Grasp identifier.
    verdict
        :class:`Verdict`.
    solver
        :class:`~underact.solvers.base.SolverReport` (backend, status, raw status, time).
    contact_bodies
        (k,) hand body of each contact, grasp-file order.
    contact_forces
        (k, 3) float, [N], world: force the hand applies to the object at each contact.
    normal_forces
        (k,) float, [N]: ``contact_forces · n`` (≥ 0).
    tangential_forces
        (k, 3) float, [N], world: friction part of ``contact_forces``.
    torsional_moments
        (k,) float, [N·m]: soft-finger moment about n (0 for point contacts).
    actuator_names, actuator_forces
        (n_actuator,) names and forces a [N].
    tendon_names, tendon_tensions
        (n_tendon,) names and tensions δ = R a [N].
    joint_names, limit_torques
        (nv,) names and joint-limit reactions [N·m | N] (+ pushes towards larger q).
    residual_force
        (3,) float, [N], world: net force of the contacts on the object.
    residual_torque
        (3,) float, [N·m], world: net torque about the object's reference point.
    residual_norm
        [N], ``sqrt(|f|² + |τ/ρ|²)``, the quantity the verdict thresholds.
    actuation_scale
        F [N], the scale of the tolerances.
    objective
        [N²], ``|Gβ|²`` (torque rows over ρ).
    infeasibility_margin
        For ``slip``: certified lower bound, relative to F, on how far joint equilibrium is from
        being met by any legal forces (rows scaled by ℓ_j F); 0 otherwise.
    certified_force_bound
        For ``slip`` [N]: no legal contact forces with total amplitude below this meet joint
        equilibrium (inf: none at all); 0 otherwise.
    x
        (n,) float: raw variable vector (see :class:`~underact.analysis.problem.VariableLayout`).
    multipliers
        (q,) float: equality multipliers ν (NaN if the backend gives none).
    certificate
        (q,) float: Farkas vector y (``bᵀy = 1``) for ``slip``, else NaN.
    problem
        The problem that was solved (plain arrays: pickles cheaply).
    """

    grasp_id: str
    verdict: Verdict
    solver: SolverReport
    contact_bodies: tuple[str, ...]
    contact_forces: FloatArray
    normal_forces: FloatArray
    tangential_forces: FloatArray
    torsional_moments: FloatArray
    actuator_names: tuple[str, ...]
    actuator_forces: FloatArray
    tendon_names: tuple[str, ...]
    tendon_tensions: FloatArray
    joint_names: tuple[str, ...]
    limit_torques: FloatArray
    residual_force: FloatArray
    residual_torque: FloatArray
    residual_norm: float
    actuation_scale: float
    objective: float
    infeasibility_margin: float
    certified_force_bound: float
    x: FloatArray
    multipliers: FloatArray
    certificate: FloatArray
    problem: EquilibriumProblem

    def __repr__(self) -> str:
        """One line: id, verdict, residual, forces, solver (a notebook shows lists of these)."""
        tensions = ", ".join(f"{name}={value:.4g}" for name, value in
                             zip(self.tendon_names, self.tendon_tensions.tolist(), strict=True))
        forces = (f"residual {self.residual_norm:.3g} N of F = {self.actuation_scale:.3g} N, "
                  f"Σ normal {float(np.sum(self.normal_forces)):.4g} N, "
                  if self.is_feasible else "")
        return (f"EquilibriumResult({self.grasp_id!r}: {self.verdict.value}, {forces}"
                f"{len(self.contact_bodies)} contacts, tensions [{tensions}] N, "
                f"{self.solver.backend} {self.solver.status.value})")

    @property
    def is_stable(self) -> bool:
        """True when the verdict is ``stable``."""
        return self.verdict is Verdict.STABLE

    @property
    def is_feasible(self) -> bool:
        """True for ``stable`` and ``unbalanced``."""
        return self.verdict in (Verdict.STABLE, Verdict.UNBALANCED)

    def compute_residuals(self) -> EquilibriumResiduals:
        """Recheck this result against its problem (qpsolvers-style self-check)."""
        return _compute_residuals(self)

    def to_dict(self) -> dict[str, Any]:
        """The documented JSON form (``docs/analysis-json.md``); NaN becomes null."""
        return {
            "id": self.grasp_id,
            "verdict": self.verdict.value,
            "residual_force": _json(self.residual_force),
            "residual_torque": _json(self.residual_torque),
            "residual_norm": _json(self.residual_norm),
            "actuation_scale": self.actuation_scale,
            "objective": _json(self.objective),
            "infeasibility_margin": self.infeasibility_margin,
            "certified_force_bound": _json(self.certified_force_bound),
            "tendon_tensions": dict(zip(self.tendon_names, _json(self.tendon_tensions),
                                        strict=True)),
            "actuator_forces": dict(zip(self.actuator_names, _json(self.actuator_forces),
                                        strict=True)),
            "limit_torques": {name: value for name, value in
                              zip(self.joint_names, _json(self.limit_torques), strict=True)
                              if value != 0.0},
            "contacts": [
                {"body": body, "normal_force": _json(fn), "tangential_force": _json(ft),
                 "torsional_moment": _json(mt)}
                for body, fn, ft, mt in zip(self.contact_bodies, self.normal_forces,
                                            self.tangential_forces, self.torsional_moments,
                                            strict=True)
            ],
            "solver": self.solver.backend,
            "status": self.solver.status.value,
            "solver_report": self.solver.to_dict(),
        }


def _json(value: Any) -> Any:
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        scalar = float(array)
        return scalar if math.isfinite(scalar) else None
    return [_json(v) for v in array]


def build_result(problem: EquilibriumProblem, solution: QPSolution) -> EquilibriumResult:
    """Interpret a backend's solution physically; the only place verdicts are decided.

    A backend's claim is re-verified here, whatever the backend: ``optimal`` needs ``x ≥ 0``
    and joint equilibrium within tolerance, ``infeasible`` a Farkas vector that
    :func:`~underact.solvers.base.check_farkas_certificate` accepts. A claim that fails its
    check becomes ``indeterminate`` with the reason in the solver report's message.
    """
    return build_results([problem], [solution])[0]


def build_results(problems: Sequence[EquilibriumProblem],
                  solutions: Sequence[QPSolution]) -> list[EquilibriumResult]:
    """:func:`build_result` for many grasps (each problem may come from anywhere)."""
    results = []
    for problem, solution in zip(problems, solutions, strict=True):
        batch = EquilibriumBatch.of_problem(problem)
        results.extend(build_batch_results(batch, QPBatchSolution.stack(batch.qp, [solution])))
    return results


def build_batch_results(batch: EquilibriumBatch,
                        solution: QPBatchSolution) -> list[EquilibriumResult]:
    """:func:`build_result` for a batch, the checks and the per-contact algebra vectorised."""
    solution, margins, bounds = _verified(batch.qp, solution)
    contacts = _ContactOutcome.of(batch, solution.x)
    actuators, tendons, limits = _actuation_outcome(batch, solution.x)
    reasons = _overflows(solution, contacts, (actuators, tendons, limits), bounds)
    if any(reasons):  # rare: recompute the physical quantities from the downgraded solution
        solution = _downgraded(batch.qp, solution, reasons)
        margins = [0.0 if r else m for r, m in zip(reasons, margins, strict=True)]
        bounds = [0.0 if r else b for r, b in zip(reasons, bounds, strict=True)]
        contacts = _ContactOutcome.of(batch, solution.x)
        actuators, tendons, limits = _actuation_outcome(batch, solution.x)
    statuses = [report.status for report in solution.reports]
    tolerances = batch.problems[0].tolerances
    stable = (contacts.wrench_norm
              <= tolerances.stable_wrench_rel * _verdict_scale(batch, tendons))
    verdicts = [(Verdict.STABLE if calm else Verdict.UNBALANCED) if status is _OPTIMAL
                else Verdict.SLIP if status is _INFEASIBLE else Verdict.INDETERMINATE
                for status, calm in zip(statuses, stable.tolist(), strict=True)]
    starts, norms = contacts.contact_start.tolist(), contacts.wrench_norm.tolist()
    x_all, multipliers, certificates = (_read_only(a) for a in (
        solution.x, solution.multipliers, solution.certificate))
    for array in (contacts.forces, contacts.normal, contacts.tangential, contacts.torsion,
                  contacts.residual_force, contacts.residual_torque, actuators, tendons, limits):
        array.setflags(write=False)  # made here; every result's arrays are views of these
    results = []
    # list(array) makes the row views at C speed: grasp b's rows are 1-D views of batch arrays
    for b, (problem, report, n, x, nu, y, a, t, limit, force, torque) in enumerate(zip(
            batch.problems, solution.reports, batch.qp.widths.tolist(), list(x_all),
            list(multipliers), list(certificates), list(actuators),
            list(tendons), list(limits), list(contacts.residual_force),
            list(contacts.residual_torque), strict=True)):
        own = slice(starts[b], starts[b + 1])
        results.append(_new_result(
            grasp_id=problem.grasp_id, verdict=verdicts[b], solver=report,
            contact_bodies=problem.contact_bodies, contact_forces=contacts.forces[own],
            normal_forces=contacts.normal[own], tangential_forces=contacts.tangential[own],
            torsional_moments=contacts.torsion[own],
            actuator_names=problem.actuator_names, actuator_forces=a,
            tendon_names=problem.tendon_names, tendon_tensions=t,
            joint_names=problem.joint_names, limit_torques=limit, residual_force=force,
            residual_torque=torque, residual_norm=norms[b],
            actuation_scale=problem.actuation_scale, objective=norms[b] ** 2,
            infeasibility_margin=margins[b], certified_force_bound=bounds[b], x=x[:n],
            multipliers=nu, certificate=y, problem=problem))
    return results


def _overflows(solution: QPBatchSolution, contacts: _ContactOutcome,
               forces: tuple[FloatArray, ...], bounds: list[float]) -> list[str]:
    """Per grasp, why its verified claim cannot be reported in newtons ("" if it can).

    The QP is solved relative to F; an F near the float range (a unit mistake, e.g. 1e200 N)
    overflows when x is scaled back, and an inf residual would read as ``unbalanced``. A slip's
    certified bound may be inf (no force at all reaches a joint), never NaN.
    """
    statuses = [report.status for report in solution.reports]
    finite = np.isfinite(contacts.wrench_norm)
    for array in forces:  # (B, n): actuator forces, tendon tensions, limit torques
        finite &= np.isfinite(array).all(axis=1)
    return ["the forces overflow when scaled by F (is the actuation in newtons?)"
            if (status is _OPTIMAL and not ok)
            or (status is _INFEASIBLE and math.isnan(bound)) else ""
            for status, ok, bound in zip(statuses, finite.tolist(), bounds, strict=True)]


def _read_only(array: FloatArray) -> FloatArray:
    """A read-only view (the solver's array itself stays as it was)."""
    view = array.view()
    view.setflags(write=False)
    return view


def _verdict_scale(batch: EquilibriumBatch, tendons: FloatArray) -> FloatArray:
    """(B,) [N]: F, with the solution's tendon tensions for ``TensionBounds`` (module docstring).

    ``tendons`` (B, n_tendon) [N]; NaN rows (no forces) keep F.
    """
    if batch.problems[0].mode != "bounds":  # one mode per batch (one ActuationBlocks)
        return batch.actuation_scale
    prior = np.array([problem.tension_scale for problem in batch.problems])
    applied = np.sum(np.abs(tendons), axis=1)
    return np.where(np.isfinite(applied), batch.actuation_scale - prior + applied,
                    batch.actuation_scale)


_OPTIMAL, _INFEASIBLE = SolverStatus.OPTIMAL, SolverStatus.INFEASIBLE
# every field is computed above from checked batch data; skip the frozen __init__'s detour
_new_result = make_trusted_constructor(EquilibriumResult)


@dataclass(frozen=True, slots=True)
class _ContactOutcome:
    """Contact forces and residual wrenches of a batch (NaN for grasps without forces)."""

    forces: FloatArray  # (K, 3) [N], world
    normal: FloatArray  # (K,) [N]
    tangential: FloatArray  # (K, 3) [N], world
    torsion: FloatArray  # (K,) [N·m]
    residual_force: FloatArray  # (B, 3) [N], world
    residual_torque: FloatArray  # (B, 3) [N·m], world, about each object's centre
    wrench_norm: FloatArray  # (B,) [N], sqrt(|f|² + |τ/ρ|²) = |M x|·F
    contact_start: IntArray  # (B + 1,)

    @classmethod
    def of(cls, batch: EquilibriumBatch, x: FloatArray) -> _ContactOutcome:
        """From the padded (B, W) variables (NaN rows for grasps without forces)."""
        columns, contact_start = batch.columns, batch.contact_start
        beta = x[columns.generator_grasp, columns.generator_column][:, None]
        first = np.searchsorted(batch.generator_contact, np.arange(contact_start[-1]))
        wrenches = np.add.reduceat(beta * batch.generators, first, axis=0)
        forces, moments = wrenches[:, :3], wrenches[:, 3:]
        normals = batch.contact_normals
        normal = np.einsum("ki,ki->k", forces, normals)
        # the objective rows are the grasp map over F, so F Σ β M_g = G β = [f; τ/ρ] about the
        # object centre; summed generator by generator, over each grasp's own only
        wrench = (np.add.reduceat(beta * batch.objective_rows, first[contact_start[:-1]], axis=0)
                  * batch.actuation_scale[:, None])
        return cls(forces=forces, normal=normal, tangential=forces - normal[:, None] * normals,
                   torsion=np.einsum("ki,ki->k", moments, normals),
                   residual_force=wrench[:, :3],
                   residual_torque=wrench[:, 3:] * batch.rhos[:, None],
                   wrench_norm=np.sqrt(np.einsum("bp,bp->b", wrench, wrench)),
                   contact_start=contact_start)


def _actuation_outcome(batch: EquilibriumBatch,
                       x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Actuator forces, tendon tensions and limit reactions of every grasp of a batch.

    Returns (B, n_actuator) forces a [N], (B, n_tendon) tensions δ = R a [N] and (B, nv)
    limit reactions [N·m | N] (+ pushes towards larger q).
    """
    first = batch.problems[0]  # one hand and one actuation mode per batch
    size, nv = x.shape[0], first.num_joints
    if first.mode != "given":
        actuators = first.actuator_offset + x[:, batch.columns.actuator]
    else:  # given tensions may differ per grasp
        actuators = np.array([p.actuator_offset for p in batch.problems]).reshape(size, -1)
    columns = batch.columns
    limits = np.bincount(columns.limit_grasp * nv + batch.limit_joint,
                         weights=batch.limit_sign * x[columns.limit_grasp, columns.limit_column],
                         minlength=size * nv).astype(float).reshape(size, nv)
    # δ_t = Σ_k R_tk a_k, summed per grasp in a fixed order (a matmul's order may depend on B)
    tendons = (actuators[:, None, :] * first.tendon_ratio[None, :, :]).sum(axis=2)
    return actuators, tendons, limits


def _verified(qp: QPBatch, solution: QPBatchSolution,
              ) -> tuple[QPBatchSolution, list[float], list[float]]:
    """Downgrade each claim that does not survive an independent check to NUMERICAL_ERROR.

    Returns the (possibly downgraded) solutions and, for each verified infeasibility, the
    Farkas margin and certified force bound (else zeros).
    """
    statuses = [report.status for report in solution.reports]
    finite, lowest, violation = _solution_measures(qp, solution.x, statuses)
    margins, bounds, proven = _certificate_measures(qp, solution.certificate, statuses)
    reasons = [""] * len(statuses)
    for b, (status, tol) in enumerate(zip(statuses, qp.feasibility_tol.tolist(), strict=True)):
        if status is _OPTIMAL:
            reasons[b] = ("optimal claim without a finite solution vector" if not finite[b]
                          else "optimal claim with negative amplitudes" if lowest[b] < -tol
                          else "optimal claim that violates joint equilibrium"
                          if violation[b] > tol else "")
        elif status is _INFEASIBLE and not proven[b]:
            reasons[b] = "infeasible claim without a verified Farkas certificate"
        if status is not _INFEASIBLE or reasons[b]:
            margins[b] = bounds[b] = 0.0
    if any(reasons):
        solution = _downgraded(qp, solution, reasons)
        statuses = [report.status for report in solution.reports]
    return _without_stray_x(qp, solution, statuses), margins, bounds


def _without_stray_x(qp: QPBatch, solution: QPBatchSolution,
                     statuses: list[SolverStatus]) -> QPBatchSolution:
    """``solution`` with NaN x wherever no optimum is claimed (whatever the backend left)."""
    rows = [b for b, status in enumerate(statuses) if status is not _OPTIMAL]
    if not rows:
        return solution
    stray = column_mask(qp.widths, solution.x.shape[1])
    stray[[b for b, status in enumerate(statuses) if status is _OPTIMAL]] = False
    if np.isnan(solution.x[stray]).all():
        return solution
    x = solution.x.copy()
    x[stray] = np.nan
    return replace(solution, x=x)


def _solution_measures(qp: QPBatch, x: FloatArray, statuses: list[SolverStatus],
                       ) -> tuple[list[bool], list[float], list[float]]:
    """Per problem: is x finite, ``min(x, 0)`` and ``max|Ax − b|``.

    Problems without an optimality claim get placeholders. One problem is measured with the
    scalar definitions of :mod:`underact.solvers.base`, a batch with their vectorised forms
    (:mod:`underact.solvers.batch`), which cost less per problem but more per call.
    """
    size = len(statuses)
    if _OPTIMAL not in statuses:
        return [True] * size, [0.0] * size, [0.0] * size
    if size == 1:
        own = x[0, :int(qp.widths[0])]
        if not math.isfinite(float(own.sum())):
            return [False], [0.0], [0.0]
        return [True], [float(own.min(initial=0.0))], [equality_violation(qp.problems[0], own)]
    finite = np.isfinite(x.sum(axis=1))
    if not finite.all():
        x = np.where(finite[:, None], x, 0.0)
    return (finite.tolist(), x.min(axis=1, initial=0.0).tolist(),
            batch_equality_violations(qp, x).tolist())


def _certificate_measures(qp: QPBatch, y: FloatArray, statuses: list[SolverStatus],
                          ) -> tuple[list[float], list[float], list[bool]]:
    """Per problem: Farkas margin, certified bound and acceptance of its certificate."""
    size = len(statuses)
    if _INFEASIBLE not in statuses:
        return [0.0] * size, [0.0] * size, [False] * size
    # the batch form for one problem too: the reported margin and bound of a grasp are then
    # the same to the last bit whatever batch it came in (its sums run over its own rows only)
    margins, bounds = batch_certificate_strengths(qp, y)
    return (margins.tolist(), bounds.tolist(),
            batch_accepts_certificates(qp, margins, bounds).tolist())


def _downgraded(qp: QPBatch, solution: QPBatchSolution, reasons: list[str]) -> QPBatchSolution:
    """``solution`` with the claims that have a reason replaced by failed solutions."""
    reports = list(solution.reports)
    x, nu, y = solution.x.copy(), solution.multipliers.copy(), solution.certificate.copy()
    for b, reason in enumerate(reasons):
        if not reason:
            continue
        report = reports[b]
        reports[b] = replace(report, status=SolverStatus.NUMERICAL_ERROR,
                             message=f"{reason} (backend said {report.status.value}). "
                                     f"{report.message}".strip())
        x[b, :int(qp.widths[b])], nu[b], y[b] = np.nan, np.nan, np.nan
    return QPBatchSolution(reports=tuple(reports), x=x, multipliers=nu, certificate=y)


def _compute_residuals(result: EquilibriumResult) -> EquilibriumResiduals:
    qp = result.problem.qp
    inf = math.inf
    if result.verdict is Verdict.SLIP:
        proven = certified_bound(qp, result.certificate)
        return EquilibriumResiduals(joint_equilibrium=inf, nonnegativity=inf, objective=inf,
                                    stationarity=inf, complementarity=inf,
                                    certificate=qp.certificate_bound / proven if proven > 0
                                    else inf)
    if not result.is_feasible:
        return EquilibriumResiduals(joint_equilibrium=inf, nonnegativity=inf, objective=inf,
                                    stationarity=inf, complementarity=inf, certificate=inf)
    x, m, a = result.x, qp.objective_matrix, qp.equality_matrix
    recomputed = float(np.sum((m @ x) ** 2)) * result.actuation_scale**2
    gradient = m.T @ (m @ x)
    nu = result.multipliers
    if not np.all(np.isfinite(nu)):
        nu = _estimate_multipliers(gradient, a, x)
    reduced = gradient + a.T @ nu
    return EquilibriumResiduals(
        joint_equilibrium=float(np.max(np.abs(a @ x - qp.equality_rhs), initial=0.0)),
        nonnegativity=float(max(-x.min(initial=0.0), 0.0)),
        objective=abs(recomputed - result.objective) / result.actuation_scale**2,
        stationarity=float(max(-reduced.min(initial=0.0), 0.0)),
        complementarity=float(abs(x @ reduced)),
        certificate=inf,
    )


def _estimate_multipliers(gradient: FloatArray, a: FloatArray, x: FloatArray) -> FloatArray:
    """ν minimising |A_Sᵀν + ∇_S| on the support S of x (stationarity on the active set)."""
    support = x > 1e-12 * max(float(np.max(x, initial=0.0)), 1.0)
    if not support.any():
        return np.zeros(a.shape[0])
    nu, *_ = np.linalg.lstsq(a[:, support].T, -gradient[support], rcond=None)
    return np.asarray(nu, dtype=float)
