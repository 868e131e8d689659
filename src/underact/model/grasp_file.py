"""The grasp file (``GRASPS.json``): versioned, validated on load, written atomically.

Format ``underact.grasps`` version 1 is documented in ``docs/grasp-file.md``. Every validation
error names the file, the grasp (index and id) and the field, e.g.
``grasps.json: grasps[2] (id 'g3').contacts[1].normal: must be a unit vector, got norm 0``.
"""

from __future__ import annotations

import difflib
import hashlib
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from underact.atomic import write_json_atomic
from underact.exceptions import GraspFileError, InputError, format_choices
from underact.model.grasp import Contact, ContactType, Grasp, GraspObject
from underact.model.pose import Pose

__all__ = ["FORMAT", "VERSION", "GraspSet", "grasp_to_dict", "load_grasps", "save_grasps",
           "sha256_file"]

FORMAT = "underact.grasps"
VERSION = 1
_T = TypeVar("_T")


@dataclass(frozen=True, slots=True, kw_only=True)
class GraspSet:
    """The contents of a grasp file.

    Attributes
    ----------
    grasps
        Grasps in file order.
    hand_path
        Path of the hand file (resolved against the grasp file's folder), or None if the file
        names none (then the caller supplies the hand).
    hand_sha256
        Recorded sha256 of the hand file, or None.
    metadata
        Free-form ``metadata`` object of the file (provenance, comments).
    """

    grasps: tuple[Grasp, ...]
    hand_path: Path | None = None
    hand_sha256: str | None = None
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.grasps)

    def __getitem__(self, index: int) -> Grasp:
        return self.grasps[index]


