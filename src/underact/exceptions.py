"""The exception hierarchy of underact: one root, children by cause.

Physical outcomes (a grasp that slips, an unbalanced grasp) are never exceptions: they are
verdicts on a result object. Exceptions mean that the question could not be asked (bad input) or
could not be answered (a solver failure, a missing dependency).
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "GeometryError",
    "GraspFileError",
    "InputError",
    "MissingDependency",
    "ModelError",
    "ProblemDefinitionError",
    "SolverError",
    "SolverNotAvailable",
    "UnderactError",
]


class UnderactError(Exception):
    """Root of every error raised on purpose by underact."""


class InputError(UnderactError, ValueError):
    """Something the user gave us is malformed or inconsistent."""


class ModelError(InputError):
    """A hand model is malformed, or a name does not exist in it (the message lists valid names)."""


class GeometryError(InputError):
    """Geometry is unusable: non-finite points, zero-length normals, degenerate meshes."""


class ProblemDefinitionError(InputError):
    """An analysis or design problem is ill-posed: wrong shapes, signs or inconsistent bounds."""


class GraspFileError(InputError):
    """A grasp file failed validation; the message names the file, the grasp id and the field."""


class SolverNotAvailable(UnderactError):
    """The requested solver backend is unknown or not installed."""


class SolverError(UnderactError):
    """A solver backend crashed or returned something unusable; the original error is chained."""


class MissingDependency(UnderactError, ImportError):
    """An optional dependency is missing; the message names the pip extra that provides it."""


def format_choices(names: Iterable[str], *, limit: int = 40) -> str:
    """Render a list of valid names for an error message, e.g. ``'a', 'b', 'c'``."""
    listed = sorted(names)
    shown = ", ".join(repr(n) for n in listed[:limit])
    if len(listed) > limit:
        shown += f", ... ({len(listed) - limit} more)"
    return shown or "(none)"
