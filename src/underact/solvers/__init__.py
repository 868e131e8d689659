"""QP backends behind one protocol; loaded lazily by name.

============== ============================================ ==================================
name           method                                       role
============== ============================================ ==================================
``nnls``       weighted Lawson–Hanson NNLS + phase-1 proof  default (fast, see bench/)
``active-set`` exact two-phase active set (numba kernel)    optional, faster and exact;
               with ``nnls`` as fallback                    ``pip install 'underact[fast]'``
``piqp``       dense proximal interior point                exact small-QP solver
``clarabel``   conic interior point on the lifted form      reference / second opinion
============== ============================================ ==================================
"""

from __future__ import annotations

import importlib

from underact.exceptions import SolverNotAvailable, format_choices
from underact.solvers.base import (
    NonnegativeQP,
    QPBackend,
    QPSolution,
    SolverReport,
    SolverStatus,
    check_farkas_certificate,
)
from underact.tolerances import DEFAULT_TOLERANCES, Tolerances

__all__ = [
    "BACKENDS",
    "NonnegativeQP",
    "QPBackend",
    "QPSolution",
    "SolverReport",
    "SolverStatus",
    "available_backends",
    "check_farkas_certificate",
    "make_backend",
]

# name -> (module with the adapter, the third-party module it needs, pip requirement)
BACKENDS: dict[str, tuple[str, str, str]] = {
    "nnls": ("underact.solvers.nnls_backend", "scipy", "scipy"),
    "active-set": ("underact.solvers.active_set_backend", "numba", "underact[fast]"),
    "piqp": ("underact.solvers.piqp_backend", "piqp", "piqp"),
    "clarabel": ("underact.solvers.clarabel_backend", "clarabel", "clarabel"),
}


def available_backends() -> list[str]:
    """Names of the backends whose solver package imports."""
    found = []
    for name, (_, needed, _) in BACKENDS.items():
        try:
            importlib.import_module(needed)
        except ImportError:
            continue
        found.append(name)
    return found


def make_backend(name: str, *, tolerances: Tolerances = DEFAULT_TOLERANCES) -> QPBackend:
    """Instantiate a backend by name.

    Raises
    ------
    SolverNotAvailable
        Unknown name, or its solver package is not installed.
    """
    if name not in BACKENDS:
        raise SolverNotAvailable(
            f"unknown QP backend {name!r}; valid names: {format_choices(BACKENDS)}"
        )
    module_name, needed, requirement = BACKENDS[name]
    try:
        importlib.import_module(needed)
    except ImportError as err:
        raise SolverNotAvailable(
            f"QP backend {name!r} needs {needed!r} (pip install '{requirement}'); "
            f"installed backends: {format_choices(available_backends())}"
        ) from err
    module = importlib.import_module(module_name)
    if name == "nnls":
        backend: QPBackend = module.NNLSBackend(penalty_weight=tolerances.penalty_weight)
    elif name == "active-set":
        backend = module.ActiveSetBackend(penalty_weight=tolerances.penalty_weight)
    elif name == "piqp":
        backend = module.PIQPBackend()
    else:
        backend = module.ClarabelBackend()
    return backend
