"""Named numerical tolerances, in one frozen dataclass passed explicitly (never a global).

Every tolerance is relative to a physical scale stated next to it, so that the same defaults hold
for a 20 mm gripper pulling 1 N and for a 0.2 m hand pulling 100 N.
"""

from __future__ import annotations

from dataclasses import dataclass

from underact.exceptions import ProblemDefinitionError

__all__ = ["DEFAULT_TOLERANCES", "Tolerances"]


@dataclass(frozen=True, slots=True, kw_only=True)
class Tolerances:
    """Tolerances of the equilibrium analysis.

    Attributes
    ----------
    stable_wrench_rel
        A feasible grasp is ``stable`` when its residual object wrench norm
        ``sqrt(|f|² + |τ/ρ|²)`` [N] is at most ``stable_wrench_rel × actuation_scale`` [N],
        otherwise ``unbalanced``. The actuation scale is defined in
        :mod:`underact.analysis.problem` (sum of tendon forces plus spring torques over ρ;
        for ``TensionBounds``, the tensions the solution applies: :mod:`underact.analysis.result`).
    feasibility_rel
        Joint equilibrium holds when each row residual [N·m or N] is at most
        ``feasibility_rel × actuation_scale × ℓ_j`` with ℓ_j = ρ for hinges, 1 m for slides.
    certificate_force_ratio
        ``slip`` is certified only by a Farkas vector proving that no legal contact forces with
        total amplitude ``Σβ`` (plus reactions) below ``certificate_force_ratio × F`` [N] can meet
        joint equilibrium (see :mod:`underact.solvers.base`); F is the actuation scale.
    limit_contact
        A joint within this distance of a limit [rad for hinges, m for slides] rests on it and
        receives a one-sided reaction.
    penalty_weight
        Weight w of the equality rows in the dense NNLS backend ([M; w·A] x ≈ [0; w·b]).
        The weighted solution picks the support; a polish on that support then meets the
        equalities to rounding (see :mod:`underact.solvers.nnls_backend`).
    """

    stable_wrench_rel: float = 1e-6
    feasibility_rel: float = 1e-7
    certificate_force_ratio: float = 1e6
    limit_contact: float = 1e-6
    penalty_weight: float = 1e6

    def __post_init__(self) -> None:
        for name in ("stable_wrench_rel", "feasibility_rel", "certificate_force_ratio",
                     "penalty_weight"):
            value = getattr(self, name)
            if not (value > 0.0 and value < float("inf")):
                raise ProblemDefinitionError(
                    f"Tolerances.{name} must be finite and > 0, got {value}")
        if not (0.0 <= self.limit_contact < float("inf")):
            raise ProblemDefinitionError(
                f"Tolerances.limit_contact must be finite and >= 0, got {self.limit_contact}"
            )


DEFAULT_TOLERANCES = Tolerances()
