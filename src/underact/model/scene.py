"""A hand and a fixed object composed into one MuJoCo model, and contact detection in it.

The object sits at the world origin in its own frame (object frame = world frame): pools record
everything in that frame. The hand's base body is posed freely by writing its ``body_pos`` /
``body_quat``; its joints keep the hand's qpos order (the object's free joint comes after them
and is never stepped — it only keeps MuJoCo from filtering out collisions between two static
bodies).

Collision filtering: hand geoms collide with object geoms only (``contype``/``conaffinity``), so
fingers may pass through each other but never through the object.

Contacts
--------
MuJoCo reports a contact for each hand–object geom pair closer than the detection margin
(:attr:`Scene.margin`, default 5 mm, set on the object geoms). :meth:`Scene.detect_contacts`
keeps those with signed distance ≤ ``touch_distance`` (default 0.5 mm; negative distance is
penetration), takes the point on the object surface ``p = p_mid + (d/2) n`` and the normal
``n`` **from the hand into the object** (MuJoCo's frame normal points from geom1 to geom2;
flipped when the object geom is geom1), and merges contacts of one hand body whose points are
within ``merge_distance`` (default 2 mm) into one (mean point, normalised mean normal).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from underact.exceptions import GeometryError, ModelError
from underact.model.grasp import Contact
from underact.model.hand import Hand
from underact.model.pose import Pose
from underact.typed import FloatArray, IntArray

if TYPE_CHECKING:
    from underact.model.collision import CollisionPart

__all__ = ["DEFAULT_MARGIN", "DEFAULT_MERGE_DISTANCE", "DEFAULT_TOUCH_DISTANCE",
           "DetectedContact", "Scene"]

DEFAULT_MARGIN = 0.005  # [m] MuJoCo detection margin on the object geoms
DEFAULT_TOUCH_DISTANCE = 0.0005  # [m] a hand body this close to the object touches it
DEFAULT_MERGE_DISTANCE = 0.002  # [m] contacts of one body closer than this are one contact
OBJECT_BODY = "underact_object"
_GEOM_TYPES = {"box": mujoco.mjtGeom.mjGEOM_BOX, "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
               "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
               "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
               "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID, "mesh": mujoco.mjtGeom.mjGEOM_MESH}


@dataclass(frozen=True, slots=True, kw_only=True)
class DetectedContact:
    """One hand–object contact found by MuJoCo.

    Attributes
    ----------
    body
        Hand body name.
    point
        (3,) float, [m], world (= object) frame: on the object surface.
    normal
        (3,) float, unit, world frame: from the hand into the object.
    distance
        [m], signed surface distance (negative: penetration).
    """

    body: str
    point: FloatArray
    normal: FloatArray
    distance: float

    def to_contact(self, mu: float) -> Contact:
        """A point contact with friction ``mu`` for the analysis."""
        return Contact(body=self.body, point=self.point, normal=self.normal, mu=mu)


class Scene:
    """The hand and one fixed object in one MuJoCo model.

    Not thread-safe (one ``MjData``); build one per worker.

    Parameters
    ----------
    hand
        The hand; its MJCF is re-read and extended, the ``Hand`` itself is not modified.
    parts
        The object's collision parts, object frame (:meth:`MeshObject.collision_parts`).
    object_name
        Label used in messages.
    margin
        [m] > 0, MuJoCo detection margin (see module docstring).
    """

    def __init__(self, hand: Hand, parts: Sequence[CollisionPart], *, object_name: str,
                 margin: float = DEFAULT_MARGIN) -> None:
        if not parts:
            raise GeometryError(f"object {object_name!r} has no collision parts")
        if not margin > 0:
            raise GeometryError(f"detection margin must be > 0 m, got {margin!r}")
        self.hand = hand
        self.object_name = object_name
        self.margin = float(margin)
        spec = hand.make_spec()
        _add_object(spec, parts, object_name)
        try:
            self.model = spec.compile()
        except ValueError as err:
            raise GeometryError(f"object {object_name!r}: MuJoCo rejected its collision "
                                f"parts: {err}") from err
        self.data = mujoco.MjData(self.model)
        self._nv = len(hand.joint_names)
        self._base_id = int(mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY,
                                              hand.base_body))
        object_id = int(mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY))
        self.object_geoms = np.asarray(self.model.geom_bodyid) == object_id
        self._configure_collisions()  # object_geoms: (ngeom,) bool, the object's geoms
        self._body_of_geom: IntArray = np.asarray(self.model.geom_bodyid, dtype=np.intp)
        self.body_names = tuple(mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, b) or ""
                                for b in range(self.model.nbody))
        self._object_qpos = self.data.qpos[self._nv:self._nv + 7].copy()

    def _configure_collisions(self) -> None:
        model = self.model
        model.geom_contype[:] = np.where(self.object_geoms, 0, 1)
        model.geom_conaffinity[:] = np.where(self.object_geoms, 1, 0)
        model.geom_margin[:] = np.where(self.object_geoms, self.margin, 0.0)
        model.geom_gap[:] = 0.0

    # ------------------------------------------------------------------ posing
    def place(self, base_pose: Pose, joint_values: FloatArray) -> None:
        """Pose the hand and run kinematics and collision detection."""
        model, data = self.model, self.data
        model.body_pos[self._base_id] = base_pose.position
        model.body_quat[self._base_id] = base_pose.quaternion
        data.qpos[:self._nv] = joint_values
        data.qpos[self._nv:self._nv + 7] = self._object_qpos
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)

    def body_distances(self) -> FloatArray:
        """(nbody,) float, [m]: each body's smallest contact distance (inf: none within margin).

        Reflects the last :meth:`place`. Index with MuJoCo body ids of the scene (the hand's
        bodies keep their names; see :attr:`body_names`).
        """
        distances = np.full(self.model.nbody, np.inf)
        count = self.data.ncon
        if count:
            geoms = np.asarray(self.data.contact.geom[:count])
            hand_geom = np.where(self.object_geoms[geoms[:, 0]], geoms[:, 1], geoms[:, 0])
            np.minimum.at(distances, self._body_of_geom[hand_geom],
                          np.asarray(self.data.contact.dist[:count]))
        return distances

    def detect_contacts(self, *, touch_distance: float = DEFAULT_TOUCH_DISTANCE,
                        merge_distance: float = DEFAULT_MERGE_DISTANCE
                        ) -> list[DetectedContact]:
        """Hand–object contacts of the last :meth:`place` (module docstring), merged."""
        count = self.data.ncon
        if not count:
            return []
        contact = self.data.contact
        geoms = np.asarray(contact.geom[:count])
        dist = np.asarray(contact.dist[:count], dtype=float)
        normals = np.asarray(contact.frame[:count, :3], dtype=float).copy()
        object_first = self.object_geoms[geoms[:, 0]]
        normals[object_first] *= -1.0
        hand_geom = np.where(object_first, geoms[:, 1], geoms[:, 0])
        points = np.asarray(contact.pos[:count], dtype=float) + 0.5 * dist[:, None] * normals
        keep = dist <= touch_distance
        bodies = self._body_of_geom[hand_geom]
        return _merge(bodies[keep], points[keep], normals[keep], dist[keep], merge_distance,
                      self.body_names)


def _add_object(spec: mujoco.MjSpec, parts: Sequence[CollisionPart], name: str) -> None:
    if spec.body(OBJECT_BODY) is not None:
        raise ModelError(f"the hand already has a body named {OBJECT_BODY!r}")
    body = spec.worldbody.add_body()
    body.name = OBJECT_BODY
    body.add_freejoint()
    for index, part in enumerate(parts):
        geom = body.add_geom()
        geom.type = _GEOM_TYPES[part.kind]
        geom.pos = np.asarray(part.position, dtype=float)
        geom.quat = np.asarray(part.quaternion, dtype=float)
        geom.mass = 1.0  # irrelevant (never simulated) but keeps MuJoCo's inertia checks quiet
        if part.kind == "mesh":
            if part.vertices is None or part.faces is None:
                raise GeometryError(f"object {name!r}: mesh part {index} has no vertices/faces")
            mesh = spec.add_mesh()
            mesh.name = f"underact_object_part{index}"
            mesh.uservert = np.asarray(part.vertices, dtype=float).ravel()
            mesh.userface = np.asarray(part.faces, dtype=np.int32).ravel()
            geom.meshname = mesh.name
        else:
            size = np.zeros(3)
            size[:len(part.size)] = part.size
            geom.size = size


def _merge(bodies: IntArray, points: FloatArray, normals: FloatArray, dist: FloatArray,
           merge_distance: float, names: Sequence[str]) -> list[DetectedContact]:
    """Greedy merge of same-body contacts closer than ``merge_distance`` (in MuJoCo's order)."""
    clusters: list[list[int]] = []
    for i in range(bodies.size):
        for cluster in clusters:
            first = cluster[0]
            if (bodies[first] == bodies[i]
                    and np.linalg.norm(points[first] - points[i]) <= merge_distance):
                cluster.append(i)
                break
        else:
            clusters.append([i])
    merged = []
    for cluster in clusters:
        normal = normals[cluster].sum(axis=0)
        merged.append(DetectedContact(body=names[bodies[cluster[0]]],
                                      point=points[cluster].mean(axis=0),
                                      normal=normal / np.linalg.norm(normal),
                                      distance=float(dist[cluster].min())))
    return merged
