"""Grasp analysis: the quasistatic equilibrium problem, its solution and verdicts."""

from underact.analysis.actuation import ActuationMode, GivenTension, TensionBounds, TotalTension
from underact.analysis.equilibrium import (
    analyze_grasp,
    analyze_grasps,
    solve_equilibrium_problem,
)
from underact.analysis.problem import (
    EquilibriumProblem,
    assemble_equilibrium_problem,
    build_equilibrium_problem,
    build_equilibrium_problems,
)
from underact.analysis.result import EquilibriumResiduals, EquilibriumResult, Verdict

__all__ = [
    "ActuationMode",
    "EquilibriumProblem",
    "EquilibriumResiduals",
    "EquilibriumResult",
    "GivenTension",
    "TensionBounds",
    "TotalTension",
    "Verdict",
    "analyze_grasp",
    "analyze_grasps",
    "assemble_equilibrium_problem",
    "build_equilibrium_problem",
    "build_equilibrium_problems",
    "solve_equilibrium_problem",
]
