"""Approach files (``approaches.json``): which objects a sweep approaches, and how densely.

Approaches are generated deterministically (a face grid on each object's bounding box,
:func:`underact.design.sweep.approach_pool`), so the file names the inputs, not the poses::

    {
      "version": 1,
      "objects": [
        {"source": "glass"},
        {"source": "parts/bracket.stl", "unit": "mm", "mu": 0.6}
      ],
      "per_object": 400,
      "rolls": 2
    }

``source`` is a built-in object name or a mesh path (relative paths are relative to the file);
``unit`` (``m`` or ``mm``, default ``m``) and ``mu`` (default: the built-in's, or 0.5) are
optional; ``per_object`` (default 400) and ``rolls`` (default 2) too. Every sweep writes the file
it used into its run folder. Errors name the file and the field.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from underact.analysis.pools import MAX_APPROACHES_PER_OBJECT
from underact.design.sweep import MAX_ROLLS, ObjectSpec
from underact.exceptions import InputError
from underact.model.file_fields import Where, check_fields, get_field, read_text
from underact.model.objects import Unit, get_object

__all__ = ["VERSION", "ApproachFile", "approach_file_document", "load_approach_file"]

VERSION = 1


@dataclass(frozen=True, slots=True, kw_only=True)
class ApproachFile:
    """The contents of an approach file."""

    objects: tuple[ObjectSpec, ...]
    per_object: int
    rolls: int


def load_approach_file(path: str | Path) -> ApproachFile:
    """Read and validate an approach file (module docstring).

    Raises
    ------
    InputError
        Missing, unreadable or malformed file; a bad field (named); an unknown object.
    """
    path = Path(path)
    where = Where(str(path), kind=InputError)
    try:
        document = json.loads(read_text(path, "approach file"))
    except json.JSONDecodeError as err:
        raise InputError(f"{path}: invalid JSON: {err}") from err
    if not isinstance(document, dict):
        raise where.error("must be a JSON object")
    check_fields(document, {"version", "objects", "per_object", "rolls"}, "approach file", where)
    version = get_field(document, "version", where, int)
    if version != VERSION:
        raise where.at("version").error(f"unsupported version {version}; this underact reads "
                                        f"version {VERSION}")
    per_object = get_field(document, "per_object", where, int, 400)
    rolls = get_field(document, "rolls", where, int, 2)
    for name, value, most in (("per_object", per_object, MAX_APPROACHES_PER_OBJECT),
                              ("rolls", rolls, MAX_ROLLS)):
        if not 1 <= value <= most:
            raise where.at(name).error(f"must be 1 to {most}, got {value}")
    raw = get_field(document, "objects", where, list)
    if not raw:
        raise where.at("objects").error("list at least one object")
    objects = tuple(_object(item, where.at(f"objects[{i}]"), path.parent)
                    for i, item in enumerate(raw))
    return ApproachFile(objects=objects, per_object=per_object, rolls=rolls)


def _object(item: Any, where: Where, folder: Path) -> ObjectSpec:
    if not isinstance(item, dict):
        raise where.error("must be an object with a 'source'")
    check_fields(item, {"source", "unit", "mu"}, "object", where)
    source = get_field(item, "source", where, str)
    raw_unit = get_field(item, "unit", where, str, "m")
    if raw_unit not in ("m", "mm"):
        raise where.at("unit").error(f"must be 'm' or 'mm', got {raw_unit!r}")
    unit: Unit = "mm" if raw_unit == "mm" else "m"
    mu = get_field(item, "mu", where, (int, float), None)
    if mu is not None and not mu >= 0:
        raise where.at("mu").error(f"must be ≥ 0, got {mu}")
    candidate = folder / source
    resolved = (str(candidate.resolve()) if not Path(source).is_absolute() and candidate.exists()
                else source)
    try:
        obj = get_object(resolved, unit=unit, mu=None if mu is None else float(mu))
    except InputError as err:
        raise where.at("source").error(str(err)) from err
    return ObjectSpec.of(obj, resolved)


def approach_file_document(objects: tuple[ObjectSpec, ...], per_object: int,
                           rolls: int, *, folder: Path | None = None) -> dict[str, Any]:
    """The approach file of a sweep (what ``OUT/approaches.json`` holds).

    ``folder``: where the file will be written; mesh paths are written relative to it (as the
    format reads them), so that the run folder and its meshes can move together.
    """
    return {"version": VERSION,
            "objects": [{"source": _relative(o.source, folder), "unit": o.unit,
                         **({"mu": o.mu} if o.mu is not None else {})} for o in objects],
            "per_object": per_object, "rolls": rolls}


def _relative(source: str, folder: Path | None) -> str:
    path = Path(source)
    if folder is None or not path.is_file():
        return source
    try:
        return os.path.relpath(path.resolve(), folder.resolve())
    except ValueError:  # another drive (Windows): only the absolute path reaches it
        return str(path.resolve())
