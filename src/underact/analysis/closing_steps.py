"""The stepping machinery of the underactuated closing (see :mod:`underact.analysis.closing`).

Conservative advancement on the force ramp s: a point of body b moves at most
``Σ_j |dθ_j/ds| L_bj`` per unit s, with ``L_bj`` a lever bound of body b about joint j
(:func:`lever_bounds`), so a step that moves every body by less than its gap to the object cannot
penetrate; touches are settled at half the touch distance by bisection.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from underact.analysis.autograsp import ancestor_joints
from underact.model.pose import Pose
from underact.model.scene import DetectedContact, Scene
from underact.typed import BoolArray, FloatArray

if TYPE_CHECKING:
    from underact.analysis.closing import TendonClosingSettings, TendonMechanism

__all__ = ["ClosingSnapshot", "Closer", "State", "lever_bounds"]


@dataclass(frozen=True, slots=True, kw_only=True)
class ClosingSnapshot:
    """The hand at one instant of the closing: a contact event, or the end.

    Attributes
    ----------
    ramp
        s in [0, 1]: the fraction of the closing force reached.
    forces
        (n_actuator,) [N], actuator forces at that instant.
    joint_values
        (nv,) [rad | m].
    touched
        Hand bodies that touched at this instant (empty at the end unless a touch happened
        exactly there).
    contacts
        All hand–object contacts at that posture.
    """

    ramp: float
    forces: FloatArray
    joint_values: FloatArray
    touched: tuple[str, ...]
    contacts: tuple[DetectedContact, ...]


@dataclass(slots=True)
class State:
    """Where a closing is: force fraction ``ramp``, posture ``q`` (nv,), ``blocked`` joints."""

    ramp: float
    q: FloatArray
    blocked: BoolArray


class Closer:
    """The stepping machinery of :func:`close_underactuated` for one closing.

    Steps use conservative advancement: a point of body b moves at most
    ``Σ_j |dθ_j/ds| L_bj`` per unit s, with ``L_bj`` a lever bound of body b about joint j
    (:func:`lever_bounds`), so a step that moves every body by less than its gap to the object
    (the detection margin when MuJoCo reports nothing closer) cannot penetrate. Steps move at
    least ``min_move`` [m]; one that then penetrates is bisected back to the touch.
    """

    def __init__(self, scene: Scene, base_pose: Pose, mechanism: TendonMechanism,
                 forces: FloatArray, settings: TendonClosingSettings) -> None:
        self.scene, self.pose, self.mechanism = scene, base_pose, mechanism
        self.forces, self.settings = forces, settings
        self.ancestors, self.levers, self.hand_bodies = _scene_tables(scene)
        self.distances = np.full(scene.model.nbody, np.inf)  # (nbody,) at the placed posture
        self.queries = 0
        self.settle_gap = 0.5 * settings.touch_distance  # [m] where touches are placed
        self.settle_tolerance = 0.05 * settings.touch_distance
        self.check_horizon = 2.0 * settings.touch_distance  # [m] enough to place a touch
        self.low, self.high = mechanism.ranges[:, 0].copy(), mechanism.ranges[:, 1].copy()
        # constant moment arms: the balance is θ = clamp(θ_rest + s Δ), Δ = K⁻¹ τ(a_max)
        self.deflection: FloatArray | None = (
            mechanism.torques(mechanism.rest, forces) / mechanism.stiffness
            if mechanism.constant_arms else None)

    def place(self, q: FloatArray, bodies: BoolArray | None = None,
              horizon: FloatArray | float | None = None) -> FloatArray:
        """Place at q; distances of ``bodies`` (default: all) up to ``horizon`` (Scene)."""
        self.scene.place(self.pose, q)
        self.queries += 1
        self.distances = self.scene.body_distances(bodies, horizon)
        return self.distances

    def snapshot(self, state: State, touched: BoolArray) -> ClosingSnapshot:
        """Place the state (its distances then guide the next step) and record it."""
        self.place(state.q)
        return self.record(state.ramp, state.q, touched)

    def record(self, ramp: float, q: FloatArray, touched: BoolArray) -> ClosingSnapshot:
        """The hand at force fraction ``ramp`` and posture q (nv,), with its contacts."""
        scene = self.scene
        scene.place(self.pose, q)
        contacts = scene.detect_contacts(touch_distance=1.5 * self.settings.touch_distance)
        return ClosingSnapshot(ramp=ramp, forces=ramp * self.forces, joint_values=q.copy(),
                               touched=tuple(scene.body_names[b] for b in np.flatnonzero(touched)),
                               contacts=tuple(contacts))

    def posture(self, ramp: float, state: State) -> FloatArray:
        """(nv,): the free joints at their balance at force fraction ``ramp``."""
        if self.deflection is not None:
            free = np.minimum(np.maximum(self.mechanism.rest + ramp * self.deflection, self.low),
                              self.high)
            moved: FloatArray = np.where(state.blocked, state.q, free)
            return moved
        return self.mechanism.balance(ramp * self.forces, state.q, ~state.blocked,
                                      settings=self.settings)

    def block(self, state: State, touched: BoolArray) -> None:
        """Stop the joints that move the touched bodies."""
        state.blocked |= self.ancestors[touched].any(axis=0)

    def touching(self, moving: BoolArray | None = None) -> BoolArray:
        """(nbody,) hand bodies within touch distance at the placed posture (moving only)."""
        near: BoolArray = (self.distances <= self.settings.touch_distance) & self.hand_bodies
        return near if moving is None else near & moving

    def step(self, state: State) -> BoolArray:
        """Advance s by one step (or to a touch); returns the bodies that touched."""
        none = np.zeros(self.scene.model.nbody, dtype=bool)
        rate = self._rates(state)
        if not rate.any():
            state.ramp = 1.0  # nothing can move any more: the force rises with the posture fixed
            return none
        moving: BoolArray = self.ancestors[:, rate != 0.0].any(axis=1) & self.hand_bodies
        next_ramp = min(1.0, state.ramp + self._safe_step(rate, moving))
        target = self.posture(next_ramp, state)
        gap = float(np.min(self.place(target, moving, self._horizon(rate))[moving],
                           initial=np.inf))
        if gap > self.settle_gap + self.settle_tolerance:
            state.ramp, state.q = next_ramp, target
            return none
        if abs(gap - self.settle_gap) <= self.settle_tolerance:
            state.ramp, state.q = next_ramp, target
            return self.touching(moving)
        return self._bisect(state, next_ramp, moving)

    def _rates(self, state: State) -> FloatArray:
        """(nv,) dθ/ds of the moving joints (free, not resting on the limit they are driven to).

        Exact for constant moment arms.
        """
        mechanism = self.mechanism
        rate = (self.deflection if self.deflection is not None
                else mechanism.torques(state.q, self.forces) / mechanism.stiffness)
        still = (state.blocked | ((rate > 0) & (state.q >= self.high))
                 | ((rate < 0) & (state.q <= self.low)))
        moving_rate: FloatArray = np.where(still, 0.0, rate)
        return moving_rate

    def _horizon(self, rate: FloatArray) -> FloatArray:
        """(nbody,) [m]: how far each body can move in the largest step, plus the touch distance.

        A gap beyond it cannot shorten the next step, so it need not be exact.
        """
        largest = self.settings.joint_step / max(float(np.max(np.abs(rate))), 1e-300)
        horizon: FloatArray = self.levers @ np.abs(rate) * largest + self.settings.touch_distance
        return horizon

    def _safe_step(self, rate: FloatArray, moving: BoolArray) -> float:
        settings = self.settings
        speed = self.levers[moving] @ np.abs(rate)  # [m per unit s], per moving body
        gaps = self.distances[moving]
        room = np.where(np.isfinite(gaps), gaps, self.scene.margin) - settings.touch_distance
        room = np.maximum(room, settings.min_move)
        with np.errstate(divide="ignore"):
            step = float(np.min(room / speed, initial=np.inf))
        return min(step, settings.joint_step / float(np.max(np.abs(rate))))

    def _bisect(self, state: State, high: float, moving: BoolArray) -> BoolArray:
        """Settle the first touch in (state.ramp, high) at a gap of touch/2 (± 5 %)."""
        low = state.ramp  # the first moving body is farther than touch_distance at low
        for _ in range(self.settings.bisection_iterations):
            middle = 0.5 * (low + high)
            q = self.posture(middle, state)
            gap = float(np.min(self.place(q, moving, self.check_horizon)[moving],
                               initial=np.inf))
            if abs(gap - self.settle_gap) <= self.settle_tolerance:
                state.ramp, state.q = middle, q
                return self.touching(moving)
            if gap < self.settle_gap:
                high = middle
            else:
                low = middle
        # grazing: stop at the last posture without penetration; the penetrating bodies touch
        grazing = (self.place(self.posture(high, state), moving) < 0.0) & moving
        state.ramp, state.q = low, self.posture(low, state)
        self.place(state.q, moving)
        return grazing | self.touching(moving)


def _scene_tables(scene: Scene) -> tuple[BoolArray, FloatArray, BoolArray]:
    """Per-scene tables, cached on the scene: ancestors, lever bounds, hand-body mask."""
    cached = getattr(scene, "_closing_tables", None)
    if cached is None:
        object_bodies = np.unique(np.asarray(scene.model.geom_bodyid)[scene.object_geoms])
        hand = ~np.isin(np.arange(scene.model.nbody), object_bodies)
        hand[0] = False
        cached = (ancestor_joints(scene), lever_bounds(scene), hand)
        scene.__dict__["_closing_tables"] = cached
    return cached


def lever_bounds(scene: Scene) -> FloatArray:
    """(nbody, nv) [m]: L_bj ≥ distance from joint j's axis to any point of body b's geoms.

    The path from joint j's anchor through the anchors of the joints between j and b to b's
    geoms is a chain of rigid segments, so its length bounds the lever at every posture. Slide
    joints move every distal point by exactly their displacement: L = 1 [m/m] (and their
    distal segments are then not rigid, so hands with slides get no bound through them: L = ∞
    for hinges proximal to a slide).
    """
    model = copy.deepcopy(scene.model)  # base at the identity: the bound must not depend on
    base = int(np.asarray(model.jnt_bodyid)[0]) if model.njnt else 0  # where the scene was
    while base > 0 and int(model.body_parentid[base]) > 0:  # last placed (bits included)
        base = int(model.body_parentid[base])
    model.body_pos[base] = 0.0
    model.body_quat[base] = (1.0, 0.0, 0.0, 0.0)
    data = mujoco.MjData(model)
    nv = len(scene.hand.joint_names)
    data.qpos[:nv] = 0.0
    mujoco.mj_kinematics(model, data)
    anchors = np.asarray(data.xanchor)[:nv]
    joint_body = np.asarray(model.jnt_bodyid)[:nv]
    slide = np.asarray(model.jnt_type)[:nv] == int(mujoco.mjtJoint.mjJNT_SLIDE)
    parent = np.asarray(model.body_parentid)
    geom_body = np.asarray(model.geom_bodyid)
    levers = np.zeros((model.nbody, nv))
    for body in range(1, model.nbody):
        chain: list[int] = []  # joints from the root down to body
        b = body
        while b > 0:
            chain[:0] = [int(j) for j in np.flatnonzero(joint_body == b)]
            b = int(parent[b])
        if not chain:
            continue
        geoms = np.flatnonzero(geom_body == body)
        tip = float(np.max(np.linalg.norm(np.asarray(data.geom_xpos)[geoms] - anchors[chain[-1]],
                                          axis=1) + np.asarray(model.geom_rbound)[geoms],
                           initial=0.0))
        length = tip
        for index in range(len(chain) - 1, -1, -1):
            joint = chain[index]
            if index < len(chain) - 1:
                length += float(np.linalg.norm(anchors[chain[index + 1]] - anchors[joint]))
            if slide[chain[index + 1:]].any():
                length = np.inf
            levers[body, joint] = 1.0 if slide[joint] else length
    return levers
