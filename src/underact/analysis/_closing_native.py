"""The stepping of :class:`~underact.analysis.closing_steps.Closer`, compiled, for constant arms.

Same algorithm, same order of operations, as the Python ``Closer`` (conservative advancement on
the force ramp, touches settled at half the touch distance by bisection, module docstring of
:mod:`underact.analysis.closing`), run as one numba loop that poses the hand and measures its
distances through MuJoCo's C functions (:mod:`underact.model._native_distance`). Only the contact
events' postures come back; their contacts are detected afterwards in Python. Used by
:func:`~underact.analysis.closing.trace_closing` for hands whose tendons have constant moment
arms when the compiled queries are available; the Python ``Closer`` remains the general path and
the reference the tests compare against.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from underact.analysis.closing_steps import Closer
from underact.model._native_distance import complete, native_distances
from underact.typed import BoolArray, FloatArray

__all__ = ["NativePath", "native_path"]


@dataclass(frozen=True, slots=True)
class NativePath:
    """The contact events and the end of one closing.

    ``count`` events: ``ramps`` (E,), ``postures`` (E, nv), ``touched`` (E, nbody) bool; the
    final ``ramp`` and ``posture`` (nv,); ``queries``: distance queries made.
    """

    count: int
    ramps: FloatArray
    postures: FloatArray
    touched: BoolArray
    ramp: float
    posture: FloatArray
    queries: int


def native_path(closer: Closer) -> NativePath | None:
    """Run ``closer``'s closing in the compiled loop; None where that loop is unavailable."""
    native = native_distances()
    if native is None or closer.deflection is None or not closer.scene.native:
        return None
    scene, settings = closer.scene, closer.settings
    model, data = scene.model, scene.data
    scene.pose_base(closer.pose)  # the kernel writes the joints and runs the kinematics
    nv, nbody = len(closer.mechanism.rest), model.nbody
    ramps, postures = np.zeros(nv + 1), np.zeros((nv + 1, nv))
    touched = np.zeros((nv + 1, nbody), dtype=np.bool_)
    final = np.zeros(nv)
    geometry = (native.geom_distance, native.kinematics, model._address, data._address,
                data.qpos, data.geom_xpos, data.geom_xmat,
                scene._aabb, scene._hand_geoms, scene._part_geoms, scene._body_of_geom,
                scene._half_lengths, scene._reach, scene._radii, scene.margin)
    steps = np.array([settings.joint_step, settings.min_move, settings.touch_distance,
                      closer.settle_gap, closer.settle_tolerance, closer.check_horizon])
    table = (np.ascontiguousarray(closer.ancestors), np.ascontiguousarray(closer.levers),
             closer.hand_bodies)
    count, ramp, queries = _trace(geometry, *table, closer.mechanism.rest, closer.deflection,
                                  closer.low, closer.high, steps,
                                  int(settings.bisection_iterations), ramps, postures, touched,
                                  final)
    return NativePath(count=int(count), ramps=ramps[:count], postures=postures[:count],
                      touched=touched[:count], ramp=float(ramp), posture=final,
                      queries=int(queries))


@njit(cache=True, error_model="numpy")
def _place(geometry: Any, q: FloatArray, bodies: BoolArray, horizon: FloatArray,
           distances: FloatArray) -> None:
    """Pose the hand at q; distances of ``bodies`` below ``min(horizon, margin)`` (exact)."""
    (geom_distance, kinematics, model, data, qpos, xpos, xmat, aabb, hand_geoms, parts,
     body_of_geom, half, reach, radii, margin) = geometry
    for j in range(q.size):
        qpos[j] = q[j]
    kinematics(model, data)
    count = 0
    for g in hand_geoms:
        if bodies[body_of_geom[g]]:
            count += 1
    hand = np.zeros(count, dtype=np.intp)
    count = 0
    for g in hand_geoms:
        if bodies[body_of_geom[g]]:
            hand[count] = g
            count += 1
    distances[:] = np.inf
    if count:
        limit = np.minimum(horizon, margin)
        complete(geom_distance, model, data, xpos, xmat, aabb, hand, parts, body_of_geom,
                 half, reach, radii, limit, distances)


@njit(cache=True, error_model="numpy")
def _posture(ramp: float, q: FloatArray, blocked: BoolArray, rest: FloatArray,
             deflection: FloatArray, low: FloatArray, high: FloatArray) -> FloatArray:
    out = q.copy()
    for j in range(q.size):
        if not blocked[j]:
            out[j] = min(max(rest[j] + ramp * deflection[j], low[j]), high[j])
    return out


@njit(cache=True, error_model="numpy")
def _gap_of(distances: FloatArray, moving: BoolArray) -> float:
    gap = np.inf
    for b in range(distances.size):
        if moving[b]:
            gap = min(gap, distances[b])
    return gap


