"""QP backends behind one protocol; loaded lazily by name.

============== ============================================ ==================================
name           method                                       role
============== ============================================ ==================================
``auto``       ``active-set`` where numba imports, else ``nnls``  the default
``active-set`` exact two-phase active set (numba kernel)    fastest, exact (bench/); compiles
               with ``nnls`` as fallback                    once per install (~15 s, cached)
``nnls``       weighted Lawson–Hanson NNLS + exact polish   pure scipy; fallback of active-set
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
    "DEFAULT_BACKEND",
    "NonnegativeQP",
    "QPBackend",
    "QPSolution",
    "SolverReport",
    "SolverStatus",
    "available_backends",
    "check_farkas_certificate",
    "make_backend",
    "resolve_backend_name",
]

# name -> (module with the adapter, the third-party module it needs, pip requirement)
BACKENDS: dict[str, tuple[str, str, str]] = {
    "nnls": ("underact.solvers.nnls_backend", "scipy", "scipy"),
    "active-set": ("underact.solvers.active_set_backend", "numba", "numba"),
    "piqp": ("underact.solvers.piqp_backend", "piqp", "piqp"),
    "clarabel": ("underact.solvers.clarabel_backend", "clarabel", "clarabel"),
}


def available_backends() -> list[str]:
    """Names of the backends whose solver package imports."""
    return [name for name, (_, needed, _) in BACKENDS.items() if _imports(needed)]


def _imports(module: str) -> bool:
    try:
        importlib.import_module(module)
    except ImportError:
        return False
    return True


DEFAULT_BACKEND = "auto"


def resolve_backend_name(name: str) -> str:
    """``"auto"`` → ``"active-set"`` when numba imports, else ``"nnls"``; other names as given."""
    if name != "auto":
        return name
    # numba alone: an optional package that is not installed is looked for on disk every time
    return "active-set" if _imports(BACKENDS["active-set"][1]) else "nnls"


def make_backend(name: str, *, tolerances: Tolerances = DEFAULT_TOLERANCES) -> QPBackend:
    """Instantiate a backend by name (``"auto"`` picks the fastest installed exact backend).

    Raises
    ------
    SolverNotAvailable
        Unknown name, or its solver package is not installed.
    """
    name = resolve_backend_name(name)
    if name not in BACKENDS:
        raise SolverNotAvailable(
            f"unknown QP backend {name!r}; valid names: {format_choices([*BACKENDS, 'auto'])}"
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
