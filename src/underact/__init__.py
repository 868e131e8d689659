"""underact: quasistatic analysis and design optimisation of compliant underactuated hands.

Implements and extends Ciocarlie & Allen, "A constrained optimization framework for compliant
underactuated grasping". Start with :func:`analyze_grasp`::

    import underact
    hand, grasps = underact.load_demo()
    result = underact.analyze_grasp(hand, grasps[0], actuation=underact.GivenTension({"hand": 20}))
    print(result.verdict, result.normal_forces, result.residual_force)
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from underact.analysis import (
    EquilibriumProblem,
    EquilibriumResiduals,
    EquilibriumResult,
    GivenTension,
    TensionBounds,
    TotalTension,
    Verdict,
    analyze_grasp,
    analyze_grasps,
    build_equilibrium_problem,
    solve_equilibrium_problem,
)
from underact.exceptions import (
    GeometryError,
    GraspFileError,
    InputError,
    MissingDependency,
    ModelError,
    ProblemDefinitionError,
    SolverError,
    SolverNotAvailable,
    UnderactError,
)
from underact.model import (
    Contact,
    ContactType,
    Grasp,
    GraspObject,
    GraspSet,
    Hand,
    Pose,
    load_grasps,
    save_grasps,
)
from underact.solvers import SolverReport, SolverStatus, available_backends
from underact.tolerances import Tolerances
from underact.warnings import UnderactWarning

try:
    __version__ = version("underact")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"


def load_demo() -> tuple[Hand, list[Grasp]]:
    """The built-in planar two-finger gripper and its example grasps (see ``model/demo.py``)."""
    from underact.model.demo import demo_grasps, demo_hand_xml

    return Hand.from_xml_string(demo_hand_xml(), source="<built-in planar_gripper>"), \
        demo_grasps()


__all__ = [
    "Contact",
    "ContactType",
    "EquilibriumProblem",
    "EquilibriumResiduals",
    "EquilibriumResult",
    "GeometryError",
    "GivenTension",
    "Grasp",
    "GraspFileError",
    "GraspObject",
    "GraspSet",
    "Hand",
    "InputError",
    "MissingDependency",
    "ModelError",
    "Pose",
    "ProblemDefinitionError",
    "SolverError",
    "SolverNotAvailable",
    "SolverReport",
    "SolverStatus",
    "TensionBounds",
    "Tolerances",
    "TotalTension",
    "UnderactError",
    "UnderactWarning",
    "Verdict",
    "__version__",
    "analyze_grasp",
    "analyze_grasps",
    "available_backends",
    "build_equilibrium_problem",
    "load_demo",
    "load_grasps",
    "save_grasps",
    "solve_equilibrium_problem",
]
