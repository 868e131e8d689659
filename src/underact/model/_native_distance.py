"""Compiled hand–object distance queries: numba loops that call MuJoCo's C library directly.

:class:`underact.model.scene.Scene` measures every near hand-geom × object-part pair with
``mj_geomDistance``. Through the Python bindings each call costs about 1 µs of argument handling
around ≈ 0.3 µs of work, and the loop around it, in Python, most of a closing's time. Here the
same loop runs in numba and calls ``mj_geomDistance`` of the very ``libmujoco`` the bindings
loaded (through ctypes, with the ``MjModel`` / ``MjData`` addresses the bindings expose), so the
numbers are MuJoCo's own, bit for bit; the scene's Python loop stays as the fallback and as the
reference the tests compare against.

:func:`native_distances` returns None when the library cannot be found or loaded (another
platform's file name, a stripped wheel) or when ``UNDERACT_NATIVE_DISTANCES=0``; callers then use
the Python loop. The C functions are passed to the kernels as arguments (not captured), so the
kernels are cached on disk and a new process does not compile them again.
"""

from __future__ import annotations

import ctypes
import functools
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numba import njit

from underact.typed import BoolArray, FloatArray, IntArray

__all__ = ["NativeDistances", "complete", "contact_points", "merge_clusters",
           "native_distances", "pair_bounds", "touching"]

_LIBRARY_PATTERNS = ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll")


@njit(cache=True, error_model="numpy")
def pair_bounds(xpos: FloatArray, xmat: FloatArray, aabb: FloatArray, hand: IntArray,
                parts: IntArray, half: FloatArray, reach: FloatArray, radii: FloatArray,
                cutoff: FloatArray) -> FloatArray:
    """(H, P) [m]: lower bounds of the hand-geom × part distances from bounding volumes.

    First the swept-sphere bound: a hand geom is the segment ``centre ± half · axis`` (its z
    axis; half = 0 for a sphere bound) swept by ``reach``, a part its bounding sphere (centre,
    ``radii``). Where that is below ``cutoff`` (H,) [m] it is tightened by the oriented boxes
    (MuJoCo's ``geom_aabb``, (ngeom, 6) centre and half sizes in the geom frame): the gap
    between the boxes' projections on each of their six face normals bounds the distance too
    (projection does not lengthen). ``xpos`` (ngeom, 3) and ``xmat`` (ngeom, 9) are MuJoCo's
    world-frame geom poses.
    """
    bounds = np.zeros((hand.size, parts.size))
    hand_centres = _box_centres(xpos, xmat, aabb, hand)
    part_centres = _box_centres(xpos, xmat, aabb, parts)
    for h in range(hand.size):
        g = hand[h]
        ax, ay, az = xmat[g, 2], xmat[g, 5], xmat[g, 8]
        for p in range(parts.size):
            q = parts[p]
            dx = xpos[q, 0] - xpos[g, 0]
            dy = xpos[q, 1] - xpos[g, 1]
            dz = xpos[q, 2] - xpos[g, 2]
            along = min(max(dx * ax + dy * ay + dz * az, -half[g]), half[g])
            ox, oy, oz = dx - along * ax, dy - along * ay, dz - along * az
            bound = np.sqrt(ox * ox + oy * oy + oz * oz) - reach[g] - radii[q]
            if bound < cutoff[h]:
                bound = max(bound, _box_gap(xmat, aabb, g, q, hand_centres[h], part_centres[p]))
            bounds[h, p] = bound
    return bounds


@njit(cache=True, error_model="numpy")
def _box_centres(xpos: FloatArray, xmat: FloatArray, aabb: FloatArray,
                 geoms: IntArray) -> FloatArray:
    """(n, 3) [m]: world positions of the geoms' box centres (``aabb`` centres: geom frame)."""
    centres = np.zeros((geoms.size, 3))
    for k in range(geoms.size):
        g = geoms[k]
        for i in range(3):
            centres[k, i] = xpos[g, i] + (xmat[g, 3 * i] * aabb[g, 0]
                                          + xmat[g, 3 * i + 1] * aabb[g, 1]
                                          + xmat[g, 3 * i + 2] * aabb[g, 2])
    return centres