@njit(cache=True, error_model="numpy")
def _touching(distances: FloatArray, moving: BoolArray, hand_bodies: BoolArray,
              touch: float) -> BoolArray:
    return (distances <= touch) & hand_bodies & moving


@njit(cache=True, error_model="numpy")
def _trace(geometry: Any, ancestors: BoolArray, levers: FloatArray, hand_bodies: BoolArray,
           rest: FloatArray, deflection: FloatArray, low: FloatArray, high: FloatArray,
           steps: FloatArray, bisections: int, ramps: FloatArray, postures: FloatArray,
           touched: BoolArray, final: FloatArray) -> tuple[int, float, int]:
    """The closing loop, :meth:`Closer.step`'s algorithm.

    Writes the events to ``ramps``, ``postures``, ``touched`` and the end posture to ``final``;
    returns the event count, the final ramp and the number of distance queries.
    """
    margin = geometry[-1]
    joint_step, min_move, touch, settle, tolerance, check = (
        steps[0], steps[1], steps[2], steps[3], steps[4], steps[5])
    nbody, nv = ancestors.shape
    everything = np.ones(nbody, dtype=np.bool_)
    margins = np.full(nbody, margin)
    checks = np.full(nbody, check)
    distances = np.full(nbody, np.inf)
    ramp, q = 0.0, rest.copy()
    blocked = np.zeros(nv, dtype=np.bool_)
    _place(geometry, q, everything, margins, distances)
    queries = 1
    events = 0
    hit = _touching(distances, everything, hand_bodies, touch)
    _block(blocked, ancestors, hit)
    while ramp < 1.0:
        rate = np.zeros(nv)
        largest = 0.0
        for j in range(nv):
            r = deflection[j]
            still = blocked[j] or (r > 0 and q[j] >= high[j]) or (r < 0 and q[j] <= low[j])
            rate[j] = 0.0 if still else r
            largest = max(largest, abs(rate[j]))
        if largest == 0.0:
            ramp = 1.0
            break
        speed = levers @ np.abs(rate)
        moving = np.zeros(nbody, dtype=np.bool_)
        step = joint_step / largest
        room_step = np.inf
        for b in range(nbody):
            for j in range(nv):
                if ancestors[b, j] and rate[j] != 0.0:
                    moving[b] = hand_bodies[b]
            if moving[b]:
                gap = distances[b] if np.isfinite(distances[b]) else margin
                room = max(gap - touch, min_move)
                room_step = min(room_step, room / speed[b])
        next_ramp = min(1.0, ramp + min(room_step, step))
        target = _posture(next_ramp, q, blocked, rest, deflection, low, high)
        horizon = speed * (joint_step / largest) + touch
        _place(geometry, target, moving, horizon, distances)
        queries += 1
        gap = _gap_of(distances, moving)
        if gap > settle + tolerance:
            ramp, q = next_ramp, target
            continue
        if abs(gap - settle) <= tolerance:
            ramp, q = next_ramp, target
            hit = _touching(distances, moving, hand_bodies, touch)
        else:  # bisect the first touch in (ramp, next_ramp) to a gap of touch/2 (± 5 %)
            lo, hi = ramp, next_ramp
            settled = False
            for _ in range(bisections):
                middle = 0.5 * (lo + hi)
                trial = _posture(middle, q, blocked, rest, deflection, low, high)
                _place(geometry, trial, moving, checks, distances)
                queries += 1
                gap = _gap_of(distances, moving)
                if abs(gap - settle) <= tolerance:
                    ramp, q = middle, trial
                    hit = _touching(distances, moving, hand_bodies, touch)
                    settled = True
                    break
                if gap < settle:
                    hi = middle
                else:
                    lo = middle
            if not settled:  # grazing: stop at the last posture without penetration
                _place(geometry, _posture(hi, q, blocked, rest, deflection, low, high),
                      moving, margins, distances)
                grazing = (distances < 0.0) & moving
                q = _posture(lo, q, blocked, rest, deflection, low, high)
                ramp = lo
                _place(geometry, q, moving, margins, distances)
                queries += 2
                hit = grazing | _touching(distances, moving, hand_bodies, touch)
        if hit.any():
            _block(blocked, ancestors, hit)
            ramps[events], postures[events], touched[events] = ramp, q, hit
            events += 1
            _place(geometry, q, everything, margins, distances)  # the event's snapshot
            queries += 1
    final[:] = q
    return events, ramp, queries + 1  # + the final snapshot



@njit(cache=True, error_model="numpy")
def _block(blocked: BoolArray, ancestors: BoolArray, hit: BoolArray) -> None:
    for b in range(hit.size):
        if hit[b]:
            for j in range(blocked.size):
                if ancestors[b, j]:
                    blocked[j] = True
