"""Move the open hand in along an approach until it touches, then close it fully actuated.

*Fully actuated closing* (the paper's design-independent pools, "assuming each joint could be
controlled independently"): all joints close together in steps of ``joint_step`` towards their
closing limits; a joint stops when its own link, or any link distal to it, touches the object, or
when it reaches its limit. Links distal to a touching link keep closing. A step that would make a
moving link penetrate is bisected until the first touch lies within ``[0, touch_distance]``, so no
link ever sinks into the object (the guarantee is MuJoCo's distance, exact for primitives and
convex parts).

The approach moves the palm along the approach line by *conservative advancement*: MuJoCo's
smallest hand–object distance D bounds how far a pure translation can go before touching, so each
move is ``D − touch/2`` (or the detection margin when nothing is within it), but at least
``min_approach_move`` (1 mm) so that a link sliding past the object at a small gap does not
creep; a move that ends closer than touch/2 is bisected back. The approach stops with the first
touch *settled* at a gap of touch/2 (± 5 %), not anywhere within the touch distance, so where it
stops does not depend on the moves that led there. Parts thinner than
1 mm could be tunnelled through; none of the built-ins has one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from underact.exceptions import InputError
from underact.model.annotations import HandAnnotations
from underact.model.pose import Pose
from underact.model.scene import DEFAULT_TOUCH_DISTANCE, DetectedContact, Scene
from underact.typed import BoolArray, FloatArray

__all__ = ["ClosingSettings", "ClosedGrasp", "approach_until_contact", "close_fully_actuated",
           "ancestor_joints", "hand_reach"]


@dataclass(frozen=True, slots=True, kw_only=True)
class ClosingSettings:
    """Step sizes and tolerances of the approach and the closing.

    Attributes
    ----------
    joint_step
        [rad | m] > 0, joint increment per closing step.
    touch_distance
        [m] > 0, a link this close to the object touches it.
    bisection_iterations
        Halvings allowed to locate a touch within a step.
    max_approach_moves
        Conservative-advancement moves before the approach gives up.
    min_approach_move
        [m] > 0, smallest approach move: a link sliding along the object at a small gap would
        otherwise creep; a move that overshoots into the object is bisected back.
    """

    joint_step: float = 0.02
    touch_distance: float = DEFAULT_TOUCH_DISTANCE
    bisection_iterations: int = 40
    max_approach_moves: int = 2000
    min_approach_move: float = 0.001

    def __post_init__(self) -> None:
        for name in ("joint_step", "touch_distance", "min_approach_move"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"closing setting {name} must be > 0, got {value!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class ClosedGrasp:
    """The hand closed on the object.

    Attributes
    ----------
    base_pose
        Palm pose at first touch.
    joint_values
        (nv,) float, [rad | m]: the closed posture.
    contacts
        Detected, merged hand–object contacts at the closed posture.
    """

    base_pose: Pose
    joint_values: FloatArray
    contacts: tuple[DetectedContact, ...]


def hand_reach(scene: Scene, annotations: HandAnnotations) -> float:
    """[m]: radius about the palm origin that holds the hand open and fully closed."""
    reach = 0.0
    ranges = np.asarray(scene.hand.mj_model.jnt_range, dtype=float)
    closed = np.where(annotations.closing_sign > 0, ranges[:, 1], ranges[:, 0])
    hand_geoms = ~scene.object_geoms
    for posture in (annotations.open_posture, closed):
        scene.place(Pose.identity(), posture)
        centres = np.asarray(scene.data.geom_xpos)[hand_geoms]
        radii = np.asarray(scene.model.geom_rbound)[hand_geoms]
        reach = max(reach, float(np.max(np.linalg.norm(centres, axis=1) + radii)))
    return reach


def approach_until_contact(scene: Scene, start: Pose, direction: FloatArray,
                           posture: FloatArray, *, max_travel: float,
                           settings: ClosingSettings) -> Pose | None:
    """Translate the palm from ``start`` along ``direction`` until a link touches.

    Returns the touching pose, or None when the hand travels ``max_travel`` [m] without touching
    or already touches at ``start``.
    """
    touch = settings.touch_distance
    settle, band = 0.5 * touch, 0.05 * touch
    safe, travelled = 0.0, 0.0  # safe: the last travel known to be free of penetration
    for _ in range(settings.max_approach_moves):
        gap = _translated_gap(scene, start, direction, travelled, posture)
        if travelled == 0.0 and gap <= touch:
            return None  # touching (or inside) before moving
        if abs(gap - settle) <= band:
            return _translated(start, direction, travelled)
        if gap < settle:
            return _bisect_travel(scene, start, direction, posture, safe, travelled, settings)
        safe = travelled
        move = scene.margin if not np.isfinite(gap) else gap - settle
        travelled += max(move, settings.min_approach_move)
        if travelled > max_travel:
            return None
    return None


def _translated(start: Pose, direction: FloatArray, travel: float) -> Pose:
    return Pose(start.position + travel * direction, start.quaternion)


def _translated_gap(scene: Scene, start: Pose, direction: FloatArray, travel: float,
                    posture: FloatArray) -> float:
    scene.place(_translated(start, direction, travel), posture)
    return float(np.min(scene.body_distances()))


def _bisect_travel(scene: Scene, start: Pose, direction: FloatArray, posture: FloatArray,
                   low: float, high: float, settings: ClosingSettings) -> Pose:
    """The travel in (low, high) where the first touch settles at touch/2 (± 5 %)."""
    settle, band = 0.5 * settings.touch_distance, 0.05 * settings.touch_distance
    for _ in range(settings.bisection_iterations):
        middle = 0.5 * (low + high)
        gap = _translated_gap(scene, start, direction, middle, posture)
        if abs(gap - settle) <= band:
            return _translated(start, direction, middle)
        if gap < settle:
            high = middle
        else:
            low = middle
    return _translated(start, direction, low)  # grazing: the last pose without penetration


def close_fully_actuated(scene: Scene, base_pose: Pose, annotations: HandAnnotations, *,
                         settings: ClosingSettings) -> ClosedGrasp:
    """Close every joint independently (module docstring) from the open posture."""
    model = scene.hand.mj_model
    ranges = np.asarray(model.jnt_range, dtype=float)
    sign = annotations.closing_sign
    limit = np.where(sign > 0, ranges[:, 1], ranges[:, 0])
    ancestors = ancestor_joints(scene)
    q = annotations.open_posture.copy()
    active = sign * (limit - q) > 1e-12
    scene.place(base_pose, q)
    active &= ~ancestors[scene.body_distances() <= settings.touch_distance].any(axis=0)
    while active.any():
        target = np.where(active, q + settings.joint_step * sign, q)
        target = np.where(sign > 0, np.minimum(target, limit), np.maximum(target, limit))
        moving: BoolArray = np.asarray(ancestors[:, active].any(axis=1))
        q, grazing = _advance(scene, base_pose, q, target, moving, settings)
        touching = (scene.body_distances() <= settings.touch_distance) | grazing
        active &= sign * (limit - q) > 1e-12
        active &= ~ancestors[touching & moving].any(axis=0)
    scene.place(base_pose, q)
    contacts = scene.detect_contacts(touch_distance=settings.touch_distance * 1.5)
    return ClosedGrasp(base_pose=base_pose, joint_values=q, contacts=tuple(contacts))


def _advance(scene: Scene, pose: Pose, q: FloatArray, target: FloatArray, moving: BoolArray,
             settings: ClosingSettings) -> tuple[FloatArray, BoolArray]:
    """Largest step towards ``target`` without penetration; leaves the scene placed there.

    Returns the reached posture and (nbody,) the bodies to treat as touching although farther
    than ``touch_distance`` (a grazing touch the halvings could not resolve).
    """
    none = np.zeros(scene.model.nbody, dtype=bool)
    scene.place(pose, target)
    if float(np.min(scene.body_distances()[moving], initial=np.inf)) >= 0.0:
        return target, none
    low, high = 0.0, 1.0
    for _ in range(settings.bisection_iterations):
        mid = 0.5 * (low + high)
        scene.place(pose, q + mid * (target - q))
        gap = float(np.min(scene.body_distances()[moving], initial=np.inf))
        if gap < 0.0:
            high = mid
        elif gap <= settings.touch_distance:
            return q + mid * (target - q), none
        else:
            low = mid
    # no touch resolved within the halvings (a grazing contact): stop just before penetration
    scene.place(pose, q + high * (target - q))
    grazing = scene.body_distances() < 0.0
    scene.place(pose, q + low * (target - q))
    return q + low * (target - q), grazing


def ancestor_joints(scene: Scene) -> BoolArray:
    """(nbody, nv) bool: joint j moves body b (j sits on b or on a body proximal to it)."""
    model = scene.model
    nv = len(scene.hand.joint_names)
    table = np.zeros((model.nbody, nv), dtype=bool)
    joint_body = np.asarray(model.jnt_bodyid)[:nv]
    parent = np.asarray(model.body_parentid)
    for body in range(1, model.nbody):
        b = body
        while b > 0:
            table[body, joint_body == b] = True
            b = int(parent[b])
    return table
