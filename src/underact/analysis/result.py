"""Results of the equilibrium analysis: a verdict, forces, and a self-check.

Verdict rules (DESIGN.md):

* ``slip``: the joint equilibrium cannot be met by any legal contact forces, *certified* by a
  verified Farkas vector (see :mod:`underact.solvers.base`);
* ``unbalanced``: feasible, residual object wrench norm above
  ``stable_wrench_rel × actuation_scale``;
* ``stable``: feasible, residual at or below it;
* ``indeterminate``: the solver did not answer (never turned into one of the above).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Any

import numpy as np

from underact.analysis.problem import EquilibriumProblem
from underact.mechanics.vec import cross
from underact.solvers.base import (
    QPSolution,
    SolverReport,
    SolverStatus,
    accepts_certificate,
    certificate_strength,
    certified_bound,
    equality_violation,
)
from underact.typed import FloatArray, IntArray

__all__ = ["EquilibriumResiduals", "EquilibriumResult", "Verdict", "build_result",
           "build_results"]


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
    """:func:`build_result` for many grasps, the per-contact algebra on stacked arrays."""
    checked = [_verified(p, s) for p, s in zip(problems, solutions, strict=True)]
    solutions = [solution for solution, _ in checked]
    xs = [s.x if s.report.status is SolverStatus.OPTIMAL else np.full(p.qp.num_variables, np.nan)
          for p, s in zip(problems, solutions, strict=True)]
    contacts = _ContactOutcome.of(problems, xs)
    starts, norms = contacts.contact_start.tolist(), contacts.wrench_norm.tolist()
    results = []
    for b, (problem, solution, x) in enumerate(zip(problems, solutions, xs, strict=True)):
        margin, bound = checked[b][1]
        verdict = _verdict(problem, solution, norms[b])
        results.append(_result(problem, solution, verdict, x, (margin, bound), contacts, b,
                               slice(starts[b], starts[b + 1]), norms[b]))
    return results


def _verdict(problem: EquilibriumProblem, solution: QPSolution, norm: float) -> Verdict:
    """The verdict of one verified solution.

    ``norm`` [N] is the residual wrench ``sqrt(|f|² + |τ/ρ|²)`` of the contact forces, i.e.
    ``|M x|·F`` of the scaled problem.
    """
    status = solution.report.status
    if status is SolverStatus.OPTIMAL:
        threshold = problem.tolerances.stable_wrench_rel * problem.actuation_scale
        return Verdict.STABLE if norm <= threshold else Verdict.UNBALANCED
    if status is SolverStatus.INFEASIBLE:
        return Verdict.SLIP
    return Verdict.INDETERMINATE


@dataclass(frozen=True, slots=True)
class _ContactOutcome:
    """Contact forces and residual wrenches of a batch (NaN for grasps without forces)."""

    forces: FloatArray  # (K, 3) [N], world
    normal: FloatArray  # (K,) [N]
    tangential: FloatArray  # (K, 3) [N], world
    torsion: FloatArray  # (K,) [N·m]
    residual_force: FloatArray  # (B, 3) [N], world
    residual_torque: FloatArray  # (B, 3) [N·m], world, about each object's centre
    wrench_norm: FloatArray  # (B,) [N], sqrt(|f|² + |τ/ρ|²)
    contact_start: IntArray  # (B + 1,)

    @classmethod
    def of(cls, problems: Sequence[EquilibriumProblem],
           xs: Sequence[FloatArray]) -> _ContactOutcome:
        counts = np.array([p.contact_points.shape[0] for p in problems])
        contact_start = np.concatenate(([0], np.cumsum(counts)))
        index = np.concatenate([p.contact_index + contact_start[b]
                                for b, p in enumerate(problems)])
        beta = np.concatenate([x[p.layout.beta] for p, x in zip(problems, xs, strict=True)])
        generators = np.concatenate([p.generators for p in problems])
        wrenches = np.add.reduceat(beta[:, None] * generators,
                                   np.searchsorted(index, np.arange(contact_start[-1])), axis=0)
        forces, moments = wrenches[:, :3], wrenches[:, 3:]
        normals = np.concatenate([p.contact_normals for p in problems])
        arms = (np.concatenate([p.contact_points for p in problems])
                - np.repeat(np.array([p.object_center for p in problems]), counts, axis=0))
        normal = np.einsum("ki,ki->k", forces, normals)
        torque = cross(arms, forces) + moments
        residual_force = np.add.reduceat(forces, contact_start[:-1], axis=0)
        residual_torque = np.add.reduceat(torque, contact_start[:-1], axis=0)
        rho = np.array([p.rho for p in problems])
        norm = np.sqrt(np.einsum("bi,bi->b", residual_force, residual_force)
                       + np.einsum("bi,bi->b", residual_torque, residual_torque) / rho**2)
        return cls(forces=forces, normal=normal, tangential=forces - normal[:, None] * normals,
                   torsion=np.einsum("ki,ki->k", moments, normals),
                   residual_force=residual_force, residual_torque=residual_torque,
                   wrench_norm=norm, contact_start=contact_start)


def _verified(problem: EquilibriumProblem,
              solution: QPSolution) -> tuple[QPSolution, tuple[float, float]]:
    """Downgrade a claim that does not survive an independent check to NUMERICAL_ERROR.

    Returns the (possibly downgraded) solution and, for a verified infeasibility, the Farkas
    margin and certified force bound (else zeros).
    """
    qp, report = problem.qp, solution.report
    reason = ""
    proof = (0.0, 0.0)
    if report.status is SolverStatus.OPTIMAL:
        x = solution.x
        if x.shape != (qp.num_variables,) or not math.isfinite(float(x.sum())):
            reason = "optimal claim without a finite solution vector"
        elif x.size and float(x.min()) < -qp.feasibility_tol:
            reason = "optimal claim with negative amplitudes"
        elif equality_violation(qp, x) > qp.feasibility_tol:
            reason = "optimal claim that violates joint equilibrium"
    elif report.status is SolverStatus.INFEASIBLE:
        proof = certificate_strength(qp, solution.certificate)
        if not accepts_certificate(qp, *proof):
            reason = "infeasible claim without a verified Farkas certificate"
            proof = (0.0, 0.0)
    if not reason:
        return solution, proof
    rejected = replace(report, status=SolverStatus.NUMERICAL_ERROR,
                       message=f"{reason} (backend said {report.status.value}). {report.message}"
                       .strip())
    return QPSolution.failed(qp, rejected), (0.0, 0.0)


def _result(problem: EquilibriumProblem, solution: QPSolution, verdict: Verdict,
            x: FloatArray, proof: tuple[float, float], contacts: _ContactOutcome, b: int,
            own: slice, wrench_norm: float) -> EquilibriumResult:
    layout = problem.layout
    margin, bound = proof
    actuators = problem.actuator_offset + x[layout.actuator] if problem.mode != "given" else \
        problem.actuator_offset.copy()
    limits = np.zeros(problem.num_joints) if not problem.limit_joint.size else np.bincount(
        problem.limit_joint, weights=problem.limit_sign * x[layout.limit],
        minlength=problem.num_joints).astype(float)
    residual_force = contacts.residual_force[b]
    residual_torque = contacts.residual_torque[b]
    return EquilibriumResult(
        grasp_id=problem.grasp_id, verdict=verdict, solver=solution.report,
        contact_bodies=problem.contact_bodies, contact_forces=contacts.forces[own],
        normal_forces=contacts.normal[own], tangential_forces=contacts.tangential[own],
        torsional_moments=contacts.torsion[own],
        actuator_names=problem.actuator_names, actuator_forces=actuators,
        tendon_names=problem.tendon_names, tendon_tensions=problem.tendon_ratio @ actuators,
        joint_names=problem.joint_names, limit_torques=limits,
        residual_force=residual_force, residual_torque=residual_torque,
        residual_norm=wrench_norm, actuation_scale=problem.actuation_scale,
        objective=wrench_norm**2, infeasibility_margin=margin, certified_force_bound=bound, x=x,
        multipliers=solution.multipliers, certificate=solution.certificate, problem=problem)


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