def sha256_file(path: str | Path) -> str:
    """Hex sha256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class _Where:
    """Builds field paths for error messages."""

    def __init__(self, source: str, prefix: str = "") -> None:
        self.source, self.prefix = source, prefix

    def at(self, part: str) -> _Where:
        joiner = "" if part.startswith("[") or not self.prefix else "."
        return _Where(self.source, f"{self.prefix}{joiner}{part}")

    def error(self, message: str) -> GraspFileError:
        return GraspFileError(f"{self.source}: {self.prefix}: {message}" if self.prefix
                              else f"{self.source}: {message}")


def _get(obj: Mapping[str, Any], key: str, where: _Where, kind: type | tuple[type, ...],
         default: Any = ...) -> Any:
    if key not in obj:
        if default is ...:
            raise where.error(f"missing required field {key!r}")
        return default
    value = obj[key]
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        raise where.at(key).error(f"must be {names}, got {type(value).__name__} {value!r}")
    return value


_FIELDS = {
    "document": {"format", "version", "hand", "contact_defaults", "grasps", "metadata"},
    "hand": {"path", "sha256"},
    "contact_defaults": {"body", "point", "normal", "mu", "type", "torsional_mu"},
    "grasp": {"id", "base_pose", "joints", "object", "contacts"},
    "object": {"name", "center_of_mass", "rho"},
    "base_pose": {"position", "quaternion"},
    "contact": {"body", "point", "normal", "mu", "type", "torsional_mu"},
}


def _check_fields(obj: Mapping[str, Any], kind: str, where: _Where) -> None:
    """Reject unknown fields (a misspelt optional field would otherwise be silently ignored)."""
    unknown = sorted(set(obj) - _FIELDS[kind])
    if unknown:
        hints = [difflib.get_close_matches(name, _FIELDS[kind], n=1) for name in unknown]
        suggestion = "".join(f"; did you mean {h[0]!r} for {u!r}?" for u, h in
                             zip(unknown, hints, strict=True) if h)
        raise where.error(f"unknown {kind} fields {unknown}; valid fields: "
                          f"{format_choices(_FIELDS[kind])}{suggestion}")


def _guarded(where: _Where, build: Callable[[], _T]) -> _T:
    """Re-raise model validation errors with the field path."""
    try:
        return build()
    except InputError as err:
        raise where.error(str(err)) from err


def _numbers(value: Any, n: int, where: _Where) -> list[float]:
    if (not isinstance(value, list) or len(value) != n
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        raise where.error(f"must be a list of {n} numbers, got {value!r}")
    return [float(v) for v in value]


def _parse_contact(raw: Any, where: _Where, defaults: Mapping[str, Any]) -> Contact:
    if not isinstance(raw, dict):
        raise where.error("must be an object")
    _check_fields(raw, "contact", where)
    merged = {**defaults, **raw}
    body = _get(merged, "body", where, str)
    point = _numbers(_get(merged, "point", where, list), 3, where.at("point"))
    normal = _numbers(_get(merged, "normal", where, list), 3, where.at("normal"))
    mu = float(_get(merged, "mu", where, (int, float)))
    kind = _get(merged, "type", where, str, "point")
    if kind not in {t.value for t in ContactType}:
        raise where.at("type").error(f"must be 'point' or 'soft', got {kind!r}")
    torsional = float(_get(merged, "torsional_mu", where, (int, float), 0.0))
    return _guarded(where, lambda: Contact(body=body, point=np.array(point),
                                           normal=np.array(normal), mu=mu,
                                           type=ContactType(kind), torsional_mu=torsional))


def _parse_grasp(raw: Any, where: _Where, defaults: Mapping[str, Any]) -> Grasp:
    if not isinstance(raw, dict):
        raise where.error("must be an object")
    grasp_id = _get(raw, "id", where, str)
    where = _Where(where.source, f"{where.prefix} (id {grasp_id!r})")
    _check_fields(raw, "grasp", where)
    joints = _get(raw, "joints", where, dict)
    for name, value in joints.items():
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise where.at("joints").at(name).error(f"must be a number, got {value!r}")
    obj = _get(raw, "object", where, dict)
    obj_where = where.at("object")
    _check_fields(obj, "object", obj_where)
    center = _numbers(_get(obj, "center_of_mass", obj_where, list), 3,
                      obj_where.at("center_of_mass"))
    rho = float(_get(obj, "rho", obj_where, (int, float)))
    name = _get(obj, "name", obj_where, str, "object")
    grasp_object = _guarded(obj_where, lambda: GraspObject(name=name,
                                                           center_of_mass=np.array(center),
                                                           rho=rho))
    pose_raw = _get(raw, "base_pose", where, dict, {})
    pose_where = where.at("base_pose")
    _check_fields(pose_raw, "base_pose", pose_where)
    position = _numbers(_get(pose_raw, "position", pose_where, list, [0.0, 0.0, 0.0]), 3,
                        pose_where.at("position"))
    quaternion = _numbers(_get(pose_raw, "quaternion", pose_where, list, [1.0, 0.0, 0.0, 0.0]),
                          4, pose_where.at("quaternion"))
    pose = _guarded(pose_where, lambda: Pose(np.array(position), np.array(quaternion)))
    contacts_raw = _get(raw, "contacts", where, list)
    if not contacts_raw:
        raise where.at("contacts").error("must list at least one contact")
    contacts = tuple(_parse_contact(c, where.at(f"contacts[{i}]"), defaults)
                     for i, c in enumerate(contacts_raw))
    return _guarded(where, lambda: Grasp(id=grasp_id, joint_values=joints, object=grasp_object,
                                         contacts=contacts, base_pose=pose))


def load_grasps(path: str | Path) -> GraspSet:
    """Read and validate a grasp file.

    Raises
    ------
    GraspFileError
        Missing file, invalid JSON, wrong format/version, or any invalid field.
    """
    path = Path(path)
    where = _Where(str(path))
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as err:
        raise where.error("grasp file not found") from err
    except (OSError, UnicodeDecodeError) as err:
        raise where.error(f"cannot read: {err}") from err
    except json.JSONDecodeError as err:
        raise where.error(f"invalid JSON at line {err.lineno} column {err.colno}: "
                          f"{err.msg}") from err
    if not isinstance(document, dict):
        raise where.error("top level must be a JSON object")
    if document.get("format") != FORMAT:
        raise where.at("format").error(f"must be {FORMAT!r}, got {document.get('format')!r}")
    version = document.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version != VERSION:
        raise where.at("version").error(f"this underact reads version {VERSION}, got "
                                        f"{document.get('version')!r}")
    _check_fields(document, "document", where)
    defaults = _get(document, "contact_defaults", where, dict, {})
    _check_fields(defaults, "contact_defaults", where.at("contact_defaults"))
    grasps_raw = _get(document, "grasps", where, list)
    grasps = tuple(_parse_grasp(g, where.at(f"grasps[{i}]"), defaults)
                   for i, g in enumerate(grasps_raw))
    _check_unique_ids(grasps, where)
    hand = _get(document, "hand", where, dict, {})
    _check_fields(hand, "hand", where.at("hand"))
    hand_path = _get(hand, "path", where.at("hand"), str, None)
    return GraspSet(
        grasps=grasps,
        hand_path=(path.parent / hand_path).resolve() if hand_path else None,
        hand_sha256=_get(hand, "sha256", where.at("hand"), str, None),
        metadata=_get(document, "metadata", where, dict, {}),
    )


def _check_unique_ids(grasps: Sequence[Grasp], where: _Where) -> None:
    seen: set[str] = set()
    for index, grasp in enumerate(grasps):
        if grasp.id in seen:
            raise where.at(f"grasps[{index}]").error(f"duplicate grasp id {grasp.id!r}")
        seen.add(grasp.id)


def grasp_to_dict(grasp: Grasp) -> dict[str, Any]:
    """JSON form of one grasp (the inverse of the loader)."""
    contacts = []
    for contact in grasp.contacts:
        item: dict[str, Any] = {"body": contact.body, "point": contact.point.tolist(),
                                "normal": contact.normal.tolist(), "mu": contact.mu}
        if contact.type is ContactType.SOFT:
            item["type"] = contact.type.value
            item["torsional_mu"] = contact.torsional_mu
        contacts.append(item)
    return {
        "id": grasp.id,
        "base_pose": grasp.base_pose.to_dict(),
        "joints": dict(grasp.joint_values),
        "object": {"name": grasp.object.name,
                   "center_of_mass": grasp.object.center_of_mass.tolist(),
                   "rho": grasp.object.rho},
        "contacts": contacts,
    }


def save_grasps(path: str | Path, grasps: Sequence[Grasp], *, hand_path: str | None = None,
                hand_sha256: str | None = None,
                metadata: Mapping[str, Any] | None = None) -> None:
    """Write a grasp file atomically (a crash leaves either the old file or the new one)."""
    document: dict[str, Any] = {"format": FORMAT, "version": VERSION}
    if hand_path is not None:
        document["hand"] = {"path": hand_path}
        if hand_sha256 is not None:
            document["hand"]["sha256"] = hand_sha256
    if metadata:
        document["metadata"] = dict(metadata)
    document["grasps"] = [grasp_to_dict(g) for g in grasps]
    write_json_atomic(path, document)
