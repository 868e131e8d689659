"""The grasp file (``GRASPS.json``): versioned, validated on load, written atomically.

Format ``underact.grasps`` version 1 is documented in ``docs/grasp-file.md``. Every validation
error names the file, the grasp (index and id) and the field, e.g.
``grasps.json: grasps[2] (id 'g3').contacts[1].normal: must be a unit vector, got norm 0``.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from underact.atomic import write_json_atomic
from underact.model.file_fields import Where, check_fields, get_field, guarded, numbers
from underact.model.grasp import Contact, ContactType, Grasp, GraspObject
from underact.model.pool import RECORD_FIELDS, GraspRecord, ObjectRef
from underact.model.pose import Pose

__all__ = ["FORMAT", "READABLE_VERSIONS", "VERSION", "GraspSet", "grasp_to_dict", "load_grasps",
           "save_grasp_set", "save_grasps", "sha256_file"]

FORMAT = "underact.grasps"
VERSION = 2  # the newest version this module writes (version 1 files carry no pool fields)
READABLE_VERSIONS = (1, 2)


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
        Free-form ``metadata`` object of the file (comments).
    objects
        Pool files (version 2): the objects by name (:class:`ObjectRef`).
    records
        Pool files: per grasp id, its quality, approach and transpose origin.
    provenance
        Pool files: command, underact version, seed and parameters that made the pool.
    """

    grasps: tuple[Grasp, ...]
    hand_path: Path | None = None
    hand_sha256: str | None = None
    metadata: Mapping[str, Any] = field(default_factory=dict)
    objects: Mapping[str, ObjectRef] = field(default_factory=dict)
    records: Mapping[str, GraspRecord] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.grasps)

    def __getitem__(self, index: int) -> Grasp:
        return self.grasps[index]


def sha256_file(path: str | Path) -> str:
    """Hex sha256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


_FIELDS = {
    "document": {"format", "version", "hand", "contact_defaults", "grasps", "metadata"},
    "hand": {"path", "sha256"},
    "contact_defaults": {"body", "point", "normal", "mu", "type", "torsional_mu"},
    "grasp": {"id", "base_pose", "joints", "object", "contacts"},
    "pool document": {"objects", "provenance"},
    "object": {"name", "center_of_mass", "rho"},
    "base_pose": {"position", "quaternion"},
    "contact": {"body", "point", "normal", "mu", "type", "torsional_mu"},
}


def _check(obj: Mapping[str, Any], kind: str, where: Where) -> None:
    check_fields(obj, _FIELDS[kind], kind, where)


def _parse_contact(raw: Any, where: Where, defaults: Mapping[str, Any]) -> Contact:
    if not isinstance(raw, dict):
        raise where.error("must be an object")
    _check(raw, "contact", where)
    merged = {**defaults, **raw}
    body = get_field(merged, "body", where, str)
    point = numbers(get_field(merged, "point", where, list), 3, where.at("point"))
    normal = numbers(get_field(merged, "normal", where, list), 3, where.at("normal"))
    mu = float(get_field(merged, "mu", where, (int, float)))
    kind = get_field(merged, "type", where, str, "point")
    if kind not in {t.value for t in ContactType}:
        raise where.at("type").error(f"must be 'point' or 'soft', got {kind!r}")
    if kind == ContactType.SOFT.value and "torsional_mu" not in merged:
        raise where.at("torsional_mu").error("a soft contact needs it: [m] ≥ 0, its torsional "
                                             "friction (docs/grasp-file.md)")
    torsional = float(get_field(merged, "torsional_mu", where, (int, float), 0.0))
    return guarded(where, lambda: Contact(body=body, point=np.array(point),
                                           normal=np.array(normal), mu=mu,
                                           type=ContactType(kind), torsional_mu=torsional))


def _parse_grasp(raw: Any, where: Where, defaults: Mapping[str, Any],
                 version: int) -> tuple[Grasp, GraspRecord | None]:
    if not isinstance(raw, dict):
        raise where.error("must be an object")
    grasp_id = get_field(raw, "id", where, str)
    if not grasp_id.strip():
        raise where.at("id").error("must name the grasp, got an empty id")
    where = Where(where.source, f"{where.prefix} (id {grasp_id!r})")
    allowed = _FIELDS["grasp"] | (RECORD_FIELDS if version >= 2 else set())
    check_fields(raw, allowed, "grasp", where)
    joints = get_field(raw, "joints", where, dict)
    for name, value in joints.items():
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise where.at("joints").at(name).error(f"must be a number, got {value!r}")
    obj = get_field(raw, "object", where, dict)
    obj_where = where.at("object")
    _check(obj, "object", obj_where)
    center = numbers(get_field(obj, "center_of_mass", obj_where, list), 3,
                      obj_where.at("center_of_mass"))
    rho = float(get_field(obj, "rho", obj_where, (int, float)))
    name = get_field(obj, "name", obj_where, str, "object")
    grasp_object = guarded(obj_where, lambda: GraspObject(name=name,
                                                           center_of_mass=np.array(center),
                                                           rho=rho))
    pose_raw = get_field(raw, "base_pose", where, dict, {})
    pose_where = where.at("base_pose")
    _check(pose_raw, "base_pose", pose_where)
    position = numbers(get_field(pose_raw, "position", pose_where, list, [0.0, 0.0, 0.0]), 3,
                        pose_where.at("position"))
    quaternion = numbers(get_field(pose_raw, "quaternion", pose_where, list, [1.0, 0.0, 0.0, 0.0]),
                          4, pose_where.at("quaternion"))
    pose = guarded(pose_where, lambda: Pose(np.array(position), np.array(quaternion)))
    contacts_raw = get_field(raw, "contacts", where, list)
    if not contacts_raw:
        raise where.at("contacts").error("must list at least one contact")
    contacts = tuple(_parse_contact(c, where.at(f"contacts[{i}]"), defaults)
                     for i, c in enumerate(contacts_raw))
    grasp = guarded(where, lambda: Grasp(id=grasp_id, joint_values=joints, object=grasp_object,
                                         contacts=contacts, base_pose=pose))
    return grasp, GraspRecord.from_grasp_dict(raw, where)


class _DuplicateKey(ValueError):
    """A JSON object with one key twice (``json`` would silently keep the last)."""


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    document: dict[str, Any] = {}
    for key, value in pairs:
        if key in document:
            raise _DuplicateKey(key)
        document[key] = value
    return document


def load_grasps(path: str | Path) -> GraspSet:
    """Read and validate a grasp file.

    Raises
    ------
    GraspFileError
        Missing file, invalid JSON, wrong format/version, or any invalid field.
    """
    path = Path(path)
    where = Where(str(path))
    try:
        document = json.loads(path.read_text(encoding="utf-8"), object_pairs_hook=_unique_keys)
    except FileNotFoundError as err:
        raise where.error("grasp file not found") from err
    except _DuplicateKey as err:
        raise where.error(f"the key {err.args[0]!r} appears twice in one object (JSON keeps "
                          "only the last; remove one)") from err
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
    if (not isinstance(version, int) or isinstance(version, bool)
            or version not in READABLE_VERSIONS):
        raise where.at("version").error(
            f"this underact reads versions {list(READABLE_VERSIONS)}, got {version!r}")
    allowed = _FIELDS["document"] | (_FIELDS["pool document"] if version >= 2 else set())
    check_fields(document, allowed, "document", where)
    defaults = get_field(document, "contact_defaults", where, dict, {})
    _check(defaults, "contact_defaults", where.at("contact_defaults"))
    objects = _parse_objects(get_field(document, "objects", where, dict, {}),
                             where.at("objects"))
    grasps_raw = get_field(document, "grasps", where, list)
    parsed = [_parse_grasp(g, where.at(f"grasps[{i}]"), defaults, version)
              for i, g in enumerate(grasps_raw)]
    grasps = tuple(grasp for grasp, _ in parsed)
    _check_unique_ids(grasps, where)
    _check_object_names(grasps, objects, where)
    _check_transposes(parsed, where)
    hand = get_field(document, "hand", where, dict, {})
    _check(hand, "hand", where.at("hand"))
    hand_path = get_field(hand, "path", where.at("hand"), str, None)
    return GraspSet(
        grasps=grasps,
        hand_path=(path.parent / hand_path).resolve() if hand_path else None,
        hand_sha256=get_field(hand, "sha256", where.at("hand"), str, None),
        metadata=get_field(document, "metadata", where, dict, {}),
        objects=objects,
        records={g.id: r for g, r in parsed if r is not None},
        provenance=get_field(document, "provenance", where, dict, {}),
    )


def _parse_objects(raw: Mapping[str, Any], where: Where) -> dict[str, ObjectRef]:
    return {name: ObjectRef.from_dict(name, entry, where.at(name)) for name, entry in raw.items()}


def _check_transposes(parsed: Sequence[tuple[Grasp, GraspRecord | None]], where: Where) -> None:
    """A grasp's ``transpose_of`` must name another grasp of the file."""
    ids = {grasp.id for grasp, _ in parsed}
    for index, (grasp, record) in enumerate(parsed):
        original = None if record is None else record.transpose_of
        if original is not None and (original not in ids or original == grasp.id):
            raise where.at(f"grasps[{index}] (id {grasp.id!r}).transpose_of").error(
                f"names {original!r}, which is not another grasp of this file")