@njit(cache=True, error_model="numpy")
def _box_gap(xmat: FloatArray, aabb: FloatArray, g: int, q: int, centre_g: FloatArray,
             centre_q: FloatArray) -> float:
    """Largest gap between the projections of two geoms' oriented boxes on their face normals.

    At most the boxes' distance (so the geoms'); ≤ 0 when no face normal separates them. With
    C = R_gᵀ R_q, box q's half-width along g's axis a is Σ_i h_q,i |C_ai|, and box g's along
    q's axis i is Σ_a h_g,a |C_ai|.
    """
    rg, rq, hg, hq = xmat[g], xmat[q], aabb[g], aabb[q]
    dx, dy, dz = centre_q[0] - centre_g[0], centre_q[1] - centre_g[1], centre_q[2] - centre_g[2]
    gap = -np.inf
    w0 = w1 = w2 = 0.0  # box g's half-widths along q's axes, accumulated over g's axes
    for a in range(3):
        c0 = abs(rg[a] * rq[0] + rg[3 + a] * rq[3] + rg[6 + a] * rq[6])
        c1 = abs(rg[a] * rq[1] + rg[3 + a] * rq[4] + rg[6 + a] * rq[7])
        c2 = abs(rg[a] * rq[2] + rg[3 + a] * rq[5] + rg[6 + a] * rq[8])
        offset = abs(rg[a] * dx + rg[3 + a] * dy + rg[6 + a] * dz)  # along g's face normal a
        gap = max(gap, offset - hg[3 + a] - (hq[3] * c0 + hq[4] * c1 + hq[5] * c2))
        w0 += hg[3 + a] * c0
        w1 += hg[3 + a] * c1
        w2 += hg[3 + a] * c2
    for i, width in enumerate((w0, w1, w2)):  # along q's face normal i
        offset = abs(rq[i] * dx + rq[3 + i] * dy + rq[6 + i] * dz)
        gap = max(gap, offset - hq[3 + i] - width)
    return gap


@njit(cache=True, error_model="numpy")
def merge_clusters(bodies: IntArray, points: FloatArray, normals: FloatArray, gaps: FloatArray,
                   merge_distance: float, cosine: float, unit_tolerance: float
                   ) -> tuple[IntArray, FloatArray, FloatArray, FloatArray, int]:
    """Greedy merge of same-body contacts, in order.

    A contact joins the first earlier cluster of the same body whose first member is within
    ``merge_distance`` [m] with a normal within ``arccos(cosine)``; else it starts a cluster.
    Returns, per cluster (numbered by first member): its first member's index (k,), the mean
    point (k, 3), the normalised mean normal (k, 3) and the least gap (k,); then the first
    cluster whose point or normal is not finite or whose normal's squared length is not within
    ``unit_tolerance`` of 1 (degenerate input), or -1.
    """
    heads = np.zeros(bodies.size, dtype=np.intp)
    points_sum = np.zeros((bodies.size, 3))
    normals_sum = np.zeros((bodies.size, 3))
    members = np.zeros(bodies.size)
    least = np.full(bodies.size, np.inf)
    count = 0
    for i in range(bodies.size):
        label = -1
        for c in range(count):
            h = heads[c]
            if bodies[h] != bodies[i]:
                continue
            dot = normals[h, 0] * normals[i, 0] + normals[h, 1] * normals[i, 1] \
                + normals[h, 2] * normals[i, 2]
            dx, dy, dz = points[h, 0] - points[i, 0], points[h, 1] - points[i, 1], \
                points[h, 2] - points[i, 2]
            if dot >= cosine and np.sqrt(dx * dx + dy * dy + dz * dz) <= merge_distance:
                label = c
                break
        if label < 0:
            label = count
            heads[count] = i
            count += 1
        points_sum[label] += points[i]
        normals_sum[label] += normals[i]
        members[label] += 1.0
        least[label] = min(least[label], gaps[i])
    bad = -1
    for c in range(count):
        points_sum[c] /= members[c]
        normals_sum[c] /= np.sqrt(np.sum(normals_sum[c] ** 2))
        square = np.sum(normals_sum[c] ** 2)
        finite = np.isfinite(square) and np.all(np.isfinite(points_sum[c]))
        if bad < 0 and not (finite and abs(square - 1.0) <= unit_tolerance):
            bad = c
    return heads[:count], points_sum[:count], normals_sum[:count], least[:count], bad


