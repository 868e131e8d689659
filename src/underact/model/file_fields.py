"""Field-by-field JSON validation shared by the grasp and pool files.

Every error names the file and the field path, e.g.
``pool.json: grasps[2] (id 'g3').contacts[1].normal: must be a list of 3 numbers``.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping, Set
from pathlib import Path
from typing import Any, TypeVar

from underact.exceptions import GraspFileError, InputError, format_choices

__all__ = ["Where", "check_fields", "get_field", "guarded", "numbers", "read_text"]

_T = TypeVar("_T")


class Where:
    """Builds field paths for error messages."""

    def __init__(self, source: str, prefix: str = "", *,
                 kind: type[InputError] = GraspFileError) -> None:
        self.source, self.prefix, self.kind = source, prefix, kind

    def at(self, part: str) -> Where:
        """The path of a sub-field (``part`` is a name or ``[index]``)."""
        joiner = "" if part.startswith("[") or not self.prefix else "."
        return Where(self.source, f"{self.prefix}{joiner}{part}", kind=self.kind)

    def error(self, message: str) -> InputError:
        """The error for this field (a :class:`GraspFileError` unless told otherwise)."""
        return self.kind(f"{self.source}: {self.prefix}: {message}" if self.prefix
                         else f"{self.source}: {message}")


def get_field(obj: Mapping[str, Any], key: str, where: Where, kind: type | tuple[type, ...],
              default: Any = ...) -> Any:
    """``obj[key]`` checked to be of ``kind``; ``default`` when absent (required if not given)."""
    if key not in obj:
        if default is ...:
            raise where.error(f"missing required field {key!r}")
        return default
    value = obj[key]
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        raise where.at(key).error(f"must be {names}, got {type(value).__name__} {value!r}")
    return value


def check_fields(obj: Mapping[str, Any], allowed: Set[str], kind: str, where: Where) -> None:
    """Reject unknown fields (a misspelt optional field would otherwise be silently ignored)."""
    unknown = sorted(set(obj) - allowed)
    if unknown:
        hints = [difflib.get_close_matches(name, allowed, n=1) for name in unknown]
        suggestion = "".join(f"; did you mean {h[0]!r} for {u!r}?" for u, h in
                             zip(unknown, hints, strict=True) if h)
        raise where.error(f"unknown {kind} fields {unknown}; valid fields: "
                          f"{format_choices(allowed)}{suggestion}")


def guarded(where: Where, build: Callable[[], _T]) -> _T:
    """Re-raise model validation errors with the field path."""
    try:
        return build()
    except InputError as err:
        raise where.error(str(err)) from err


def numbers(value: Any, n: int, where: Where) -> list[float]:
    """A JSON list of exactly ``n`` numbers (booleans rejected) as floats."""
    if (not isinstance(value, list) or len(value) != n
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        raise where.error(f"must be a list of {n} numbers, got {value!r}")
    return [float(v) for v in value]




def read_text(path: Path, what: str) -> str:
    """The UTF-8 text of ``path``; missing or unreadable → InputError naming it and ``what``."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise InputError(f"{path}: {what} not found") from err
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"{path}: cannot read: {err}") from err
