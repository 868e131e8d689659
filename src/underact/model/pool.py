"""What a pool adds to a grasp file (format ``underact.grasps`` version 2, ``docs/pool-file.md``).

* ``objects``: the objects the grasps were made on, by name: where the mesh came from (a built-in
  name or a path, its sha256 and unit), its pose in the world, centre of mass, ρ and default μ;
* per grasp, ``quality`` (force closure and Ferrari–Canny ε, ``docs/quality.md``), ``approach``
  (how the grasp was found) and ``transpose_of`` (the grasp it mirrors);
* ``provenance``: the command, underact version, seed and generation parameters.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from underact.model.file_fields import Where, check_fields, get_field, guarded, numbers
from underact.model.grasp import GraspObject
from underact.model.pose import Pose, fields_equal
from underact.typed import FloatArray

__all__ = ["GraspRecord", "ObjectRef", "QualityRecord"]

OBJECT_FIELDS = frozenset({"source", "sha256", "unit", "pose", "center_of_mass", "rho", "mu",
                           "size_mm"})
RECORD_FIELDS = frozenset({"quality", "approach", "transpose_of"})
QUALITY_FIELDS = frozenset({"force_closure", "epsilon_l1", "epsilon_linf"})
_POSE_FIELDS = frozenset({"position", "quaternion"})


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class ObjectRef:
    """An object a pool's grasps were made on.

    Attributes
    ----------
    name
        Key in the pool's ``objects`` table; grasps refer to it by ``object.name``.
    source
        ``builtin:NAME`` or the absolute path of the mesh file.
    sha256
        Digest of the mesh file, or of the built-in's generated mesh.
    unit
        ``"m"`` or ``"mm"``: the unit the mesh file was read in.
    pose
        Object frame in the world.
    center_of_mass
        (3,) float, [m], world.
    rho
        [m] > 0, characteristic length.
    mu
        Default friction coefficient of the object.
    size_mm
        (3,) float, [mm], bounding-box extents (documentation).
    """

    name: str
    source: str
    sha256: str
    unit: str
    pose: Pose
    center_of_mass: FloatArray
    rho: float
    mu: float
    size_mm: FloatArray = field(default_factory=lambda: np.zeros(3))

    __eq__ = fields_equal
    __hash__ = None  # type: ignore[assignment]

    def grasp_object(self) -> GraspObject:
        """The analysis view (reference point and ρ) of this object."""
        return GraspObject(name=self.name, center_of_mass=self.center_of_mass, rho=self.rho)

    def to_dict(self) -> dict[str, Any]:
        """JSON form (without the name, which is the table key)."""
        return {"source": self.source, "sha256": self.sha256, "unit": self.unit,
                "pose": self.pose.to_dict(), "center_of_mass": self.center_of_mass.tolist(),
                "rho": self.rho, "mu": self.mu, "size_mm": self.size_mm.tolist()}

    @classmethod
    def from_dict(cls, name: str, raw: Any, where: Where) -> ObjectRef:
        """Parse one ``objects`` entry (errors name the field)."""
        if not isinstance(raw, dict):
            raise where.error("must be an object")
        check_fields(raw, OBJECT_FIELDS, "object reference", where)
        unit = get_field(raw, "unit", where, str)
        if unit not in ("m", "mm"):
            raise where.at("unit").error(f"must be 'm' or 'mm', got {unit!r}")
        rho = float(get_field(raw, "rho", where, (int, float)))
        mu = float(get_field(raw, "mu", where, (int, float)))
        if not (math.isfinite(rho) and rho > 0):
            raise where.at("rho").error(f"must be > 0 m, got {rho!r}")
        if not (math.isfinite(mu) and mu >= 0):
            raise where.at("mu").error(f"must be ≥ 0, got {mu!r}")
        pose_where = where.at("pose")
        pose_raw = get_field(raw, "pose", where, dict)
        check_fields(pose_raw, _POSE_FIELDS, "pose", pose_where)
        position = numbers(get_field(pose_raw, "position", pose_where, list), 3,
                           pose_where.at("position"))
        quaternion = numbers(get_field(pose_raw, "quaternion", pose_where, list), 4,
                             pose_where.at("quaternion"))
        pose = guarded(pose_where, lambda: Pose(np.array(position), np.array(quaternion)))
        center = numbers(get_field(raw, "center_of_mass", where, list), 3,
                         where.at("center_of_mass"))
        size = numbers(get_field(raw, "size_mm", where, list, [0.0, 0.0, 0.0]), 3,
                       where.at("size_mm"))
        return cls(name=name, source=get_field(raw, "source", where, str),
                   sha256=get_field(raw, "sha256", where, str), unit=unit, pose=pose,
                   center_of_mass=np.array(center), rho=rho, mu=mu, size_mm=np.array(size))


@dataclass(frozen=True, slots=True, kw_only=True)
class QualityRecord:
    """Stored grasp quality (``docs/quality.md``).

    Attributes
    ----------
    force_closure
        The contacts' wrench space contains the origin in its interior.
    epsilon_l1, epsilon_linf
        Ferrari–Canny ε, sum-of-normal-forces and max-normal-force bounded (0 without closure);
        ``epsilon_linf`` is None (JSON null) when it was not computed.
    """

    force_closure: bool
    epsilon_l1: float
    epsilon_linf: float | None

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {"force_closure": self.force_closure, "epsilon_l1": self.epsilon_l1,
                "epsilon_linf": self.epsilon_linf}

    @classmethod
    def from_dict(cls, raw: Any, where: Where) -> QualityRecord:
        """Parse a ``quality`` object."""
        if not isinstance(raw, dict):
            raise where.error("must be an object")
        check_fields(raw, QUALITY_FIELDS, "quality", where)
        closure = get_field(raw, "force_closure", where, bool)
        values: list[float | None] = []
        for key in ("epsilon_l1", "epsilon_linf"):
            if key == "epsilon_linf" and raw.get(key, 0.0) is None:
                values.append(None)
                continue
            value = float(get_field(raw, key, where, (int, float)))
            if not (math.isfinite(value) and value >= 0):
                raise where.at(key).error(f"must be a finite number ≥ 0, got {value!r}")
            values.append(value)
        return cls(force_closure=closure, epsilon_l1=float(values[0] or 0.0),
                   epsilon_linf=values[1])


@dataclass(frozen=True, slots=True, kw_only=True)
class GraspRecord:
    """Pool bookkeeping of one grasp.

    Attributes
    ----------
    quality
        Its grasp quality, or None if not computed.
    approach
        Plain-JSON provenance of the approach that produced it (face, grid point, roll, …).
    transpose_of
        Id of the grasp this one is the transpose of, or None.
    """

    quality: QualityRecord | None = None
    approach: Mapping[str, Any] | None = None
    transpose_of: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """The fields it adds to the grasp's JSON object."""
        out: dict[str, Any] = {}
        if self.quality is not None:
            out["quality"] = self.quality.to_dict()
        if self.approach is not None:
            out["approach"] = dict(self.approach)
        if self.transpose_of is not None:
            out["transpose_of"] = self.transpose_of
        return out

    @classmethod
    def from_grasp_dict(cls, raw: Mapping[str, Any], where: Where) -> GraspRecord | None:
        """The record fields of a grasp's JSON object (None if it has none)."""
        if not RECORD_FIELDS & set(raw):
            return None
        quality_raw = raw.get("quality")
        return cls(quality=None if quality_raw is None else
                   QualityRecord.from_dict(quality_raw, where.at("quality")),
                   approach=get_field(raw, "approach", where, dict, None),
                   transpose_of=get_field(raw, "transpose_of", where, str, None))