@njit(cache=True, error_model="numpy")
def contact_points(geom: IntArray, dist: FloatArray, frame: FloatArray, pos: FloatArray,
                   object_geoms: BoolArray, body_of_geom: IntArray, pairs: IntArray,
                   gaps: FloatArray, fromto: FloatArray, patch_depth: float,
                   geom_type: IntArray, geom_size: FloatArray, geom_xpos: FloatArray,
                   geom_xmat: FloatArray
                   ) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """The contact points of the touching pairs, before merging.

    MuJoCo's contacts (``geom`` (n, 2), ``dist`` (n,), ``frame`` (n, 9), ``pos`` (n, 3)) of the
    touching ``pairs`` (K, 2) (hand geom, part) give their points on the object surface,
    ``pos + (dist/2) n``, with n MuJoCo's normal from the hand into the object (its frame
    points from geom1 to geom2).

    * MuJoCo reports every manifold point within the detection margin, so a link tilted on a
      face has points millimetres off the object at its far end: a point is kept only when its
      distance is within ``patch_depth`` [m] of its pair's nearest manifold point, and, on a
      sphere, capsule, box or cylinder hand geom (``geom_type`` (ngeom,), ``geom_size``
      (ngeom, 3), ``geom_xpos`` (ngeom, 3), ``geom_xmat`` (ngeom, 9)), when the point is within
      ``2 patch_depth`` of that geom (exact; mesh manifold distances can be off by more).
    * The normal of a separated pair (exact gap > 0) is the exact direction between its nearest
      points (``fromto`` (K, 6), hand then object), for all its points: MuJoCo's manifold normal
      can be a face normal of the link where a link edge touches an object face (for box–box,
      the axis of least separation within the margin). A touching or penetrating pair keeps
      MuJoCo's normal.
    * A touching pair MuJoCo gave no point for contributes its nearest point on the object when
      separated.

    Returns the hand bodies (k,), points (k, 3) [m], normals (k, 3) and the pairs' exact gaps
    (k,) [m] (``gaps``).
    """
    size = geom.shape[0] + pairs.shape[0]
    bodies = np.zeros(size, dtype=np.intp)
    points = np.zeros((size, 3))
    normals = np.zeros((size, 3))
    point_gaps = np.zeros(size)
    pair_of = _pair_of_contacts(geom, object_geoms, pairs)
    nearest = np.full(pairs.shape[0], np.inf)
    for i in range(geom.shape[0]):
        if pair_of[i] >= 0:
            nearest[pair_of[i]] = min(nearest[pair_of[i]], dist[i])
    exact = np.zeros((pairs.shape[0], 3))
    separated = np.zeros(pairs.shape[0], dtype=np.bool_)
    for k in range(pairs.shape[0]):
        direction = fromto[k, 3:] - fromto[k, :3]
        length = np.sqrt(np.sum(direction ** 2))
        if gaps[k] > 0.0 and length >= 1e-12:
            exact[k], separated[k] = direction / length, True
    covered = np.zeros(pairs.shape[0], dtype=np.bool_)
    count = 0
    for i in range(geom.shape[0]):
        k = pair_of[i]
        if k < 0 or dist[i] > nearest[k] + patch_depth:
            continue
        sign = -1.0 if object_geoms[geom[i, 0]] else 1.0
        for j in range(3):
            points[count, j] = pos[i, j] + 0.5 * dist[i] * sign * frame[i, j]
            normals[count, j] = exact[k, j] if separated[k] else sign * frame[i, j]
        hand = pairs[k, 0]
        off = _point_geom_distance(points[count], geom_type[hand], geom_size[hand],
                                   geom_xpos[hand], geom_xmat[hand])
        if off > 2.0 * patch_depth:  # a manifold point off the link (NaN: a mesh, kept)
            continue
        bodies[count], point_gaps[count] = body_of_geom[pairs[k, 0]], gaps[k]
        covered[k] = True
        count += 1
    for k in range(pairs.shape[0]):
        if covered[k] or not separated[k]:
            continue
        bodies[count], point_gaps[count] = body_of_geom[pairs[k, 0]], gaps[k]
        points[count] = fromto[k, 3:]
        normals[count] = exact[k]
        count += 1
    return bodies[:count], points[:count], normals[:count], point_gaps[:count]


