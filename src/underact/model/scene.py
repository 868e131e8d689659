"""A hand and a fixed object composed into one MuJoCo model, and contact detection in it.

The object sits at the world origin in its own frame (object frame = world frame): pools record
everything in that frame. The hand's base body is posed freely by writing its ``body_pos`` /
``body_quat``; its joints keep the hand's qpos order (the object's free joint comes after them
and is never stepped — it only keeps MuJoCo from filtering out collisions between two static
bodies).

Collision filtering: hand geoms collide with object geoms only (``contype``/``conaffinity``), so
fingers may pass through each other but never through the object.

Distances: :meth:`Scene.body_distances` measures every hand-geom × object-part pair whose
bounding volumes come within the horizon with ``mj_geomDistance`` (exact, signed), in a compiled
loop (:mod:`underact.model._native_distance`; a Python loop where that is unavailable, and as
the tests' reference). MuJoCo's own contact list is not used for gaps: with multi-point convex
contacts (``multiccd``) on, the extra manifold points of a mesh pair overestimate the gap by up
to the detection margin (measured on random poses of the SDM hand on CoACD meshes: up to 0.7 mm
at a 5 mm margin, 14 mm at 40 mm), and with or without it MuJoCo leaves about a third of the
separated capsule–mesh pairs within the margin unreported (e.g. 8.6 mm from a part with a 40 mm
margin, confirmed by sampling the surfaces) — "nothing reported" does not mean "farther than the
margin", and a conservative-advancement step of the margin could tunnel through a thin part.

Contacts
--------
MuJoCo reports a contact for each hand–object geom pair closer than the detection margin
(:attr:`Scene.margin`, default 5 mm, set on the object geoms). :meth:`Scene.detect_contacts`
keeps the pairs whose exact signed distance is ≤ ``touch_distance`` (default 0.5 mm; negative
distance is penetration) and, of their manifold points, those within ``touch_distance`` of the
pair's nearest point and (for sphere, capsule, box and cylinder hand geoms, exactly) within
``2 touch_distance`` of the hand geom: MuJoCo reports a patch point wherever the pair is within
the margin, so a link tilted on a face would otherwise push on the object from millimetres
away. Each point is taken on the object surface, ``p = p_mid + (d/2) n``, with the normal ``n``
**from the hand into the object**: for a separated pair the exact direction between its nearest
points (where a link edge or corner meets an object face that is the face's normal, which
MuJoCo's box–box manifold can get wrong by the link's tilt), else MuJoCo's frame normal (from
geom1 to geom2; flipped when the object geom is geom1). Contacts of one hand body whose points
are within ``merge_distance`` (default 2 mm) merge into one (mean point, normalised mean
normal).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from underact.exceptions import GeometryError, ModelError
from underact.model._native_distance import (
    complete,
    contact_points,
    merge_clusters,
    native_distances,
    pair_bounds,
    touching,
)
from underact.model.grasp import NORMAL_UNIT_TOL, Contact
from underact.model.hand import Hand
from underact.model.pose import Pose
from underact.typed import BoolArray, FloatArray, IntArray

if TYPE_CHECKING:
    from underact.model.collision import CollisionPart

__all__ = ["DEFAULT_MARGIN", "DEFAULT_MERGE_DISTANCE", "DEFAULT_TOUCH_DISTANCE",
           "DetectedContact", "Scene"]

DEFAULT_MARGIN = 0.005  # [m] MuJoCo detection margin on the object geoms
DEFAULT_TOUCH_DISTANCE = 0.0005  # [m] a hand body this close to the object touches it
DEFAULT_MERGE_DISTANCE = 0.002  # [m] contacts of one body closer than this are one contact
OBJECT_BODY = "underact_object"
_MERGE_COSINE = 0.5  # contacts merge only when their normals are within 60° of each other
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
        if self.point.flags.writeable or self.normal.flags.writeable:  # made by hand: check
            return Contact(body=self.body, point=self.point, normal=self.normal, mu=mu)
        return Contact.from_checked(self.body, self.point, self.normal, mu)  # by _merge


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

    Attributes
    ----------
    native
        True (default): distances from the compiled loop where available; False: the Python
        loop (same MuJoCo calls, same numbers, slower).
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
        self.native = True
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
        collides = np.asarray(self.model.geom_contype) | np.asarray(self.model.geom_conaffinity)
        self._hand_geoms: IntArray = np.flatnonzero(~self.object_geoms & (collides > 0))
        self._part_geoms: IntArray = np.flatnonzero(self.object_geoms)
        self._radii: FloatArray = np.asarray(self.model.geom_rbound, dtype=float)
        capsule = np.asarray(self.model.geom_type) == int(mujoco.mjtGeom.mjGEOM_CAPSULE)
        size = np.asarray(self.model.geom_size, dtype=float)
        # a capsule is its axis segment (half length) swept by its radius; others their sphere
        self._half_lengths: FloatArray = np.where(capsule, size[:, 1], 0.0)
        self._reach: FloatArray = np.where(capsule, size[:, 0], self._radii)
        self._aabb: FloatArray = np.ascontiguousarray(self.model.geom_aabb, dtype=float)
        self._fromto = np.zeros(6)

    def _configure_collisions(self) -> None:
        model = self.model
        self._distance_flags = int(model.opt.disableflags) | int(
            mujoco.mjtDisableBit.mjDSBL_MULTICCD)
        self._manifold_flags = int(model.opt.disableflags) & ~int(
            mujoco.mjtDisableBit.mjDSBL_MULTICCD)
        model.opt.disableflags = self._distance_flags
        model.geom_contype[:] = np.where(self.object_geoms, 0, 1)
        model.geom_conaffinity[:] = np.where(self.object_geoms, 1, 0)
        model.geom_margin[:] = np.where(self.object_geoms, self.margin, 0.0)
        model.geom_gap[:] = 0.0

    # ------------------------------------------------------------------ posing
    def pose_base(self, base_pose: Pose) -> None:
        """Write the palm pose and the object's fixed pose (kinematics not run)."""
        self.model.body_pos[self._base_id] = base_pose.position
        self.model.body_quat[self._base_id] = base_pose.quaternion
        self.data.qpos[self._nv:self._nv + 7] = self._object_qpos

    def place(self, base_pose: Pose, joint_values: FloatArray) -> None:
        """Pose the hand and run kinematics (distances and contacts are measured on demand)."""
        self.pose_base(base_pose)
        self.data.qpos[:self._nv] = joint_values
        mujoco.mj_kinematics(self.model, self.data)

    def body_distances(self, bodies: BoolArray | None = None,
                       horizon: FloatArray | float | None = None) -> FloatArray:
        """(nbody,) float, [m]: each body's distance to the object, or a lower bound of it.

        For the hand bodies in ``bodies`` ((nbody,) bool; default all): exact
        (``mj_geomDistance`` of every hand geom × part pair whose bounding volumes come closer
        than the limit) below the limit ``min(horizon, margin)`` (``horizon`` (nbody,) or scalar
        [m], default the margin), and beyond it a lower bound ≥ the limit (never more than the
        true distance). Bodies not asked for, and bodies without geoms, are inf. Reflects the
        last :meth:`place`. Index with MuJoCo body ids of the scene (the hand's bodies keep
        their names; see :attr:`body_names`).
        """
        distances = np.full(self.model.nbody, np.inf)
        hand = self._hand_geoms
        if bodies is not None:
            hand = hand[bodies[self._body_of_geom[hand]]]
        if not hand.size:
            return distances
        limit = np.minimum(np.broadcast_to(self.margin if horizon is None else horizon,
                                           distances.shape), self.margin)
        native = native_distances() if self.native else None
        if native is None:
            self._complete(distances, hand, limit)
        else:
            complete(native.geom_distance, self.model._address, self.data._address,
                     self.data.geom_xpos, self.data.geom_xmat, self._aabb, hand,
                     self._part_geoms, self._body_of_geom, self._half_lengths, self._reach,
                     self._radii, np.ascontiguousarray(limit), distances)
        return distances

    def _lower_bounds(self, hand: IntArray, cutoff: FloatArray) -> FloatArray:
        """(H, P) [m]: lower bounds of the hand-geom × part distances (:func:`pair_bounds`).

        Tightened by the oriented boxes where below ``cutoff`` (H,) [m].
        """
        bounds: FloatArray = pair_bounds(self.data.geom_xpos, self.data.geom_xmat, self._aabb,
                                         hand, self._part_geoms, self._half_lengths,
                                         self._reach, self._radii, cutoff)
        return bounds

    def _touching_pairs(self, touch_distance: float
                        ) -> tuple[IntArray, FloatArray, FloatArray]:
        """The hand geom × part pairs within ``touch_distance`` [m], in (hand, part) order.

        Returns the pairs (K, 2) (hand geom, part geom), their exact gaps (K,) [m] and nearest
        points (K, 6) (hand, then object; world frame).
        """
        hand, parts = self._hand_geoms, self._part_geoms
        size = hand.size * parts.size
        pairs, gaps, fromto = np.zeros((size, 2), np.intp), np.zeros(size), np.zeros((size, 6))
        native = native_distances() if self.native else None
        if native is not None:
            count = touching(native.geom_distance, self.model._address, self.data._address,
                             self.data.geom_xpos, self.data.geom_xmat, self._aabb, hand, parts,
                             self._half_lengths, self._reach, self._radii,
                             float(touch_distance), pairs, gaps, fromto)
            return pairs[:count], gaps[:count], fromto[:count]
        rows, cols = np.nonzero(self._lower_bounds(hand, np.full(hand.size, touch_distance
                                                                 + 1e-12)) <= touch_distance)
        count = 0
        for g, p in zip(hand[rows].tolist(), parts[cols].tolist(), strict=True):
            gap = mujoco.mj_geomDistance(self.model, self.data, g, p, 2.0 * touch_distance + 1e-3,
                                         fromto[count])
            if gap <= touch_distance:
                pairs[count], gaps[count] = (g, p), gap
                count += 1
        return pairs[:count], gaps[:count], fromto[:count]

    def _complete(self, distances: FloatArray, hand: IntArray, limit: FloatArray) -> None:
        """The Python loop of :meth:`body_distances` (fallback and reference of the native one)."""
        data = self.data
        parts = self._part_geoms
        bodies = self._body_of_geom
        bound = self._lower_bounds(hand, np.ascontiguousarray(limit[bodies[hand]]))
        near = bound < limit[bodies[hand]][:, None]
        # beyond the limit the sphere bound itself is the lower bound of the body's distance
        floor = np.full(self.model.nbody, np.inf)
        np.minimum.at(floor, bodies[hand], np.where(near, np.inf, bound).min(axis=1))
        rows, cols = np.nonzero(near)
        order = np.argsort(bound[rows, cols], kind="stable")  # nearest bounds first
        for g, p, lower in zip(hand[rows[order]].tolist(), parts[cols[order]].tolist(),
                               bound[rows, cols][order].tolist(), strict=True):
            body = bodies[g]
            if lower >= distances[body]:
                continue  # cannot lower this body's distance
            reach = float(limit[body])
            gap = mujoco.mj_geomDistance(self.model, data, g, p, reach, self._fromto)
            if gap < reach:
                distances[body] = min(distances[body], gap)
            else:
                floor[body] = min(floor[body], reach)
        asked = np.unique(bodies[hand])
        distances[asked] = np.minimum(distances[asked], floor[asked])

    def detect_contacts(self, *, touch_distance: float = DEFAULT_TOUCH_DISTANCE,
                        merge_distance: float = DEFAULT_MERGE_DISTANCE
                        ) -> list[DetectedContact]:
        """Hand–object contacts of the last :meth:`place` (module docstring), merged.

        Which hand geom × part pairs touch is decided by their exact distance
        (``mj_geomDistance``, ≤ ``touch_distance``). Their contact points are MuJoCo's multi-point
        manifold (``multiccd`` on, so a flat face on a flat face gives the corners of its patch;
        :meth:`place` leaves it off because those points' distances overestimate the gap), or,
        for a touching pair MuJoCo gives no point for, the pair's nearest point on the object.
        """
        pairs, gaps, fromto = self._touching_pairs(touch_distance)
        if not gaps.size:
            return []
        model, data = self.model, self.data
        model.opt.disableflags = self._manifold_flags
        try:
            mujoco.mj_collision(model, data)
        finally:
            model.opt.disableflags = self._distance_flags
        count = data.ncon
        contact = data.contact
        bodies, points, normals, point_gaps = contact_points(
            np.asarray(contact.geom[:count], dtype=np.intp).reshape(count, 2),
            np.asarray(contact.dist[:count], dtype=float),
            np.asarray(contact.frame[:count], dtype=float).reshape(count, 9),
            np.asarray(contact.pos[:count], dtype=float).reshape(count, 3),
            self.object_geoms, self._body_of_geom, pairs, gaps, fromto, float(touch_distance),
            model.geom_type.astype(np.intp), model.geom_size, data.geom_xpos,
            data.geom_xmat)
        if not bodies.size:
            return []
        return _merge(bodies, points, normals, point_gaps, merge_distance, self.body_names)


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
    """Greedy merge of same-body contacts closer than ``merge_distance`` (in MuJoCo's order).

    Only contacts whose normals are within 60° of the cluster's first are merged: a link touching
    both sides of a thin wall, or two faces at a crease, keeps one contact per side.
    """
    first, centre, normal, closest, bad = merge_clusters(
        bodies, points, normals, dist, float(merge_distance), _MERGE_COSINE, NORMAL_UNIT_TOL)
    if bad >= 0:
        raise GeometryError(f"contact detection gave a non-finite point or normal on "
                            f"{names[bodies[first[bad]]]!r} (degenerate geometry?)")
    centre.setflags(write=False)  # rows are handed out as read-only, checked arrays
    normal.setflags(write=False)
    return [DetectedContact(body=names[bodies[f]], point=c, normal=n, distance=d)
            for f, c, n, d in zip(first.tolist(), centre, normal, closest.tolist(), strict=True)]