def _check_object_names(grasps: Sequence[Grasp], objects: Mapping[str, ObjectRef],
                        where: Where) -> None:
    if not objects:
        return
    for index, grasp in enumerate(grasps):
        if grasp.object.name not in objects:
            raise where.at(f"grasps[{index}] (id {grasp.id!r}).object.name").error(
                f"object {grasp.object.name!r} is not in the file's objects table "
                f"({', '.join(sorted(objects))})")


def _check_unique_ids(grasps: Sequence[Grasp], where: Where) -> None:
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
                metadata: Mapping[str, Any] | None = None,
                objects: Mapping[str, ObjectRef] | None = None,
                records: Mapping[str, GraspRecord] | None = None,
                provenance: Mapping[str, Any] | None = None) -> None:
    """Write a grasp file atomically (a crash leaves either the old file or the new one).

    Version 2 (a pool) when any of ``objects``, ``records`` or ``provenance`` is given, else
    version 1.
    """
    pool = bool(objects or records or provenance)
    document: dict[str, Any] = {"format": FORMAT, "version": 2 if pool else 1}
    if hand_path is not None:
        document["hand"] = {"path": hand_path}
        if hand_sha256 is not None:
            document["hand"]["sha256"] = hand_sha256
    if metadata:
        document["metadata"] = dict(metadata)
    if provenance:
        document["provenance"] = dict(provenance)
    if objects:
        document["objects"] = {name: ref.to_dict() for name, ref in objects.items()}
    records = records or {}
    document["grasps"] = [
        {**grasp_to_dict(g), **(records[g.id].to_dict() if g.id in records else {})}
        for g in grasps]
    write_json_atomic(path, document)


def save_grasp_set(path: str | Path, grasp_set: GraspSet, *, hand_path: str | None = None) -> None:
    """Write a :class:`GraspSet` (hand path given relative to the new file's folder)."""
    save_grasps(path, grasp_set.grasps, hand_path=hand_path, hand_sha256=grasp_set.hand_sha256,
                metadata=grasp_set.metadata, objects=grasp_set.objects,
                records=grasp_set.records, provenance=grasp_set.provenance)