_SPHERE, _CAPSULE, _CYLINDER, _BOX = (int(mujoco.mjtGeom.mjGEOM_SPHERE),
                                     int(mujoco.mjtGeom.mjGEOM_CAPSULE),
                                     int(mujoco.mjtGeom.mjGEOM_CYLINDER),
                                     int(mujoco.mjtGeom.mjGEOM_BOX))


@njit(cache=True)
def _point_geom_distance(point: FloatArray, kind: int, size: FloatArray, xpos: FloatArray,
                         xmat: FloatArray) -> float:
    """[m] Unsigned distance from ``point`` (3,) to a sphere, capsule, cylinder or box geom.

    0 inside; NaN for other geom types. ``xmat`` (9,) row-major, geom frame to world.
    """
    local = np.zeros(3)
    for r in range(3):
        for c in range(3):
            local[c] += xmat[3 * r + c] * (point[r] - xpos[r])
    if kind == _SPHERE:
        return float(max(0.0, np.sqrt(np.sum(local ** 2)) - size[0]))
    if kind == _CAPSULE:
        z = min(max(local[2], -size[1]), size[1])
        return float(max(0.0, np.sqrt(local[0] ** 2 + local[1] ** 2 + (local[2] - z) ** 2)
                         - size[0]))
    if kind == _CYLINDER:
        radial = max(0.0, np.sqrt(local[0] ** 2 + local[1] ** 2) - size[0])
        axial = max(0.0, abs(local[2]) - size[1])
        return float(np.sqrt(radial ** 2 + axial ** 2))
    if kind == _BOX:
        outside = 0.0
        for j in range(3):
            outside += max(0.0, abs(local[j]) - size[j]) ** 2
        return float(np.sqrt(outside))
    return float(np.nan)


@njit(cache=True)
def _pair_of_contacts(geom: IntArray, object_geoms: BoolArray, pairs: IntArray) -> IntArray:
    """Per MuJoCo contact, the index of its (hand geom, part) pair in ``pairs`` (−1: none)."""
    pair_of = np.full(geom.shape[0], -1, dtype=np.intp)
    for i in range(geom.shape[0]):
        flip = object_geoms[geom[i, 0]]
        hand, part = (geom[i, 1], geom[i, 0]) if flip else (geom[i, 0], geom[i, 1])
        for k in range(pairs.shape[0]):
            if pairs[k, 0] == hand and pairs[k, 1] == part:
                pair_of[i] = k
                break
    return pair_of


@dataclass(frozen=True, slots=True)
class NativeDistances:
    """MuJoCo's C functions, loaded through ctypes (see :func:`native_distances`).

    Pass them to the kernels of this module (:func:`complete`, :func:`touching`) as their
    first arguments: numba calls a ctypes function given as an argument through its pointer, so
    the kernels hold no process-specific address and are cached on disk like any other.

    Attributes
    ----------
    geom_distance
        ``mj_geomDistance(model_address, data_address, geom1, geom2, distmax, fromto_address)``.
    kinematics
        ``mj_kinematics(model_address, data_address)``.
    """

    geom_distance: Any
    kinematics: Any


@functools.cache
def native_distances() -> NativeDistances | None:
    """The C functions of this process, or None where they are unavailable (module doc)."""
    if os.environ.get("UNDERACT_NATIVE_DISTANCES", "1").strip() == "0":
        return None
    folder = Path(mujoco.__file__).parent
    for pattern in _LIBRARY_PATTERNS:
        for path in sorted(folder.glob(pattern)):
            try:
                library = ctypes.CDLL(str(path))
                geom_distance, kinematics = library.mj_geomDistance, library.mj_kinematics
            except (OSError, AttributeError):
                continue
            geom_distance.restype = ctypes.c_double
            geom_distance.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int,
                                      ctypes.c_int, ctypes.c_double, ctypes.c_void_p]
            kinematics.restype = None
            kinematics.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
            return NativeDistances(geom_distance, kinematics)
    return None


@njit(cache=True, error_model="numpy")
def complete(geom_distance: Any, model: int, data: int, xpos: FloatArray, xmat: FloatArray,
             aabb: FloatArray, hand: IntArray, parts: IntArray, body_of_geom: IntArray,
             half: FloatArray, reach: FloatArray, radii: FloatArray, limit: FloatArray,
             distances: FloatArray) -> None:
    """Lower ``distances`` (nbody,) in place to each body's distance to the object.

    Exact (``geom_distance`` of every hand geom in ``hand`` × part whose bound is below the
    body's ``limit`` (nbody,) [m], nearest bounds first, skipping pairs that cannot lower the
    body's distance), and beyond the limit a lower bound ≥ it. Arguments as the scene's tables.
    """
    cutoff = np.zeros(hand.size)
    for h in range(hand.size):
        cutoff[h] = limit[body_of_geom[hand[h]]]
    bounds = pair_bounds(xpos, xmat, aabb, hand, parts, half, reach, radii, cutoff)
    floor = np.full(distances.size, np.inf)
    count = 0
    rows = np.zeros(bounds.size, dtype=np.intp)
    cols = np.zeros(bounds.size, dtype=np.intp)
    near = np.zeros(bounds.size)
    for h in range(hand.size):
        body = body_of_geom[hand[h]]
        for p in range(parts.size):
            if bounds[h, p] < limit[body]:
                rows[count], cols[count], near[count] = h, p, bounds[h, p]
                count += 1
            else:  # beyond the limit the bound itself bounds the body's distance
                floor[body] = min(floor[body], bounds[h, p])
    fromto = np.zeros(6)
    for k in np.argsort(near[:count], kind="mergesort"):  # nearest bounds first
        g = hand[rows[k]]
        body = body_of_geom[g]
        if near[k] >= distances[body]:
            continue  # cannot lower this body's distance
        gap = geom_distance(model, data, g, parts[cols[k]], limit[body], fromto.ctypes.data)
        if gap < limit[body]:
            distances[body] = min(distances[body], gap)
        else:
            floor[body] = min(floor[body], limit[body])
    for h in range(hand.size):
        body = body_of_geom[hand[h]]
        distances[body] = min(distances[body], floor[body])


@njit(cache=True, error_model="numpy")
def touching(geom_distance: Any, model: int, data: int, xpos: FloatArray, xmat: FloatArray,
             aabb: FloatArray, hand: IntArray, parts: IntArray, half: FloatArray,
             reach: FloatArray, radii: FloatArray, touch: float, pairs: IntArray,
             gaps: FloatArray, fromto: FloatArray) -> int:
    """The hand-geom × part pairs within ``touch`` [m]: returns their count K.

    Their (hand geom, part) ``pairs``, exact ``gaps`` [m] and nearest points ``fromto`` (hand,
    then object) are written to the first K rows of the buffers (≥ H·P rows).
    """
    bounds = pair_bounds(xpos, xmat, aabb, hand, parts, half, reach, radii,
                         np.full(hand.size, touch + 1e-12))
    count = 0
    for h in range(hand.size):
        for p in range(parts.size):
            if bounds[h, p] > touch:
                continue
            row = fromto[count]
            gap = geom_distance(model, data, hand[h], parts[p], 2.0 * touch + 1e-3,
                                row.ctypes.data)
            if gap <= touch:
                pairs[count, 0], pairs[count, 1], gaps[count] = hand[h], parts[p], gap
                count += 1
    return count
